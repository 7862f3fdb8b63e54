//! A repeat hit, as an animated GIF: a walker is hit from ahead-left, and hit again from its
//! right while it still reacts; the reaction restarts from where it is, then it walks on. Each
//! frame is labelled with the actor's stage.
//!
//! `cargo run --release --example repeat_hit -- out/repeat_hit.gif`

use recoil::Library;
use recoil::character::Shape;
use recoil::library::BaseKind;
use recoil::physics::Ball;
use recoil::render::Panel;
use recoil::render::gif::{GifOptions, render_gif};
use recoil::runtime::{ActorSpec, Reactor, Stage};
use std::sync::Arc;

/// Frames per second of the GIF, and of the loop that steps the stage.
const FPS: f32 = 30.0;
/// Seconds recorded, and when each ball is thrown.
const SECONDS: f32 = 7.5;
const FIRST_THROW_S: f32 = 0.2;
const SECOND_THROW_S: f32 = 1.0;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "out/repeat_hit.gif".into());
    let library = Library::embedded()?;
    let character = library.character.clone();
    let reactor = Arc::new(Reactor::with_default_model(library)?);
    let mut stage = Stage::new(reactor);
    let actor = stage.add_actor(&ActorSpec {
        base: BaseKind::Walk,
        position: glam::Vec3::ZERO,
        heading: 0.0,
        phase: 0.0,
    })?;
    let throws = [
        (
            FIRST_THROW_S,
            Ball {
                launch_azimuth: 30.0,
                ..Ball::default()
            },
        ),
        (
            SECOND_THROW_S,
            Ball {
                launch_azimuth: -90.0,
                speed: 10.0,
                mass: 6.0,
                launch_distance: 2.0,
                launch_height: 1.1,
                target: recoil::Body::Stomach,
                ..Ball::default()
            },
        ),
    ];
    let mut panels = Vec::new();
    let frames = (SECONDS * FPS) as usize;
    for f in 0..frames {
        let t = f as f32 / FPS;
        for (at, ball) in &throws {
            if (t - at).abs() < 0.5 / FPS {
                stage.throw_at(actor, ball)?;
            }
        }
        stage.step(1.0 / FPS)?;
        let a = stage.actor(actor)?;
        panels.push(Panel {
            pose: *a.pose(),
            label: format!("{} {t:.2} s", a.state().stage()),
            props: stage
                .balls()
                .map(|(_, center, radius)| Shape::Sphere { center, radius })
                .collect(),
        });
    }
    let mut options = GifOptions::default();
    options.frame.title = Some("a walker hit twice: from ahead-left, then from its right".into());
    let gif = render_gif(&character, &panels, FPS, &options)?;
    if let Some(dir) = std::path::Path::new(&out).parent() {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(&out, &gif)?;
    let s = stage.stats();
    println!(
        "wrote {out} ({frames} frames, {} KB): hits {}, repeat hits {}, back to base {}",
        gif.len() / 1024,
        s.hits,
        s.rehits,
        s.returned_to_base
    );
    Ok(())
}
