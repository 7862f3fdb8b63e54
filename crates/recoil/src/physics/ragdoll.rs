//! The physics world and the ragdoll in it (rapier3d, impulse joints).
//!
//! Each of the character's 14 bodies is a rapier rigid body whose frame is the body frame of
//! [`crate::motion::forward_kinematics`] (origin at the parent joint, world rotation), carrying
//! one collider with the character's shape and mass properties. Joints are spherical impulse
//! joints anchored at the child's origin, limits from the character, contacts between jointed
//! bodies off. Ragdoll bodies do not collide with each other at all (a common game choice: the
//! trunk capsules overlap); they collide with the ground, the ball and an opponent.

use crate::character::{BODY_COUNT, Body, Character, Shape};
use crate::motion::{BodyTransform, BodyVelocity, Pose, forward_kinematics};
use crate::physics::impact::{
    SETTING_ANGLE_RANGE, SETTING_COUNT_RANGE, SETTING_SECONDS_RANGE, ScenarioError, check_count,
    check_range,
};
use glam::{Quat, Vec3};
use rapier3d::prelude::*;
use std::ops::RangeInclusive;

/// Collision group of ragdoll bodies.
pub const GROUP_RAGDOLL: Group = Group::GROUP_1;
/// Collision group of the ground.
pub const GROUP_GROUND: Group = Group::GROUP_2;
/// Collision group of projectiles and opponents' fists.
pub const GROUP_STRIKER: Group = Group::GROUP_3;
/// What a ragdoll's bodies touch besides other ragdolls' (and, under
/// [`Ragdoll::isolate_self_contacts`], their own).
const RAGDOLL_TOUCHES: Group = GROUP_GROUND.union(GROUP_STRIKER);
/// The first of the [`BODY_COUNT`] collision groups that [`Ragdoll::isolate_self_contacts`]
/// gives one body each (`1 << (FIRST_BODY_GROUP_BIT + body index)`).
const FIRST_BODY_GROUP_BIT: usize = 3;
const _: () = assert!(FIRST_BODY_GROUP_BIT + BODY_COUNT <= 32);

/// Who a collider belongs to, as stored in its `user_data` (so contact pairs and casts can be
/// traced back to an actor's body or a thrown ball).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Owner {
    /// Body `body` of the ragdoll tagged `tag` (one tag per character in a world).
    Ragdoll { tag: u32, body: Body },
    /// Striker number `index` (a thrown ball in a runtime stage).
    Striker(u32),
    /// The ground, or anything else.
    Other,
}

const OWNER_RAGDOLL: u128 = 1 << 100;
const OWNER_STRIKER: u128 = 2 << 100;

impl Owner {
    /// The `user_data` value that encodes this owner.
    pub fn user_data(self) -> u128 {
        match self {
            Owner::Ragdoll { tag, body } => {
                OWNER_RAGDOLL | (tag as u128) << 8 | body.index() as u128
            }
            Owner::Striker(i) => OWNER_STRIKER | i as u128,
            Owner::Other => 0,
        }
    }

    /// The owner a `user_data` value encodes.
    pub fn from_user_data(data: u128) -> Owner {
        match data & (3 << 100) {
            OWNER_RAGDOLL => match Body::from_index((data & 0xff) as usize) {
                Some(body) => Owner::Ragdoll {
                    tag: (data >> 8) as u32,
                    body,
                },
                None => Owner::Other,
            },
            OWNER_STRIKER => Owner::Striker(data as u32),
            _ => Owner::Other,
        }
    }
}

/// The `user_data` bit of a ragdoll collider whose kinematic motion strikes (an opponent's
/// punch): it pushes simulated characters it touches.
const STRIKING: u128 = 1 << 99;

/// The pairs of one ragdoll's bodies that collide with each other while simulated: a forearm
/// with the trunk, the head, the legs and the other arm; a shin or foot with the other leg's.
/// (Joined bodies never collide; the trunk capsules overlap by construction, and the upper
/// arms rest against the chest in most stances, so those pairs stay apart by the joints and
/// limits alone.)
pub fn self_collides(a: Body, b: Body) -> bool {
    use Body::*;
    let forearm = |x: Body| matches!(x, ForearmL | ForearmR);
    let lower_leg = |x: Body| matches!(x, ShinL | FootL | ShinR | FootR);
    let side = |x: Body| match x {
        ShinL | FootL | ThighL | UpperArmL | ForearmL => 1,
        ShinR | FootR | ThighR | UpperArmR | ForearmR => 2,
        _ => 0,
    };
    let pair = |x: Body, y: Body| {
        forearm(x)
            && match y {
                Pelvis | Stomach | Chest | Head => true,
                ThighL | ThighR | ShinL | ShinR | FootL | FootR => true,
                UpperArmL | UpperArmR | ForearmL | ForearmR => side(x) != side(y),
            }
    };
    pair(a, b) || pair(b, a) || (lower_leg(a) && lower_leg(b) && side(a) != side(b))
}

/// Contact filter of every world with ragdolls: the bodies of one ragdoll touch each other
/// only as [`self_collides`] says, and only while both are simulated. Bodies of different ragdolls
/// touch; a kinematic character's bodies only *push* a simulated one when they strike
/// ([`Ragdoll::set_striking`]) — otherwise the contact is reported (the runtime reads it as a
/// hit) but not solved, so a clip played kinematically through a fallen body cannot shove it
/// with infinite mass. Nor does it push a ball already pressed into the floor deeper than
/// `max_ball_press`: with infinite mass it pressed a resting ball into the floor, under a lying
/// character's arm or against a lying leg, and when the character turned dynamic the solver
/// flung what was wedged against it at 25–35 m/s (crowd seeds 10 and 13). Balls are kicked as
/// before; one pressed in pops back out before it is pushed again.
pub struct RagdollHooks {
    /// A ball whose lowest point is this far under the floor (y = 0) or more is not pushed by
    /// a character playing motion, m (the runtime's
    /// [`crate::runtime::ReactorConfig::max_ball_press`]).
    pub max_ball_press: f32,
}

impl PhysicsHooks for RagdollHooks {
    fn filter_contact_pair(&self, context: &PairFilterContext) -> Option<SolverFlags> {
        let data = |h: ColliderHandle| context.colliders[h].user_data;
        let (d1, d2) = (data(context.collider1), data(context.collider2));
        let body = |h: Option<RigidBodyHandle>| h.and_then(|h| context.bodies.get(h));
        let (r1, r2) = (body(context.rigid_body1), body(context.rigid_body2));
        let (k1, k2) = (
            r1.is_some_and(|b| b.is_kinematic()),
            r2.is_some_and(|b| b.is_kinematic()),
        );
        let solved = Some(SolverFlags::COMPUTE_RIGID_IMPULSES);
        let (a, body_a, b, body_b) = match (Owner::from_user_data(d1), Owner::from_user_data(d2)) {
            (Owner::Ragdoll { tag: a, body: ba }, Owner::Ragdoll { tag: b, body: bb }) => {
                (a, ba, b, bb)
            }
            (Owner::Striker(_), Owner::Ragdoll { .. }) if k2 => {
                return self.ball_on_motion(&context.colliders[context.collider1]);
            }
            (Owner::Ragdoll { .. }, Owner::Striker(_)) if k1 => {
                return self.ball_on_motion(&context.colliders[context.collider2]);
            }
            _ => return solved,
        };
        if a == b {
            return (!k1 && !k2 && self_collides(body_a, body_b))
                .then_some(SolverFlags::COMPUTE_RIGID_IMPULSES);
        }
        let pushes = (k1 && d1 & STRIKING != 0) || (k2 && d2 & STRIKING != 0);
        if k1 != k2 && !pushes {
            return Some(SolverFlags::empty());
        }
        solved
    }
}

impl RagdollHooks {
    /// A ball touching a body of a character playing motion: solved unless pressed into the
    /// floor.
    fn ball_on_motion(&self, ball: &Collider) -> Option<SolverFlags> {
        let press = ball
            .shape()
            .as_ball()
            .map_or(0.0, |b| b.radius - ball.translation().y);
        Some(if press >= self.max_ball_press {
            SolverFlags::empty()
        } else {
            SolverFlags::COMPUTE_RIGID_IMPULSES
        })
    }
}

/// Physics settings. Defaults are named constants below.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PhysicsConfig {
    /// Physics steps per second (independent of clip rates).
    pub rate_hz: f32,
    /// Gravity, m/s² (world, Y up).
    pub gravity: Vec3,
    /// Coulomb friction of the ground (combined with a body's by the mean).
    pub ground_friction: f32,
    /// Restitution of the ground.
    pub ground_restitution: f32,
    /// Friction of the character's bodies.
    pub body_friction: f32,
    /// Restitution of the character's bodies.
    pub body_restitution: f32,
    /// Solver iterations per step (rapier's `num_solver_iterations`).
    pub solver_iterations: usize,
    /// Inner PGS iterations per solver iteration (rapier's `num_internal_pgs_iterations`).
    pub internal_pgs_iterations: usize,
    /// Warm-start joint impulses from the previous step (rapier's `warmstart_joints`).
    pub warmstart_joints: bool,
    /// Extra solver substeps for a character's bodies (and whatever touches them) just after a
    /// hit (rapier's per-body `additional_solver_iterations`): a heavy ball against a light
    /// limb is a large mass ratio, and smaller substeps let the joints carry the blow instead
    /// of flinging the limb.
    pub impact_substeps: usize,
    /// How long after a contact the [`PhysicsConfig::impact_substeps`] last, s.
    pub impact_substeps_s: f32,
    /// A joint's angular limit is handed to the solver only while the joint is within this
    /// of it (radians; plus twice what its relative angular velocity turns it in one step):
    /// a limit away from its bound is a row that can only push nothing, and a third of the
    /// joint rows (see [`Ragdoll::update_limits`]; the runtime's worlds call it each step, a
    /// bare [`World`] solves every limit). None (the default): every limit, every step, so
    /// that every joint of a ragdoll emits the same rows and the joints fill the SIMD lanes
    /// (see [`PhysicsConfig::min_wide_joint_color`]); [`DEFAULT_LIMIT_MARGIN`] pays on the
    /// scalar rows.
    pub limit_margin: Option<f32>,
    /// The smallest color of joints (joints sharing no body) that rapier solves four at a time
    /// on its SIMD rows, rather than one joint at a time (rapier's
    /// `IntegrationParameters::min_wide_joint_color`, a setting of the vendored copy; upstream
    /// fixes it at 64, which only a world of dozens of simulated ragdolls reaches; any value
    /// is valid: 0 and 1 put every color there, `usize::MAX` none).
    pub min_wide_joint_color: usize,
}

/// Default physics rate, Hz: each step is [`DEFAULT_SOLVER_ITERATIONS`] substeps, so the solver
/// runs at 480 Hz, as it did at the former 240 Hz × 2 substeps × 4 inner iterations, with half
/// the collision detection and the runtime's per-step work. Side by side with that (this 2-core
/// machine): `recoil stress --impacts 300` 11.9 → 8.8 ms per simulated second, widest joint gap
/// 1.25 → 1.63 cm, 0 NaN / explosions / sunk both; `recoil crowd` (100 actors, 10 s, seed 7)
/// real-time factor 0.91 / 0.88 → 1.23 / 1.24; `recoil bench` regret p95 5.0 → 3.1 %. The cost:
/// `recoil quality`'s direction agreement fell 86 → 83 % over 300 strong hits (seeds 0, 1, 2;
/// mostly side hits that barely move the body either way). 240 Hz × 2 × 4 remains a setting
/// (`rate_hz`, `solver_iterations`, `internal_pgs_iterations`) for offline work.
pub const DEFAULT_RATE_HZ: f32 = 120.0;
/// Default ground friction (rubber soles on a floor).
pub const DEFAULT_GROUND_FRICTION: f32 = 0.9;
/// Default ground restitution (bodies do not bounce off floors).
pub const DEFAULT_GROUND_RESTITUTION: f32 = 0.0;
/// Default body friction.
pub const DEFAULT_BODY_FRICTION: f32 = 0.8;
/// Default body restitution.
pub const DEFAULT_BODY_RESTITUTION: f32 = 0.1;
/// Default solver iterations (substeps per step). Measured at 120 Hz on 300 random impacts
/// (`recoil stress`: worst joint separation, cost per simulated second; 240 Hz × 2 × 4 for
/// reference 1.25 cm, 12.5 ms): 4 × 3 inner 1.6 cm, 7.9 ms (chosen); 4 × 2 1.5 cm, 7.6 ms but
/// `recoil quality` regret p95 13 % on both 160-hit sets (4 × 3: 8 and 10 %); 4 × 1 24
/// explosions; 3 × 2 3.1 cm and one explosion; 3 × 3 2.8 cm, 7.3 ms; 2 × 4 3.2 cm and one
/// explosion; 60 Hz × 4 × 4 sank 10 bodies into the floor.
pub const DEFAULT_SOLVER_ITERATIONS: usize = 4;
/// Default [`PhysicsConfig::impact_substeps`]. Found in the crowd (100 actors, seed 7): a
/// 13 kg ball squeezed between a recovering walker's foot and the floor flung the foot at
/// 37 m/s the step the walker went limp; with +1 substep it moved at 8 m/s, with +2 at 5 m/s.
/// `recoil quality --scenarios 160 --seed 1` side by side: +2 raised self-penetration p95
/// 3.0 → 4.4 cm, +1 kept it (2.9 cm); one extra costs ≈ 9 % of a whole response (all at
/// 240 Hz × 2 substeps). At 120 Hz × 4 substeps, +2 (the same 720 Hz after a hit) let the
/// same crowd explode once and widened `recoil stress`'s worst joint gap 1.5 → 2.2 cm; +1 did
/// neither.
pub const DEFAULT_IMPACT_SUBSTEPS: usize = 1;
/// Default [`PhysicsConfig::impact_substeps_s`], s: a ball's contact lasts a few steps.
pub const DEFAULT_IMPACT_SUBSTEPS_S: f32 = 0.1;
/// A [`PhysicsConfig::limit_margin`] for worlds on the scalar joint rows, radians (34°).
/// Measured there side by side with every limit solved: the same bits in every run compared
/// (`recoil crowd`, 100 actors, 10 s, seeds 7 and 10; `recoil quality`'s 64 responses;
/// `recoil stress --impacts 300`) and ≈ 10 % less physics (stress: 11.4 → 10.3 ms per
/// simulated second); at 0.35 rad a crowd run parted from it after 8.5 s (a joint reached a
/// bound it had not been given). On the SIMD rows it splits a ragdoll's joints by the limits
/// in play and leaves lanes empty (see [`DEFAULT_MIN_WIDE_JOINT_COLOR`]).
pub const DEFAULT_LIMIT_MARGIN: f32 = 0.6;
/// Default [`PhysicsConfig::min_wide_joint_color`]: every color of two joints or more goes
/// on the SIMD rows, so a world of one ragdoll (13 joints in four or five colors) solves most
/// of its joints four at a time. Measured with every limit in play (the default
/// [`PhysicsConfig::limit_margin`]) against 64 and the limit margin (the bits before):
/// callgrind, `recoil crowd` 100 actors, 2 s, seed 7, one thread, 13.14 → 11.46 G
/// instructions (the look-ahead worlds −15 %; 4 joints: −8 %, 1: −10 %); 12 seeds × 10 s on
/// two threads, alternating, real-time factor mean 1.48 → 1.66, look-aheads 6.1 → 5.0 ms per
/// actor·s; the same counts within their spread (pops 1897 → 1860, float frames 31 → 27,
/// headstand frames 5 → 19, 0 explosions); `recoil quality --scenarios 160`, seeds 0 / 1 / 2:
/// regret p95 7.3 / 7.8 / 7.4 → 6.3 / 7.8 / 9.0 %, direction 86 / 80 / 82 → 86 / 81 / 82 %,
/// self-penetration p95 3.6 / 2.9 / 4.0 → 3.3 / 2.8 / 4.0 cm; `recoil stress --impacts 300`
/// the same stability (widest joint gap 1.63 cm, lowest point −3.9 cm). With the limit margin
/// kept, colors of 4 joints cost 9 % more than the scalar rows.
pub const DEFAULT_MIN_WIDE_JOINT_COLOR: usize = 2;
/// Default inner PGS iterations (see [`DEFAULT_SOLVER_ITERATIONS`]).
pub const DEFAULT_INTERNAL_PGS_ITERATIONS: usize = 3;

impl Default for PhysicsConfig {
    fn default() -> Self {
        PhysicsConfig {
            rate_hz: DEFAULT_RATE_HZ,
            gravity: Vec3::new(0.0, -9.81, 0.0),
            ground_friction: DEFAULT_GROUND_FRICTION,
            ground_restitution: DEFAULT_GROUND_RESTITUTION,
            body_friction: DEFAULT_BODY_FRICTION,
            body_restitution: DEFAULT_BODY_RESTITUTION,
            solver_iterations: DEFAULT_SOLVER_ITERATIONS,
            internal_pgs_iterations: DEFAULT_INTERNAL_PGS_ITERATIONS,
            warmstart_joints: false,
            impact_substeps: DEFAULT_IMPACT_SUBSTEPS,
            impact_substeps_s: DEFAULT_IMPACT_SUBSTEPS_S,
            limit_margin: None,
            min_wide_joint_color: DEFAULT_MIN_WIDE_JOINT_COLOR,
        }
    }
}

/// Everything rapier simulates, cloneable as a snapshot (rapier's sets are `Clone`). The
/// pipeline itself is scratch space and lives in the [`World`], outside the snapshot.
#[derive(Clone)]
pub struct WorldState {
    pub bodies: RigidBodySet,
    pub colliders: ColliderSet,
    pub impulse_joints: ImpulseJointSet,
    pub multibody_joints: MultibodyJointSet,
    pub soft_bodies: SoftBodySet,
    pub islands: IslandManager,
    pub broad_phase: BroadPhaseBvh,
    pub narrow_phase: NarrowPhase,
    pub ccd_solver: CCDSolver,
    /// Seconds simulated so far.
    pub time: f32,
}

/// The ragdoll's handles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ragdoll {
    pub bodies: [RigidBodyHandle; BODY_COUNT],
    pub colliders: [ColliderHandle; BODY_COUNT],
    /// Joint into each body (`None` for the pelvis).
    pub joints: [Option<ImpulseJointHandle>; BODY_COUNT],
}

/// A world with the ground and one ragdoll.
pub struct World {
    pub state: WorldState,
    pub ragdoll: Ragdoll,
    pub ground: ColliderHandle,
    pub config: PhysicsConfig,
    params: IntegrationParameters,
    pipeline: PhysicsPipeline,
}

fn pose3(position: Vec3, rotation: Quat) -> rapier3d::math::Pose {
    rapier3d::math::Pose::from_parts(position, rotation)
}

/// The collider of a character shape in its body's frame.
pub(crate) fn shape_collider(shape: &Shape) -> ColliderBuilder {
    match *shape {
        Shape::Capsule { a, b, radius } => ColliderBuilder::capsule_from_endpoints(a, b, radius),
        Shape::Cuboid {
            center,
            half_extents,
        } => ColliderBuilder::cuboid(half_extents.x, half_extents.y, half_extents.z)
            .translation(center),
        Shape::Sphere { center, radius } => ColliderBuilder::ball(radius).translation(center),
    }
}

impl World {
    /// A world with a ground plane (y = 0) and `character` as a kinematic ragdoll in `pose`.
    pub fn new(character: &Character, pose: &Pose, config: PhysicsConfig) -> World {
        let mut state = empty_state();
        let ground = insert_ground(&mut state, &config);
        let ragdoll = insert_ragdoll(&mut state, character, pose, &config, 0);
        let params = config.integration_parameters();
        World {
            state,
            ragdoll,
            ground,
            config,
            params,
            pipeline: PhysicsPipeline::new(),
        }
    }

    /// Seconds per physics step.
    pub fn dt(&self) -> f32 {
        self.params.dt
    }

    /// Advances the world one step.
    pub fn step(&mut self) {
        // One character and no balls.
        let hooks = RagdollHooks {
            max_ball_press: f32::INFINITY,
        };
        step_state(
            &mut self.pipeline,
            &self.params,
            &hooks,
            self.config.gravity,
            &mut self.state,
        );
    }

    /// Moves the kinematic ragdoll so that it reaches `pose` at the end of the next step.
    pub fn set_kinematic_target(&mut self, character: &Character, pose: &Pose) {
        let transforms = forward_kinematics(character, pose);
        self.ragdoll
            .set_kinematic_targets(&mut self.state, &transforms);
    }

    /// Places the ragdoll in `pose` with body `velocities` and makes every body dynamic.
    pub fn make_dynamic(
        &mut self,
        character: &Character,
        pose: &Pose,
        velocities: &[BodyVelocity; BODY_COUNT],
    ) {
        let transforms = forward_kinematics(character, pose);
        self.ragdoll
            .make_dynamic(&mut self.state, &transforms, velocities);
    }

    /// Makes `body` kinematic again (e.g. to pin the root while the rest simulates); move it
    /// with [`World::set_kinematic_target`].
    pub fn pin(&mut self, body: Body) {
        let h = self.ragdoll.bodies[body.index()];
        self.state.bodies[h].set_body_type(RigidBodyType::KinematicPositionBased, true);
    }

    /// True once the ragdoll simulates (after [`World::make_dynamic`]).
    pub fn is_dynamic(&self) -> bool {
        self.ragdoll.is_dynamic(&self.state)
    }

    /// Every body's frame in the world now.
    pub fn body_transforms(&self) -> [BodyTransform; BODY_COUNT] {
        self.ragdoll.transforms(&self.state)
    }

    /// Every body's velocity now (linear at the centre of mass).
    pub fn body_velocities(&self) -> [BodyVelocity; BODY_COUNT] {
        self.ragdoll.velocities(&self.state)
    }

    /// The ragdoll's pose now: root at the pelvis' origin, local rotations from body rotations.
    pub fn pose(&self) -> Pose {
        pose_from_transforms(&self.body_transforms())
    }

    /// A copy of the simulated state to rewind to ([`World::restore`]).
    pub fn snapshot(&self) -> WorldState {
        self.state.clone()
    }

    /// Rewinds to a snapshot taken from this world (with a fresh pipeline: see
    /// [`crate::runtime::Stage::restore`]).
    pub fn restore(&mut self, snapshot: &WorldState) {
        self.state = snapshot.clone();
        self.pipeline = PhysicsPipeline::new();
    }
}

/// Valid [`PhysicsConfig::rate_hz`], Hz.
pub const RATE_RANGE_HZ: RangeInclusive<f32> = 10.0..=2000.0;
/// Valid components of [`PhysicsConfig::gravity`], m/s².
pub const GRAVITY_RANGE: RangeInclusive<f32> = -100.0..=100.0;
/// Valid friction coefficients.
pub const FRICTION_RANGE: RangeInclusive<f32> = 0.0..=10.0;
/// Valid restitution coefficients.
pub const RESTITUTION_RANGE: RangeInclusive<f32> = 0.0..=1.0;

impl PhysicsConfig {
    /// Every field finite and inside its range ([`RATE_RANGE_HZ`], [`GRAVITY_RANGE`],
    /// [`FRICTION_RANGE`], [`RESTITUTION_RANGE`], at least one solver iteration of each kind).
    pub fn validate(&self) -> Result<(), ScenarioError> {
        check_range("rate_hz", self.rate_hz, &RATE_RANGE_HZ)?;
        for g in self.gravity.to_array() {
            check_range("gravity", g, &GRAVITY_RANGE)?;
        }
        check_range("ground_friction", self.ground_friction, &FRICTION_RANGE)?;
        check_range("body_friction", self.body_friction, &FRICTION_RANGE)?;
        check_range(
            "ground_restitution",
            self.ground_restitution,
            &RESTITUTION_RANGE,
        )?;
        check_range(
            "body_restitution",
            self.body_restitution,
            &RESTITUTION_RANGE,
        )?;
        let iterations = 1.0..=*SETTING_COUNT_RANGE.end();
        check_count("solver_iterations", self.solver_iterations, &iterations)?;
        check_count(
            "internal_pgs_iterations",
            self.internal_pgs_iterations,
            &iterations,
        )?;
        check_count(
            "impact_substeps",
            self.impact_substeps,
            &SETTING_COUNT_RANGE,
        )?;
        check_range(
            "impact_substeps_s",
            self.impact_substeps_s,
            &SETTING_SECONDS_RANGE,
        )?;
        if let Some(m) = self.limit_margin {
            check_range("limit_margin", m, &SETTING_ANGLE_RANGE)?;
        }
        Ok(())
    }

    /// The extra solver substeps of a character `since_contact` s after a hit.
    pub fn impact_substeps_at(&self, since_contact: f32) -> usize {
        if since_contact <= self.impact_substeps_s {
            self.impact_substeps
        } else {
            0
        }
    }

    /// Rapier's integration parameters for these settings.
    pub fn integration_parameters(&self) -> IntegrationParameters {
        IntegrationParameters {
            dt: 1.0 / self.rate_hz,
            num_solver_iterations: self.solver_iterations,
            num_internal_pgs_iterations: self.internal_pgs_iterations,
            warmstart_joints: self.warmstart_joints,
            min_wide_joint_color: self.min_wide_joint_color,
            ..IntegrationParameters::default()
        }
    }
}

/// An empty world state (no bodies, time 0).
pub fn empty_state() -> WorldState {
    WorldState {
        bodies: RigidBodySet::new(),
        colliders: ColliderSet::new(),
        impulse_joints: ImpulseJointSet::new(),
        multibody_joints: MultibodyJointSet::new(),
        soft_bodies: SoftBodySet::new(),
        islands: IslandManager::new(),
        broad_phase: BroadPhaseBvh::new(),
        narrow_phase: NarrowPhase::new(),
        ccd_solver: CCDSolver::new(),
        time: 0.0,
    }
}

/// Inserts the ground (the half-space y ≤ 0) into `state`.
pub fn insert_ground(state: &mut WorldState, config: &PhysicsConfig) -> ColliderHandle {
    state.colliders.insert(
        ColliderBuilder::halfspace(rapier3d::na::Unit::new_unchecked(Vector::Y))
            .friction(config.ground_friction)
            .restitution(config.ground_restitution)
            .collision_groups(InteractionGroups::new(
                GROUP_GROUND,
                GROUP_RAGDOLL | GROUP_STRIKER,
                InteractionTestMode::And,
            )),
    )
}

/// Advances `state` one step of `params.dt` with the ragdoll contact filter `hooks`.
pub fn step_state(
    pipeline: &mut PhysicsPipeline,
    params: &IntegrationParameters,
    hooks: &RagdollHooks,
    gravity: Vec3,
    s: &mut WorldState,
) {
    pipeline.step(
        gravity,
        params,
        &mut s.islands,
        &mut s.broad_phase,
        &mut s.narrow_phase,
        &mut s.bodies,
        &mut s.colliders,
        &mut s.impulse_joints,
        &mut s.multibody_joints,
        &mut s.soft_bodies,
        &mut s.ccd_solver,
        hooks,
        &(),
    );
    s.time += params.dt;
}

impl Ragdoll {
    /// Every body's frame in `state` now.
    pub fn transforms(&self, state: &WorldState) -> [BodyTransform; BODY_COUNT] {
        std::array::from_fn(|i| {
            let p = state.bodies[self.bodies[i]].position();
            BodyTransform {
                position: p.translation,
                rotation: p.rotation,
            }
        })
    }

    /// Every body's velocity in `state` now (linear at the centre of mass).
    pub fn velocities(&self, state: &WorldState) -> [BodyVelocity; BODY_COUNT] {
        std::array::from_fn(|i| {
            let b = &state.bodies[self.bodies[i]];
            BodyVelocity {
                linear: b.linvel(),
                angular: b.angvel(),
            }
        })
    }

    /// True while the ragdoll simulates (its bodies are dynamic).
    pub fn is_dynamic(&self, state: &WorldState) -> bool {
        state.bodies[self.bodies[0]].is_dynamic()
    }

    /// Enables (simulated) or disables (kinematic) the ragdoll's joints.
    fn enable_joints(&self, state: &mut WorldState, on: bool) {
        for h in self.joints.iter().flatten() {
            if let Some(j) = state.impulse_joints.get_mut(*h, true) {
                j.data.set_enabled(on);
            }
        }
    }

    /// Places every body at `transforms` with `velocities` and makes it dynamic.
    pub fn make_dynamic(
        &self,
        state: &mut WorldState,
        transforms: &[BodyTransform; BODY_COUNT],
        velocities: &[BodyVelocity; BODY_COUNT],
    ) {
        self.enable_joints(state, true);
        for ((h, t), v) in self.bodies.iter().zip(transforms).zip(velocities) {
            let body = &mut state.bodies[*h];
            body.set_body_type(RigidBodyType::Dynamic, true);
            body.set_position(pose3(t.position, t.rotation), true);
            body.set_linvel(v.linear, true);
            body.set_angvel(v.angular, true);
        }
    }

    /// Hands each joint's angular limits to the solver only where the joint may reach them
    /// within the next step of `dt` s: within `margin` (radians) of a bound, plus twice what the
    /// joint's relative angular velocity turns it in a step (see
    /// [`PhysicsConfig::limit_margin`]). The angle is rapier's: 2·atan2 of the relative
    /// rotation's component along the axis over its real part. Joints change only where a
    /// limit comes or goes.
    pub fn update_limits(
        &self,
        state: &mut WorldState,
        character: &Character,
        dt: f32,
        margin: f32,
    ) {
        const AXES: [(JointAxis, JointAxesMask); 3] = [
            (JointAxis::AngX, JointAxesMask::ANG_X),
            (JointAxis::AngY, JointAxesMask::ANG_Y),
            (JointAxis::AngZ, JointAxesMask::ANG_Z),
        ];
        for b in Body::ALL.iter().skip(1) {
            let i = b.index();
            let (Some(handle), Some(p)) = (self.joints[i], b.parent()) else {
                continue;
            };
            let (parent, child) = (
                &state.bodies[self.bodies[p.index()]],
                &state.bodies[self.bodies[i]],
            );
            let to_parent = parent.rotation().inverse();
            let mut q = to_parent * child.rotation();
            if q.w < 0.0 {
                q = -q;
            }
            let turn = (to_parent * (child.angvel() - parent.angvel())).length() * dt;
            let m = margin + 2.0 * turn;
            let lim = character.limits[i];
            let Some(joint) = state.impulse_joints.get(handle) else {
                continue;
            };
            let has = joint.data.limit_axes;
            let mut want = has;
            for (k, (_, mask)) in AXES.iter().enumerate() {
                let a = 2.0 * q.xyz()[k].atan2(q.w);
                let near = a - m <= lim.min[k] || a + m >= lim.max[k];
                want.set(*mask, near);
            }
            if want == has {
                continue;
            }
            let Some(joint) = state.impulse_joints.get_mut(handle, false) else {
                continue;
            };
            for (k, (axis, mask)) in AXES.iter().enumerate() {
                if want.contains(*mask) {
                    joint.data.set_limits(*axis, [lim.min[k], lim.max[k]]);
                } else {
                    joint.data.limit_axes.remove(*mask);
                }
            }
        }
    }

    /// Gives every body `extra` solver substeps (see [`PhysicsConfig::impact_substeps`]).
    pub fn set_extra_substeps(&self, state: &mut WorldState, extra: usize) {
        for h in &self.bodies {
            state.bodies[*h].set_additional_solver_iterations(extra);
        }
    }

    /// Makes every body kinematic (position-based) and puts it at `transforms` at rest: a
    /// teleport, so the jump from where the simulation left a body to where the motion wants
    /// it is not one step's huge velocity pushing whatever it touches.
    pub fn make_kinematic(&self, state: &mut WorldState, transforms: &[BodyTransform; BODY_COUNT]) {
        self.enable_joints(state, false);
        self.set_extra_substeps(state, 0);
        for (h, t) in self.bodies.iter().zip(transforms) {
            let body = &mut state.bodies[*h];
            body.set_body_type(RigidBodyType::KinematicPositionBased, true);
            body.set_position(pose3(t.position, t.rotation), true);
            body.set_linvel(Vec3::ZERO, true);
            body.set_angvel(Vec3::ZERO, true);
        }
    }

    /// Moves the kinematic bodies so that they reach `transforms` at the end of the next step.
    /// Each target rotation is taken in the sign nearer the body's rotation now: a quaternion
    /// and its negation are the same rotation, but rapier reads the step's turn from their
    /// quotient, and the far sign is a whole extra turn — a still body whose surface moves at
    /// 25 m/s in the solver (2π per step over 4 substeps: 94 rad/s). Crowd seed 11: the trunks
    /// of lying characters playing the end of a fall shot the balls resting against them out
    /// at 16–65 m/s, and one 12.6 kg ball at 65 m/s turned a walker head over heels.
    pub fn set_kinematic_targets(
        &self,
        state: &mut WorldState,
        transforms: &[BodyTransform; BODY_COUNT],
    ) {
        for (h, t) in self.bodies.iter().zip(transforms) {
            let body = &mut state.bodies[*h];
            let rotation = if body.rotation().dot(t.rotation) < 0.0 {
                -t.rotation
            } else {
                t.rotation
            };
            body.set_next_kinematic_position(pose3(t.position, rotation));
        }
    }

    /// For a world holding no other ragdoll (a look-ahead's): collision groups under which
    /// its bodies touch each other only as [`self_collides`] says, and the ground and strikers
    /// as before. Rapier then drops every other pair of its bodies on two mask tests instead
    /// of a walk over their joints and a call of the contact filter; the filter drops the
    /// same pairs (a simulated ragdoll's), so the contacts and the bits are the same.
    pub fn isolate_self_contacts(&self, state: &mut WorldState) {
        let bit = |b: Body| Group::from_bits_retain(1 << (FIRST_BODY_GROUP_BIT + b.index()));
        for a in Body::ALL {
            let touches = Body::ALL
                .into_iter()
                .filter(|&b| self_collides(a, b))
                .fold(RAGDOLL_TOUCHES, |g, b| g | bit(b));
            state.colliders[self.colliders[a.index()]].set_collision_groups(
                InteractionGroups::new(GROUP_RAGDOLL | bit(a), touches, InteractionTestMode::And),
            );
        }
    }

    /// Marks the ragdoll's colliders as striking (or not): see [`RagdollHooks`]. Striking
    /// colliders also touch other kinematic characters (two characters both playing motion
    /// pass through each other otherwise: the pairs are not even computed).
    pub fn set_striking(&self, state: &mut WorldState, on: bool) {
        for h in &self.colliders {
            let c = &mut state.colliders[*h];
            c.user_data = if on {
                c.user_data | STRIKING
            } else {
                c.user_data & !STRIKING
            };
            c.set_active_collision_types(if on {
                ActiveCollisionTypes::default() | ActiveCollisionTypes::KINEMATIC_KINEMATIC
            } else {
                ActiveCollisionTypes::default()
            });
        }
    }

    /// Removes the ragdoll's bodies, colliders and joints from `state`.
    pub fn remove(&self, state: &mut WorldState) {
        for h in &self.bodies {
            remove_body(state, *h);
        }
    }
}

/// Removes a rigid body with its colliders and joints from `state`.
pub fn remove_body(state: &mut WorldState, body: RigidBodyHandle) {
    state.bodies.remove(
        body,
        &mut state.islands,
        &mut state.colliders,
        &mut state.impulse_joints,
        &mut state.multibody_joints,
        &mut state.soft_bodies,
        true,
    );
}

/// Inserts `character` into `state` as a kinematic ragdoll in `pose`, its colliders tagged
/// `tag` ([`Owner::Ragdoll`]): more than one may share a world, each touching the others but
/// not itself ([`RagdollHooks`]).
pub fn insert_ragdoll(
    state: &mut WorldState,
    character: &Character,
    pose: &Pose,
    config: &PhysicsConfig,
    tag: u32,
) -> Ragdoll {
    let transforms = forward_kinematics(character, pose);
    let groups = InteractionGroups::new(
        GROUP_RAGDOLL,
        RAGDOLL_TOUCHES | GROUP_RAGDOLL,
        InteractionTestMode::And,
    );
    let mut bodies = [RigidBodyHandle::invalid(); BODY_COUNT];
    let mut colliders = [ColliderHandle::invalid(); BODY_COUNT];
    let mut joints = [None; BODY_COUNT];
    for b in Body::ALL {
        let i = b.index();
        let t = transforms[i];
        let body = RigidBodyBuilder::kinematic_position_based()
            .pose(pose3(t.position, t.rotation))
            .can_sleep(false);
        bodies[i] = state.bodies.insert(body);
        let m = character.mass_properties[i];
        let collider = shape_collider(&character.shapes[i])
            .mass_properties(MassProperties::with_inertia_matrix(
                m.center_of_mass,
                m.mass,
                m.inertia,
            ))
            .friction(config.body_friction)
            .restitution(config.body_restitution)
            .collision_groups(groups)
            .active_hooks(ActiveHooks::FILTER_CONTACT_PAIRS)
            .user_data(Owner::Ragdoll { tag, body: b }.user_data());
        colliders[i] = state
            .colliders
            .insert_with_parent(collider, bodies[i], &mut state.bodies);
        if let Some(p) = b.parent() {
            let lim = character.limits[i];
            let joint = SphericalJointBuilder::new()
                .local_anchor1(character.joint_offsets[i])
                .local_anchor2(Vec3::ZERO)
                .contacts_enabled(false)
                .limits(JointAxis::AngX, [lim.min.x, lim.max.x])
                .limits(JointAxis::AngY, [lim.min.y, lim.max.y])
                .limits(JointAxis::AngZ, [lim.min.z, lim.max.z]);
            let handle = state
                .impulse_joints
                .insert(bodies[p.index()], bodies[i], joint, true);
            // A kinematic ragdoll's joints hold nothing (the motion places every body); solved
            // anyway they cost as much as a simulated character's.
            if let Some(j) = state.impulse_joints.get_mut(handle, false) {
                j.data.set_enabled(false);
            }
            joints[i] = Some(handle);
        }
    }
    Ragdoll {
        bodies,
        colliders,
        joints,
    }
}

/// The pose whose forward kinematics gives these body rotations (root position from the
/// pelvis; segment lengths are the character's, so only rotations are read off the others).
pub fn pose_from_transforms(t: &[BodyTransform; BODY_COUNT]) -> Pose {
    Pose {
        root_position: t[0].position,
        rotations: std::array::from_fn(|i| match Body::ALL[i].parent() {
            None => t[i].rotation,
            Some(p) => (t[p.index()].rotation.inverse() * t[i].rotation).normalize(),
        }),
    }
}
