//! `rtmaster run`: the real-time master daemon over iceoryx2.
//!
//! Threads: the RT thread (ports, cycle loop; SCHED_FIFO, pinned, memory locked), the supervisor
//! (lock, status, mailbox identity checks), the log drain. They share only the atomic [`board`].

mod alloc_probe;
pub mod board;
pub mod client;
mod cycle;
mod joints;
mod ports;
mod rt;
mod sink;
mod supervisor;

pub use client::{StatusArgs, status_main, stop_main};

use board::Board;
use rtmaster_shared::bus::{ClockMode, ServiceNames};
use rtmaster_shared::config::{Config, ControllerKind, ScenarioName};
use rtmaster_shared::metrics::TrackingTable;
use rtmaster_shared::record::{EventKind, EventRecord};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ControllerArg {
    Tdc,
    StTdc,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ClockArg {
    Realtime,
    Lockstep,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ScenarioArg {
    Paper,
    Upright,
}

#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Configuration file (default: the built-in one).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Controller (default: `controller.kind`).
    #[arg(long, value_enum)]
    pub controller: Option<ControllerArg>,
    /// `realtime`: wall-clock deadlines. `lockstep`: virtual time, frame k only once every reply to
    /// k−1 is in; deterministic, equal to `rtmaster sim`.
    #[arg(long, value_enum, default_value = "realtime")]
    pub clock: ClockArg,
    /// Trajectory time, s (default: `cycle.duration_s`).
    #[arg(long)]
    pub duration: Option<f64>,
    #[arg(long, value_enum)]
    pub scenario: Option<ScenarioArg>,
    /// Service prefix (overrides `bus.service_prefix`).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Log folder (overrides `log.dir`).
    #[arg(long, value_name = "DIR")]
    pub log_dir: Option<PathBuf>,
    /// Write the control cycles' trace in the format of `rtmaster sim --csv`.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
}

impl Args {
    pub fn configure(&self) -> Result<(Config, ControllerKind, ClockMode), String> {
        let mut cfg = Config::load_or_default(self.config.as_deref()).map_err(|e| e.to_string())?;
        if let Some(s) = self.scenario {
            cfg = cfg.with_scenario(match s {
                ScenarioArg::Paper => ScenarioName::Paper,
                ScenarioArg::Upright => ScenarioName::Upright,
            });
        }
        if let Some(d) = self.duration {
            if !(d > 0.0 && d.is_finite()) {
                return Err(format!(
                    "--duration {d}: must be a positive number of seconds"
                ));
            }
            cfg.cycle.duration_s = d;
        }
        if let Some(p) = &self.prefix {
            cfg.bus.service_prefix = p.clone();
        }
        if let Some(d) = &self.log_dir {
            cfg.log.dir = d.display().to_string();
        }
        let kind = match self.controller {
            Some(ControllerArg::Tdc) => ControllerKind::Tdc,
            Some(ControllerArg::StTdc) => ControllerKind::StTdc,
            None => cfg.controller.kind,
        };
        let clock = match self.clock {
            ClockArg::Realtime => ClockMode::Realtime,
            ClockArg::Lockstep => ClockMode::Lockstep,
        };
        Ok((cfg, kind, clock))
    }
}

/// The end of a run, for `run`'s exit code and `launch`'s summary.
pub struct RunSummary {
    pub completed: bool,
    pub error: Option<String>,
    pub kind: ControllerKind,
    pub clock: ClockMode,
    pub cycles: u64,
    pub control_cycles: u64,
    pub period_ns: u64,
    pub wall_s: f64,
    pub control_wall_s: f64,
    pub wkc: [u64; 3],
    pub missed_deadlines: u64,
    pub latency_ns: [u64; 4],
    pub round_trip_ns: [u64; 4],
    pub compute_ns: [u64; 3],
    pub log_drops: u64,
    /// iceoryx2's per-loan allocations served by the probe's stash / calls that reached the allocator,
    /// over `armed_cycles` steady-state cycles.
    pub alloc_stash_hits: u64,
    pub alloc_system_calls: u64,
    pub armed_cycles: u64,
    /// Table 1 from the logged control cycles (hook for the results table).
    pub table: TrackingTable,
    pub events: Vec<EventRecord>,
    pub log_path: String,
}

impl RunSummary {
    pub fn count(&self, kind: EventKind) -> usize {
        self.events.iter().filter(|e| e.kind == kind).count()
    }

    pub fn render_timing(&self) -> String {
        let us = |ns: u64| ns as f64 / 1000.0;
        let total = self.wkc.iter().sum::<u64>().max(1) as f64;
        let sim_s = self.control_cycles as f64 * self.period_ns as f64 * 1e-9;
        let mut s = format!(
            "{} clock, {}: {} cycles ({} control cycles, {:.3} s of trajectory) in {:.3} s wall",
            self.clock.as_str(),
            self.kind.as_str(),
            self.cycles,
            self.control_cycles,
            sim_s,
            self.wall_s
        );
        if self.clock == ClockMode::Lockstep && self.control_wall_s > 0.0 {
            s += &format!(" ({:.2}× real time)", sim_s / self.control_wall_s);
        }
        s += &format!(
            "\nWKC complete {:.3} % ({}), incomplete {}, zero {}; missed deadlines {}; log drops {}\n",
            100.0 * self.wkc[0] as f64 / total,
            self.wkc[0],
            self.wkc[1],
            self.wkc[2],
            self.missed_deadlines,
            self.log_drops
        );
        if self.clock == ClockMode::Realtime {
            s += &format!(
                "wake latency p50 {:.0} / p99 {:.0} / p99.9 {:.0} / max {:.0} µs; reply round trip p50 {:.0} / p99 {:.0} / p99.9 {:.0} / max {:.0} µs\n",
                us(self.latency_ns[0]),
                us(self.latency_ns[1]),
                us(self.latency_ns[2]),
                us(self.latency_ns[3]),
                us(self.round_trip_ns[0]),
                us(self.round_trip_ns[1]),
                us(self.round_trip_ns[2]),
                us(self.round_trip_ns[3])
            );
        }
        s += &format!(
            "cycle compute (wake → frames sent) p50 {:.1} / p99 {:.1} / max {:.1} µs\n",
            us(self.compute_ns[0]),
            us(self.compute_ns[1]),
            us(self.compute_ns[2])
        );
        s += &format!(
            "steady-state loop over {} cycles: {} allocator calls; {} small allocations iceoryx2 made per loan were served from the preallocated stash\n",
            self.armed_cycles, self.alloc_system_calls, self.alloc_stash_hits
        );
        s += &format!(
            "events: {} joint lost, {} recovered, {} quick stops, {} deadline-miss reports\n",
            self.count(EventKind::JointLost),
            self.count(EventKind::JointRecovered),
            self.count(EventKind::QuickStop),
            self.count(EventKind::DeadlineMissed)
        );
        s
    }
}

/// Hooks `launch` uses to watch an in-process daemon.
pub struct Running {
    pub board: Arc<Board>,
    thread: std::thread::JoinHandle<RunSummary>,
}

impl Running {
    pub fn wait(self) -> RunSummary {
        self.thread.join().expect("daemon thread panicked")
    }
    pub fn is_finished(&self) -> bool {
        self.thread.is_finished()
    }
}

fn master_id() -> u64 {
    let t = rtmaster_shared::bus::wait::monotonic_ns();
    let pid = std::process::id() as u64;
    // Any non-zero value differing between sessions will do (0 means "no master" on the bus).
    (t.rotate_left(17) ^ pid.wrapping_mul(0x9E37_79B9_7F4A_7C15)) | 1
}

/// Start the daemon's threads. Fails at once if another daemon holds the prefix.
pub fn start(
    cfg: Config,
    kind: ControllerKind,
    clock: ClockMode,
    csv: Option<PathBuf>,
) -> Result<Running, String> {
    rt::install_signal_handlers();
    let board = Arc::new(Board::default());
    let id = master_id();
    board.master_id.store(id, Relaxed);
    let log_path = if cfg.log.enabled {
        format!("{} (MCAP logger not wired yet)", cfg.log.dir)
    } else {
        "disabled".into()
    };
    let info = supervisor::RunInfo {
        clock: clock as u8,
        controller: kind as u8,
        period_ns: cfg.cycle.period_ns,
        log_path: log_path.clone(),
    };
    let sup = supervisor::start(&cfg, board.clone(), info)?;
    let (mut sink, drain) = sink::start(&cfg, kind, board.clone(), csv, cfg.cycle_count());
    let b = board.clone();
    let thread = std::thread::Builder::new()
        .name("rtmaster-rt".into())
        .spawn(move || {
            let rtc = &cfg.realtime;
            let refused = rt::setup_thread(rtc.master_priority, rtc.master_cpu, rtc.lock_memory);
            for r in &refused {
                eprintln!("rtmaster: warning: real-time setting refused, carrying on: {r}");
            }
            let params = cycle::RunParams {
                cfg: cfg.clone(),
                kind,
                clock,
                master_id: id,
            };
            let mut out = cycle::run(&params, &b, &mut sink);
            b.phase.store(board::phase::FINISHED, Relaxed);
            let drained = drain.finish();
            sup.join();
            if out.error.is_none() {
                let ids = b.identity_errors.lock().expect("identity errors");
                if !ids.is_empty() {
                    out.error = Some(ids.join("; "));
                }
            }
            if let Some(e) = drained.trace_error {
                out.error.get_or_insert(format!("trace: {e}"));
            }
            let q = |h: &board::Histogram| {
                [
                    h.quantile_ns(0.5),
                    h.quantile_ns(0.99),
                    h.quantile_ns(0.999),
                    h.max_ns(),
                ]
            };
            RunSummary {
                completed: out.completed && out.error.is_none(),
                error: out.error,
                kind,
                clock,
                cycles: out.cycles,
                control_cycles: out.control_cycles,
                period_ns: cfg.cycle.period_ns,
                wall_s: out.wall_ns as f64 * 1e-9,
                control_wall_s: out.control_wall_ns as f64 * 1e-9,
                wkc: [
                    b.wkc_complete.load(Relaxed),
                    b.wkc_incomplete.load(Relaxed),
                    b.wkc_zero.load(Relaxed),
                ],
                missed_deadlines: b.missed_deadlines.load(Relaxed),
                latency_ns: q(&b.latency),
                round_trip_ns: q(&b.round_trip),
                compute_ns: [
                    b.compute.quantile_ns(0.5),
                    b.compute.quantile_ns(0.99),
                    b.compute.max_ns(),
                ],
                log_drops: b.log_drops.load(Relaxed),
                alloc_stash_hits: out.alloc.stash_hits,
                alloc_system_calls: out.alloc.system_calls,
                armed_cycles: out.armed_cycles,
                table: drained.table,
                events: drained.events,
                log_path,
            }
        })
        .map_err(|e| format!("spawn RT thread: {e}"))?;
    Ok(Running { board, thread })
}

pub fn main(args: Args) -> Result<(), String> {
    let (cfg, kind, clock) = args.configure()?;
    let prefix = ServiceNames::from_config(&cfg).prefix;
    let running = start(cfg, kind, clock, args.csv.clone())?;
    eprintln!(
        "rtmaster: daemon running on prefix {prefix:?} ({} clock, {})",
        clock.as_str(),
        kind.as_str()
    );
    let s = running.wait();
    print!("{}", s.render_timing());
    match (s.completed, s.error) {
        (true, _) => Ok(()),
        (false, Some(e)) => Err(e),
        // Every other way the loop ends sets an error (identity mismatch, start-up timeout,
        // controller fault): this is SIGTERM/SIGINT or `rtmaster stop`, an orderly stop (joints to
        // SAFE-OP, queue drained), which exits 0 so systemd does not mark the unit failed.
        (false, None) => {
            eprintln!("rtmaster: stopped on request before the trajectory completed");
            Ok(())
        }
    }
}
