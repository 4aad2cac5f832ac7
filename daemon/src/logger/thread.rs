//! The logger thread's loop: drain both queues, encode, write, flush on time, rotate, report.
//!
//! It sleeps on a timer instead of blocking on a channel so the producer never has to wake it
//! (a wake is a futex syscall on the RT thread). It wakes once per flush period: drains what
//! queued since, writes it, flushes. Any write error ends writing for good with an alarm; the
//! queues then fill and the producer counts drops, but never waits.

use super::bag::{self, FileCounts};
use super::events::{self, RateLimit, Verdict};
use super::joints::{self, JointsHealth};
use super::producer::Queues;
use super::sink::{self, McapFile};
use super::{LogSummary, RunInfo};
use crate::live::{self, Feed, LiveServer};
use mcap::records::Metadata;
use rtmaster_shared::cdr::CdrWriter;
use rtmaster_shared::cdr::encode::{DiagnosticStatus, LogEntry};
use rtmaster_shared::config::Config;
use rtmaster_shared::record::{CycleRecord, EventRecord};
use rtmaster_shared::topics::{CycleContext, Encoder, TOPICS};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Longest sleep between drains, whatever the flush interval. The thread normally sleeps until
/// the next flush is due (≤ 500 ms, far below the queue's ≥ 5 s): every wake-up re-warms caches
/// and the zstd context, and that, not compression, was most of the logger's cost. Measured with
/// `rtmaster log-selftest --rate-hz 1000` (6 joints, zstd 1, 2-core VM): a wake every 5 ms cost
/// 16 µs of logger CPU per cycle, every 20 ms 12 µs, every 250 ms (once per flush) 7.9 µs.
pub const MAX_SLEEP: Duration = Duration::from_millis(500);
/// Diagnostics period in record time.
const DIAGNOSTICS_PERIOD_NS: u64 = 1_000_000_000;
/// The diagnostics topic of the table and its encoder (the logger computes one set of statuses
/// per period, so the table has one such topic).
const DIAGNOSTICS_ENCODER: (usize, DiagnosticsEncoder) = {
    let mut i = 0;
    loop {
        if let Encoder::Diagnostics(f) = TOPICS[i].encoder {
            break (i, f);
        }
        i += 1;
    }
};
type DiagnosticsEncoder = fn(&mut CdrWriter, u64, &[DiagnosticStatus<'_>]);
/// Deadline-miss messages allowed per second before the rest are summarised.
const DEADLINE_MISS_LIMIT: u32 = 10;

/// Caller code the logger thread runs (see [`super::Hooks`]).
pub struct Hooks {
    pub before_drain: Box<dyn FnMut() + Send>,
    pub on_cycle: Box<dyn FnMut(&CycleRecord) + Send>,
    pub on_event: Box<dyn FnMut(&EventRecord) + Send>,
    /// Asked every pass for a metadata record learnt after the start (the emulators' real-time
    /// settings): written into the open file at once and into every later file after its
    /// `rtmaster` record.
    pub late_metadata: Box<dyn FnMut() -> Option<Metadata> + Send>,
}

impl Default for Hooks {
    fn default() -> Hooks {
        Hooks {
            before_drain: Box::new(|| {}),
            on_cycle: Box::new(|_| {}),
            on_event: Box::new(|_| {}),
            late_metadata: Box::new(|| None),
        }
    }
}

/// State the caller's handle shares with the thread.
#[derive(Debug, Default)]
pub(crate) struct Shared {
    pub stop: AtomicBool,
    pub failed: AtomicBool,
    pub error: Mutex<Option<String>>,
}

pub(crate) struct Settings {
    pub session_dir: PathBuf,
    pub zstd_level: i32,
    pub flush_interval: Duration,
    pub rotate_size_bytes: u64,
    pub rotate_interval_ns: u64,
}

impl Settings {
    pub fn from_config(cfg: &Config, session_dir: PathBuf) -> Settings {
        Settings {
            session_dir,
            zstd_level: cfg.log.zstd_level,
            flush_interval: Duration::from_millis(cfg.log.flush_interval_ms as u64),
            rotate_size_bytes: cfg.log.rotate_size_mb.saturating_mul(1 << 20).max(1 << 20),
            rotate_interval_ns: cfg
                .log
                .rotate_interval_s
                .saturating_mul(1_000_000_000)
                .max(1),
        }
    }
}

pub(crate) struct Logger {
    pub settings: Settings,
    pub info: RunInfo,
    pub config_toml: String,
    pub queues: Arc<Queues>,
    pub shared: Arc<Shared>,
    pub file: Option<McapFile>,
    pub file_index: usize,
    pub summary: LogSummary,
    cdr: CdrWriter,
    rate_limit: RateLimit,
    next_diagnostics_ns: u64,
    last_flush: Instant,
    flush_count: u64,
    flush_max: Duration,
    flush_last: Duration,
    bytes_in_finished_files: u64,
    diag_values: Vec<(String, String)>,
    /// Per-joint health for `/diagnostics`, and one reused key/value list per joint.
    health: JointsHealth,
    joint_values: Vec<Vec<(String, String)>>,
    late_metadata: Vec<Metadata>,
    /// The finished file's buffers and zstd context, for the next one.
    spare_buffers: Option<sink::FileBuffers>,
    /// What each finished file holds, for `metadata.yaml` (reserved at the start: a push at
    /// rotation allocates nothing for the first [`FILE_COUNTS_RESERVED`] files).
    file_counts: Vec<FileCounts>,
    live: Option<LiveLink>,
}

/// The live view, when enabled: its server and the logger's end of its feed.
struct LiveLink {
    server: LiveServer,
    feed: Feed,
    /// Losses counted at the previous `/diagnostics`, for the "last second" verdict.
    lost_before: u64,
    values: Vec<(String, String)>,
}

/// Longest sleep between drains while a live client is subscribed: its plots then lag by at
/// most this much instead of a whole flush period (the file is still flushed on its own period).
pub const LIVE_DRAIN_INTERVAL: Duration = Duration::from_millis(50);

/// Files of a session whose counts fit without reallocating.
const FILE_COUNTS_RESERVED: usize = 256;

fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

impl Logger {
    pub fn new(
        settings: Settings,
        info: RunInfo,
        config_toml: String,
        queues: Arc<Queues>,
        shared: Arc<Shared>,
        first: McapFile,
        live: Option<(LiveServer, Feed)>,
    ) -> Logger {
        Logger {
            settings,
            info,
            config_toml,
            queues,
            shared,
            file: Some(first),
            file_index: 0,
            summary: LogSummary::default(),
            cdr: CdrWriter::with_capacity(4096),
            rate_limit: RateLimit::new(DEADLINE_MISS_LIMIT, 1_000_000_000),
            next_diagnostics_ns: 0,
            last_flush: Instant::now(),
            flush_count: 0,
            flush_max: Duration::ZERO,
            flush_last: Duration::ZERO,
            bytes_in_finished_files: 0,
            diag_values: Vec::new(),
            health: JointsHealth::default(),
            joint_values: Vec::new(),
            late_metadata: Vec::new(),
            spare_buffers: None,
            file_counts: Vec::with_capacity(FILE_COUNTS_RESERVED),
            live: live.map(|(server, feed)| LiveLink {
                server,
                feed,
                lost_before: 0,
                values: Vec::new(),
            }),
        }
    }

    fn failed(&self) -> bool {
        self.shared.failed.load(Ordering::Acquire)
    }

    fn fail(&mut self, mut message: String) {
        // The mcap/zstd writers wrap the io::Error and lose ENOSPC: say how full the disk is.
        if let Some(free_kib) = free_space_kib(&self.settings.session_dir) {
            message.push_str(&format!(
                " (free space in {}: {free_kib} KiB{})",
                self.settings.session_dir.display(),
                if free_kib < 1024 {
                    ": the disk is full"
                } else {
                    ""
                }
            ));
        }
        eprintln!("rtmaster: ALARM: logging stopped: {message}");
        *self.shared.error.lock().unwrap_or_else(|p| p.into_inner()) = Some(message);
        self.shared.failed.store(true, Ordering::Release);
        self.queues.closed.store(true, Ordering::Release);
        // The file stays footer-less; `rtmaster recover` salvages it.
        self.file = None;
    }

    /// The thread body. `hooks.before_drain` runs at the top of every pass (tests stall the
    /// logger here); the observers see every record written.
    pub fn run(mut self, mut hooks: Hooks) -> Result<LogSummary, String> {
        let _ = self.queues.logger.set(std::thread::current());
        let cpu_start_ns = thread_cpu_ns();
        loop {
            (hooks.before_drain)();
            let stopping = self.shared.stop.load(Ordering::Acquire);
            if !self.failed()
                && let Err(e) = self.pass(&mut hooks)
            {
                self.fail(e);
            }
            let drained = self.queues.cycles.is_empty() && self.queues.events.is_empty();
            if stopping && (drained || self.failed()) {
                break;
            }
            // A producer faster than the disk (sim) keeps the queue non-empty: go on at once.
            // Otherwise sleep until the next flush is due; `finish()` unparks us to stop early.
            if !stopping && (drained || self.failed()) {
                std::thread::park_timeout(self.sleep_time());
            }
        }
        if !self.failed()
            && let Err(e) = self.close_file()
        {
            self.fail(e);
        }
        if let Some(l) = self.live.take() {
            l.server.stop();
        }
        self.queues.closed.store(true, Ordering::Release);
        // Listed at the end, not pushed at every rotation: a small allocation that outlives
        // its file splits the heap's free space and RSS crept up by ≈ 30 KB per rotation.
        self.summary.files = (0..=self.file_index)
            .map(|i| sink::file_path(&self.settings.session_dir, &self.info.session, i))
            .collect();
        // A finished session only: after a failure the last file has no footer.
        if !self.failed()
            && let Err(e) = bag::write_metadata(
                &self.settings.session_dir,
                &self.summary.files,
                &self.file_counts,
            )
        {
            self.fail(e);
        }
        self.summary.cycle_drops = self.queues.cycle_drops.load(Ordering::Relaxed);
        self.summary.event_drops = self.queues.event_drops.load(Ordering::Relaxed);
        self.summary.logger_cpu_ns = thread_cpu_ns() - cpu_start_ns;
        self.summary.bytes_written = self.bytes_in_finished_files;
        self.summary.flush_max_ns = self.flush_max.as_nanos() as u64;
        match self
            .shared
            .error
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
        {
            Some(e) => Err(e),
            None => Ok(self.summary),
        }
    }

    /// One drain of both queues, then a flush if one is due. At most one queue's worth of cycles
    /// per pass, so a producer that never lets the queue empty cannot postpone the flush.
    fn pass(&mut self, hooks: &mut Hooks) -> Result<(), String> {
        let queued = self.queues.cycles.len();
        self.summary.queue_high_water = self.summary.queue_high_water.max(queued);
        for _ in 0..self.queues.cycles.capacity() {
            let Some(rec) = self.queues.cycles.pop() else {
                break;
            };
            (hooks.on_cycle)(&rec);
            self.write_cycle(&rec)?;
        }
        while let Some(ev) = self.queues.events.pop() {
            (hooks.on_event)(&ev);
            self.write_event(&ev)?;
        }
        if let Some(l) = &mut self.live {
            l.feed.wake_clients();
        }
        if let Some(m) = (hooks.late_metadata)() {
            self.file_mut().write_metadata(&m)?;
            self.late_metadata.push(m);
        }
        if self.last_flush.elapsed() >= self.settings.flush_interval {
            let t0 = Instant::now();
            self.file_mut().flush()?;
            self.flush_last = t0.elapsed();
            self.flush_max = self.flush_max.max(self.flush_last);
            self.flush_count += 1;
            self.last_flush = Instant::now();
        }
        Ok(())
    }

    /// Until the next flush is due (at least 1 ms, at most [`MAX_SLEEP`], and at most
    /// [`LIVE_DRAIN_INTERVAL`] while a live client is subscribed).
    fn sleep_time(&mut self) -> Duration {
        let watched = self.live.as_mut().is_some_and(|l| l.feed.has_subscribers());
        let max = if watched {
            LIVE_DRAIN_INTERVAL
        } else {
            MAX_SLEEP
        };
        self.settings
            .flush_interval
            .saturating_sub(self.last_flush.elapsed())
            .clamp(Duration::from_millis(1), max)
    }

    /// The message in `self.cdr` into the open file and to the live view's subscribers: the
    /// same bytes. `cycle` is set for the per-cycle topics (a live client may ask for fewer).
    fn emit(
        &mut self,
        topic: usize,
        seq: u32,
        cycle: Option<u64>,
        stamp: u64,
    ) -> Result<(), String> {
        let file = self.file.as_mut().expect("open file");
        file.write(topic, seq, stamp, self.cdr.bytes())?;
        if let Some(l) = &mut self.live {
            l.feed.publish(topic, cycle, stamp, self.cdr.bytes());
        }
        Ok(())
    }

    fn file_mut(&mut self) -> &mut McapFile {
        self.file.as_mut().expect("an open file while not failed")
    }

    fn stamp_ns(&self, scheduled_ns: u64) -> u64 {
        self.info.start_wall_ns + scheduled_ns
    }

    fn write_cycle(&mut self, rec: &CycleRecord) -> Result<(), String> {
        self.maybe_rotate(rec.scheduled_ns)?;
        let stamp = self.stamp_ns(rec.scheduled_ns);
        let seq = rec.cycle as u32;
        let file = self.file.as_mut().expect("open file");
        file.first_record_ns.get_or_insert(rec.scheduled_ns);
        for (i, t) in TOPICS.iter().enumerate() {
            if let Encoder::Cycle(encode) = t.encoder {
                let ctx = CycleContext {
                    joint_names: &self.info.joint_names,
                };
                encode(&mut self.cdr, stamp, &ctx, rec);
                self.emit(i, seq, Some(rec.cycle), stamp)?;
            }
        }
        self.summary.cycles_written += 1;
        self.health.on_cycle(rec);
        if rec.scheduled_ns >= self.next_diagnostics_ns {
            self.next_diagnostics_ns = rec.scheduled_ns + DIAGNOSTICS_PERIOD_NS;
            self.write_diagnostics(rec)?;
        }
        Ok(())
    }

    fn maybe_rotate(&mut self, record_ns: u64) -> Result<(), String> {
        let file = self.file.as_ref().expect("open file");
        let too_big = file.size_bytes() >= self.settings.rotate_size_bytes;
        let too_old = file
            .first_record_ns
            .is_some_and(|t0| record_ns.saturating_sub(t0) >= self.settings.rotate_interval_ns);
        if !(too_big || too_old) {
            return Ok(());
        }
        self.close_file()?;
        self.file_index += 1;
        let path = sink::file_path(
            &self.settings.session_dir,
            &self.info.session,
            self.file_index,
        );
        let buffers = match self.spare_buffers.take() {
            Some(b) => b,
            None => sink::FileBuffers::new(self.settings.zstd_level)?,
        };
        let mut file = McapFile::create(
            path,
            buffers,
            &self.info,
            &self.config_toml,
            self.file_index,
        )?;
        for m in &self.late_metadata {
            file.write_metadata(m)?;
        }
        self.file = Some(file);
        self.last_flush = Instant::now();
        Ok(())
    }

    fn close_file(&mut self) -> Result<(), String> {
        if let Some(summary) = self.rate_limit.take_summary() {
            self.write_log(&summary)?;
        }
        let Some(file) = self.file.take() else {
            return Ok(());
        };
        let end = BTreeMap::from([
            ("messages".to_string(), file.messages.to_string()),
            (
                "cycles_written_total".to_string(),
                self.summary.cycles_written.to_string(),
            ),
            (
                "log_drops_total".to_string(),
                self.queues.cycle_drops.load(Ordering::Relaxed).to_string(),
            ),
            (
                "event_drops_total".to_string(),
                self.queues.event_drops.load(Ordering::Relaxed).to_string(),
            ),
        ]);
        let counts = file.counts;
        let (bytes, buffer) = file.finish(end)?;
        self.file_counts.push(counts);
        self.bytes_in_finished_files += bytes;
        self.spare_buffers = Some(buffer);
        Ok(())
    }

    fn write_event(&mut self, ev: &EventRecord) -> Result<(), String> {
        self.health.on_event(ev);
        if let Some(summary) = self.rate_limit.roll(ev.scheduled_ns) {
            self.write_log(&summary)?;
        }
        if let Verdict::Suppress = self.rate_limit.judge(ev) {
            return Ok(());
        }
        self.write_log(ev)
    }

    fn write_log(&mut self, ev: &EventRecord) -> Result<(), String> {
        let text = events::render(ev, &self.info.joint_names);
        let stamp = self.stamp_ns(ev.scheduled_ns);
        let entry = LogEntry {
            level: ev.level as u8,
            name: "rtmaster",
            msg: &text,
            file: "",
            function: events::kind_name(ev.kind),
            // Events have no source line; the cycle number is what a reader needs.
            line: ev.cycle as u32,
        };
        let seq = self.summary.events_written as u32;
        for (i, t) in TOPICS.iter().enumerate() {
            if let Encoder::Event(encode) = t.encoder {
                encode(&mut self.cdr, stamp, &entry);
                self.emit(i, seq, None, stamp)?;
            }
        }
        self.summary.events_written += 1;
        Ok(())
    }

    fn write_diagnostics(&mut self, rec: &CycleRecord) -> Result<(), String> {
        if let Some(summary) = self.rate_limit.roll(rec.scheduled_ns) {
            self.write_log(&summary)?;
        }
        let drops = self.queues.cycle_drops.load(Ordering::Relaxed);
        let event_drops = self.queues.event_drops.load(Ordering::Relaxed);
        let file = self.file.as_ref().expect("open file");
        let file_bytes = file.size_bytes();
        let values = [
            ("queue_len", self.queues.cycles.len().to_string()),
            (
                "queue_high_water",
                self.summary.queue_high_water.to_string(),
            ),
            ("queue_capacity", self.queues.cycles.capacity().to_string()),
            ("log_drops_total", drops.to_string()),
            ("event_drops_total", event_drops.to_string()),
            ("cycles_written", self.summary.cycles_written.to_string()),
            ("flush_count", self.flush_count.to_string()),
            (
                "flush_last_ms",
                format!("{:.3}", self.flush_last.as_secs_f64() * 1e3),
            ),
            (
                "flush_max_ms",
                format!("{:.3}", self.flush_max.as_secs_f64() * 1e3),
            ),
            ("file_bytes", file_bytes.to_string()),
            (
                "bytes_written_total",
                (self.bytes_in_finished_files + file_bytes).to_string(),
            ),
            ("file", file.path.display().to_string()),
        ];
        self.diag_values.clear();
        self.diag_values
            .extend(values.into_iter().map(|(k, v)| (k.to_string(), v)));
        let (level, message) = if drops + event_drops > 0 {
            (1, "log queue overflowed: records dropped")
        } else {
            (0, "ok")
        };
        let stamp = self.stamp_ns(rec.scheduled_ns);
        let health = self.health.joints();
        self.joint_values.resize_with(health.len(), Vec::new);
        let mut verdicts = Vec::with_capacity(health.len());
        let mut names = Vec::with_capacity(health.len());
        for (i, (h, values)) in health.iter().zip(&mut self.joint_values).enumerate() {
            h.values(values);
            verdicts.push(h.verdict());
            let joint = self.info.joint_names.get(i).map_or("?", String::as_str);
            names.push((joints::status_name(joint), format!("bus index {i}")));
        }
        let mut statuses = vec![DiagnosticStatus {
            level,
            name: "rtmaster: logger",
            message,
            hardware_id: "",
            values: &self.diag_values,
        }];
        let live_status = self.live.as_mut().map(|l| {
            let (clients, totals) = l.feed.hub().stats();
            let verdict = live::diagnostics(
                l.server.local_addr,
                &clients,
                &totals,
                l.lost_before,
                &mut l.values,
            );
            l.lost_before = totals.lost;
            verdict
        });
        if let (Some((level, message)), Some(l)) = (&live_status, &self.live) {
            statuses.push(DiagnosticStatus {
                level: *level,
                name: "rtmaster: live",
                message,
                hardware_id: "",
                values: &l.values,
            });
        }
        for (((level, message), (name, hardware_id)), values) in
            verdicts.iter().zip(&names).zip(&self.joint_values)
        {
            statuses.push(DiagnosticStatus {
                level: *level,
                name,
                message,
                hardware_id,
                values,
            });
        }
        // The statuses borrow the logger's own buffers: encode, then emit once they are gone.
        let (topic, encode) = DIAGNOSTICS_ENCODER;
        encode(&mut self.cdr, stamp, &statuses);
        drop(statuses);
        self.health.next_window();
        let seq = (rec.scheduled_ns / DIAGNOSTICS_PERIOD_NS) as u32;
        self.emit(topic, seq, None, stamp)
    }
}

/// Space available to unprivileged writers on the file system holding `dir`, KiB.
fn free_space_kib(dir: &std::path::Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let path = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
    // SAFETY: statvfs writes into the zeroed struct we pass; the path is NUL-terminated.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(path.as_ptr(), &mut st) } != 0 {
        return None;
    }
    Some(st.f_bavail as u64 * st.f_frsize as u64 / 1024)
}
