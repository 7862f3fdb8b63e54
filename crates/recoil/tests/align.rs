//! Time alignment: the window error, exhaustive and optimised searches, BFGS.

use glam::{Quat, Vec3};
use recoil::Library;
use recoil::motion::Pose;
use recoil::response::align::{
    AlignError, MotionFeatures, SearchConfig, WindowConfig, exhaustive, optimised,
    sampled_window_error, window_error,
};
use recoil::response::bfgs::{BfgsConfig, Differences, minimize};
use std::sync::OnceLock;

fn library() -> &'static Library {
    static LIBRARY: OnceLock<Library> = OnceLock::new();
    LIBRARY.get_or_init(|| Library::embedded().expect("embedded library loads"))
}

/// Both gradient rules find Rosenbrock's minimum; forward differences spend fewer evaluations.
#[test]
fn bfgs_solves_rosenbrock() {
    let rosenbrock = |x: &[f64; 2]| (1.0 - x[0]).powi(2) + 100.0 * (x[1] - x[0] * x[0]).powi(2);
    let mut evaluations = Vec::new();
    for differences in [Differences::Central, Differences::Forward] {
        let config = BfgsConfig {
            max_iterations: 500,
            gradient_step: 1e-6,
            differences,
            ..BfgsConfig::default()
        };
        let r = minimize(rosenbrock, [-1.2, 1.0], [-5.0, -5.0], [5.0, 5.0], &config);
        assert!(
            (r.x[0] - 1.0).abs() < 1e-3 && (r.x[1] - 1.0).abs() < 1e-3,
            "{differences:?}: {r:?}"
        );
        assert!(r.evaluations < 2000, "{} evaluations", r.evaluations);
        evaluations.push(r.evaluations);
    }
    assert!(evaluations[1] < evaluations[0], "{evaluations:?}");
}

/// The minimum on the box's corner, from inside and with a forward step out of the box.
#[test]
fn bfgs_respects_bounds() {
    let bowl = |x: &[f64; 2]| (x[0] - 3.0).powi(2) + (x[1] + 1.0).powi(2);
    for differences in [Differences::Central, Differences::Forward] {
        let config = BfgsConfig {
            differences,
            ..BfgsConfig::default()
        };
        for start in [[0.0, 0.0], [2.0, 2.0]] {
            let r = minimize(bowl, start, [-1.0, 0.0], [2.0, 2.0], &config);
            assert!(
                (r.x[0] - 2.0).abs() < 1e-6 && r.x[1].abs() < 1e-6,
                "{differences:?} from {start:?}: {r:?}"
            );
        }
    }
}

/// `poses` turned by `yaw` about +Y through the origin and shifted by `shift` on the ground.
fn moved(poses: &[Pose], yaw: f32, shift: Vec3) -> Vec<Pose> {
    let turn = Quat::from_rotation_y(yaw);
    poses
        .iter()
        .map(|p| {
            let mut q = *p;
            q.root_position = turn * p.root_position + shift;
            q.rotations[0] = turn * p.rotations[0];
            q
        })
        .collect()
}

fn features(name: &str, poses: &[Pose]) -> MotionFeatures {
    MotionFeatures::new(name, &library().character, poses, 30.0).unwrap()
}

#[test]
fn window_error_ignores_the_global_yaw_and_ground_position_of_the_track() {
    let lib = library();
    let walk = lib.clip("walk", false).unwrap();
    let step = lib.clip("step_back", false).unwrap();
    let config = WindowConfig::default();
    let m = features("step_back", step.poses());
    let s = features("walk", walk.poses());
    let t = features(
        "turned walk",
        &moved(walk.poses(), 2.1, Vec3::new(4.0, 0.0, -7.0)),
    );
    for (fs, fm) in [(0.0, 0.0), (12.0, 20.0), (30.5, 7.25)] {
        let a = window_error(&s, &m, fs, fm, &config);
        let b = window_error(&t, &m, fs, fm, &config);
        assert!((a - b).abs() < 1e-3 * a.max(1.0), "{a} vs {b}");
        assert!(a > 0.05, "different motions differ: {a}");
        // The grid's sampled D: the whole window at stride 1, an estimate near D at 2.
        assert_eq!(sampled_window_error(&s, &m, fs, fm, &config, 1), a);
        let half = sampled_window_error(&s, &m, fs, fm, &config, 2);
        assert!((half - a).abs() < 0.25 * a, "{half} vs {a}");
    }
}

/// A track that is `clip` from frame `from` on, turned and shifted.
fn planted(clip: &recoil::Clip, from: usize, frames: usize) -> Vec<Pose> {
    moved(
        &clip.poses()[from..from + frames],
        -0.9,
        Vec3::new(-2.5, 0.0, 3.0),
    )
}

#[test]
fn exhaustive_search_finds_a_planted_optimum() {
    let lib = library();
    let target = lib.entry("fall_back", true).unwrap();
    let track = features("track", &planted(&target.clip, 17, 40));
    let clips: Vec<MotionFeatures> = lib
        .entries
        .iter()
        .map(|e| features(&e.name, e.clip.poses()))
        .collect();
    let config = WindowConfig::default();
    let best = exhaustive(&track, &clips, 0..=20, &config).unwrap();
    let winner = best
        .iter()
        .min_by(|a, b| a.error.total_cmp(&b.error))
        .unwrap();
    let entry = &lib.entries[winner.clip];
    assert_eq!((entry.name.as_str(), entry.mirrored), ("fall_back", true));
    assert!(winner.error < 1e-3, "error {}", winner.error);
    assert_eq!(
        winner.fm - winner.fs,
        17.0,
        "delay recovered: fs {} fm {}",
        winner.fs,
        winner.fm
    );
}

#[test]
fn optimised_search_matches_exhaustive_on_clean_cases() {
    let lib = library();
    let config = WindowConfig::default();
    for (name, mirrored, from) in [
        ("step_forward", false, 15),
        ("steps_back", true, 41),
        ("dive_roll", false, 9),
    ] {
        let clip = &lib.entry(name, mirrored).unwrap().clip;
        let track = features("track", &planted(clip, from, 36));
        let m = features(name, clip.poses());
        let ex = exhaustive(&track, std::slice::from_ref(&m), 0..=20, &config).unwrap()[0];
        let op = optimised(&track, &m, 0, 0..=20, &config, &SearchConfig::default()).unwrap();
        assert!(
            op.error <= ex.error + 1e-3,
            "{name}: optimised {op:?} exhaustive {ex:?}"
        );
        assert!((op.fm - op.fs - from as f32).abs() < 0.5, "{name}: {op:?}");
    }
}

#[test]
fn bad_alignment_input_is_a_typed_error() {
    let lib = library();
    let walk = lib.clip("walk", false).unwrap();
    let config = WindowConfig::default();
    let short = features("short", &walk.poses()[..5]);
    let m = features("walk", walk.poses());
    assert!(matches!(
        exhaustive(&short, std::slice::from_ref(&m), 0..=10, &config),
        Err(AlignError::TooShort { .. })
    ));
    assert!(matches!(
        exhaustive(&m, &[], 0..=10, &config),
        Err(AlignError::NoClips)
    ));
    let mut bad = walk.poses().to_vec();
    bad[3].root_position.x = f32::NAN;
    assert!(matches!(
        MotionFeatures::new("nan", &lib.character, &bad, 30.0),
        Err(AlignError::NonFinite { frame: 3, .. })
    ));
    let odd = WindowConfig {
        frame_weights: vec![1.0; 3],
        ..WindowConfig::default()
    };
    assert!(matches!(
        optimised(&m, &m, 0, 0..=5, &odd, &SearchConfig::default()),
        Err(AlignError::BadWindow(_))
    ));
}
