//! The learning commands: generate, dataset merge/info, train, evaluate, experiment.

use anyhow::{Context, Result, bail};
use recoil::Library;
use recoil::response::classify::svm::{SvmGrid, SvmModel};
use recoil::response::features::FeatureSet;
use recoil::training::dataset::{Dataset, GenerateOptions, Shard, generate, merge};
use recoil::training::evaluate::{evaluate, examples};
use recoil::training::respond::Responder;
use recoil::training::scenario::ScenarioDistribution;
use serde_json::json;
use std::path::{Path, PathBuf};

/// A progress bar with rate and ETA (hidden for JSON output).
pub fn bar(len: u64, what: &str, hidden: bool) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    bar.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{{bar:40}} {{pos}}/{{len}} {what}, {{per_sec}}, {{elapsed}} elapsed, {{eta}} left"
        ))
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    if hidden {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    bar
}

/// The distribution name for `--base` and `--opponent`.
pub fn distribution(base: &str, opponent: bool) -> Result<ScenarioDistribution> {
    let name = if opponent {
        format!("opponent-{base}")
    } else {
        base.to_string()
    };
    ScenarioDistribution::named(&name)
        .with_context(|| format!("unknown scenario distribution {name:?}"))
}

/// `recoil generate`.
#[allow(clippy::too_many_arguments)]
pub fn cmd_generate(
    library: &Library,
    count: u64,
    seed: u64,
    base: &str,
    opponent: bool,
    out: &Path,
    shard: &str,
    resume: bool,
    json: bool,
) -> Result<()> {
    let shard = Shard::parse(shard).with_context(|| format!("--shard {shard:?} is not i/n"))?;
    let responder = Responder::labeller(library.clone())?;
    let options = GenerateOptions {
        count,
        seed,
        shard,
        distribution: distribution(base, opponent)?,
        resume,
    };
    let bar = bar(0, "scenarios", json);
    let summary = generate(&responder, &options, out, &|done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })?;
    bar.finish_and_clear();
    let value = serde_json::to_value(summary)?;
    crate::report(json, value, || {
        format!(
            "{}: {} rows ({} hits), {} labelled now in {:.1} s ({:.1} per second)",
            out.display(),
            summary.rows,
            summary.hits,
            summary.computed,
            summary.seconds,
            summary.computed as f64 / summary.seconds.max(1e-9)
        )
    })
}

/// `recoil dataset merge`.
pub fn cmd_merge(files: &[PathBuf], out: &Path, json: bool) -> Result<()> {
    let parts = files
        .iter()
        .map(|f| Dataset::load(f))
        .collect::<Result<Vec<_>, _>>()?;
    let merged = merge(parts)?;
    merged.save(out)?;
    crate::report(
        json,
        json!({"output": out.display().to_string(), "rows": merged.rows.len()}),
        || format!("wrote {} ({} rows)", out.display(), merged.rows.len()),
    )
}

/// `recoil dataset info`.
pub fn cmd_info(file: &Path, json: bool) -> Result<()> {
    let d = Dataset::load(file)?;
    let info = d.info();
    let value = serde_json::to_value(&info)?;
    crate::report(json, value, || {
        let mut t = format!(
            "{}: {} rows, {} hits, {} misses; best and second-best within 1 %: {:.1} %\n",
            file.display(),
            info.rows,
            info.hits,
            info.misses,
            info.near_ties * 100.0
        );
        for (name, n) in &info.per_label {
            t += &format!("  {name:<28} {n:>6}\n");
        }
        t.trim_end().to_string()
    })
}

/// Loads the dataset `file` and checks it against the library.
fn load_data(library: &Library, file: &Path) -> Result<(Responder, Dataset)> {
    let responder = Responder::labeller(library.clone())?;
    let d = Dataset::load(file)?;
    d.check_compatible(&responder)?;
    if d.hits().next().is_none() {
        bail!(
            "{}: no labelled scenario (every striker missed)",
            file.display()
        );
    }
    Ok((responder, d))
}

/// Trains an SVM on `data` (first `limit` hits).
pub fn train_svm(
    library: &Library,
    data: &Dataset,
    set: FeatureSet,
    limit: Option<usize>,
) -> Result<SvmModel> {
    let (mut x, mut y) = examples(data);
    if let Some(n) = limit {
        x.truncate(n);
        y.truncate(n);
    }
    let (model, _) = SvmModel::train(
        &x,
        &y,
        &data.header.layout,
        set,
        &library.fingerprint(),
        library.entries.len(),
        &SvmGrid::default(),
    )?;
    Ok(model)
}

/// `recoil train`.
pub fn cmd_train(
    library: &Library,
    data: &Path,
    set: FeatureSet,
    out: &Path,
    json: bool,
) -> Result<()> {
    let (_, d) = load_data(library, data)?;
    let start = std::time::Instant::now();
    let model = train_svm(library, &d, set, None)?;
    crate::write_file(out, model.to_text()?.as_bytes())?;
    let h = &model.header;
    let value = json!({
        "output": out.display().to_string(),
        "examples": h.examples,
        "features": set.name(),
        "terms": h.standardiser.indices.len(),
        "params": h.params,
        "cv_accuracy": h.cv_accuracy,
        "support_vectors": model.support_vectors(),
        "seconds": start.elapsed().as_secs_f64(),
    });
    crate::report(json, value, || {
        format!(
            "wrote {}: {} examples, {} vector ({} terms), C {} γ {:.4} d {} coef0 {}, cross-validated accuracy {:.1} %, {} support vectors, {:.1} s",
            out.display(),
            h.examples,
            set.name(),
            h.standardiser.indices.len(),
            h.params.c,
            h.params.gamma,
            h.params.degree,
            h.params.coef0,
            h.cv_accuracy * 100.0,
            model.support_vectors(),
            start.elapsed().as_secs_f64()
        )
    })
}

/// The model in `path`, or the shipped default; checked against the library.
pub fn load_model(library: &Library, path: Option<&Path>) -> Result<SvmModel> {
    let model = match path {
        Some(p) => {
            let bytes = std::fs::read(p).with_context(|| format!("cannot read {}", p.display()))?;
            SvmModel::from_text(&bytes).with_context(|| p.display().to_string())?
        }
        None => recoil::response::classify::default_model()?,
    };
    model.check_compatible(
        &recoil::runtime::ReactorConfig::default().features,
        &library.fingerprint(),
    )?;
    Ok(model)
}

/// `recoil evaluate`.
pub fn cmd_evaluate(
    library: &Library,
    model: Option<&Path>,
    data: &Path,
    json: bool,
) -> Result<()> {
    let model = load_model(library, model)?;
    let (_, d) = load_data(library, data)?;
    let e = evaluate(&model, &d, library);
    let value = serde_json::to_value(&e)?;
    crate::report(json, value, || {
        let mut t = format!(
            "{} scenarios: accuracy {:.1} % (tie-aware {:.1} %), regret median {:.1} %, p95 {:.1} %, prediction {:.1} µs\n",
            e.n,
            e.accuracy * 100.0,
            e.tie_accuracy * 100.0,
            e.regret_median * 100.0,
            e.regret_p95 * 100.0,
            e.predict_us_median
        );
        for (s, sc) in &e.per_strategy {
            t += &format!("  {s:<14} {:>5}  {:>5.1} %\n", sc.n, sc.accuracy * 100.0);
        }
        t.trim_end().to_string()
    })
}
