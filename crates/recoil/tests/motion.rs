//! Poses, clips, forward kinematics, mirroring, the heading frame and velocities.

use glam::{Quat, Vec3};
use proptest::prelude::*;
use recoil::motion::heading::heading_yaw;
use recoil::motion::pose::rotation_angle_between;
use recoil::motion::{Clip, HeadingFrame, Pose, forward_kinematics, mirror_clip, mirror_pose};
use recoil::{BODY_COUNT, Body, Character, Library};
use std::sync::OnceLock;

fn library() -> &'static Library {
    static LIBRARY: OnceLock<Library> = OnceLock::new();
    LIBRARY.get_or_init(|| Library::embedded().expect("embedded library loads"))
}

fn character() -> &'static Character {
    &library().character
}

fn random_quat() -> impl Strategy<Value = Quat> {
    (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0)
        .prop_filter("non-degenerate", |(x, y, z, w)| {
            x * x + y * y + z * z + w * w > 0.01
        })
        .prop_map(|(x, y, z, w)| Quat::from_xyzw(x, y, z, w).normalize())
}

fn random_pose() -> impl Strategy<Value = Pose> {
    (
        (-5.0f32..5.0, 0.0f32..2.0, -5.0f32..5.0),
        proptest::collection::vec(random_quat(), BODY_COUNT),
    )
        .prop_map(|((x, y, z), qs)| Pose {
            root_position: Vec3::new(x, y, z),
            rotations: std::array::from_fn(|i| qs[i]),
        })
}

fn max_pose_error(a: &Pose, b: &Pose) -> (f32, f32) {
    (
        a.max_rotation_difference(b),
        a.root_position.distance(b.root_position),
    )
}

#[test]
fn rest_pose_fk_places_joints_at_their_offsets() {
    let c = character();
    let t = forward_kinematics(c, &c.rest_pose());
    for b in Body::ALL {
        let expected = match b.parent() {
            None => c.joint_offsets[0],
            Some(p) => t[p.index()].position + c.joint_offsets[b.index()],
        };
        assert!(
            t[b.index()].position.distance(expected) < 1e-6,
            "{}",
            b.name()
        );
        assert!(rotation_angle_between(t[b.index()].rotation, Quat::IDENTITY) < 1e-6);
    }
    // The rest pose stands on the ground, upright, facing +Z, left to +X.
    assert!(c.lowest_point(&c.rest_pose()).abs() < 1e-5);
    let head = t[Body::Head.index()].position;
    let pelvis = t[Body::Pelvis.index()].position;
    assert!(head.y > pelvis.y + 0.3);
    assert!(
        t[Body::ThighL.index()].position.x > 0.05 && t[Body::ThighR.index()].position.x < -0.05
    );
    let toe = t[Body::FootL.index()].transform_point(c.tips[Body::FootL.index()]);
    assert!(
        toe.z > t[Body::FootL.index()].position.z + 0.05,
        "toes point forward (+Z)"
    );
}

#[test]
fn knee_flexion_swings_the_foot_backward() {
    let c = character();
    let mut pose = c.rest_pose();
    pose.rotations[Body::ShinL.index()] = Quat::from_rotation_x(std::f32::consts::FRAC_PI_2);
    let t = forward_kinematics(c, &pose);
    let knee = t[Body::ShinL.index()].position;
    let ankle = t[Body::FootL.index()].position;
    // The shin (down and, in the CMU rest stance, a little outward) turns about +X: down → back.
    let shin = c.joint_offsets[Body::FootL.index()];
    assert!(shin.y < -0.3);
    let expected = Vec3::new(shin.x, -shin.z, shin.y);
    assert!(
        (ankle - knee).distance(expected) < 1e-5,
        "ankle {ankle} knee {knee}"
    );
    assert!(ankle.z < knee.z - 0.3, "the foot swings backward");
}

#[test]
fn character_is_humane_and_symmetric() {
    let c = character();
    assert!(
        (65.0..75.0).contains(&c.total_mass()),
        "total mass {}",
        c.total_mass()
    );
    assert!((c.height - 1.75).abs() < 0.03, "height {}", c.height);
    for b in Body::ALL {
        let m = b.mirror().index();
        let i = b.index();
        let o = c.joint_offsets[i];
        let mo = c.joint_offsets[m];
        assert!(
            o.distance(Vec3::new(-mo.x, mo.y, mo.z)) < 1e-6,
            "{} offset not symmetric",
            b.name()
        );
        assert!((c.mass_properties[i].mass - c.mass_properties[m].mass).abs() < 1e-5);
        assert!(
            c.mass_properties[i].mass > 0.5,
            "{} mass {}",
            b.name(),
            c.mass_properties[i].mass
        );
        let lim = c.limits[i];
        if b != Body::Pelvis {
            assert!(
                lim.min.cmplt(Vec3::ZERO).all() && lim.max.cmpgt(Vec3::ZERO).any(),
                "{} limits exclude rest",
                b.name()
            );
            assert_eq!(
                lim.mirrored(),
                c.limits[m],
                "{} limits not mirrored",
                b.name()
            );
        }
        // Inertia tensors are symmetric positive definite.
        let inertia = c.mass_properties[i].inertia;
        assert!((inertia - inertia.transpose()).abs_diff_eq(glam::Mat3::ZERO, 1e-6));
        assert!(inertia.determinant() > 0.0 && inertia.x_axis.x > 0.0);
    }
}

#[test]
fn sampling_interpolates_between_frames_and_clamps() {
    let a = Pose::identity(Vec3::new(0.0, 1.0, 0.0));
    let mut b = Pose::identity(Vec3::new(1.0, 1.0, 2.0));
    b.rotations[Body::ShinL.index()] = Quat::from_rotation_x(1.0);
    let clip = Clip::new("two", 10.0, vec![a, b]).unwrap();
    assert_eq!(clip.duration(), 0.1);
    assert_eq!(clip.sample(0.0), a);
    assert_eq!(clip.sample(0.1), b);
    assert_eq!(clip.sample(-3.0), a);
    assert_eq!(clip.sample(7.0), b);
    let mid = clip.sample(0.05);
    assert!(mid.root_position.distance(Vec3::new(0.5, 1.0, 1.0)) < 1e-6);
    let angle = rotation_angle_between(mid.rotations[Body::ShinL.index()], Quat::IDENTITY);
    assert!((angle - 0.5).abs() < 1e-5);
}

#[test]
fn clip_rejects_bad_input() {
    assert!(Clip::new("empty", 30.0, vec![]).is_err());
    assert!(Clip::new("fps", 0.0, vec![Pose::identity(Vec3::ZERO)]).is_err());
    assert!(Clip::new("fps", f32::NAN, vec![Pose::identity(Vec3::ZERO)]).is_err());
    assert!(Clip::new("nan", 30.0, vec![Pose::identity(Vec3::NAN)]).is_err());
    let clip = Clip::new("ok", 30.0, vec![Pose::identity(Vec3::ZERO); 3]).unwrap();
    assert!(clip.cut(0.05, 0.01).is_err());
    assert!(clip.cut(f32::NAN, 1.0).is_err());
    assert_eq!(clip.cut(0.0, 0.07).unwrap().frame_count(), 3);
}

#[test]
fn hemispheres_are_made_consistent() {
    let q = Quat::from_rotation_y(0.3);
    let mut p1 = Pose::identity(Vec3::ZERO);
    let mut p2 = p1;
    p1.rotations[3] = q;
    p2.rotations[3] = -Quat::from_rotation_y(0.31);
    let clip = Clip::new("h", 30.0, vec![p1, p2]).unwrap();
    assert!(clip.poses()[1].rotations[3].dot(clip.poses()[0].rotations[3]) > 0.0);
}

#[test]
fn finite_difference_velocities_match_known_motion() {
    let c = character();
    let fps = 30.0;
    let (v, w) = (Vec3::new(1.5, 0.0, -0.5), 2.0f32);
    let poses = (0..30)
        .map(|f| {
            let t = f as f32 / fps;
            let mut p = c.rest_pose();
            p.root_position += v * t;
            p.rotations[0] = Quat::from_rotation_y(w * t);
            p
        })
        .collect();
    let clip = Clip::new("spin", fps, poses).unwrap();
    for t in [0.0, 0.3, 0.5, clip.duration()] {
        let vel = clip.body_velocities(c, t);
        let pelvis = vel[Body::Pelvis.index()];
        assert!(
            pelvis.angular.distance(Vec3::Y * w) < 1e-3,
            "angular {}",
            pelvis.angular
        );
        // The pelvis' centre of mass sits off the root axis, so add ω × r.
        let frame = forward_kinematics(c, &clip.sample(t));
        let r = frame[0].rotation * c.mass_properties[0].center_of_mass;
        let expected = v + (Vec3::Y * w).cross(r);
        assert!(
            pelvis.linear.distance(expected) < 0.02,
            "t {t}: {} vs {expected}",
            pelvis.linear
        );
        assert!(vel[Body::Head.index()].angular.distance(Vec3::Y * w) < 1e-3);
    }
}

#[test]
fn heading_frame_round_trips_and_reads_yaw() {
    for yaw in [-3.0f32, -1.0, 0.0, 0.5, 2.5] {
        let q = Quat::from_rotation_y(yaw) * Quat::from_rotation_x(0.3);
        assert!((heading_yaw(q) - yaw).abs() < 1e-5);
        let h = HeadingFrame::from_root(Vec3::new(1.0, 0.9, -2.0), q);
        assert_eq!(h.origin, Vec3::new(1.0, 0.0, -2.0));
        let p = Vec3::new(0.3, 1.2, 4.0);
        assert!(h.to_world_point(h.to_local_point(p)).distance(p) < 1e-5);
        // The forward axis of the pelvis lies along local +Z (up to pitch).
        let fwd = h.to_local_vector(q * Vec3::Z);
        assert!(fwd.x.abs() < 1e-5 && fwd.z > 0.0);
        // In the heading frame the root rotation has no yaw left: only the pitch.
        let local = h.to_local_rotation(q);
        assert!(rotation_angle_between(local, Quat::from_rotation_x(0.3)) < 1e-5);
    }
}

#[test]
fn mirror_is_an_involution_on_every_library_clip() {
    for e in &library().entries {
        let twice = mirror_clip(&mirror_clip(&e.clip));
        for (a, b) in twice.poses().iter().zip(e.clip.poses()) {
            let (rot, pos) = max_pose_error(a, b);
            assert!(rot < 1e-5 && pos < 1e-5, "{}: {rot} rad {pos} m", e.name);
        }
    }
}

#[test]
fn mirrored_entries_reflect_body_positions() {
    let c = character();
    let lib = library();
    for e in lib.entries.iter().filter(|e| !e.mirrored) {
        let m = lib.entry(&e.name, true).expect("both mirrors exist");
        for (p, q) in e.clip.poses().iter().zip(m.clip.poses()).step_by(7) {
            let a = forward_kinematics(c, p);
            let b = forward_kinematics(c, q);
            for body in Body::ALL {
                let pa = a[body.index()].position;
                let pb = b[body.mirror().index()].position;
                assert!(
                    Vec3::new(-pa.x, pa.y, pa.z).distance(pb) < 1e-4,
                    "{} {}",
                    e.name,
                    body.name()
                );
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn rotation_angle_is_the_angle_of_the_relative_rotation(
        axis in (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0),
        angle in 0.0f32..3.1,
        base in (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0),
        flip in any::<bool>(),
    ) {
        let axis = Vec3::new(axis.0, axis.1, axis.2);
        prop_assume!(axis.length() > 0.1);
        let a = Quat::from_xyzw(base.0, base.1, base.2, base.3);
        prop_assume!(a.length() > 0.1);
        let a = a.normalize();
        let mut b = a * Quat::from_axis_angle(axis.normalize(), angle);
        if flip {
            b = -b; // the same rotation
        }
        prop_assert!((rotation_angle_between(a, b) - angle).abs() < 2e-4);
        prop_assert!((rotation_angle_between(b, a) - angle).abs() < 2e-4);
    }

    #[test]
    fn mirror_involution_on_random_poses(pose in random_pose()) {
        let (rot, pos) = max_pose_error(&mirror_pose(&mirror_pose(&pose)), &pose);
        prop_assert!(rot < 1e-5 && pos < 1e-6);
    }

    #[test]
    fn fk_keeps_segment_lengths(pose in random_pose()) {
        let c = character();
        let t = forward_kinematics(c, &pose);
        for b in Body::ALL.iter().skip(1) {
            let p = b.parent().unwrap();
            let d = t[b.index()].position.distance(t[p.index()].position);
            prop_assert!((d - c.joint_offsets[b.index()].length()).abs() < 1e-4);
        }
        prop_assert!(t.iter().all(|x| x.rotation.is_normalized()));
    }

    #[test]
    fn interpolation_stays_between_endpoints(a in random_pose(), b in random_pose(), u in 0.0f32..1.0) {
        let m = a.interpolate(&b, u);
        for i in 0..BODY_COUNT {
            let total = rotation_angle_between(a.rotations[i], b.rotations[i]);
            let to_a = rotation_angle_between(a.rotations[i], m.rotations[i]);
            prop_assert!((to_a - u * total).abs() < 2e-3, "body {i}: {to_a} vs {}", u * total);
        }
    }
}
