//! An opponent: a second character playing the library's punch clip, placed facing the target
//! so that its right fist arrives at the target body's predicted position at the punch's full
//! extension (on a stage: [`crate::runtime::Stage::add_opponent`]; its whole body strikes).

use crate::character::{Body, Character};
use crate::motion::heading::heading_yaw;
use crate::motion::{Clip, Pose, forward_kinematics};
use crate::physics::impact::{ScenarioError, check_range};
use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

/// The punching body (the right forearm, hand included).
pub const FIST: Body = Body::ForearmR;
/// Window of the punch clip searched for the full extension, s (the DeepMimic punch's
/// straight is out at ~0.9–1.4 s).
pub const REACH_WINDOW_S: (f32, f32) = (0.7, 1.6);

/// Where the opponent stands and what it aims at.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Opponent {
    /// Degrees around the target's heading at the moment of the punch (0: in front of it).
    pub azimuth: f32,
    /// The body aimed at.
    pub target: Body,
    /// How far past the target body's centre the fist would reach at full extension, m.
    pub depth: f32,
}

impl Default for Opponent {
    /// In front of the character, at the chest, reaching 5 cm past its centre.
    fn default() -> Opponent {
        Opponent {
            azimuth: 0.0,
            target: Body::Chest,
            depth: 0.05,
        }
    }
}

impl Opponent {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        check_range("opponent azimuth", self.azimuth, &(-360.0..=360.0))?;
        check_range("opponent depth", self.depth, &(-0.5..=0.5))
    }
}

/// Time of the punch's full extension in `clip` and the fist's tip there (clip coordinates):
/// the frame in [`REACH_WINDOW_S`] whose fist tip is furthest along the clip's first heading.
fn full_extension(character: &Character, clip: &Clip) -> (f32, Vec3) {
    let first = clip.poses()[0];
    let forward = Quat::from_rotation_y(heading_yaw(first.rotations[0])) * Vec3::Z;
    let tip = |pose: &Pose| {
        let t = forward_kinematics(character, pose)[FIST.index()];
        t.transform_point(character.tips[FIST.index()])
    };
    let mut best = (REACH_WINDOW_S.0, f32::NEG_INFINITY, Vec3::ZERO);
    for (f, pose) in clip.poses().iter().enumerate() {
        let t = f as f32 / clip.fps();
        if t < REACH_WINDOW_S.0 || t > REACH_WINDOW_S.1 {
            continue;
        }
        let p = tip(pose);
        let reach = (p - first.root_position).dot(forward);
        if reach > best.1 {
            best = (t, reach, p);
        }
    }
    (best.0, best.2)
}

/// Where the punch clip goes: a turn about +Y and a ground shift of its poses, and the time
/// of its full extension.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PunchPlacement {
    pub turn: Quat,
    pub shift: Vec3,
    pub reach_time: f32,
}

/// Places `clip` (the punch) so that its fist reaches `target_at(reach time)` from the side
/// `opponent.azimuth` of `target_heading_at(reach time)` (a yaw; times are seconds from the
/// punch's start).
pub fn punch_placement(
    character: &Character,
    clip: &Clip,
    opponent: &Opponent,
    target_at: impl Fn(f32) -> Vec3,
    target_heading_at: impl Fn(f32) -> f32,
) -> PunchPlacement {
    let (reach_time, fist) = full_extension(character, clip);
    let aim = target_at(reach_time);
    // From the target toward where the opponent stands; the opponent faces back along it.
    let side = Quat::from_rotation_y(target_heading_at(reach_time) + opponent.azimuth.to_radians())
        * Vec3::Z;
    let facing = (-side).x.atan2((-side).z);
    let clip_yaw = heading_yaw(clip.sample(reach_time).rotations[0]);
    let turn = Quat::from_rotation_y(facing - clip_yaw);
    let goal = aim - side * opponent.depth;
    let mut shift = goal - turn * fist;
    shift.y = 0.0;
    PunchPlacement {
        turn,
        shift,
        reach_time,
    }
}
