//! `recoil view`: a local web app. A server bound to 127.0.0.1 only runs a runtime stage in
//! real time ([`live`]) and streams every actor's body frames to the page as server-sent
//! events; the page (three.js, vendored and embedded: it works offline) draws them and sends
//! throws and the other commands back as JSON.
//!
//! Routes: `GET /` (the page), `GET /app.js`, `GET /three.bundle.min.js`, `GET /api/state`,
//! `GET /api/stream` (events), `GET /api/character` (shapes and colours),
//! `GET /api/model.glb` (the character walking, glTF),
//! `POST /api/throw {actor, azimuth_deg, height_m, speed, mass[, target, radius, distance]}`,
//! `POST /api/punch {actor}`, `POST /api/actors {base, count}`, `POST /api/crowd {count}`,
//! `POST /api/pause {paused}`, `POST /api/speed {speed}`, `POST /api/replay {}`.
//! Bad input gets a 4xx status and `{"error": "one line"}`; the server lives on.

pub mod live;

use anyhow::{Context, Result};
use live::{Command, Live};
use recoil::Body;
use recoil::library::{BaseKind, Library};
use recoil::physics::Ball;
use recoil::physics::impact::check_range;
use recoil::runtime::{Reactor, ReactorConfig, RuntimeError};
use serde::Deserialize;
use serde_json::{Value, json};
use std::io::{Read, Write};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tiny_http::{Header, Method, Request, Response, Server, StatusCode};

/// Largest request body accepted, bytes.
pub const MAX_BODY_BYTES: usize = 64 * 1024;
/// Most actors on the viewer's stage (the stage refuses more).
pub const MAX_VIEW_ACTORS: usize = 64;
/// Most balls in flight on the viewer's stage.
pub const MAX_VIEW_BALLS: usize = 32;
/// Most requests handled at once; more get 503.
pub const MAX_CONCURRENT_REQUESTS: usize = 32;
/// Seconds between keep-alive comments on an idle stream (a closed page is noticed then).
const STREAM_KEEPALIVE_S: f64 = 1.0;

const INDEX_HTML: &str = include_str!("page/index.html");
const APP_JS: &str = include_str!("page/app.js");
const THREE_JS: &str = include_str!("page/three.bundle.min.js");

/// What `recoil view` runs with.
pub struct ViewArgs {
    pub port: u16,
    pub actors: usize,
    /// Run the exhaustive search beside every decision, for the regret in the panel.
    pub regret: bool,
    /// Instead of serving: tick this many seconds of stage time as fast as possible with one
    /// stream open and report what streaming costs beside stepping.
    pub measure: Option<f64>,
    pub json: bool,
}

/// Serves the viewer until the process is stopped. The first stdout line is
/// `listening on http://127.0.0.1:PORT/`.
pub fn cmd_view(
    library: &Library,
    selector: Box<dyn recoil::response::Selector + Send>,
    args: &ViewArgs,
) -> Result<()> {
    if args.actors > MAX_VIEW_ACTORS {
        anyhow::bail!(
            "--actors {} is more than the viewer's {MAX_VIEW_ACTORS}",
            args.actors
        );
    }
    let config = ReactorConfig {
        with_exhaustive: args.regret,
        max_actors: MAX_VIEW_ACTORS,
        max_balls: MAX_VIEW_BALLS,
        ..ReactorConfig::default()
    };
    let walk = library.clip("walk", false)?;
    let model = recoil::motion::gltf::clips_gltf(&library.character, &[&walk])?.to_glb()?;
    let reactor = Arc::new(Reactor::new(library.clone(), selector, config)?);
    if let Some(seconds) = args.measure {
        if !(seconds.is_finite() && seconds > 0.0 && seconds <= 600.0) {
            anyhow::bail!("--measure {seconds} is not 0 to 600 seconds");
        }
        let mut live = Live::new(reactor, args.actors)?;
        let (ticks, step, stream) = live::measure(&mut live, seconds)?;
        let share = if step > 0.0 { stream / step } else { 0.0 };
        return crate::report(
            args.json,
            json!({"actors": args.actors, "ticks": ticks, "step_ms_mean": step, "stream_ms_mean": stream, "stream_share_of_step": share}),
            || {
                format!(
                    "{} actors, {ticks} ticks: step {step:.3} ms, stream {stream:.3} ms per tick ({:.1} % of the step)",
                    args.actors,
                    share * 100.0
                )
            },
        );
    }
    let live = Arc::new(Mutex::new(Live::new(reactor, args.actors)?));
    let server = Server::http(("127.0.0.1", args.port))
        .map_err(|e| anyhow::anyhow!("cannot listen on 127.0.0.1:{}: {e}", args.port))?;
    let port = server
        .server_addr()
        .to_ip()
        .context("the server has no IP address")?
        .port();
    {
        use std::io::Write;
        let mut out = std::io::stdout().lock();
        writeln!(out, "listening on http://127.0.0.1:{port}/")?;
        out.flush()?;
    }
    {
        let live = Arc::clone(&live);
        std::thread::Builder::new()
            .name("recoil-live".into())
            .spawn(move || live::run(&live))?;
    }
    let model: Arc<[u8]> = Arc::from(model);
    let busy = Arc::new(AtomicUsize::new(0));
    for request in server.incoming_requests() {
        if busy.fetch_add(1, Ordering::SeqCst) >= MAX_CONCURRENT_REQUESTS {
            busy.fetch_sub(1, Ordering::SeqCst);
            let _ = request.respond(error(503, "too many requests at once"));
            continue;
        }
        let (live, model, busy) = (Arc::clone(&live), Arc::clone(&model), Arc::clone(&busy));
        std::thread::spawn(move || {
            handle(request, &live, &model);
            busy.fetch_sub(1, Ordering::SeqCst);
        });
    }
    Ok(())
}

type Reply = Response<std::io::Cursor<Vec<u8>>>;

fn header(name: &str, value: &str) -> Header {
    Header::from_bytes(name.as_bytes(), value.as_bytes()).expect("a valid header")
}

fn body(status: u16, content_type: &str, bytes: Vec<u8>) -> Reply {
    Response::from_data(bytes)
        .with_status_code(StatusCode(status))
        .with_header(header("Content-Type", content_type))
        .with_header(header("Cache-Control", "no-store"))
        .with_header(header("X-Content-Type-Options", "nosniff"))
}

fn reply_json(status: u16, value: &Value) -> Reply {
    body(status, "application/json", value.to_string().into_bytes())
}

fn error(status: u16, message: &str) -> Reply {
    let line = message.lines().next().unwrap_or("");
    reply_json(status, &json!({ "error": line }))
}

fn handle(mut request: Request, live: &Mutex<Live>, model: &[u8]) {
    let url = request.url().to_string();
    let path = url.split(['?', '#']).next().unwrap_or("");
    let method = request.method().clone();
    if path == "/api/stream" && method == Method::Get {
        let stream = live.lock().ok().and_then(|mut l| l.subscribe());
        match stream {
            Some(rx) => stream_events(request.into_writer(), &rx),
            None => {
                let _ = request.respond(error(429, "too many open streams"));
            }
        }
        return;
    }
    let reply = match (&method, path) {
        (Method::Get, "/" | "/index.html") => {
            body(200, "text/html; charset=utf-8", INDEX_HTML.into())
        }
        (Method::Get, "/app.js") => body(200, "text/javascript", APP_JS.into()),
        (Method::Get, "/three.bundle.min.js") => body(200, "text/javascript", THREE_JS.into()),
        (Method::Get, "/api/model.glb") => body(200, "model/gltf-binary", model.to_vec()),
        (Method::Get, "/api/character") => match live.lock() {
            Ok(l) => reply_json(200, &character_json(&l.stage.reactor().library.character)),
            Err(_) => error(500, "the stage failed"),
        },
        (Method::Get, "/api/state") => match live.lock() {
            Ok(l) => reply_json(200, &l.state()),
            Err(_) => error(500, "the stage failed"),
        },
        (Method::Post, p) if p.starts_with("/api/") => match read_body(&mut request) {
            Err(reply) => reply,
            Ok(text) => match command(p, &text) {
                Err(reply) => reply,
                Ok(command) => match live.lock() {
                    Ok(mut l) => match l.apply(command) {
                        Ok(value) => reply_json(200, &value),
                        Err(e) => error(runtime_status(&e), &e.to_string()),
                    },
                    Err(_) => error(500, "the stage failed"),
                },
            },
        },
        (
            _,
            "/"
            | "/index.html"
            | "/app.js"
            | "/three.bundle.min.js"
            | "/api/state"
            | "/api/stream"
            | "/api/model.glb"
            | "/api/character",
        ) => error(405, "method not allowed"),
        _ => error(404, "no such route"),
    };
    let _ = request.respond(reply);
}

/// `GET /api/character`: per body its name, colour (linear RGB) and collision shape in its
/// frame (metres), and the character's height.
fn character_json(character: &recoil::Character) -> Value {
    let bodies: Vec<Value> = Body::ALL
        .iter()
        .map(|b| json!({"name": b.name(), "colour": b.colour(), "shape": character.shapes[b.index()]}))
        .collect();
    json!({"bodies": bodies, "height": character.height})
}

/// The request's body as text, at most [`MAX_BODY_BYTES`].
fn read_body(request: &mut Request) -> Result<String, Reply> {
    if request.body_length().is_some_and(|n| n > MAX_BODY_BYTES) {
        return Err(error(
            413,
            &format!("the body is over {MAX_BODY_BYTES} bytes"),
        ));
    }
    let mut bytes = Vec::new();
    request
        .as_reader()
        .take(MAX_BODY_BYTES as u64 + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| error(400, &format!("cannot read the body: {e}")))?;
    if bytes.len() > MAX_BODY_BYTES {
        return Err(error(
            413,
            &format!("the body is over {MAX_BODY_BYTES} bytes"),
        ));
    }
    String::from_utf8(bytes).map_err(|_| error(400, "the body is not UTF-8"))
}

fn runtime_status(e: &RuntimeError) -> u16 {
    match e {
        RuntimeError::UnknownActor(_) => 404,
        RuntimeError::TooManyActors(_) | RuntimeError::TooManyBalls(_) => 429,
        RuntimeError::NoBaseMotion(_) | RuntimeError::NoOpponentMotion => 409,
        _ => 400,
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ThrowRequest {
    actor: u32,
    /// Degrees around the actor's heading the ball comes from (0 = ahead, 90 = its left).
    azimuth_deg: f32,
    /// Launch height above the ground, m.
    height_m: f32,
    /// m/s.
    speed: f32,
    /// kg.
    mass: f32,
    /// The body aimed at (default the chest).
    target: Option<String>,
    radius: Option<f32>,
    distance: Option<f32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ActorRequest {
    actor: u32,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AddRequest {
    base: String,
    #[serde(default = "one")]
    count: usize,
}

fn one() -> usize {
    1
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CrowdRequest {
    count: usize,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PauseRequest {
    paused: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SpeedRequest {
    speed: f32,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Empty {}

fn parse<'a, T: Deserialize<'a>>(text: &'a str) -> Result<T, Reply> {
    serde_json::from_str(text).map_err(|e| error(400, &format!("malformed request: {e}")))
}

/// The command of a POST to `path` with JSON `text`, range-checked.
fn command(path: &str, text: &str) -> Result<Command, Reply> {
    let bad = |e: recoil::physics::impact::ScenarioError| error(400, &e.to_string());
    Ok(match path {
        "/api/throw" => {
            let r: ThrowRequest = parse(text)?;
            let defaults = Ball::default();
            let target = match r.target.as_deref() {
                None => defaults.target,
                Some(name) => Body::from_name(name)
                    .ok_or_else(|| error(400, &format!("unknown body '{name}'")))?,
            };
            let ball = Ball {
                mass: r.mass,
                radius: r.radius.unwrap_or(defaults.radius),
                speed: r.speed,
                launch_azimuth: r.azimuth_deg,
                launch_height: r.height_m,
                launch_distance: r.distance.unwrap_or(defaults.launch_distance),
                target,
            };
            ball.validate().map_err(bad)?;
            Command::Throw {
                actor: r.actor,
                ball,
            }
        }
        "/api/punch" => Command::Punch {
            actor: parse::<ActorRequest>(text)?.actor,
        },
        "/api/actors" => {
            let r: AddRequest = parse(text)?;
            let base = match r.base.as_str() {
                "walk" => BaseKind::Walk,
                "idle" => BaseKind::Idle,
                other => return Err(error(400, &format!("base '{other}' is not walk or idle"))),
            };
            if r.count == 0 || r.count > MAX_VIEW_ACTORS {
                return Err(error(
                    400,
                    &format!("count {} is not 1 to {MAX_VIEW_ACTORS}", r.count),
                ));
            }
            Command::AddActors {
                base,
                count: r.count,
            }
        }
        "/api/crowd" => {
            let count = parse::<CrowdRequest>(text)?.count;
            if count > MAX_VIEW_ACTORS {
                return Err(error(
                    400,
                    &format!("count {count} is not 0 to {MAX_VIEW_ACTORS}"),
                ));
            }
            Command::Crowd { count }
        }
        "/api/pause" => Command::Pause(parse::<PauseRequest>(text)?.paused),
        "/api/speed" => {
            let speed = parse::<SpeedRequest>(text)?.speed;
            check_range("speed", speed, &live::SPEED_RANGE).map_err(bad)?;
            Command::Speed(speed)
        }
        "/api/replay" => {
            parse::<Empty>(text)?;
            Command::Replay
        }
        _ => return Err(error(404, "no such route")),
    })
}

/// Writes the response head, then each frame from `rx` as a server-sent event (a comment
/// when idle), flushed at once; returns when the page goes away or the stage stops sending.
fn stream_events(mut out: Box<dyn Write + Send>, rx: &Receiver<Arc<str>>) {
    let head = "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-store\r\nConnection: close\r\n\r\nretry: 1000\n\n";
    if out
        .write_all(head.as_bytes())
        .and_then(|_| out.flush())
        .is_err()
    {
        return;
    }
    loop {
        let sent = match rx.recv_timeout(Duration::from_secs_f64(STREAM_KEEPALIVE_S)) {
            Ok(frame) => out
                .write_all(b"data: ")
                .and_then(|_| out.write_all(frame.as_bytes()))
                .and_then(|_| out.write_all(b"\n\n")),
            Err(RecvTimeoutError::Timeout) => out.write_all(b": idle\n\n"),
            Err(RecvTimeoutError::Disconnected) => return,
        };
        if sent.and_then(|_| out.flush()).is_err() {
            return;
        }
    }
}
