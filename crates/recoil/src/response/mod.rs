//! The response (DESIGN steps 5–7). So far: the time alignment between a simulation and the
//! reaction clips ([`align`]) and its optimiser ([`bfgs`]).

pub mod align;
pub mod bfgs;
