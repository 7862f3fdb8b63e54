//! Time alignment cost: one window error D, the exhaustive search over the whole library, and
//! the optimised search (grid, early cut, BFGS) for one entry, on a simulated track.
//! `cargo bench -p recoil --bench align`.

use criterion::{Criterion, criterion_group, criterion_main};
use recoil::Library;
use recoil::library::BaseKind;
use recoil::physics::Ball;
use recoil::physics::simulate::{Impact, Scenario};
use recoil::response::align::{
    MotionFeatures, SearchConfig, WindowConfig, exhaustive, optimised, window_error,
};
use recoil::training::respond::Responder;
use std::hint::black_box;

/// Search span of the simulation frame (contact .. +0.67 s at 30 fps).
const FS_SPAN: std::ops::RangeInclusive<usize> = 0..=20;

fn bench(c: &mut Criterion) {
    let lib = Library::embedded().expect("library");
    let scenario = Scenario {
        base: BaseKind::Walk,
        phase: 0.3,
        impact: Impact::Ball(Ball::default()),
    };
    let sim = Responder::ragdoll_only(lib.clone())
        .expect("responder")
        .simulate(&scenario, 1.5)
        .expect("simulates");
    let poses: Vec<_> = sim.track.frames.iter().map(|f| f.pose).collect();
    let track = MotionFeatures::new("track", &lib.character, &poses, sim.track.fps).expect("track");
    let clips: Vec<MotionFeatures> = lib
        .entries
        .iter()
        .map(|e| {
            MotionFeatures::new(&e.name, &lib.character, e.clip.poses(), e.clip.fps())
                .expect("clip")
        })
        .collect();
    let config = WindowConfig::default();
    let mut group = c.benchmark_group("align");
    group.bench_function("window_error", |b| {
        b.iter(|| window_error(&track, &clips[0], black_box(5.0), black_box(12.0), &config))
    });
    group.sample_size(10);
    group.bench_function("exhaustive_library", |b| {
        b.iter(|| exhaustive(&track, &clips, FS_SPAN, &config).expect("ok"))
    });
    group.sample_size(50);
    group.bench_function("optimised_one_entry", |b| {
        b.iter(|| {
            optimised(
                &track,
                &clips[0],
                0,
                FS_SPAN,
                &config,
                &SearchConfig::default(),
            )
            .expect("ok")
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
