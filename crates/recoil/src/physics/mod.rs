//! Physics: the ragdoll in a rapier world, inertia-scaled PD servos, impacts (a thrown ball, an
//! opponent's punch), scenarios and the simulation track. See the crate's [conventions](crate#conventions); rapier's own
//! types stay inside this module.

pub mod controller;
pub mod impact;
pub mod opponent;
pub mod ragdoll;
pub mod simulate;
pub mod track;

pub use controller::{Controller, ControllerConfig, Gains};
pub use impact::{Ball, ScenarioError};
pub use opponent::Opponent;
pub use ragdoll::{PhysicsConfig, World, WorldState};
pub use simulate::{Impact, Scenario, Simulation};
pub use track::{Track, TrackFrame};
