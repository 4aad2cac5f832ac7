//! Where the RT thread's records go. The RT side only calls the non-blocking `push_*` of
//! [`LogSink`]. With `log.enabled` the records go to the MCAP logger (`crate::logger`), whose
//! thread also runs our [`Observer`] on every record (Table 1, the optional CSV trace in the
//! format of `rtmaster sim --csv`, the events for the summary); without it, to preallocated
//! lock-free queues drained by a normal thread running the same observer.

use super::board::Board;
use crate::inspect::csv::{TraceCsv, trace_values};
use crate::logger::{self, Hooks, LogProducer, LoggerHandle, RunInfo};
use crossbeam::queue::ArrayQueue;
use rtmaster_shared::config::{Config, ControllerKind};
use rtmaster_shared::metrics::{TrackingAccumulator, TrackingTable};
use rtmaster_shared::record::{CycleRecord, EventRecord};
use rtmaster_shared::rt::{RtRequest, apply};
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering::{Acquire, Relaxed};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// The RT side's handle: push never blocks, never allocates; false = queue full (counted).
pub trait LogSink {
    fn push_cycle(&mut self, r: &CycleRecord) -> bool;
    fn push_event(&mut self, e: &EventRecord) -> bool;
}

/// The MCAP logger's producer. In lockstep (virtual time, no deadline) a full queue is waited
/// out instead of dropping, so the log of a deterministic run is complete.
pub struct McapSink {
    producer: LogProducer,
    wait_for_room: bool,
}

impl LogSink for McapSink {
    fn push_cycle(&mut self, r: &CycleRecord) -> bool {
        if self.wait_for_room {
            self.producer.push_cycle_waiting(r)
        } else {
            self.producer.push_cycle(r)
        }
    }
    fn push_event(&mut self, e: &EventRecord) -> bool {
        if self.wait_for_room {
            self.producer.push_event_waiting(e)
        } else {
            self.producer.push_event(e)
        }
    }
}

/// `log.enabled = false`: queues drained by [`Observer`] only.
pub struct QueueSink {
    cycles: Arc<ArrayQueue<CycleRecord>>,
    events: Arc<ArrayQueue<EventRecord>>,
}

impl LogSink for QueueSink {
    fn push_cycle(&mut self, r: &CycleRecord) -> bool {
        self.cycles.push(*r).is_ok()
    }
    fn push_event(&mut self, e: &EventRecord) -> bool {
        self.events.push(*e).is_ok()
    }
}

/// Either sink, chosen once before the loop (a plain enum: no dynamic allocation per push).
pub enum Sink {
    Mcap(McapSink),
    Queue(QueueSink),
}

impl LogSink for Sink {
    fn push_cycle(&mut self, r: &CycleRecord) -> bool {
        match self {
            Sink::Mcap(s) => s.push_cycle(r),
            Sink::Queue(s) => s.push_cycle(r),
        }
    }
    fn push_event(&mut self, e: &EventRecord) -> bool {
        match self {
            Sink::Mcap(s) => s.push_event(e),
            Sink::Queue(s) => s.push_event(e),
        }
    }
}

/// Most events kept in memory for the end-of-run summary; the log holds them all. Without a bound a
/// long run on a VM that misses deadlines grows by every DeadlineMissed event (≈ 2 KiB/s measured).
pub const MAX_KEPT_EVENTS: usize = 2000;

/// The events of a run as the summary needs them: the first `MAX_KEPT_EVENTS` in full, a count of
/// every kind.
#[derive(Debug, Default, Clone)]
pub struct EventTally {
    pub kept: Vec<EventRecord>,
    pub counts: std::collections::BTreeMap<u16, u64>,
    pub not_kept: u64,
}

impl EventTally {
    /// Room for every kept event up front: the list fills during the run on the logger thread,
    /// and growing it there would leave freed blocks behind in its heap.
    pub fn with_capacity() -> EventTally {
        EventTally {
            kept: Vec::with_capacity(MAX_KEPT_EVENTS),
            ..EventTally::default()
        }
    }

    pub fn record(&mut self, e: &EventRecord) {
        *self.counts.entry(e.kind as u16).or_insert(0) += 1;
        if self.kept.len() < MAX_KEPT_EVENTS {
            self.kept.push(*e);
        } else {
            self.not_kept += 1;
        }
    }
}

/// What the log side learned by the end of the run.
pub struct DrainResult {
    pub table: TrackingTable,
    pub events: EventTally,
    pub trace_error: Option<String>,
    pub log_error: Option<String>,
    /// The MCAP files written (empty without the logger).
    pub files: Vec<PathBuf>,
    /// What the logger thread reported at the end (absent without the logger or after a failure).
    pub log: Option<crate::logger::LogSummary>,
}

/// Once every emulator's real-time line is known (`launch` collects them from the emulators'
/// stdout), the `rtmaster_emulators` record: joint name → its `RtReport` line. Never under
/// `run`, whose emulators are started by someone else.
fn emulator_rt_metadata(
    board: Arc<Board>,
    cfg: &Config,
) -> Box<dyn FnMut() -> Option<mcap::records::Metadata> + Send> {
    let names: Vec<String> = cfg.joint_names().map(str::to_string).collect();
    let mut done = false;
    Box::new(move || {
        if done {
            return None;
        }
        let lines = board.emulator_rt.lock().unwrap_or_else(|p| p.into_inner());
        if lines.len() < names.len() || lines.iter().take(names.len()).any(String::is_empty) {
            return None;
        }
        done = true;
        Some(mcap::records::Metadata {
            name: "rtmaster_emulators".into(),
            metadata: names.iter().cloned().zip(lines.iter().cloned()).collect(),
        })
    })
}

/// Runs on the log thread for every record, in push order per queue: Table 1 over the control
/// cycles, the CSV trace, the events. The control phase starts at the cycle the RT thread stored
/// in `board.control_start` before pushing that cycle's record (the queue orders the two), so
/// the observer does not depend on how the logger interleaves the cycle and event queues.
pub struct Observer {
    board: Arc<Board>,
    kind: ControllerKind,
    period_s: f64,
    total_control_cycles: u64,
    acc: TrackingAccumulator,
    names: Vec<String>,
    events: EventTally,
    csv: Option<TraceCsv<std::io::BufWriter<std::fs::File>>>,
    trace_error: Option<String>,
}

impl Observer {
    fn new(
        cfg: &Config,
        kind: ControllerKind,
        board: Arc<Board>,
        csv: Option<PathBuf>,
        total_control_cycles: u64,
    ) -> Observer {
        let names: Vec<String> = cfg.joint_names().map(String::from).collect();
        let mut trace_error = None;
        let w = csv.and_then(|p| {
            match std::fs::File::create(&p)
                .and_then(|f| TraceCsv::new(std::io::BufWriter::new(f), &names))
            {
                Ok(w) => Some(w),
                Err(e) => {
                    trace_error = Some(format!("{}: {e}", p.display()));
                    None
                }
            }
        });
        Observer {
            board,
            kind,
            period_s: cfg.period_s(),
            total_control_cycles,
            acc: TrackingAccumulator::new(cfg.period_s(), names.len()),
            names,
            events: EventTally::with_capacity(),
            csv: w,
            trace_error,
        }
    }

    fn on_event(&mut self, e: &EventRecord) {
        self.events.record(e);
    }

    fn on_cycle(&mut self, r: &CycleRecord) {
        // Only control cycles enter Table 1 and the trace (start-up cycles have no setpoint).
        let k0 = match self.board.control_start.load(Acquire) {
            0 => return,
            s => s - 1,
        };
        if r.cycle < k0 {
            return;
        }
        let kc = r.cycle - k0;
        if kc >= self.total_control_cycles {
            return;
        }
        self.acc.push(kc, r.joints());
        if let Some(w) = self.csv.as_mut()
            && let Err(e) = w.row(
                self.kind.as_str(),
                kc,
                kc as f64 * self.period_s,
                r.joints().iter().map(trace_values),
            )
        {
            self.trace_error.get_or_insert(e.to_string());
        }
    }

    fn finish(self) -> (TrackingTable, EventTally, Option<String>) {
        let Observer {
            acc,
            names,
            events,
            csv,
            mut trace_error,
            ..
        } = self;
        if let Some(w) = csv
            && let Err(e) = w.finish()
        {
            trace_error = Some(e.to_string());
        }
        (acc.finish(&names), events, trace_error)
    }
}

pub enum Drain {
    Mcap {
        handle: LoggerHandle,
        observer: Arc<Mutex<Option<Observer>>>,
    },
    Queue(std::thread::JoinHandle<DrainResult>),
}

impl Drain {
    /// Call after the RT thread's last push (board phase FINISHED): drains, closes the log.
    pub fn finish(self) -> DrainResult {
        match self {
            Drain::Queue(t) => t.join().expect("log drain thread panicked"),
            Drain::Mcap { handle, observer } => {
                let (files, log_error, log) = match handle.finish() {
                    Ok(s) => (s.files.clone(), None, Some(s)),
                    Err(e) => (Vec::new(), Some(e), None),
                };
                let obs = observer
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .take()
                    .expect("observer taken once");
                let (table, events, trace_error) = obs.finish();
                DrainResult {
                    table,
                    events,
                    trace_error,
                    log_error,
                    files,
                    log,
                }
            }
        }
    }
}

/// Start the log side. With `log.enabled`: the MCAP logger writing `<log_dir>/<info.session>/`
/// (returned as the log path); otherwise the queue drain ("disabled").
pub fn start(
    cfg: &Config,
    kind: ControllerKind,
    lockstep: bool,
    board: Arc<Board>,
    csv: Option<PathBuf>,
    info: RunInfo,
) -> Result<(Sink, Drain, String), String> {
    let observer = Observer::new(cfg, kind, board.clone(), csv, cfg.cycle_count());
    if cfg.log.enabled {
        let dir = Path::new(&cfg.log.dir);
        let session_dir = dir.join(&info.session);
        let observer = Arc::new(Mutex::new(Some(observer)));
        let (oc, oe) = (observer.clone(), observer.clone());
        // The logger thread steps down to SCHED_OTHER on CPU 0 itself (`logger::start_with`).
        let hooks = Hooks {
            // The mutex is only ever taken on the logger thread (and once after it ended).
            on_cycle: Box::new(move |r| {
                if let Some(o) = oc.lock().unwrap_or_else(|p| p.into_inner()).as_mut() {
                    o.on_cycle(r);
                }
            }),
            on_event: Box::new(move |e| {
                if let Some(o) = oe.lock().unwrap_or_else(|p| p.into_inner()).as_mut() {
                    o.on_event(e);
                }
            }),
            late_metadata: emulator_rt_metadata(board.clone(), cfg),
            ..Hooks::default()
        };
        let (producer, handle) = logger::start_with(cfg, dir, info, hooks)
            .map_err(|e| format!("cannot start the MCAP log in {}: {e}", dir.display()))?;
        let sink = Sink::Mcap(McapSink {
            producer,
            wait_for_room: lockstep,
        });
        return Ok((
            sink,
            Drain::Mcap { handle, observer },
            session_dir.display().to_string(),
        ));
    }
    let cycles = Arc::new(ArrayQueue::new(cfg.log.queue_capacity_cycles.max(16)));
    let events = Arc::new(ArrayQueue::new(1024));
    let sink = Sink::Queue(QueueSink {
        cycles: cycles.clone(),
        events: events.clone(),
    });
    let thread = std::thread::Builder::new()
        .name("rtmaster-log".into())
        .spawn(move || {
            for w in apply(&RtRequest::housekeeping(0)).warnings {
                eprintln!("rtmaster: warning: log drain thread setting refused: {w}");
            }
            let mut obs = observer;
            loop {
                let finished = board.phase.load(Relaxed) == super::board::phase::FINISHED;
                let mut idle = true;
                while let Some(r) = cycles.pop() {
                    idle = false;
                    obs.on_cycle(&r);
                }
                while let Some(e) = events.pop() {
                    idle = false;
                    obs.on_event(&e);
                }
                if finished && idle && cycles.is_empty() && events.is_empty() {
                    break;
                }
                if idle {
                    std::thread::sleep(Duration::from_millis(5));
                }
            }
            let (table, events, trace_error) = obs.finish();
            DrainResult {
                table,
                events,
                trace_error,
                log_error: None,
                files: Vec::new(),
                log: None,
            }
        })
        .map_err(|e| format!("spawn log drain: {e}"))?;
    Ok((sink, Drain::Queue(thread), "disabled".into()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rtmaster_shared::record::{EventKind, EventLevel, NO_JOINT};

    #[test]
    fn event_tally_is_bounded_and_counts_every_event() {
        let mut t = EventTally::default();
        let e = |kind| EventRecord {
            cycle: 1,
            scheduled_ns: 0,
            level: EventLevel::Warn,
            kind,
            joint: NO_JOINT,
            value: 1.0,
            value2: 0.0,
        };
        for _ in 0..MAX_KEPT_EVENTS + 7 {
            t.record(&e(EventKind::DeadlineMissed));
        }
        t.record(&e(EventKind::JointLost));
        assert_eq!(t.kept.len(), MAX_KEPT_EVENTS);
        assert_eq!(t.not_kept, 8);
        assert_eq!(
            t.counts[&(EventKind::DeadlineMissed as u16)],
            MAX_KEPT_EVENTS as u64 + 7
        );
        assert_eq!(t.counts[&(EventKind::JointLost as u16)], 1);
    }
}
