//! The whole in-process tick allocates nothing once the pipeline is built (issue 12): every node's poll,
//! the in-memory link, the sampler's and the checker's parallel calls on the tick pool, the optimizer's
//! RTI step, the plant and the recorder. Counted by a global allocator over every thread of the process
//! (the tick pool's workers allocate too, if anything does), so this file holds one test.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use runtime::inproc::InprocPipeline;
use runtime::scenario::{Preset, Scenario};
use runtime::{RunOptions, Strategy};

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

/// The system allocator, counting allocations (and growing reallocations) of every thread.
struct Counting;

// SAFETY: forwards to the system allocator; the count is an atomic, which never allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller's contract, passed on.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller's contract, passed on.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller's contract, passed on.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's contract, passed on.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

fn count() -> usize {
    ALLOCATIONS.load(Ordering::SeqCst)
}

#[test]
fn no_tick_allocates_after_start_up() {
    let probe = count();
    std::hint::black_box(vec![1u8; 16]);
    assert!(count() > probe, "the counter counts");
    // every initial condition, both strategies that differ in the scene (adaptive U(mu) or not), with ticks
    // that have feasible candidates and ticks that have none
    let mut ticks = 0;
    for (preset, mu) in Preset::ALL.into_iter().flat_map(|p| [(p, 0.55), (p, 0.95)]) {
        for strategy in [Strategy::SaaRti, Strategy::NonAdaptive] {
            let mut scenario = Scenario::preset(preset);
            // wet and dry roads: the runs end at different ticks and see different checker passes
            scenario.friction = plant::FrictionMap::uniform(mu);
            let options = RunOptions::inproc(strategy);
            runtime::threads::on_tick_pool(|| {
                let mut pipeline = InprocPipeline::new(&scenario, &options).expect("the preset is valid");
                let mut allocating = Vec::with_capacity(1024);
                let before_run = count();
                let mut tick = 0u64;
                while !pipeline.state().header.run_over() && tick < 200 {
                    let before = count();
                    pipeline.tick().expect("the preset runs");
                    let n = count() - before;
                    if n > 0 && allocating.len() < allocating.capacity() {
                        allocating.push((tick, n));
                    }
                    tick += 1;
                }
                assert!(tick >= 5, "{preset:?} mu {mu}: only {tick} ticks");
                assert_eq!(
                    count() - before_run,
                    0,
                    "{preset:?} mu {mu} {strategy:?}: (tick, allocations) {allocating:?}"
                );
                ticks += tick;
            });
        }
    }
    assert!(ticks >= 100, "{ticks} ticks");
}
