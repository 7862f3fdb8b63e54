//! The Responder end to end: selection, alignment, lookahead, blend.

use recoil::Library;
use recoil::library::BaseKind;
use recoil::physics::Ball;
use recoil::physics::simulate::{Impact, Scenario};
use recoil::response::AllEntries;
use recoil::response::blend::ease_in_out;
use recoil::runtime::ReactorConfig;
use recoil::training::respond::Responder;

fn max_step(poses: &[recoil::Pose]) -> f32 {
    poses
        .windows(2)
        .map(|w| w[0].max_rotation_difference(&w[1]))
        .fold(0.0, f32::max)
}

#[test]
fn ease_in_out_runs_from_zero_to_one_smoothly() {
    assert_eq!(ease_in_out(0.0), 0.0);
    assert!((ease_in_out(1.0) - 1.0).abs() < 1e-6);
    assert!((ease_in_out(0.5) - 0.5).abs() < 1e-6);
    assert_eq!(ease_in_out(-3.0), 0.0);
    assert_eq!(ease_in_out(f32::NAN), 0.0);
    let steps: Vec<f32> = (0..=100).map(|i| ease_in_out(i as f32 / 100.0)).collect();
    assert!(steps.windows(2).all(|w| w[1] >= w[0]));
    // Zero slope at both ends: the first and last steps are the smallest.
    assert!(steps[1] - steps[0] < 1e-3 && steps[100] - steps[99] < 1e-3);
}

#[test]
fn responses_are_continuous_through_the_blend() {
    let responder = Responder::new(
        Library::embedded().unwrap(),
        Box::new(AllEntries),
        ReactorConfig::default(),
    )
    .unwrap();
    for (base, phase, ball) in [
        (BaseKind::Walk, 0.3, Ball::default()),
        (
            BaseKind::Idle,
            0.2,
            Ball {
                launch_azimuth: 180.0,
                speed: 9.0,
                ..Ball::default()
            },
        ),
        (
            BaseKind::Walk,
            0.8,
            Ball {
                launch_azimuth: -90.0,
                target: recoil::Body::Pelvis,
                ..Ball::default()
            },
        ),
    ] {
        let r = responder
            .respond(&Scenario {
                base,
                phase,
                impact: Impact::Ball(ball),
            })
            .unwrap();
        let reaction = r.reaction.as_ref().expect("a reaction");
        let clip = &responder.library().entries[reaction.entry].clip;
        let (a, b) = r.blend_frames;
        let poses = r.motion.poses();
        // No jump at the junctions larger than the clip's own largest frame-to-frame change
        // (or the simulation's, where the hit itself moves fastest).
        let limit = max_step(clip.poses()).max(max_step(&poses[..=a])) + 1e-3;
        for j in [a.saturating_sub(1), a, b, (b + 1).min(poses.len() - 2)] {
            let step = poses[j].max_rotation_difference(&poses[j + 1]);
            assert!(
                step <= limit,
                "{base:?}: jump {step} at frame {j} > {limit}"
            );
        }
        assert!(r.timings.total > 0.0 && r.timings.align > 0.0);
        assert!(reaction.error.is_finite());
    }
}

#[test]
fn a_miss_gets_no_reaction() {
    let responder = Responder::new(
        Library::embedded().unwrap(),
        Box::new(AllEntries),
        ReactorConfig::default(),
    )
    .unwrap();
    let ball = Ball {
        speed: 0.5,
        launch_distance: 20.0,
        launch_azimuth: 180.0,
        ..Ball::default()
    };
    let r = responder
        .respond(&Scenario {
            base: BaseKind::Walk,
            phase: 0.3,
            impact: Impact::Ball(ball),
        })
        .unwrap();
    assert!(r.reaction.is_none() && r.impact.is_none());
    // The walk goes on: the root keeps moving, no freeze and no jump.
    let roots: Vec<_> = r.before.iter().map(|p| p.root_position).collect();
    let steps: Vec<f32> = roots.windows(2).map(|w| w[0].distance(w[1])).collect();
    assert!(steps.iter().all(|d| *d > 0.01 && *d < 0.1), "{steps:?}");
}
