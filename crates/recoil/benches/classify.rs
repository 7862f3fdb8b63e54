//! Prediction cost of the shipped SVM (dense path vs LIBSVM's sparse one) and of the k-NN
//! baseline (40 examples), on feature vectors of real impacts.

use criterion::{Criterion, criterion_group, criterion_main};
use recoil::Library;
use recoil::response::classify::knn::{DEFAULT_K, Knn};
use recoil::response::classify::{Classifier, default_model};
use recoil::response::features::{FeatureLayout, FeatureSet};
use recoil::training::respond::Responder;
use recoil::training::scenario::ScenarioDistribution;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let lib = Library::embedded().expect("embedded library");
    let model = default_model().expect("shipped model");
    let responder = Responder::labeller(lib.clone()).expect("responder");
    let walk = ScenarioDistribution::named("walk").expect("named");
    // Feature vectors of a few real impacts.
    let rows: Vec<_> = (0..40)
        .filter_map(|i| responder.label(&walk.sample(&lib, 9, i)).expect("labels"))
        .collect();
    let x: Vec<Vec<f32>> = rows.iter().map(|r| r.features.clone()).collect();
    let y: Vec<usize> = rows.iter().map(|r| r.label()).collect();
    let mut group = c.benchmark_group("classify");
    let mut i = 0;
    group.bench_function("svm_predict_dense", |b| {
        b.iter(|| {
            i = (i + 1) % x.len();
            model.rank(black_box(&x[i]))
        })
    });
    group.bench_function("svm_predict_libsvm", |b| {
        b.iter(|| {
            i = (i + 1) % x.len();
            model.libsvm_votes(black_box(&x[i]))
        })
    });
    let knn = Knn::train(
        &x,
        &y,
        &FeatureLayout::default(),
        FeatureSet::Full,
        DEFAULT_K,
    )
    .expect("knn");
    group.bench_function("knn_predict_40", |b| {
        b.iter(|| {
            i = (i + 1) % x.len();
            knn.rank(black_box(&x[i]))
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
