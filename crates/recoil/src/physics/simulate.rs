//! One impact, simulated: the character plays its base motion kinematically, the ball flies
//! (or the opponent punches),
//! the ragdoll turns dynamic one step before contact (from the mocap pose and its velocities),
//! and the first pass runs with low "ragdoll-like" gains holding the pose at contact.

use crate::character::{BODY_COUNT, Body, Character, Shape};
use crate::library::{BaseKind, Library};
use crate::motion::heading::heading_yaw;
use crate::motion::{Clip, ClipError, HeadingFrame, Pose, forward_kinematics};
use crate::physics::controller::{Controller, ControllerConfig};
use crate::physics::impact::{
    Ball, BallHandle, ScenarioError, ball_contact, ball_will_hit, spawn_ball,
};
use crate::physics::opponent::{Opponent, OpponentRig};
use crate::physics::ragdoll::{PhysicsConfig, World};
use crate::physics::track::{Track, TrackFrame};
use serde::{Deserialize, Serialize};

/// What hits the character.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Impact {
    /// A thrown ball.
    Ball(Ball),
    /// An opponent playing the library's punch clip.
    Opponent(Opponent),
}

impl Impact {
    /// The body aimed at.
    pub fn target(&self) -> Body {
        match self {
            Impact::Ball(b) => b.target,
            Impact::Opponent(o) => o.target,
        }
    }
}

/// What happens: a base motion, the time into it at which the impact starts (the ball's
/// launch, the opponent's first frame), the impact.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    pub base: BaseKind,
    /// Seconds into the base motion at the start.
    pub phase: f32,
    pub impact: Impact,
}

/// How a scenario is simulated.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SimulationConfig {
    pub physics: PhysicsConfig,
    /// PD gains after contact (pass 1).
    pub gains: ControllerConfig,
    /// How long to simulate after contact, s.
    pub seconds: f32,
    /// Keep a world snapshot at every recorded frame (for rewinding).
    pub snapshots: bool,
}

/// Default seconds simulated after contact.
pub const DEFAULT_SECONDS_AFTER_CONTACT: f32 = 1.5;
/// A ball not in contact this long after its planned flight time has missed, s.
pub const MISS_GRACE_S: f32 = 0.5;
/// Look-ahead of the contact cast, in physics steps: switching one step early is harmless,
/// switching late lets the ball bounce off the infinitely heavy kinematic body.
pub const CONTACT_LOOKAHEAD_STEPS: f32 = 2.0;
/// The lowest aim point, in ball radii above the ground (a foot's centre sits lower than most
/// balls' radius).
pub const AIM_ABOVE_GROUND_RADII: f32 = 1.05;
/// The hit itself: contact impulse summed over this long after contact, s.
pub const IMPACT_WINDOW_S: f32 = 0.1;
/// "Explosion": a ragdoll body faster than this, m/s.
pub const EXPLOSION_SPEED: f32 = 30.0;
/// "Explosion": a joint pulled apart further than this, m.
pub const EXPLOSION_SEPARATION: f32 = 0.03;
/// "Sunk": a body below the ground deeper than this, m.
pub const SUNK_DEPTH: f32 = 0.05;

impl Default for SimulationConfig {
    fn default() -> Self {
        SimulationConfig {
            physics: PhysicsConfig::default(),
            gains: ControllerConfig::ragdoll_like(),
            seconds: DEFAULT_SECONDS_AFTER_CONTACT,
            snapshots: false,
        }
    }
}

/// Where and how hard the ball hit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ImpactInfo {
    /// Seconds after launch.
    pub time_s: f32,
    pub body: Body,
    /// Contact impulse striker ↔ character over the first [`IMPACT_WINDOW_S`] after contact,
    /// N·s (later contact — a ball resting on a fallen body — is in the track's frames).
    pub impulse_ns: f32,
}

/// Sanity of a simulation, checked every physics step after contact.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Health {
    pub nan: bool,
    /// A body faster than [`EXPLOSION_SPEED`] or a joint apart more than [`EXPLOSION_SEPARATION`].
    pub explosion: bool,
    /// A body deeper than [`SUNK_DEPTH`] below the ground.
    pub sunk: bool,
    pub max_body_speed: f32,
    pub max_joint_separation: f32,
    pub lowest_point: f32,
}

/// The outcome of one scenario.
#[derive(Clone, Debug)]
pub struct Simulation {
    pub scenario: Scenario,
    /// `None`: the ball missed.
    pub impact: Option<ImpactInfo>,
    /// The base motion from launch to contact (or to the end of the wait, on a miss).
    pub before: Vec<Pose>,
    /// The striker's shapes (the ball, the opponent's arms) in world coordinates at each frame
    /// of [`Simulation::clip`], for pictures.
    pub striker_path: Vec<Vec<Shape>>,
    pub track: Track,
    pub health: Health,
    /// Physics steps taken and the seconds of simulated time they cover.
    pub steps: usize,
    pub simulated_s: f32,
}

impl Simulation {
    /// Appends a track frame and where the striker is.
    fn push_frame(
        &mut self,
        frame: TrackFrame,
        world: &World,
        striker: &Striker,
        character: &Character,
    ) {
        self.track.frames.push(frame);
        self.striker_path.push(striker.shapes(world, character));
    }

    /// The mocap before contact followed by the simulated motion after, as one clip.
    pub fn clip(&self, name: &str) -> Result<Clip, ClipError> {
        let poses = self
            .before
            .iter()
            .copied()
            .chain(self.track.frames.iter().map(|f| f.pose))
            .collect();
        Clip::new(name, self.track.fps, poses)
    }
}

/// Why a scenario could not be simulated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimulationError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error("the library has no {0:?} base motion")]
    NoBaseMotion(BaseKind),
    #[error("the library has no opponent motion (a punch) for opponent impacts")]
    NoOpponentMotion,
}

/// Checks a scenario and configuration before simulating.
fn validate(
    scenario: &Scenario,
    config: &SimulationConfig,
    base: &Clip,
) -> Result<(), ScenarioError> {
    match &scenario.impact {
        Impact::Ball(b) => b.validate()?,
        Impact::Opponent(o) => o.validate()?,
    }
    let range = |field, value: f32, min: f32, max: f32| {
        if !value.is_finite() {
            Err(ScenarioError::NotFinite { field, value })
        } else if value < min || value > max {
            Err(ScenarioError::OutOfRange {
                field,
                value,
                min,
                max,
            })
        } else {
            Ok(())
        }
    };
    range("phase", scenario.phase, 0.0, base.duration())?;
    range("seconds", config.seconds, 0.0, 30.0)?;
    range("physics rate", config.physics.rate_hz, 30.0, 10_000.0)
}

/// Simulates `scenario` on `library`'s character.
pub fn simulate(
    library: &Library,
    scenario: &Scenario,
    config: &SimulationConfig,
) -> Result<Simulation, SimulationError> {
    simulate_with(library, scenario, config, None)
}

/// PD targets that take over from pass 1's held pose at some point after contact (the
/// response's lookahead controller).
pub trait TargetPlan {
    /// Seconds after contact at which the plan takes over.
    fn start(&self) -> f32;
    /// Gains from then on.
    fn gains(&self) -> &ControllerConfig;
    /// The target pose `t` seconds after contact.
    fn target(&self, t: f32) -> Pose;
}

/// [`simulate`], with `plan`'s targets from its start on. Deterministic: until the plan starts
/// the run is bit-identical to [`simulate`]'s, so this is how a run is "rewound" to a decision
/// instant and continued differently.
pub fn simulate_with(
    library: &Library,
    scenario: &Scenario,
    config: &SimulationConfig,
    plan: Option<&dyn TargetPlan>,
) -> Result<Simulation, SimulationError> {
    let base = &library
        .base(scenario.base)
        .ok_or(SimulationError::NoBaseMotion(scenario.base))?
        .clip;
    validate(scenario, config, base)?;
    let c = &library.character;
    let mut clip_time = scenario.phase;
    let start_pose = base.sample(clip_time);
    let mut world = World::new(c, &start_pose, config.physics.clone());
    let dt = world.dt();
    let target = scenario.impact.target().index();
    let target_at = |t: f32| {
        let pose = base.sample(scenario.phase + t);
        forward_kinematics(c, &pose)[target]
            .transform_point(c.mass_properties[target].center_of_mass)
    };
    let striker = match &scenario.impact {
        Impact::Ball(ball) => {
            let heading =
                HeadingFrame::from_root(start_pose.root_position, start_pose.rotations[0]);
            // A ball cannot fly lower than its radius: aim feet-high targets just above the floor.
            let aim = |t: f32| {
                let mut p = target_at(t);
                p.y = p.y.max(ball.radius * AIM_ABOVE_GROUND_RADII);
                p
            };
            let (start, velocity, flight) = ball.launch(&heading, config.physics.gravity, aim);
            Striker::Ball(
                spawn_ball(
                    &mut world.state,
                    ball.mass,
                    ball.radius,
                    start,
                    velocity,
                    crate::physics::ragdoll::Owner::Striker(0),
                ),
                flight + MISS_GRACE_S,
            )
        }
        Impact::Opponent(opponent) => {
            let punch = &library
                .opponent_motions
                .first()
                .ok_or(SimulationError::NoOpponentMotion)?
                .clip;
            let heading_at = |t: f32| heading_yaw(base.sample(scenario.phase + t).rotations[0]);
            let rig = OpponentRig::spawn(&mut world, c, punch, opponent, target_at, heading_at);
            Striker::Opponent(Box::new(rig), punch.duration())
        }
    };
    let controller = Controller::new(c, &config.gains);
    let planned = plan.map(|p| (p, Controller::new(c, p.gains())));

    let frame_dt = 1.0 / base.fps();
    let mut sim = Simulation {
        scenario: *scenario,
        impact: None,
        before: vec![start_pose],
        striker_path: vec![striker.shapes(&world, c)],
        track: Track {
            fps: base.fps(),
            ..Track::default()
        },
        health: Health {
            lowest_point: f32::INFINITY,
            ..Health::default()
        },
        steps: 0,
        simulated_s: 0.0,
    };
    let mut contact_at: Option<f32> = None;
    let mut cast_body = None;
    let mut impulse_total = 0.0;
    let mut frame_impulse = 0.0;
    loop {
        let now = world.state.time;
        if contact_at.is_none() {
            if let Some(body) = striker.will_hit(&world, c, now, CONTACT_LOOKAHEAD_STEPS * dt) {
                let pose = base.sample(clip_time);
                world.make_dynamic(c, &pose, &base.body_velocities(c, clip_time));
                controller.set_targets(&mut world, &pose, None);
                contact_at = Some(now);
                cast_body = Some(body);
                sim.push_frame(TrackFrame::record(&world, c, 0.0, 0.0), &world, &striker, c);
                if config.snapshots {
                    sim.track.snapshots.push(world.snapshot());
                }
            } else if now > striker.deadline() {
                break;
            } else {
                clip_time += dt;
                world.set_kinematic_target(c, &base.sample(clip_time));
                // Mocap frames before contact, at the clip rate.
                let next_frame = scenario.phase + sim.before.len() as f32 * frame_dt;
                if clip_time + 0.5 * dt >= next_frame {
                    sim.before.push(base.sample(next_frame));
                    sim.striker_path.push(striker.shapes(&world, c));
                }
            }
        }
        if let (Some(t0), Some((plan, servos))) = (contact_at, &planned) {
            let since = now - t0;
            if since + 0.5 * dt >= plan.start() {
                servos.set_targets(
                    &mut world,
                    &plan.target(since + dt),
                    Some((&plan.target(since + 2.0 * dt), dt)),
                );
            }
        }
        striker.advance(&mut world, c, now + dt);
        world.step();
        sim.steps += 1;
        let Some(t0) = contact_at else { continue };
        let (impulse, body) = striker.contact(&world);
        if world.state.time - t0 <= IMPACT_WINDOW_S {
            impulse_total += impulse;
        }
        frame_impulse += impulse;
        if body.is_some() && sim.impact.is_none() {
            sim.impact = Some(ImpactInfo {
                time_s: t0,
                body: body.unwrap_or(Body::Pelvis),
                impulse_ns: 0.0,
            });
        }
        check_health(&world, c, &mut sim.health);
        let since = world.state.time - t0;
        let next = sim.track.frames.len() as f32 * frame_dt;
        if since + 0.5 * dt >= next {
            sim.push_frame(
                TrackFrame::record(&world, c, next, frame_impulse),
                &world,
                &striker,
                c,
            );
            frame_impulse = 0.0;
            if config.snapshots {
                sim.track.snapshots.push(world.snapshot());
            }
        }
        if since + 0.5 * dt >= config.seconds {
            break;
        }
    }
    sim.simulated_s = sim.steps as f32 * dt;
    if let Some(t0) = contact_at {
        // A contact the cast foresaw but the solver resolved without impulse still counts.
        let body = sim
            .impact
            .map(|i| i.body)
            .or(cast_body)
            .unwrap_or(Body::Pelvis);
        sim.impact = Some(ImpactInfo {
            time_s: t0,
            body,
            impulse_ns: impulse_total,
        });
    }
    Ok(sim)
}

/// The thing that hits, in a world.
enum Striker {
    /// The ball and the time after which it has missed.
    Ball(BallHandle, f32),
    /// The opponent and the end of its clip.
    Opponent(Box<OpponentRig>, f32),
}

impl Striker {
    /// Time after which a striker that has not touched the character has missed, s.
    fn deadline(&self) -> f32 {
        match self {
            Striker::Ball(_, t) | Striker::Opponent(_, t) => *t,
        }
    }

    /// Moves kinematic strikers to where they are at time `t` (the ball flies by itself).
    fn advance(&self, world: &mut World, character: &Character, t: f32) {
        if let Striker::Opponent(rig, _) = self {
            rig.advance(world, character, t);
        }
    }

    /// The ragdoll body it will touch within `horizon` seconds from time `t`.
    fn will_hit(&self, world: &World, character: &Character, t: f32, horizon: f32) -> Option<Body> {
        match self {
            Striker::Ball(ball, _) => ball_will_hit(world, ball, horizon),
            Striker::Opponent(rig, _) => rig.will_hit(world, character, t, horizon),
        }
    }

    /// Contact impulse with the ragdoll in the last step, and the body most pushed.
    fn contact(&self, world: &World) -> (f32, Option<Body>) {
        match self {
            Striker::Ball(ball, _) => ball_contact(world, ball),
            Striker::Opponent(rig, _) => rig.contact(world),
        }
    }

    /// Its shapes in world coordinates now.
    fn shapes(&self, world: &World, character: &Character) -> Vec<Shape> {
        match self {
            Striker::Ball(ball, _) => {
                vec![Shape::Sphere {
                    center: world.state.bodies[ball.body].translation(),
                    radius: ball.radius,
                }]
            }
            Striker::Opponent(rig, _) => rig.shapes(world, character),
        }
    }
}

/// Updates `health` from the world now.
fn check_health(world: &World, character: &Character, health: &mut Health) {
    let bodies = world.body_transforms();
    let velocities = world.body_velocities();
    for i in 0..BODY_COUNT {
        let (t, v) = (bodies[i], velocities[i]);
        if !(t.position.is_finite()
            && t.rotation.is_finite()
            && v.linear.is_finite()
            && v.angular.is_finite())
        {
            health.nan = true;
            continue;
        }
        health.max_body_speed = health.max_body_speed.max(v.linear.length());
        let low = character.shapes[i].lowest_point(t.position, t.rotation);
        health.lowest_point = health.lowest_point.min(low);
        if let Some(p) = Body::ALL[i].parent() {
            let anchor = bodies[p.index()].transform_point(character.joint_offsets[i]);
            health.max_joint_separation =
                health.max_joint_separation.max(anchor.distance(t.position));
        }
    }
    health.explosion |= health.max_body_speed > EXPLOSION_SPEED
        || health.max_joint_separation > EXPLOSION_SEPARATION;
    health.sunk |= health.lowest_point < -SUNK_DEPTH;
}

/// Counts over many random impacts ([`stress`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StressReport {
    pub impacts: usize,
    pub hits: usize,
    pub misses: usize,
    pub nan: usize,
    pub explosions: usize,
    pub sunk: usize,
    /// Physics cost: seconds of compute per second simulated (one thread), in ms.
    pub physics_ms_per_sim_s: f64,
    pub max_body_speed: f32,
    pub max_joint_separation: f32,
    pub lowest_point: f32,
}

/// Simulates the scenarios `sample(0..count)` in parallel (rayon), calling `progress` after
/// each. Deterministic when `sample` is.
pub fn stress(
    library: &Library,
    count: usize,
    sample: &(dyn Fn(u64) -> Scenario + Sync),
    config: &SimulationConfig,
    progress: &(dyn Fn() + Sync),
) -> Result<StressReport, SimulationError> {
    use rayon::prelude::*;
    let results: Vec<(Health, bool, f32, f64)> = (0..count as u64)
        .into_par_iter()
        .map(|i| {
            let scenario = sample(i);
            let start = std::time::Instant::now();
            let sim = simulate(library, &scenario, config)?;
            let cost = start.elapsed().as_secs_f64();
            progress();
            Ok((sim.health, sim.impact.is_some(), sim.simulated_s, cost))
        })
        .collect::<Result<_, SimulationError>>()?;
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
