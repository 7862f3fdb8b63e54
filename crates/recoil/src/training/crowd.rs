//! The crowd benchmark (offline driver of the runtime): many actors on one stage, random throws
//! and pushes at a rate that keeps most of them reacting, stepped at a game's frame rate as
//! fast as the machine allows; frame cost, per-hit spike, counts and a hash of every pose.

use crate::character::Body;
use crate::hash::Fnv1a;
use crate::library::BaseKind;
use crate::motion::BodyTransform;
use crate::physics::Ball;
use crate::physics::simulate::EXPLOSION_SPEED;
use crate::runtime::{ActorId, ActorSpec, EventKind, Reactor, RuntimeError, Stage, StageStats};
use crate::training::evaluate::quantile;
use crate::training::quality::{POP_FROM_S, frame_turn, targets};
use glam::Vec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Instant;

/// What the crowd run does.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct CrowdConfig {
    pub actors: usize,
    /// Simulated seconds.
    pub seconds: f32,
    pub seed: u64,
    /// Hits (throws and pushes) per actor per second.
    pub hit_rate: f32,
    /// The game's frame rate, Hz.
    pub frame_hz: f32,
    /// Share of hits that are pushes (the rest are thrown balls).
    pub push_share: f32,
    /// Distance between neighbouring actors' starting points, m.
    pub spacing: f32,
    /// An actor already reacting is hit at this share of the hit rate (so that some reactions
    /// run through their get-up and back to the base motion, and many are still hit again).
    pub rehit_share: f32,
}

/// Default hit rate per actor on its base motion, 1/s: with reactions of 2–7 s, most actors
/// are reacting and many are hit again mid-reaction.
pub const DEFAULT_HIT_RATE: f32 = 1.0;
/// Default frame rate, Hz.
pub const DEFAULT_FRAME_HZ: f32 = 60.0;
/// Default share of pushes among hits.
pub const DEFAULT_PUSH_SHARE: f32 = 0.25;
/// Default spacing, m.
pub const DEFAULT_SPACING: f32 = 5.0;
/// Default share of the hit rate for actors already reacting.
pub const DEFAULT_REHIT_SHARE: f32 = 0.3;
/// An output raised whole by more than this is floating ([`CrowdReport::float_frames`]), m:
/// a hard landing sinks a shape a few centimetres.
pub const FLOAT_RAISE_M: f32 = 0.2;
/// A body of an actor's output whose long axis turns further than this within one clip frame
/// pops ([`CrowdReport::pop_frames`]), degrees: the library clips' own bound
/// ([`targets::CLIP_TURN_DEG`]).
pub const POP_DEG: f32 = targets::CLIP_TURN_DEG;
/// A body stands on its head when its head is at least this far under its pelvis, m...
pub const INVERTED_HEAD_DROP_M: f32 = 0.3;
/// ...and its pelvis at least this high, m (a body lying with its head downhill is not).
pub const INVERTED_PELVIS_M: f32 = 0.6;

/// True when `bodies` stand on their head (see [`INVERTED_HEAD_DROP_M`]).
pub fn is_inverted(bodies: &[BodyTransform; crate::BODY_COUNT]) -> bool {
    let pelvis = bodies[Body::Pelvis.index()].position.y;
    let head = bodies[Body::Head.index()].position.y;
    pelvis >= INVERTED_PELVIS_M && head + INVERTED_HEAD_DROP_M <= pelvis
}
/// Push impulses drawn, N·s (a punch or a shove: the trunk bodies weigh 5–12 kg).
pub const PUSH_IMPULSE_NS: std::ops::Range<f32> = 15.0..45.0;
/// The bodies pushes land on.
pub const PUSH_BODIES: [Body; 3] = [Body::Pelvis, Body::Stomach, Body::Chest];
/// Ball speeds drawn, m/s.
pub const BALL_SPEED: std::ops::Range<f32> = 6.0..11.0;
/// Ball masses drawn, kg (the heavy ones knock characters over).
pub const BALL_MASS: std::ops::Range<f32> = 3.0..15.0;

impl Default for CrowdConfig {
    fn default() -> Self {
        CrowdConfig {
            actors: 100,
            seconds: 10.0,
            seed: 0,
            hit_rate: DEFAULT_HIT_RATE,
            frame_hz: DEFAULT_FRAME_HZ,
            push_share: DEFAULT_PUSH_SHARE,
            spacing: DEFAULT_SPACING,
            rehit_share: DEFAULT_REHIT_SHARE,
        }
    }
}

/// What the crowd run measured.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct CrowdReport {
    pub actors: usize,
    pub seconds: f32,
    /// Frames stepped.
    pub frames: u64,
    /// The stage's counts (steps, hits, repeat hits, decisions, get-ups, returns to the base
    /// motion, balls, dropped time).
    #[serde(flatten)]
    pub stats: StageStats,
    /// Actors that ever had a non-finite body.
    pub nan: usize,
    /// Actors that ever had a body faster than [`EXPLOSION_SPEED`].
    pub explosions: usize,
    /// Simulated seconds per wall-clock second.
    pub real_time_factor: f64,
    pub frame_ms_p50: f64,
    pub frame_ms_p99: f64,
    /// One decision (features + classify + look-ahead simulation + align), ms.
    pub hit_ms_p50: f64,
    pub hit_ms_p99: f64,
    /// Stepping cost without the decisions, per actor per simulated second, ms: wall time,
    /// so everything a frame does (the live world's physics, the look-ahead worlds beside it
    /// on the other cores, the actors' own work) over actors × seconds.
    pub physics_ms_per_actor_s: f64,
    /// Of that, the live world's physics steps alone (rapier's `step`), per actor per
    /// simulated second, ms.
    pub live_physics_ms_per_actor_s: f64,
    /// The look-ahead worlds' steps, summed over threads (they run beside the live step), per
    /// actor per simulated second, ms.
    pub foresight_ms_per_actor_s: f64,
    /// Share of actor-frames spent reacting (not on the base motion).
    pub reacting_share: f64,
    /// Actor-frames whose output was raised whole by more than [`FLOAT_RAISE_M`]: a body held
    /// up off the floor by a limb swung through it (see [`crate::runtime::Actor::floor_raise`]).
    pub float_frames: u64,
    /// Largest turn of a body's long axis within one clip frame (1/30 s for the shipped
    /// library) of the output, over
    /// reacting actor-frames from [`POP_FROM_S`] after the actor's latest contact (the hit
    /// itself may turn a body fast): p99, degrees. The crowd's repeat hits measured as
    /// `recoil quality` measures single ones.
    pub turn_p99_deg: f64,
    /// Those actor-frames whose turn exceeds [`POP_DEG`].
    pub pop_frames: u64,
    /// Actor-frames in the lookahead or the blend that stand on their head ([`is_inverted`]):
    /// a body steered toward its clip over its head (see the README's runtime section; a
    /// blend into the dive roll's own inverted frames would count too).
    pub inverted_frames: u64,
    /// FNV-1a over every actor's pose bits every frame.
    pub pose_hash: String,
}

/// The crowd of [`crowd_side_by_side`] on the other reactor.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SideBySide {
    /// Wall time of the first reactor's frames (its throws, pushes and `step`), s.
    pub seconds: f64,
    /// Wall time of the other reactor's frames, s.
    pub other_seconds: f64,
    /// `other_seconds / seconds`: above 1, the other reactor is slower.
    pub ratio: f64,
    /// The other crowd's counts.
    #[serde(flatten)]
    pub stats: StageStats,
    /// The other crowd's pose hash (as [`CrowdReport::pose_hash`]).
    pub pose_hash: String,
    /// Whether both crowds gave the same bits every frame.
    pub same_bits: bool,
}

/// A throw or push of one frame, given to every stage of the run alike.
#[derive(Clone, Copy, Debug)]
enum Hit {
    Push {
        id: ActorId,
        body: Body,
        point: Vec3,
        impulse: Vec3,
    },
    Throw {
        id: ActorId,
        ball: Ball,
    },
}

/// `hits`, then one frame of `dt` s on `stage`; returns its wall time, s.
fn play_frame(stage: &mut Stage, hits: &[Hit], dt: f32) -> Result<f64, RuntimeError> {
    let t = Instant::now();
    for hit in hits {
        match *hit {
            Hit::Push {
                id,
                body,
                point,
                impulse,
            } => stage.push(id, body, point, impulse)?,
            Hit::Throw { id, ball } => {
                stage.throw_at(id, &ball)?;
            }
        }
    }
    stage.step(dt)?;
    Ok(t.elapsed().as_secs_f64())
}

/// Runs the crowd on `reactor`, calling `progress` after each frame.
pub fn crowd(
    reactor: Arc<Reactor>,
    config: &CrowdConfig,
    progress: &dyn Fn(),
) -> Result<CrowdReport, RuntimeError> {
    Ok(run(reactor, None, config, progress)?.0)
}

/// The crowd on `reactor` and, side by side in the same run, on `other` (the same library,
/// some setting changed): both get the same throws and pushes (drawn from the first crowd's
/// states), and each frame both stages step, in turns of which goes first. The machine's
/// drift then falls on both alike, so their time ratio is measured even where whole runs vary
/// by tens of percent. The report is the first crowd's (its real-time factor counts its own
/// frames and the run's bookkeeping, not the other stage's frames).
pub fn crowd_side_by_side(
    reactor: Arc<Reactor>,
    other: Arc<Reactor>,
    config: &CrowdConfig,
    progress: &dyn Fn(),
) -> Result<(CrowdReport, SideBySide), RuntimeError> {
    let (report, side) = run(reactor, Some(other), config, progress)?;
    Ok((report, side.unwrap_or_default()))
}

fn run(
    reactor: Arc<Reactor>,
    other: Option<Arc<Reactor>>,
    config: &CrowdConfig,
    progress: &dyn Fn(),
) -> Result<(CrowdReport, Option<SideBySide>), RuntimeError> {
    let mut stage = Stage::new(reactor);
    let mut other = other.map(Stage::new);
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let side = (config.actors as f32).sqrt().ceil().max(1.0) as usize;
    let mut ids = Vec::with_capacity(config.actors);
    for k in 0..config.actors {
        let (row, col) = (k / side, k % side);
        let base = if k % 2 == 0 {
            BaseKind::Walk
        } else {
            BaseKind::Idle
        };
        let duration = stage
            .reactor()
            .clip(crate::runtime::MotionRef::Base(
                stage.reactor().base_index(base)?,
            ))
            .duration();
        let spec = ActorSpec {
            base,
            position: Vec3::new(col as f32, 0.0, row as f32) * config.spacing,
            heading: rng.random_range(-std::f32::consts::PI..std::f32::consts::PI),
            phase: rng.random_range(0.0..duration * 0.9),
        };
        ids.push(stage.add_actor(&spec)?);
        if let Some(o) = &mut other {
            o.add_actor(&spec)?;
        }
    }
    let frames = (config.seconds * config.frame_hz).round() as u64;
    let dt = 1.0 / config.frame_hz;
    let p_hit = (config.hit_rate * dt).clamp(0.0, 1.0);
    let targets = [
        Body::Chest,
        Body::Head,
        Body::Stomach,
        Body::Pelvis,
        Body::UpperArmL,
        Body::UpperArmR,
    ];
    let mut hash = Fnv1a::default();
    let mut frame_ms = Vec::with_capacity(frames as usize);
    let mut hit_ms = Vec::new();
    let mut nan = vec![false; config.actors];
    let mut exploded = vec![false; config.actors];
    let mut reacting = 0u64;
    let mut floats = 0u64;
    let mut inverted = 0u64;
    // The last `lag` frames of each actor's bodies (one clip frame back) and its latest contact.
    let fps = stage.reactor().fps();
    let lag = ((config.frame_hz / fps).round() as usize).max(1);
    let mut history: Vec<VecDeque<[BodyTransform; crate::BODY_COUNT]>> =
        vec![VecDeque::with_capacity(lag + 1); ids.len()];
    let mut last_contact = vec![f64::NEG_INFINITY; ids.len()];
    let mut turns = Vec::new();
    let mut pops = 0u64;
    let mut hits = Vec::new();
    let (mut own_s, mut other_s) = (0.0, 0.0);
    let mut other_hash = Fnv1a::default();
    let mut same_bits = true;
    let start = Instant::now();
    for frame in 0..frames {
        hits.clear();
        for &id in &ids {
            let reacting = stage.actor(id)?.state() != crate::runtime::ActorState::Mocap;
            let p = if reacting {
                p_hit * config.rehit_share
            } else {
                p_hit
            };
            if rng.random::<f32>() >= p {
                continue;
            }
            if rng.random::<f32>() < config.push_share {
                let body = PUSH_BODIES[rng.random_range(0..PUSH_BODIES.len())];
                let a = stage.actor(id)?;
                let point = a.bodies()[body.index()].position;
                let angle = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
                let impulse =
                    Vec3::new(angle.sin(), 0.1, angle.cos()) * rng.random_range(PUSH_IMPULSE_NS);
                hits.push(Hit::Push {
                    id,
                    body,
                    point,
                    impulse,
                });
            } else {
                let ball = Ball {
                    mass: rng.random_range(BALL_MASS),
                    speed: rng.random_range(BALL_SPEED),
                    launch_azimuth: rng.random_range(-180.0..180.0),
                    launch_height: rng.random_range(0.8..1.8),
                    target: targets[rng.random_range(0..targets.len())],
                    ..Ball::default()
                };
                hits.push(Hit::Throw { id, ball });
            }
        }
        let own = match &mut other {
            Some(o) if frame % 2 == 1 => {
                other_s += play_frame(o, &hits, dt)?;
                play_frame(&mut stage, &hits, dt)?
            }
            Some(o) => {
                let own = play_frame(&mut stage, &hits, dt)?;
                other_s += play_frame(o, &hits, dt)?;
                own
            }
            None => play_frame(&mut stage, &hits, dt)?,
        };
        own_s += own;
        frame_ms.push(own * 1000.0);
        for e in stage.events() {
            match e.kind {
                EventKind::Decided { spike_ms, .. } => hit_ms.push(spike_ms as f64),
                EventKind::Contact { .. } => {
                    if let Ok(k) = ids.binary_search(&e.actor) {
                        last_contact[k] = e.time;
                    }
                }
                _ => {}
            }
        }
        let character = &stage.reactor().library.character;
        for (k, a) in stage.actors().iter().enumerate() {
            let (finite, calm) = stage.body_health(a, EXPLOSION_SPEED);
            nan[k] |= !finite;
            exploded[k] |= !calm;
            let is_reacting = a.state() != crate::runtime::ActorState::Mocap;
            reacting += u64::from(is_reacting);
            floats += u64::from(a.floor_raise() > FLOAT_RAISE_M);
            let steered = matches!(
                a.state(),
                crate::runtime::ActorState::Lookahead | crate::runtime::ActorState::Blend
            );
            inverted += u64::from(steered && is_inverted(a.bodies()));
            let past = &mut history[k];
            if past.len() == lag {
                let settled = stage.time() - last_contact[k] >= POP_FROM_S as f64;
                if is_reacting && settled {
                    let (deg, _) = frame_turn(character, &past[0], a.bodies());
                    turns.push(deg as f64);
                    pops += u64::from(deg > POP_DEG);
                }
                past.pop_front();
            }
            past.push_back(*a.bodies());
        }
        let poses = stage.pose_hash();
        hash.write(&poses.to_le_bytes());
        if let Some(o) = &other {
            let other_poses = o.pose_hash();
            other_hash.write(&other_poses.to_le_bytes());
            same_bits &= other_poses == poses;
        }
        progress();
    }
    let wall = start.elapsed().as_secs_f64() - other_s;
    let side = other.map(|o| SideBySide {
        seconds: own_s,
        other_seconds: other_s,
        ratio: other_s / own_s.max(1e-9),
        stats: *o.stats(),
        pose_hash: format!("{:016x}", other_hash.finish()),
        same_bits,
    });
    let s = *stage.stats();
    let decisions_ms: f64 = hit_ms.iter().sum();
    let actor_s = (config.actors as f64 * config.seconds as f64).max(1e-9);
    let report = CrowdReport {
        actors: config.actors,
        seconds: config.seconds,
        frames,
        stats: s,
        nan: nan.iter().filter(|x| **x).count(),
        explosions: exploded.iter().filter(|x| **x).count(),
        real_time_factor: config.seconds as f64 / wall.max(1e-9),
        frame_ms_p50: quantile(&frame_ms, 0.5),
        frame_ms_p99: quantile(&frame_ms, 0.99),
        hit_ms_p50: quantile(&hit_ms, 0.5),
        hit_ms_p99: quantile(&hit_ms, 0.99),
        physics_ms_per_actor_s: (wall * 1000.0 - decisions_ms).max(0.0) / actor_s,
        live_physics_ms_per_actor_s: stage.timings().live_physics_s * 1000.0 / actor_s,
        foresight_ms_per_actor_s: stage.timings().foresight_s * 1000.0 / actor_s,
        float_frames: floats,
        turn_p99_deg: quantile(&turns, 0.99),
        pop_frames: pops,
        inverted_frames: inverted,
        reacting_share: reacting as f64 / (frames as f64 * config.actors as f64).max(1.0),
        pose_hash: format!("{:016x}", hash.finish()),
    };
    Ok((report, side))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::forward_kinematics;
    use glam::Quat;
    use std::f32::consts::{FRAC_PI_2, PI};

    #[test]
    fn a_body_on_its_head_is_inverted_and_one_standing_or_lying_is_not() {
        let lib = crate::Library::embedded().expect("library");
        let stand = lib.base(BaseKind::Idle).expect("idle").clip.sample(0.0);
        let inverted = |turn: Quat, pelvis_y: f32| {
            let mut p = stand;
            p.rotations[0] = turn * p.rotations[0];
            p.root_position.y = pelvis_y;
            is_inverted(&forward_kinematics(&lib.character, &p))
        };
        assert!(!inverted(Quat::IDENTITY, stand.root_position.y), "standing");
        assert!(
            inverted(Quat::from_rotation_x(PI), 1.0),
            "upside down, pelvis 1 m up"
        );
        assert!(!inverted(Quat::from_rotation_x(FRAC_PI_2), 0.15), "lying");
        assert!(
            !inverted(Quat::from_rotation_x(PI), 0.4),
            "upside down with the pelvis low (a roll on the floor) is no headstand"
        );
    }
}
