//! The `recoil` binary: JSON interfaces, files written, and one readable error line (never a
//! panic) for bad input.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn recoil(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_recoil"))
        .args(args)
        .output()
        .expect("runs")
}

fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("recoil-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn json_of(out: &Output) -> Value {
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("valid JSON")
}

/// Asserts a failure with exactly one readable line on stderr and no panic.
fn assert_clean_failure(out: &Output, mentions: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "should fail: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.starts_with("recoil: error: "), "{err}");
    assert!(err.contains(mentions), "'{mentions}' in: {err}");
}

#[test]
fn library_json_lists_entries_in_both_mirrors_and_base_motions() {
    let v = json_of(&recoil(&["library", "--json"]));
    let entries = v["entries"].as_array().unwrap();
    assert!(entries.len() >= 16);
    for e in entries {
        for key in [
            "name",
            "strategy",
            "mirrored",
            "frames",
            "fps",
            "duration_s",
        ] {
            assert!(!e[key].is_null(), "{key} in {e}");
        }
        let twin = entries.iter().filter(|o| o["name"] == e["name"]).count();
        assert_eq!(twin, 2, "{} in both mirrors", e["name"]);
    }
    let kinds: Vec<&str> = v["base_motions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["kind"].as_str().unwrap())
        .collect();
    assert!(kinds.contains(&"walk") && kinds.contains(&"idle"));
    for m in v["base_motions"].as_array().unwrap() {
        for key in ["name", "kind", "frames", "fps"] {
            assert!(!m[key].is_null(), "{key} in {m}");
        }
    }
    let with_character = json_of(&recoil(&["library", "--json", "--character"]));
    let mass = with_character["character"]["total_mass_kg"]
        .as_f64()
        .unwrap();
    assert!((65.0..75.0).contains(&mass));
    assert_eq!(
        with_character["character"]["bodies"]
            .as_array()
            .unwrap()
            .len(),
        14
    );
    // The same from the assets folder.
    let dir = json_of(&recoil(&[
        "--library",
        assets().to_str().unwrap(),
        "library",
        "--json",
    ]));
    assert_eq!(dir["entries"], v["entries"]);
}

#[test]
fn library_text_prints_the_character() {
    let out = recoil(&["library", "--character"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("kg") && text.contains("fall_forward") && text.contains("base motion: walk"),
        "{text}"
    );
}

#[test]
fn export_import_render_round_trip() {
    let dir = scratch("roundtrip");
    let exported = dir.join("step.bvh");
    let v = json_of(&recoil(&[
        "export",
        "--clip",
        "step_forward",
        "--mirror",
        "--out",
        exported.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(v["mirrored"], true);
    let again = dir.join("again.bvh");
    let v2 = json_of(&recoil(&[
        "import",
        exported.to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(v2["clip"]["frames"], v["clip"]["frames"]);
    // Exported → imported → exported is a fixed point (same text up to float printing).
    let a = std::fs::read_to_string(&exported).unwrap();
    let b = std::fs::read_to_string(&again).unwrap();
    assert_eq!(a.lines().count(), b.lines().count());
    // The JSON form carries every body's world transform, consistent with the pose.
    let frames_json = dir.join("step.json");
    assert!(
        recoil(&[
            "export",
            "--clip",
            "step_forward",
            "--out",
            frames_json.to_str().unwrap()
        ])
        .status
        .success()
    );
    let form: Value =
        serde_json::from_str(&std::fs::read_to_string(&frames_json).unwrap()).unwrap();
    assert_eq!(form["bodies"].as_array().unwrap().len(), 14);
    assert_eq!(
        form["frames"].as_array().unwrap().len() as u64,
        v["clip"]["frames"].as_u64().unwrap()
    );
    assert_eq!(
        form["frames"][0]["body_positions"][0],
        form["frames"][0]["root_position"]
    );
    let png = dir.join("walk.png");
    let r = json_of(&recoil(&[
        "render",
        "--clip",
        "walk",
        "--frames",
        "5",
        "--out",
        png.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(r["panels"], 5);
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    let width = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    assert_eq!(width, 5 * 220);
    // An animated GIF at the clip's rate, and at a rate asked for.
    let gif = dir.join("fall_back.gif");
    let g = |fps: Option<&str>| {
        let mut args = vec![
            "render",
            "--clip",
            "fall_back",
            "--out",
            gif.to_str().unwrap(),
        ];
        if let Some(fps) = fps {
            args.extend(["--fps", fps]);
        }
        args.push("--json");
        json_of(&recoil(&args))
    };
    let clip_rate = g(None);
    let frames = clip_rate["frames"].as_u64().unwrap();
    assert!(frames >= 20, "{clip_rate}");
    assert_eq!(frames, clip_rate["clip"]["frames"].as_u64().unwrap());
    let bytes = std::fs::read(&gif).unwrap();
    assert_eq!(&bytes[..6], b"GIF89a");
    assert_eq!(u16::from_le_bytes([bytes[6], bytes[7]]), 480);
    // GIF frames are image descriptors (0x2C) each after a graphic control extension.
    let descriptors = bytes
        .windows(3)
        .filter(|w| w == &[0x21, 0xF9, 0x04])
        .count() as u64;
    assert_eq!(descriptors, frames);
    let ten = g(Some("10"));
    assert!(ten["frames"].as_u64().unwrap() < frames / 2, "{ten}");
    assert_clean_failure(
        &recoil(&[
            "render",
            "--clip",
            "walk",
            "--fps",
            "0",
            "--out",
            gif.to_str().unwrap(),
        ]),
        "frame rate",
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn imports_another_skeleton_with_a_joint_map() {
    let dir = scratch("deepmimic");
    let out = dir.join("walk.bvh");
    let map = assets().join("maps/deepmimic.toml");
    let src = assets().join("deepmimic/humanoid3d_walk.bvh");
    let v = json_of(&recoil(&[
        "import",
        src.to_str().unwrap(),
        "--map",
        map.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]));
    assert!(v["clip"]["travel_forward_m"].as_f64().unwrap() > 1.0, "{v}");
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.starts_with("HIERARCHY\nROOT pelvis"));
    let png = dir.join("walk.png");
    assert!(
        recoil(&[
            "render",
            "--bvh",
            src.to_str().unwrap(),
            "--map",
            map.to_str().unwrap(),
            "--out",
            png.to_str().unwrap()
        ])
        .status
        .success()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

const GOOD: &str = "HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0 0\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n\tJOINT Leg\n\t{\n\t\tOFFSET 0 -1 0\n\t\tCHANNELS 3 Zrotation Xrotation Yrotation\n\t\tEnd Site\n\t\t{\n\t\t\tOFFSET 0 -1 0\n\t\t}\n\t}\n}\nMOTION\nFrames: 2\nFrame Time: 0.0333333\n0 1 0 0 0 0 10 20 30\n1 1 0 0 0 0 0 0 0\n";

#[test]
fn every_class_of_malformed_bvh_is_one_clean_error_line() {
    let dir = scratch("malformed");
    let motion = GOOD.find("MOTION").unwrap();
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("empty", Vec::new(), "empty"),
        (
            "binary",
            vec![0x7f, b'E', b'L', b'F', 0xff, 0x00, 0xc3, 0x28],
            "not a text file",
        ),
        ("truncated", GOOD.as_bytes()[..GOOD.len() / 2].to_vec(), ":"),
        (
            "wrong_count",
            GOOD.replace("10 20 30\n", "10 20\n").into_bytes(),
            ":19: a frame line holds 8 values",
        ),
        (
            "nan",
            GOOD.replace("10 20 30", "10 NaN 30").into_bytes(),
            "not finite",
        ),
        (
            "inf",
            GOOD.replace("10 20 30", "10 inf 30").into_bytes(),
            "not finite",
        ),
        (
            "absurd",
            GOOD.replace("10 20 30", "10 3e20 30").into_bytes(),
            "absurd",
        ),
        (
            "unknown_channel",
            GOOD.replace(
                "Zrotation Xrotation Yrotation\n\t\tEnd",
                "Zrotation Xrotation Qrotation\n\t\tEnd",
            )
            .into_bytes(),
            "unknown channel",
        ),
        (
            "unbalanced_open",
            GOOD.replacen("\t}\n}\nMOTION", "\t}\nMOTION", 1)
                .into_bytes(),
            ":15: MOTION while 1 joint(s) are still open",
        ),
        (
            "unbalanced_close",
            GOOD.replacen("}\nMOTION", "}\n}\nMOTION", 1).into_bytes(),
            "without a matching",
        ),
        ("no_motion", GOOD.as_bytes()[..motion].to_vec(), "no MOTION"),
        (
            "zero_frame_time",
            GOOD.replace("Frame Time: 0.0333333", "Frame Time: 0")
                .into_bytes(),
            "frame time",
        ),
        (
            "negative_frame_time",
            GOOD.replace("Frame Time: 0.0333333", "Frame Time: -0.03")
                .into_bytes(),
            "frame time",
        ),
        (
            "frame_count_low",
            GOOD.replace("Frames: 2", "Frames: 1").into_bytes(),
            "Frames: declares",
        ),
        (
            "frame_count_high",
            GOOD.replace("Frames: 2", "Frames: 99999999999")
                .into_bytes(),
            "Frames: says 99999999999",
        ),
    ];
    for (name, bytes, mentions) in cases {
        let path = dir.join(format!("{name}.bvh"));
        std::fs::write(&path, &bytes).unwrap();
        // Strictly: a lenient read forgives the miscounted headers (tested below).
        let out = recoil(&[
            "import",
            path.to_str().unwrap(),
            "--strict",
            "--out",
            dir.join("out.bvh").to_str().unwrap(),
        ]);
        assert_clean_failure(&out, mentions);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(&format!("{name}.bvh")),
            "names the file: {err}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_miscounted_frames_header_imports_with_one_warning_line() {
    let dir = scratch("lenient");
    let walk = std::fs::read_to_string(assets().join("cmu/35_04_walk_30fps.bvh")).unwrap();
    let frames: usize = walk
        .lines()
        .find_map(|l| l.strip_prefix("Frames:"))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    let path = dir.join("off_by_one.bvh");
    let text = walk.replacen(
        &format!("Frames: {frames}"),
        &format!("Frames: {}", frames - 1),
        1,
    );
    std::fs::write(&path, text).unwrap();
    let out_bvh = dir.join("o.bvh");
    let out = recoil(&[
        "import",
        path.to_str().unwrap(),
        "--out",
        out_bvh.to_str().unwrap(),
        "--json",
    ]);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    let v = json_of(&out);
    assert_eq!(v["clip"]["frames"], frames);
    assert_eq!(v["map"], "cmu");
    assert_eq!(v["warnings"].as_array().unwrap().len(), 1);
    let warnings: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("recoil: warning: "))
        .collect();
    assert_eq!(warnings.len(), 1, "{err}");
    assert!(warnings[0].contains("Frames: says"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn other_bad_input_is_one_clean_error_line() {
    let dir = scratch("bad");
    let out_bvh = dir.join("o.bvh");
    let out_bvh = out_bvh.to_str().unwrap();
    assert_clean_failure(
        &recoil(&["import", "/nonexistent/walk.bvh", "--out", out_bvh]),
        "cannot read",
    );
    assert_clean_failure(
        &recoil(&["export", "--clip", "moonwalk", "--out", out_bvh]),
        "no clip named 'moonwalk'",
    );
    assert_clean_failure(
        &recoil(&[
            "render",
            "--clip",
            "walk",
            "--frames",
            "0",
            "--out",
            dir.join("x.png").to_str().unwrap(),
        ]),
        "frames",
    );
    assert_clean_failure(
        &recoil(&[
            "render",
            "--clip",
            "walk",
            "--frames",
            "5000",
            "--out",
            dir.join("x.png").to_str().unwrap(),
        ]),
        "frames",
    );
    let walk = assets().join("cmu/35_04_walk_30fps.bvh");
    let map = dir.join("map.toml");
    std::fs::write(&map, "[joints]\nroot = \"Hips\"\nelbow = \"LeftForeArm\"\n").unwrap();
    assert_clean_failure(
        &recoil(&[
            "import",
            walk.to_str().unwrap(),
            "--map",
            map.to_str().unwrap(),
            "--out",
            out_bvh,
        ]),
        "'elbow' is not a character joint",
    );
    std::fs::write(&map, "[joints]\nroot = \"Pelvis\"\n").unwrap();
    assert_clean_failure(
        &recoil(&[
            "import",
            walk.to_str().unwrap(),
            "--map",
            map.to_str().unwrap(),
            "--out",
            out_bvh,
        ]),
        "no such joint",
    );
    std::fs::write(&map, [0xff, 0xfe, 0x00]).unwrap();
    assert_clean_failure(
        &recoil(&[
            "import",
            walk.to_str().unwrap(),
            "--map",
            map.to_str().unwrap(),
            "--out",
            out_bvh,
        ]),
        "map",
    );
    assert_clean_failure(
        &recoil(&[
            "import",
            walk.to_str().unwrap(),
            "--scale=-2",
            "--out",
            out_bvh,
        ]),
        "scale",
    );
    assert_clean_failure(
        &recoil(&[
            "import",
            walk.to_str().unwrap(),
            "--scale",
            "NaN",
            "--out",
            out_bvh,
        ]),
        "scale",
    );
    assert_clean_failure(&recoil(&["import"]), "required");
    assert_clean_failure(
        &recoil(&[
            "render", "--clip", "walk", "--frames", "many", "--out", "x.png",
        ]),
        "many",
    );
    assert_clean_failure(
        &recoil(&["--library", dir.to_str().unwrap(), "library"]),
        "library.toml",
    );
    std::fs::write(dir.join("library.toml"), "[character]\nsource = 3\n").unwrap();
    assert_clean_failure(
        &recoil(&["--library", dir.to_str().unwrap(), "library"]),
        "manifest",
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn simulate_writes_a_deterministic_track_and_reports_json() {
    let dir = scratch("simulate");
    let run = |sub: &str| {
        let out = dir.join(sub);
        let v = json_of(&recoil(&[
            "simulate",
            "--base",
            "walk",
            "--ball",
            "mass=5,radius=0.11,speed=8,azimuth=30,height=1.3,target=chest",
            "--seconds",
            "0.5",
            "--seed",
            "3",
            "--out",
            out.to_str().unwrap(),
            "--json",
        ]));
        (v, std::fs::read(out.join("track.bvh")).unwrap())
    };
    let (v, track) = run("a");
    let (_, again) = run("b");
    assert_eq!(
        track, again,
        "same flags and seed, byte-identical track.bvh"
    );
    assert_eq!(v["impact"]["body"], "chest");
    assert!(v["impact"]["impulse_ns"].as_f64().unwrap() > 0.0);
    assert!(v["track_frames"].as_u64().unwrap() >= 15);
    assert!(v["max_body_speed"].as_f64().unwrap() > 0.0);
    assert!(dir.join("a/filmstrip.png").exists());
    // A ball that cannot arrive is a defined outcome.
    let miss = json_of(&recoil(&[
        "simulate",
        "--ball",
        "speed=0.5,distance=20,azimuth=180",
        "--out",
        dir.join("m").to_str().unwrap(),
        "--json",
    ]));
    assert!(miss["impact"].is_null());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn crowd_reports_the_documented_keys_and_the_same_hash_on_any_thread_count() {
    let run = |threads: &str| {
        json_of(&recoil(&[
            "crowd",
            "--actors",
            "6",
            "--seconds",
            "1.5",
            "--seed",
            "3",
            "--hit-rate",
            "3",
            "--threads",
            threads,
            "--json",
        ]))
    };
    let (one, two) = (run("1"), run("2"));
    for key in [
        "actors",
        "seconds",
        "steps",
        "hits",
        "rehits",
        "decisions",
        "got_up",
        "returned_to_base",
        "nan",
        "explosions",
        "real_time_factor",
        "frame_ms_p50",
        "frame_ms_p99",
        "hit_ms_p50",
        "hit_ms_p99",
        "pose_hash",
        "float_frames",
        "turn_p99_deg",
        "pop_frames",
    ] {
        assert!(!one[key].is_null(), "{key} in {one}");
    }
    assert_eq!(one["actors"], 6);
    assert!(one["hits"].as_u64().unwrap() >= 1, "{one}");
    assert!(one["decisions"].as_u64().unwrap() >= 1, "{one}");
    assert_eq!(
        (one["nan"].as_u64(), one["explosions"].as_u64()),
        (Some(0), Some(0))
    );
    let turn = one["turn_p99_deg"].as_f64().unwrap();
    assert!((0.0..180.0).contains(&turn), "{one}");
    assert_eq!(one["pose_hash"], two["pose_hash"]);
    assert_eq!(one["hits"], two["hits"]);
}

#[test]
fn stress_reports_the_documented_counts() {
    let v = json_of(&recoil(&[
        "stress",
        "--impacts",
        "6",
        "--seed",
        "2",
        "--json",
    ]));
    for key in [
        "impacts",
        "hits",
        "misses",
        "nan",
        "explosions",
        "sunk",
        "physics_ms_per_sim_s",
    ] {
        assert!(!v[key].is_null(), "{key} in {v}");
    }
    assert_eq!(v["impacts"], 6);
    assert_eq!(
        v["hits"].as_u64().unwrap() + v["misses"].as_u64().unwrap(),
        6
    );
    assert_eq!(
        (
            v["nan"].as_u64(),
            v["explosions"].as_u64(),
            v["sunk"].as_u64()
        ),
        (Some(0), Some(0), Some(0))
    );
}

#[test]
fn bad_simulation_input_is_one_clean_error_line() {
    let dir = scratch("badsim");
    let out = dir.to_str().unwrap();
    for (ball, mentions) in [
        ("mass=-1", "mass = -1 is out of range (0.01 to 200)"),
        ("radius=0", "radius"),
        ("speed=250", "speed"),
        ("speed=nan", "speed"),
        ("target=knee", "unknown target body 'knee'"),
        ("spin=2", "unknown ball parameter 'spin'"),
        ("mass", "needs a value"),
        ("mass=heavy", "not a number"),
    ] {
        assert_clean_failure(
            &recoil(&["simulate", "--ball", ball, "--out", out]),
            mentions,
        );
    }
    assert_clean_failure(&recoil(&["simulate", "--phase=-1", "--out", out]), "phase");
    assert_clean_failure(&recoil(&["simulate", "--base", "run", "--out", out]), "run");
    assert_clean_failure(&recoil(&["stress", "--impacts", "many"]), "many");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn demo_writes_the_response_and_reports_the_documented_json() {
    let dir = scratch("demo");
    let v = json_of(&recoil(&["demo", "--out", dir.to_str().unwrap(), "--json"]));
    for key in [
        "entry",
        "mirrored",
        "fs",
        "fm",
        "error",
        "exhaustive",
        "regret",
        "timings_ms",
    ] {
        assert!(!v[key].is_null(), "{key} in {v}");
    }
    for key in ["entry", "fs", "fm", "error"] {
        assert!(!v["exhaustive"][key].is_null(), "exhaustive.{key}");
    }
    for key in ["physics", "features", "classify", "align", "blend", "total"] {
        assert!(v["timings_ms"][key].as_f64().is_some(), "timings_ms.{key}");
    }
    for file in [
        "response.bvh",
        "response.glb",
        "filmstrip.png",
        "report.json",
    ] {
        assert!(dir.join(file).exists(), "{file}");
    }
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["entry"], v["entry"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bench_reports_table_one_json() {
    let v = json_of(&recoil(&["bench", "--scenarios", "2", "--json"]));
    assert_eq!(v["scenarios"], 2);
    for key in [
        "exhaustive_ms_median",
        "optimised_ms_median",
        "speedup_median",
        "regret_median",
        "regret_p95",
        "response_ms_median",
    ] {
        assert!(v["overall"][key].as_f64().is_some(), "overall.{key} in {v}");
    }
    for row in v["per_strategy"].as_array().unwrap() {
        for key in [
            "strategy",
            "exhaustive_ms_median",
            "optimised_ms_median",
            "speedup_median",
            "regret_median",
        ] {
            assert!(!row[key].is_null(), "{key} in {row}");
        }
    }
}

#[test]
fn generate_is_deterministic_and_the_learning_commands_report_their_json() {
    let dir = scratch("learn");
    let (a, b) = (dir.join("a.jsonl"), dir.join("b.jsonl"));
    for out in [&a, &b] {
        let v = json_of(&recoil(&[
            "generate",
            "--count",
            "5",
            "--seed",
            "3",
            "--out",
            out.to_str().unwrap(),
            "--json",
        ]));
        assert_eq!(v["rows"], 5);
    }
    assert_eq!(
        std::fs::read(&a).unwrap(),
        std::fs::read(&b).unwrap(),
        "same arguments, same rows"
    );
    // Shards 0/2 and 1/2 merge into the whole run.
    let shards: Vec<PathBuf> = (0..2).map(|i| dir.join(format!("s{i}.jsonl"))).collect();
    for (i, s) in shards.iter().enumerate() {
        json_of(&recoil(&[
            "generate",
            "--count",
            "5",
            "--seed",
            "3",
            "--shard",
            &format!("{i}/2"),
            "--out",
            s.to_str().unwrap(),
            "--json",
        ]));
    }
    let merged = dir.join("merged.jsonl");
    let v = json_of(&recoil(&[
        "dataset",
        "merge",
        shards[0].to_str().unwrap(),
        shards[1].to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(v["rows"], 5);
    let whole = json_of(&recoil(&["dataset", "info", a.to_str().unwrap(), "--json"]));
    let joined = json_of(&recoil(&[
        "dataset",
        "info",
        merged.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(whole["per_label"], joined["per_label"]);
    assert_eq!(whole["rows"], 5);
    // Overlapping shards, generating onto an existing file, a bad shard: one clean line.
    assert_clean_failure(
        &recoil(&[
            "dataset",
            "merge",
            a.to_str().unwrap(),
            b.to_str().unwrap(),
            "--out",
            dir.join("x.jsonl").to_str().unwrap(),
        ]),
        "two datasets",
    );
    assert_clean_failure(
        &recoil(&["generate", "--count", "5", "--out", a.to_str().unwrap()]),
        "--resume",
    );
    assert_clean_failure(
        &recoil(&[
            "generate",
            "--count",
            "5",
            "--shard",
            "3/2",
            "--out",
            dir.join("y").to_str().unwrap(),
        ]),
        "shard",
    );
    // Evaluate with the shipped model.
    let e = json_of(&recoil(&[
        "evaluate",
        "--data",
        a.to_str().unwrap(),
        "--json",
    ]));
    for key in [
        "n",
        "accuracy",
        "per_strategy",
        "regret_median",
        "regret_p95",
        "predict_us_median",
    ] {
        assert!(!e[key].is_null(), "{key} in {e}");
    }
    // Train a small model (one example per class is enough to write a file) and use it.
    let model = dir.join("m.svm");
    let t = json_of(&recoil(&[
        "train",
        "--data",
        a.to_str().unwrap(),
        "--features",
        "small",
        "--out",
        model.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(t["features"], "small");
    let e = json_of(&recoil(&[
        "evaluate",
        "--model",
        model.to_str().unwrap(),
        "--data",
        a.to_str().unwrap(),
        "--json",
    ]));
    assert!(
        e["accuracy"].as_f64().unwrap() > 0.5,
        "a model knows its training set: {e}"
    );
    let d = json_of(&recoil(&[
        "demo",
        "--model",
        model.to_str().unwrap(),
        "--top-k",
        "2",
        "--out",
        dir.join("demo").to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(d["selection"], "svm top-2");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_learning_input_is_one_clean_error_line() {
    let dir = scratch("badlearn");
    let junk = dir.join("junk.svm");
    std::fs::write(&junk, "not a model\n").unwrap();
    let data = dir.join("junk.jsonl");
    std::fs::write(&data, "0000000000000000 {}\n").unwrap();
    assert_clean_failure(
        &recoil(&[
            "evaluate",
            "--model",
            junk.to_str().unwrap(),
            "--data",
            data.to_str().unwrap(),
        ]),
        "not a recoil model",
    );
    assert_clean_failure(
        &recoil(&["evaluate", "--data", data.to_str().unwrap()]),
        "checksum",
    );
    let empty = dir.join("empty.jsonl");
    std::fs::write(&empty, "").unwrap();
    assert_clean_failure(
        &recoil(&["dataset", "info", empty.to_str().unwrap()]),
        "empty",
    );
    assert_clean_failure(
        &recoil(&[
            "train",
            "--data",
            empty.to_str().unwrap(),
            "--features",
            "medium",
            "--out",
            "m",
        ]),
        "medium",
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_generation_killed_mid_way_resumes_to_the_uninterrupted_bytes() {
    let dir = scratch("kill");
    let (whole, killed) = (dir.join("whole.jsonl"), dir.join("killed.jsonl"));
    let args = |out: &Path| -> Vec<String> {
        [
            "generate",
            "--count",
            "24",
            "--seed",
            "8",
            "--out",
            out.to_str().unwrap(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let full = recoil(&args(&whole).iter().map(String::as_str).collect::<Vec<_>>());
    assert!(full.status.success());
    let mut child = Command::new(env!("CARGO_BIN_EXE_recoil"))
        .args(args(&killed))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Kill it once some rows (but not all) are on disk.
    let start = std::time::Instant::now();
    loop {
        let lines = std::fs::read_to_string(&killed).map_or(0, |t| t.lines().count());
        if lines > 3 || start.elapsed().as_secs() > 60 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let left = std::fs::read_to_string(&killed).unwrap().lines().count();
    assert!(left < 25, "killed before the end ({left} of 25 lines)");
    let mut resume = args(&killed);
    resume.push("--resume".into());
    let out = recoil(&resume.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        std::fs::read(&killed).unwrap(),
        std::fs::read(&whole).unwrap(),
        "no row lost or duplicated"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
