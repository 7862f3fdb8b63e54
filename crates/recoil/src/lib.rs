//! # recoil — physically based hit reactions for game characters
//!
//! An implementation of Zordan et al., "Interactive Dynamic Response for Games" (2007): the
//! [character] model, [motion] data (poses, clips, forward kinematics, mirroring, BVH
//! import/export and retargeting), the shipped reaction [library], the [physics] (ragdoll, PD
//! servos, impacts), the [response] (features, classifier, time alignment, lookahead, blend),
//! the [runtime] a game calls every frame (a stage of actors, their reactions, recovery),
//! offline [training] (scenarios played on the runtime, scenario distributions, labelled
//! datasets, evaluation, the crowd benchmark), and pictures ([render]ed filmstrips, [plots]).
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
//! ## A hit reaction, in a game loop
//! ```
//! use std::sync::Arc;
//! use recoil::Library;
//! use recoil::physics::Ball;
//! use recoil::runtime::{ActorSpec, EventKind, Reactor, Stage};
//!
//! // Once: the library's clips are precomputed, the shipped SVM loaded.
//! let reactor = Arc::new(Reactor::with_default_model(Library::embedded()?)?);
//! // A stage: one physics world; a walking character on it.
//! let mut stage = Stage::new(reactor);
//! let walker = stage.add_actor(&ActorSpec::default())?;
//! // A 5 kg ball at 8 m/s thrown at its chest; then the game's frames.
//! stage.throw_at(walker, &Ball::default())?;
//! let mut decided = false;
//! for _ in 0..90 {
//!     stage.step(1.0 / 60.0)?;
//!     decided |= stage.events().iter().any(|e| matches!(e.kind, EventKind::Decided { .. }));
//!     let _pose = stage.actor(walker)?.pose(); // what the renderer draws
//! }
//! assert!(decided);
//! # Ok::<(), recoil::Error>(())
//! ```
//! The program to copy is `examples/game_loop.rs` (`cargo run --release --example game_loop`).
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
#[cfg(feature = "pictures")]
pub mod plots;
#[cfg(feature = "pictures")]
pub mod render;
pub mod response;
pub mod runtime;
pub mod training;

pub use character::{BODY_COUNT, Body, Character};
pub use error::Error;
pub use library::Library;
pub use motion::{Clip, Pose};
