//! Motion data: poses, clips, forward kinematics, mirroring, the heading frame, BVH import and
//! export, and retargeting onto the character. See the crate's [conventions](crate#conventions).

pub mod bvh;
pub mod clean;
pub mod clip;
pub mod fk;
pub mod footlock;
#[cfg(feature = "gltf")]
pub mod gltf;
pub mod heading;
pub mod ik;
pub mod json;
pub mod mirror;
pub mod pose;
pub mod retarget;

pub use clip::{BodyVelocity, Clip, ClipError};
pub use fk::{BodyTransform, center_of_mass, forward_kinematics};
pub use heading::HeadingFrame;
pub use mirror::{mirror_clip, mirror_pose};
pub use pose::Pose;
