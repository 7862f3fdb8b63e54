//! Feature vectors of a simulated impact (DESIGN step 3): what the classifier sees.
//!
//! At each time slice after contact (0.0, 0.1, 0.2 s by default), in the heading frame at
//! contact ([conventions](crate#conventions)): for pelvis, stomach, chest and head — position
//! (m), orientation (rotation vector, rad), linear (m/s) and angular (rad/s) velocity; for both
//! feet — position, velocity and ground contact (0/1); the centre of mass' position and
//! velocity. 68 numbers per slice: the **full** vector. The **small** vector is a fixed subset of
//! [`SMALL_FEATURES`] terms of it.

use crate::character::Body;
use crate::motion::HeadingFrame;
use crate::physics::track::Track;
use glam::Vec3;
use serde::{Deserialize, Serialize};

/// Version of the feature definitions: bump it when a term's meaning changes, so models and
/// datasets made before refuse to load.
pub const FEATURE_LAYOUT_VERSION: u32 = 1;

/// Default time slices after contact, s.
pub const DEFAULT_SLICES_S: [f32; 3] = [0.0, 0.1, 0.2];

/// The trunk bodies described in full (position, orientation, both velocities).
pub const TRUNK_BODIES: [Body; 4] = [Body::Pelvis, Body::Stomach, Body::Chest, Body::Head];

/// The feet (position, velocity, contact).
pub const FOOT_BODIES: [Body; 2] = [Body::FootL, Body::FootR];

/// Numbers per slice: 4 trunk bodies × 12, 2 feet × 7, centre of mass 6.
pub const TERMS_PER_SLICE: usize = TRUNK_BODIES.len() * 12 + FOOT_BODIES.len() * 7 + 6;

/// The small vector: 20 terms of the full vector, by name (see [`FeatureLayout::names`]).
/// Chosen by measured accuracy with `recoil experiment select-features`: greedy forward
/// selection, each step adding the term that most raises 3-fold cross-validated 7-NN accuracy
/// on the first 2000 of 5838 labelled walk impacts (seed 1); accuracy after each step 43.6,
/// 53.2, 60.2, 65.1, 68.0 % … 71.5 % after 20 (the first terms: the head's yaw and the chest's
/// forward velocity at 0.2 s, the chest's sideways offset and the left foot's stride at 0.1 s).
pub const SMALL_FEATURES: [&str; 20] = [
    "head.r.y@0.2",
    "chest.v.z@0.2",
    "chest.p.x@0.1",
    "foot_l.p.z@0.1",
    "head.v.y@0.2",
    "pelvis.v.x@0.2",
    "head.v.z@0.1",
    "chest.r.y@0.1",
    "stomach.v.z@0.2",
    "pelvis.w.z@0.2",
    "stomach.p.x@0.2",
    "pelvis.p.x@0.2",
    "chest.p.x@0.2",
    "foot_l.p.z@0.2",
    "head.v.x@0.0",
    "pelvis.v.z@0.2",
    "chest.v.y@0.2",
    "head.v.x@0.2",
    "stomach.v.z@0.1",
    "foot_l.v.z@0.2",
];

/// Which of a layout's terms a model uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeatureSet {
    /// Every term.
    Full,
    /// The [`SMALL_FEATURES`] terms.
    Small,
}

impl std::str::FromStr for FeatureSet {
    type Err = String;
    fn from_str(s: &str) -> Result<FeatureSet, String> {
        match s {
            "full" => Ok(FeatureSet::Full),
            "small" => Ok(FeatureSet::Small),
            other => Err(format!("unknown feature set {other:?} (small or full)")),
        }
    }
}

impl FeatureSet {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            FeatureSet::Full => "full",
            FeatureSet::Small => "small",
        }
    }
}

/// Why features cannot be read off a track.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FeatureError {
    #[error("the track has {frames} frames; the feature slice at {slice_s} s needs frame {needed}")]
    TrackTooShort {
        frames: usize,
        slice_s: f32,
        needed: usize,
    },
    #[error("feature {name} is not finite")]
    NonFinite { name: String },
    #[error(
        "the feature layout (version {found}, slices {found_slices:?}) is not this build's (version {expected}, slices {expected_slices:?})"
    )]
    LayoutMismatch {
        found: u32,
        found_slices: Vec<f32>,
        expected: u32,
        expected_slices: Vec<f32>,
    },
    #[error("time slices must be finite, ≥ 0 and increasing: {0:?}")]
    BadSlices(Vec<f32>),
    #[error("unknown feature name {0:?}")]
    UnknownName(String),
}

/// What a feature vector holds: the definitions' version and the time slices.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FeatureLayout {
    pub version: u32,
    /// Seconds after contact.
    pub slices_s: Vec<f32>,
}

impl Default for FeatureLayout {
    fn default() -> Self {
        FeatureLayout {
            version: FEATURE_LAYOUT_VERSION,
            slices_s: DEFAULT_SLICES_S.to_vec(),
        }
    }
}

impl FeatureLayout {
    /// A layout with these slices (s after contact).
    pub fn with_slices(slices_s: Vec<f32>) -> Result<FeatureLayout, FeatureError> {
        let ok = slices_s.iter().all(|s| s.is_finite() && *s >= 0.0)
            && slices_s.windows(2).all(|w| w[0] < w[1])
            && !slices_s.is_empty();
        if !ok {
            return Err(FeatureError::BadSlices(slices_s));
        }
        Ok(FeatureLayout {
            version: FEATURE_LAYOUT_VERSION,
            slices_s,
        })
    }

    /// Errors unless `other` is the same layout.
    pub fn check(&self, other: &FeatureLayout) -> Result<(), FeatureError> {
        if self == other {
            return Ok(());
        }
        Err(FeatureError::LayoutMismatch {
            found: other.version,
            found_slices: other.slices_s.clone(),
            expected: self.version,
            expected_slices: self.slices_s.clone(),
        })
    }

    /// Length of the full vector.
    pub fn len(&self) -> usize {
        self.slices_s.len() * TERMS_PER_SLICE
    }

    /// Whether the layout has no terms (never, for a validated layout).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The name of every full-vector term, in order: `body.quantity.axis@slice`, e.g.
    /// `chest.v.x@0.2` (p position, r rotation vector, v velocity, w angular velocity).
    pub fn names(&self) -> Vec<String> {
        let axes = ["x", "y", "z"];
        let mut names = Vec::with_capacity(self.len());
        for s in &self.slices_s {
            let push3 = |names: &mut Vec<String>, body: &str, q: &str| {
                for a in axes {
                    names.push(format!("{body}.{q}.{a}@{s:.1}"));
                }
            };
            for b in TRUNK_BODIES {
                for q in ["p", "r", "v", "w"] {
                    push3(&mut names, b.name(), q);
                }
            }
            for b in FOOT_BODIES {
                push3(&mut names, b.name(), "p");
                push3(&mut names, b.name(), "v");
                names.push(format!("{}.contact@{s:.1}", b.name()));
            }
            push3(&mut names, "com", "p");
            push3(&mut names, "com", "v");
        }
        names
    }

    /// Indices into the full vector of the terms `set` uses.
    pub fn indices(&self, set: FeatureSet) -> Result<Vec<usize>, FeatureError> {
        match set {
            FeatureSet::Full => Ok((0..self.len()).collect()),
            FeatureSet::Small => self.indices_of(&SMALL_FEATURES),
        }
    }

    /// Indices into the full vector of the named terms.
    pub fn indices_of(&self, wanted: &[&str]) -> Result<Vec<usize>, FeatureError> {
        let names = self.names();
        wanted
            .iter()
            .map(|w| {
                names
                    .iter()
                    .position(|n| n == w)
                    .ok_or_else(|| FeatureError::UnknownName(w.to_string()))
            })
            .collect()
    }

    /// The full feature vector of a pass-1 `track` (frame 0 = contact).
    pub fn extract(&self, track: &Track) -> Result<Vec<f32>, FeatureError> {
        let first = track.frames.first().ok_or(FeatureError::TrackTooShort {
            frames: 0,
            slice_s: 0.0,
            needed: 0,
        })?;
        let heading = HeadingFrame::from_root(first.pose.root_position, first.pose.rotations[0]);
        let mut out = Vec::with_capacity(self.len());
        for &s in &self.slices_s {
            let needed = (s * track.fps).round() as usize;
            let f = track
                .frames
                .get(needed)
                .ok_or(FeatureError::TrackTooShort {
                    frames: track.frames.len(),
                    slice_s: s,
                    needed,
                })?;
            let push = |out: &mut Vec<f32>, v: Vec3| out.extend_from_slice(&v.to_array());
            for b in TRUNK_BODIES {
                let (t, v) = (f.bodies[b.index()], f.velocities[b.index()]);
                push(&mut out, heading.to_local_point(t.position));
                push(
                    &mut out,
                    rotation_vector(heading.to_local_rotation(t.rotation)),
                );
                push(&mut out, heading.to_local_vector(v.linear));
                push(&mut out, heading.to_local_vector(v.angular));
            }
            for (k, b) in FOOT_BODIES.into_iter().enumerate() {
                push(
                    &mut out,
                    heading.to_local_point(f.bodies[b.index()].position),
                );
                push(
                    &mut out,
                    heading.to_local_vector(f.velocities[b.index()].linear),
                );
                out.push(f32::from(u8::from(f.foot_contacts[k])));
            }
            push(&mut out, heading.to_local_point(f.center_of_mass));
            push(&mut out, heading.to_local_vector(f.center_of_mass_velocity));
        }
        if let Some(i) = out.iter().position(|x| !x.is_finite()) {
            return Err(FeatureError::NonFinite {
                name: self.names()[i].clone(),
            });
        }
        Ok(out)
    }

    /// How long a pass-1 track must run after contact for [`FeatureLayout::extract`], s.
    pub fn last_slice_s(&self) -> f32 {
        self.slices_s.last().copied().unwrap_or(0.0)
    }
}

/// The rotation vector (axis × angle, angle ≤ π) of `q`.
fn rotation_vector(q: glam::Quat) -> Vec3 {
    let q = if q.w < 0.0 { -q } else { q };
    q.to_scaled_axis()
}

/// The terms of `full` at `indices`.
pub fn select(full: &[f32], indices: &[usize]) -> Vec<f32> {
    indices.iter().map(|&i| full[i]).collect()
}
