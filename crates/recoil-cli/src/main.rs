//! `recoil`: the command-line tool. It only wires the library's pieces together; every
//! command that reports something takes `--json` for stable machine-readable output.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use recoil::Clip;
use recoil::library::{BaseKind, Library};
use recoil::motion::bvh::write_clip;
use recoil::motion::gltf::clips_gltf;
use recoil::physics::simulate::{DEFAULT_SECONDS_AFTER_CONTACT, Scenario};
use recoil::physics::{Ball, Impact, Opponent};
use recoil::render::gif::{GifOptions, render_gif};
use recoil::render::{FilmstripOptions, filmstrip_png};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

mod experiment;
mod learn;
mod motion;
mod quality;
mod runtime;
mod scenarios;
mod view;

use motion::{ImportArgs, clip_json, cmd_import, cmd_library, cmd_list_maps, import_file};

/// What a bare `--library` (no folder) stands for: the embedded library.
const BARE_LIBRARY: &str = "<embedded>";

/// Seconds into the walk at which the demo's ball is thrown.
const DEMO_PHASE_S: f32 = 0.3;

/// Physically based hit reactions for game characters.
#[derive(Parser)]
#[command(name = "recoil", version, about)]
struct Cli {
    /// Load the reaction library from this folder (holding library.toml) instead of the
    /// embedded one. Without a folder (`recoil quality --library`): the embedded library,
    /// and `quality` measures its clips.
    #[arg(long, global = true, value_name = "DIR", num_args = 0..=1, default_missing_value = BARE_LIBRARY)]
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
    /// Retarget a BVH file onto the character and write it (BVH, glTF or JSON).
    Import {
        /// The BVH file to import.
        #[arg(required_unless_present = "list_maps")]
        file: Option<PathBuf>,
        /// Joint map (TOML; character joint → source joint). Default: the built-in map that fits
        /// the file (see --list-maps), or the character's own names for a file recoil exported.
        #[arg(long, value_name = "MAP.toml")]
        map: Option<PathBuf>,
        /// List the built-in joint maps and the rigs they fit.
        #[arg(long)]
        list_maps: bool,
        /// Metres per source unit (default: the map's `scale`, else inferred from the height).
        #[arg(long)]
        scale: Option<f32>,
        /// Where to write the result (BVH; .glb, .gltf or .json as for export).
        #[arg(long, value_name = "OUT.bvh", required_unless_present = "list_maps")]
        out: Option<PathBuf>,
        /// Refuse a `Frames:` header that miscounts the data and a torn last row (by default
        /// the complete rows are read, with a warning).
        #[arg(long)]
        strict: bool,
        /// Clean the result as the library's clips are at load: limbs out of the floor, pops
        /// smoothed, the root following floor contact (no hovering or sinking while lying or
        /// rolling), planted feet held.
        #[arg(long)]
        clean: bool,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// Write a library clip as BVH on the character skeleton; for an OUT ending in .glb or
    /// .gltf (with OUT.bin beside it) as glTF 2.0: the skinned character and the clip as its
    /// animation; for .json, per frame the pose and every body's world transform.
    Export {
        /// Entry, base motion or opponent motion name.
        #[arg(long)]
        clip: String,
        /// The left↔right mirror image.
        #[arg(long)]
        mirror: bool,
        #[arg(long, value_name = "OUT.bvh|OUT.glb|OUT.gltf|OUT.json")]
        out: PathBuf,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// Draw a clip: a filmstrip (OUT.png) or an animated GIF (OUT.gif).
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
        /// Number of evenly spaced frames of a filmstrip.
        #[arg(long, default_value_t = 8)]
        frames: usize,
        /// Frame rate of a GIF (default: the clip's).
        #[arg(long)]
        fps: Option<f32>,
        #[arg(long, value_name = "OUT.png|OUT.gif")]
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
    /// A local web viewer: live characters on a runtime stage in the browser; click one to
    /// throw a ball. Serves 127.0.0.1 only; the first line printed is its address.
    View {
        /// Port on 127.0.0.1 (0 picks a free one).
        #[arg(long, default_value_t = 8080)]
        port: u16,
        /// Actors on the stage at the start (walkers and idlers alternating).
        #[arg(long, default_value_t = 4)]
        actors: usize,
        /// Also run the exhaustive search at every decision, to show the regret (slower hits).
        #[arg(long)]
        regret: bool,
        /// Do not serve: tick SECONDS of stage time as fast as possible with one stream open
        /// (a ball every 0.5 s) and report what streaming costs beside stepping.
        #[arg(long, value_name = "SECONDS")]
        measure: Option<f64>,
        #[command(flatten)]
        choice: ChoiceArgs,
        /// Machine-readable output (with --measure).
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
        /// Scenario distribution: walk, idle, mixed (balls on either) or runtime (either, and
        /// one opponent's punch in 8).
        #[arg(long, default_value = "walk", value_parser = ["walk", "idle", "mixed", "runtime"])]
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
        /// Scenario distribution: walk, idle, mixed (balls on either) or runtime (either, and
        /// one opponent's punch in 8: what the shipped model is trained on).
        #[arg(long, default_value = "walk", value_parser = ["walk", "idle", "mixed", "runtime"])]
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
    /// The reaction-quality harness: a seeded set of hits from all around (walk and idle,
    /// balls and punches), each response judged from its motion (direction, give, foot
    /// slide, floor and self-penetration, pops, standing still, regret); with --clips (or a
    /// bare --library) the same measures on every library clip.
    Quality {
        #[arg(long, default_value_t = recoil::training::quality::DEFAULT_SCENARIOS)]
        scenarios: u64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Base motions: walk, idle or mixed.
        #[arg(long, default_value = "mixed", value_parser = ["walk", "idle", "mixed"])]
        base: String,
        /// Opponents' punches only.
        #[arg(long)]
        opponent: bool,
        /// Measure the library clips instead of responses.
        #[arg(long)]
        clips: bool,
        /// Folder for quality.json and the worst responses' filmstrips.
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        #[command(flatten)]
        choice: ChoiceArgs,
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
        /// Worker threads [default: the machine's cores]. The live world's step runs beside
        /// the look-ahead worlds, and decisions due in the same step run in parallel; the
        /// results are the same for any number.
        #[arg(long)]
        threads: Option<usize>,
        /// Run a second crowd side by side with one reactor setting changed, e.g.
        /// `foresight_work_ahead=false` or `physics.solver_iterations=3` (a path into the
        /// reactor's settings, a JSON value): both get the same hits and step in turns each
        /// frame, so their time ratio holds on a machine whose speed drifts.
        #[arg(long, value_name = "SETTING=VALUE")]
        against: Option<String>,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
}

/// `recoil dataset`'s subcommands.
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

/// The scenario flags of `recoil simulate` and `recoil respond`.
#[derive(clap::Args)]
struct ScenarioArgs {
    /// Base motion: walk or idle.
    #[arg(long, default_value = "walk")]
    base: BaseKind,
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
        let base = self.base;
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
        Some(d) if d.as_os_str() != BARE_LIBRARY => Library::from_dir(d)?,
        _ => Library::embedded()?,
    })
}

fn run(cli: Cli) -> Result<()> {
    let bare_library = cli
        .library
        .as_ref()
        .is_some_and(|d| d.as_os_str() == BARE_LIBRARY);
    let library = load_library(&cli.library)?;
    match cli.command {
        Command::Quality {
            clips: true, json, ..
        } => quality::cmd_library_quality(&library, json),
        Command::Quality { json, .. } if bare_library => {
            quality::cmd_library_quality(&library, json)
        }
        Command::Quality {
            scenarios,
            seed,
            base,
            opponent,
            out,
            choice,
            json,
            ..
        } => quality::cmd_quality(
            &library,
            &recoil::training::quality::QualityConfig {
                scenarios,
                seed,
                base: learn::distribution(&base, false)?.base,
                opponents_only: opponent,
            },
            &choice.choice(&library)?,
            out.as_deref(),
            json,
        ),
        Command::Library { character, json } => cmd_library(&library, character, json),
        Command::Import {
            list_maps: true,
            json,
            ..
        } => cmd_list_maps(json),
        Command::Import {
            file: Some(file),
            out: Some(out),
            map,
            scale,
            strict,
            clean,
            json,
            ..
        } => cmd_import(
            &library.character,
            &file,
            &ImportArgs {
                map: map.as_deref(),
                scale,
                strict,
                clean,
            },
            &out,
            json,
        ),
        Command::Import { .. } => bail!("give FILE and --out OUT.bvh (or --list-maps)"),
        Command::Export {
            clip,
            mirror,
            out,
            json,
        } => {
            let clip = library.clip(&clip, mirror)?;
            write_motion(&out, &clip, &library.character)?;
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
        } => scenarios::cmd_simulate(&library, &scenario.scenario(&library)?, seconds, &out, json),
        Command::View {
            port,
            actors,
            regret,
            measure,
            choice,
            json,
        } => view::cmd_view(
            &library,
            choice.choice(&library)?.selector(),
            &view::ViewArgs {
                port,
                actors,
                regret,
                measure,
                json,
            },
        ),
        Command::Demo { out, choice, json } => {
            let scenario = Scenario {
                base: BaseKind::Walk,
                phase: DEMO_PHASE_S,
                impact: Impact::Ball(Ball::default()),
            };
            scenarios::cmd_respond(&library, &scenario, &choice.choice(&library)?, &out, json)
        }
        Command::Respond {
            scenario,
            choice,
            out,
            json,
        } => scenarios::cmd_respond(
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
        } => scenarios::cmd_bench(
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
        } => scenarios::cmd_stress(&library, impacts, seed, json),
        Command::Crowd {
            actors,
            seconds,
            seed,
            hit_rate,
            threads,
            against,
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
            against.as_deref(),
            json,
        ),
        Command::Render {
            clip,
            bvh,
            map,
            mirror,
            frames,
            fps,
            out,
            json,
        } => {
            let mut clip = match (clip, bvh) {
                (Some(name), _) => library.clip(&name, mirror)?,
                (None, Some(file)) => {
                    let args = ImportArgs {
                        map: map.as_deref(),
                        scale: None,
                        strict: false,
                        clean: false,
                    };
                    let clip = import_file(&library.character, &file, &args)?.clip;
                    if mirror {
                        recoil::motion::mirror_clip(&clip)
                    } else {
                        clip
                    }
                }
                (None, None) => bail!("give --clip NAME or --bvh FILE"),
            };
            clip.name = format!("{}{}", clip.name, if mirror { " (mirrored)" } else { "" });
            let is_gif = out
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("gif"));
            let (bytes, frames) = if is_gif {
                let fps = fps.unwrap_or(clip.fps());
                let panels = recoil::render::gif::clip_frames(&clip, fps)?;
                let mut options = GifOptions::default();
                options.frame.title = Some(clip.name.clone());
                let count = panels.len();
                (
                    render_gif(&library.character, &panels, fps, &options)?,
                    count,
                )
            } else {
                let options = FilmstripOptions {
                    title: Some(clip.name.clone()),
                    ..FilmstripOptions::default()
                };
                (
                    filmstrip_png(&library.character, &clip, frames, &options)?,
                    frames,
                )
            };
            write_file(&out, &bytes)?;
            report(
                json,
                json!({"output": out.display().to_string(), "frames": frames, "panels": frames, "bytes": bytes.len(), "clip": clip_json(&clip)}),
                || format!("wrote {} ({frames} frames of {})", out.display(), clip.name),
            )
        }
    }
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

/// Writes `clip` on `character` in the format `out`'s extension names: `.glb`, `.gltf` (its
/// buffer in the `.bin` beside it), `.json` (poses and body transforms), otherwise BVH.
fn write_motion(out: &Path, clip: &Clip, character: &recoil::Character) -> Result<()> {
    let extension = out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match extension.as_deref() {
        Some("glb") => write_file(out, &clips_gltf(character, &[clip])?.to_glb()?),
        Some("gltf") => {
            let gltf = clips_gltf(character, &[clip])?;
            let bin = out.with_extension("bin");
            let uri = bin
                .file_name()
                .and_then(|n| n.to_str())
                .context("the .gltf file needs a UTF-8 name")?;
            write_file(&bin, &gltf.bin)?;
            write_file(out, gltf.to_gltf(uri)?.as_bytes())
        }
        Some("json") => write_file(
            out,
            serde_json::to_string(&recoil::motion::json::clip_json(clip, character))?.as_bytes(),
        ),
        _ => write_file(out, write_clip(clip, character).as_bytes()),
    }
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    std::fs::write(path, bytes).with_context(|| format!("cannot write {}", path.display()))
}

fn merge(mut base: Value, extra: Value) -> Value {
    if let (Some(b), Value::Object(e)) = (base.as_object_mut(), extra) {
        b.extend(e);
    }
    base
}
