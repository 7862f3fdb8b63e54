//! Blends: the ease-in/ease-out weight and the one blend path every part of a pose shares
//! (root position linear, rotations slerp — [`Pose::interpolate`]).

use crate::motion::Pose;

/// Ease-in/ease-out weight s(u) = (1 − cos πu) / 2, u clamped to [0, 1]: s(0) = 0, s(1) = 1,
/// zero slope at both ends.
pub fn ease_in_out(u: f32) -> f32 {
    let u = if u.is_nan() { 0.0 } else { u.clamp(0.0, 1.0) };
    0.5 - 0.5 * (std::f32::consts::PI * u).cos()
}

/// `from` blended toward `to` by the eased weight of `u`.
pub fn eased(from: &Pose, to: &Pose, u: f32) -> Pose {
    from.interpolate(to, ease_in_out(u))
}

/// [`eased`] for a blend shown step after step: its ends are written continuously from the
/// last step's (`ends`, updated; none starts a blend on the shorter arcs: [`Pose::signed_like`])
/// and blended along the arcs as given ([`Pose::interpolate_as_given`]), so the blend never
/// swaps arcs while either end moves.
pub fn eased_continuing(ends: &mut Option<(Pose, Pose)>, from: &Pose, to: &Pose, u: f32) -> Pose {
    let e = match *ends {
        None => (*from, to.signed_like(from)),
        Some((a, b)) => (from.signed_like(&a), to.signed_like(&b)),
    };
    *ends = Some(e);
    e.0.interpolate_as_given(&e.1, ease_in_out(u))
}

/// [`eased`] for joint servo targets ([`Pose::interpolate_for_servos`]).
pub fn eased_for_servos(from: &Pose, to: &Pose, u: f32) -> Pose {
    from.interpolate_for_servos(to, ease_in_out(u))
}
