//! The Responder: what a game calls. Built once from a library; `respond` simulates the impact
//! (pass 1), selects a reaction entry, aligns it in time, rewinds to the decision instant and
//! simulates on with the lookahead controller, then blends into the aligned clip.

use crate::character::{Body, Shape};
use crate::library::{Library, Strategy};
use crate::motion::{Clip, ClipError, Pose};
use crate::physics::controller::ControllerConfig;
use crate::physics::simulate::{
    Impact, ImpactInfo, Scenario, Simulation, SimulationConfig, SimulationError, simulate,
    simulate_with,
};
use crate::response::align::{
    AlignError, Alignment, GroundTransform, MotionFeatures, SearchConfig, WindowConfig, exhaustive,
    optimised, window_error,
};
use crate::response::blend::eased;
use crate::response::lookahead::Lookahead;
use crate::response::features::{FeatureError, FeatureLayout};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Why a response could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ResponseError {
    #[error(transparent)]
    Simulation(#[from] SimulationError),
    #[error(transparent)]
    Align(#[from] AlignError),
    #[error(transparent)]
    Clip(#[from] ClipError),
    #[error("the selector offered no library entry")]
    NoCandidates,
    #[error("the selector offered entry {0}, which the library does not have")]
    BadCandidate(usize),
    #[error(transparent)]
    Features(#[from] FeatureError),
}

/// What a selector chose: the entries to align, best first, and the votes behind the choice.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Selection {
    /// Indices into the library's entries.
    pub candidates: Vec<usize>,
    /// (entry, votes) for every entry that got any, most first (one-vs-one votes for the SVM).
    pub votes: Vec<(usize, f32)>,
}

/// The selection step: which library entries to align (the classifier drops in here).
pub trait Selector: Sync {
    /// The entries of a library of `entries` entries to align, from the impact's full
    /// feature vector ([`FeatureLayout::extract`]).
    fn select(&self, features: &[f32], entries: usize) -> Selection;
}

/// Every entry (exhaustive clip choice with fast alignment: top-k = all).
pub struct AllEntries;

impl Selector for AllEntries {
    fn select(&self, _features: &[f32], entries: usize) -> Selection {
        Selection {
            candidates: (0..entries).collect(),
            votes: Vec::new(),
        }
    }
}

/// Settings of the Responder.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ResponderConfig {
    /// Pass 1 (and the lookahead pass's physics).
    pub simulation: SimulationConfig,
    pub window: WindowConfig,
    pub search: SearchConfig,
    /// The decision instant after contact, s (the lookahead starts here, or at fs if earlier).
    pub decision_s: f32,
    /// fs is searched from this long after contact, s: the hit must show before the
    /// reaction takes over (fs = 0 would blend from the contact pose straight into a clip).
    pub min_reaction_s: f32,
    /// ... to this long after contact, s.
    pub search_span_s: f32,
    /// Gains of the lookahead controller.
    pub lookahead_gains: ControllerConfig,
    /// Also run the exhaustive search, for the regret.
    pub with_exhaustive: bool,
    /// The impact's feature vector handed to the selector.
    pub features: FeatureLayout,
}

/// Default decision instant after contact, s (the paper records features 0–0.2 s after).
pub const DEFAULT_DECISION_S: f32 = 0.2;
/// Default shortest reaction time, s (3 frames at 30 fps).
pub const DEFAULT_MIN_REACTION_S: f32 = 0.1;
/// Default fs search span after contact, s.
pub const DEFAULT_SEARCH_SPAN_S: f32 = 0.8;

impl Default for ResponderConfig {
    fn default() -> Self {
        ResponderConfig {
            simulation: SimulationConfig::default(),
            window: WindowConfig::default(),
            search: SearchConfig::default(),
            decision_s: DEFAULT_DECISION_S,
            min_reaction_s: DEFAULT_MIN_REACTION_S,
            search_span_s: DEFAULT_SEARCH_SPAN_S,
            lookahead_gains: ControllerConfig::tracking(),
            with_exhaustive: false,
            features: FeatureLayout::default(),
        }
    }
}

/// Milliseconds spent per stage of one response.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Timings {
    pub physics: f64,
    pub features: f64,
    pub classify: f64,
    pub align: f64,
    pub blend: f64,
    /// The whole response, without the diagnostic exhaustive search.
    pub total: f64,
    /// The diagnostic exhaustive search ([`ResponderConfig::with_exhaustive`]; 0 without).
    pub exhaustive: f64,
}

/// The chosen reaction.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Reaction {
    /// Index into the library's entries.
    pub entry: usize,
    pub name: String,
    pub mirrored: bool,
    pub strategy: Strategy,
    /// Simulation and clip frames of the alignment (frames after contact / into the clip).
    pub fs: f32,
    pub fm: f32,
    /// Window error there.
    pub error: f32,
    /// The exhaustive optimum over every entry, when asked for.
    pub exhaustive: Option<Alignment>,
    /// The selector's votes (empty for [`AllEntries`]).
    pub votes: Vec<(usize, f32)>,
}

/// A response: the motion from contact on, at the clip rate, and how it was made.
#[derive(Clone, Debug)]
pub struct Response {
    /// `None` when nothing hit.
    pub impact: Option<ImpactInfo>,
    /// The base motion from the impact's start to contact.
    pub before: Vec<Pose>,
    /// From contact: lookahead simulation to fs, the W-frame blend, then the aligned clip.
    pub motion: Clip,
    pub reaction: Option<Reaction>,
    /// Frame of `motion` where the blend into the clip starts, and where it ends.
    pub blend_frames: (usize, usize),
    /// The striker's shapes (world frame) at every frame of `before` then `motion`, for
    /// pictures; after the lookahead simulation ends a ball stays where it was last and an
    /// opponent's arms are left out.
    pub striker: Vec<Vec<Shape>>,
    pub timings: Timings,
}

/// Builds responses on one library.
pub struct Responder {
    pub library: Library,
    pub config: ResponderConfig,
    clips: Vec<MotionFeatures>,
}

fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1000.0
}

impl Responder {
    /// Precomputes the body data of every library entry.
    pub fn new(library: Library, config: ResponderConfig) -> Result<Responder, ResponseError> {
        let clips = library
            .entries
            .iter()
            .map(|e| MotionFeatures::new(&e.name, &library.character, e.clip.poses(), e.clip.fps()))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Responder {
            library,
            config,
            clips,
        })
    }

    /// The simulation frames (after contact, at `fps`) searched for fs.
    fn fs_span(&self, fps: f32) -> std::ops::RangeInclusive<usize> {
        let frames = |s: f32| (s * fps).round() as usize;
        frames(self.config.min_reaction_s)..=frames(self.config.search_span_s)
    }

    /// The full response to `scenario`, choosing among `selector`'s candidates.
    pub fn respond(
        &self,
        scenario: &Scenario,
        selector: &dyn Selector,
    ) -> Result<Response, ResponseError> {
        let start = Instant::now();
        let lib = &self.library;
        let c = &lib.character;
        let mut timings = Timings::default();
        let window = self.config.window.window;

        let t = Instant::now();
        let (pass1, track) = self.pass1(scenario)?;
        timings.physics += ms(t);
        let fps = pass1.track.fps;
        let (Some(impact), Some(track)) = (pass1.impact, track) else {
            let motion = Clip::new("response", fps, pass1.before.clone())?;
            timings.total = ms(start);
            return Ok(Response {
                impact: None,
                before: pass1.before,
                motion,
                reaction: None,
                blend_frames: (0, 0),
                striker: pass1.striker_path.clone(),
                timings,
            });
        };
        let poses: Vec<Pose> = pass1.track.frames.iter().map(|f| f.pose).collect();

        let t = Instant::now();
        let features = self.config.features.extract(&pass1.track)?;
        timings.features = ms(t);

        let t = Instant::now();
        let selection = selector.select(&features, lib.entries.len());
        timings.classify = ms(t);
        let candidates = &selection.candidates;
        let t = Instant::now();
        let span = self.fs_span(fps);
        let best = self.best_of(&track, fps, candidates)?;
        timings.align = ms(t);
        let t = Instant::now();
        let exhaustive_best = if self.config.with_exhaustive {
            exhaustive(&track, &self.clips, span, &self.config.window)?
                .into_iter()
                .min_by(|a, b| a.error.total_cmp(&b.error))
        } else {
            None
        };
        timings.exhaustive = ms(t);

        // Rewind to the decision instant and simulate on with the lookahead controller.
        let t = Instant::now();
        let entry = &lib.entries[best.clip];
        let decision = (self.config.decision_s * fps).min(best.fs).floor();
        let held = poses[(decision as usize).min(poses.len() - 1)];
        let plan = Lookahead {
            held,
            clip: &entry.clip,
            decision,
            fs: best.fs,
            fm: best.fm,
            fps,
            ramp_frames: window as f32,
            gains: self.config.lookahead_gains,
        };
        let mut pass2_config = self.config.simulation.clone();
        pass2_config.seconds = (best.fs.ceil() as usize + window + 1) as f32 / fps;
        let pass2 = simulate_with(lib, scenario, &pass2_config, Some(&plan))?;
        timings.physics += ms(t);

        // Final blend over [fs, fs + W] into the aligned clip, then the clip.
        let t = Instant::now();
        let simulated: Vec<Pose> = pass2.track.frames.iter().map(|f| f.pose).collect();
        let sim_features = MotionFeatures::new("lookahead", c, &simulated, fps)?;
        let clip_features = &self.clips[best.clip];
        let place =
            GroundTransform::between(sim_features.anchor(best.fs), clip_features.anchor(best.fm));
        let fs0 = (best.fs.round() as usize).min(simulated.len() - 1);
        let mut motion: Vec<Pose> = simulated[..fs0].to_vec();
        for i in 0..=window {
            let sim_pose = simulated[(fs0 + i).min(simulated.len() - 1)];
            let clip_pose = place.apply(&entry.clip.sample_frame(best.fm + i as f32));
            motion.push(eased(&sim_pose, &clip_pose, i as f32 / window as f32));
        }
        let blend_end = motion.len() - 1;
        let mut f = best.fm + window as f32 + 1.0;
        while f <= (entry.clip.frame_count() - 1) as f32 {
            motion.push(place.apply(&entry.clip.sample_frame(f)));
            f += 1.0;
        }
        let motion = Clip::new("response", fps, motion)?;
        let mut striker = pass2.striker_path.clone();
        // After the lookahead simulation a ball stays where it came to rest; an opponent's arms
        // (the only part of it simulated) would hang in the air, so they are left out.
        let last = match scenario.impact {
            Impact::Ball(_) => striker.last().cloned().unwrap_or_default(),
            Impact::Opponent(_) => Vec::new(),
        };
        striker.resize(pass1.before.len() + motion.frame_count(), last);
        timings.blend = ms(t);
        timings.total = ms(start) - timings.exhaustive;
        let error = window_error(&track, clip_features, best.fs, best.fm, &self.config.window);
        Ok(Response {
            impact: Some(impact),
            before: pass1.before,
            motion,
            reaction: Some(Reaction {
                entry: best.clip,
                name: entry.name.clone(),
                mirrored: entry.mirrored,
                strategy: entry.strategy,
                fs: best.fs,
                fm: best.fm,
                error,
                exhaustive: exhaustive_best,
                votes: selection.votes,
            }),
            blend_frames: (fs0, blend_end),
            striker,
            timings,
        })
    }

    /// Pass 1: the impact simulated long enough to search the fs span and fit a window after
    /// it, and the track's body data (`None` when nothing hit).
    fn pass1(
        &self,
        scenario: &Scenario,
    ) -> Result<(Simulation, Option<MotionFeatures>), ResponseError> {
        let lib = &self.library;
        let fps = lib.base(scenario.base).map_or(30.0, |m| m.clip.fps());
        let mut sim_config = self.config.simulation.clone();
        sim_config.seconds = sim_config
            .seconds
            .max(self.config.search_span_s + (self.config.window.window + 1) as f32 / fps)
            .max(self.config.features.last_slice_s() + 1.0 / fps);
        let sim = simulate(lib, scenario, &sim_config)?;
        if sim.impact.is_none() {
            return Ok((sim, None));
        }
        let poses: Vec<Pose> = sim.track.frames.iter().map(|f| f.pose).collect();
        let track = MotionFeatures::new("simulation", &lib.character, &poses, fps)?;
        Ok((sim, Some(track)))
    }

    /// The optimised alignment of entry `k` on `track`.
    fn align(
        &self,
        track: &MotionFeatures,
        fps: f32,
        k: usize,
    ) -> Result<Alignment, ResponseError> {
        let clip = self.clips.get(k).ok_or(ResponseError::BadCandidate(k))?;
        Ok(optimised(
            track,
            clip,
            k,
            self.fs_span(fps),
            &self.config.window,
            &self.config.search,
        )?)
    }

    /// The best optimised alignment among `candidates` (errors for none or an unknown entry).
    fn best_of(
        &self,
        track: &MotionFeatures,
        fps: f32,
        candidates: &[usize],
    ) -> Result<Alignment, ResponseError> {
        let mut best: Option<Alignment> = None;
        for &k in candidates {
            let a = self.align(track, fps, k)?;
            if best.is_none_or(|b| a.error < b.error) {
                best = Some(a);
            }
        }
        best.ok_or(ResponseError::NoCandidates)
    }

    /// The optimised alignment of every entry on `track`, in entry order.
    fn optimise_all(
        &self,
        track: &MotionFeatures,
        fps: f32,
    ) -> Result<Vec<Alignment>, ResponseError> {
        (0..self.clips.len())
            .map(|k| self.align(track, fps, k))
            .collect()
    }

    /// What the offline labeller records for one scenario: pass 1, the full feature vector,
    /// the exhaustive best alignment of every entry and the optimised one of every entry.
    /// `None` when nothing hit.
    pub fn label(&self, scenario: &Scenario) -> Result<Option<Labelled>, ResponseError> {
        let (pass1, track) = self.pass1(scenario)?;
        let (Some(impact), Some(track)) = (pass1.impact, track) else {
            return Ok(None);
        };
        let fps = pass1.track.fps;
        let features = self.config.features.extract(&pass1.track)?;
        let ex = exhaustive(&track, &self.clips, self.fs_span(fps), &self.config.window)?;
        let fast = self.optimise_all(&track, fps)?;
        Ok(Some(Labelled {
            body: impact.body,
            impulse_ns: impact.impulse_ns,
            features,
            exhaustive: ex,
            optimised: fast,
        }))
    }

    /// The paper's Table 1 measurement for one scenario: the exhaustive search (every entry ×
    /// fs × fm) and the optimised pipeline (`selector`'s candidates, grid + BFGS each) on the
    /// same pass-1 track, side by side, and the whole response. `None` when nothing hit.
    pub fn compare_searches(
        &self,
        scenario: &Scenario,
        selector: &dyn Selector,
    ) -> Result<Option<SearchComparison>, ResponseError> {
        let lib = &self.library;
        let (pass1, track) = self.pass1(scenario)?;
        let Some(track) = track else {
            return Ok(None);
        };
        let fps = pass1.track.fps;
        let span = self.fs_span(fps);
        let t = Instant::now();
        let ex = exhaustive(&track, &self.clips, span.clone(), &self.config.window)?
            .into_iter()
            .min_by(|a, b| a.error.total_cmp(&b.error))
            .ok_or(ResponseError::NoCandidates)?;
        let exhaustive_ms = ms(t);
        let t = Instant::now();
        let features = self.config.features.extract(&pass1.track)?;
        let selection = selector.select(&features, lib.entries.len());
        let best = self.best_of(&track, fps, &selection.candidates)?;
        let optimised_ms = ms(t);
        let t = Instant::now();
        self.respond(scenario, selector)?;
        let response_ms = ms(t);
        Ok(Some(SearchComparison {
            strategy: lib.entries[ex.clip].strategy,
            exhaustive_ms,
            optimised_ms,
            regret: regret(best.error, ex.error),
            response_ms,
        }))
    }
}

/// D of a choice over D of the optimum, minus one (0 when the optimum is a perfect match).
pub fn regret(chosen: f32, optimum: f32) -> f32 {
    if optimum > 0.0 {
        chosen / optimum - 1.0
    } else {
        0.0
    }
}

/// What the offline labeller records for one scenario that hit ([`Responder::label`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Labelled {
    /// The body hit first.
    pub body: Body,
    /// Striker impulse over the impact window, N·s.
    pub impulse_ns: f32,
    /// The full feature vector ([`ResponderConfig::features`]).
    pub features: Vec<f32>,
    /// The exhaustive best alignment of every entry, in entry order.
    pub exhaustive: Vec<Alignment>,
    /// The optimised (grid + BFGS) alignment of every entry, in entry order.
    pub optimised: Vec<Alignment>,
}

impl Labelled {
    /// The label: the entry of the exhaustive optimum.
    pub fn label(&self) -> usize {
        self.exhaustive
            .iter()
            .min_by(|a, b| a.error.total_cmp(&b.error))
            .map_or(0, |a| a.clip)
    }

    /// D of the exhaustive optimum.
    pub fn best_error(&self) -> f32 {
        self.exhaustive
            .iter()
            .map(|a| a.error)
            .fold(f32::INFINITY, f32::min)
    }

    /// The regret of choosing `entry` with the optimised alignment.
    pub fn regret_of(&self, entry: usize) -> f32 {
        self.optimised
            .get(entry)
            .map_or(f32::INFINITY, |a| regret(a.error, self.best_error()))
    }
}

/// One scenario of the Table 1 measurement ([`Responder::compare_searches`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SearchComparison {
    /// Strategy of the exhaustive optimum's entry.
    pub strategy: Strategy,
    pub exhaustive_ms: f64,
    pub optimised_ms: f64,
    /// D of the optimised result over D of the exhaustive optimum, minus one.
    pub regret: f32,
    /// The whole response, physics included.
    pub response_ms: f64,
}
