//! The program a game programmer copies: a stage with a few actors, a 60 Hz loop, balls thrown
//! at random frames (some at actors already reacting), every pose read every frame, events
//! printed one per line.
//!
//! `cargo run --release --example game_loop`

use rand::{RngExt, SeedableRng};
use recoil::Library;
use recoil::library::BaseKind;
use recoil::physics::Ball;
use recoil::runtime::{ActorSpec, EventKind, Reactor, Stage};
use std::sync::Arc;

fn main() -> Result<(), recoil::Error> {
    // Once: the library, the shipped SVM, the per-clip precomputation.
    let library = Library::embedded()?;
    let reactor = Arc::new(Reactor::with_default_model(library)?);
    let mut stage = Stage::new(Arc::clone(&reactor));

    // Three walkers and an idler, spread out and facing different ways.
    let mut actors = Vec::new();
    for (k, base) in [
        BaseKind::Walk,
        BaseKind::Idle,
        BaseKind::Walk,
        BaseKind::Walk,
    ]
    .into_iter()
    .enumerate()
    {
        actors.push(stage.add_actor(&ActorSpec {
            base,
            position: glam::Vec3::new(k as f32 * 4.0, 0.0, 0.0),
            heading: k as f32 * 0.8,
            phase: 0.3 * k as f32,
        })?);
    }

    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let frame_dt = 1.0 / 60.0;
    let mut poses_read = 0usize;
    for frame in 0..60 * 12 {
        // Game logic: now and then someone throws a ball at someone (reacting or not).
        if rng.random::<f32>() < 0.03 {
            let target = actors[rng.random_range(0..actors.len())];
            let ball = Ball {
                speed: rng.random_range(6.0..11.0),
                launch_azimuth: rng.random_range(-180.0..180.0),
                ..Ball::default()
            };
            stage.throw_at(target, &ball)?;
            println!("frame {frame:4}: ball thrown at actor {}", target.0);
        }
        stage.step(frame_dt)?;
        for e in stage.events() {
            let what = match e.kind {
                EventKind::Decided {
                    entry,
                    fs,
                    fm,
                    spike_ms,
                    ..
                } => format!(
                    "decided {} (fs {fs:.1}, fm {fm:.1}, {spike_ms:.1} ms)",
                    reactor.library.entry_names()[entry]
                ),
                other => format!("{other:?}"),
            };
            println!("frame {frame:4}: actor {} {what}", e.actor.0);
        }
        // The renderer reads every actor's 14 body frames each frame.
        for a in stage.actors() {
            assert!(a.bodies().iter().all(|b| b.position.is_finite()));
            poses_read += 1;
        }
    }
    let s = stage.stats();
    println!(
        "{} frames, {} poses read; hits {}, repeat hits {}, decisions {}, got up {}, back to base {}",
        60 * 12,
        poses_read,
        s.hits,
        s.rehits,
        s.decisions,
        s.got_up,
        s.returned_to_base
    );
    Ok(())
}
