//! Scenarios played on the runtime (offline): a stage with one actor on its base motion, the
//! scenario's ball thrown at it (or an opponent placed to punch it), stepped at the clip rate
//! and recorded. `respond`, `demo`, `bench`, `generate` and the labeller are loops over this —
//! the same code path a game runs.

use crate::character::{Body, Shape};
use crate::library::{Library, Strategy};
use crate::motion::{Clip, ClipError, Pose, forward_kinematics};
use crate::physics::impact::MAX_FLIGHT_S;
use crate::physics::simulate::{
    Health, IMPACT_WINDOW_S, Impact, ImpactInfo, MISS_GRACE_S, Scenario, Simulation, StressReport,
};
use crate::physics::track::Track;
use crate::response::Selector;
use crate::response::align::Alignment;
use crate::runtime::{
    ActorId, ActorSpec, ActorState, Decision, DecisionTrack, EventKind, MotionRef, Reactor,
    ReactorConfig, RuntimeError, Stage,
};
use crate::training::evaluate::quantile;
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::time::Instant;

/// Why a scenario could not be played.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ResponseError {
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    #[error(transparent)]
    Clip(#[from] ClipError),
}

/// Milliseconds spent per stage of one response.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Timings {
    /// Stepping the stage from contact until the clip plays (live physics and the
    /// look-ahead simulation), without the decision's other stages.
    pub physics: f64,
    pub features: f64,
    pub classify: f64,
    pub align: f64,
    /// The blend runs inside the stage's steps (its cost is in `physics`): 0.
    pub blend: f64,
    /// From contact until the clip plays, everything.
    pub total: f64,
    /// The diagnostic exhaustive search (0 without it).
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
    /// Simulation frames after contact and clip frame of the alignment.
    pub fs: f32,
    pub fm: f32,
    /// Window error there.
    pub error: f32,
    /// Every entry was screened, the selector's candidates fitting poorly
    /// ([`crate::runtime::ReactorConfig::widen`]).
    pub widened: bool,
    /// The exhaustive optimum over every entry, when asked for.
    pub exhaustive: Option<Alignment>,
    /// The selector's votes (empty for [`crate::response::AllEntries`]).
    pub votes: Vec<(usize, f32)>,
}

/// A played scenario at the clip rate.
#[derive(Clone, Debug)]
pub struct Response {
    /// `None` when nothing hit.
    pub impact: Option<ImpactInfo>,
    /// The base motion from the scenario's start to contact.
    pub before: Vec<Pose>,
    /// From contact on: simulation, blend, clip, recovery, back on the base motion (on a miss:
    /// the last frame of `before` alone — a clip holds at least one frame — and the base
    /// motion is all in `before`).
    pub motion: Clip,
    /// The actor's state at each frame of `before` then `motion`.
    pub states: Vec<ActorState>,
    pub reaction: Option<Reaction>,
    /// Frames of `motion` where the blend into the clip starts and ends.
    pub blend_frames: (usize, usize),
    /// The striker's shapes (world frame) at every frame of `before` then `motion`: the ball,
    /// or the opponent's bodies.
    pub striker: Vec<Vec<Shape>>,
    pub timings: Timings,
}

impl Response {
    /// The whole output motion, frame by frame: `before` then `motion` (on a miss `before`
    /// alone: the base motion simply went on).
    pub fn poses(&self) -> Vec<Pose> {
        let after = match self.impact {
            Some(_) => self.motion.poses(),
            None => &[],
        };
        self.before.iter().chain(after).copied().collect()
    }
}

/// What the offline labeller records for one scenario that hit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Labelled {
    /// The body hit first.
    pub body: Body,
    /// Striker impulse over the impact window, N·s.
    pub impulse_ns: f32,
    /// The full feature vector ([`ReactorConfig::features`]).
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

    /// True when `entry`'s exhaustive optimum is within `share` of the best entry's D (a
    /// near-tie: choosing it is as good as the label).
    pub fn ties(&self, entry: usize, share: f32) -> bool {
        self.exhaustive
            .get(entry)
            .is_some_and(|a| a.error <= self.best_error() * (1.0 + share))
    }

    /// The regret of choosing `entry` with the optimised alignment.
    pub fn regret_of(&self, entry: usize) -> f32 {
        self.optimised
            .get(entry)
            .map_or(f32::INFINITY, |a| regret(a.error, self.best_error()))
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

/// One scenario of the Table 1 measurement ([`Responder::compare_searches`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SearchComparison {
    /// Strategy of the exhaustive optimum's entry.
    pub strategy: Strategy,
    pub exhaustive_ms: f64,
    /// Selection (classifier) + optimised alignment of its candidates.
    pub optimised_ms: f64,
    /// D of the optimised result over D of the exhaustive optimum, minus one.
    pub regret: f32,
    /// The whole response: stepping the stage from contact until the clip plays.
    pub response_ms: f64,
}

/// The paper's Table 1 over some scenarios: medians of the exhaustive and optimised times, of
/// their ratio (per scenario) and of the whole response, and the regret's median and p95.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct SearchSummary {
    pub n: usize,
    pub exhaustive_ms_median: f64,
    pub optimised_ms_median: f64,
    pub speedup_median: f64,
    pub regret_median: f64,
    pub regret_p95: f64,
    pub response_ms_median: f64,
}

/// [`SearchSummary`] of `rows` (all zeros for none).
pub fn summarise(rows: &[&SearchComparison]) -> SearchSummary {
    let q = |f: &dyn Fn(&SearchComparison) -> f64, p: f64| {
        let v: Vec<f64> = rows.iter().map(|r| f(r)).collect();
        quantile(&v, p)
    };
    SearchSummary {
        n: rows.len(),
        exhaustive_ms_median: q(&|r| r.exhaustive_ms, 0.5),
        optimised_ms_median: q(&|r| r.optimised_ms, 0.5),
        speedup_median: q(&|r| r.exhaustive_ms / r.optimised_ms.max(1e-9), 0.5),
        regret_median: q(&|r| r.regret as f64, 0.5),
        regret_p95: q(&|r| r.regret as f64, 0.95),
        response_ms_median: q(&|r| r.response_ms, 0.5),
    }
}

/// How long a scenario is played.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Until {
    /// This long after contact, s.
    Seconds(f32),
    /// The decision is made.
    Decided,
    /// The reaction clip plays.
    ClipStarted,
    /// Back on the base motion (and a little after).
    BackToBase,
}

/// Frames recorded after the actor is back on its base motion.
const TAIL_FRAMES: usize = 15;
/// Longest a scenario plays after contact, s (a reaction, a get-up and the blends fit).
pub const MAX_RESPONSE_S: f32 = 15.0;

/// Scenarios on the runtime: a shared [`Reactor`] (its selector makes the choice).
pub struct Responder {
    pub reactor: Arc<Reactor>,
}

/// What one played scenario recorded.
struct Played {
    before: Vec<Pose>,
    after: Vec<Pose>,
    states: Vec<ActorState>,
    striker: Vec<Vec<Shape>>,
    contact: Option<(f32, Body)>,
    decision: Option<Decision>,
    track: Option<DecisionTrack>,
    /// Frames after contact where the blend started and the clip started.
    blend: (Option<usize>, Option<usize>),
    /// Wall-clock from contact to the clip's start, ms.
    response_ms: f64,
    /// Track frames from contact on (when asked for), and the contact impulse of each frame.
    track_frames: Vec<crate::physics::track::TrackFrame>,
    impulses: Vec<f32>,
    health: crate::physics::simulate::Health,
    steps: u64,
    simulated_s: f64,
}

impl Played {
    /// Where and how hard the striker hit: the contact, and its impulse over the first
    /// [`IMPACT_WINDOW_S`] after it.
    fn impact(&self, fps: f32) -> Option<ImpactInfo> {
        let (time_s, body) = self.contact?;
        let frames = (IMPACT_WINDOW_S * fps).round() as usize + 1;
        Some(ImpactInfo {
            time_s,
            body,
            impulse_ns: self.impulses.iter().take(frames).sum(),
        })
    }
}

impl Responder {
    /// A responder on `library` with `selector` and `config` (decision tracks are kept).
    pub fn new(
        library: Library,
        selector: Box<dyn Selector + Send>,
        config: ReactorConfig,
    ) -> Result<Responder, ResponseError> {
        let config = ReactorConfig {
            keep_decision_tracks: true,
            ..config
        };
        Ok(Responder {
            reactor: Arc::new(Reactor::new(library, selector, config)?),
        })
    }

    /// The offline labeller's responder: default settings, every entry aligned at each
    /// decision (the labels come from the exhaustive search after it), and no decision put
    /// off (a label describes the body 0.2 s after its contact, however poorly it fits).
    pub fn labeller(library: Library) -> Result<Responder, ResponseError> {
        Responder::new(
            library,
            Box::new(crate::response::AllEntries),
            ReactorConfig {
                defer: None,
                ..ReactorConfig::default()
            },
        )
    }

    /// A physics-only responder: a hit actor stays a ragdoll with the pass-1 servos (no
    /// decision), for [`Responder::simulate`] and [`stress`].
    pub fn ragdoll_only(library: Library) -> Result<Responder, ResponseError> {
        Responder::new(
            library,
            Box::new(crate::response::AllEntries),
            ReactorConfig {
                decide: false,
                ..ReactorConfig::default()
            },
        )
    }

    /// `scenario` simulated for `seconds` after contact (on a [`Responder::ragdoll_only`]
    /// responder: pass 1 only): the base motion before, the track after, the health.
    pub fn simulate(&self, scenario: &Scenario, seconds: f32) -> Result<Simulation, ResponseError> {
        crate::physics::impact::check_range("seconds", seconds, &(0.0..=MAX_RESPONSE_S))
            .map_err(RuntimeError::from)?;
        let fps = self.reactor.fps();
        let p = self.play(scenario, Until::Seconds(seconds), true)?;
        let mut health = p.health;
        if !health.lowest_point.is_finite() {
            health.lowest_point = 0.0;
        }
        Ok(Simulation {
            scenario: *scenario,
            impact: p.impact(fps),
            before: p.before,
            striker_path: p.striker,
            track: Track {
                fps,
                frames: p.track_frames,
            },
            health,
            steps: p.steps as usize,
            simulated_s: p.simulated_s as f32,
        })
    }

    /// The library.
    pub fn library(&self) -> &Library {
        &self.reactor.library
    }

    /// Plays `scenario` until `until`.
    fn play(
        &self,
        scenario: &Scenario,
        until: Until,
        record: bool,
    ) -> Result<Played, ResponseError> {
        let r = &self.reactor;
        let mut stage = Stage::new(Arc::clone(r));
        let base = r.base_index(scenario.base)?;
        let clip = r.clip(MotionRef::Base(base));
        crate::physics::impact::check_range("phase", scenario.phase, &(0.0..=clip.duration()))
            .map_err(RuntimeError::from)?;
        // The actor starts where the clip is at its phase: the output is in the clip's frame.
        let (at, heading) = crate::runtime::actor::anchor(&clip.sample(scenario.phase));
        let actor = stage.add_actor(&ActorSpec {
            base: scenario.base,
            position: at,
            heading,
            phase: scenario.phase,
        })?;
        let (opponent, deadline) = match &scenario.impact {
            Impact::Ball(ball) => {
                stage.throw_at(actor, ball)?;
                (None, MAX_FLIGHT_S + MISS_GRACE_S)
            }
            Impact::Opponent(o) => {
                let id = stage.add_opponent(actor, o)?;
                let punch = r.clip(MotionRef::Opponent(0)).duration();
                (Some(id), punch + MISS_GRACE_S)
            }
        };
        let fps = r.fps();
        let mut p = Played {
            before: vec![*stage.actor(actor)?.pose()],
            after: Vec::new(),
            states: vec![ActorState::Mocap],
            striker: vec![striker_shapes(&stage, opponent)],
            contact: None,
            decision: None,
            track: None,
            blend: (None, None),
            response_ms: 0.0,
            track_frames: Vec::new(),
            impulses: Vec::new(),
            health: Health {
                lowest_point: f32::INFINITY,
                ..Health::default()
            },
            steps: 0,
            simulated_s: 0.0,
        };
        let mut contact_wall = None;
        let mut tail = None;
        // Physics steps one at a time, a frame every `per_frame` of them: frames fall at the
        // clip rate from the start, and from the contact on at exact multiples of the frame
        // time after it.
        let h = stage.physics_dt();
        let per_frame = ((1.0 / fps) / h).round().max(1.0) as u64;
        let mut substeps = 0u64;
        loop {
            stage.step(h)?;
            substeps += 1;
            let a = stage.actor(actor)?;
            for e in stage.events().iter().filter(|e| e.actor == actor) {
                // The frame to be recorded next.
                let frame = p.after.len();
                match e.kind {
                    EventKind::Contact { body, .. } if p.contact.is_none() => {
                        p.contact = Some((e.time as f32, body));
                        contact_wall = Some(Instant::now());
                        substeps = 0;
                    }
                    EventKind::Decided { .. } if p.decision.is_none() => {
                        p.decision = a.decision().cloned();
                        p.track = a.decision_track().cloned();
                    }
                    EventKind::BlendStarted => p.blend.0 = p.blend.0.or(Some(frame)),
                    EventKind::ClipStarted => {
                        p.blend.1 = p.blend.1.or(Some(frame));
                        if let Some(t) = contact_wall {
                            p.response_ms = t.elapsed().as_secs_f64() * 1000.0;
                        }
                    }
                    EventKind::BackToBase => tail = tail.or(Some(TAIL_FRAMES)),
                    _ => {}
                }
            }
            if !substeps.is_multiple_of(per_frame) {
                continue;
            }
            let (pose, state) = (*a.pose(), a.state());
            if p.contact.is_some() {
                let impulse = stage.take_contact_impulse(actor)?;
                if record {
                    let time = p.after.len() as f32 / fps;
                    p.track_frames.push(stage.record(actor, time, impulse)?);
                    stage.check_health(actor, &mut p.health)?;
                }
                p.impulses.push(impulse);
                p.after.push(pose);
            } else {
                p.before.push(pose);
            }
            p.states.push(state);
            p.striker.push(striker_shapes(&stage, opponent));
            let since_contact = p.after.len() as f32 / fps;
            let done = match until {
                Until::Seconds(s) => p.contact.is_some() && since_contact + 0.5 / fps >= s,
                Until::Decided => p.decision.is_some(),
                Until::ClipStarted => p.blend.1.is_some(),
                Until::BackToBase => tail == Some(0),
            };
            if let Some(t) = &mut tail {
                *t = t.saturating_sub(1);
            }
            let waited = p.before.len() as f32 / fps;
            if done || since_contact > MAX_RESPONSE_S || (p.contact.is_none() && waited > deadline)
            {
                break;
            }
        }
        p.steps = stage.stats().steps;
        p.simulated_s = stage.time();
        Ok(p)
    }

    /// The full response to `scenario`: contact, decision, lookahead, blend, clip, recovery.
    pub fn respond(&self, scenario: &Scenario) -> Result<Response, ResponseError> {
        let lib = self.library();
        let p = self.play(scenario, Until::BackToBase, false)?;
        let fps = self.reactor.fps();
        let impact = p.impact(fps);
        let reaction = p.decision.as_ref().map(|d| {
            let entry = &lib.entries[d.entry];
            Reaction {
                entry: d.entry,
                name: entry.name.clone(),
                mirrored: entry.mirrored,
                strategy: entry.strategy,
                fs: d.fs,
                fm: d.fm,
                error: d.error,
                widened: d.widened,
                exhaustive: d.exhaustive,
                votes: d.votes.clone(),
            }
        });
        let mut timings = Timings {
            total: p.response_ms,
            ..Timings::default()
        };
        if let Some(d) = &p.decision {
            timings.features = d.timings.features;
            timings.classify = d.timings.classify;
            timings.align = d.timings.align;
            timings.exhaustive = d.timings.exhaustive;
            timings.physics = (timings.total
                - timings.features
                - timings.classify
                - timings.align
                - timings.exhaustive)
                .max(0.0);
            timings.total -= timings.exhaustive;
        }
        let motion = if p.after.is_empty() {
            Clip::new(
                "response",
                fps,
                p.before.last().copied().into_iter().collect(),
            )?
        } else {
            Clip::new("response", fps, p.after)?
        };
        Ok(Response {
            impact,
            before: p.before,
            motion,
            states: p.states,
            reaction,
            blend_frames: (p.blend.0.unwrap_or(0), p.blend.1.unwrap_or(0)),
            striker: p.striker,
            timings,
        })
    }

    /// What the offline labeller records for one scenario: the live feature vector, the
    /// exhaustive best alignment of every entry and the optimised one of every entry, on the
    /// decision's track. `None` when nothing hit.
    pub fn label(&self, scenario: &Scenario) -> Result<Option<Labelled>, ResponseError> {
        let p = self.play(scenario, Until::Decided, false)?;
        let (Some(impact), Some(track)) = (p.impact(self.reactor.fps()), p.track) else {
            return Ok(None);
        };
        Ok(Some(Labelled {
            body: impact.body,
            impulse_ns: impact.impulse_ns,
            exhaustive: self.reactor.exhaustive(&track.body_data)?,
            optimised: self.reactor.optimise_all(&track.body_data)?,
            features: track.features,
        }))
    }

    /// The paper's Table 1 measurement for one scenario: on the decision's track, the
    /// exhaustive search (every entry × fs × fm) and the optimised pipeline (the selector's
    /// candidates, grid + BFGS each) side by side, and the whole response. `None` when
    /// nothing hit.
    pub fn compare_searches(
        &self,
        scenario: &Scenario,
    ) -> Result<Option<SearchComparison>, ResponseError> {
        let p = self.play(scenario, Until::ClipStarted, false)?;
        let Some(track) = p.track else {
            return Ok(None);
        };
        let r = &self.reactor;
        let t = Instant::now();
        let ex = r
            .exhaustive(&track.body_data)?
            .into_iter()
            .min_by(|a, b| a.error.total_cmp(&b.error))
            .ok_or(RuntimeError::NoCandidates)?;
        let exhaustive_ms = t.elapsed().as_secs_f64() * 1000.0;
        let t = Instant::now();
        let selection = r.candidates(&track.features, track.lying);
        let (best, _) = r.align_choice(&track.body_data, &selection.candidates)?;
        let optimised_ms = t.elapsed().as_secs_f64() * 1000.0;
        Ok(Some(SearchComparison {
            strategy: self.library().entries[ex.clip].strategy,
            exhaustive_ms,
            optimised_ms,
            regret: regret(best.error, ex.error),
            response_ms: p.response_ms,
        }))
    }
}

/// The striker's shapes now: every ball, and the opponent's bodies (world frame).
fn striker_shapes(stage: &Stage, opponent: Option<ActorId>) -> Vec<Shape> {
    let mut shapes: Vec<Shape> = stage
        .balls()
        .map(|(_, center, radius)| Shape::Sphere { center, radius })
        .collect();
    if let Some(a) = opponent.and_then(|o| stage.actor(o).ok()) {
        let c = &stage.reactor().library.character;
        let bodies = forward_kinematics(c, a.pose());
        for (shape, t) in c.shapes.iter().zip(&bodies) {
            match *shape {
                Shape::Capsule { a, b, radius } => shapes.push(Shape::Capsule {
                    a: t.transform_point(a),
                    b: t.transform_point(b),
                    radius,
                }),
                Shape::Sphere { center, radius } => shapes.push(Shape::Sphere {
                    center: t.transform_point(center),
                    radius,
                }),
                // The renderer draws boxes only on the character itself.
                Shape::Cuboid { .. } => {}
            }
        }
    }
    shapes
}

/// Simulates the scenarios `sample(0..count)` for `seconds` after contact in parallel (rayon)
/// on a [`Responder::ragdoll_only`] responder, calling `progress` after each; counts failures.
/// Deterministic when `sample` is.
pub fn stress(
    responder: &Responder,
    count: usize,
    seconds: f32,
    sample: &(dyn Fn(u64) -> Scenario + Sync),
    progress: &(dyn Fn() + Sync),
) -> Result<StressReport, ResponseError> {
    use rayon::prelude::*;
    let results: Vec<(Health, bool, f32, f64)> = (0..count as u64)
        .into_par_iter()
        .map(|i| {
            let scenario = sample(i);
            let start = Instant::now();
            let sim = responder.simulate(&scenario, seconds)?;
            let cost = start.elapsed().as_secs_f64();
            progress();
            Ok((sim.health, sim.impact.is_some(), sim.simulated_s, cost))
        })
        .collect::<Result<_, ResponseError>>()?;
    let mut r = StressReport {
        impacts: count,
        lowest_point: f32::INFINITY,
        ..StressReport::default()
    };
    let (mut cost, mut simulated) = (0.0, 0.0);
    for (h, hit, sim_s, c) in results {
        r.hits += usize::from(hit);
        r.misses += usize::from(!hit);
        r.nan += usize::from(h.nan);
        r.explosions += usize::from(h.explosion);
        r.sunk += usize::from(h.sunk);
        r.max_body_speed = r.max_body_speed.max(h.max_body_speed);
        r.max_joint_separation = r.max_joint_separation.max(h.max_joint_separation);
        if hit {
            r.lowest_point = r.lowest_point.min(h.lowest_point);
        }
        cost += c;
        simulated += sim_s as f64;
    }
    r.physics_ms_per_sim_s = if simulated > 0.0 {
        cost * 1000.0 / simulated
    } else {
        0.0
    };
    if !r.lowest_point.is_finite() {
        r.lowest_point = 0.0;
    }
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(exhaustive_ms: f64, optimised_ms: f64, regret: f32) -> SearchComparison {
        SearchComparison {
            strategy: Strategy::StepBack,
            exhaustive_ms,
            optimised_ms,
            regret,
            response_ms: 10.0,
        }
    }

    #[test]
    fn table_1_takes_the_speed_up_per_scenario_and_the_regrets_quantiles() {
        let rows = [
            row(100.0, 1.0, 0.0),
            row(100.0, 4.0, 0.5),
            row(300.0, 1.0, 0.1),
        ];
        let refs: Vec<&SearchComparison> = rows.iter().collect();
        let s = summarise(&refs);
        assert_eq!(s.n, 3);
        assert_eq!(s.exhaustive_ms_median, 100.0);
        assert_eq!(s.optimised_ms_median, 1.0);
        // Per scenario 100×, 25×, 300×: the median ratio, not the ratio of medians.
        assert_eq!(s.speedup_median, 100.0);
        assert!((s.regret_median - 0.1).abs() < 1e-6 && (s.regret_p95 - 0.5).abs() < 1e-6);
        assert_eq!(summarise(&[]), SearchSummary::default());
    }

    #[test]
    fn regret_is_relative_to_the_optimum_and_zero_for_a_perfect_one() {
        assert!((regret(1.5, 1.0) - 0.5).abs() < 1e-6);
        assert_eq!(regret(2.0, 0.0), 0.0);
    }
}
