//! Issue 6, long run: what the logger keeps in memory while it writes, counted in live heap
//! bytes by this binary's allocator (RSS is too coarse and too noisy for a test).
//!
//! An MCAP file's summary (written by `finish()`) needs one chunk index entry per chunk, so the
//! logger's MCAP writer keeps them until the file ends, and every flush closes a chunk. The entry
//! is 15 u64 (start, end, offset and length of the chunk, one message index offset per channel
//! slot, the message indexes' length, compressed and uncompressed size): 120 B. The writer reserves
//! [`CHUNK_INDEX_RESERVED`] entries up front, so
//! - the writer alone, driven past its reservation with thousands of small chunks, must grow by
//!   exactly what a vector of 120-B entries grows by beyond that reservation, and by nothing
//!   before it (`the_writers_heap_...`);
//! - the whole logger, in a file of fewer chunks than that, must not grow at all within a file,
//!   and must return to the same level at every rotation (`logger_memory_...`).
//!
//! The two tests share the process-wide counter, so they take turns (`SERIAL`).

use rtmaster::logger::mcap_writer::{Buffers, CHUNK_INDEX_RESERVED, MAX_CHANNELS, McapWriter};
use rtmaster::logger::{self, Hooks, RunInfo, selftest::synthetic_record};
use rtmaster_shared::config::Config;
use rtmaster_system_tests::temp_dir;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::{Mutex, MutexGuard};

/// Tracks the live heap bytes of the whole process, and of each thread, and forwards everything
/// to `System`.
struct LiveBytes;

static LIVE: AtomicI64 = AtomicI64::new(0);

thread_local! {
    /// Bytes this thread allocated less those it freed: the writer test's measure, which no other
    /// thread (the test harness's) can disturb. A constant initialiser and no destructor: reading
    /// it allocates nothing.
    static THREAD_LIVE: Cell<i64> = const { Cell::new(0) };
}

fn count(bytes: i64) {
    LIVE.fetch_add(bytes, Ordering::Relaxed);
    let _ = THREAD_LIVE.try_with(|c| c.set(c.get() + bytes));
}

unsafe impl GlobalAlloc for LiveBytes {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count(layout.size() as i64);
        // SAFETY: forwarded unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        count(-(layout.size() as i64));
        // SAFETY: forwarded unchanged.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count(new_size as i64 - layout.size() as i64);
        // SAFETY: forwarded unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: LiveBytes = LiveBytes;

/// One test at a time: `LIVE` counts every thread's allocations.
fn serial() -> MutexGuard<'static, ()> {
    static SERIAL: Mutex<()> = Mutex::new(());
    SERIAL
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// A chunk index entry, as the MCAP summary's Chunk Index record needs it (see the module's doc):
/// 4 + 8 + 3 = 15 u64 = 120 B.
const ENTRY_WORDS: usize = 4 + MAX_CHANNELS + 3;
const ENTRY_BYTES: i64 = (ENTRY_WORDS * 8) as i64;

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

/// Chunk counts at which the writer test samples the heap: within the reservation, just past
/// it, and at the next few doublings of a doubling vector (any other growth works as well).
const SAMPLED_CHUNKS: [usize; 8] = [1, 512, 1024, 1025, 2048, 3000, 4096, 8192];

/// The capacity of a vector of chunk index entries reserved for [`CHUNK_INDEX_RESERVED`] after
/// each of `SAMPLED_CHUNKS` pushes: std's growth, whatever it is, measured on an element of the
/// same size and alignment as the writer's.
fn index_capacities() -> [usize; SAMPLED_CHUNKS.len()] {
    let mut v: Vec<[u64; ENTRY_WORDS]> = Vec::with_capacity(CHUNK_INDEX_RESERVED);
    let mut caps = [0; SAMPLED_CHUNKS.len()];
    for n in 1..=SAMPLED_CHUNKS[SAMPLED_CHUNKS.len() - 1] {
        v.push([0; ENTRY_WORDS]);
        if let Some(i) = SAMPLED_CHUNKS.iter().position(|&s| s == n) {
            caps[i] = v.capacity();
        }
    }
    caps
}

#[test]
fn the_writers_heap_grows_by_one_index_entry_per_chunk_and_only_beyond_its_reservation() {
    let _serial = serial();
    let caps = index_capacities();
    assert!(
        SAMPLED_CHUNKS[2] == CHUNK_INDEX_RESERVED && caps[2] == CHUNK_INDEX_RESERVED,
        "the samples straddle the reservation ({CHUNK_INDEX_RESERVED} entries): move them"
    );
    // 8192 chunks of 4 messages of 64 B each, every chunk closed by a flush, into a sink (a
    // Vec<u8> output would be counted as the writer's heap).
    const MESSAGES_PER_CHUNK: u32 = 4;
    let data = [0x5Au8; 64];
    let mut w = McapWriter::new(std::io::sink(), "ros2", "test", Buffers::new(1).unwrap()).unwrap();
    let schema = w.add_schema("a/msg/A", "ros2msg", b"uint8[] x").unwrap();
    let ch = w
        .add_channel(schema, "/a", "cdr", &BTreeMap::new())
        .unwrap();
    let mut live = [0i64; SAMPLED_CHUNKS.len()];
    let mut seq = 0u32;
    for chunk in 1..=SAMPLED_CHUNKS[SAMPLED_CHUNKS.len() - 1] {
        for _ in 0..MESSAGES_PER_CHUNK {
            let t = u64::from(seq) * 1_000_000;
            w.write_message(ch, seq, t, t, &data).unwrap();
            seq += 1;
        }
        w.flush().unwrap();
        if let Some(i) = SAMPLED_CHUNKS.iter().position(|&n| n == chunk) {
            live[i] = THREAD_LIVE.with(Cell::get);
        }
    }
    w.finish().unwrap();
    // Growth since the first chunk (all buffers at their size by then) against what the index
    // alone costs: 120 B per entry the vector holds room for beyond the reservation.
    let mut rows = Vec::new();
    for (i, &n) in SAMPLED_CHUNKS.iter().enumerate() {
        let growth = live[i] - live[0];
        let expected = ENTRY_BYTES * (caps[i] - CHUNK_INDEX_RESERVED) as i64;
        rows.push((n, growth, expected));
    }
    let beyond = (live[7] - live[2]) / (SAMPLED_CHUNKS[7] - SAMPLED_CHUNKS[2]) as i64;
    eprintln!(
        "MEASURED mcap writer heap (chunks, growth since chunk 1 in B, a {ENTRY_BYTES}-B entry \
         vector's growth): {rows:?}; {beyond} B per chunk from {} to {} chunks",
        SAMPLED_CHUNKS[2], SAMPLED_CHUNKS[7]
    );
    // The smallest leak, one byte per chunk, has added 511 B by the second sample (a byte per
    // message four times that): 64 B of tolerance cannot hide it.
    for &(n, growth, expected) in &rows {
        assert!(
            (growth - expected).abs() < 64,
            "after {n} chunks the writer's heap grew by {growth} B; its chunk index accounts for \
             {expected} B: {rows:?}"
        );
    }
}

#[test]
fn logger_memory_is_level_within_a_file_and_returns_at_every_rotation() {
    let _serial = serial();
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
    // Whatever a file would leave behind (its index entries, its attachment and metadata
    // index entries with their names, a chunk's bytes) is at least one 120-B entry's worth per
    // file; the level itself moved by at most 10 B when this was written.
    let files_after_base = (s.len() - 6) as i64;
    assert!(
        worst < ENTRY_BYTES * files_after_base,
        "the logger's heap grew across rotations by {worst} B: {s:?}"
    );

    // Part 2: one file, 450 s of record time, a chunk closed by every 50-ms flush (wall time)
    // and every 1 MiB (≈ 1250 cycles): ≈ 360 chunks plus 20 per second the test runs, within
    // the index's reservation even on a machine ten times slower, so the index costs nothing
    // more here (its cost beyond is the writer test's). Nothing else may grow within a file: a
    // leak of one allocation per chunk adds at least a byte per chunk, one per message far more
    // (several messages a cycle, 400 000 cycles). The open chunk's buffers reach their size
    // within the first chunks, before the first sample used (50 s).
    let mut cfg = Config::default_config();
    cfg.log.flush_interval_ms = 50;
    let files = log_cycles(&cfg, "mem_one_file", 450_001, 10_000);
    assert_eq!(files.len(), 1);
    let s = samples();
    let (chunks, uncompressed) = chunk_count(&files[0]);
    let growth = s[45] - s[5];
    // Chunks are spread evenly enough over record time for 40/45 of them to fall in between.
    let chunks_between = (chunks * 40 / 45).max(1) as i64;
    eprintln!(
        "MEASURED logger heap within one file: {growth:+} B from 50 s to 450 s, {chunks} chunks \
         in the file ({chunks_between} in between); samples {s:?}"
    );
    assert!(
        chunks as u64 >= uncompressed >> 20,
        "at least one chunk per MiB: {chunks} for {uncompressed} B"
    );
    assert!(
        chunks <= CHUNK_INDEX_RESERVED,
        "{chunks} chunks: beyond the index's reservation the index grows; shorten this file"
    );
    assert!(
        growth < chunks_between,
        "the logger's heap grew by {growth} B within one file over {chunks_between} chunks, \
         with the chunk index reserved: something is kept per chunk or per message"
    );
}
