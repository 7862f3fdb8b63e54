//! Animated GIFs of a clip or a response: the filmstrip renderer's panels, one per frame, the
//! camera fixed in direction and gliding after the character, each frame labelled (its time, or
//! the actor's stage) over a progress bar; `gif` crate, NeuQuant colour quantisation per frame.

use super::{
    FilmstripOptions, Framing, Panel, RenderError, View, background, draw_cell, draw_text, font,
};
use crate::character::Character;
use crate::motion::{Clip, forward_kinematics};
use glam::Vec3;
use rayon::prelude::*;
use tiny_skia::{Color, Paint, Pixmap, PixmapPaint, Rect, Transform};

/// Most frames in one GIF.
pub const MAX_GIF_FRAMES: usize = 3000;

/// How a GIF looks.
#[derive(Clone, Debug, PartialEq)]
pub struct GifOptions {
    /// The picture of each frame: `panel_width` × `panel_height` pixels (plus the title band
    /// when there is a title), scale, camera angles, grid.
    pub frame: FilmstripOptions,
    /// The camera stands still, zoomed out from `frame.pixels_per_metre` as far as this to
    /// keep all the root's travel in the picture; travel that does not fit even then is
    /// followed (the camera looking at the root's mean ground position over `follow_s` either
    /// side of the frame).
    pub min_pixels_per_metre: f32,
    /// Seconds either side of a frame the following camera averages over.
    pub follow_s: f32,
    /// NeuQuant speed, 1 (best colours, slowest) to 30.
    pub quantize_speed: i32,
}

impl Default for GifOptions {
    fn default() -> Self {
        GifOptions {
            frame: FilmstripOptions {
                panel_width: 480,
                panel_height: 440,
                pixels_per_metre: 170.0,
                ..FilmstripOptions::default()
            },
            min_pixels_per_metre: 90.0,
            follow_s: 0.5,
            quantize_speed: 10,
        }
    }
}

/// Room kept around the bodies' joints in a still camera's picture (limb radii, hands, feet,
/// the top of the head), metres.
const BODY_MARGIN_M: f32 = 0.35;
/// The following camera's ground grid half extent, metres.
const FOLLOW_GRID_HALF_EXTENT: f32 = 2.5;

/// A still camera that keeps every body joint of every frame (`points`, world) in the picture,
/// zoomed out no further than `options.min_pixels_per_metre`; `None` if that is not enough.
fn still_framing(points: &[Vec3], view: &View, options: &GifOptions) -> Option<Framing> {
    let o = &options.frame;
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for r in points {
        let p = Vec3::new(r.dot(view.right), r.dot(view.up), 0.0);
        lo = lo.min(p);
        hi = hi.max(p);
    }
    let extent = hi - lo;
    let usable_height = o.panel_height as f32 - super::GROUND_MARGIN;
    let fit = ((o.panel_width as f32) / (extent.x + 2.0 * BODY_MARGIN_M))
        .min(usable_height / (extent.y + 2.0 * BODY_MARGIN_M));
    let pixels_per_metre = o.pixels_per_metre.min(fit);
    if pixels_per_metre < options.min_pixels_per_metre {
        return None;
    }
    // The ground point drawn at the bottom centre: the motion horizontally centred, its
    // lowest screen point a margin above the ground line.
    let mid_right = (lo.x + hi.x) * 0.5;
    let centre = solve_ground_point(view, mid_right, lo.y - BODY_MARGIN_M);
    let far = points
        .iter()
        .map(|r| (*r * Vec3::new(1.0, 0.0, 1.0)).distance(centre))
        .fold(0.0f32, f32::max);
    Some(Framing {
        centre,
        pixels_per_metre,
        grid_half_extent: far + FOLLOW_GRID_HALF_EXTENT,
    })
}

/// The ground point (y = 0) whose screen coordinates along `view`'s right and up are `right`
/// and `up`.
fn solve_ground_point(view: &View, right: f32, up: f32) -> Vec3 {
    // p = a·R + b·F on the ground, with F the ground direction away from the viewer: R and F
    // are orthogonal horizontal unit vectors, F·up = −sin(elevation) ≠ 0 for a camera above
    // the ground.
    let r = Vec3::new(view.right.x, 0.0, view.right.z).normalize();
    let f = Vec3::new(-view.toward_viewer.x, 0.0, -view.toward_viewer.z).normalize();
    let fu = f.dot(view.up);
    let b = if fu.abs() > 1e-6 { up / fu } else { 0.0 };
    r * right + f * b
}

/// Height of the progress bar at the bottom of each frame, pixels.
const PROGRESS_BAR_PX: f32 = 4.0;

/// Panels of `clip` resampled at `fps`, each labelled with its time.
pub fn clip_frames(clip: &Clip, fps: f32) -> Result<Vec<Panel>, RenderError> {
    if !(fps.is_finite() && fps > 0.0) {
        return Err(RenderError::Fps(fps));
    }
    let count = (clip.duration() * fps).floor() as usize + 1;
    if count > MAX_GIF_FRAMES {
        return Err(RenderError::FrameCount {
            asked: count,
            max: MAX_GIF_FRAMES,
        });
    }
    Ok((0..count)
        .map(|k| {
            let t = k as f32 / fps;
            Panel {
                pose: clip.sample(t),
                label: format!("t = {t:.2} s"),
                props: Vec::new(),
            }
        })
        .collect())
}

/// `panels` as an endlessly looping GIF played at `fps` frames per second (GIF delays are in
/// hundredths of a second; they are rounded so the total time stays exact).
pub fn render_gif(
    character: &Character,
    panels: &[Panel],
    fps: f32,
    options: &GifOptions,
) -> Result<Vec<u8>, RenderError> {
    if panels.is_empty() || panels.len() > MAX_GIF_FRAMES {
        return Err(RenderError::FrameCount {
            asked: panels.len(),
            max: MAX_GIF_FRAMES,
        });
    }
    if !(fps.is_finite() && fps > 0.0) {
        return Err(RenderError::Fps(fps));
    }
    let o = &options.frame;
    let band = if o.title.is_some() {
        super::TITLE_BAND as u32
    } else {
        0
    };
    let (width, height) = (o.panel_width, o.panel_height + band);
    if o.panel_width < 32 || o.panel_height < 32 || width > 4096 || height > 4096 {
        return Err(RenderError::Size(width, height));
    }
    let view = View::facing(&panels[0].pose, o);
    let font = font()?;
    let roots: Vec<Vec3> = panels
        .iter()
        .map(|p| p.pose.root_position * Vec3::new(1.0, 0.0, 1.0))
        .collect();
    let joints: Vec<Vec3> = panels
        .iter()
        .flat_map(|p| forward_kinematics(character, &p.pose).map(|t| t.position))
        .collect();
    let still = still_framing(&joints, &view, options);
    let window = (options.follow_s.max(0.0) * fps).round() as usize;
    let count = panels.len();
    let frames = panels
        .par_iter()
        .enumerate()
        .map(|(k, panel)| {
            let framing = still.unwrap_or_else(|| {
                let span = &roots[k.saturating_sub(window)..(k + window + 1).min(count)];
                Framing {
                    centre: span.iter().sum::<Vec3>() / span.len() as f32,
                    pixels_per_metre: options.min_pixels_per_metre,
                    grid_half_extent: FOLLOW_GRID_HALF_EXTENT,
                }
            });
            let cell = draw_cell(character, panel, &view, &framing, o, &font)?;
            let mut picture = Pixmap::new(width, height).ok_or(RenderError::Size(width, height))?;
            picture.fill(background());
            picture.draw_pixmap(
                0,
                band as i32,
                cell.as_ref(),
                &PixmapPaint::default(),
                Transform::identity(),
                None,
            );
            if let Some(title) = &o.title {
                draw_text(
                    &mut picture,
                    &font,
                    title,
                    8.0,
                    super::TITLE_BAND - 8.0,
                    15.0,
                    [20, 20, 20],
                );
            }
            let done = (k + 1) as f32 / count as f32 * width as f32;
            if let Some(bar) =
                Rect::from_xywh(0.0, height as f32 - PROGRESS_BAR_PX, done, PROGRESS_BAR_PX)
            {
                picture.fill_rect(bar, &bar_paint(), Transform::identity(), None);
            }
            Ok(picture)
        })
        .collect::<Result<Vec<_>, RenderError>>()?;
    encode(&frames, fps, options.quantize_speed)
}

/// Palette index that stands for "as in the previous frame" (transparent).
const UNCHANGED: u8 = 255;
/// Frames the palette is learnt from, evenly spaced.
const PALETTE_SAMPLE_FRAMES: usize = 8;

/// Encodes `pictures` (all the same size) with one palette learnt from a sample of them, each
/// frame after the first only the rectangle that changed, unchanged pixels transparent.
fn encode(pictures: &[Pixmap], fps: f32, speed: i32) -> Result<Vec<u8>, RenderError> {
    let (width, height) = (pictures[0].width() as usize, pictures[0].height() as usize);
    let step = pictures.len().div_ceil(PALETTE_SAMPLE_FRAMES);
    let sample: Vec<u8> = pictures
        .iter()
        .step_by(step)
        .flat_map(|p| p.data().iter().copied())
        .collect();
    let quantizer = color_quant::NeuQuant::new(speed.clamp(1, 30), UNCHANGED as usize, &sample);
    let indexed: Vec<Vec<u8>> = pictures
        .par_iter()
        .map(|p| {
            p.data()
                .chunks_exact(4)
                .map(|px| quantizer.index_of(px) as u8)
                .collect()
        })
        .collect();
    let mut palette = quantizer.color_map_rgb();
    palette.resize(3 * 256, 0);
    let mut out = Vec::new();
    let encode = |e: gif::EncodingError| RenderError::Encode(e.to_string());
    let mut encoder =
        gif::Encoder::new(&mut out, width as u16, height as u16, &palette).map_err(encode)?;
    encoder.set_repeat(gif::Repeat::Infinite).map_err(encode)?;
    // Centiseconds from the start to frame n.
    let at = |n: usize| (n as f64 * 100.0 / fps as f64).round() as u16;
    for (k, frame) in indexed.iter().enumerate() {
        let mut gif_frame = match k.checked_sub(1).map(|p| &indexed[p]) {
            None => gif::Frame {
                width: width as u16,
                height: height as u16,
                buffer: std::borrow::Cow::Borrowed(frame),
                ..gif::Frame::default()
            },
            Some(previous) => changed_rect(previous, frame, width),
        };
        gif_frame.delay = at(k + 1).saturating_sub(at(k)).max(1);
        gif_frame.dispose = gif::DisposalMethod::Keep;
        encoder.write_frame(&gif_frame).map_err(encode)?;
    }
    drop(encoder);
    Ok(out)
}

/// The part of `frame` that differs from `previous` (row-major, `width` wide), with the
/// pixels in it that did not change transparent (a 1×1 transparent frame if none did).
fn changed_rect<'a>(previous: &[u8], frame: &[u8], width: usize) -> gif::Frame<'a> {
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for (i, (a, b)) in previous.iter().zip(frame).enumerate() {
        if a != b {
            let (x, y) = (i % width, i / width);
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    let (x0, y0, x1, y1) = if x0 == usize::MAX {
        (0, 0, 0, 0)
    } else {
        (x0, y0, x1, y1)
    };
    let mut buffer = Vec::with_capacity((x1 - x0 + 1) * (y1 - y0 + 1));
    for y in y0..=y1 {
        for x in x0..=x1 {
            let i = y * width + x;
            buffer.push(if previous[i] == frame[i] {
                UNCHANGED
            } else {
                frame[i]
            });
        }
    }
    gif::Frame {
        left: x0 as u16,
        top: y0 as u16,
        width: (x1 - x0 + 1) as u16,
        height: (y1 - y0 + 1) as u16,
        transparent: Some(UNCHANGED),
        buffer: std::borrow::Cow::Owned(buffer),
        ..gif::Frame::default()
    }
}

fn bar_paint() -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color(Color::from_rgba8(90, 120, 170, 255));
    p
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Library;

    /// Frame count, delays (centiseconds) and size of a GIF.
    fn decode(bytes: &[u8]) -> (usize, Vec<u16>, (u16, u16)) {
        let mut options = gif::DecodeOptions::new();
        options.set_color_output(gif::ColorOutput::Indexed);
        let mut decoder = options.read_info(bytes).unwrap();
        let size = (decoder.width(), decoder.height());
        let mut delays = Vec::new();
        while let Some(frame) = decoder.read_next_frame().unwrap() {
            delays.push(frame.delay);
        }
        (delays.len(), delays, size)
    }

    #[test]
    fn a_clip_becomes_an_animated_gif_at_its_rate() {
        let library = Library::embedded().unwrap();
        let clip = library.clip("fall_back", false).unwrap();
        let fps = 20.0;
        let panels = clip_frames(&clip, fps).unwrap();
        let options = GifOptions {
            frame: FilmstripOptions {
                panel_width: 160,
                panel_height: 160,
                pixels_per_metre: 60.0,
                title: Some("fall_back".into()),
                ..FilmstripOptions::default()
            },
            quantize_speed: 30,
            ..GifOptions::default()
        };
        let bytes = render_gif(&library.character, &panels, fps, &options).unwrap();
        let (frames, delays, size) = decode(&bytes);
        assert_eq!(frames, panels.len());
        assert!(frames >= 20);
        assert_eq!(size, (160, 160 + super::super::TITLE_BAND as u16));
        // The delays add up to the clip's time.
        let total: u32 = delays.iter().map(|&d| d as u32).sum();
        assert_eq!(total, (frames as f32 * 100.0 / fps).round() as u32);
        // Deterministic for any thread count: the same bytes again.
        assert_eq!(
            render_gif(&library.character, &panels, fps, &options).unwrap(),
            bytes
        );
    }

    #[test]
    fn bad_rates_and_sizes_are_errors() {
        let library = Library::embedded().unwrap();
        let clip = library.clip("walk", false).unwrap();
        assert_eq!(clip_frames(&clip, 0.0).unwrap_err(), RenderError::Fps(0.0));
        assert!(clip_frames(&clip, f32::NAN).is_err());
        let panels = clip_frames(&clip, 10.0).unwrap();
        let mut options = GifOptions::default();
        options.frame.panel_width = 10_000;
        assert!(matches!(
            render_gif(&library.character, &panels, 10.0, &options),
            Err(RenderError::Size(..))
        ));
        assert!(render_gif(&library.character, &[], 10.0, &GifOptions::default()).is_err());
    }
}
