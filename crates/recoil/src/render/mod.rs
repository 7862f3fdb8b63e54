//! Pictures: filmstrips (here) and animated GIFs ([`gif`]). A filmstrip draws poses side by
//! side as shaded capsules from a 3/4 view, with a ground grid and time labels (tiny-skia,
//! DejaVu Sans through ab_glyph; no system fonts).

pub mod gif;

use crate::character::{Body, Character, Shape};
use crate::motion::{Clip, Pose, forward_kinematics};
use ab_glyph::{Font, FontRef, PxScale, ScaleFont};
use glam::{Quat, Vec3};
use tiny_skia::{
    Color, FillRule, LineCap, Paint, PathBuilder, Pixmap, PixmapPaint, PremultipliedColorU8,
    Stroke, Transform,
};

/// Why a picture could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RenderError {
    #[error("a filmstrip needs 1 to {max} frames, not {asked}")]
    FrameCount { asked: usize, max: usize },
    #[error("picture size {0}×{1} px is out of range")]
    Size(u32, u32),
    #[error("cannot encode the picture: {0}")]
    Encode(String),
    #[error("an animation needs a finite, positive frame rate, not {0} fps")]
    Fps(f32),
}

/// Most panels in one filmstrip.
pub const MAX_FRAMES: usize = 64;

/// How a filmstrip looks.
#[derive(Clone, Debug, PartialEq)]
pub struct FilmstripOptions {
    /// Panel width and height, pixels.
    pub panel_width: u32,
    pub panel_height: u32,
    /// Scale, pixels per metre.
    pub pixels_per_metre: f32,
    /// Camera azimuth about +Y relative to the character's heading in the first panel, radians
    /// (0 = from the front, positive moves the camera toward the character's left).
    pub azimuth: f32,
    /// Camera elevation above the ground plane, radians.
    pub elevation: f32,
    /// Spacing of the ground grid lines, metres.
    pub grid_spacing: f32,
    /// Title drawn at the top-left of the strip.
    pub title: Option<String>,
}

impl Default for FilmstripOptions {
    fn default() -> Self {
        FilmstripOptions {
            panel_width: 220,
            panel_height: 330,
            pixels_per_metre: 125.0,
            azimuth: 35f32.to_radians(),
            elevation: 15f32.to_radians(),
            grid_spacing: 0.5,
            title: None,
        }
    }
}

/// One panel: a pose and the label under it.
#[derive(Clone, Debug, PartialEq)]
pub struct Panel {
    pub pose: Pose,
    pub label: String,
    /// Other objects in the scene (a ball), as shapes in world coordinates.
    pub props: Vec<Shape>,
}

/// Background colour.
fn background() -> Color {
    Color::from_rgba8(250, 250, 247, 255)
}
/// Height of the title band, pixels.
const TITLE_BAND: f32 = 28.0;
/// Ground line position from the panel bottom, pixels.
const GROUND_MARGIN: f32 = 40.0;
/// Half extent of the ground grid around each filmstrip pose, metres.
const GRID_HALF_EXTENT: f32 = 1.5;
/// Label size, pixels.
const LABEL_PX: f32 = 15.0;
/// Direction light comes from (world, toward the light).
const LIGHT: Vec3 = Vec3::new(-0.4, 0.8, 0.45);

/// `frames` panels of `clip` at evenly spaced times from its first to its last frame, labelled
/// with their time.
pub fn clip_panels(clip: &Clip, frames: usize) -> Result<Vec<Panel>, RenderError> {
    if frames == 0 || frames > MAX_FRAMES {
        return Err(RenderError::FrameCount {
            asked: frames,
            max: MAX_FRAMES,
        });
    }
    let step = if frames > 1 {
        clip.duration() / (frames - 1) as f32
    } else {
        0.0
    };
    Ok((0..frames)
        .map(|k| {
            let t = step * k as f32;
            Panel {
                pose: clip.sample(t),
                label: format!("t = {t:.2} s"),
                props: Vec::new(),
            }
        })
        .collect())
}

/// Screen projection of one panel.
struct Camera {
    view: View,
    centre: Vec3,
    origin: (f32, f32),
    ppm: f32,
    grid_half_extent: f32,
}

impl Camera {
    fn project(&self, p: Vec3) -> (f32, f32) {
        let d = p - self.centre;
        (
            self.origin.0 + d.dot(self.view.right) * self.ppm,
            self.origin.1 - d.dot(self.view.up) * self.ppm,
        )
    }

    fn depth(&self, p: Vec3) -> f32 {
        (p - self.centre).dot(self.view.toward_viewer)
    }
}

/// Draws the panels side by side into one picture.
pub fn render_panels(
    character: &Character,
    panels: &[Panel],
    options: &FilmstripOptions,
) -> Result<Pixmap, RenderError> {
    if panels.is_empty() || panels.len() > MAX_FRAMES {
        return Err(RenderError::FrameCount {
            asked: panels.len(),
            max: MAX_FRAMES,
        });
    }
    let band = if options.title.is_some() {
        TITLE_BAND
    } else {
        0.0
    };
    let width = options.panel_width.saturating_mul(panels.len() as u32);
    let height = options.panel_height + band as u32;
    let mut pixmap = Pixmap::new(width, height)
        .filter(|_| options.panel_width >= 32 && options.panel_height >= 32 && width <= 16384)
        .ok_or(RenderError::Size(width, height))?;
    pixmap.fill(background());
    let font = font()?;
    let view = View::facing(&panels[0].pose, options);
    for (k, panel) in panels.iter().enumerate() {
        let root = panel.pose.root_position;
        let framing = Framing {
            centre: Vec3::new(root.x, 0.0, root.z),
            pixels_per_metre: options.pixels_per_metre,
            grid_half_extent: GRID_HALF_EXTENT,
        };
        let cell = draw_cell(character, panel, &view, &framing, options, &font)?;
        let x0 = k as u32 * options.panel_width;
        pixmap.draw_pixmap(
            x0 as i32,
            band as i32,
            cell.as_ref(),
            &PixmapPaint::default(),
            Transform::identity(),
            None,
        );
        if k > 0 {
            let x = x0 as f32;
            line(
                &mut pixmap,
                (x, band),
                (x, height as f32),
                1.0,
                Color::from_rgba8(200, 200, 195, 255),
            );
        }
    }
    if let Some(title) = &options.title {
        draw_text(
            &mut pixmap,
            &font,
            title,
            8.0,
            TITLE_BAND - 8.0,
            17.0,
            [20, 20, 20],
        );
    }
    Ok(pixmap)
}

/// The embedded label font.
fn font() -> Result<FontRef<'static>, RenderError> {
    FontRef::try_from_slice(dejavu::sans::regular()).map_err(|e| RenderError::Encode(e.to_string()))
}

/// A camera's orientation: fixed over a strip or an animation, so travel shows.
#[derive(Clone, Copy)]
struct View {
    right: Vec3,
    up: Vec3,
    toward_viewer: Vec3,
}

impl View {
    /// A 3/4 view of `pose`'s character whichever way the capture faces: the camera turns with
    /// its heading by `options`' azimuth and looks down by its elevation.
    fn facing(pose: &Pose, options: &FilmstripOptions) -> View {
        let heading = crate::motion::heading::heading_yaw(pose.rotations[0]);
        let (sa, ca) = (heading + options.azimuth).sin_cos();
        let (se, ce) = options.elevation.sin_cos();
        let toward_viewer = Vec3::new(sa * ce, se, ca * ce);
        let right = Vec3::Y.cross(toward_viewer).normalize();
        let up = toward_viewer.cross(right);
        View {
            right,
            up,
            toward_viewer,
        }
    }
}

/// Where a camera looks and how much it shows.
#[derive(Clone, Copy)]
struct Framing {
    /// The ground point drawn at the bottom centre of the panel (above the label band).
    centre: Vec3,
    pixels_per_metre: f32,
    /// The ground grid's half extent around `centre`, metres.
    grid_half_extent: f32,
}

/// One panel drawn into its own picture (so nothing spills into its neighbours), the camera
/// as `framing` says, the label under the character.
fn draw_cell(
    character: &Character,
    panel: &Panel,
    view: &View,
    framing: &Framing,
    options: &FilmstripOptions,
    font: &FontRef<'_>,
) -> Result<Pixmap, RenderError> {
    let mut cell = Pixmap::new(options.panel_width, options.panel_height)
        .ok_or(RenderError::Size(options.panel_width, options.panel_height))?;
    cell.fill(background());
    let camera = Camera {
        view: *view,
        centre: framing.centre,
        origin: (
            options.panel_width as f32 * 0.5,
            options.panel_height as f32 - GROUND_MARGIN,
        ),
        ppm: framing.pixels_per_metre,
        grid_half_extent: framing.grid_half_extent,
    };
    draw_grid(&mut cell, &camera, options.grid_spacing);
    draw_scene(&mut cell, &camera, character, panel);
    let w = text_width(font, &panel.label, LABEL_PX);
    draw_text(
        &mut cell,
        font,
        &panel.label,
        (options.panel_width as f32 - w) * 0.5,
        options.panel_height as f32 - 12.0,
        LABEL_PX,
        [40, 40, 40],
    );
    Ok(cell)
}

/// A filmstrip of `frames` evenly spaced frames of `clip`, as PNG bytes.
pub fn filmstrip_png(
    character: &Character,
    clip: &Clip,
    frames: usize,
    options: &FilmstripOptions,
) -> Result<Vec<u8>, RenderError> {
    let panels = clip_panels(clip, frames)?;
    encode_png(&render_panels(character, &panels, options)?)
}

/// Encodes a picture as PNG.
pub fn encode_png(pixmap: &Pixmap) -> Result<Vec<u8>, RenderError> {
    pixmap
        .encode_png()
        .map_err(|e| RenderError::Encode(e.to_string()))
}

fn paint(color: Color) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color(color);
    p.anti_alias = true;
    p
}

fn line(pixmap: &mut Pixmap, a: (f32, f32), b: (f32, f32), width: f32, color: Color) {
    let mut pb = PathBuilder::new();
    pb.move_to(a.0, a.1);
    pb.line_to(b.0, b.1);
    if let Some(path) = pb.finish() {
        let stroke = Stroke {
            width,
            line_cap: LineCap::Round,
            ..Stroke::default()
        };
        pixmap.stroke_path(&path, &paint(color), &stroke, Transform::identity(), None);
    }
}

fn draw_grid(pixmap: &mut Pixmap, camera: &Camera, spacing: f32) {
    let c = camera.centre;
    let colour = Color::from_rgba8(205, 205, 198, 255);
    let half = camera.grid_half_extent;
    let n = (half / spacing).ceil() as i32;
    let base_x = (c.x / spacing).round() * spacing;
    let base_z = (c.z / spacing).round() * spacing;
    for i in -n..=n {
        let x = base_x + i as f32 * spacing;
        let z = base_z + i as f32 * spacing;
        let (z0, z1) = (c.z - half, c.z + half);
        let (x0, x1) = (c.x - half, c.x + half);
        line(
            pixmap,
            camera.project(Vec3::new(x, 0.0, z0)),
            camera.project(Vec3::new(x, 0.0, z1)),
            1.0,
            colour,
        );
        line(
            pixmap,
            camera.project(Vec3::new(x0, 0.0, z)),
            camera.project(Vec3::new(x1, 0.0, z)),
            1.0,
            colour,
        );
    }
}

fn shade(rgb: [f32; 3], k: f32) -> Color {
    let c = |v: f32| ((v * k).clamp(0.0, 1.0) * 255.0) as u8;
    Color::from_rgba8(c(rgb[0]), c(rgb[1]), c(rgb[2]), 255)
}

/// Colour of props (a ball).
const PROP_COLOUR: [f32; 3] = [0.35, 0.33, 0.32];

/// Draws the character and the panel's props back to front.
fn draw_scene(pixmap: &mut Pixmap, camera: &Camera, character: &Character, panel: &Panel) {
    let pose = &panel.pose;
    let transforms = forward_kinematics(character, pose);
    // Shadow on the ground under the centre of the pelvis.
    let (sx, sy) = camera.project(Vec3::new(pose.root_position.x, 0.0, pose.root_position.z));
    if let Some(rect) = tiny_skia::Rect::from_xywh(sx - 30.0, sy - 6.0, 60.0, 12.0)
        && let Some(path) = PathBuilder::from_oval(rect)
    {
        let shadow = paint(Color::from_rgba8(0, 0, 0, 40));
        pixmap.fill_path(
            &path,
            &shadow,
            FillRule::Winding,
            Transform::identity(),
            None,
        );
    }
    // (depth, shape, body frame, colour) of everything, drawn far to near.
    let mut items: Vec<(f32, &Shape, Vec3, Quat, [f32; 3])> = Body::ALL
        .iter()
        .map(|&b| {
            let t = transforms[b.index()];
            let shape = &character.shapes[b.index()];
            (
                camera.depth(t.transform_point(shape.centroid())),
                shape,
                t.position,
                t.rotation,
                Body::colour(b),
            )
        })
        .chain(panel.props.iter().map(|p| {
            (
                camera.depth(p.centroid()),
                p,
                Vec3::ZERO,
                Quat::IDENTITY,
                PROP_COLOUR,
            )
        }))
        .collect();
    items.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (_, shape, position, rotation, rgb) in items {
        draw_shape(pixmap, camera, shape, position, rotation, rgb);
    }
}

fn draw_shape(
    pixmap: &mut Pixmap,
    camera: &Camera,
    shape: &Shape,
    position: Vec3,
    rotation: Quat,
    rgb: [f32; 3],
) {
    let world = |p: Vec3| position + rotation * p;
    let ppm = camera.ppm;
    match *shape {
        Shape::Capsule { a, b, radius } => {
            let (pa, pb) = (camera.project(world(a)), camera.project(world(b)));
            let w = 2.0 * radius * ppm;
            line(pixmap, pa, pb, w + 2.0, shade(rgb, 0.55));
            line(pixmap, pa, pb, w, shade(rgb, 0.95));
            let off = (-0.22 * w, -0.22 * w);
            line(
                pixmap,
                (pa.0 + off.0, pa.1 + off.1),
                (pb.0 + off.0, pb.1 + off.1),
                w * 0.35,
                shade(rgb, 1.25),
            );
        }
        Shape::Sphere { center, radius } => {
            let (cx, cy) = camera.project(world(center));
            let r = radius * ppm;
            circle(pixmap, cx, cy, r + 1.0, shade(rgb, 0.55));
            circle(pixmap, cx, cy, r, shade(rgb, 0.95));
            circle(
                pixmap,
                cx - 0.3 * r,
                cy - 0.3 * r,
                0.35 * r,
                shade(rgb, 1.2),
            );
        }
        Shape::Cuboid {
            center,
            half_extents,
        } => {
            let corner =
                |sx: f32, sy: f32, sz: f32| world(center + Vec3::new(sx, sy, sz) * half_extents);
            for axis in 0..3 {
                for sign in [-1.0f32, 1.0] {
                    let mut n = Vec3::ZERO;
                    n[axis] = sign;
                    let wn = rotation * n;
                    if wn.dot(camera.view.toward_viewer) <= 0.0 {
                        continue;
                    }
                    let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                    let mut pb = PathBuilder::new();
                    for (k, (su, sv)) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
                        .iter()
                        .enumerate()
                    {
                        let mut s = Vec3::ZERO;
                        s[axis] = sign;
                        s[u] = *su;
                        s[v] = *sv;
                        let (x, y) = camera.project(corner(s.x, s.y, s.z));
                        if k == 0 {
                            pb.move_to(x, y)
                        } else {
                            pb.line_to(x, y)
                        }
                    }
                    pb.close();
                    if let Some(path) = pb.finish() {
                        let light = 0.6 + 0.5 * wn.dot(LIGHT.normalize()).max(0.0);
                        pixmap.fill_path(
                            &path,
                            &paint(shade(rgb, light)),
                            FillRule::Winding,
                            Transform::identity(),
                            None,
                        );
                        let stroke = Stroke {
                            width: 1.0,
                            ..Stroke::default()
                        };
                        pixmap.stroke_path(
                            &path,
                            &paint(shade(rgb, 0.55)),
                            &stroke,
                            Transform::identity(),
                            None,
                        );
                    }
                }
            }
        }
    }
}

fn circle(pixmap: &mut Pixmap, x: f32, y: f32, r: f32, color: Color) {
    if let Some(path) = PathBuilder::from_circle(x, y, r.max(0.5)) {
        pixmap.fill_path(
            &path,
            &paint(color),
            FillRule::Winding,
            Transform::identity(),
            None,
        );
    }
}

fn text_width(font: &FontRef<'_>, text: &str, px: f32) -> f32 {
    let scaled = font.as_scaled(PxScale::from(px));
    text.chars()
        .map(|c| scaled.h_advance(font.glyph_id(c)))
        .sum()
}

/// Draws `text` with its baseline at `y`, starting at `x`.
fn draw_text(
    pixmap: &mut Pixmap,
    font: &FontRef<'_>,
    text: &str,
    x: f32,
    y: f32,
    px: f32,
    rgb: [u8; 3],
) {
    let scale = PxScale::from(px);
    let scaled = font.as_scaled(scale);
    let (w, h) = (pixmap.width() as i32, pixmap.height() as i32);
    let mut caret = x;
    for c in text.chars() {
        let id = font.glyph_id(c);
        let glyph = id.with_scale_and_position(scale, ab_glyph::point(caret, y));
        caret += scaled.h_advance(id);
        let Some(outlined) = font.outline_glyph(glyph) else {
            continue;
        };
        let bounds = outlined.px_bounds();
        let pixels = pixmap.pixels_mut();
        outlined.draw(|gx, gy, coverage| {
            let px = bounds.min.x as i32 + gx as i32;
            let py = bounds.min.y as i32 + gy as i32;
            if px < 0 || py < 0 || px >= w || py >= h {
                return;
            }
            let dst = &mut pixels[(py * w + px) as usize];
            let a = coverage.clamp(0.0, 1.0);
            let mix = |s: u8, d: u8| (s as f32 * a + d as f32 * (1.0 - a)).round() as u8;
            if let Some(c) = PremultipliedColorU8::from_rgba(
                mix(rgb[0], dst.red()),
                mix(rgb[1], dst.green()),
                mix(rgb[2], dst.blue()),
                255,
            ) {
                *dst = c;
            }
        });
    }
}
