//! The simulation track: what the simulation did after contact, sampled at the clip rate so
//! simulated and captured frames compare one to one.

use crate::character::{BODY_COUNT, Body, Character};
use crate::motion::{BodyTransform, BodyVelocity, Clip, ClipError, Pose};
use crate::physics::ragdoll::{Ragdoll, World, WorldState};
use glam::Vec3;
use rapier3d::prelude::ColliderHandle;

/// One recorded frame (world frame, metres, m/s, rad/s).
#[derive(Clone, Debug, PartialEq)]
pub struct TrackFrame {
    /// Seconds since contact.
    pub time: f32,
    pub bodies: [BodyTransform; BODY_COUNT],
    pub velocities: [BodyVelocity; BODY_COUNT],
    /// Left and right foot touching the ground.
    pub foot_contacts: [bool; 2],
    pub center_of_mass: Vec3,
    pub center_of_mass_velocity: Vec3,
    /// Contact impulse between striker and character during the frame, N·s.
    pub contact_impulse: f32,
    /// Root position and local rotations read off the bodies.
    pub pose: Pose,
}

/// Frames from contact on, at `fps`.
#[derive(Clone, Default)]
pub struct Track {
    pub fps: f32,
    pub frames: Vec<TrackFrame>,
}

impl TrackFrame {
    /// Reads the frame off `world` now.
    pub fn record(
        world: &World,
        character: &Character,
        time: f32,
        contact_impulse: f32,
    ) -> TrackFrame {
        TrackFrame::record_ragdoll(
            &world.state,
            &world.ragdoll,
            world.ground,
            character,
            time,
            contact_impulse,
        )
    }

    /// Reads the frame of any `ragdoll` of a world `state` with the `ground` collider.
    pub fn record_ragdoll(
        state: &WorldState,
        ragdoll: &Ragdoll,
        ground: ColliderHandle,
        character: &Character,
        time: f32,
        contact_impulse: f32,
    ) -> TrackFrame {
        let bodies = ragdoll.transforms(state);
        let velocities = ragdoll.velocities(state);
        let mut mass = 0.0;
        let (mut com, mut com_v) = (Vec3::ZERO, Vec3::ZERO);
        for i in 0..BODY_COUNT {
            let m = character.mass_properties[i];
            com += bodies[i].transform_point(m.center_of_mass) * m.mass;
            com_v += velocities[i].linear * m.mass;
            mass += m.mass;
        }
        let touching = |b: Body| {
            state
                .narrow_phase
                .contact_pair(ragdoll.colliders[b.index()], ground)
                .is_some_and(|p| p.has_any_active_contact())
        };
        TrackFrame {
            time,
            bodies,
            velocities,
            foot_contacts: [touching(Body::FootL), touching(Body::FootR)],
            center_of_mass: com / mass,
            center_of_mass_velocity: com_v / mass,
            contact_impulse,
            pose: crate::physics::ragdoll::pose_from_transforms(&bodies),
        }
    }
}

impl std::fmt::Debug for Track {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Track")
            .field("fps", &self.fps)
            .field("frames", &self.frames.len())
            .finish()
    }
}

impl Track {
    /// The track's poses as a clip.
    pub fn clip(&self, name: &str) -> Result<Clip, ClipError> {
        Clip::new(name, self.fps, self.frames.iter().map(|f| f.pose).collect())
    }

    /// A hash of every recorded number's bits (FNV-1a): equal hashes mean bit-identical tracks.
    pub fn bit_hash(&self) -> u64 {
        let mut h = crate::hash::Fnv1a::default();
        let mut eat = |x: f32| h.write_f32(x);
        for f in &self.frames {
            eat(f.time);
            for (t, v) in f.bodies.iter().zip(&f.velocities) {
                t.position
                    .to_array()
                    .into_iter()
                    .chain(t.rotation.to_array())
                    .for_each(&mut eat);
                v.linear
                    .to_array()
                    .into_iter()
                    .chain(v.angular.to_array())
                    .for_each(&mut eat);
            }
            eat(f.contact_impulse);
            eat(f32::from(
                u8::from(f.foot_contacts[0]) + 2 * u8::from(f.foot_contacts[1]),
            ));
        }
        h.finish()
    }

    /// Fastest body speed over the track, m/s.
    pub fn max_body_speed(&self) -> f32 {
        self.frames
            .iter()
            .flat_map(|f| f.velocities.iter().map(|v| v.linear.length()))
            .fold(0.0, f32::max)
    }
}
