//! One actor: a character on a stage, its bodies in the stage's world, and its state machine
//! (DESIGN "The runtime"):
//! mocap → contact → ragdoll (pass-1 gains, live features) → decision → lookahead → blend →
//! reaction clip → recovery (→ get-up) → mocap; a contact in any state restarts at ragdoll from
//! the current bodies and velocities.

use crate::character::{BODY_COUNT, Body, Character};
use crate::motion::clean::{ARM_JOINTS, lift_limbs};
use crate::motion::footlock::FootLocker;
use crate::motion::heading::{ground_yaw, head_yaw};
use crate::motion::{BodyTransform, BodyVelocity, Pose, forward_kinematics};
use crate::physics::ragdoll::{Ragdoll, WorldState, pose_from_transforms};
use crate::physics::track::TrackFrame;
use crate::response::align::GroundTransform;
use crate::response::blend::eased_continuing;
use crate::response::lookahead::Lookahead;
use crate::runtime::foresight::{Foresight, StrikerCopy};
use crate::runtime::reactor::{Decision, DecisionTrack, MotionRef, Reactor};
use glam::Vec3;
use rapier3d::prelude::ColliderHandle;
use serde::Serialize;

/// An actor's handle on its stage (never reused).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub struct ActorId(pub u32);

/// Where an actor is in its state machine.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ActorState {
    /// Playing its base motion (or an opponent's punch) kinematically.
    Mocap,
    /// Simulated with the pass-1 servos since a contact, until the decision.
    Ragdoll,
    /// Simulated with the lookahead servos steering toward the chosen clip.
    Lookahead,
    /// Simulated, the output blending from the simulation into the aligned clip.
    Blend,
    /// Playing the reaction clip kinematically.
    Clip,
    /// Blending out of a clip into a get-up or the base motion.
    Recovery,
    /// Playing a get-up clip.
    GetUp,
}

impl ActorState {
    /// The snake_case name used in JSON.
    pub fn name(self) -> &'static str {
        match self {
            ActorState::Mocap => "mocap",
            ActorState::Ragdoll => "ragdoll",
            ActorState::Lookahead => "lookahead",
            ActorState::Blend => "blend",
            ActorState::Clip => "clip",
            ActorState::Recovery => "recovery",
            ActorState::GetUp => "get_up",
        }
    }

    /// The stage of a response it belongs to, as the paper's Figure 2 names them: "mocap",
    /// "simulation" (ragdoll and look-ahead), "blend", "clip", "recovery", "get-up".
    pub fn stage(self) -> &'static str {
        match self {
            ActorState::Mocap => "mocap",
            ActorState::Ragdoll | ActorState::Lookahead => "simulation",
            ActorState::Blend => "blend",
            ActorState::Clip => "clip",
            ActorState::Recovery => "recovery",
            ActorState::GetUp => "get-up",
        }
    }

    /// True while the actor's bodies are simulated.
    pub fn is_dynamic(self) -> bool {
        matches!(
            self,
            ActorState::Ragdoll | ActorState::Lookahead | ActorState::Blend
        )
    }
}

/// A motion played kinematically at a clip frame, placed on the ground.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Playback {
    pub motion: MotionRef,
    /// Fractional frame into the motion's clip.
    pub frame: f32,
    pub place: GroundTransform,
}

impl Playback {
    /// The placed pose now.
    pub fn pose(&self, reactor: &Reactor) -> Pose {
        self.place
            .apply(&reactor.clip(self.motion).sample_frame(self.frame))
    }

    /// What this playback hands over to at its exit, for an actor whose base motion is
    /// `base`: the exit's motion at its frame, placed where this one is now.
    pub(crate) fn handed_over(&self, reactor: &Reactor, base: usize) -> Playback {
        let exit = reactor.exit(self.motion, base);
        let current = self.pose(reactor);
        let raw = reactor.clip(exit.to).sample_frame(exit.fm);
        Playback {
            motion: exit.to,
            frame: exit.fm,
            place: reactor.place(
                &current,
                &raw,
                GroundTransform::between(anchor(&current), anchor(&raw)),
            ),
        }
    }
}

/// The root's ground-plane position and [`ground_yaw`] of a pose (the alignment's anchor).
pub fn anchor(pose: &Pose) -> (Vec3, f32) {
    (ground_position(pose), ground_yaw(pose.rotations[0]))
}

/// The root's position on the ground plane (y = 0), m.
fn ground_position(pose: &Pose) -> Vec3 {
    Vec3::new(pose.root_position.x, 0.0, pose.root_position.z)
}

/// Where a blend from pose `from` places a clip's pose `to`: from one [`anchor`] onto the
/// other, except when both lie on the ground (`lying`), where each anchor's yaw is
/// [`head_yaw`]. [`ground_yaw`] reads a body lying face up by its feet and
/// one lying face down by its head (the way each faced as it fell), so anchoring a face-down
/// clip on a face-up body by it turns the clip end for end, and the blend's rotations then pass
/// head-down through the floor (the floor lift threw such bodies up 0.7 m in one step); by the
/// head, the two lie along one line and the blend rolls.
pub fn blend_placement(from: &Pose, to: &Pose, lying: impl Fn(&Pose) -> bool) -> GroundTransform {
    if lying(from) && lying(to) {
        let head = |p: &Pose| (ground_position(p), head_yaw(p.rotations[0]));
        GroundTransform::between(head(from), head(to))
    } else {
        GroundTransform::between(anchor(from), anchor(to))
    }
}

/// What a kinematic transition blends from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Source {
    /// A motion that keeps playing through the transition.
    Play(Playback),
    /// A pose held (where a simulation was left).
    Hold(Pose),
}

/// A kinematic blend (ease in/out) from a source into the actor's playback.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Transition {
    pub from: Source,
    /// Frames since the start, and the length, frames.
    pub done: f32,
    pub length: f32,
}

/// The chosen reaction being steered into.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Plan {
    pub entry: usize,
    pub fs: f32,
    pub fm: f32,
    /// Frames after contact of the decision.
    pub decision: f32,
    /// The simulated pose at the decision.
    pub held: Pose,
    /// The clip's placement, fixed when the blend starts.
    pub place: Option<GroundTransform>,
}

/// How the actor moves now. (One per actor, inline: boxing the larger variant would allocate
/// at every hit for no gain.)
#[derive(Clone, Copy, Debug, PartialEq)]
#[allow(clippy::large_enum_variant)]
pub(crate) enum Mode {
    Kinematic {
        play: Playback,
        transition: Option<Transition>,
    },
    /// Simulated since a contact at stage time `contact` (s).
    Dynamic {
        contact: f64,
        held: Pose,
        plan: Option<Plan>,
    },
}

/// What happened to an actor during a step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum EventKind {
    /// Something hit it: `body`, and whether it was already reacting (a repeat hit).
    Contact { body: Body, rehit: bool },
    /// The reaction chosen at the decision instant.
    Decided {
        entry: usize,
        mirrored: bool,
        fs: f32,
        fm: f32,
        error: f32,
        /// Every entry was screened: the selector's candidates fitted poorly
        /// ([`crate::runtime::ReactorConfig::widen`]).
        widened: bool,
        /// The selector's three best (entry, votes); entry `usize::MAX` where fewer voted.
        votes: [(usize, f32); 3],
        /// The decision's cost (features + classify + look-ahead simulation + align), ms.
        spike_ms: f32,
    },
    /// No clip fitted (the best alignment's window error D, `error`, is above
    /// [`crate::runtime::DeferConfig::above_error`]): the actor stays a ragdoll and decides
    /// again from its state now.
    Deferred { error: f32 },
    /// The decision failed (its error is in the log of [`crate::runtime::Stage::last_error`]);
    /// the actor recovers from where it is.
    DecisionFailed,
    /// The output starts blending from the simulation into the clip.
    BlendStarted,
    /// The reaction clip plays kinematically.
    ClipStarted,
    /// The clip ended: blending into a get-up (`getup`) or the base motion.
    Recovering { getup: bool },
    /// A get-up clip plays.
    GetUpStarted,
    /// A get-up ended standing.
    GotUp,
    /// Back on the base motion after a hit.
    BackToBase,
}

/// One event: which actor, when (stage time at the end of the physics step, s), what.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Event {
    pub actor: ActorId,
    pub time: f64,
    pub kind: EventKind,
}

/// A character on a stage.
#[derive(Clone, Debug)]
pub struct Actor {
    pub(crate) id: ActorId,
    /// Index of its base motion in the library.
    pub(crate) base: usize,
    pub(crate) ragdoll: Ragdoll,
    pub(crate) state: ActorState,
    pub(crate) mode: Mode,
    pub(crate) pose: Pose,
    pub(crate) transforms: [BodyTransform; BODY_COUNT],
    pub(crate) previous: [BodyTransform; BODY_COUNT],
    /// Live frames since the last contact (clip rate), until the decision.
    pub(crate) track: Vec<TrackFrame>,
    /// The latest decision.
    pub(crate) decision: Option<Decision>,
    /// Its track ([`crate::runtime::ReactorConfig::keep_decision_tracks`]).
    pub(crate) decision_track: Option<Box<DecisionTrack>>,
    /// The last striker that hit it (ball or actor key) and when it last touched, s.
    pub(crate) last_striker: Option<(u64, f64)>,
    /// Hit since it last was on its base motion.
    pub(crate) reacting: bool,
    /// Contact impulse from strikers (balls, other actors) since it was last read, N·s.
    pub(crate) contact_impulse: f32,
    /// The look-ahead simulation of the current hit.
    pub(crate) foresight: Option<Box<Foresight>>,
    /// What hit it, to copy into a look-ahead world made at the start of the next step (so a
    /// push's impulse is in the copied velocities).
    pub(crate) pending: Option<StrikerCopy>,
    /// Decisions put off since the last hit ([`crate::runtime::ReactorConfig::defer`]).
    pub(crate) deferrals: u32,
    /// Its feet's locks (applied to the output pose in every state).
    pub(crate) feet: FootLocker,
    /// How far the output was raised whole out of the floor at the last step, m.
    pub(crate) floor_raise: f32,
    /// The running blend's two ends at the last step (the simulation → clip blend, or a
    /// kinematic transition), their quaternions written continuously ([`eased_continuing`];
    /// none before a blend's first step).
    pub(crate) blend_ends: Option<(Pose, Pose)>,
    /// The output when a hit interrupted a blend (part clip, not the simulation behind it):
    /// the output blends from it into the simulation ([`ReactorConfig::rehit_blend_s`]).
    pub(crate) shown: Option<Pose>,
}

impl Actor {
    /// Its handle.
    pub fn id(&self) -> ActorId {
        self.id
    }

    /// Its state.
    pub fn state(&self) -> ActorState {
        self.state
    }

    /// How far its output was raised whole at the last step so that no shape sinks under the
    /// floor ([`crate::runtime::ReactorConfig::floor_tolerance`]), m: a few centimetres after
    /// a hard landing; more is a body held up off the floor by a limb swung through it.
    pub fn floor_raise(&self) -> f32 {
        self.floor_raise
    }

    /// Its pose at the end of the last step (root position, local rotations).
    pub fn pose(&self) -> &Pose {
        &self.pose
    }

    /// The 14 body frames at the end of the last step (world; origin at each body's parent
    /// joint).
    pub fn bodies(&self) -> &[BodyTransform; BODY_COUNT] {
        &self.transforms
    }

    /// The latest decision (entry, mirror, fs, fm, D, votes, timings), if it was ever hit.
    pub fn decision(&self) -> Option<&Decision> {
        self.decision.as_ref()
    }

    /// The latest decision's track, when the reactor keeps them.
    pub fn decision_track(&self) -> Option<&DecisionTrack> {
        self.decision_track.as_deref()
    }

    /// The index of its base motion in the library.
    pub fn base(&self) -> usize {
        self.base
    }

    /// The motion it plays kinematically, if it does.
    pub fn playing(&self) -> Option<MotionRef> {
        match self.mode {
            Mode::Kinematic { play, .. } => Some(play.motion),
            Mode::Dynamic { .. } => None,
        }
    }

    /// True while it throws the opponent's punch (its whole body strikes).
    pub fn is_striker(&self) -> bool {
        matches!(self.playing(), Some(MotionRef::Opponent(_)))
    }

    /// True while its bodies are simulated.
    pub fn is_dynamic(&self) -> bool {
        matches!(self.mode, Mode::Dynamic { .. })
    }

    /// Body velocities from the last two steps' frames (linear at each centre of mass).
    pub(crate) fn finite_velocities(
        &self,
        character: &Character,
        dt: f32,
    ) -> [BodyVelocity; BODY_COUNT] {
        std::array::from_fn(|i| {
            let com = character.mass_properties[i].center_of_mass;
            let (a, b) = (self.previous[i], self.transforms[i]);
            let mut dq = b.rotation * a.rotation.inverse();
            if dq.w < 0.0 {
                dq = -dq;
            }
            BodyVelocity {
                linear: (b.transform_point(com) - a.transform_point(com)) / dt,
                angular: dq.to_scaled_axis() / dt,
            }
        })
    }

    /// Sets the output pose and its body frames (keeping the previous frames).
    fn set_pose(&mut self, character: &Character, pose: Pose) {
        self.previous = self.transforms;
        self.pose = pose;
        self.transforms = forward_kinematics(character, &pose);
    }

    /// A hit at stage time `now` on `body`: the actor simulates from its current bodies (and,
    /// from kinematic motion, their velocities) with the pass-1 servos holding its pose.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn hit(
        &mut self,
        reactor: &Reactor,
        state: &mut WorldState,
        ground: ColliderHandle,
        now: f64,
        dt: f32,
        body: Body,
        striker: StrikerCopy,
        events: &mut Vec<Event>,
    ) {
        let c = &reactor.library.character;
        if !self.is_dynamic() {
            let velocities = self.finite_velocities(c, dt);
            self.ragdoll
                .make_dynamic(state, &self.transforms, &velocities);
        }
        // Also a hit while the output still blends in from an earlier one.
        let blending_in = matches!(self.mode, Mode::Dynamic { contact, .. }
            if self.shown.is_some() && ((now - contact) as f32) < reactor.config.rehit_blend_s);
        self.shown = (self.state == ActorState::Blend || blending_in).then_some(self.pose);
        self.blend_ends = None;
        let held = pose_from_transforms(&self.transforms);
        let rehit = self.reacting;
        self.reacting = true;
        self.deferrals = 0;
        self.contact_impulse = 0.0;
        self.restart(reactor, state, ground, now, held, striker);
        events.push(Event {
            actor: self.id,
            time: now,
            kind: EventKind::Contact { body, rehit },
        });
    }

    /// A simulated actor starts over at `now`: the pass-1 servos hold `held`, a look-ahead of
    /// `striker` starts at the next step, and the live track restarts.
    fn restart(
        &mut self,
        reactor: &Reactor,
        state: &mut WorldState,
        ground: ColliderHandle,
        now: f64,
        held: Pose,
        striker: StrikerCopy,
    ) {
        reactor
            .pass1_controller()
            .drive(state, &self.ragdoll, &held, None);
        self.mode = Mode::Dynamic {
            contact: now,
            held,
            plan: None,
        };
        self.state = ActorState::Ragdoll;
        self.foresight = None;
        self.pending = Some(striker);
        self.track.clear();
        self.track.push(TrackFrame::record_ragdoll(
            state,
            &self.ragdoll,
            ground,
            &reactor.library.character,
            0.0,
            0.0,
        ));
    }

    /// A decision whose best alignment fits too poorly (window error `error`, above
    /// [`crate::runtime::DeferConfig::above_error`]): the
    /// actor stays a ragdoll, its servos now holding the simulated pose, and decides again
    /// from its state now (the output already shows the simulation, so nothing jumps).
    pub(crate) fn defer(
        &mut self,
        reactor: &Reactor,
        state: &mut WorldState,
        ground: ColliderHandle,
        now: f64,
        error: f32,
        events: &mut Vec<Event>,
    ) {
        let held = pose_from_transforms(&self.ragdoll.transforms(state));
        self.shown = None;
        self.blend_ends = None;
        self.deferrals += 1;
        self.restart(reactor, state, ground, now, held, StrikerCopy::None);
        events.push(Event {
            actor: self.id,
            time: now,
            kind: EventKind::Deferred { error },
        });
    }

    /// Makes the look-ahead world of a hit from the bodies now (see [`Actor::pending`]).
    pub(crate) fn start_foresight(&mut self, reactor: &Reactor, state: &WorldState) {
        let Some(striker) = self.pending.take() else {
            return;
        };
        if !reactor.config.decide {
            return;
        }
        let Mode::Dynamic { held, .. } = self.mode else {
            return;
        };
        self.foresight = Some(Box::new(Foresight::new(
            reactor,
            &self.ragdoll.transforms(state),
            &self.ragdoll.velocities(state),
            &held,
            striker,
        )));
    }

    /// Before a physics step from `now` to `now + dt`: kinematic motion advances and its
    /// bodies' targets are set; simulated motion gets its servo targets.
    pub(crate) fn before_step(
        &mut self,
        reactor: &Reactor,
        state: &mut WorldState,
        now: f64,
        dt: f32,
        events: &mut Vec<Event>,
    ) {
        let fps = reactor.fps();
        let end = now + dt as f64;
        if let Mode::Dynamic { contact, .. } = self.mode {
            let extra = reactor
                .config
                .physics
                .impact_substeps_at((now - contact) as f32);
            self.ragdoll.set_extra_substeps(state, extra);
            if let Some(margin) = reactor.config.physics.limit_margin {
                self.ragdoll
                    .update_limits(state, &reactor.library.character, dt, margin);
            }
        }
        let emit = |events: &mut Vec<Event>, kind| {
            events.push(Event {
                actor: self.id,
                time: end,
                kind,
            })
        };
        if let Mode::Dynamic {
            contact,
            plan: Some(mut plan),
            held,
        } = self.mode
        {
            let f = ((end - contact) as f32) * fps;
            let entry = &reactor.library.entries[plan.entry];
            let window = reactor.config.window.window as f32;
            if f >= plan.fs + window {
                // The blend is over: the clip plays on kinematically.
                let place = plan.place.unwrap_or(GroundTransform {
                    turn: glam::Quat::IDENTITY,
                    shift: Vec3::ZERO,
                });
                let play = Playback {
                    motion: MotionRef::Entry(plan.entry),
                    frame: plan.fm + (f - plan.fs),
                    place,
                };
                // From where the output is (the blend's end, feet locked), not the raw clip:
                // the kinematic bodies then move on from there without a jump.
                self.ragdoll.make_kinematic(state, &self.transforms);
                self.mode = Mode::Kinematic {
                    play,
                    transition: None,
                };
                self.state = ActorState::Clip;
                emit(events, EventKind::ClipStarted);
            } else {
                if f >= plan.fs && plan.place.is_none() {
                    let raw = entry.clip.sample_frame(plan.fm);
                    plan.place = Some(reactor.place(
                        &self.pose,
                        &raw,
                        blend_placement(&self.pose, &raw, |p| reactor.is_lying(p)),
                    ));
                    self.state = ActorState::Blend;
                    self.mode = Mode::Dynamic {
                        contact,
                        held,
                        plan: Some(plan),
                    };
                    self.blend_ends = None;
                    emit(events, EventKind::BlendStarted);
                }
                let look = Lookahead {
                    held: plan.held,
                    clip: &entry.clip,
                    decision: plan.decision,
                    fs: plan.fs,
                    fm: plan.fm,
                    ramp_frames: window,
                };
                let target = look.target_at_frame(f);
                let next = look.target_at_frame(f + dt * fps);
                reactor.lookahead_controller().drive(
                    state,
                    &self.ragdoll,
                    &target,
                    Some((&next, dt)),
                );
                return;
            }
        }
        let Mode::Kinematic {
            mut play,
            mut transition,
        } = self.mode
        else {
            return;
        };
        let step = dt * fps;
        play.frame += step;
        if let Some(t) = &mut transition {
            t.done += step;
            if let Source::Play(p) = &mut t.from {
                p.frame += step;
            }
            if t.done >= t.length {
                transition = None;
                match play.motion {
                    MotionRef::Base(_) => {
                        if self.reacting {
                            if self.state == ActorState::Recovery
                                && matches!(self.previous_motion(), Some(MotionRef::GetUp(_)))
                            {
                                emit(events, EventKind::GotUp);
                            }
                            emit(events, EventKind::BackToBase);
                            self.reacting = false;
                        }
                        self.state = ActorState::Mocap;
                    }
                    MotionRef::GetUp(_) => {
                        self.state = ActorState::GetUp;
                        emit(events, EventKind::GetUpStarted);
                    }
                    _ => {}
                }
            }
        }
        if transition.is_none() && play.frame >= reactor.exit_frame(play.motion) {
            let exit = reactor.exit(play.motion, self.base);
            let next = play.handed_over(reactor, self.base);
            self.blend_ends = None;
            transition = Some(Transition {
                from: Source::Play(play),
                done: 0.0,
                length: reactor.config.window.window as f32,
            });
            if let MotionRef::Opponent(_) = play.motion {
                self.ragdoll.set_striking(state, false);
            }
            match play.motion {
                MotionRef::Base(_) => {}
                _ => {
                    self.state = ActorState::Recovery;
                    emit(
                        events,
                        EventKind::Recovering {
                            getup: matches!(exit.to, MotionRef::GetUp(_)),
                        },
                    );
                }
            }
            play = next;
        }
        let pose = match &transition {
            None => play.pose(reactor),
            Some(t) => {
                let from = match t.from {
                    Source::Play(p) => p.pose(reactor),
                    Source::Hold(p) => p,
                };
                eased_continuing(
                    &mut self.blend_ends,
                    &from,
                    &play.pose(reactor),
                    t.done / t.length,
                )
            }
        };
        self.mode = Mode::Kinematic { play, transition };
        self.set_output(reactor, pose, dt, Some(reactor.config.max_turn_rate));
        self.ragdoll.set_kinematic_targets(state, &self.transforms);
    }

    /// The output's last touches: arms turned up out of the floor, the turn limit (`limit`,
    /// rad/s: none in the first instants of a hit, so a hit is never slowed; legs exempt, the
    /// foot lock moves them), the foot lock, and no shape under the floor (the simulation's
    /// contacts let shapes sink a few centimetres in a hard landing; the output does not show
    /// it). The arm lift comes before the turn limit, which smooths it.
    fn set_output(&mut self, reactor: &Reactor, mut pose: Pose, dt: f32, limit: Option<f32>) {
        let c = &reactor.library.character;
        let config = &reactor.config;
        if let (Some(tolerance), Some(max_lift)) = (config.floor_tolerance, config.max_arm_lift) {
            lift_limbs(c, &mut pose, ARM_JOINTS, tolerance, max_lift);
        }
        if let Some(rate) = limit {
            let legs = |b: Body| {
                crate::motion::ik::LEGS
                    .iter()
                    .any(|l| [l.thigh, l.shin, l.foot].contains(&b))
            };
            pose.limit_turn(&self.pose, rate * dt, legs);
        }
        if let Some(lock) = &config.foot_lock {
            self.feet.apply(c, &mut pose, dt, lock);
        }
        self.set_pose(c, pose);
        self.floor_raise = 0.0;
        if let Some(tolerance) = config.floor_tolerance {
            let low = c.lowest_point_of(&self.transforms);
            if low < -tolerance {
                self.floor_raise = -tolerance - low;
                let lift = Vec3::Y * self.floor_raise;
                self.pose.root_position += lift;
                for t in &mut self.transforms {
                    t.position += lift;
                }
            }
        }
    }

    /// The motion a running transition blends from.
    fn previous_motion(&self) -> Option<MotionRef> {
        match self.mode {
            Mode::Kinematic {
                transition:
                    Some(Transition {
                        from: Source::Play(p),
                        ..
                    }),
                ..
            } => Some(p.motion),
            _ => None,
        }
    }

    /// After a physics step ending at `now`: a simulated actor reads its bodies back, records
    /// its live track, and says whether its decision is due.
    pub(crate) fn after_step(
        &mut self,
        reactor: &Reactor,
        state: &WorldState,
        ground: ColliderHandle,
        now: f64,
        dt: f32,
    ) -> bool {
        let Mode::Dynamic {
            contact,
            plan,
            held: _,
        } = self.mode
        else {
            return false;
        };
        let fps = reactor.fps();
        let c = &reactor.library.character;
        let simulated = pose_from_transforms(&self.ragdoll.transforms(state));
        let since = (now - contact) as f32;
        let pose = match plan {
            Some(Plan {
                entry,
                fs,
                fm,
                place: Some(place),
                ..
            }) => {
                let f = since * fps;
                let clip = &reactor.library.entries[entry].clip;
                let target = place.apply(&clip.sample_frame(fm + (f - fs)));
                eased_continuing(
                    &mut self.blend_ends,
                    &simulated,
                    &target,
                    (f - fs) / reactor.config.window.window as f32,
                )
            }
            _ => match self.shown {
                Some(from) if since < reactor.config.rehit_blend_s => eased_continuing(
                    &mut self.blend_ends,
                    &from,
                    &simulated,
                    since / reactor.config.rehit_blend_s,
                ),
                _ => simulated,
            },
        };
        let limit = if plan.is_some_and(|p| p.place.is_some()) {
            Some(reactor.config.max_turn_rate)
        } else {
            (since > reactor.config.free_hit_s).then_some(reactor.config.max_simulated_turn_rate)
        };
        // The bodies reported are the output's (during the blend, not the simulation's).
        self.set_output(reactor, pose, dt, limit);
        if plan.is_some() {
            return false;
        }
        let next = self.track.len() as f32 / fps;
        // The live track feeds the decision's features: it ends at the decision instant (a
        // stage that never decides records no more than that either).
        if since + 0.5 * dt >= next && next <= reactor.config.decision_s + 0.5 / fps {
            self.track.push(TrackFrame::record_ragdoll(
                state,
                &self.ragdoll,
                ground,
                c,
                next,
                0.0,
            ));
        }
        reactor.config.decide && since + 0.5 * dt >= reactor.config.decision_s
    }

    /// Applies a decision made now (`now`, stage time): the lookahead steers toward it.
    pub(crate) fn apply_decision(
        &mut self,
        reactor: &Reactor,
        decision: Decision,
        now: f64,
        events: &mut Vec<Event>,
    ) {
        let Mode::Dynamic { contact, held, .. } = self.mode else {
            return;
        };
        let mut votes = [(usize::MAX, 0.0); 3];
        for (slot, v) in votes.iter_mut().zip(&decision.votes) {
            *slot = *v;
        }
        events.push(Event {
            actor: self.id,
            time: now,
            kind: EventKind::Decided {
                entry: decision.entry,
                mirrored: decision.mirrored,
                fs: decision.fs,
                fm: decision.fm,
                error: decision.error,
                widened: decision.widened,
                votes,
                spike_ms: decision.timings.total as f32,
            },
        });
        self.mode = Mode::Dynamic {
            contact,
            held,
            plan: Some(Plan {
                entry: decision.entry,
                fs: decision.fs,
                fm: decision.fm,
                decision: (now - contact) as f32 * reactor.fps(),
                held: self.pose,
                place: None,
            }),
        };
        self.state = ActorState::Lookahead;
        self.decision = Some(decision);
    }

    /// A failed decision: the actor stops simulating and blends from where it is into the
    /// get-up (lying) or its base motion.
    pub(crate) fn abandon(
        &mut self,
        reactor: &Reactor,
        state: &mut WorldState,
        now: f64,
        events: &mut Vec<Event>,
    ) {
        let getup = reactor
            .is_lying(&self.pose)
            .then(|| reactor.getup_for(&self.pose))
            .flatten();
        let to = getup.map_or(MotionRef::Base(self.base), MotionRef::GetUp);
        let raw = reactor.clip(to).sample_frame(0.0);
        self.ragdoll.make_kinematic(state, &self.transforms);
        self.blend_ends = None;
        self.mode = Mode::Kinematic {
            play: Playback {
                motion: to,
                frame: 0.0,
                place: reactor.place(
                    &self.pose,
                    &raw,
                    GroundTransform::between(anchor(&self.pose), anchor(&raw)),
                ),
            },
            transition: Some(Transition {
                from: Source::Hold(self.pose),
                done: 0.0,
                length: reactor.config.window.window as f32,
            }),
        };
        self.state = ActorState::Recovery;
        events.push(Event {
            actor: self.id,
            time: now,
            kind: EventKind::DecisionFailed,
        });
    }
}
