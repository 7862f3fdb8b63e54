//! An opponent's fist: a second character playing the library's punch clip kinematically,
//! placed facing the target so that its right fist arrives at the target body's predicted
//! position at the punch's full extension. Only its arms collide (with the target's ragdoll).

use crate::character::{Body, Character, Shape};
use crate::motion::heading::heading_yaw;
use crate::motion::{BodyTransform, Clip, Pose, forward_kinematics};
use crate::physics::impact::{ScenarioError, body_of_collider, ragdoll_query, strike_contact};
use crate::physics::ragdoll::{GROUP_RAGDOLL, GROUP_STRIKER, World, shape_collider};
use glam::{Quat, Vec3};
use rapier3d::parry::query::ShapeCastOptions;
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

/// The opponent's bodies that collide: both arms.
pub const STRIKING_BODIES: [Body; 4] = [
    Body::UpperArmL,
    Body::ForearmL,
    Body::UpperArmR,
    Body::ForearmR,
];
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
        for (field, value, min, max) in [
            ("opponent azimuth", self.azimuth, -360.0, 360.0),
            ("opponent depth", self.depth, -0.5, 0.5),
        ] {
            if !value.is_finite() {
                return Err(ScenarioError::NotFinite { field, value });
            }
            if !(min..=max).contains(&value) {
                return Err(ScenarioError::OutOfRange {
                    field,
                    value,
                    min,
                    max,
                });
            }
        }
        Ok(())
    }
}

/// The opponent in a world: its clip, its placement, its colliding bodies.
#[derive(Clone, Debug)]
pub struct OpponentRig {
    clip: Clip,
    /// Yaw and ground-plane shift applied to the clip's poses.
    turn: Quat,
    shift: Vec3,
    bodies: Vec<(Body, RigidBodyHandle, ColliderHandle)>,
    /// Seconds from the start until full extension.
    pub reach_time: f32,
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
    let side =
        Quat::from_rotation_y(target_heading_at(reach_time) + opponent.azimuth.to_radians())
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

impl OpponentRig {
    /// Places `clip` (the punch) so that its fist reaches `target_at(reach time)` from the
    /// side `opponent.azimuth` of `target_heading_at(reach time)` (a yaw), and adds its arms to
    /// `world` as kinematic strikers.
    pub fn spawn(
        world: &mut World,
        character: &Character,
        clip: &Clip,
        opponent: &Opponent,
        target_at: impl Fn(f32) -> Vec3,
        target_heading_at: impl Fn(f32) -> f32,
    ) -> OpponentRig {
        let PunchPlacement {
            turn,
            shift,
            reach_time,
        } = punch_placement(character, clip, opponent, target_at, target_heading_at);
        let mut rig = OpponentRig {
            clip: clip.clone(),
            turn,
            shift,
            bodies: Vec::new(),
            reach_time,
        };
        let transforms = rig.transforms(character, 0.0);
        let groups = InteractionGroups::new(GROUP_STRIKER, GROUP_RAGDOLL, InteractionTestMode::And);
        for b in STRIKING_BODIES {
            let t = transforms[b.index()];
            let s = &mut world.state;
            let body = s.bodies.insert(
                RigidBodyBuilder::kinematic_position_based()
                    .pose(rapier3d::math::Pose::from_parts(t.position, t.rotation))
                    .can_sleep(false),
            );
            let collider = s.colliders.insert_with_parent(
                shape_collider(&character.shapes[b.index()]).collision_groups(groups),
                body,
                &mut s.bodies,
            );
            rig.bodies.push((b, body, collider));
        }
        rig
    }

    /// The opponent's placed pose `t` seconds after the start.
    pub fn pose(&self, t: f32) -> Pose {
        let mut pose = self.clip.sample(t);
        pose.root_position = self.turn * pose.root_position + self.shift;
        pose.rotations[0] = (self.turn * pose.rotations[0]).normalize();
        pose
    }

    fn transforms(
        &self,
        character: &Character,
        t: f32,
    ) -> [BodyTransform; crate::character::BODY_COUNT] {
        forward_kinematics(character, &self.pose(t))
    }

    /// Moves the striking bodies to where the punch is at time `t` (reached at the end of the
    /// next step).
    pub fn advance(&self, world: &mut World, character: &Character, t: f32) {
        let transforms = self.transforms(character, t);
        for (b, h, _) in &self.bodies {
            let p = transforms[b.index()];
            world.state.bodies[*h].set_next_kinematic_position(rapier3d::math::Pose::from_parts(
                p.position, p.rotation,
            ));
        }
    }

    /// The ragdoll body an arm will touch within `horizon` seconds moving as it moves between
    /// `t` and `t + horizon`.
    pub fn will_hit(
        &self,
        world: &World,
        character: &Character,
        t: f32,
        horizon: f32,
    ) -> Option<Body> {
        let s = &world.state;
        let later = self.transforms(character, t + horizon);
        let query = ragdoll_query(&world.state);
        for (b, h, c) in &self.bodies {
            let now = s.bodies[*h].translation();
            let velocity = (later[b.index()].position - now) / horizon;
            let collider = &s.colliders[*c];
            let options = ShapeCastOptions::with_max_time_of_impact(1.0);
            if let Some((hit, _)) = query.cast_shape(
                collider.position(),
                velocity * horizon,
                collider.shape(),
                options,
            ) {
                return body_of_collider(world, hit);
            }
        }
        None
    }

    /// Total contact impulse (N·s) between the arms and the ragdoll in the last step, and the
    /// body with the largest share.
    pub fn contact(&self, world: &World) -> (f32, Option<Body>) {
        let colliders: Vec<ColliderHandle> = self.bodies.iter().map(|(_, _, c)| *c).collect();
        strike_contact(world, &colliders)
    }

    /// The arms' shapes in world coordinates now (capsules; for pictures).
    pub fn shapes(&self, world: &World, character: &Character) -> Vec<Shape> {
        self.bodies
            .iter()
            .filter_map(|(b, h, _)| {
                let p = world.state.bodies[*h].position();
                match character.shapes[b.index()] {
                    Shape::Capsule { a, b, radius } => Some(Shape::Capsule {
                        a: p.translation + p.rotation * a,
                        b: p.translation + p.rotation * b,
                        radius,
                    }),
                    _ => None,
                }
            })
            .collect()
    }
}
