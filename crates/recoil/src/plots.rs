//! Plots of the experiments (plotters, drawn into memory, PNG by tiny-skia): the accuracy
//! table as bars and the paper's Figure 3, pairwise feature scatter coloured by label.

use crate::render::RenderError;
use plotters::prelude::*;
use std::sync::Once;

/// Plot size, pixels.
pub const PLOT_SIZE: (u32, u32) = (900, 560);
/// One scatter panel's size, pixels.
pub const SCATTER_PANEL: u32 = 420;

static FONT: Once = Once::new();

fn register_font() {
    FONT.call_once(|| {
        // The bundled DejaVu Sans is a valid font; if registering it failed, text would be
        // missing from the plot, not wrong.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

fn err(e: impl std::fmt::Display) -> RenderError {
    RenderError::Encode(e.to_string())
}

/// An RGB buffer as PNG.
fn png(rgb: &[u8], (w, h): (u32, u32)) -> Result<Vec<u8>, RenderError> {
    let mut pixmap = tiny_skia::Pixmap::new(w, h).ok_or_else(|| err("empty plot"))?;
    for (px, c) in pixmap.pixels_mut().iter_mut().zip(rgb.chunks_exact(3)) {
        *px = tiny_skia::PremultipliedColorU8::from_rgba(c[0], c[1], c[2], 255)
            .ok_or_else(|| err("bad pixel"))?;
    }
    crate::render::encode_png(&pixmap)
}

/// Colour of series `i`.
pub fn series_color(i: usize) -> RGBColor {
    let c = Palette99::pick(i).to_rgba();
    RGBColor(c.0, c.1, c.2)
}

/// Grouped bars: `groups` along x, one bar per series (values 0–1, shown in %).
pub fn bars_png(
    title: &str,
    groups: &[String],
    series: &[(String, Vec<f64>)],
) -> Result<Vec<u8>, RenderError> {
    register_font();
    let mut buf = vec![255u8; (PLOT_SIZE.0 * PLOT_SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, PLOT_SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let n = groups.len().max(1);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(16)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..n as f64, 0.0..108.0)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(0)
            .y_desc("%")
            .draw()
            .map_err(err)?;
        // Group names above each group (plotters places numeric x labels itself).
        chart
            .draw_series(groups.iter().enumerate().map(|(g, name)| {
                Text::new(name.clone(), (g as f64 + 0.12, 104.0), ("sans-serif", 16))
            }))
            .map_err(err)?;
        let k = series.len().max(1) as f64;
        let width = 0.8 / k;
        for (s, (name, values)) in series.iter().enumerate() {
            let color = series_color(s);
            chart
                .draw_series(values.iter().enumerate().map(|(g, v)| {
                    let x0 = g as f64 + 0.1 + s as f64 * width;
                    Rectangle::new([(x0, 0.0), (x0 + width * 0.9, v * 100.0)], color.filled())
                }))
                .map_err(err)?
                .label(name.clone())
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 10, y + 5)], color.filled())
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
        root.present().map_err(err)?;
    }
    png(&buf, PLOT_SIZE)
}

/// The paper's Figure 3: for each pair of `names`, a scatter of `points` (one value per name)
/// coloured by class (index into `classes`), side by side.
pub fn scatter_png(
    names: &[String],
    points: &[(Vec<f32>, usize)],
    classes: &[String],
) -> Result<Vec<u8>, RenderError> {
    register_font();
    let pairs: Vec<(usize, usize)> = (0..names.len())
        .flat_map(|a| (a + 1..names.len()).map(move |b| (a, b)))
        .collect();
    let size = (
        SCATTER_PANEL * pairs.len().max(1) as u32,
        SCATTER_PANEL + 60,
    );
    let mut buf = vec![255u8; (size.0 * size.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (plots, legend) = root.split_vertically(SCATTER_PANEL);
        let panels = plots.split_evenly((1, pairs.len().max(1)));
        for (panel, &(a, b)) in panels.iter().zip(&pairs) {
            let range = |i: usize| {
                let (lo, hi) = points
                    .iter()
                    .fold((f32::INFINITY, f32::NEG_INFINITY), |m, p| {
                        (m.0.min(p.0[i]), m.1.max(p.0[i]))
                    });
                let pad = ((hi - lo) * 0.05).max(1e-3);
                (lo - pad) as f64..(hi + pad) as f64
            };
            let mut chart = ChartBuilder::on(panel)
                .margin(10)
                .x_label_area_size(36)
                .y_label_area_size(46)
                .build_cartesian_2d(range(a), range(b))
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc(names[a].as_str())
                .y_desc(names[b].as_str())
                .draw()
                .map_err(err)?;
            chart
                .draw_series(points.iter().map(|(v, c)| {
                    Circle::new((v[a] as f64, v[b] as f64), 2, series_color(*c).filled())
                }))
                .map_err(err)?;
        }
        for (i, c) in classes.iter().enumerate() {
            let x = 20 + (i as i32 % 6) * 200;
            let y = 15 + (i as i32 / 6) * 20;
            legend
                .draw(&Circle::new((x, y), 5, series_color(i).filled()))
                .map_err(err)?;
            legend
                .draw(&Text::new(c.clone(), (x + 10, y - 7), ("sans-serif", 14)))
                .map_err(err)?;
        }
        root.present().map_err(err)?;
    }
    png(&buf, size)
}
