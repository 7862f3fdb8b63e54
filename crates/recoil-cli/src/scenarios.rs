//! The scenario commands: `simulate`, `stress`, `respond` / `demo` and `bench` — each plays
//! scenarios on the runtime through `recoil::training::respond` and reports.

use crate::{Choice, merge, report, write_file, write_motion};
use anyhow::{Context, Result};
use recoil::Library;
use recoil::motion::Clip;
use recoil::physics::Impact;
use recoil::physics::simulate::{DEFAULT_SECONDS_AFTER_CONTACT, Scenario};
use recoil::render::gif::{GifOptions, render_gif};
use recoil::render::{FilmstripOptions, clip_panels, encode_png, render_panels};
use recoil::training::respond::{Responder, stress};
use serde_json::{Value, json};
use std::path::Path;

/// Panels in `recoil simulate`'s filmstrip.
const SIMULATION_PANELS: usize = 8;

pub fn cmd_simulate(
    library: &Library,
    scenario: &Scenario,
    seconds: f32,
    out: &Path,
    json: bool,
) -> Result<()> {
    let impact = scenario.impact;
    let sim = Responder::ragdoll_only(library.clone())?.simulate(scenario, seconds)?;
    let clip = sim.clip("simulation")?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    write_motion(&out.join("track.bvh"), &clip, &library.character)?;
    let striker = match impact {
        Impact::Ball(ball) => format!("{:.0} kg ball at {:.1} m/s", ball.mass, ball.speed),
        Impact::Opponent(_) => "the opponent's punch".to_string(),
    };
    let title = match sim.impact {
        Some(i) => format!(
            "{striker} hits the {} ({:.0} N·s)",
            i.body.name(),
            i.impulse_ns
        ),
        None => format!("{striker} misses"),
    };
    let options = FilmstripOptions {
        title: Some(title.clone()),
        ..FilmstripOptions::default()
    };
    // Panels evenly over the clip, the ball drawn where it is; times from the launch.
    let mut panels = clip_panels(&clip, SIMULATION_PANELS)?;
    let last = clip.frame_count() - 1;
    for (k, panel) in panels.iter_mut().enumerate() {
        let frame = (k * last).div_ceil(SIMULATION_PANELS - 1).min(last);
        panel.pose = clip.poses()[frame];
        panel.label = format!("t = {:.2} s", frame as f32 / clip.fps());
        panel.props = sim.striker_path.get(frame).cloned().unwrap_or_default();
    }
    let png = encode_png(&render_panels(&library.character, &panels, &options)?)?;
    write_file(&out.join("filmstrip.png"), &png)?;
    let impact = sim
        .impact
        .map(|i| json!({"time_s": i.time_s, "body": i.body.name(), "impulse_ns": i.impulse_ns}));
    let value = json!({
        "impact": impact,
        "track_frames": sim.track.frames.len(),
        "max_body_speed": sim.track.max_body_speed(),
        "health": sim.health,
        "scenario": scenario,
        "output": out.display().to_string(),
    });
    report(json, value, || {
        format!(
            "{title}; {} frames simulated after contact, fastest body {:.1} m/s; wrote {}/track.bvh and filmstrip.png",
            sim.track.frames.len(),
            sim.track.max_body_speed(),
            out.display()
        )
    })
}

pub fn cmd_stress(library: &Library, impacts: usize, seed: u64, json: bool) -> Result<()> {
    let bar = indicatif::ProgressBar::new(impacts as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} impacts, {elapsed} elapsed, {eta} left",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    if json {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let start = std::time::Instant::now();
    let responder = Responder::ragdoll_only(library.clone())?;
    let r = stress(
        &responder,
        impacts,
        DEFAULT_SECONDS_AFTER_CONTACT,
        &|i| recoil::training::scenario::random_scenario(library, seed, i),
        &|| bar.inc(1),
    )?;
    bar.finish_and_clear();
    let mut value = serde_json::to_value(r)?;
    value["wall_s"] = json!(start.elapsed().as_secs_f64());
    report(json, value, || {
        format!(
            "{} impacts: {} hits, {} misses, {} NaN, {} explosions, {} sunk; fastest body {:.1} m/s, widest joint gap {:.1} mm, lowest point {:.1} mm; physics {:.2} ms per simulated second; {:.1} s wall",
            r.impacts,
            r.hits,
            r.misses,
            r.nan,
            r.explosions,
            r.sunk,
            r.max_body_speed,
            r.max_joint_separation * 1000.0,
            r.lowest_point * 1000.0,
            r.physics_ms_per_sim_s,
            start.elapsed().as_secs_f64()
        )
    })
}

pub fn cmd_respond(
    library: &Library,
    scenario: &Scenario,
    choice: &Choice,
    out: &Path,
    json: bool,
) -> Result<()> {
    use recoil::runtime::ReactorConfig;
    let config = ReactorConfig {
        with_exhaustive: true,
        ..ReactorConfig::default()
    };
    let responder = Responder::new(library.clone(), choice.selector(), config)?;
    let response = responder.respond(scenario)?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let fps = response.motion.fps();
    let whole = Clip::new("response", fps, response.poses())?;
    write_motion(&out.join("response.bvh"), &whole, &library.character)?;
    write_motion(&out.join("response.glb"), &whole, &library.character)?;
    let Some(reaction) = &response.reaction else {
        let value = json!({"impact": null, "entry": null});
        write_file(
            &out.join("report.json"),
            serde_json::to_string_pretty(&value)?.as_bytes(),
        )?;
        return report(json, value, || "the ball missed: no reaction".to_string());
    };
    let impact = response
        .impact
        .map(|i| (i.body.name(), i.impulse_ns))
        .unwrap_or(("none", 0.0));
    // Filmstrip: before, impact, simulation, blend, clip, recovery, back on the base motion;
    // each panel labelled with the actor's state there.
    let b = response.before.len();
    let (blend_start, blend_end) = response.blend_frames;
    let last = whole.frame_count() - 1;
    let state = |f: usize| response.states.get(f).copied();
    let recovery = (b..=last)
        .find(|&f| state(f) == Some(recoil::runtime::ActorState::Recovery))
        .unwrap_or(last);
    let picks = [
        0,
        b / 2,
        b,
        b + blend_start / 2,
        b + blend_start,
        b + blend_end,
        (b + blend_end + recovery) / 2,
        recovery,
        last,
    ];
    let panels: Vec<recoil::render::Panel> = picks
        .iter()
        .map(|&f| {
            let f = f.min(last);
            let name = if f == b {
                "impact"
            } else {
                state(f).map_or("", |s| s.name())
            };
            recoil::render::Panel {
                pose: whole.poses()[f],
                label: format!("{name} {:.2} s", f as f32 / fps),
                props: response.striker.get(f).cloned().unwrap_or_default(),
            }
        })
        .collect();
    let title = format!(
        "hit on the {} ({:.0} N·s) → {}{} ({})",
        impact.0,
        impact.1,
        reaction.name,
        if reaction.mirrored { ", mirrored" } else { "" },
        reaction.strategy.name()
    );
    let options = FilmstripOptions {
        title: Some(title.clone()),
        ..FilmstripOptions::default()
    };
    write_file(
        &out.join("filmstrip.png"),
        &encode_png(&render_panels(&library.character, &panels, &options)?)?,
    )?;
    // The GIF: every frame, labelled with its stage.
    let frames: Vec<recoil::render::Panel> = (0..=last)
        .map(|f| recoil::render::Panel {
            pose: whole.poses()[f],
            label: format!(
                "{} {:.2} s",
                if f == b {
                    "impact"
                } else {
                    state(f).map_or("", |s| s.stage())
                },
                f as f32 / fps
            ),
            props: response.striker.get(f).cloned().unwrap_or_default(),
        })
        .collect();
    let mut gif_options = GifOptions::default();
    gif_options.frame.title = Some(title.clone());
    write_file(
        &out.join("response.gif"),
        &render_gif(&library.character, &frames, fps, &gif_options)?,
    )?;
    let ex = reaction.exhaustive;
    let regret = ex.map(|e| {
        if e.error > 0.0 {
            reaction.error / e.error - 1.0
        } else {
            0.0
        }
    });
    let t = response.timings;
    let names = library.entry_names();
    let value = json!({
        "impact": response.impact.map(|i| json!({"time_s": i.time_s, "body": i.body.name(), "impulse_ns": i.impulse_ns})),
        "entry": reaction.name,
        "mirrored": reaction.mirrored,
        "strategy": reaction.strategy,
        "fs": reaction.fs,
        "fm": reaction.fm,
        "error": reaction.error,
        "exhaustive": ex.map(|e| {
            let entry = &library.entries[e.clip];
            json!({"entry": entry.name, "mirrored": entry.mirrored, "fs": e.fs, "fm": e.fm, "error": e.error})
        }),
        "regret": regret,
        "selection": choice.name(),
        "widened": reaction.widened,
        "votes": reaction.votes.iter().take(5).map(|(k, v)| json!({"entry": names[*k], "votes": v})).collect::<Vec<_>>(),
        "timings_ms": {"physics": t.physics, "features": t.features, "classify": t.classify, "align": t.align, "blend": t.blend, "total": t.total, "exhaustive": t.exhaustive},
        "frames": whole.frame_count(),
    });
    write_file(
        &out.join("report.json"),
        serde_json::to_string_pretty(&value)?.as_bytes(),
    )?;
    report(json, value, || {
        format!(
            "{title}\n  aligned at fs {:.1}, fm {:.1} (D {:.3}); exhaustive optimum {} (D {:.3}), regret {:+.1} %\n  timings: physics {:.1} ms, features {:.2} ms, classify {:.3} ms, align {:.2} ms, blend {:.2} ms, total {:.1} ms\n  wrote {}/response.bvh, response.glb, response.gif, filmstrip.png, report.json",
            reaction.fs,
            reaction.fm,
            reaction.error,
            ex.map_or("-".to_string(), |e| format!(
                "{}{} at fs {}, fm {}",
                library.entries[e.clip].name,
                if library.entries[e.clip].mirrored {
                    " (mirrored)"
                } else {
                    ""
                },
                e.fs,
                e.fm
            )),
            ex.map_or(0.0, |e| e.error),
            regret.unwrap_or(0.0) * 100.0,
            t.physics,
            t.features,
            t.classify,
            t.align,
            t.blend,
            t.total,
            out.display()
        )
    })
}

pub fn cmd_bench(
    library: &Library,
    scenarios: usize,
    seed: u64,
    distribution: &recoil::training::scenario::ScenarioDistribution,
    choice: &Choice,
    json: bool,
) -> Result<()> {
    let responder = Responder::new(
        library.clone(),
        choice.selector(),
        recoil::runtime::ReactorConfig::default(),
    )?;
    let bar = indicatif::ProgressBar::new(scenarios as u64);
    if json {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let mut rows = Vec::new();
    for i in 0..scenarios as u64 {
        let scenario = distribution.sample(library, seed, i);
        if let Some(c) = responder.compare_searches(&scenario)? {
            rows.push(c);
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let summary = |rows: &[&recoil::training::respond::SearchComparison]| {
        serde_json::to_value(recoil::training::respond::summarise(rows)).unwrap_or(Value::Null)
    };
    let mut strategies: Vec<_> = rows.iter().map(|r| r.strategy).collect();
    strategies.sort();
    strategies.dedup();
    let per_strategy: Vec<Value> = strategies
        .iter()
        .map(|s| {
            let subset: Vec<_> = rows.iter().filter(|r| r.strategy == *s).collect();
            merge(json!({"strategy": s}), summary(&subset))
        })
        .collect();
    let all: Vec<_> = rows.iter().collect();
    let value = json!({"scenarios": scenarios, "selection": choice.name(), "hits": rows.len(), "per_strategy": per_strategy, "overall": summary(&all)});
    report(json, value.clone(), || {
        let mut text = format!(
            "{:<14} {:>4} {:>14} {:>14} {:>9} {:>9}\n",
            "strategy", "n", "exhaustive ms", "optimised ms", "speed-up", "regret"
        );
        for row in value["per_strategy"]
            .as_array()
            .into_iter()
            .flatten()
            .chain(std::iter::once(&value["overall"]))
        {
            text += &format!(
                "{:<14} {:>4} {:>14.2} {:>14.3} {:>8.0}× {:>8.1}%\n",
                row["strategy"].as_str().unwrap_or("overall"),
                row["n"],
                row["exhaustive_ms_median"].as_f64().unwrap_or(0.0),
                row["optimised_ms_median"].as_f64().unwrap_or(0.0),
                row["speedup_median"].as_f64().unwrap_or(0.0),
                row["regret_median"].as_f64().unwrap_or(0.0) * 100.0
            );
        }
        text += &format!(
            "regret p95 {:.1} %, whole response (physics included) median {:.1} ms; {} of {} scenarios hit",
            value["overall"]["regret_p95"].as_f64().unwrap_or(0.0) * 100.0,
            value["overall"]["response_ms_median"]
                .as_f64()
                .unwrap_or(0.0),
            rows.len(),
            scenarios
        );
        text
    })
}
