//! The runtime's costs (criterion): one 60 Hz frame of a stage of 10 or 50 actors all hit a
//! moment ago (their look-ahead simulations run side by side: the worst frames of a hit wave),
//! and one physics step of one actor with and without its decision in it (the per-hit spike is
//! their difference).
//! Each sample rewinds the stage to the same state first ([`Stage::restore`], outside the
//! timing), so every sample measures the same step.
//! `cargo bench -p recoil --bench runtime`.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use glam::Vec3;
use recoil::Library;
use recoil::library::BaseKind;
use recoil::physics::Ball;
use recoil::runtime::{ActorSpec, EventKind, Reactor, Stage};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Mean time of `step` over `iters` runs, each from `snapshot`.
fn timed(stage: &mut Stage, snapshot: &Stage, iters: u64, dt: f32) -> Duration {
    let mut total = Duration::ZERO;
    for _ in 0..iters {
        stage.restore(snapshot);
        let t = Instant::now();
        stage.step(dt).expect("step");
        total += t.elapsed();
    }
    total
}

/// Distance between actors, m.
const SPACING: f32 = 5.0;

/// A stage of `n` actors, each hit by a ball, stepped until most react.
fn reacting_stage(reactor: &Arc<Reactor>, n: usize) -> Stage {
    let mut stage = Stage::new(Arc::clone(reactor));
    let side = (n as f32).sqrt().ceil() as usize;
    let ids: Vec<_> = (0..n)
        .map(|k| {
            stage
                .add_actor(&ActorSpec {
                    base: if k % 2 == 0 {
                        BaseKind::Walk
                    } else {
                        BaseKind::Idle
                    },
                    position: Vec3::new((k % side) as f32, 0.0, (k / side) as f32) * SPACING,
                    heading: k as f32,
                    phase: 0.1 * (k % 10) as f32,
                })
                .expect("actor")
        })
        .collect();
    for (k, &id) in ids.iter().enumerate() {
        let ball = Ball {
            launch_azimuth: (k * 47 % 360) as f32 - 180.0,
            ..Ball::default()
        };
        stage.throw_at(id, &ball).expect("throw");
    }
    // Half a second: contacts, decisions, lookaheads and blends under way.
    for _ in 0..40 {
        stage.step(1.0 / 60.0).expect("step");
    }
    stage
}

fn bench(c: &mut Criterion) {
    let reactor = Arc::new(
        Reactor::with_default_model(Library::embedded().expect("library")).expect("reactor"),
    );
    let mut group = c.benchmark_group("runtime");
    group.sample_size(20);
    for n in [10usize, 50] {
        let mut stage = reacting_stage(&reactor, n);
        let snapshot = stage.snapshot();
        group.bench_with_input(BenchmarkId::new("frame_60hz", n), &n, |b, _| {
            b.iter_custom(|iters| timed(&mut stage, &snapshot, iters, 1.0 / 60.0))
        });
    }
    // One actor: the physics step in which its decision is made, and the step before it.
    let mut stage = Stage::new(Arc::clone(&reactor));
    let a = stage.add_actor(&ActorSpec::default()).expect("actor");
    stage.throw_at(a, &Ball::default()).expect("throw");
    let dt = stage.physics_dt();
    let (before, deciding) = loop {
        let before = stage.snapshot();
        stage.step(dt).expect("step");
        let decided = stage
            .events()
            .iter()
            .any(|e| matches!(e.kind, EventKind::Decided { .. }));
        if decided {
            break (before, true);
        }
        assert!(stage.time() < 3.0, "the ball never hit");
    };
    assert!(deciding);
    let after = stage.snapshot();
    group.bench_function("physics_step_with_decision", |b| {
        b.iter_custom(|iters| timed(&mut stage, &before, iters, dt))
    });
    group.bench_function("physics_step_reacting", |b| {
        b.iter_custom(|iters| timed(&mut stage, &after, iters, dt))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
