//! Labelled datasets: for each scenario, pass 1, the full feature vector, and every entry's
//! exhaustive and optimised alignment (the label is the exhaustive optimum's entry).
//!
//! File format (text, one record per line, each line `CHECK JSON` where CHECK is the FNV-1a
//! 64-bit hash of JSON in 16 hex digits): the first line is the [`DatasetHeader`], every other
//! line a [`Row`]. Generation appends rows as they finish (in any order) and flushes each, so a
//! killed run loses at most the line being written; `--resume` drops such a torn last line and
//! computes only the missing indices; a finished run rewrites the file in index order, so the
//! same arguments give the same bytes.

use crate::library::Library;
use crate::physics::simulate::Scenario;
use crate::response::features::FeatureLayout;
use crate::training::respond::{Labelled, Responder, ResponseError};
use crate::training::scenario::ScenarioDistribution;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// First word of a dataset header.
pub const DATASET_FORMAT: &str = "recoil-dataset";
/// Version of the dataset format (and of what a row means).
pub const DATASET_VERSION: u32 = 1;
/// Most scenarios one generation run may label (≈ 6 days on 2 cores): a larger count is a
/// typo, not a plan, and would only spin.
pub const MAX_COUNT: u64 = 10_000_000;

/// Why a dataset could not be made, read or merged.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: the file is empty")]
    Empty { path: PathBuf },
    #[error("{path} line {line}: {why}")]
    Corrupt {
        path: PathBuf,
        line: usize,
        why: String,
    },
    #[error("{path}: dataset format version {found}; this build reads version {expected}")]
    Version {
        path: PathBuf,
        found: u32,
        expected: u32,
    },
    #[error("{0}")]
    Mismatch(String),
    #[error("a record could not be written as JSON: {0}")]
    Serialise(String),
    #[error("{path} exists: pass --resume to continue it, or remove it")]
    Exists { path: PathBuf },
    #[error("--count {0} is more than the {MAX_COUNT} scenarios one run may label")]
    BadCount(u64),
    #[error("shard {index}/{of} is not a shard (want 0 ≤ i < n)")]
    BadShard { index: usize, of: usize },
    #[error(transparent)]
    Response(#[from] ResponseError),
}

/// Which scenario indices a file holds: those with `index % of == shard`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: usize,
    pub of: usize,
}

impl Shard {
    /// The whole run.
    pub const ALL: Shard = Shard { index: 0, of: 1 };

    /// Parses `i/n`.
    pub fn parse(text: &str) -> Option<Shard> {
        let (i, n) = text.split_once('/')?;
        Some(Shard {
            index: i.trim().parse().ok()?,
            of: n.trim().parse().ok()?,
        })
    }

    /// Whether scenario `i` belongs here (never, for a shard of nothing).
    pub fn holds(&self, i: u64) -> bool {
        self.of > 0 && i % self.of as u64 == self.index as u64
    }
}

/// One generation run a file holds rows of.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Part {
    pub seed: u64,
    pub count: u64,
    pub shard: Shard,
}

/// The first line of a dataset file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetHeader {
    pub format: String,
    pub version: u32,
    pub layout: FeatureLayout,
    /// [`Library::fingerprint`].
    pub library: String,
    /// Entry names, in label order.
    pub entries: Vec<String>,
    /// FNV-1a of the labeller's settings (window, search, physics): rows made with other
    /// settings mean something else.
    pub labeller: String,
    pub distribution: ScenarioDistribution,
    pub parts: Vec<Part>,
}

/// One scenario of a dataset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub seed: u64,
    pub index: u64,
    pub scenario: Scenario,
    /// `None`: the striker missed.
    pub hit: Option<Labelled>,
}

/// A whole dataset in memory.
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    pub header: DatasetHeader,
    /// In (seed, index) order.
    pub rows: Vec<Row>,
}

use crate::hash::fnv1a as fnv;

/// `value` as one checked line.
fn line<T: Serialize>(value: &T) -> Result<String, DatasetError> {
    let json = serde_json::to_string(value).map_err(|e| DatasetError::Serialise(e.to_string()))?;
    Ok(format!("{:016x} {json}\n", fnv(json.as_bytes())))
}

/// The JSON of one checked line, or why not.
fn unchecked(text: &str) -> Result<&str, String> {
    let (check, json) = text
        .split_once(' ')
        .ok_or_else(|| "no checksum".to_string())?;
    let want = u64::from_str_radix(check, 16).map_err(|_| "bad checksum".to_string())?;
    if fnv(json.as_bytes()) != want {
        return Err("checksum mismatch (torn or edited line)".into());
    }
    Ok(json)
}

/// How rows are labelled: scenarios played on the runtime (live features to the decision,
/// the look-ahead world's track for the alignment).
pub const LABELLER: &str = "runtime stage, look-ahead track";

/// The labeller's settings hash of `responder` (with the alignment code's version).
pub fn labeller_hash(responder: &Responder) -> String {
    let c = &responder.reactor.config;
    let json = serde_json::to_string(&(
        crate::response::align::ALIGNMENT_VERSION,
        LABELLER,
        &c.physics,
        &c.pass1_gains,
        &c.foresight_physics,
        &c.window,
        &c.search,
        c.decision_s,
        c.min_reaction_s,
        c.search_span_s,
        c.join_lead_s,
        c.min_tail_s,
    ))
    // Plain numbers and structs always serialise; an empty string would still hash alike.
    .unwrap_or_default();
    format!("{:016x}", fnv(json.as_bytes()))
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> DatasetError + '_ {
    move |source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// What a file holds, read leniently: with `torn_ok`, a bad last line is dropped (and the
/// byte length of the good part returned) instead of failing.
fn read(path: &Path, torn_ok: bool) -> Result<(Dataset, usize), DatasetError> {
    let text = std::fs::read(path).map_err(io(path))?;
    let text = String::from_utf8(text).map_err(|_| DatasetError::Corrupt {
        path: path.to_path_buf(),
        line: 1,
        why: "not UTF-8 text".into(),
    })?;
    let corrupt = |line: usize, why: String| DatasetError::Corrupt {
        path: path.to_path_buf(),
        line,
        why,
    };
    let mut lines = text.split_inclusive('\n');
    let first = lines.next().ok_or(DatasetError::Empty {
        path: path.to_path_buf(),
    })?;
    let json = unchecked(first.trim_end()).map_err(|w| corrupt(1, w))?;
    let value: serde_json::Value =
        serde_json::from_str(json).map_err(|e| corrupt(1, e.to_string()))?;
    if value.get("format").and_then(|f| f.as_str()) != Some(DATASET_FORMAT) {
        return Err(corrupt(1, format!("not a {DATASET_FORMAT} header")));
    }
    let version = value.get("version").and_then(|v| v.as_u64()).unwrap_or(0) as u32;
    if version != DATASET_VERSION {
        return Err(DatasetError::Version {
            path: path.to_path_buf(),
            found: version,
            expected: DATASET_VERSION,
        });
    }
    let header: DatasetHeader =
        serde_json::from_value(value).map_err(|e| corrupt(1, e.to_string()))?;
    let mut good = first.len();
    let mut rows = Vec::new();
    let all: Vec<&str> = lines.collect();
    for (k, l) in all.iter().enumerate() {
        let parsed = if l.ends_with('\n') {
            unchecked(l.trim_end())
                .and_then(|j| serde_json::from_str::<Row>(j).map_err(|e| e.to_string()))
        } else {
            Err("truncated line".to_string())
        };
        match parsed {
            Ok(row) => {
                rows.push(row);
                good += l.len();
            }
            Err(_) if torn_ok && k + 1 == all.len() => break,
            Err(why) => return Err(corrupt(k + 2, why)),
        }
    }
    Ok((Dataset { header, rows }, good))
}

impl Dataset {
    /// Reads and checks a dataset file (every line's checksum, the version).
    pub fn load(path: &Path) -> Result<Dataset, DatasetError> {
        let (mut d, _) = read(path, false)?;
        d.rows.sort_by_key(|r| (r.seed, r.index));
        Ok(d)
    }

    /// Writes the dataset (header, then rows in order) to `path`, atomically.
    pub fn save(&self, path: &Path) -> Result<(), DatasetError> {
        let tmp = path.with_extension("tmp");
        let mut out = String::new();
        out.push_str(&line(&self.header)?);
        for r in &self.rows {
            out.push_str(&line(r)?);
        }
        std::fs::write(&tmp, out).map_err(io(&tmp))?;
        std::fs::rename(&tmp, path).map_err(io(path))
    }

    /// The rows that hit, with their labelled data.
    pub fn hits(&self) -> impl Iterator<Item = (&Row, &Labelled)> {
        self.rows
            .iter()
            .filter_map(|r| r.hit.as_ref().map(|h| (r, h)))
    }

    /// Errors unless `self` was made for this library and labeller.
    pub fn check_compatible(&self, responder: &Responder) -> Result<(), DatasetError> {
        let lib = responder.library();
        if self.header.library != lib.fingerprint() {
            return Err(DatasetError::Mismatch(format!(
                "the dataset was labelled on library {}, not this one ({})",
                self.header.library,
                lib.fingerprint()
            )));
        }
        responder
            .reactor
            .config
            .features
            .check(&self.header.layout)
            .map_err(|e| DatasetError::Mismatch(e.to_string()))
    }
}

/// Joins datasets of the same version, layout, library, labeller and distribution; refuses
/// rows that appear twice (the same seed and index in two files).
pub fn merge(parts: Vec<Dataset>) -> Result<Dataset, DatasetError> {
    let mut it = parts.into_iter();
    let mut out = it
        .next()
        .ok_or_else(|| DatasetError::Mismatch("nothing to merge".into()))?;
    let mut seen: BTreeSet<(u64, u64)> = out.rows.iter().map(|r| (r.seed, r.index)).collect();
    for d in it {
        let (a, b) = (&out.header, &d.header);
        for (what, same) in [
            ("feature layout", a.layout == b.layout),
            ("library", a.library == b.library),
            ("labeller settings", a.labeller == b.labeller),
            ("scenario distribution", a.distribution == b.distribution),
        ] {
            if !same {
                return Err(DatasetError::Mismatch(format!(
                    "the datasets differ in their {what}"
                )));
            }
        }
        for r in d.rows {
            if !seen.insert((r.seed, r.index)) {
                return Err(DatasetError::Mismatch(format!(
                    "scenario {} of seed {} is in two datasets (overlapping seeds or shards)",
                    r.index, r.seed
                )));
            }
            out.rows.push(r);
        }
        out.header.parts.extend(d.header.parts);
    }
    out.rows.sort_by_key(|r| (r.seed, r.index));
    Ok(out)
}

/// What to generate.
#[derive(Clone, Debug, PartialEq)]
pub struct GenerateOptions {
    pub count: u64,
    pub seed: u64,
    pub shard: Shard,
    pub distribution: ScenarioDistribution,
    /// Continue an existing file instead of refusing it.
    pub resume: bool,
}

/// What a generation run did.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct GenerateSummary {
    /// Rows in the file now.
    pub rows: usize,
    /// Of which hit.
    pub hits: usize,
    /// Rows computed by this run (the rest were already there).
    pub computed: usize,
    pub seconds: f64,
}

/// Labels `options.count` scenarios of the distribution (those of the shard) into `path`, in
/// parallel, calling `progress(done, total)` after each; see the module docs for resuming.
pub fn generate(
    responder: &Responder,
    options: &GenerateOptions,
    path: &Path,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<GenerateSummary, DatasetError> {
    let start = std::time::Instant::now();
    let shard = options.shard;
    if shard.of == 0 || shard.index >= shard.of {
        return Err(DatasetError::BadShard {
            index: shard.index,
            of: shard.of,
        });
    }
    if options.count > MAX_COUNT {
        return Err(DatasetError::BadCount(options.count));
    }
    let lib: &Library = responder.library();
    let header = DatasetHeader {
        format: DATASET_FORMAT.to_string(),
        version: DATASET_VERSION,
        layout: responder.reactor.config.features.clone(),
        library: lib.fingerprint(),
        entries: lib.entry_names(),
        labeller: labeller_hash(responder),
        distribution: options.distribution.clone(),
        parts: vec![Part {
            seed: options.seed,
            count: options.count,
            shard,
        }],
    };
    let mut done = BTreeSet::new();
    if path.exists() {
        if !options.resume {
            return Err(DatasetError::Exists {
                path: path.to_path_buf(),
            });
        }
        let (old, good) = read(path, true)?;
        if old.header != header {
            return Err(DatasetError::Mismatch(format!(
                "{} was made with other arguments or settings; it cannot be resumed with these",
                path.display()
            )));
        }
        let f = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(io(path))?;
        f.set_len(good as u64).map_err(io(path))?;
        done.extend(old.rows.iter().map(|r| r.index));
    } else {
        std::fs::write(path, line(&header)?).map_err(io(path))?;
    }
    let todo: Vec<u64> = (0..options.count)
        .filter(|&i| shard.holds(i) && !done.contains(&i))
        .collect();
    let total = (0..options.count).filter(|&i| shard.holds(i)).count();
    let file = std::fs::OpenOptions::new()
        .append(true)
        .open(path)
        .map_err(io(path))?;
    let writer = Mutex::new(file);
    let finished = std::sync::atomic::AtomicUsize::new(done.len());
    progress(done.len(), total);
    todo.par_iter()
        .try_for_each(|&i| -> Result<(), DatasetError> {
            let scenario = options.distribution.sample(lib, options.seed, i);
            let hit = responder.label(&scenario)?;
            let row = Row {
                seed: options.seed,
                index: i,
                scenario,
                hit,
            };
            let text = line(&row)?;
            {
                let mut f = writer.lock().unwrap_or_else(|e| e.into_inner());
                f.write_all(text.as_bytes()).map_err(io(path))?;
                f.flush().map_err(io(path))?;
            }
            let n = finished.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress(n, total);
            Ok(())
        })?;
    drop(writer);
    let d = Dataset::load(path)?;
    d.save(path)?;
    Ok(GenerateSummary {
        rows: d.rows.len(),
        hits: d.hits().count(),
        computed: todo.len(),
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// Rows per label (entry index), hits and misses.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DatasetInfo {
    pub rows: usize,
    pub hits: usize,
    pub misses: usize,
    /// (entry name, rows labelled with it), in entry order.
    pub per_label: Vec<(String, usize)>,
    /// How often the best and second-best entries' D lie within 1 % (label noise).
    pub near_ties: f64,
    pub parts: Vec<Part>,
}

impl Dataset {
    /// Counts of the dataset.
    pub fn info(&self) -> DatasetInfo {
        let mut per_label: Vec<(String, usize)> =
            self.header.entries.iter().map(|e| (e.clone(), 0)).collect();
        let mut ties = 0;
        for (_, h) in self.hits() {
            if let Some(c) = per_label.get_mut(h.label()) {
                c.1 += 1;
            }
            let mut d: Vec<f32> = h.exhaustive.iter().map(|a| a.error).collect();
            d.sort_by(f32::total_cmp);
            if d.len() > 1 && d[1] <= d[0] * 1.01 {
                ties += 1;
            }
        }
        let hits = self.hits().count();
        DatasetInfo {
            rows: self.rows.len(),
            hits,
            misses: self.rows.len() - hits,
            per_label,
            near_ties: if hits > 0 {
                ties as f64 / hits as f64
            } else {
                0.0
            },
            parts: self.header.parts.clone(),
        }
    }
}
