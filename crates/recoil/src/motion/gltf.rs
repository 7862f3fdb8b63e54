//! glTF 2.0 export (`gltf-json`): the character as a skinned mesh with one animation per clip,
//! for engines (Godot, Unity, Unreal, Bevy, three.js, Blender).
//!
//! - **Nodes.** One joint node per body, named by the body and in the BVH export's hierarchy
//!   ([`crate::motion::bvh::Bvh::from_clip`]), each translated by its joint offset from its
//!   parent (metres; the root by the rest pelvis position). Leaf bodies (head, forearms, feet)
//!   get a `{body}_end` child at their tip, as BVH End Sites, so importers draw bones to length.
//! - **Mesh.** The character's collision shapes (capsules, boxes, the head's sphere) as
//!   triangles in the rest pose, each vertex weighted fully to its own body's joint, coloured as
//!   in the filmstrips (`COLOR_0`). Inverse bind matrices are the inverse rest transforms.
//! - **Animations.** One per clip, named by it: a rotation sampler per joint and a translation
//!   sampler for the root, keyed at the clip's frame times (seconds from 0), LINEAR
//!   interpolation of unit quaternions (consecutive keys in one hemisphere, so any slerp goes
//!   the short way).
//!
//! Y up, right-handed, metres, seconds: the same frame as glTF's own, so nothing is converted.

use crate::character::{BODY_COUNT, Body, Character, Shape};
use crate::motion::Clip;
use glam::{Mat4, Quat, Vec3};
use gltf_json as json;
use json::validation::{Checked::Valid, USize64};
use std::collections::BTreeMap;

/// Why a glTF document could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GltfError {
    #[error("a glTF export needs at least one clip")]
    NoClips,
    #[error("cannot write the glTF JSON: {0}")]
    Json(String),
    #[error("the glTF binary would be {0} bytes, over glTF's 4 GiB limit")]
    TooLarge(usize),
}

/// Segments around a capsule's or sphere's long axis.
pub const ROUND_SEGMENTS: usize = 12;
/// Latitude rings per hemisphere of a capsule or sphere (poles excluded).
pub const HEMISPHERE_RINGS: usize = 3;

/// A glTF document: its JSON and its one binary buffer.
#[derive(Debug, Clone)]
pub struct Gltf {
    pub root: json::Root,
    /// Buffer 0's bytes: mesh, inverse bind matrices and animation keys.
    pub bin: Vec<u8>,
}

impl Gltf {
    /// The document as a binary `.glb` (header, JSON chunk, BIN chunk).
    pub fn to_glb(&self) -> Result<Vec<u8>, GltfError> {
        let mut text = self
            .root
            .to_vec()
            .map_err(|e| GltfError::Json(e.to_string()))?;
        pad(&mut text, b' ');
        let mut bin = self.bin.clone();
        pad(&mut bin, 0);
        let total = 12 + 8 + text.len() + 8 + bin.len();
        let len = |n: usize| u32::try_from(n).map_err(|_| GltfError::TooLarge(n));
        let mut out = Vec::with_capacity(total);
        out.extend(b"glTF");
        out.extend(2u32.to_le_bytes());
        out.extend(len(total)?.to_le_bytes());
        out.extend(len(text.len())?.to_le_bytes());
        out.extend(b"JSON");
        out.extend(&text);
        out.extend(len(bin.len())?.to_le_bytes());
        out.extend(b"BIN\0");
        out.extend(&bin);
        Ok(out)
    }

    /// The document as `.gltf` JSON text whose buffer is the file `bin_uri` (a relative URI:
    /// write [`Gltf::bin`] there).
    pub fn to_gltf(&self, bin_uri: &str) -> Result<String, GltfError> {
        let mut root = self.root.clone();
        root.buffers[0].uri = Some(bin_uri.to_string());
        root.to_string_pretty()
            .map_err(|e| GltfError::Json(e.to_string()))
    }
}

/// Pads `bytes` to a multiple of 4 with `fill` (glTF's chunk and buffer view alignment).
fn pad(bytes: &mut Vec<u8>, fill: u8) {
    while !bytes.len().is_multiple_of(4) {
        bytes.push(fill);
    }
}

/// `character` as a skinned mesh with one animation per clip of `clips` (see the module docs).
pub fn clips_gltf(character: &Character, clips: &[&Clip]) -> Result<Gltf, GltfError> {
    if clips.is_empty() {
        return Err(GltfError::NoClips);
    }
    let mut doc = Builder::default();
    let rest = crate::motion::forward_kinematics(character, &character.rest_pose());

    // Joint nodes: node index = body index; then the tips; then the mesh node.
    for body in Body::ALL {
        let i = body.index();
        doc.root.nodes.push(node(
            body.name(),
            if body == Body::Pelvis {
                rest[0].position
            } else {
                character.joint_offsets[i]
            },
        ));
    }
    for body in Body::ALL {
        let mut children: Vec<json::Index<json::Node>> = Body::ALL
            .iter()
            .filter(|c| c.parent() == Some(body))
            .map(|c| json::Index::new(c.index() as u32))
            .collect();
        if body.is_end() {
            let tip = doc.root.nodes.len() as u32;
            doc.root.nodes.push(node(
                &format!("{}_end", body.name()),
                character.tips[body.index()],
            ));
            children.push(json::Index::new(tip));
        }
        doc.root.nodes[body.index()].children = Some(children);
    }

    let mesh = doc.mesh(character, &rest);
    let inverse_binds: Vec<f32> = rest
        .iter()
        .flat_map(|t| {
            Mat4::from_rotation_translation(t.rotation, t.position)
                .inverse()
                .to_cols_array()
        })
        .collect();
    let ibm = doc.accessor(
        &inverse_binds,
        BODY_COUNT,
        json::accessor::Type::Mat4,
        None,
        None,
    );
    let skin = doc.root.push(json::Skin {
        extensions: None,
        extras: Default::default(),
        inverse_bind_matrices: Some(ibm),
        joints: (0..BODY_COUNT as u32).map(json::Index::new).collect(),
        name: Some("recoil".into()),
        skeleton: Some(json::Index::new(0)),
    });
    let mut mesh_node = node("body", Vec3::ZERO);
    mesh_node.translation = None;
    mesh_node.mesh = Some(mesh);
    mesh_node.skin = Some(skin);
    let mesh_node = doc.root.push(mesh_node);

    for clip in clips {
        doc.animation(clip);
    }

    let scene = doc.root.push(json::Scene {
        extensions: None,
        extras: Default::default(),
        name: Some("recoil".into()),
        nodes: vec![json::Index::new(0), mesh_node],
    });
    doc.root.scene = Some(scene);
    doc.root.asset = json::Asset {
        generator: Some(format!("recoil {}", env!("CARGO_PKG_VERSION"))),
        ..Default::default()
    };
    let length = doc.bin.len();
    doc.root.buffers.push(json::Buffer {
        byte_length: USize64::from(length),
        extensions: None,
        extras: Default::default(),
        name: None,
        uri: None,
    });
    Ok(Gltf {
        root: doc.root,
        bin: doc.bin,
    })
}

/// A node named `name` at `translation` from its parent.
fn node(name: &str, translation: Vec3) -> json::Node {
    json::Node {
        name: Some(name.to_string()),
        translation: Some(translation.to_array()),
        ..Default::default()
    }
}

/// The document under construction: its JSON and its buffer.
#[derive(Default)]
struct Builder {
    root: json::Root,
    bin: Vec<u8>,
}

impl Builder {
    /// Appends `bytes` as a buffer view (4-byte aligned) for `target`.
    fn view(
        &mut self,
        bytes: &[u8],
        target: Option<json::buffer::Target>,
    ) -> json::Index<json::buffer::View> {
        pad(&mut self.bin, 0);
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        self.root.push(json::buffer::View {
            buffer: json::Index::new(0),
            byte_length: USize64::from(bytes.len()),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            extensions: None,
            extras: Default::default(),
            name: None,
            target: target.map(Valid),
        })
    }

    /// A FLOAT accessor of `count` elements of `kind` over `values`.
    fn accessor(
        &mut self,
        values: &[f32],
        count: usize,
        kind: json::accessor::Type,
        target: Option<json::buffer::Target>,
        bounds: Option<(Vec<f32>, Vec<f32>)>,
    ) -> json::Index<json::Accessor> {
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let view = self.view(&bytes, target);
        let (min, max) = bounds.map_or((None, None), |(lo, hi)| {
            (Some(serde_json::json!(lo)), Some(serde_json::json!(hi)))
        });
        self.push_accessor(
            view,
            count,
            json::accessor::ComponentType::F32,
            kind,
            min,
            max,
            false,
        )
    }

    /// An integer accessor (`component`, `normalized` or not) over `bytes` for `target`.
    fn integers(
        &mut self,
        bytes: &[u8],
        count: usize,
        component: json::accessor::ComponentType,
        kind: json::accessor::Type,
        target: json::buffer::Target,
        normalized: bool,
    ) -> json::Index<json::Accessor> {
        let view = self.view(bytes, Some(target));
        self.push_accessor(view, count, component, kind, None, None, normalized)
    }

    #[allow(clippy::too_many_arguments)]
    fn push_accessor(
        &mut self,
        view: json::Index<json::buffer::View>,
        count: usize,
        component: json::accessor::ComponentType,
        kind: json::accessor::Type,
        min: Option<serde_json::Value>,
        max: Option<serde_json::Value>,
        normalized: bool,
    ) -> json::Index<json::Accessor> {
        self.root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: Some(USize64(0)),
            count: USize64::from(count),
            component_type: Valid(json::accessor::GenericComponentType(component)),
            extensions: None,
            extras: Default::default(),
            type_: Valid(kind),
            min,
            max,
            name: None,
            normalized,
            sparse: None,
        })
    }

    /// The mesh of `character`'s shapes at its rest transforms `rest`.
    fn mesh(
        &mut self,
        character: &Character,
        rest: &[crate::motion::BodyTransform; BODY_COUNT],
    ) -> json::Index<json::Mesh> {
        let mut mesh = TriangleMesh::default();
        for body in Body::ALL {
            let first = mesh.positions.len();
            mesh.add_shape(&character.shapes[body.index()]);
            let t = rest[body.index()];
            for k in first..mesh.positions.len() {
                mesh.positions[k] = t.transform_point(mesh.positions[k]);
                mesh.normals[k] = t.rotation * mesh.normals[k];
                mesh.joints.push(body.index() as u8);
            }
        }
        let count = mesh.positions.len();
        let flat = |v: &[Vec3]| -> Vec<f32> { v.iter().flat_map(|p| p.to_array()).collect() };
        let (lo, hi) = mesh.positions.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        use json::accessor::ComponentType::{U8, U16};
        use json::accessor::Type;
        use json::buffer::Target::{ArrayBuffer, ElementArrayBuffer};
        let positions = self.accessor(
            &flat(&mesh.positions),
            count,
            Type::Vec3,
            Some(ArrayBuffer),
            Some((lo.to_array().to_vec(), hi.to_array().to_vec())),
        );
        let normals = self.accessor(
            &flat(&mesh.normals),
            count,
            Type::Vec3,
            Some(ArrayBuffer),
            None,
        );
        let weights: Vec<f32> = (0..count).flat_map(|_| [1.0, 0.0, 0.0, 0.0]).collect();
        let weights = self.accessor(&weights, count, Type::Vec4, Some(ArrayBuffer), None);
        let joints: Vec<u8> = mesh.joints.iter().flat_map(|&j| [j, 0, 0, 0]).collect();
        let joints = self.integers(&joints, count, U8, Type::Vec4, ArrayBuffer, false);
        let colours: Vec<u8> = mesh
            .joints
            .iter()
            .flat_map(|&j| {
                let c = Body::ALL[j as usize]
                    .colour()
                    .map(|v| (v * 255.0).round() as u8);
                [c[0], c[1], c[2], 255]
            })
            .collect();
        let colours = self.integers(&colours, count, U8, Type::Vec4, ArrayBuffer, true);
        let indices: Vec<u8> = mesh.indices.iter().flat_map(|i| i.to_le_bytes()).collect();
        let indices = self.integers(
            &indices,
            mesh.indices.len(),
            U16,
            Type::Scalar,
            ElementArrayBuffer,
            false,
        );
        let material = self.root.push(json::Material {
            name: Some("body".into()),
            pbr_metallic_roughness: json::material::PbrMetallicRoughness {
                metallic_factor: json::material::StrengthFactor(0.0),
                roughness_factor: json::material::StrengthFactor(0.8),
                ..Default::default()
            },
            ..Default::default()
        });
        use json::mesh::Semantic;
        let attributes = BTreeMap::from([
            (Valid(Semantic::Positions), positions),
            (Valid(Semantic::Normals), normals),
            (Valid(Semantic::Colors(0)), colours),
            (Valid(Semantic::Joints(0)), joints),
            (Valid(Semantic::Weights(0)), weights),
        ]);
        self.root.push(json::Mesh {
            extensions: None,
            extras: Default::default(),
            name: Some("body".into()),
            primitives: vec![json::mesh::Primitive {
                attributes,
                extensions: None,
                extras: Default::default(),
                indices: Some(indices),
                material: Some(material),
                mode: Valid(json::mesh::Mode::Triangles),
                targets: None,
            }],
            weights: None,
        })
    }

    /// One animation for `clip`: the root's translation and every joint's rotation per frame.
    fn animation(&mut self, clip: &Clip) {
        use json::accessor::Type;
        use json::animation::{Channel, Interpolation, Property, Sampler, Target};
        let count = clip.frame_count();
        let times: Vec<f32> = (0..count).map(|k| k as f32 / clip.fps()).collect();
        let last = times[count - 1];
        let input = self.accessor(
            &times,
            count,
            Type::Scalar,
            None,
            Some((vec![0.0], vec![last])),
        );
        let mut samplers = Vec::with_capacity(BODY_COUNT + 1);
        let mut channels = Vec::with_capacity(BODY_COUNT + 1);
        let mut add = |builder: &mut Builder, values: Vec<f32>, kind, node: usize, path| {
            let output = builder.accessor(&values, count, kind, None, None);
            channels.push(Channel {
                sampler: json::Index::new(samplers.len() as u32),
                target: Target {
                    extensions: None,
                    extras: Default::default(),
                    node: json::Index::new(node as u32),
                    path: Valid(path),
                },
                extensions: None,
                extras: Default::default(),
            });
            samplers.push(Sampler {
                extensions: None,
                extras: Default::default(),
                input,
                interpolation: Valid(Interpolation::Linear),
                output,
            });
        };
        let root: Vec<f32> = clip
            .poses()
            .iter()
            .flat_map(|p| p.root_position.to_array())
            .collect();
        add(self, root, Type::Vec3, 0, Property::Translation);
        for body in Body::ALL {
            let mut previous = Quat::IDENTITY;
            let rotations: Vec<f32> = clip
                .poses()
                .iter()
                .flat_map(|p| {
                    let mut q = p.rotations[body.index()].normalize();
                    if q.dot(previous) < 0.0 {
                        q = -q;
                    }
                    previous = q;
                    q.to_array()
                })
                .collect();
            add(
                self,
                rotations,
                Type::Vec4,
                body.index(),
                Property::Rotation,
            );
        }
        self.root.push(json::Animation {
            extensions: None,
            extras: Default::default(),
            channels,
            name: Some(clip.name.clone()),
            samplers,
        });
    }
}

/// Triangles of the character's shapes in their body frames.
#[derive(Default)]
struct TriangleMesh {
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    /// The body (joint) of each vertex.
    joints: Vec<u8>,
    indices: Vec<u16>,
}

impl TriangleMesh {
    fn add_shape(&mut self, shape: &Shape) {
        match *shape {
            Shape::Capsule { a, b, radius } => self.add_round(a, b, radius),
            Shape::Sphere { center, radius } => self.add_round(center, center, radius),
            Shape::Cuboid {
                center,
                half_extents,
            } => self.add_box(center, half_extents),
        }
    }

    /// A capsule from `a` to `b` (a sphere where they meet): a pole at each end, hemisphere
    /// rings at `a` then at `b`.
    fn add_round(&mut self, a: Vec3, b: Vec3, radius: f32) {
        let length = a.distance(b);
        let w = if length > 1e-6 {
            (b - a) / length
        } else {
            Vec3::Y
        };
        let (u, v) = w.any_orthonormal_pair();
        let first = self.positions.len();
        let vertex = |centre: Vec3, normal: Vec3, mesh: &mut TriangleMesh| {
            mesh.positions.push(centre + normal * radius);
            mesh.normals.push(normal);
        };
        vertex(a, -w, self);
        // Latitudes from the south pole to the north, in quarter turns: a's rings, then b's.
        let mut rings = Vec::with_capacity(2 * HEMISPHERE_RINGS + 1);
        for k in 1..=HEMISPHERE_RINGS {
            rings.push((a, -1.0 + k as f32 / HEMISPHERE_RINGS as f32));
        }
        let start = if length > 1e-6 { 0 } else { 1 };
        for k in start..HEMISPHERE_RINGS {
            rings.push((b, k as f32 / HEMISPHERE_RINGS as f32));
        }
        for &(centre, quarter) in &rings {
            let (s, c) = (quarter * std::f32::consts::FRAC_PI_2).sin_cos();
            for j in 0..ROUND_SEGMENTS {
                let (sj, cj) = (j as f32 / ROUND_SEGMENTS as f32 * std::f32::consts::TAU).sin_cos();
                vertex(centre, (u * cj + v * sj) * c + w * s, self);
            }
        }
        vertex(b, w, self);
        let ring = |r: usize, j: usize| first + 1 + r * ROUND_SEGMENTS + j % ROUND_SEGMENTS;
        let north = self.positions.len() - 1;
        let n = rings.len();
        for j in 0..ROUND_SEGMENTS {
            self.triangle(first, ring(0, j + 1), ring(0, j));
            for r in 0..n - 1 {
                self.triangle(ring(r, j), ring(r, j + 1), ring(r + 1, j + 1));
                self.triangle(ring(r, j), ring(r + 1, j + 1), ring(r + 1, j));
            }
            self.triangle(ring(n - 1, j), ring(n - 1, j + 1), north);
        }
    }

    /// A box: four vertices per face, with the face's normal.
    fn add_box(&mut self, center: Vec3, half: Vec3) {
        for axis in 0..3 {
            for sign in [-1.0f32, 1.0] {
                let mut n = Vec3::ZERO;
                n[axis] = sign;
                let mut t = Vec3::ZERO;
                t[(axis + 1) % 3] = 1.0;
                let mut s = Vec3::ZERO;
                s[(axis + 2) % 3] = 1.0;
                let first = self.positions.len();
                for (du, dv) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                    self.positions.push(center + (n + t * du + s * dv) * half);
                    self.normals.push(n);
                }
                self.triangle(first, first + 1, first + 2);
                self.triangle(first, first + 2, first + 3);
            }
        }
    }

    /// Adds a triangle, wound counter-clockwise seen from outside (along its vertex normals).
    fn triangle(&mut self, i: usize, j: usize, k: usize) {
        let p = |n: usize| self.positions[n];
        let face = (p(j) - p(i)).cross(p(k) - p(i));
        let outward = self.normals[i] + self.normals[j] + self.normals[k];
        let (j, k) = if face.dot(outward) >= 0.0 {
            (j, k)
        } else {
            (k, j)
        };
        self.indices.extend([i as u16, j as u16, k as u16]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Library;

    /// The JSON chunk of a `.glb`.
    fn glb_json(glb: &[u8]) -> json::Root {
        assert_eq!(&glb[0..4], b"glTF");
        assert_eq!(
            u32::from_le_bytes(glb[8..12].try_into().unwrap()) as usize,
            glb.len()
        );
        let n = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
        assert_eq!(&glb[16..20], b"JSON");
        json::Root::from_slice(&glb[20..20 + n]).unwrap()
    }

    /// `count` floats of accessor `index` from `bin`.
    fn floats(root: &json::Root, bin: &[u8], index: json::Index<json::Accessor>) -> Vec<f32> {
        let a = &root.accessors[index.value()];
        let view = &root.buffer_views[a.buffer_view.unwrap().value()];
        let start = view.byte_offset.unwrap().0 as usize;
        bin[start..start + view.byte_length.0 as usize]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect()
    }

    #[test]
    fn animation_keys_are_the_clip_and_the_mesh_is_the_character() {
        let library = Library::embedded().unwrap();
        let clip = library.clip("fall_back", false).unwrap();
        let gltf = clips_gltf(&library.character, &[&clip]).unwrap();
        let root = glb_json(&gltf.to_glb().unwrap());
        assert_eq!(root.skins.len(), 1);
        assert_eq!(root.skins[0].joints.len(), BODY_COUNT);
        let animation = &root.animations[0];
        assert_eq!(animation.name.as_deref(), Some(clip.name.as_str()));
        assert_eq!(animation.channels.len(), BODY_COUNT + 1);
        // Every key is the clip's own value (lossless up to the hemisphere of the quaternion).
        for channel in &animation.channels {
            let sampler = &animation.samplers[channel.sampler.value()];
            let values = floats(&root, &gltf.bin, sampler.output);
            let node = channel.target.node.value();
            for (f, pose) in clip.poses().iter().enumerate() {
                match channel.target.path {
                    Valid(json::animation::Property::Translation) => {
                        let p = Vec3::from_slice(&values[3 * f..]);
                        assert_eq!(p, pose.root_position);
                    }
                    _ => {
                        let q = Quat::from_slice(&values[4 * f..]);
                        let angle =
                            crate::motion::pose::rotation_angle_between(q, pose.rotations[node]);
                        assert!(
                            angle < 1e-3,
                            "{} frame {f}: {angle}",
                            Body::ALL[node].name()
                        );
                    }
                }
            }
            let times = floats(&root, &gltf.bin, sampler.input);
            assert_eq!(times.len(), clip.frame_count());
            assert!(times.windows(2).all(|w| w[1] > w[0]));
        }
        // The mesh's top is the head's top in the rest pose; its bottom the soles.
        let positions =
            root.meshes[0].primitives[0].attributes[&Valid(json::mesh::Semantic::Positions)];
        let max_y = root.accessors[positions.value()].max.as_ref().unwrap()[1]
            .as_f64()
            .unwrap() as f32;
        let min_y = root.accessors[positions.value()].min.as_ref().unwrap()[1]
            .as_f64()
            .unwrap() as f32;
        let rest = library.character.rest_pose();
        assert!(
            (max_y - library.character.height).abs() < 0.05,
            "top {max_y}"
        );
        assert!(
            (min_y - library.character.lowest_point(&rest)).abs() < 1e-3,
            "bottom {min_y}"
        );
    }

    #[test]
    fn triangles_face_outward_and_every_body_has_some() {
        let library = Library::embedded().unwrap();
        for shape in &library.character.shapes {
            let mut mesh = TriangleMesh::default();
            mesh.add_shape(shape);
            let centre = shape.centroid();
            for t in mesh.indices.chunks(3) {
                let [a, b, c] = [0, 1, 2].map(|k| mesh.positions[t[k] as usize]);
                let n = (b - a).cross(c - a);
                assert!(n.length() > 1e-9, "degenerate triangle");
                assert!(n.dot((a + b + c) / 3.0 - centre) > 0.0, "inward triangle");
            }
        }
    }

    #[test]
    fn no_clips_is_an_error() {
        let library = Library::embedded().unwrap();
        assert_eq!(
            clips_gltf(&library.character, &[]).unwrap_err(),
            GltfError::NoClips
        );
    }
}
