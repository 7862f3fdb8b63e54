//! glTF exports through the Khronos glTF Validator (npm `gltf-validator`, installed by
//! `.ci/run` into `tools/gltf/node_modules`): an exported clip (`.glb` and `.gltf` + `.bin`) and
//! `demo`'s `response.glb` have 0 errors, 0 warnings, a skin and an animation.
//!
//! Where the validator is not installed the test says so and passes, unless
//! `RECOIL_REQUIRE_TOOLS=1` (CI sets it), where that is a failure.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn recoil(args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_recoil"))
        .args(args)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "recoil {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn tools() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/gltf")
}

#[test]
fn exports_pass_the_khronos_validator() {
    let tools = tools();
    if !tools.join("node_modules/gltf-validator").exists() {
        let message = "the glTF Validator is not installed (cd tools/gltf && npm ci)";
        assert!(
            std::env::var("RECOIL_REQUIRE_TOOLS").as_deref() != Ok("1"),
            "{message}"
        );
        eprintln!("skipped: {message}");
        return;
    }
    let dir = std::env::temp_dir().join(format!("recoil-gltf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = |name: &str| dir.join(name).to_str().unwrap().to_string();
    recoil(&[
        "export",
        "--clip",
        "fall_back",
        "--out",
        &path("fall_back.glb"),
    ]);
    recoil(&[
        "export",
        "--clip",
        "walk",
        "--mirror",
        "--out",
        &path("walk.gltf"),
    ]);
    recoil(&["demo", "--out", &path("demo")]);
    let files = [
        path("fall_back.glb"),
        path("walk.gltf"),
        path("demo/response.glb"),
    ];
    let out = Command::new("node")
        .arg(tools.join("validate.mjs"))
        .args(&files)
        .output()
        .expect("node runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "validator: {stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let reports: Vec<Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(reports.len(), files.len());
    for r in &reports {
        assert_eq!(r["errors"], 0, "{r}");
        assert_eq!(r["warnings"], 0, "{r}");
        assert_eq!(r["has_skins"], true, "{r}");
        assert!(r["animations"].as_u64().unwrap() >= 1, "{r}");
    }
    // A 3 s clip fits in 200 KB.
    let glb = std::fs::metadata(&files[0]).unwrap().len();
    assert!(glb <= 200_000, "fall_back.glb is {glb} bytes");
    std::fs::remove_dir_all(&dir).unwrap();
}
