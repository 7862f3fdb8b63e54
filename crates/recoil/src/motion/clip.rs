//! A clip: a named sequence of poses at a fixed frame rate, sampled at any time.

use crate::character::{BODY_COUNT, Character};
use crate::motion::{Pose, forward_kinematics};
use glam::Vec3;
use serde::Serialize;

/// Why a clip could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClipError {
    #[error("clip '{0}' has no frames")]
    Empty(String),
    #[error("clip '{name}': frame rate {fps} is not a finite positive number of frames per second")]
    BadFps { name: String, fps: f32 },
    #[error("clip '{name}': frame {frame} holds a non-finite value")]
    NonFinite { name: String, frame: usize },
    #[error("clip '{name}': span {start}–{end} s is empty or outside the clip (0–{duration} s)")]
    BadSpan {
        name: String,
        start: f32,
        end: f32,
        duration: f32,
    },
}

/// Linear and angular velocity of a body: `linear` of its centre of mass (m/s, world),
/// `angular` (rad/s, world axis × rate).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct BodyVelocity {
    pub linear: Vec3,
    pub angular: Vec3,
}

/// A named motion: poses sampled every `1 / fps` seconds, frame 0 at t = 0. Rotations of
/// consecutive frames lie in the same quaternion hemisphere (q · q_prev ≥ 0).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Clip {
    /// The clip's name.
    pub name: String,
    fps: f32,
    poses: Vec<Pose>,
}

impl Clip {
    /// A clip from poses; fails on no poses, a bad fps or non-finite values. Makes quaternion
    /// hemispheres consistent frame to frame.
    pub fn new(name: impl Into<String>, fps: f32, mut poses: Vec<Pose>) -> Result<Clip, ClipError> {
        let name = name.into();
        if poses.is_empty() {
            return Err(ClipError::Empty(name));
        }
        if !(fps.is_finite() && fps > 0.0) {
            return Err(ClipError::BadFps { name, fps });
        }
        if let Some(frame) = poses.iter().position(|p| !p.is_finite()) {
            return Err(ClipError::NonFinite { name, frame });
        }
        for f in 1..poses.len() {
            let prev = poses[f - 1];
            for (q, p) in poses[f].rotations.iter_mut().zip(prev.rotations) {
                if q.dot(p) < 0.0 {
                    *q = -*q;
                }
            }
        }
        Ok(Clip { name, fps, poses })
    }

    /// Internal constructor for data already known valid (derived from a valid clip).
    pub(crate) fn from_parts(name: String, fps: f32, poses: Vec<Pose>) -> Clip {
        Clip { name, fps, poses }
    }

    /// Frames per second.
    pub fn fps(&self) -> f32 {
        self.fps
    }

    /// Seconds between frames.
    pub fn frame_time(&self) -> f32 {
        1.0 / self.fps
    }

    /// The poses, one per frame.
    pub fn poses(&self) -> &[Pose] {
        &self.poses
    }

    /// Number of frames (≥ 1).
    pub fn frame_count(&self) -> usize {
        self.poses.len()
    }

    /// Time of the last frame, seconds.
    pub fn duration(&self) -> f32 {
        (self.poses.len() - 1) as f32 / self.fps
    }

    /// The pose at time `t` seconds: frames interpolated (root lerp, rotation slerp), `t`
    /// clamped to [0, duration].
    pub fn sample(&self, t: f32) -> Pose {
        self.sample_frame(t * self.fps)
    }

    /// The pose at fractional frame `f`, clamped to [0, frame_count − 1].
    pub fn sample_frame(&self, f: f32) -> Pose {
        let last = self.poses.len() - 1;
        let f = if f.is_nan() {
            0.0
        } else {
            f.clamp(0.0, last as f32)
        };
        let i = (f.floor() as usize).min(last);
        let u = f - i as f32;
        if i == last || u == 0.0 {
            self.poses[i]
        } else {
            self.poses[i].interpolate(&self.poses[i + 1], u)
        }
    }

    /// The frames from `start` to `end` seconds (inclusive, rounded outward to frames).
    pub fn cut(&self, start: f32, end: f32) -> Result<Clip, ClipError> {
        let duration = self.duration();
        let bad = || ClipError::BadSpan {
            name: self.name.clone(),
            start,
            end,
            duration,
        };
        let (first, last) = span_frames(start, end, self.fps, self.poses.len()).ok_or_else(bad)?;
        Ok(Clip::from_parts(
            self.name.clone(),
            self.fps,
            self.poses[first..=last].to_vec(),
        ))
    }

    /// Finite-difference velocities of every body at time `t` (central difference over one
    /// frame; one-sided at the ends of the clip).
    pub fn body_velocities(&self, character: &Character, t: f32) -> [BodyVelocity; BODY_COUNT] {
        let h = 0.5 * self.frame_time();
        let t0 = (t - h).max(0.0);
        let t1 = (t + h).min(self.duration());
        let zero = BodyVelocity {
            linear: Vec3::ZERO,
            angular: Vec3::ZERO,
        };
        if t1 <= t0 {
            return [zero; BODY_COUNT];
        }
        let a = forward_kinematics(character, &self.sample(t0));
        let b = forward_kinematics(character, &self.sample(t1));
        let dt = t1 - t0;
        std::array::from_fn(|i| {
            let com = character.mass_properties[i].center_of_mass;
            let linear = (b[i].transform_point(com) - a[i].transform_point(com)) / dt;
            let mut dq = b[i].rotation * a[i].rotation.inverse();
            if dq.w < 0.0 {
                dq = -dq;
            }
            BodyVelocity {
                linear,
                angular: dq.to_scaled_axis() / dt,
            }
        })
    }

    /// Horizontal root displacement from the first to the last frame (metres, world).
    pub fn root_travel(&self) -> Vec3 {
        let d = self.poses[self.poses.len() - 1].root_position - self.poses[0].root_position;
        Vec3::new(d.x, 0.0, d.z)
    }
}

/// Frames `first..=last` covering the span `start`–`end` seconds of a motion of `frame_count`
/// frames at `fps` (rounded outward to frames, clamped to the motion); `None` when the span is
/// not finite, not increasing, or leaves fewer than two frames.
pub fn span_frames(start: f32, end: f32, fps: f32, frame_count: usize) -> Option<(usize, usize)> {
    if !(start.is_finite() && end.is_finite() && start >= 0.0 && end > start && frame_count > 0) {
        return None;
    }
    /// Tolerance (frames) so that spans written to two decimals land on the intended frames.
    const ROUNDING: f32 = 1e-3;
    let first = (start * fps + ROUNDING).floor() as usize;
    let last = ((end * fps - ROUNDING).ceil() as usize).min(frame_count - 1);
    (first < last).then_some((first, last))
}
