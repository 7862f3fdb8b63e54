//! The JSON form of a clip, for viewers and for checking other tools against recoil's forward
//! kinematics: per frame the pose (root position, local rotations) and every body's world
//! transform. Quaternions are `[x, y, z, w]`; positions metres; [conventions](crate#conventions).

use crate::character::{Body, Character};
use crate::motion::{Clip, forward_kinematics};
use serde::Serialize;

/// One frame of [`ClipJson`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FrameJson {
    /// Seconds from the clip's start.
    pub time_s: f32,
    pub root_position: [f32; 3],
    /// Local rotation per body (pelvis: world), interface order.
    pub rotations: Vec<[f32; 4]>,
    /// World position of each body's frame origin (its parent joint).
    pub body_positions: Vec<[f32; 3]>,
    /// World rotation of each body.
    pub body_rotations: Vec<[f32; 4]>,
}

/// A clip with its skeleton, ready to serialise.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ClipJson {
    pub name: String,
    pub fps: f32,
    /// Body names, interface order.
    pub bodies: Vec<&'static str>,
    /// Parent index per body (`null` for the pelvis).
    pub parents: Vec<Option<usize>>,
    /// Each body's joint offset in its parent's frame (the pelvis: rest root position).
    pub joint_offsets: Vec<[f32; 3]>,
    pub frames: Vec<FrameJson>,
}

/// The JSON form of `clip` on `character`.
pub fn clip_json(clip: &Clip, character: &Character) -> ClipJson {
    let frames = clip
        .poses()
        .iter()
        .enumerate()
        .map(|(f, pose)| {
            let world = forward_kinematics(character, pose);
            FrameJson {
                time_s: f as f32 / clip.fps(),
                root_position: pose.root_position.to_array(),
                rotations: pose.rotations.iter().map(|q| q.to_array()).collect(),
                body_positions: world.iter().map(|t| t.position.to_array()).collect(),
                body_rotations: world.iter().map(|t| t.rotation.to_array()).collect(),
            }
        })
        .collect();
    ClipJson {
        name: clip.name.clone(),
        fps: clip.fps(),
        bodies: Body::ALL.iter().map(|b| b.name()).collect(),
        parents: Body::ALL
            .iter()
            .map(|b| b.parent().map(Body::index))
            .collect(),
        joint_offsets: character
            .joint_offsets
            .iter()
            .map(|o| o.to_array())
            .collect(),
        frames,
    }
}
