//! The response (DESIGN steps 5–7): time alignment between a simulation and the reaction clips
//! ([`align`], optimised with [`bfgs`]), blends ([`blend`]), the lookahead controller's
//! targets ([`lookahead`]), features, the classifiers and the selection step ([`select`]); the
//! runtime ([`crate::runtime`]) puts them together.

pub mod align;
pub mod bfgs;
pub mod blend;
pub mod classify;
pub mod features;
pub mod lookahead;
pub mod select;

pub use select::{AllEntries, Selection, Selector};
