//! The MCAP logger: the RT thread pushes fixed-size records into preallocated lock-free queues,
//! a normal-priority thread (pinned to CPU 0 when allowed) encodes them as CDR and writes
//! `<dir>/<session>/<session>_<N>.mcap` (profile `ros2`, zstd chunks, message indexes).
//!
//! # Use
//! ```ignore
//! let info = logger::RunInfo::from_config(&cfg, "sim-20260101-120000", "lockstep", "SCHED_FIFO 80 on CPU 1");
//! let (producer, handle) = logger::start(&cfg, Path::new(&cfg.log.dir), info)?;   // before the loop
//! // in the loop, every cycle (never blocks, allocates, locks or makes a syscall):
//! rec.log_drops_total = producer.cycle_drops_total();
//! producer.push_cycle(&rec);
//! producer.push_event(&ev);            // rare events; text is rendered by the logger
//! // `sim` / lockstep (no deadline, faster than real time): wait for room instead of dropping
//! producer.push_cycle_waiting(&rec);
//! if handle.failed() { /* alarm already printed on stderr; keep running */ }
//! // after the loop:
//! let summary = handle.finish()?;      // drains, writes footers, fsyncs; Err if any write failed
//! ```
//! [`start_with`] adds [`Hooks`]: `on_cycle` / `on_event` run on the logger thread for every
//! record written (Table 1, a CSV trace), `before_drain` lets tests stall the logger.
//! Timestamps: `log_time = publish_time = header.stamp = start_wall_ns + record.scheduled_ns`;
//! the message `sequence` is the cycle number (truncated to u32).
//!
//! Topics: `/joint_states`, `/rtmaster/controller_state`, `/rtmaster/cycle_timing` (one message
//! per cycle each), `/diagnostics` (1 Hz of record time), `/rosout` (events; deadline misses
//! beyond 10 per second are summarised by one `Suppressed` line). Each file starts with a
//! `rtmaster` metadata record and the configuration as attachment `config.toml`, and ends with
//! a `rtmaster_end` metadata record.

pub mod bag;
mod events;
pub mod files;
mod joints;
pub mod mcap_writer;
mod producer;
pub mod selftest;
mod sink;
mod thread;

pub use events::{al_state_name, kind_from_code, kind_name, render as event_text};
pub use producer::LogProducer;
pub use sink::write_options;

use producer::Queues;
use rtmaster_shared::config::Config;
use sink::McapFile;
use std::collections::BTreeMap;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::thread::JoinHandle;
pub use thread::Hooks;
use thread::{Logger, Settings, Shared};

/// Capacity of the event queue: events are rare; a flood beyond this is counted as drops.
pub const EVENT_QUEUE_CAPACITY: usize = 4096;

/// What the run is, written once per file as the `rtmaster` metadata record.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunInfo {
    /// Folder and file name stem: `<dir>/<session>/<session>_N.mcap`.
    pub session: String,
    pub robot: String,
    pub controller: String,
    pub scenario: String,
    /// `realtime`, `lockstep` or `sim`.
    pub clock: String,
    /// The real-time settings actually in force (free text from the caller).
    pub rt_settings: String,
    pub joint_names: Vec<String>,
    pub period_ns: u64,
    /// Wall clock (ns since the Unix epoch) at the run's monotonic start.
    pub start_wall_ns: u64,
    /// CLOCK_MONOTONIC (ns) at the run's start; `scheduled_ns` counts from here.
    pub start_mono_ns: u64,
}

pub fn wall_clock_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// The one CLOCK_MONOTONIC reader (the bus's; a second copy here had drifted in style only).
pub use rtmaster_shared::bus::wait::monotonic_ns;

impl RunInfo {
    /// Everything the configuration says, with both clocks read now. Callers that keep their own
    /// start instant overwrite `start_wall_ns` / `start_mono_ns`.
    pub fn from_config(cfg: &Config, session: &str, clock: &str, rt_settings: &str) -> RunInfo {
        RunInfo {
            session: session.to_string(),
            robot: cfg.robot.name.clone(),
            controller: cfg.controller.kind.as_str().to_string(),
            scenario: serde_json::to_value(cfg.scenario)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default(),
            clock: clock.to_string(),
            rt_settings: rt_settings.to_string(),
            joint_names: cfg.joint_names().map(str::to_string).collect(),
            period_ns: cfg.cycle.period_ns,
            start_wall_ns: wall_clock_ns(),
            start_mono_ns: monotonic_ns(),
        }
    }

    /// The metadata map; keys are documented in docs/logging.md and read back by `inspect`.
    pub fn metadata(&self) -> BTreeMap<String, String> {
        let rate_hz = if self.period_ns > 0 {
            1e9 / self.period_ns as f64
        } else {
            0.0
        };
        BTreeMap::from([
            ("session".into(), self.session.clone()),
            ("robot".into(), self.robot.clone()),
            ("controller".into(), self.controller.clone()),
            ("scenario".into(), self.scenario.clone()),
            ("clock".into(), self.clock.clone()),
            ("rt_settings".into(), self.rt_settings.clone()),
            ("joints".into(), self.joint_names.join(",")),
            ("period_ns".into(), self.period_ns.to_string()),
            ("rate_hz".into(), format!("{rate_hz}")),
            ("start_wall_ns".into(), self.start_wall_ns.to_string()),
            ("start_mono_ns".into(), self.start_mono_ns.to_string()),
            ("version".into(), env!("CARGO_PKG_VERSION").into()),
        ])
    }
}

/// What the logger did, returned by [`LoggerHandle::finish`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LogSummary {
    pub files: Vec<PathBuf>,
    pub cycles_written: u64,
    pub events_written: u64,
    pub cycle_drops: u64,
    pub event_drops: u64,
    pub bytes_written: u64,
    /// CPU time the logger thread used (CLOCK_THREAD_CPUTIME_ID), ns.
    pub logger_cpu_ns: u64,
    /// Most cycle records ever waiting in the queue at the start of a drain.
    pub queue_high_water: usize,
    pub flush_max_ns: u64,
}

/// The caller's side of the logger thread.
#[derive(Debug)]
pub struct LoggerHandle {
    thread: JoinHandle<Result<LogSummary, String>>,
    shared: Arc<Shared>,
}

impl LoggerHandle {
    /// True once a write failed; logging has stopped and the alarm was printed on stderr.
    pub fn failed(&self) -> bool {
        self.shared.failed.load(Ordering::Acquire)
    }

    /// The first write error, if any.
    pub fn error(&self) -> Option<String> {
        self.shared
            .error
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }

    /// Drains both queues, finishes the open file (footer, fsync) and reports. Call after the
    /// producer's last push.
    pub fn finish(self) -> Result<LogSummary, String> {
        self.shared.stop.store(true, Ordering::Release);
        // It may be asleep until its next flush: wake it so the stop takes effect now.
        self.thread.thread().unpark();
        self.thread
            .join()
            .map_err(|_| "logger thread panicked".to_string())?
    }
}

/// Creates `<dir>/<session>/` (0700) and the first file (0600) and the queues (sized from
/// `cfg.log.queue_capacity_cycles`), then starts the logger thread. Without the live view
/// whatever `live.enabled` says: this is the entry of `sim` and `log-selftest`, which run faster
/// than real time (and `sim --controller both` logs two sessions at once); `run` and `launch`
/// serve it through [`start_with`].
pub fn start(cfg: &Config, dir: &Path, info: RunInfo) -> io::Result<(LogProducer, LoggerHandle)> {
    let mut cfg = cfg.clone();
    cfg.live.enabled = false;
    start_with(&cfg, dir, info, Hooks::default())
}

/// As [`start`], with `before_drain` run by the logger thread before every drain pass: tests use
/// it to stall the logger on purpose.
pub fn start_with_hook(
    cfg: &Config,
    dir: &Path,
    info: RunInfo,
    before_drain: Box<dyn FnMut() + Send>,
) -> io::Result<(LogProducer, LoggerHandle)> {
    let hooks = Hooks {
        before_drain,
        ..Hooks::default()
    };
    start_with(cfg, dir, info, hooks)
}

/// As [`start`], with caller code on the logger thread: `on_cycle` / `on_event` see every record
/// as it is written (in order), so a caller can accumulate Table 1 or write a CSV trace from the
/// same queue without a second consumer. They run on the logger thread: keep them cheap.
pub fn start_with(
    cfg: &Config,
    dir: &Path,
    info: RunInfo,
    hooks: Hooks,
) -> io::Result<(LogProducer, LoggerHandle)> {
    let session_dir = dir.join(&info.session);
    // 0700 whatever the umask; removed again below if the first file cannot be written.
    let created_dirs = files::create_dirs(&session_dir)?;
    let settings = Settings::from_config(cfg, session_dir.clone());
    let config_toml = cfg.to_toml_string();
    let queues = Arc::new(Queues::new(
        cfg.log.queue_capacity_cycles.max(1),
        EVENT_QUEUE_CAPACITY,
    ));
    let shared = Arc::new(Shared::default());
    // Bound now, so a taken port refuses the start with the key's name.
    let live = if cfg.live.enabled {
        let (server, feed) =
            crate::live::start(&cfg.live, &info.session, &info.metadata(), info.period_ns)
                .map_err(|e| {
                    files::remove_created_dirs(&created_dirs);
                    io::Error::other(e)
                })?;
        eprintln!(
            "rtmaster: live view on ws://{} (Foxglove: Open connection, Foxglove WebSocket; docs/live.md)",
            server.local_addr
        );
        Some((server, feed))
    } else {
        None
    };
    let (q, sh) = (queues.clone(), shared.clone());
    // The thread creates the first file itself, like every later one: a file's buffers then
    // always come from the logger thread's malloc arena and are reused at rotation. Created on
    // the caller's thread, the first file's ~1.5 MB stayed behind in the caller's arena and RSS
    // stepped up once at the first rotation. The caller still gets a creation error at once.
    let (created_tx, created_rx) = std::sync::mpsc::channel::<Result<(), String>>();
    let thread = std::thread::Builder::new()
        .name("rtmaster-logger".into())
        .spawn(move || {
            // Normal priority off the RT core even if started from an RT thread (threads
            // inherit SCHED_FIFO; under systemd every thread starts FIFO 80 on CPU 1).
            let request = rtmaster_shared::rt::RtRequest::housekeeping(0);
            for w in rtmaster_shared::rt::apply(&request).warnings {
                eprintln!("rtmaster: warning: logger thread setting refused: {w}");
            }
            let first = sink::FileBuffers::new(settings.zstd_level).and_then(|buffers| {
                McapFile::create(
                    sink::file_path(&session_dir, &info.session, 0),
                    buffers,
                    &info,
                    &config_toml,
                    0,
                )
            });
            let first = match first {
                Ok(f) => {
                    let _ = created_tx.send(Ok(()));
                    f
                }
                Err(e) => {
                    let _ = created_tx.send(Err(e.clone()));
                    return Err(e);
                }
            };
            Logger::new(settings, info, config_toml, q, sh, first, live).run(hooks)
        })
        .inspect_err(|_| files::remove_created_dirs(&created_dirs))?;
    match created_rx.recv() {
        Ok(Ok(())) => {}
        Ok(Err(e)) => {
            let _ = thread.join();
            files::remove_created_dirs(&created_dirs);
            return Err(io::Error::other(e));
        }
        Err(_) => {
            files::remove_created_dirs(&created_dirs);
            return Err(io::Error::other(
                "logger thread died while creating the file",
            ));
        }
    }
    Ok((LogProducer { queues }, LoggerHandle { thread, shared }))
}

/// A session name `<prefix>-YYYYMMDD-HHMMSS` (UTC, from the wall clock): sorts by start time.
pub fn session_name(prefix: &str) -> String {
    let (year, month, day, rem) = utc_civil(wall_clock_ns());
    format!(
        "{prefix}-{year:04}{month:02}{day:02}-{:02}{:02}{:02}",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}

/// (year, month, day, seconds into the day) in UTC of a wall-clock stamp: the one civil-date
/// conversion (days since 1970-01-01 to a date, Howard Hinnant's algorithm).
pub fn utc_civil(wall_ns: u64) -> (i64, i64, i64, u64) {
    let secs = wall_ns / 1_000_000_000;
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    (yoe + era * 400 + i64::from(month <= 2), month, day, rem)
}
