//! Scenario sampling: named, seeded distributions of impacts (DESIGN "Offline: the training
//! set"). Scenario `index` of stream `seed` is drawn from its own ChaCha8 stream, so any subset
//! of indices (a shard, a resumed run) draws exactly the scenarios the whole run would.

use crate::character::Body;
use crate::library::{BaseKind, Library};
use crate::physics::impact::{Ball, DEFAULT_BALL_DISTANCE};
use crate::physics::opponent::Opponent;
use crate::physics::simulate::{Impact, Scenario};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::ops::Range;

/// Ball speeds of random impacts, m/s.
pub const RANDOM_SPEED: Range<f32> = 3.0..15.0;
/// Launch heights of random impacts, m.
pub const RANDOM_HEIGHT: Range<f32> = 0.5..1.8;
/// Ball masses of random impacts, kg.
pub const RANDOM_MASS: Range<f32> = 2.0..10.0;
/// Ball radii of random impacts, m.
pub const RANDOM_RADIUS: Range<f32> = 0.08..0.15;
/// Launch azimuths of random impacts, degrees around the heading (0: in front).
pub const RANDOM_AZIMUTH: Range<f32> = -180.0..180.0;
/// How far past the target's centre a random opponent's fist reaches, m.
pub const RANDOM_PUNCH_DEPTH: Range<f32> = 0.0..0.15;
/// Random launches leave at least this much of the base motion to fly in, s.
pub const RANDOM_PHASE_MARGIN_S: f32 = 1.0;
/// Fraction of a throw's flat-ground range (v²/g) that random launches stand off, plus
/// [`RANDOM_MIN_DISTANCE`]: slow balls are thrown from close by, so every ball can arrive.
pub const RANDOM_RANGE_FRACTION: f32 = 0.6;
/// Closest random launch, m.
pub const RANDOM_MIN_DISTANCE: f32 = 0.6;
/// Bodies an opponent's punch aims at.
pub const PUNCH_TARGETS: [Body; 4] = [Body::Head, Body::Chest, Body::Stomach, Body::Pelvis];

/// Launch distance of a random throw at `speed` (m/s): reachable, at most the default.
pub fn launch_distance_for(speed: f32) -> f32 {
    (RANDOM_MIN_DISTANCE + RANDOM_RANGE_FRACTION * speed * speed / 9.81).min(DEFAULT_BALL_DISTANCE)
}

/// Which base motions a distribution draws from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BaseChoice {
    Walk,
    Idle,
    /// Walk or idle, even odds.
    Either,
}

/// What strikes in a distribution.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Striker {
    Ball,
    Opponent,
    /// An opponent's punch one time in [`BOTH_OPPONENT_EVERY`] (drawn), else a ball.
    Both,
}

/// In a [`Striker::Both`] distribution, one scenario in this many is an opponent's punch.
pub const BOTH_OPPONENT_EVERY: u32 = 8;

/// A distribution of impacts: uniform over each range.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScenarioDistribution {
    pub base: BaseChoice,
    pub striker: Striker,
    /// Ball mass, kg.
    pub mass: Range<f32>,
    /// Ball radius, m.
    pub radius: Range<f32>,
    /// Ball speed, m/s.
    pub speed: Range<f32>,
    /// Degrees around the heading (ball launch or opponent position).
    pub azimuth: Range<f32>,
    /// Ball launch height, m.
    pub height: Range<f32>,
    /// Opponent punch depth past the target's centre, m.
    pub punch_depth: Range<f32>,
    /// Bodies aimed at (balls: every body; opponents: [`PUNCH_TARGETS`]).
    pub targets: Vec<Body>,
}

impl ScenarioDistribution {
    /// The training distribution: balls of 2–10 kg, 8–15 cm, 3–15 m/s from any azimuth,
    /// launched 0.5–1.8 m high at any body, on `base`.
    pub fn balls(base: BaseChoice) -> ScenarioDistribution {
        ScenarioDistribution {
            base,
            striker: Striker::Ball,
            mass: RANDOM_MASS,
            radius: RANDOM_RADIUS,
            speed: RANDOM_SPEED,
            azimuth: RANDOM_AZIMUTH,
            height: RANDOM_HEIGHT,
            punch_depth: RANDOM_PUNCH_DEPTH,
            targets: Body::ALL.to_vec(),
        }
    }

    /// An opponent's punch from any azimuth at the trunk or head, on `base`.
    pub fn opponents(base: BaseChoice) -> ScenarioDistribution {
        ScenarioDistribution {
            striker: Striker::Opponent,
            targets: PUNCH_TARGETS.to_vec(),
            ..ScenarioDistribution::balls(base)
        }
    }

    /// A distribution by name: `walk`, `idle`, `mixed` (balls), `opponent-walk`,
    /// `opponent-idle`, `runtime` (walk or idle; balls, and one opponent's punch in
    /// [`BOTH_OPPONENT_EVERY`]: what the runtime's shipped model is trained on).
    pub fn named(name: &str) -> Option<ScenarioDistribution> {
        Some(match name {
            "walk" => ScenarioDistribution::balls(BaseChoice::Walk),
            "idle" => ScenarioDistribution::balls(BaseChoice::Idle),
            "mixed" => ScenarioDistribution::balls(BaseChoice::Either),
            "opponent-walk" => ScenarioDistribution::opponents(BaseChoice::Walk),
            "opponent-idle" => ScenarioDistribution::opponents(BaseChoice::Idle),
            "runtime" => ScenarioDistribution {
                striker: Striker::Both,
                ..ScenarioDistribution::balls(BaseChoice::Either)
            },
            _ => return None,
        })
    }

    /// Scenario `index` of the stream `seed`.
    pub fn sample(&self, library: &Library, seed: u64, index: u64) -> Scenario {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(index);
        let base = match self.base {
            BaseChoice::Walk => BaseKind::Walk,
            BaseChoice::Idle => BaseKind::Idle,
            BaseChoice::Either if rng.random_bool(0.5) => BaseKind::Walk,
            BaseChoice::Either => BaseKind::Idle,
        };
        let phase = phase_in(library, base, &mut rng);
        let mut draw = |r: &Range<f32>| {
            if r.is_empty() {
                r.start
            } else {
                rng.random_range(r.clone())
            }
        };
        let (mass, radius, speed) = (draw(&self.mass), draw(&self.radius), draw(&self.speed));
        let (azimuth, height, depth) = (
            draw(&self.azimuth),
            draw(&self.height),
            draw(&self.punch_depth),
        );
        let target = if self.targets.is_empty() {
            Body::Chest
        } else {
            self.targets[rng.random_range(0..self.targets.len())]
        };
        let striker = match self.striker {
            Striker::Both if rng.random_range(0..BOTH_OPPONENT_EVERY) == 0 => Striker::Opponent,
            Striker::Both => Striker::Ball,
            s => s,
        };
        let target = match (self.striker, striker) {
            (Striker::Both, Striker::Opponent) => {
                PUNCH_TARGETS[rng.random_range(0..PUNCH_TARGETS.len())]
            }
            _ => target,
        };
        let impact = match striker {
            Striker::Both | Striker::Ball => Impact::Ball(Ball {
                mass,
                radius,
                speed,
                launch_azimuth: azimuth,
                launch_height: height,
                launch_distance: launch_distance_for(speed),
                target,
            }),
            Striker::Opponent => Impact::Opponent(Opponent {
                azimuth,
                target,
                depth,
            }),
        };
        Scenario {
            base,
            phase,
            impact,
        }
    }
}

/// A random launch time into `base`, leaving [`RANDOM_PHASE_MARGIN_S`] of it to fly in.
fn phase_in(library: &Library, base: BaseKind, rng: &mut ChaCha8Rng) -> f32 {
    let duration = library.base(base).map_or(0.0, |m| m.clip.duration());
    rng.random_range(0.0..(duration - RANDOM_PHASE_MARGIN_S).max(1e-3))
}

/// A random launch time into `base` drawn from `seed`.
pub fn random_phase(library: &Library, base: BaseKind, seed: u64) -> f32 {
    phase_in(library, base, &mut ChaCha8Rng::seed_from_u64(seed))
}

/// A random ball impact on walk or idle (the `mixed` distribution): the `index`-th of the
/// stream `seed`.
pub fn random_scenario(library: &Library, seed: u64, index: u64) -> Scenario {
    ScenarioDistribution::balls(BaseChoice::Either).sample(library, seed, index)
}
