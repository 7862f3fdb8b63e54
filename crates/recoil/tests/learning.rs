//! Features, scenario sampling, datasets (determinism, resume, shards, merge, bad files) and the
//! classifiers (SVM training, model files, baselines, the shipped default model).

use rand::{RngExt, SeedableRng};
use recoil::Library;
use recoil::response::classify::forest::RandomForest;
use recoil::response::classify::knn::Knn;
use recoil::response::classify::svm::{SvmGrid, SvmModel, SvmParams};
use recoil::response::classify::{Classifier, ClassifyError, default_model};
use recoil::response::features::{FeatureLayout, FeatureSet, SMALL_FEATURES};
use recoil::training::dataset::{Dataset, DatasetError, GenerateOptions, Shard, generate, merge};
use recoil::training::respond::Responder;
use recoil::training::scenario::ScenarioDistribution;
use std::path::PathBuf;
use std::sync::OnceLock;

fn responder() -> &'static Responder {
    static R: OnceLock<Responder> = OnceLock::new();
    R.get_or_init(|| Responder::labeller(Library::embedded().unwrap()).unwrap())
}

/// One test's scratch folder under the system temp folder, removed when the test ends (passed
/// or failed), so repeated runs leave nothing behind.
struct Scratch(PathBuf);

impl Scratch {
    fn new(test: &str) -> Self {
        let dir =
            std::env::temp_dir().join(format!("recoil-learning-{}-{test}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Scratch(dir)
    }

    fn file(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    /// The reference run's bytes written to a file of this folder.
    fn reference(&self) -> PathBuf {
        let p = self.file("reference.jsonl");
        std::fs::write(&p, reference()).unwrap();
        p
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn options(count: u64, shard: Shard) -> GenerateOptions {
    GenerateOptions {
        count,
        seed: 21,
        shard,
        distribution: ScenarioDistribution::named("walk").unwrap(),
        resume: false,
    }
}

/// The 6-scenario reference run's bytes, made once.
fn reference() -> &'static [u8] {
    static R: OnceLock<Vec<u8>> = OnceLock::new();
    R.get_or_init(|| {
        let scratch = Scratch::new("reference");
        let p = scratch.file("reference.jsonl");
        generate(responder(), &options(6, Shard::ALL), &p, &|_, _| {}).unwrap();
        std::fs::read(&p).unwrap()
    })
}

#[test]
fn the_layout_names_every_term_and_the_small_vector_is_twenty_distinct_terms() {
    let layout = FeatureLayout::default();
    let names = layout.names();
    assert_eq!(names.len(), layout.len());
    assert_eq!(layout.len(), 3 * 68);
    let small = layout.indices(FeatureSet::Small).unwrap();
    assert_eq!(small.len(), SMALL_FEATURES.len());
    let mut unique = small.clone();
    unique.sort();
    unique.dedup();
    assert_eq!(unique.len(), 20);
    assert!(layout.indices_of(&["chest.v.q@0.2"]).is_err());
    assert!(FeatureLayout::with_slices(vec![0.2, 0.1]).is_err());
    assert!(FeatureLayout::with_slices(vec![f32::NAN]).is_err());
}

#[test]
fn scenario_sampling_is_a_pure_function_of_seed_and_index() {
    let lib = responder().library();
    let d = ScenarioDistribution::named("walk").unwrap();
    assert_eq!(d.sample(lib, 3, 17), d.sample(lib, 3, 17));
    assert_ne!(d.sample(lib, 3, 17), d.sample(lib, 3, 18));
    assert_ne!(d.sample(lib, 3, 17), d.sample(lib, 4, 17));
    let o = ScenarioDistribution::named("opponent-idle").unwrap();
    assert!(matches!(
        o.sample(lib, 0, 0).impact,
        recoil::physics::Impact::Opponent(_)
    ));
    assert!(ScenarioDistribution::named("moon").is_none());
}

#[test]
fn generation_is_deterministic_and_rows_hold_features_and_every_entry() {
    let scratch = Scratch::new("determinism");
    let (path, bytes) = (scratch.reference(), reference());
    let again = scratch.file("again.jsonl");
    generate(responder(), &options(6, Shard::ALL), &again, &|_, _| {}).unwrap();
    assert_eq!(
        &std::fs::read(&again).unwrap(),
        bytes,
        "same arguments, same bytes"
    );
    let d = Dataset::load(&path).unwrap();
    assert_eq!(d.rows.len(), 6);
    let entries = responder().library().entries.len();
    let layout = FeatureLayout::default();
    assert!(d.hits().count() >= 4, "most walk impacts hit");
    for (_, h) in d.hits() {
        assert_eq!(h.features.len(), layout.len());
        assert!(h.features.iter().all(|x| x.is_finite()));
        assert_eq!(h.exhaustive.len(), entries);
        assert_eq!(h.optimised.len(), entries);
        // The optimised search never beats the exhaustive one on whole frames by much, and
        // the label is the exhaustive optimum.
        let best = h.exhaustive[h.label()].error;
        assert!(h.exhaustive.iter().all(|a| a.error >= best));
        assert!(h.regret_of(h.label()) > -0.05);
    }
    // A second run onto the same file refuses without --resume.
    assert!(matches!(
        generate(responder(), &options(6, Shard::ALL), &path, &|_, _| {}),
        Err(DatasetError::Exists { .. })
    ));
}

#[test]
fn a_killed_run_resumes_to_the_same_bytes() {
    let bytes = reference();
    let scratch = Scratch::new("killed");
    let p = scratch.file("killed.jsonl");
    // What a kill leaves: the header, some rows out of order, a torn last line.
    let text = String::from_utf8(bytes.to_vec()).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let torn = &lines[2][..lines[2].len() / 2];
    std::fs::write(
        &p,
        format!("{}\n{}\n{}\n{torn}", lines[0], lines[4], lines[1]),
    )
    .unwrap();
    let mut o = options(6, Shard::ALL);
    o.resume = true;
    let s = generate(responder(), &o, &p, &|_, _| {}).unwrap();
    assert_eq!(s.computed, 4, "two rows were kept, four computed");
    assert_eq!(&std::fs::read(&p).unwrap(), bytes);
    // Resuming with other arguments is refused.
    let mut other = options(7, Shard::ALL);
    other.resume = true;
    assert!(matches!(
        generate(responder(), &other, &p, &|_, _| {}),
        Err(DatasetError::Mismatch(_))
    ));
}

#[test]
fn shards_merge_into_the_whole_run_and_overlaps_are_refused() {
    let scratch = Scratch::new("shards");
    let whole = Dataset::load(&scratch.reference()).unwrap();
    let (a, b) = (scratch.file("shard0.jsonl"), scratch.file("shard1.jsonl"));
    generate(
        responder(),
        &options(6, Shard { index: 0, of: 2 }),
        &a,
        &|_, _| {},
    )
    .unwrap();
    generate(
        responder(),
        &options(6, Shard { index: 1, of: 2 }),
        &b,
        &|_, _| {},
    )
    .unwrap();
    let (da, db) = (Dataset::load(&a).unwrap(), Dataset::load(&b).unwrap());
    assert_eq!(da.rows.len(), 3);
    let merged = merge(vec![da.clone(), db]).unwrap();
    assert_eq!(merged.rows, whole.rows);
    assert!(matches!(
        merge(vec![da.clone(), da]),
        Err(DatasetError::Mismatch(_))
    ));
    assert!(matches!(
        generate(
            responder(),
            &options(6, Shard { index: 2, of: 2 }),
            &scratch.file("bad.jsonl"),
            &|_, _| {}
        ),
        Err(DatasetError::BadShard { .. })
    ));
    assert!(matches!(
        generate(
            responder(),
            &options(u64::MAX, Shard::ALL),
            &scratch.file("huge.jsonl"),
            &|_, _| {}
        ),
        Err(DatasetError::BadCount(_))
    ));
    assert!(!Shard { index: 0, of: 0 }.holds(0));
}

#[test]
fn bad_dataset_files_are_typed_errors() {
    let bytes = reference();
    let text = String::from_utf8(bytes.to_vec()).unwrap();
    let scratch = Scratch::new("bad-files");
    let p = scratch.file("bad.jsonl");
    std::fs::write(&p, "").unwrap();
    assert!(matches!(Dataset::load(&p), Err(DatasetError::Empty { .. })));
    // An edited row in the middle fails its checksum.
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    lines[1] = lines[1].replacen("\"seed\":21", "\"seed\":22", 1);
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    assert!(matches!(
        Dataset::load(&p),
        Err(DatasetError::Corrupt { line: 2, .. })
    ));
    // A truncated file fails strict loading.
    std::fs::write(&p, &bytes[..bytes.len() - 10]).unwrap();
    assert!(matches!(
        Dataset::load(&p),
        Err(DatasetError::Corrupt { .. })
    ));
    // Another format version.
    let mut d = Dataset::load(&scratch.reference()).unwrap();
    d.header.version = 99;
    d.save(&p).unwrap();
    assert!(matches!(
        Dataset::load(&p),
        Err(DatasetError::Version { found: 99, .. })
    ));
    std::fs::write(&p, b"\x00\x01binary").unwrap();
    assert!(Dataset::load(&p).is_err());
    assert!(matches!(
        Dataset::load(&scratch.file("missing.jsonl")),
        Err(DatasetError::Io { .. })
    ));
}

/// Four well-separated classes in the small vector's terms, noise everywhere.
fn synthetic(n: usize, seed: u64) -> (Vec<Vec<f32>>, Vec<usize>) {
    let layout = FeatureLayout::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let small = layout.indices(FeatureSet::Small).unwrap();
    (0..n)
        .map(|i| {
            let label = i % 4;
            let mut x: Vec<f32> = (0..layout.len())
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            for (t, &k) in small.iter().enumerate() {
                x[k] += 20.0 * ((label >> (t % 2)) & 1) as f32;
            }
            (x, label * 3)
        })
        .unzip()
}

fn accuracy(c: &dyn Classifier, x: &[Vec<f32>], y: &[usize]) -> f64 {
    x.iter()
        .zip(y)
        .filter(|(x, y)| c.predict(x) == Some(**y))
        .count() as f64
        / x.len() as f64
}

#[test]
fn the_svm_learns_separable_classes_and_its_file_round_trips() {
    let layout = FeatureLayout::default();
    let (x, y) = synthetic(200, 1);
    let (tx, ty) = synthetic(100, 2);
    let grid = SvmGrid {
        c: vec![1.0, 10.0],
        gamma_scale: vec![1.0],
        degree: vec![2, 3],
        ..SvmGrid::default()
    };
    let (m, results) =
        SvmModel::train(&x, &y, &layout, FeatureSet::Small, "lib", 18, &grid).unwrap();
    assert_eq!(results.len(), 4);
    assert!(m.header.cv_accuracy > 0.95);
    assert!(accuracy(&m, &tx, &ty) > 0.95);
    let votes = m.rank(&tx[0]);
    assert!(
        votes.len() <= 4 && votes[0].1 == 3.0,
        "the winner wins its 3 pairs"
    );
    assert_eq!(
        votes.iter().map(|v| v.1).sum::<f32>(),
        6.0,
        "6 pairwise votes"
    );
    // Deterministic, and the file is lossless.
    let (again, _) = SvmModel::train(&x, &y, &layout, FeatureSet::Small, "lib", 18, &grid).unwrap();
    let text = m.to_text().unwrap();
    assert_eq!(again.to_text().unwrap(), text);
    let loaded = SvmModel::from_text(text.as_bytes()).unwrap();
    for v in &tx {
        assert_eq!(loaded.rank(v), m.rank(v));
        assert_eq!(m.rank(v), m.libsvm_votes(v), "dense prediction = LIBSVM's");
    }
    // Bad input.
    assert!(m.rank(&vec![f32::NAN; layout.len()]).is_empty());
    assert!(matches!(
        loaded.check_compatible(&layout, "another"),
        Err(ClassifyError::Library { .. })
    ));
    assert!(
        loaded
            .check_compatible(&FeatureLayout::with_slices(vec![0.0, 0.1]).unwrap(), "lib")
            .is_err()
    );
    assert!(matches!(
        SvmModel::from_text(b"garbage"),
        Err(ClassifyError::Corrupt(_))
    ));
    assert!(matches!(
        SvmModel::from_text(&text.as_bytes()[..text.len() / 2]),
        Err(ClassifyError::Corrupt(_))
    ));
    let newer = text.replacen("\"version\":1", "\"version\":7", 1);
    assert!(matches!(
        SvmModel::from_text(newer.as_bytes()),
        Err(ClassifyError::Version { found: 7, .. })
    ));
    let mut bad = x.clone();
    bad[3][0] = f32::NAN;
    assert!(matches!(
        SvmModel::train(&bad, &y, &layout, FeatureSet::Full, "lib", 18, &grid),
        Err(ClassifyError::NonFinite(3))
    ));
    assert!(matches!(
        SvmModel::train(&[], &[], &layout, FeatureSet::Full, "lib", 18, &grid),
        Err(ClassifyError::Empty)
    ));
    let single = SvmGrid::single(
        SvmParams {
            c: 1.0,
            gamma: 0.05,
            degree: 2,
            coef0: 1.0,
        },
        20,
    );
    let (one, r) = SvmModel::train(&x, &y, &layout, FeatureSet::Small, "lib", 18, &single).unwrap();
    assert!(r.is_empty() && one.header.cv_accuracy.is_nan());
}

#[test]
fn the_baselines_learn_separable_classes() {
    let layout = FeatureLayout::default();
    let (x, y) = synthetic(200, 3);
    let (tx, ty) = synthetic(100, 4);
    let knn = Knn::train(&x, &y, &layout, FeatureSet::Small, 5).unwrap();
    assert!(accuracy(&knn, &tx, &ty) > 0.95);
    let forest = RandomForest::train(&x, &y, &layout, FeatureSet::Small, 20, 7).unwrap();
    assert!(accuracy(&forest, &tx, &ty) > 0.9);
    let again = RandomForest::train(&x, &y, &layout, FeatureSet::Small, 20, 7).unwrap();
    for v in &tx {
        assert_eq!(
            forest.predict(v),
            again.predict(v),
            "a fixed seed makes the forest deterministic"
        );
    }
}

#[test]
fn the_shipped_model_fits_the_embedded_library_and_drives_the_pipeline() {
    let model = default_model().unwrap();
    let lib = responder().library().clone();
    model
        .check_compatible(
            &recoil::runtime::ReactorConfig::default().features,
            &lib.fingerprint(),
        )
        .unwrap();
    assert!(model.header.examples >= 5500);
    let scenario = ScenarioDistribution::named("walk")
        .unwrap()
        .sample(&lib, 0, 1);
    let r = Responder::new(
        lib,
        Box::new(recoil::runtime::DefaultSelector::with_model(model, 1)),
        recoil::runtime::ReactorConfig::default(),
    )
    .unwrap();
    let response = r.respond(&scenario).unwrap();
    let reaction = response.reaction.expect("the ball hits");
    assert!(!reaction.votes.is_empty());
    assert_eq!(
        reaction.entry, reaction.votes[0].0,
        "top-1 aligns the most-voted entry"
    );
}

/// The shipped model's prediction (support vectors and coefficients stored in f32) votes as
/// LIBSVM's own decision values do, on 1000 seeded vectors spread over its standardised range.
#[test]
fn the_shipped_models_dense_votes_are_libsvms() {
    let model = default_model().unwrap();
    let layout = recoil::runtime::ReactorConfig::default().features;
    let s = &model.header.standardiser;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut winners = std::collections::BTreeSet::new();
    for _ in 0..1000 {
        let mut x = vec![0.0f32; layout.len()];
        for (k, &i) in s.indices.iter().enumerate() {
            x[i] = s.mean[k] + rng.random_range(-2.5f32..2.5) / s.inv_std[k];
        }
        let votes = model.rank(&x);
        assert_eq!(votes, model.libsvm_votes(&x));
        winners.insert(votes[0].0);
    }
    assert!(
        winners.len() >= 3,
        "the vectors reach several classes: {winners:?}"
    );
}
