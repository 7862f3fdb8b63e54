//! The heading frame ([conventions](crate#conventions)): origin at the pelvis projected on the
//! ground, +Z along the pelvis' forward direction projected on the ground.

use glam::{Quat, Vec3};

/// Below this horizontal length the pelvis' forward axis is treated as vertical and its up
/// axis gives the heading instead (a character lying flat).
const VERTICAL_FORWARD_EPS: f32 = 1e-3;

/// The heading frame of a pose: ground-plane origin and yaw about +Y (radians, 0 = facing +Z).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeadingFrame {
    pub origin: Vec3,
    pub yaw: f32,
}

impl HeadingFrame {
    /// The heading frame of a root at `root_position` with world rotation `root_rotation`.
    pub fn from_root(root_position: Vec3, root_rotation: Quat) -> HeadingFrame {
        HeadingFrame {
            origin: Vec3::new(root_position.x, 0.0, root_position.z),
            yaw: heading_yaw(root_rotation),
        }
    }

    /// The frame's rotation (yaw about +Y).
    pub fn rotation(&self) -> Quat {
        Quat::from_rotation_y(self.yaw)
    }

    /// A world point in heading-frame coordinates.
    pub fn to_local_point(&self, p: Vec3) -> Vec3 {
        self.rotation().inverse() * (p - self.origin)
    }

    /// A world direction (velocity, axis) in heading-frame coordinates.
    pub fn to_local_vector(&self, v: Vec3) -> Vec3 {
        self.rotation().inverse() * v
    }

    /// A world rotation in heading-frame coordinates.
    pub fn to_local_rotation(&self, q: Quat) -> Quat {
        self.rotation().inverse() * q
    }

    /// A heading-frame point back in world coordinates.
    pub fn to_world_point(&self, p: Vec3) -> Vec3 {
        self.origin + self.rotation() * p
    }
}

/// Yaw (radians, about +Y, 0 = facing +Z) of the pelvis' forward axis projected on the ground.
pub fn heading_yaw(root_rotation: Quat) -> f32 {
    let mut f = root_rotation * Vec3::Z;
    if f.x.hypot(f.z) < VERTICAL_FORWARD_EPS {
        f = root_rotation * Vec3::Y;
    }
    f.x.atan2(f.z)
}

/// Yaw (radians, about +Y, 0 = facing +Z) of where a body faces on the ground, continuous from
/// standing to lying: the pelvis' forward axis projected on the ground, continued — as that
/// axis tips toward the vertical — by the direction of the head (the pelvis' up axis, reversed
/// when lying face up, so that a fall keeps the heading it had standing). The anchor that
/// places one motion onto another ([`crate::response::align`], the runtime's transitions):
/// [`heading_yaw`] turns by up to 180° within a frame when a lying pelvis' forward axis
/// crosses the vertical, and every blend placed by it swung the whole body round.
pub fn ground_yaw(root_rotation: Quat) -> f32 {
    let f = root_rotation * Vec3::Z;
    let u = root_rotation * Vec3::Y;
    let level = f.x.hypot(f.z);
    let toward_head = if faces_down(root_rotation) { 1.0 } else { -1.0 };
    let v = Vec3::new(f.x, 0.0, f.z) + (1.0 - level) * toward_head * Vec3::new(u.x, 0.0, u.z);
    v.x.atan2(v.z)
}

/// True when the pelvis' forward axis (`root_rotation` · +Z) points at or below the horizon:
/// a body lying this way lies face down.
pub fn faces_down(root_rotation: Quat) -> bool {
    (root_rotation * Vec3::Z).y <= 0.0
}

/// Yaw (radians, about +Y, 0 = toward +Z) of the pelvis' up axis projected on the ground: the
/// direction of the head of a body lying down, face up or face down alike (where
/// [`ground_yaw`] reads a face-up body by its feet).
pub fn head_yaw(root_rotation: Quat) -> f32 {
    let up = root_rotation * Vec3::Y;
    up.x.atan2(up.z)
}
