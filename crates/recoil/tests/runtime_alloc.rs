//! The runtime's steady state allocates nothing of its own: a counting global allocator around
//! stepping a stage of reacting actors (this file is its own test binary, so the allocator
//! counts only this test). Each allocation's stack is read: rapier's step itself allocates a
//! few small buffers per step (new contact manifolds, island-solver scratch, and in builds with
//! debug assertions its graph validation); those are counted apart and documented, recoil's
//! own code must allocate nothing.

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

/// Allocations by recoil's own code (no rapier or parry frame on the stack) and by the engine.
static OWN: AtomicUsize = AtomicUsize::new(0);
static ENGINE: AtomicUsize = AtomicUsize::new(0);
static COUNTING: AtomicBool = AtomicBool::new(false);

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
    if stack.contains("rapier3d::") || stack.contains("parry3d::") {
        ENGINE.fetch_add(1, Ordering::Relaxed);
    } else {
        eprintln!("recoil allocated:\n{stack}");
        OWN.fetch_add(1, Ordering::Relaxed);
    }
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
    let (mut own, mut engine, mut frames) = (0, 0, 0);
    for _ in 0..60 {
        let (o, e) = (OWN.load(Ordering::Relaxed), ENGINE.load(Ordering::Relaxed));
        COUNTING.store(true, Ordering::Relaxed);
        stage.step(frame).unwrap();
        COUNTING.store(false, Ordering::Relaxed);
        let hit = stage.events().iter().any(|e| {
            matches!(
                e.kind,
                EventKind::Contact { .. } | EventKind::Decided { .. }
            )
        });
        if !hit {
            own += OWN.load(Ordering::Relaxed) - o;
            engine += ENGINE.load(Ordering::Relaxed) - e;
            frames += 1;
        }
    }
    let states: Vec<_> = stage.actors().iter().map(|a| a.state()).collect();
    println!(
        "{frames} frames without a hit: recoil allocated {own} times, rapier {engine} \
         ({:.1} per physics step); states now {states:?}",
        engine as f64 / (frames * 4) as f64
    );
    assert!(frames > 30, "too few frames without a hit");
    assert_eq!(own, 0, "recoil's own allocations in {frames} steady frames");
}
