//! Retargeting a BVH skeleton's motion onto the character through a joint map.
//!
//! - A character joint's world rotation is its mapped source joint's world rotation, turned into
//!   character axes; so source joints the character lacks (CMU's LHipJoint, LowerBack, Neck,
//!   LeftShoulder, fingers) fold into the next mapped joint below them, and a character joint
//!   the source lacks keeps the identity relative to its parent.
//! - The source's axes are inferred from its rest skeleton: up from the feet toward the neck,
//!   left from the right hip toward the left hip (each snapped to the nearest signed axis), so
//!   +X- or +Z-forward sources both land facing +Z. A rest skeleton that is not a standing pose
//!   (thighs and shins not down, spine not up: rigs with every bone along ±X at rest) cannot
//!   tell; then the same vectors come from the posed joints of the motion's first frames, and
//!   the trunk's rest corrections match whole frames (up along the segment, left across the
//!   hips or shoulders), not only directions. A map's `up` (and `forward`) override both
//!   ([`source_axes`] says which was used).
//! - Bone tips by anatomy: a body's segment ends at its mapped child, else the map's `[tips]`
//!   joint, else the end of the chain below it that leaves out side branches (thumbs, jaw,
//!   eyes, …); a forearm points at its wrist.
//! - Each mapped joint gets a constant rest correction, the rotation taking the character's rest
//!   segment direction onto the source's, so that bone directions in the world match (an
//!   arms-down rest pose drives a T-pose character correctly). Feet keep the source's rest
//!   relation to the shin instead (soles are flat in every rest stance; see
//!   `rest_corrections`).
//! - Units: metres per source unit from the `--scale` option, else the map's `scale`, else
//!   inferred from the rest skeleton's height (already metres if it is within
//!   [`METRES_HEIGHT_RANGE`], otherwise scaled to a [`DEFAULT_SUBJECT_HEIGHT_M`] subject).
//! - Root translation scales by the leg-length ratio (root above hip + thigh + shin + ankle above
//!   sole, character over source: [`crate::Character::leg_length`]), and the feet are put on
//!   the ground ([`ground`]).

use crate::character::{BODY_COUNT, Body, Character, RestSkeleton};
use crate::motion::bvh::Bvh;
use crate::motion::{Clip, ClipError, Pose};
use glam::{Mat3, Quat, Vec3};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::ops::RangeInclusive;

/// A rest skeleton whose standing height (source units × scale) lies in this range is taken to
/// be in metres already.
pub const METRES_HEIGHT_RANGE: RangeInclusive<f32> = 1.0..=2.5;
/// Height assumed for a subject whose units are unknown (not metres), metres.
pub const DEFAULT_SUBJECT_HEIGHT_M: f32 = 1.75;
/// The default joint map for CMU / cgspeed BVH naming.
pub const CMU_MAP_TOML: &str = include_str!("../../../../assets/maps/cmu.toml");

/// A joint map shipped in the binary, tried in order when a file comes without one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BuiltinMap {
    /// The name `recoil import --list-maps` shows.
    pub name: &'static str,
    /// The rigs it fits.
    pub covers: &'static str,
    /// Its TOML text.
    pub toml: &'static str,
}

/// The built-in maps, in the order detection tries them.
pub const BUILTIN_MAPS: [BuiltinMap; 12] = [
    BuiltinMap {
        name: "cmu",
        covers: "CMU Graphics Lab (cgspeed BVH conversion)",
        toml: CMU_MAP_TOML,
    },
    BuiltinMap {
        name: "humanik",
        covers: "MotionBuilder / HumanIK; Mixamo (any `prefix:` namespace); LAFAN1; Perception Neuron",
        toml: include_str!("../../../../assets/maps/humanik.toml"),
    },
    BuiltinMap {
        name: "deepmimic",
        covers: "DeepMimic humanoid",
        toml: include_str!("../../../../assets/maps/deepmimic.toml"),
    },
    BuiltinMap {
        name: "unreal",
        covers: "Unreal Engine mannequin; MakeHuman's game-engine skeleton",
        toml: include_str!("../../../../assets/maps/unreal.toml"),
    },
    BuiltinMap {
        name: "optitrack",
        covers: "OptiTrack Motive",
        toml: include_str!("../../../../assets/maps/optitrack.toml"),
    },
    BuiltinMap {
        name: "xsens",
        covers: "Xsens MVN BVH export (MocapBank)",
        toml: include_str!("../../../../assets/maps/xsens.toml"),
    },
    BuiltinMap {
        name: "kinect",
        covers: "Kinect v2 joint names",
        toml: include_str!("../../../../assets/maps/kinect.toml"),
    },
    BuiltinMap {
        name: "biped",
        covers: "3ds Max Biped (`Bip01 …`)",
        toml: include_str!("../../../../assets/maps/biped.toml"),
    },
    BuiltinMap {
        name: "daz",
        covers: "Daz Studio Genesis 3 / 8 (bend and twist bones)",
        toml: include_str!("../../../../assets/maps/daz.toml"),
    },
    BuiltinMap {
        name: "poser",
        covers: "Poser; classic Daz figures",
        toml: include_str!("../../../../assets/maps/poser.toml"),
    },
    BuiltinMap {
        name: "makehuman",
        covers: "MakeHuman default skeleton",
        toml: include_str!("../../../../assets/maps/makehuman.toml"),
    },
    BuiltinMap {
        name: "bandai",
        covers: "Bandai Namco Research Motion dataset",
        toml: include_str!("../../../../assets/maps/bandai.toml"),
    },
];

/// How a file without a map of its own is read.
#[derive(Clone, Debug, PartialEq)]
pub enum MapChoice {
    /// It is on the character's own skeleton (a file recoil exported).
    CharacterSkeleton,
    /// The built-in map `name` names every joint it needs.
    Builtin { name: &'static str, map: JointMap },
}

/// The built-in map that fits `bvh` (every joint it names is there, prefixes looked past),
/// or the error naming the closest one and the joints `bvh` lacks for it.
pub fn detect_map(bvh: &Bvh) -> Result<MapChoice, RetargetError> {
    if is_character_skeleton(bvh) {
        return Ok(MapChoice::CharacterSkeleton);
    }
    let mut closest: Option<(&'static str, Vec<String>, usize)> = None;
    for builtin in BUILTIN_MAPS {
        let map = JointMap::from_toml(builtin.toml, builtin.name)?;
        let missing: Vec<String> = map
            .joints
            .values()
            .filter(|source| bvh.find_unprefixed(source).is_none())
            .cloned()
            .collect();
        if missing.is_empty() {
            return Ok(MapChoice::Builtin {
                name: builtin.name,
                map,
            });
        }
        let found = map.joints.len() - missing.len();
        if closest.as_ref().is_none_or(|c| found > c.2) {
            closest = Some((builtin.name, missing, found));
        }
    }
    let (name, missing, _) = closest.unwrap_or(("cmu", Vec::new(), 0));
    Err(RetargetError::NoMapFits {
        closest: name,
        missing: missing.join(", "),
    })
}

/// Why a retarget failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RetargetError {
    #[error("{file}: not a valid joint map: {message}")]
    MapSyntax { file: String, message: String },
    #[error("{file}: '{name}' is not a character joint (valid: {valid})")]
    UnknownCharacterJoint {
        file: String,
        name: String,
        valid: String,
    },
    #[error(
        "joint map names source joint '{source_joint}' for '{joint}', but the BVH has no such joint (it has: {available})"
    )]
    MissingSourceJoint {
        joint: String,
        source_joint: String,
        available: String,
    },
    #[error("the joint map must map '{0}'")]
    Unmapped(&'static str),
    #[error(
        "no built-in joint map fits (the closest, '{closest}', needs joints this file lacks: {missing}); give one with --map"
    )]
    NoMapFits {
        closest: &'static str,
        missing: String,
    },
    #[error("cannot infer the skeleton's axes: {0}")]
    Axes(String),
    #[error("{file}: {key} = '{value}' is not an axis like \"+y\" or \"-z\" across the other")]
    BadAxis {
        file: String,
        key: &'static str,
        value: String,
    },
    #[error("scale {0} is not a finite positive number of metres per source unit")]
    BadScale(f32),
    #[error(transparent)]
    Clip(#[from] ClipError),
}

/// Character joint → source joint name, plus an optional unit scale, the source's axes and
/// bone tips.
#[derive(Clone, Debug, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointMap {
    /// Metres per source unit (inferred when absent).
    pub scale: Option<f32>,
    /// The source's up axis (`"+y"`, `"-z"`, …); overrides the inference.
    pub up: Option<String>,
    /// The source's forward axis (the way the subject faces); with `up`, overrides the
    /// inference.
    pub forward: Option<String>,
    /// Character joint name (`root`, `waist`, … `ankle_r`) → source joint name.
    pub joints: BTreeMap<String, String>,
    /// Character body name (`forearm_l`, `head`, …) → the source joint where that body's
    /// segment ends, for rigs whose anatomy the tip search gets wrong.
    #[serde(default)]
    pub tips: BTreeMap<String, String>,
}

impl JointMap {
    /// Parses a TOML joint map (`[joints]` table; optional top-level `scale`); `file` names the
    /// source in errors.
    pub fn from_toml(text: &str, file: &str) -> Result<JointMap, RetargetError> {
        let map: JointMap = toml::from_str(text).map_err(|e| RetargetError::MapSyntax {
            file: file.to_string(),
            message: e.message().to_string(),
        })?;
        for name in map.joints.keys() {
            if Body::from_joint_name(name).is_none() {
                return Err(RetargetError::UnknownCharacterJoint {
                    file: file.to_string(),
                    name: name.clone(),
                    valid: crate::character::joint_names().join(", "),
                });
            }
        }
        for name in map.tips.keys() {
            if Body::from_name(name).is_none() {
                return Err(RetargetError::UnknownCharacterJoint {
                    file: file.to_string(),
                    name: name.clone(),
                    valid: Body::ALL.map(|b| b.name()).join(", "),
                });
            }
        }
        let (up, forward) = (
            map_axis(file, "up", &map.up)?,
            map_axis(file, "forward", &map.forward)?,
        );
        match (up, forward) {
            (Some(u), Some(f)) if u.dot(f).abs() > 0.5 => {
                return Err(RetargetError::BadAxis {
                    file: file.to_string(),
                    key: "forward",
                    value: format!("{} (along up)", map.forward.as_deref().unwrap_or("")),
                });
            }
            (None, Some(_)) => {
                return Err(RetargetError::BadAxis {
                    file: file.to_string(),
                    key: "forward",
                    value: "given without up".into(),
                });
            }
            _ => {}
        }
        Ok(map)
    }

    /// The default map for CMU / cgspeed names.
    pub fn cmu() -> JointMap {
        JointMap::from_toml(CMU_MAP_TOML, "assets/maps/cmu.toml")
            .expect("the shipped CMU map is valid")
    }

    /// The source joint mapped to `body`'s joint.
    pub fn source_of(&self, body: Body) -> Option<&str> {
        self.joints.get(body.joint_name()).map(String::as_str)
    }
}

/// A map's axis key `key` (`value` as written in `file`), parsed.
fn map_axis(
    file: &str,
    key: &'static str,
    value: &Option<String>,
) -> Result<Option<Vec3>, RetargetError> {
    value
        .as_deref()
        .map(|v| {
            parse_axis(v).ok_or_else(|| RetargetError::BadAxis {
                file: file.to_string(),
                key,
                value: v.to_string(),
            })
        })
        .transpose()
}

/// `"+x"`, `"-Y"`, `"z"` … as a unit axis.
fn parse_axis(text: &str) -> Option<Vec3> {
    let t = text.trim().to_ascii_lowercase();
    let (sign, axis) = match t.strip_prefix('-') {
        Some(rest) => (-1.0, rest),
        None => (1.0, t.strip_prefix('+').unwrap_or(&t)),
    };
    let v = match axis {
        "x" => Vec3::X,
        "y" => Vec3::Y,
        "z" => Vec3::Z,
        _ => return None,
    };
    Some(v * sign)
}

/// `v` (a unit axis) as `"+x"`, `"-z"`, ….
fn axis_name(v: Vec3) -> String {
    let (sign, name) = if v.x.abs() > 0.5 {
        (v.x, "x")
    } else if v.y.abs() > 0.5 {
        (v.y, "y")
    } else {
        (v.z, "z")
    };
    format!("{}{name}", if sign < 0.0 { '-' } else { '+' })
}

/// Where a source's axes came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AxesFrom {
    /// The rest skeleton: feet to neck, right hip to left hip.
    Rest,
    /// The motion's first frames, where the rest skeleton is not a standing pose (bones along
    /// one axis, or a rest that disagrees with how the subject stands).
    Motion,
    /// The map's `up` and `forward`.
    Map,
}

/// The source's axes as the importer read them, in the source's own coordinates.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SourceAxes {
    pub up: String,
    pub forward: String,
    pub from: AxesFrom,
}

/// Options of [`retarget`].
#[derive(Clone, Debug, PartialEq)]
pub struct RetargetOptions {
    /// Metres per source unit; overrides the map's `scale`.
    pub scale: Option<f32>,
    /// Shift the clip so its feet stand on the ground ([`ground`]).
    pub ground: bool,
}

impl Default for RetargetOptions {
    fn default() -> Self {
        RetargetOptions {
            scale: None,
            ground: true,
        }
    }
}

/// What the rest skeleton says about a source: mapped joints, axes, scale.
struct Rig {
    /// Mapped source joint per body.
    source: [Option<usize>; BODY_COUNT],
    /// The map's tip joint per body, where it names one.
    tips: [Option<usize>; BODY_COUNT],
    /// Rotation from source axes to character axes.
    to_character: Quat,
    axes_from: AxesFrom,
    /// Metres per source unit.
    scale: f32,
    /// Rest world positions of the source joints (source units).
    rest: Vec<Vec3>,
    /// Where the source stands (source units): the rest positions when the rest is a standing
    /// pose, else the motion's first frame — what heights and leg length are measured on.
    stand: Vec<Vec3>,
    /// World rotations of the standing reference (identity for the rest).
    stand_rotations: Vec<Quat>,
}

impl Rig {
    fn new(bvh: &Bvh, map: &JointMap, scale: Option<f32>) -> Result<Rig, RetargetError> {
        let mut source = [None; BODY_COUNT];
        for b in Body::ALL {
            if let Some(name) = map.source_of(b) {
                let j =
                    bvh.find_unprefixed(name)
                        .ok_or_else(|| RetargetError::MissingSourceJoint {
                            joint: b.joint_name().to_string(),
                            source_joint: name.to_string(),
                            available: bvh.joint_names().join(", "),
                        })?;
                source[b.index()] = Some(j);
            }
        }
        if source[0].is_none() {
            return Err(RetargetError::Unmapped("root"));
        }
        let mut tips = [None; BODY_COUNT];
        for (body, name) in &map.tips {
            let b = Body::from_name(body).ok_or_else(|| RetargetError::UnknownCharacterJoint {
                file: "the joint map's tips".into(),
                name: body.clone(),
                valid: Body::ALL.map(|b| b.name()).join(", "),
            })?;
            tips[b.index()] = Some(bvh.find_unprefixed(name).ok_or_else(|| {
                RetargetError::MissingSourceJoint {
                    joint: format!("the tip of {body}"),
                    source_joint: name.clone(),
                    available: bvh.joint_names().join(", "),
                }
            })?);
        }
        let rest = bvh.rest_positions();
        let map_axes = map
            .up
            .as_deref()
            .and_then(parse_axis)
            .map(|up| (up, map.forward.as_deref().and_then(parse_axis)));
        let from_rest = standing_axes(&source, &rest);
        let (left, up, axes_from) = match map_axes {
            Some((up, Some(forward))) => (up.cross(forward), up, AxesFrom::Map),
            Some((up, None)) => {
                // Up from the map; left from the rest hips, else the motion's.
                let left = from_rest
                    .as_ref()
                    .ok()
                    .map(|(l, _)| *l)
                    .filter(|l| l.dot(up).abs() < 0.5)
                    .or_else(|| motion_axes(bvh, &source).ok().map(|(l, _)| l))
                    .filter(|l| l.dot(up).abs() < 0.5)
                    .ok_or_else(|| {
                        RetargetError::Axes(
                            "cannot tell left from right across the map's up".into(),
                        )
                    })?;
                (left, up, AxesFrom::Map)
            }
            None => match from_rest {
                Ok((left, up)) if is_standing(&source, &rest, up) => (left, up, AxesFrom::Rest),
                rest_axes => match motion_axes(bvh, &source) {
                    Ok((left, up)) => (left, up, AxesFrom::Motion),
                    Err(e) => return Err(rest_axes.err().unwrap_or(e)),
                },
            },
        };
        let forward = left.cross(up);
        let to_character =
            Quat::from_mat3(&Mat3::from_cols(left, up, forward).transpose()).normalize();
        let (stand_rotations, stand) = if axes_from == AxesFrom::Rest || bvh.frame_count() == 0 {
            (vec![Quat::IDENTITY; rest.len()], rest.clone())
        } else {
            bvh.world_transforms(0)
        };

        let scale = match scale.or(map.scale) {
            Some(s) if s.is_finite() && s > 0.0 => s,
            Some(s) => return Err(RetargetError::BadScale(s)),
            None => {
                let heights = stand.iter().map(|p| p.dot(up));
                let (lo, hi) = heights.fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), h| {
                    (lo.min(h), hi.max(h))
                });
                let height = hi - lo;
                if !(height.is_finite() && height > 0.0) {
                    return Err(RetargetError::Axes(
                        "the rest skeleton has no height".into(),
                    ));
                }
                if METRES_HEIGHT_RANGE.contains(&height) {
                    1.0
                } else {
                    DEFAULT_SUBJECT_HEIGHT_M / height
                }
            }
        };
        Ok(Rig {
            source,
            tips,
            to_character,
            axes_from,
            scale,
            rest,
            stand,
            stand_rotations,
        })
    }

    /// The source's axes, in its own coordinates, and where they came from.
    fn axes(&self) -> SourceAxes {
        let back = self.to_character.inverse();
        SourceAxes {
            up: axis_name(back * Vec3::Y),
            forward: axis_name(back * Vec3::Z),
            from: self.axes_from,
        }
    }

    /// A source rest position in character axes and metres.
    fn to_metres(&self, p: Vec3) -> Vec3 {
        self.to_character * p * self.scale
    }

    /// The source joint where `body`'s segment ends: the mapped main child's joint, else the
    /// map's tip, else the end of the anatomical chain below the mapped joint
    /// ([`anatomical_child`]: side branches — thumbs, jaws, eyes — left out).
    fn tip_joint(&self, bvh: &Bvh, body: Body) -> Option<usize> {
        if let Some(j) = body.main_child().and_then(|c| self.source[c.index()]) {
            return Some(j);
        }
        if let Some(j) = self.tips[body.index()] {
            return Some(j);
        }
        let start = self.source[body.index()]?;
        let mut j = start;
        while let Some(child) = anatomical_child(bvh, j, body) {
            j = child;
        }
        (j != start).then_some(j)
    }

    /// The source joint `body`'s segment points at: a forearm's wrist (the first hand-named
    /// joint below the elbow, where the map gives no tip), every other body's
    /// [`Rig::tip_joint`].
    fn direction_joint(&self, bvh: &Bvh, body: Body) -> Option<usize> {
        if matches!(body, Body::ForearmL | Body::ForearmR) && self.tips[body.index()].is_none() {
            let mut j = self.source[body.index()]?;
            while let Some(child) = anatomical_child(bvh, j, body) {
                if name_words(&bvh.joints[child].name)
                    .iter()
                    .any(|w| WRIST_WORDS.iter().any(|h| w.starts_with(h)))
                {
                    return Some(child);
                }
                j = child;
            }
        }
        self.tip_joint(bvh, body)
    }

    /// The vector from source joint `from` to joint `to` in `from`'s own frame (source axes
    /// and units), in the standing reference: the rest skeleton where it is a standing pose;
    /// else the motion's first frame, whose posed joints (the ones between included) are how
    /// the subject stands.
    fn local(&self, from: usize, to: usize) -> Vec3 {
        let d = self.stand[to] - self.stand[from];
        match self.axes_from {
            AxesFrom::Rest => d,
            _ => self.stand_rotations[from].inverse() * d,
        }
    }

    /// Leg length in metres, measured along the left leg of the standing reference
    /// ([`Rig::stand`]) so that a stance with splayed legs reads the same as a straight one:
    /// the root's height above the hip joint, plus thigh and shin lengths, plus the ankle's
    /// height above the lowest point of the foot. Without mapped legs: the root's height above
    /// the lowest point.
    fn leg_length(&self, bvh: &Bvh) -> f32 {
        let up = self.to_character.inverse() * Vec3::Y;
        let root = self.stand[self.source[0].unwrap_or(0)];
        let chain = [Body::ThighL, Body::ShinL, Body::FootL].map(|b| self.source[b.index()]);
        let units = if let [Some(hip), Some(knee), Some(ankle)] = chain {
            let mut foot_lowest = self.stand[ankle].dot(up);
            for (i, j) in bvh.joints.iter().enumerate() {
                let mut a = j.parent;
                while let Some(p) = a {
                    if p == ankle {
                        foot_lowest = foot_lowest.min(self.stand[i].dot(up));
                        break;
                    }
                    a = bvh.joints[p].parent;
                }
            }
            (root - self.stand[hip]).dot(up)
                + self.stand[hip].distance(self.stand[knee])
                + self.stand[knee].distance(self.stand[ankle])
                + (self.stand[ankle].dot(up) - foot_lowest)
        } else {
            root.dot(up)
                - self
                    .rest
                    .iter()
                    .map(|p| p.dot(up))
                    .fold(f32::INFINITY, f32::min)
        };
        units * self.scale
    }
}

/// (left, up) of a standing skeleton whose joint positions are `at` (source coordinates):
/// up from the feet (else the shins, else the root) toward the neck (else the back), left
/// from the right hip toward the left (else the shoulders), each snapped to an axis.
fn standing_axes(
    source: &[Option<usize>; BODY_COUNT],
    at: &[Vec3],
) -> Result<(Vec3, Vec3), RetargetError> {
    let at = |b: Body| source[b.index()].map(|j| at[j]);
    let pair = |l: Body, r: Body| at(l).zip(at(r));
    let (left_pt, right_pt) = pair(Body::ThighL, Body::ThighR)
        .or_else(|| pair(Body::UpperArmL, Body::UpperArmR))
        .ok_or_else(|| {
            RetargetError::Axes("map both hips (or both shoulders) to tell left from right".into())
        })?;
    let top = at(Body::Head)
        .or_else(|| at(Body::Chest))
        .ok_or_else(|| RetargetError::Axes("map the neck (or back) to tell up from down".into()))?;
    let bottom = pair(Body::FootL, Body::FootR)
        .or_else(|| pair(Body::ShinL, Body::ShinR))
        .map(|(a, b)| (a + b) * 0.5)
        .or_else(|| at(Body::Pelvis))
        .unwrap_or(Vec3::ZERO);
    let left = snap_to_axis(left_pt - right_pt)
        .ok_or_else(|| RetargetError::Axes("the hips coincide".into()))?;
    let up = snap_to_axis(top - bottom)
        .ok_or_else(|| RetargetError::Axes("the neck sits at the feet".into()))?;
    if left.dot(up).abs() > 0.5 {
        return Err(RetargetError::Axes(
            "left (hip to hip) and up (feet to neck) point along the same axis".into(),
        ));
    }
    Ok((left, up))
}

/// Words that mark a side branch, never the end of a body's segment: a hand's thumb, the
/// head's jaw, eyes, tongue and the rest of the face (a word of a joint's name starting with
/// one: `LeftHandThumb1`, `LThumb`, `jaw`, `LeftEye`).
pub const SIDE_BRANCH_WORDS: [&str; 16] = [
    "thumb", "jaw", "eye", "tongue", "teeth", "tooth", "lip", "brow", "ear", "nose", "cheek",
    "lid", "hair", "chin", "mouth", "pinky",
];
/// Words that name a hand's first joint, where a forearm ends.
pub const WRIST_WORDS: [&str; 3] = ["hand", "wrist", "palm"];
/// Words that name the end of a head or a foot, preferred at a branch.
pub const END_WORDS: [&str; 5] = ["top", "end", "site", "toe", "ball"];

/// The words of a joint's name, lower case, past any `prefix:` namespace: split at
/// non-alphanumerics and camel case (`LeftHandThumb1` → left, hand, thumb1; `LThumb` → l,
/// thumb; `head_end` → head, end).
fn name_words(name: &str) -> Vec<String> {
    let name = name.rsplit(':').next().unwrap_or(name);
    let chars: Vec<char> = name.chars().collect();
    let mut words: Vec<String> = Vec::new();
    let mut word = String::new();
    for (i, &c) in chars.iter().enumerate() {
        if !c.is_alphanumeric() {
            if !word.is_empty() {
                words.push(std::mem::take(&mut word));
            }
            continue;
        }
        let prev = i.checked_sub(1).map(|k| chars[k]);
        let next = chars.get(i + 1);
        let starts = c.is_uppercase()
            && prev.is_some_and(|p| {
                p.is_lowercase()
                    || p.is_ascii_digit()
                    || (p.is_uppercase() && next.is_some_and(|n| n.is_lowercase()))
            });
        if starts && !word.is_empty() {
            words.push(std::mem::take(&mut word));
        }
        word.extend(c.to_lowercase());
    }
    if !word.is_empty() {
        words.push(word);
    }
    words
}

/// The child of source joint `j` that continues `body`'s segment: not a side branch
/// ([`SIDE_BRANCH_WORDS`]); at a branch, one named like an end ([`END_WORDS`]) or a hand
/// ([`WRIST_WORDS`]) first, else the first in file order.
fn anatomical_child(bvh: &Bvh, j: usize, body: Body) -> Option<usize> {
    let has = |i: usize, list: &[&str]| {
        name_words(&bvh.joints[i].name)
            .iter()
            .any(|w| list.iter().any(|x| w.starts_with(x)))
    };
    let children: Vec<usize> = bvh
        .joints
        .iter()
        .enumerate()
        .filter(|(i, c)| c.parent == Some(j) && !has(*i, &SIDE_BRANCH_WORDS))
        .map(|(i, _)| i)
        .collect();
    let preferred: &[&str] = if matches!(body, Body::ForearmL | Body::ForearmR) {
        &WRIST_WORDS
    } else {
        &END_WORDS
    };
    children
        .iter()
        .copied()
        .find(|&i| has(i, preferred))
        .or_else(|| children.first().copied())
}

/// How closely (cosine) a standing skeleton's thighs and shins point down and its spine up.
pub const STANDING_COS: f32 = 0.7;

/// Whether the joints `at` stand along `up`: every mapped thigh and shin points down, the
/// pelvis-to-chest up. A rest skeleton that fails (bones along one axis, a lying rest) cannot
/// tell the source's axes; its motion can.
fn is_standing(source: &[Option<usize>; BODY_COUNT], at: &[Vec3], up: Vec3) -> bool {
    let along = |from: Body, to: Body, dir: Vec3| match (source[from.index()], source[to.index()]) {
        (Some(a), Some(b)) => (at[b] - at[a])
            .try_normalize()
            .is_none_or(|d| d.dot(dir) > STANDING_COS),
        _ => true,
    };
    [
        (Body::ThighL, Body::ShinL),
        (Body::ShinL, Body::FootL),
        (Body::ThighR, Body::ShinR),
        (Body::ShinR, Body::FootR),
    ]
    .iter()
    .all(|&(a, b)| along(a, b, -up))
        && along(Body::Pelvis, Body::Chest, up)
}

/// Share of a clip, from its start, whose poses say how the subject stands: captures begin
/// standing (a T-pose, a stance, the first step), even those that end lying.
pub const STANDING_SHARE: f32 = 0.1;

/// (left, up) from the motion: the posed joints of the first [`STANDING_SHARE`] of the frames
/// (at least one), their feet-to-neck and hip-to-hip vectors summed, then snapped — what
/// tells a rest skeleton that is not a standing pose (bones along ±X) how its subject stands.
fn motion_axes(
    bvh: &Bvh,
    source: &[Option<usize>; BODY_COUNT],
) -> Result<(Vec3, Vec3), RetargetError> {
    let n = bvh.frame_count();
    let frames = ((n as f32 * STANDING_SHARE).ceil() as usize).max(1).min(n);
    let (mut left, mut up) = (Vec3::ZERO, Vec3::ZERO);
    for frame in 0..frames {
        let (_, pos) = bvh.world_transforms(frame);
        let (l, u) = standing_axes(source, &pos)?;
        left += l;
        up += u;
    }
    let up = snap_to_axis(up).ok_or_else(|| RetargetError::Axes("the motion has no up".into()))?;
    let left = snap_to_axis(left - up * left.dot(up))
        .ok_or_else(|| RetargetError::Axes("the motion has no left".into()))?;
    Ok((left, up))
}

/// The nearest signed coordinate axis to `v` (`None` for a zero or non-finite vector).
fn snap_to_axis(v: Vec3) -> Option<Vec3> {
    if !(v.is_finite() && v.length_squared() > 1e-12) {
        return None;
    }
    let a = v.abs();
    Some(if a.x >= a.y && a.x >= a.z {
        Vec3::X * v.x.signum()
    } else if a.y >= a.z {
        Vec3::Y * v.y.signum()
    } else {
        Vec3::Z * v.z.signum()
    })
}

/// The rest skeleton (character axes, metres, root at the origin) of a BVH whose map names all
/// 14 character joints — how the default character takes its proportions from a subject.
pub fn rest_skeleton(
    bvh: &Bvh,
    map: &JointMap,
    scale: Option<f32>,
) -> Result<RestSkeleton, RetargetError> {
    let rig = Rig::new(bvh, map, scale)?;
    let root = rig.rest[rig.source[0].unwrap_or(0)];
    let mut joints = [Vec3::ZERO; BODY_COUNT];
    let mut tips = [Vec3::ZERO; BODY_COUNT];
    for b in Body::ALL {
        let j = rig.source[b.index()].ok_or(RetargetError::Unmapped(b.joint_name()))?;
        joints[b.index()] = rig.to_metres(rig.rest[j] - root);
        let tip = rig.tip_joint(bvh, b).map_or(rig.rest[j], |t| rig.rest[t]);
        tips[b.index()] = rig.to_metres(tip - root);
    }
    Ok(RestSkeleton { joints, tips })
}

/// The axes the importer reads `bvh` in through `map` (up and forward in the source's
/// coordinates, and whether the rest skeleton, the motion or the map told them).
pub fn source_axes(
    bvh: &Bvh,
    map: &JointMap,
    scale: Option<f32>,
) -> Result<SourceAxes, RetargetError> {
    Ok(Rig::new(bvh, map, scale)?.axes())
}

/// Retargets every frame of `bvh` onto `character` (see the module docs).
pub fn retarget(
    bvh: &Bvh,
    map: &JointMap,
    character: &Character,
    options: &RetargetOptions,
    name: &str,
) -> Result<Clip, RetargetError> {
    let rig = Rig::new(bvh, map, options.scale)?;
    let f = rig.to_character;
    let f_inv = f.inverse();
    let corrections = rest_corrections(&rig, bvh, character);
    let source_legs = rig.leg_length(bvh);
    let ratio = if source_legs > 1e-6 {
        character.leg_length / source_legs
    } else {
        1.0
    };
    let root = rig.source[0].unwrap_or(0);

    let mut poses = Vec::with_capacity(bvh.frame_count());
    let mut world = [Quat::IDENTITY; BODY_COUNT];
    for frame in 0..bvh.frame_count() {
        let (rot, pos) = bvh.world_transforms(frame);
        let mut pose = Pose::identity(f * pos[root] * (rig.scale * ratio));
        for b in Body::ALL {
            let i = b.index();
            let parent = b.parent().map(|p| world[p.index()]);
            world[i] = match rig.source[i] {
                Some(j) => (f * rot[j] * f_inv * corrections[i]).normalize(),
                None => parent.unwrap_or(Quat::IDENTITY),
            };
            pose.rotations[i] = match parent {
                Some(p) => (p.inverse() * world[i]).normalize(),
                None => world[i],
            };
        }
        poses.push(pose);
    }
    let mut clip = Clip::new(name, bvh.fps(), poses)?;
    if options.ground {
        clip = ground(clip, character);
    }
    Ok(clip)
}

/// The rest correction of each body: the rotation taking the character's rest segment
/// direction onto the source's (in character axes), so world bone directions match.
///
/// Feet are the exception: a sole is flat in every rest stance, and where the toe end site
/// sits (top or bottom of the toe) says nothing about pitch. A foot inherits its shin's
/// correction (so a splayed source leg's flat foot stays flat on the straight character leg)
/// and then turns about the vertical to point its toes where the source's point.
fn rest_corrections(rig: &Rig, bvh: &Bvh, character: &Character) -> [Quat; BODY_COUNT] {
    let f = rig.to_character;
    let mut corrections = [Quat::IDENTITY; BODY_COUNT];
    for b in Body::ALL {
        let i = b.index();
        let (Some(j), Some(tip)) = (rig.source[i], rig.direction_joint(bvh, b)) else {
            continue;
        };
        let d_source = f * rig.local(j, tip);
        let d_character = character.tips[i];
        // Which pair of joints says left across a trunk body.
        let across = match b {
            Body::Pelvis | Body::Stomach => Some((Body::ThighL, Body::ThighR)),
            Body::Chest | Body::Head => Some((Body::UpperArmL, Body::UpperArmR)),
            _ => None,
        };
        let rest_left = |(l, r): (Body, Body)| {
            let (a, b) = (rig.source[l.index()]?, rig.source[r.index()]?);
            Some((
                f * (rig.local(j, a) - rig.local(j, b)),
                // Both joints hang off this body, and the rest pose turns nothing.
                character.joint_offsets[l.index()] - character.joint_offsets[r.index()],
            ))
        };
        corrections[i] = match (b, across.and_then(rest_left)) {
            // A rest that is not a standing pose: a trunk body's whole frame is matched, its
            // up along the segment and its left across the hips or shoulders.
            (_, Some((source_left, character_left))) if rig.axes_from != AxesFrom::Rest => {
                // The segment's up: toward the main child's joint where it has one (the
                // source's tip is that child's joint too).
                let up = b
                    .main_child()
                    .filter(|c| rig.source[c.index()].is_some())
                    .map_or(d_character, |c| character.joint_offsets[c.index()]);
                frame_between(up, character_left, d_source, source_left)
            }
            (Body::Pelvis, _) => Quat::IDENTITY,
            (Body::FootL | Body::FootR, _) => {
                let inherited = b
                    .parent()
                    .map_or(Quat::IDENTITY, |p| corrections[p.index()]);
                let flat = |v: Vec3| Vec3::new(v.x, 0.0, v.z).normalize_or_zero();
                let (from, to) = (flat(inherited * d_character), flat(d_source));
                let turn = if from == Vec3::ZERO || to == Vec3::ZERO {
                    Quat::IDENTITY
                } else {
                    Quat::from_rotation_arc(from, to)
                };
                turn * inherited
            }
            (_, _) => match (d_character.try_normalize(), d_source.try_normalize()) {
                (Some(from), Some(to)) => Quat::from_rotation_arc(from, to),
                _ => Quat::IDENTITY,
            },
        };
    }
    corrections
}

/// The rotation taking the frame (up `from_up`, left `from_left` made orthogonal) onto the
/// frame (`to_up`, `to_left`); the shortest arc between the ups where a left is degenerate.
fn frame_between(from_up: Vec3, from_left: Vec3, to_up: Vec3, to_left: Vec3) -> Quat {
    let basis = |up: Vec3, left: Vec3| {
        let up = up.try_normalize()?;
        let left = (left - up * left.dot(up)).try_normalize()?;
        Some(Mat3::from_cols(left, up, left.cross(up)))
    };
    match (basis(from_up, from_left), basis(to_up, to_left)) {
        (Some(a), Some(b)) => Quat::from_mat3(&(b * a.transpose())).normalize(),
        _ => match (from_up.try_normalize(), to_up.try_normalize()) {
            (Some(a), Some(b)) => Quat::from_rotation_arc(a, b),
            _ => Quat::IDENTITY,
        },
    }
}

/// Which quantile of the per-frame lowest foot point [`ground`] puts on y = 0. Not the
/// minimum: captured feet bob by a few centimetres through a stance (marker noise, foot rest
/// orientations that are not quite flat), and grounding the single lowest frame leaves the
/// rest of the stance floating; a low quantile keeps stances on the ground and lets the
/// lowest dips sink by a centimetre or two.
pub const GROUND_QUANTILE: f32 = 0.1;

/// Where `clip`'s feet say the ground is (metres): the [`GROUND_QUANTILE`] over frames of the
/// lower foot's lowest point. Feet, not the whole body: a fall or a roll spends most of its
/// frames lying down, where the captured body and the character's shapes differ in thickness;
/// its standing frames fix the floor. 0 for a grounded clip.
pub fn ground_height(clip: &Clip, character: &Character) -> f32 {
    let mut lows: Vec<f32> = clip
        .poses()
        .iter()
        .map(|p| character.lowest_foot_point(p))
        .collect();
    lows.sort_by(f32::total_cmp);
    lows[((lows.len() - 1) as f32 * GROUND_QUANTILE).round() as usize]
}

/// Shifts `clip` vertically so that its feet stand on y = 0 ([`ground_height`]).
pub fn ground(clip: Clip, character: &Character) -> Clip {
    let lowest = ground_height(&clip, character);
    let poses = clip
        .poses()
        .iter()
        .map(|p| Pose {
            root_position: p.root_position - Vec3::Y * lowest,
            ..*p
        })
        .collect();
    Clip::from_parts(clip.name.clone(), clip.fps(), poses)
}

/// True when `bvh` is written on the character's own skeleton (joints named by the bodies, with
/// the character's parent structure), as [`crate::motion::bvh::write_clip`] writes it.
pub fn is_character_skeleton(bvh: &Bvh) -> bool {
    Body::ALL.iter().all(|b| {
        let Some(j) = bvh.find(b.name()) else {
            return false;
        };
        let parent_name = bvh.joints[j].parent.map(|p| bvh.joints[p].name.as_str());
        parent_name == b.parent().map(Body::name)
    })
}

/// Decodes a BVH on the character's own skeleton directly (no scaling, axes or grounding):
/// the root position from the pelvis' translation, each body's rotation from its joint.
pub fn decode_character_skeleton(bvh: &Bvh, name: &str) -> Result<Clip, RetargetError> {
    let index: [usize; BODY_COUNT] =
        std::array::from_fn(|i| bvh.find(Body::ALL[i].name()).unwrap_or(0));
    let poses = (0..bvh.frame_count())
        .map(|f| Pose {
            root_position: bvh.local_translation(index[0], f),
            rotations: std::array::from_fn(|i| bvh.local_rotation(index[i], f)),
        })
        .collect();
    Ok(Clip::new(name, bvh.fps(), poses)?)
}

/// Imports a BVH onto `character`: through `map` when given; else a file on the character's
/// own skeleton decodes directly and anything else retargets through the built-in map that
/// fits it ([`detect_map`]).
pub fn import(
    bvh: &Bvh,
    map: Option<&JointMap>,
    character: &Character,
    options: &RetargetOptions,
    name: &str,
) -> Result<Clip, RetargetError> {
    match map {
        Some(m) => retarget(bvh, m, character, options, name),
        None => match detect_map(bvh)? {
            MapChoice::CharacterSkeleton => decode_character_skeleton(bvh, name),
            MapChoice::Builtin { map, .. } => retarget(bvh, &map, character, options, name),
        },
    }
}

/// How faithfully a retarget followed its source: the import's self-check, so a bad retarget
/// shows without looking at it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RetargetCheck {
    /// Per bone whose child is mapped too (trunk, upper arms, thighs, shins): the angle between
    /// the source's bone (its joint to the child's, in character axes) and the character's.
    pub bones: Vec<BoneCheck>,
    /// Pearson correlation of the root's height over the clip, source against result; `None`
    /// when either barely moves (a standing clip).
    pub root_height_correlation: Option<f32>,
    /// The source's axes as read.
    pub axes: SourceAxes,
}

/// One bone of a [`RetargetCheck`], degrees.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct BoneCheck {
    pub bone: &'static str,
    pub median_deg: f32,
    pub max_deg: f32,
}

/// A root that moves less than this up and down (standard deviation) has no height curve to
/// correlate, source units after scaling (m).
const STILL_ROOT_M: f32 = 0.005;

/// Compares `clip` (what [`retarget`] made of `bvh` through `map`) with its source, frame by
/// frame.
pub fn check_retarget(
    bvh: &Bvh,
    map: &JointMap,
    character: &Character,
    options: &RetargetOptions,
    clip: &Clip,
) -> Result<RetargetCheck, RetargetError> {
    let rig = Rig::new(bvh, map, options.scale)?;
    let f = rig.to_character;
    let frames = bvh.frame_count().min(clip.frame_count());
    let mut angles: Vec<(Body, Vec<f32>)> = Body::ALL
        .iter()
        .filter_map(|&b| {
            let child = b.main_child()?;
            (rig.source[b.index()].is_some() && rig.source[child.index()].is_some())
                .then(|| (b, Vec::with_capacity(frames)))
        })
        .collect();
    let (mut src_h, mut out_h) = (Vec::with_capacity(frames), Vec::with_capacity(frames));
    let root = rig.source[0].unwrap_or(0);
    for frame in 0..frames {
        let (_, pos) = bvh.world_transforms(frame);
        let fk = crate::motion::forward_kinematics(character, &clip.poses()[frame]);
        for (b, list) in &mut angles {
            let child = b.main_child().expect("filtered on a mapped child");
            let (j, k) = (
                rig.source[b.index()].expect("mapped"),
                rig.source[child.index()].expect("mapped"),
            );
            let source = f * (pos[k] - pos[j]);
            let ours = fk[child.index()].position - fk[b.index()].position;
            if let (Some(s), Some(o)) = (source.try_normalize(), ours.try_normalize()) {
                list.push(s.dot(o).clamp(-1.0, 1.0).acos().to_degrees());
            }
        }
        src_h.push((f * pos[root]).y * rig.scale);
        out_h.push(clip.poses()[frame].root_position.y);
    }
    let bones = angles
        .into_iter()
        .map(|(b, mut v)| {
            v.sort_by(f32::total_cmp);
            BoneCheck {
                bone: b.name(),
                median_deg: v.get(v.len() / 2).copied().unwrap_or(0.0),
                max_deg: v.last().copied().unwrap_or(0.0),
            }
        })
        .collect();
    Ok(RetargetCheck {
        bones,
        root_height_correlation: correlation(&src_h, &out_h),
        axes: rig.axes(),
    })
}

/// Pearson correlation of two equally long series; `None` when either is nearly constant.
fn correlation(a: &[f32], b: &[f32]) -> Option<f32> {
    let n = a.len().min(b.len()) as f32;
    if n < 2.0 {
        return None;
    }
    let mean = |v: &[f32]| v.iter().sum::<f32>() / n;
    let (ma, mb) = (mean(a), mean(b));
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    let still = STILL_ROOT_M * STILL_ROOT_M * n;
    (saa > still && sbb > still).then(|| sab / (saa * sbb).sqrt())
}
