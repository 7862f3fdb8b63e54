//! A pose: the root position plus one rotation per body.

use crate::character::{BODY_COUNT, Body};
use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

/// A character pose: the root joint's world position (metres) and each body's local rotation —
/// the pelvis' relative to the world, every other body's relative to its parent (the rotation
/// of the body's parent joint). Index order is [`crate::Body`]'s.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub root_position: Vec3,
    pub rotations: [Quat; BODY_COUNT],
}

impl Pose {
    /// All rotations identity (the rest pose) with the root at `root_position`.
    pub fn identity(root_position: Vec3) -> Pose {
        Pose {
            root_position,
            rotations: [Quat::IDENTITY; BODY_COUNT],
        }
    }

    /// Blends toward `other` by `t` ∈ [0, 1]: root position linearly, rotations by slerp along
    /// the shortest arc.
    pub fn interpolate(&self, other: &Pose, t: f32) -> Pose {
        Pose {
            root_position: self.root_position.lerp(other.root_position, t),
            rotations: std::array::from_fn(|i| {
                self.rotations[i].slerp(other.rotations[i], t).normalize()
            }),
        }
    }

    /// `self` with each rotation's quaternion negated where that puts it on the same side as
    /// `like`'s (a positive dot product): the same rotations, written continuously from one
    /// frame to the next.
    pub fn signed_like(&self, like: &Pose) -> Pose {
        Pose {
            root_position: self.root_position,
            rotations: std::array::from_fn(|i| {
                let q = self.rotations[i];
                if q.dot(like.rotations[i]) < 0.0 {
                    -q
                } else {
                    q
                }
            }),
        }
    }

    /// [`Pose::interpolate`] along the arcs through the quaternions as given (not toward the
    /// nearer of ±`other`). A blend shown frame after frame whose ends are written
    /// continuously ([`Pose::signed_like`] the last frame's ends) never swaps arcs: two
    /// rotations nearly a half turn apart — a lying simulation and a clip placed facing the
    /// other way — otherwise flip the shorter arc as either moves, and the output turned 160°
    /// in one step.
    pub fn interpolate_as_given(&self, other: &Pose, t: f32) -> Pose {
        Pose {
            root_position: self.root_position.lerp(other.root_position, t),
            rotations: std::array::from_fn(|i| {
                slerp_as_given(self.rotations[i], other.rotations[i], t)
            }),
        }
    }

    /// [`Pose::interpolate`] for joint servos: each rotation slerps between the w ≥ 0 forms of
    /// the two (not toward the nearer of ±`other`), so the blend never turns a joint through a
    /// half turn from its rest, where a spherical joint motor's per-axis angles (2·asin of the
    /// w ≥ 0 quaternion's x, y, z) jump to their negations, and no joint turns further from
    /// rest than the farther of its two ends. A blend from a flung arm toward a clip frame
    /// nearly opposite it otherwise passed through the half turn (or swapped arcs as the clip
    /// moved) and the servo whipped the arm at 40 m/s.
    pub fn interpolate_for_servos(&self, other: &Pose, t: f32) -> Pose {
        let positive = |q: Quat| if q.w < 0.0 { -q } else { q };
        Pose {
            root_position: self.root_position.lerp(other.root_position, t),
            rotations: std::array::from_fn(|i| {
                slerp_as_given(positive(self.rotations[i]), positive(other.rotations[i]), t)
            }),
        }
    }

    /// Turns `self`'s rotations so that no body's world rotation turned more than `max_angle`
    /// (radians) since `previous` (parents first: each body's limit sees its parent's limited
    /// turn): a bound on how fast any body may turn between two output frames — what turns
    /// faster is a pop, not motion. Bodies for which `free` is true keep the world rotation
    /// `self` gives them, however their parents were limited (a leg hangs from a lagging pelvis
    /// the way the motion points it, not turned along: a fall's legs, carried by a pelvis held
    /// upright, pointed a metre into the floor and the floor lift threw the body up); the root
    /// position is kept.
    pub fn limit_turn(&mut self, previous: &Pose, max_angle: f32, free: impl Fn(Body) -> bool) {
        let mut was = [Quat::IDENTITY; BODY_COUNT];
        let mut now = [Quat::IDENTITY; BODY_COUNT];
        // The world rotations `self` asks for, and whether a parent's limit moved a body's.
        let mut goal = [Quat::IDENTITY; BODY_COUNT];
        let mut carried = [false; BODY_COUNT];
        for b in Body::ALL {
            let i = b.index();
            let p = b.parent().map(|p| p.index());
            let (parent_was, parent_now, parent_goal) = p
                .map_or((Quat::IDENTITY, Quat::IDENTITY, Quat::IDENTITY), |p| {
                    (was[p], now[p], goal[p])
                });
            let parent_carried = p.is_some_and(|p| carried[p]);
            was[i] = parent_was * previous.rotations[i];
            goal[i] = parent_goal * self.rotations[i];
            let mut world = parent_now * self.rotations[i];
            if free(b) {
                if parent_carried {
                    world = goal[i];
                    self.rotations[i] = (parent_now.inverse() * world).normalize();
                }
            } else {
                let angle = rotation_angle_between(was[i], world);
                if angle > max_angle {
                    world = was[i].slerp(world, max_angle / angle).normalize();
                    self.rotations[i] = (parent_now.inverse() * world).normalize();
                    carried[i] = true;
                }
            }
            carried[i] |= parent_carried && !free(b);
            now[i] = world;
        }
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.root_position.is_finite() && self.rotations.iter().all(|q| q.is_finite())
    }

    /// Largest angle (radians) between corresponding rotations of two poses, treating q and −q
    /// as the same rotation.
    pub fn max_rotation_difference(&self, other: &Pose) -> f32 {
        self.rotations
            .iter()
            .zip(&other.rotations)
            .map(|(a, b)| rotation_angle_between(*a, *b))
            .fold(0.0, f32::max)
    }
}

/// Slerp from `a` to `b` by `t` along the arc through the quaternions as given, even where
/// they lie in opposite hemispheres (glam's slerp, which then turns `b` round, otherwise).
fn slerp_as_given(a: Quat, b: Quat, t: f32) -> Quat {
    let d = a.dot(b);
    if d >= 0.0 {
        return a.slerp(b, t).normalize();
    }
    let theta = d.max(-1.0).acos();
    let s = theta.sin();
    if s < SLERP_MIN_SIN {
        // Exactly opposite: every arc is as short; the one glam takes.
        return a.slerp(b, t).normalize();
    }
    (a * (((1.0 - t) * theta).sin() / s) + b * ((t * theta).sin() / s)).normalize()
}

/// Below this sine of the quaternions' angle, [`slerp_as_given`]'s two rotations are taken as
/// exactly opposite.
const SLERP_MIN_SIN: f32 = 1e-4;

/// Angle (radians, in [0, π]) of the rotation taking `a` to `b`.
/// Computed from the chord between the quaternions (the nearer of ±b): ‖a − b‖ = 2 sin(θ/4);
/// exact, accurate for tiny angles (unlike acos of the dot), and without the quaternion product
/// and atan2 of 2·atan2(|v|, |w|) of a⁻¹b (the window error calls this 140 times per
/// evaluation: 31 % faster).
pub fn rotation_angle_between(a: Quat, b: Quat) -> f32 {
    let chord = if a.dot(b) < 0.0 { a + b } else { a - b };
    4.0 * (0.5 * chord.length()).min(1.0).asin()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// World rotations of `p` (FK of the rotations alone).
    fn world(p: &Pose) -> [Quat; BODY_COUNT] {
        let mut w = [Quat::IDENTITY; BODY_COUNT];
        for b in Body::ALL {
            let parent = b.parent().map_or(Quat::IDENTITY, |q| w[q.index()]);
            w[b.index()] = parent * p.rotations[b.index()];
        }
        w
    }

    #[test]
    fn an_output_blend_keeps_its_arc_while_its_ends_pass_a_half_turn_apart() {
        // The root blends from a body facing +Z toward a clip placed facing nearly the other
        // way, whose yaw drifts across the half turn. The shorter arc flips sides at 180°; the
        // blend between ends written continuously goes on round the same side.
        let from = Pose::identity(Vec3::ZERO);
        let mut ends = (from, from);
        let mut last = from;
        for k in 0..=40 {
            let t = k as f32 / 40.0;
            let mut to = from;
            to.rotations[0] = Quat::from_rotation_y((176.0 + 8.0 * t).to_radians());
            ends = if k == 0 {
                (from, to.signed_like(&from))
            } else {
                (from.signed_like(&ends.0), to.signed_like(&ends.1))
            };
            let out = ends.0.interpolate_as_given(&ends.1, t);
            let jump = rotation_angle_between(out.rotations[0], last.rotations[0]);
            assert!(jump < 10f32.to_radians(), "at {k}: {}°", jump.to_degrees());
            last = out;
        }
        assert!(rotation_angle_between(last.rotations[0], ends.1.rotations[0]) < 1e-3);
        // Ends on the same side blend as the plain blend does.
        let mut to = from;
        to.rotations[3] = Quat::from_rotation_x(2.5);
        let to = to.signed_like(&from);
        assert_eq!(
            from.interpolate_as_given(&to, 0.4),
            from.interpolate(&to, 0.4)
        );
    }

    #[test]
    fn a_servo_blend_never_turns_a_joint_through_a_half_turn() {
        // 120° about +X toward 80° about −X: the shortest arc (160°) passes a half turn from
        // rest, where the joint motors' per-axis angles jump; the servo blend goes through rest.
        let mut a = Pose::identity(Vec3::ZERO);
        let mut b = a;
        a.rotations[Body::UpperArmL.index()] = Quat::from_rotation_x(120f32.to_radians());
        b.rotations[Body::UpperArmL.index()] = Quat::from_rotation_x(-80f32.to_radians());
        let at = |t: f32| a.interpolate_for_servos(&b, t).rotations[Body::UpperArmL.index()];
        assert!(
            a.interpolate(&b, 0.5).rotations[Body::UpperArmL.index()]
                .w
                .abs()
                < 0.2
        );
        let mut last = at(0.0);
        assert!(rotation_angle_between(last, a.rotations[Body::UpperArmL.index()]) < 1e-3);
        for k in 1..=100 {
            let q = at(k as f32 / 100.0);
            assert!(q.w >= 0.5 - 1e-5, "at {k}%: w {}", q.w);
            assert!(rotation_angle_between(q, last) < 0.05, "a jump at {k}%");
            last = q;
        }
        assert!(rotation_angle_between(last, b.rotations[Body::UpperArmL.index()]) < 1e-3);
        // Blends that stay within a quarter turn of each other are the plain ones.
        let mut c = a;
        c.rotations[Body::UpperArmL.index()] = Quat::from_rotation_x(60f32.to_radians());
        assert_eq!(a.interpolate_for_servos(&c, 0.3), a.interpolate(&c, 0.3));
    }

    #[test]
    fn the_turn_limit_bounds_every_body_in_the_world_and_spares_the_free_ones() {
        let a = Pose::identity(Vec3::ZERO);
        let mut b = a;
        // The chest turns 40° and the upper arm a further 40° the same way: 80° in the world.
        b.rotations[Body::Chest.index()] = Quat::from_rotation_y(40f32.to_radians());
        b.rotations[Body::UpperArmL.index()] = Quat::from_rotation_y(40f32.to_radians());
        b.rotations[Body::ThighL.index()] = Quat::from_rotation_x(1.0);
        b.root_position = Vec3::new(0.3, 0.0, 0.0);
        let mut limited = b;
        limited.limit_turn(&a, 10f32.to_radians(), |body| body == Body::ThighL);
        let (wa, wl) = (world(&a), world(&limited));
        for body in Body::ALL {
            let turn = rotation_angle_between(wa[body.index()], wl[body.index()]).to_degrees();
            if body != Body::ThighL {
                assert!(turn <= 10.0 + 1e-3, "{body:?} turned {turn}°");
            }
        }
        assert_eq!(
            limited.rotations[Body::ThighL.index()],
            b.rotations[Body::ThighL.index()]
        );
        assert_eq!(limited.root_position, b.root_position);
        // Within the limit nothing changes.
        let mut small = a;
        small.rotations[Body::Head.index()] = Quat::from_rotation_x(0.05);
        let before = small;
        small.limit_turn(&a, 10f32.to_radians(), |_| false);
        assert_eq!(small, before);
    }

    #[test]
    fn a_free_leg_keeps_its_world_rotation_under_a_limited_pelvis() {
        let a = Pose::identity(Vec3::ZERO);
        let mut b = a;
        // A fall: the pelvis pitches 80° at once and the leg swings forward along the ground.
        b.rotations[Body::Pelvis.index()] = Quat::from_rotation_x(80f32.to_radians());
        b.rotations[Body::ThighL.index()] = Quat::from_rotation_x(-70f32.to_radians());
        b.rotations[Body::ShinL.index()] = Quat::from_rotation_x(0.3);
        let legs = |body: Body| matches!(body, Body::ThighL | Body::ShinL | Body::FootL);
        let mut limited = b;
        limited.limit_turn(&a, 10f32.to_radians(), legs);
        let (wb, wl) = (world(&b), world(&limited));
        let pelvis = rotation_angle_between(wl[0], world(&a)[0]).to_degrees();
        assert!((pelvis - 10.0).abs() < 1e-3, "the pelvis turned {pelvis}°");
        for leg in [Body::ThighL, Body::ShinL, Body::FootL] {
            let off = rotation_angle_between(wb[leg.index()], wl[leg.index()]);
            assert!(
                off < 1e-3,
                "{leg:?} is {off} rad off the motion's world rotation"
            );
        }
        assert_eq!(
            limited.rotations[Body::ShinL.index()],
            b.rotations[Body::ShinL.index()],
            "below the first free body the local rotations stay"
        );
    }
}
