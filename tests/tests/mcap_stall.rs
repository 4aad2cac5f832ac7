//! A stalled logger never stalls the producer: pushes keep returning at once, a full queue counts
//! drops, and the push path performs zero heap allocations (counted by this binary's allocator).
//! The drop total written into later records makes the gap visible in the log itself.

use rtmaster::inspect::{self, Window};
use rtmaster::logger::{self, RunInfo, selftest::synthetic_record};
use rtmaster_shared::config::Config;
use rtmaster_shared::record::{EventKind, EventLevel, EventRecord, NO_JOINT};
use rtmaster_system_tests::temp_dir;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Counts allocations made by threads that asked for it, and forwards everything to `System`.
struct Counting;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCATIONS.with(|a| a.set(a.get() + 1));
        }
        // SAFETY: forwarded unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCATIONS.with(|a| a.set(a.get() + 1));
        }
        // SAFETY: forwarded unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Allocations `f` makes on this thread.
fn allocations_in(f: impl FnOnce()) -> u64 {
    ALLOCATIONS.with(|a| a.set(0));
    COUNTING.with(|c| c.set(true));
    f();
    COUNTING.with(|c| c.set(false));
    ALLOCATIONS.with(Cell::get)
}

#[test]
fn allocator_counts_allocations() {
    // The check below would pass vacuously if the counter were broken.
    let n = allocations_in(|| drop(std::hint::black_box(vec![1u8; 100])));
    assert_eq!(n, 1);
}

#[test]
fn stalled_logger_makes_the_producer_count_drops_without_waiting_or_allocating() {
    let mut cfg = Config::default_config();
    cfg.log.queue_capacity_cycles = 1_000;
    let dir = temp_dir("stall");
    let stalled = Arc::new(AtomicBool::new(true));
    let in_hook = Arc::new(AtomicBool::new(false));
    let (s, h) = (stalled.clone(), in_hook.clone());
    // The logger blocks at the top of its first pass until released: a disk that hangs.
    let hook = Box::new(move || {
        while s.load(Ordering::Acquire) {
            h.store(true, Ordering::Release);
            std::thread::sleep(Duration::from_millis(1));
        }
    });
    let info = RunInfo::from_config(&cfg, "stall", "lockstep", "test");
    let (producer, handle) = logger::start_with_hook(&cfg, &dir, info, hook).unwrap();
    while !in_hook.load(Ordering::Acquire) {
        std::thread::sleep(Duration::from_millis(1));
    }

    let period = cfg.cycle.period_ns;
    let records: Vec<_> = (0..1_500).map(|k| synthetic_record(k, period, 6)).collect();
    let event = EventRecord {
        cycle: 7,
        scheduled_ns: 7 * period,
        level: EventLevel::Warn,
        kind: EventKind::DeadlineMissed,
        joint: NO_JOINT,
        value: 1.0,
        value2: 0.0,
    };
    let mut accepted = 0u64;
    let mut slowest = Duration::ZERO;
    let started = Instant::now();
    let allocations = allocations_in(|| {
        for r in &records {
            let mut r = *r;
            r.log_drops_total = producer.cycle_drops_total();
            let t0 = Instant::now();
            accepted += producer.push_cycle(&r) as u64;
            slowest = slowest.max(t0.elapsed());
        }
        for _ in 0..5_000 {
            producer.push_event(&event);
        }
    });
    let elapsed = started.elapsed();
    assert_eq!(allocations, 0, "push_cycle / push_event allocated");
    assert_eq!(accepted, 1_000, "exactly the queue's capacity is accepted");
    assert_eq!(producer.cycle_drops_total(), 500);
    assert_eq!(
        producer.event_drops_total(),
        5_000 - logger::EVENT_QUEUE_CAPACITY as u64
    );
    // Returning at all proves no push waited for the stalled logger; bound it loosely anyway.
    assert!(
        elapsed < Duration::from_secs(2),
        "pushes took {elapsed:?}, slowest {slowest:?}"
    );

    // Release the logger; once it has drained, a later record carries the drop total.
    stalled.store(false, Ordering::Release);
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let mut r = synthetic_record(2_000, period, 6);
        r.log_drops_total = producer.cycle_drops_total();
        if producer.push_cycle(&r) {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "logger never drained after the stall"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let summary = handle.finish().unwrap();
    assert_eq!(summary.cycles_written, 1_001);
    assert!(summary.cycle_drops >= 500);
    assert_eq!(summary.queue_high_water, 1_000);

    let s = inspect::summarise(&inspect::load(&dir.join("stall"), Window::default()).unwrap());
    assert_eq!(s.cycles_logged, 1_001);
    assert_eq!(s.log_drops_total, summary.cycle_drops);
    // cycles 1000..=1999 never reached the log: 500 dropped, 500 never produced.
    assert_eq!(s.gaps, vec![[1_000, 1_999]]);
    std::fs::remove_dir_all(&dir).ok();
}
