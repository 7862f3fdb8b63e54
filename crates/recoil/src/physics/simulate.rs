//! What a scenario is (a base motion, a phase, what hits: a ball or an opponent's punch) and
//! what a simulated one reports (impact, track, health). Scenarios are played on the runtime
//! ([`crate::training::respond`]), the same stage a game steps.

use crate::character::{BODY_COUNT, Body, Character, Shape};
use crate::library::BaseKind;
use crate::motion::{Clip, ClipError, Pose};
use crate::physics::impact::Ball;
use crate::physics::opponent::Opponent;
use crate::physics::ragdoll::{Ragdoll, WorldState};
use crate::physics::track::Track;
use serde::{Deserialize, Serialize};

/// What hits the character.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Impact {
    /// A thrown ball.
    Ball(Ball),
    /// An opponent playing the library's punch clip.
    Opponent(Opponent),
}

impl Impact {
    /// The body aimed at.
    pub fn target(&self) -> Body {
        match self {
            Impact::Ball(b) => b.target,
            Impact::Opponent(o) => o.target,
        }
    }
}

/// What happens: a base motion, the time into it at which the impact starts (the ball's
/// launch, the opponent's first frame), the impact.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    pub base: BaseKind,
    /// Seconds into the base motion at the start.
    pub phase: f32,
    pub impact: Impact,
}

/// Default seconds simulated after contact.
pub const DEFAULT_SECONDS_AFTER_CONTACT: f32 = 1.5;
/// A ball not in contact this long after its planned flight time has missed, s.
pub const MISS_GRACE_S: f32 = 0.5;
/// The lowest aim point, in ball radii above the ground (a foot's centre sits lower than most
/// balls' radius).
pub const AIM_ABOVE_GROUND_RADII: f32 = 1.05;
/// The hit itself: contact impulse summed over this long after contact, s.
pub const IMPACT_WINDOW_S: f32 = 0.1;
/// "Explosion": a ragdoll body faster than this, m/s.
pub const EXPLOSION_SPEED: f32 = 30.0;
/// "Explosion": a joint pulled apart further than this, m.
pub const EXPLOSION_SEPARATION: f32 = 0.03;
/// "Sunk": a body below the ground deeper than this, m.
pub const SUNK_DEPTH: f32 = 0.05;

/// Where and how hard the ball hit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ImpactInfo {
    /// Seconds after launch.
    pub time_s: f32,
    pub body: Body,
    /// Contact impulse striker ↔ character over the first [`IMPACT_WINDOW_S`] after contact,
    /// N·s (later contact — a ball resting on a fallen body — is in the track's frames).
    pub impulse_ns: f32,
}

/// Sanity of a simulation, checked every physics step after contact.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Health {
    pub nan: bool,
    /// A body faster than [`EXPLOSION_SPEED`] or a joint apart more than [`EXPLOSION_SEPARATION`].
    pub explosion: bool,
    /// A body deeper than [`SUNK_DEPTH`] below the ground.
    pub sunk: bool,
    pub max_body_speed: f32,
    pub max_joint_separation: f32,
    pub lowest_point: f32,
}

/// The outcome of one scenario.
#[derive(Clone, Debug)]
pub struct Simulation {
    pub scenario: Scenario,
    /// `None`: the ball missed.
    pub impact: Option<ImpactInfo>,
    /// The base motion from launch to contact (or to the end of the wait, on a miss).
    pub before: Vec<Pose>,
    /// The striker's shapes (the ball, the opponent's arms) in world coordinates at each frame
    /// of [`Simulation::clip`], for pictures.
    pub striker_path: Vec<Vec<Shape>>,
    pub track: Track,
    pub health: Health,
    /// Physics steps taken and the seconds of simulated time they cover.
    pub steps: usize,
    pub simulated_s: f32,
}

impl Simulation {
    /// The mocap before contact followed by the simulated motion after, as one clip.
    pub fn clip(&self, name: &str) -> Result<Clip, ClipError> {
        let poses = self
            .before
            .iter()
            .copied()
            .chain(self.track.frames.iter().map(|f| f.pose))
            .collect();
        Clip::new(name, self.track.fps, poses)
    }
}

/// Updates `health` from `ragdoll`'s bodies in `state` now.
pub fn check_health(
    state: &WorldState,
    ragdoll: &Ragdoll,
    character: &Character,
    health: &mut Health,
) {
    let bodies = ragdoll.transforms(state);
    let velocities = ragdoll.velocities(state);
    for i in 0..BODY_COUNT {
        let (t, v) = (bodies[i], velocities[i]);
        if !(t.position.is_finite()
            && t.rotation.is_finite()
            && v.linear.is_finite()
            && v.angular.is_finite())
        {
            health.nan = true;
            continue;
        }
        health.max_body_speed = health.max_body_speed.max(v.linear.length());
        let low = character.shapes[i].lowest_point(t.position, t.rotation);
        health.lowest_point = health.lowest_point.min(low);
        if let Some(p) = Body::ALL[i].parent() {
            let anchor = bodies[p.index()].transform_point(character.joint_offsets[i]);
            health.max_joint_separation =
                health.max_joint_separation.max(anchor.distance(t.position));
        }
    }
    health.explosion |= health.max_body_speed > EXPLOSION_SPEED
        || health.max_joint_separation > EXPLOSION_SEPARATION;
    health.sunk |= health.lowest_point < -SUNK_DEPTH;
}

/// Counts over many random impacts ([`crate::training::respond::stress`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StressReport {
    pub impacts: usize,
    pub hits: usize,
    pub misses: usize,
    pub nan: usize,
    pub explosions: usize,
    pub sunk: usize,
    /// Physics cost: seconds of compute per second simulated (one thread), in ms.
    pub physics_ms_per_sim_s: f64,
    pub max_body_speed: f32,
    pub max_joint_separation: f32,
    pub lowest_point: f32,
}
