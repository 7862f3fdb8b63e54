//! Impacts: a thrown ball aimed (ballistically, gravity on) at a body of the character, and the
//! one-step look-ahead that makes the ragdoll dynamic just before contact.

use crate::character::Body;
use crate::motion::HeadingFrame;
use crate::physics::ragdoll::{GROUP_GROUND, GROUP_RAGDOLL, GROUP_STRIKER, Owner, WorldState};
use glam::Vec3;
use rapier3d::parry::query::ShapeCastOptions;
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};
use std::ops::RangeInclusive;

/// A scenario value outside what the simulation accepts.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    #[error("{field} = {value} is not a finite number")]
    NotFinite { field: &'static str, value: f32 },
    #[error("{field} = {value} is out of range ({min} to {max})")]
    OutOfRange {
        field: &'static str,
        value: f32,
        min: f32,
        max: f32,
    },
    #[error("unknown target body '{name}' (valid: {valid})")]
    UnknownBody { name: String, valid: String },
    #[error(
        "unknown ball parameter '{0}' (valid: mass, radius, speed, azimuth, height, distance, target)"
    )]
    UnknownParameter(String),
    #[error("ball parameter '{0}' needs a value (key=value)")]
    MissingValue(String),
    #[error("ball parameter {key} = '{value}' is not a number")]
    BadNumber { key: String, value: String },
}

/// Valid ball mass, kg.
pub const BALL_MASS_RANGE: RangeInclusive<f32> = 0.01..=200.0;
/// Valid ball radius, m.
pub const BALL_RADIUS_RANGE: RangeInclusive<f32> = 0.02..=1.0;
/// Valid launch speed, m/s.
pub const BALL_SPEED_RANGE: RangeInclusive<f32> = 0.5..=200.0;
/// Valid launch height above the ground, m.
pub const BALL_HEIGHT_RANGE: RangeInclusive<f32> = 0.0..=5.0;
/// Valid launch distance from the character's heading origin, m.
pub const BALL_DISTANCE_RANGE: RangeInclusive<f32> = 0.5..=50.0;
/// Valid azimuth, degrees.
pub const BALL_AZIMUTH_RANGE: RangeInclusive<f32> = -360.0..=360.0;
/// Default launch distance, m.
pub const DEFAULT_BALL_DISTANCE: f32 = 4.0;
/// Restitution of the ball (a heavy medicine ball barely bounces).
pub const BALL_RESTITUTION: f32 = 0.2;
/// Friction of the ball.
pub const BALL_FRICTION: f32 = 0.5;
/// Longest flight the launch solver plans, s.
pub const MAX_FLIGHT_S: f32 = 3.0;
/// Fixed-point iterations of the launch solver.
const LAUNCH_ITERATIONS: usize = 12;

/// A thrown ball. The launch point is `launch_distance` from the character's heading origin at
/// `launch_azimuth` degrees around its heading (0: straight ahead, 90: its left), at
/// `launch_height` above the ground; the velocity, of magnitude `speed`, is chosen so the ball
/// reaches the target body's predicted centre of mass under gravity.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ball {
    /// kg.
    pub mass: f32,
    /// m.
    pub radius: f32,
    /// m/s at launch.
    pub speed: f32,
    /// Degrees around the character's heading.
    pub launch_azimuth: f32,
    /// m above the ground.
    pub launch_height: f32,
    /// m from the character's heading origin.
    pub launch_distance: f32,
    /// The body aimed at.
    pub target: Body,
}

/// Valid durations of a setting, s.
pub const SETTING_SECONDS_RANGE: RangeInclusive<f32> = 0.0..=60.0;
/// Valid iteration, substep and step counts of a setting (0 where a setting allows none).
pub const SETTING_COUNT_RANGE: RangeInclusive<f32> = 0.0..=1000.0;
/// Valid angles of a setting, radians (at most a half turn).
pub const SETTING_ANGLE_RANGE: RangeInclusive<f32> = 0.0..=std::f32::consts::PI;
/// Valid rates of turn of a setting, rad/s.
pub const SETTING_TURN_RATE_RANGE: RangeInclusive<f32> = 0.0..=1.0e4;
/// Valid lengths and heights of a setting, m.
pub const SETTING_LENGTH_RANGE: RangeInclusive<f32> = 0.0..=10.0;

/// `value` is finite and inside `range`, or the typed error naming `field` (the one range
/// check every input of the library goes through).
pub fn check_range(
    field: &'static str,
    value: f32,
    range: &RangeInclusive<f32>,
) -> Result<(), ScenarioError> {
    if !value.is_finite() {
        return Err(ScenarioError::NotFinite { field, value });
    }
    if !range.contains(&value) {
        return Err(ScenarioError::OutOfRange {
            field,
            value,
            min: *range.start(),
            max: *range.end(),
        });
    }
    Ok(())
}

/// [`check_range`] for a count.
pub fn check_count(
    field: &'static str,
    value: usize,
    range: &RangeInclusive<f32>,
) -> Result<(), ScenarioError> {
    check_range(field, value as f32, range)
}

impl Ball {
    /// Checks every field against its range.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        check_range("mass", self.mass, &BALL_MASS_RANGE)?;
        check_range("radius", self.radius, &BALL_RADIUS_RANGE)?;
        check_range("speed", self.speed, &BALL_SPEED_RANGE)?;
        check_range("azimuth", self.launch_azimuth, &BALL_AZIMUTH_RANGE)?;
        check_range("height", self.launch_height, &BALL_HEIGHT_RANGE)?;
        check_range("distance", self.launch_distance, &BALL_DISTANCE_RANGE)
    }

    /// Parses `mass=5,radius=0.11,speed=8,azimuth=30,height=1.3,target=chest[,distance=4]`;
    /// keys left out keep `defaults`' values.
    pub fn parse(text: &str, defaults: Ball) -> Result<Ball, ScenarioError> {
        let mut ball = defaults;
        for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (key, value) = item
                .split_once('=')
                .ok_or_else(|| ScenarioError::MissingValue(item.to_string()))?;
            let (key, value) = (key.trim(), value.trim());
            if key == "target" {
                ball.target = Body::from_name(value).ok_or_else(|| ScenarioError::UnknownBody {
                    name: value.to_string(),
                    valid: Body::ALL
                        .iter()
                        .map(|b| b.name())
                        .collect::<Vec<_>>()
                        .join(", "),
                })?;
                continue;
            }
            let field: &mut f32 = match key {
                "mass" => &mut ball.mass,
                "radius" => &mut ball.radius,
                "speed" => &mut ball.speed,
                "azimuth" => &mut ball.launch_azimuth,
                "height" => &mut ball.launch_height,
                "distance" => &mut ball.launch_distance,
                _ => return Err(ScenarioError::UnknownParameter(key.to_string())),
            };
            *field = value.parse().map_err(|_| ScenarioError::BadNumber {
                key: key.to_string(),
                value: value.to_string(),
            })?;
        }
        ball.validate()?;
        Ok(ball)
    }

    /// Launch position and velocity (world) for a character whose heading frame at launch is
    /// `heading` and whose target body's centre of mass will be at `target_at(t)` t seconds after
    /// launch (fixed-point iteration on the flight time; the launch speed is always `speed`).
    /// Returns the planned flight time too.
    pub fn launch(
        &self,
        heading: &HeadingFrame,
        gravity: Vec3,
        target_at: impl Fn(f32) -> Vec3,
    ) -> (Vec3, Vec3, f32) {
        let az = self.launch_azimuth.to_radians();
        let start = heading.to_world_point(Vec3::new(
            az.sin() * self.launch_distance,
            self.launch_height,
            az.cos() * self.launch_distance,
        ));
        let mut t = (target_at(0.0).distance(start) / self.speed).clamp(1e-3, MAX_FLIGHT_S);
        let mut v = Vec3::ZERO;
        for _ in 0..LAUNCH_ITERATIONS {
            let d = target_at(t) - start;
            v = (d - 0.5 * gravity * t * t) / t;
            // Keep the speed: the flight time that makes |v| equal it.
            t = ((d - 0.5 * gravity * t * t).length() / self.speed).clamp(1e-3, MAX_FLIGHT_S);
        }
        // Out of reach (too slow for gravity, or a flight longer than MAX_FLIGHT_S): the ball
        // still leaves at its speed, toward the best aim, and falls short.
        (start, v.normalize_or(Vec3::Y) * self.speed, t)
    }
}

impl Default for Ball {
    /// The demo's ball: 5 kg, 11 cm, 8 m/s from 30° left of ahead at 1.3 m, aimed at the chest.
    fn default() -> Ball {
        Ball {
            mass: 5.0,
            radius: 0.11,
            speed: 8.0,
            launch_azimuth: 30.0,
            launch_height: 1.3,
            launch_distance: DEFAULT_BALL_DISTANCE,
            target: Body::Chest,
        }
    }
}

/// The ball in a world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BallHandle {
    pub body: RigidBodyHandle,
    pub collider: ColliderHandle,
    pub radius: f32,
}

/// Adds a ball of `mass` (kg) and `radius` (m) to `s` at `position` with `velocity` (CCD on),
/// its collider owned by `owner`.
pub fn spawn_ball(
    s: &mut WorldState,
    mass: f32,
    radius: f32,
    position: Vec3,
    velocity: Vec3,
    owner: Owner,
) -> BallHandle {
    let body = s.bodies.insert(
        RigidBodyBuilder::dynamic()
            .translation(position)
            .linvel(velocity)
            .ccd_enabled(true)
            .can_sleep(false),
    );
    let inertia = 0.4 * mass * radius * radius;
    let collider = ColliderBuilder::ball(radius)
        .mass_properties(MassProperties::new(Vec3::ZERO, mass, Vec3::splat(inertia)))
        .user_data(owner.user_data())
        .restitution(BALL_RESTITUTION)
        .friction(BALL_FRICTION)
        .collision_groups(InteractionGroups::new(
            GROUP_STRIKER,
            GROUP_RAGDOLL | GROUP_GROUND,
            InteractionTestMode::And,
        ));
    let collider = s
        .colliders
        .insert_with_parent(collider, body, &mut s.bodies);
    BallHandle {
        body,
        collider,
        radius,
    }
}

/// A query pipeline that sees only ragdoll colliders (for strikers' look-ahead casts).
pub fn ragdoll_query(s: &WorldState) -> QueryPipeline<'_> {
    let filter = QueryFilter::new().groups(InteractionGroups::new(
        GROUP_STRIKER,
        GROUP_RAGDOLL,
        InteractionTestMode::And,
    ));
    s.broad_phase.as_query_pipeline(
        s.narrow_phase.query_dispatcher(),
        &s.bodies,
        &s.colliders,
        filter,
    )
}

/// The ragdoll collider a ball will touch within `horizon` seconds at its current velocity,
/// if any (a shape cast through `query`, a [`ragdoll_query`] of `s`).
pub fn ball_cast(
    query: &QueryPipeline,
    s: &WorldState,
    ball: &BallHandle,
    horizon: f32,
) -> Option<ColliderHandle> {
    let b = &s.bodies[ball.body];
    let options = ShapeCastOptions::with_max_time_of_impact(horizon);
    query
        .cast_shape(b.position(), b.linvel(), &Ball::shape(ball.radius), options)
        .map(|(collider, _)| collider)
}

impl Ball {
    fn shape(radius: f32) -> rapier3d::parry::shape::Ball {
        rapier3d::parry::shape::Ball::new(radius)
    }
}
