//! The ragdoll, its servos and impacts.

use recoil::library::BaseKind;
use recoil::motion::pose::rotation_angle_between;
use recoil::physics::impact::ScenarioError;
use recoil::physics::simulate::{DEFAULT_SECONDS_AFTER_CONTACT, Scenario};
use recoil::physics::{Ball, Controller, ControllerConfig, Impact, Opponent, PhysicsConfig, World};
use recoil::runtime::RuntimeError;
use recoil::training::respond::{Responder, ResponseError};
use recoil::training::scenario::random_scenario;
use recoil::{Body, Library};
use std::sync::OnceLock;

fn library() -> &'static Library {
    static LIBRARY: OnceLock<Library> = OnceLock::new();
    LIBRARY.get_or_init(|| Library::embedded().expect("embedded library loads"))
}

/// The physics-only responder (a hit actor stays a ragdoll with the pass-1 servos).
fn responder() -> &'static Responder {
    static R: OnceLock<Responder> = OnceLock::new();
    R.get_or_init(|| Responder::ragdoll_only(library().clone()).expect("responder"))
}

fn simulate(s: &Scenario) -> Result<recoil::physics::Simulation, ResponseError> {
    responder().simulate(s, DEFAULT_SECONDS_AFTER_CONTACT)
}

fn scenario(base: BaseKind, ball: Ball) -> Scenario {
    Scenario {
        base,
        phase: 0.3,
        impact: Impact::Ball(ball),
    }
}

/// Simulates `ball` thrown at the `base` motion 0.3 s in, with the default configuration.
fn simulate_ball(base: BaseKind, ball: Ball) -> recoil::physics::Simulation {
    simulate(&scenario(base, ball)).unwrap()
}

/// The worst error of each joint (the one into each body), degrees, of servos set by `config`
/// tracking `clip` with the pelvis pinned (after its first 0.1 s).
fn worst_tracking_errors(
    lib: &Library,
    clip: &recoil::Clip,
    config: &ControllerConfig,
) -> [f32; recoil::BODY_COUNT] {
    let c = &lib.character;
    let mut world = World::new(c, &clip.sample(0.0), PhysicsConfig::default());
    world.make_dynamic(c, &clip.sample(0.0), &clip.body_velocities(c, 0.0));
    world.pin(Body::Pelvis);
    let controller = Controller::new(c, config);
    let dt = world.dt();
    let mut worst = [0.0f32; recoil::BODY_COUNT];
    for step in 0..(clip.duration() / dt) as usize {
        let t = (step + 1) as f32 * dt;
        let target = clip.sample(t);
        world.set_kinematic_target(c, &target);
        controller.set_targets(&mut world, &target, Some((&clip.sample(t + dt), dt)));
        world.step();
        let pose = world.pose();
        if t > 0.1 {
            for b in Body::ALL.iter().skip(1) {
                let i = b.index();
                let error = rotation_angle_between(pose.rotations[i], target.rotations[i]);
                worst[i] = worst[i].max(error.to_degrees());
            }
        }
    }
    worst
}

/// The tracking preset with unbounded torque.
fn tracking_without_torque_limit() -> ControllerConfig {
    let unlimited = |g: recoil::physics::Gains| recoil::physics::Gains {
        max_torque: None,
        ..g
    };
    let t = ControllerConfig::tracking();
    ControllerConfig {
        spine: unlimited(t.spine),
        arms: unlimited(t.arms),
        legs: unlimited(t.legs),
        ..t
    }
}

#[test]
fn servos_track_the_walk_with_the_root_pinned() {
    let lib = library();
    let walk = &lib.base(BaseKind::Walk).unwrap().clip;
    let errors = worst_tracking_errors(lib, walk, &ControllerConfig::tracking());
    let worst = errors.iter().fold(0.0f32, |a, b| a.max(*b));
    assert!(worst < 10.0, "worst joint error {worst:.1}°");
}

/// A clip whose forearm comes this near the floor reaches for it (the falls and the dive roll:
/// 0–8 cm; the steps 64 cm and more), m: against a pinned root the hands' push is a press no
/// arm of human strength holds, and the clip is not compared.
const HAND_ON_FLOOR_M: f32 = 0.1;

#[test]
fn the_tracking_torque_limits_leave_the_clips_tracked_as_well_as_unlimited() {
    let lib = library();
    let c = &lib.character;
    let limited = ControllerConfig::tracking();
    let unlimited = tracking_without_torque_limit();
    let forearms = [Body::ForearmL, Body::ForearmR];
    let clips = lib
        .entries
        .iter()
        .map(|e| &e.clip)
        .chain([BaseKind::Walk, BaseKind::Idle].map(|k| &lib.base(k).unwrap().clip));
    let mut checked = 0;
    for clip in clips {
        let hands_down = (0..clip.frame_count()).any(|f| {
            let bodies = recoil::motion::forward_kinematics(c, &clip.sample_frame(f as f32));
            forearms.iter().any(|b| {
                let t = bodies[b.index()];
                c.shapes[b.index()].lowest_point(t.position, t.rotation) < HAND_ON_FLOOR_M
            })
        });
        if hands_down {
            continue;
        }
        checked += 1;
        let (with, without) = (
            worst_tracking_errors(lib, clip, &limited),
            worst_tracking_errors(lib, clip, &unlimited),
        );
        for b in Body::ALL.iter().skip(1) {
            let i = b.index();
            assert!(
                with[i] <= without[i] + 1.0,
                "{} {}: worst error {:.1}° limited, {:.1}° unlimited",
                clip.name,
                b.name(),
                with[i],
                without[i]
            );
        }
    }
    assert!(checked >= 8, "{checked} clips checked");
}

#[test]
fn the_same_scenario_gives_bit_identical_tracks_also_on_two_threads() {
    let lib = library();
    let scenarios: Vec<Scenario> = (0..4).map(|i| random_scenario(lib, 11, i)).collect();
    let hashes: Vec<u64> = scenarios
        .iter()
        .map(|s| simulate(s).unwrap().track.bit_hash())
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let parallel: Vec<u64> = pool.install(|| {
        use rayon::prelude::*;
        scenarios
            .par_iter()
            .map(|s| simulate(s).unwrap().track.bit_hash())
            .collect()
    });
    assert_eq!(hashes, parallel);
    assert!(
        hashes.windows(2).all(|w| w[0] != w[1]),
        "different scenarios differ"
    );
}

#[test]
fn a_rewound_world_replays_bit_exactly() {
    let lib = library();
    let c = &lib.character;
    let idle = &lib.base(BaseKind::Idle).unwrap().clip;
    let mut world = World::new(c, &idle.sample(0.0), PhysicsConfig::default());
    world.make_dynamic(c, &idle.sample(0.0), &idle.body_velocities(c, 0.0));
    Controller::new(c, &ControllerConfig::ragdoll_like()).set_targets(
        &mut world,
        &idle.sample(0.0),
        None,
    );
    for _ in 0..30 {
        world.step();
    }
    let snapshot = world.snapshot();
    let run = |world: &mut World| {
        for _ in 0..60 {
            world.step();
        }
        world.body_transforms().map(|t| {
            (
                t.position.to_array().map(f32::to_bits),
                t.rotation.to_array().map(f32::to_bits),
            )
        })
    };
    let first = run(&mut world);
    world.restore(&snapshot);
    assert_eq!(run(&mut world), first);
}

#[test]
fn a_ball_pushes_the_character_along_its_flight() {
    // From straight ahead into the chest of the standing fight idle.
    let ball = Ball {
        launch_azimuth: 0.0,
        speed: 10.0,
        mass: 6.0,
        ..Ball::default()
    };
    let sim = simulate_ball(BaseKind::Idle, ball);
    let impact = sim.impact.expect("hits");
    assert_eq!(impact.body, Body::Chest);
    assert!(impact.impulse_ns > 10.0, "impulse {}", impact.impulse_ns);
    // The ball flies toward the character (against its heading): the centre of mass moves so.
    let frames = &sim.track.frames;
    let first = &frames[0];
    let heading =
        recoil::motion::HeadingFrame::from_root(first.pose.root_position, first.pose.rotations[0]);
    let before = heading.to_local_vector(first.center_of_mass_velocity).z;
    let after = heading.to_local_vector(frames[3].center_of_mass_velocity).z;
    assert!(
        after < before - 0.2,
        "COM velocity along the heading {before} → {after}"
    );
    assert!(
        !sim.health.nan && !sim.health.explosion && !sim.health.sunk,
        "{:?}",
        sim.health
    );
}

#[test]
fn a_40_m_per_s_ball_hits_without_exploding() {
    let ball = Ball {
        speed: 40.0,
        mass: 3.0,
        ..Ball::default()
    };
    let sim = simulate_ball(BaseKind::Walk, ball);
    assert!(sim.impact.is_some(), "CCD catches the fast ball");
    assert!(!sim.health.nan && !sim.health.explosion, "{:?}", sim.health);
}

#[test]
fn a_ball_that_falls_short_is_a_miss_not_an_error() {
    let ball = Ball {
        speed: 0.5,
        launch_distance: 20.0,
        ..Ball::default()
    };
    let sim = simulate_ball(BaseKind::Walk, ball);
    assert!(sim.impact.is_none());
    assert!(sim.track.frames.is_empty());
    assert!(sim.before.len() > 1, "the base motion played on");
}

#[test]
fn the_look_ahead_switches_before_contact() {
    let sim = simulate(&scenario(BaseKind::Walk, Ball::default())).unwrap();
    // The first frame is recorded one physics step after the switch: the ball has barely
    // touched; the hit itself comes in the frames after.
    let first = &sim.track.frames[0];
    let hit = sim
        .track
        .frames
        .iter()
        .skip(1)
        .take(3)
        .map(|f| f.contact_impulse)
        .fold(0.0, f32::max);
    assert!(
        first.contact_impulse < 0.25 * hit,
        "{} N·s at the switch, {hit} N·s after",
        first.contact_impulse
    );
}

#[test]
fn bad_scenarios_are_typed_errors_with_ranges() {
    let bad = |ball: Ball| simulate(&scenario(BaseKind::Walk, ball)).err();
    for (ball, field) in [
        (
            Ball {
                mass: -1.0,
                ..Ball::default()
            },
            "mass",
        ),
        (
            Ball {
                radius: 0.0,
                ..Ball::default()
            },
            "radius",
        ),
        (
            Ball {
                speed: 250.0,
                ..Ball::default()
            },
            "speed",
        ),
        (
            Ball {
                speed: f32::NAN,
                ..Ball::default()
            },
            "speed",
        ),
        (
            Ball {
                launch_height: f32::INFINITY,
                ..Ball::default()
            },
            "height",
        ),
    ] {
        let e = bad(ball).expect("rejected");
        assert!(e.to_string().contains(field), "{e}");
        assert!(matches!(
            e,
            ResponseError::Runtime(RuntimeError::Input(
                ScenarioError::OutOfRange { .. } | ScenarioError::NotFinite { .. }
            ))
        ));
    }
    let late = Scenario {
        phase: 99.0,
        ..scenario(BaseKind::Walk, Ball::default())
    };
    assert!(simulate(&late).unwrap_err().to_string().contains("phase"));
    assert!(matches!(
        Ball::parse("target=knee", Ball::default()),
        Err(ScenarioError::UnknownBody { .. })
    ));
    assert!(matches!(
        Ball::parse("spin=3", Ball::default()),
        Err(ScenarioError::UnknownParameter(_))
    ));
    assert!(matches!(
        Ball::parse("mass", Ball::default()),
        Err(ScenarioError::MissingValue(_))
    ));
    let parsed = Ball::parse(
        "mass=5,radius=0.11,speed=8,azimuth=30,height=1.3,target=head",
        Ball::default(),
    )
    .unwrap();
    assert_eq!(parsed.target, Body::Head);
}

#[test]
fn an_opponents_punch_lands_on_the_chest() {
    let punch = Scenario {
        base: BaseKind::Walk,
        phase: 0.2,
        impact: Impact::Opponent(Opponent::default()),
    };
    let sim = simulate(&punch).unwrap();
    let impact = sim.impact.expect("the punch lands");
    assert_eq!(impact.body, Body::Chest);
    assert!(impact.impulse_ns > 5.0, "impulse {}", impact.impulse_ns);
    // Around the punch's full extension (~1.1 s into the clip).
    assert!(
        (0.8..1.5).contains(&impact.time_s),
        "lands at {} s",
        impact.time_s
    );
    assert!(
        !sim.health.nan && !sim.health.explosion && !sim.health.sunk,
        "{:?}",
        sim.health
    );
    assert_eq!(
        simulate(&punch).unwrap().track.bit_hash(),
        sim.track.bit_hash()
    );
    let bad = Scenario {
        impact: Impact::Opponent(Opponent {
            depth: f32::NAN,
            ..Opponent::default()
        }),
        ..punch
    };
    assert!(simulate(&bad).is_err());
}

/// How deep a character playing motion presses a 5 kg ball resting on the floor when it comes
/// down on it, standing, its left ankle over the ball (1 cm a step for 20 steps), with the
/// contact filter `hooks`: the ball's press under the floor at its deepest, m.
fn press_on_a_resting_ball(hooks: &recoil::physics::ragdoll::RagdollHooks) -> f32 {
    use recoil::motion::forward_kinematics;
    use recoil::physics::impact::spawn_ball;
    use recoil::physics::ragdoll::{Owner, empty_state, insert_ground, insert_ragdoll, step_state};
    let lib = library();
    let c = &lib.character;
    let config = PhysicsConfig::default();
    let mut state = empty_state();
    insert_ground(&mut state, &config);
    let mut pose = lib.base_motions[0].clip.sample(0.0);
    let radius = 0.11;
    let ankle = forward_kinematics(c, &pose)[Body::FootL.index()].position;
    // The ankle starts 12 cm over the ball's top.
    pose.root_position.y += 2.0 * radius + 0.12 - ankle.y;
    let ragdoll = insert_ragdoll(&mut state, c, &pose, &config, 0);
    let ball = spawn_ball(
        &mut state,
        5.0,
        radius,
        glam::Vec3::new(ankle.x, radius, ankle.z),
        glam::Vec3::ZERO,
        Owner::Striker(0),
    );
    let params = config.integration_parameters();
    let mut pipeline = rapier3d::prelude::PhysicsPipeline::new();
    let mut deepest = 0.0f32;
    for _ in 0..20 {
        pose.root_position.y -= 0.01;
        ragdoll.set_kinematic_targets(&mut state, &forward_kinematics(c, &pose));
        step_state(&mut pipeline, &params, hooks, config.gravity, &mut state);
        let y = state.bodies[ball.body].translation().y;
        deepest = deepest.max(radius - y);
    }
    deepest
}

/// Pushed with infinite mass, a ball under a character playing motion went into the floor (4 cm
/// under a lying arm in crowd seed 13, then the arm was flung at 35 m/s); past
/// `max_ball_press` it is no longer pushed.
#[test]
fn a_character_playing_motion_does_not_press_a_ball_into_the_floor() {
    use recoil::physics::ragdoll::RagdollHooks;
    let limit = recoil::runtime::ReactorConfig::default().max_ball_press;
    let limited = press_on_a_resting_ball(&RagdollHooks {
        max_ball_press: limit,
    });
    let unlimited = press_on_a_resting_ball(&RagdollHooks {
        max_ball_press: f32::INFINITY,
    });
    println!("deepest press: {limited} m limited, {unlimited} m unlimited");
    assert!(
        unlimited > 3.0 * limit,
        "the test never pressed the ball: {unlimited} m"
    );
    assert!(limited < 2.0 * limit, "pressed {limited} m under the floor");
}

/// The walk's speed in the sign test below: slow enough that the ball is barely kicked.
const SLOW_MOTION: f32 = 0.05;

/// A quaternion and its negation are the same rotation; a character playing motion whose body
/// rotations come out in either sign from one step to the next must not spin in the solver
/// (here the walk in slow motion, [`SLOW_MOTION`]). Read as a whole extra turn per step, a
/// still lying trunk's surface moved at 25 m/s and shot the balls resting against it out at
/// 16–65 m/s (crowd seed 11).
#[test]
fn a_slow_character_playing_motion_does_not_fling_a_ball_whatever_the_sign_of_its_rotations() {
    use recoil::motion::forward_kinematics;
    use recoil::physics::impact::spawn_ball;
    use recoil::physics::ragdoll::{
        Owner, RagdollHooks, empty_state, insert_ground, insert_ragdoll, step_state,
    };
    let lib = library();
    let c = &lib.character;
    let walk = &lib.base_motions[0].clip;
    let config = PhysicsConfig::default();
    let mut state = empty_state();
    insert_ground(&mut state, &config);
    let pose = walk.sample(0.0);
    let ragdoll = insert_ragdoll(&mut state, c, &pose, &config, 0);
    let radius = 0.11;
    let ankle = forward_kinematics(c, &pose)[Body::FootL.index()].position;
    // A 5 kg ball rolls at 0.8 m/s into the left foot from 25 cm ahead of the ankle.
    let ball = spawn_ball(
        &mut state,
        5.0,
        radius,
        glam::Vec3::new(ankle.x, radius, ankle.z + 0.25),
        glam::Vec3::new(0.0, 0.0, -0.8),
        Owner::Striker(0),
    );
    let hooks = RagdollHooks {
        max_ball_press: recoil::runtime::ReactorConfig::default().max_ball_press,
    };
    let params = config.integration_parameters();
    let mut pipeline = rapier3d::prelude::PhysicsPipeline::new();
    let (mut fastest_ball, mut fastest_turn) = (0.0f32, 0.0f32);
    let mut touched = false;
    for step in 0..120 {
        let t = (step + 1) as f32 * params.dt * SLOW_MOTION;
        let mut targets = forward_kinematics(c, &walk.sample(t));
        if step % 2 == 1 {
            for t in &mut targets {
                t.rotation = -t.rotation;
            }
        }
        ragdoll.set_kinematic_targets(&mut state, &targets);
        step_state(&mut pipeline, &params, &hooks, config.gravity, &mut state);
        fastest_ball = fastest_ball.max(state.bodies[ball.body].linvel().length());
        for h in &ragdoll.bodies {
            fastest_turn = fastest_turn.max(state.bodies[*h].angvel().length());
        }
        touched |= state
            .narrow_phase
            .contact_pairs_with(ball.collider)
            .filter(|p| p.has_any_active_contact())
            .any(|p| {
                [p.collider1, p.collider2].iter().any(|h| {
                    matches!(
                        Owner::from_user_data(state.colliders[*h].user_data),
                        Owner::Ragdoll { .. }
                    )
                })
            });
    }
    println!("fastest ball {fastest_ball} m/s, fastest body turn {fastest_turn} rad/s");
    assert!(touched, "the ball never reached the foot");
    assert!(
        fastest_turn < 1.0,
        "a slowly moving body turned at {fastest_turn} rad/s"
    );
    assert!(fastest_ball < 1.5, "the ball left at {fastest_ball} m/s");
}

#[test]
fn the_tracking_torque_limits_keep_a_jumping_target_from_flinging_the_limb() {
    let lib = library();
    let c = &lib.character;
    let walk = &lib.base(BaseKind::Walk).unwrap().clip;
    let start = walk.sample(0.0);
    // The left hip's target jumps 70° at once (as a pinched or crossed leg's servo sees it).
    let mut target = start;
    let thigh = Body::ThighL.index();
    target.rotations[thigh] =
        glam::Quat::from_axis_angle(glam::Vec3::X, 70f32.to_radians()) * target.rotations[thigh];
    let fastest = |config: &ControllerConfig| {
        let mut world = World::new(c, &start, PhysicsConfig::default());
        world.make_dynamic(c, &start, &walk.body_velocities(c, 0.0));
        world.pin(Body::Pelvis);
        let controller = Controller::new(c, config);
        let mut fastest = 0.0f32;
        for _ in 0..240 {
            controller.set_targets(&mut world, &target, None);
            world.step();
            for v in world.body_velocities() {
                fastest = fastest.max(v.linear.length());
            }
        }
        fastest
    };
    let limited = ControllerConfig::tracking();
    let unlimited = tracking_without_torque_limit();
    let explosion = recoil::physics::simulate::EXPLOSION_SPEED;
    let (with, without) = (fastest(&limited), fastest(&unlimited));
    assert!(without > explosion, "unlimited: {without:.1} m/s");
    assert!(with < explosion, "limited: {with:.1} m/s");
}

#[test]
fn servos_set_their_own_torque_bounds_whatever_drove_the_joint_before() {
    let lib = library();
    let c = &lib.character;
    let pose = lib.base(BaseKind::Idle).unwrap().clip.sample(0.0);
    let mut world = World::new(c, &pose, PhysicsConfig::default());
    let bound = |world: &World, body: Body| {
        let handle = world.ragdoll.joints[body.index()].unwrap();
        let joint = world.state.impulse_joints.get(handle).unwrap();
        joint.data.motors.map(|m| m.max_force)
    };
    let tracking = ControllerConfig::tracking();
    Controller::new(c, &tracking).set_targets(&mut world, &pose, None);
    let arm = tracking.arms.max_torque.unwrap();
    let leg = tracking.legs.max_torque.unwrap();
    assert_eq!(bound(&world, Body::ForearmL)[3..], [arm; 3]);
    assert_eq!(bound(&world, Body::ShinR)[3..], [leg; 3]);
    // A repeat hit hands the joints to the unbounded pass-1 servos.
    Controller::new(c, &ControllerConfig::ragdoll_like()).set_targets(&mut world, &pose, None);
    assert_eq!(bound(&world, Body::ForearmL)[3..], [f32::MAX; 3]);
    assert_eq!(bound(&world, Body::ShinR)[3..], [f32::MAX; 3]);
}

/// The joint-local rotations of the first of `copies` ragdolls, side by side in one world
/// without gravity or ground, after their servos (the tracking preset) have followed the walk
/// for 0.5 s from its first frame; colors of `min_wide_joint_color` joints or more are solved
/// on rapier's SIMD rows.
fn tracked_in_a_world_of(copies: usize, min_wide_joint_color: usize) -> recoil::Pose {
    use recoil::physics::ragdoll::{
        RagdollHooks, empty_state, insert_ragdoll, pose_from_transforms, step_state,
    };
    let lib = library();
    let c = &lib.character;
    let walk = &lib.base(BaseKind::Walk).unwrap().clip;
    let physics = PhysicsConfig {
        gravity: glam::Vec3::ZERO,
        min_wide_joint_color,
        ..PhysicsConfig::default()
    };
    let params = physics.integration_parameters();
    let controller = Controller::new(c, &ControllerConfig::tracking());
    let mut state = empty_state();
    let start = walk.sample(0.0);
    let ragdolls: Vec<_> = (0..copies)
        .map(|k| {
            let mut pose = start;
            pose.root_position.x += 3.0 * k as f32;
            let r = insert_ragdoll(&mut state, c, &pose, &physics, k as u32);
            let transforms = r.transforms(&state);
            r.make_dynamic(&mut state, &transforms, &walk.body_velocities(c, 0.0));
            r
        })
        .collect();
    let mut pipeline = rapier3d::prelude::PhysicsPipeline::new();
    let hooks = RagdollHooks {
        max_ball_press: recoil::runtime::reactor::DEFAULT_MAX_BALL_PRESS,
    };
    for step in 0..(0.5 / params.dt).round() as usize {
        let t = (step + 1) as f32 * params.dt;
        let (target, next) = (walk.sample(t), walk.sample(t + params.dt));
        for r in &ragdolls {
            controller.drive(&mut state, r, &target, Some((&next, params.dt)));
        }
        step_state(&mut pipeline, &params, &hooks, physics.gravity, &mut state);
    }
    pose_from_transforms(&ragdolls[0].transforms(&state))
}

/// The vendored rapier solves the servos' angular motors four joints at a time (SIMD rows)
/// or one at a time (scalar rows), by the size of the joint colors
/// (`vendor/rapier3d/PATCHES.md`): a ragdoll alone on the scalar rows, alone on the SIMD
/// rows (partly filled lanes) and among a hundred on the SIMD rows must move alike.
#[test]
fn servos_move_a_ragdoll_alike_on_the_scalar_and_the_simd_rows() {
    let scalar = tracked_in_a_world_of(1, usize::MAX);
    let wide = PhysicsConfig::default().min_wide_joint_color;
    let alone = tracked_in_a_world_of(1, wide);
    let crowded = tracked_in_a_world_of(100, wide);
    let target = library().base(BaseKind::Walk).unwrap().clip.sample(0.5);
    for b in Body::ALL.iter().skip(1) {
        let i = b.index();
        for pose in [&alone, &crowded] {
            let apart = rotation_angle_between(scalar.rotations[i], pose.rotations[i]).to_degrees();
            assert!(apart < 0.5, "{b:?}: {apart:.3}° apart");
        }
        for pose in [&scalar, &alone, &crowded] {
            let error = rotation_angle_between(pose.rotations[i], target.rotations[i]).to_degrees();
            assert!(error < 15.0, "{b:?}: {error:.1}° off the walk");
        }
    }
}

/// A look-ahead's world gives its one ragdoll collision groups that let exactly the pairs
/// `self_collides` names touch (and every body the ground and the strikers), so rapier drops the
/// other pairs before the contact filter. A ragdoll thrown spinning onto the floor, folding onto
/// itself, moves bit for bit as with the contact filter alone.
#[test]
fn isolated_self_contacts_move_a_ragdoll_as_the_contact_filter_does() {
    use recoil::character::BODY_COUNT;
    use recoil::motion::{BodyVelocity, forward_kinematics};
    use recoil::physics::ragdoll::{
        Owner, RagdollHooks, empty_state, insert_ground, insert_ragdoll, self_collides, step_state,
    };
    let lib = library();
    let c = &lib.character;
    let config = PhysicsConfig::default();
    let run = |isolate: bool| {
        let mut state = empty_state();
        insert_ground(&mut state, &config);
        let pose = lib.base_motions[0].clip.sample(0.0);
        let ragdoll = insert_ragdoll(&mut state, c, &pose, &config, 0);
        let spin = BodyVelocity {
            linear: glam::Vec3::new(1.5, 1.0, -0.5),
            angular: glam::Vec3::new(4.0, 6.0, 2.0),
        };
        ragdoll.make_dynamic(
            &mut state,
            &forward_kinematics(c, &pose),
            &[spin; BODY_COUNT],
        );
        if isolate {
            ragdoll.isolate_self_contacts(&mut state);
            let groups = |x: Body| state.colliders[ragdoll.colliders[x.index()]].collision_groups();
            for a in Body::ALL {
                for b in Body::ALL.into_iter().filter(|&b| b != a) {
                    assert_eq!(
                        groups(a).test(groups(b)),
                        self_collides(a, b),
                        "{a:?} {b:?}"
                    );
                }
            }
        }
        let hooks = RagdollHooks {
            max_ball_press: f32::INFINITY,
        };
        let params = config.integration_parameters();
        let mut pipeline = rapier3d::prelude::PhysicsPipeline::new();
        let mut self_contacts = 0;
        for _ in 0..120 {
            step_state(&mut pipeline, &params, &hooks, config.gravity, &mut state);
            self_contacts += state
                .narrow_phase
                .contact_pairs()
                .filter(|p| {
                    let owner = |h: rapier3d::prelude::ColliderHandle| {
                        Owner::from_user_data(state.colliders[h].user_data)
                    };
                    p.has_any_active_contact()
                        && matches!(owner(p.collider1), Owner::Ragdoll { .. })
                        && matches!(owner(p.collider2), Owner::Ragdoll { .. })
                })
                .count();
        }
        let bits: Vec<u32> = ragdoll
            .transforms(&state)
            .iter()
            .flat_map(|t| {
                t.position
                    .to_array()
                    .into_iter()
                    .chain(t.rotation.to_array())
            })
            .map(f32::to_bits)
            .collect();
        (bits, self_contacts)
    };
    let (filtered, isolated) = (run(false), run(true));
    assert!(filtered.1 > 0, "the ragdoll touched itself");
    assert_eq!(filtered, isolated);
}
