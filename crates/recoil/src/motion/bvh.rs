//! BVH (Biovision Hierarchy) reading and writing.
//!
//! The reader is hand-written so that every malformed file gives a [`BvhError`] naming the file,
//! the line and the cause: any joint count, per-joint channel lists and rotation orders, End
//! Sites, CRLF line ends and tabs. It never allocates by a size read from the file (the
//! `Frames:` header is checked against the data, not trusted) and never recurses, so hostile
//! input cannot exhaust the stack or memory beyond the size of the input itself.
//!
//! Rotation channels compose in the order listed: `Zrotation Xrotation Yrotation` is Rz·Rx·Ry.
//! Angles are degrees in files, radians everywhere else.

use crate::character::{Body, Character};
use crate::motion::Clip;
use glam::{DQuat, EulerRot, Quat, Vec3};
use std::fmt::{self, Write as _};
use std::path::Path;

/// Largest magnitude accepted for any offset or channel value (positions in any unit, angles in
/// degrees); beyond it a value is taken as garbage.
pub const VALUE_LIMIT: f32 = 1.0e6;
/// Most joints (including End Sites) a hierarchy may have.
pub const MAX_JOINTS: usize = 10_000;
/// Longest frame time accepted, seconds.
pub const MAX_FRAME_TIME_S: f64 = 10.0;
/// Largest file read from disk, bytes.
pub const MAX_FILE_BYTES: u64 = 1 << 30;
/// Relative tolerance within which a frame rate is snapped to a whole number.
pub const FPS_SNAP: f64 = 1e-4;
/// Longest joint name, bytes.
const MAX_NAME_BYTES: usize = 256;

/// A BVH channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channel {
    Xposition,
    Yposition,
    Zposition,
    Xrotation,
    Yrotation,
    Zrotation,
}

impl Channel {
    fn parse(token: &str) -> Option<Channel> {
        const ALL: [(&str, Channel); 6] = [
            ("xposition", Channel::Xposition),
            ("yposition", Channel::Yposition),
            ("zposition", Channel::Zposition),
            ("xrotation", Channel::Xrotation),
            ("yrotation", Channel::Yrotation),
            ("zrotation", Channel::Zrotation),
        ];
        ALL.iter()
            .find(|(n, _)| token.eq_ignore_ascii_case(n))
            .map(|(_, c)| *c)
    }

    /// The unit axis the channel moves along or turns about.
    pub fn axis(self) -> Vec3 {
        match self {
            Channel::Xposition | Channel::Xrotation => Vec3::X,
            Channel::Yposition | Channel::Yrotation => Vec3::Y,
            Channel::Zposition | Channel::Zrotation => Vec3::Z,
        }
    }

    /// True for the three rotation channels.
    pub fn is_rotation(self) -> bool {
        matches!(
            self,
            Channel::Xrotation | Channel::Yrotation | Channel::Zrotation
        )
    }
}

/// One joint of a BVH hierarchy (End Sites included, marked `end_site`, with no channels).
#[derive(Clone, Debug, PartialEq)]
pub struct BvhJoint {
    /// Name as written (End Sites: `<parent name>_end`).
    pub name: String,
    /// Index of the parent joint (`None` for the root).
    pub parent: Option<usize>,
    /// Rest offset from the parent joint, in file units and axes.
    pub offset: Vec3,
    /// Channels in file order.
    pub channels: Vec<Channel>,
    /// Index of this joint's first channel within a frame's values.
    pub first_channel: usize,
    /// True for an End Site.
    pub end_site: bool,
    /// Line the joint is declared on.
    pub line: usize,
}

/// A parsed BVH file: the hierarchy (joints in file order, parents first) and the motion.
#[derive(Clone, Debug, PartialEq)]
pub struct Bvh {
    pub joints: Vec<BvhJoint>,
    /// Seconds per frame.
    pub frame_time: f64,
    channel_count: usize,
    values: Vec<f32>,
    /// What reading forgave (a `Frames:` header that miscounts the data, a torn last row):
    /// empty for a clean file, and always empty when read strictly.
    pub warnings: Vec<BvhWarning>,
}

/// Something a lenient read forgave, with where it is.
#[derive(Debug, Clone, PartialEq)]
pub struct BvhWarning {
    pub file: String,
    pub line: usize,
    pub kind: BvhWarningKind,
}

/// What a lenient read forgave.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BvhWarningKind {
    /// The data holds `found` complete frames where `Frames:` says `declared`: all complete
    /// rows are read (Blender and assimp read such files too).
    #[error("Frames: says {declared}, the data holds {found} complete frames: read {found}")]
    FrameCount { declared: usize, found: usize },
    /// The last row stops short (a file cut off while written): dropped.
    #[error("the last frame holds {found} of {expected} values: dropped")]
    TornLastRow { found: usize, expected: usize },
}

impl fmt::Display for BvhWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}: {}", self.file, self.line, self.kind)
    }
}

/// What is wrong with a BVH file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BvhErrorKind {
    #[error("cannot read the file: {0}")]
    Io(String),
    #[error("the file is empty")]
    Empty,
    #[error("not a text file (invalid UTF-8)")]
    NotText,
    #[error("expected {expected}, found {found}")]
    Unexpected { expected: String, found: String },
    #[error("unexpected end of file: {0}")]
    Truncated(String),
    #[error("'{token}' is not a number")]
    NotANumber { token: String },
    #[error("value {value} is not finite")]
    NonFinite { value: String },
    #[error("value {value} is absurd (magnitude above {limit})")]
    Absurd { value: f32, limit: f32 },
    #[error("unknown channel '{0}' (expected Xposition … Zrotation)")]
    UnknownChannel(String),
    #[error("channel count {0} out of range (0 to 6)")]
    BadChannelCount(String),
    #[error("channel {0:?} listed twice on one joint")]
    DuplicateChannel(Channel),
    #[error("MOTION while {0} joint(s) are still open ('{{' without '}}')")]
    Unclosed(usize),
    #[error("'}}' without a matching '{{'")]
    UnbalancedClose,
    #[error("joint name '{0}' defined twice")]
    DuplicateName(String),
    #[error("more than {MAX_JOINTS} joints")]
    TooManyJoints,
    #[error("only one ROOT is supported")]
    SecondRoot,
    #[error("no MOTION section")]
    NoMotion,
    #[error("the hierarchy has no channels")]
    NoChannels,
    #[error("frame count {0} out of range (at least 1)")]
    BadFrameCount(String),
    #[error("frame time {0} s is not positive and at most {MAX_FRAME_TIME_S} s")]
    BadFrameTime(String),
    #[error("a frame line holds {found} values, the hierarchy has {expected} channels")]
    WrongValueCount { found: usize, expected: usize },
    #[error("the data goes on past the {declared} frames that Frames: declares")]
    TooManyFrames { declared: usize },
    #[error("Frames: says {declared}, the data holds {found} frames")]
    FrameCountMismatch { declared: usize, found: usize },
}

/// A BVH error: file, line (1-based; 0 when not tied to a line) and cause.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct BvhError {
    pub file: String,
    pub line: usize,
    pub kind: BvhErrorKind,
}

impl fmt::Display for BvhError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line > 0 {
            write!(f, "{}:{}: {}", self.file, self.line, self.kind)
        } else {
            write!(f, "{}: {}", self.file, self.kind)
        }
    }
}

/// Splits text into tokens (runs of non-whitespace; `{` and `}` stand alone) with line numbers.
struct Lexer<'a> {
    text: &'a str,
    pos: usize,
    line: usize,
}

impl<'a> Lexer<'a> {
    fn next(&mut self) -> Option<(&'a str, usize)> {
        let bytes = self.text.as_bytes();
        while self.pos < bytes.len() && bytes[self.pos].is_ascii_whitespace() {
            if bytes[self.pos] == b'\n' {
                self.line += 1;
            }
            self.pos += 1;
        }
        if self.pos >= bytes.len() {
            return None;
        }
        let start = self.pos;
        if matches!(bytes[start], b'{' | b'}') {
            self.pos += 1;
        } else {
            while self.pos < bytes.len()
                && !bytes[self.pos].is_ascii_whitespace()
                && !matches!(bytes[self.pos], b'{' | b'}')
            {
                self.pos += 1;
            }
        }
        Some((&self.text[start..self.pos], self.line))
    }
}

/// A token shown in an error: quoted, escaped, cut to a readable length.
fn show(token: &str) -> String {
    const MAX: usize = 40;
    let mut s: String = token.chars().take(MAX).collect();
    if token.chars().count() > MAX {
        s.push('…');
    }
    format!("{s:?}")
}

struct Parser<'a> {
    lexer: Lexer<'a>,
    file: &'a str,
    last_line: usize,
}

impl<'a> Parser<'a> {
    fn err(&self, line: usize, kind: BvhErrorKind) -> BvhError {
        BvhError {
            file: self.file.to_string(),
            line,
            kind,
        }
    }

    fn next(&mut self, what: &str) -> Result<(&'a str, usize), BvhError> {
        match self.lexer.next() {
            Some((t, line)) => {
                self.last_line = line;
                Ok((t, line))
            }
            None => Err(self.err(
                self.lexer.line,
                BvhErrorKind::Truncated(format!("expected {what}")),
            )),
        }
    }

    fn expect(&mut self, keyword: &str) -> Result<usize, BvhError> {
        let (t, line) = self.next(keyword)?;
        if t.eq_ignore_ascii_case(keyword) {
            Ok(line)
        } else {
            Err(self.err(
                line,
                BvhErrorKind::Unexpected {
                    expected: keyword.to_string(),
                    found: show(t),
                },
            ))
        }
    }

    fn number(&mut self, what: &str) -> Result<f32, BvhError> {
        let (t, line) = self.next(what)?;
        parse_value(t).map_err(|kind| self.err(line, kind))
    }

    fn vec3(&mut self) -> Result<Vec3, BvhError> {
        Ok(Vec3::new(
            self.number("an OFFSET value")?,
            self.number("an OFFSET value")?,
            self.number("an OFFSET value")?,
        ))
    }

    /// A joint name: the tokens up to `{` (names with spaces are joined by one space).
    fn name(&mut self) -> Result<(String, usize), BvhError> {
        let (first, line) = self.next("a joint name")?;
        if first == "{" || first == "}" {
            return Err(self.err(
                line,
                BvhErrorKind::Unexpected {
                    expected: "a joint name".into(),
                    found: show(first),
                },
            ));
        }
        let mut name = first.to_string();
        loop {
            let (t, l) = self.next("'{'")?;
            if t == "{" {
                break;
            }
            if t == "}" || name.len() + t.len() >= MAX_NAME_BYTES {
                return Err(self.err(
                    l,
                    BvhErrorKind::Unexpected {
                        expected: "'{'".into(),
                        found: show(t),
                    },
                ));
            }
            name.push(' ');
            name.push_str(t);
        }
        Ok((name, line))
    }
}

fn parse_value(t: &str) -> Result<f32, BvhErrorKind> {
    let v: f32 = t
        .parse()
        .map_err(|_| BvhErrorKind::NotANumber { token: show(t) })?;
    if !v.is_finite() {
        return Err(BvhErrorKind::NonFinite { value: show(t) });
    }
    if v.abs() > VALUE_LIMIT {
        return Err(BvhErrorKind::Absurd {
            value: v,
            limit: VALUE_LIMIT,
        });
    }
    Ok(v)
}

impl Bvh {
    /// Reads and parses a BVH file leniently ([`Bvh::parse`]).
    pub fn from_file(path: &Path) -> Result<Bvh, BvhError> {
        Bvh::from_file_with(path, false)
    }

    /// Reads and parses a BVH file; `strict` refuses what [`Bvh::parse`] forgives.
    pub fn from_file_with(path: &Path, strict: bool) -> Result<Bvh, BvhError> {
        let file = path.display().to_string();
        let io = |e: std::io::Error| BvhError {
            file: file.clone(),
            line: 0,
            kind: BvhErrorKind::Io(e.to_string()),
        };
        let meta = std::fs::metadata(path).map_err(io)?;
        if meta.len() > MAX_FILE_BYTES {
            return Err(BvhError {
                file,
                line: 0,
                kind: BvhErrorKind::Io(format!("file is larger than {MAX_FILE_BYTES} bytes")),
            });
        }
        let bytes = std::fs::read(path).map_err(io)?;
        Bvh::parse_with(&bytes, &file, strict)
    }

    /// Parses BVH text leniently; `file` names the source in errors and warnings. A `Frames:`
    /// header that miscounts the data, or a last row cut short, is read anyway (every complete
    /// row) with a [`BvhWarning`] in [`Bvh::warnings`]; everything else malformed is an error.
    ///
    /// ```
    /// use recoil::motion::bvh::{Bvh, BvhErrorKind, BvhWarningKind};
    ///
    /// let text = "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n}\nMOTION\nFrames: 2\nFrame Time: 0.5\n0 1 0\n";
    /// let bvh = Bvh::parse(text.as_bytes(), "short.bvh").unwrap();
    /// assert_eq!(bvh.frame_count(), 1);
    /// assert_eq!(bvh.warnings[0].kind, BvhWarningKind::FrameCount { declared: 2, found: 1 });
    /// assert_eq!(
    ///     bvh.warnings[0].to_string(),
    ///     "short.bvh:8: Frames: says 2, the data holds 1 complete frames: read 1"
    /// );
    /// let err = Bvh::parse_with(text.as_bytes(), "short.bvh", true).unwrap_err();
    /// assert_eq!(err.kind, BvhErrorKind::FrameCountMismatch { declared: 2, found: 1 });
    /// ```
    pub fn parse(bytes: &[u8], file: &str) -> Result<Bvh, BvhError> {
        Bvh::parse_with(bytes, file, false)
    }

    /// Parses BVH text; `strict` makes a miscounted `Frames:` header and a torn last row
    /// errors instead of warnings.
    pub fn parse_with(bytes: &[u8], file: &str, strict: bool) -> Result<Bvh, BvhError> {
        let err = |line, kind| BvhError {
            file: file.to_string(),
            line,
            kind,
        };
        let text = std::str::from_utf8(bytes).map_err(|e| {
            let line = 1 + bytes[..e.valid_up_to()]
                .iter()
                .filter(|&&b| b == b'\n')
                .count();
            err(line, BvhErrorKind::NotText)
        })?;
        if text.trim().is_empty() {
            return Err(err(0, BvhErrorKind::Empty));
        }
        let mut p = Parser {
            lexer: Lexer {
                text,
                pos: 0,
                line: 1,
            },
            file,
            last_line: 1,
        };
        p.expect("HIERARCHY")?;
        p.expect("ROOT")?;
        let joints = parse_hierarchy(&mut p)?;
        let channel_count: usize = joints.iter().map(|j| j.channels.len()).sum();
        match p.lexer.next() {
            None => return Err(p.err(p.last_line, BvhErrorKind::NoMotion)),
            Some((t, line)) if t.eq_ignore_ascii_case("ROOT") => {
                return Err(p.err(line, BvhErrorKind::SecondRoot));
            }
            Some((t, line)) if !t.eq_ignore_ascii_case("MOTION") => {
                return Err(p.err(
                    line,
                    BvhErrorKind::Unexpected {
                        expected: "MOTION".into(),
                        found: show(t),
                    },
                ));
            }
            Some(_) => {}
        }
        if channel_count == 0 {
            return Err(p.err(p.last_line, BvhErrorKind::NoChannels));
        }
        let frames_line = p.expect("Frames:")?;
        let (t, line) = p.next("the frame count")?;
        let declared: usize = match t.parse::<usize>() {
            Ok(n) if n >= 1 => n,
            _ => return Err(p.err(line, BvhErrorKind::BadFrameCount(show(t)))),
        };
        p.expect("Frame")?;
        p.expect("Time:")?;
        let (t, line) = p.next("the frame time")?;
        let frame_time: f64 = match t.parse::<f64>() {
            Ok(v) if v.is_finite() && v > 0.0 && v <= MAX_FRAME_TIME_S => v,
            _ => return Err(p.err(line, BvhErrorKind::BadFrameTime(show(t)))),
        };
        let (values, warnings) =
            parse_values(&mut p, channel_count, declared, frames_line, strict)?;
        Ok(Bvh {
            joints,
            frame_time,
            channel_count,
            values,
            warnings,
        })
    }

    /// Frames per second: 1 / frame time, snapped to the nearest whole number when within
    /// [`FPS_SNAP`] of it (files write 1/30 s as 0.0333333).
    pub fn fps(&self) -> f32 {
        let fps = 1.0 / self.frame_time;
        let whole = fps.round();
        (if (fps - whole).abs() < FPS_SNAP * whole {
            whole
        } else {
            fps
        }) as f32
    }

    /// Number of frames (≥ 1).
    pub fn frame_count(&self) -> usize {
        self.values.len() / self.channel_count
    }

    /// Channels per frame.
    pub fn channel_count(&self) -> usize {
        self.channel_count
    }

    /// The values of frame `f` (file units and degrees).
    pub fn frame(&self, f: usize) -> &[f32] {
        &self.values[f * self.channel_count..(f + 1) * self.channel_count]
    }

    /// Index of the (non-End-Site) joint called `name`.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.joints
            .iter()
            .position(|j| !j.end_site && j.name == name)
    }

    /// The joint `name` stands for: the joint of that name, else the one joint named
    /// `PREFIX:name` (a namespace prefix, as Mixamo's `mixamorig:`).
    pub fn find_unprefixed(&self, name: &str) -> Option<usize> {
        self.find(name).or_else(|| {
            let mut hits = self.joints.iter().enumerate().filter(|(_, j)| {
                !j.end_site
                    && j.name
                        .rsplit_once(':')
                        .is_some_and(|(_, tail)| tail == name)
            });
            match (hits.next(), hits.next()) {
                (Some((i, _)), None) => Some(i),
                _ => None,
            }
        })
    }

    /// Names of all non-End-Site joints.
    pub fn joint_names(&self) -> Vec<&str> {
        self.joints
            .iter()
            .filter(|j| !j.end_site)
            .map(|j| j.name.as_str())
            .collect()
    }

    /// Local rotation of `joint` at frame `f`: its rotation channels composed in file order.
    pub fn local_rotation(&self, joint: usize, f: usize) -> Quat {
        let j = &self.joints[joint];
        let values = &self.frame(f)[j.first_channel..j.first_channel + j.channels.len()];
        let mut q = DQuat::IDENTITY;
        for (c, v) in j.channels.iter().zip(values) {
            if c.is_rotation() {
                q *= DQuat::from_axis_angle(c.axis().as_dvec3(), (*v as f64).to_radians());
            }
        }
        q.normalize().as_quat()
    }

    /// Local translation of `joint` at frame `f`: its offset plus its position channels.
    pub fn local_translation(&self, joint: usize, f: usize) -> Vec3 {
        let j = &self.joints[joint];
        let values = &self.frame(f)[j.first_channel..j.first_channel + j.channels.len()];
        let mut t = j.offset;
        for (c, v) in j.channels.iter().zip(values) {
            if !c.is_rotation() {
                t += c.axis() * *v;
            }
        }
        t
    }

    /// World positions of every joint in the rest pose (all channels zero), file units.
    pub fn rest_positions(&self) -> Vec<Vec3> {
        let mut out: Vec<Vec3> = Vec::with_capacity(self.joints.len());
        for j in &self.joints {
            let base = j.parent.map_or(Vec3::ZERO, |p| out[p]);
            out.push(base + j.offset);
        }
        out
    }

    /// World rotations and positions of every joint at frame `f`, file units.
    pub fn world_transforms(&self, f: usize) -> (Vec<Quat>, Vec<Vec3>) {
        let mut rot: Vec<Quat> = Vec::with_capacity(self.joints.len());
        let mut pos: Vec<Vec3> = Vec::with_capacity(self.joints.len());
        for (i, j) in self.joints.iter().enumerate() {
            let local_t = self.local_translation(i, f);
            let local_r = self.local_rotation(i, f);
            let (r, p) = match j.parent {
                None => (local_r, local_t),
                Some(pa) => ((rot[pa] * local_r).normalize(), pos[pa] + rot[pa] * local_t),
            };
            rot.push(r);
            pos.push(p);
        }
        (rot, pos)
    }

    /// The same hierarchy with only frames `first..=last` (clamped to the motion).
    pub fn frames(&self, first: usize, last: usize) -> Bvh {
        let n = self.frame_count();
        let last = last.min(n - 1);
        let first = first.min(last);
        Bvh {
            joints: self.joints.clone(),
            frame_time: self.frame_time,
            channel_count: self.channel_count,
            values: self.values[first * self.channel_count..(last + 1) * self.channel_count]
                .to_vec(),
            warnings: self.warnings.clone(),
        }
    }
}

/// The hierarchy after `ROOT`, read iteratively with a stack of open joints.
fn parse_hierarchy(p: &mut Parser<'_>) -> Result<Vec<BvhJoint>, BvhError> {
    let mut joints: Vec<BvhJoint> = Vec::new();
    let mut open: Vec<usize> = Vec::new();
    let mut channel_total = 0usize;
    let (name, line) = p.name()?;
    let mut names = std::collections::HashSet::new();
    names.insert(name.clone());
    joints.push(BvhJoint {
        name,
        parent: None,
        offset: Vec3::ZERO,
        channels: Vec::new(),
        first_channel: 0,
        end_site: false,
        line,
    });
    open.push(0);
    while let Some(&top) = open.last() {
        let (t, line) = p.next("'}'")?;
        match t.to_ascii_uppercase().as_str() {
            "OFFSET" => joints[top].offset = p.vec3()?,
            "CHANNELS" => {
                let (n, nline) = p.next("the channel count")?;
                let count = match n.parse::<usize>() {
                    Ok(c) if c <= 6 => c,
                    _ => return Err(p.err(nline, BvhErrorKind::BadChannelCount(show(n)))),
                };
                let mut channels = Vec::with_capacity(count);
                for _ in 0..count {
                    let (c, cline) = p.next("a channel name")?;
                    let channel = Channel::parse(c)
                        .ok_or_else(|| p.err(cline, BvhErrorKind::UnknownChannel(show(c))))?;
                    if channels.contains(&channel) {
                        return Err(p.err(cline, BvhErrorKind::DuplicateChannel(channel)));
                    }
                    channels.push(channel);
                }
                // A second CHANNELS line replaces the first; channel indices are assigned below.
                joints[top].channels = channels;
            }
            "JOINT" => {
                let (name, jline) = p.name()?;
                if !names.insert(name.clone()) {
                    return Err(p.err(jline, BvhErrorKind::DuplicateName(name)));
                }
                if joints.len() >= MAX_JOINTS {
                    return Err(p.err(jline, BvhErrorKind::TooManyJoints));
                }
                joints.push(BvhJoint {
                    name,
                    parent: Some(top),
                    offset: Vec3::ZERO,
                    channels: Vec::new(),
                    first_channel: 0,
                    end_site: false,
                    line: jline,
                });
                open.push(joints.len() - 1);
            }
            "END" => {
                p.expect("Site")?;
                p.expect("{")?;
                p.expect("OFFSET")?;
                let offset = p.vec3()?;
                p.expect("}")?;
                if joints.len() >= MAX_JOINTS {
                    return Err(p.err(line, BvhErrorKind::TooManyJoints));
                }
                let name = format!("{}_end", joints[top].name);
                joints.push(BvhJoint {
                    name,
                    parent: Some(top),
                    offset,
                    channels: Vec::new(),
                    first_channel: 0,
                    end_site: true,
                    line,
                });
            }
            "}" => {
                open.pop();
            }
            "ROOT" => return Err(p.err(line, BvhErrorKind::SecondRoot)),
            "MOTION" => return Err(p.err(line, BvhErrorKind::Unclosed(open.len()))),
            _ => {
                return Err(p.err(
                    line,
                    BvhErrorKind::Unexpected {
                        expected: "OFFSET, CHANNELS, JOINT, End Site or '}'".into(),
                        found: show(t),
                    },
                ));
            }
        }
    }
    for j in &mut joints {
        j.first_channel = channel_total;
        channel_total += j.channels.len();
    }
    // A stray '}' right after the hierarchy is an unbalanced brace, not a missing MOTION.
    let mut peek = Lexer {
        text: p.lexer.text,
        pos: p.lexer.pos,
        line: p.lexer.line,
    };
    if let Some(("}", line)) = peek.next() {
        return Err(p.err(line, BvhErrorKind::UnbalancedClose));
    }
    Ok(joints)
}

/// The motion values: one frame per line, each line exactly `channels` values. Strictly, the
/// rows must number `declared`; leniently, every complete row is read and a short last row
/// dropped, each with a warning.
fn parse_values(
    p: &mut Parser<'_>,
    channels: usize,
    declared: usize,
    frames_line: usize,
    strict: bool,
) -> Result<(Vec<f32>, Vec<BvhWarning>), BvhError> {
    let wrong = |p: &Parser<'_>, line: usize, count: usize| {
        p.err(
            line,
            BvhErrorKind::WrongValueCount {
                found: count,
                expected: channels,
            },
        )
    };
    let mut warnings = Vec::new();
    let mut values = Vec::new();
    let mut line_start = 0usize;
    let mut current_line = 0usize;
    while let Some((t, line)) = p.lexer.next() {
        if line != current_line {
            // A finished line must hold exactly one frame.
            if current_line != 0 && values.len() - line_start != channels {
                return Err(wrong(p, current_line, values.len() - line_start));
            }
            if strict && values.len() / channels >= declared {
                return Err(p.err(line, BvhErrorKind::TooManyFrames { declared }));
            }
            current_line = line;
            line_start = values.len();
        }
        values.push(parse_value(t).map_err(|kind| p.err(line, kind))?);
    }
    let last = values.len() - line_start;
    if current_line != 0 && last != channels {
        if strict || last > channels || values.len() == last {
            return Err(wrong(p, current_line, last));
        }
        values.truncate(line_start);
        warnings.push(BvhWarning {
            file: p.file.to_string(),
            line: current_line,
            kind: BvhWarningKind::TornLastRow {
                found: last,
                expected: channels,
            },
        });
    }
    let found = values.len() / channels;
    if found != declared {
        if strict || found == 0 {
            return Err(p.err(
                frames_line,
                BvhErrorKind::FrameCountMismatch { declared, found },
            ));
        }
        warnings.push(BvhWarning {
            file: p.file.to_string(),
            line: frames_line,
            kind: BvhWarningKind::FrameCount { declared, found },
        });
    }
    Ok((values, warnings))
}

/// Why [`Bvh::new`] refused its parts.
fn invalid(message: String) -> BvhError {
    BvhError {
        file: "<constructed>".into(),
        line: 0,
        kind: BvhErrorKind::Unexpected {
            expected: "a valid hierarchy".into(),
            found: message,
        },
    }
}

impl Bvh {
    /// A BVH from parts: `joints` in depth-first order (each joint's parent already open), and
    /// `values` holding whole frames of all channels. Channel indices are recomputed.
    pub fn new(
        mut joints: Vec<BvhJoint>,
        frame_time: f64,
        values: Vec<f32>,
    ) -> Result<Bvh, BvhError> {
        let mut open: Vec<usize> = Vec::new();
        let mut channel_count = 0;
        for (i, j) in joints.iter_mut().enumerate() {
            match j.parent {
                None if i == 0 => {}
                None => return Err(invalid(format!("joint {i} '{}' is a second root", j.name))),
                Some(p) => {
                    while open.last().is_some_and(|&top| top != p) {
                        open.pop();
                    }
                    if open.is_empty() {
                        return Err(invalid(format!(
                            "joint {i} '{}' does not follow its parent depth-first",
                            j.name
                        )));
                    }
                }
            }
            if j.end_site && !j.channels.is_empty() {
                return Err(invalid(format!("End Site '{}' has channels", j.name)));
            }
            if !j.end_site {
                open.push(i);
            }
            j.first_channel = channel_count;
            channel_count += j.channels.len();
        }
        if joints.is_empty()
            || channel_count == 0
            || values.is_empty()
            || !values.len().is_multiple_of(channel_count)
        {
            return Err(invalid(format!(
                "{} values do not make whole frames of {channel_count} channels",
                values.len()
            )));
        }
        if !(frame_time.is_finite() && frame_time > 0.0 && frame_time <= MAX_FRAME_TIME_S) {
            return Err(invalid(format!("frame time {frame_time}")));
        }
        Ok(Bvh {
            joints,
            frame_time,
            channel_count,
            values,
            warnings: Vec::new(),
        })
    }

    /// The motion values, frame after frame.
    pub fn values(&self) -> &[f32] {
        &self.values
    }

    /// BVH text of this file. Values are written in their shortest exact form, so parsing the
    /// text gives back the same `Bvh`.
    pub fn to_text(&self) -> String {
        let mut s = String::with_capacity(self.joints.len() * 80 + self.values.len() * 10);
        s.push_str("HIERARCHY\n");
        let mut open: Vec<usize> = Vec::new();
        let close = |s: &mut String, depth: usize| {
            let _ = writeln!(s, "{}}}", "\t".repeat(depth));
        };
        for (i, j) in self.joints.iter().enumerate() {
            while let Some(&top) = open.last() {
                if Some(top) == j.parent {
                    break;
                }
                open.pop();
                close(&mut s, open.len());
            }
            let pad = "\t".repeat(open.len());
            let o = j.offset;
            if j.end_site {
                let _ = writeln!(
                    s,
                    "{pad}End Site\n{pad}{{\n{pad}\tOFFSET {} {} {}\n{pad}}}",
                    o.x, o.y, o.z
                );
                continue;
            }
            let kind = if i == 0 { "ROOT" } else { "JOINT" };
            let _ = writeln!(
                s,
                "{pad}{kind} {}\n{pad}{{\n{pad}\tOFFSET {} {} {}",
                j.name, o.x, o.y, o.z
            );
            let names: Vec<String> = j.channels.iter().map(|c| format!("{c:?}")).collect();
            let _ = writeln!(s, "{pad}\tCHANNELS {} {}", names.len(), names.join(" "));
            open.push(i);
        }
        while !open.is_empty() {
            open.pop();
            close(&mut s, open.len());
        }
        let _ = writeln!(
            s,
            "MOTION\nFrames: {}\nFrame Time: {}",
            self.frame_count(),
            self.frame_time
        );
        for f in 0..self.frame_count() {
            let line: Vec<String> = self.frame(f).iter().map(|v| v.to_string()).collect();
            s.push_str(&line.join(" "));
            s.push('\n');
        }
        s
    }

    /// `clip` on `character`'s skeleton: ROOT `pelvis`, one JOINT per body named by the body
    /// (its rotation is the joint into that body), End Sites after the head, forearms (hand tip)
    /// and feet (toe); metres; channels `Zrotation Xrotation Yrotation` (the root also
    /// `Xposition Yposition Zposition` first, its offset zero).
    pub fn from_clip(clip: &Clip, character: &Character) -> Bvh {
        use Channel::*;
        let mut joints = Vec::with_capacity(20);
        let mut order = Vec::with_capacity(crate::character::BODY_COUNT);
        // Depth-first, children in body order.
        let mut stack = vec![(Body::Pelvis, None::<usize>)];
        while let Some((body, parent)) = stack.pop() {
            let index = joints.len();
            let root = body == Body::Pelvis;
            joints.push(BvhJoint {
                name: body.name().to_string(),
                parent,
                offset: if root {
                    Vec3::ZERO
                } else {
                    character.joint_offsets[body.index()]
                },
                channels: if root {
                    vec![
                        Xposition, Yposition, Zposition, Zrotation, Xrotation, Yrotation,
                    ]
                } else {
                    vec![Zrotation, Xrotation, Yrotation]
                },
                first_channel: 0,
                end_site: false,
                line: 0,
            });
            order.push(body);
            if body.is_end() {
                joints.push(BvhJoint {
                    name: format!("{}_end", body.name()),
                    parent: Some(index),
                    offset: character.tips[body.index()],
                    channels: Vec::new(),
                    first_channel: 0,
                    end_site: true,
                    line: 0,
                });
            }
            for child in Body::ALL.iter().rev().filter(|c| c.parent() == Some(body)) {
                stack.push((*child, Some(index)));
            }
        }
        let mut values = Vec::with_capacity(clip.frame_count() * (3 + 3 * order.len()));
        for pose in clip.poses() {
            values.extend(pose.root_position.to_array());
            for body in &order {
                let (z, x, y) = pose.rotations[body.index()]
                    .as_dquat()
                    .normalize()
                    .to_euler(EulerRot::ZXY);
                values.extend([
                    z.to_degrees() as f32,
                    x.to_degrees() as f32,
                    y.to_degrees() as f32,
                ]);
            }
        }
        Bvh::new(joints, 1.0 / clip.fps() as f64, values).expect("a clip makes a valid BVH")
    }
}

/// Writes `clip` as BVH text on `character`'s skeleton ([`Bvh::from_clip`]). Re-importing gives
/// the same poses (within 1e-5 rad / 1e-6 m).
pub fn write_clip(clip: &Clip, character: &Character) -> String {
    Bvh::from_clip(clip, character).to_text()
}
