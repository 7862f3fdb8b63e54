//! Offline learning (DESIGN "Offline: the training set" and "Evaluation"): scenario
//! distributions ([`scenario`]), labelled datasets made by exhaustive search ([`dataset`]),
//! and the accuracy and regret of classifiers on them ([`evaluate`]).

pub mod crowd;
pub mod dataset;
pub mod evaluate;
pub mod quality;
pub mod respond;
pub mod scenario;
