//! k-nearest neighbours on standardised terms (a comparison baseline). Written here rather than
//! taken from smartcore: the pipeline's top-k needs the neighbours' votes, which smartcore's
//! `KNNClassifier` does not expose, and brute force over a few thousand examples is
//! microseconds.

use crate::response::classify::{Classifier, ClassifyError, Standardiser, ranked};
use crate::response::features::{FeatureLayout, FeatureSet};

/// Default neighbours.
pub const DEFAULT_K: usize = 7;

/// A fitted k-NN classifier.
#[derive(Clone, Debug)]
pub struct Knn {
    standardiser: Standardiser,
    k: usize,
    points: Vec<Vec<f64>>,
    labels: Vec<usize>,
    classes: usize,
}

impl Knn {
    /// Stores the standardised `set` terms of `x` with labels `y`.
    pub fn train(
        x: &[Vec<f32>],
        y: &[usize],
        layout: &FeatureLayout,
        set: FeatureSet,
        k: usize,
    ) -> Result<Knn, ClassifyError> {
        let standardiser = Standardiser::fit(x, y, layout, set)?;
        Ok(Knn {
            points: x.iter().map(|v| standardiser.apply(v)).collect(),
            standardiser,
            k: k.max(1),
            labels: y.to_vec(),
            classes: y.iter().max().map_or(0, |m| m + 1),
        })
    }
}

impl Classifier for Knn {
    fn name(&self) -> &'static str {
        "knn"
    }

    /// Votes of the k nearest examples (Euclidean), ties broken by distance order.
    fn rank(&self, x: &[f32]) -> Vec<(usize, f32)> {
        let Some(z) = self.standardiser.standardise(x) else {
            return Vec::new();
        };
        let mut d: Vec<(f64, usize)> = self
            .points
            .iter()
            .enumerate()
            .map(|(i, p)| (p.iter().zip(&z).map(|(a, b)| (a - b) * (a - b)).sum(), i))
            .collect();
        let k = self.k.min(d.len());
        d.select_nth_unstable_by(k.saturating_sub(1), |a, b| a.0.total_cmp(&b.0));
        let mut votes: Vec<(usize, f32)> = (0..self.classes).map(|c| (c, 0.0)).collect();
        for &(_, i) in &d[..k] {
            votes[self.labels[i]].1 += 1.0;
        }
        ranked(&votes)
    }
}
