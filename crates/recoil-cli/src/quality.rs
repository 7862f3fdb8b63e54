//! `recoil quality`: the reaction-quality harness (responses judged from their motion, or the
//! library clips' own measures).

use anyhow::Result;
use recoil::Library;
use recoil::render::{FilmstripOptions, Panel, encode_png, render_panels};
use recoil::runtime::ReactorConfig;
use recoil::training::quality::{
    ClipQuality, QualityConfig, ResponseQuality, Sector, failures, library_quality, run,
    sector_table, summarise, worst,
};
use recoil::training::respond::{Responder, Response};
use serde_json::json;
use std::path::Path;

/// Worst responses drawn as filmstrips.
const WORST_DRAWN: usize = 10;
/// Panels of a worst response's filmstrip.
const WORST_PANELS: usize = 16;
/// A worst response's filmstrip starts this many frames before contact ...
const STRIP_LEAD_FRAMES: usize = 3;
/// ... and spans this long after it, s.
const STRIP_SPAN_S: f32 = 2.5;

pub fn cmd_library_quality(library: &Library, json: bool) -> Result<()> {
    let clips = library_quality(library);
    let passing = clips.iter().filter(|c| c.passes).count();
    let value = json!({"clips": clips, "passing": passing, "total": clips.len(), "targets": {
        "lowest_m": recoil::training::quality::targets::CLIP_LOWEST_M,
        "turn_deg": recoil::training::quality::targets::CLIP_TURN_DEG,
        "slide_m_per_s": recoil::training::quality::targets::CLIP_SLIDE_M_PER_S,
    }});
    crate::report(json, value, || {
        let mut s = format!(
            "{passing} of {} library clips pass (floor ≥ -0.02 m, pops ≤ 25°, slide ≤ 0.04 m/s)\n{:<22} {:<8} {:>6} {:>9} {:>9} {:>8} {:>10} {:>9} {:>8}\n",
            clips.len(),
            "clip",
            "kind",
            "s",
            "lowest m",
            "median m",
            "pop °",
            "slide m/s",
            "self-pen",
            "end m/s"
        );
        for c in &clips {
            s += &clip_line(c);
        }
        s.trim_end().to_string()
    })
}

fn clip_line(c: &ClipQuality) -> String {
    format!(
        "{:<22} {:<8} {:>6.2} {:>9.3} {:>9.3} {:>8.1} {:>10.3} {:>9.3} {:>8.2} {}\n",
        c.name,
        c.kind,
        c.seconds,
        c.motion.lowest_m,
        c.median_lowest_m,
        c.motion.max_turn_deg,
        c.slide_m_per_s,
        c.motion.self_penetration_m,
        c.end_speed,
        if c.passes { "ok" } else { "FAIL" }
    )
}

pub fn cmd_quality(
    library: &Library,
    config: &QualityConfig,
    choice: &crate::Choice,
    out: Option<&Path>,
    json: bool,
) -> Result<()> {
    let reactor = ReactorConfig {
        with_exhaustive: true,
        ..ReactorConfig::default()
    };
    let responder = Responder::new(library.clone(), choice.selector(), reactor)?;
    let bar = crate::learn::bar(config.scenarios, "responses", json);
    let results = run(&responder, config, &|| bar.inc(1))?;
    bar.finish_and_clear();
    let rows: Vec<ResponseQuality> = results.iter().map(|r| r.2.clone()).collect();
    let summary = summarise(&rows);
    let worst_rows = worst(&rows, WORST_DRAWN);
    let mut drawn = Vec::new();
    if let Some(dir) = out {
        for (rank, &k) in worst_rows.iter().enumerate() {
            let (_, response, q) = &results[k];
            let file = dir.join(format!("worst_{:02}_scenario_{}.png", rank + 1, q.index));
            draw(library, response, q, &file)?;
            drawn.push(file.display().to_string());
        }
        crate::write_file(
            &dir.join("quality.json"),
            serde_json::to_string_pretty(
                &json!({"config": config, "summary": summary, "responses": rows}),
            )?
            .as_bytes(),
        )?;
    }
    let table = sector_table(&rows);
    let value = json!({
        "config": config,
        "selection": choice.name(),
        "summary": summary,
        "sectors": table.iter().map(|(s, b, st, n)| json!({"sector": s, "base": b.name(), "strategy": st, "count": n})).collect::<Vec<_>>(),
        "worst": worst_rows.iter().map(|&k| json!({"index": rows[k].index, "failures": failures(&rows[k]), "entry": rows[k].entry})).collect::<Vec<_>>(),
        "filmstrips": drawn,
        "responses": rows,
    });
    crate::report(json, value, || {
        let mut s = format!(
            "{} responses ({} missed, {} strong hits), {}\n",
            summary.responses,
            summary.misses,
            summary.strong_hits,
            choice.name()
        );
        for (name, v, t, ok) in &summary.targets {
            s += &format!(
                "  {name:<45} {v:>8.3}  target {t:>6.3}  {}\n",
                if *ok { "ok" } else { "MISSED" }
            );
        }
        s += "strategy picked per direction of the hit (count):\n";
        for base in [
            recoil::library::BaseKind::Walk,
            recoil::library::BaseKind::Idle,
        ] {
            for sector in Sector::ALL {
                let picks: Vec<String> = table
                    .iter()
                    .filter(|(se, b, _, _)| *se == sector && *b == base)
                    .map(|(_, _, st, n)| format!("{} {n}", st.name()))
                    .collect();
                s += &format!(
                    "  {:<5} from the {:<6} {}\n",
                    base.name(),
                    sector.name(),
                    picks.join(", ")
                );
            }
        }
        s += "worst responses:\n";
        for &k in &worst_rows {
            s += &format!("  {}\n", row_line(&rows[k]));
        }
        if !drawn.is_empty() {
            s += &format!(
                "  filmstrips in {}\n",
                out.map_or(String::new(), |d| d.display().to_string())
            );
        }
        s.trim_end().to_string()
    })
}

fn row_line(q: &ResponseQuality) -> String {
    format!(
        "#{} {} {} aimed at the {}, hit the {} ({:.0} N·s) from the {} → {}{} fm {:.0}: dir {:+.2} m, give {}, slide {:.2} m, low {:+.3} m, self {:.3} m, pop {:.0}°, still {:.2} s",
        q.index,
        q.base.name(),
        q.striker,
        q.target.name(),
        q.hit.map_or("-", |h| h.0.name()),
        q.hit.map_or(0.0, |h| h.1),
        q.sector.map_or("-", Sector::name),
        q.entry.as_deref().unwrap_or("-"),
        if q.mirrored { " (mirrored)" } else { "" },
        q.fm,
        q.direction_m.unwrap_or(0.0),
        q.give_m.map_or("-".to_string(), |g| format!("{g:+.2} m")),
        q.motion.foot_slide_m,
        q.motion.lowest_m,
        q.motion.self_penetration_m,
        q.motion.max_turn_deg,
        q.still_s
    )
}

/// A dense filmstrip of `response` from just before contact, panels labelled with the state.
fn draw(library: &Library, response: &Response, q: &ResponseQuality, file: &Path) -> Result<()> {
    let fps = response.motion.fps();
    let b = response.before.len();
    let poses = response.poses();
    let first = b.saturating_sub(STRIP_LEAD_FRAMES);
    let last = (b + (STRIP_SPAN_S * fps) as usize).min(poses.len() - 1);
    let panels: Vec<Panel> = (0..WORST_PANELS)
        .map(|k| {
            let f = first + (last - first) * k / (WORST_PANELS - 1);
            let state = response.states.get(f).map_or("", |s| s.name());
            Panel {
                pose: poses[f],
                label: format!("{state} {:+.2} s", (f as f32 - b as f32) / fps),
                props: response.striker.get(f).cloned().unwrap_or_default(),
            }
        })
        .collect();
    let options = FilmstripOptions {
        title: Some(row_line(q)),
        ..FilmstripOptions::default()
    };
    crate::write_file(
        file,
        &encode_png(&render_panels(&library.character, &panels, &options)?)?,
    )
}
