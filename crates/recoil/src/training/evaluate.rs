//! How good a classifier is on a labelled dataset: accuracy against the exhaustive label, per
//! strategy, and the regret of its top-1 choice after the optimised alignment (D of the chosen
//! entry over the exhaustive optimum − 1), which counts a "wrong" class that looks as good as
//! the right one as no loss.

use crate::library::Library;
use crate::response::classify::Classifier;
use crate::response::features::FeatureLayout;
use crate::training::dataset::Dataset;
use crate::training::respond::Labelled;
use serde::Serialize;
use std::collections::BTreeMap;

/// A choice whose entry's exhaustive D is within this share of the best counts as right for
/// the tie-aware accuracy.
pub const TIE_SHARE: f32 = 0.01;

/// Accuracy over some rows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Score {
    pub n: usize,
    pub accuracy: f64,
    /// Right, or a near-tie of the label (its D within [`TIE_SHARE`] of the best).
    pub tie_accuracy: f64,
    pub regret_median: f64,
    pub regret_p95: f64,
}

/// A classifier's scores on a dataset.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Evaluation {
    pub n: usize,
    pub accuracy: f64,
    /// See [`Score::tie_accuracy`].
    pub tie_accuracy: f64,
    /// Strategy of the true label → scores on its rows.
    pub per_strategy: BTreeMap<String, Score>,
    pub regret_median: f64,
    pub regret_p95: f64,
    /// Median cost of one prediction (standardise + classify), µs.
    pub predict_us_median: f64,
}

/// The `q` quantile (0–1) of `v` (nearest rank; 0 for none).
pub fn quantile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[((s.len() - 1) as f64 * q).round() as usize]
}

/// One scored row: right, its regret, and right-or-tied.
type Row = (bool, f64, bool);

fn score(rows: &[Row]) -> Score {
    let regrets: Vec<f64> = rows.iter().map(|r| r.1).collect();
    let share = |hit: &dyn Fn(&Row) -> bool| {
        if rows.is_empty() {
            0.0
        } else {
            rows.iter().filter(|r| hit(r)).count() as f64 / rows.len() as f64
        }
    };
    Score {
        n: rows.len(),
        accuracy: share(&|r| r.0),
        tie_accuracy: share(&|r| r.2),
        regret_median: quantile(&regrets, 0.5),
        regret_p95: quantile(&regrets, 0.95),
    }
}

/// Scores `classifier` on the hits of `data` (labels index `library`'s entries).
pub fn evaluate(classifier: &dyn Classifier, data: &Dataset, library: &Library) -> Evaluation {
    let mut all = Vec::new();
    let mut per: BTreeMap<String, Vec<Row>> = BTreeMap::new();
    let mut cost = Vec::new();
    for (_, h) in data.hits() {
        let t = std::time::Instant::now();
        let p = classifier.predict(&h.features);
        cost.push(t.elapsed().as_secs_f64() * 1e6);
        let label = h.label();
        let r = (
            p == Some(label),
            p.map_or(f64::INFINITY, |k| h.regret_of(k) as f64),
            p.is_some_and(|k| h.ties(k, TIE_SHARE)),
        );
        all.push(r);
        let strategy = library
            .entries
            .get(label)
            .map_or("unknown", |e| e.strategy.name());
        per.entry(strategy.to_string()).or_default().push(r);
    }
    let s = score(&all);
    Evaluation {
        n: s.n,
        accuracy: s.accuracy,
        tie_accuracy: s.tie_accuracy,
        per_strategy: per.into_iter().map(|(k, v)| (k, score(&v))).collect(),
        regret_median: s.regret_median,
        regret_p95: s.regret_p95,
        predict_us_median: quantile(&cost, 0.5),
    }
}

/// Full feature vectors and labels of a dataset's hits.
pub fn examples(data: &Dataset) -> (Vec<Vec<f32>>, Vec<usize>) {
    data.hits()
        .map(|(_, h): (_, &Labelled)| (h.features.clone(), h.label()))
        .unzip()
}

/// Folds of the feature selection's cross-validation.
pub const SELECTION_FOLDS: usize = 3;
/// Neighbours of the feature selection's k-NN.
pub const SELECTION_K: usize = 7;
/// Examples the feature selection looks at (the first ones): its cost grows with their square.
pub const SELECTION_EXAMPLES: usize = 2000;

/// Greedy forward selection of `size` terms of the full vector: each step adds the term whose
/// addition gives the best `SELECTION_FOLDS`-fold cross-validated k-NN accuracy (k-NN stands in
/// for the SVM: it needs no training, so 200 candidates × 20 steps stay in minutes). Returns
/// the chosen names with the accuracy after each step.
pub fn select_features(
    x: &[Vec<f32>],
    y: &[usize],
    layout: &FeatureLayout,
    size: usize,
    progress: &(dyn Fn(usize) + Sync),
) -> Vec<(String, f64)> {
    use rayon::prelude::*;
    let names = layout.names();
    let n = x.len().min(SELECTION_EXAMPLES);
    let (x, y) = (&x[..n], &y[..n]);
    // Standardise every term once; constant terms (the pelvis at contact is the heading
    // frame's origin) carry nothing and are never chosen.
    let mut z = vec![vec![0.0f64; layout.len()]; n];
    let mut used = vec![false; layout.len()];
    for t in 0..layout.len() {
        let m = x.iter().map(|v| v[t] as f64).sum::<f64>() / n.max(1) as f64;
        let sd =
            (x.iter().map(|v| (v[t] as f64 - m).powi(2)).sum::<f64>() / n.max(1) as f64).sqrt();
        used[t] = sd < 1e-6;
        for (row, v) in z.iter_mut().zip(x) {
            row[t] = (v[t] as f64 - m) / sd.max(1e-9);
        }
    }
    let fold = |i: usize| i % SELECTION_FOLDS;
    // Squared distances accumulated over the chosen terms, for every pair.
    let mut base = vec![0.0f64; n * n];
    let mut chosen: Vec<(String, f64)> = Vec::new();
    for step in 0..size.min(layout.len()) {
        let accuracy_with = |t: usize| -> f64 {
            let mut correct = 0;
            for i in 0..n {
                let mut d: Vec<(f64, usize)> = (0..n)
                    .filter(|&j| fold(j) != fold(i))
                    .map(|j| {
                        let e = z[i][t] - z[j][t];
                        (base[i * n + j] + e * e, y[j])
                    })
                    .collect();
                let k = SELECTION_K.min(d.len());
                if k == 0 {
                    continue;
                }
                d.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
                let mut votes = BTreeMap::new();
                for &(_, l) in &d[..k] {
                    *votes.entry(l).or_insert(0) += 1;
                }
                let best = votes
                    .iter()
                    .max_by_key(|(l, c)| (**c, std::cmp::Reverse(**l)));
                if best.map(|b| *b.0) == Some(y[i]) {
                    correct += 1;
                }
            }
            correct as f64 / n.max(1) as f64
        };
        let scores: Vec<(usize, f64)> = (0..layout.len())
            .into_par_iter()
            .filter(|&t| !used[t])
            .map(|t| (t, accuracy_with(t)))
            .collect();
        let Some(&(t, acc)) = scores
            .iter()
            .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))
        else {
            break;
        };
        used[t] = true;
        for i in 0..n {
            for j in 0..n {
                let e = z[i][t] - z[j][t];
                base[i * n + j] += e * e;
            }
        }
        chosen.push((names[t].clone(), acc));
        progress(step + 1);
    }
    chosen
}
