//! The lookahead controller's targets (DESIGN step 6): from the decision instant to fs the
//! pose held at the decision slerps (ease in/out) toward the aligned clip frames
//! fm − (fs − f); from fs on, the clip itself.

use crate::motion::{Clip, Pose};
use crate::response::blend::eased_for_servos;

/// Lookahead targets toward one aligned clip. Frames are simulation frames after contact at
/// `fps` (fractional), clip frames into `clip`.
#[derive(Clone, Copy, Debug)]
pub struct Lookahead<'a> {
    /// The simulated pose at the decision instant.
    pub held: Pose,
    pub clip: &'a Clip,
    /// The decision instant, frames after contact.
    pub decision: f32,
    /// The alignment: simulation frame fs lines up with clip frame fm.
    pub fs: f32,
    pub fm: f32,
    /// Shortest ramp from the held pose to the clip, frames.
    pub ramp_frames: f32,
}

impl Lookahead<'_> {
    /// The target pose at simulation frame `f` (fractional, after contact), blended the way
    /// the servos measure joint angles ([`eased_for_servos`]).
    pub fn target_at_frame(&self, f: f32) -> Pose {
        let clip_pose = self.clip.sample_frame(self.fm - (self.fs - f));
        // The ramp lasts until fs, and at least a window: a choice at (or before) the decision
        // instant must not yank the servos onto the clip within a frame.
        let span = (self.fs - self.decision).max(self.ramp_frames);
        eased_for_servos(&self.held, &clip_pose, (f - self.decision) / span)
    }
}
