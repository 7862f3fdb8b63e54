//! `recoil view`: a server on 127.0.0.1 that answers every request — random methods, paths
//! and bodies included — with a status and a one-line JSON error where it refuses, and lives
//! on; a valid throw makes an actor react; headless Chromium draws the page and reacts to a
//! click (the browser part needs `chromium` and `tools/browser`'s npm packages: it says so and
//! passes without them, unless `RECOIL_REQUIRE_TOOLS=1`, as CI sets).

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use serde_json::Value;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A running `recoil view`, killed when dropped.
struct Viewer {
    child: Child,
    port: u16,
}

impl Viewer {
    fn start(actors: usize) -> Viewer {
        let mut child = Command::new(env!("CARGO_BIN_EXE_recoil"))
            .args(["view", "--port", "0", "--actors", &actors.to_string()])
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("recoil view starts");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let url = line
            .trim()
            .strip_prefix("listening on http://127.0.0.1:")
            .unwrap_or_else(|| panic!("first line: {line}"));
        let port = url.trim_end_matches('/').parse().expect("a port");
        Viewer { child, port }
    }

    fn url(&self) -> String {
        format!("http://127.0.0.1:{}/", self.port)
    }

    /// One request over a fresh connection: (status, body).
    fn request(&self, method: &str, path: &str, body: &[u8]) -> (u16, Vec<u8>) {
        let mut stream = TcpStream::connect(("127.0.0.1", self.port)).expect("connects");
        stream
            .set_read_timeout(Some(Duration::from_secs(20)))
            .unwrap();
        let head = format!(
            "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
            body.len()
        );
        stream.write_all(head.as_bytes()).unwrap();
        // A server that refuses a large body may close before reading all of it.
        let _ = stream.write_all(body);
        let mut reply = Vec::new();
        let _ = stream.read_to_end(&mut reply);
        let text = String::from_utf8_lossy(&reply);
        let status = text
            .split_whitespace()
            .nth(1)
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("{method} {path}: no status in {text:?}"));
        let body = text
            .split_once("\r\n\r\n")
            .map_or(Vec::new(), |(_, b)| b.as_bytes().to_vec());
        (status, body)
    }

    fn json(&self, method: &str, path: &str, body: &str) -> (u16, Value) {
        let (status, bytes) = self.request(method, path, body.as_bytes());
        let value = serde_json::from_slice(&bytes).unwrap_or_else(|e| {
            panic!("{method} {path}: {e}: {}", String::from_utf8_lossy(&bytes))
        });
        (status, value)
    }
}

impl Drop for Viewer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[test]
fn a_throw_makes_an_actor_react_and_bad_requests_are_refused_in_one_line() {
    let viewer = Viewer::start(2);
    let (status, state) = viewer.json("GET", "/api/state", "");
    assert_eq!(status, 200);
    assert_eq!(state["actors"].as_array().unwrap().len(), 2);
    for key in ["id", "base", "state", "reaction", "bodies"] {
        assert!(state["actors"][0].get(key).is_some(), "{key}");
    }
    assert_eq!(state["actors"][0]["bodies"].as_array().unwrap().len(), 14);

    let throw = r#"{"actor": 0, "azimuth_deg": 0, "height_m": 1.3, "speed": 9, "mass": 6}"#;
    let (status, value) = viewer.json("POST", "/api/throw", throw);
    assert_eq!(status, 200, "{value}");
    let start = Instant::now();
    let reaction = loop {
        let (_, state) = viewer.json("GET", "/api/state", "");
        let r = &state["actors"][0]["reaction"];
        if !r.is_null() {
            break r.clone();
        }
        assert!(
            start.elapsed() < Duration::from_secs(15),
            "no reaction: {state}"
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    for key in ["entry", "mirrored", "fs", "fm", "error", "votes"] {
        assert!(reaction.get(key).is_some(), "{key} in {reaction}");
    }

    for (method, path, body, status, mentions) in [
        ("POST", "/api/throw", "{\"actor\": 0,", 400, "malformed"),
        (
            "POST",
            "/api/throw",
            &throw.replace("9,", "1e30,"),
            400,
            "speed",
        ),
        (
            "POST",
            "/api/throw",
            &throw.replace("6}", "-1}"),
            400,
            "mass",
        ),
        (
            "POST",
            "/api/throw",
            &throw.replace("\"actor\": 0", "\"actor\": 99"),
            404,
            "actor",
        ),
        (
            "POST",
            "/api/throw",
            &throw.replace("}", ", \"colour\": 1}"),
            400,
            "colour",
        ),
        ("POST", "/api/crowd", "{\"count\": 100000}", 400, "count"),
        ("POST", "/api/speed", "{\"speed\": 0}", 400, "speed"),
        ("POST", "/api/actors", "{\"base\": \"fly\"}", 400, "fly"),
        ("GET", "/../Cargo.toml", "", 404, "route"),
        ("DELETE", "/api/state", "", 405, "method"),
    ] {
        let (got, value) = viewer.json(method, path, body);
        assert_eq!(got, status, "{method} {path} {body}: {value}");
        let error = value["error"].as_str().unwrap();
        assert!(error.contains(mentions), "{error}");
        assert_eq!(error.lines().count(), 1);
    }
    let (status, _) = viewer.request("POST", "/api/throw", &vec![b' '; 70 * 1024]);
    assert_eq!(status, 413);
    assert_eq!(viewer.json("GET", "/api/state", "").0, 200, "alive");
}

/// A request a confused or hostile client might send.
fn any_request() -> impl Strategy<Value = (String, String, Vec<u8>)> {
    let method = prop_oneof![
        Just("GET"),
        Just("POST"),
        Just("PUT"),
        Just("DELETE"),
        Just("OPTIONS"),
        Just("BREW")
    ]
    .prop_map(str::to_string);
    let path = prop_oneof![
        prop::sample::select(vec![
            "/",
            "/app.js",
            "/three.bundle.min.js",
            "/api/state",
            "/api/throw",
            "/api/punch",
            "/api/actors",
            "/api/crowd",
            "/api/pause",
            "/api/speed",
            "/api/replay",
            "/api/character",
            "/api/model.glb",
            "/api/../../etc/passwd",
            "/%2e%2e/Cargo.toml",
            "/api/throw?x=1",
            "//",
            "/api/state#frag",
        ])
        .prop_map(str::to_string),
        "/[a-z0-9%./_-]{0,40}",
    ];
    let number = prop_oneof![
        any::<f64>()
            .prop_filter("JSON numbers are finite", |v| v.is_finite())
            .prop_map(|v| v.to_string()),
        (-5i64..100).prop_map(|v| v.to_string()),
        Just("1e400".to_string()),
        Just("\"9\"".to_string()),
        Just("null".to_string()),
    ];
    let throw = (number.clone(), number.clone(), number.clone(), number.clone(), number.clone())
        .prop_map(|(a, z, h, s, m)| {
            format!(r#"{{"actor": {a}, "azimuth_deg": {z}, "height_m": {h}, "speed": {s}, "mass": {m}}}"#)
                .into_bytes()
        });
    let body = prop_oneof![
        throw,
        number.prop_map(|n| format!(
            r#"{{"count": {n}, "speed": {n}, "paused": {n}, "base": "walk"}}"#
        )
        .into_bytes()),
        prop::collection::vec(any::<u8>(), 0..300),
        Just(Vec::new()),
    ];
    (method, path, body)
}

#[test]
fn random_requests_never_break_the_server() {
    let viewer = Viewer::start(2);
    let mut runner = TestRunner::new(Config {
        cases: 300,
        failure_persistence: None,
        ..Config::default()
    });
    runner
        .run(&any_request(), |(method, path, body)| {
            let (status, reply) = viewer.request(&method, &path, &body);
            prop_assert!(
                matches!(status, 200 | 400 | 404 | 405 | 409 | 413 | 429),
                "{method} {path}: {status}"
            );
            if status >= 400 && path.starts_with("/api/") {
                let value: Value = serde_json::from_slice(&reply).unwrap_or(Value::Null);
                prop_assert!(value["error"].is_string(), "{method} {path}: {value}");
            }
            Ok(())
        })
        .unwrap();
    assert_eq!(viewer.json("GET", "/api/state", "").0, 200, "alive");
}

fn tools() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/browser")
}

#[test]
fn headless_chromium_draws_the_page_and_a_click_makes_a_reaction() {
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    let tools = tools();
    let missing = if !Path::new(&chromium).exists() {
        Some(format!(
            "no Chromium at {chromium} (apt-get install chromium)"
        ))
    } else if !tools.join("node_modules/puppeteer-core").exists() {
        Some("puppeteer-core is not installed (cd tools/browser && npm ci)".into())
    } else {
        None
    };
    if let Some(message) = missing {
        assert!(
            std::env::var("RECOIL_REQUIRE_TOOLS").as_deref() != Ok("1"),
            "{message}"
        );
        eprintln!("skipped: {message}");
        return;
    }
    let viewer = Viewer::start(4);
    // The screenshot is kept as a test artifact.
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("browser-check");
    let run = Command::new("node")
        .arg(tools.join("check.mjs"))
        .arg(viewer.url())
        .arg(&out)
        .env("CHROMIUM", &chromium)
        .output()
        .expect("node runs");
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let result: Value = serde_json::from_str(stdout.trim()).unwrap();
    assert!(!result["reaction"].is_null(), "{result}");
    assert!(out.join("viewer.png").exists());
    eprintln!("browser check: {result}");
}

#[test]
fn measure_reports_what_streaming_costs_beside_stepping() {
    let out = Command::new(env!("CARGO_BIN_EXE_recoil"))
        .args(["view", "--measure", "1", "--actors", "3", "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["actors"], 3);
    assert_eq!(v["ticks"], 60);
    let (step, stream) = (
        v["step_ms_mean"].as_f64().unwrap(),
        v["stream_ms_mean"].as_f64().unwrap(),
    );
    assert!(step > 0.0 && stream > 0.0, "{v}");
    let bad = Command::new(env!("CARGO_BIN_EXE_recoil"))
        .args(["view", "--measure=-1"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--measure"));
}
