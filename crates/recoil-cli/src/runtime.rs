//! `recoil crowd`: the runtime's crowd benchmark.

use anyhow::{Result, bail};
use recoil::Library;
use recoil::runtime::{DefaultSelector, Reactor};
use recoil::training::crowd::{CrowdConfig, crowd, crowd_side_by_side};
use std::sync::Arc;

/// Most actors `recoil crowd` accepts (the stage's own cap may be lower).
const MAX_CROWD: usize = 100_000;

pub fn cmd_crowd(
    library: &Library,
    config: &CrowdConfig,
    threads: Option<usize>,
    against: Option<&str>,
    json: bool,
) -> Result<()> {
    if config.actors == 0 || config.actors > MAX_CROWD {
        bail!(
            "--actors {} is out of range (1 to {MAX_CROWD})",
            config.actors
        );
    }
    if !(config.seconds.is_finite() && config.seconds > 0.0 && config.seconds <= 3600.0) {
        bail!("--seconds {} is out of range (0 to 3600)", config.seconds);
    }
    if !(config.hit_rate.is_finite() && (0.0..=60.0).contains(&config.hit_rate)) {
        bail!(
            "--hit-rate {} is out of range (0 to 60 per actor per second)",
            config.hit_rate
        );
    }
    let threads = threads.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    if threads == 0 || threads > 256 {
        bail!("--threads {threads} is out of range (1 to 256)");
    }
    let reactor = Arc::new(Reactor::with_default_model(library.clone())?);
    let other = match against {
        None => None,
        Some(setting) => {
            let Some((key, value)) = setting.split_once('=') else {
                bail!("--against {setting}: expected SETTING=VALUE");
            };
            let (key, value) = (key.trim(), value.trim());
            let config = reactor.config.with_setting(key, value)?;
            let selector = Box::new(DefaultSelector::new(1)?);
            let other = Reactor::new(library.clone(), selector, config)?;
            Some((key, value, Arc::new(other)))
        }
    };
    let frames = (config.seconds * config.frame_hz).round() as u64;
    let bar = if json {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(frames).with_style(indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} frames {per_sec} eta {eta}",
        )?)
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    let progress = || bar.inc(1);
    let (report, side) = match &other {
        None => (pool.install(|| crowd(reactor, config, &progress))?, None),
        Some((key, value, other)) => {
            let other = Arc::clone(other);
            let (report, side) =
                pool.install(|| crowd_side_by_side(reactor, other, config, &progress))?;
            (report, Some((*key, *value, side)))
        }
    };
    bar.finish_and_clear();
    let mut value = serde_json::to_value(&report)?;
    value["threads"] = threads.into();
    if let Some((key, setting, side)) = &side {
        let mut against = serde_json::to_value(side)?;
        against["setting"] = (*key).into();
        against["value"] = (*setting).into();
        value["against"] = against;
    }
    let against_line = side.as_ref().map_or(String::new(), |(key, setting, side)| {
        format!(
            "\n  side by side with {key}={setting}: its frames took {:.3} s beside {:.3} s, ratio {:.3}; {} (pose hash {})",
            side.other_seconds,
            side.seconds,
            side.ratio,
            if side.same_bits { "the same bits" } else { "other bits" },
            side.pose_hash
        )
    });
    crate::report(json, value, || {
        format!(
            "{} actors, {} s at {} Hz on {threads} thread(s): real-time factor {:.2}\n  frame {:.2} ms p50, {:.2} ms p99 (60 Hz frame: 16.7 ms)\n  per-hit spike {:.2} ms p50, {:.2} ms p99 ({:.2} of a frame)\n  physics {:.2} ms per actor per simulated second (wall; the live world's steps {:.2}, the look-aheads beside them {:.2}); reacting {:.0} % of the time\n  hits {}, repeat hits {}, decisions {} ({} failed), got up {}, back to base {}, NaN {}, explosions {}, dropped {:.2} s\n  floating (raised over {:.0} cm): {} actor-frames ({:.2} %)\n  largest turn in a clip frame, reacting, from {:.1} s after a contact: p99 {:.1}°, over {:.0}° in {} actor-frames\n  standing on the head in the lookahead or blend: {} actor-frames\n  pose hash {}{against_line}",
            report.actors,
            report.seconds,
            config.frame_hz,
            report.real_time_factor,
            report.frame_ms_p50,
            report.frame_ms_p99,
            report.hit_ms_p50,
            report.hit_ms_p99,
            report.hit_ms_p99 / (1000.0 / config.frame_hz as f64),
            report.physics_ms_per_actor_s,
            report.live_physics_ms_per_actor_s,
            report.foresight_ms_per_actor_s,
            report.reacting_share * 100.0,
            report.stats.hits,
            report.stats.rehits,
            report.stats.decisions,
            report.stats.decision_failures,
            report.stats.got_up,
            report.stats.returned_to_base,
            report.nan,
            report.explosions,
            report.stats.dropped_s,
            recoil::training::crowd::FLOAT_RAISE_M * 100.0,
            report.float_frames,
            report.float_frames as f64 * 100.0
                / (report.frames as f64 * report.actors as f64).max(1.0),
            recoil::training::quality::POP_FROM_S,
            report.turn_p99_deg,
            recoil::training::crowd::POP_DEG,
            report.pop_frames,
            report.inverted_frames,
            report.pose_hash
        )
    })
}
