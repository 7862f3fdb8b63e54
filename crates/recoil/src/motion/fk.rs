//! Forward kinematics: a pose to the 14 body transforms.

use crate::character::{BODY_COUNT, Body, Character};
use crate::motion::Pose;
use glam::{Quat, Vec3};
use serde::Serialize;

/// A body's frame in the world: origin at its parent joint (metres), world rotation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct BodyTransform {
    pub position: Vec3,
    pub rotation: Quat,
}

impl BodyTransform {
    /// Maps a point from the body frame to the world.
    pub fn transform_point(&self, p: Vec3) -> Vec3 {
        self.position + self.rotation * p
    }
}

/// World transforms of all bodies for `pose` on `character` (parents come before children).
pub fn forward_kinematics(character: &Character, pose: &Pose) -> [BodyTransform; BODY_COUNT] {
    let mut out = [BodyTransform {
        position: Vec3::ZERO,
        rotation: Quat::IDENTITY,
    }; BODY_COUNT];
    for b in Body::ALL {
        let i = b.index();
        out[i] = match b.parent() {
            None => BodyTransform {
                position: pose.root_position,
                rotation: pose.rotations[i],
            },
            Some(p) => {
                let parent = out[p.index()];
                BodyTransform {
                    position: parent.transform_point(character.joint_offsets[i]),
                    rotation: (parent.rotation * pose.rotations[i]).normalize(),
                }
            }
        };
    }
    out
}

/// World centre of mass of the whole character (metres).
pub fn center_of_mass(character: &Character, transforms: &[BodyTransform; BODY_COUNT]) -> Vec3 {
    let mut sum = Vec3::ZERO;
    let mut mass = 0.0;
    for (t, m) in transforms.iter().zip(&character.mass_properties) {
        sum += t.transform_point(m.center_of_mass) * m.mass;
        mass += m.mass;
    }
    sum / mass
}
