//! Physics cost: one 120 Hz step and one simulated second, for one ragdoll and for ten and a
//! hundred in one world, each ragdoll dynamic on the ground with its PD servos holding the
//! fight-idle pose; with the default physics (the servos' joints solved four at a time, on
//! rapier's SIMD rows, in any world: `PhysicsConfig::min_wide_joint_color`,
//! `vendor/rapier3d/PATCHES.md`) and, side by side, on the scalar rows (`_scalar_rows`).
//! `cargo bench -p recoil --bench physics`; ms per simulated second is the "1 s" rows' time.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use glam::Vec3;
use recoil::library::BaseKind;
use recoil::physics::ragdoll::{Ragdoll, insert_ragdoll};
use recoil::physics::{Controller, ControllerConfig, PhysicsConfig, World};
use recoil::{Library, Pose};

/// Spacing of the ragdolls in the many-ragdoll worlds, m.
const SPACING: f32 = 1.5;

fn world_with(
    lib: &Library,
    count: usize,
    physics: PhysicsConfig,
) -> (World, Vec<Ragdoll>, Controller, Pose) {
    let c = &lib.character;
    let idle = &lib.base(BaseKind::Idle).expect("idle").clip;
    let pose = idle.sample(0.0);
    let velocities = idle.body_velocities(c, 0.0);
    let mut world = World::new(c, &pose, physics);
    world.make_dynamic(c, &pose, &velocities);
    let controller = Controller::new(c, &ControllerConfig::ragdoll_like());
    controller.set_targets(&mut world, &pose, None);
    let mut others = Vec::new();
    for k in 1..count {
        let mut shifted = pose;
        shifted.root_position += Vec3::X * SPACING * k as f32;
        let config = world.config.clone();
        let ragdoll = insert_ragdoll(&mut world.state, c, &shifted, &config, k as u32);
        let transforms = recoil::motion::forward_kinematics(c, &shifted);
        ragdoll.make_dynamic(&mut world.state, &transforms, &velocities);
        controller.drive(&mut world.state, &ragdoll, &pose, None);
        others.push(ragdoll);
    }
    (world, others, controller, pose)
}

fn bench(c: &mut Criterion) {
    let lib = Library::embedded().expect("library");
    let mut group = c.benchmark_group("physics");
    let scalar = PhysicsConfig {
        min_wide_joint_color: usize::MAX,
        ..PhysicsConfig::default()
    };
    for count in [1usize, 10, 100] {
        for (rows, physics) in [
            ("", PhysicsConfig::default()),
            ("_scalar_rows", scalar.clone()),
        ] {
            let (mut world, _others, _controller, _pose) = world_with(&lib, count, physics);
            // Let contacts settle so the step measured is a steady one.
            for _ in 0..48 {
                world.step();
            }
            group.sample_size(100);
            group.bench_with_input(
                BenchmarkId::new(format!("step_120hz{rows}"), count),
                &count,
                |b, _| b.iter(|| world.step()),
            );
            let steps = world.config.rate_hz as usize;
            group.sample_size(10);
            group.bench_with_input(
                BenchmarkId::new(format!("one_simulated_second{rows}"), count),
                &count,
                |b, _| {
                    b.iter(|| {
                        for _ in 0..steps {
                            world.step();
                        }
                    })
                },
            );
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
