//! The response (DESIGN steps 5–7): time alignment between a simulation and the reaction clips
//! ([`align`], optimised with [`bfgs`]), blends ([`blend`]), and the [`pipeline`] that a game
//! calls (the Responder).

pub mod align;
pub mod bfgs;
pub mod blend;
pub mod classify;
pub mod features;
pub mod lookahead;
pub mod pipeline;

pub use pipeline::{
    AllEntries, Labelled, Reaction, Responder, ResponderConfig, Response, ResponseError,
    SearchComparison, Selection, Selector,
};
