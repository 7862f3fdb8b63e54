//! The look-ahead simulation of one hit (the paper's "rewind", run ahead instead of rewound):
//! a private world holding a copy of the actor's bodies (positions and velocities just after
//! the contact), the ground, and a copy of what hit it (a ball, or the striking actor replaying
//! its motion), simulated with the pass-1 servos. Each live step runs its share of the private
//! steps (what is left, spread over the live steps left before the decision), so by the
//! decision instant it has covered the whole fs search span without one long stall; a core
//! left idle beside the live step runs steps ahead of that pace. When a step runs never
//! changes what it computes.

use crate::character::{BODY_COUNT, Character};
use crate::motion::{BodyTransform, BodyVelocity, Pose, forward_kinematics};
use crate::physics::impact::spawn_ball;
use crate::physics::ragdoll::{
    Owner, PhysicsConfig, Ragdoll, RagdollHooks, WorldState, empty_state, insert_ground,
    insert_ragdoll, step_state,
};
use crate::physics::track::{Track, TrackFrame};
use crate::runtime::actor::Playback;
use crate::runtime::reactor::{MotionRef, Reactor};
use glam::Vec3;
use rapier3d::prelude::{ColliderHandle, IntegrationParameters, PhysicsPipeline};

/// A copy of what hit an actor, for its look-ahead world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StrikerCopy {
    /// Nothing to copy (a push: its impulse is already in the bodies' velocities).
    None,
    /// A ball: centre (m), velocity (m/s), mass (kg), radius (m).
    Ball {
        position: Vec3,
        velocity: Vec3,
        mass: f32,
        radius: f32,
    },
    /// A character playing motion kinematically (an opponent's punch, a walker bumping in).
    Actor(Playback),
}

/// The private world of one hit and the track it has recorded (frame 0: the contact).
pub struct Foresight {
    state: WorldState,
    pipeline: PhysicsPipeline,
    params: IntegrationParameters,
    gravity: Vec3,
    ground: ColliderHandle,
    ragdoll: Ragdoll,
    /// The striking character's bodies and the motion they replay.
    striker: Option<(Ragdoll, Playback)>,
    pub track: Track,
    steps: u32,
    total_steps: u32,
    /// Live physics steps left before the decision that reads this track.
    live_steps_left: u32,
}

impl Clone for Foresight {
    /// A copy of the simulated state (rapier's pipeline is scratch space and starts fresh).
    fn clone(&self) -> Self {
        Foresight {
            state: self.state.clone(),
            pipeline: PhysicsPipeline::new(),
            params: self.params,
            gravity: self.gravity,
            ground: self.ground,
            ragdoll: self.ragdoll,
            striker: self.striker,
            track: self.track.clone(),
            steps: self.steps,
            total_steps: self.total_steps,
            live_steps_left: self.live_steps_left,
        }
    }
}

impl std::fmt::Debug for Foresight {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Foresight")
            .field("frames", &self.track.frames.len())
            .field("steps", &self.steps)
            .field("total_steps", &self.total_steps)
            .field("live_steps_left", &self.live_steps_left)
            .finish()
    }
}

impl Foresight {
    /// The private world of a hit: the actor's bodies at `transforms` moving at `velocities`,
    /// its servos holding `held`, and a copy of `striker`; it will simulate `seconds`.
    pub fn new(
        reactor: &Reactor,
        transforms: &[BodyTransform; BODY_COUNT],
        velocities: &[BodyVelocity; BODY_COUNT],
        held: &Pose,
        striker: StrikerCopy,
    ) -> Foresight {
        let c = &reactor.library.character;
        let physics: &PhysicsConfig = &reactor.config.foresight_physics;
        let mut state = empty_state();
        let ground = insert_ground(&mut state, physics);
        let pose = crate::physics::ragdoll::pose_from_transforms(transforms);
        let ragdoll = insert_ragdoll(&mut state, c, &pose, physics, 0);
        ragdoll.make_dynamic(&mut state, transforms, velocities);
        ragdoll.set_extra_substeps(&mut state, physics.impact_substeps_at(0.0));
        reactor
            .pass1_controller()
            .drive(&mut state, &ragdoll, held, None);
        // Alone in its world (no striking character's copy), the ragdoll's own pairs that the
        // contact filter drops are dropped on collision groups instead: cheaper, same bits.
        if !matches!(striker, StrikerCopy::Actor(_)) {
            ragdoll.isolate_self_contacts(&mut state);
        }
        let striker = match striker {
            StrikerCopy::None => None,
            StrikerCopy::Ball {
                position,
                velocity,
                mass,
                radius,
            } => {
                spawn_ball(
                    &mut state,
                    mass,
                    radius,
                    position,
                    velocity,
                    Owner::Striker(0),
                );
                None
            }
            StrikerCopy::Actor(play) => {
                let pose = play.pose(reactor);
                let copy = insert_ragdoll(&mut state, c, &pose, physics, 1);
                copy.set_striking(&mut state, matches!(play.motion, MotionRef::Opponent(_)));
                Some((copy, play))
            }
        };
        let params = physics.integration_parameters();
        let fps = reactor.fps();
        let total_steps = (reactor.track_s() / params.dt).ceil() as u32;
        let mut track = Track {
            fps,
            frames: Vec::with_capacity((reactor.track_s() * fps) as usize + 2),
        };
        track.frames.push(TrackFrame::record_ragdoll(
            &state, &ragdoll, ground, c, 0.0, 0.0,
        ));
        Foresight {
            state,
            pipeline: PhysicsPipeline::new(),
            params,
            gravity: physics.gravity,
            ground,
            ragdoll,
            striker,
            track,
            steps: 0,
            total_steps,
            live_steps_left: reactor.decision_steps(),
        }
    }

    /// True once the track covers the whole search span.
    pub fn is_done(&self) -> bool {
        self.steps >= self.total_steps
    }

    /// Live physics steps left before the decision (0: it is due).
    pub fn live_steps_left(&self) -> u32 {
        self.live_steps_left
    }

    /// One live step's share of the look-ahead: the private steps left, spread evenly over
    /// the live steps left before the decision (all of them at the last).
    pub fn advance_paced(&mut self, reactor: &Reactor) {
        let left = self.total_steps.saturating_sub(self.steps);
        self.advance(reactor, left.div_ceil(self.live_steps_left.max(1)));
        self.live_steps_left = self.live_steps_left.saturating_sub(1);
    }

    /// Runs at most `steps` more private steps.
    pub fn advance(&mut self, reactor: &Reactor, steps: u32) {
        let c: &Character = &reactor.library.character;
        let fps = self.track.fps;
        let dt = self.params.dt;
        for _ in 0..steps {
            if self.is_done() {
                return;
            }
            let since = self.steps as f32 * dt;
            let extra = reactor.config.foresight_physics.impact_substeps_at(since);
            if extra
                != reactor
                    .config
                    .foresight_physics
                    .impact_substeps_at(since - dt)
            {
                self.ragdoll.set_extra_substeps(&mut self.state, extra);
            }
            if let Some(margin) = reactor.config.foresight_physics.limit_margin {
                self.ragdoll.update_limits(&mut self.state, c, dt, margin);
            }
            if let Some((ragdoll, play)) = &self.striker {
                let mut p = *play;
                p.frame += (self.steps + 1) as f32 * dt * fps;
                let transforms = forward_kinematics(c, &p.pose(reactor));
                ragdoll.set_kinematic_targets(&mut self.state, &transforms);
            }
            step_state(
                &mut self.pipeline,
                &self.params,
                &RagdollHooks {
                    max_ball_press: reactor.config.max_ball_press,
                },
                self.gravity,
                &mut self.state,
            );
            self.steps += 1;
            let since = self.steps as f32 * dt;

            let next = self.track.frames.len() as f32 / fps;
            if since + 0.5 * dt >= next {
                self.track.frames.push(TrackFrame::record_ragdoll(
                    &self.state,
                    &self.ragdoll,
                    self.ground,
                    c,
                    next,
                    0.0,
                ));
            }
        }
    }

    /// Runs to the end of the search span.
    pub fn finish(&mut self, reactor: &Reactor) {
        let left = self.total_steps.saturating_sub(self.steps);
        self.advance(reactor, left);
    }
}
