//! The stage: one physics world holding many actors, the ground and thrown balls, stepped by
//! the game once per frame.

use crate::character::Body;
use crate::hash::Fnv1a;
use crate::library::BaseKind;
use crate::motion::{HeadingFrame, Pose, forward_kinematics};
use crate::physics::impact::{
    BALL_MASS_RANGE, BALL_RADIUS_RANGE, Ball, BallHandle, ball_cast, check_range, ragdoll_query,
    spawn_ball,
};
use crate::physics::opponent::{Opponent, PunchPlacement, punch_placement};
use crate::physics::ragdoll::{
    Owner, RagdollHooks, WorldState, empty_state, insert_ground, insert_ragdoll, remove_body,
    step_state,
};
use crate::physics::simulate::{Health, check_health};
use crate::physics::track::TrackFrame;
use crate::response::align::GroundTransform;
use crate::runtime::RuntimeError;
use crate::runtime::actor::{Actor, ActorId, ActorState, Event, EventKind, Mode, Playback, anchor};
use crate::runtime::foresight::{Foresight, StrikerCopy};
use crate::runtime::reactor::{MotionRef, Reactor};
use glam::Vec3;
use rapier3d::prelude::{ColliderHandle, IntegrationParameters, PhysicsPipeline};
use serde::Serialize;
use std::ops::RangeInclusive;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Where a new actor stands and what it plays.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ActorSpec {
    /// Its base motion (the library's first of that kind).
    pub base: BaseKind,
    /// Its root on the ground plane (y ignored), m.
    pub position: Vec3,
    /// The way it faces: yaw about +Y, rad (0: +Z).
    pub heading: f32,
    /// Seconds into its base motion.
    pub phase: f32,
}

impl Default for ActorSpec {
    /// Walking at the origin facing +Z from the start of the walk.
    fn default() -> Self {
        ActorSpec {
            base: BaseKind::Walk,
            position: Vec3::ZERO,
            heading: 0.0,
            phase: 0.0,
        }
    }
}

/// A ball thrown into the stage (world frame).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Throw {
    /// m.
    pub position: Vec3,
    /// m/s.
    pub velocity: Vec3,
    /// kg.
    pub mass: f32,
    /// m.
    pub radius: f32,
}

/// A thrown ball's handle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub struct BallId(pub u32);

/// A ball in flight (or at rest) on the stage.
#[derive(Clone, Copy, Debug)]
struct BallState {
    id: BallId,
    handle: BallHandle,
    /// kg.
    mass: f32,
    /// Stage time of the throw, s.
    thrown: f64,
    /// Its velocity before the physics step now running, m/s (what it came in with, before a
    /// character's motion kicked it).
    incoming: Vec3,
}

/// What one `step` call did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StepReport {
    /// Physics steps taken.
    pub substeps: u32,
    /// Simulated time dropped by the substep cap (a stall), s.
    pub dropped_s: f64,
}

/// Counts since the stage was made.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StageStats {
    pub steps: u64,
    pub hits: u64,
    /// Hits on actors already reacting.
    pub rehits: u64,
    pub decisions: u64,
    pub decision_failures: u64,
    /// Decisions put off because no clip fitted ([`crate::runtime::ReactorConfig::defer`]).
    pub deferrals: u64,
    pub got_up: u64,
    pub returned_to_base: u64,
    pub balls_thrown: u64,
    pub balls_removed: u64,
    /// Simulated time dropped by the substep cap, s.
    pub dropped_s: f64,
}

/// Wall-clock time a stage's steps spent on physics since it was made, s. Timings, not
/// results: they vary from run to run and with `--threads`, and nothing the stage computes
/// depends on them (kept apart from the deterministic [`StageStats`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StageTimings {
    /// The live world's physics steps (rapier's `step` on the stage's world), s.
    pub live_physics_s: f64,
    /// The look-ahead worlds' steps, summed over the threads that ran them, s. They run beside
    /// the live step, so on two cores the two add up to more than the wall time.
    pub foresight_s: f64,
}

/// Largest |coordinate| of anything placed on a stage, m.
pub const MAX_COORDINATE: f32 = 10_000.0;
/// Valid `dt` of one `step` call, s.
pub const STEP_DT_RANGE: RangeInclusive<f32> = 1e-6..=10.0;
/// Valid speed of a thrown ball, m/s.
pub const THROW_SPEED_RANGE: RangeInclusive<f32> = 0.0..=200.0;
/// Valid magnitude of a push, N·s (a 5 kg ball at 200 m/s is 1000).
pub const PUSH_IMPULSE_RANGE: RangeInclusive<f32> = 0.0..=5_000.0;
/// Look-ahead of the balls' contact cast, physics steps: switching one step early is harmless,
/// switching late lets the ball bounce off the infinitely heavy kinematic body.
pub const BALL_CAST_STEPS: f32 = 2.0;
/// A ball below this height has fallen out of the world, m.
pub const BALL_FLOOR_Y: f32 = -5.0;
/// Most hand-overs a prediction follows (a base motion's loop point is one per loop).
const MAX_PREDICTED_HAND_OVERS: usize = 8;

const BALL_KEY: u64 = 1 << 32;

/// The stage (see the module docs of [`crate::runtime`]).
pub struct Stage {
    reactor: Arc<Reactor>,
    state: WorldState,
    ground: ColliderHandle,
    params: IntegrationParameters,
    pipeline: PhysicsPipeline,
    /// In id order.
    actors: Vec<Actor>,
    balls: Vec<BallState>,
    next_actor: u32,
    next_ball: u32,
    time: f64,
    accumulator: f64,
    events: Vec<Event>,
    /// How many of `events` the last `step` call reported (the next call drops those; events
    /// of pushes made in between stay for it to report).
    reported: usize,
    due: Vec<usize>,
    hits: Vec<(usize, Body, u64)>,
    /// The actors' look-aheads, taken out of them (in actor order) while they step beside the
    /// live world: scratch, empty between steps.
    running: Vec<Option<Box<Foresight>>>,
    stats: StageStats,
    timings: StageTimings,
    last_error: Option<RuntimeError>,
}

fn check_point(field: &'static str, p: Vec3) -> Result<(), RuntimeError> {
    let range = -MAX_COORDINATE..=MAX_COORDINATE;
    check_range(field, p.x, &range)?;
    check_range(field, p.y, &range)?;
    Ok(check_range(field, p.z, &range)?)
}

fn check_vector(
    field: &'static str,
    v: Vec3,
    range: &RangeInclusive<f32>,
) -> Result<(), RuntimeError> {
    check_point(field, v)?;
    Ok(check_range(field, v.length(), range)?)
}

/// Ready capacity of the per-step scratch lists (events, due decisions, hits).
const SCRATCH_CAPACITY: usize = 256;

impl Stage {
    /// An empty stage (the ground only) on `reactor`.
    pub fn new(reactor: Arc<Reactor>) -> Stage {
        let mut state = empty_state();
        let ground = insert_ground(&mut state, &reactor.config.physics);
        Stage {
            params: reactor.config.physics.integration_parameters(),
            reactor,
            state,
            ground,
            pipeline: PhysicsPipeline::new(),
            actors: Vec::new(),
            balls: Vec::new(),
            next_actor: 0,
            next_ball: 0,
            time: 0.0,
            accumulator: 0.0,
            events: Vec::with_capacity(SCRATCH_CAPACITY),
            reported: 0,
            due: Vec::with_capacity(SCRATCH_CAPACITY),
            hits: Vec::with_capacity(SCRATCH_CAPACITY),
            running: Vec::new(),
            stats: StageStats::default(),
            timings: StageTimings::default(),
            last_error: None,
        }
    }

    /// The reactor.
    pub fn reactor(&self) -> &Arc<Reactor> {
        &self.reactor
    }

    /// Seconds simulated.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Seconds per physics step.
    pub fn physics_dt(&self) -> f32 {
        self.params.dt
    }

    /// Every actor, in id order.
    pub fn actors(&self) -> &[Actor] {
        &self.actors
    }

    /// One actor.
    pub fn actor(&self, id: ActorId) -> Result<&Actor, RuntimeError> {
        Ok(&self.actors[self.index(id)?])
    }

    fn index(&self, id: ActorId) -> Result<usize, RuntimeError> {
        self.actors
            .binary_search_by_key(&id, |a| a.id)
            .map_err(|_| RuntimeError::UnknownActor(id.0))
    }

    /// Events of the last `step` call, in order, after those of the pushes made before it
    /// ([`Stage::push`] hits at once, between steps).
    pub fn events(&self) -> &[Event] {
        &self.events
    }

    /// Wall-clock physics time since the stage was made ([`StageTimings`]).
    pub fn timings(&self) -> &StageTimings {
        &self.timings
    }

    /// Counts since the stage was made.
    pub fn stats(&self) -> &StageStats {
        &self.stats
    }

    /// The error of the last failed decision (the actor recovered without a reaction).
    pub fn last_error(&self) -> Option<&RuntimeError> {
        self.last_error.as_ref()
    }

    /// Every ball: its handle, centre (m) and radius (m).
    pub fn balls(&self) -> impl Iterator<Item = (BallId, Vec3, f32)> + '_ {
        self.balls.iter().map(|b| {
            (
                b.id,
                self.state.bodies[b.handle.body].translation(),
                b.handle.radius,
            )
        })
    }

    fn check_capacity(&self) -> Result<(), RuntimeError> {
        let max = self.reactor.config.max_actors;
        if self.actors.len() >= max {
            return Err(RuntimeError::TooManyActors(max));
        }
        Ok(())
    }

    /// Adds an actor playing its base motion kinematically.
    pub fn add_actor(&mut self, spec: &ActorSpec) -> Result<ActorId, RuntimeError> {
        self.check_capacity()?;
        check_point("actor position", spec.position)?;
        check_range("actor heading", spec.heading, &(-1e3..=1e3))?;
        let base = self.reactor.base_index(spec.base)?;
        let clip = self.reactor.clip(MotionRef::Base(base));
        check_range("actor phase", spec.phase, &(0.0..=clip.duration()))?;
        let frame = spec.phase * clip.fps();
        let raw = clip.sample_frame(frame);
        let mut at = spec.position;
        at.y = 0.0;
        let play = Playback {
            motion: MotionRef::Base(base),
            frame,
            place: GroundTransform::between((at, spec.heading), anchor(&raw)),
        };
        Ok(self.insert(base, play))
    }

    /// Adds an opponent that throws the library's punch at `target` (placed from the target's
    /// motion so that the fist arrives at `opponent.target` at full extension); once the punch
    /// ends it idles. Its whole body strikes.
    pub fn add_opponent(
        &mut self,
        target: ActorId,
        opponent: &Opponent,
    ) -> Result<ActorId, RuntimeError> {
        self.check_capacity()?;
        opponent.validate()?;
        if self.reactor.library.opponent_motions.is_empty() {
            return Err(RuntimeError::NoOpponentMotion);
        }
        let i = self.index(target)?;
        let r = &self.reactor;
        let c = &r.library.character;
        let clip = r.clip(MotionRef::Opponent(0));
        let body = opponent.target.index();
        let predicted = |t: f32| self.predict(i, t);
        let PunchPlacement { turn, shift, .. } = punch_placement(
            c,
            clip,
            opponent,
            |t| {
                forward_kinematics(c, &predicted(t))[body]
                    .transform_point(c.mass_properties[body].center_of_mass)
            },
            |t| anchor(&predicted(t)).1,
        );
        let base = r.base_index(BaseKind::Idle).unwrap_or(self.actors[i].base);
        let play = Playback {
            motion: MotionRef::Opponent(0),
            frame: 0.0,
            place: GroundTransform { turn, shift },
        };
        let id = self.insert(base, play);
        let a = self.actors.last().expect("just inserted");
        a.ragdoll.set_striking(&mut self.state, true);
        Ok(id)
    }

    /// Where actor `i` will be `t` seconds from now if nothing hits it (its current playback
    /// run on, through the hand-overs at the motions' exits — a base motion's loop point
    /// among them; a simulated actor stays where it is).
    fn predict(&self, i: usize, t: f32) -> Pose {
        let a = &self.actors[i];
        let r = &self.reactor;
        match a.mode {
            Mode::Kinematic { play, .. } => {
                let mut p = play;
                let mut left = t.max(0.0) * r.fps();
                for _ in 0..MAX_PREDICTED_HAND_OVERS {
                    let exit = r.exit_frame(p.motion).max(p.frame);
                    if p.frame + left < exit {
                        break;
                    }
                    left -= exit - p.frame;
                    p.frame = exit;
                    p = p.handed_over(r, a.base);
                }
                p.frame += left;
                p.pose(r)
            }
            Mode::Dynamic { .. } => a.pose,
        }
    }

    fn insert(&mut self, base: usize, play: Playback) -> ActorId {
        let id = ActorId(self.next_actor);
        self.next_actor += 1;
        let r = &self.reactor;
        let pose = play.pose(r);
        let ragdoll = insert_ragdoll(
            &mut self.state,
            &r.library.character,
            &pose,
            &r.config.physics,
            id.0,
        );
        let transforms = forward_kinematics(&r.library.character, &pose);
        let frames = (r.track_s() * r.fps()) as usize + 2;
        self.actors.push(Actor {
            id,
            base,
            ragdoll,
            state: ActorState::Mocap,
            mode: Mode::Kinematic {
                play,
                transition: None,
            },
            pose,
            transforms,
            previous: transforms,
            track: Vec::with_capacity(frames),
            decision: None,
            decision_track: None,
            last_striker: None,
            reacting: false,
            foresight: None,
            pending: None,
            deferrals: 0,
            feet: Default::default(),
            floor_raise: 0.0,
            blend_ends: None,
            shown: None,
            contact_impulse: 0.0,
        });
        self.running.reserve(self.actors.len());
        id
    }

    /// Removes an actor (in any state; its bodies leave the world).
    pub fn remove_actor(&mut self, id: ActorId) -> Result<(), RuntimeError> {
        let i = self.index(id)?;
        let actor = self.actors.remove(i);
        actor.ragdoll.remove(&mut self.state);
        Ok(())
    }

    /// Throws a ball: a real body of the world from now on, removed after
    /// [`crate::runtime::ReactorConfig::ball_lifetime_s`].
    pub fn throw(&mut self, throw: &Throw) -> Result<BallId, RuntimeError> {
        check_point("ball position", throw.position)?;
        check_vector("ball velocity", throw.velocity, &THROW_SPEED_RANGE)?;
        check_range("ball mass", throw.mass, &BALL_MASS_RANGE)?;
        check_range("ball radius", throw.radius, &BALL_RADIUS_RANGE)?;
        let max = self.reactor.config.max_balls;
        if self.balls.len() >= max {
            return Err(RuntimeError::TooManyBalls(max));
        }
        let id = BallId(self.next_ball);
        self.next_ball += 1;
        let handle = spawn_ball(
            &mut self.state,
            throw.mass,
            throw.radius,
            throw.position,
            throw.velocity,
            Owner::Striker(id.0),
        );
        self.balls.push(BallState {
            id,
            handle,
            mass: throw.mass,
            thrown: self.time,
            incoming: throw.velocity,
        });
        self.stats.balls_thrown += 1;
        Ok(id)
    }

    /// Throws `ball` at actor `target` as a scenario does: launched from `ball`'s azimuth,
    /// height and distance around the actor's heading now, aimed (ballistically) at its target
    /// body's predicted centre of mass.
    pub fn throw_at(&mut self, target: ActorId, ball: &Ball) -> Result<BallId, RuntimeError> {
        ball.validate()?;
        let i = self.index(target)?;
        let r = &self.reactor;
        let c = &r.library.character;
        let now = self.actors[i].pose;
        let heading = HeadingFrame::from_root(now.root_position, now.rotations[0]);
        let body = ball.target.index();
        let aim = |t: f32| {
            let mut p = forward_kinematics(c, &self.predict(i, t))[body]
                .transform_point(c.mass_properties[body].center_of_mass);
            p.y =
                p.y.max(ball.radius * crate::physics::simulate::AIM_ABOVE_GROUND_RADII);
            p
        };
        let (position, velocity, _) = ball.launch(&heading, r.config.physics.gravity, aim);
        self.throw(&Throw {
            position,
            velocity,
            mass: ball.mass,
            radius: ball.radius,
        })
    }

    /// A direct hit from game code (melee, explosion): `impulse` (N·s, world) at `point` (m,
    /// world) on `body` of actor `id`; the actor reacts from its state now.
    pub fn push(
        &mut self,
        id: ActorId,
        body: Body,
        point: Vec3,
        impulse: Vec3,
    ) -> Result<(), RuntimeError> {
        check_point("push point", point)?;
        check_vector("push impulse", impulse, &PUSH_IMPULSE_RANGE)?;
        let i = self.index(id)?;
        let dt = self.params.dt;
        let r = &self.reactor;
        let events_before = self.events.len();
        self.actors[i].hit(
            r,
            &mut self.state,
            self.ground,
            self.time,
            dt,
            body,
            StrikerCopy::None,
            &mut self.events,
        );
        self.count(events_before);
        let h = self.actors[i].ragdoll.bodies[body.index()];
        self.state.bodies[h].apply_impulse_at_point(impulse, point, true);
        Ok(())
    }

    /// Advances the stage by `dt` seconds of game time: fixed physics steps through an
    /// accumulator, at most [`crate::runtime::ReactorConfig::max_substeps`] (the rest is
    /// dropped and reported). Events of this call (and of pushes since the last) replace the
    /// last call's.
    pub fn step(&mut self, dt: f32) -> Result<StepReport, RuntimeError> {
        check_range("dt", dt, &STEP_DT_RANGE)?;
        self.events.drain(..self.reported);
        let h = self.params.dt as f64;
        self.accumulator += dt as f64;
        // A hair of slack so 1/60 s makes exactly two 1/120 s steps.
        let mut n = ((self.accumulator + 1e-9) / h).floor() as u64;
        let max = self.reactor.config.max_substeps as u64;
        let mut dropped = 0.0;
        if n > max {
            dropped = (n - max) as f64 * h;
            n = max;
            self.accumulator -= dropped;
        }
        for _ in 0..n {
            self.substep();
            self.accumulator -= h;
        }
        self.accumulator = self.accumulator.max(0.0);
        self.stats.dropped_s += dropped;
        self.reported = self.events.len();
        Ok(StepReport {
            substeps: n as u32,
            dropped_s: dropped,
        })
    }

    /// Counts the events from `from` on into the stats.
    fn count(&mut self, from: usize) {
        for e in &self.events[from..] {
            match e.kind {
                EventKind::Contact { rehit, .. } => {
                    self.stats.hits += 1;
                    self.stats.rehits += u64::from(rehit);
                }
                EventKind::Decided { .. } => self.stats.decisions += 1,
                EventKind::DecisionFailed => self.stats.decision_failures += 1,
                EventKind::Deferred { .. } => self.stats.deferrals += 1,
                EventKind::GotUp => self.stats.got_up += 1,
                EventKind::BackToBase => self.stats.returned_to_base += 1,
                _ => {}
            }
        }
    }

    /// One physics step.
    fn substep(&mut self) {
        let events_before = self.events.len();
        let dt = self.params.dt;
        let now = self.time;
        let r = Arc::clone(&self.reactor);
        let cooldown = r.config.rehit_cooldown_s as f64;
        // Balls about to touch a character still playing motion: it turns dynamic first.
        {
            for ball in &mut self.balls {
                ball.incoming = self.state.bodies[ball.handle.body].linvel();
            }
            let query = ragdoll_query(&self.state);
            for ball in &self.balls {
                let speed = self.state.bodies[ball.handle.body].linvel().length();
                if speed < r.config.min_hit_speed {
                    continue;
                }
                let Some(collider) =
                    ball_cast(&query, &self.state, &ball.handle, BALL_CAST_STEPS * dt)
                else {
                    continue;
                };
                let Owner::Ragdoll { tag, body } =
                    Owner::from_user_data(self.state.colliders[collider].user_data)
                else {
                    continue;
                };
                let Ok(i) = self.actors.binary_search_by_key(&ActorId(tag), |a| a.id) else {
                    continue;
                };
                let a = &self.actors[i];
                let speed = hit_speed(
                    ball.incoming,
                    self.state.bodies[a.ragdoll.bodies[body.index()]].linvel(),
                );
                if !a.is_dynamic() && speed >= r.config.min_hit_speed {
                    self.hits.push((i, body, BALL_KEY | ball.id.0 as u64));
                }
            }
        }
        self.apply_hits(now, cooldown);
        for a in &mut self.actors {
            a.start_foresight(&r, &self.state);
        }
        // The look-aheads step on one thread while the other moves the actors, steps the live
        // world and reads it back: they touch nothing of the live world or of each other, so
        // the bits are the same on any number of threads.
        self.running.clear();
        self.running
            .extend(self.actors.iter_mut().map(|a| a.foresight.take()));
        let running = self
            .running
            .iter()
            .filter(|f| f.as_ref().is_some_and(|f| !f.is_done()))
            .count();
        let (pipeline, params, state) = (&mut self.pipeline, &self.params, &mut self.state);
        let (actors, events, due, ground) = (
            &mut self.actors,
            &mut self.events,
            &mut self.due,
            self.ground,
        );
        let hooks = RagdollHooks {
            max_ball_press: r.config.max_ball_press,
        };
        let end = now + dt as f64;
        let live_done = AtomicBool::new(false);
        let mut live = || {
            for a in actors.iter_mut() {
                a.before_step(&r, state, now, dt, events);
            }
            let t = Instant::now();
            step_state(pipeline, params, &hooks, r.config.physics.gravity, state);
            let live_s = t.elapsed().as_secs_f64();
            due.clear();
            for (i, a) in actors.iter_mut().enumerate() {
                if a.after_step(&r, state, ground, end, dt) {
                    due.push(i);
                }
            }
            live_done.store(true, Ordering::Release);
            live_s
        };
        let (live_s, foresight_s) = if running == 0 {
            (live(), 0.0)
        } else {
            rayon::join(live, || {
                advance_foresights(&r, &mut self.running, running, &live_done)
            })
        };
        self.timings.live_physics_s += live_s;
        self.timings.foresight_s += foresight_s;
        self.time = end;
        self.stats.steps += 1;
        // The due decisions take their look-aheads back (done by now). The step's bookkeeping
        // (decisions, contacts, hits, balls) then runs beside the other look-aheads' steps
        // ahead of their pace, as the live step did.
        for &i in &self.due {
            self.actors[i].foresight = self.running[i].take();
        }
        let mut running = std::mem::take(&mut self.running);
        let ahead = r.config.foresight_work_ahead && running.iter().flatten().any(|f| !f.is_done());
        if ahead {
            let done = AtomicBool::new(false);
            let ((), ahead_s) = rayon::join(
                || {
                    self.after_live_step(end, cooldown);
                    done.store(true, Ordering::Release);
                },
                || work_ahead(&r, &mut running, &done),
            );
            self.timings.foresight_s += ahead_s;
        } else {
            self.after_live_step(end, cooldown);
        }
        // Back to their actors; the look-ahead of an actor hit again meanwhile is dropped (its
        // new one starts next step).
        for (a, f) in self.actors.iter_mut().zip(running.drain(..)) {
            if a.pending.is_none() && f.is_some() {
                a.foresight = f;
            }
        }
        self.running = running;
        self.count(events_before);
    }

    /// What follows the live physics step at stage time `end`: the due decisions, the hits of
    /// the step, and balls past their lifetime or off the world removed.
    fn after_live_step(&mut self, end: f64, cooldown: f64) {
        self.decide(end);
        self.scan_contacts(end, cooldown);
        self.apply_hits(end, cooldown);
        let lifetime = self.reactor.config.ball_lifetime_s as f64;
        let state = &mut self.state;
        let mut removed = 0;
        self.balls.retain(|b| {
            let p = state.bodies[b.handle.body].translation();
            let keep = end - b.thrown < lifetime && p.is_finite() && p.y > BALL_FLOOR_Y;
            if !keep {
                remove_body(state, b.handle.body);
                removed += 1;
            }
            keep
        });
        self.stats.balls_removed += removed;
    }

    /// The decisions due this step (in parallel when several are due, as above).
    fn decide(&mut self, now: f64) {
        if self.due.is_empty() {
            return;
        }
        use rayon::prelude::*;
        let r = Arc::clone(&self.reactor);
        let mut work: Vec<(usize, Option<Box<Foresight>>)> = self
            .due
            .iter()
            .map(|&i| (i, self.actors[i].foresight.take()))
            .collect();
        let actors = &self.actors;
        let run = |(i, foresight): &mut (usize, Option<Box<Foresight>>)| match foresight {
            Some(f) => r.decide(&actors[*i].track, f),
            None => Err(RuntimeError::NoCandidates),
        };
        let results: Vec<_> = if work.len() > 1 {
            work.par_iter_mut().map(run).collect()
        } else {
            work.iter_mut().map(run).collect()
        };
        for ((i, _), result) in work.into_iter().zip(results) {
            match result {
                Ok((decision, track)) => {
                    let a = &mut self.actors[i];
                    if r.config.keep_decision_tracks {
                        a.decision_track = Some(Box::new(track));
                    }
                    let defer = r.config.defer.is_some_and(|d| {
                        decision.error > d.above_error && a.deferrals < d.max_deferrals
                    });
                    if defer {
                        a.defer(
                            &r,
                            &mut self.state,
                            self.ground,
                            now,
                            decision.error,
                            &mut self.events,
                        );
                    } else {
                        a.apply_decision(&r, decision, now, &mut self.events)
                    }
                }
                Err(e) => {
                    self.actors[i].abandon(&r, &mut self.state, now, &mut self.events);
                    self.last_error = Some(e);
                }
            }
        }
    }

    /// Contacts of the step just taken that are hits: characters touching characters, balls
    /// touching simulated characters hard enough (see [`crate::runtime::ReactorConfig`]).
    fn scan_contacts(&mut self, now: f64, cooldown: f64) {
        let threshold = self.reactor.config.hit_impulse_ns;
        let find =
            |actors: &[Actor], tag: u32| actors.binary_search_by_key(&ActorId(tag), |a| a.id).ok();
        for pair in self.state.narrow_phase.contact_pairs() {
            if !pair.has_any_active_contact() {
                continue;
            }
            let owner =
                |h: ColliderHandle| Owner::from_user_data(self.state.colliders[h].user_data);
            let impulse = pair.total_impulse_magnitude();
            match (owner(pair.collider1), owner(pair.collider2)) {
                (Owner::Ragdoll { tag: a, body: ba }, Owner::Ragdoll { tag: b, body: bb }) => {
                    let (Some(ia), Some(ib)) = (find(&self.actors, a), find(&self.actors, b))
                    else {
                        continue;
                    };
                    let (x, y) = (&self.actors[ia], &self.actors[ib]);
                    let (kx, ky) = (!x.is_dynamic(), !y.is_dynamic());
                    let (hit_x, hit_y) = if kx && ky {
                        // Two characters playing motion touch only when one strikes: the hit
                        // starts from its upper body (a step that brushes a foot is not one).
                        let (sx, sy) =
                            (x.is_striker() && !is_leg(ba), y.is_striker() && !is_leg(bb));
                        (sy && !x.is_striker(), sx && !y.is_striker())
                    } else {
                        // A striking character pushing a simulated one is the hit, not hit.
                        let hard = impulse > threshold;
                        (kx && hard && !x.is_striker(), ky && hard && !y.is_striker())
                    };
                    self.actors[ia].contact_impulse += impulse;
                    self.actors[ib].contact_impulse += impulse;
                    if hit_x {
                        self.hits.push((ia, ba, b as u64));
                    }
                    if hit_y {
                        self.hits.push((ib, bb, a as u64));
                    }
                    refresh(&mut self.actors, ia, b as u64, now, cooldown);
                    refresh(&mut self.actors, ib, a as u64, now, cooldown);
                }
                (Owner::Striker(ball), Owner::Ragdoll { tag, body })
                | (Owner::Ragdoll { tag, body }, Owner::Striker(ball)) => {
                    let Some(i) = find(&self.actors, tag) else {
                        continue;
                    };
                    let key = BALL_KEY | ball as u64;
                    let touched =
                        self.state.bodies[self.actors[i].ragdoll.bodies[body.index()]].linvel();
                    let speed = self
                        .balls
                        .iter()
                        .find(|b| b.id.0 == ball)
                        .map_or(0.0, |b| hit_speed(b.incoming, touched));
                    // A ball at rest is kicked, not a hit; a flying one hits a character still
                    // playing motion (the cast missed it), and a simulated one hard enough.
                    let hit = if self.actors[i].is_dynamic() {
                        impulse > threshold
                    } else {
                        speed >= self.reactor.config.min_hit_speed
                    };
                    self.actors[i].contact_impulse += impulse;
                    if hit {
                        self.hits.push((i, body, key));
                    } else if !self.actors[i].is_dynamic() {
                        // Kicked, it stays no hit while it touches (the cooldown): a foot
                        // stepping on a resting ball presses it into the floor at the foot's
                        // speed, which then read as a hit on a foot pinned against the ball,
                        // and the solver flung the foot at 68 m/s (crowd seed 14).
                        self.actors[i].last_striker = Some((key, now));
                    }
                    refresh(&mut self.actors, i, key, now, cooldown);
                }
                _ => {}
            }
        }
    }

    /// Hits found this step, each actor at most once, a striker still touching within the
    /// cooldown not again.
    fn apply_hits(&mut self, now: f64, cooldown: f64) {
        let r = Arc::clone(&self.reactor);
        let dt = self.params.dt;
        for k in 0..self.hits.len() {
            let (i, body, key) = self.hits[k];
            let a = &self.actors[i];
            let same = matches!(a.last_striker, Some((s, t)) if s == key && now - t < cooldown);
            let already = matches!(a.mode, Mode::Dynamic { contact, .. } if contact == now);
            if same || already {
                continue;
            }
            let striker = self.striker_copy(key);
            let a = &mut self.actors[i];
            a.last_striker = Some((key, now));
            a.hit(
                &r,
                &mut self.state,
                self.ground,
                now,
                dt,
                body,
                striker,
                &mut self.events,
            );
        }
        self.hits.clear();
    }

    /// A copy of the striker `key` (a ball, or an actor playing motion) for a look-ahead world.
    fn striker_copy(&self, key: u64) -> StrikerCopy {
        if key & BALL_KEY != 0 {
            let id = (key & !BALL_KEY) as u32;
            return self
                .balls
                .iter()
                .find(|b| b.id.0 == id)
                .map_or(StrikerCopy::None, |b| {
                    let body = &self.state.bodies[b.handle.body];
                    StrikerCopy::Ball {
                        position: body.translation(),
                        velocity: body.linvel(),
                        mass: b.mass,
                        radius: b.handle.radius,
                    }
                });
        }
        match self
            .actors
            .binary_search_by_key(&ActorId(key as u32), |a| a.id)
        {
            Ok(j) => match self.actors[j].mode {
                Mode::Kinematic { play, .. } => StrikerCopy::Actor(play),
                Mode::Dynamic { .. } => StrikerCopy::None,
            },
            Err(_) => StrikerCopy::None,
        }
    }

    /// The contact impulse strikers (balls, other actors) gave actor `id` since the last call
    /// (or its last hit), N·s.
    pub fn take_contact_impulse(&mut self, id: ActorId) -> Result<f32, RuntimeError> {
        let i = self.index(id)?;
        Ok(std::mem::take(&mut self.actors[i].contact_impulse))
    }

    /// A track frame of actor `id`'s bodies now (for offline diagnostics), stamped `time` and
    /// `contact_impulse`.
    pub fn record(
        &self,
        id: ActorId,
        time: f32,
        contact_impulse: f32,
    ) -> Result<TrackFrame, RuntimeError> {
        let a = &self.actors[self.index(id)?];
        Ok(TrackFrame::record_ragdoll(
            &self.state,
            &a.ragdoll,
            self.ground,
            &self.reactor.library.character,
            time,
            contact_impulse,
        ))
    }

    /// Updates `health` from actor `id`'s bodies now.
    pub fn check_health(&self, id: ActorId, health: &mut Health) -> Result<(), RuntimeError> {
        let a = &self.actors[self.index(id)?];
        check_health(
            &self.state,
            &a.ragdoll,
            &self.reactor.library.character,
            health,
        );
        Ok(())
    }

    /// A hash of every actor's id and pose bits now (FNV-1a).
    pub fn pose_hash(&self) -> u64 {
        let mut h = Fnv1a::default();
        for a in &self.actors {
            h.write(&a.id.0.to_le_bytes());
            a.pose
                .root_position
                .to_array()
                .into_iter()
                .chain(a.pose.rotations.iter().flat_map(|q| q.to_array()))
                .for_each(|x| h.write_f32(x));
        }
        h.finish()
    }

    /// A copy of everything the stage simulates (the physics pipeline's scratch space aside):
    /// stepping the copy gives the same bits as stepping the original.
    pub fn snapshot(&self) -> Stage {
        Stage {
            reactor: Arc::clone(&self.reactor),
            state: self.state.clone(),
            ground: self.ground,
            params: self.params,
            pipeline: PhysicsPipeline::new(),
            actors: self.actors.clone(),
            balls: self.balls.clone(),
            next_actor: self.next_actor,
            next_ball: self.next_ball,
            time: self.time,
            accumulator: self.accumulator,
            events: self.events.clone(),
            reported: self.reported,
            due: Vec::with_capacity(SCRATCH_CAPACITY),
            hits: Vec::with_capacity(SCRATCH_CAPACITY),
            running: Vec::with_capacity(self.actors.len()),
            stats: self.stats,
            timings: self.timings,
            last_error: self.last_error.clone(),
        }
    }

    /// Rewinds this stage to `snapshot` (from [`Stage::snapshot`] of this or an identical
    /// stage): stepping on gives the same bits as stepping the snapshot. The physics pipeline
    /// starts afresh too, as the snapshot's does: rapier's pipeline carries solver scratch
    /// from step to step that, with bodies of one character touching each other, changes the
    /// last bits of a replay.
    pub fn restore(&mut self, snapshot: &Stage) {
        self.pipeline = PhysicsPipeline::new();
        self.reactor = Arc::clone(&snapshot.reactor);
        self.state.clone_from(&snapshot.state);
        self.ground = snapshot.ground;
        self.params = snapshot.params;
        self.actors.clone_from(&snapshot.actors);
        self.running.reserve(self.actors.len());
        self.balls.clone_from(&snapshot.balls);
        self.next_actor = snapshot.next_actor;
        self.next_ball = snapshot.next_ball;
        self.time = snapshot.time;
        self.accumulator = snapshot.accumulator;
        self.events.clone_from(&snapshot.events);
        self.reported = snapshot.reported;
        self.stats = snapshot.stats;
        self.timings = snapshot.timings;
        self.last_error.clone_from(&snapshot.last_error);
    }

    /// Whether every body of `actor` is finite, and whether none is faster than `speed` m/s.
    pub fn body_health(&self, actor: &Actor, speed: f32) -> (bool, bool) {
        let mut finite = true;
        let mut calm = true;
        for h in &actor.ragdoll.bodies {
            let b = &self.state.bodies[*h];
            finite &= b.translation().is_finite() && b.linvel().is_finite();
            calm &= b.linvel().length() <= speed;
        }
        (finite, calm)
    }
}

/// How fast a ball with `incoming` velocity (before the step) comes at a character's body
/// moving at `body`, m/s: the lesser of its own speed and its speed relative to the body (a
/// ball resting on a character, carried along by its motion or kicked by it is not thrown at
/// it).
fn hit_speed(incoming: Vec3, body: Vec3) -> f32 {
    incoming.length().min((incoming - body).length())
}

/// Thighs, shins and feet.
fn is_leg(b: Body) -> bool {
    matches!(
        b,
        Body::ThighL | Body::ThighR | Body::ShinL | Body::ShinR | Body::FootL | Body::FootR
    )
}

/// The striker `key` still touches actor `i`: its cooldown restarts.
fn refresh(actors: &mut [Actor], i: usize, key: u64, now: f64, cooldown: f64) {
    if let Some((k, t)) = &mut actors[i].last_striker
        && *k == key
        && now - *t < cooldown
    {
        *t = now;
    }
}

/// Every running look-ahead simulation (`running` of them) takes its share of this live step
/// ([`Foresight::advance_paced`]); then, while the live step still runs (`live_done` unset)
/// and [`crate::runtime::ReactorConfig::foresight_work_ahead`] allows, they work ahead
/// ([`work_ahead`]). They are independent of one another and of the live world, and when a
/// step runs never changes what it computes, so they run in parallel (rayon) — with the live
/// world's step and with each other — with the same results on any number of threads.
/// Returns the wall time they took, summed over threads, s.
fn advance_foresights(
    r: &Reactor,
    foresights: &mut [Option<Box<Foresight>>],
    running: usize,
    live_done: &AtomicBool,
) -> f64 {
    use rayon::prelude::*;
    let advance = |f: &mut Option<Box<Foresight>>| match f {
        Some(f) if !f.is_done() => {
            let t = Instant::now();
            f.advance_paced(r);
            t.elapsed().as_secs_f64()
        }
        _ => 0.0,
    };
    let paced: f64 = if running > 1 {
        foresights.par_iter_mut().map(advance).sum()
    } else {
        foresights.iter_mut().map(advance).sum()
    };
    if !r.config.foresight_work_ahead {
        return paced;
    }
    paced + work_ahead(r, foresights, live_done)
}

/// Until `done` is set, look-aheads run single steps ahead of their pace, the one whose
/// decision comes first each time. Returns the wall time it took, s.
fn work_ahead(r: &Reactor, foresights: &mut [Option<Box<Foresight>>], done: &AtomicBool) -> f64 {
    let t = Instant::now();
    while !done.load(Ordering::Acquire) {
        let next = foresights
            .iter_mut()
            .flatten()
            .filter(|f| !f.is_done())
            .min_by_key(|f| f.live_steps_left());
        let Some(f) = next else { break };
        f.advance(r, 1);
    }
    t.elapsed().as_secs_f64()
}
