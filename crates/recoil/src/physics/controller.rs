//! Inertia-scaled PD servos on every joint.
//!
//! Each joint tracks a target local rotation with a torque per parent-frame axis
//! τ = I_eff (kp (q_target ⊖ q) − kd ω), where I_eff is the moment of inertia, about that axis
//! through the joint, of the child's whole subtree in the rest pose — so one pair of gains
//! behaves alike on a hand and on the trunk. Implemented as rapier's force-based joint motors
//! (stiffness = kp · I_eff, damping = kd · I_eff): rapier measures a spherical joint's angle
//! per axis as 2·asin of the relative rotation quaternion's component, so the target angles are
//! `2·asin(q_target.xyz)` and the three axes together reach exactly `q_target`.

use crate::character::{BODY_COUNT, Body, Character};
use crate::motion::{Pose, forward_kinematics};
use crate::physics::impact::{
    SETTING_ANGLE_RANGE, SETTING_TURN_RATE_RANGE, ScenarioError, check_range,
};
use crate::physics::ragdoll::{Ragdoll, World, WorldState};
use glam::{Mat3, Vec3};
use rapier3d::prelude::{JointAxis, MotorModel};
use serde::Serialize;
use std::ops::RangeInclusive;

/// PD gains of a joint group: `kp` in 1/s², `kd` in 1/s (they multiply I_eff in kg·m²), and
/// the group's strength.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct Gains {
    pub kp: f32,
    pub kd: f32,
    /// Largest torque per axis of the group's joints, N·m (`None`: unlimited).
    pub max_torque: Option<f32>,
}

impl Gains {
    /// Critically damped gains of natural frequency `hz`: kp = ω², kd = 2ω.
    pub fn critical(hz: f32) -> Gains {
        let w = std::f32::consts::TAU * hz;
        Gains {
            kp: w * w,
            kd: 2.0 * w,
            max_torque: None,
        }
    }
}

/// Gains (and strength) per joint group.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct ControllerConfig {
    /// Waist, back, neck.
    pub spine: Gains,
    /// Shoulders, elbows.
    pub arms: Gains,
    /// Hips, knees, ankles.
    pub legs: Gains,
    /// Largest target rotation of a joint from its rest, radians: see
    /// [`DEFAULT_MAX_TARGET_ANGLE`].
    pub max_target_angle: f32,
    /// Largest target joint rate fed forward, rad/s: see [`DEFAULT_MAX_TARGET_RATE`].
    pub max_target_rate: f32,
}

/// Default [`ControllerConfig::max_target_angle`]: 160°, above the largest local rotation of
/// any clip of the embedded library (158°, a shin of the face-up get-up). Rapier measures a
/// spherical joint's angle per axis as 2·asin of the w ≥ 0 quaternion's x, y, z, which jumps
/// to its negation as the rotation passes 180°: a target just past it and a body just short of
/// it are a small turn apart but a whole-range error apart, and the servo whips the limb the
/// long way round. Found in the crowd (100 actors, seed 11): a blend from a flung arm toward a
/// mirrored dive roll asked the shoulder for 178° and the forearm went 41 m/s.
pub const DEFAULT_MAX_TARGET_ANGLE: f32 = 160.0 * std::f32::consts::PI / 180.0;
/// Default [`ControllerConfig::max_target_rate`], rad/s: twice the fastest joint of the
/// embedded library's clips (31° a frame at 30 fps, 16 rad/s): a guard on what is fed forward.
/// A target path that jumps reads as a huge rate, and the motor drives the limb at it: the
/// lookahead's ramp along the nearer arc between two nearly opposite rotations (before
/// [`crate::motion::Pose::interpolate_for_servos`]) swapped arcs and read 232 rad/s.
pub const DEFAULT_MAX_TARGET_RATE: f32 = 32.0;

/// Natural frequency of the tracking preset, Hz. Rapier's motors lag roughly as 1/frequency:
/// with the root pinned, the walk's worst joint error measured 25° at 10 Hz, 15° at 25 Hz,
/// 12° at 30 Hz, 8° at 40 Hz, 4° at 60 Hz (at 120 Hz, 4 substeps × 3 iterations; at 240 Hz ×
/// 2 × 4 it was 22°, 10°, 9°, 8° for the first four; the worst is the feet at toe-off, where
/// the capture turns the foot 13° a frame).
pub const TRACKING_HZ: f32 = 40.0;
/// Largest torque per axis of the tracking preset, N·m: above any joint's in the library's
/// clips (a strong person's hip or knee gives 250–300), so tracking a clip is unchanged, but
/// bounded, so stiff servos pressing a limb through another against the floor cannot pump the
/// pinch without end. Found in the crowd (120 actors, seed 7): a blend toward a mirrored side
/// step crossed the legs against the floor and flung a foot at 31 m/s. Side by side with no
/// limit: that explosion gone (120 actors, seeds 7, 9, 11, 13: 1 → 0); 12 seeds of 100
/// actors, pops over 25° 2125 → 2072, float frames 79 → 80, 0 explosions both; `recoil
/// quality --scenarios 160`, seeds 0, 1, 2: self-penetration p95 and regret p95 the same bits,
/// planted-foot slide p90 3.8 / 3.4 / 3.6 → 3.6 / 3.7 / 3.8 cm. At 500 N·m self-penetration
/// p95 rose (seed 0: 3.6 → 4.7 cm); at 300 a foot slid more.
pub const TRACKING_TORQUE_LIMIT: f32 = 800.0;
/// Largest torque per axis of the tracking preset's shoulders and elbows, N·m: a strong
/// person's (shoulder flexion 60–110, elbow 50–80). Found watching crowd actors stand on their
/// heads: a body falling forward toward a lying clip lands on stiff arms that hold it up like
/// a pole, and it pivots over its head; arms of human strength give, and it folds onto the
/// floor. Side by side with the arms at [`TRACKING_TORQUE_LIMIT`], 12 seeds of 100 actors
/// (`recoil crowd`): actor-frames standing on the head 243 → 14, pops over 25° 2072 → 1894,
/// float frames 80 → 19, 0 explosions both (measured before a fix that resets a bound a joint
/// no longer has, at 200 N·m: 58 headstand frames, 2087 pops, 51 float frames and one
/// explosion; at 100: 38, 1763, 24; at 60: 18, 1808, 24); `recoil quality --scenarios 160`,
/// seeds 0, 1, 2: self-penetration, regret, direction and give unchanged. Tracked with the
/// pelvis pinned, every clip that keeps its hands off the floor (the steps, the walk, the
/// idle) follows as well as unlimited; those reaching for the floor push against the pinned
/// root (the dive roll's worst joint 34.7 → 47.3°).
pub const TRACKING_ARM_TORQUE_LIMIT: f32 = 100.0;
/// Natural frequencies of the ragdoll-like preset (pass 1 after an impact), Hz: the body gives
/// way to the hit but keeps its feet for the few tenths of a second the reaction is searched
/// over. Legs are stiffest (at 1.5 Hz everywhere the knees buckle within 0.3 s of any hit and
/// every later simulation frame matches no reaction clip), the arms loosest.
pub const RAGDOLL_SPINE_HZ: f32 = 6.0;
/// See [`RAGDOLL_SPINE_HZ`].
pub const RAGDOLL_ARMS_HZ: f32 = 3.0;
/// See [`RAGDOLL_SPINE_HZ`].
pub const RAGDOLL_LEGS_HZ: f32 = 8.0;

/// Valid servo gains: kp in 1/s², kd in 1/s (the tracking gains are ≈ 6.3e4 and 500).
pub const GAIN_RANGE: RangeInclusive<f32> = 0.0..=1.0e7;
/// Valid [`Gains::max_torque`], N·m.
pub const TORQUE_LIMIT_RANGE: RangeInclusive<f32> = 0.0..=1.0e6;

impl ControllerConfig {
    /// Every field finite and inside its range ([`GAIN_RANGE`], [`TORQUE_LIMIT_RANGE`], target
    /// angles up to a half turn).
    pub fn validate(&self) -> Result<(), ScenarioError> {
        for g in [self.spine, self.arms, self.legs] {
            check_range("kp", g.kp, &GAIN_RANGE)?;
            check_range("kd", g.kd, &GAIN_RANGE)?;
            if let Some(t) = g.max_torque {
                check_range("max_torque", t, &TORQUE_LIMIT_RANGE)?;
            }
        }
        check_range(
            "max_target_angle",
            self.max_target_angle,
            &SETTING_ANGLE_RANGE,
        )?;
        check_range(
            "max_target_rate",
            self.max_target_rate,
            &SETTING_TURN_RATE_RANGE,
        )
    }

    /// Tracking gains: every group critically damped at [`TRACKING_HZ`], torques bounded by
    /// [`TRACKING_TORQUE_LIMIT`] (the arms by [`TRACKING_ARM_TORQUE_LIMIT`]).
    pub fn tracking() -> ControllerConfig {
        let g = Gains {
            max_torque: Some(TRACKING_TORQUE_LIMIT),
            ..Gains::critical(TRACKING_HZ)
        };
        ControllerConfig {
            spine: g,
            arms: Gains {
                max_torque: Some(TRACKING_ARM_TORQUE_LIMIT),
                ..g
            },
            legs: g,
            max_target_angle: DEFAULT_MAX_TARGET_ANGLE,
            max_target_rate: DEFAULT_MAX_TARGET_RATE,
        }
    }

    /// Low "ragdoll-like" gains for the first pass after an impact ([`RAGDOLL_SPINE_HZ`]).
    pub fn ragdoll_like() -> ControllerConfig {
        ControllerConfig {
            spine: Gains::critical(RAGDOLL_SPINE_HZ),
            arms: Gains::critical(RAGDOLL_ARMS_HZ),
            legs: Gains::critical(RAGDOLL_LEGS_HZ),
            max_target_angle: DEFAULT_MAX_TARGET_ANGLE,
            max_target_rate: DEFAULT_MAX_TARGET_RATE,
        }
    }

    /// The gains of the joint into `body`.
    pub fn gains(&self, body: Body) -> Gains {
        match body {
            Body::Pelvis | Body::Stomach | Body::Chest | Body::Head => self.spine,
            Body::UpperArmL | Body::ForearmL | Body::UpperArmR | Body::ForearmR => self.arms,
            _ => self.legs,
        }
    }
}

/// Moment of inertia (kg·m²) of each body's subtree about each parent-frame axis through the
/// body's parent joint, in the rest pose.
pub fn subtree_inertia(character: &Character) -> [Vec3; BODY_COUNT] {
    let rest = forward_kinematics(character, &character.rest_pose());
    let in_subtree = |root: Body, b: Body| {
        let mut x = Some(b);
        while let Some(y) = x {
            if y == root {
                return true;
            }
            x = y.parent();
        }
        false
    };
    std::array::from_fn(|i| {
        let root = Body::ALL[i];
        let joint = rest[i].position;
        let mut out = Vec3::ZERO;
        for b in Body::ALL.iter().filter(|b| in_subtree(root, **b)) {
            let m = character.mass_properties[b.index()];
            let r = rest[b.index()].transform_point(m.center_of_mass) - joint;
            let rot = Mat3::from_quat(rest[b.index()].rotation);
            let inertia = rot * m.inertia * rot.transpose();
            for (axis, e) in [Vec3::X, Vec3::Y, Vec3::Z].into_iter().enumerate() {
                out[axis] += e.dot(inertia * e) + m.mass * (r.length_squared() - r.dot(e).powi(2));
            }
        }
        out
    })
}

/// The PD servos of one ragdoll: motor stiffness and damping per joint axis.
#[derive(Clone, Debug, PartialEq)]
pub struct Controller {
    stiffness: [Vec3; BODY_COUNT],
    damping: [Vec3; BODY_COUNT],
    max_torque: [Option<f32>; BODY_COUNT],
    max_target_angle: f32,
    max_target_rate: f32,
}

impl Controller {
    /// Servos for `character` with `config`'s gains.
    pub fn new(character: &Character, config: &ControllerConfig) -> Controller {
        let inertia = subtree_inertia(character);
        Controller {
            stiffness: std::array::from_fn(|i| inertia[i] * config.gains(Body::ALL[i]).kp),
            damping: std::array::from_fn(|i| inertia[i] * config.gains(Body::ALL[i]).kd),
            max_torque: std::array::from_fn(|i| config.gains(Body::ALL[i]).max_torque),
            max_target_angle: config.max_target_angle,
            max_target_rate: config.max_target_rate,
        }
    }

    /// Sets every joint motor of `world`'s ragdoll to track `target`'s local rotations (the
    /// pelvis' world rotation is not actuated: the root is free). With `velocity`, the target a
    /// moment `dt` later, the damping term tracks the target's joint rates too (feed-forward:
    /// τ = I_eff (kp (q_t ⊖ q) + kd (ω_t − ω))) instead of braking every motion. Targets turn
    /// at most [`ControllerConfig::max_target_angle`] from rest, and their rates are capped at
    /// [`ControllerConfig::max_target_rate`].
    pub fn set_targets(&self, world: &mut World, target: &Pose, velocity: Option<(&Pose, f32)>) {
        self.drive(&mut world.state, &world.ragdoll, target, velocity);
    }

    /// [`Controller::set_targets`] for any ragdoll of a world's state.
    pub fn drive(
        &self,
        state: &mut WorldState,
        ragdoll: &Ragdoll,
        target: &Pose,
        velocity: Option<(&Pose, f32)>,
    ) {
        for b in Body::ALL.iter().skip(1) {
            let i = b.index();
            let Some(handle) = ragdoll.joints[i] else {
                continue;
            };
            let Some(joint) = state.impulse_joints.get_mut(handle, true) else {
                continue;
            };
            let q = within_angle(target.rotations[i], self.max_target_angle);
            let angles = motor_angles(q);
            // The motor's velocity term is the relative angular velocity along each
            // parent-frame axis: log(q_next q⁻¹) / dt.
            let rates = match velocity {
                Some((next, dt)) if dt > 0.0 => {
                    let mut dq =
                        within_angle(next.rotations[i], self.max_target_angle) * q.inverse();
                    if dq.w < 0.0 {
                        dq = -dq;
                    }
                    (dq.to_scaled_axis() / dt).clamp_length_max(self.max_target_rate)
                }
                _ => Vec3::ZERO,
            };
            for (axis, ja) in [JointAxis::AngX, JointAxis::AngY, JointAxis::AngZ]
                .into_iter()
                .enumerate()
            {
                joint.data.set_motor_model(ja, MotorModel::ForceBased);
                joint.data.set_motor(
                    ja,
                    angles[axis],
                    rates[axis],
                    self.stiffness[i][axis],
                    self.damping[i][axis],
                );
                // Every call sets it: a joint driven by bounded servos and then by unbounded
                // ones (a lookahead, then a repeat hit's pass-1) must not keep the old bound.
                joint
                    .data
                    .set_motor_max_force(ja, self.max_torque[i].unwrap_or(f32::MAX));
            }
        }
    }
}

/// `q` (w ≥ 0) turned back about its own axis to at most `max` radians.
fn within_angle(q: glam::Quat, max: f32) -> glam::Quat {
    let q = if q.w < 0.0 { -q } else { q };
    if 2.0 * q.w.min(1.0).acos() <= max {
        return q;
    }
    glam::Quat::from_axis_angle(q.xyz().normalize_or(Vec3::X), max)
}

/// Per-axis motor angles of a local rotation as rapier measures them: 2·asin of the
/// (w ≥ 0) quaternion's x, y, z.
fn motor_angles(q: glam::Quat) -> Vec3 {
    let q = if q.w < 0.0 { -q } else { q };
    q.xyz().map(|s| 2.0 * s.clamp(-1.0, 1.0).asin())
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Quat;

    #[test]
    fn targets_past_the_angle_cap_turn_back_about_their_own_axis() {
        let max = DEFAULT_MAX_TARGET_ANGLE;
        let axis = Vec3::new(0.3, -0.8, 0.5).normalize();
        let far = Quat::from_axis_angle(axis, 178f32.to_radians());
        let capped = within_angle(-far, max);
        assert!((capped.angle_between(Quat::IDENTITY) - max).abs() < 1e-4);
        assert!(capped.xyz().normalize().dot(axis) > 0.9999);
        let near = Quat::from_axis_angle(axis, 1.0);
        assert_eq!(within_angle(near, max), near);
        assert_eq!(within_angle(-near, max), near);
    }
}
