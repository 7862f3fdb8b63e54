//! The character: 14 rigid bodies, 13 ball joints (39 DOF) and the 6-DOF root, with rest
//! geometry, collision shapes, mass properties and joint limits. See the crate's
//! [conventions](crate#conventions).

use glam::{Mat3, Quat, Vec3};
use serde::{Deserialize, Serialize};

/// Number of bodies (and of joints, counting the 6-DOF root as the pelvis' joint).
pub const BODY_COUNT: usize = 14;

/// One of the character's 14 rigid bodies. Body `b`'s parent joint is [`Body::joint_name`];
/// the numeric order is the interface order of poses, JSON and BVH export.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(usize)]
pub enum Body {
    Pelvis,
    Stomach,
    Chest,
    Head,
    UpperArmL,
    ForearmL,
    UpperArmR,
    ForearmR,
    ThighL,
    ShinL,
    FootL,
    ThighR,
    ShinR,
    FootR,
}

const BODY_NAMES: [&str; BODY_COUNT] = [
    "pelvis",
    "stomach",
    "chest",
    "head",
    "upper_arm_l",
    "forearm_l",
    "upper_arm_r",
    "forearm_r",
    "thigh_l",
    "shin_l",
    "foot_l",
    "thigh_r",
    "shin_r",
    "foot_r",
];

const JOINT_NAMES: [&str; BODY_COUNT] = [
    "root",
    "waist",
    "back",
    "neck",
    "shoulder_l",
    "elbow_l",
    "shoulder_r",
    "elbow_r",
    "hip_l",
    "knee_l",
    "ankle_l",
    "hip_r",
    "knee_r",
    "ankle_r",
];

const PARENTS: [Option<usize>; BODY_COUNT] = [
    None,
    Some(0),
    Some(1),
    Some(2),
    Some(2),
    Some(4),
    Some(2),
    Some(6),
    Some(0),
    Some(8),
    Some(9),
    Some(0),
    Some(11),
    Some(12),
];

/// The child whose joint a body's segment points to (its "main" child), if any.
const MAIN_CHILD: [Option<usize>; BODY_COUNT] = [
    Some(1),
    Some(2),
    Some(3),
    None,
    Some(5),
    None,
    Some(7),
    None,
    Some(9),
    Some(10),
    None,
    Some(12),
    Some(13),
    None,
];

const MIRRORS: [usize; BODY_COUNT] = [0, 1, 2, 3, 6, 7, 4, 5, 11, 12, 13, 8, 9, 10];

impl Body {
    /// All bodies in interface order (parents before children).
    pub const ALL: [Body; BODY_COUNT] = [
        Body::Pelvis,
        Body::Stomach,
        Body::Chest,
        Body::Head,
        Body::UpperArmL,
        Body::ForearmL,
        Body::UpperArmR,
        Body::ForearmR,
        Body::ThighL,
        Body::ShinL,
        Body::FootL,
        Body::ThighR,
        Body::ShinR,
        Body::FootR,
    ];

    /// Index in interface order.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The body with interface index `i`, if `i < BODY_COUNT`.
    pub fn from_index(i: usize) -> Option<Body> {
        Body::ALL.get(i).copied()
    }

    /// The body's name (`pelvis`, `upper_arm_l`, …).
    pub fn name(self) -> &'static str {
        BODY_NAMES[self.index()]
    }

    /// The name of the joint into this body (`root` for the pelvis, `elbow_l`, …).
    pub fn joint_name(self) -> &'static str {
        JOINT_NAMES[self.index()]
    }

    /// Looks a body up by its name.
    pub fn from_name(name: &str) -> Option<Body> {
        BODY_NAMES
            .iter()
            .position(|n| *n == name)
            .and_then(Body::from_index)
    }

    /// Looks a body up by the name of its parent joint.
    pub fn from_joint_name(name: &str) -> Option<Body> {
        JOINT_NAMES
            .iter()
            .position(|n| *n == name)
            .and_then(Body::from_index)
    }

    /// The parent body (`None` for the pelvis).
    pub fn parent(self) -> Option<Body> {
        PARENTS[self.index()].and_then(Body::from_index)
    }

    /// The child whose joint this body's segment points to (`None` for end bodies; the stomach
    /// for the pelvis).
    pub fn main_child(self) -> Option<Body> {
        MAIN_CHILD[self.index()].and_then(Body::from_index)
    }

    /// The left↔right counterpart (itself for the pelvis, stomach, chest and head).
    pub fn mirror(self) -> Body {
        Body::ALL[MIRRORS[self.index()]]
    }

    /// Bodies that end a chain and get a BVH End Site: head, forearms (hand tip), feet (toe).
    /// Base colour for pictures and exports (linear RGB, 0–1): left side blue, right side red,
    /// trunk grey-green, head sand.
    pub fn colour(self) -> [f32; 3] {
        use Body::*;
        match self {
            UpperArmL | ForearmL | ThighL | ShinL | FootL => [0.30, 0.48, 0.80],
            UpperArmR | ForearmR | ThighR | ShinR | FootR => [0.82, 0.36, 0.30],
            Head => [0.90, 0.75, 0.55],
            _ => [0.50, 0.62, 0.52],
        }
    }

    pub fn is_end(self) -> bool {
        matches!(
            self,
            Body::Head | Body::ForearmL | Body::ForearmR | Body::FootL | Body::FootR
        )
    }
}

/// All joint names in interface order (`root` first).
pub fn joint_names() -> [&'static str; BODY_COUNT] {
    JOINT_NAMES
}

/// A collision shape in its body's frame (metres).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Shape {
    /// Capsule: the segment `a`–`b` swept by a sphere of `radius`.
    Capsule { a: Vec3, b: Vec3, radius: f32 },
    /// Axis-aligned box (in the body frame) with its centre and half extents.
    Cuboid { center: Vec3, half_extents: Vec3 },
    /// Sphere.
    Sphere { center: Vec3, radius: f32 },
}

impl Shape {
    /// Volume in m³.
    pub fn volume(&self) -> f32 {
        use std::f32::consts::PI;
        match *self {
            Shape::Capsule { a, b, radius } => {
                PI * radius * radius * a.distance(b) + 4.0 / 3.0 * PI * radius.powi(3)
            }
            Shape::Cuboid { half_extents, .. } => {
                8.0 * half_extents.x * half_extents.y * half_extents.z
            }
            Shape::Sphere { radius, .. } => 4.0 / 3.0 * std::f32::consts::PI * radius.powi(3),
        }
    }

    /// Centre of volume in the body frame.
    pub fn centroid(&self) -> Vec3 {
        match *self {
            Shape::Capsule { a, b, .. } => (a + b) * 0.5,
            Shape::Cuboid { center, .. } | Shape::Sphere { center, .. } => center,
        }
    }

    /// Lowest world height of the shape when its body frame is at `position`, `rotation`.
    pub fn lowest_point(&self, position: Vec3, rotation: Quat) -> f32 {
        let world = |p: Vec3| position + rotation * p;
        match *self {
            Shape::Capsule { a, b, radius } => world(a).y.min(world(b).y) - radius,
            Shape::Sphere { center, radius } => world(center).y - radius,
            Shape::Cuboid { .. } => {
                let (corners, count) = self.support_points();
                corners[..count]
                    .iter()
                    .map(|(c, _)| world(*c).y)
                    .fold(f32::INFINITY, f32::min)
            }
        }
    }

    /// Points of the shape that can carry weight, in its body frame, each with the radius
    /// below it: a box's eight corners (radius 0), a capsule's two end centres, a sphere's
    /// centre. The first `count` of the array are used.
    pub fn support_points(&self) -> ([(Vec3, f32); 8], usize) {
        let mut out = [(Vec3::ZERO, 0.0); 8];
        let count = match *self {
            Shape::Cuboid {
                center,
                half_extents,
            } => {
                for (k, slot) in out.iter_mut().enumerate() {
                    let sign = Vec3::new(
                        if k & 1 == 0 { -1.0 } else { 1.0 },
                        if k & 2 == 0 { -1.0 } else { 1.0 },
                        if k & 4 == 0 { -1.0 } else { 1.0 },
                    );
                    *slot = (center + sign * half_extents, 0.0);
                }
                8
            }
            Shape::Capsule { a, b, radius } => {
                out[0] = (a, radius);
                out[1] = (b, radius);
                2
            }
            Shape::Sphere { center, radius } => {
                out[0] = (center, radius);
                1
            }
        };
        (out, count)
    }

    /// Mass properties for a uniform `density` (kg/m³).
    pub fn mass_properties(&self, density: f32) -> MassProperties {
        let mass = self.volume() * density;
        let inertia = match *self {
            Shape::Capsule { a, b, radius } => capsule_inertia(a, b, radius, density),
            Shape::Cuboid {
                half_extents: h, ..
            } => {
                let s = h * 2.0;
                Mat3::from_diagonal(
                    Vec3::new(
                        s.y * s.y + s.z * s.z,
                        s.x * s.x + s.z * s.z,
                        s.x * s.x + s.y * s.y,
                    ) * (mass / 12.0),
                )
            }
            Shape::Sphere { radius, .. } => {
                Mat3::from_diagonal(Vec3::splat(0.4 * mass * radius * radius))
            }
        };
        MassProperties {
            mass,
            center_of_mass: self.centroid(),
            inertia,
        }
    }
}

/// Inertia tensor of a capsule about its centroid (cylinder of length |b−a| plus two
/// hemispherical caps), expressed in the body frame.
fn capsule_inertia(a: Vec3, b: Vec3, r: f32, density: f32) -> Mat3 {
    use std::f32::consts::PI;
    let h = a.distance(b);
    let m_cyl = density * PI * r * r * h;
    let m_caps = density * 4.0 / 3.0 * PI * r.powi(3);
    // About the long axis.
    let axial = m_cyl * r * r / 2.0 + m_caps * 2.0 * r * r / 5.0;
    // About a transverse axis through the centroid (hemisphere caps: parallel-axis theorem).
    let transverse = m_cyl * (3.0 * r * r + h * h) / 12.0
        + m_caps * (2.0 * r * r / 5.0 + h * h / 4.0 + 3.0 * h * r / 8.0);
    let axis = if h > 1e-6 { (b - a) / h } else { Vec3::Y };
    let rot = Mat3::from_quat(Quat::from_rotation_arc(Vec3::Y, axis));
    rot * Mat3::from_diagonal(Vec3::new(transverse, axial, transverse)) * rot.transpose()
}

/// Mass, centre of mass (body frame, metres) and inertia tensor about the centre of mass
/// (body frame, kg·m²).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct MassProperties {
    pub mass: f32,
    pub center_of_mass: Vec3,
    pub inertia: Mat3,
}

/// Range of a joint's rotation per axis of the parent frame (radians, measured by
/// [`JointLimits::angles`]), the form rapier's spherical joint takes
/// (`limits(JointAxis::AngX, [min, max])`). In the rest pose (all
/// limits contain 0) +X rotation bends the trunk, hips and neck forward, flexes the knee and
/// points the toe down; for the left arm (along +X) +Z raises the arm and −Y swings it forward.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct JointLimits {
    pub min: Vec3,
    pub max: Vec3,
}

impl JointLimits {
    const fn new(min: [f32; 3], max: [f32; 3]) -> Self {
        JointLimits {
            min: Vec3::from_array(min),
            max: Vec3::from_array(max),
        }
    }

    /// The per-axis angles a local rotation is measured by: the components of its rotation
    /// vector (axis × angle, radians, shortest arc) in the parent frame.
    pub fn angles(q: Quat) -> Vec3 {
        let q = if q.w < 0.0 { -q } else { q };
        q.to_scaled_axis()
    }

    /// True when `q`'s [`JointLimits::angles`] lie within the limits on every axis.
    pub fn contains(&self, q: Quat) -> bool {
        let a = JointLimits::angles(q);
        a.cmpge(self.min).all() && a.cmple(self.max).all()
    }

    /// The left↔right mirror image (X ranges stay, Y and Z ranges negate).
    pub fn mirrored(self) -> Self {
        JointLimits {
            min: Vec3::new(self.min.x, -self.max.y, -self.max.z),
            max: Vec3::new(self.max.x, -self.min.y, -self.min.z),
        }
    }
}

/// Humane joint limits of the left side and the spine, radians per parent-frame axis (X, Y, Z)
/// as measured by [`JointLimits::angles`]; the right side is mirrored. Standard ranges of
/// motion (AAOS), widened to hold ≥ 99 % of the shipped library's frames (the rolls and
/// falls): the waist is wide because the captures' lower back folds into it, and the elbow
/// flexes about a −Y/+Z mix because CMU's T-pose arms rest palms down.
const LEFT_AND_SPINE_LIMITS: [JointLimits; BODY_COUNT] = [
    // root: free (6 DOF)
    JointLimits::new([-3.15, -3.15, -3.15], [3.15, 3.15, 3.15]),
    // waist: extension 45°, flexion 70°, twist ±35°, side bend ±57°
    JointLimits::new([-0.8, -0.6, -1.0], [1.2, 0.6, 1.0]),
    // back: extension 30°, flexion 57°, twist ±35°, side ±30°
    JointLimits::new([-0.5, -0.6, -0.5], [1.0, 0.6, 0.5]),
    // neck: extension 50°, flexion 63°, rotation ±75°, side ±40°
    JointLimits::new([-0.9, -1.3, -0.7], [1.1, 1.3, 0.7]),
    // shoulder_l: twist about the arm ±97°, swing forward 150° / back 97°, down 103° / up 92°
    JointLimits::new([-1.7, -2.6, -1.8], [1.7, 1.7, 1.6]),
    // elbow_l: twist ±92° (pronation), flexion up to 155° (−Y, +Z), little hyperextension
    JointLimits::new([-1.6, -2.7, -0.3], [1.6, 0.3, 1.6]),
    // shoulder_r: mirrored
    JointLimits::new([0.0; 3], [0.0; 3]),
    // elbow_r: mirrored
    JointLimits::new([0.0; 3], [0.0; 3]),
    // hip_l: flexion 150° / extension 34°, twist −52°/+77°, adduction 40° / abduction 63°
    JointLimits::new([-2.6, -0.9, -0.7], [0.6, 1.35, 1.1]),
    // knee_l: flexion up to 155°, little twist and varus/valgus
    JointLimits::new([-0.1, -0.5, -0.3], [2.7, 0.5, 0.3]),
    // ankle_l: dorsiflexion 46°, plantarflexion 60°, twist ±52°, inversion/eversion ±23°
    JointLimits::new([-0.8, -0.9, -0.4], [1.05, 0.9, 0.4]),
    // hip_r, knee_r, ankle_r: mirrored
    JointLimits::new([0.0; 3], [0.0; 3]),
    JointLimits::new([0.0; 3], [0.0; 3]),
    JointLimits::new([0.0; 3], [0.0; 3]),
];

/// Limits of every joint (right side mirrored from the left).
pub fn joint_limits() -> [JointLimits; BODY_COUNT] {
    std::array::from_fn(|i| {
        let b = Body::ALL[i];
        match b {
            Body::UpperArmR | Body::ForearmR | Body::ThighR | Body::ShinR | Body::FootR => {
                LEFT_AND_SPINE_LIMITS[b.mirror().index()].mirrored()
            }
            _ => LEFT_AND_SPINE_LIMITS[i],
        }
    })
}

/// The rest skeleton a character is built from: world positions (metres, character axes, rest
/// pose) of each body's parent joint and of each body's segment tip (main child joint, or the
/// end site for end bodies).
#[derive(Clone, Debug, PartialEq)]
pub struct RestSkeleton {
    pub joints: [Vec3; BODY_COUNT],
    pub tips: [Vec3; BODY_COUNT],
}

impl RestSkeleton {
    /// Straightens the legs, keeping every segment's length: knee and ankle straight below
    /// the hip (−Y), each toe tip straight ahead of its ankle (+Z) at its height. Captures'
    /// rest stances splay the legs (CMU: ≈ 20°); a straight stance makes knee flexion a pure
    /// +X rotation and the standing height the real one.
    pub fn with_straight_legs(&self) -> RestSkeleton {
        let mut out = self.clone();
        for [thigh, shin, foot] in [
            [Body::ThighL, Body::ShinL, Body::FootL],
            [Body::ThighR, Body::ShinR, Body::FootR],
        ] {
            let (hip, knee, ankle) = (
                self.joints[thigh.index()],
                self.joints[shin.index()],
                self.joints[foot.index()],
            );
            let toe = self.tips[foot.index()] - ankle;
            let new_knee = hip - Vec3::Y * hip.distance(knee);
            let new_ankle = new_knee - Vec3::Y * knee.distance(ankle);
            out.joints[shin.index()] = new_knee;
            out.tips[thigh.index()] = new_knee;
            out.joints[foot.index()] = new_ankle;
            out.tips[shin.index()] = new_ankle;
            out.tips[foot.index()] = new_ankle + Vec3::new(0.0, toe.y, toe.x.hypot(toe.z));
        }
        out
    }

    /// Makes the skeleton exactly left↔right symmetric about x = 0: pairs are averaged with
    /// their mirror images, central joints move onto the sagittal plane. Mirroring a clip is
    /// then exact in body space, not only in joint space.
    pub fn symmetrized(&self) -> RestSkeleton {
        let flip = |v: Vec3| Vec3::new(-v.x, v.y, v.z);
        let fix = |points: &[Vec3; BODY_COUNT]| {
            std::array::from_fn(|i| {
                let b = Body::ALL[i];
                let m = b.mirror().index();
                if m == i {
                    Vec3::new(0.0, points[i].y, points[i].z)
                } else {
                    (points[i] + flip(points[m])) * 0.5
                }
            })
        };
        RestSkeleton {
            joints: fix(&self.joints),
            tips: fix(&self.tips),
        }
    }
}

/// Tuning of the character's shapes and mass. Radii are for a 1.75 m character and scale with
/// the character's height.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CharacterParams {
    /// Uniform body density in kg/m³ (water: 1000; the human body averages ≈ 1010–1070).
    pub density: f32,
    /// Capsule or sphere radius per body, metres at [`REFERENCE_HEIGHT_M`]; for the feet, the
    /// half width of the foot box.
    pub radii: [f32; BODY_COUNT],
    /// Half width (lateral, metres at the reference height) of the stomach and chest capsules'
    /// core segment.
    pub trunk_half_width: f32,
    /// How far the pelvis, stomach and chest capsules sit in front of the spine (+Z), metres at
    /// the reference height: the spine runs near the back, not through the trunk's middle.
    pub trunk_forward: f32,
    /// How far the foot box reaches behind the ankle (the heel), metres at the reference height.
    pub heel_length: f32,
    /// How far the foot box reaches above the ankle joint, metres at the reference height.
    pub foot_top: f32,
    /// Joint limits per body (the pelvis' entry is unused).
    pub limits: [JointLimits; BODY_COUNT],
}

/// Height the shape radii of [`CharacterParams`] are given for, metres.
pub const REFERENCE_HEIGHT_M: f32 = 1.75;

/// Default density, kg/m³.
pub const DEFAULT_DENSITY: f32 = 1000.0;

/// Default radii (metres at 1.75 m), chosen so the mass split follows Winter's segment tables
/// (head 8 %, trunk 50 %, thigh 10 %, shank 4.7 %, foot 1.5 %, upper arm 2.8 %, forearm and
/// hand 2.2 %) and the total is ≈ 70 kg.
pub const DEFAULT_RADII: [f32; BODY_COUNT] = [
    0.11, 0.111, 0.132, 0.112, 0.045, 0.042, 0.045, 0.042, 0.071, 0.047, 0.035, 0.071, 0.047, 0.035,
];

impl Default for CharacterParams {
    fn default() -> Self {
        CharacterParams {
            density: DEFAULT_DENSITY,
            radii: DEFAULT_RADII,
            trunk_half_width: 0.06,
            trunk_forward: 0.05,
            heel_length: 0.06,
            foot_top: 0.02,
            limits: joint_limits(),
        }
    }
}

/// The character model: rest geometry, shapes, mass properties and joint limits. Body frames
/// have their origin at the body's parent joint and are world-aligned in the rest pose.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Character {
    /// Rest position of each body's parent joint in its parent body's frame (metres). For the
    /// pelvis: the root joint's rest position in the world with the soles on the ground.
    pub joint_offsets: [Vec3; BODY_COUNT],
    /// Tip of each body's segment in its own frame (main child joint or end site, metres).
    pub tips: [Vec3; BODY_COUNT],
    /// Collision shape of each body, in its own frame.
    pub shapes: [Shape; BODY_COUNT],
    /// Mass properties of each body, in its own frame.
    pub mass_properties: [MassProperties; BODY_COUNT],
    /// Joint limits (the pelvis' entry is unused: the root is free).
    pub limits: [JointLimits; BODY_COUNT],
    /// Standing height in the rest pose, sole to the top of the head, metres.
    pub height: f32,
    /// Leg length for retargeting, metres: the root's height above the hip joint, plus thigh and
    /// shin lengths, plus the ankle's height above the sole (the root height of a straight-legged
    /// stance, whatever the rest pose's leg splay).
    pub leg_length: f32,
}

impl Character {
    /// Builds a character from a rest skeleton (symmetrized first) and shape parameters.
    pub fn from_rest_skeleton(rest: &RestSkeleton, params: &CharacterParams) -> Character {
        let rest = rest.symmetrized();
        let j = rest.joints;
        let head_top = rest.tips[Body::Head.index()].y;
        let toe = rest.tips[Body::FootL.index()].y;
        let raw_height = head_top - toe;
        let k = raw_height / REFERENCE_HEIGHT_M;
        let radius = |b: Body| params.radii[b.index()] * k;

        let mut tips = [Vec3::ZERO; BODY_COUNT];
        let mut shapes = [Shape::Sphere {
            center: Vec3::ZERO,
            radius: 0.0,
        }; BODY_COUNT];
        for b in Body::ALL {
            let i = b.index();
            tips[i] = rest.tips[i] - j[i];
            let tip = tips[i];
            shapes[i] = match b {
                Body::Pelvis => {
                    // Lateral capsule between the hip joints, centred between hips and waist.
                    let hip = j[Body::ThighL.index()] - j[i];
                    let waist = j[Body::Stomach.index()] - j[i];
                    let r = radius(b);
                    let y = (hip.y + waist.y) * 0.5;
                    let half = (hip.x.abs() - r * 0.5).max(0.0);
                    Shape::Capsule {
                        a: Vec3::new(-half, y, hip.z * 0.5 + params.trunk_forward * k),
                        b: Vec3::new(half, y, hip.z * 0.5 + params.trunk_forward * k),
                        radius: r,
                    }
                }
                Body::Stomach | Body::Chest => {
                    let c = tip * 0.5 + Vec3::Z * (params.trunk_forward * k);
                    let half = params.trunk_half_width * k;
                    Shape::Capsule {
                        a: c - Vec3::X * half,
                        b: c + Vec3::X * half,
                        radius: radius(b),
                    }
                }
                Body::Head => Shape::Sphere {
                    center: tip * 0.6,
                    radius: radius(b),
                },
                Body::FootL | Body::FootR => {
                    let half_width = radius(b);
                    let heel = -params.heel_length * k;
                    let top = params.foot_top * k;
                    let bottom = tip.y;
                    let front = tip.z;
                    Shape::Cuboid {
                        center: Vec3::new(tip.x * 0.5, (top + bottom) * 0.5, (heel + front) * 0.5),
                        half_extents: Vec3::new(
                            half_width,
                            (top - bottom) * 0.5,
                            (front - heel) * 0.5,
                        ),
                    }
                }
                _ => {
                    // Limb capsule spanning joint to tip exactly (caps included).
                    let r = radius(b);
                    let len = tip.length();
                    let dir = if len > 1e-6 { tip / len } else { Vec3::NEG_Y };
                    let inset = r.min(len * 0.5);
                    Shape::Capsule {
                        a: dir * inset,
                        b: tip - dir * inset,
                        radius: r,
                    }
                }
            };
        }

        let mut joint_offsets = [Vec3::ZERO; BODY_COUNT];
        for b in Body::ALL {
            joint_offsets[b.index()] = match b.parent() {
                Some(p) => j[b.index()] - j[p.index()],
                None => j[b.index()],
            };
        }
        // Put the soles (lowest rest point) on the ground.
        let mut character = Character {
            joint_offsets,
            tips,
            shapes,
            mass_properties: shapes.map(|s| s.mass_properties(params.density)),
            limits: params.limits,
            height: 0.0,
            leg_length: 0.0,
        };
        let rest_pose = crate::motion::Pose::identity(Vec3::ZERO);
        let lowest = character.lowest_point(&rest_pose);
        character.joint_offsets[0].y -= lowest;
        let rest_pose = crate::motion::Pose::identity(character.joint_offsets[0]);
        let transforms = crate::motion::forward_kinematics(&character, &rest_pose);
        let head = &transforms[Body::Head.index()];
        let head_top = match character.shapes[Body::Head.index()] {
            Shape::Sphere { center, radius } => (head.position + center).y + radius,
            _ => head.position.y,
        };
        character.height = head_top.max(head.position.y + character.tips[Body::Head.index()].y);
        let hip = character.joint_offsets[Body::ThighL.index()];
        character.leg_length = -hip.y
            + character.joint_offsets[Body::ShinL.index()].length()
            + character.joint_offsets[Body::FootL.index()].length()
            - character.tips[Body::FootL.index()].y;
        character
    }

    /// Total mass, kg.
    pub fn total_mass(&self) -> f32 {
        self.mass_properties.iter().map(|m| m.mass).sum()
    }

    /// The rest pose: identity rotations, root at its rest height.
    pub fn rest_pose(&self) -> crate::motion::Pose {
        crate::motion::Pose::identity(self.joint_offsets[0])
    }

    /// Lowest point of the two feet's shapes (world y, metres) in `pose`.
    pub fn lowest_foot_point(&self, pose: &crate::motion::Pose) -> f32 {
        let transforms = crate::motion::forward_kinematics(self, pose);
        [Body::FootL, Body::FootR]
            .iter()
            .map(|f| {
                let t = transforms[f.index()];
                self.shapes[f.index()].lowest_point(t.position, t.rotation)
            })
            .fold(f32::INFINITY, f32::min)
    }

    /// Lowest point of all shapes (world y, metres) in `pose`.
    pub fn lowest_point(&self, pose: &crate::motion::Pose) -> f32 {
        self.lowest_point_of(&crate::motion::forward_kinematics(self, pose))
    }

    /// Lowest point of all shapes (world y, metres) with the bodies at `transforms`.
    pub fn lowest_point_of(&self, transforms: &[crate::motion::BodyTransform; BODY_COUNT]) -> f32 {
        transforms
            .iter()
            .zip(&self.shapes)
            .map(|(t, s)| s.lowest_point(t.position, t.rotation))
            .fold(f32::INFINITY, f32::min)
    }
}
