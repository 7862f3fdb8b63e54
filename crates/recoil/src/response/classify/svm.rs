//! The paper's classifier: a multi-class C-SVM with the polynomial kernel
//! K(x, y) = (γ xᵀy + coef0)^d and LIBSVM's one-vs-one voting, trained with libsvm-rs.
//!
//! A model file is one JSON header line ([`SvmHeader`]: format version, feature layout and
//! set, library fingerprint, standardiser, hyper-parameters) followed by the LIBSVM text model.

use crate::response::classify::{Classifier, ClassifyError, Standardiser};
use crate::response::features::{FeatureLayout, FeatureSet};
use libsvm_rs::{KernelType, SvmNode, SvmParameterBuilder, SvmProblem, SvmType};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::io::BufRead;

/// First word of a model file's header.
pub const MODEL_FORMAT: &str = "recoil-svm";
/// Version of the model file format.
pub const MODEL_VERSION: u32 = 1;
/// Solver tolerance (LIBSVM's `-e`).
pub const SVM_TOLERANCE: f64 = 1e-3;
/// Kernel cache per training, MB (LIBSVM's `-m`).
pub const SVM_CACHE_MB: f64 = 200.0;

/// Hyper-parameters of the polynomial C-SVM.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SvmParams {
    /// Cost C.
    pub c: f64,
    /// Kernel γ (per standardised term²).
    pub gamma: f64,
    /// Kernel degree d.
    pub degree: i32,
    /// Kernel coef0.
    pub coef0: f64,
}

/// The cross-validation grid: every combination is tried.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SvmGrid {
    pub c: Vec<f64>,
    /// γ as a multiple of 1 / (number of terms).
    pub gamma_scale: Vec<f64>,
    pub degree: Vec<i32>,
    pub coef0: Vec<f64>,
    /// Folds of the cross-validation.
    pub folds: usize,
    /// Seed of the fold assignment.
    pub seed: u64,
}

impl Default for SvmGrid {
    /// C ∈ {1, 3, 10}, γ ∈ {1, 2}/n, d ∈ {2, 3}, coef0 = 1, 3 folds: 12 combinations around
    /// the best of a wider search on 5838 walk impacts (C 0.3–10, γ 0.5–2/n: accuracy rose
    /// with γ and d = 3 and was flat in C above 1), so the search over 5500 examples runs in
    /// minutes on two cores.
    fn default() -> Self {
        SvmGrid {
            c: vec![1.0, 3.0, 10.0],
            gamma_scale: vec![1.0, 2.0],
            degree: vec![2, 3],
            coef0: vec![1.0],
            folds: 3,
            seed: 0,
        }
    }
}

impl SvmGrid {
    /// A single point (no search).
    pub fn single(p: SvmParams, terms: usize) -> SvmGrid {
        SvmGrid {
            c: vec![p.c],
            gamma_scale: vec![p.gamma * terms as f64],
            degree: vec![p.degree],
            coef0: vec![p.coef0],
            folds: 0,
            seed: 0,
        }
    }

    fn points(&self, terms: usize) -> Vec<SvmParams> {
        let mut out = Vec::new();
        for &c in &self.c {
            for &g in &self.gamma_scale {
                for &degree in &self.degree {
                    for &coef0 in &self.coef0 {
                        out.push(SvmParams {
                            c,
                            gamma: g / terms.max(1) as f64,
                            degree,
                            coef0,
                        });
                    }
                }
            }
        }
        out
    }
}

/// What a model file's header line holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SvmHeader {
    pub format: String,
    pub version: u32,
    pub layout: FeatureLayout,
    pub features: FeatureSet,
    /// [`crate::Library::fingerprint`] of the library the labels index.
    pub library: String,
    /// Number of library entries (the classes are entry indices).
    pub entries: usize,
    pub standardiser: Standardiser,
    pub params: SvmParams,
    /// Cross-validated accuracy of `params` (NaN without a search).
    pub cv_accuracy: f64,
    /// Number of training examples.
    pub examples: usize,
}

/// A trained SVM and what it needs to classify full feature vectors.
#[derive(Clone, Debug)]
pub struct SvmModel {
    pub header: SvmHeader,
    model: libsvm_rs::SvmModel,
    dense: Dense,
}

/// The support vectors as one dense row-major matrix and the pairwise coefficients beside
/// them, both stored in f32, for prediction. LIBSVM's sparse dot products
/// cost 87 µs per prediction on an earlier model of 2773 support vectors × 20 terms, dense ones
/// a fraction of that (`cargo bench --bench classify`). f32 storage halves what a prediction reads (the shipped
/// model: 3814 vectors × (20 terms + 17 coefficients), 1.13 → 0.56 MB), which is what a
/// decision pays for when the model has left the cache: `recoil bench`'s first prediction
/// after the exhaustive search took 0.2 ms in f64 against 0.08 ms warm. The sums are
/// LIBSVM's (`svm_predict_values`) on inputs rounded to f32 (relative 6e-8), the kernel's dot
/// products summed in f32 and the pairwise sums in f64; the votes are tested equal to
/// LIBSVM's.
#[derive(Clone, Debug)]
struct Dense {
    terms: usize,
    sv: Vec<f32>,
    /// LIBSVM's `sv_coef`, (classes − 1) rows of one coefficient per support vector.
    coef: Vec<f32>,
    /// Number of support vectors (the length of a `coef` row).
    vectors: usize,
    /// First support vector of each class.
    start: Vec<usize>,
}

impl Dense {
    fn new(model: &libsvm_rs::SvmModel, terms: usize) -> Dense {
        let mut sv = vec![0.0; model.sv.len() * terms];
        for (r, nodes) in model.sv.iter().enumerate() {
            for n in nodes {
                let i = n.index as usize;
                if (1..=terms).contains(&i) {
                    sv[r * terms + i - 1] = n.value as f32;
                }
            }
        }
        let coef = model
            .sv_coef
            .iter()
            .flat_map(|row| row.iter().map(|&c| c as f32))
            .collect();
        let mut start = vec![0; model.nr_class];
        for i in 1..model.nr_class {
            start[i] = start[i - 1] + model.n_sv[i - 1];
        }
        Dense {
            terms,
            sv,
            coef,
            vectors: model.sv.len(),
            start,
        }
    }

    /// Class pair coefficient row `r`'s coefficients of support vectors `range`.
    fn coef(&self, r: usize, range: std::ops::Range<usize>) -> &[f32] {
        let row = r * self.vectors;
        &self.coef[row + range.start..row + range.end]
    }
}

/// One cross-validated grid point.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct GridResult {
    pub params: SvmParams,
    pub accuracy: f64,
}

fn nodes(x: &[f64]) -> Vec<SvmNode> {
    x.iter()
        .enumerate()
        .map(|(i, &value)| SvmNode {
            index: i as i32 + 1,
            value,
        })
        .collect()
}

fn fit(problem: &SvmProblem, p: &SvmParams) -> Result<libsvm_rs::SvmModel, ClassifyError> {
    libsvm_rs::set_quiet(true);
    let param = SvmParameterBuilder::new()
        .svm_type(SvmType::CSvc)
        .kernel_type(KernelType::Polynomial)
        .c(p.c)
        .gamma(p.gamma)
        .degree(p.degree)
        .coef0(p.coef0)
        .eps(SVM_TOLERANCE)
        .cache_size(SVM_CACHE_MB)
        .build()
        .map_err(|e| ClassifyError::Backend(e.to_string()))?;
    Ok(libsvm_rs::train::svm_train(problem, &param))
}

fn problem(x: &[Vec<f64>], y: &[usize], rows: &[usize]) -> SvmProblem {
    SvmProblem {
        labels: rows.iter().map(|&r| y[r] as f64).collect(),
        instances: rows.iter().map(|&r| nodes(&x[r])).collect(),
    }
}

impl SvmModel {
    /// Trains on full vectors `x` with entry labels `y`: standardises the `set` terms, picks the
    /// hyper-parameters by `grid.folds`-fold cross-validation (skipped for one grid point or
    /// fewer than 2 folds), then trains on everything. Deterministic for a given `grid.seed`.
    pub fn train(
        x: &[Vec<f32>],
        y: &[usize],
        layout: &FeatureLayout,
        set: FeatureSet,
        library: &str,
        entries: usize,
        grid: &SvmGrid,
    ) -> Result<(SvmModel, Vec<GridResult>), ClassifyError> {
        let standardiser = Standardiser::fit(x, y, layout, set)?;
        let z: Vec<Vec<f64>> = x.iter().map(|v| standardiser.apply(v)).collect();
        let points = grid.points(standardiser.indices.len());
        let mut results = Vec::new();
        let mut best = (points[0], f64::NAN);
        if points.len() > 1 && grid.folds >= 2 && x.len() >= grid.folds {
            let mut order: Vec<usize> = (0..x.len()).collect();
            order.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(grid.seed));
            let fold_of = |r: usize| order[r] % grid.folds;
            let jobs: Vec<(usize, usize)> = (0..points.len())
                .flat_map(|p| (0..grid.folds).map(move |f| (p, f)))
                .collect();
            let correct: Vec<Result<usize, ClassifyError>> = jobs
                .par_iter()
                .map(|&(p, f)| {
                    let train: Vec<usize> = (0..x.len()).filter(|&r| fold_of(r) != f).collect();
                    let m = fit(&problem(&z, y, &train), &points[p])?;
                    Ok((0..x.len())
                        .filter(|&r| fold_of(r) == f)
                        .filter(|&r| {
                            libsvm_rs::predict::predict(&m, &nodes(&z[r])) as usize == y[r]
                        })
                        .count())
                })
                .collect();
            for (p, params) in points.iter().enumerate() {
                let mut hits = 0;
                for f in 0..grid.folds {
                    hits += correct[p * grid.folds + f].clone()?;
                }
                let accuracy = hits as f64 / x.len() as f64;
                results.push(GridResult {
                    params: *params,
                    accuracy,
                });
                if best.1.is_nan() || accuracy > best.1 {
                    best = (*params, accuracy);
                }
            }
        }
        let all: Vec<usize> = (0..x.len()).collect();
        let model = fit(&problem(&z, y, &all), &best.0)?;
        let standardiser_terms = standardiser.indices.len();
        Ok((
            SvmModel {
                header: SvmHeader {
                    format: MODEL_FORMAT.to_string(),
                    version: MODEL_VERSION,
                    layout: layout.clone(),
                    features: set,
                    library: library.to_string(),
                    entries,
                    standardiser,
                    params: best.0,
                    cv_accuracy: best.1,
                    examples: x.len(),
                },
                dense: Dense::new(&model, standardiser_terms),
                model,
            },
            results,
        ))
    }

    /// The votes of [`Classifier::rank`] computed by LIBSVM's own (sparse) decision values:
    /// the reference the dense prediction is tested against.
    pub fn libsvm_votes(&self, x: &[f32]) -> Vec<(usize, f32)> {
        let n = self.model.nr_class;
        if n == 1 {
            return vec![(self.model.label[0] as usize, 1.0)];
        }
        let mut dec = vec![0.0; n * (n - 1) / 2];
        let z = nodes(&self.header.standardiser.apply(x));
        libsvm_rs::predict::predict_values(&self.model, &z, &mut dec);
        let mut votes = vec![0u32; n];
        let mut p = 0;
        for i in 0..n {
            for j in i + 1..n {
                votes[if dec[p] > 0.0 { i } else { j }] += 1;
                p += 1;
            }
        }
        ranked_votes(&self.model.label, &votes)
    }

    /// Number of support vectors.
    pub fn support_vectors(&self) -> usize {
        self.model.sv.len()
    }

    /// The model file's text.
    pub fn to_text(&self) -> Result<String, ClassifyError> {
        let mut out = serde_json::to_string(&self.header)
            .map_err(|e| ClassifyError::Backend(e.to_string()))?;
        out.push('\n');
        let mut body = Vec::new();
        libsvm_rs::io::save_model_to_writer(&mut body, &self.model)
            .map_err(|e| ClassifyError::Backend(e.to_string()))?;
        out.push_str(&String::from_utf8_lossy(&body));
        Ok(out)
    }

    /// Reads a model file's text; checks its format, version and internal consistency.
    pub fn from_text(text: &[u8]) -> Result<SvmModel, ClassifyError> {
        let mut reader = std::io::BufReader::new(text);
        let mut first = String::new();
        reader
            .read_line(&mut first)
            .map_err(|e| ClassifyError::Corrupt(e.to_string()))?;
        let value: serde_json::Value = serde_json::from_str(&first)
            .map_err(|_| ClassifyError::Corrupt("the first line is not a JSON header".into()))?;
        if value.get("format").and_then(|f| f.as_str()) != Some(MODEL_FORMAT) {
            return Err(ClassifyError::Corrupt(format!(
                "the header does not say \"format\": \"{MODEL_FORMAT}\""
            )));
        }
        let version = value.get("version").and_then(|v| v.as_u64()).unwrap_or(0) as u32;
        if version != MODEL_VERSION {
            return Err(ClassifyError::Version {
                found: version,
                expected: MODEL_VERSION,
            });
        }
        let header: SvmHeader = serde_json::from_value(value)
            .map_err(|e| ClassifyError::Corrupt(format!("header: {e}")))?;
        let model = libsvm_rs::io::load_model_from_reader(reader)
            .map_err(|e| ClassifyError::Corrupt(format!("LIBSVM model: {e}")))?;
        let terms = header.standardiser.indices.len();
        let s = &header.standardiser;
        let consistent = s.mean.len() == terms
            && s.inv_std.len() == terms
            && s.indices.iter().all(|&i| i < header.layout.len())
            && model
                .label
                .iter()
                .all(|&l| l >= 0 && (l as usize) < header.entries)
            && model
                .sv
                .iter()
                .all(|sv| sv.iter().all(|n| n.index >= 1 && n.index as usize <= terms))
            && model.param.kernel_type == KernelType::Polynomial;
        if !consistent {
            return Err(ClassifyError::Corrupt(
                "header and LIBSVM model disagree (terms, classes or kernel)".into(),
            ));
        }
        let consistent_counts = model.n_sv.len() == model.nr_class
            && model.n_sv.iter().sum::<usize>() == model.sv.len()
            && model.sv_coef.len() + 1 == model.nr_class.max(1)
            && model.sv_coef.iter().all(|c| c.len() == model.sv.len())
            && model.rho.len() == model.nr_class * model.nr_class.saturating_sub(1) / 2
            && model.label.len() == model.nr_class
            && model.nr_class >= 1;
        if !consistent_counts {
            return Err(ClassifyError::Corrupt(
                "the LIBSVM model's class and support-vector counts disagree".into(),
            ));
        }
        let dense = Dense::new(&model, terms);
        Ok(SvmModel {
            header,
            model,
            dense,
        })
    }

    /// Errors unless the model was made for `layout` and the library `fingerprint`.
    pub fn check_compatible(
        &self,
        layout: &FeatureLayout,
        fingerprint: &str,
    ) -> Result<(), ClassifyError> {
        layout.check(&self.header.layout)?;
        if self.header.library != fingerprint {
            return Err(ClassifyError::Library {
                found: self.header.library.clone(),
                expected: fingerprint.to_string(),
            });
        }
        Ok(())
    }
}

/// Lanes of [`dot`]'s partial sums: independent accumulators the compiler keeps in SIMD
/// registers, where one running sum waits on each add. `cargo bench --bench classify` on the
/// shipped model: 114 µs per prediction with one running sum, 62 µs with 4 lanes, 55 µs with 8.
const DOT_LANES: usize = 8;

/// What [`dot`] sums in: f32 for the kernel's dot products (20 terms of standardised
/// features), f64 for the pairwise sums (hundreds of kernel values that cancel).
trait Lane:
    Copy + Default + From<f32> + std::ops::Add<Output = Self> + std::ops::Mul<Output = Self>
{
}
impl Lane for f32 {}
impl Lane for f64 {}

/// The dot product of `a` (widened to `T`) and `b` (the shorter's length), summed in
/// [`DOT_LANES`] interleaved partial sums. Its rounding differs from LIBSVM's running sum in the
/// last bits only; the votes are tested equal to LIBSVM's.
fn dot<T: Lane>(a: &[f32], b: &[T]) -> T {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [T::default(); DOT_LANES];
    let (ca, cb) = (a.chunks_exact(DOT_LANES), b.chunks_exact(DOT_LANES));
    let tail = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .fold(T::default(), |s, (&x, &y)| s + T::from(x) * y);
    for (x, y) in ca.zip(cb) {
        for l in 0..DOT_LANES {
            acc[l] = acc[l] + T::from(x[l]) * y[l];
        }
    }
    acc.iter().fold(T::default(), |s, &v| s + v) + tail
}

/// (entry, votes) for classes with votes, most first, ties in the model's class order.
fn ranked_votes(labels: &[i32], votes: &[u32]) -> Vec<(usize, f32)> {
    let mut out: Vec<(usize, f32)> = labels
        .iter()
        .zip(votes)
        .filter(|(_, v)| **v > 0)
        .map(|(&l, &v)| (l as usize, v as f32))
        .collect();
    out.sort_by(|a, b| b.1.total_cmp(&a.1));
    out
}

impl Classifier for SvmModel {
    fn name(&self) -> &'static str {
        "svm"
    }

    /// One-vs-one votes per entry (LIBSVM's rule: a pair's decision value > 0 votes for the
    /// first class), most first; ties keep the model's class order.
    fn rank(&self, x: &[f32]) -> Vec<(usize, f32)> {
        let Some(z) = self.header.standardiser.standardise(x) else {
            return Vec::new();
        };
        let m = &self.model;
        let n = m.nr_class;
        if n == 1 {
            return vec![(m.label[0] as usize, 1.0)];
        }
        let d = &self.dense;
        let (gamma, coef0, degree) = (m.param.gamma, m.param.coef0, m.param.degree);
        // The standardised terms are f32 values (`Standardiser::apply`), so the kernel's dot
        // products run in f32: 61.5 → 54.4 µs per prediction (`cargo bench --bench classify`).
        let z: Vec<f32> = z.iter().map(|&t| t as f32).collect();
        let kvalue: Vec<f64> =
            d.sv.chunks_exact(d.terms.max(1))
                .map(|row| (gamma * f64::from(dot(row, &z)) + coef0).powi(degree))
                .collect();
        let mut votes = vec![0u32; n];
        let mut p = 0;
        for i in 0..n {
            for j in i + 1..n {
                let (si, sj) = (d.start[i], d.start[j]);
                let (ci, cj) = (m.n_sv[i], m.n_sv[j]);
                let mut sum = dot(d.coef(j - 1, si..si + ci), &kvalue[si..si + ci]);
                sum += dot(d.coef(i, sj..sj + cj), &kvalue[sj..sj + cj]);
                sum -= m.rho[p];
                votes[if sum > 0.0 { i } else { j }] += 1;
                p += 1;
            }
        }
        ranked_votes(&m.label, &votes)
    }
}
