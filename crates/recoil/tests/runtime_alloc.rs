//! The runtime's steady state allocates nothing of its own: a counting global allocator around
//! stepping a stage of reacting actors (this file is its own test binary, so the allocator
//! counts only this test). Each allocation's stack is read and put down to its innermost engine
//! frame: recoil's own code must allocate nothing; the vendored rapier's step keeps its
//! scratch between steps (`vendor/rapier3d/PATCHES.md`, eighth patch), so it allocates only for
//! what is new (a pair of colliders coming close, the solver contacts of a new manifold) and in
//! builds with debug assertions its graph validation; parry's contact manifolds against the
//! ground build their point list anew each step (parry is not vendored). Those are counted
//! apart and documented.

use glam::Vec3;
use recoil::Library;
use recoil::library::BaseKind;
use recoil::physics::Ball;
use recoil::runtime::{ActorSpec, EventKind, Reactor, Stage};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

struct Counting;

/// Allocations by recoil's own code (no engine frame on the stack), by rapier (its innermost
/// engine frame, outside a debug-only validation), by a debug-only validation, and by parry.
static OWN: AtomicUsize = AtomicUsize::new(0);
static RAPIER: AtomicUsize = AtomicUsize::new(0);
static CHECKS: AtomicUsize = AtomicUsize::new(0);
static PARRY: AtomicUsize = AtomicUsize::new(0);
static COUNTING: AtomicBool = AtomicBool::new(false);

/// Most allocations rapier's step makes per physics step in the steady state (not counting
/// parry's nor debug-only validation): before its scratch was kept it made about 10.
const MAX_RAPIER_PER_STEP: f64 = 1.0;

thread_local! {
    /// Set while this thread classifies an allocation (the backtrace allocates too).
    static INSIDE: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if !COUNTING.load(Ordering::Relaxed) || INSIDE.with(Cell::get) {
        return;
    }
    INSIDE.with(|c| c.set(true));
    let stack = std::backtrace::Backtrace::force_capture().to_string();
    let in_check = stack.contains("debug_validate");
    // Frames run innermost first; with line tables an inlined frame names its file instead.
    let engine = stack.lines().find_map(|l| {
        if l.contains("parry3d::") || l.contains("/parry3d-") {
            Some(&PARRY)
        } else if l.contains("rapier3d::") || l.contains("rapier3d/src") {
            Some(&RAPIER)
        } else {
            None
        }
    });
    match engine {
        Some(_) if in_check => CHECKS.fetch_add(1, Ordering::Relaxed),
        Some(counter) => counter.fetch_add(1, Ordering::Relaxed),
        None => {
            eprintln!("recoil allocated:\n{stack}");
            OWN.fetch_add(1, Ordering::Relaxed)
        }
    };
    INSIDE.with(|c| c.set(false));
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn stepping_reacting_actors_allocates_nothing_after_warm_up() {
    let reactor = Arc::new(Reactor::with_default_model(Library::embedded().unwrap()).unwrap());
    let mut stage = Stage::new(reactor);
    let ids: Vec<_> = (0..6)
        .map(|k| {
            stage
                .add_actor(&ActorSpec {
                    base: if k % 2 == 0 {
                        BaseKind::Walk
                    } else {
                        BaseKind::Idle
                    },
                    position: Vec3::new(k as f32 * 4.0, 0.0, 0.0),
                    heading: 0.5 * k as f32,
                    phase: 0.1 * k as f32,
                })
                .unwrap()
        })
        .collect();
    for &id in &ids {
        stage.throw_at(id, &Ball::default()).unwrap();
    }
    // Warm-up: contacts, look-aheads and decisions (which allocate: see the runtime docs).
    let frame = 1.0 / 60.0;
    let mut decided = 0;
    while decided < ids.len() {
        stage.step(frame).unwrap();
        decided += stage
            .events()
            .iter()
            .filter(|e| matches!(e.kind, EventKind::Decided { .. }))
            .count();
        assert!(stage.time() < 3.0, "not every actor was hit");
    }
    for _ in 0..6 {
        stage.step(frame).unwrap();
    }
    // One second of lookahead, blends, clips and recoveries with no new hit (frames with a
    // contact or a decision, which allocate by design, are left out).
    let counters = [&OWN, &RAPIER, &CHECKS, &PARRY];
    let (mut counts, mut frames) = ([0usize; 4], 0);
    for _ in 0..60 {
        let before = counters.map(|c| c.load(Ordering::Relaxed));
        COUNTING.store(true, Ordering::Relaxed);
        let report = stage.step(frame).unwrap();
        COUNTING.store(false, Ordering::Relaxed);
        let hit = stage.events().iter().any(|e| {
            matches!(
                e.kind,
                EventKind::Contact { .. } | EventKind::Decided { .. }
            )
        });
        if !hit {
            for (n, (c, b)) in counts.iter_mut().zip(counters.iter().zip(before)) {
                *n += c.load(Ordering::Relaxed) - b;
            }
            frames += report.substeps as usize;
        }
    }
    let [own, rapier, checks, parry] = counts;
    let states: Vec<_> = stage.actors().iter().map(|a| a.state()).collect();
    let per_step = |n: usize| n as f64 / frames.max(1) as f64;
    println!(
        "{frames} physics steps without a hit: recoil allocated {own} times, rapier {rapier} \
         ({:.2} per step), its debug-only checks {checks}, parry {parry} ({:.2} per step); \
         states now {states:?}",
        per_step(rapier),
        per_step(parry)
    );
    assert!(frames > 60, "too few steps without a hit");
    assert_eq!(own, 0, "recoil's own allocations in {frames} steady steps");
    assert!(
        per_step(rapier) <= MAX_RAPIER_PER_STEP,
        "rapier allocated {rapier} times in {frames} steady steps"
    );
}
