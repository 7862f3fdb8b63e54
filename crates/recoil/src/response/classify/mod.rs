//! Classifiers from an impact's feature vector to a library entry (DESIGN step 4): the
//! multi-class polynomial SVM ([`svm`]) and, for comparison, k-nearest neighbours ([`knn`]) and
//! a random forest ([`forest`]). Every model standardises its own terms of the full vector
//! ([`Standardiser`]), so callers always hand it the full vector.

pub mod forest;
pub mod knn;
pub mod svm;

use crate::response::features::{FeatureError, FeatureLayout, FeatureSet};
use crate::response::select::{Selection, Selector};
use serde::{Deserialize, Serialize};

/// Why a classifier could not be trained, loaded or used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClassifyError {
    #[error("no training examples")]
    Empty,
    #[error("training examples hold {found} terms, the layout {expected}")]
    Dimension { found: usize, expected: usize },
    #[error("training example {0} holds a non-finite term")]
    NonFinite(usize),
    #[error(transparent)]
    Features(#[from] FeatureError),
    #[error("the model file is not a recoil model: {0}")]
    Corrupt(String),
    #[error("the model file has format version {found}; this build reads version {expected}")]
    Version { found: u32, expected: u32 },
    #[error(
        "the model was trained on library {found}, not this one ({expected}): retrain it with `recoil train`"
    )]
    Library { found: String, expected: String },
    #[error("{0}")]
    Backend(String),
}

/// Per-term standardisation (z-scores) of a subset of the full vector, fitted on training data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Standardiser {
    /// Indices into the full vector.
    pub indices: Vec<usize>,
    pub mean: Vec<f32>,
    /// 1 / standard deviation (1 where a term is constant).
    pub inv_std: Vec<f32>,
}

impl Standardiser {
    /// Fits the terms `set` of `layout` on full vectors `x`, after checking them and their
    /// labels `y` ([`check_examples`]): every classifier's training starts here.
    pub fn fit(
        x: &[Vec<f32>],
        y: &[usize],
        layout: &FeatureLayout,
        set: FeatureSet,
    ) -> Result<Standardiser, ClassifyError> {
        check_examples(x, y, layout)?;
        let indices = layout.indices(set)?;
        let n = x.len() as f64;
        let mut mean = Vec::with_capacity(indices.len());
        let mut inv_std = Vec::with_capacity(indices.len());
        for &i in &indices {
            let m = x.iter().map(|v| v[i] as f64).sum::<f64>() / n;
            let var = x.iter().map(|v| (v[i] as f64 - m).powi(2)).sum::<f64>() / n;
            mean.push(m as f32);
            inv_std.push(if var > 1e-12 {
                (1.0 / var.sqrt()) as f32
            } else {
                1.0
            });
        }
        Ok(Standardiser {
            indices,
            mean,
            inv_std,
        })
    }

    /// The standardised terms of a full vector to classify; `None` when any term is not
    /// finite (no classifier votes on such a vector).
    pub fn standardise(&self, x: &[f32]) -> Option<Vec<f64>> {
        x.iter().all(|t| t.is_finite()).then(|| self.apply(x))
    }

    /// The standardised terms of the full vector `x`.
    pub fn apply(&self, x: &[f32]) -> Vec<f64> {
        self.indices
            .iter()
            .zip(self.mean.iter().zip(&self.inv_std))
            .map(|(&i, (m, s))| ((x.get(i).copied().unwrap_or(0.0) - m) * s) as f64)
            .collect()
    }
}

/// Errors unless there are examples, as many labels as examples, and every example has the
/// layout's length and finite terms.
pub fn check_examples(
    x: &[Vec<f32>],
    y: &[usize],
    layout: &FeatureLayout,
) -> Result<(), ClassifyError> {
    if x.is_empty() {
        return Err(ClassifyError::Empty);
    }
    if x.len() != y.len() {
        return Err(ClassifyError::Dimension {
            found: y.len(),
            expected: x.len(),
        });
    }
    for (k, v) in x.iter().enumerate() {
        if v.len() != layout.len() {
            return Err(ClassifyError::Dimension {
                found: v.len(),
                expected: layout.len(),
            });
        }
        if v.iter().any(|t| !t.is_finite()) {
            return Err(ClassifyError::NonFinite(k));
        }
    }
    Ok(())
}

/// A trained classifier of full feature vectors into library entries.
pub trait Classifier: Send + Sync {
    /// A short name ("svm", "knn", "forest").
    fn name(&self) -> &'static str;
    /// Entries with their scores (votes), best first; empty for a non-finite `x`.
    fn rank(&self, x: &[f32]) -> Vec<(usize, f32)>;
    /// The best entry, if any.
    fn predict(&self, x: &[f32]) -> Option<usize> {
        self.rank(x).first().map(|r| r.0)
    }
}

/// A [`Selector`] that aligns the classifier's `top_k` best entries.
pub struct ClassifierSelector<'a> {
    pub classifier: &'a dyn Classifier,
    /// How many of the best-ranked entries to align (1: the paper's top-1).
    pub top_k: usize,
}

impl Selector for ClassifierSelector<'_> {
    fn select(&self, features: &[f32], entries: usize) -> Selection {
        let votes: Vec<(usize, f32)> = self
            .classifier
            .rank(features)
            .into_iter()
            .filter(|(k, _)| *k < entries)
            .collect();
        Selection {
            candidates: votes.iter().take(self.top_k.max(1)).map(|v| v.0).collect(),
            votes,
        }
    }
}

/// The shipped default model file (`assets/models/default.svm`): an SVM on the full vector,
/// trained on walk impacts of the embedded library.
pub const DEFAULT_MODEL: &[u8] = include_bytes!("../../../../../assets/models/default.svm");

/// The shipped default model ([`DEFAULT_MODEL`]).
pub fn default_model() -> Result<svm::SvmModel, ClassifyError> {
    svm::SvmModel::from_text(DEFAULT_MODEL)
}

/// Counts per class, ranked most first (ties: lower index first).
pub(crate) fn ranked(counts: &[(usize, f32)]) -> Vec<(usize, f32)> {
    let mut v: Vec<(usize, f32)> = counts.iter().copied().filter(|c| c.1 > 0.0).collect();
    v.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    v
}
