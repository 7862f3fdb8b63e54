//! `recoil`: the command-line tool. It only wires the library's pieces together; every
//! command that reports something takes `--json` for stable machine-readable output.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use recoil::library::{BaseKind, Library, Motion};
use recoil::motion::bvh::{Bvh, write_clip};
use recoil::motion::retarget::{JointMap, RetargetOptions, import};
use recoil::motion::{Clip, HeadingFrame};
use recoil::physics::simulate::{DEFAULT_SECONDS_AFTER_CONTACT, Scenario};
use recoil::physics::{Ball, Impact, Opponent};
use recoil::render::{FilmstripOptions, clip_panels, encode_png, filmstrip_png, render_panels};
use recoil::training::respond::{Responder, stress};

/// Seconds into the walk at which the demo's ball is thrown.
const DEMO_PHASE_S: f32 = 0.3;

/// Panels in `recoil simulate`'s filmstrip.
const SIMULATION_PANELS: usize = 8;
use recoil::training::evaluate::quantile;
use recoil::{Body, Character};

mod experiment;
mod learn;
mod runtime;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Physically based hit reactions for game characters.
#[derive(Parser)]
#[command(name = "recoil", version, about)]
struct Cli {
    /// Load the reaction library from this folder (holding library.toml) instead of the
    /// embedded one.
    #[arg(long, global = true, value_name = "DIR")]
    library: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the library's reaction entries (both mirrors) and base motions.
    Library {
        /// Also print the character model: bodies, shapes, masses, inertia, joint limits.
        #[arg(long)]
        character: bool,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// Retarget a BVH file onto the character and write it as BVH.
    Import {
        /// The BVH file to import.
        file: PathBuf,
        /// Joint map (TOML; character joint → source joint). Default: CMU/cgspeed names, or the
        /// character's own names for a file recoil exported.
        #[arg(long, value_name = "MAP.toml")]
        map: Option<PathBuf>,
        /// Metres per source unit (default: the map's `scale`, else inferred from the height).
        #[arg(long)]
        scale: Option<f32>,
        /// Where to write the retargeted BVH.
        #[arg(long, value_name = "OUT.bvh")]
        out: PathBuf,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// Write a library clip as BVH on the character skeleton (or, for an OUT ending in .json,
    /// as JSON: per frame the pose and every body's world transform).
    Export {
        /// Entry, base motion or opponent motion name.
        #[arg(long)]
        clip: String,
        /// The left↔right mirror image.
        #[arg(long)]
        mirror: bool,
        #[arg(long, value_name = "OUT.bvh|OUT.json")]
        out: PathBuf,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// Draw a filmstrip of a clip to PNG.
    Render {
        /// Library clip to draw.
        #[arg(long, conflicts_with = "bvh", required_unless_present = "bvh")]
        clip: Option<String>,
        /// Or a BVH file to import and draw.
        #[arg(long, value_name = "FILE.bvh")]
        bvh: Option<PathBuf>,
        /// Joint map for --bvh.
        #[arg(long, value_name = "MAP.toml", requires = "bvh")]
        map: Option<PathBuf>,
        /// The left↔right mirror image.
        #[arg(long)]
        mirror: bool,
        /// Number of evenly spaced frames.
        #[arg(long, default_value_t = 8)]
        frames: usize,
        #[arg(long, value_name = "OUT.png")]
        out: PathBuf,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// Throw a ball at the character and simulate its ragdoll response (pass 1).
    Simulate {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Seconds simulated after contact.
        #[arg(long, default_value_t = DEFAULT_SECONDS_AFTER_CONTACT)]
        seconds: f32,
        /// Folder for track.bvh and filmstrip.png.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// The main job: a walking character hit by the default ball, the full response
    /// (simulation, reaction choice, alignment, lookahead, blend into the clip).
    Demo {
        /// Folder for response.bvh, filmstrip.png and report.json.
        #[arg(long, value_name = "DIR", default_value = "out/demo")]
        out: PathBuf,
        #[command(flatten)]
        choice: ChoiceArgs,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// The full response to an impact; takes `recoil simulate`'s scenario flags.
    Respond {
        #[command(flatten)]
        scenario: ScenarioArgs,
        #[command(flatten)]
        choice: ChoiceArgs,
        /// Folder for response.bvh, filmstrip.png and report.json.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// The paper's Table 1 on our data: exhaustive vs optimised search side by side over random
    /// scenarios, per strategy (median ms, speed-up, regret), and the whole response time.
    Bench {
        #[arg(long, default_value_t = 50)]
        scenarios: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Scenario distribution: walk, idle or mixed.
        #[arg(long, default_value = "walk", value_parser = ["walk", "idle", "mixed"])]
        base: String,
        #[command(flatten)]
        choice: ChoiceArgs,
        #[arg(long)]
        json: bool,
    },
    /// Label random scenarios for training: pass 1, features, exhaustive search over every
    /// entry. Parallel, resumable (--resume), shardable (--shard i/n).
    Generate {
        /// Scenarios to draw (misses are recorded as misses).
        #[arg(long)]
        count: u64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Base motion of the scenarios: walk or idle.
        #[arg(long, default_value = "walk", value_parser = ["walk", "idle", "mixed"])]
        base: String,
        /// An opponent's punch instead of balls.
        #[arg(long)]
        opponent: bool,
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
        /// Only the scenarios with index % n == i.
        #[arg(long, default_value = "0/1", value_name = "i/n")]
        shard: String,
        /// Continue an interrupted run of the same arguments.
        #[arg(long)]
        resume: bool,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// Merge or describe datasets.
    #[command(subcommand)]
    Dataset(DatasetCommand),
    /// Train the SVM (hyper-parameters by cross-validation) on a dataset.
    Train {
        #[arg(long, value_name = "FILE")]
        data: PathBuf,
        /// The feature vector: small or full.
        #[arg(long, default_value = "full")]
        features: recoil::response::features::FeatureSet,
        #[arg(long, value_name = "MODEL")]
        out: PathBuf,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// Accuracy and regret of a model on a dataset (default: the shipped model).
    Evaluate {
        #[arg(long, value_name = "MODEL")]
        model: Option<PathBuf>,
        #[arg(long, value_name = "FILE")]
        data: PathBuf,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// The paper's experiments.
    #[command(subcommand)]
    Experiment(ExperimentCommand),
    /// Simulate many random impacts and count failures (NaN, explosions, sunk bodies, misses).
    Stress {
        /// Number of random impacts.
        #[arg(long, default_value_t = 1000)]
        impacts: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// The runtime's crowd benchmark: N actors (walk and idle) on one stage, random throws and
    /// pushes, stepped at 60 Hz as fast as the machine allows.
    Crowd {
        /// Number of actors.
        #[arg(long, default_value_t = 100)]
        actors: usize,
        /// Simulated seconds.
        #[arg(long, default_value_t = 10.0)]
        seconds: f32,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Hits (throws and pushes) per actor per second.
        #[arg(long, default_value_t = recoil::training::crowd::DEFAULT_HIT_RATE)]
        hit_rate: f32,
        /// Worker threads (decisions due in the same step run in parallel).
        #[arg(long, default_value_t = 1)]
        threads: usize,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
}

/// The scenario flags of `recoil simulate` and `recoil respond`.
#[derive(Subcommand)]
enum DatasetCommand {
    /// Join shards (or runs of other seeds) into one file; refuses mismatched versions,
    /// libraries, settings or distributions, and scenarios present twice.
    Merge {
        /// The files to join.
        #[arg(required = true)]
        files: Vec<PathBuf>,
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// Rows, hits and misses, and the rows per label.
    Info {
        file: PathBuf,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum ExperimentCommand {
    /// The paper's accuracy experiment: {500, 5500} training examples × {small, full}
    /// vector, per strategy, walk → idle, opponent impacts, with the regret of every cell;
    /// writes the table as JSON and PNG and the Figure 3 scatter plots.
    Accuracy {
        /// Folder for the generated datasets (reused when present) and the figures.
        #[arg(long, value_name = "DIR", default_value = "out/experiment")]
        out: PathBuf,
        /// Training examples of the large cells (the paper: 5500).
        #[arg(long, default_value_t = 5500)]
        train: usize,
        /// Training examples of the small cells (the paper: 500).
        #[arg(long, default_value_t = 500)]
        small_train: usize,
        /// Held-out labelled scenarios of each test set.
        #[arg(long, default_value_t = 600)]
        test: usize,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// Greedy forward selection of the small vector's terms (cross-validated k-NN accuracy).
    SelectFeatures {
        /// A labelled dataset.
        #[arg(long, value_name = "FILE")]
        data: PathBuf,
        /// Terms to choose.
        #[arg(long, default_value_t = 20)]
        size: usize,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
}

/// How the reaction entry is selected.
#[derive(clap::Args)]
struct ChoiceArgs {
    /// SVM model file (default: the shipped model, assets/models/default.svm).
    #[arg(long, value_name = "MODEL")]
    model: Option<PathBuf>,
    /// Align the classifier's k best entries and keep the best (1: the paper's top-1).
    #[arg(long, default_value_t = 1)]
    top_k: usize,
    /// No classifier: align every entry (exhaustive clip choice with fast alignment).
    #[arg(long, conflicts_with_all = ["model", "top_k"])]
    all_entries: bool,
}

/// A selector as the flags say (the model, if any, lives in `model`).
enum Choice {
    All(recoil::response::AllEntries),
    Svm(Box<recoil::response::classify::svm::SvmModel>, usize),
}

impl ChoiceArgs {
    fn choice(&self, library: &Library) -> Result<Choice> {
        if self.all_entries {
            return Ok(Choice::All(recoil::response::AllEntries));
        }
        Ok(Choice::Svm(
            Box::new(learn::load_model(library, self.model.as_deref())?),
            self.top_k,
        ))
    }
}

impl Choice {
    /// An owned selector for a reactor.
    fn selector(&self) -> Box<dyn recoil::response::Selector + Send> {
        match self {
            Choice::All(_) => Box::new(recoil::response::AllEntries),
            Choice::Svm(m, k) => Box::new(recoil::runtime::DefaultSelector::with_model(
                m.as_ref().clone(),
                *k,
            )),
        }
    }

    fn name(&self) -> String {
        match self {
            Choice::All(_) => "all entries".to_string(),
            Choice::Svm(_, k) => format!("svm top-{k}"),
        }
    }
}

#[derive(clap::Args)]
struct ScenarioArgs {
    /// Base motion: walk or idle.
    #[arg(long, default_value = "walk")]
    base: BaseArg,
    /// The ball: mass=KG,radius=M,speed=M/S,azimuth=DEG,height=M,target=BODY[,distance=M]
    /// (keys left out keep the defaults 5 kg, 0.11 m, 8 m/s, 30°, 1.3 m, chest, 4 m).
    #[arg(long, default_value = "")]
    ball: String,
    /// Seconds into the base motion at launch (default: drawn from --seed).
    #[arg(long)]
    phase: Option<f32>,
    /// Instead of a ball, an opponent in front of the character throws the library's punch
    /// at its chest.
    #[arg(long, conflicts_with = "ball")]
    opponent: bool,
    /// Seed for what is drawn at random (the launch phase).
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

impl ScenarioArgs {
    fn scenario(&self, library: &Library) -> Result<Scenario> {
        let base: BaseKind = self.base.into();
        let impact = if self.opponent {
            Impact::Opponent(Opponent::default())
        } else {
            Impact::Ball(Ball::parse(&self.ball, Ball::default())?)
        };
        let phase = self
            .phase
            .unwrap_or_else(|| recoil::training::scenario::random_phase(library, base, self.seed));
        Ok(Scenario {
            base,
            phase,
            impact,
        })
    }
}

/// A base motion on the command line.
#[derive(Clone, Copy, clap::ValueEnum)]
enum BaseArg {
    Walk,
    Idle,
}

impl From<BaseArg> for BaseKind {
    fn from(b: BaseArg) -> BaseKind {
        match b {
            BaseArg::Walk => BaseKind::Walk,
            BaseArg::Idle => BaseKind::Idle,
        }
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => {
            // --help, --version
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            // clap's message is several lines (usage, tips): keep the first, point to --help.
            let text = e.to_string();
            let first = text
                .lines()
                .next()
                .unwrap_or("invalid arguments")
                .trim_start_matches("error: ");
            eprintln!("recoil: error: {first} (see recoil --help)");
            return ExitCode::from(2);
        }
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let message = format!("{e:#}").replace('\n', " ");
            eprintln!("recoil: error: {message}");
            ExitCode::FAILURE
        }
    }
}

fn load_library(dir: &Option<PathBuf>) -> Result<Library> {
    Ok(match dir {
        Some(d) => Library::from_dir(d)?,
        None => Library::embedded()?,
    })
}

fn run(cli: Cli) -> Result<()> {
    let library = load_library(&cli.library)?;
    match cli.command {
        Command::Library { character, json } => cmd_library(&library, character, json),
        Command::Import {
            file,
            map,
            scale,
            out,
            json,
        } => cmd_import(&library.character, &file, map.as_deref(), scale, &out, json),
        Command::Export {
            clip,
            mirror,
            out,
            json,
        } => {
            let clip = library.clip(&clip, mirror)?;
            let is_json = out
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("json"));
            let text = if is_json {
                serde_json::to_string(&recoil::motion::json::clip_json(&clip, &library.character))?
            } else {
                write_clip(&clip, &library.character)
            };
            write_file(&out, text.as_bytes())?;
            report(
                json,
                json!({"output": out.display().to_string(), "mirrored": mirror, "clip": clip_json(&clip)}),
                || {
                    format!(
                        "wrote {} ({} frames, {:.2} s)",
                        out.display(),
                        clip.frame_count(),
                        clip.duration()
                    )
                },
            )
        }
        Command::Simulate {
            scenario,
            seconds,
            out,
            json,
        } => cmd_simulate(&library, &scenario.scenario(&library)?, seconds, &out, json),
        Command::Demo { out, choice, json } => {
            let scenario = Scenario {
                base: BaseKind::Walk,
                phase: DEMO_PHASE_S,
                impact: Impact::Ball(Ball::default()),
            };
            cmd_respond(&library, &scenario, &choice.choice(&library)?, &out, json)
        }
        Command::Respond {
            scenario,
            choice,
            out,
            json,
        } => cmd_respond(
            &library,
            &scenario.scenario(&library)?,
            &choice.choice(&library)?,
            &out,
            json,
        ),
        Command::Bench {
            scenarios,
            seed,
            base,
            choice,
            json,
        } => cmd_bench(
            &library,
            scenarios,
            seed,
            &learn::distribution(&base, false)?,
            &choice.choice(&library)?,
            json,
        ),
        Command::Generate {
            count,
            seed,
            base,
            opponent,
            out,
            shard,
            resume,
            json,
        } => learn::cmd_generate(
            &library, count, seed, &base, opponent, &out, &shard, resume, json,
        ),
        Command::Dataset(DatasetCommand::Merge { files, out, json }) => {
            learn::cmd_merge(&files, &out, json)
        }
        Command::Dataset(DatasetCommand::Info { file, json }) => learn::cmd_info(&file, json),
        Command::Train {
            data,
            features,
            out,
            json,
        } => learn::cmd_train(&library, &data, features, &out, json),
        Command::Evaluate { model, data, json } => {
            learn::cmd_evaluate(&library, model.as_deref(), &data, json)
        }
        Command::Experiment(ExperimentCommand::Accuracy {
            out,
            train,
            small_train,
            test,
            json,
        }) => experiment::cmd_accuracy(&library, &out, train, small_train, test, json),
        Command::Experiment(ExperimentCommand::SelectFeatures { data, size, json }) => {
            experiment::cmd_select(&library, &data, size, json)
        }
        Command::Stress {
            impacts,
            seed,
            json,
        } => cmd_stress(&library, impacts, seed, json),
        Command::Crowd {
            actors,
            seconds,
            seed,
            hit_rate,
            threads,
            json,
        } => runtime::cmd_crowd(
            &library,
            &recoil::training::crowd::CrowdConfig {
                actors,
                seconds,
                seed,
                hit_rate,
                ..Default::default()
            },
            threads,
            json,
        ),
        Command::Render {
            clip,
            bvh,
            map,
            mirror,
            frames,
            out,
            json,
        } => {
            let mut clip = match (clip, bvh) {
                (Some(name), _) => library.clip(&name, mirror)?,
                (None, Some(file)) => {
                    let clip = import_file(&library.character, &file, map.as_deref(), None)?;
                    if mirror {
                        recoil::motion::mirror_clip(&clip)
                    } else {
                        clip
                    }
                }
                (None, None) => bail!("give --clip NAME or --bvh FILE"),
            };
            clip.name = format!("{}{}", clip.name, if mirror { " (mirrored)" } else { "" });
            let options = FilmstripOptions {
                title: Some(clip.name.clone()),
                ..FilmstripOptions::default()
            };
            let png = filmstrip_png(&library.character, &clip, frames, &options)?;
            write_file(&out, &png)?;
            report(
                json,
                json!({"output": out.display().to_string(), "panels": frames, "clip": clip_json(&clip)}),
                || format!("wrote {} ({frames} frames of {})", out.display(), clip.name),
            )
        }
    }
}

fn cmd_simulate(
    library: &Library,
    scenario: &Scenario,
    seconds: f32,
    out: &Path,
    json: bool,
) -> Result<()> {
    let impact = scenario.impact;
    let sim = Responder::ragdoll_only(library.clone())?.simulate(scenario, seconds)?;
    let clip = sim.clip("simulation")?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    write_file(
        &out.join("track.bvh"),
        write_clip(&clip, &library.character).as_bytes(),
    )?;
    let striker = match impact {
        Impact::Ball(ball) => format!("{:.0} kg ball at {:.1} m/s", ball.mass, ball.speed),
        Impact::Opponent(_) => "the opponent's punch".to_string(),
    };
    let title = match sim.impact {
        Some(i) => format!(
            "{striker} hits the {} ({:.0} N·s)",
            i.body.name(),
            i.impulse_ns
        ),
        None => format!("{striker} misses"),
    };
    let options = FilmstripOptions {
        title: Some(title.clone()),
        ..FilmstripOptions::default()
    };
    // Panels evenly over the clip, the ball drawn where it is; times from the launch.
    let mut panels = clip_panels(&clip, SIMULATION_PANELS)?;
    let last = clip.frame_count() - 1;
    for (k, panel) in panels.iter_mut().enumerate() {
        let frame = (k * last).div_ceil(SIMULATION_PANELS - 1).min(last);
        panel.pose = clip.poses()[frame];
        panel.label = format!("t = {:.2} s", frame as f32 / clip.fps());
        panel.props = sim.striker_path.get(frame).cloned().unwrap_or_default();
    }
    let png = encode_png(&render_panels(&library.character, &panels, &options)?)?;
    write_file(&out.join("filmstrip.png"), &png)?;
    let impact = sim
        .impact
        .map(|i| json!({"time_s": i.time_s, "body": i.body.name(), "impulse_ns": i.impulse_ns}));
    let value = json!({
        "impact": impact,
        "track_frames": sim.track.frames.len(),
        "max_body_speed": sim.track.max_body_speed(),
        "health": sim.health,
        "scenario": scenario,
        "output": out.display().to_string(),
    });
    report(json, value, || {
        format!(
            "{title}; {} frames simulated after contact, fastest body {:.1} m/s; wrote {}/track.bvh and filmstrip.png",
            sim.track.frames.len(),
            sim.track.max_body_speed(),
            out.display()
        )
    })
}

fn cmd_stress(library: &Library, impacts: usize, seed: u64, json: bool) -> Result<()> {
    let bar = indicatif::ProgressBar::new(impacts as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} impacts, {elapsed} elapsed, {eta} left",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    if json {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let start = std::time::Instant::now();
    let responder = Responder::ragdoll_only(library.clone())?;
    let r = stress(
        &responder,
        impacts,
        DEFAULT_SECONDS_AFTER_CONTACT,
        &|i| recoil::training::scenario::random_scenario(library, seed, i),
        &|| bar.inc(1),
    )?;
    bar.finish_and_clear();
    let mut value = serde_json::to_value(r)?;
    value["wall_s"] = json!(start.elapsed().as_secs_f64());
    report(json, value, || {
        format!(
            "{} impacts: {} hits, {} misses, {} NaN, {} explosions, {} sunk; fastest body {:.1} m/s, widest joint gap {:.1} mm, lowest point {:.1} mm; physics {:.2} ms per simulated second; {:.1} s wall",
            r.impacts,
            r.hits,
            r.misses,
            r.nan,
            r.explosions,
            r.sunk,
            r.max_body_speed,
            r.max_joint_separation * 1000.0,
            r.lowest_point * 1000.0,
            r.physics_ms_per_sim_s,
            start.elapsed().as_secs_f64()
        )
    })
}

fn cmd_respond(
    library: &Library,
    scenario: &Scenario,
    choice: &Choice,
    out: &Path,
    json: bool,
) -> Result<()> {
    use recoil::runtime::ReactorConfig;
    let config = ReactorConfig {
        with_exhaustive: true,
        ..ReactorConfig::default()
    };
    let responder = Responder::new(library.clone(), choice.selector(), config)?;
    let response = responder.respond(scenario)?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let fps = response.motion.fps();
    let all: Vec<recoil::Pose> = response
        .before
        .iter()
        .chain(response.motion.poses())
        .copied()
        .collect();
    let whole = Clip::new("response", fps, all)?;
    write_file(
        &out.join("response.bvh"),
        write_clip(&whole, &library.character).as_bytes(),
    )?;
    let Some(reaction) = &response.reaction else {
        let value = json!({"impact": null, "entry": null});
        write_file(
            &out.join("report.json"),
            serde_json::to_string_pretty(&value)?.as_bytes(),
        )?;
        return report(json, value, || "the ball missed: no reaction".to_string());
    };
    let impact = response
        .impact
        .map(|i| (i.body.name(), i.impulse_ns))
        .unwrap_or(("none", 0.0));
    // Filmstrip: before, impact, simulation, blend, clip, recovery, back on the base motion;
    // each panel labelled with the actor's state there.
    let b = response.before.len();
    let (blend_start, blend_end) = response.blend_frames;
    let last = whole.frame_count() - 1;
    let state = |f: usize| response.states.get(f).copied();
    let recovery = (b..=last)
        .find(|&f| state(f) == Some(recoil::runtime::ActorState::Recovery))
        .unwrap_or(last);
    let picks = [
        0,
        b / 2,
        b,
        b + blend_start / 2,
        b + blend_start,
        b + blend_end,
        (b + blend_end + recovery) / 2,
        recovery,
        last,
    ];
    let panels: Vec<recoil::render::Panel> = picks
        .iter()
        .map(|&f| {
            let f = f.min(last);
            let name = if f == b {
                "impact"
            } else {
                state(f).map_or("", |s| s.name())
            };
            recoil::render::Panel {
                pose: whole.poses()[f],
                label: format!("{name} {:.2} s", f as f32 / fps),
                props: response.striker.get(f).cloned().unwrap_or_default(),
            }
        })
        .collect();
    let title = format!(
        "hit on the {} ({:.0} N·s) → {}{} ({})",
        impact.0,
        impact.1,
        reaction.name,
        if reaction.mirrored { ", mirrored" } else { "" },
        reaction.strategy.name()
    );
    let options = FilmstripOptions {
        title: Some(title.clone()),
        ..FilmstripOptions::default()
    };
    write_file(
        &out.join("filmstrip.png"),
        &encode_png(&render_panels(&library.character, &panels, &options)?)?,
    )?;
    let ex = reaction.exhaustive;
    let regret = ex.map(|e| {
        if e.error > 0.0 {
            reaction.error / e.error - 1.0
        } else {
            0.0
        }
    });
    let t = response.timings;
    let names = library.entry_names();
    let value = json!({
        "impact": response.impact.map(|i| json!({"time_s": i.time_s, "body": i.body.name(), "impulse_ns": i.impulse_ns})),
        "entry": reaction.name,
        "mirrored": reaction.mirrored,
        "strategy": reaction.strategy,
        "fs": reaction.fs,
        "fm": reaction.fm,
        "error": reaction.error,
        "exhaustive": ex.map(|e| {
            let entry = &library.entries[e.clip];
            json!({"entry": entry.name, "mirrored": entry.mirrored, "fs": e.fs, "fm": e.fm, "error": e.error})
        }),
        "regret": regret,
        "selection": choice.name(),
        "votes": reaction.votes.iter().take(5).map(|(k, v)| json!({"entry": names[*k], "votes": v})).collect::<Vec<_>>(),
        "timings_ms": {"physics": t.physics, "features": t.features, "classify": t.classify, "align": t.align, "blend": t.blend, "total": t.total, "exhaustive": t.exhaustive},
        "frames": whole.frame_count(),
    });
    write_file(
        &out.join("report.json"),
        serde_json::to_string_pretty(&value)?.as_bytes(),
    )?;
    report(json, value, || {
        format!(
            "{title}\n  aligned at fs {:.1}, fm {:.1} (D {:.3}); exhaustive optimum {} (D {:.3}), regret {:+.1} %\n  timings: physics {:.1} ms, features {:.2} ms, classify {:.3} ms, align {:.2} ms, blend {:.2} ms, total {:.1} ms\n  wrote {}/response.bvh, filmstrip.png, report.json",
            reaction.fs,
            reaction.fm,
            reaction.error,
            ex.map_or("-".to_string(), |e| format!(
                "{}{} at fs {}, fm {}",
                library.entries[e.clip].name,
                if library.entries[e.clip].mirrored {
                    " (mirrored)"
                } else {
                    ""
                },
                e.fs,
                e.fm
            )),
            ex.map_or(0.0, |e| e.error),
            regret.unwrap_or(0.0) * 100.0,
            t.physics,
            t.features,
            t.classify,
            t.align,
            t.blend,
            t.total,
            out.display()
        )
    })
}

fn cmd_bench(
    library: &Library,
    scenarios: usize,
    seed: u64,
    distribution: &recoil::training::scenario::ScenarioDistribution,
    choice: &Choice,
    json: bool,
) -> Result<()> {
    let responder = Responder::new(
        library.clone(),
        choice.selector(),
        recoil::runtime::ReactorConfig::default(),
    )?;
    let bar = indicatif::ProgressBar::new(scenarios as u64);
    if json {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let mut rows = Vec::new();
    for i in 0..scenarios as u64 {
        let scenario = distribution.sample(library, seed, i);
        if let Some(c) = responder.compare_searches(&scenario)? {
            rows.push(c);
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let summary = |rows: &[&recoil::training::respond::SearchComparison]| {
        let ex: Vec<f64> = rows.iter().map(|r| r.exhaustive_ms).collect();
        let op: Vec<f64> = rows.iter().map(|r| r.optimised_ms).collect();
        let speedup: Vec<f64> = rows
            .iter()
            .map(|r| r.exhaustive_ms / r.optimised_ms.max(1e-9))
            .collect();
        let regret: Vec<f64> = rows.iter().map(|r| r.regret as f64).collect();
        let response: Vec<f64> = rows.iter().map(|r| r.response_ms).collect();
        json!({
            "n": rows.len(),
            "exhaustive_ms_median": quantile(&ex, 0.5),
            "optimised_ms_median": quantile(&op, 0.5),
            "speedup_median": quantile(&speedup, 0.5),
            "regret_median": quantile(&regret, 0.5),
            "regret_p95": quantile(&regret, 0.95),
            "response_ms_median": quantile(&response, 0.5),
        })
    };
    let mut strategies: Vec<_> = rows.iter().map(|r| r.strategy).collect();
    strategies.sort();
    strategies.dedup();
    let per_strategy: Vec<Value> = strategies
        .iter()
        .map(|s| {
            let subset: Vec<_> = rows.iter().filter(|r| r.strategy == *s).collect();
            merge(json!({"strategy": s}), summary(&subset))
        })
        .collect();
    let all: Vec<_> = rows.iter().collect();
    let value = json!({"scenarios": scenarios, "selection": choice.name(), "hits": rows.len(), "per_strategy": per_strategy, "overall": summary(&all)});
    report(json, value.clone(), || {
        let mut text = format!(
            "{:<14} {:>4} {:>14} {:>14} {:>9} {:>9}\n",
            "strategy", "n", "exhaustive ms", "optimised ms", "speed-up", "regret"
        );
        for row in value["per_strategy"]
            .as_array()
            .into_iter()
            .flatten()
            .chain(std::iter::once(&value["overall"]))
        {
            text += &format!(
                "{:<14} {:>4} {:>14.2} {:>14.3} {:>8.0}× {:>8.1}%\n",
                row["strategy"].as_str().unwrap_or("overall"),
                row["n"],
                row["exhaustive_ms_median"].as_f64().unwrap_or(0.0),
                row["optimised_ms_median"].as_f64().unwrap_or(0.0),
                row["speedup_median"].as_f64().unwrap_or(0.0),
                row["regret_median"].as_f64().unwrap_or(0.0) * 100.0
            );
        }
        text += &format!(
            "regret p95 {:.1} %, whole response (physics included) median {:.1} ms; {} of {} scenarios hit",
            value["overall"]["regret_p95"].as_f64().unwrap_or(0.0) * 100.0,
            value["overall"]["response_ms_median"]
                .as_f64()
                .unwrap_or(0.0),
            rows.len(),
            scenarios
        );
        text
    })
}

/// Prints `value` as JSON, or the human line.
fn report_json(value: Value) -> Result<()> {
    report(true, value, String::new)
}

fn report(json: bool, value: Value, human: impl FnOnce() -> String) -> Result<()> {
    use std::io::Write;
    let text = if json {
        serde_json::to_string_pretty(&value)?
    } else {
        human()
    };
    // A reader that went away (`recoil … | head`) is not an error worth a panic.
    match writeln!(std::io::stdout().lock(), "{text}") {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    std::fs::write(path, bytes).with_context(|| format!("cannot write {}", path.display()))
}

fn import_file(
    character: &Character,
    file: &Path,
    map: Option<&Path>,
    scale: Option<f32>,
) -> Result<Clip> {
    let bvh = Bvh::from_file(file)?;
    let map = match map {
        Some(m) => {
            let text = std::fs::read_to_string(m)
                .with_context(|| format!("cannot read joint map {}", m.display()))?;
            Some(JointMap::from_toml(&text, &m.display().to_string())?)
        }
        None => None,
    };
    let name = file
        .file_stem()
        .map_or("imported".into(), |s| s.to_string_lossy().into_owned());
    let options = RetargetOptions {
        scale,
        ..RetargetOptions::default()
    };
    import(&bvh, map.as_ref(), character, &options, &name)
        .with_context(|| file.display().to_string())
}

fn cmd_import(
    character: &Character,
    file: &Path,
    map: Option<&Path>,
    scale: Option<f32>,
    out: &Path,
    json: bool,
) -> Result<()> {
    let clip = import_file(character, file, map, scale)?;
    write_file(out, write_clip(&clip, character).as_bytes())?;
    let value = json!({
        "input": file.display().to_string(),
        "output": out.display().to_string(),
        "clip": clip_json(&clip),
    });
    report(json, value, || {
        format!(
            "wrote {} ({} frames at {} fps, {:.2} s)",
            out.display(),
            clip.frame_count(),
            clip.fps(),
            clip.duration()
        )
    })
}

/// Frames, fps, duration and root travel (metres; forward and lateral in the first frame's
/// heading frame) of a clip.
fn clip_json(clip: &Clip) -> Value {
    let first = clip.poses()[0];
    let travel = clip.root_travel();
    let local =
        HeadingFrame::from_root(first.root_position, first.rotations[0]).to_local_vector(travel);
    json!({
        "name": clip.name,
        "frames": clip.frame_count(),
        "fps": clip.fps(),
        "duration_s": clip.duration(),
        "root_travel_m": travel.length(),
        "travel_forward_m": local.z,
        "travel_lateral_m": local.x,
    })
}

fn merge(mut base: Value, extra: Value) -> Value {
    if let (Some(b), Value::Object(e)) = (base.as_object_mut(), extra) {
        b.extend(e);
    }
    base
}

fn motion_json(m: &Motion) -> Value {
    merge(
        clip_json(&m.clip),
        json!({"name": m.name, "kind": m.kind, "file": m.file, "span_s": m.span_s}),
    )
}

fn character_json(c: &Character) -> Value {
    let bodies: Vec<Value> = Body::ALL
        .iter()
        .map(|&b| {
            let i = b.index();
            let m = &c.mass_properties[i];
            json!({
                "body": b.name(),
                "joint": b.joint_name(),
                "parent": b.parent().map(Body::name),
                "joint_offset_m": c.joint_offsets[i],
                "shape": c.shapes[i],
                "mass_kg": m.mass,
                "center_of_mass_m": m.center_of_mass,
                "inertia_kg_m2": [m.inertia.x_axis, m.inertia.y_axis, m.inertia.z_axis],
                "limits_rad": {"min": c.limits[i].min, "max": c.limits[i].max},
            })
        })
        .collect();
    json!({
        "total_mass_kg": c.total_mass(),
        "height_m": c.height,
        "leg_length_m": c.leg_length,
        "degrees_of_freedom": 6 + 3 * (recoil::BODY_COUNT - 1),
        "bodies": bodies,
    })
}

fn cmd_library(library: &Library, character: bool, json: bool) -> Result<()> {
    let entries: Vec<Value> = library
        .entries
        .iter()
        .map(|e| {
            merge(
                clip_json(&e.clip),
                json!({"name": e.name, "strategy": e.strategy, "mirrored": e.mirrored, "file": e.file, "span_s": e.span_s}),
            )
        })
        .collect();
    let mut listing = json!({
        "entries": entries,
        "base_motions": library.base_motions.iter().map(motion_json).collect::<Vec<_>>(),
        "opponent_motions": library.opponent_motions.iter().map(motion_json).collect::<Vec<_>>(),
    });
    if character {
        listing["character"] = character_json(&library.character);
    }
    if json {
        return report_json(listing);
    }
    use std::fmt::Write;
    let mut text = String::new();
    writeln!(
        text,
        "{:<18} {:<14} {:<8} {:>6} {:>5} {:>7} {:>8} {:>8}",
        "entry", "strategy", "mirrored", "frames", "fps", "dur s", "fwd m", "side m"
    )?;
    for e in &listing["entries"].as_array().cloned().unwrap_or_default() {
        writeln!(
            text,
            "{:<18} {:<14} {:<8} {:>6} {:>5} {:>7.2} {:>8.2} {:>8.2}",
            e["name"].as_str().unwrap_or(""),
            e["strategy"].as_str().unwrap_or(""),
            if e["mirrored"].as_bool().unwrap_or(false) {
                "yes"
            } else {
                "no"
            },
            e["frames"],
            e["fps"],
            e["duration_s"].as_f64().unwrap_or(0.0),
            e["travel_forward_m"].as_f64().unwrap_or(0.0),
            e["travel_lateral_m"].as_f64().unwrap_or(0.0),
        )?;
    }
    for (title, key) in [
        ("base motion", "base_motions"),
        ("opponent motion", "opponent_motions"),
    ] {
        for m in listing[key].as_array().cloned().unwrap_or_default() {
            writeln!(
                text,
                "{title}: {} ({}), {} frames at {} fps, {:.2} s, travels {:.2} m",
                m["name"].as_str().unwrap_or(""),
                m["kind"].as_str().unwrap_or("opponent"),
                m["frames"],
                m["fps"],
                m["duration_s"].as_f64().unwrap_or(0.0),
                m["root_travel_m"].as_f64().unwrap_or(0.0),
            )?;
        }
    }
    if character {
        let c = &library.character;
        writeln!(
            text,
            "\ncharacter: {:.2} m tall, {:.1} kg, 39 joint DOF + 6 root DOF",
            c.height,
            c.total_mass()
        )?;
        writeln!(
            text,
            "{:<12} {:<11} {:>8} {:>26}",
            "body", "joint", "mass kg", "inertia diag kg·m²"
        )?;
        for b in Body::ALL {
            let m = &c.mass_properties[b.index()];
            writeln!(
                text,
                "{:<12} {:<11} {:>8.2} {:>8.4} {:>8.4} {:>8.4}",
                b.name(),
                b.joint_name(),
                m.mass,
                m.inertia.x_axis.x,
                m.inertia.y_axis.y,
                m.inertia.z_axis.z
            )?;
        }
    }
    report(false, Value::Null, || text.trim_end().to_string())
}
