//! Retargeting onto the character: other skeletons, axes, units, rotation orders, joint maps.

use glam::{EulerRot, Quat, Vec3};
use recoil::library::embedded_file;
use recoil::motion::bvh::{Bvh, Channel};
use recoil::motion::retarget::{
    JointMap, RetargetError, RetargetOptions, ground_height, import, retarget,
};
use recoil::motion::{Clip, forward_kinematics};
use recoil::{Body, Library};
use std::sync::OnceLock;

fn library() -> &'static Library {
    static LIBRARY: OnceLock<Library> = OnceLock::new();
    LIBRARY.get_or_init(|| Library::embedded().expect("embedded library loads"))
}

fn asset_bvh(path: &str) -> Bvh {
    Bvh::parse(embedded_file(path).expect("shipped"), path).expect("parses")
}

fn deepmimic_map() -> JointMap {
    let text = std::str::from_utf8(embedded_file("maps/deepmimic.toml").unwrap()).unwrap();
    JointMap::from_toml(text, "deepmimic.toml").unwrap()
}

fn euler_order(channels: &[Channel]) -> Option<EulerRot> {
    let axes: String = channels
        .iter()
        .filter(|c| c.is_rotation())
        .map(|c| match c {
            Channel::Xrotation => 'X',
            Channel::Yrotation => 'Y',
            _ => 'Z',
        })
        .collect();
    Some(match axes.as_str() {
        "XYZ" => EulerRot::XYZ,
        "XZY" => EulerRot::XZY,
        "YXZ" => EulerRot::YXZ,
        "YZX" => EulerRot::YZX,
        "ZXY" => EulerRot::ZXY,
        "ZYX" => EulerRot::ZYX,
        _ => return None,
    })
}

/// Rewrites a BVH: offsets and root translation turned by `turn` and scaled by `scale`, every
/// local rotation conjugated by `turn` (the same motion seen in turned axes), and rotation
/// channels re-encoded in `order` (None: keep each joint's order).
fn transformed(bvh: &Bvh, turn: Quat, scale: f32, order: Option<[Channel; 3]>) -> Bvh {
    let mut joints = bvh.joints.clone();
    for j in &mut joints {
        j.offset = turn * j.offset * scale;
        if let Some(order) = order {
            let positions: Vec<Channel> = j
                .channels
                .iter()
                .copied()
                .filter(|c| !c.is_rotation())
                .collect();
            if positions.len() < j.channels.len() {
                j.channels = positions.into_iter().chain(order).collect();
            }
        }
    }
    let mut values = Vec::with_capacity(bvh.values().len());
    for f in 0..bvh.frame_count() {
        for (i, j) in joints.iter().enumerate() {
            if j.channels.is_empty() {
                continue;
            }
            let q = turn * bvh.local_rotation(i, f) * turn.inverse();
            let t = turn * (bvh.local_translation(i, f) - bvh.joints[i].offset) * scale;
            let rot = euler_order(&j.channels).map(|o| q.to_euler(o));
            let mut k = 0;
            for c in &j.channels {
                values.push(match c {
                    Channel::Xposition => t.x,
                    Channel::Yposition => t.y,
                    Channel::Zposition => t.z,
                    _ => {
                        let (a, b, cc) = rot.expect("three rotation channels");
                        k += 1;
                        [a, b, cc][k - 1].to_degrees()
                    }
                });
            }
        }
    }
    Bvh::new(joints, bvh.frame_time, values).unwrap()
}

fn assert_same_clip(a: &Clip, b: &Clip, rot_tol: f32, pos_tol: f32) {
    assert_eq!(a.frame_count(), b.frame_count());
    for (p, q) in a.poses().iter().zip(b.poses()) {
        let rot = p.max_rotation_difference(q);
        let pos = p.root_position.distance(q.root_position);
        assert!(
            rot < rot_tol && pos < pos_tol,
            "{}: {rot} rad, {pos} m",
            a.name
        );
    }
}

#[test]
fn every_shipped_file_imports() {
    let c = &library().character;
    for (path, _) in recoil::library::EMBEDDED
        .iter()
        .filter(|(p, _)| p.ends_with(".bvh"))
    {
        let bvh = asset_bvh(path);
        let map = path.starts_with("deepmimic/").then(deepmimic_map);
        let clip = import(&bvh, map.as_ref(), c, &RetargetOptions::default(), path).unwrap();
        assert_eq!(clip.frame_count(), bvh.frame_count());
        assert_eq!(clip.fps(), 30.0, "{path}");
        assert!(ground_height(&clip, c).abs() < 1e-5, "{path}: grounded");
    }
}

/// Root heights above the source floor and horizontal travel of a BVH, in its own units.
fn source_root_profile(bvh: &Bvh, up: Vec3) -> (Vec<f32>, Vec3) {
    let root = 0;
    let mut floor = f32::INFINITY;
    let mut heights = Vec::new();
    let mut first = Vec3::ZERO;
    let mut last = Vec3::ZERO;
    for f in 0..bvh.frame_count() {
        let (_, pos) = bvh.world_transforms(f);
        floor = floor.min(pos.iter().map(|p| p.dot(up)).fold(f32::INFINITY, f32::min));
        heights.push(pos[root].dot(up));
        if f == 0 {
            first = pos[root];
        }
        last = pos[root];
    }
    let travel = (last - first) - up * (last - first).dot(up);
    (heights.iter().map(|h| h - floor).collect(), travel)
}

#[test]
fn deepmimic_walk_keeps_root_height_profile_and_travel() {
    let c = &library().character;
    let bvh = asset_bvh("deepmimic/humanoid3d_walk.bvh");
    let clip = retarget(
        &bvh,
        &deepmimic_map(),
        c,
        &RetargetOptions::default(),
        "dm_walk",
    )
    .unwrap();
    let (heights, travel) = source_root_profile(&bvh, Vec3::Y);
    // Source leg length as the retargeter measures it: straight legs, no hip offset in DeepMimic.
    let rest = bvh.rest_positions();
    let j = |n: &str| rest[bvh.find(n).unwrap()];
    let src_legs = j("left_hip").distance(j("left_knee"))
        + j("left_knee").distance(j("left_ankle"))
        + (j("left_ankle").y - rest.iter().map(|p| p.y).fold(f32::INFINITY, f32::min));
    let ratio = c.leg_length / src_legs;
    for (pose, h) in clip.poses().iter().zip(&heights) {
        let rel = (pose.root_position.y - h * ratio).abs() / (h * ratio);
        assert!(
            rel < 0.05,
            "root height {} vs source {} (×{ratio})",
            pose.root_position.y,
            h * ratio
        );
    }
    let got = clip.root_travel();
    assert!(
        (got.length() - travel.length() * ratio).abs() < 0.05 * travel.length() * ratio,
        "{got} vs {travel}"
    );
    // DeepMimic walks along +X; on the character that is forward, +Z.
    assert!(got.z > 0.9 * got.length(), "travel {got}");
    // Arms-down rest pose lands arms-down: the hands hang below the shoulders.
    let t = forward_kinematics(c, &clip.poses()[0]);
    for (arm, hand) in [
        (Body::UpperArmL, Body::ForearmL),
        (Body::UpperArmR, Body::ForearmR),
    ] {
        let tip = t[hand.index()].transform_point(c.tips[hand.index()]);
        assert!(
            tip.y < t[arm.index()].position.y - 0.3,
            "{} hangs down",
            hand.name()
        );
    }
    // Walking forward: feet alternate ahead of each other along +Z.
    let feet: Vec<f32> = clip
        .poses()
        .iter()
        .map(|p| {
            let t = forward_kinematics(c, p);
            t[Body::FootL.index()].position.z - t[Body::FootR.index()].position.z
        })
        .collect();
    assert!(feet.iter().any(|d| *d > 0.2) && feet.iter().any(|d| *d < -0.2));
}

#[test]
fn rotation_order_does_not_change_the_motion() {
    let c = &library().character;
    let bvh = asset_bvh("deepmimic/humanoid3d_walk.bvh");
    let map = deepmimic_map();
    let reference = retarget(&bvh, &map, c, &RetargetOptions::default(), "xyz").unwrap();
    for order in [
        [Channel::Zrotation, Channel::Xrotation, Channel::Yrotation],
        [Channel::Yrotation, Channel::Zrotation, Channel::Xrotation],
    ] {
        let other = transformed(&bvh, Quat::IDENTITY, 1.0, Some(order));
        let text = other.to_text();
        let other = Bvh::parse(text.as_bytes(), "reordered.bvh").unwrap();
        let clip = retarget(&other, &map, c, &RetargetOptions::default(), "reordered").unwrap();
        assert_same_clip(&reference, &clip, 1e-3, 1e-4);
    }
}

#[test]
fn forward_axis_and_units_are_inferred() {
    let c = &library().character;
    let walk = asset_bvh("cmu/35_04_walk_30fps.bvh");
    let reference = import(&walk, None, c, &RetargetOptions::default(), "walk").unwrap();
    // The same capture with +X forward (turned −90° about Y) and in other units.
    for (turn, scale) in [
        (Quat::from_rotation_y(-std::f32::consts::FRAC_PI_2), 1.0),
        (Quat::IDENTITY, 2.54),
        (Quat::from_rotation_y(std::f32::consts::PI), 0.0254),
    ] {
        let other = transformed(&walk, turn, scale, None);
        let clip = import(&other, None, c, &RetargetOptions::default(), "walk").unwrap();
        // Axes inferred from the turned rest skeleton undo the turn exactly.
        assert_same_clip(&reference, &clip, 2e-3, 2e-3);
    }
    // Metres with an explicit scale give the same result as inference.
    let explicit = import(
        &walk,
        None,
        c,
        &RetargetOptions {
            scale: Some(0.05),
            ground: true,
        },
        "walk",
    )
    .unwrap();
    assert_same_clip(&reference, &explicit, 1e-3, 1e-3);
}

#[test]
fn joint_map_errors_are_clear() {
    let c = &library().character;
    let walk = asset_bvh("cmu/35_04_walk_30fps.bvh");
    let mut map = JointMap::cmu();
    map.joints.insert("elbow_l".into(), "LeftElbow".into());
    let e = retarget(&walk, &map, c, &RetargetOptions::default(), "x").unwrap_err();
    assert!(matches!(e, RetargetError::MissingSourceJoint { .. }));
    assert!(
        e.to_string().contains("LeftElbow") && e.to_string().contains("LeftForeArm"),
        "{e}"
    );
    let e = JointMap::from_toml("[joints]\nknee = \"LeftLeg\"\n", "m.toml").unwrap_err();
    assert!(
        e.to_string().contains("'knee' is not a character joint"),
        "{e}"
    );
    assert!(JointMap::from_toml("[joints\nroot = ", "m.toml").is_err());
    assert!(JointMap::from_toml("scale = \"big\"\n[joints]\n", "m.toml").is_err());
    let mut map = JointMap::cmu();
    map.joints.remove("root");
    assert_eq!(
        retarget(&walk, &map, c, &RetargetOptions::default(), "x").unwrap_err(),
        RetargetError::Unmapped("root")
    );
    let bad_scale = RetargetOptions {
        scale: Some(-1.0),
        ground: true,
    };
    assert_eq!(
        retarget(&walk, &JointMap::cmu(), c, &bad_scale, "x").unwrap_err(),
        RetargetError::BadScale(-1.0)
    );
}

#[test]
fn unmapped_character_joints_keep_the_identity() {
    let c = &library().character;
    let bvh = asset_bvh("deepmimic/humanoid3d_punch.bvh");
    let clip = retarget(
        &bvh,
        &deepmimic_map(),
        c,
        &RetargetOptions::default(),
        "punch",
    )
    .unwrap();
    for p in clip.poses() {
        assert!(
            p.rotations[Body::Stomach.index()].angle_between(Quat::IDENTITY) < 1e-5,
            "waist is unmapped"
        );
    }
}

/// The CMU walk's text with every joint renamed by `rename`.
fn renamed_walk(rename: impl Fn(&str) -> String) -> Bvh {
    let path = "cmu/35_04_walk_30fps.bvh";
    let text = std::str::from_utf8(embedded_file(path).unwrap()).unwrap();
    let out: String = text
        .lines()
        .map(|l| {
            let t = l.trim_start();
            match t.split_once(' ') {
                Some((kw @ ("ROOT" | "JOINT"), name)) => {
                    format!("{}{kw} {}\n", &l[..l.len() - t.len()], rename(name.trim()))
                }
                _ => format!("{l}\n"),
            }
        })
        .collect();
    Bvh::parse(out.as_bytes(), "renamed.bvh").unwrap()
}

#[test]
fn a_mixamo_prefixed_rig_is_detected_and_imports_without_a_map() {
    use recoil::motion::retarget::{MapChoice, detect_map};
    let c = &library().character;
    // Mixamo: a `mixamorig:` namespace on every joint, and HumanIK names (no Neck1).
    let mixamo = renamed_walk(|n| match n {
        "Neck1" => "mixamorig:NeckTwist".to_string(),
        n => format!("mixamorig:{n}"),
    });
    assert!(matches!(
        detect_map(&mixamo),
        Ok(MapChoice::Builtin {
            name: "humanik",
            ..
        })
    ));
    let clip = import(&mixamo, None, c, &RetargetOptions::default(), "mixamo").unwrap();
    // The legs and trunk (mapped alike by both maps) match the unprefixed CMU import.
    let cmu = import(
        &asset_bvh("cmu/35_04_walk_30fps.bvh"),
        None,
        c,
        &RetargetOptions::default(),
        "cmu",
    )
    .unwrap();
    assert_eq!(clip.frame_count(), cmu.frame_count());
    for (a, b) in clip.poses().iter().zip(cmu.poses()) {
        assert!(a.root_position.distance(b.root_position) < 1e-4);
        for body in [Body::Pelvis, Body::ThighL, Body::ShinR, Body::FootL] {
            let i = body.index();
            assert!(
                a.rotations[i].angle_between(b.rotations[i]) < 1e-3,
                "{body:?}"
            );
        }
    }
    // A map written without the prefix (here the built-in one, given explicitly) applies to
    // the prefixed file too; the CMU map does not fit it (no Neck1).
    let humanik = recoil::motion::retarget::BUILTIN_MAPS[1];
    let map = JointMap::from_toml(humanik.toml, humanik.name).unwrap();
    assert!(import(&mixamo, Some(&map), c, &RetargetOptions::default(), "m").is_ok());
    assert!(matches!(
        import(
            &mixamo,
            Some(&JointMap::cmu()),
            c,
            &RetargetOptions::default(),
            "m"
        ),
        Err(RetargetError::MissingSourceJoint { .. })
    ));
}

#[test]
fn a_rig_no_built_in_map_fits_is_refused_naming_the_closest_and_what_it_lacks() {
    let c = &library().character;
    let odd = renamed_walk(|n| n.replace("LeftUpLeg", "LThigh"));
    let err = import(&odd, None, c, &RetargetOptions::default(), "odd").unwrap_err();
    assert!(
        matches!(&err, RetargetError::NoMapFits { closest: "cmu", missing } if missing == "LeftUpLeg"),
        "{err}"
    );
}

#[test]
fn the_self_check_reports_bone_directions_and_root_height_against_the_source() {
    use recoil::motion::retarget::check_retarget;
    let c = &library().character;
    let options = RetargetOptions::default();
    let map = JointMap::cmu();
    for path in [
        "cmu/35_04_walk_30fps.bvh",
        "cmu/90_16_fall_on_face_30fps.bvh",
    ] {
        let bvh = asset_bvh(path);
        let clip = retarget(&bvh, &map, c, &options, path).unwrap();
        let check = check_retarget(&bvh, &map, c, &options, &clip).unwrap();
        assert_eq!(check.bones.len(), 9, "{path}: {check:?}");
        for b in &check.bones {
            let limb = !matches!(b.bone, "pelvis" | "stomach" | "chest");
            let bound = if limb { 5.0 } else { 20.0 };
            assert!(b.median_deg < bound, "{path}: {b:?}");
        }
        let r = check
            .root_height_correlation
            .expect("the root moves up and down");
        assert!(r > 0.9, "{path}: {r}");
    }
    // A result that does not follow its source shows: the walk checked against the fall's
    // first 2.5 s is far off on most bones.
    let walk = asset_bvh("cmu/35_04_walk_30fps.bvh");
    let clip = retarget(&walk, &map, c, &options, "walk").unwrap();
    let other = asset_bvh("cmu/90_16_fall_on_face_30fps.bvh").frames(0, clip.frame_count() - 1);
    let check = check_retarget(&other, &map, c, &options, &clip).unwrap();
    let off = check.bones.iter().filter(|b| b.max_deg > 30.0).count();
    assert!(off >= 5, "{check:?}");
}
