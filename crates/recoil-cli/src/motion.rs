//! The motion commands: `recoil import` (and the import behind `render --bvh`), `--list-maps`,
//! and `recoil library`.

use crate::{merge, report, report_json};
use anyhow::{Context, Result};
use recoil::library::{Library, Motion};
use recoil::motion::bvh::Bvh;
use recoil::motion::retarget::{JointMap, RetargetOptions, import};
use recoil::motion::{Clip, HeadingFrame};
use recoil::{Body, Character};
use serde_json::{Value, json};
use std::path::Path;

/// How `recoil import` (and `render --bvh`) read a file.
pub(crate) struct ImportArgs<'a> {
    pub(crate) map: Option<&'a Path>,
    pub(crate) scale: Option<f32>,
    pub(crate) strict: bool,
    /// Clean the result as the library's clips are ([`recoil::motion::clean::clean_clip`]).
    pub(crate) clean: bool,
}

/// What [`import_file`] read and how.
pub(crate) struct Imported {
    pub(crate) clip: Clip,
    /// What reading forgave (each also printed on stderr as one `recoil: warning:` line).
    pub(crate) warnings: Vec<String>,
    /// The map used: the file given, a built-in's name, or `character` (recoil's own
    /// skeleton).
    pub(crate) map: String,
    /// How faithfully the retarget followed the source (none for recoil's own skeleton).
    pub(crate) check: Option<recoil::motion::retarget::RetargetCheck>,
}

/// `file` retargeted onto `character` (without `--map`: through the built-in map that fits
/// it, named on stderr).
pub(crate) fn import_file(
    character: &Character,
    file: &Path,
    args: &ImportArgs,
) -> Result<Imported> {
    use recoil::motion::retarget::{MapChoice, detect_map};
    let bvh = Bvh::from_file_with(file, args.strict)?;
    let warnings: Vec<String> = bvh.warnings.iter().map(|w| w.to_string()).collect();
    for w in &warnings {
        eprintln!("recoil: warning: {w}");
    }
    let (map, used) = match args.map {
        Some(m) => {
            let text = std::fs::read_to_string(m)
                .with_context(|| format!("cannot read joint map {}", m.display()))?;
            (
                Some(JointMap::from_toml(&text, &m.display().to_string())?),
                m.display().to_string(),
            )
        }
        None => match detect_map(&bvh).with_context(|| file.display().to_string())? {
            MapChoice::CharacterSkeleton => (None, "character".to_string()),
            MapChoice::Builtin { name, map } => (Some(map), name.to_string()),
        },
    };
    let name = file
        .file_stem()
        .map_or("imported".into(), |s| s.to_string_lossy().into_owned());
    let options = RetargetOptions {
        scale: args.scale,
        ..RetargetOptions::default()
    };
    let mut clip = import(&bvh, map.as_ref(), character, &options, &name)
        .with_context(|| file.display().to_string())?;
    if args.clean {
        let config = recoil::motion::clean::CleanConfig::default();
        clip = recoil::motion::clean::clean_clip(&clip, character, &config)?.0;
    }
    if args.map.is_none() && used != "character" {
        eprintln!("recoil: no --map given: the built-in '{used}' map fits");
    }
    let check = match &map {
        Some(m) => Some(recoil::motion::retarget::check_retarget(
            &bvh, m, character, &options, &clip,
        )?),
        None => None,
    };
    if let Some(a) = check.as_ref().map(|c| &c.axes)
        && a.from == recoil::motion::retarget::AxesFrom::Motion
    {
        eprintln!(
            "recoil: the rest skeleton is not a standing pose: axes from the motion (up {}, forward {})",
            a.up, a.forward
        );
    }
    Ok(Imported {
        clip,
        warnings,
        map: used,
        check,
    })
}

/// `recoil import --list-maps`.
pub(crate) fn cmd_list_maps(json: bool) -> Result<()> {
    let maps = recoil::motion::retarget::BUILTIN_MAPS;
    let value = json!({"maps": maps.iter().map(|m| json!({"name": m.name, "covers": m.covers})).collect::<Vec<_>>()});
    report(json, value, || {
        maps.iter()
            .map(|m| format!("{:<10} {}", m.name, m.covers))
            .collect::<Vec<_>>()
            .join("\n")
    })
}

pub(crate) fn cmd_import(
    character: &Character,
    file: &Path,
    args: &ImportArgs,
    out: &Path,
    json: bool,
) -> Result<()> {
    let Imported {
        clip,
        warnings,
        map,
        check,
    } = import_file(character, file, args)?;
    crate::write_motion(out, &clip, character)?;
    let value = json!({
        "input": file.display().to_string(),
        "output": out.display().to_string(),
        "map": map,
        "clip": clip_json(&clip),
        "warnings": warnings,
        "check": check,
        "axes": check.as_ref().map(|c| &c.axes),
    });
    report(json, value, || {
        let mut line = format!(
            "wrote {} ({} frames at {} fps, {:.2} s)",
            out.display(),
            clip.frame_count(),
            clip.fps(),
            clip.duration()
        );
        if let Some(c) = &check
            && let Some(worst) = c
                .bones
                .iter()
                .max_by(|a, b| a.median_deg.total_cmp(&b.median_deg))
        {
            line += &format!(
                "; self-check: worst bone {} (median {:.1}°, max {:.1}° off the source), root height correlation {}",
                worst.bone,
                worst.median_deg,
                worst.max_deg,
                c.root_height_correlation
                    .map_or("- (still)".to_string(), |r| format!("{r:.2}"))
            );
        }
        line
    })
}

/// Frames, fps, duration and root travel (metres; forward and lateral in the first frame's
/// heading frame) of a clip.
pub(crate) fn clip_json(clip: &Clip) -> Value {
    let first = clip.poses()[0];
    let travel = clip.root_travel();
    let local =
        HeadingFrame::from_root(first.root_position, first.rotations[0]).to_local_vector(travel);
    json!({
        "name": clip.name,
        "frames": clip.frame_count(),
        "fps": clip.fps(),
        "duration_s": clip.duration(),
        "root_travel_m": travel.length(),
        "travel_forward_m": local.z,
        "travel_lateral_m": local.x,
    })
}

pub(crate) fn motion_json(m: &Motion) -> Value {
    merge(
        clip_json(&m.clip),
        json!({"name": m.name, "kind": m.kind, "file": m.file, "span_s": m.span_s}),
    )
}

pub(crate) fn character_json(c: &Character) -> Value {
    let bodies: Vec<Value> = Body::ALL
        .iter()
        .map(|&b| {
            let i = b.index();
            let m = &c.mass_properties[i];
            json!({
                "body": b.name(),
                "joint": b.joint_name(),
                "parent": b.parent().map(Body::name),
                "joint_offset_m": c.joint_offsets[i],
                "shape": c.shapes[i],
                "mass_kg": m.mass,
                "center_of_mass_m": m.center_of_mass,
                "inertia_kg_m2": [m.inertia.x_axis, m.inertia.y_axis, m.inertia.z_axis],
                "limits_rad": {"min": c.limits[i].min, "max": c.limits[i].max},
            })
        })
        .collect();
    json!({
        "total_mass_kg": c.total_mass(),
        "height_m": c.height,
        "leg_length_m": c.leg_length,
        "degrees_of_freedom": 6 + 3 * (recoil::BODY_COUNT - 1),
        "bodies": bodies,
    })
}

pub(crate) fn cmd_library(library: &Library, character: bool, json: bool) -> Result<()> {
    let entries: Vec<Value> = library
        .entries
        .iter()
        .map(|e| {
            merge(
                clip_json(&e.clip),
                json!({"name": e.name, "strategy": e.strategy, "mirrored": e.mirrored, "file": e.file, "span_s": e.span_s}),
            )
        })
        .collect();
    let mut listing = json!({
        "entries": entries,
        "base_motions": library.base_motions.iter().map(motion_json).collect::<Vec<_>>(),
        "opponent_motions": library.opponent_motions.iter().map(motion_json).collect::<Vec<_>>(),
    });
    if character {
        listing["character"] = character_json(&library.character);
    }
    if json {
        return report_json(listing);
    }
    use std::fmt::Write;
    let mut text = String::new();
    writeln!(
        text,
        "{:<18} {:<14} {:<8} {:>6} {:>5} {:>7} {:>8} {:>8}",
        "entry", "strategy", "mirrored", "frames", "fps", "dur s", "fwd m", "side m"
    )?;
    for e in &listing["entries"].as_array().cloned().unwrap_or_default() {
        writeln!(
            text,
            "{:<18} {:<14} {:<8} {:>6} {:>5} {:>7.2} {:>8.2} {:>8.2}",
            e["name"].as_str().unwrap_or(""),
            e["strategy"].as_str().unwrap_or(""),
            if e["mirrored"].as_bool().unwrap_or(false) {
                "yes"
            } else {
                "no"
            },
            e["frames"],
            e["fps"],
            e["duration_s"].as_f64().unwrap_or(0.0),
            e["travel_forward_m"].as_f64().unwrap_or(0.0),
            e["travel_lateral_m"].as_f64().unwrap_or(0.0),
        )?;
    }
    for (title, key) in [
        ("base motion", "base_motions"),
        ("opponent motion", "opponent_motions"),
    ] {
        for m in listing[key].as_array().cloned().unwrap_or_default() {
            writeln!(
                text,
                "{title}: {} ({}), {} frames at {} fps, {:.2} s, travels {:.2} m",
                m["name"].as_str().unwrap_or(""),
                m["kind"].as_str().unwrap_or("opponent"),
                m["frames"],
                m["fps"],
                m["duration_s"].as_f64().unwrap_or(0.0),
                m["root_travel_m"].as_f64().unwrap_or(0.0),
            )?;
        }
    }
    if character {
        let c = &library.character;
        writeln!(
            text,
            "\ncharacter: {:.2} m tall, {:.1} kg, 39 joint DOF + 6 root DOF",
            c.height,
            c.total_mass()
        )?;
        writeln!(
            text,
            "{:<12} {:<11} {:>8} {:>26}",
            "body", "joint", "mass kg", "inertia diag kg·m²"
        )?;
        for b in Body::ALL {
            let m = &c.mass_properties[b.index()];
            writeln!(
                text,
                "{:<12} {:<11} {:>8.2} {:>8.4} {:>8.4} {:>8.4}",
                b.name(),
                b.joint_name(),
                m.mass,
                m.inertia.x_axis.x,
                m.inertia.y_axis.y,
                m.inertia.z_axis.z
            )?;
        }
    }
    report(false, Value::Null, || text.trim_end().to_string())
}
