//! Where the RT thread's records go. The RT side only calls the non-blocking `push_*` of
//! [`LogSink`]; until the MCAP logger (`crate::logger`) is wired in, records go to preallocated
//! lock-free queues drained by a normal thread that writes the optional CSV trace (the format of
//! `rtmaster sim --csv`, so the two can be compared byte for byte) and accumulates Table 1.

use super::board::Board;
use crossbeam::queue::ArrayQueue;
use rtmaster_shared::config::{Config, ControllerKind};
use rtmaster_shared::metrics::{TrackingAccumulator, TrackingTable};
use rtmaster_shared::record::{CycleRecord, EventKind, EventRecord};
use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;
use std::time::Duration;

/// The RT side's handle: push never blocks, never allocates; false = queue full (counted).
pub trait LogSink {
    fn push_cycle(&mut self, r: &CycleRecord) -> bool;
    fn push_event(&mut self, e: &EventRecord) -> bool;
}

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

/// What the drain learned by the end of the run.
pub struct DrainResult {
    pub table: TrackingTable,
    pub events: Vec<EventRecord>,
    pub trace_error: Option<String>,
}

pub struct Drain {
    thread: std::thread::JoinHandle<DrainResult>,
}

impl Drain {
    /// Waits until the RT thread has finished (board phase FINISHED) and the queues are empty.
    pub fn finish(self) -> DrainResult {
        self.thread.join().expect("log drain thread panicked")
    }
}

/// Start the queues and their drain thread. `csv`: write the control cycles' trace there.
pub fn start(
    cfg: &Config,
    kind: ControllerKind,
    board: Arc<Board>,
    csv: Option<PathBuf>,
    total_control_cycles: u64,
) -> (QueueSink, Drain) {
    let cycles = Arc::new(ArrayQueue::new(cfg.log.queue_capacity_cycles.max(16)));
    let events = Arc::new(ArrayQueue::new(1024));
    let sink = QueueSink {
        cycles: cycles.clone(),
        events: events.clone(),
    };
    let names: Vec<String> = cfg.joint_names().map(String::from).collect();
    let period_s = cfg.period_s();
    let thread = std::thread::Builder::new()
        .name("rtmaster-log".into())
        .spawn(move || {
            let mut acc = TrackingAccumulator::new(period_s, names.len());
            let mut evs = Vec::new();
            let mut trace_error = None;
            let mut w = csv.and_then(|p| match std::fs::File::create(&p) {
                Ok(f) => Some(std::io::BufWriter::new(f)),
                Err(e) => {
                    trace_error = Some(format!("{}: {e}", p.display()));
                    None
                }
            });
            if let Some(w) = w.as_mut() {
                let _ = write!(w, "controller,cycle,t_s");
                for n in &names {
                    for col in ["q_des_rad", "q_rad", "e_rad", "torque_nm", "gain_kgm2", "s"] {
                        let _ = write!(w, ",{n}.{col}");
                    }
                }
                let _ = writeln!(w);
            }
            let mut control_start: Option<u64> = None;
            loop {
                let finished = board.phase.load(Relaxed) == super::board::phase::FINISHED;
                let mut idle = true;
                while let Some(e) = events.pop() {
                    idle = false;
                    if e.kind == EventKind::RunStarted {
                        control_start = Some(e.cycle);
                    }
                    evs.push(e);
                }
                while let Some(r) = cycles.pop() {
                    idle = false;
                    // The RT thread pushes RunStarted before the first control record: look again.
                    while let Some(e) = events.pop() {
                        if e.kind == EventKind::RunStarted {
                            control_start = Some(e.cycle);
                        }
                        evs.push(e);
                    }
                    // Only control cycles enter Table 1 and the trace (start-up cycles have no setpoint).
                    let Some(k0) = control_start else { continue };
                    if r.cycle < k0 {
                        continue;
                    }
                    let kc = r.cycle - k0;
                    if kc >= total_control_cycles {
                        continue;
                    }
                    acc.push(kc, r.joints());
                    if let Some(w) = w.as_mut() {
                        let _ = write!(w, "{},{},{:.6}", kind.as_str(), kc, kc as f64 * period_s);
                        for j in r.joints() {
                            for v in [
                                j.q_des_rad,
                                j.q_meas_rad,
                                j.error_rad,
                                j.torque_cmd_nm,
                                j.gain_kgm2,
                                j.sliding,
                            ] {
                                let _ = write!(w, ",{v:e}");
                            }
                        }
                        let _ = writeln!(w);
                    }
                }
                if finished && idle && cycles.is_empty() && events.is_empty() {
                    break;
                }
                if idle {
                    std::thread::sleep(Duration::from_millis(5));
                }
            }
            if let Some(mut w) = w
                && let Err(e) = w.flush()
            {
                trace_error = Some(e.to_string());
            }
            DrainResult {
                table: acc.finish(&names),
                events: evs,
                trace_error,
            }
        })
        .expect("spawn log drain");
    (sink, Drain { thread })
}
