//! Left↔right mirroring: reflection across the sagittal plane x = 0, swapping left and right
//! bodies. Exact in body space because the character is symmetric
//! ([`crate::character::RestSkeleton::symmetrized`]).

use crate::character::Body;
use crate::motion::{Clip, Pose};
use glam::{Quat, Vec3};

/// Reflects a rotation across the plane x = 0: (x, y, z, w) → (x, −y, −z, w).
pub fn mirror_rotation(q: Quat) -> Quat {
    Quat::from_xyzw(q.x, -q.y, -q.z, q.w)
}

/// The mirror image of a pose. An involution: `mirror_pose(&mirror_pose(p)) == p`.
pub fn mirror_pose(pose: &Pose) -> Pose {
    let r = pose.root_position;
    Pose {
        root_position: Vec3::new(-r.x, r.y, r.z),
        rotations: std::array::from_fn(|i| {
            mirror_rotation(pose.rotations[Body::ALL[i].mirror().index()])
        }),
    }
}

/// The mirror image of a clip (same name and fps).
pub fn mirror_clip(clip: &Clip) -> Clip {
    Clip::from_parts(
        clip.name.clone(),
        clip.fps(),
        clip.poses().iter().map(mirror_pose).collect(),
    )
}
