//! The viewer's live stage: a runtime [`Stage`] stepped in real time on its own thread, the
//! commands the page sends, the latest decision and stage timeline per actor, and the frames
//! streamed to the page.

use base64::Engine as _;
use base64::engine::general_purpose::STANDARD as BASE64;
use recoil::Body;
use recoil::library::BaseKind;
use recoil::physics::{Ball, Opponent};
use recoil::runtime::{ActorId, ActorSpec, ActorState, EventKind, Reactor, RuntimeError, Stage};
use serde::Serialize;
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The page's frame rate target: one stage step and one streamed frame per tick.
pub const TICK_S: f64 = 1.0 / 60.0;
/// A walker on its base motion that gets this far from the centre (m) is turned back toward
/// it (re-added there, facing the centre): the walk is a straight loop.
pub const ARENA_RADIUS_M: f32 = 9.0;
/// Spacing of the actors' starting grid, metres.
pub const ACTOR_SPACING_M: f32 = 2.5;
/// Seconds an opponent stays after its punch was thrown.
pub const OPPONENT_LIFETIME_S: f64 = 5.0;
/// Most open streams.
pub const MAX_STREAMS: usize = 8;
/// Frames buffered per stream before a slow reader misses frames.
pub const STREAM_BUFFER: usize = 4;
/// Slow-motion range: the factor on real time.
pub const SPEED_RANGE: std::ops::RangeInclusive<f32> = 0.05..=1.0;
/// Body positions are streamed in these units per metre (mm), and rotations' components
/// times [`ROTATION_SCALE`], as 16-bit integers.
pub const POSITION_SCALE: f32 = 1000.0;
pub const ROTATION_SCALE: f32 = 32_767.0;
/// The shortest step worth taking, s (a tick can come back at once).
const MIN_STEP_S: f64 = 1e-5;
/// Weight of the newest sample in the step and stream cost averages.
const COST_SMOOTHING: f64 = 0.05;

/// The latest decision of one actor, as the page shows it.
#[derive(Clone, Debug, Serialize)]
pub struct Reaction {
    pub entry: String,
    pub mirrored: bool,
    pub fs: f32,
    pub fm: f32,
    pub error: f32,
    /// Every entry was screened (the selector's candidates fitted poorly).
    pub widened: bool,
    /// The selector's best entries and their votes, most first.
    pub votes: Vec<(String, f32)>,
    /// The decision's cost (features + classify + look-ahead + align), ms.
    pub spike_ms: f32,
    /// Against the exhaustive optimum (`recoil view --regret`), a fraction.
    pub regret: Option<f32>,
    /// Stage time of the decision, s.
    pub time: f64,
}

/// One stage of a response: from `start` to `end` (stage time, s; `end` open while it lasts).
#[derive(Clone, Debug, Serialize)]
pub struct Segment {
    pub stage: &'static str,
    pub start: f64,
    pub end: Option<f64>,
}

/// What happened to one actor since its last contact: the paper's Figure 2.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Timeline {
    pub actor: u32,
    pub segments: Vec<Segment>,
    /// The decision's stage costs, ms (features, classify, look-ahead physics, align).
    pub decision_ms: Option<Value>,
}

/// The last throw, for "replay the last hit".
#[derive(Clone, Debug)]
struct LastThrow {
    actor: ActorId,
    ball: Ball,
}

/// The live stage and everything the page asks about it.
pub struct Live {
    pub stage: Stage,
    pub paused: bool,
    pub speed: f32,
    reactions: BTreeMap<u32, Reaction>,
    /// The latest decision of any actor, and whose.
    last: Option<(u32, Reaction)>,
    timeline: Option<Timeline>,
    last_throw: Option<LastThrow>,
    opponents: Vec<(ActorId, f64)>,
    /// Running means, ms: one stage step, and one frame's serialisation and send.
    pub step_ms: f64,
    pub stream_ms: f64,
    streams: Vec<SyncSender<Arc<str>>>,
    /// The library's entry names (the decisions' `entry`), once.
    entry_names: Vec<String>,
    /// Reused text of the frame being streamed, and its bodies' bytes.
    frame: String,
    bytes: Vec<u8>,
}

/// A command the page sent, parsed and range-checked.
#[derive(Debug)]
pub enum Command {
    Throw { actor: u32, ball: Ball },
    Punch { actor: u32 },
    AddActors { base: BaseKind, count: usize },
    Crowd { count: usize },
    Pause(bool),
    Speed(f32),
    Replay,
}

impl Live {
    /// A stage with `actors` actors, walkers and idlers alternating, on a grid.
    pub fn new(reactor: Arc<Reactor>, actors: usize) -> Result<Live, RuntimeError> {
        let mut live = Live {
            entry_names: reactor.library.entry_names(),
            stage: Stage::new(reactor),
            paused: false,
            speed: 1.0,
            reactions: BTreeMap::new(),
            last: None,
            timeline: None,
            last_throw: None,
            opponents: Vec::new(),
            step_ms: 0.0,
            stream_ms: 0.0,
            streams: Vec::new(),
            frame: String::new(),
            bytes: Vec::new(),
        };
        live.crowd(actors)?;
        Ok(live)
    }

    /// Replaces every actor by `count` new ones, walkers and idlers alternating.
    fn crowd(&mut self, count: usize) -> Result<(), RuntimeError> {
        let ids: Vec<ActorId> = self.stage.actors().iter().map(|a| a.id()).collect();
        for id in ids {
            self.stage.remove_actor(id)?;
        }
        self.reactions.clear();
        self.opponents.clear();
        for k in 0..count {
            let base = if k % 2 == 0 {
                BaseKind::Idle
            } else {
                BaseKind::Walk
            };
            self.add(base)?;
        }
        Ok(())
    }

    /// Adds one actor at the next free place of the grid.
    fn add(&mut self, base: BaseKind) -> Result<ActorId, RuntimeError> {
        let k = self.stage.actors().len();
        let side = (k as f32 + 1.0).sqrt().ceil() as usize;
        let (i, j) = (k % side, k / side);
        let position = glam::Vec3::new(
            (i as f32 - (side as f32 - 1.0) * 0.5) * ACTOR_SPACING_M,
            0.0,
            (j as f32 - (side as f32 - 1.0) * 0.5) * ACTOR_SPACING_M,
        );
        let duration = self
            .stage
            .reactor()
            .library
            .base_motions
            .iter()
            .find(|m| m.kind == Some(base))
            .map_or(0.0, |m| m.clip.duration());
        self.stage.add_actor(&ActorSpec {
            base,
            position,
            heading: (k as f32 * 2.4).rem_euclid(std::f32::consts::TAU),
            // Spread over the base loop, so the crowd does not move in step.
            phase: (0.37 * k as f32).rem_euclid(duration.max(1e-3)),
        })
    }

    /// Applies a command; its error (bad values, unknown actor, caps) leaves the stage as it was.
    pub fn apply(&mut self, command: Command) -> Result<Value, RuntimeError> {
        match command {
            Command::Throw { actor, ball } => {
                let id = ActorId(actor);
                let ball_id = self.stage.throw_at(id, &ball)?;
                self.last_throw = Some(LastThrow { actor: id, ball });
                Ok(json!({"ball": ball_id.0}))
            }
            Command::Punch { actor } => {
                let opponent = self
                    .stage
                    .add_opponent(ActorId(actor), &Opponent::default())?;
                self.opponents.push((opponent, self.stage.time()));
                Ok(json!({"opponent": opponent.0}))
            }
            Command::AddActors { base, count } => {
                let ids = (0..count)
                    .map(|_| self.add(base).map(|id| id.0))
                    .collect::<Result<Vec<_>, _>>()?;
                Ok(json!({"added": ids}))
            }
            Command::Crowd { count } => {
                self.crowd(count)?;
                Ok(json!({"actors": count}))
            }
            Command::Pause(paused) => {
                self.paused = paused;
                Ok(json!({"paused": paused}))
            }
            Command::Speed(speed) => {
                self.speed = speed;
                Ok(json!({"speed": speed}))
            }
            Command::Replay => {
                let Some(last) = self.last_throw.clone() else {
                    return Ok(json!({"ball": null}));
                };
                let ball = self.stage.throw_at(last.actor, &last.ball)?;
                Ok(json!({"ball": ball.0}))
            }
        }
    }

    /// One tick: `wall_dt` seconds of real time (scaled by the slow-motion factor) stepped,
    /// the events read, walkers kept in the arena, the frame sent to the streams.
    /// Returns what this tick cost: the stage step and the frame's serialisation and send, ms.
    pub fn tick(&mut self, wall_dt: f64) -> Result<(f64, f64), RuntimeError> {
        let mut step = 0.0;
        if !self.paused && wall_dt * self.speed as f64 >= MIN_STEP_S {
            let start = Instant::now();
            self.stage.step((wall_dt * self.speed as f64) as f32)?;
            step = start.elapsed().as_secs_f64() * 1e3;
            self.step_ms += (step - self.step_ms) * COST_SMOOTHING;
            self.read_events();
            self.keep_in_arena()?;
        }
        let start = Instant::now();
        self.stream();
        let stream = start.elapsed().as_secs_f64() * 1e3;
        self.stream_ms += (stream - self.stream_ms) * COST_SMOOTHING;
        Ok((step, stream))
    }

    fn read_events(&mut self) {
        let now = self.stage.time();
        for k in 0..self.stage.events().len() {
            let e = self.stage.events()[k];
            let names = &self.entry_names;
            match e.kind {
                EventKind::Contact { .. } => {
                    // A new response: its timeline starts at the contact.
                    self.timeline = Some(Timeline {
                        actor: e.actor.0,
                        segments: vec![Segment {
                            stage: "simulation",
                            start: e.time,
                            end: None,
                        }],
                        decision_ms: None,
                    });
                }
                EventKind::Decided {
                    entry,
                    mirrored,
                    fs,
                    fm,
                    error,
                    widened,
                    votes,
                    spike_ms,
                } => {
                    let decision = self
                        .stage
                        .actor(e.actor)
                        .ok()
                        .and_then(|a| a.decision().cloned());
                    let regret = decision.as_ref().and_then(|d| d.exhaustive).map(|x| {
                        if x.error > 0.0 {
                            error / x.error - 1.0
                        } else {
                            0.0
                        }
                    });
                    let reaction = Reaction {
                        entry: names[entry].clone(),
                        mirrored,
                        fs,
                        fm,
                        error,
                        widened,
                        votes: votes
                            .iter()
                            .filter(|(k, _)| *k < names.len())
                            .map(|(k, v)| (names[*k].clone(), *v))
                            .collect(),
                        spike_ms,
                        regret,
                        time: e.time,
                    };
                    if let (Some(t), Some(d)) = (&mut self.timeline, &decision)
                        && t.actor == e.actor.0
                    {
                        t.decision_ms = Some(json!({
                            "features": d.timings.features,
                            "classify": d.timings.classify,
                            "physics": d.timings.physics,
                            "align": d.timings.align,
                            "total": d.timings.total,
                        }));
                    }
                    self.reactions.insert(e.actor.0, reaction.clone());
                    self.last = Some((e.actor.0, reaction));
                }
                _ => {}
            }
        }
        // The timeline follows its actor's stage until it is back on the base motion.
        if let Some(t) = &mut self.timeline
            && let Ok(actor) = self.stage.actor(ActorId(t.actor))
        {
            let stage = actor.state().stage();
            let last = t
                .segments
                .last_mut()
                .expect("a timeline starts with a segment");
            if last.end.is_none() && last.stage != stage {
                last.end = Some(now);
                if actor.state() != ActorState::Mocap || t.segments.len() > 1 {
                    t.segments.push(Segment {
                        stage,
                        start: now,
                        end: (stage == "mocap").then_some(now),
                    });
                }
            }
        }
    }

    /// Walkers past the arena's edge come back facing the centre; opponents leave after their
    /// punch.
    fn keep_in_arena(&mut self) -> Result<(), RuntimeError> {
        let now = self.stage.time();
        let expired: Vec<ActorId> = self
            .opponents
            .iter()
            .filter(|(_, t)| now - t > OPPONENT_LIFETIME_S)
            .map(|(id, _)| *id)
            .collect();
        for id in expired {
            self.opponents.retain(|(o, _)| *o != id);
            self.stage.remove_actor(id)?;
        }
        let walk = self.stage.reactor().base_index(BaseKind::Walk).ok();
        let out: Vec<(ActorId, glam::Vec3)> = self
            .stage
            .actors()
            .iter()
            .filter(|a| a.state() == ActorState::Mocap && Some(a.base()) == walk && !a.is_striker())
            .map(|a| (a.id(), a.pose().root_position))
            .filter(|(_, p)| p.x.hypot(p.z) > ARENA_RADIUS_M)
            .collect();
        for (id, p) in out {
            self.stage.remove_actor(id)?;
            self.reactions.remove(&id.0);
            let inside = glam::Vec3::new(p.x, 0.0, p.z) * 0.98;
            self.stage.add_actor(&ActorSpec {
                base: BaseKind::Walk,
                position: inside,
                heading: (-inside.x).atan2(-inside.z),
                phase: 0.0,
            })?;
        }
        Ok(())
    }

    /// Opens a stream of frames (server-sent events' `data:` payloads), or `None` at the cap.
    pub fn subscribe(&mut self) -> Option<Receiver<Arc<str>>> {
        // Closed streams are dropped at their next send (every tick).
        if self.streams.len() >= MAX_STREAMS {
            return None;
        }
        let (tx, rx) = sync_channel(STREAM_BUFFER);
        self.streams.push(tx);
        Some(rx)
    }

    /// Sends the frame to every stream; a full stream misses it, a closed one is dropped.
    fn stream(&mut self) {
        if self.streams.is_empty() {
            return;
        }
        let mut text = std::mem::take(&mut self.frame);
        text.clear();
        let mut bytes = std::mem::take(&mut self.bytes);
        write_frame(&mut text, &mut bytes, self);
        self.bytes = bytes;
        let frame: Arc<str> = Arc::from(text.as_str());
        self.frame = text;
        self.streams.retain(|s| {
            !matches!(
                s.try_send(Arc::clone(&frame)),
                Err(TrySendError::Disconnected(_))
            )
        });
    }

    /// `GET /api/state`.
    pub fn state(&self) -> Value {
        let library = &self.stage.reactor().library;
        let actors: Vec<Value> = self
            .stage
            .actors()
            .iter()
            .map(|a| {
                let bodies: Vec<Value> = Body::ALL
                    .iter()
                    .zip(a.bodies())
                    .map(|(b, t)| {
                        json!({"name": b.name(), "position": t.position.to_array(), "rotation": t.rotation.to_array()})
                    })
                    .collect();
                let base = if a.is_striker() {
                    "opponent".to_string()
                } else {
                    library.base_motions[a.base()].clip.name.clone()
                };
                json!({
                    "id": a.id().0,
                    "base": base,
                    "state": a.state().name(),
                    "stage": a.state().stage(),
                    "heading_deg": recoil::motion::heading::heading_yaw(a.pose().rotations[0]).to_degrees(),
                    "reaction": self.reactions.get(&a.id().0),
                    "bodies": bodies,
                })
            })
            .collect();
        let balls: Vec<Value> = self
            .stage
            .balls()
            .map(|(id, p, r)| json!({"id": id.0, "position": p.to_array(), "radius": r}))
            .collect();
        json!({
            "time": self.stage.time(),
            "paused": self.paused,
            "speed": self.speed,
            "actors": actors,
            "balls": balls,
            "last_decision": self.last.as_ref().map(|(actor, r)| json!({"actor": actor, "reaction": r})),
            "timeline": self.timeline,
            "costs_ms": {"step": self.step_ms, "stream": self.stream_ms},
            "stats": self.stage.stats(),
        })
    }
}

/// A frame as compact JSON: time, per actor its id, stage, whether it is an opponent, heading
/// (degrees about +Y, 0 = facing +Z) and 14 body frames as base64 of little-endian i16s (x y z
/// in mm, qx qy qz qw × 32767; `bytes` is the reused buffer), per ball its position and radius (m), the step and stream costs (ms) and the
/// time of the latest decision (the page fetches the state when it changes).
fn write_frame(out: &mut String, bytes: &mut Vec<u8>, live: &Live) {
    let stage = &live.stage;
    let _ = write!(out, "{{\"t\":{:.4},\"a\":[", stage.time());
    for (k, a) in stage.actors().iter().enumerate() {
        if k > 0 {
            out.push(',');
        }
        let _ = write!(
            out,
            "{{\"id\":{},\"s\":\"{}\",\"o\":{},\"h\":{:.2},\"b\":\"",
            a.id().0,
            a.state().stage(),
            u8::from(a.is_striker()),
            recoil::motion::heading::heading_yaw(a.pose().rotations[0]).to_degrees()
        );
        bytes.clear();
        for t in a.bodies() {
            let (p, q) = (t.position * POSITION_SCALE, t.rotation * ROTATION_SCALE);
            for v in [p.x, p.y, p.z, q.x, q.y, q.z, q.w] {
                // `as` saturates: a body beyond ±32.767 m is drawn at the edge.
                bytes.extend((v as i16).to_le_bytes());
            }
        }
        BASE64.encode_string(&bytes, out);
        out.push('"');
        out.push('}');
    }
    out.push_str("],\"balls\":[");
    for (k, (_, p, r)) in stage.balls().enumerate() {
        if k > 0 {
            out.push(',');
        }
        let _ = write!(out, "[{:.3},{:.3},{:.3},{:.3}]", p.x, p.y, p.z, r);
    }
    let _ = write!(
        out,
        "],\"step_ms\":{:.3},\"stream_ms\":{:.3},\"decision_t\":{:.4}}}",
        live.step_ms,
        live.stream_ms,
        live.last.as_ref().map_or(-1.0, |(_, r)| r.time)
    );
}

/// What streaming costs beside stepping: `live` ticked `seconds` of stage time at [`TICK_S`]
/// as fast as the machine allows, one stream open (drained as a page would), a ball thrown
/// every [`MEASURE_THROW_EVERY`] ticks at the actors in turn from azimuths stepping round.
/// Returns (ticks, mean step ms, mean stream ms).
pub fn measure(live: &mut Live, seconds: f64) -> Result<(usize, f64, f64), RuntimeError> {
    let stream = live
        .subscribe()
        .expect("a fresh stage has room for a stream");
    let ticks = (seconds / TICK_S).round() as usize;
    let (mut step, mut send) = (0.0, 0.0);
    for k in 0..ticks {
        if k % MEASURE_THROW_EVERY == 0 {
            let ids: Vec<ActorId> = live.stage.actors().iter().map(|a| a.id()).collect();
            if !ids.is_empty() {
                let ball = Ball {
                    launch_azimuth: ((k / MEASURE_THROW_EVERY) as f32 * 67.0) % 360.0 - 180.0,
                    ..Ball::default()
                };
                // A cap reached (balls in flight) skips a throw; the measure goes on.
                let _ = live.apply(Command::Throw {
                    actor: ids[(k / MEASURE_THROW_EVERY) % ids.len()].0,
                    ball,
                });
            }
        }
        let (a, b) = live.tick(TICK_S)?;
        step += a;
        send += b;
        while stream.try_recv().is_ok() {}
    }
    let n = ticks.max(1) as f64;
    Ok((ticks, step / n, send / n))
}

/// Ticks between the throws of [`measure`] (half a second).
pub const MEASURE_THROW_EVERY: usize = 30;

/// Runs `live` in real time on this thread, for good: one tick per [`TICK_S`].
pub fn run(live: &Mutex<Live>) -> ! {
    let tick = Duration::from_secs_f64(TICK_S);
    let mut last = Instant::now();
    let mut next = last + tick;
    loop {
        let now = Instant::now();
        let dt = (now - last).as_secs_f64();
        last = now;
        if let Ok(mut live) = live.lock()
            && let Err(e) = live.tick(dt)
        {
            eprintln!("recoil view: step failed: {e}");
        }
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
            next += tick;
        } else {
            next = now + tick;
        }
    }
}
