//! The reactor: what every actor of every stage shares, built once and never changed — the
//! library, the selector, the settings, the precomputed body data of every motion, the exits
//! of every clip (where each reaction, get-up and punch hands over to a base motion), and the
//! decision itself (features, classification, the look-ahead simulation, the alignment).

use crate::library::{BaseKind, Library};
use crate::motion::footlock::FootLockConfig;
use crate::motion::heading::faces_down;
use crate::motion::{Clip, Pose};
use crate::physics::controller::{Controller, ControllerConfig};
use crate::physics::impact::{
    SETTING_ANGLE_RANGE, SETTING_COUNT_RANGE, SETTING_LENGTH_RANGE, SETTING_SECONDS_RANGE,
    SETTING_TURN_RATE_RANGE, ScenarioError, check_count, check_range,
};
use crate::physics::ragdoll::PhysicsConfig;
use crate::physics::track::{Track, TrackFrame};
use crate::response::align::{
    Alignment, GroundTransform, JoinSpan, MotionFeatures, SearchConfig, WindowConfig, exhaustive,
    optimised, window_error,
};
use crate::response::classify::{ClassifierSelector, default_model, svm::SvmModel};
use crate::response::features::FeatureLayout;
use crate::response::select::Selector;
use crate::runtime::RuntimeError;
use crate::runtime::foresight::Foresight;
use serde::{Deserialize, Serialize};
use std::ops::RangeInclusive;
use std::time::Instant;

/// Settings of the runtime. Every field is a named, documented default below.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReactorConfig {
    /// The stage's physics (rate, solver, friction).
    pub physics: PhysicsConfig,
    /// PD gains from contact to the decision, and in the look-ahead simulation (pass 1).
    pub pass1_gains: ControllerConfig,
    /// Gains of the lookahead controller that steers toward the chosen clip.
    pub lookahead_gains: ControllerConfig,
    /// The window error's weights.
    pub window: WindowConfig,
    /// The optimised search's knobs.
    pub search: SearchConfig,
    /// The impact's feature vector handed to the selector.
    pub features: FeatureLayout,
    /// The decision instant after contact, s: features are recorded live until then.
    pub decision_s: f32,
    /// fs is searched from this long after contact, s (at least the decision instant: the
    /// clip cannot be joined before the choice is made).
    pub min_reaction_s: f32,
    /// ... to this long after contact, s.
    pub search_span_s: f32,
    /// A reaction clip is joined no earlier than this long before its onset
    /// ([`crate::library::Entry::onset_s`]), s: its standing lead-in would play as a late
    /// reaction.
    pub join_lead_s: f32,
    /// A reaction clip is joined with at least this much of it left, s: joined at its tail it
    /// would play as a stiff halt.
    pub min_tail_s: f32,
    /// Foot locking of the output, or none.
    pub foot_lock: Option<FootLockConfig>,
    /// The output is raised so that no shape sinks deeper than this under the floor, m
    /// (none: as the motions and the simulation have it).
    pub floor_tolerance: Option<f32>,
    /// Before that, an arm of the output under the floor turns up out of it, elbow then
    /// shoulder, by at most this much each, radians (none: only the whole-body raise). See
    /// [`DEFAULT_MAX_ARM_LIFT`].
    pub max_arm_lift: Option<f32>,
    /// Fastest any joint of the output turns while the output is kinematic or blending (not
    /// while it shows the simulation), rad/s: a crossfade between a flailing simulation and a
    /// clip would otherwise pop ([`Pose::limit_turn`]).
    pub max_turn_rate: f32,
    /// Fastest any joint of the output turns while it shows the simulation, from
    /// [`ReactorConfig::free_hit_s`] after a contact on, rad/s: a light forearm on soft servos
    /// whips round faster than a frame can show.
    pub max_simulated_turn_rate: f32,
    /// The simulation's output is not turn-limited this long after a contact, s (the hit itself
    /// turns bodies fast).
    pub free_hit_s: f32,
    /// A hit during a blend shows the simulation by blending into it from the last output over
    /// this long, s: see [`DEFAULT_REHIT_BLEND_S`].
    pub rehit_blend_s: f32,
    /// When the selector's candidates fit poorly, every other entry is screened and the best
    /// aligned too ([`WidenConfig`]; none: the selector's candidates only).
    pub widen: Option<WidenConfig>,
    /// When even the widened choice fits too poorly, the actor stays a ragdoll and decides
    /// again a little later ([`DeferConfig`]; none: the best alignment is always taken).
    pub defer: Option<DeferConfig>,
    /// Also run the exhaustive search at each decision (for the regret; slow).
    pub with_exhaustive: bool,
    /// A clip that ends with the pelvis lower than this is lying down: a get-up follows, m.
    pub lying_pelvis_height: f32,
    /// A get-up clip is joined within this long of its start, s (it must begin lying).
    pub getup_join_s: f32,
    /// Most physics steps one `step(dt)` call takes (a stall cannot spiral).
    pub max_substeps: u32,
    /// A ball is removed this long after its throw, s (one that never arrives included).
    pub ball_lifetime_s: f32,
    /// Most actors a stage holds.
    pub max_actors: usize,
    /// Most balls in flight on a stage.
    pub max_balls: usize,
    /// Contact impulse in one physics step above which a touch counts as a hit, N·s.
    pub hit_impulse_ns: f32,
    /// The same striker (ball or actor) touching the same actor again within this long is the
    /// same hit, s.
    pub rehit_cooldown_s: f32,
    /// A ball slower than this (relative to the body it touches) cannot hit a character still
    /// playing motion, m/s.
    pub min_hit_speed: f32,
    /// A ball pressed into the floor this deep or more is not pushed by a character playing
    /// motion, m ([`crate::physics::ragdoll::RagdollHooks`]). See [`DEFAULT_MAX_BALL_PRESS`].
    pub max_ball_press: f32,
    /// Let a core that would wait for the live physics step, or for the step's bookkeeping
    /// after it (decisions, contacts, hits), run look-ahead steps ahead of their pace
    /// ([`crate::runtime::foresight::Foresight::advance_paced`]), earliest decision first.
    /// The results are the same either way; off, the look-aheads take only their share of
    /// each live step and leave the other cores to the game.
    pub foresight_work_ahead: bool,
    /// Physics of the look-ahead worlds (default: the stage's; see
    /// [`DEFAULT_FORESIGHT_RATE_HZ`]).
    pub foresight_physics: PhysicsConfig,
    /// Keep each actor's latest decision track (offline: labelling, benchmarks, pictures).
    pub keep_decision_tracks: bool,
    /// Decide and react after a contact; off, a hit actor stays a ragdoll with the pass-1
    /// servos (a physics-only stage: `recoil simulate`, `recoil stress`).
    pub decide: bool,
}

/// Default [`ReactorConfig::floor_tolerance`], m.
pub const DEFAULT_OUTPUT_FLOOR_TOLERANCE: f32 = 0.005;
/// Default [`ReactorConfig::max_arm_lift`], radians: a quarter turn, enough to swing an arm
/// pointing straight down under a lying body out to the floor. A blend from a lying
/// simulation toward a lying clip swings the forearms round a shoulder a few centimetres off
/// the floor and through it, and the whole-body raise then floated the body. In the crowd
/// (100 actors, 10 s), actor-steps raised more than 20 cm, seeds 7 / 9 / 2: 627 / 562 / 401
/// without the arm lift (97 % of them in blends, for a forearm), 364 / 159 / 212 with at most
/// 60° (the library cleaning's [`crate::motion::clean::DEFAULT_MAX_LIMB_LIFT`]), 251 / 117 /
/// 116 with 90°, 295 / 98 / 73 with 120°.
pub const DEFAULT_MAX_ARM_LIFT: f32 = std::f32::consts::FRAC_PI_2;
/// Default [`ReactorConfig::max_turn_rate`], rad/s: 18° per frame at 30 fps.
pub const DEFAULT_MAX_TURN_RATE: f32 = 540.0 * std::f32::consts::PI / 180.0;
/// Default [`ReactorConfig::max_simulated_turn_rate`], rad/s: 24° per frame at 30 fps.
pub const DEFAULT_MAX_SIMULATED_TURN_RATE: f32 = 720.0 * std::f32::consts::PI / 180.0;
/// Default [`ReactorConfig::free_hit_s`], s.
pub const DEFAULT_FREE_HIT_S: f32 = 0.1;
/// Default [`ReactorConfig::rehit_blend_s`], s. During the simulation → clip blend the output
/// is part clip; a hit then switched it to the simulation behind it in one step (a lying
/// body's foot turned 157° in a clip frame, seed 7), a third of the crowd's turns over 45° in
/// the 0.1 s after a contact.
pub const DEFAULT_REHIT_BLEND_S: f32 = 0.1;
/// When and how a decision looks past the selector's candidates ([`ReactorConfig::widen`]):
/// where the best of them aligns with a window error (D) above `above_error`, every other entry
/// is screened by the search's grid alone (its best grid point's D, no BFGS), and the
/// `refined_entries` best of those get the whole optimised search; the best alignment of all
/// is kept.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WidenConfig {
    /// Window error D above which the selector's choice is widened. See
    /// [`DEFAULT_WIDEN_ABOVE_ERROR`].
    pub above_error: f32,
    /// Screened entries given the whole search. See [`DEFAULT_WIDEN_REFINED_ENTRIES`].
    pub refined_entries: usize,
}

impl Default for WidenConfig {
    fn default() -> Self {
        WidenConfig {
            above_error: DEFAULT_WIDEN_ABOVE_ERROR,
            refined_entries: DEFAULT_WIDEN_REFINED_ENTRIES,
        }
    }
}

/// Default [`WidenConfig::above_error`]: the crowd's decisions (100 actors, 10 s, seed 7)
/// align with D median 8.3, p90 15.8; above 14 (one decision in nine, mostly repeat hits on
/// falling or lying bodies) the selector's pick fits poorly, and another entry fits (on seed
/// 7, D 17.4 → 1.3 at best, 14.5 → 14.1 at worst; the winner is anywhere in the votes, from
/// the 2nd to the 16th). A poor fit's blend drives the body toward a far pose: legs swung
/// through the floor or pinched together (crowd seed 6, a foot at 35 m/s with D 17.8). Over 12
/// seeds (7, 9, 2, 11, 6, 3, 10, 1, 12–15), side by side with no widening: pops over 25° 2585
/// → 2158, float frames 81 → 83, explosions 2 → 1; got up 260 → 311, back to base 1789 → 1662
/// (more falls). On 6 of them, aligning every entry fully instead of screening: the same
/// choices on seed 7, pops 1111 against 1106; widening above 10: pops 1109, floats 81 (against
/// 43); above 18: 1234 / 42; always: 1091 / 52. The price is the per-hit spike: seed 7 p99
/// 0.84–0.94 → 2.7–3.2 ms (screening 16 entries; aligning them fully: 4.3–6.2 ms).
pub const DEFAULT_WIDEN_ABOVE_ERROR: f32 = 14.0;
/// Default [`WidenConfig::refined_entries`]: on seed 7 the two best screened entries hold
/// every choice that aligning all of them fully makes.
pub const DEFAULT_WIDEN_REFINED_ENTRIES: usize = 2;
/// When a decision is put off ([`ReactorConfig::defer`]): where the best alignment (after any
/// widening) still has a window error (D) above `above_error`, no clip fits the body's motion,
/// and the lookahead would drive it toward a far pose. The actor stays a ragdoll on the pass-1
/// servos (holding its pose of the moment) and decides again from its state then, as after a
/// contact without a striker; at most `max_deferrals` times per hit, after which the best
/// alignment is taken.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DeferConfig {
    /// Window error D above which a decision is put off. See [`DEFAULT_DEFER_ABOVE_ERROR`].
    pub above_error: f32,
    /// Most deferrals after one hit. See [`DEFAULT_MAX_DEFERRALS`].
    pub max_deferrals: u32,
}

impl Default for DeferConfig {
    fn default() -> Self {
        DeferConfig {
            above_error: DEFAULT_DEFER_ABOVE_ERROR,
            max_deferrals: DEFAULT_MAX_DEFERRALS,
        }
    }
}

/// Default [`DeferConfig::above_error`]: above every ordinary fit. Of 1 450 crowd decisions
/// (100 actors, 10 s, seeds 7, 9, 11) after widening, 36 had D 14–20 and one D 35: a walker
/// flung head over heels by a ball at 65 m/s, whose lookahead toward a dive roll whipped the
/// legs to 20–30 m/s (seed 11's explosion). Deferred twice (D 35, 33.5) it took a fall at D 42
/// with nothing flung. That ball came from a solver fault since fixed
/// ([`crate::physics::ragdoll::Ragdoll::set_kinematic_targets`]); after the fix no decision
/// of 12 seeds (7, 9, 2, 11, 6, 3, 10, 1, 12–15) is deferred: this is a guard for hits no clip
/// answers.
pub const DEFAULT_DEFER_ABOVE_ERROR: f32 = 20.0;
/// Default [`DeferConfig::max_deferrals`]: a body still tumbling 0.6 s after its hit takes the
/// best fit there is rather than stay limp.
pub const DEFAULT_MAX_DEFERRALS: u32 = 2;
/// Valid [`WidenConfig::above_error`] and [`DeferConfig::above_error`] (window error D).
pub const WIDEN_ERROR_RANGE: RangeInclusive<f32> = 0.0..=1.0e6;
/// Default [`ReactorConfig::join_lead_s`], s: none — joined at its onset, a clip moves at
/// once. Measured with `recoil quality` side by side: a 0.1 s lead played as a late start,
/// and the pelvis' share of hits moved along the push went 87.8 % → 93.9 % (default set) and
/// 78.0 % → 81.3 % (160 hits, seed 1) without it, nothing else worse.
pub const DEFAULT_JOIN_LEAD_S: f32 = 0.0;
/// Default [`ReactorConfig::min_tail_s`], s.
pub const DEFAULT_MIN_TAIL_S: f32 = 0.8;

/// Entries aligned for a hit on a character lying on the ground, per way of lying (the get-up
/// a fall ends in: face down, face up), the best-voted of each: one, as more would cost 6
/// alignments (≈ 4 ms) each. Both ways, because the classifier's votes say nothing about how
/// a body already down lies: the best-voted two, both face up, left a body lying face down a
/// clip to be turned over into (crowd seed 7: 106 of 151 such hits offered one way only, and a
/// sixth of all blends turned a lying pelvis more than 90°).
pub const LYING_CANDIDATES_PER_WAY: usize = 1;
/// Default decision instant, s (the paper records features 0–0.2 s after contact).
pub const DEFAULT_DECISION_S: f32 = 0.2;
/// Default earliest fs, s.
pub const DEFAULT_MIN_REACTION_S: f32 = 0.2;
/// Default latest fs, s.
pub const DEFAULT_SEARCH_SPAN_S: f32 = 0.8;
/// Default lying threshold: standing, the pelvis is ≈ 1 m up; kneeling ≈ 0.6 m.
pub const DEFAULT_LYING_PELVIS_HEIGHT: f32 = 0.45;
/// Default get-up join span, s.
pub const DEFAULT_GETUP_JOIN_S: f32 = 0.5;
/// Default substep cap per `step` (4 steps at 120 Hz: 33 ms of simulated time).
pub const DEFAULT_MAX_SUBSTEPS: u32 = 4;
/// Default ball lifetime, s.
pub const DEFAULT_BALL_LIFETIME_S: f32 = 6.0;
/// Default actor cap (memory: ≈ 30 KiB of physics per actor).
pub const DEFAULT_MAX_ACTORS: usize = 2000;
/// Default ball cap.
pub const DEFAULT_MAX_BALLS: usize = 1000;
/// Default hit impulse, N·s (a 5 kg ball at 1 m/s; walking contact between two kinematic
/// characters is a hit whatever its impulse).
pub const DEFAULT_HIT_IMPULSE_NS: f32 = 5.0;
/// Default re-hit cooldown, s.
pub const DEFAULT_REHIT_COOLDOWN_S: f32 = 0.4;
/// Default slowest hitting ball, m/s: a ball rolling slower than a brisk walk — kicked about by
/// the character's own get-up — is no hit (the slowest throws, 3 m/s, arrive faster).
pub const DEFAULT_MIN_HIT_SPEED: f32 = 2.0;
/// Default [`ReactorConfig::max_ball_press`], m: twice the solver's allowed overlap (5 mm).
/// Crowd seed 13: a lying character's clip pressed a resting ball 4 cm into the floor under its
/// arm, a push made it dynamic, and the arm flew at 35 m/s. Over 12 seeds side by side with
/// no limit: explosions 1 → 1 (seed 13's gone; seed 11's new, a lookahead toward a clip that
/// fits nothing, D 35), pops over 25° 2158 → 2214, float frames 83 → 83. Not pushing a ball
/// too slow to hit at all (walkers walking through resting balls) had 0 explosions, pops 2129,
/// floats 86, but the overlap shows wherever balls lie.
pub const DEFAULT_MAX_BALL_PRESS: f32 = 0.01;
/// Default look-ahead physics rate, Hz: the stage's (the look-ahead predicts the live world).
/// Measured when the stage ran 240 Hz × 2 substeps × 4 iterations (`recoil bench`'s 50 walk
/// impacts): look-aheads at 120 Hz × 2 × 4 made the crowd ≈ 20 % faster but the optimised
/// search's p95 regret rose from 5.2 % to 15.7 %; a look-ahead at 240 Hz beside a 120 Hz stage
/// (both 480 Hz substeps) gave `recoil quality` no better responses than 120 Hz both.
pub const DEFAULT_FORESIGHT_RATE_HZ: f32 = crate::physics::ragdoll::DEFAULT_RATE_HZ;

/// Valid [`ReactorConfig::search_span_s`] and [`ReactorConfig::decision_s`], s: every
/// decision simulates the span ahead (and keeps its track), so its length bounds a decision's
/// cost and memory.
pub const SEARCH_SPAN_RANGE_S: RangeInclusive<f32> = 0.0..=5.0;
/// Valid [`ReactorConfig::hit_impulse_ns`], N·s.
pub const HIT_IMPULSE_RANGE_NS: RangeInclusive<f32> = 0.0..=1.0e4;
/// Valid [`ReactorConfig::min_hit_speed`], m/s.
pub const MIN_HIT_SPEED_RANGE: RangeInclusive<f32> = 0.0..=200.0;
/// Valid foot-lock shares ([`FootLockConfig::max_stretch`], [`FootLockConfig::min_hip_height`]).
pub const FOOT_LOCK_SHARE_RANGE: RangeInclusive<f32> = 0.0..=10.0;

impl ReactorConfig {
    /// Every setting finite and inside its range: the ranges above, [`PhysicsConfig::validate`],
    /// [`ControllerConfig::validate`], [`WindowConfig::validate`] and the `SETTING_*` ranges
    /// of [`crate::physics::impact`]; every feature slice between contact and the decision;
    /// at least one physics step per `step` call. [`Reactor::new`] calls it.
    pub fn validate(&self) -> Result<(), RuntimeError> {
        let section = |section| move |setting| RuntimeError::Config { section, setting };
        self.physics.validate().map_err(section("physics"))?;
        self.foresight_physics
            .validate()
            .map_err(section("foresight_physics"))?;
        self.pass1_gains
            .validate()
            .map_err(section("pass1_gains"))?;
        self.lookahead_gains
            .validate()
            .map_err(section("lookahead_gains"))?;
        self.window.validate()?;
        self.validate_search().map_err(section("search"))?;
        if let Some(lock) = &self.foot_lock {
            validate_foot_lock(lock).map_err(section("foot_lock"))?;
        }
        self.validate_own().map_err(section("reactor"))?;
        let decided = 0.0..=self.decision_s;
        for &s in &self.features.slices_s {
            check_range("slices_s", s, &decided).map_err(section("features"))?;
        }
        Ok(())
    }

    fn validate_search(&self) -> Result<(), ScenarioError> {
        let s = &self.search;
        let at_least_one = 1.0..=*SETTING_COUNT_RANGE.end();
        check_count("grid_step", s.grid_step, &at_least_one)?;
        check_count("grid_stride", s.grid_stride, &at_least_one)?;
        check_count("patience", s.patience, &at_least_one)?;
        check_count("refined_starts", s.refined_starts, &SETTING_COUNT_RANGE)?;
        check_count("bfgs_iterations", s.bfgs_iterations, &SETTING_COUNT_RANGE)?;
        check_count("polish_radius", s.polish_radius, &SETTING_COUNT_RANGE)
    }

    fn validate_own(&self) -> Result<(), ScenarioError> {
        let seconds = &SETTING_SECONDS_RANGE;
        check_range("decision_s", self.decision_s, &SEARCH_SPAN_RANGE_S)?;
        check_range("min_reaction_s", self.min_reaction_s, &SEARCH_SPAN_RANGE_S)?;
        check_range("search_span_s", self.search_span_s, &SEARCH_SPAN_RANGE_S)?;
        check_range("join_lead_s", self.join_lead_s, seconds)?;
        check_range("min_tail_s", self.min_tail_s, seconds)?;
        if let Some(t) = self.floor_tolerance {
            check_range("floor_tolerance", t, &SETTING_LENGTH_RANGE)?;
        }
        if let Some(a) = self.max_arm_lift {
            check_range("max_arm_lift", a, &SETTING_ANGLE_RANGE)?;
        }
        check_range(
            "max_turn_rate",
            self.max_turn_rate,
            &SETTING_TURN_RATE_RANGE,
        )?;
        check_range(
            "max_simulated_turn_rate",
            self.max_simulated_turn_rate,
            &SETTING_TURN_RATE_RANGE,
        )?;
        check_range("free_hit_s", self.free_hit_s, seconds)?;
        check_range("rehit_blend_s", self.rehit_blend_s, seconds)?;
        if let Some(w) = self.widen {
            check_range("widen.above_error", w.above_error, &WIDEN_ERROR_RANGE)?;
            check_count(
                "widen.refined_entries",
                w.refined_entries,
                &(1.0..=*SETTING_COUNT_RANGE.end()),
            )?;
        }
        if let Some(d) = self.defer {
            check_range("defer.above_error", d.above_error, &WIDEN_ERROR_RANGE)?;
            check_count(
                "defer.max_deferrals",
                d.max_deferrals as usize,
                &SETTING_COUNT_RANGE,
            )?;
        }
        check_range(
            "lying_pelvis_height",
            self.lying_pelvis_height,
            &SETTING_LENGTH_RANGE,
        )?;
        check_range("getup_join_s", self.getup_join_s, seconds)?;
        check_count(
            "max_substeps",
            self.max_substeps as usize,
            &(1.0..=*SETTING_COUNT_RANGE.end()),
        )?;
        check_range("ball_lifetime_s", self.ball_lifetime_s, seconds)?;
        check_range("hit_impulse_ns", self.hit_impulse_ns, &HIT_IMPULSE_RANGE_NS)?;
        check_range("rehit_cooldown_s", self.rehit_cooldown_s, seconds)?;
        check_range("min_hit_speed", self.min_hit_speed, &MIN_HIT_SPEED_RANGE)?;
        check_range("max_ball_press", self.max_ball_press, &SETTING_LENGTH_RANGE)
    }
}

impl ReactorConfig {
    /// This config with one setting changed: `key` is its path (`foresight_work_ahead`,
    /// `physics.solver_iterations`, `foot_lock.max_slide`), `value` its JSON (`false`, `3`,
    /// `0.25`, `null` for an optional setting turned off; a bare word is a string, as for
    /// `search.bfgs_differences=forward`). The result is validated
    /// ([`ReactorConfig::validate`]).
    pub fn with_setting(&self, key: &str, value: &str) -> Result<ReactorConfig, RuntimeError> {
        let bad = |reason: String| RuntimeError::Setting {
            key: key.to_string(),
            reason,
        };
        let value: serde_json::Value = serde_json::from_str(value)
            .unwrap_or_else(|_| serde_json::Value::String(value.to_string()));
        let mut root = serde_json::to_value(self).map_err(|e| bad(e.to_string()))?;
        let mut at = &mut root;
        for part in key.split('.') {
            let serde_json::Value::Object(fields) = at else {
                return Err(bad(format!(
                    "`{part}` is below a setting that is off or has no parts (set that whole)"
                )));
            };
            let names = fields.keys().cloned().collect::<Vec<_>>().join(", ");
            at = fields
                .get_mut(part)
                .ok_or_else(|| bad(format!("no setting `{part}` here (there are: {names})")))?;
        }
        *at = value;
        let config: ReactorConfig = serde_json::from_value(root).map_err(|e| bad(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }
}

/// The foot lock's lengths, time and shares inside their ranges.
fn validate_foot_lock(lock: &FootLockConfig) -> Result<(), ScenarioError> {
    let length = &SETTING_LENGTH_RANGE;
    check_range("plant_height", lock.plant_height, length)?;
    check_range("max_offset", lock.max_offset, length)?;
    check_range("release_s", lock.release_s, &SETTING_SECONDS_RANGE)?;
    check_range("step_height", lock.step_height, length)?;
    check_range("full_step", lock.full_step, length)?;
    check_range("max_stretch", lock.max_stretch, &FOOT_LOCK_SHARE_RANGE)?;
    if let Some(h) = lock.min_hip_height {
        check_range("min_hip_height", h, &FOOT_LOCK_SHARE_RANGE)?;
    }
    Ok(())
}

impl Default for ReactorConfig {
    fn default() -> Self {
        ReactorConfig {
            physics: PhysicsConfig::default(),
            pass1_gains: ControllerConfig::ragdoll_like(),
            lookahead_gains: ControllerConfig::tracking(),
            window: WindowConfig::default(),
            search: SearchConfig::default(),
            features: FeatureLayout::default(),
            decision_s: DEFAULT_DECISION_S,
            min_reaction_s: DEFAULT_MIN_REACTION_S,
            search_span_s: DEFAULT_SEARCH_SPAN_S,
            join_lead_s: DEFAULT_JOIN_LEAD_S,
            min_tail_s: DEFAULT_MIN_TAIL_S,
            foot_lock: Some(FootLockConfig::default()),
            floor_tolerance: Some(DEFAULT_OUTPUT_FLOOR_TOLERANCE),
            max_arm_lift: Some(DEFAULT_MAX_ARM_LIFT),
            max_turn_rate: DEFAULT_MAX_TURN_RATE,
            max_simulated_turn_rate: DEFAULT_MAX_SIMULATED_TURN_RATE,
            free_hit_s: DEFAULT_FREE_HIT_S,
            rehit_blend_s: DEFAULT_REHIT_BLEND_S,
            widen: Some(WidenConfig::default()),
            defer: Some(DeferConfig::default()),
            with_exhaustive: false,
            lying_pelvis_height: DEFAULT_LYING_PELVIS_HEIGHT,
            getup_join_s: DEFAULT_GETUP_JOIN_S,
            max_substeps: DEFAULT_MAX_SUBSTEPS,
            ball_lifetime_s: DEFAULT_BALL_LIFETIME_S,
            max_actors: DEFAULT_MAX_ACTORS,
            max_balls: DEFAULT_MAX_BALLS,
            hit_impulse_ns: DEFAULT_HIT_IMPULSE_NS,
            rehit_cooldown_s: DEFAULT_REHIT_COOLDOWN_S,
            min_hit_speed: DEFAULT_MIN_HIT_SPEED,
            max_ball_press: DEFAULT_MAX_BALL_PRESS,
            foresight_work_ahead: true,
            foresight_physics: PhysicsConfig {
                rate_hz: DEFAULT_FORESIGHT_RATE_HZ,
                ..PhysicsConfig::default()
            },
            keep_decision_tracks: false,
            decide: true,
        }
    }
}

/// A motion of the library, by kind and index.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(tag = "kind", content = "index", rename_all = "snake_case")]
pub enum MotionRef {
    /// `library.base_motions[i]`.
    Base(usize),
    /// `library.entries[i]` (a reaction).
    Entry(usize),
    /// `library.getup_motions[i]`.
    GetUp(usize),
    /// `library.opponent_motions[i]`.
    Opponent(usize),
}

/// Where a clip hands over once it ends: the window-error alignment of its last window
/// against the base loop, or (lying) against the openings of the get-up clips.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Exit {
    /// The motion joined: a base motion or a get-up.
    pub to: MotionRef,
    /// Its frame at the start of the hand-over.
    pub fm: f32,
    /// The window error there.
    pub error: f32,
}

/// The choice made for one hit (the per-hit spike).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Decision {
    /// Index into the library's entries.
    pub entry: usize,
    pub mirrored: bool,
    /// Simulation frames after contact (clip rate) and clip frame of the alignment.
    pub fs: f32,
    pub fm: f32,
    /// Window error there.
    pub error: f32,
    /// The selector's candidates fitted worse than [`ReactorConfig::widen`] allows, so
    /// every entry was screened.
    pub widened: bool,
    /// The selector's (entry, votes), most first.
    pub votes: Vec<(usize, f32)>,
    /// The exhaustive optimum over every entry ([`ReactorConfig::with_exhaustive`]).
    pub exhaustive: Option<Alignment>,

    /// Milliseconds per stage of the decision.
    pub timings: DecisionTimings,
}

/// Milliseconds per stage of one decision.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct DecisionTimings {
    pub features: f64,
    pub classify: f64,
    /// What was left of the look-ahead simulation at the decision instant.
    pub physics: f64,
    pub align: f64,
    /// All of it, without the diagnostic exhaustive search: the per-hit spike.
    pub total: f64,
    /// The diagnostic exhaustive search (0 without it).
    pub exhaustive: f64,
}

/// What the decision saw: the whole pass-1 track (live frames to the decision, look-ahead
/// frames after) and its body data, for offline use (labelling, pictures).
#[derive(Clone, Debug)]
pub struct DecisionTrack {
    pub track: Track,
    /// The character lay on the ground at contact ([`Reactor::candidates`]).
    pub lying: bool,
    pub features: Vec<f32>,
    pub body_data: MotionFeatures,
}

/// The shared, immutable part of the runtime (see the module docs).
pub struct Reactor {
    pub library: Library,
    pub config: ReactorConfig,
    selector: Box<dyn Selector + Send>,
    entries: Vec<MotionFeatures>,
    pass1: Controller,
    lookahead: Controller,
    /// Per base motion: the frame its loop jumps back to from its last window.
    loops: Vec<Exit>,
    /// Per entry, per base motion.
    entry_exits: Vec<Vec<Exit>>,
    /// Per get-up, per base motion.
    getup_exits: Vec<Vec<Exit>>,
    /// Per opponent motion, per base motion.
    opponent_exits: Vec<Vec<Exit>>,
}

/// The shipped SVM as an owned selector (top-1).
pub struct DefaultSelector {
    model: SvmModel,
    top_k: usize,
}

impl DefaultSelector {
    /// The shipped model ([`default_model`]) aligning its `top_k` best entries.
    pub fn new(top_k: usize) -> Result<DefaultSelector, RuntimeError> {
        Ok(DefaultSelector {
            model: default_model()?,
            top_k,
        })
    }

    /// A loaded model aligning its `top_k` best entries.
    pub fn with_model(model: SvmModel, top_k: usize) -> DefaultSelector {
        DefaultSelector { model, top_k }
    }
}

impl Selector for DefaultSelector {
    fn select(&self, features: &[f32], entries: usize) -> crate::response::Selection {
        ClassifierSelector {
            classifier: &self.model,
            top_k: self.top_k,
        }
        .select(features, entries)
    }
}

/// Frames per second of every clip of the library (the track's rate).
fn library_fps(library: &Library) -> f32 {
    library.entries.first().map_or(30.0, |e| e.clip.fps())
}

impl Reactor {
    /// The reactor on `library` with the shipped SVM (top-1) and default settings.
    pub fn with_default_model(library: Library) -> Result<Reactor, RuntimeError> {
        Reactor::new(
            library,
            Box::new(DefaultSelector::new(1)?),
            ReactorConfig::default(),
        )
    }

    /// Precomputes the body data of every motion and the exits of every clip.
    pub fn new(
        library: Library,
        selector: Box<dyn Selector + Send>,
        config: ReactorConfig,
    ) -> Result<Reactor, RuntimeError> {
        config.validate()?;
        let c = &library.character;
        let data = |clip: &Clip| MotionFeatures::new(&clip.name, c, clip.poses(), clip.fps());
        let entries = library
            .entries
            .iter()
            .map(|e| {
                let fps = e.clip.fps();
                Ok(data(&e.clip)?.with_join(JoinSpan {
                    first: ((e.onset_s - config.join_lead_s).max(0.0) * fps).round() as usize,
                    tail: (config.min_tail_s.max(0.0) * fps).round() as usize,
                }))
            })
            .collect::<Result<Vec<_>, RuntimeError>>()?;
        let all = |motions: &[crate::library::Motion]| {
            motions
                .iter()
                .map(|m| data(&m.clip))
                .collect::<Result<Vec<_>, _>>()
        };
        let (bases, getups, opponents) = (
            all(&library.base_motions)?,
            all(&library.getup_motions)?,
            all(&library.opponent_motions)?,
        );
        if bases.is_empty() {
            return Err(RuntimeError::NoBaseMotion(BaseKind::Walk));
        }
        let w = config.window.window;
        let fps = library_fps(&library);
        let tail = |m: &MotionFeatures| m.frames().saturating_sub(w) as f32;
        // The best fm of `to` in [0, last] for the window at `fs` of `from`.
        let best = |from: &MotionFeatures, fs: f32, to: &MotionFeatures, r: MotionRef, last| {
            let last = usize::min(last, to.frames().saturating_sub(w));
            (0..=last)
                .map(|fm| Exit {
                    to: r,
                    fm: fm as f32,
                    error: window_error(from, to, fs, fm as f32, &config.window),
                })
                .min_by(|a, b| a.error.total_cmp(&b.error))
                .expect("a non-empty span")
        };
        let to_base = |from: &MotionFeatures| -> Vec<Exit> {
            bases
                .iter()
                .enumerate()
                .map(|(b, base)| best(from, tail(from), base, MotionRef::Base(b), usize::MAX))
                .collect()
        };
        let getup_last = (config.getup_join_s * fps).round() as usize;
        let entry_exits = library
            .entries
            .iter()
            .zip(&entries)
            .map(|(e, m)| {
                let last = e.clip.poses().last().expect("clips hold frames");
                let lying = last.root_position.y < config.lying_pelvis_height;
                if lying && !getups.is_empty() {
                    let getup = getups
                        .iter()
                        .enumerate()
                        .map(|(g, to)| best(m, tail(m), to, MotionRef::GetUp(g), getup_last))
                        .min_by(|a, b| a.error.total_cmp(&b.error))
                        .expect("get-ups exist");
                    vec![getup; bases.len()]
                } else {
                    to_base(m)
                }
            })
            .collect();
        let loops = bases
            .iter()
            .enumerate()
            .map(|(b, m)| best(m, tail(m), m, MotionRef::Base(b), m.frames() / 2))
            .collect();
        Ok(Reactor {
            pass1: Controller::new(c, &config.pass1_gains),
            lookahead: Controller::new(c, &config.lookahead_gains),
            getup_exits: getups.iter().map(&to_base).collect(),
            opponent_exits: opponents.iter().map(&to_base).collect(),
            entry_exits,
            loops,
            entries,
            selector,
            library,
            config,
        })
    }

    /// Frames per second of the library's clips and of every decision track.
    pub fn fps(&self) -> f32 {
        library_fps(&self.library)
    }

    /// The clip of a motion.
    pub fn clip(&self, m: MotionRef) -> &Clip {
        let l = &self.library;
        match m {
            MotionRef::Base(i) => &l.base_motions[i].clip,
            MotionRef::Entry(i) => &l.entries[i].clip,
            MotionRef::GetUp(i) => &l.getup_motions[i].clip,
            MotionRef::Opponent(i) => &l.opponent_motions[i].clip,
        }
    }

    /// The index of the first base motion of `kind`.
    pub fn base_index(&self, kind: BaseKind) -> Result<usize, RuntimeError> {
        self.library
            .base_motions
            .iter()
            .position(|m| m.kind == Some(kind))
            .ok_or(RuntimeError::NoBaseMotion(kind))
    }

    /// Where `m` hands over when it ends, for an actor whose base motion is `base` (a base
    /// motion hands over to itself: its loop point).
    pub fn exit(&self, m: MotionRef, base: usize) -> Exit {
        match m {
            MotionRef::Base(b) => self.loops[b],
            MotionRef::Entry(i) => self.entry_exits[i][base],
            MotionRef::GetUp(i) => self.getup_exits[i][base],
            MotionRef::Opponent(i) => self.opponent_exits[i][base],
        }
    }

    /// The frame at which a motion's hand-over starts (its last window).
    pub fn exit_frame(&self, m: MotionRef) -> f32 {
        let n = self.clip(m).frame_count();
        n.saturating_sub(self.config.window.window) as f32
    }

    /// The pass-1 ("ragdoll-like") servos.
    pub fn pass1_controller(&self) -> &Controller {
        &self.pass1
    }

    /// The lookahead servos.
    pub fn lookahead_controller(&self) -> &Controller {
        &self.lookahead
    }

    /// Live physics steps from a contact to its decision: the decision is due after the step
    /// that ends within half a step of [`ReactorConfig::decision_s`] after the contact.
    pub fn decision_steps(&self) -> u32 {
        let dt = 1.0 / self.config.physics.rate_hz;
        ((self.config.decision_s / dt - 0.5).ceil() as u32).max(1)
    }

    /// The simulation frames after contact searched for fs.
    fn fs_span(&self) -> std::ops::RangeInclusive<usize> {
        let frames = |s: f32| (s * self.fps()).round() as usize;
        let first = self.config.min_reaction_s.max(self.config.decision_s);
        frames(first)..=frames(self.config.search_span_s.max(first))
    }

    /// How long after contact the decision track runs, s: the fs span and a window after it.
    pub fn track_s(&self) -> f32 {
        self.config.search_span_s.max(self.config.decision_s)
            + (self.config.window.window + 1) as f32 / self.fps()
    }

    /// The decision for one hit: the live frames since contact give the features; the
    /// look-ahead track (`foresight`, finished here if it has not yet covered the search span)
    /// is what the selector's candidates are aligned on.
    pub fn decide(
        &self,
        live: &[TrackFrame],
        foresight: &mut Foresight,
    ) -> Result<(Decision, DecisionTrack), RuntimeError> {
        let start = Instant::now();
        let mut timings = DecisionTimings::default();
        let fps = self.fps();
        let t = Instant::now();
        let live_track = Track {
            fps,
            frames: live.to_vec(),
        };
        let features = self.config.features.extract(&live_track)?;
        timings.features = ms(t);
        let t = Instant::now();
        let lying = live.first().is_some_and(|f| self.is_lying(&f.pose));
        let selection = self.candidates(&features, lying);
        timings.classify = ms(t);

        let t = Instant::now();
        foresight.finish(self);
        timings.physics = ms(t);

        let t = Instant::now();
        let track = foresight.track.clone();
        let poses: Vec<Pose> = track.frames.iter().map(|f| f.pose).collect();
        let body_data = MotionFeatures::new("simulation", &self.library.character, &poses, fps)?;
        let (best, widened) = self.align_choice(&body_data, &selection.candidates)?;
        timings.align = ms(t);
        timings.total = ms(start);
        let t = Instant::now();
        let exhaustive = if self.config.with_exhaustive {
            self.exhaustive(&body_data)?
                .into_iter()
                .min_by(|a, b| a.error.total_cmp(&b.error))
        } else {
            None
        };
        timings.exhaustive = ms(t);
        let entry = &self.library.entries[best.clip];
        Ok((
            Decision {
                entry: best.clip,
                mirrored: entry.mirrored,
                fs: best.fs,
                fm: best.fm,
                error: best.error,
                widened,
                votes: selection.votes,
                exhaustive,
                timings,
            },
            DecisionTrack {
                track,
                lying,
                features,
                body_data,
            },
        ))
    }

    /// The entries aligned for a hit on a character lying on the ground: of the entries that
    /// end lying (the falls), [`LYING_CANDIDATES_PER_WAY`] for each get-up they end in (each
    /// way of lying: face down, face up), the most voted (`votes`: entry, votes) first, then
    /// in entry order. Empty when no entry ends lying.
    pub fn lying_candidates(&self, votes: &[(usize, f32)]) -> Vec<usize> {
        let getup = |k: usize| match self.entry_exits.get(k).and_then(|e| e.first()) {
            Some(Exit {
                to: MotionRef::GetUp(g),
                ..
            }) => Some(*g),
            _ => None,
        };
        let mut lying =
            Vec::with_capacity(LYING_CANDIDATES_PER_WAY * self.library.getup_motions.len());
        let voted_first = votes.iter().map(|v| v.0);
        for k in voted_first.chain(0..self.library.entries.len()) {
            let Some(g) = getup(k) else { continue };
            let same_way = lying.iter().filter(|&&j| getup(j) == Some(g)).count();
            if same_way < LYING_CANDIDATES_PER_WAY && !lying.contains(&k) {
                lying.push(k);
            }
        }
        lying
    }

    /// The entries to align for a hit with the full feature vector `features`: the
    /// selector's choice, or for a character `lying` on the ground at contact (the
    /// classifier's examples all stand) [`Reactor::lying_candidates`], the falls (when the
    /// library has any).
    pub fn candidates(&self, features: &[f32], lying: bool) -> crate::response::Selection {
        let mut selection = self.selector.select(features, self.library.entries.len());
        if lying {
            let falls = self.lying_candidates(&selection.votes);
            if !falls.is_empty() {
                selection.candidates = falls;
            }
        }
        selection
    }

    /// The reaction aligned on a decision track: the best optimised alignment among
    /// `candidates`, or, where that fits poorly ([`ReactorConfig::widen`]), the best after
    /// screening every other entry (`true`: widened); a choice that keeps a lying body's way
    /// comes before one that fits better ([`Reactor::turns_over`]).
    pub fn align_choice(
        &self,
        body_data: &MotionFeatures,
        candidates: &[usize],
    ) -> Result<(Alignment, bool), RuntimeError> {
        let best = self.align_candidates(body_data, candidates)?;
        let Some(widen) = self.config.widen.filter(|w| best.error > w.above_error) else {
            return Ok((best, false));
        };
        let grid_only = SearchConfig {
            refined_starts: 1,
            bfgs_iterations: 0,
            polish_radius: 0,
            ..self.config.search
        };
        let span = self.fs_span();
        let mut screened = Vec::with_capacity(self.entries.len());
        for (k, clip) in self.entries.iter().enumerate() {
            if !candidates.contains(&k) {
                screened.push(optimised(
                    body_data,
                    clip,
                    k,
                    span.clone(),
                    &self.config.window,
                    &grid_only,
                )?);
            }
        }
        screened.sort_by(|a, b| a.error.total_cmp(&b.error));
        let refine: Vec<usize> = screened
            .iter()
            .take(widen.refined_entries)
            .map(|a| a.clip)
            .collect();
        Ok(match self.align_candidates(body_data, &refine) {
            Ok(wide) if self.is_better(body_data, &wide, &best) => (wide, true),
            _ => (best, true),
        })
    }

    /// Whether alignment `a` on the decision track `body_data` turns a lying body over: the
    /// track lies one way at fs and the clip the other at fm (face down, face up), so the
    /// blend would roll the body over.
    pub fn turns_over(&self, body_data: &MotionFeatures, a: &Alignment) -> bool {
        let height = self.config.lying_pelvis_height;
        let Some(clip) = self.entries.get(a.clip) else {
            return false;
        };
        match (
            body_data.lying_way(a.fs, height),
            clip.lying_way(a.fm, height),
        ) {
            (Some(sim), Some(clip)) => sim != clip,
            _ => false,
        }
    }

    /// Whether `a` is a better choice than `b`: it does not turn the body over where `b`
    /// does ([`Reactor::turns_over`]), or both alike and it fits better.
    fn is_better(&self, body_data: &MotionFeatures, a: &Alignment, b: &Alignment) -> bool {
        match (self.turns_over(body_data, a), self.turns_over(body_data, b)) {
            (false, true) => true,
            (true, false) => false,
            _ => a.error < b.error,
        }
    }

    /// The best optimised alignment among `candidates` on a decision track: the best fit among
    /// those that keep a lying body's way, if any do ([`Reactor::turns_over`]).
    pub fn align_candidates(
        &self,
        body_data: &MotionFeatures,
        candidates: &[usize],
    ) -> Result<Alignment, RuntimeError> {
        let mut best: Option<Alignment> = None;
        for &k in candidates {
            let clip = self.entries.get(k).ok_or(RuntimeError::BadCandidate(k))?;
            let a = optimised(
                body_data,
                clip,
                k,
                self.fs_span(),
                &self.config.window,
                &self.config.search,
            )?;
            if best.is_none_or(|b| self.is_better(body_data, &a, &b)) {
                best = Some(a);
            }
        }
        best.ok_or(RuntimeError::NoCandidates)
    }

    /// The exhaustive best alignment of every entry on a decision track, in entry order.
    pub fn exhaustive(&self, body_data: &MotionFeatures) -> Result<Vec<Alignment>, RuntimeError> {
        Ok(exhaustive(
            body_data,
            &self.entries,
            self.fs_span(),
            &self.config.window,
        )?)
    }

    /// The optimised alignment of every entry on a decision track, in entry order.
    pub fn optimise_all(&self, body_data: &MotionFeatures) -> Result<Vec<Alignment>, RuntimeError> {
        (0..self.entries.len())
            .map(|k| {
                Ok(optimised(
                    body_data,
                    &self.entries[k],
                    k,
                    self.fs_span(),
                    &self.config.window,
                    &self.config.search,
                )?)
            })
            .collect()
    }

    /// Where a transition from the output pose `current` places a clip's `raw` pose: the
    /// root-anchored `place`, shifted onto the feet down in both when foot locking is on
    /// ([`crate::motion::footlock::place_on_feet`]).
    pub fn place(&self, current: &Pose, raw: &Pose, place: GroundTransform) -> GroundTransform {
        match &self.config.foot_lock {
            Some(lock) => crate::motion::footlock::place_on_feet(
                &self.library.character,
                current,
                raw,
                place,
                lock,
            ),
            None => place,
        }
    }

    /// True when `pose` lies on the ground (its pelvis lower than
    /// [`ReactorConfig::lying_pelvis_height`]).
    pub fn is_lying(&self, pose: &Pose) -> bool {
        pose.root_position.y < self.config.lying_pelvis_height
    }

    /// The get-up for a body lying in `pose`, where no clip's exit says which (a failed
    /// decision): the one whose first frame lies the same way, face down or face up
    /// ([`faces_down`]). None when the library has no get-up.
    pub fn getup_for(&self, pose: &Pose) -> Option<usize> {
        let down = faces_down(pose.rotations[0]);
        let getups = &self.library.getup_motions;
        getups
            .iter()
            .position(|g| faces_down(g.clip.sample_frame(0.0).rotations[0]) == down)
            .or((!getups.is_empty()).then_some(0))
    }
}

fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1000.0
}
