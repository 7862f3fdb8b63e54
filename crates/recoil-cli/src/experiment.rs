//! `recoil experiment`: the paper's accuracy experiments on our data.

use crate::learn::{bar, distribution, train_svm};
use anyhow::{Context, Result};
use recoil::Library;
use recoil::response::classify::Classifier;
use recoil::response::classify::forest::{DEFAULT_TREES, RandomForest};
use recoil::response::classify::knn::{DEFAULT_K, Knn};
use recoil::response::features::FeatureSet;
use recoil::training::dataset::{Dataset, GenerateOptions, Shard, generate};
use recoil::training::evaluate::{Evaluation, evaluate, examples, select_features};
use recoil::training::respond::Responder;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// Fraction of random scenarios expected to hit; datasets draw `examples / HIT_RATE` scenarios.
pub const HIT_RATE: f64 = 0.85;

/// Seeds of the experiment's datasets (one stream each, so no scenario is in two sets).
const SEED_WALK_TRAIN: u64 = 1;
const SEED_WALK_TEST: u64 = 2;
const SEED_IDLE_TRAIN: u64 = 3;
const SEED_IDLE_TEST: u64 = 4;
const SEED_OPPONENT_TEST: u64 = 5;

/// `recoil experiment select-features`.
pub fn cmd_select(library: &Library, data: &Path, size: usize, json: bool) -> Result<()> {
    let responder = Responder::labeller(library.clone())?;
    let d = Dataset::load(data)?;
    d.check_compatible(&responder)?;
    let (x, y) = examples(&d);
    let bar = bar(size as u64, "terms", json);
    let chosen = select_features(&x, &y, &d.header.layout, size, &|n| {
        bar.set_position(n as u64)
    });
    bar.finish_and_clear();
    let value = json!(
        chosen
            .iter()
            .map(|(n, a)| json!({"term": n, "accuracy": a}))
            .collect::<Vec<_>>()
    );
    crate::report(json, value, || {
        chosen
            .iter()
            .enumerate()
            .map(|(i, (n, a))| format!("{:>2}. {n:<24} k-NN accuracy {:.1} %", i + 1, a * 100.0))
            .collect::<Vec<_>>()
            .join("\n")
    })
}

/// One of the experiment's datasets.
struct Set {
    name: &'static str,
    base: &'static str,
    opponent: bool,
    seed: u64,
    /// Labelled scenarios wanted.
    examples: usize,
}

/// The dataset `set` in `dir`: generated (or resumed) when missing.
fn dataset(responder: &Responder, dir: &Path, set: Set, json: bool) -> Result<Dataset> {
    let Set {
        name,
        base,
        opponent,
        seed,
        examples,
    } = set;
    let count = (examples as f64 / HIT_RATE).ceil() as u64;
    let path: PathBuf = dir.join(format!("{name}-s{seed}-n{count}.jsonl"));
    let options = GenerateOptions {
        count,
        seed,
        shard: Shard::ALL,
        distribution: distribution(base, opponent)?,
        resume: true,
    };
    // A finished file is read once; a missing or partial one is generated (resumed), then read.
    let existing = Dataset::load(&path).ok();
    if let Some(d) = &existing
        && d.header.labeller != recoil::training::dataset::labeller_hash(responder)
    {
        anyhow::bail!(
            "{} was labelled with other settings (window, search or physics): remove it to regenerate",
            path.display()
        );
    }
    let d = match existing {
        Some(d) if d.rows.len() as u64 == count => d,
        _ => {
            let b = bar(count, &format!("{name} scenarios"), json);
            generate(responder, &options, &path, &|done, total| {
                b.set_length(total as u64);
                b.set_position(done as u64);
            })?;
            b.finish_and_clear();
            Dataset::load(&path)?
        }
    };
    d.check_compatible(responder)?;
    Ok(d)
}

/// The first `n` hits of `d` (scenario order), as a dataset.
fn first_hits(d: &Dataset, n: usize) -> Dataset {
    let mut out = d.clone();
    let mut kept = 0;
    out.rows.retain(|r| {
        let keep = r.hit.is_some() && kept < n;
        kept += usize::from(keep);
        keep
    });
    out
}

fn cell(e: &Evaluation) -> Value {
    json!({
        "n_test": e.n,
        "accuracy": e.accuracy,
        "tie_accuracy": e.tie_accuracy,
        "regret_median": e.regret_median,
        "regret_p95": e.regret_p95,
        "predict_us_median": e.predict_us_median,
    })
}

/// `recoil experiment accuracy`.
pub fn cmd_accuracy(
    library: &Library,
    out: &Path,
    train: usize,
    small_train: usize,
    test: usize,
    json: bool,
) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let responder = Responder::labeller(library.clone())?;
    let idle_train = train.min(crate::experiment::IDLE_TRAIN_EXAMPLES);
    let opponent_test = test.min(crate::experiment::OPPONENT_TEST_EXAMPLES);
    let walk_train = dataset(
        &responder,
        out,
        Set {
            name: "walk-train",
            base: "walk",
            opponent: false,
            seed: SEED_WALK_TRAIN,
            examples: train,
        },
        json,
    )?;
    let walk_test = dataset(
        &responder,
        out,
        Set {
            name: "walk-test",
            base: "walk",
            opponent: false,
            seed: SEED_WALK_TEST,
            examples: test,
        },
        json,
    )?;
    let idle_test = dataset(
        &responder,
        out,
        Set {
            name: "idle-test",
            base: "idle",
            opponent: false,
            seed: SEED_IDLE_TEST,
            examples: test,
        },
        json,
    )?;
    let opponent = dataset(
        &responder,
        out,
        Set {
            name: "opponent-walk-test",
            base: "walk",
            opponent: true,
            seed: SEED_OPPONENT_TEST,
            examples: opponent_test,
        },
        json,
    )?;
    let idle_trainset = dataset(
        &responder,
        out,
        Set {
            name: "idle-train",
            base: "idle",
            opponent: false,
            seed: SEED_IDLE_TRAIN,
            examples: idle_train,
        },
        json,
    )?;

    let sizes = [small_train, train];
    let sets = [FeatureSet::Small, FeatureSet::Full];
    let b = bar((sizes.len() * sets.len() + 3) as u64, "models", json);
    let mut cells = Vec::new();
    let mut full_model = None;
    for &n in &sizes {
        let subset = first_hits(&walk_train, n);
        for &set in &sets {
            let t = std::time::Instant::now();
            let model = train_svm(library, &subset, set, None)?;
            let train_s = t.elapsed().as_secs_f64();
            let e = evaluate(&model, &walk_test, library);
            cells.push(crate::merge(
                json!({
                    "train_size": subset.hits().count(),
                    "features": set.name(),
                    "params": model.header.params,
                    "cv_accuracy": model.header.cv_accuracy,
                    "support_vectors": model.support_vectors(),
                    "train_s": train_s,
                }),
                cell(&e),
            ));
            if n == train && set == FeatureSet::Full {
                full_model = Some((model, e));
            }
            b.inc(1);
        }
    }
    let (model, full_eval) = full_model.context("no full-vector cell")?;
    let walk_on_idle = evaluate(&model, &idle_test, library);
    let idle_model = train_svm(library, &idle_trainset, FeatureSet::Full, None)?;
    let idle_on_idle = evaluate(&idle_model, &idle_test, library);
    b.inc(1);
    let on_opponent = evaluate(&model, &opponent, library);
    // Baselines on the large full-vector cell.
    let (x, y) = examples(&first_hits(&walk_train, train));
    let layout = &walk_train.header.layout;
    let knn = Knn::train(&x, &y, layout, FeatureSet::Full, DEFAULT_K)?;
    b.inc(1);
    let forest = RandomForest::train(&x, &y, layout, FeatureSet::Full, DEFAULT_TREES, 0)?;
    b.inc(1);
    b.finish_and_clear();
    let baselines: Vec<Value> = [&knn as &dyn Classifier, &forest]
        .iter()
        .map(|c| {
            crate::merge(
                json!({"classifier": c.name()}),
                cell(&evaluate(*c, &walk_test, library)),
            )
        })
        .collect();
    let near_ties = walk_test.info().near_ties;
    let value = json!({
        "cells": cells,
        "per_strategy": full_eval.per_strategy,
        "walk_to_idle": {
            "walk_trained": cell(&walk_on_idle),
            "idle_trained": crate::merge(json!({"train_size": idle_trainset.hits().count()}), cell(&idle_on_idle)),
            "gap_points": (idle_on_idle.accuracy - walk_on_idle.accuracy) * 100.0,
        },
        "opponent": cell(&on_opponent),
        "baselines": baselines,
        "label_noise_near_ties": near_ties,
    });
    write(
        out,
        "accuracy.json",
        serde_json::to_string_pretty(&value)?.as_bytes(),
    )?;
    figures(out, &value, &walk_train, library)?;
    crate::report(json, value.clone(), || text_table(&value, out))
}

/// Idle training examples of the walk → idle comparison.
pub const IDLE_TRAIN_EXAMPLES: usize = 1500;
/// Opponent impacts tested.
pub const OPPONENT_TEST_EXAMPLES: usize = 500;

fn write(dir: &Path, name: &str, bytes: &[u8]) -> Result<()> {
    crate::write_file(&dir.join(name), bytes)
}

fn pct(v: &Value) -> String {
    format!("{:5.1} %", v.as_f64().unwrap_or(f64::NAN) * 100.0)
}

fn text_table(v: &Value, out: &Path) -> String {
    let mut t = String::from("train  vector  accuracy  tie-aware  regret median  regret p95\n");
    for c in v["cells"].as_array().into_iter().flatten() {
        t += &format!(
            "{:>5}  {:<6}  {}  {:>9}  {:>13}  {:>10}\n",
            c["train_size"],
            c["features"].as_str().unwrap_or(""),
            pct(&c["accuracy"]),
            pct(&c["tie_accuracy"]),
            pct(&c["regret_median"]),
            pct(&c["regret_p95"])
        );
    }
    t += "per strategy (large full cell):\n";
    for (s, sc) in v["per_strategy"].as_object().into_iter().flatten() {
        t += &format!("  {s:<14} n {:>4}  {}\n", sc["n"], pct(&sc["accuracy"]));
    }
    let w = &v["walk_to_idle"];
    t += &format!(
        "idle test: walk-trained {}, idle-trained {} (gap {:.1} points)\n",
        pct(&w["walk_trained"]["accuracy"]),
        pct(&w["idle_trained"]["accuracy"]),
        w["gap_points"].as_f64().unwrap_or(f64::NAN)
    );
    t += &format!(
        "opponent impacts (walk-trained): {}, regret median {}\n",
        pct(&v["opponent"]["accuracy"]),
        pct(&v["opponent"]["regret_median"])
    );
    for b in v["baselines"].as_array().into_iter().flatten() {
        t += &format!(
            "baseline {:<7} {}, regret median {}\n",
            b["classifier"].as_str().unwrap_or(""),
            pct(&b["accuracy"]),
            pct(&b["regret_median"])
        );
    }
    t += &format!(
        "label noise: best and second-best entries within 1 % of D in {} of test scenarios\n",
        pct(&v["label_noise_near_ties"])
    );
    t += &format!(
        "wrote {}/accuracy.json, accuracy.png, figure3.png",
        out.display()
    );
    t
}

/// Terms of the Figure 3 scatter (the paper plots a few trunk velocities).
const SCATTER_TERMS: [&str; 3] = ["chest.v.x@0.2", "chest.v.z@0.2", "pelvis.v.y@0.2"];

fn figures(out: &Path, v: &Value, train: &Dataset, library: &Library) -> Result<()> {
    let cells: Vec<&Value> = v["cells"].as_array().into_iter().flatten().collect();
    let groups: Vec<String> = cells
        .iter()
        .map(|c| {
            format!(
                "{} × {}",
                c["train_size"],
                c["features"].as_str().unwrap_or("")
            )
        })
        .collect();
    let get = |k: &str| {
        cells
            .iter()
            .map(|c| c[k].as_f64().unwrap_or(0.0))
            .collect::<Vec<_>>()
    };
    let png = recoil::plots::bars_png(
        "SVM accuracy vs the exhaustive label (walk test set)",
        &groups,
        &[
            ("accuracy".to_string(), get("accuracy")),
            (
                "1 − p95 regret".to_string(),
                get("regret_p95").iter().map(|r| 1.0 - r).collect(),
            ),
        ],
    )?;
    write(out, "accuracy.png", &png)?;
    let layout = &train.header.layout;
    let idx = layout.indices_of(&SCATTER_TERMS)?;
    let strategies: Vec<String> = recoil::library::Strategy::ALL
        .iter()
        .map(|s| s.name().to_string())
        .collect();
    let points: Vec<(Vec<f32>, usize)> = train
        .hits()
        .map(|(_, h)| {
            let s = library.entries[h.label()].strategy;
            (
                idx.iter().map(|&i| h.features[i]).collect(),
                recoil::library::Strategy::ALL
                    .iter()
                    .position(|x| *x == s)
                    .unwrap_or(0),
            )
        })
        .collect();
    let names: Vec<String> = SCATTER_TERMS.iter().map(|s| s.to_string()).collect();
    write(
        out,
        "figure3.png",
        &recoil::plots::scatter_png(&names, &points, &strategies)?,
    )
}
