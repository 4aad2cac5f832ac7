//! `rtmaster run`: the real-time master daemon over iceoryx2.
//!
//! Threads: the RT thread (ports, cycle loop; SCHED_FIFO, pinned, memory locked), the supervisor
//! (lock, status, mailbox identity checks), the log drain, and with `realtime.idle_poll` one
//! SCHED_IDLE poller per run CPU (`rtmaster_rt::idle_poll`). They share only the atomic [`board`].

mod alloc_probe;
pub mod board;
pub mod client;
mod cycle;
mod ethercat;
pub mod ethercat_segment;
mod joints;
mod ports;
mod transport;

mod sink;
mod supervisor;

pub use client::{StatusArgs, stop_main};
pub use ethercat::set_master_netns;

use board::Board;
pub use cycle::{Injections, MAX_STALLS, Master, RunParams};
use rtmaster_shared::bus::{ClockMode, ServiceNames};
use rtmaster_shared::config::{Config, ControllerKind, ScenarioName};
use rtmaster_shared::metrics::TrackingTable;
use rtmaster_shared::record::EventKind;
use rtmaster_shared::rt::{PageFaults, RtRequest};
pub use sink::LogSink;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;
pub use transport::Transport;

/// `--controller NAME`: one of [`ControllerKind::ALL`] (the configuration's names).
pub fn controller_arg() -> impl clap::builder::TypedValueParser<Value = ControllerKind> {
    use clap::builder::TypedValueParser as _;
    clap::builder::PossibleValuesParser::new(ControllerKind::names())
        .map(|s| s.parse::<ControllerKind>().expect("a listed name"))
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

impl From<ScenarioArg> for ScenarioName {
    fn from(s: ScenarioArg) -> Self {
        match s {
            ScenarioArg::Paper => ScenarioName::Paper,
            ScenarioArg::Upright => ScenarioName::Upright,
        }
    }
}

#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Configuration file (default: the built-in one).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Controller (default: `controller.kind`).
    #[arg(long, value_parser = controller_arg())]
    pub controller: Option<ControllerKind>,
    /// `realtime`: wall-clock deadlines. `lockstep`: virtual time, frame k only once every reply to
    /// k−1 is in; deterministic, equal to `rtmaster sim`.
    #[arg(long, value_enum, default_value = "realtime")]
    pub clock: ClockArg,
    /// Trajectory time, s (default: `cycle.duration_s`).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Scenario (default: the configuration's `scenario`): paper = gravity × 0.1, upright = full.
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
    /// Serve the log's topics live over the Foxglove WebSocket protocol, on ADDR (default:
    /// `live.listen`, 127.0.0.1:8765); docs/live.md.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "")]
    pub live: Option<String>,
    /// `iceoryx2` or `ethercat` (overrides `bus.transport`; docs/ethercat.md).
    #[arg(long, value_enum)]
    pub transport: Option<TransportArg>,
    /// Network interface of the EtherCAT segment (overrides `bus.interface`).
    #[arg(long, value_name = "IFACE")]
    pub interface: Option<String>,
    #[command(flatten)]
    pub inject: InjectArgs,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TransportArg {
    Iceoryx2,
    Ethercat,
}

/// Fault injection for tests and demonstrations (hidden from `--help`; docs/performance.md).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct InjectArgs {
    /// `CYCLE:PERIODS`: at control cycle CYCLE the RT loop sleeps PERIODS (e.g. 5.5) periods after
    /// its wake-up, as if it had woken that late.
    #[arg(long, value_name = "CYCLE:PERIODS", hide = true, value_parser = parse_stall)]
    pub inject_stall: Option<StallArg>,
    /// `CYCLE:JOINT`: at control cycle CYCLE the torque for joint index JOINT (bus order) becomes
    /// NaN before the master's output check.
    #[arg(long, value_name = "CYCLE:JOINT", hide = true, value_parser = parse_nan)]
    pub inject_nan: Option<NanArg>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StallArg {
    pub cycle: u64,
    pub periods: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NanArg {
    pub cycle: u64,
    pub joint: usize,
}

fn split2(s: &str, form: &str) -> Result<(String, String), String> {
    match s.split_once(':') {
        Some((a, b)) if !b.contains(':') => Ok((a.to_string(), b.to_string())),
        _ => Err(format!("{s:?}: expected {form}")),
    }
}

fn parse_stall(s: &str) -> Result<StallArg, String> {
    let (c, p) = split2(s, "CYCLE:PERIODS")?;
    let cycle = c
        .parse()
        .map_err(|_| format!("{s:?}: CYCLE {c:?} is not a whole number"))?;
    let periods: f64 = p
        .parse()
        .map_err(|_| format!("{s:?}: PERIODS {p:?} is not a number"))?;
    if !(periods > 0.0 && periods.is_finite()) {
        return Err(format!("{s:?}: PERIODS must be positive"));
    }
    Ok(StallArg { cycle, periods })
}

fn parse_nan(s: &str) -> Result<NanArg, String> {
    let (c, j) = split2(s, "CYCLE:JOINT")?;
    Ok(NanArg {
        cycle: c
            .parse()
            .map_err(|_| format!("{s:?}: CYCLE {c:?} is not a whole number"))?,
        joint: j
            .parse()
            .map_err(|_| format!("{s:?}: JOINT {j:?} is not a joint index"))?,
    })
}

impl InjectArgs {
    /// In the loop's units (stall in ns of the configured period); a joint index beyond the
    /// configuration is refused here rather than ignored in the loop.
    pub fn resolve(&self, cfg: &Config) -> Result<Injections, String> {
        if let Some(n) = self.inject_nan
            && n.joint >= cfg.joint_count()
        {
            return Err(format!(
                "--inject-nan: joint index {} beyond the {} configured joints",
                n.joint,
                cfg.joint_count()
            ));
        }
        let mut stalls = [None; cycle::MAX_STALLS];
        stalls[0] = self
            .inject_stall
            .map(|s| (s.cycle, (s.periods * cfg.cycle.period_ns as f64) as u64));
        Ok(Injections {
            stalls,
            nan: self.inject_nan.map(|n| (n.cycle, n.joint)),
        })
    }
}

impl Args {
    pub fn configure(&self) -> Result<(Config, ControllerKind, ClockMode), String> {
        let mut cfg = Config::load_or_default(self.config.as_deref()).map_err(|e| e.to_string())?;
        if let Some(s) = self.scenario {
            cfg = cfg.with_scenario(s.into());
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
            cfg.override_service_prefix(p).map_err(|e| e.to_string())?;
        }
        if let Some(d) = &self.log_dir {
            cfg.log.dir = d.display().to_string();
        }
        if let Some(addr) = &self.live {
            cfg.enable_live(addr).map_err(|e| e.to_string())?;
        }
        if let Some(t) = self.transport {
            cfg.bus.transport = match t {
                TransportArg::Iceoryx2 => rtmaster_shared::config::BusTransport::Iceoryx2,
                TransportArg::Ethercat => rtmaster_shared::config::BusTransport::Ethercat,
            };
        }
        if let Some(i) = &self.interface {
            cfg.bus.interface = i.clone();
        }
        if cfg.bus.transport == rtmaster_shared::config::BusTransport::Ethercat
            && cfg.bus.interface.is_empty()
        {
            return Err("--transport ethercat needs --interface IFACE (or bus.interface)".into());
        }
        let kind = self.controller.unwrap_or(cfg.controller.kind);
        let clock = match self.clock {
            ClockArg::Realtime => ClockMode::Realtime,
            ClockArg::Lockstep => ClockMode::Lockstep,
        };
        Ok((cfg, kind, clock))
    }
}

/// A run that did not end as it should: the one-line reason and the exit status (README, "Exit
/// status"): 1 error, 3 stopped on request, 4 start-up failed, 5 control interrupted (quick stop,
/// or every joint lost), 6 controller fault. 2 is clap's usage error.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Exit {
    pub code: u8,
    pub reason: String,
}

impl From<String> for Exit {
    fn from(reason: String) -> Exit {
        Exit { code: 1, reason }
    }
}

pub mod exit_code {
    pub const ERROR: u8 = 1;
    pub const STOPPED: u8 = 3;
    pub const STARTUP_FAILED: u8 = 4;
    pub const INTERRUPTED: u8 = 5;
    pub const CONTROLLER_FAULT: u8 = 6;
}

/// The end of a run, for `run`'s exit code and `launch`'s summary.
pub struct RunSummary {
    pub end: cycle::EndReason,
    pub interruptions: u64,
    pub error: Option<String>,
    pub kind: ControllerKind,
    pub clock: ClockMode,
    pub cycles: u64,
    pub control_cycles: u64,
    /// Control cycles reached (0: control never started) and planned.
    pub control_cycles_done: u64,
    pub control_cycles_planned: u64,
    pub period_ns: u64,
    pub wall_s: f64,
    pub control_wall_s: f64,
    pub wkc: [u64; 3],
    /// The same cycles, start-up counted apart (the steady state from the first COMPLETE one).
    pub wkc_split: rtmaster::inspect::wkc::WkcSplit,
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
    pub events: sink::EventTally,
    pub log_path: String,
    /// The logger thread's own account (cycles, bytes, CPU), when it logged to MCAP.
    pub log: Option<crate::logger::LogSummary>,
    /// The RT thread's `RtReport` line.
    pub rt_settings: String,
    /// RT thread page faults in the steady-state loop / over the whole loop.
    pub faults_steady: PageFaults,
    pub faults_loop: PageFaults,
    /// Bus order, for the events' sentences.
    pub joint_names: Vec<String>,
}

impl RunSummary {
    /// Ok only when the trajectory completed without a quick stop or a controller fault.
    pub fn exit(&self) -> Result<(), Exit> {
        use cycle::EndReason as E;
        let fail = |code, reason: String| Err(Exit { code, reason });
        match (self.end, &self.error) {
            (E::Completed, None) if self.interruptions == 0 => Ok(()),
            (E::Completed, None) => fail(
                exit_code::INTERRUPTED,
                format!(
                    "the trajectory completed, but control was interrupted {} time(s) (quick stop \
                     or every joint lost): see the events",
                    self.interruptions
                ),
            ),
            (E::StopRequested, None) => fail(
                exit_code::STOPPED,
                format!(
                    "stopped on request after {} of {} control cycles",
                    self.control_cycles_done, self.control_cycles_planned
                ),
            ),
            (E::StartupFailed, e) => fail(
                exit_code::STARTUP_FAILED,
                e.clone().unwrap_or_else(|| "start-up failed".into()),
            ),
            (E::ControllerFault, e) => fail(
                exit_code::CONTROLLER_FAULT,
                e.clone().unwrap_or_else(|| "controller fault".into()),
            ),
            (_, Some(e)) => fail(exit_code::ERROR, e.clone()),
            (E::BusSetup, None) => fail(exit_code::ERROR, "bus set-up failed".into()),
        }
    }

    /// True once control ran: a run that never got there has no table to show.
    pub fn reached_control(&self) -> bool {
        self.control_cycles_done > 0
    }

    pub fn count(&self, kind: EventKind) -> usize {
        self.events.counts.get(&(kind as u16)).copied().unwrap_or(0) as usize
    }

    /// `log: PATH`, with what logging cost when there is an MCAP log: a control engineer sees
    /// the logger's share of a core next to the loop's own figures.
    pub fn render_log(&self) -> String {
        let Some(l) = &self.log else {
            return format!("log: {}\n", self.log_path);
        };
        let cycles = l.cycles_written.max(1) as f64;
        let cpu_us = l.logger_cpu_ns as f64 / 1e3 / cycles;
        let rate_hz = 1e9 / self.period_ns.max(1) as f64;
        // One fact per line, each within 80 columns (issue 16); `log: PATH` stays first.
        format!(
            "log: {}\n  {} files, {} cycles, {:.1} MB, {:.0} B/cycle, queue high-water {}, \
             drops {}\n  logger CPU {:.2} µs/cycle = {:.2} % of a core at {:.0} Hz\n",
            self.log_path,
            l.files.len(),
            l.cycles_written,
            l.bytes_written as f64 / 1e6,
            l.bytes_written as f64 / cycles,
            l.queue_high_water,
            l.cycle_drops + l.event_drops,
            cpu_us,
            cpu_us * rate_hz / 1e4,
            rate_hz
        )
    }

    pub fn render_timing(&self) -> String {
        let us = |ns: u64| ns as f64 / 1000.0;
        let total = self.wkc.iter().sum::<u64>().max(1) as f64;
        let sim_s = self.control_cycles as f64 * self.period_ns as f64 * 1e-9;
        // Each line within 80 columns (issue 16); the words scripts and bench/ look for
        // ("WKC complete", "wake latency", "steady-state loop over N cycles: K allocator calls;",
        // "page faults of the RT thread: A minor / B major in the steady-state loop", "events:")
        // stay at the start of their line.
        let mut s = format!(
            "{} clock, {}: {} cycles ({} control cycles, {:.3} s of trajectory)\n  in {:.3} s wall",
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
            "\nWKC complete {:.3} % ({}), incomplete {}, zero {}; missed deadlines {};\n  log drops {}\n",
            100.0 * self.wkc[0] as f64 / total,
            self.wkc[0],
            self.wkc[1],
            self.wkc[2],
            self.missed_deadlines,
            self.log_drops
        );
        s += &self.wkc_split.render();
        if self.clock == ClockMode::Realtime {
            s += &format!(
                "wake latency p50 {:.0} / p99 {:.0} / p99.9 {:.0} / max {:.0} µs\n\
                 reply round trip p50 {:.0} / p99 {:.0} / p99.9 {:.0} / max {:.0} µs\n",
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
            "steady-state loop over {} cycles: {} allocator calls;\n  {} iceoryx2 per-loan \
             allocations served from the preallocated stash\n",
            self.armed_cycles, self.alloc_system_calls, self.alloc_stash_hits
        );
        s += &format!(
            "page faults of the RT thread: {} minor / {} major in the steady-state loop,\n  \
             {} / {} over the whole loop\n",
            self.faults_steady.minor,
            self.faults_steady.major,
            self.faults_loop.minor,
            self.faults_loop.major
        );
        s += &format!(
            "events: {} joint lost, {} recovered, {} quick stops, {} deadline-miss reports,\n  \
             {} controller faults, {} operator commands ({} refused)\n",
            self.count(EventKind::JointLost),
            self.count(EventKind::JointRecovered),
            self.count(EventKind::QuickStop),
            self.count(EventKind::DeadlineMissed),
            self.count(EventKind::ControllerFault),
            self.count(EventKind::OperatorCommand),
            self.count(EventKind::OperatorRefused)
        );
        s += &crate::ops::width::wrap("rt: ", &self.rt_settings, 80, 4);
        s
    }

    /// The warning and error events, one line each (what a test or an operator greps for).
    pub fn render_events(&self) -> String {
        let mut s = String::new();
        for e in &self.events.kept {
            if (e.level as u8) < rtmaster_shared::record::EventLevel::Warn as u8 {
                continue;
            }
            let joint = if e.joint == rtmaster_shared::record::NO_JOINT {
                "-".to_string()
            } else {
                e.joint.to_string()
            };
            // The sentence (joint names, as in the log and `inspect`), then the codes for scripts.
            let text = crate::logger::event_text(e, &self.joint_names);
            s += &crate::ops::width::wrap(&format!("cycle {}: ", e.cycle), &text, 80, 4);
            s += &format!(
                "  event: cycle={} kind={:?} joint={joint} value={} value2={}\n",
                e.cycle, e.kind, e.value, e.value2
            );
        }
        if self.events.not_kept > 0 {
            s += &format!(
                "{} more events not kept in memory (all are in the log: rtmaster inspect)\n",
                self.events.not_kept
            );
        }
        s
    }
}

/// Hooks `launch` uses to watch an in-process daemon.
pub struct Running {
    pub board: Arc<Board>,
    thread: std::thread::JoinHandle<Option<RunSummary>>,
}

impl Running {
    pub fn wait(self) -> RunSummary {
        self.thread
            .join()
            .expect("daemon thread panicked")
            .expect("a started daemon runs its loop")
    }
    pub fn is_finished(&self) -> bool {
        self.thread.is_finished()
    }

    /// Wait for the end, saying every few seconds of start-up what it still waits for.
    pub fn wait_reporting_startup(self, cfg: &Config) -> RunSummary {
        let mut waiting = StartupWatch::new();
        while !self.is_finished() {
            std::thread::sleep(std::time::Duration::from_millis(50));
            if let Some(line) = waiting.poll(&self.board, cfg) {
                eprintln!("rtmaster: {line}");
            }
        }
        self.wait()
    }
}

/// After 3 s of start-up, and every 5 s from then on: which joints start-up waits for, in what
/// state, on which service and prefix (a user who started the daemon alone sees what is missing).
pub struct StartupWatch {
    started: std::time::Instant,
    next_s: f64,
}

impl Default for StartupWatch {
    fn default() -> Self {
        Self::new()
    }
}

impl StartupWatch {
    pub fn new() -> StartupWatch {
        StartupWatch {
            started: std::time::Instant::now(),
            next_s: 3.0,
        }
    }

    pub fn poll(&mut self, board: &Board, cfg: &Config) -> Option<String> {
        let t = self.started.elapsed().as_secs_f64();
        if t < self.next_s || board.phase.load(Relaxed) != board::phase::STARTING {
            return None;
        }
        self.next_s = t + 5.0;
        Some(startup_waiting(board, cfg, t))
    }
}

/// One line: every joint start-up still waits for, with the reason.
pub fn startup_waiting(board: &Board, cfg: &Config, waited_s: f64) -> String {
    use rtmaster_shared::bus::AlState;
    let names = ServiceNames::from_config(cfg);
    let mut parts = Vec::new();
    for (j, name) in cfg.joint_names().enumerate() {
        let jb = &board.joints[j];
        let al = jb.al_state.load(Relaxed);
        let why = if !jb.seen.load(Relaxed) {
            format!("no reply on {}", names.joint_reply(name))
        } else if jb.identity.load(Relaxed) == board::identity::MISMATCH {
            "identity refused".to_string()
        } else if AlState::from_u8(al & !rtmaster_shared::bus::AL_ERROR_FLAG) == Some(AlState::Op)
            && al & rtmaster_shared::bus::AL_ERROR_FLAG == 0
        {
            continue;
        } else {
            let state = AlState::from_u8(al & !rtmaster_shared::bus::AL_ERROR_FLAG)
                .map_or("unknown", |a| a.as_str());
            let id = match jb.identity.load(Relaxed) {
                board::identity::REQUESTED => ", identity check pending",
                board::identity::OK => "",
                _ => ", identity not yet requested",
            };
            format!(
                "AL {state}{}{id}",
                if al & rtmaster_shared::bus::AL_ERROR_FLAG != 0 {
                    "+ERR"
                } else {
                    ""
                }
            )
        };
        parts.push(format!("{name} ({why})"));
    }
    if parts.is_empty() {
        parts.push("every joint in OP; enabling drives".into());
    }
    format!(
        "start-up: waiting {waited_s:.0} s on prefix {:?} for {}",
        names.prefix,
        parts.join(", ")
    )
}

fn master_id() -> u64 {
    let t = rtmaster_shared::bus::wait::monotonic_ns();
    let pid = std::process::id() as u64;
    // Any non-zero value differing between sessions will do (0 means "no master" on the bus).
    (t.rotate_left(17) ^ pid.wrapping_mul(0x9E37_79B9_7F4A_7C15)) | 1
}

/// `run-YYYYMMDD-HHMMSS-<pid>` in UTC: sortable, and unique per process (the logger's one session
/// name, plus the pid).
fn session_name() -> String {
    format!(
        "{}-{}",
        crate::logger::session_name("run"),
        std::process::id()
    )
}

/// What the caller hands the RT thread once the log and the supervisor are up.
struct Go {
    sink: sink::Sink,
    drain: sink::Drain,
    sup: supervisor::Supervisor,
    start_mono_ns: u64,
}

fn spawn_salvage(log_dir: &std::path::Path) {
    let exe = match std::env::current_exe() {
        Ok(exe) => exe,
        Err(e) => {
            eprintln!("rtmaster: warning: crashed logs not finished: no path to this program: {e}");
            return;
        }
    };
    match std::process::Command::new(exe)
        .arg("salvage")
        .arg(log_dir)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .spawn()
    {
        Ok(mut child) => {
            let _ = std::thread::Builder::new()
                .name("rtmaster-salvage".into())
                .spawn(move || child.wait());
        }
        Err(e) => {
            eprintln!("rtmaster: warning: crashed logs not finished: cannot start salvage: {e}")
        }
    }
}

/// Hold `realtime.cpu_latency_limit_us` for a realtime run (`rtmaster_rt::pm_qos` says why); a
/// refusal is a warning, like every other real-time setting. Lockstep has no deadlines to protect.
fn hold_cpu_latency_limit(
    limit_us: i64,
    clock: ClockMode,
) -> (Option<rtmaster_shared::rt::CpuLatencyLimit>, Option<String>) {
    if clock != ClockMode::Realtime || limit_us < 0 {
        return (None, None);
    }
    let limit_us = u32::try_from(limit_us).unwrap_or(u32::MAX);
    match rtmaster_shared::rt::pm_qos::hold(limit_us) {
        Ok(held) => (Some(held), None),
        Err(e) => (
            None,
            Some(format!(
                "realtime.cpu_latency_limit_us = {limit_us}: {} refused: {e}",
                rtmaster_shared::rt::pm_qos::DEVICE
            )),
        ),
    }
}

/// `realtime.idle_poll`: where the kernel cannot honour a latency limit (no cpuidle driver: idle
/// CPUs halt whatever the limit), keep the CPUs awake with idle-priority pollers instead
/// (`rtmaster_rt::idle_poll` says why and what it costs). Only for the realtime clock.
///
/// The CPUs are the run's: the master's and the joints' (`realtime.master_cpu`, `emulator_cpu`),
/// whatever this process's own affinity (under systemd `CPUAffinity` is the RT CPU alone).
fn poll_idle_cpus(
    rt: &rtmaster_shared::config::RealtimeConfig,
    clock: ClockMode,
) -> (
    Option<rtmaster_shared::rt::idle_poll::IdlePollers>,
    Option<String>,
) {
    use rtmaster_shared::rt::idle_poll;
    if clock != ClockMode::Realtime || !rt.idle_poll || idle_poll::kernel_honours_latency_limit() {
        return (None, None);
    }
    match idle_poll::start(&[rt.master_cpu, rt.emulator_cpu]) {
        Ok(p) => (Some(p), None),
        Err(e) => (
            None,
            Some(format!(
                "realtime.idle_poll = true on a kernel without a cpuidle driver ({}): {e}",
                idle_poll::CPUIDLE_DRIVER
            )),
        ),
    }
}

/// What the RT thread holds while its loop runs: the latency limit and the idle pollers.
struct RtHold {
    _latency_limit: Option<rtmaster_shared::rt::CpuLatencyLimit>,
    _pollers: Option<rtmaster_shared::rt::idle_poll::IdlePollers>,
}

/// The RT thread's real-time set-up: the latency limit, the idle pollers (before the thread pins
/// itself and turns FIFO: they start from its settings), then `rt::apply`. Returns what must be
/// held for the loop's life and the read-back `rt:` line.
fn set_up_rt_thread(cfg: &Config, clock: ClockMode, b: &Board) -> (RtHold, String) {
    let (latency_limit, latency_warning) =
        hold_cpu_latency_limit(cfg.realtime.cpu_latency_limit_us, clock);
    let (pollers, poll_warning) = poll_idle_cpus(&cfg.realtime, clock);
    let mut report = rtmaster_shared::rt::apply(&RtRequest::master(&cfg.realtime));
    report.warnings.extend(latency_warning);
    report.warnings.extend(poll_warning);
    if let Some(p) = &pollers {
        report.idle_poll_cpus = p.cpus.clone();
    }
    for w in &report.warnings {
        eprintln!("rtmaster: warning: real-time setting refused, carrying on: {w}");
    }
    // SAFETY: gettid has no preconditions.
    b.rt_tid.store(unsafe { libc::gettid() }, Relaxed);
    let hold = RtHold {
        _latency_limit: latency_limit,
        _pollers: pollers,
    };
    (hold, report.to_string())
}

/// The run's summary once the loop, the log drain and the supervisor are done; errors that
/// explain a failure better (a start-up timeout's causes, identity refusals, the log's) are
/// merged into the outcome's first.
fn run_summary(
    cfg: &Config,
    kind: ControllerKind,
    clock: ClockMode,
    b: &Board,
    mut out: cycle::RtOutcome,
    drained: sink::DrainResult,
    rt_settings: String,
) -> RunSummary {
    if let Some(e) = out.error.as_mut()
        && e.starts_with("start-up timed out")
    {
        e.push_str(&startup_causes(b));
    }
    if out.error.is_none() {
        let ids = b.identity_errors.lock().expect("identity errors");
        if !ids.is_empty() {
            out.error = Some(ids.join("; "));
        }
    }
    if let Some(e) = drained.trace_error {
        out.error.get_or_insert(format!("trace: {e}"));
    }
    if let Some(e) = drained.log_error {
        out.error.get_or_insert(format!("log: {e}"));
    }
    let q = |h: &board::Histogram| {
        [
            h.quantile_ns(0.5),
            h.quantile_ns(0.99),
            h.quantile_ns(0.999),
            h.max_ns(),
        ]
    };
    let log_path = if cfg.log.enabled {
        let dir = std::path::Path::new(&cfg.log.dir);
        drained
            .files
            .first()
            .and_then(|f| f.parent())
            .unwrap_or(dir)
            .display()
            .to_string()
    } else {
        "disabled".into()
    };
    RunSummary {
        end: out.end,
        interruptions: out.interruptions,
        control_cycles_done: if b.control_start.load(Relaxed) > 0 {
            b.control_cycle.load(Relaxed) + 1
        } else {
            0
        },
        control_cycles_planned: cfg.cycle_count(),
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
        wkc_split: out.wkc,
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
        log: drained.log,
        rt_settings,
        faults_steady: out.faults_steady,
        faults_loop: out.faults_loop,
        joint_names: cfg.joint_names().map(String::from).collect(),
    }
}

/// Start the daemon's threads. Fails at once if another daemon holds the prefix.
///
/// Order: the supervisor takes the daemon's lock first, so that a second daemon is refused before
/// it sets anything real-time up (`supervisor::Claimed` says why); then the RT thread applies its
/// real-time settings and reports what is in force (the log's metadata records that line); then
/// the supervisor starts answering, the logger starts, and the RT thread creates the bus and runs.
pub fn start(
    cfg: Config,
    kind: ControllerKind,
    clock: ClockMode,
    csv: Option<PathBuf>,
    inject: Injections,
) -> Result<Running, String> {
    rtmaster_shared::rt::signals::install_signal_handlers();
    let board = Arc::new(Board::default());
    let id = master_id();
    board.master_id.store(id, Relaxed);
    let (report_tx, report_rx) = std::sync::mpsc::channel::<String>();
    let (go_tx, go_rx) = std::sync::mpsc::channel::<Go>();
    let claimed = supervisor::claim(&cfg, board.clone())?;
    let b = board.clone();
    let rt_cfg = cfg.clone();
    let thread = std::thread::Builder::new()
        .name("rtmaster-rt".into())
        .spawn(move || {
            let cfg = rt_cfg;
            // Held until this thread's loop is over (dropped with the closure's locals).
            let (_held, rt_settings) = set_up_rt_thread(&cfg, clock, &b);
            let _ = report_tx.send(rt_settings.clone());
            // The caller gave up (second daemon, log folder unwritable): nothing to run.
            let go = go_rx.recv().ok()?;
            let Go {
                mut sink,
                drain,
                sup,
                start_mono_ns,
            } = go;
            let params = cycle::RunParams {
                cfg: cfg.clone(),
                kind,
                clock,
                master_id: id,
                start_mono_ns,
                inject,
                probes: true,
            };
            let out = match cfg.bus.transport {
                rtmaster_shared::config::BusTransport::Iceoryx2 => {
                    cycle::run(&params, &b, &mut sink)
                }
                rtmaster_shared::config::BusTransport::Ethercat => {
                    ethercat::run(&params, &b, &mut sink)
                }
            };
            drop(sink);
            b.phase.store(board::phase::FINISHED, Relaxed);
            let drained = drain.finish();
            sup.join();
            Some(run_summary(
                &cfg,
                kind,
                clock,
                &b,
                out,
                drained,
                rt_settings,
            ))
        })
        .map_err(|e| format!("spawn RT thread: {e}"));
    let thread = match thread {
        Ok(t) => t,
        Err(e) => {
            claimed.release();
            return Err(e);
        }
    };
    // On any error below, dropping `go_tx` ends the RT thread before it touches the bus.
    let Ok(rt_settings) = report_rx.recv() else {
        claimed.release();
        return Err("the RT thread died during set-up".to_string());
    };
    eprintln!("rtmaster: rt: {rt_settings}");
    let log_dir_note = cfg.log.dir.clone();
    let session = session_name();
    let mut log_info =
        crate::logger::RunInfo::from_config(&cfg, &session, clock.as_str(), &rt_settings);
    log_info.controller = kind.as_str().to_string();
    let start_mono_ns = log_info.start_mono_ns;
    let predicted_log = if cfg.log.enabled {
        std::path::Path::new(&log_dir_note)
            .join(&session)
            .display()
            .to_string()
    } else {
        "disabled".into()
    };
    let info = supervisor::RunInfo {
        clock: clock as u8,
        controller: kind.code(),
        period_ns: cfg.cycle.period_ns,
        log_path: predicted_log,
        rt_settings,
        joint_count: cfg.joint_count(),
    };
    let sup = claimed.serve(info);
    // Only now (no second daemon gets here): finish a crashed predecessor's files, in a
    // child process (`rtmaster salvage`, on CPU 0 at normal priority) so that a large file
    // neither delays the start nor touches this process's memory map. A thread reaps it.
    if cfg.log.enabled && cfg.log.recover_crashed {
        spawn_salvage(std::path::Path::new(&cfg.log.dir));
    }
    let (sink, drain) = match sink::start(
        &cfg,
        kind,
        clock == ClockMode::Lockstep,
        board.clone(),
        csv,
        log_info,
    ) {
        Ok((sink, drain, _)) => (sink, drain),
        Err(e) => {
            board.phase.store(board::phase::FINISHED, Relaxed);
            sup.join();
            return Err(e);
        }
    };
    go_tx
        .send(Go {
            sink,
            drain,
            sup,
            start_mono_ns,
        })
        .map_err(|_| "the RT thread died during set-up".to_string())?;
    Ok(Running { board, thread })
}

pub fn main(args: Args) -> Result<(), Exit> {
    let (cfg, kind, clock) = args.configure()?;
    let inject = args.inject.resolve(&cfg)?;
    let prefix = ServiceNames::from_config(&cfg).prefix;
    let cfg_for_wait = cfg.clone();
    let running = start(cfg, kind, clock, args.csv.clone(), inject)?;
    eprintln!(
        "rtmaster: daemon running on prefix {prefix:?} ({} clock, {})",
        clock.as_str(),
        kind.as_str()
    );
    let s = running.wait_reporting_startup(&cfg_for_wait);
    print!("{}", s.render_timing());
    print!("{}", s.render_events());
    print!("{}", s.render_log());
    s.exit()
}

/// What a start-up timeout is appended so it names its real cause where one is known: bus
/// operations that failed (e.g. a mailbox request refused) and a descriptor limit reached
/// (EMFILE makes iceoryx2 ports fail to connect, which otherwise reads as a silent joint).
fn startup_causes(b: &board::Board) -> String {
    let mut causes: Vec<String> = b.port_errors.lock().map(|v| v.clone()).unwrap_or_default();
    causes.extend(rtmaster_shared::rt::limits::descriptor_pressure());
    if causes.is_empty() {
        String::new()
    } else {
        format!(". Likely cause: {}", causes.join("; "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn injection_flags_parse_and_resolve_in_loop_units() {
        let cfg = Config::default_config();
        let a = InjectArgs {
            inject_stall: Some(parse_stall("300:5.5").unwrap()),
            inject_nan: Some(parse_nan("100:2").unwrap()),
        };
        let i = a.resolve(&cfg).unwrap();
        assert_eq!(
            i.stalls[0],
            Some((300, 5 * cfg.cycle.period_ns + cfg.cycle.period_ns / 2))
        );
        assert_eq!(i.nan, Some((100, 2)));
        assert!(parse_stall("300").is_err());
        assert!(parse_stall("300:-1").is_err());
        assert!(parse_stall("300:1:2").is_err());
        assert!(parse_nan("100:x").is_err());
        let beyond = InjectArgs {
            inject_nan: Some(parse_nan(&format!("1:{}", cfg.joint_count())).unwrap()),
            ..Default::default()
        };
        assert!(
            beyond.resolve(&cfg).is_err(),
            "a joint index beyond the configuration"
        );
    }
}
