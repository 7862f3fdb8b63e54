//! # recoil — physically based hit reactions for game characters
//!
//! An implementation of Zordan et al., "Interactive Dynamic Response for Games" (2007): the
//! [character] model, [motion] data (poses, clips, forward kinematics, mirroring, BVH
//! import/export and retargeting), the shipped reaction [library], the [physics] (ragdoll, PD
//! servos, impacts), the [response] (features, classifier, time alignment, lookahead, blend:
//! the [`response::Responder`] a game calls), offline [training] (scenario distributions,
//! labelled datasets, evaluation), and pictures ([render]ed filmstrips, [plots]).
//!
//! ## Example
//! ```
//! use recoil::{Body, Library};
//! use recoil::motion::forward_kinematics;
//!
//! let library = Library::embedded()?;
//! let walk = library.clip("walk", false)?;
//! // The pose 0.5 s into the walk, and where the head is (metres, Y up).
//! let pose = walk.sample(0.5);
//! let bodies = forward_kinematics(&library.character, &pose);
//! assert!(bodies[Body::Head.index()].position.y > 1.3);
//! // Every reaction exists in both mirrors.
//! assert!(library.entry("step_forward", true).is_some());
//! # Ok::<(), recoil::Error>(())
//! ```
//!
//! ## A hit reaction
//! ```
//! use recoil::Library;
//! use recoil::library::BaseKind;
//! use recoil::physics::{Ball, Impact};
//! use recoil::physics::simulate::Scenario;
//! use recoil::response::classify::{ClassifierSelector, default_model};
//! use recoil::response::{Responder, ResponderConfig};
//!
//! // Once: the library's clips are precomputed, the shipped SVM loaded.
//! let responder = Responder::new(Library::embedded()?, ResponderConfig::default())?;
//! let model = default_model()?;
//! let selector = ClassifierSelector { classifier: &model, top_k: 1 };
//! // Per hit: a 5 kg ball at 8 m/s thrown at the walking character's chest.
//! let scenario = Scenario { base: BaseKind::Walk, phase: 0.3, impact: Impact::Ball(Ball::default()) };
//! let response = responder.respond(&scenario, &selector)?;
//! let reaction = response.reaction.expect("the default ball hits");
//! // The motion from contact on (simulation, blend, clip) at the clip rate, and the choice.
//! assert!(response.motion.frame_count() > 30);
//! println!("{} (mirrored: {}) at fs {}, fm {}", reaction.name, reaction.mirrored, reaction.fs, reaction.fm);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## Conventions
//! Every module follows these and links here instead of restating them.
//! - **Units**: metres, seconds, kilograms, radians (BVH files store degrees; only the BVH
//!   module converts).
//! - **Frame**: right-handed, **Y up**, the ground is the plane y = 0. The character's rest pose
//!   faces **+Z** with its left side toward **+X** (arms out along ±X: a T-pose).
//! - **Heading frame** at a time t: origin at the pelvis projected on the ground, +Z along the
//!   pelvis' forward direction projected on the ground ([`motion::HeadingFrame`]).
//! - **Rotations** are unit quaternions ([`glam::Quat`], f32). A body's *local* rotation is
//!   relative to its parent body; the pelvis' is relative to the world. Every body frame is
//!   aligned with the world axes in the rest pose, with its origin at the body's parent joint.
//! - **Euler angles in files** follow the BVH convention: channels listed `Z X Y` mean the
//!   rotation Rz·Rx·Ry (= `Quat::from_euler(EulerRot::ZXY, z, x, y)`).
//! - **Time**: clips carry their own fps (30 for the shipped CMU clips).

pub mod character;
pub mod error;
pub mod hash;
pub mod library;
pub mod motion;
pub mod physics;
pub mod plots;
pub mod render;
pub mod response;
pub mod runtime;
pub mod training;

pub use character::{BODY_COUNT, Body, Character};
pub use error::Error;
pub use library::Library;
pub use motion::{Clip, Pose};
