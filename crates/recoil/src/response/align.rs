//! Time alignment between a simulation track S and a reaction clip M (DESIGN step 5).
//!
//! The window error
//! D(fs, fm) = Σ_{i<W} w_i Σ_b ( w_p,b ‖p_b(S, fs+i) − p_b(M', fm+i)‖ + w_θ,b ∠(θ_b(S, fs+i), θ_b(M', fm+i)) )
//! where M' is M moved on the ground plane and turned about +Y so that its root at fm lies on
//! the simulation's root at fs, facing the same way. Frames may be fractional: body data is
//! interpolated between frames (positions linearly, rotations by normalised lerp).
//!
//! - [`exhaustive`]: every fs × fm (the Zordan et al. 2005 search and the offline labeller).
//! - [`optimised`]: the paper's §4.2 — a sparse grid visited with fs early first, cut when a
//!   row brings no improvement, then BFGS on continuous (fs, fm) from the best grid points.

use crate::character::{BODY_COUNT, Character};
use crate::motion::heading::{faces_down, ground_yaw};
use crate::motion::pose::rotation_angle_between;
use crate::motion::{Pose, forward_kinematics};
use crate::response::bfgs::{BfgsConfig, Differences, minimize};
use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

/// Version of the alignment's arithmetic (D, the searches, BFGS): datasets record it (through
/// their labeller hash), so rows labelled by other code are not mixed with new ones. Bump it
/// whenever a change moves any D or search result.
pub const ALIGNMENT_VERSION: u32 = 5;

/// Why an alignment cannot be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AlignError {
    #[error("{what} has {frames} frames, fewer than the {window}-frame window")]
    TooShort {
        what: String,
        frames: usize,
        window: usize,
    },
    #[error("{what} holds a non-finite value at frame {frame}")]
    NonFinite { what: String, frame: usize },
    #[error("the window must be at least 1 frame and the weights as many as its frames ({0})")]
    BadWindow(String),
    #[error("there is nothing to align with: no clips")]
    NoClips,
    #[error("the frame rate must be positive and finite, not {0}")]
    BadRate(f32),
}

/// Weights of the window error, documented defaults below.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WindowConfig {
    /// Window length W, frames.
    pub window: usize,
    /// Weight of each window frame i < W (dimensionless).
    pub frame_weights: Vec<f32>,
    /// Weight of each body's position error, per metre.
    pub position_weights: [f32; BODY_COUNT],
    /// Weight of each body's orientation error, per radian.
    pub angle_weights: [f32; BODY_COUNT],
    /// Weight of each body's linear velocity error, per m/s (an extension of the paper's D:
    /// the direction a hit pushes the body is what tells a step back from a step forward, and
    /// positions alone see it only through the drift within the window).
    pub velocity_weights: [f32; BODY_COUNT],
}

/// Default window, frames: 1/3 s at 30 fps, the span of a transition.
pub const DEFAULT_WINDOW: usize = 10;
/// Default position weight, per metre, every body alike.
pub const DEFAULT_POSITION_WEIGHT: f32 = 1.0;
/// Default orientation weight, per radian: 0.2 m of position error counts as much as one
/// radian of turn, so a body 20 cm off and one turned 57° weigh the same.
pub const DEFAULT_ANGLE_WEIGHT: f32 = 0.2;

/// Default velocity weight, per m/s: 1 m/s of velocity error counts as much as 30 cm of
/// position error (a 5 kg ball at 8 m/s changes the trunk's speed by ≈ 0.6 m/s).
pub const DEFAULT_VELOCITY_WEIGHT: f32 = 0.3;

impl Default for WindowConfig {
    /// W = 10 frames, uniform frame weights 1/W, every body weighted alike.
    fn default() -> Self {
        WindowConfig {
            window: DEFAULT_WINDOW,
            frame_weights: vec![1.0 / DEFAULT_WINDOW as f32; DEFAULT_WINDOW],
            position_weights: [DEFAULT_POSITION_WEIGHT; BODY_COUNT],
            angle_weights: [DEFAULT_ANGLE_WEIGHT; BODY_COUNT],
            velocity_weights: [DEFAULT_VELOCITY_WEIGHT; BODY_COUNT],
        }
    }
}

/// Largest valid [`WindowConfig::window`], frames.
pub const MAX_WINDOW: usize = 1000;

impl WindowConfig {
    /// A window of 1 to [`MAX_WINDOW`] frames, one weight per frame, every weight finite and
    /// not negative.
    pub fn validate(&self) -> Result<(), AlignError> {
        if self.window == 0 || self.window > MAX_WINDOW || self.frame_weights.len() != self.window {
            return Err(AlignError::BadWindow(format!(
                "window {}, {} weights",
                self.window,
                self.frame_weights.len()
            )));
        }
        let weights = self.frame_weights.iter().chain(
            self.position_weights
                .iter()
                .chain(&self.angle_weights)
                .chain(&self.velocity_weights),
        );
        if let Some(w) = weights.copied().find(|w| !(w.is_finite() && *w >= 0.0)) {
            return Err(AlignError::BadWindow(format!(
                "weight {w} (every weight must be finite and not negative)"
            )));
        }
        Ok(())
    }
}

/// Per-frame body data of a motion, precomputed once (struct of arrays: frame-major
/// `BODY_COUNT` entries per frame): world positions (metres), linear velocities (m/s, central
/// differences) and rotations of every body, and the root's ground-plane position and
/// [`ground_yaw`].
#[derive(Clone, Debug, PartialEq)]
pub struct MotionFeatures {
    pub name: String,
    positions: Vec<Vec3>,
    velocities: Vec<Vec3>,
    rotations: Vec<Quat>,
    root: Vec<Vec3>,
    yaw: Vec<f32>,
    /// Where an alignment may join this motion (see [`MotionFeatures::with_join`]).
    join: JoinSpan,
}

/// Where an alignment may join a motion: its window starts at frame `first` or later and
/// leaves at least `tail` frames of the motion from there (a reaction clip's standing lead-in
/// and its settled end are not joined). Both 0: anywhere.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct JoinSpan {
    pub first: usize,
    pub tail: usize,
}

impl MotionFeatures {
    /// Body data of `poses`, played at `fps`, on `character`.
    pub fn new(
        name: &str,
        character: &Character,
        poses: &[Pose],
        fps: f32,
    ) -> Result<MotionFeatures, AlignError> {
        if !(fps.is_finite() && fps > 0.0) {
            return Err(AlignError::BadRate(fps));
        }
        if let Some(frame) = poses.iter().position(|p| !p.is_finite()) {
            return Err(AlignError::NonFinite {
                what: name.to_string(),
                frame,
            });
        }
        let mut f = MotionFeatures {
            name: name.to_string(),
            positions: Vec::with_capacity(poses.len() * BODY_COUNT),
            velocities: Vec::with_capacity(poses.len() * BODY_COUNT),
            rotations: Vec::with_capacity(poses.len() * BODY_COUNT),
            root: Vec::with_capacity(poses.len()),
            yaw: Vec::with_capacity(poses.len()),
            join: JoinSpan::default(),
        };
        for pose in poses {
            for t in forward_kinematics(character, pose) {
                f.positions.push(t.position);
                f.rotations.push(t.rotation);
            }
            f.root
                .push(Vec3::new(pose.root_position.x, 0.0, pose.root_position.z));
            f.yaw.push(ground_yaw(pose.rotations[0]));
        }
        let n = poses.len();
        for i in 0..n {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            let dt = (b - a).max(1) as f32 / fps;
            for body in 0..BODY_COUNT {
                let d = f.positions[b * BODY_COUNT + body] - f.positions[a * BODY_COUNT + body];
                f.velocities.push(d / dt);
            }
        }
        Ok(f)
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.root.len()
    }

    /// How the motion lies at frame `f` (the nearest frame, clamped): `Some(true)` face down,
    /// `Some(false)` face up ([`faces_down`]), `None` with the pelvis at or above `height` m
    /// (or no frames).
    pub fn lying_way(&self, f: f32, height: f32) -> Option<bool> {
        if self.frames() == 0 {
            return None;
        }
        let (i, u) = self.at(f);
        let i = (i + usize::from(u >= 0.5)).min(self.frames() - 1);
        let pelvis = i * BODY_COUNT;
        (self.positions[pelvis].y < height).then(|| faces_down(self.rotations[pelvis]))
    }

    /// The same data, joined only within `join`.
    pub fn with_join(mut self, join: JoinSpan) -> MotionFeatures {
        self.join = join;
        self
    }

    /// The frames a `window`-frame alignment window may start at, first and last (the
    /// [`JoinSpan`] narrowed to fit; never empty when the motion holds a window).
    pub fn join_frames(&self, window: usize) -> (usize, usize) {
        // A motion shorter than its tail: the earliest window.
        let last = self.frames().saturating_sub(window.max(self.join.tail));
        (self.join.first.min(last), last)
    }

    /// Frame `f` (fractional, clamped) as (integer frame, blend to the next).
    fn at(&self, f: f32) -> (usize, f32) {
        let last = self.frames() - 1;
        let f = f.clamp(0.0, last as f32);
        let i = (f.floor() as usize).min(last.saturating_sub(1));
        (i, if last == 0 { 0.0 } else { f - i as f32 })
    }

    /// Body `b`'s position, velocity and rotation at frame `i` + `u` (0 ≤ u < 1, from
    /// [`MotionFeatures::at`]): linear interpolation, rotations normalised-lerped (within a
    /// frame the two rotations differ by a few degrees, where nlerp and slerp agree to 1e-4 rad).
    #[inline]
    fn body(&self, i: usize, u: f32, b: usize) -> (Vec3, Vec3, Quat) {
        let a = i * BODY_COUNT + b;
        let (p, v, q) = (self.positions[a], self.velocities[a], self.rotations[a]);
        if u == 0.0 {
            return (p, v, q);
        }
        let c = a + BODY_COUNT;
        (
            p.lerp(self.positions[c], u),
            v.lerp(self.velocities[c], u),
            q.lerp(self.rotations[c], u),
        )
    }

    /// The root's ground-plane position and heading yaw at frame `f` (interpolated).
    pub fn anchor(&self, f: f32) -> (Vec3, f32) {
        let (i, u) = self.at(f);
        let j = (i + 1).min(self.frames() - 1);
        let mut dyaw = self.yaw[j] - self.yaw[i];
        dyaw =
            (dyaw + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI;
        (self.root[i].lerp(self.root[j], u), self.yaw[i] + u * dyaw)
    }
}

/// A turn about +Y and a shift on the ground: how a clip is placed onto a simulation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GroundTransform {
    pub turn: Quat,
    pub shift: Vec3,
}

impl GroundTransform {
    /// The transform taking the clip anchor `m` (ground position, yaw) onto the simulation
    /// anchor `s`.
    pub fn between(s: (Vec3, f32), m: (Vec3, f32)) -> GroundTransform {
        let turn = Quat::from_rotation_y(s.1 - m.1);
        GroundTransform {
            turn,
            shift: s.0 - turn * m.0,
        }
    }

    /// `pose` placed by the transform.
    pub fn apply(&self, pose: &Pose) -> Pose {
        let mut out = *pose;
        out.root_position = self.turn * pose.root_position + self.shift;
        out.rotations[0] = (self.turn * pose.rotations[0]).normalize();
        out
    }
}

/// A turn about +Y by a yaw (radians), in the form the window error applies to every body of
/// every window frame: a few multiplies where a general quaternion rotation of a vector costs
/// three times as many (`cargo bench --bench align`).
#[derive(Clone, Copy, Debug)]
struct YawTurn {
    cos: f32,
    sin: f32,
    half_cos: f32,
    half_sin: f32,
}

impl YawTurn {
    fn new(yaw: f32) -> YawTurn {
        let (sin, cos) = yaw.sin_cos();
        let (half_sin, half_cos) = (0.5 * yaw).sin_cos();
        YawTurn {
            cos,
            sin,
            half_cos,
            half_sin,
        }
    }

    /// `v` turned.
    #[inline]
    fn vec(&self, v: Vec3) -> Vec3 {
        Vec3::new(
            self.cos * v.x + self.sin * v.z,
            v.y,
            self.cos * v.z - self.sin * v.x,
        )
    }

    /// The rotation `q` turned (the turn's quaternion times `q`).
    #[inline]
    fn quat(&self, q: Quat) -> Quat {
        let (c, s) = (self.half_cos, self.half_sin);
        Quat::from_xyzw(
            c * q.x + s * q.z,
            c * q.y + s * q.w,
            c * q.z - s * q.x,
            c * q.w - s * q.y,
        )
    }
}

/// The window error D(fs, fm) between the simulation `s` and the clip `m` (see the module docs).
pub fn window_error(
    s: &MotionFeatures,
    m: &MotionFeatures,
    fs: f32,
    fm: f32,
    config: &WindowConfig,
) -> f32 {
    sampled_window_error(s, m, fs, fm, config, 1)
}

/// D(fs, fm) estimated from every `stride`-th window frame, their weights scaled by `stride`
/// (1: D itself, bit for bit): the optimised search's grid ranks its points by it.
pub fn sampled_window_error(
    s: &MotionFeatures,
    m: &MotionFeatures,
    fs: f32,
    fm: f32,
    config: &WindowConfig,
    stride: usize,
) -> f32 {
    let ((s_root, s_yaw), (m_root, m_yaw)) = (s.anchor(fs), m.anchor(fm));
    let turn = YawTurn::new(s_yaw - m_yaw);
    let shift = s_root - turn.vec(m_root);
    let stride = stride.max(1);
    let scale = stride as f32;
    let mut d = 0.0;
    for (i, w) in config.frame_weights.iter().enumerate().step_by(stride) {
        let (si, su) = s.at(fs + i as f32);
        let (mi, mu) = m.at(fm + i as f32);
        let mut frame = 0.0;
        for b in 0..BODY_COUNT {
            let (sp, sv, sq) = s.body(si, su, b);
            let (mp, mv, mq) = m.body(mi, mu, b);
            frame += config.position_weights[b] * sp.distance(turn.vec(mp) + shift)
                + config.velocity_weights[b] * sv.distance(turn.vec(mv))
                + config.angle_weights[b] * rotation_angle_between(sq, turn.quat(mq));
        }
        d += w * scale * frame;
    }
    d
}

/// The best alignment of one clip.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Alignment {
    /// Index of the clip among those searched.
    pub clip: usize,
    /// Simulation frame (fractional after refinement).
    pub fs: f32,
    /// Clip frame.
    pub fm: f32,
    /// Window error there.
    pub error: f32,
}

fn check_lengths(
    s: &MotionFeatures,
    clips: &[MotionFeatures],
    config: &WindowConfig,
) -> Result<(), AlignError> {
    config.validate()?;
    if clips.is_empty() {
        return Err(AlignError::NoClips);
    }
    for f in std::iter::once(s).chain(clips) {
        if f.frames() < config.window {
            return Err(AlignError::TooShort {
                what: f.name.clone(),
                frames: f.frames(),
                window: config.window,
            });
        }
    }
    Ok(())
}

/// Every clip × every fs in `fs_span` (clamped to the track) × every fm: the best alignment of
/// each clip, in clip order.
pub fn exhaustive(
    s: &MotionFeatures,
    clips: &[MotionFeatures],
    fs_span: std::ops::RangeInclusive<usize>,
    config: &WindowConfig,
) -> Result<Vec<Alignment>, AlignError> {
    check_lengths(s, clips, config)?;
    let fs_last = (*fs_span.end()).min(s.frames() - config.window);
    let fs_first = (*fs_span.start()).min(fs_last);
    Ok(clips
        .iter()
        .enumerate()
        .map(|(k, m)| {
            let mut best = Alignment {
                clip: k,
                fs: 0.0,
                fm: 0.0,
                error: f32::INFINITY,
            };
            let (fm_first, fm_last) = m.join_frames(config.window);
            for fs in fs_first..=fs_last {
                for fm in fm_first..=fm_last {
                    let e = window_error(s, m, fs as f32, fm as f32, config);
                    if e < best.error {
                        best = Alignment {
                            clip: k,
                            fs: fs as f32,
                            fm: fm as f32,
                            error: e,
                        };
                    }
                }
            }
            best
        })
        .collect())
}

/// Difference step of the BFGS gradient, frames: wide enough to see past the kinks
/// of frame interpolation.
pub const BFGS_GRADIENT_STEP_FRAMES: f64 = 0.25;

/// Default most BFGS iterations per refined start: D is kinked (a sum of norms over interpolated
/// frames), so progress after a few steps is noise (4 and 12 gave the same regret on 67
/// scenarios, 4 at two thirds of the cost).
pub const BFGS_MAX_ITERATIONS: usize = 4;
/// Default BFGS gradient differences: forward, one evaluation per variable where central
/// differences take two (the gradient was four fifths of BFGS's evaluations). `recoil bench`
/// side by side with central: the optimised search 0.61 → 0.42 ms (106× → 128× against the
/// exhaustive one), regret p95 3.1 → 2.8 % (50 walk impacts, seed 0); 150 impacts on seeds 3
/// and 4: p95 11.0 → 11.1 % and 9.3 → 9.3 %, median 0.0 / 0.1 → 0.0 / 0.0 %.
pub const BFGS_DIFFERENCES: Differences = Differences::Forward;
/// Most line-search halvings per BFGS iteration.
pub const BFGS_MAX_BACKTRACKS: usize = 8;
/// BFGS stops when an iteration gains less than this fraction of D.
pub const BFGS_VALUE_TOLERANCE: f64 = 1e-4;

/// Default rows without improvement before the early cut: with one, a reaction that matches
/// only after the body has moved (a fall forward 0.8 s after a hit from behind) is cut off
/// behind an unlucky row in between (p95 regret 51 % instead of 16 % on 67 walk impacts).
pub const DEFAULT_PATIENCE: usize = 3;
/// Default grid step, frames. The paper's 10 misses narrow basins: on 67 walk impacts (top-1
/// SVM, 2 starts) p95 regret 13.6 % at 10 frames, 5.2 % at 8, for 10 % more time.
pub const DEFAULT_GRID_STEP: usize = 8;
/// Default [`SearchConfig::polish_radius`]: the 3 × 3 whole frames around the result. `recoil
/// bench` side by side with 0 (the nearest whole frame only, 8 evaluations fewer): regret
/// median 0.0 → 0.2–0.5 % and p95 9.3 → 10.2 % (150 impacts, seed 4) for 5 % of the time.
pub const DEFAULT_POLISH_RADIUS: usize = 1;
/// Default [`SearchConfig::grid_stride`]: every other window frame (the grid only picks BFGS's
/// starts; BFGS and the polish use the whole window). `recoil bench` side by side with 1: the
/// optimised search 0.42 → 0.38 ms (128× → 145× against the exhaustive one), regret the same
/// (p95 2.8 %, 11.1 %, 9.3 % on 50 impacts seed 0 and 150 on seeds 3 and 4); at 3, 153–160×
/// but p95 10.5 % on seed 4; at 5, p95 3.6 % on seed 0.
pub const DEFAULT_GRID_STRIDE: usize = 2;
/// Default BFGS starts (the best grid points): a second start halves the p95 regret
/// (19.9 → 11.7 % on 71 other impacts) for 17 % more time.
pub const DEFAULT_REFINED_STARTS: usize = 2;

/// Knobs of [`optimised`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SearchConfig {
    /// Grid step on both axes, frames.
    pub grid_step: usize,
    /// Stop the grid when rows (one fs each) bring no improvement.
    pub early_cut: bool,
    /// How many rows in a row must bring no improvement before the early cut (≥ 1).
    pub patience: usize,
    /// Number of best grid points refined by BFGS.
    pub refined_starts: usize,
    /// Most BFGS iterations per refined start.
    pub bfgs_iterations: usize,
    /// How BFGS differences its numerical gradient.
    pub bfgs_differences: Differences,
    /// The grid ranks its points by every this many window frames (1: the whole window).
    pub grid_stride: usize,
    /// The result is polished on the whole frames within this many frames of it on both axes
    /// (0: the nearest whole frame only).
    pub polish_radius: usize,
}

impl Default for SearchConfig {
    /// A grid of [`DEFAULT_GRID_STEP`] frames (the paper: 10), early cut on after
    /// [`DEFAULT_PATIENCE`] rows, the [`DEFAULT_REFINED_STARTS`] best grid points refined by at
    /// most [`BFGS_MAX_ITERATIONS`] BFGS iterations each.
    fn default() -> Self {
        SearchConfig {
            grid_step: DEFAULT_GRID_STEP,
            early_cut: true,
            patience: DEFAULT_PATIENCE,
            refined_starts: DEFAULT_REFINED_STARTS,
            bfgs_iterations: BFGS_MAX_ITERATIONS,
            bfgs_differences: BFGS_DIFFERENCES,
            grid_stride: DEFAULT_GRID_STRIDE,
            polish_radius: DEFAULT_POLISH_RADIUS,
        }
    }
}

/// The paper's optimised alignment of one clip: grid, early cut, BFGS (see the module docs).
pub fn optimised(
    s: &MotionFeatures,
    m: &MotionFeatures,
    clip: usize,
    fs_span: std::ops::RangeInclusive<usize>,
    config: &WindowConfig,
    search: &SearchConfig,
) -> Result<Alignment, AlignError> {
    check_lengths(s, std::slice::from_ref(m), config)?;
    let fs_last = (*fs_span.end()).min(s.frames() - config.window);
    let fs_first = (*fs_span.start()).min(fs_last);
    let (fm_first, fm_last) = m.join_frames(config.window);
    let step = search.grid_step.max(1);
    let mut grid: Vec<Alignment> = Vec::new();
    let mut best = f32::INFINITY;
    let mut idle_rows = 0;
    let mut fs = fs_first;
    loop {
        let mut row_best = f32::INFINITY;
        let mut fm = fm_first;
        loop {
            let e = sampled_window_error(s, m, fs as f32, fm as f32, config, search.grid_stride);
            grid.push(Alignment {
                clip,
                fs: fs as f32,
                fm: fm as f32,
                error: e,
            });
            row_best = row_best.min(e);
            if fm == fm_last {
                break;
            }
            fm = (fm + step).min(fm_last);
        }
        if row_best < best {
            best = row_best;
            idle_rows = 0;
        } else {
            idle_rows += 1;
        }
        if (search.early_cut && idle_rows >= search.patience.max(1)) || fs == fs_last {
            break;
        }
        fs = (fs + step).min(fs_last);
    }
    grid.sort_by(|a, b| a.error.total_cmp(&b.error));
    let bfgs = BfgsConfig {
        gradient_step: BFGS_GRADIENT_STEP_FRAMES,
        max_iterations: search.bfgs_iterations,
        max_backtracks: BFGS_MAX_BACKTRACKS,
        value_tolerance: BFGS_VALUE_TOLERANCE,
        differences: search.bfgs_differences,
        ..BfgsConfig::default()
    };
    let lower = [fs_first as f64, fm_first as f64];
    let upper = [fs_last as f64, fm_last as f64];
    let f = |x: &[f64; 2]| window_error(s, m, x[0] as f32, x[1] as f32, config) as f64;
    // The grid's errors may be sampled ones: the result is the best refined D.
    let mut out = Alignment {
        error: f32::INFINITY,
        ..grid[0]
    };
    for start in grid.iter().take(search.refined_starts.max(1)) {
        let r = minimize(f, [start.fs as f64, start.fm as f64], lower, upper, &bfgs);
        if (r.value as f32) < out.error {
            out = Alignment {
                clip,
                fs: r.x[0] as f32,
                fm: r.x[1] as f32,
                error: r.value as f32,
            };
        }
    }
    // D is a sum of norms, kinked at exact matches (which sit on whole frames when the track is
    // a replay of the clip): polish on the whole frames around the result.
    let (fs0, fm0) = (out.fs.round() as i64, out.fm.round() as i64);
    let r = search.polish_radius as i64;
    for dfs in -r..=r {
        for dfm in -r..=r {
            let (a, b) = (fs0 + dfs, fm0 + dfm);
            if a < fs_first as i64
                || a > fs_last as i64
                || b < fm_first as i64
                || b > fm_last as i64
            {
                continue;
            }
            let e = window_error(s, m, a as f32, b as f32, config);
            if e < out.error {
                out = Alignment {
                    clip,
                    fs: a as f32,
                    fm: b as f32,
                    error: e,
                };
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The cheap turn is the quaternion turn about +Y, on vectors and rotations.
    #[test]
    fn yaw_turn_is_the_quaternion_turn() {
        for k in 0..40 {
            let yaw = -7.0 + 0.37 * k as f32;
            let (turn, q) = (YawTurn::new(yaw), Quat::from_rotation_y(yaw));
            let v = Vec3::new(0.3 * k as f32 - 2.0, 1.1, 0.7 - 0.05 * k as f32);
            let r = Quat::from_euler(glam::EulerRot::XYZ, 0.1 * k as f32, 0.4, -0.2).normalize();
            assert!((turn.vec(v) - q * v).length() < 1e-5, "vector at yaw {yaw}");
            let (a, b) = (turn.quat(r), q * r);
            assert!(
                (a - b).length() < 1e-6 || (a + b).length() < 1e-6,
                "rotation at yaw {yaw}"
            );
        }
    }
}
