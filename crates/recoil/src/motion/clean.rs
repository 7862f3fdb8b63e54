//! Cleaning a clip on the library's character at load (so that nothing blends into a defect):
//! limbs lifted out of the floor, the root kept in contact with the floor (no hovering, no
//! sinking), pops smoothed, and planted feet held by the foot lock. World frame, metres,
//! seconds, Y up.

use crate::character::{BODY_COUNT, Body, Character};
use crate::motion::footlock::{FootLockConfig, FootLocker};
use crate::motion::{BodyTransform, Clip, ClipError, Pose, forward_kinematics};
use glam::{Quat, Vec3};
use serde::Serialize;

/// Settings of [`clean_clip`] (defaults: the named constants below).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct CleanConfig {
    /// Shapes may sit this far under the floor before anything is changed, m.
    pub floor_tolerance: f32,
    /// Most a limb joint is turned to lift its limb out of the floor, radians.
    pub max_limb_lift: f32,
    /// The root height follows the lowest shape over this window (either side), s: contact
    /// with the floor is kept through short flights of this length.
    pub contact_window_s: f32,
    /// A body turning more than this between two frames is a pop, radians.
    pub max_turn: f32,
    /// Most smoothing passes over the pops.
    pub smooth_passes: usize,
    /// Planted feet held where they were put down (none: feet as captured).
    pub foot_lock: Option<FootLockConfig>,
    /// A flight (every shape off the floor) lower than this share of the height a ballistic
    /// jump of the same duration reaches (g·T²/8) cannot be one: the body hovers (a support
    /// the capture had, lost to the character's proportions), and is put down on the floor.
    /// None: flights as captured.
    pub min_flight_share: Option<f32>,
}

/// Default [`CleanConfig::floor_tolerance`], m.
pub const DEFAULT_FLOOR_TOLERANCE: f32 = 0.005;
/// Default [`CleanConfig::max_limb_lift`], radians (60°).
pub const DEFAULT_MAX_LIMB_LIFT: f32 = std::f32::consts::FRAC_PI_3;
/// Default [`CleanConfig::contact_window_s`], s.
pub const DEFAULT_CONTACT_WINDOW_S: f32 = 0.2;
/// Default [`CleanConfig::max_turn`], radians (22°: the quality target is 25°).
pub const DEFAULT_MAX_TURN: f32 = 22.0 * std::f32::consts::PI / 180.0;
/// Default [`CleanConfig::smooth_passes`].
pub const DEFAULT_SMOOTH_PASSES: usize = 12;
/// Default [`CleanConfig::min_flight_share`]. DeepMimic's face-up get-up, retargeted, sits
/// 12 cm above the floor with a still pelvis for 0.6 s (a ballistic flight that long would
/// rise 0.49 m); its face-down get-up hops 0.19 m in 0.4 s (0.20 m ballistic) and is kept.
pub const DEFAULT_MIN_FLIGHT_SHARE: f32 = 0.5;
/// Above the floor by more than this, a shape is off it (m).
const OFF_FLOOR: f32 = 0.02;
/// Gravity for [`CleanConfig::min_flight_share`], m/s².
const GRAVITY: f32 = 9.81;
/// Bisection steps of a limb lift.
const LIFT_STEPS: usize = 12;

impl Default for CleanConfig {
    fn default() -> Self {
        CleanConfig {
            floor_tolerance: DEFAULT_FLOOR_TOLERANCE,
            max_limb_lift: DEFAULT_MAX_LIMB_LIFT,
            contact_window_s: DEFAULT_CONTACT_WINDOW_S,
            max_turn: DEFAULT_MAX_TURN,
            smooth_passes: DEFAULT_SMOOTH_PASSES,
            // A clip's locks hold at any hip height: its lying feet are the capture's own (and
            // the shipped model was trained on the library cleaned so).
            foot_lock: Some(FootLockConfig {
                min_hip_height: None,
                ..FootLockConfig::default()
            }),
            // Flights as captured: see [`CleanConfig::getup`].
            min_flight_share: None,
        }
    }
}

impl CleanConfig {
    /// The cleaning of get-up motions: the default, and hovering put down on the floor
    /// ([`CleanConfig::min_flight_share`]). (Some reaction entries — `dive_roll`,
    /// `slip_fall_back`, `fall_forward` — and the walk have short low flights too, 13–26
    /// frames; putting those down changes the library the shipped model was trained on.)
    pub fn getup() -> CleanConfig {
        CleanConfig {
            min_flight_share: Some(DEFAULT_MIN_FLIGHT_SHARE),
            ..CleanConfig::default()
        }
    }
}

/// What [`clean_clip`] changed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct CleanReport {
    /// Limb joints turned out of the floor (frames × joints).
    pub limb_lifts: usize,
    /// Largest raise and largest drop of the root, m.
    pub raised_m: f32,
    pub lowered_m: f32,
    /// Frames smoothed for pops (over all passes).
    pub smoothed: usize,
    /// Frames of hovering put down on the floor ([`CleanConfig::min_flight_share`]).
    pub grounded: usize,
}

/// Limb joints, distal first within each limb, lifted out of the floor in this order.
pub const LIMB_JOINTS: [Body; 8] = [
    Body::ForearmL,
    Body::UpperArmL,
    Body::ForearmR,
    Body::UpperArmR,
    Body::ShinL,
    Body::ThighL,
    Body::ShinR,
    Body::ThighR,
];

/// The arms' joints of [`LIMB_JOINTS`] (the legs are the foot lock's).
pub const ARM_JOINTS: &[Body] = LIMB_JOINTS.split_at(4).0;

fn descendants(b: Body) -> impl Iterator<Item = Body> {
    Body::ALL
        .into_iter()
        .filter(move |&d| std::iter::successors(Some(d), |x| x.parent()).any(|x| x == b))
}

fn lowest_of(
    character: &Character,
    frames: &[BodyTransform; BODY_COUNT],
    bodies: impl Iterator<Item = Body>,
) -> f32 {
    bodies
        .map(|b| {
            let t = frames[b.index()];
            character.shapes[b.index()].lowest_point(t.position, t.rotation)
        })
        .fold(f32::INFINITY, f32::min)
}

/// Turns `joints` of `pose` (distal first within a limb) up, about the joint toward +Y, just
/// enough to bring each one's limb above `-floor_tolerance` (m), at most `max_lift` (radians)
/// each. Returns how many turned.
pub fn lift_limbs(
    character: &Character,
    pose: &mut Pose,
    joints: &[Body],
    floor_tolerance: f32,
    max_lift: f32,
) -> usize {
    let mut lifted = 0;
    // The pose's body frames: recomputed only after a joint turns (an output above the floor,
    // every frame of a game, costs one forward kinematics).
    let mut frames = forward_kinematics(character, pose);
    for &joint in joints {
        let low = lowest_of(character, &frames, descendants(joint));
        if low >= -floor_tolerance {
            continue;
        }
        let t = frames[joint.index()];
        let parent = joint
            .parent()
            .map_or(Quat::IDENTITY, |p| frames[p.index()].rotation);
        // The limb's reach from its joint, and the axis that swings it up.
        let reach = t.rotation * character.tips[joint.index()];
        let axis = reach
            .cross(Vec3::Y)
            .try_normalize()
            .unwrap_or(t.rotation * Vec3::X);
        let turned = |angle: f32| {
            let mut p = *pose;
            let world = Quat::from_axis_angle(axis, angle) * t.rotation;
            p.rotations[joint.index()] = (parent.inverse() * world).normalize();
            p
        };
        let clear = |p: &Pose| {
            lowest_of(
                character,
                &forward_kinematics(character, p),
                descendants(joint),
            ) >= -floor_tolerance
        };
        let (mut lo, mut hi) = (0.0, max_lift);
        if clear(&turned(hi)) {
            for _ in 0..LIFT_STEPS {
                let mid = 0.5 * (lo + hi);
                if clear(&turned(mid)) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
        }
        *pose = turned(hi);
        frames = forward_kinematics(character, pose);
        lifted += 1;
    }
    lifted
}

/// Largest world turn of any body between two frames, radians.
fn largest_turn(a: &[BodyTransform; BODY_COUNT], b: &[BodyTransform; BODY_COUNT]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| crate::motion::pose::rotation_angle_between(x.rotation, y.rotation))
        .fold(0.0, f32::max)
}

/// One smoothing pass: every inner frame next to a pop gets its rotations replaced by the
/// [1 2 1]/4 average of its neighbours'. Returns how many frames it smoothed.
fn smooth_pops(character: &Character, poses: &mut [Pose], max_turn: f32) -> usize {
    let n = poses.len();
    if n < 3 {
        return 0;
    }
    let frames: Vec<_> = poses
        .iter()
        .map(|p| forward_kinematics(character, p))
        .collect();
    let mut marked = vec![false; n];
    for f in 1..n {
        if largest_turn(&frames[f - 1], &frames[f]) > max_turn {
            marked[f - 1] = true;
            marked[f] = true;
        }
    }
    let old = poses.to_vec();
    let mut count = 0;
    for f in 1..n - 1 {
        if !marked[f] {
            continue;
        }
        count += 1;
        for j in 0..BODY_COUNT {
            let mid = old[f - 1].rotations[j].slerp(old[f + 1].rotations[j], 0.5);
            poses[f].rotations[j] = mid.slerp(old[f].rotations[j], 0.5).normalize();
        }
    }
    count
}

/// Puts down the flights of `poses` (at `fps`) too low for their length to be jumps: every
/// shape stays more than [`OFF_FLOOR`] up, yet the highest the lowest shape gets is under
/// `share` of a ballistic jump's g·T²/8. Their root is lowered by the lowest shape's height,
/// frame by frame (continuous: that height is small at the flight's ends). Returns how many
/// frames it lowered.
fn ground_hovering(character: &Character, poses: &mut [Pose], fps: f32, share: f32) -> usize {
    let lows: Vec<f32> = poses.iter().map(|p| character.lowest_point(p)).collect();
    let mut grounded = 0;
    let mut f = 0;
    while f < lows.len() {
        if lows[f] <= OFF_FLOOR {
            f += 1;
            continue;
        }
        let start = f;
        while f < lows.len() && lows[f] > OFF_FLOOR {
            f += 1;
        }
        let run = start..f;
        let seconds = (run.len() + 1) as f32 / fps;
        let apex = lows[run.clone()].iter().copied().fold(0.0, f32::max);
        if apex < share * GRAVITY * seconds * seconds / 8.0 {
            for k in run {
                poses[k].root_position.y -= lows[k];
                grounded += 1;
            }
        }
    }
    grounded
}

/// `clip` (on `character`) cleaned: limbs lifted out of the floor, pops smoothed (isolated
/// ones averaged away, sustained ones rate-limited), the root height following the lowest
/// shape (the lowest shape within [`CleanConfig::contact_window_s`] touches the floor: no
/// hovering, no sinking), planted feet held. Root travel and timing are kept.
pub fn clean_clip(
    clip: &Clip,
    character: &Character,
    config: &CleanConfig,
) -> Result<(Clip, CleanReport), ClipError> {
    let mut report = CleanReport::default();
    let mut poses: Vec<Pose> = clip.poses().to_vec();
    for p in &mut poses {
        report.limb_lifts += lift_limbs(
            character,
            p,
            &LIMB_JOINTS,
            config.floor_tolerance,
            config.max_limb_lift,
        );
    }
    for _ in 0..config.smooth_passes {
        let n = smooth_pops(character, &mut poses, config.max_turn);
        report.smoothed += n;
        if n == 0 {
            break;
        }
    }
    // What is still faster is sustained (an arm flung through a fall): each body lags at the
    // limit and catches up as the motion slows.
    for f in 1..poses.len() {
        let previous = poses[f - 1];
        poses[f].limit_turn(&previous, config.max_turn, |_| false);
    }
    // The root follows the floor contact: the lowest shape of the window around each frame
    // touches the floor, smoothed over the same window.
    let lows: Vec<f32> = poses.iter().map(|p| character.lowest_point(p)).collect();
    let k = (config.contact_window_s * clip.fps()).round() as usize;
    let n = poses.len();
    let window = |f: usize| f.saturating_sub(k)..(f + k + 1).min(n);
    let contact: Vec<f32> = (0..n)
        .map(|f| {
            -lows[window(f)]
                .iter()
                .copied()
                .fold(f32::INFINITY, f32::min)
        })
        .collect();
    for (f, p) in poses.iter_mut().enumerate() {
        let w = window(f);
        let len = w.len() as f32;
        let mut offset = contact[w].iter().sum::<f32>() / len;
        // Never under the floor, whatever the smoothing did.
        offset = offset.max(-config.floor_tolerance - lows[f]);
        report.raised_m = report.raised_m.max(offset);
        report.lowered_m = report.lowered_m.max(-offset);
        p.root_position.y += offset;
    }
    if let Some(share) = config.min_flight_share {
        report.grounded += ground_hovering(character, &mut poses, clip.fps(), share);
    }
    if let Some(lock) = &config.foot_lock {
        let mut locker = FootLocker::default();
        for p in &mut poses {
            locker.apply(character, p, clip.frame_time(), lock);
        }
    }
    Ok((Clip::new(clip.name.clone(), clip.fps(), poses)?, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Library;

    #[test]
    fn cleaned_clips_stand_on_the_floor() {
        let lib = Library::embedded().unwrap();
        let c = &lib.character;
        for e in lib.entries.iter().filter(|e| !e.mirrored) {
            for p in e.clip.poses() {
                assert!(c.lowest_point(p) >= -0.02, "{} under the floor", e.name);
            }
        }
        // A clip sunk 10 cm and one hovering 10 cm both come back to the floor.
        let walk = &lib.base_motions[0].clip;
        for dy in [-0.1, 0.1] {
            let moved: Vec<Pose> = walk
                .poses()
                .iter()
                .map(|p| {
                    let mut p = *p;
                    p.root_position.y += dy;
                    p
                })
                .collect();
            let clip = Clip::new("moved", walk.fps(), moved).unwrap();
            let (clean, _) = clean_clip(&clip, c, &CleanConfig::default()).unwrap();
            let lows: Vec<f32> = clean.poses().iter().map(|p| c.lowest_point(p)).collect();
            let lowest = lows.iter().copied().fold(f32::INFINITY, f32::min);
            assert!((-0.006..0.01).contains(&lowest), "{dy}: lowest {lowest}");
        }
    }

    #[test]
    fn a_limb_through_the_floor_is_lifted() {
        let lib = Library::embedded().unwrap();
        let c = &lib.character;
        // Lying on the back, the left arm swung down through the floor.
        let mut pose = c.rest_pose();
        pose.rotations[0] = Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2);
        pose.root_position.y = 0.12;
        // +Y in the body turns the arm (along +X) toward −Z: backward, here into the floor.
        pose.rotations[Body::UpperArmL.index()] = Quat::from_rotation_y(0.8);
        let before = lowest_of(
            c,
            &forward_kinematics(c, &pose),
            descendants(Body::UpperArmL),
        );
        assert!(before < -0.05, "{before}");
        let d = CleanConfig::default();
        let n = lift_limbs(
            c,
            &mut pose,
            &LIMB_JOINTS,
            d.floor_tolerance,
            d.max_limb_lift,
        );
        let after = lowest_of(
            c,
            &forward_kinematics(c, &pose),
            descendants(Body::UpperArmL),
        );
        assert!(n >= 1 && after >= -0.006, "{n} lifts, {after}");
    }

    /// A still stance held 10 cm up for 0.6 s (a lost support) is put down; a ballistic hop
    /// of 0.4 s (up and down under gravity) is kept; the shipped get-ups hover no more.
    #[test]
    fn hovering_is_put_down_and_a_jump_is_kept() {
        let lib = Library::embedded().unwrap();
        let c = &lib.character;
        let stand = lib
            .base(crate::library::BaseKind::Idle)
            .unwrap()
            .clip
            .poses()[0];
        let fps = 30.0;
        let on_floor = |p: &Pose| {
            let mut p = *p;
            p.root_position.y -= c.lowest_point(&p);
            p
        };
        let stand = on_floor(&stand);
        let clip = |lift: &dyn Fn(f32) -> f32| -> Vec<Pose> {
            (0..60)
                .map(|f| {
                    let mut p = stand;
                    p.root_position.y += lift(f as f32 / fps);
                    p
                })
                .collect()
        };
        let hover = |t: f32| if (0.5..1.1).contains(&t) { 0.1 } else { 0.0 };
        let hop = |t: f32| {
            let u = t - 0.5;
            if (0.0..0.4).contains(&u) {
                0.5 * 9.81 * u * (0.4 - u)
            } else {
                0.0
            }
        };
        let mut poses = clip(&hover);
        assert!(ground_hovering(c, &mut poses, fps, DEFAULT_MIN_FLIGHT_SHARE) >= 15);
        let high = poses.iter().map(|p| c.lowest_point(p)).fold(0.0, f32::max);
        assert!(high < 0.001, "still {high} m up");
        let mut poses = clip(&hop);
        let before = poses.clone();
        assert_eq!(
            ground_hovering(c, &mut poses, fps, DEFAULT_MIN_FLIGHT_SHARE),
            0
        );
        assert_eq!(poses, before);
        for g in &lib.getup_motions {
            let mut p = g.clip.poses().to_vec();
            assert_eq!(
                ground_hovering(c, &mut p, fps, DEFAULT_MIN_FLIGHT_SHARE),
                0,
                "{}",
                g.name
            );
        }
    }
}
