//! The BVH reader on well-formed and malformed input, and lossless export round trips.

use glam::{Quat, Vec3};
use proptest::prelude::*;
use recoil::motion::bvh::{Bvh, BvhErrorKind, write_clip};
use recoil::motion::pose::rotation_angle_between;
use recoil::motion::retarget::{RetargetOptions, import};
use recoil::motion::{Clip, Pose};
use recoil::{BODY_COUNT, Library};
use std::sync::OnceLock;

fn library() -> &'static Library {
    static LIBRARY: OnceLock<Library> = OnceLock::new();
    LIBRARY.get_or_init(|| Library::embedded().expect("embedded library loads"))
}

const SMALL: &str = "HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0 0\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n\tJOINT Leg\n\t{\n\t\tOFFSET 0 -1 0\n\t\tCHANNELS 3 Xrotation Yrotation Zrotation\n\t\tEnd Site\n\t\t{\n\t\t\tOFFSET 0 -1 0\n\t\t}\n\t}\n}\nMOTION\nFrames: 2\nFrame Time: 0.5\n0 1 0 90 0 0 10 20 30\n1 1 0 0 90 0 0 0 0\n";

/// The error of a strict read (what a lenient read forgives is tested on its own).
fn parse_err(text: &str) -> (usize, BvhErrorKind) {
    let e = Bvh::parse_with(text.as_bytes(), "bad.bvh", true).expect_err("must fail");
    let shown = e.to_string();
    assert!(shown.starts_with("bad.bvh"), "{shown}");
    assert!(!shown.contains('\n'), "one line: {shown}");
    (e.line, e.kind)
}

#[test]
fn parses_structure_channels_and_rotation_order() {
    let bvh = Bvh::parse(SMALL.as_bytes(), "small.bvh").unwrap();
    assert_eq!(bvh.joints.len(), 3);
    assert!(bvh.joints[2].end_site);
    assert_eq!(bvh.channel_count(), 9);
    assert_eq!(bvh.frame_count(), 2);
    assert_eq!(bvh.fps(), 2.0);
    // Root rotation Z X Y = (90, 0, 0): Rz(90°).
    let q = bvh.local_rotation(0, 0);
    assert!(rotation_angle_between(q, Quat::from_rotation_z(90f32.to_radians())) < 1e-6);
    // Leg channels X Y Z = (10, 20, 30): Rx·Ry·Rz.
    let expected = Quat::from_rotation_x(10f32.to_radians())
        * Quat::from_rotation_y(20f32.to_radians())
        * Quat::from_rotation_z(30f32.to_radians());
    assert!(rotation_angle_between(bvh.local_rotation(1, 0), expected) < 1e-6);
    assert_eq!(bvh.local_translation(0, 1), Vec3::new(1.0, 1.0, 0.0));
    let (rot, pos) = bvh.world_transforms(0);
    // The leg hangs from the root, turned by Rz(90°): (0, −1, 0) → (1, 0, 0).
    assert!(pos[1].distance(Vec3::new(1.0, 1.0, 0.0)) < 1e-6);
    assert!(rot[1].is_normalized());
}

#[test]
fn accepts_crlf_tabs_and_unnormalised_angles() {
    let crlf = SMALL.replace('\n', "\r\n").replace("0 1 0 90", "0 1 0 810");
    let bvh = Bvh::parse(crlf.as_bytes(), "crlf.bvh").unwrap();
    let q = bvh.local_rotation(0, 0);
    assert!(
        rotation_angle_between(q, Quat::from_rotation_z(90f32.to_radians())) < 1e-5,
        "810° = 90°"
    );
}

#[test]
fn text_round_trip_is_exact() {
    for (path, bytes) in recoil::library::EMBEDDED
        .iter()
        .filter(|(p, _)| p.ends_with(".bvh"))
    {
        let a = Bvh::parse(bytes, path).unwrap();
        let b = Bvh::parse(a.to_text().as_bytes(), path).unwrap();
        assert_eq!(a.values(), b.values(), "{path}");
        assert_eq!(a.joints.len(), b.joints.len());
        for (x, y) in a.joints.iter().zip(&b.joints) {
            assert_eq!(
                (&x.name, x.parent, x.offset, &x.channels),
                (&y.name, y.parent, y.offset, &y.channels)
            );
        }
    }
}

fn assert_clip_round_trip(clip: &Clip) {
    let c = &library().character;
    let text = write_clip(clip, c);
    let bvh = Bvh::parse(text.as_bytes(), "export.bvh").unwrap();
    let back = import(&bvh, None, c, &RetargetOptions::default(), "back").unwrap();
    assert_eq!(back.frame_count(), clip.frame_count());
    assert_eq!(back.fps(), clip.fps());
    for (a, b) in clip.poses().iter().zip(back.poses()) {
        let rot = a.max_rotation_difference(b);
        let pos = a.root_position.distance(b.root_position);
        assert!(
            rot < 1e-4 && pos < 1e-4,
            "{}: {rot} rad, {pos} m",
            clip.name
        );
    }
}

#[test]
fn every_library_clip_exports_and_reimports_losslessly() {
    let lib = library();
    for e in &lib.entries {
        assert_clip_round_trip(&e.clip);
    }
    for m in lib.base_motions.iter().chain(&lib.opponent_motions) {
        assert_clip_round_trip(&m.clip);
    }
}

#[test]
fn export_has_the_documented_skeleton() {
    let lib = library();
    let text = write_clip(&lib.entries[0].clip, &lib.character);
    assert!(text.contains("ROOT pelvis"));
    for b in recoil::Body::ALL.iter().skip(1) {
        assert!(
            text.contains(&format!("JOINT {}\n", b.name())),
            "{}",
            b.name()
        );
    }
    assert_eq!(text.matches("End Site").count(), 5);
}

fn quat_near_gimbal() -> impl Strategy<Value = Quat> {
    prop_oneof![
        (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0)
            .prop_filter("non-degenerate", |(x, y, z, w)| x * x
                + y * y
                + z * z
                + w * w
                > 0.01)
            .prop_map(|(x, y, z, w)| Quat::from_xyzw(x, y, z, w).normalize()),
        // ZXY gimbal lock: X rotation at ±90°.
        (
            -3.1f32..3.1,
            prop_oneof![Just(1.0f32), Just(-1.0f32)],
            -3.1f32..3.1,
            -1e-4f32..1e-4
        )
            .prop_map(|(z, s, y, e)| Quat::from_euler(
                glam::EulerRot::ZXY,
                z,
                s * std::f32::consts::FRAC_PI_2 + e,
                y
            )),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    #[test]
    fn random_poses_round_trip(
        root in (-50.0f32..50.0, -1.0f32..3.0, -50.0f32..50.0),
        qs in proptest::collection::vec(quat_near_gimbal(), BODY_COUNT * 2),
    ) {
        let poses = (0..2).map(|f| Pose {
            root_position: Vec3::new(root.0, root.1, root.2) * (f as f32 + 1.0),
            rotations: std::array::from_fn(|i| qs[f * BODY_COUNT + i]),
        }).collect();
        assert_clip_round_trip(&Clip::new("random", 60.0, poses).unwrap());
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        let _ = Bvh::parse(&bytes, "junk.bvh");
    }

    #[test]
    fn mutated_files_never_panic(cut in 0usize..SMALL.len(), byte in any::<u8>()) {
        let mut bytes = SMALL.as_bytes().to_vec();
        bytes[cut] = byte;
        let _ = Bvh::parse(&bytes, "mutated.bvh");
        let _ = Bvh::parse(&SMALL.as_bytes()[..cut], "truncated.bvh");
    }
}

#[test]
fn empty_and_binary_files() {
    assert_eq!(parse_err("").1, BvhErrorKind::Empty);
    assert_eq!(parse_err(" \r\n\t ").1, BvhErrorKind::Empty);
    let e = Bvh::parse(&[0x89, b'P', b'N', b'G', 0xff, 0xfe, 0, 1], "bin.bvh").unwrap_err();
    assert_eq!(e.kind, BvhErrorKind::NotText);
    assert!(matches!(
        parse_err("\u{0}\u{1}garbage").1,
        BvhErrorKind::Unexpected { .. }
    ));
}

#[test]
fn truncated_files() {
    let motion = SMALL.find("MOTION").unwrap();
    for (cut, _) in SMALL.match_indices('\n').filter(|(i, _)| *i < motion) {
        let (_, kind) = parse_err(&SMALL[..cut]);
        assert!(
            matches!(kind, BvhErrorKind::Truncated(_) | BvhErrorKind::NoMotion),
            "cut {cut}: {kind:?}"
        );
    }
    // Cut inside the motion data: the last line has too few values.
    let cut = SMALL.len() - 6;
    let (line, kind) = parse_err(&SMALL[..cut]);
    assert_eq!(line, 20);
    assert!(
        matches!(
            kind,
            BvhErrorKind::WrongValueCount {
                found: 6,
                expected: 9
            }
        ),
        "{kind:?}"
    );
}

#[test]
fn a_lenient_read_forgives_a_miscounted_header_and_a_torn_last_row() {
    use recoil::motion::bvh::BvhWarningKind;
    let read = |text: &str| Bvh::parse(text.as_bytes(), "lenient.bvh").unwrap();
    // One frame more than declared (the widely used importer test file's off-by-one).
    let b = read(&SMALL.replace("Frames: 2", "Frames: 1"));
    assert_eq!(b.frame_count(), 2);
    assert_eq!(
        b.warnings
            .iter()
            .map(|w| w.kind.clone())
            .collect::<Vec<_>>(),
        vec![BvhWarningKind::FrameCount {
            declared: 1,
            found: 2
        }]
    );
    assert_eq!(b.warnings[0].line, 17);
    // Fewer than declared: the complete rows.
    let b = read(&SMALL.replace("Frames: 2", "Frames: 3"));
    assert_eq!(b.frame_count(), 2);
    // A last row cut short is dropped; the header then matches, so one warning.
    let torn = &SMALL[..SMALL.len() - 6];
    let b = read(&torn.replace("Frames: 2", "Frames: 1"));
    assert_eq!(b.frame_count(), 1);
    assert_eq!(
        b.warnings[0].kind,
        BvhWarningKind::TornLastRow {
            found: 6,
            expected: 9
        }
    );
    assert!(b.warnings[0].to_string().starts_with("lenient.bvh:20: "));
    // The clean file has no warnings and reads the same either way.
    assert!(read(SMALL).warnings.is_empty());
    assert_eq!(
        read(SMALL),
        Bvh::parse_with(SMALL.as_bytes(), "lenient.bvh", true).unwrap()
    );
    // A bad row in the middle is still an error, and so is a file whose only row is torn.
    assert!(Bvh::parse(SMALL.replace("10 20 30\n", "10 20\n").as_bytes(), "x.bvh").is_err());
    let only = SMALL
        .replace("1 1 0 0 90 0 0 0 0\n", "")
        .replace("Frames: 2", "Frames: 1");
    assert!(Bvh::parse(&only.as_bytes()[..only.len() - 6], "x.bvh").is_err());
}

#[test]
fn wrong_value_counts_and_frame_counts() {
    let (line, kind) = parse_err(&SMALL.replace("10 20 30\n", "10 20\n"));
    assert_eq!(
        (line, kind),
        (
            19,
            BvhErrorKind::WrongValueCount {
                found: 8,
                expected: 9
            }
        )
    );
    let (line, kind) = parse_err(&SMALL.replace("10 20 30\n", "10 20 30 40\n"));
    assert_eq!(
        (line, kind),
        (
            19,
            BvhErrorKind::WrongValueCount {
                found: 10,
                expected: 9
            }
        )
    );
    let (line, kind) = parse_err(&SMALL.replace("Frames: 2", "Frames: 3"));
    assert_eq!(
        (line, kind),
        (
            17,
            BvhErrorKind::FrameCountMismatch {
                declared: 3,
                found: 2
            }
        )
    );
    let (line, kind) = parse_err(&SMALL.replace("Frames: 2", "Frames: 1"));
    assert_eq!(
        (line, kind),
        (20, BvhErrorKind::TooManyFrames { declared: 1 })
    );
    // A huge header is not trusted (no allocation by it): it is checked against the data.
    let (_, kind) = parse_err(&SMALL.replace("Frames: 2", "Frames: 18446744073709551615"));
    assert!(matches!(
        kind,
        BvhErrorKind::FrameCountMismatch { found: 2, .. }
    ));
    assert!(matches!(
        parse_err(&SMALL.replace("Frames: 2", "Frames: 0")).1,
        BvhErrorKind::BadFrameCount(_)
    ));
    assert!(matches!(
        parse_err(&SMALL.replace("Frames: 2", "Frames: -4")).1,
        BvhErrorKind::BadFrameCount(_)
    ));
    assert!(matches!(
        parse_err(&SMALL.replace("Frames: 2", "Frames: 1e9")).1,
        BvhErrorKind::BadFrameCount(_)
    ));
}

#[test]
fn bad_values() {
    let (line, kind) = parse_err(&SMALL.replace("10 20 30", "10 nan 30"));
    assert_eq!(line, 19);
    assert!(matches!(kind, BvhErrorKind::NonFinite { .. }));
    assert!(matches!(
        parse_err(&SMALL.replace("10 20 30", "10 inf 30")).1,
        BvhErrorKind::NonFinite { .. }
    ));
    assert!(matches!(
        parse_err(&SMALL.replace("10 20 30", "10 -Infinity 30")).1,
        BvhErrorKind::NonFinite { .. }
    ));
    assert!(matches!(
        parse_err(&SMALL.replace("10 20 30", "10 1e30 30")).1,
        BvhErrorKind::Absurd { .. }
    ));
    assert!(matches!(
        parse_err(&SMALL.replace("10 20 30", "10 2O 30")).1,
        BvhErrorKind::NotANumber { .. }
    ));
    let (line, kind) = parse_err(&SMALL.replace(
        "OFFSET 0 -1 0\n\t\tCHANNELS",
        "OFFSET 0 1e12 0\n\t\tCHANNELS",
    ));
    assert_eq!(line, 8);
    assert!(matches!(kind, BvhErrorKind::Absurd { .. }));
}

#[test]
fn bad_hierarchies() {
    let (line, kind) = parse_err(&SMALL.replace(
        "Xrotation Yrotation Zrotation",
        "Xrotation Wrotation Zrotation",
    ));
    assert_eq!(line, 9);
    assert!(matches!(kind, BvhErrorKind::UnknownChannel(_)));
    assert!(matches!(
        parse_err(&SMALL.replace("CHANNELS 3 X", "CHANNELS 9 X")).1,
        BvhErrorKind::BadChannelCount(_)
    ));
    assert!(matches!(
        parse_err(&SMALL.replace(
            "Xrotation Yrotation Zrotation",
            "Xrotation Xrotation Zrotation"
        ))
        .1,
        BvhErrorKind::DuplicateChannel(_)
    ));
    // Unbalanced braces: one '}' too few, one too many.
    let missing = SMALL.replacen("\t}\n}\nMOTION", "\t}\nMOTION", 1);
    assert_eq!(parse_err(&missing), (15, BvhErrorKind::Unclosed(1)));
    let extra = SMALL.replacen("}\nMOTION", "}\n}\nMOTION", 1);
    assert_eq!(parse_err(&extra), (16, BvhErrorKind::UnbalancedClose));
    assert_eq!(
        parse_err(&SMALL.replace("MOTION", "MOTON")).1,
        BvhErrorKind::Unexpected {
            expected: "MOTION".into(),
            found: "\"MOTON\"".into()
        }
    );
    let no_motion = &SMALL[..SMALL.find("MOTION").unwrap()];
    assert_eq!(parse_err(no_motion).1, BvhErrorKind::NoMotion);
    assert!(matches!(
        parse_err(&SMALL.replace("JOINT Leg", "JOINT Hips")).1,
        BvhErrorKind::DuplicateName(_)
    ));
    assert_eq!(
        parse_err(&format!(
            "{}ROOT X {{ }}",
            &SMALL[..SMALL.find("MOTION").unwrap()]
        ))
        .1,
        BvhErrorKind::SecondRoot
    );
}

#[test]
fn bad_frame_times() {
    for t in ["0", "-0.03", "nan", "inf", "1e9", "abc"] {
        let (line, kind) =
            parse_err(&SMALL.replace("Frame Time: 0.5", &format!("Frame Time: {t}")));
        assert_eq!(line, 18, "{t}");
        assert!(
            matches!(kind, BvhErrorKind::BadFrameTime(_)),
            "{t}: {kind:?}"
        );
    }
}

#[test]
fn deep_nesting_does_not_overflow_the_stack() {
    let mut s = String::from(
        "HIERARCHY\nROOT r {\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n",
    );
    for i in 0..2000 {
        s.push_str(&format!("JOINT j{i} {{\nOFFSET 0 1 0\n"));
    }
    let (_, kind) = parse_err(&s);
    assert!(matches!(kind, BvhErrorKind::Truncated(_)));
    for _ in 0..2000 {
        s.push_str("}\n");
    }
    s.push_str("}\nMOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0\n");
    let bvh = Bvh::parse(s.as_bytes(), "deep.bvh").unwrap();
    assert_eq!(bvh.joints.len(), 2001);
    assert!(!bvh.to_text().is_empty());
}
