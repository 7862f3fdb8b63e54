//! The reaction library: the character, the reaction entries (each in both mirrors), the base
//! motions (walk, fight idle) and the opponent motions, loaded from a TOML manifest
//! (`assets/library.toml`). The shipped library is embedded in the binary.

use crate::character::{Body, Character, CharacterParams, RestSkeleton};
use crate::motion::bvh::{Bvh, BvhError};
use crate::motion::clean::{CleanConfig, clean_clip};
use crate::motion::clip::span_frames;
use crate::motion::retarget::{self, JointMap, RetargetError, RetargetOptions};
use crate::motion::{Clip, ClipError, mirror_clip};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The reaction strategy a library entry stands for (the paper's reaction classes).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Strategy {
    StepForward,
    StepsForward,
    ForwardRoll,
    SideStep,
    StepBack,
    StepsBack,
    FallBack,
    FallForward,
}

impl Strategy {
    /// Every strategy, in declaration order.
    pub const ALL: [Strategy; 8] = [
        Strategy::StepForward,
        Strategy::StepsForward,
        Strategy::ForwardRoll,
        Strategy::SideStep,
        Strategy::StepBack,
        Strategy::StepsBack,
        Strategy::FallBack,
        Strategy::FallForward,
    ];

    /// The snake_case name used in manifests and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Strategy::StepForward => "step_forward",
            Strategy::StepsForward => "steps_forward",
            Strategy::ForwardRoll => "forward_roll",
            Strategy::SideStep => "side_step",
            Strategy::StepBack => "step_back",
            Strategy::StepsBack => "steps_back",
            Strategy::FallBack => "fall_back",
            Strategy::FallForward => "fall_forward",
        }
    }
}

/// What a base motion is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BaseKind {
    Walk,
    Idle,
}

impl BaseKind {
    /// The snake_case name used in manifests, JSON and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            BaseKind::Walk => "walk",
            BaseKind::Idle => "idle",
        }
    }
}

impl std::str::FromStr for BaseKind {
    type Err = String;

    /// `walk` or `idle`.
    fn from_str(s: &str) -> Result<BaseKind, String> {
        match s {
            "walk" => Ok(BaseKind::Walk),
            "idle" => Ok(BaseKind::Idle),
            _ => Err(format!("unknown base motion '{s}' (valid: walk, idle)")),
        }
    }
}

/// One reaction of the library in one mirror.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    /// Entry name (the same for both mirrors).
    pub name: String,
    pub strategy: Strategy,
    /// True for the left↔right mirror image of the captured motion.
    pub mirrored: bool,
    /// The motion on the library's character.
    pub clip: Clip,
    /// Source file, relative to the library folder.
    pub file: String,
    /// Span of the source file used, seconds.
    pub span_s: [f32; 2],
    /// Seconds into the clip where the reaction's own motion starts (after any standing
    /// lead-in): the manifest's `onset_s`, or [`reaction_onset`].
    pub onset_s: f32,
}

/// A reaction starts where its chest first moves faster than this, m/s ([`reaction_onset`]).
pub const ONSET_CHEST_SPEED: f32 = 0.3;

/// Seconds into `clip` (on `character`) where its chest first moves faster than
/// [`ONSET_CHEST_SPEED`] (central differences): where a reaction's own motion starts after a
/// standing lead-in. 0 for a clip already moving at its first frame.
pub fn reaction_onset(clip: &Clip, character: &Character) -> f32 {
    let chest: Vec<glam::Vec3> = clip
        .poses()
        .iter()
        .map(|p| crate::motion::forward_kinematics(character, p)[Body::Chest.index()].position)
        .collect();
    let n = chest.len();
    (0..n)
        .find(|&i| {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            b > a && chest[b].distance(chest[a]) * clip.fps() / (b - a) as f32 > ONSET_CHEST_SPEED
        })
        .map_or(0.0, |i| i as f32 / clip.fps())
}

/// A motion the character plays before an impact (walk or fight idle), or an opponent's.
#[derive(Clone, Debug, PartialEq)]
pub struct Motion {
    pub name: String,
    /// `Some` for base motions, `None` for opponent motions.
    pub kind: Option<BaseKind>,
    pub clip: Clip,
    pub file: String,
    pub span_s: [f32; 2],
}

/// The loaded library.
#[derive(Clone, Debug, PartialEq)]
pub struct Library {
    pub character: Character,
    /// Reaction entries; each manifest entry appears twice (mirrored false, then true).
    pub entries: Vec<Entry>,
    pub base_motions: Vec<Motion>,
    pub opponent_motions: Vec<Motion>,
    /// Get-up motions (lying on the ground → standing), for reactions that end lying down;
    /// which one fits is chosen by window-error alignment, not by a label.
    pub getup_motions: Vec<Motion>,
}

/// Why a library could not be loaded or queried.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LibraryError {
    #[error("{file}: not a valid library manifest: {message}")]
    Manifest { file: String, message: String },
    #[error("{file}: cannot read: {message}")]
    Read { file: String, message: String },
    #[error(transparent)]
    Bvh(#[from] BvhError),
    #[error("{file}: {source}")]
    Retarget { file: String, source: RetargetError },
    #[error("the library has no reaction entries")]
    NoEntries,
    #[error("name '{0}' is used twice in the library")]
    DuplicateName(String),
    #[error("no clip named '{name}' (available: {available})")]
    UnknownClip { name: String, available: String },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    character: CharacterSpec,
    #[serde(default)]
    base: Vec<BaseSpec>,
    #[serde(default)]
    opponent: Vec<ClipSpec>,
    #[serde(default)]
    entry: Vec<EntrySpec>,
    #[serde(default)]
    getup: Vec<ClipSpec>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CharacterSpec {
    source: String,
    map: Option<String>,
    height_m: f32,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ClipSpec {
    name: String,
    file: String,
    map: Option<String>,
    span_s: [f32; 2],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BaseSpec {
    #[serde(flatten)]
    clip: ClipSpec,
    kind: BaseKind,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EntrySpec {
    #[serde(flatten)]
    clip: ClipSpec,
    strategy: Strategy,
    /// Seconds into the span where the reaction's own motion starts (default: detected,
    /// [`reaction_onset`]).
    onset_s: Option<f32>,
}

/// The manifest's file name inside a library folder.
pub const MANIFEST: &str = "library.toml";

macro_rules! embed {
    ($($path:literal),* $(,)?) => {
        &[$(($path, include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/", $path)) as &[u8])),*]
    };
}

/// The shipped library's files (path relative to `assets/`, contents).
pub const EMBEDDED: &[(&str, &[u8])] = embed!(
    "library.toml",
    "maps/cmu.toml",
    "maps/deepmimic.toml",
    "cmu/35_04_walk_30fps.bvh",
    "cmu/13_17_boxing_guard_idle_30fps.bvh",
    "cmu/83_44_step_forward_30fps.bvh",
    "cmu/22_12_stumble_into_B_30fps.bvh",
    "cmu/128_10_dive_roll_30fps.bvh",
    "cmu/83_01_sidestep_right_30fps.bvh",
    "cmu/76_11_quick_steps_back_30fps.bvh",
    "cmu/90_18_rug_pull_fall_30fps.bvh",
    "cmu/90_17_banana_peel_slip_30fps.bvh",
    "cmu/90_16_fall_on_face_30fps.bvh",
    "deepmimic/humanoid3d_punch.bvh",
    "deepmimic/humanoid3d_walk.bvh",
    "deepmimic/humanoid3d_getup_facedown.bvh",
    "deepmimic/humanoid3d_getup_faceup.bvh",
);

/// The bytes of a shipped asset (path relative to `assets/`).
pub fn embedded_file(path: &str) -> Option<&'static [u8]> {
    EMBEDDED.iter().find(|(p, _)| *p == path).map(|(_, b)| *b)
}

impl Library {
    /// The library shipped inside the binary.
    pub fn embedded() -> Result<Library, LibraryError> {
        Library::load_with(
            |path| {
                embedded_file(path)
                    .map(<[u8]>::to_vec)
                    .ok_or_else(|| format!("'{path}' is not a shipped asset"))
            },
            "<embedded>",
        )
    }

    /// A library from a folder holding `library.toml` and the files it names.
    pub fn from_dir(dir: &Path) -> Result<Library, LibraryError> {
        Library::load_with(
            |path| std::fs::read(dir.join(path)).map_err(|e| e.to_string()),
            &dir.display().to_string(),
        )
    }

    /// Loads through `read` (relative path → bytes); `origin` prefixes file names in errors.
    fn load_with(
        read: impl Fn(&str) -> Result<Vec<u8>, String>,
        origin: &str,
    ) -> Result<Library, LibraryError> {
        let full = |path: &str| format!("{origin}/{path}");
        let read_file = |path: &str| {
            read(path).map_err(|message| LibraryError::Read {
                file: full(path),
                message,
            })
        };
        let manifest_bytes = read_file(MANIFEST)?;
        let text = String::from_utf8(manifest_bytes).map_err(|_| LibraryError::Manifest {
            file: full(MANIFEST),
            message: "not UTF-8 text".into(),
        })?;
        let manifest: Manifest = toml::from_str(&text).map_err(|e| LibraryError::Manifest {
            file: full(MANIFEST),
            message: e.message().to_string(),
        })?;
        if manifest.entry.is_empty() {
            return Err(LibraryError::NoEntries);
        }
        let load_bvh = |path: &str| -> Result<Bvh, LibraryError> {
            Ok(Bvh::parse(&read_file(path)?, &full(path))?)
        };
        let load_map = |path: &Option<String>| -> Result<Option<JointMap>, LibraryError> {
            let Some(path) = path else { return Ok(None) };
            let text = String::from_utf8_lossy(&read_file(path)?).into_owned();
            JointMap::from_toml(&text, &full(path))
                .map(Some)
                .map_err(|source| LibraryError::Retarget {
                    file: full(path),
                    source,
                })
        };

        let spec = &manifest.character;
        let map = load_map(&spec.map)?.unwrap_or_else(JointMap::cmu);
        let rest =
            retarget::rest_skeleton(&load_bvh(&spec.source)?, &map, None).map_err(|source| {
                LibraryError::Retarget {
                    file: full(&spec.source),
                    source,
                }
            })?;
        if !(spec.height_m.is_finite() && spec.height_m > 0.5 && spec.height_m < 3.0) {
            return Err(LibraryError::Manifest {
                file: full(MANIFEST),
                message: format!("character height_m {} is outside 0.5–3 m", spec.height_m),
            });
        }
        let character = Character::from_rest_skeleton(
            &scaled_to_height(&rest.with_straight_legs(), spec.height_m),
            &CharacterParams::default(),
        );

        let load_clip = |spec: &ClipSpec, cleaning: &CleanConfig| -> Result<Clip, LibraryError> {
            let bvh = load_bvh(&spec.file)?;
            let map = load_map(&spec.map)?;
            let wrap = |source| LibraryError::Retarget {
                file: full(&spec.file),
                source,
            };
            let [start, end] = spec.span_s;
            let fps = bvh.fps();
            let (first, last) =
                span_frames(start, end, fps, bvh.frame_count()).ok_or_else(|| {
                    wrap(RetargetError::Clip(ClipError::BadSpan {
                        name: spec.name.clone(),
                        start,
                        end,
                        duration: (bvh.frame_count() - 1) as f32 / fps,
                    }))
                })?;
            let cut = bvh.frames(first, last);
            let clip = retarget::import(
                &cut,
                map.as_ref(),
                &character,
                &RetargetOptions::default(),
                &spec.name,
            )
            .map_err(wrap)?;
            let (clean, _) = clean_clip(&clip, &character, cleaning)
                .map_err(|e| wrap(RetargetError::Clip(e)))?;
            Ok(clean)
        };

        let mut names = std::collections::HashSet::new();
        let mut check_name = |name: &str| {
            if names.insert(name.to_string()) {
                Ok(())
            } else {
                Err(LibraryError::DuplicateName(name.to_string()))
            }
        };
        let mut entries = Vec::with_capacity(manifest.entry.len() * 2);
        for e in &manifest.entry {
            check_name(&e.clip.name)?;
            let clip = load_clip(&e.clip, &CleanConfig::default())?;
            let onset_s = match e.onset_s {
                Some(t) if t.is_finite() && (0.0..=clip.duration()).contains(&t) => t,
                Some(t) => {
                    return Err(LibraryError::Manifest {
                        file: full(MANIFEST),
                        message: format!(
                            "entry '{}': onset_s {t} is outside its clip (0 to {:.2} s)",
                            e.clip.name,
                            clip.duration()
                        ),
                    });
                }
                None => reaction_onset(&clip, &character),
            };
            let mirrored = mirror_clip(&clip);
            for (mirror, clip) in [(false, clip), (true, mirrored)] {
                entries.push(Entry {
                    name: e.clip.name.clone(),
                    strategy: e.strategy,
                    mirrored: mirror,
                    clip,
                    file: e.clip.file.clone(),
                    span_s: e.clip.span_s,
                    onset_s,
                });
            }
        }
        let mut motion = |s: &ClipSpec,
                          kind: Option<BaseKind>,
                          cleaning: &CleanConfig|
         -> Result<Motion, LibraryError> {
            check_name(&s.name)?;
            Ok(Motion {
                name: s.name.clone(),
                kind,
                clip: load_clip(s, cleaning)?,
                file: s.file.clone(),
                span_s: s.span_s,
            })
        };
        let base_motions = manifest
            .base
            .iter()
            .map(|b| motion(&b.clip, Some(b.kind), &CleanConfig::default()))
            .collect::<Result<Vec<_>, _>>()?;
        let opponent_motions = manifest
            .opponent
            .iter()
            .map(|o| motion(o, None, &CleanConfig::default()))
            .collect::<Result<Vec<_>, _>>()?;
        let getup_motions = manifest
            .getup
            .iter()
            .map(|g| motion(g, None, &CleanConfig::getup()))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Library {
            character,
            entries,
            base_motions,
            opponent_motions,
            getup_motions,
        })
    }

    /// A fingerprint of the reaction entries (names, mirrors, strategies and every pose's
    /// bits, FNV-1a): datasets and models made on another library refuse to load.
    pub fn fingerprint(&self) -> String {
        let mut h = crate::hash::Fnv1a::default();
        let mut eat = |bytes: &[u8]| h.write(bytes);
        for e in &self.entries {
            eat(e.name.as_bytes());
            eat(&[u8::from(e.mirrored), e.strategy as u8]);
            eat(&e.clip.fps().to_le_bytes());
            for p in e.clip.poses() {
                for x in p.root_position.to_array() {
                    eat(&x.to_le_bytes());
                }
                for q in &p.rotations {
                    for x in q.to_array() {
                        eat(&x.to_le_bytes());
                    }
                }
            }
        }
        format!("{:016x}", h.finish())
    }

    /// Display names of the entries, in order (`name` or `name (mirrored)`).
    pub fn entry_names(&self) -> Vec<String> {
        self.entries
            .iter()
            .map(|e| {
                if e.mirrored {
                    format!("{} (mirrored)", e.name)
                } else {
                    e.name.clone()
                }
            })
            .collect()
    }

    /// The entry `name` in the given mirror.
    pub fn entry(&self, name: &str, mirrored: bool) -> Option<&Entry> {
        self.entries
            .iter()
            .find(|e| e.name == name && e.mirrored == mirrored)
    }

    /// The first base motion of `kind`.
    pub fn base(&self, kind: BaseKind) -> Option<&Motion> {
        self.base_motions.iter().find(|m| m.kind == Some(kind))
    }

    /// Any clip by name — a reaction entry (in the given mirror), a base motion or an opponent
    /// motion (mirrored on request) — or an error listing the names there are.
    pub fn clip(&self, name: &str, mirrored: bool) -> Result<Clip, LibraryError> {
        if let Some(e) = self.entry(name, mirrored) {
            return Ok(e.clip.clone());
        }
        let motion = self
            .base_motions
            .iter()
            .chain(&self.opponent_motions)
            .find(|m| m.name == name);
        match motion {
            Some(m) if mirrored => Ok(mirror_clip(&m.clip)),
            Some(m) => Ok(m.clip.clone()),
            None => Err(LibraryError::UnknownClip {
                name: name.to_string(),
                available: self.clip_names().join(", "),
            }),
        }
    }

    /// Names of every clip (entries once, base motions, opponent motions).
    pub fn clip_names(&self) -> Vec<&str> {
        let mut names: Vec<&str> = self
            .entries
            .iter()
            .filter(|e| !e.mirrored)
            .map(|e| e.name.as_str())
            .collect();
        names.extend(
            self.base_motions
                .iter()
                .chain(&self.opponent_motions)
                .map(|m| m.name.as_str()),
        );
        names
    }
}

/// `rest` scaled uniformly about the root so that its standing height (lowest to highest
/// point) is `height_m`.
fn scaled_to_height(rest: &RestSkeleton, height_m: f32) -> RestSkeleton {
    let ys = rest.joints.iter().chain(&rest.tips).map(|p| p.y);
    let (lo, hi) = ys.fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), y| {
        (lo.min(y), hi.max(y))
    });
    let k = if hi > lo { height_m / (hi - lo) } else { 1.0 };
    RestSkeleton {
        joints: rest.joints.map(|p| p * k),
        tips: rest.tips.map(|p| p * k),
    }
}
