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
    encode(joints, bvh.frame_count(), bvh.frame_time, |i, f| {
        (
            turn * bvh.local_rotation(i, f) * turn.inverse(),
            turn * (bvh.local_translation(i, f) - bvh.joints[i].offset) * scale,
        )
    })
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

/// The same motion on a rig whose rest skeleton is not a standing pose but has its bones
/// along +X (as LAFAN1's and Bandai Namco's do): every joint's frame turned by A_j, the
/// rotation taking +X onto its first child's rest offset; offsets re-expressed in the turned
/// parent frames; local rotations R'_j = A_parent⁻¹ R_j A_j. World motion is unchanged.
fn along_x(bvh: &Bvh) -> Bvh {
    let n = bvh.joints.len();
    let mut turn = vec![Quat::IDENTITY; n];
    for i in 0..n {
        let child = bvh
            .joints
            .iter()
            .position(|c| c.parent == Some(i) && c.offset.length() > 1e-6);
        turn[i] = match child {
            Some(c) => Quat::from_rotation_arc(Vec3::X, bvh.joints[c].offset.normalize()),
            None => bvh.joints[i].parent.map_or(Quat::IDENTITY, |p| turn[p]),
        };
    }
    let parent_turn = |i: usize| bvh.joints[i].parent.map_or(Quat::IDENTITY, |p| turn[p]);
    let mut joints = bvh.joints.clone();
    for (i, j) in joints.iter_mut().enumerate() {
        if j.parent.is_some() {
            j.offset = parent_turn(i).inverse() * bvh.joints[i].offset;
        }
    }
    encode(joints, bvh.frame_count(), bvh.frame_time, |i, f| {
        (
            parent_turn(i).inverse() * bvh.local_rotation(i, f) * turn[i],
            parent_turn(i).inverse() * (bvh.local_translation(i, f) - bvh.joints[i].offset),
        )
    })
}

#[test]
fn a_rest_pose_with_every_bone_along_x_takes_its_axes_from_the_motion() {
    use recoil::motion::retarget::{AxesFrom, source_axes};
    let c = &library().character;
    let walk = asset_bvh("cmu/35_04_walk_30fps.bvh");
    let x_rig = along_x(&walk);
    // The world motion is the same; the rest is no standing pose.
    let (_, a) = walk.world_transforms(10);
    let (_, b) = x_rig.world_transforms(10);
    assert!(a.iter().zip(&b).all(|(p, q)| p.distance(*q) < 1e-3));
    let map = JointMap::cmu();
    assert_eq!(source_axes(&walk, &map, None).unwrap().from, AxesFrom::Rest);
    let axes = source_axes(&x_rig, &map, None).unwrap();
    assert_eq!(axes.from, AxesFrom::Motion, "{axes:?}");
    assert_eq!(
        (axes.up.as_str(), axes.forward.as_str()),
        ("+y", "+z"),
        "{axes:?}"
    );

    let options = RetargetOptions::default();
    let reference = retarget(&walk, &map, c, &options, "walk").unwrap();
    let clip = retarget(&x_rig, &map, c, &options, "walk along x").unwrap();
    let (mut angles, mut root) = (Vec::new(), 0.0f32);
    for (p, q) in reference.poses().iter().zip(clip.poses()) {
        let (fa, fb) = (forward_kinematics(c, p), forward_kinematics(c, q));
        for body in Body::ALL {
            let Some(child) = body.main_child() else {
                continue;
            };
            let da = fa[child.index()].position - fa[body.index()].position;
            let db = fb[child.index()].position - fb[body.index()].position;
            // The trunk folds in joints the character lacks (lower back, neck); it is judged
            // against the source below.
            if !matches!(body, Body::Pelvis | Body::Chest) {
                angles.push(da.angle_between(db).to_degrees());
            }
        }
        root = root.max(p.root_position.distance(q.root_position));
    }
    angles.sort_by(f32::total_cmp);
    let (median, p95) = (angles[angles.len() / 2], angles[angles.len() * 95 / 100]);
    let heading = |c: &Clip| {
        recoil::motion::heading::heading_yaw(c.poses().last().unwrap().rotations[0]).to_degrees()
    };
    eprintln!(
        "bone directions against the standing rig: median {median:.1}°, p95 {p95:.1}°; root {root:.3} m; heading {:.1}° vs {:.1}°",
        heading(&clip),
        heading(&reference)
    );
    assert!(median < 0.5 && p95 < 2.0, "median {median}°, p95 {p95}°");
    // The pelvis and chest fold in joints the character lacks (CMU's lower back and neck): a
    // standing rest takes their rest rotation as the bend to keep, a rest that is no standing
    // pose cannot, and the motion's first frame is taken instead. Against the source itself,
    // bone by bone, it is as faithful as the standing rig's import.
    let check = |bvh: &Bvh, clip: &Clip| {
        recoil::motion::retarget::check_retarget(bvh, &map, c, &options, clip).unwrap()
    };
    let (ours, theirs) = (check(&x_rig, &clip), check(&walk, &reference));
    for (a, b) in ours.bones.iter().zip(&theirs.bones) {
        assert!(
            a.median_deg < b.median_deg + 3.0 && a.max_deg < b.max_deg + 6.0,
            "{}: {a:?} against the standing rig's {b:?}",
            a.bone
        );
    }
    assert!((heading(&clip) - heading(&reference)).abs() < 10.0);
    assert!(root < 0.08, "root {root} m");

    // A map can say the axes outright.
    let mut told = map.clone();
    told.up = Some("+y".into());
    told.forward = Some("+z".into());
    assert_eq!(
        source_axes(&x_rig, &told, None).unwrap().from,
        AxesFrom::Map
    );
    for bad in [
        "up = \"sideways\"\n[joints]\nroot = \"Hips\"",
        "up = \"+y\"\nforward = \"-y\"\n[joints]\nroot = \"Hips\"",
        "forward = \"+z\"\n[joints]\nroot = \"Hips\"",
    ] {
        assert!(
            matches!(
                JointMap::from_toml(bad, "bad.toml"),
                Err(RetargetError::BadAxis { .. })
            ),
            "{bad}"
        );
    }
}

/// A small T-pose rig with CMU names, two frames (the second bends the elbows and nods the
/// head); with `side_branches`, a jaw is the head's first child and a thumb the hands' (where
/// a first-child tip search would point the head and forearms).
fn small_rig(side_branches: bool) -> Bvh {
    fn joint(name: &str, offset: [f32; 3], children: &[String]) -> String {
        let body = if children.is_empty() {
            "End Site\n{\nOFFSET 0 1 0\n}\n".to_string()
        } else {
            children.concat()
        };
        format!(
            "JOINT {name}\n{{\nOFFSET {} {} {}\nCHANNELS 3 Zrotation Xrotation Yrotation\n{body}}}\n",
            offset[0], offset[1], offset[2]
        )
    }
    let end = |offset: [f32; 3]| {
        format!(
            "End Site\n{{\nOFFSET {} {} {}\n}}\n",
            offset[0], offset[1], offset[2]
        )
    };
    let with_end = |name: &str, offset: [f32; 3], tip: [f32; 3]| {
        format!(
            "JOINT {name}\n{{\nOFFSET {} {} {}\nCHANNELS 3 Zrotation Xrotation Yrotation\n{}}}\n",
            offset[0],
            offset[1],
            offset[2],
            end(tip)
        )
    };
    let hand = |side: &str, sign: f32| {
        let mut children = Vec::new();
        if side_branches {
            children.push(with_end(
                &format!("{side}HandThumb1"),
                [2.0 * sign, 0.0, 4.0],
                [2.0 * sign, 0.0, 3.0],
            ));
        }
        children.push(with_end(
            &format!("{side}HandIndex1"),
            [8.0 * sign, 0.0, 0.0],
            [4.0 * sign, 0.0, 0.0],
        ));
        joint(&format!("{side}Hand"), [25.0 * sign, 0.0, 0.0], &children)
    };
    let arm = |side: &str, sign: f32| {
        joint(
            &format!("{side}Arm"),
            [15.0 * sign, 15.0, 0.0],
            &[joint(
                &format!("{side}ForeArm"),
                [25.0 * sign, 0.0, 0.0],
                &[hand(side, sign)],
            )],
        )
    };
    let leg = |side: &str, sign: f32| {
        joint(
            &format!("{side}UpLeg"),
            [10.0 * sign, -5.0, 0.0],
            &[joint(
                &format!("{side}Leg"),
                [0.0, -45.0, 0.0],
                &[with_end(
                    &format!("{side}Foot"),
                    [0.0, -45.0, 0.0],
                    [0.0, -5.0, 15.0],
                )],
            )],
        )
    };
    let mut head_children = Vec::new();
    if side_branches {
        head_children.push(with_end("Jaw", [0.0, -3.0, 6.0], [0.0, -2.0, 4.0]));
    }
    head_children.push(with_end("HeadTop", [0.0, 12.0, 0.0], [0.0, 1.0, 0.0]));
    let neck = joint(
        "Neck1",
        [0.0, 20.0, 0.0],
        &[joint("Head", [0.0, 10.0, 0.0], &head_children)],
    );
    let spine = joint(
        "Spine",
        [0.0, 10.0, 0.0],
        &[joint(
            "Spine1",
            [0.0, 20.0, 0.0],
            &[neck, arm("Left", 1.0), arm("Right", -1.0)],
        )],
    );
    let text = format!(
        "HIERARCHY\nROOT Hips\n{{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n{}{}{}}}\nMOTION\nFrames: 2\nFrame Time: 0.0333333\n",
        leg("Left", 1.0),
        leg("Right", -1.0),
        spine
    );
    let channels = 6 + 3 * text.matches("CHANNELS 3").count();
    let text =
        format!("{text}{}\n", vec!["0"; channels].join(" ")).replace("Frames: 2", "Frames: 1");
    let bvh = Bvh::parse(text.as_bytes(), "small.bvh").unwrap();
    // Frame 0 the rest; frame 1 bends the elbows 60° and nods the head 20°.
    let mut values = Vec::new();
    for frame in 0..2 {
        for j in &bvh.joints {
            if j.channels.is_empty() {
                continue;
            }
            for c in &j.channels {
                let bend = frame == 1 && c == &Channel::Zrotation && j.name.ends_with("ForeArm");
                let nod = frame == 1 && c == &Channel::Xrotation && j.name == "Head";
                values.push(match c {
                    Channel::Yposition => 95.0,
                    _ if bend => 60.0,
                    _ if nod => 20.0,
                    _ => 0.0,
                });
            }
        }
    }
    Bvh::new(bvh.joints.clone(), 1.0 / 30.0, values).unwrap()
}

#[test]
fn tips_follow_anatomy_past_thumbs_and_jaws_or_the_maps_tips_table() {
    let c = &library().character;
    let options = RetargetOptions::default();
    let map = JointMap::cmu();
    let plain = retarget(&small_rig(false), &map, c, &options, "plain").unwrap();
    let branched = retarget(&small_rig(true), &map, c, &options, "branched").unwrap();
    // A thumb or a jaw first in the file changes nothing.
    assert_same_clip(&plain, &branched, 1e-4, 1e-5);
    // A forearm points at its wrist: in the T-pose, the character's forearm lies along its
    // rest, so frame 0 leaves it unturned.
    let p = plain.poses()[0];
    for body in [Body::ForearmL, Body::ForearmR] {
        assert!(
            recoil::motion::pose::rotation_angle_between(p.rotations[body.index()], Quat::IDENTITY)
                < 0.05,
            "{}",
            body.name()
        );
    }
    // The map's tips table points a body at the joint it names.
    let mut to_jaw = map.clone();
    to_jaw.tips.insert("head".into(), "Jaw".into());
    let jawed = retarget(&small_rig(true), &to_jaw, c, &options, "jawed").unwrap();
    let turned = recoil::motion::pose::rotation_angle_between(
        jawed.poses()[0].rotations[Body::Head.index()],
        branched.poses()[0].rotations[Body::Head.index()],
    );
    assert!(turned > 0.3, "the head follows the jaw: {turned} rad");
    let mut bad = map.clone();
    bad.tips.insert("head".into(), "Snout".into());
    assert!(matches!(
        retarget(&small_rig(true), &bad, c, &options, "bad"),
        Err(RetargetError::MissingSourceJoint { .. })
    ));
    assert!(matches!(
        JointMap::from_toml(
            "[joints]\nroot = \"Hips\"\n[tips]\nsnout = \"Jaw\"",
            "t.toml"
        ),
        Err(RetargetError::UnknownCharacterJoint { .. })
    ));
}

#[test]
fn every_built_in_map_is_detected_on_its_rig_and_reads_it_as_the_cmu_map_reads_cmu() {
    use recoil::motion::retarget::{BUILTIN_MAPS, MapChoice, detect_map};
    let c = &library().character;
    let cmu = JointMap::cmu();
    let reference = import(
        &asset_bvh("cmu/35_04_walk_30fps.bvh"),
        Some(&cmu),
        c,
        &RetargetOptions::default(),
        "cmu",
    )
    .unwrap();
    for builtin in BUILTIN_MAPS
        .iter()
        .filter(|m| m.name != "cmu" && m.name != "deepmimic")
    {
        let map = JointMap::from_toml(builtin.toml, builtin.name).unwrap();
        // The CMU walk with its mapped joints named as this rig names them, the others renamed
        // out of the way.
        let rename: std::collections::HashMap<String, String> = cmu
            .joints
            .iter()
            .filter_map(|(k, v)| map.joints.get(k).map(|ours| (v.clone(), ours.clone())))
            .collect();
        let rig = renamed_walk(|n| rename.get(n).cloned().unwrap_or_else(|| format!("x_{n}")));
        match detect_map(&rig) {
            Ok(MapChoice::Builtin { name, .. }) => assert_eq!(name, builtin.name),
            other => panic!("{}: {other:?}", builtin.name),
        }
        let clip = import(&rig, None, c, &RetargetOptions::default(), builtin.name).unwrap();
        for (a, b) in clip.poses().iter().zip(reference.poses()) {
            let (fa, fb) = (forward_kinematics(c, a), forward_kinematics(c, b));
            for body in Body::ALL {
                // A map that leaves a joint out (Kinect's waist) folds it into its neighbours.
                if !map.joints.contains_key(body.joint_name()) {
                    continue;
                }
                let i = body.index();
                assert!(
                    fa[i].rotation.angle_between(fb[i].rotation) < 2e-3,
                    "{}: {body:?}",
                    builtin.name
                );
            }
        }
    }
}

/// `bvh` with its frames' channels rewritten: `channels(joint, frame)` gives each joint's local
/// (rotation, translation-minus-offset), encoded in the joints' own channel orders.
fn encode(
    joints: Vec<recoil::motion::bvh::BvhJoint>,
    frames: usize,
    frame_time: f64,
    local: impl Fn(usize, usize) -> (Quat, Vec3),
) -> Bvh {
    let mut values = Vec::new();
    for f in 0..frames {
        for (i, j) in joints.iter().enumerate() {
            if j.channels.is_empty() {
                continue;
            }
            let (q, t) = local(i, f);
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
    Bvh::new(joints, frame_time, values).unwrap()
}

#[test]
fn a_root_pivot_on_the_floor_and_a_rotation_only_root_import() {
    use recoil::motion::bvh::BvhJoint;
    let c = &library().character;
    let walk = asset_bvh("cmu/35_04_walk_30fps.bvh");
    let options = RetargetOptions::default();
    let reference = retarget(&walk, &JointMap::cmu(), c, &options, "walk").unwrap();

    // A pivot root on the floor under the hips carries the travel; the hips (a 6-channel
    // joint below it) carry the height and the turn. The map's root is still the hips.
    let mut joints = vec![BvhJoint {
        name: "Reference".into(),
        parent: None,
        offset: Vec3::ZERO,
        channels: vec![
            Channel::Xposition,
            Channel::Yposition,
            Channel::Zposition,
            Channel::Zrotation,
            Channel::Xrotation,
            Channel::Yrotation,
        ],
        first_channel: 0,
        end_site: false,
        line: 0,
    }];
    for j in &walk.joints {
        let mut j = j.clone();
        j.parent = Some(j.parent.map_or(0, |p| p + 1));
        joints.push(j);
    }
    let pivot = encode(joints, walk.frame_count(), walk.frame_time, |i, f| {
        let hips = walk.local_translation(0, f);
        match i {
            0 => (Quat::IDENTITY, Vec3::new(hips.x, 0.0, hips.z)),
            1 => (
                walk.local_rotation(0, f),
                Vec3::new(0.0, hips.y, 0.0) - walk.joints[0].offset,
            ),
            _ => (
                walk.local_rotation(i - 1, f),
                walk.local_translation(i - 1, f) - walk.joints[i - 1].offset,
            ),
        }
    });
    let clip = retarget(&pivot, &JointMap::cmu(), c, &options, "pivot").unwrap();
    assert_same_clip(&clip, &reference, 1e-3, 1e-3);

    // A root with rotation channels only: the walk in place, its turn and pose kept.
    let mut joints = walk.joints.clone();
    joints[0].channels.retain(|c| c.is_rotation());
    let in_place = encode(joints, walk.frame_count(), walk.frame_time, |i, f| {
        (
            walk.local_rotation(i, f),
            walk.local_translation(i, f) - walk.joints[i].offset,
        )
    });
    let clip = retarget(&in_place, &JointMap::cmu(), c, &options, "in place").unwrap();
    assert_eq!(clip.frame_count(), reference.frame_count());
    let travel = clip.poses().last().unwrap().root_position - clip.poses()[0].root_position;
    assert!(
        travel.length() < 1e-4,
        "no translation, no travel: {travel}"
    );
    for (a, b) in clip.poses().iter().zip(reference.poses()) {
        assert!(a.max_rotation_difference(b) < 1e-3);
    }
    assert!(ground_height(&clip, c).abs() < 1e-5, "on the ground");
}
