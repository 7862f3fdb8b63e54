//! Two-bone leg IK: thigh and shin turned so the ankle reaches a target, the knee bending in
//! the plane it already bends in, the foot keeping a world rotation. Analytic (law of
//! cosines), no iteration, no allocation.

use crate::character::{Body, Character};
use crate::motion::{Pose, forward_kinematics};
use glam::{Quat, Vec3};

/// A leg: its thigh, shin and foot bodies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Leg {
    pub thigh: Body,
    pub shin: Body,
    pub foot: Body,
}

/// The left and right legs.
pub const LEGS: [Leg; 2] = [
    Leg {
        thigh: Body::ThighL,
        shin: Body::ShinL,
        foot: Body::FootL,
    },
    Leg {
        thigh: Body::ThighR,
        shin: Body::ShinR,
        foot: Body::FootR,
    },
];

/// Soft IK: the last this share of the leg's length is approached asymptotically (the ankle
/// falls short of far targets by up to this much), so the knee straightens smoothly instead
/// of snapping as a target crosses the leg's reach.
pub const SOFT_REACH: f32 = 0.03;

/// The reach the leg is given for a target `distance` away (m), for a leg `length` long: the
/// distance itself up to `(1 − SOFT_REACH) · length`, then approaching the full length
/// exponentially (continuous in value and slope).
pub fn soft_reach(distance: f32, length: f32) -> f32 {
    let soft = SOFT_REACH * length;
    let knee = length - soft;
    if distance <= knee || soft <= 0.0 {
        distance
    } else {
        length - soft * (-(distance - knee) / soft).exp()
    }
}

/// The ankle of `leg` in `pose` (world, m).
pub fn ankle(character: &Character, pose: &Pose, leg: Leg) -> Vec3 {
    forward_kinematics(character, pose)[leg.foot.index()].position
}

/// Turns `leg`'s thigh and shin in `pose` so its ankle lies at `target` (world, m) — as near
/// as the leg reaches — and sets the foot's local rotation so its world rotation is
/// `foot_rotation`. The knee bends about the thigh's X axis (its hinge: +X flexes, see
/// [`crate::character::JointLimits`]), to the flexion nearest the current one that the
/// knee's limits allow, so a straight leg never snaps backward. Returns how far the ankle
/// stays from the target, m.
pub fn solve_leg(
    character: &Character,
    pose: &mut Pose,
    leg: Leg,
    target: Vec3,
    foot_rotation: Quat,
) -> f32 {
    let t = forward_kinematics(character, pose);
    let parent = t[Body::Pelvis.index()].rotation;
    let (thigh, hip) = (t[leg.thigh.index()].rotation, t[leg.thigh.index()].position);
    // In the thigh's frame: the knee `k`, and the shin's knee-to-ankle vector `v`.
    let k = character.joint_offsets[leg.shin.index()];
    let knee = pose.rotations[leg.shin.index()];
    let v = knee * character.joint_offsets[leg.foot.index()];
    let (l1, l2) = (k.length(), v.length());
    let reach = soft_reach((target - hip).length(), l1 + l2).max((l1 - l2).abs() + 1e-4);
    // |k + Rx(δ) v|² = |k|² + |v|² + 2 (k_x v_x + |k_yz| |v_yz| cos(φ_v + δ − φ_k)).
    let (ryz_k, ryz_v) = (k.y.hypot(k.z), v.y.hypot(v.z));
    let (phi_k, phi_v) = (k.z.atan2(k.y), v.z.atan2(v.y));
    let c = if ryz_k * ryz_v > 1e-9 {
        ((reach * reach - l1 * l1 - l2 * l2) / 2.0 - k.x * v.x) / (ryz_k * ryz_v)
    } else {
        1.0
    };
    let a = c.clamp(-1.0, 1.0).acos();
    let limits = character.limits[leg.shin.index()];
    let wrap = |x: f32| {
        (x + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI
    };
    // Rx(δ) adds δ to φ = atan2(z, y): φ_v + δ − φ_k = ±a. Of the two flexions, the one the
    // knee's limits allow and nearest the current is kept.
    let candidates = [wrap(phi_k + a - phi_v), wrap(phi_k - a - phi_v)];
    let turned = |d: f32| (Quat::from_rotation_x(d) * knee).normalize();
    let allowed = |q: Quat| {
        let x = crate::character::JointLimits::angles(q).x;
        x >= limits.min.x && x <= limits.max.x
    };
    let delta = candidates
        .iter()
        .copied()
        .filter(|&d| allowed(turned(d)))
        .min_by(|a, b| a.abs().total_cmp(&b.abs()))
        .unwrap_or_else(|| {
            if candidates[0].abs() <= candidates[1].abs() {
                candidates[0]
            } else {
                candidates[1]
            }
        });
    let knee = turned(delta);
    let ankle = hip + thigh * (k + knee * character.joint_offsets[leg.foot.index()]);
    let swing = Quat::from_rotation_arc(
        (ankle - hip).normalize_or(Vec3::NEG_Y),
        (target - hip).normalize_or(Vec3::NEG_Y),
    );
    let thigh = (swing * thigh).normalize();
    let shin = (thigh * knee).normalize();
    pose.rotations[leg.thigh.index()] = (parent.inverse() * thigh).normalize();
    pose.rotations[leg.shin.index()] = knee;
    pose.rotations[leg.foot.index()] = (shin.inverse() * foot_rotation).normalize();
    let reached = forward_kinematics(character, pose)[leg.foot.index()].position;
    reached.distance(target)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Library;

    #[test]
    fn the_ankle_reaches_a_reachable_target_and_the_foot_keeps_its_rotation() {
        let lib = Library::embedded().unwrap();
        let c = &lib.character;
        let mut pose = lib.base_motions[0].clip.poses()[10];
        for leg in LEGS {
            let before = forward_kinematics(c, &pose);
            let foot = before[leg.foot.index()].rotation;
            // Well inside the leg's reach (the soft last 3 % falls short by design).
            let hip = before[leg.thigh.index()].position;
            let ankle = before[leg.foot.index()].position;
            let target = hip + (ankle - hip) * 0.85 + Vec3::new(0.05, 0.0, -0.06);
            let miss = solve_leg(c, &mut pose, leg, target, foot);
            assert!(miss < 1e-3, "{leg:?}: {miss}");
            let after = forward_kinematics(c, &pose);
            assert!(after[leg.foot.index()].rotation.angle_between(foot) < 1e-3);
            // The pelvis and the other leg are untouched.
            assert_eq!(after[0], before[0]);
        }
    }

    #[test]
    fn an_unreachable_target_straightens_the_leg_toward_it() {
        let lib = Library::embedded().unwrap();
        let c = &lib.character;
        let mut pose = c.rest_pose();
        let leg = LEGS[0];
        let hip = forward_kinematics(c, &pose)[leg.thigh.index()].position;
        let target = hip + Vec3::new(0.0, -2.0, 0.3);
        let miss = solve_leg(c, &mut pose, leg, target, Quat::IDENTITY);
        assert!(miss > 0.5 && miss.is_finite());
        let a = ankle(c, &pose, leg);
        let dir = (a - hip).normalize();
        assert!(dir.dot((target - hip).normalize()) > 0.999);
        assert!(pose.is_finite());
    }
}
