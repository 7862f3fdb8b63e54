//! The selection step: which library entries the alignment tries (the classifier drops in
//! here through [`Selector`]).

use serde::Serialize;

/// What a selector chose: the entries to align, best first, and the votes behind the choice.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Selection {
    /// Indices into the library's entries.
    pub candidates: Vec<usize>,
    /// (entry, votes) for every entry that got any, most first (one-vs-one votes for the SVM).
    pub votes: Vec<(usize, f32)>,
}

/// The selection step: which library entries to align (the classifier drops in here).
pub trait Selector: Sync {
    /// The entries of a library of `entries` entries to align, from the impact's full
    /// feature vector ([`crate::response::features::FeatureLayout::extract`]).
    fn select(&self, features: &[f32], entries: usize) -> Selection;
}

/// Every entry (exhaustive clip choice with fast alignment: top-k = all).
pub struct AllEntries;

impl Selector for AllEntries {
    fn select(&self, _features: &[f32], entries: usize) -> Selection {
        Selection {
            candidates: (0..entries).collect(),
            votes: Vec::new(),
        }
    }
}
