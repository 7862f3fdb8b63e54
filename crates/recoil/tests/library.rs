//! The shipped reaction library.

use recoil::library::{BaseKind, LibraryError, Strategy};
use recoil::motion::forward_kinematics;
use recoil::{Body, Library};
use std::path::Path;

#[test]
fn embedded_library_has_every_entry_in_both_mirrors() {
    let lib = Library::embedded().unwrap();
    assert!(lib.entries.len() >= 16, "{} entries", lib.entries.len());
    for e in lib.entries.iter().filter(|e| !e.mirrored) {
        let m = lib.entry(&e.name, true).expect("mirror");
        assert_eq!(
            (m.strategy, m.clip.frame_count()),
            (e.strategy, e.clip.frame_count())
        );
        assert!(
            e.clip.duration() >= 1.0,
            "{} is long enough to react with",
            e.name
        );
    }
    for s in Strategy::ALL {
        assert!(lib.entries.iter().any(|e| e.strategy == s), "{}", s.name());
    }
    assert!(lib.base(BaseKind::Walk).is_some() && lib.base(BaseKind::Idle).is_some());
    assert_eq!(lib.opponent_motions.len(), 1);
}

#[test]
fn the_embedded_library_equals_the_assets_folder() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets");
    assert_eq!(
        Library::from_dir(&dir).unwrap(),
        Library::embedded().unwrap()
    );
    // Every file the manifest names is embedded (from_dir would have read an unembedded one).
    let manifest = std::fs::read_to_string(dir.join("library.toml")).unwrap();
    for line in manifest
        .lines()
        .filter(|l| l.starts_with("file") || l.starts_with("source") || l.starts_with("map"))
    {
        let path = line.split('"').nth(1).unwrap();
        assert!(
            recoil::library::embedded_file(path).is_some(),
            "{path} not embedded"
        );
    }
}

#[test]
fn clips_stand_on_the_ground_and_move_like_their_strategy() {
    let lib = Library::embedded().unwrap();
    let c = &lib.character;
    for e in lib.entries.iter().filter(|e| !e.mirrored) {
        let first = &e.clip.poses()[0];
        let last = e.clip.poses().last().unwrap();
        let height = |p: &recoil::Pose| forward_kinematics(c, p)[Body::Head.index()].position.y;
        // Cleaned at load (`motion::clean`): the body touches the floor (its lowest shape, over
        // the frames' median, within 2.5 cm of it: no hovering) and no shape sinks under it.
        let mut lows: Vec<f32> = e.clip.poses().iter().map(|p| c.lowest_point(p)).collect();
        lows.sort_by(f32::total_cmp);
        let (lowest, median) = (lows[0], lows[lows.len() / 2]);
        assert!(lowest > -0.01, "{} sinks {lowest} m", e.name);
        assert!(median < 0.025, "{} hovers {median} m", e.name);
        let heading =
            recoil::motion::HeadingFrame::from_root(first.root_position, first.rotations[0]);
        let travel = heading.to_local_vector(e.clip.root_travel());
        match e.strategy {
            Strategy::FallBack | Strategy::FallForward => {
                assert!(height(last) < 0.6, "{} ends on the ground", e.name)
            }
            _ => assert!(
                height(last) > 1.3,
                "{} ends standing (head at {})",
                e.name,
                height(last)
            ),
        }
        match e.strategy {
            Strategy::StepForward | Strategy::StepsForward | Strategy::ForwardRoll => {
                assert!(travel.z > 0.3, "{} goes forward: {travel}", e.name)
            }
            Strategy::StepBack | Strategy::StepsBack => {
                assert!(travel.z < -0.3, "{} goes back: {travel}", e.name)
            }
            Strategy::SideStep => {
                assert!(travel.x.abs() > 0.5, "{} goes sideways: {travel}", e.name)
            }
            _ => {}
        }
    }
}

#[test]
fn unknown_clip_names_list_the_available_ones() {
    let lib = Library::embedded().unwrap();
    let e = lib.clip("moonwalk", false).unwrap_err();
    assert!(matches!(e, LibraryError::UnknownClip { .. }));
    assert!(
        e.to_string().contains("step_forward") && e.to_string().contains("walk"),
        "{e}"
    );
    assert!(lib.clip("walk", true).is_ok());
}

#[test]
fn broken_library_folders_are_clear_errors() {
    let dir = std::env::temp_dir().join(format!("recoil-broken-lib-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let e = Library::from_dir(&dir).unwrap_err();
    assert!(matches!(e, LibraryError::Read { .. }), "{e}");
    std::fs::write(dir.join("library.toml"), "[character\n").unwrap();
    assert!(matches!(
        Library::from_dir(&dir).unwrap_err(),
        LibraryError::Manifest { .. }
    ));
    std::fs::write(dir.join("library.toml"), "[character]\nsource = \"none.bvh\"\nheight_m = 1.75\n[[entry]]\nname = \"a\"\nstrategy = \"step_forward\"\nfile = \"none.bvh\"\nspan_s = [0.0, 1.0]\n").unwrap();
    let e = Library::from_dir(&dir).unwrap_err();
    assert!(e.to_string().contains("none.bvh"), "{e}");
    std::fs::write(
        dir.join("library.toml"),
        "[character]\nsource = \"x.bvh\"\nheight_m = 1.75\n",
    )
    .unwrap();
    assert_eq!(
        Library::from_dir(&dir).unwrap_err(),
        LibraryError::NoEntries
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn library_motion_stays_within_the_joint_limits() {
    let lib = Library::embedded().unwrap();
    let c = &lib.character;
    let clips: Vec<&recoil::Clip> = lib
        .entries
        .iter()
        .map(|e| &e.clip)
        .chain(lib.base_motions.iter().map(|m| &m.clip))
        .collect();
    for b in Body::ALL.iter().skip(1) {
        let (mut inside, mut total) = (0usize, 0usize);
        for clip in &clips {
            for p in clip.poses() {
                total += 1;
                inside += usize::from(c.limits[b.index()].contains(p.rotations[b.index()]));
            }
        }
        assert!(
            inside as f32 >= 0.99 * total as f32,
            "{}: {inside}/{total} frames within limits",
            b.joint_name()
        );
    }
}

#[test]
fn feet_on_the_ground_are_flat_not_rolled() {
    let lib = Library::embedded().unwrap();
    let c = &lib.character;
    // A walk stands on flat feet (the rest-correction bug this guards against rolled every
    // stance by 20°); a boxing guard rocks onto the balls and edges of the feet (up to 30°).
    for (kind, max_roll) in [(BaseKind::Walk, 18.0f32), (BaseKind::Idle, 35.0)] {
        let m = lib.base(kind).unwrap();
        let (mut contacts, mut worst) = (0, 0.0f32);
        for p in m.clip.poses() {
            let t = forward_kinematics(c, p);
            for foot in [Body::FootL, Body::FootR] {
                let ft = t[foot.index()];
                if c.shapes[foot.index()].lowest_point(ft.position, ft.rotation) < 0.03 {
                    contacts += 1;
                    // How far the foot's left-right axis tips out of level.
                    worst = worst.max((ft.rotation * glam::Vec3::X).y.asin().to_degrees().abs());
                }
            }
        }
        assert!(
            worst < max_roll,
            "{}: a foot on the ground rolled {worst:.1}°",
            m.name
        );
        assert!(
            contacts > m.clip.frame_count() / 2,
            "{}: feet touch the ground",
            m.name
        );
    }
}
