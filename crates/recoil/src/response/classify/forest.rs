//! A random forest (smartcore) on standardised terms: a comparison baseline. Its RNG seed is
//! fixed, so training is deterministic; it ranks only its single best entry (smartcore keeps
//! the trees' votes private).

use crate::response::classify::{Classifier, ClassifyError, Standardiser};
use crate::response::features::{FeatureLayout, FeatureSet};
use smartcore::ensemble::random_forest_classifier::{
    RandomForestClassifier, RandomForestClassifierParameters,
};
use smartcore::linalg::basic::matrix::DenseMatrix;

/// Default number of trees.
pub const DEFAULT_TREES: u16 = 100;

type Forest = RandomForestClassifier<f64, u32, DenseMatrix<f64>, Vec<u32>>;

/// A fitted random forest.
#[derive(Debug)]
pub struct RandomForest {
    standardiser: Standardiser,
    forest: Forest,
}

impl RandomForest {
    /// Fits `trees` trees on the standardised `set` terms of `x` with labels `y`.
    pub fn train(
        x: &[Vec<f32>],
        y: &[usize],
        layout: &FeatureLayout,
        set: FeatureSet,
        trees: u16,
        seed: u64,
    ) -> Result<RandomForest, ClassifyError> {
        let standardiser = Standardiser::fit(x, y, layout, set)?;
        let rows: Vec<Vec<f64>> = x.iter().map(|v| standardiser.apply(v)).collect();
        let m =
            DenseMatrix::from_2d_vec(&rows).map_err(|e| ClassifyError::Backend(e.to_string()))?;
        let labels: Vec<u32> = y.iter().map(|&l| l as u32).collect();
        let params = RandomForestClassifierParameters::default()
            .with_n_trees(trees.max(1))
            .with_seed(seed);
        let forest =
            Forest::fit(&m, &labels, params).map_err(|e| ClassifyError::Backend(e.to_string()))?;
        Ok(RandomForest {
            standardiser,
            forest,
        })
    }
}

impl Classifier for RandomForest {
    fn name(&self) -> &'static str {
        "forest"
    }

    fn rank(&self, x: &[f32]) -> Vec<(usize, f32)> {
        let Some(z) = self.standardiser.standardise(x) else {
            return Vec::new();
        };
        let row = vec![z];
        let Ok(m) = DenseMatrix::from_2d_vec(&row) else {
            return Vec::new();
        };
        match self.forest.predict(&m) {
            Ok(p) => p
                .first()
                .map(|&c| vec![(c as usize, 1.0)])
                .unwrap_or_default(),
            Err(_) => Vec::new(),
        }
    }
}
