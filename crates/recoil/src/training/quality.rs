//! The reaction-quality harness (`recoil quality`): a seeded set of hits from all around, each
//! response judged from its output motion and the character's collision shapes only — where
//! the pelvis goes, whether the upper body gives way, planted feet that slide, shapes under the
//! floor or inside each other, pops, standing as if not hit — plus regret against the
//! exhaustive search and the strategy picked per direction. The same motion measures run on
//! every shipped library clip.
//!
//! Frames: world, metres, seconds, Y up. A hit's *push direction* is horizontal: a ball's
//! velocity just before contact, or from the opponent toward the character.

use crate::character::{BODY_COUNT, Body, Character, Shape};
use crate::library::{BaseKind, Library, Strategy};
use crate::motion::heading::HeadingFrame;
use crate::motion::{BodyTransform, Pose, forward_kinematics};
use crate::physics::impact::Ball;
use crate::physics::opponent::Opponent;
use crate::physics::simulate::{Impact, Scenario};
use crate::training::evaluate::quantile;
use crate::training::respond::{Response, ResponseError};
use crate::training::scenario::{BaseChoice, launch_distance_for};
use glam::Vec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::parry;
use serde::Serialize;
use std::ops::Range;

/// A foot counts as planted while the lowest point of its shape is this close to the floor, m.
pub const PLANT_HEIGHT: f32 = 0.01;
/// *Direction*: pelvis displacement (beyond what its pre-contact velocity carries) measured
/// this long after contact, s.
pub const DIRECTION_WINDOW_S: f32 = 0.5;
/// *Direction* agrees when the pelvis moved at least this far along the push, m.
pub const DIRECTION_AGREES_M: f32 = 0.05;
/// The pre-contact velocity is measured over this long before contact, s.
pub const PRE_CONTACT_S: f32 = 0.1;
/// *Give*: the chest's position relative to the pelvis is followed this long after contact, s.
pub const GIVE_WINDOW_S: f32 = 0.4;
/// *Give* agrees when the chest moved at least this far along the push relative to the
/// pelvis (at its furthest within [`GIVE_WINDOW_S`]), m.
pub const GIVE_AGREES_M: f32 = 0.02;
/// Hits at least this strong count for the direction and give targets, N·s.
pub const STRONG_HIT_NS: f32 = 25.0;
/// *Pops* are counted from this long after contact (the hit itself may turn a body fast), s.
pub const POP_FROM_S: f32 = 0.1;
/// *Stands as if not hit* looks this long after contact, s.
pub const STILL_WINDOW_S: f32 = 1.5;
/// A lying body *hovers* when its lowest shape point stays above the floor this long, s (a
/// fall's last instants before landing are shorter).
pub const HOVER_WINDOW_S: f32 = 0.2;
/// Pelvis and feet slower than this are "still", m/s.
pub const STILL_SPEED: f32 = 0.15;
/// Pairs of bodies that overlap by more than this in the rest pose are not checked for
/// self-penetration (they touch by construction), m.
pub const REST_OVERLAP_M: f32 = 0.005;

/// How far (absolute) a measure may pass its target and still meet it: the measures are
/// computed in f32 (a still time of 9 frames at 30 fps is 0.3000000119 s, over a 0.3 s
/// target in f64).
pub const TARGET_TOLERANCE: f64 = 1e-6;

/// True when `value` meets `target` (at least it when `at_least`, else at most it), within
/// [`TARGET_TOLERANCE`].
fn meets(value: f64, target: f64, at_least: bool) -> bool {
    if at_least {
        value >= target - TARGET_TOLERANCE
    } else {
        value <= target + TARGET_TOLERANCE
    }
}

/// Targets of the default set (the numbers).
pub mod targets {
    /// Direction agrees on hits ≥ 25 N·s, share.
    pub const DIRECTION: f64 = 0.95;
    /// Upper body gives way on chest/head hits ≥ 25 N·s, share.
    pub const GIVE: f64 = 0.80;
    /// Planted-foot slide per response, p90, m.
    pub const SLIDE_P90_M: f64 = 0.15;
    /// Lowest shape point, p5, m.
    pub const LOWEST_P5_M: f64 = -0.03;
    /// Self-penetration, p95, m.
    pub const SELF_PENETRATION_P95_M: f64 = 0.03;
    /// Largest per-frame turn after 0.1 s, p90, degrees.
    pub const TURN_P90_DEG: f64 = 25.0;
    /// Stands as if not hit, p95, s.
    pub const STILL_P95_S: f64 = 0.3;
    /// Regret median and p95 vs exhaustive, share.
    pub const REGRET_MEDIAN: f64 = 0.02;
    /// See [`REGRET_MEDIAN`].
    pub const REGRET_P95: f64 = 0.10;
    /// A lying body's hover ([`super::hover`]), p95, m.
    pub const HOVER_P95_M: f64 = 0.05;
    /// Library clips: lowest shape point, m.
    pub const CLIP_LOWEST_M: f32 = -0.02;
    /// Library clips: largest per-frame turn, degrees.
    pub const CLIP_TURN_DEG: f32 = 25.0;
    /// Library clips: planted-foot slide per second, m/s.
    pub const CLIP_SLIDE_M_PER_S: f32 = 0.04;
}

/// The motion measures of a span of frames (from `from` to the end).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct MotionMeasures {
    /// Lowest point of any collision shape, m (negative: under the floor).
    pub lowest_m: f32,
    /// Deepest overlap of two non-adjacent bodies' shapes, m.
    pub self_penetration_m: f32,
    /// The pair of bodies of [`MotionMeasures::self_penetration_m`].
    pub self_penetration_pair: Option<(Body, Body)>,
    /// The frame of [`MotionMeasures::self_penetration_m`].
    pub self_penetration_frame: usize,
    /// The frame of [`MotionMeasures::lowest_m`].
    pub lowest_frame: usize,
    /// Largest turn of a body's long axis between two frames, degrees.
    pub max_turn_deg: f32,
    /// The body of [`MotionMeasures::max_turn_deg`].
    pub max_turn_body: Option<Body>,
    /// The frame it turned into.
    pub max_turn_frame: usize,
    /// Horizontal travel of the feet while planted, summed over both, m.
    pub foot_slide_m: f32,
}

/// Per-frame body transforms of `poses`.
pub fn body_frames(character: &Character, poses: &[Pose]) -> Vec<[BodyTransform; BODY_COUNT]> {
    poses
        .iter()
        .map(|p| forward_kinematics(character, p))
        .collect()
}

fn parry_shape(shape: &Shape) -> (parry::shape::SharedShape, Vec3) {
    use parry::shape::SharedShape;
    match *shape {
        Shape::Capsule { a, b, radius } => (SharedShape::capsule(a, b, radius), Vec3::ZERO),
        Shape::Cuboid {
            center,
            half_extents,
        } => (
            SharedShape::cuboid(half_extents.x, half_extents.y, half_extents.z),
            center,
        ),
        Shape::Sphere { center, radius } => (SharedShape::ball(radius), center),
    }
}

/// The body pairs checked for self-penetration: not parent and child, and apart in the rest
/// pose.
pub fn self_collision_pairs(character: &Character) -> Vec<(Body, Body)> {
    let rest = forward_kinematics(character, &character.rest_pose());
    let mut pairs = Vec::new();
    for a in Body::ALL {
        for b in Body::ALL {
            if b <= a || a.parent() == Some(b) || b.parent() == Some(a) {
                continue;
            }
            if penetration(character, &rest, a, b) <= REST_OVERLAP_M {
                pairs.push((a, b));
            }
        }
    }
    pairs
}

/// Overlap depth of the shapes of bodies `a` and `b` (0 when apart), m.
fn penetration(
    character: &Character,
    frames: &[BodyTransform; BODY_COUNT],
    a: Body,
    b: Body,
) -> f32 {
    let pose = |body: Body| {
        let (shape, offset) = parry_shape(&character.shapes[body.index()]);
        let t = frames[body.index()];
        (
            shape,
            rapier3d::math::Pose::from_parts(t.transform_point(offset), t.rotation),
        )
    };
    let ((sa, pa), (sb, pb)) = (pose(a), pose(b));
    match parry::query::contact(&pa, &*sa, &pb, &*sb, 0.0) {
        Ok(Some(c)) => (-c.dist).max(0.0),
        _ => 0.0,
    }
}

/// Largest turn of any body's long axis (joint to tip) between frames `f - 1` and `f`.
pub(crate) fn frame_turn(
    character: &Character,
    prev: &[BodyTransform; BODY_COUNT],
    next: &[BodyTransform; BODY_COUNT],
) -> (f32, Body) {
    let mut worst = (0.0f32, Body::Pelvis);
    for b in Body::ALL {
        let axis = character.tips[b.index()].normalize_or(Vec3::Y);
        let (u, v) = (
            prev[b.index()].rotation * axis,
            next[b.index()].rotation * axis,
        );
        let deg = u.dot(v).clamp(-1.0, 1.0).acos().to_degrees();
        if deg > worst.0 {
            worst = (deg, b);
        }
    }
    worst
}

/// The motion measures of `frames[from..]` (pops from `pop_from`).
pub fn measure_motion(
    character: &Character,
    frames: &[[BodyTransform; BODY_COUNT]],
    from: usize,
    pop_from: usize,
) -> MotionMeasures {
    let pairs = self_collision_pairs(character);
    let mut m = MotionMeasures {
        lowest_m: f32::INFINITY,
        ..MotionMeasures::default()
    };
    for (f, frame) in frames.iter().enumerate().skip(from) {
        let low = character.lowest_point_of(frame);
        if low < m.lowest_m {
            m.lowest_m = low;
            m.lowest_frame = f;
        }
        for &(a, b) in &pairs {
            let d = penetration(character, frame, a, b);
            if d > m.self_penetration_m {
                m.self_penetration_m = d;
                m.self_penetration_pair = Some((a, b));
                m.self_penetration_frame = f;
            }
        }
        if f > from && f > pop_from {
            let (deg, body) = frame_turn(character, &frames[f - 1], frame);
            if deg > m.max_turn_deg {
                m.max_turn_deg = deg;
                m.max_turn_body = Some(body);
                m.max_turn_frame = f;
            }
        }
    }
    if !m.lowest_m.is_finite() {
        m.lowest_m = 0.0;
    }
    m.foot_slide_m = foot_slide(character, frames, from);
    m
}

/// Planted-foot slide: between consecutive frames, each foot whose shape has support points
/// within [`PLANT_HEIGHT`] of the floor in both adds the horizontal travel of the one of them
/// that moved least (a foot rolling over its toe or heel pivots on a still edge and adds
/// nothing; a foot sliding flat moves every corner). Summed over both feet, m.
pub fn foot_slide(
    character: &Character,
    frames: &[[BodyTransform; BODY_COUNT]],
    from: usize,
) -> f32 {
    foot_slide_per_frame(character, frames)
        .iter()
        .skip(from + 1)
        .sum()
}

/// [`foot_slide`] per frame: entry `f` is the slide from frame `f - 1` to `f` (0 for frame 0).
pub fn foot_slide_per_frame(
    character: &Character,
    frames: &[[BodyTransform; BODY_COUNT]],
) -> Vec<f32> {
    let mut slide = vec![0.0; frames.len()];
    for foot in [Body::FootL, Body::FootR] {
        let (points, count) = character.shapes[foot.index()].support_points();
        let points = &points[..count];
        for f in 1..frames.len() {
            let (t0, t1) = (frames[f - 1][foot.index()], frames[f][foot.index()]);
            let least = points
                .iter()
                .filter_map(|&(p, r)| {
                    let (p0, p1) = (t0.transform_point(p), t1.transform_point(p));
                    (p0.y - r <= PLANT_HEIGHT && p1.y - r <= PLANT_HEIGHT)
                        .then(|| Vec3::new(p1.x - p0.x, 0.0, p1.z - p0.z).length())
                })
                .fold(f32::INFINITY, f32::min);
            if least.is_finite() {
                slide[f] += least;
            }
        }
    }
    slide
}

/// The longest run of frames in `frames[from..to]` with pelvis and both feet slower than
/// [`STILL_SPEED`], s.
pub fn longest_still(
    frames: &[[BodyTransform; BODY_COUNT]],
    fps: f32,
    from: usize,
    to: usize,
) -> f32 {
    let to = to.min(frames.len());
    let (mut run, mut best) = (0usize, 0usize);
    for f in (from + 1)..to {
        let still = [Body::Pelvis, Body::FootL, Body::FootR].iter().all(|b| {
            let d = frames[f][b.index()].position - frames[f - 1][b.index()].position;
            d.length() * fps < STILL_SPEED
        });
        run = if still { run + 1 } else { 0 };
        best = best.max(run);
    }
    best as f32 / fps
}

/// Where a hit came from, relative to the character's heading at contact.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Sector {
    Front,
    Left,
    Back,
    Right,
}

impl Sector {
    /// Every sector, in table order.
    pub const ALL: [Sector; 4] = [Sector::Front, Sector::Left, Sector::Back, Sector::Right];

    /// The sector of a source at `azimuth_deg` around the heading (0 ahead, 90 left).
    pub fn of_azimuth(azimuth_deg: f32) -> Sector {
        let a = (azimuth_deg + 540.0).rem_euclid(360.0) - 180.0;
        match a {
            a if a.abs() <= 45.0 => Sector::Front,
            a if a.abs() >= 135.0 => Sector::Back,
            a if a > 0.0 => Sector::Left,
            _ => Sector::Right,
        }
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Sector::Front => "front",
            Sector::Left => "left",
            Sector::Back => "back",
            Sector::Right => "right",
        }
    }
}

/// The judgement of one response.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ResponseQuality {
    /// Scenario index in the set.
    pub index: u64,
    pub base: BaseKind,
    /// `ball` or `opponent`.
    pub striker: &'static str,
    /// The body aimed at.
    pub target: Body,
    /// Nothing touched the character.
    pub missed: bool,
    /// The body hit first and the impulse of the hit (N·s); `None` for a miss.
    pub hit: Option<(Body, f32)>,
    /// Where the hit came from, relative to the heading at contact.
    pub sector: Option<Sector>,
    /// Source azimuth around the heading at contact, degrees (0 ahead, 90 left).
    pub azimuth_deg: Option<f32>,
    /// The chosen entry, its mirror and strategy, and where it joined (fs, fm frames).
    pub entry: Option<String>,
    pub mirrored: bool,
    pub strategy: Option<Strategy>,
    pub fs: f32,
    pub fm: f32,
    /// Regret against the exhaustive optimum (share), when it ran.
    pub regret: Option<f32>,
    /// Pelvis displacement along the push beyond its pre-contact velocity after 0.5 s, m.
    pub direction_m: Option<f32>,
    /// Largest chest-relative-to-pelvis motion along the push within 0.4 s, m (hits above the
    /// waist only).
    pub give_m: Option<f32>,
    /// Motion measures from contact to the end of the response.
    pub motion: MotionMeasures,
    /// Planted-foot slide after contact by the actor's state at each frame (mocap, ragdoll,
    /// lookahead, blend, clip, recovery, get_up), m.
    pub slide_by_state: std::collections::BTreeMap<&'static str, f32>,
    /// The actor's state where the largest per-frame turn, the deepest self-penetration and
    /// the lowest point happen.
    pub pop_state: Option<&'static str>,
    pub self_penetration_state: Option<&'static str>,
    pub lowest_state: Option<&'static str>,
    /// Longest span with pelvis and feet still within 1.5 s of contact, s.
    pub still_s: f32,
    /// How high a lying body stays off the floor after contact ([`hover`]), m, and the
    /// actor's state where that span starts.
    pub hover_m: f32,
    pub hover_state: Option<&'static str>,
    /// Seconds of output motion after contact.
    pub seconds: f32,
}

/// Bodies above the waist, for the *give* measure.
pub const ABOVE_WAIST: [Body; 7] = [
    Body::Stomach,
    Body::Chest,
    Body::Head,
    Body::UpperArmL,
    Body::UpperArmR,
    Body::ForearmL,
    Body::ForearmR,
];

/// Judges `response` to `scenario` from its motion (before + after contact) alone.
pub fn judge(
    character: &Character,
    index: u64,
    scenario: &Scenario,
    response: &Response,
) -> ResponseQuality {
    let fps = response.motion.fps();
    let b = response.before.len();
    let mut q = ResponseQuality {
        index,
        base: scenario.base,
        striker: match scenario.impact {
            Impact::Ball(_) => "ball",
            Impact::Opponent(_) => "opponent",
        },
        target: match &scenario.impact {
            Impact::Ball(ball) => ball.target,
            Impact::Opponent(o) => o.target,
        },
        missed: response.impact.is_none(),
        hit: response.impact.map(|i| (i.body, i.impulse_ns)),
        sector: None,
        azimuth_deg: None,
        entry: response.reaction.as_ref().map(|r| r.name.clone()),
        mirrored: response.reaction.as_ref().is_some_and(|r| r.mirrored),
        strategy: response.reaction.as_ref().map(|r| r.strategy),
        fs: response.reaction.as_ref().map_or(0.0, |r| r.fs),
        fm: response.reaction.as_ref().map_or(0.0, |r| r.fm),
        regret: response.reaction.as_ref().and_then(|r| {
            r.exhaustive
                .map(|e| crate::training::respond::regret(r.error, e.error))
        }),
        direction_m: None,
        give_m: None,
        motion: MotionMeasures::default(),
        slide_by_state: Default::default(),
        pop_state: None,
        self_penetration_state: None,
        lowest_state: None,
        still_s: 0.0,
        hover_m: 0.0,
        hover_state: None,
        seconds: 0.0,
    };
    if q.missed {
        return q;
    }
    let poses = response.poses();
    let frames = body_frames(character, &poses);
    let n = frames.len();
    let at = |s: f32| (b + (s * fps).round() as usize).min(n - 1);
    let pelvis = |f: usize| frames[f][Body::Pelvis.index()].position;
    let chest = |f: usize| frames[f][Body::Chest.index()].position;
    let push = push_direction(response, &frames, b);
    let heading = HeadingFrame::from_root(poses[b].root_position, poses[b].rotations[0]);
    if let Some(push) = push {
        let from = heading.to_local_vector(-push);
        let az = from.x.atan2(from.z).to_degrees();
        q.azimuth_deg = Some(az);
        q.sector = Some(Sector::of_azimuth(az));
        let pre = ((PRE_CONTACT_S * fps).round() as usize).clamp(1, b.max(1));
        let v = if b >= pre {
            (pelvis(b) - pelvis(b - pre)) / (pre as f32 / fps)
        } else {
            Vec3::ZERO
        };
        let end = at(DIRECTION_WINDOW_S);
        let carried = v * ((end - b) as f32 / fps);
        q.direction_m = Some((pelvis(end) - pelvis(b) - carried).dot(push));
        if q.hit.is_some_and(|(body, _)| ABOVE_WAIST.contains(&body)) {
            let rel0 = chest(b) - pelvis(b);
            q.give_m = Some(
                (b..=at(GIVE_WINDOW_S))
                    .map(|f| (chest(f) - pelvis(f) - rel0).dot(push))
                    .fold(f32::NEG_INFINITY, f32::max),
            );
        }
    }
    q.motion = measure_motion(character, &frames, b, at(POP_FROM_S));
    let state = |f: usize| response.states.get(f).map(|s| s.name());
    q.pop_state = state(q.motion.max_turn_frame);
    q.self_penetration_state = state(q.motion.self_penetration_frame);
    q.lowest_state = state(q.motion.lowest_frame);
    for (f, slide) in foot_slide_per_frame(character, &frames)
        .into_iter()
        .enumerate()
        .skip(b + 1)
    {
        if let Some(state) = response.states.get(f) {
            *q.slide_by_state.entry(state.name()).or_default() += slide;
        }
    }
    q.still_s = longest_still(&frames, fps, b, at(STILL_WINDOW_S) + 1);
    let window = ((HOVER_WINDOW_S * fps).round() as usize).max(1);
    let (hover_m, hover_frame) = hover(
        character,
        &frames,
        b,
        window,
        crate::runtime::reactor::DEFAULT_LYING_PELVIS_HEIGHT,
    );
    q.hover_m = hover_m;
    q.hover_state = (hover_m > 0.0).then(|| state(hover_frame)).flatten();
    q.seconds = (n - b) as f32 / fps;
    q
}

/// How high a lying body stays off the floor: over every span of `window` frames of
/// `frames[from..]` in which the pelvis stays lower than `lying` (m), the lowest shape point's
/// lowest; the largest of those, m (0 if none is above the floor), and the span's first frame.
/// A body lying on the floor touches it; one held up is floating (the output raised whole over
/// a limb swung under the floor).
pub fn hover(
    character: &Character,
    frames: &[[BodyTransform; BODY_COUNT]],
    from: usize,
    window: usize,
    lying: f32,
) -> (f32, usize) {
    let lows: Vec<Option<f32>> = frames
        .iter()
        .skip(from)
        .map(|f| (f[Body::Pelvis.index()].position.y < lying).then(|| character.lowest_point_of(f)))
        .collect();
    let mut best = (0.0, from);
    for (k, span) in lows.windows(window.max(1)).enumerate() {
        let held = span
            .iter()
            .try_fold(f32::INFINITY, |m, low| low.map(|l| m.min(l)));
        if let Some(h) = held
            && h > best.0
        {
            best = (h, from + k);
        }
    }
    best
}

/// The hit's horizontal push direction (unit): a ball's velocity over the frame before
/// contact; an opponent's centre toward the character's pelvis at contact.
fn push_direction(
    response: &Response,
    frames: &[[BodyTransform; BODY_COUNT]],
    contact: usize,
) -> Option<Vec3> {
    let centre = |f: usize| -> Option<Vec3> {
        let shapes = response.striker.get(f)?;
        if shapes.is_empty() {
            return None;
        }
        Some(shapes.iter().map(Shape::centroid).sum::<Vec3>() / shapes.len() as f32)
    };
    let flat = |v: Vec3| Vec3::new(v.x, 0.0, v.z).try_normalize();
    let ball = response
        .striker
        .get(contact)
        .is_some_and(|s| s.len() == 1 && matches!(s[0], Shape::Sphere { .. }));
    if ball && contact >= 1 {
        flat(centre(contact)? - centre(contact - 1)?)
    } else {
        flat(frames[contact][Body::Pelvis.index()].position - centre(contact)?)
    }
}

/// What `recoil quality` runs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct QualityConfig {
    pub scenarios: u64,
    pub seed: u64,
    pub base: BaseChoice,
    /// Opponents only (else one hit in [`OPPONENT_EVERY`] is an opponent's punch).
    pub opponents_only: bool,
}

/// Default number of scenarios.
pub const DEFAULT_SCENARIOS: u64 = 64;
/// In the default set, every this-many-th scenario is an opponent's punch.
pub const OPPONENT_EVERY: u64 = 8;
/// Ball speeds of the set, m/s.
pub const SPEED: Range<f32> = 5.0..12.0;
/// Ball masses of the set, kg.
pub const MASS: Range<f32> = 3.0..8.0;
/// Ball launch heights of the set, m.
pub const HEIGHT: Range<f32> = 0.9..1.7;
/// Bodies the set aims at: head to pelvis, and the arms.
pub const TARGETS: [Body; 6] = [
    Body::Head,
    Body::Chest,
    Body::Stomach,
    Body::Pelvis,
    Body::UpperArmL,
    Body::UpperArmR,
];
/// Direction sectors of the set: the source azimuth steps by this, jittered by half of it,
/// degrees.
pub const AZIMUTH_STEP_DEG: f32 = 45.0;

impl Default for QualityConfig {
    fn default() -> Self {
        QualityConfig {
            scenarios: DEFAULT_SCENARIOS,
            seed: 0,
            base: BaseChoice::Either,
            opponents_only: false,
        }
    }
}

/// Scenario `index` of the quality set: directions step all around (jittered), targets and
/// bases alternate, speeds and masses are drawn; every [`OPPONENT_EVERY`]-th is a punch.
pub fn quality_scenario(library: &Library, config: &QualityConfig, index: u64) -> Scenario {
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    rng.set_stream(index);
    let base = match config.base {
        BaseChoice::Walk => BaseKind::Walk,
        BaseChoice::Idle => BaseKind::Idle,
        BaseChoice::Either if index.is_multiple_of(2) => BaseKind::Walk,
        BaseChoice::Either => BaseKind::Idle,
    };
    let sectors = (360.0 / AZIMUTH_STEP_DEG) as u64;
    let azimuth = ((index / 2) % sectors) as f32 * AZIMUTH_STEP_DEG
        + rng.random_range(-0.5..0.5) * AZIMUTH_STEP_DEG;
    let azimuth = (azimuth + 180.0).rem_euclid(360.0) - 180.0;
    let phase = crate::training::scenario::random_phase(library, base, rng.random());
    let target = TARGETS[((index / (2 * sectors)) as usize + index as usize) % TARGETS.len()];
    let opponent = config.opponents_only || index % OPPONENT_EVERY == OPPONENT_EVERY - 1;
    let impact = if opponent {
        Impact::Opponent(Opponent {
            azimuth,
            target: crate::training::scenario::PUNCH_TARGETS
                [index as usize % crate::training::scenario::PUNCH_TARGETS.len()],
            depth: rng.random_range(crate::training::scenario::RANDOM_PUNCH_DEPTH),
        })
    } else {
        let speed = rng.random_range(SPEED);
        Impact::Ball(Ball {
            mass: rng.random_range(MASS),
            speed,
            launch_azimuth: azimuth,
            launch_height: rng.random_range(HEIGHT),
            launch_distance: launch_distance_for(speed),
            target,
            ..Ball::default()
        })
    };
    Scenario {
        base,
        phase,
        impact,
    }
}

/// The aggregate of a quality run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct QualitySummary {
    pub responses: usize,
    pub misses: usize,
    /// Hits of at least [`STRONG_HIT_NS`].
    pub strong_hits: usize,
    /// Share of strong hits whose pelvis moved along the push.
    pub direction_agrees: f64,
    /// Strong chest/head hits.
    pub strong_upper_hits: usize,
    /// Share of strong chest/head hits whose chest gave way along the push.
    pub give_agrees: f64,
    /// The same over every hit above the waist, any strength.
    pub give_agrees_all: f64,
    pub slide_p50_m: f64,
    pub slide_p90_m: f64,
    pub lowest_p5_m: f64,
    pub self_penetration_p95_m: f64,
    pub turn_p90_deg: f64,
    pub still_p95_s: f64,
    pub hover_p95_m: f64,
    pub regret_median: f64,
    pub regret_p95: f64,
    /// Each target: (name, value, target, holds).
    pub targets: Vec<(String, f64, f64, bool)>,
}

fn share(v: impl Iterator<Item = bool>) -> (usize, f64) {
    let (mut n, mut yes) = (0usize, 0usize);
    for x in v {
        n += 1;
        yes += usize::from(x);
    }
    (n, if n == 0 { 0.0 } else { yes as f64 / n as f64 })
}

/// Aggregates `rows` and checks the targets.
pub fn summarise(rows: &[ResponseQuality]) -> QualitySummary {
    let hits: Vec<&ResponseQuality> = rows.iter().filter(|r| !r.missed).collect();
    let strong = |r: &&&ResponseQuality| r.hit.is_some_and(|(_, j)| j >= STRONG_HIT_NS);
    let (strong_hits, direction_agrees) = share(
        hits.iter()
            .filter(strong)
            .filter_map(|r| r.direction_m)
            .map(|d| d > DIRECTION_AGREES_M),
    );
    let chest_or_head = |r: &&&ResponseQuality| {
        r.hit
            .is_some_and(|(b, _)| matches!(b, Body::Chest | Body::Head))
    };
    let (strong_upper_hits, give_agrees) = share(
        hits.iter()
            .filter(strong)
            .filter(chest_or_head)
            .filter_map(|r| r.give_m)
            .map(|g| g > GIVE_AGREES_M),
    );
    let (_, give_agrees_all) = share(
        hits.iter()
            .filter_map(|r| r.give_m)
            .map(|g| g > GIVE_AGREES_M),
    );
    let values =
        |f: &dyn Fn(&ResponseQuality) -> f64| -> Vec<f64> { hits.iter().map(|r| f(r)).collect() };
    let slide = values(&|r| r.motion.foot_slide_m as f64);
    let regrets: Vec<f64> = hits
        .iter()
        .filter_map(|r| r.regret.map(f64::from))
        .collect();
    let mut s = QualitySummary {
        responses: rows.len(),
        misses: rows.len() - hits.len(),
        strong_hits,
        direction_agrees,
        strong_upper_hits,
        give_agrees,
        give_agrees_all,
        slide_p50_m: quantile(&slide, 0.5),
        slide_p90_m: quantile(&slide, 0.9),
        lowest_p5_m: quantile(&values(&|r| r.motion.lowest_m as f64), 0.05),
        self_penetration_p95_m: quantile(&values(&|r| r.motion.self_penetration_m as f64), 0.95),
        turn_p90_deg: quantile(&values(&|r| r.motion.max_turn_deg as f64), 0.9),
        still_p95_s: quantile(&values(&|r| r.still_s as f64), 0.95),
        hover_p95_m: quantile(&values(&|r| r.hover_m as f64), 0.95),
        regret_median: quantile(&regrets, 0.5),
        regret_p95: quantile(&regrets, 0.95),
        targets: Vec::new(),
    };
    let at_least = |name: &str, v: f64, t: f64| (name.to_string(), v, t, meets(v, t, true));
    let at_most = |name: &str, v: f64, t: f64| (name.to_string(), v, t, meets(v, t, false));
    s.targets = vec![
        at_least(
            "direction agrees (≥ 25 N·s)",
            s.direction_agrees,
            targets::DIRECTION,
        ),
        at_least(
            "upper body gives way (chest/head ≥ 25 N·s)",
            s.give_agrees,
            targets::GIVE,
        ),
        at_most(
            "planted-foot slide p90, m",
            s.slide_p90_m,
            targets::SLIDE_P90_M,
        ),
        at_least(
            "lowest shape point p5, m",
            s.lowest_p5_m,
            targets::LOWEST_P5_M,
        ),
        at_most(
            "self-penetration p95, m",
            s.self_penetration_p95_m,
            targets::SELF_PENETRATION_P95_M,
        ),
        at_most(
            "largest per-frame turn p90, °",
            s.turn_p90_deg,
            targets::TURN_P90_DEG,
        ),
        at_most(
            "stands as if not hit p95, s",
            s.still_p95_s,
            targets::STILL_P95_S,
        ),
        at_most(
            "lying body off the floor p95, m",
            s.hover_p95_m,
            targets::HOVER_P95_M,
        ),
        at_most("regret median", s.regret_median, targets::REGRET_MEDIAN),
        at_most("regret p95", s.regret_p95, targets::REGRET_P95),
    ];
    s
}

/// How many of `row`'s measures miss their per-response bound (the same bounds as the
/// targets), for ranking the worst responses.
pub fn failures(row: &ResponseQuality) -> usize {
    if row.missed {
        return 0;
    }
    let strong = row.hit.is_some_and(|(_, j)| j >= STRONG_HIT_NS);
    [
        strong && row.direction_m.is_some_and(|d| d <= DIRECTION_AGREES_M),
        strong && row.give_m.is_some_and(|g| g <= GIVE_AGREES_M),
        f64::from(row.motion.foot_slide_m) > targets::SLIDE_P90_M,
        f64::from(row.motion.lowest_m) < targets::LOWEST_P5_M,
        f64::from(row.motion.self_penetration_m) > targets::SELF_PENETRATION_P95_M,
        f64::from(row.motion.max_turn_deg) > targets::TURN_P90_DEG,
        f64::from(row.still_s) > targets::STILL_P95_S,
        f64::from(row.hover_m) > targets::HOVER_P95_M,
        row.regret
            .is_some_and(|r| f64::from(r) > targets::REGRET_P95),
    ]
    .iter()
    .filter(|x| **x)
    .count()
}

/// Indices into `rows` of the `n` worst responses: most failed measures first, then the
/// longest planted-foot slide.
pub fn worst(rows: &[ResponseQuality], n: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..rows.len()).filter(|&k| !rows[k].missed).collect();
    order.sort_by(|&a, &b| {
        failures(&rows[b]).cmp(&failures(&rows[a])).then(
            rows[b]
                .motion
                .foot_slide_m
                .total_cmp(&rows[a].motion.foot_slide_m),
        )
    });
    order.truncate(n);
    order
}

/// The strategy picked per direction sector and base motion: `(sector, base, strategy,
/// count)`, most frequent first within each cell.
pub fn sector_table(rows: &[ResponseQuality]) -> Vec<(Sector, BaseKind, Strategy, usize)> {
    let mut cells: std::collections::BTreeMap<(Sector, u8, Strategy), usize> = Default::default();
    for r in rows {
        if let (Some(sector), Some(strategy)) = (r.sector, r.strategy) {
            let base = u8::from(r.base == BaseKind::Idle);
            *cells.entry((sector, base, strategy)).or_default() += 1;
        }
    }
    let mut out: Vec<(Sector, BaseKind, Strategy, usize)> = cells
        .into_iter()
        .map(|((s, b, st), n)| {
            let base = if b == 0 {
                BaseKind::Walk
            } else {
                BaseKind::Idle
            };
            (s, base, st, n)
        })
        .collect();
    out.sort_by(|a, b| {
        (a.0, a.1 as u8, std::cmp::Reverse(a.3)).cmp(&(b.0, b.1 as u8, std::cmp::Reverse(b.3)))
    });
    out
}

/// The measures of one library clip over its whole length.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ClipQuality {
    pub name: String,
    /// `reaction`, `base`, `getup` or `opponent`.
    pub kind: &'static str,
    pub seconds: f32,
    pub motion: MotionMeasures,
    /// Planted-foot slide per second, m/s.
    pub slide_m_per_s: f32,
    /// Median lowest shape point over the frames, m (hovering when positive).
    pub median_lowest_m: f32,
    /// Root speed over the last 0.1 s, m/s (a clip should end settled).
    pub end_speed: f32,
    /// Floor, pops and slide within the library targets.
    pub passes: bool,
}

/// The library clips' measures: each reaction entry once (unmirrored), the base motions, the
/// get-ups and the opponent's motion.
pub fn library_quality(library: &Library) -> Vec<ClipQuality> {
    let c = &library.character;
    let mut clips: Vec<(&str, &'static str, &crate::motion::Clip)> = library
        .entries
        .iter()
        .filter(|e| !e.mirrored)
        .map(|e| (e.name.as_str(), "reaction", &e.clip))
        .collect();
    clips.extend(
        library
            .base_motions
            .iter()
            .map(|m| (m.name.as_str(), "base", &m.clip)),
    );
    clips.extend(
        library
            .getup_motions
            .iter()
            .map(|m| (m.name.as_str(), "getup", &m.clip)),
    );
    clips.extend(
        library
            .opponent_motions
            .iter()
            .map(|m| (m.name.as_str(), "opponent", &m.clip)),
    );
    clips
        .into_iter()
        .map(|(name, kind, clip)| {
            let frames = body_frames(c, clip.poses());
            let motion = measure_motion(c, &frames, 0, 0);
            let seconds = clip.duration().max(clip.frame_time());
            let mut lows: Vec<f64> = frames.iter().map(|f| c.lowest_point_of(f) as f64).collect();
            lows.sort_by(f64::total_cmp);
            let k = ((0.1 * clip.fps()).round() as usize).clamp(1, frames.len().max(2) - 1);
            let n = frames.len();
            let end_speed = if n > k {
                (frames[n - 1][0].position - frames[n - 1 - k][0].position).length()
                    / (k as f32 / clip.fps())
            } else {
                0.0
            };
            let slide_m_per_s = motion.foot_slide_m / seconds;
            ClipQuality {
                name: name.to_string(),
                kind,
                seconds,
                motion,
                slide_m_per_s,
                median_lowest_m: quantile(&lows, 0.5) as f32,
                end_speed,
                passes: motion.lowest_m >= targets::CLIP_LOWEST_M
                    && motion.max_turn_deg <= targets::CLIP_TURN_DEG
                    && slide_m_per_s <= targets::CLIP_SLIDE_M_PER_S,
            }
        })
        .collect()
}

/// Judges scenarios `0..config.scenarios` of the quality set on `responder` (in parallel;
/// the rows come back in index order), calling `progress` after each.
pub fn run(
    responder: &crate::training::respond::Responder,
    config: &QualityConfig,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<(Scenario, Response, ResponseQuality)>, ResponseError> {
    use rayon::prelude::*;
    let lib = responder.library();
    (0..config.scenarios)
        .into_par_iter()
        .map(|i| {
            let scenario = quality_scenario(lib, config, i);
            let response = responder.respond(&scenario)?;
            let q = judge(&lib.character, i, &scenario, &response);
            progress();
            Ok((scenario, response, q))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A body lying on the floor does not hover; held 10 cm up for longer than the window, it
    /// does, by 10 cm; a fall's last instants above the floor (shorter) do not count.
    #[test]
    fn a_lying_body_held_off_the_floor_hovers() {
        let lib = crate::Library::embedded().unwrap();
        let c = &lib.character;
        let mut lying = c.rest_pose();
        lying.rotations[0] = glam::Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2);
        lying.root_position.y -= c.lowest_point(&lying);
        let at = |h: f32| {
            let mut p = lying;
            p.root_position.y += h;
            forward_kinematics(c, &p)
        };
        let window = 6;
        let on_floor: Vec<_> = (0..20).map(|_| at(0.0)).collect();
        assert!(hover(c, &on_floor, 0, window, 0.45).0.abs() < 1e-4);
        let mut held = on_floor.clone();
        for f in held.iter_mut().skip(5).take(8) {
            *f = at(0.1);
        }
        let (h, from) = hover(c, &held, 0, window, 0.45);
        assert!(
            (h - 0.1).abs() < 1e-4 && (5..=7).contains(&from),
            "{h} from {from}"
        );
        let mut landing = on_floor.clone();
        for f in landing.iter_mut().take(4) {
            *f = at(0.1);
        }
        assert!(hover(c, &landing, 0, window, 0.45).0 < 1e-4);
    }

    #[test]
    fn a_measure_equal_to_its_target_in_f32_meets_it() {
        let still = f64::from(9.0f32 / 30.0);
        assert!(
            still > targets::STILL_P95_S,
            "the f32 rounding this guards against"
        );
        assert!(meets(still, targets::STILL_P95_S, false));
        assert!(!meets(10.0 / 30.0, targets::STILL_P95_S, false));
        assert!(meets(f64::from(0.95f32), targets::DIRECTION, true));
        assert!(!meets(0.94, targets::DIRECTION, true));
    }

    #[test]
    fn sectors_cover_the_circle() {
        assert_eq!(Sector::of_azimuth(0.0), Sector::Front);
        assert_eq!(Sector::of_azimuth(90.0), Sector::Left);
        assert_eq!(Sector::of_azimuth(-90.0), Sector::Right);
        assert_eq!(Sector::of_azimuth(180.0), Sector::Back);
        assert_eq!(Sector::of_azimuth(-170.0), Sector::Back);
        assert_eq!(Sector::of_azimuth(350.0), Sector::Front);
    }

    #[test]
    fn a_sliding_planted_foot_is_measured_and_a_lifted_one_is_not() {
        let lib = Library::embedded().unwrap();
        let c = &lib.character;
        let rest = c.rest_pose();
        let slide = |lift: f32| {
            let poses: Vec<Pose> = (0..11)
                .map(|k| {
                    let mut p = rest;
                    p.root_position += Vec3::new(0.01 * k as f32, lift, 0.0);
                    p
                })
                .collect();
            foot_slide(c, &body_frames(c, &poses), 0)
        };
        // Both feet flat on the floor, 10 cm each: 0.2 m.
        assert!((slide(0.0) - 0.2).abs() < 1e-3, "{}", slide(0.0));
        assert_eq!(slide(0.05), 0.0);
    }

    #[test]
    fn the_rest_pose_has_no_self_penetration_and_a_folded_arm_does() {
        let lib = Library::embedded().unwrap();
        let c = &lib.character;
        let rest = c.rest_pose();
        let frames = body_frames(c, &[rest]);
        assert_eq!(measure_motion(c, &frames, 0, 0).self_penetration_m, 0.0);
        // The left arm down and its forearm bent in, through the pelvis.
        let mut folded = rest;
        let down = glam::Quat::from_rotation_z(-std::f32::consts::FRAC_PI_2);
        folded.rotations[Body::UpperArmL.index()] = down;
        folded.rotations[Body::ForearmL.index()] = down;
        let m = measure_motion(c, &body_frames(c, &[folded]), 0, 0);
        assert!(m.self_penetration_m > 0.02, "{m:?}");
    }

    #[test]
    fn pops_are_the_largest_turn_between_frames() {
        let lib = Library::embedded().unwrap();
        let c = &lib.character;
        let rest = c.rest_pose();
        let mut turned = rest;
        turned.rotations[Body::Head.index()] = glam::Quat::from_rotation_x(40f32.to_radians());
        let m = measure_motion(c, &body_frames(c, &[rest, rest, turned]), 0, 0);
        assert!((m.max_turn_deg - 40.0).abs() < 0.5, "{m:?}");
        assert_eq!(m.max_turn_body, Some(Body::Head));
        // Not counted before `pop_from`.
        let m = measure_motion(c, &body_frames(c, &[rest, turned]), 0, 1);
        assert_eq!(m.max_turn_deg, 0.0);
    }
}
