//! The runtime: actors on one stage react to hits and get back to their base motion; repeat
//! hits, get-ups, opponents; determinism (reruns, snapshots, thread counts); bad input.

use glam::Vec3;
use recoil::library::BaseKind;
use recoil::physics::{Ball, Opponent};
use recoil::runtime::{
    ActorId, ActorSpec, ActorState, DefaultSelector, DeferConfig, EventKind, Reactor,
    ReactorConfig, RuntimeError, Stage, Throw,
};
use recoil::{Body, Library};
use std::sync::{Arc, OnceLock};

fn reactor() -> Arc<Reactor> {
    static R: OnceLock<Arc<Reactor>> = OnceLock::new();
    R.get_or_init(|| {
        Arc::new(
            Reactor::with_default_model(Library::embedded().expect("library")).expect("reactor"),
        )
    })
    .clone()
}

/// The shipped reactor with one setting changed ([`recoil::runtime::ReactorConfig::with_setting`]).
fn reactor_with(key: &str, value: &str) -> Arc<Reactor> {
    let settings = reactor().config.with_setting(key, value).unwrap();
    let selector = Box::new(recoil::runtime::DefaultSelector::new(1).unwrap());
    Arc::new(Reactor::new(reactor().library.clone(), selector, settings).unwrap())
}

const FRAME: f32 = 1.0 / 60.0;

/// The events of one actor over `seconds` of 60 Hz frames, and the largest distance any body
/// moved between two frames (m).
fn run(stage: &mut Stage, actor: ActorId, seconds: f32) -> (Vec<EventKind>, f32) {
    let mut events = Vec::new();
    let mut jump = 0.0f32;
    let mut last = *stage.actor(actor).expect("actor").bodies();
    for _ in 0..(seconds / FRAME).round() as usize {
        stage.step(FRAME).expect("step");
        events.extend(
            stage
                .events()
                .iter()
                .filter(|e| e.actor == actor)
                .map(|e| e.kind),
        );
        let now = *stage.actor(actor).expect("actor").bodies();
        for (a, b) in last.iter().zip(&now) {
            jump = jump.max(a.position.distance(b.position));
        }
        last = now;
    }
    (events, jump)
}

fn position(events: &[EventKind], wanted: impl Fn(&EventKind) -> bool) -> Option<usize> {
    events.iter().position(wanted)
}

/// Largest distance a body may move between two 60 Hz frames without a teleport, m (the
/// fastest reactions move a body ≈ 6 m/s: 10 cm a frame).
const MAX_FRAME_JUMP_M: f32 = 0.25;

#[test]
fn a_hit_walker_reacts_through_every_stage_and_walks_on() {
    let mut stage = Stage::new(reactor());
    let a = stage.add_actor(&ActorSpec::default()).unwrap();
    stage.throw_at(a, &Ball::default()).unwrap();
    let (events, jump) = run(&mut stage, a, 6.0);
    let order = [
        position(&events, |e| {
            matches!(e, EventKind::Contact { rehit: false, .. })
        }),
        position(&events, |e| matches!(e, EventKind::Decided { .. })),
        position(&events, |e| matches!(e, EventKind::BlendStarted)),
        position(&events, |e| matches!(e, EventKind::ClipStarted)),
        position(&events, |e| matches!(e, EventKind::Recovering { .. })),
        position(&events, |e| matches!(e, EventKind::BackToBase)),
    ];
    assert!(order.iter().all(Option::is_some), "{events:?}");
    assert!(order.windows(2).all(|w| w[0] < w[1]), "{events:?}");
    assert_eq!(stage.actor(a).unwrap().state(), ActorState::Mocap);
    assert!(
        jump < MAX_FRAME_JUMP_M,
        "a body jumped {jump} m in one frame"
    );
    let decision = stage.actor(a).unwrap().decision().expect("decided");
    assert!(
        decision.fs >= 6.0 - 1e-3,
        "fs {} before the decision",
        decision.fs
    );
    assert!(decision.timings.total > 0.0);
}

/// A stage with one walker and a 20 kg ball thrown at it from behind (it falls on its face).
fn felled_from_behind(reactor: Arc<Reactor>) -> (Stage, ActorId) {
    let mut stage = Stage::new(reactor);
    let a = stage
        .add_actor(&ActorSpec {
            phase: 0.3,
            ..ActorSpec::default()
        })
        .unwrap();
    let ball = Ball {
        mass: 20.0,
        speed: 9.0,
        launch_azimuth: 180.0,
        ..Ball::default()
    };
    stage.throw_at(a, &ball).unwrap();
    (stage, a)
}

#[test]
fn a_heavy_hit_from_behind_falls_gets_up_and_walks_on() {
    let (mut stage, a) = felled_from_behind(reactor());
    let (events, jump) = run(&mut stage, a, 10.0);
    let getup = position(&events, |e| {
        matches!(e, EventKind::Recovering { getup: true })
    });
    let started = position(&events, |e| matches!(e, EventKind::GetUpStarted));
    let up = position(&events, |e| matches!(e, EventKind::GotUp));
    let back = position(&events, |e| matches!(e, EventKind::BackToBase));
    assert!(getup < started && started < up && up < back, "{events:?}");
    assert!(getup.is_some());
    assert_eq!(stage.stats().got_up, 1);
    assert!(
        jump < MAX_FRAME_JUMP_M,
        "a body jumped {jump} m in one frame"
    );
    // Standing and walking again: the pelvis is up and moving.
    let p0 = stage.actor(a).unwrap().pose().root_position;
    run(&mut stage, a, 0.5);
    let p1 = stage.actor(a).unwrap().pose().root_position;
    assert!(p1.y > 0.8, "pelvis at {} m", p1.y);
    assert!(
        p0.distance(p1) > 0.3,
        "not walking: {} m in 0.5 s",
        p0.distance(p1)
    );
}

#[test]
fn a_repeat_hit_restarts_the_reaction_from_the_current_motion() {
    let mut stage = Stage::new(reactor());
    let a = stage.add_actor(&ActorSpec::default()).unwrap();
    stage.throw_at(a, &Ball::default()).unwrap();
    let (first, _) = run(&mut stage, a, 0.8);
    assert!(position(&first, |e| matches!(e, EventKind::Decided { .. })).is_some());
    // Mid-reaction (the clip plays kinematically, so the throw can aim at where it goes).
    while stage.actor(a).unwrap().state() != ActorState::Clip {
        stage.step(FRAME).unwrap();
        assert!(stage.time() < 3.0, "the clip never started");
    }
    let side = Ball {
        launch_azimuth: 90.0,
        launch_distance: 2.5,
        mass: 6.0,
        ..Ball::default()
    };
    stage.throw_at(a, &side).unwrap();
    // Long enough for a fall, a get-up and the walk again.
    let (events, jump) = run(&mut stage, a, 8.0);
    assert!(
        position(&events, |e| matches!(
            e,
            EventKind::Contact { rehit: true, .. }
        ))
        .is_some(),
        "{events:?}"
    );
    assert!(stage.stats().rehits >= 1);
    assert!(stage.stats().decisions >= 2);
    assert!(position(&events, |e| matches!(e, EventKind::BackToBase)).is_some());
    assert!(
        jump < MAX_FRAME_JUMP_M,
        "a body jumped {jump} m in one frame"
    );
}

/// A stage with one idler at the origin.
fn idle_stage() -> (Stage, ActorId) {
    let mut stage = Stage::new(reactor());
    let a = stage
        .add_actor(&ActorSpec {
            base: BaseKind::Idle,
            ..ActorSpec::default()
        })
        .unwrap();
    (stage, a)
}

#[test]
fn an_opponents_punch_hits_and_the_opponent_idles_after() {
    let (mut stage, a) = idle_stage();
    let o = stage.add_opponent(a, &Opponent::default()).unwrap();
    assert!(stage.actor(o).unwrap().is_striker());
    let mut target_events = Vec::new();
    let mut opponent_hit = false;
    for _ in 0..(8.0 / FRAME) as usize {
        stage.step(FRAME).unwrap();
        for e in stage.events() {
            if e.actor == a {
                target_events.push(e.kind);
            } else if matches!(e.kind, EventKind::Contact { .. }) {
                opponent_hit = true;
            }
        }
    }
    let contact = target_events
        .iter()
        .find_map(|e| match e {
            EventKind::Contact { body, .. } => Some(*body),
            _ => None,
        })
        .expect("the punch lands");
    assert!(
        matches!(
            contact,
            Body::Chest
                | Body::Stomach
                | Body::Head
                | Body::UpperArmL
                | Body::UpperArmR
                | Body::ForearmL
                | Body::ForearmR
        ),
        "{contact:?}"
    );
    assert!(!opponent_hit, "the opponent reacted to its own punch");
    assert!(!stage.actor(o).unwrap().is_striker());
    assert!(position(&target_events, |e| matches!(e, EventKind::BackToBase)).is_some());
}

/// A small busy stage: three actors, balls and a push at fixed frames.
fn busy_stage() -> (Stage, Vec<ActorId>) {
    busy_stage_on(reactor())
}

/// [`busy_stage`] on `reactor`.
fn busy_stage_on(reactor: Arc<Reactor>) -> (Stage, Vec<ActorId>) {
    let mut stage = Stage::new(reactor);
    let ids: Vec<ActorId> = (0..3)
        .map(|k| {
            stage
                .add_actor(&ActorSpec {
                    base: if k == 1 {
                        BaseKind::Idle
                    } else {
                        BaseKind::Walk
                    },
                    position: Vec3::new(k as f32 * 3.0, 0.0, 0.0),
                    heading: k as f32,
                    phase: 0.2 * k as f32,
                })
                .unwrap()
        })
        .collect();
    (stage, ids)
}

fn busy_frame(stage: &mut Stage, ids: &[ActorId], frame: usize) -> u64 {
    match frame {
        5 => drop(stage.throw_at(ids[0], &Ball::default()).unwrap()),
        12 => drop(stage.throw_at(ids[1], &Ball::default()).unwrap()),
        20 => stage
            .push(
                ids[2],
                Body::Chest,
                stage.actor(ids[2]).unwrap().bodies()[2].position,
                Vec3::new(30.0, 0.0, 0.0),
            )
            .unwrap(),
        40 => drop(
            stage
                .throw_at(
                    ids[0],
                    &Ball {
                        launch_azimuth: 120.0,
                        ..Ball::default()
                    },
                )
                .unwrap(),
        ),
        _ => {}
    }
    stage.step(FRAME).unwrap();
    stage.pose_hash()
}

/// On the scalar joint rows, joint limits handed to the solver only near their bounds give the
/// same bits as every limit solved every step (the default) — through hard hits and falls,
/// where limbs reach their bounds: the limits left out could only push nothing.
#[test]
fn limits_solved_only_near_their_bounds_change_nothing_on_the_scalar_rows() {
    let scalar_reactor = |limit_margin: Option<f32>| {
        let mut config = ReactorConfig::default();
        for physics in [&mut config.physics, &mut config.foresight_physics] {
            physics.min_wide_joint_color = usize::MAX;
            physics.limit_margin = limit_margin;
        }
        let library = Library::embedded().unwrap();
        let selector = Box::new(DefaultSelector::new(1).unwrap());
        Arc::new(Reactor::new(library, selector, config).unwrap())
    };
    let every = scalar_reactor(None);
    let near = scalar_reactor(Some(recoil::physics::ragdoll::DEFAULT_LIMIT_MARGIN));
    let run = |reactor: Arc<Reactor>| {
        let (mut stage, ids) = busy_stage_on(reactor);
        let mut hashes = Vec::new();
        for f in 0..240 {
            if f % 40 == 3 {
                for (k, &id) in ids.iter().enumerate() {
                    let ball = Ball {
                        mass: 12.0,
                        speed: 11.0,
                        launch_azimuth: ((f * 7 + k * 120) % 360) as f32 - 180.0,
                        ..Ball::default()
                    };
                    stage.throw_at(id, &ball).unwrap();
                }
            }
            stage.step(FRAME).unwrap();
            hashes.push(stage.pose_hash());
        }
        (hashes, *stage.stats())
    };
    let (near, stats) = run(near);
    let (all, _) = run(every);
    for (f, (a, b)) in near.iter().zip(&all).enumerate() {
        assert_eq!(a, b, "frame {f}");
    }
    assert!(
        stats.hits >= 9 && stats.got_up + stats.decisions >= 6,
        "{stats:?}"
    );
}

#[test]
fn the_same_inputs_give_the_same_bits_and_a_snapshot_replays_them() {
    let (mut a, ids) = busy_stage();
    let (mut b, _) = busy_stage();
    let mut snapshot = None;
    let mut after = Vec::new();
    for f in 0..120 {
        let ha = busy_frame(&mut a, &ids, f);
        assert_eq!(ha, busy_frame(&mut b, &ids, f), "frame {f}");
        if f == 30 {
            snapshot = Some(a.snapshot());
        }
        if f > 30 {
            after.push(ha);
        }
    }
    let snapshot = snapshot.unwrap();
    let mut replay = snapshot.snapshot();
    for (k, f) in (31..120).enumerate() {
        assert_eq!(
            busy_frame(&mut replay, &ids, f),
            after[k],
            "replayed frame {f}"
        );
    }
    // Rewound in place (the stage keeps its own physics pipeline): the same bits again.
    a.restore(&snapshot);
    for (k, f) in (31..120).enumerate() {
        assert_eq!(busy_frame(&mut a, &ids, f), after[k], "restored frame {f}");
    }
    let stats = a.stats();
    assert!(stats.hits >= 3 && stats.decisions >= 2, "{stats:?}");
}

#[test]
fn thread_counts_do_not_change_the_bits() {
    let hash_with = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let (mut s, ids) = busy_stage();
            // Two hits in the same frame: their look-aheads and decisions run side by side.
            s.throw_at(ids[1], &Ball::default()).unwrap();
            (0..90).fold(0u64, |h, f| h.rotate_left(5) ^ busy_frame(&mut s, &ids, f))
        })
    };
    assert_eq!(hash_with(1), hash_with(2));
}

/// A crowd with dozens of simulated ragdolls at once: rapier's SIMD rows
/// (`vendor/rapier3d/PATCHES.md`) then pack joints of many ragdolls into each four-joint chunk
/// and colours of 64 joints and more, which the three-actor stages above never build. Dozens
/// of look-aheads run at once too, ahead of their pace on an idle core or not.
#[test]
fn a_crowd_on_the_simd_servo_rows_gives_the_same_bits_on_one_and_two_threads() {
    use recoil::training::crowd::{CrowdConfig, crowd};
    let config = CrowdConfig {
        actors: 60,
        seconds: 1.5,
        seed: 5,
        hit_rate: 4.0,
        ..CrowdConfig::default()
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| crowd(reactor(), &config, &|| {})).unwrap()
    };
    let (one, two) = (run(1), run(2));
    assert_eq!(one.pose_hash, two.pose_hash);
    // Look-aheads kept to their pace (no work ahead on the idle core): the same bits again.
    let paced_only = {
        let r = reactor_with("foresight_work_ahead", "false");
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        pool.install(|| crowd(r, &config, &|| {})).unwrap()
    };
    assert_eq!(paced_only.pose_hash, two.pose_hash);
    // Most of the crowd reacting for most of the run (some 30 simulated ragdolls at once).
    assert!(
        one.reacting_share > 0.6,
        "reacting share {}",
        one.reacting_share
    );
    assert!(
        one.stats.decisions >= 30,
        "{} decisions",
        one.stats.decisions
    );
    assert_eq!((one.nan, one.explosions), (0, 0));
}

#[test]
fn bad_input_is_a_typed_error_and_leaves_the_stage_untouched() {
    let (mut stage, ids) = busy_stage();
    for f in 0..10 {
        busy_frame(&mut stage, &ids, f);
    }
    let (hash, time, actors) = (stage.pose_hash(), stage.time(), stage.actors().len());
    for dt in [f32::NAN, f32::INFINITY, -1.0, 0.0, 1e9] {
        assert!(
            matches!(stage.step(dt), Err(RuntimeError::Input(_))),
            "dt {dt}"
        );
    }
    let ok = Throw {
        position: Vec3::new(0.0, 1.0, 4.0),
        velocity: Vec3::new(0.0, 0.0, -8.0),
        mass: 5.0,
        radius: 0.11,
    };
    let bad = [
        Throw {
            position: Vec3::NAN,
            ..ok
        },
        Throw {
            position: Vec3::splat(1e9),
            ..ok
        },
        Throw {
            velocity: Vec3::new(f32::INFINITY, 0.0, 0.0),
            ..ok
        },
        Throw {
            velocity: Vec3::new(1e5, 0.0, 0.0),
            ..ok
        },
        Throw { mass: 0.0, ..ok },
        Throw {
            mass: f32::NAN,
            ..ok
        },
        Throw { mass: 1e6, ..ok },
        Throw { radius: -1.0, ..ok },
    ];
    for t in bad {
        assert!(
            matches!(stage.throw(&t), Err(RuntimeError::Input(_))),
            "{t:?}"
        );
    }
    let p = Vec3::new(0.0, 1.0, 0.0);
    for (point, impulse) in [
        (Vec3::NAN, Vec3::X),
        (p, Vec3::NAN),
        (p, Vec3::new(1e7, 0.0, 0.0)),
    ] {
        assert!(matches!(
            stage.push(ids[0], Body::Chest, point, impulse),
            Err(RuntimeError::Input(_))
        ));
    }
    assert!(
        stage
            .throw_at(
                ids[0],
                &Ball {
                    speed: f32::NAN,
                    ..Ball::default()
                }
            )
            .is_err()
    );
    let ghost = ActorId(9999);
    assert_eq!(
        stage.actor(ghost).err(),
        Some(RuntimeError::UnknownActor(9999))
    );
    assert!(matches!(
        stage.push(ghost, Body::Chest, p, Vec3::X),
        Err(RuntimeError::UnknownActor(_))
    ));
    assert!(matches!(
        stage.remove_actor(ghost),
        Err(RuntimeError::UnknownActor(_))
    ));
    assert!(matches!(
        stage.throw_at(ghost, &Ball::default()),
        Err(RuntimeError::UnknownActor(_))
    ));
    assert!(matches!(
        stage.add_opponent(ghost, &Opponent::default()),
        Err(RuntimeError::UnknownActor(_))
    ));
    for spec in [
        ActorSpec {
            position: Vec3::NAN,
            ..ActorSpec::default()
        },
        ActorSpec {
            heading: f32::INFINITY,
            ..ActorSpec::default()
        },
        ActorSpec {
            phase: -1.0,
            ..ActorSpec::default()
        },
        ActorSpec {
            phase: 1e4,
            ..ActorSpec::default()
        },
    ] {
        assert!(
            matches!(stage.add_actor(&spec), Err(RuntimeError::Input(_))),
            "{spec:?}"
        );
    }
    assert_eq!(
        (stage.pose_hash(), stage.time(), stage.actors().len()),
        (hash, time, actors)
    );
}

#[test]
fn a_long_frame_is_split_and_capped_and_the_cap_is_reported() {
    let (mut stage, _) = busy_stage();
    let dt = stage.physics_dt();
    let report = stage.step(1.0).unwrap();
    let max = stage.reactor().config.max_substeps;
    assert_eq!(report.substeps, max);
    // What was stepped and what was dropped make up the frame, to within the step carried on.
    let accounted = report.dropped_s + (max as f64) * dt as f64;
    assert!(
        accounted <= 1.0 && accounted > 1.0 - dt as f64,
        "{report:?}"
    );
    // An uneven frame carries its remainder: 2.5 steps, then 1.5 + the carried half.
    let (mut stage, _) = busy_stage();
    let a = stage.step(2.5 * dt).unwrap().substeps;
    let b = stage.step(1.5 * dt).unwrap().substeps;
    assert_eq!((a, b), (2, 2));
}

#[test]
fn removing_an_actor_mid_reaction_is_fine() {
    let (mut stage, ids) = busy_stage();
    let mut f = 0;
    while !stage.actor(ids[0]).unwrap().is_dynamic() {
        busy_frame(&mut stage, &ids, f);
        f += 1;
        assert!(f < 120, "the ball never hit");
    }
    stage.remove_actor(ids[0]).unwrap();
    for _ in 0..60 {
        stage.step(FRAME).unwrap();
    }
    assert_eq!(stage.actors().len(), 2);
    assert!(stage.actor(ids[0]).is_err());
}

#[test]
fn a_ball_that_never_arrives_is_removed_after_its_lifetime() {
    let mut stage = Stage::new(reactor());
    stage
        .throw(&Throw {
            position: Vec3::new(50.0, 1.0, 50.0),
            velocity: Vec3::new(0.0, 3.0, 0.0),
            mass: 5.0,
            radius: 0.11,
        })
        .unwrap();
    let lifetime = stage.reactor().config.ball_lifetime_s;
    for _ in 0..((lifetime + 0.2) / FRAME) as usize {
        stage.step(FRAME).unwrap();
    }
    assert_eq!(stage.balls().count(), 0);
    assert_eq!(stage.stats().balls_removed, 1);
}

#[test]
fn ten_thousand_actors_are_refused_not_an_out_of_memory_crash() {
    let mut stage = Stage::new(reactor());
    let max = stage.reactor().config.max_actors;
    let mut refused = None;
    for k in 0..10_000 {
        let spec = ActorSpec {
            position: Vec3::new((k % 100) as f32 * 2.0, 0.0, (k / 100) as f32 * 2.0),
            ..ActorSpec::default()
        };
        if let Err(e) = stage.add_actor(&spec) {
            refused = Some((k, e));
            break;
        }
    }
    assert_eq!(refused, Some((max, RuntimeError::TooManyActors(max))));
    stage.step(FRAME).unwrap();
}

#[test]
fn a_ball_that_misses_leaves_the_base_motion_bit_identical() {
    let spec = ActorSpec::default();
    let mut quiet = Stage::new(reactor());
    let a = quiet.add_actor(&spec).unwrap();
    let mut thrown = Stage::new(reactor());
    let b = thrown.add_actor(&spec).unwrap();
    // Past the walker: 1.5 m to its side, along its path.
    thrown
        .throw(&Throw {
            position: Vec3::new(1.5, 1.2, -3.0),
            velocity: Vec3::new(0.0, 1.0, 8.0),
            mass: 5.0,
            radius: 0.11,
        })
        .unwrap();
    for _ in 0..(2.0 / FRAME) as usize {
        quiet.step(FRAME).unwrap();
        thrown.step(FRAME).unwrap();
        assert_eq!(
            quiet.actor(a).unwrap().pose(),
            thrown.actor(b).unwrap().pose()
        );
    }
    assert_eq!(thrown.stats().hits, 0);
    assert_eq!(thrown.actor(b).unwrap().state(), ActorState::Mocap);
}

#[test]
fn the_stage_times_its_live_physics_and_its_look_aheads_apart() {
    let mut stage = Stage::new(reactor());
    let a = stage.add_actor(&ActorSpec::default()).unwrap();
    for _ in 0..10 {
        stage.step(FRAME).unwrap();
    }
    let walking = *stage.timings();
    assert!(walking.live_physics_s > 0.0);
    assert_eq!(walking.foresight_s, 0.0, "no hit, no look-ahead world");
    stage.throw_at(a, &Ball::default()).unwrap();
    while stage.stats().decisions == 0 {
        stage.step(FRAME).unwrap();
        assert!(stage.time() < 3.0, "the ball never hit");
    }
    let hit = *stage.timings();
    assert!(hit.foresight_s > 0.0, "the hit's look-ahead world is timed");
    assert!(hit.live_physics_s > walking.live_physics_s);
}

#[test]
fn a_punch_lands_whenever_it_is_thrown_even_across_the_idle_loop_point() {
    // The opponent is placed from where the target will be: its playback run on through the
    // base motion's loop point (an idle loop is 1.5 s: a punch thrown after 0.5 s meets the
    // target after its loop).
    for wait_s in [0.5, 1.0, 1.5] {
        let (mut stage, a) = idle_stage();
        for _ in 0..(wait_s / FRAME) as usize {
            stage.step(FRAME).unwrap();
        }
        stage.add_opponent(a, &Opponent::default()).unwrap();
        let mut landed = false;
        for _ in 0..(3.0 / FRAME) as usize {
            stage.step(FRAME).unwrap();
            landed |= stage
                .events()
                .iter()
                .any(|e| e.actor == a && matches!(e.kind, EventKind::Contact { .. }));
        }
        assert!(landed, "a punch thrown after {wait_s} s lands");
    }
}

#[test]
fn a_blend_between_bodies_lying_face_up_and_face_down_rolls_instead_of_standing_on_its_head() {
    use glam::{Mat3, Quat};
    use recoil::Pose;
    use recoil::response::align::GroundTransform;
    use recoil::response::blend::eased;
    use recoil::runtime::actor::{anchor, blend_placement};
    let lying = |p: &Pose| p.root_position.y < 0.45;
    // On its back, head toward +x (pelvis y → +x, front z → +y).
    let mut face_up = Pose::identity(Vec3::new(2.0, 0.15, 1.0));
    face_up.rotations[0] = Quat::from_mat3(&Mat3::from_cols(Vec3::Z, Vec3::X, Vec3::Y));
    // A clip frame on its face, head toward +z (pelvis y → +z, front z → −y).
    let mut face_down = Pose::identity(Vec3::new(0.0, 0.15, 0.0));
    face_down.rotations[0] = Quat::from_mat3(&Mat3::from_cols(Vec3::X, Vec3::Z, -Vec3::Y));
    // How far the pelvis' head axis tips out of the floor's plane over the blend.
    let tip = |place: GroundTransform| {
        let to = place.apply(&face_down);
        (0..=20)
            .map(|k| {
                (eased(&face_up, &to, k as f32 / 20.0).rotations[0] * Vec3::Y)
                    .y
                    .abs()
            })
            .fold(0.0f32, f32::max)
    };
    let by_head = tip(blend_placement(&face_up, &face_down, lying));
    assert!(by_head < 1e-3, "the head axis tips {by_head}");
    // The facing anchor turns the clip end for end: half-way the body stands on its head.
    let by_facing = tip(GroundTransform::between(
        anchor(&face_up),
        anchor(&face_down),
    ));
    assert!(by_facing > 0.9, "the facing anchor tips only {by_facing}");
    // Standing poses keep the facing anchor.
    let (mut a, mut b) = (face_up, face_down);
    a.root_position.y = 1.0;
    b.root_position.y = 1.0;
    assert_eq!(
        blend_placement(&a, &b, lying),
        GroundTransform::between(anchor(&a), anchor(&b))
    );
}

#[test]
fn settings_outside_their_ranges_are_typed_errors_naming_the_setting() {
    use recoil::physics::ScenarioError;
    let library = reactor().library.clone();
    let build = |config: ReactorConfig| {
        Reactor::new(
            library.clone(),
            Box::new(DefaultSelector::new(1).unwrap()),
            config,
        )
        .map(|_| ())
    };
    let field = |e: &ScenarioError| match e {
        ScenarioError::NotFinite { field, .. } | ScenarioError::OutOfRange { field, .. } => *field,
        other => panic!("not a range error: {other}"),
    };
    let d = ReactorConfig::default;
    let mut cases: Vec<(ReactorConfig, &str, &str)> = Vec::new();
    let mut c = d();
    c.physics.rate_hz = 0.0;
    cases.push((c, "physics", "rate_hz"));
    let mut c = d();
    c.foresight_physics.solver_iterations = 0;
    cases.push((c, "foresight_physics", "solver_iterations"));
    let mut c = d();
    c.physics.gravity.y = f32::NEG_INFINITY;
    cases.push((c, "physics", "gravity"));
    let mut c = d();
    c.pass1_gains.arms.kp = f32::NAN;
    cases.push((c, "pass1_gains", "kp"));
    let mut c = d();
    c.lookahead_gains.max_target_angle = 4.0;
    cases.push((c, "lookahead_gains", "max_target_angle"));
    let mut c = d();
    c.search.grid_step = 0;
    cases.push((c, "search", "grid_step"));
    let mut c = d();
    c.foot_lock.as_mut().unwrap().release_s = -1.0;
    cases.push((c, "foot_lock", "release_s"));
    let mut c = d();
    c.features.slices_s = vec![0.0, 0.1, 0.5];
    cases.push((c, "features", "slices_s"));
    let mut c = d();
    c.decision_s = f32::NAN;
    cases.push((c, "reactor", "decision_s"));
    let mut c = d();
    c.search_span_s = 1e9;
    cases.push((c, "reactor", "search_span_s"));
    let mut c = d();
    c.max_substeps = 0;
    cases.push((c, "reactor", "max_substeps"));
    let mut c = d();
    c.ball_lifetime_s = f32::INFINITY;
    cases.push((c, "reactor", "ball_lifetime_s"));
    let mut c = d();
    c.max_ball_press = f32::NAN;
    cases.push((c, "reactor", "max_ball_press"));
    let mut c = d();
    c.widen.as_mut().unwrap().above_error = -1.0;
    cases.push((c, "reactor", "widen.above_error"));
    let mut c = d();
    c.widen.as_mut().unwrap().refined_entries = 0;
    cases.push((c, "reactor", "widen.refined_entries"));
    let mut c = d();
    c.defer.as_mut().unwrap().above_error = f32::NAN;
    cases.push((c, "reactor", "defer.above_error"));
    let mut c = d();
    c.defer.as_mut().unwrap().max_deferrals = 5000;
    cases.push((c, "reactor", "defer.max_deferrals"));
    for (config, want_section, want_field) in cases {
        match build(config) {
            Err(RuntimeError::Config { section, setting }) => {
                assert_eq!((section, field(&setting)), (want_section, want_field));
                let error = RuntimeError::Config { section, setting };
                let text = error.to_string();
                assert!(text.contains(want_field), "{text}");
                // An error-chain printer (the CLI's one line) adds nothing said already.
                let mut chain = text.clone();
                let mut source = std::error::Error::source(&error);
                while let Some(e) = source {
                    chain += &format!(": {e}");
                    source = e.source();
                }
                assert_eq!(chain, text);
            }
            other => panic!("{want_section}.{want_field}: {other:?}"),
        }
    }
    let mut c = d();
    c.window.frame_weights[0] = f32::NAN;
    assert!(matches!(build(c), Err(RuntimeError::Align(_))));
    assert!(build(d()).is_ok());
}

#[test]
fn a_push_between_steps_is_reported_by_the_next_step_once() {
    let (mut stage, ids) = busy_stage();
    stage.step(FRAME).unwrap();
    let point = stage.actor(ids[2]).unwrap().bodies()[2].position;
    stage
        .push(ids[2], Body::Chest, point, Vec3::new(30.0, 0.0, 0.0))
        .unwrap();
    let contacts = |stage: &Stage| {
        stage
            .events()
            .iter()
            .filter(|e| e.actor == ids[2] && matches!(e.kind, EventKind::Contact { .. }))
            .count()
    };
    stage.step(FRAME).unwrap();
    assert_eq!(contacts(&stage), 1);
    stage.step(FRAME).unwrap();
    assert_eq!(contacts(&stage), 0);
}

/// Pushes `body` of actor `a` at its origin with `impulse` (N·s), steps one frame, and returns
/// the largest distance any body moved over that frame, m.
fn push_and_step(stage: &mut Stage, a: ActorId, body: Body, impulse: Vec3) -> f32 {
    let before = *stage.actor(a).unwrap().bodies();
    let point = before[body.index()].position;
    stage.push(a, body, point, impulse).unwrap();
    stage.step(FRAME).unwrap();
    let after = *stage.actor(a).unwrap().bodies();
    before
        .iter()
        .zip(&after)
        .map(|(p, q)| p.position.distance(q.position))
        .fold(0.0f32, f32::max)
}

#[test]
fn a_hit_during_the_blend_moves_on_from_what_is_shown() {
    let mut stage = Stage::new(reactor());
    let a = stage.add_actor(&ActorSpec::default()).unwrap();
    stage.throw_at(a, &Ball::default()).unwrap();
    let mut blending = 0;
    while blending < 6 {
        stage.step(FRAME).unwrap();
        blending += usize::from(stage.actor(a).unwrap().state() == ActorState::Blend);
        assert!(stage.time() < 3.0, "the blend never ran");
    }
    let jump = push_and_step(&mut stage, a, Body::Chest, Vec3::new(0.0, 0.0, 20.0));
    println!("largest body move over the hit frame: {jump} m");
    assert!(
        jump < 0.05,
        "a body jumped {jump} m when the hit interrupted the blend"
    );
    // A second hit while the output still blends into the simulation moves on from there too.
    stage.step(FRAME).unwrap();
    let jump = push_and_step(&mut stage, a, Body::Stomach, Vec3::new(20.0, 0.0, 0.0));
    println!("largest body move over the second hit's frame: {jump} m");
    assert!(jump < 0.05, "a body jumped {jump} m at the second hit");
}

#[test]
fn a_walker_stepping_on_a_resting_ball_kicks_it_and_walks_on() {
    // Where the walker's left foot is planted first after half a second.
    let mut probe = Stage::new(reactor());
    let walker = probe.add_actor(&ActorSpec::default()).unwrap();
    let mut plant = None;
    while plant.is_none() && probe.time() < 2.0 {
        probe.step(FRAME).unwrap();
        let foot = probe.actor(walker).unwrap().bodies()[Body::FootL.index()].position;
        if probe.time() > 0.5 && foot.y < 0.1 {
            plant = Some(foot);
        }
    }
    let plant = plant.expect("the left foot is planted");
    // The same walk with a ball resting on the floor under that step.
    let mut stage = Stage::new(reactor());
    let walker = stage.add_actor(&ActorSpec::default()).unwrap();
    let radius = 0.11;
    let at = Vec3::new(plant.x, radius, plant.z);
    stage
        .throw(&Throw {
            position: at,
            velocity: Vec3::ZERO,
            mass: 5.0,
            radius,
        })
        .unwrap();
    let (events, _) = run(&mut stage, walker, 1.5);
    let (_, ball, _) = stage.balls().next().expect("the ball");
    assert!(ball.distance(at) > 0.05, "the foot never touched the ball");
    let (finite, calm) = stage.body_health(stage.actor(walker).unwrap(), 30.0);
    assert!(finite && calm, "a body was flung");
    assert!(
        !events
            .iter()
            .any(|e| matches!(e, EventKind::Contact { .. })),
        "{events:?}"
    );
}

/// The get-up an entry of the reactor's library ends in ("getup_face_down", "getup_face_up"),
/// if it ends lying.
fn getup_of(reactor: &Reactor, entry: usize) -> Option<&str> {
    use recoil::runtime::MotionRef;
    match reactor.exit(MotionRef::Entry(entry), 0).to {
        MotionRef::GetUp(g) => Some(reactor.library.getup_motions[g].name.as_str()),
        _ => None,
    }
}

#[test]
fn a_hit_on_a_lying_body_is_offered_a_fall_for_each_way_of_lying() {
    let r = reactor();
    let n = r.library.entries.len();
    let ways: std::collections::BTreeSet<&str> = (0..n).filter_map(|k| getup_of(&r, k)).collect();
    assert_eq!(ways.len(), 2, "{ways:?}");
    // Whatever the classifier voted, both ways are offered, the most voted fall first.
    for voted in 0..n {
        let votes = [(voted, 10.0), ((voted + 1) % n, 5.0)];
        let offered = r.lying_candidates(&votes);
        let got: std::collections::BTreeSet<&str> =
            offered.iter().filter_map(|&k| getup_of(&r, k)).collect();
        assert_eq!(got, ways, "votes {votes:?} offered {offered:?}");
        assert_eq!(offered.len(), ways.len());
        if getup_of(&r, voted).is_some() {
            assert_eq!(offered[0], voted);
        }
    }
}

#[test]
fn a_body_lying_face_down_hit_again_aligns_a_fall_that_ends_face_down() {
    // Felled from behind, it lies on its face; a push on its back while it lies is aligned
    // with a fall that ends the same way (before: the two best-voted falls, often both ending
    // face up, and the blend turned the lying body over in a third of a second).
    let r = reactor();
    let (mut stage, a) = felled_from_behind(r.clone());
    let mut lying_for = 0;
    for _ in 0..600 {
        stage.step(FRAME).unwrap();
        let actor = stage.actor(a).unwrap();
        let low = actor.pose().root_position.y < r.config.lying_pelvis_height;
        lying_for = if low && !actor.state().is_dynamic() {
            lying_for + 1
        } else {
            0
        };
        if lying_for == 10 {
            break;
        }
    }
    assert_eq!(lying_for, 10, "never lay on the ground playing motion");
    let pelvis = stage.actor(a).unwrap().bodies()[Body::Pelvis.index()];
    let front_up = (pelvis.rotation * Vec3::Z).y;
    assert!(front_up < -0.5, "not face down: front {front_up}");
    // Pushed from eight directions, along the floor and down into it.
    for k in 0..8 {
        let mut pushed = stage.snapshot();
        let turn = glam::Quat::from_rotation_y(k as f32 * std::f32::consts::FRAC_PI_4);
        let impulse = turn * Vec3::new(0.0, -40.0, 60.0);
        pushed
            .push(a, Body::Chest, pelvis.position, impulse)
            .unwrap();
        let (events, _) = run(&mut pushed, a, 0.5);
        let entry = events
            .iter()
            .find_map(|e| match e {
                EventKind::Decided { entry, .. } => Some(*entry),
                _ => None,
            })
            .expect("decided");
        assert_eq!(
            getup_of(&r, entry),
            Some("getup_face_down"),
            "push {k}: {events:?}"
        );
    }
}

/// A decision track that replays a library clip from just before its onset, aligned with a
/// poorly fitting candidate: widening finds the clip itself (D ≈ 0, the known optimum), and
/// without widening the candidate stays. A well-fitting candidate is not widened.
#[test]
fn a_poorly_fitting_candidate_is_widened_to_the_entry_that_fits() {
    use recoil::response::align::MotionFeatures;
    let reactor = reactor();
    let library = &reactor.library;
    let find = |name: &str| {
        library
            .entries
            .iter()
            .position(|e| e.name == name && !e.mirrored)
            .expect("entry")
    };
    let fall = find("fall_forward");
    let clip = &library.entries[fall].clip;
    let fps = clip.fps();
    let onset = (library.entries[fall].onset_s * fps).round() as usize;
    let first = onset.saturating_sub(6);
    let frames = (reactor.track_s() * fps).ceil() as usize + 1;
    let poses = &clip.poses()[first..first + frames];
    let track = MotionFeatures::new("replay", &library.character, poses, fps).unwrap();

    // The candidate that fits the fall worst.
    let poor = (0..library.entries.len())
        .filter(|&k| library.entries[k].name != "fall_forward")
        .map(|k| reactor.align_candidates(&track, &[k]).unwrap())
        .max_by(|a, b| a.error.total_cmp(&b.error))
        .unwrap();
    let limit = reactor
        .config
        .widen
        .expect("widening on by default")
        .above_error;
    assert!(poor.error > limit, "the worst fit has D {}", poor.error);
    let (best, widened) = reactor.align_choice(&track, &[poor.clip]).unwrap();
    assert!(widened);
    assert_eq!(
        best.clip, fall,
        "widened to {}",
        library.entries[best.clip].name
    );
    assert!(best.error < 1e-3, "D {}", best.error);

    let (same, widened) = reactor.align_choice(&track, &[fall]).unwrap();
    assert!(!widened && same.clip == fall && same.error < 1e-3);

    let config = ReactorConfig {
        widen: None,
        ..ReactorConfig::default()
    };
    let narrow = Reactor::new(
        library.clone(),
        Box::new(DefaultSelector::new(1).unwrap()),
        config,
    )
    .unwrap();
    let (kept, widened) = narrow.align_choice(&track, &[poor.clip]).unwrap();
    assert!(!widened && kept.clip == poor.clip);
}

/// A body lying face down at fs is not joined onto a clip frame lying face up (or the other
/// way), which the blend would roll it over to reach, while a candidate that keeps the way it
/// lies is offered — even one that fits worse. Alone, the turning one is still taken.
#[test]
fn an_alignment_that_turns_a_lying_body_over_is_taken_only_when_nothing_else_is_offered() {
    use recoil::response::align::{Alignment, MotionFeatures};
    let reactor = reactor();
    let library = &reactor.library;
    let fall = library
        .entries
        .iter()
        .position(|e| e.name == "fall_forward" && !e.mirrored)
        .expect("entry");
    let clip = &library.entries[fall].clip;
    let fps = clip.fps();
    let frames = (reactor.track_s() * fps).ceil() as usize + 1;
    let poses = &clip.poses()[clip.frame_count() - frames..];
    let track = MotionFeatures::new("lying face down", &library.character, poses, fps).unwrap();
    let alone: Vec<_> = (0..library.entries.len())
        .filter(|&k| k != fall)
        .map(|k| reactor.align_candidates(&track, &[k]).unwrap())
        .collect();
    let (turning, keeping): (Vec<&Alignment>, Vec<&Alignment>) =
        alone.iter().partition(|a| reactor.turns_over(&track, a));
    assert!(!turning.is_empty() && !keeping.is_empty());
    // A turning candidate that fits better than one that keeps the way.
    let (worse, better) = keeping
        .iter()
        .find_map(|k| turning.iter().find(|t| t.error < k.error).map(|t| (*k, *t)))
        .expect("a turning fit better than a keeping one");
    let chosen = reactor
        .align_candidates(&track, &[better.clip, worse.clip])
        .unwrap();
    assert_eq!(chosen.clip, worse.clip);
    assert!(reactor.turns_over(&track, better));
    // The same join from a standing body turns nothing over.
    let standing =
        MotionFeatures::new("standing", &library.character, &clip.poses()[..1], fps).unwrap();
    let from_standing = Alignment { fs: 0.0, ..*better };
    assert!(!reactor.turns_over(&standing, &from_standing));
}

#[test]
fn a_decision_that_fits_nothing_is_put_off_and_taken_again_from_where_the_body_is() {
    // Every alignment "fits nothing" (D above 0): each decision is put off, twice, and the
    // third is taken.
    let config = ReactorConfig {
        defer: Some(DeferConfig {
            above_error: 0.0,
            max_deferrals: 2,
        }),
        ..ReactorConfig::default()
    };
    let library = reactor().library.clone();
    let reactor = Reactor::new(library, Box::new(DefaultSelector::new(1).unwrap()), config)
        .map(Arc::new)
        .unwrap();
    let decision_s = reactor.config.decision_s as f64;
    let mut stage = Stage::new(reactor);
    let a = stage.add_actor(&ActorSpec::default()).unwrap();
    stage.throw_at(a, &Ball::default()).unwrap();
    let mut timed = Vec::new();
    let mut jump = 0.0f32;
    let mut at_deferral = 0.0f32;
    let mut last = *stage.actor(a).unwrap().bodies();
    for _ in 0..(7.0 / FRAME) as usize {
        stage.step(FRAME).unwrap();
        let actor = stage.actor(a).unwrap();
        let now = *actor.bodies();
        let moved = last
            .iter()
            .zip(&now)
            .map(|(p, q)| p.position.distance(q.position))
            .fold(0.0f32, f32::max);
        jump = jump.max(moved);
        for e in stage.events().iter().filter(|e| e.actor == a) {
            if let EventKind::Deferred { error } = e.kind {
                assert!(error > 0.0);
                assert_eq!(actor.state(), ActorState::Ragdoll);
                at_deferral = at_deferral.max(moved);
            }
            timed.push((e.time, e.kind));
        }
        last = now;
    }
    let events: Vec<EventKind> = timed.iter().map(|(_, k)| *k).collect();
    let times = |wanted: fn(&EventKind) -> bool| -> Vec<f64> {
        timed
            .iter()
            .filter(|(_, k)| wanted(k))
            .map(|(t, _)| *t)
            .collect()
    };
    let contact = times(|k| matches!(k, EventKind::Contact { .. }));
    let deferred = times(|k| matches!(k, EventKind::Deferred { .. }));
    let decided = times(|k| matches!(k, EventKind::Decided { .. }));
    assert_eq!(
        (contact.len(), deferred.len(), decided.len()),
        (1, 2, 1),
        "{events:?}"
    );
    // Each decision comes the decision span after the last start: the contact, then each
    // deferral (one physics step of slack).
    let starts = [contact[0], deferred[0], deferred[1]];
    let ends = [deferred[0], deferred[1], decided[0]];
    for (s, e) in starts.iter().zip(&ends) {
        assert!((e - s - decision_s).abs() < 0.01, "{s} -> {e}");
    }
    assert!(
        position(&events, |e| matches!(e, EventKind::BackToBase)).is_some(),
        "{events:?}"
    );
    assert_eq!(stage.actor(a).unwrap().state(), ActorState::Mocap);
    assert_eq!(stage.stats().deferrals, 2);
    // The output shows the simulation before and after a deferral: nothing jumps.
    assert!(
        at_deferral < 0.05,
        "a body moved {at_deferral} m at a deferral"
    );
    assert!(
        jump < MAX_FRAME_JUMP_M,
        "a body jumped {jump} m in one frame"
    );

    // Without deferral the same hit decides once, at the decision instant.
    let mut stage = Stage::new(Arc::new(
        Reactor::new(
            stage.reactor().library.clone(),
            Box::new(DefaultSelector::new(1).unwrap()),
            ReactorConfig {
                defer: Some(DeferConfig {
                    above_error: 0.0,
                    max_deferrals: 0,
                }),
                ..ReactorConfig::default()
            },
        )
        .unwrap(),
    ));
    let a = stage.add_actor(&ActorSpec::default()).unwrap();
    stage.throw_at(a, &Ball::default()).unwrap();
    let (events, _) = run(&mut stage, a, 1.0);
    assert!(
        !events
            .iter()
            .any(|e| matches!(e, EventKind::Deferred { .. }))
    );
    assert!(position(&events, |e| matches!(e, EventKind::Decided { .. })).is_some());
}

#[test]
fn a_failed_decision_on_a_lying_body_gets_up_the_way_it_lies() {
    use recoil::runtime::MotionRef;
    let reactor = reactor();
    let library = &reactor.library;
    // Each get-up starts lying its own way.
    for (g, getup) in library.getup_motions.iter().enumerate() {
        assert_eq!(reactor.getup_for(&getup.clip.sample_frame(0.0)), Some(g));
    }
    // Every fall's end gets the get-up its exit (the window-error alignment) joins.
    let mut falls = 0;
    for (k, entry) in library.entries.iter().enumerate() {
        let MotionRef::GetUp(g) = reactor.exit(MotionRef::Entry(k), 0).to else {
            continue;
        };
        falls += 1;
        let last = entry.clip.poses().last().unwrap();
        assert_eq!(
            reactor.getup_for(last),
            Some(g),
            "{} (mirrored {})",
            entry.name,
            entry.mirrored
        );
    }
    assert!(falls >= 4, "{falls} falls");
}

/// A look-ahead computes the same track however its steps are spread over live steps: one
/// paced share per live step (done by the decision), single steps ahead of that pace (what an
/// idle core runs), or all at once.
#[test]
fn a_look_ahead_is_done_by_its_decision_and_the_same_however_its_steps_are_spread() {
    use recoil::motion::{BodyVelocity, forward_kinematics};
    use recoil::runtime::foresight::{Foresight, StrikerCopy};
    let r = reactor();
    let c = &r.library.character;
    let pose = r
        .clip(recoil::runtime::MotionRef::Base(0))
        .sample_frame(10.0);
    let transforms = forward_kinematics(c, &pose);
    let still = BodyVelocity {
        linear: Vec3::ZERO,
        angular: Vec3::ZERO,
    };
    let mut velocities = [still; recoil::BODY_COUNT];
    velocities[Body::Chest.index()].linear = Vec3::new(0.0, 0.0, -3.0);
    let ball = StrikerCopy::Ball {
        position: transforms[Body::Chest.index()].position + Vec3::new(0.0, 0.0, 0.3),
        velocity: Vec3::new(0.0, 0.0, -9.0),
        mass: 6.0,
        radius: 0.11,
    };
    let fresh = || Foresight::new(&r, &transforms, &velocities, &pose, ball);
    let mut at_once = fresh();
    at_once.finish(&r);
    let mut paced = fresh();
    for _ in 0..r.decision_steps() {
        assert!(!paced.is_done());
        paced.advance_paced(&r);
    }
    assert!(paced.is_done(), "not done by the decision");
    let mut ahead = fresh();
    for k in 0..r.decision_steps() {
        ahead.advance_paced(&r);
        ahead.advance(&r, k % 3);
    }
    assert!(ahead.is_done());
    assert!(at_once.track.frames.len() > 30);
    assert_eq!(paced.track.frames, at_once.track.frames);
    assert_eq!(ahead.track.frames, at_once.track.frames);
}

#[test]
fn a_setting_is_changed_by_its_path_and_a_bad_one_is_a_typed_error() {
    let base = reactor().config.clone();
    // Through JSON and back, every other setting is bit for bit what it was.
    assert_eq!(
        base.with_setting("foresight_work_ahead", "true").unwrap(),
        base
    );
    let c = base.with_setting("physics.solver_iterations", "3").unwrap();
    assert_eq!(c.physics.solver_iterations, 3);
    assert_eq!(c.foresight_physics, base.foresight_physics);
    let c = base.with_setting("foresight_work_ahead", "false").unwrap();
    assert!(!c.foresight_work_ahead);
    assert!(base.foot_lock.is_some());
    assert_eq!(
        base.with_setting("foot_lock", "null").unwrap().foot_lock,
        None
    );
    let c = base
        .with_setting("search.bfgs_differences", "central")
        .unwrap();
    assert_eq!(
        c.search.bfgs_differences,
        recoil::response::bfgs::Differences::Central
    );
    for (key, value) in [
        ("nope", "1"),
        ("physics.nope", "1"),
        ("physics.rate_hz", "fast"),
        ("decide.deeper", "1"),
    ] {
        assert!(
            matches!(
                base.with_setting(key, value),
                Err(RuntimeError::Setting { .. })
            ),
            "{key}={value}"
        );
    }
    assert!(matches!(
        base.with_setting("physics.rate_hz", "1e9"),
        Err(RuntimeError::Config { .. })
    ));
}

/// Two crowds side by side get the same hits: a setting that keeps the bits (work ahead off)
/// gives the same poses every frame, one that changes the physics does not, and the first
/// crowd is the plain run's.
#[test]
fn a_crowd_side_by_side_shares_its_hits_and_says_whether_the_bits_agree() {
    use recoil::training::crowd::{CrowdConfig, crowd, crowd_side_by_side};
    let config = CrowdConfig {
        actors: 12,
        seconds: 1.0,
        seed: 3,
        hit_rate: 3.0,
        ..CrowdConfig::default()
    };
    let plain = crowd(reactor(), &config, &|| {}).unwrap();
    let (first, same) = crowd_side_by_side(
        reactor(),
        reactor_with("foresight_work_ahead", "false"),
        &config,
        &|| {},
    )
    .unwrap();
    assert_eq!(first.pose_hash, plain.pose_hash);
    assert!(same.same_bits);
    assert_eq!(same.pose_hash, plain.pose_hash);
    assert_eq!(same.stats.hits, plain.stats.hits);
    assert!(plain.stats.hits >= 5, "{} hits", plain.stats.hits);
    assert!(same.ratio.is_finite() && same.ratio > 0.0);
    let (_, changed) = crowd_side_by_side(
        reactor(),
        reactor_with("physics.solver_iterations", "3"),
        &config,
        &|| {},
    )
    .unwrap();
    assert!(!changed.same_bits);
    assert_ne!(changed.pose_hash, plain.pose_hash);
}
