//! Issue 6, long run: what the logger keeps in memory while it writes, counted in live heap
//! bytes by this binary's allocator (RSS is too coarse and too noisy for a test).
//!
//! An MCAP file's summary (written by `finish()`) needs one chunk index per chunk, so the mcap
//! writer keeps them until the file ends, and every flush closes a chunk. The logger's heap
//! therefore grows by a fixed amount per chunk within a file and must return to the same level
//! at every rotation. Both are asserted here; the per-chunk figure is printed for
//! docs/reliability.md.

use rtmaster::logger::{self, Hooks, RunInfo, selftest::synthetic_record};
use rtmaster_shared::config::Config;
use rtmaster_system_tests::temp_dir;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicI64, Ordering};

/// Tracks the live heap bytes of the whole process and forwards everything to `System`.
struct LiveBytes;

static LIVE: AtomicI64 = AtomicI64::new(0);

unsafe impl GlobalAlloc for LiveBytes {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LIVE.fetch_add(layout.size() as i64, Ordering::Relaxed);
        // SAFETY: forwarded unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size() as i64, Ordering::Relaxed);
        // SAFETY: forwarded unchanged.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LIVE.fetch_add(new_size as i64 - layout.size() as i64, Ordering::Relaxed);
        // SAFETY: forwarded unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: LiveBytes = LiveBytes;

const MAX_SAMPLES: usize = 64;

/// Live heap bytes seen by the logger thread just before it writes cycle k·`every` (the hook
/// runs before the write, so with rotation every `every` cycles each sample is a file at its
/// fullest).
static SAMPLES: [AtomicI64; MAX_SAMPLES] = [const { AtomicI64::new(i64::MIN) }; MAX_SAMPLES];

fn samples() -> Vec<i64> {
    SAMPLES
        .iter()
        .map(|s| s.load(Ordering::Relaxed))
        .take_while(|&v| v != i64::MIN)
        .collect()
}

/// Logs `cycles` synthetic cycles through the real logger thread (waiting pushes: nothing is
/// dropped); returns the files written.
fn log_cycles(cfg: &Config, name: &str, cycles: u64, every: u64) -> Vec<std::path::PathBuf> {
    for s in &SAMPLES {
        s.store(i64::MIN, Ordering::Relaxed);
    }
    let dir = temp_dir(name);
    let mut info = RunInfo::from_config(cfg, name, "lockstep", "test: none");
    info.start_wall_ns = 1_765_000_000_000_000_000;
    let hooks = Hooks {
        on_cycle: Box::new(move |r| {
            let i = (r.cycle / every) as usize;
            if r.cycle % every == 0 && i < MAX_SAMPLES {
                SAMPLES[i].store(LIVE.load(Ordering::Relaxed), Ordering::Relaxed);
            }
        }),
        ..Hooks::default()
    };
    let (producer, handle) = logger::start_with(cfg, &dir, info, hooks).unwrap();
    let joints = cfg.joint_count();
    for k in 0..cycles {
        assert!(producer.push_cycle_waiting(&synthetic_record(k, cfg.cycle.period_ns, joints)));
    }
    let summary = handle.finish().unwrap();
    assert_eq!(summary.cycles_written, cycles);
    summary.files
}

/// (chunks, their uncompressed bytes) of a finished file.
fn chunk_count(file: &std::path::Path) -> (usize, u64) {
    let bytes = std::fs::read(file).unwrap();
    let chunks = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a finished file has a summary")
        .chunk_indexes;
    let uncompressed = chunks.iter().map(|c| c.uncompressed_size).sum();
    (chunks.len(), uncompressed)
}

#[test]
fn logger_memory_is_the_open_files_chunk_index_and_returns_at_every_rotation() {
    // Part 1: one file per second of record time, 40 files. Every sample is taken just before
    // a rotation; after the first few (allocator warm-up, queue and buffers reaching their
    // size) they must stay level: nothing survives a file.
    let mut cfg = Config::default_config();
    cfg.log.rotate_interval_s = 1;
    cfg.log.flush_interval_ms = 10;
    let files = log_cycles(&cfg, "mem_rotate", 40_000, 1000);
    assert_eq!(files.len(), 40, "one file per second of record time");
    let s = samples();
    assert_eq!(s.len(), 40);
    let base = s[5];
    let worst = s[5..].iter().max().unwrap() - base;
    eprintln!(
        "MEASURED logger heap at each 1-s rotation (files 5..40): {base} B, at most +{worst} B"
    );
    // A file's index varies with how many flushes fell into it (wall time): allow 64 chunks.
    assert!(
        worst < 64 * 1024,
        "the logger's heap grew across rotations by {worst} B: {s:?}"
    );

    // Part 2: one file, 450 s of record time, a chunk closed by every 10-ms flush and every
    // 1 MiB (≈ 1250 cycles). The open chunk's message index swings the heap by tens of KiB, so
    // the slope is taken over hundreds of chunks: growth between 50 s and 450 s divided by the
    // chunks written in between is what each chunk costs until the file is finished.
    let mut cfg = Config::default_config();
    cfg.log.flush_interval_ms = 10;
    let files = log_cycles(&cfg, "mem_one_file", 450_001, 10_000);
    assert_eq!(files.len(), 1);
    let s = samples();
    let (chunks, uncompressed) = chunk_count(&files[0]);
    let growth = s[45] - s[5];
    // Chunks are spread evenly enough over record time for 40/45 of them to fall in between.
    let chunks_between = (chunks * 40 / 45).max(1) as i64;
    let per_chunk = growth / chunks_between;
    eprintln!(
        "MEASURED logger heap within one file: +{growth} B from 50 s to 450 s, {chunks} chunks \
         in the file, ≈ {per_chunk} B per chunk; samples {s:?}"
    );
    assert!(
        chunks as u64 >= uncompressed >> 20,
        "at least one chunk per MiB: {chunks} for {uncompressed} B"
    );
    assert!(
        per_chunk < 1024,
        "each chunk costs {per_chunk} B of heap until the file ends: more than an index entry"
    );
}
