//! Foot locking: a foot the motion puts down stays where it was put down until the motion
//! lifts it, held by two-bone leg IK ([`crate::motion::ik`]); when it lets go (lifted, or the
//! body has moved too far from it) the foot steps — eased, in a low arc — to where the motion
//! has it. This is
//! what keeps feet planted through blends and transitions, and what cleans a clip's own foot
//! skate. Plain state per foot, no allocation; world frame, metres, seconds.

use crate::character::Character;
use crate::motion::ik::{LEGS, solve_leg};
use crate::motion::{Pose, forward_kinematics};
use crate::response::align::GroundTransform;
use crate::response::blend::ease_in_out;
use glam::{Quat, Vec3};
use serde::Serialize;

/// Settings of the foot lock (defaults: the named constants below).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct FootLockConfig {
    /// The motion's foot is down while the lowest point of its shape is this close to the
    /// floor, m (height alone: a foot the motion skates along the floor, even fast, is the
    /// skate this removes; a step lifts the foot).
    pub plant_height: f32,
    /// A lock further than this (horizontally) from where the motion has the ankle lets go, m.
    pub max_offset: f32,
    /// After letting go the foot steps to the motion's over this long, s ...
    pub release_s: f32,
    /// ... lifted at mid-step by up to this much (the full lift for a step of
    /// [`FootLockConfig::full_step`] or longer; a foot that only has to move a little moves
    /// low), m.
    pub step_height: f32,
    /// See [`FootLockConfig::step_height`], m.
    pub full_step: f32,
    /// A lock lets go (the foot steps) when holding it would need the leg longer than this
    /// share of its length: beyond, the foot would be dragged.
    pub max_stretch: f32,
    /// A lock holds only while the hip is at least this share of the leg's length above the
    /// held ankle: the feet of a kneeling, sitting or lying body are not what it stands on,
    /// and a leg swung to reach them from there flips about the hip. None: at any height.
    pub min_hip_height: Option<f32>,
}

/// Default [`FootLockConfig::plant_height`], m.
pub const DEFAULT_PLANT_HEIGHT: f32 = 0.02;
/// Default [`FootLockConfig::max_offset`], m.
pub const DEFAULT_MAX_OFFSET: f32 = 0.6;
/// Default [`FootLockConfig::release_s`], s.
pub const DEFAULT_RELEASE_S: f32 = 0.2;
/// Default [`FootLockConfig::step_height`], m.
pub const DEFAULT_STEP_HEIGHT: f32 = 0.08;
/// Default [`FootLockConfig::full_step`], m.
pub const DEFAULT_FULL_STEP: f32 = 0.2;
/// Default [`FootLockConfig::max_stretch`].
pub const DEFAULT_MAX_STRETCH: f32 = 1.0;
/// Default [`FootLockConfig::min_hip_height`]. Found in the crowd (100 actors, seed 7): a
/// walker blending into a fall had its knee thrown 0.9 m between two frames by a lock held
/// with the hip beside the foot.
pub const DEFAULT_MIN_HIP_HEIGHT: f32 = 0.5;

impl Default for FootLockConfig {
    fn default() -> Self {
        FootLockConfig {
            plant_height: DEFAULT_PLANT_HEIGHT,
            max_offset: DEFAULT_MAX_OFFSET,
            release_s: DEFAULT_RELEASE_S,
            step_height: DEFAULT_STEP_HEIGHT,
            full_step: DEFAULT_FULL_STEP,
            max_stretch: DEFAULT_MAX_STRETCH,
            min_hip_height: Some(DEFAULT_MIN_HIP_HEIGHT),
        }
    }
}

/// A held foot: the point it pivots on (its lowest support point, where the motion rolls it:
/// heel, flat, toe) stays put.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Lock {
    /// The pivot's world position (its horizontal part is held).
    pivot: Vec3,
    /// The pivot in the foot's frame.
    local: Vec3,
    /// The foot's world rotation at the last call.
    rotation: Quat,
}

impl Lock {
    /// The held ankle for the foot at `rotation` pivoting on `local`: the pivot moved to the
    /// new support point first (where the last call's foot had it), so nothing jumps.
    fn ankle(&mut self, local: Vec3, rotation: Quat, height: f32) -> Vec3 {
        if local != self.local {
            self.pivot += self.rotation * (local - self.local);
            self.local = local;
        }
        self.rotation = rotation;
        let a = self.pivot - rotation * local;
        Vec3::new(a.x, height, a.z)
    }
}

/// One foot's lock.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct FootState {
    /// Held where it was put down (the height follows the motion).
    locked: Option<Lock>,
    /// Letting go: the offset from the motion's ankle when it let go, the time left (s), and
    /// where the motion's ankle was then.
    release: Option<Release>,
}

/// A foot letting go of its lock.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Release {
    /// From the motion's ankle to the held one when it let go (horizontal), m.
    offset: Vec3,
    /// Time left, s.
    left: f32,
    /// The motion's ankle when it let go.
    from: Vec3,
}

impl FootLockConfig {
    /// Where a foot letting go shows its ankle, given the motion's `ankle` now and the lowest
    /// point of the motion's foot, `sole` (m, negative under the floor): the offset eased out
    /// over the release, lifted in an arc above the floor — the higher the longer the step,
    /// counting the way the motion itself drags the foot meanwhile.
    fn stepping(&self, ankle: Vec3, sole: f32, r: &Release) -> Vec3 {
        let u = (r.left / self.release_s.max(1e-6)).clamp(0.0, 1.0);
        let dragged = Vec3::new(ankle.x - r.from.x, 0.0, ankle.z - r.from.z).length();
        let lift = self.step_height
            * ((r.offset.length() + dragged) / self.full_step.max(1e-6)).min(1.0)
            * (std::f32::consts::PI * u).sin();
        let base = ankle.y - sole.min(0.0);
        let p = ankle + r.offset * ease_in_out(u);
        Vec3::new(p.x, base + lift, p.z)
    }
}

/// The locks of both feet of one character.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FootLocker {
    feet: [FootState; 2],
}

impl FootLocker {
    /// Forgets every lock (the character is simulated, or teleported).
    pub fn reset(&mut self) {
        *self = FootLocker::default();
    }

    /// True while some foot is held or letting go.
    pub fn is_active(&self) -> bool {
        self.feet
            .iter()
            .any(|f| f.locked.is_some() || f.release.is_some())
    }

    /// Applies the locks to `pose` (the motion's pose now, `dt` seconds after the last call):
    /// a planted foot's ankle is held where it was planted, a released one eases back.
    pub fn apply(
        &mut self,
        character: &Character,
        pose: &mut Pose,
        dt: f32,
        config: &FootLockConfig,
    ) {
        let frames = forward_kinematics(character, pose);
        for (leg, foot) in LEGS.iter().zip(&mut self.feet) {
            let t = frames[leg.foot.index()];
            let ankle = t.position;
            let hip = frames[leg.thigh.index()].position;
            let length = character.joint_offsets[leg.shin.index()].length()
                + character.joint_offsets[leg.foot.index()].length();
            let stretch = config.max_stretch * length;
            let standing = |held: Vec3| {
                config
                    .min_hip_height
                    .is_none_or(|share| hip.y - held.y >= share * length)
            };
            let shape = &character.shapes[leg.foot.index()];
            let low = shape.lowest_point(t.position, t.rotation);
            let planted = low <= config.plant_height;
            // The support point lowest now, in the foot's frame.
            let (points, count) = shape.support_points();
            let pivot = points[..count]
                .iter()
                .map(|&(p, _)| p)
                .min_by(|a, b| (t.rotation * *a).y.total_cmp(&(t.rotation * *b).y))
                .unwrap_or(Vec3::ZERO);
            let mut target = None;
            // A foot stepping after letting go finishes its step before it locks again.
            if planted && foot.release.is_none() {
                let lock = foot.locked.get_or_insert(Lock {
                    pivot: ankle + t.rotation * pivot,
                    local: pivot,
                    rotation: t.rotation,
                });
                let held = lock.ankle(pivot, t.rotation, ankle.y);
                if held.distance(ankle) <= config.max_offset
                    && hip.distance(held) <= stretch
                    && standing(held)
                {
                    target = Some(held);
                } else {
                    foot.locked = None;
                    foot.release = Some(Release {
                        offset: held - ankle,
                        left: config.release_s,
                        from: ankle,
                    });
                }
            } else if let Some(mut l) = foot.locked.take() {
                let held = l.ankle(pivot, t.rotation, ankle.y);
                foot.release = Some(Release {
                    offset: held - ankle,
                    left: config.release_s,
                    from: ankle,
                });
            }
            if target.is_none()
                && let Some(mut r) = foot.release
            {
                target = Some(config.stepping(ankle, low, &r));
                r.left -= dt;
                foot.release = (r.left > 0.0).then_some(r);
            }
            if let Some(target) = target {
                solve_leg(character, pose, *leg, target, t.rotation);
            }
        }
    }
}

/// `place` (a clip pose's placement on the ground) shifted so that the feet down both in
/// `current` (the output now) and in the placed `clip_pose` land where `current` has them
/// (the mean horizontal offset of those feet, at most [`FootLockConfig::max_offset`]): a
/// transition then starts with its planted feet where they already are, and the foot lock
/// holds them. Unchanged when no foot is down in both.
pub fn place_on_feet(
    character: &Character,
    current: &Pose,
    clip_pose: &Pose,
    place: GroundTransform,
    config: &FootLockConfig,
) -> GroundTransform {
    let (now, then) = (
        forward_kinematics(character, current),
        forward_kinematics(character, &place.apply(clip_pose)),
    );
    let (mut sum, mut n) = (Vec3::ZERO, 0.0);
    for leg in LEGS {
        let i = leg.foot.index();
        let down = |t: &crate::motion::BodyTransform| {
            character.shapes[i].lowest_point(t.position, t.rotation) <= config.plant_height
        };
        if down(&now[i]) && down(&then[i]) {
            let d = now[i].position - then[i].position;
            sum += Vec3::new(d.x, 0.0, d.z);
            n += 1.0;
        }
    }
    if n == 0.0 {
        return place;
    }
    GroundTransform {
        shift: place.shift + (sum / n).clamp_length_max(config.max_offset),
        ..place
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Library;
    use crate::character::Body;

    /// A constructed blend: a standing pose whose root slides 20 cm sideways over 0.5 s (as
    /// a blend between two placements does) keeps its planted feet within 1 cm.
    #[test]
    fn a_planted_foot_stays_within_a_centimetre_through_a_sliding_blend() {
        let lib = Library::embedded().unwrap();
        let c = &lib.character;
        // The fight stance (knees bent), soles 2 cm lower so both are down.
        let idle = lib.base(crate::library::BaseKind::Idle).unwrap();
        let mut stand = idle.clip.poses()[0];
        stand.root_position.y -= 0.02;
        let fps = 30.0;
        let mut locker = FootLocker::default();
        let config = FootLockConfig::default();
        let mut first = None;
        let mut worst: f32 = 0.0;
        for f in 0..=15 {
            let s = ease_in_out(f as f32 / 15.0);
            let mut pose = stand;
            pose.root_position.x += 0.2 * s;
            locker.apply(c, &mut pose, 1.0 / fps, &config);
            let t = forward_kinematics(c, &pose);
            let feet = [
                t[Body::FootL.index()].position,
                t[Body::FootR.index()].position,
            ];
            let first = *first.get_or_insert(feet);
            for k in 0..2 {
                let d = feet[k] - first[k];
                worst = worst.max(Vec3::new(d.x, 0.0, d.z).length());
            }
        }
        assert!(worst < 0.01, "a planted foot travelled {worst} m");
    }

    /// A blend that drags the whole stance a metre sideways in a third of a second: the feet
    /// cannot be held, so they step — off the floor while they travel — and end where the
    /// motion has them.
    #[test]
    fn a_foot_dragged_too_far_steps_instead_of_sliding() {
        let lib = Library::embedded().unwrap();
        let c = &lib.character;
        let idle = lib.base(crate::library::BaseKind::Idle).unwrap();
        let mut stand = idle.clip.poses()[0];
        stand.root_position.y -= 0.02;
        let config = FootLockConfig::default();
        let mut locker = FootLocker::default();
        let (mut highest, mut last) = (0.0f32, None);
        let frames = 10;
        for f in 0..=frames + 12 {
            let s = ease_in_out(f as f32 / frames as f32);
            let mut pose = stand;
            pose.root_position.x += 1.0 * s;
            let motion = forward_kinematics(c, &pose)[Body::FootL.index()];
            locker.apply(c, &mut pose, 1.0 / 30.0, &config);
            let t = forward_kinematics(c, &pose)[Body::FootL.index()];
            highest =
                highest.max(c.shapes[Body::FootL.index()].lowest_point(t.position, t.rotation));
            last = Some((t.position, motion.position));
        }
        assert!(
            highest > 0.03,
            "the foot never left the floor ({highest} m)"
        );
        let (out, motion) = last.unwrap();
        assert!(out.distance(motion) < 0.01, "{out} vs {motion}");
    }

    #[test]
    fn a_lifted_foot_is_not_held() {
        let lib = Library::embedded().unwrap();
        let c = &lib.character;
        let mut locker = FootLocker::default();
        let config = FootLockConfig::default();
        for f in 0..10 {
            let mut pose = c.rest_pose();
            pose.root_position += Vec3::new(0.02 * f as f32, 0.1, 0.0);
            let before = pose;
            locker.apply(c, &mut pose, 1.0 / 30.0, &config);
            assert_eq!(pose, before);
        }
        assert!(!locker.is_active());
    }

    /// A body crouching down onto its planted feet: once the hip comes down near the held
    /// ankles the locks let go (the feet follow the motion again), instead of swinging the
    /// legs about the hips to hold them.
    #[test]
    fn a_lock_lets_go_when_the_hip_comes_down_to_the_foot() {
        let lib = Library::embedded().unwrap();
        let c = &lib.character;
        let idle = lib.base(crate::library::BaseKind::Idle).unwrap();
        let stand = idle.clip.poses()[0];
        let planted = forward_kinematics(c, &stand);
        let config = FootLockConfig::default();
        let share = config.min_hip_height.unwrap();
        let leg = LEGS[0];
        let length =
            c.joint_offsets[leg.shin.index()].length() + c.joint_offsets[leg.foot.index()].length();
        let mut locker = FootLocker::default();
        let (mut held_high, mut held_low) = (true, false);
        for f in 0..=40 {
            // The motion: the hip sinks 1.5 cm a frame, the feet kept where they stand.
            let mut pose = stand;
            pose.root_position.y -= 0.015 * f as f32;
            for l in LEGS {
                let t = planted[l.foot.index()];
                solve_leg(c, &mut pose, l, t.position, t.rotation);
            }
            let hip = forward_kinematics(c, &pose)[leg.thigh.index()].position.y;
            locker.apply(c, &mut pose, 1.0 / 30.0, &config);
            assert!(pose.is_finite());
            let drop = hip - planted[leg.foot.index()].position.y;
            let locked = locker.feet[0].locked.is_some();
            if drop > share * length + 0.02 {
                held_high &= locked;
            } else if drop < share * length - 0.02 {
                held_low |= locked;
            }
        }
        assert!(held_high, "a lock let go with the hip high above the foot");
        assert!(!held_low, "a lock held with the hip down at the foot");
    }
}
