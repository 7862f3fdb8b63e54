//! The runtime: what a game calls once per frame (DESIGN "The runtime"). Online code only.
//!
//! - A [`Reactor`] is built once from a [`crate::Library`], a selector (the shipped SVM by
//!   default) and a [`ReactorConfig`]; it holds every per-motion precomputation and is shared
//!   (`Arc`) by any number of stages and threads. [`Reactor::new`] refuses a setting that is
//!   not finite or outside its range ([`ReactorConfig::validate`], [`RuntimeError::Config`]).
//! - A [`Stage`] is one physics world: the ground, many [`Actor`]s (characters on a base
//!   motion), and thrown balls as real bodies. The game calls [`Stage::step`] with its frame
//!   time (fixed physics steps, an accumulator and a substep cap), reads every actor's pose and
//!   body frames, and the [`Event`]s of the step; at any time it may [`Stage::throw`] a ball
//!   or [`Stage::push`] an actor.
//! - Each actor runs the state machine of [`ActorState`]: mocap → (contact) ragdoll with the
//!   pass-1 servos and live features → decision at contact + 0.2 s (features, classify, a
//!   look-ahead simulation on a copy of the actor's bodies — the paper's "rewind" — and the
//!   alignment) → lookahead → blend → reaction clip → recovery (a get-up when lying) → mocap.
//!   A contact in any state restarts the reaction from the current bodies and velocities.
//!
//! Stepping allocates nothing in the steady state except inside the physics engine (rapier for
//! what is new — a pair of colliders coming close, a new manifold's solver contacts — and
//! parry's contact manifolds against the ground) and at decisions (the feature vector, the
//! look-ahead world, the track's body data); the same inputs give the same bits on any number
//! of threads.
//!
//! Threads: while look-aheads run (the 0.2 s after each hit), a physics step runs the live
//! world beside them, and them beside each other, on rayon's pool — the one `step` is called
//! in (`ThreadPool::install`), else the global one; due decisions run in parallel too. A core
//! that would wait for the live world, or for the decisions and hits after it, runs
//! look-ahead steps ahead of their pace
//! ([`ReactorConfig::foresight_work_ahead`]; off, it is left to the game). With no look-ahead
//! running a step stays on the calling thread.
//!
//! ```
//! use std::sync::Arc;
//! use recoil::Library;
//! use recoil::physics::Ball;
//! use recoil::runtime::{ActorSpec, Reactor, Stage};
//!
//! let reactor = Arc::new(Reactor::with_default_model(Library::embedded()?)?);
//! let mut stage = Stage::new(reactor);
//! let walker = stage.add_actor(&ActorSpec::default())?;
//! stage.throw_at(walker, &Ball::default())?;
//! for _ in 0..60 {
//!     stage.step(1.0 / 60.0)?;
//!     for event in stage.events() {
//!         println!("{:.2} s: actor {} {:?}", event.time, event.actor.0, event.kind);
//!     }
//! }
//! let pelvis = stage.actor(walker)?.bodies()[0].position;
//! assert!(pelvis.is_finite());
//! # Ok::<(), recoil::Error>(())
//! ```

pub mod actor;
pub mod foresight;
pub mod reactor;
pub mod stage;

pub use actor::{Actor, ActorId, ActorState, Event, EventKind, Playback};
pub use reactor::{
    Decision, DecisionTimings, DecisionTrack, DefaultSelector, DeferConfig, Exit, MotionRef,
    Reactor, ReactorConfig, WidenConfig,
};
pub use stage::{ActorSpec, BallId, Stage, StageStats, StageTimings, StepReport, Throw};

use crate::library::BaseKind;
use crate::physics::impact::ScenarioError;
use crate::response::align::AlignError;
use crate::response::classify::ClassifyError;
use crate::response::features::FeatureError;

/// Why a runtime call failed. A failed call leaves the stage as it was.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RuntimeError {
    #[error(transparent)]
    Input(#[from] ScenarioError),
    /// A [`ReactorConfig`] setting outside its range; `section` names the part of the config
    /// (`physics`, `foresight_physics`, `pass1_gains`, `lookahead_gains`, `search`,
    /// `foot_lock`, `features` or `reactor` for its own fields). The setting's error is part of
    /// the message (not a separate source, which a chain printer would repeat).
    #[error("reactor setting in {section}: {setting}")]
    Config {
        section: &'static str,
        setting: ScenarioError,
    },
    /// A setting named by its path that [`ReactorConfig::with_setting`] cannot set.
    #[error("reactor setting {key}: {reason}")]
    Setting { key: String, reason: String },
    #[error("no actor with id {0} on this stage")]
    UnknownActor(u32),
    #[error("the stage already holds {0} actors, the most it allows")]
    TooManyActors(usize),
    #[error("the stage already holds {0} balls, the most it allows")]
    TooManyBalls(usize),
    #[error("the library has no {0:?} base motion")]
    NoBaseMotion(BaseKind),
    #[error("the library has no opponent motion (a punch)")]
    NoOpponentMotion,
    #[error("the selector offered no library entry")]
    NoCandidates,
    #[error("the selector offered entry {0}, which the library does not have")]
    BadCandidate(usize),
    #[error(transparent)]
    Align(#[from] AlignError),
    #[error(transparent)]
    Features(#[from] FeatureError),
    #[error(transparent)]
    Classify(#[from] ClassifyError),
}
