//! The real-time loop, IgH's `cyclic_task()` shape: wait for t_k, receive the replies to frame
//! k−1, judge the working counter and each joint's silence, supervise the phase, update the
//! controller on the samples as latched, send frame k per leg, publish the record. Each step is a
//! method of [`Master`]; state lives in named structs; the bus is behind [`Transport`].
//!
//! Everything is allocated before the first cycle; the loop itself only reads the clock, sleeps,
//! and exchanges samples and events through the transport and the log queue.

// Joint state lives in parallel fixed-size arrays indexed by bus order; index loops read best here.
#![allow(clippy::needless_range_loop)]

// Operator commands at the cycle boundary; a child module so it works on the loop's own state.
#[path = "commands.rs"]
pub(super) mod commands;

use super::alloc_probe::{self, AllocCount};
use super::board::{Board, identity, phase};
use super::joints::{JointTrack, Seen, Want};
use super::ports::Ports;
use super::sink::LogSink;
use super::transport::Transport;
use rtmaster_shared::bus::wait;
use rtmaster_shared::bus::{
    ClockMode, FrameHeader, JointReply, LegFrame, MODE_CYCLIC_SYNC_TORQUE, RxPdo,
    torque_to_increments,
};
use rtmaster_shared::config::{
    Config, ControllerKind, JOINTS_PER_LEG, LostJointReaction, MAX_JOINTS,
};
use rtmaster_shared::control::{ControllerBank, ControllerFault, Sample};
use rtmaster_shared::record::{
    CycleRecord, EventKind, EventLevel, EventRecord, NO_JOINT, WkcVerdict,
};
use rtmaster_shared::rt::{PageFaults, page_faults};
use std::sync::atomic::Ordering::Relaxed;

/// Cycles of INIT requests at the start of a session (clears what a previous master left).
const INIT_CYCLES: u64 = 5;
/// Cycles of SAFE-OP requests at the end.
const SHUTDOWN_CYCLES: u64 = 5;
/// Control cycles after which the allocation probe is armed (warm-up: first sends, connections).
const WARMUP_CYCLES: u64 = 200;
/// Longest start-up before the run is abandoned with the joints' states in the message.
const STARTUP_TIMEOUT_NS: u64 = 15_000_000_000;

pub struct RunParams {
    pub cfg: Config,
    pub kind: ControllerKind,
    pub clock: ClockMode,
    pub master_id: u64,
    /// CLOCK_MONOTONIC of the run's start as the log's metadata states it: realtime records'
    /// `scheduled_ns` count from here, so `start_wall_ns + scheduled_ns` is the deadline's wall time.
    pub start_mono_ns: u64,
    pub inject: Injections,
    /// Arm the allocation and page-fault probes in the steady state (the daemon's RT thread; not
    /// `sim`, whose runs share the process and its one allocation probe).
    pub probes: bool,
}

/// Most stalls one run injects (`sim --inject-gap` is repeatable).
pub const MAX_STALLS: usize = 8;

/// Fault injection (`--inject-stall`, `--inject-nan`, `sim --inject-gap`), each fired once, at
/// the first control cycle at or after the one given (a spontaneous skip must not make it miss
/// its cycle).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Injections {
    /// (control cycle, ns), in the order they fire: after that cycle's wake-up the loop sleeps
    /// this long, as a late wake-up would (one `clock_nanosleep`, no allocation); in lockstep the
    /// deadlines it passes are skipped outright.
    pub stalls: [Option<(u64, u64)>; MAX_STALLS],
    /// (control cycle, joint index): the controller's torque for the joint becomes NaN before
    /// the master's output check.
    pub nan: Option<(u64, usize)>,
}

/// Why the loop ended (`run`'s and `launch`'s exit status is derived from it, see `master::Exit`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EndReason {
    /// The trajectory ran to its end.
    Completed,
    /// SIGTERM/SIGINT or `rtmaster stop` before the end.
    #[default]
    StopRequested,
    /// Start-up did not bring every joint to OP in time, or an identity was refused.
    StartupFailed,
    /// The controller produced an output that must not reach a drive.
    ControllerFault,
    /// The bus could not be created.
    BusSetup,
}

#[derive(Debug, Default)]
pub struct RtOutcome {
    pub end: EndReason,
    /// Times control was interrupted: quick stops, and stalls in which every joint was lost.
    pub interruptions: u64,
    pub completed: bool,
    pub error: Option<String>,
    pub cycles: u64,
    pub control_cycles: u64,
    pub alloc: AllocCount,
    pub armed_cycles: u64,
    pub wall_ns: u64,
    pub control_wall_ns: u64,
    /// RT thread page faults from the arming cycle to the end of the loop (the steady state).
    pub faults_steady: PageFaults,
    /// RT thread page faults over the whole loop, start-up and shutdown cycles included.
    pub faults_loop: PageFaults,
    /// The controller fault that ended the run, if one did.
    pub fault: Option<ControllerFault>,
    /// The working counter, start-up counted apart (`daemon/src/inspect/wkc.rs`).
    pub wkc: rtmaster::inspect::wkc::WkcSplit,
}

/// Where the session is. Quick stop is a phase of its own: the others hold while a joint is out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// INIT with acknowledge to every joint (clears what a previous master left), until this cycle.
    Init { until: u64 },
    /// The AL / CiA 402 walk up to "switched on"; identities checked by the supervisor.
    Startup,
    /// Torque acts.
    Control,
    /// A joint is lost or faulted: the others quick-stop until every joint is ready again.
    QuickStop,
    /// SAFE-OP, voltage off, until this cycle; then the loop ends.
    Shutdown { until: u64 },
}

/// The clock side of one cycle.
#[derive(Debug, Clone, Copy, Default)]
struct Tick {
    wake_ns: u64,
    late_ns: i64,
    sync_time_ns: u64,
}

/// Every joint's bus-side state, in bus order.
struct Joints {
    tracks: [JointTrack; MAX_JOINTS],
    /// A reply of this session has ever been seen.
    ever: [bool; MAX_JOINTS],
    newest: [Option<JointReply>; MAX_JOINTS],
    wants: [Want; MAX_JOINTS],
    torque_on: [bool; MAX_JOINTS],
    identified_once: [bool; MAX_JOINTS],
    faulted: [bool; MAX_JOINTS],
    becoming_lost: [bool; MAX_JOINTS],
}

/// The working counter of this cycle and what it says about the bus.
#[derive(Debug, Clone, Copy, Default)]
struct Judgement {
    answered: u16,
    rtt_ns: u64,
    verdict: WkcVerdict,
}

/// What the loop counts across cycles (the outcome's and the board's figures).
#[derive(Debug, Default)]
struct Counters {
    missed_total: u64,
    quick_stops: u64,
    log_drops: u64,
    /// Cycles in a row in which no joint answered although a frame had been sent.
    all_silent_cycles: u64,
}

/// The allocation and page-fault probes, armed once the steady state is reached.
struct Probes {
    armed_at: Option<u64>,
    faults_armed: PageFaults,
    faults_loop_start: PageFaults,
}

pub struct Master<'a, T: Transport> {
    p: &'a RunParams,
    board: &'a Board,
    sink: &'a mut dyn LogSink,
    bus: T,
    bank: ControllerBank,
    n: usize,
    period_ns: u64,
    lost_after_periods: u64,
    lockstep: bool,
    t0_ns: u64,
    started_ns: u64,
    sched_offset_ns: u64,
    k: u64,
    phase: Phase,
    /// Bus cycle of control cycle 0.
    control_start: Option<u64>,
    control_started_ns: u64,
    control_k: Option<u64>,
    last_send_ns: u64,
    last_sent_cycle: Option<u64>,
    joints: Joints,
    samples: [Option<Sample>; MAX_JOINTS],
    torque: [f64; MAX_JOINTS],
    frames: [LegFrame; rtmaster_shared::config::MAX_LEGS],
    record: CycleRecord,
    judged: Judgement,
    counters: Counters,
    inject: Injections,
    probes: Probes,
    out: RtOutcome,
}

fn event(
    cycle: u64,
    scheduled_ns: u64,
    level: EventLevel,
    kind: EventKind,
    joint: u8,
    value: f64,
    value2: f64,
) -> EventRecord {
    EventRecord {
        cycle,
        scheduled_ns,
        level,
        kind,
        joint,
        value,
        value2,
    }
}

/// Why start-up has not finished: every joint not ready, with its states. Called once, when
/// start-up has failed (the loop ends; the allocation is outside the steady state).
fn startup_hint(cfg: &Config, tracks: &[JointTrack], board: &Board) -> String {
    let mut parts = Vec::new();
    for (j, name) in cfg.joint_names().enumerate() {
        let t = &tracks[j];
        if t.ready() {
            continue;
        }
        let al = t.al().map_or("no reply", |a| a.as_str());
        let id = match board.joints[j].identity.load(Relaxed) {
            identity::OK => "identity ok",
            identity::MISMATCH => "identity MISMATCH",
            identity::REQUESTED => "identity requested",
            _ => "identity unknown",
        };
        parts.push(format!(
            "{name}: AL {al}{} (code 0x{:04X}), CiA 402 {}, {id}",
            if t.al_error() { "+ERR" } else { "" },
            t.last.map_or(0, |x| x.al_status_code),
            t.cia().as_str()
        ));
    }
    parts.join("; ")
}

pub fn run(p: &RunParams, board: &Board, sink: &mut dyn LogSink) -> RtOutcome {
    let ports = match Ports::create(&p.cfg) {
        Ok(ports) => ports,
        Err(e) => {
            return RtOutcome {
                error: Some(e),
                end: EndReason::BusSetup,
                ..Default::default()
            };
        }
    };
    board.bus_ready.store(true, Relaxed);
    run_on(p, board, sink, ports)
}

/// The loop on any transport (the EtherCAT one calls this with its bus, `ethercat.rs`).
pub fn run_on<T: Transport>(
    p: &RunParams,
    board: &Board,
    sink: &mut dyn LogSink,
    bus: T,
) -> RtOutcome {
    let mut m = Master::new(p, board, sink, bus);
    while m.cycle() {}
    m.finish()
}

impl<'a, T: Transport> Master<'a, T> {
    pub fn new(p: &'a RunParams, board: &'a Board, sink: &'a mut dyn LogSink, mut bus: T) -> Self {
        let cfg = &p.cfg;
        let n = cfg.joint_count();
        let period_ns = cfg.cycle.period_ns;
        bus.update_connections();
        let started_ns = wait::monotonic_ns();
        let t0_ns = started_ns + 2 * period_ns;
        Master {
            p,
            board,
            sink,
            bus,
            bank: ControllerBank::new(cfg, p.kind),
            n,
            period_ns,
            // The silence budget in periods (at least one): a joint silent this long is lost.
            lost_after_periods: (u64::from(cfg.bus.lost_after_silence_ms) * 1_000_000)
                .div_ceil(period_ns)
                .max(1),
            lockstep: p.clock == ClockMode::Lockstep,
            t0_ns,
            started_ns,
            // Realtime records count from the start instant in the log's metadata (t0 is later).
            sched_offset_ns: t0_ns.saturating_sub(p.start_mono_ns),
            k: 0,
            phase: Phase::Init { until: INIT_CYCLES },
            control_start: None,
            control_started_ns: 0,
            control_k: None,
            last_send_ns: 0,
            last_sent_cycle: None,
            joints: Joints {
                tracks: [JointTrack::default(); MAX_JOINTS],
                ever: [false; MAX_JOINTS],
                newest: [None; MAX_JOINTS],
                wants: [Want::Init; MAX_JOINTS],
                torque_on: [false; MAX_JOINTS],
                identified_once: [false; MAX_JOINTS],
                faulted: [false; MAX_JOINTS],
                becoming_lost: [false; MAX_JOINTS],
            },
            samples: [None; MAX_JOINTS],
            torque: [0.0; MAX_JOINTS],
            frames: [LegFrame::default(); rtmaster_shared::config::MAX_LEGS],
            record: CycleRecord {
                joint_count: n as u8,
                wkc_expected: n as u16,
                controller: p.kind.code(),
                ..Default::default()
            },
            judged: Judgement::default(),
            counters: Counters::default(),
            inject: p.inject,
            probes: Probes {
                armed_at: None,
                faults_armed: PageFaults::default(),
                faults_loop_start: if p.probes {
                    page_faults()
                } else {
                    PageFaults::default()
                },
            },
            out: RtOutcome::default(),
        }
    }

    /// One cycle, the loop body of docs/design.md; false once the session is over.
    pub fn cycle(&mut self) -> bool {
        let tick = self.wait();
        self.receive(&tick);
        self.judge(&tick);
        self.supervise(&tick);
        self.update(&tick);
        self.send(&tick);
        self.publish(&tick);
        if self.finished() {
            return false;
        }
        self.k += 1;
        true
    }

    /// The control cycle just run (None outside the control phase).
    pub fn control_cycle(&self) -> Option<u64> {
        self.control_k
    }

    /// The record of the cycle just run.
    pub fn record(&self) -> &CycleRecord {
        &self.record
    }

    /// The transport (`sim` reads its legs' state).
    pub fn bus(&self) -> &T {
        &self.bus
    }

    /// The controller fault of this session, once one happened.
    pub fn fault(&self) -> Option<ControllerFault> {
        self.out.fault
    }

    fn scheduled(&self, k: u64) -> u64 {
        if self.lockstep {
            k * self.period_ns
        } else {
            self.sched_offset_ns + k * self.period_ns
        }
    }

    /// One event into the log queue (never waits; a full queue drops it and the logger counts it).
    fn emit(&mut self, level: EventLevel, kind: EventKind, joint: u8, value: f64, value2: f64) {
        let e = event(
            self.k,
            self.scheduled(self.k),
            level,
            kind,
            joint,
            value,
            value2,
        );
        let _ = self.sink.push_event(&e);
    }

    fn stopping(&self) -> bool {
        matches!(self.phase, Phase::Shutdown { .. })
    }

    fn shut_down(&mut self) {
        if !self.stopping() {
            self.phase = Phase::Shutdown {
                until: self.k + SHUTDOWN_CYCLES,
            };
            self.board.phase.store(phase::STOPPING, Relaxed);
        }
    }

    /// Skip `skipped` deadlines that passed, explicitly, and say so.
    fn skip(&mut self, skipped: u64, late_ns: u64) {
        self.k += skipped;
        self.counters.missed_total += skipped;
        self.board
            .missed_deadlines
            .store(self.counters.missed_total, Relaxed);
        self.emit(
            EventLevel::Warn,
            EventKind::DeadlineMissed,
            NO_JOINT,
            skipped as f64,
            late_ns as f64,
        );
    }

    /// Sleep until t_k (absolute), measure how late the wake-up really was, skip passed deadlines.
    ///
    /// The lateness is measured against the deadline slept for, whole periods included (as
    /// cyclictest measures it), so the histogram's p99.9 and max show a wake-up several periods
    /// late as such; the deadlines it passed are skipped, counted and reported (`DeadlineMissed`),
    /// and the loop goes on at the next slot of the grid.
    fn wait(&mut self) -> Tick {
        let deadline = self.t0_ns + self.k * self.period_ns;
        if !self.lockstep {
            wait::sleep_until_then_spin(deadline, self.p.cfg.realtime.wake_spin_ns());
        }
        self.inject_stall();
        if self.lockstep {
            Tick {
                wake_ns: wait::monotonic_ns(),
                late_ns: 0,
                sync_time_ns: self.k * self.period_ns,
            }
        } else {
            let wake = wait::monotonic_ns();
            let late = wake.saturating_sub(deadline);
            self.board.latency.record(late);
            if late >= self.period_ns {
                self.skip(late / self.period_ns, late);
            }
            Tick {
                wake_ns: wake,
                late_ns: late as i64,
                sync_time_ns: self.t0_ns + self.k * self.period_ns,
            }
        }
    }

    /// `--inject-stall`: once, at the first control cycle at or after the one given.
    fn inject_stall(&mut self) {
        let Some(i) = self.inject.stalls.iter().position(Option::is_some) else {
            return;
        };
        let Some((at, ns)) = self.inject.stalls[i] else {
            return;
        };
        if self.control_start.is_none_or(|s| self.k - s < at) {
            return;
        }
        self.inject.stalls[i] = None;
        if self.lockstep {
            // Virtual time: the deadlines the stall would pass are skipped outright (the joints'
            // physics runs through them with the torque held), as `sim --inject-gap`.
            let skipped = ns / self.period_ns;
            self.skip(skipped, skipped * self.period_ns);
        } else {
            // As if the wake-up had come `ns` late (one clock_nanosleep).
            wait::sleep_until(wait::monotonic_ns() + ns);
        }
    }

    /// The replies to frame k−1. Lockstep waits (bounded) until every joint it expects answered.
    fn receive(&mut self, tick: &Tick) {
        let n = self.n;
        let id = self.p.master_id;
        self.joints.newest[..n].fill(None);
        self.bus.receive(id, &mut self.joints.newest[..n]);
        if !self.lockstep || self.k == 0 {
            return;
        }
        let timeout_ns = u64::from(self.p.cfg.bus.lockstep_reply_timeout_ms) * 1_000_000;
        let wait_until = tick.wake_ns + timeout_ns;
        loop {
            let j = &self.joints;
            let everyone_up = (0..n).all(|i| j.ever[i] || j.newest[i].is_some());
            let nobody = !(0..n).any(|i| j.ever[i] && !j.tracks[i].lost);
            if nobody && j.newest[..n].iter().any(Option::is_some) {
                // The first replies are in (an in-process bus answers at once).
                return;
            }
            if nobody || (self.control_start.is_none() && !everyone_up) {
                // Nobody to wait for (every joint lost), or start-up while joints are still
                // coming up: pace at the real period instead of racing through cycles that
                // some joint cannot answer yet.
                wait::sleep_until(tick.wake_ns + self.period_ns);
                self.bus.receive(id, &mut self.joints.newest[..n]);
                return;
            }
            let all_in = (0..n).all(|i| {
                !j.ever[i]
                    || j.tracks[i].lost
                    || j.newest[i].is_some_and(|r| Some(r.tx.cycle) == self.last_sent_cycle)
            });
            let now = wait::monotonic_ns();
            if all_in || now >= wait_until {
                return;
            }
            self.bus.wait_for_replies(wait_until - now);
            self.bus.receive(id, &mut self.joints.newest[..n]);
        }
    }

    /// Working counter, silence and loss, drive faults, bus stalls.
    fn judge(&mut self, _tick: &Tick) {
        let mut judged = Judgement::default();
        let (mut lost_now, mut active) = (0usize, 0usize);
        for j in 0..self.n {
            let js = &mut self.joints;
            active += (js.ever[j] && !js.tracks[j].lost) as usize;
            let seen = js.tracks[j].observe(
                js.newest[j].as_ref(),
                self.k,
                self.last_sent_cycle,
                self.lost_after_periods,
            );
            js.becoming_lost[j] = false;
            let jb = &self.board.joints[j];
            if let Some(r) = &js.newest[j] {
                let named = usize::from(r.joint_index);
                jb.foreign_bus_index
                    .store(if named == j { 0 } else { named as u16 + 1 }, Relaxed);
            }
            match seen {
                Seen::Answered | Seen::Returned(_) => {
                    judged.answered += 1;
                    if let Some(r) = js.newest[j] {
                        judged.rtt_ns = judged
                            .rtt_ns
                            .max(r.reply_tx_ns.saturating_sub(self.last_send_ns));
                    }
                    if !js.ever[j] {
                        jb.seen.store(true, Relaxed);
                    }
                    let was_seen = js.ever[j];
                    js.ever[j] = true;
                    if let Seen::Returned(lost_for) = seen
                        && was_seen
                    {
                        jb.recoveries.fetch_add(1, Relaxed);
                        self.emit(
                            EventLevel::Info,
                            EventKind::JointRecovered,
                            j as u8,
                            lost_for as f64,
                            0.0,
                        );
                    }
                }
                // Another process answers for the slot: lost (not counted as silent), re-walked
                // from INIT through the identity check (issue 13.1).
                Seen::Replaced { answered } => {
                    judged.answered += answered as u16;
                    jb.lost_events.fetch_add(1, Relaxed);
                    jb.identity.store(identity::UNKNOWN, Relaxed);
                    js.becoming_lost[j] = true;
                }
                Seen::BecameLost if js.ever[j] => {
                    jb.lost_events.fetch_add(1, Relaxed);
                    jb.identity.store(identity::UNKNOWN, Relaxed);
                    js.becoming_lost[j] = true;
                    lost_now += 1;
                }
                _ => {}
            }
        }
        self.judge_losses(judged.answered, lost_now, active);
        self.judge_faults();
        if self.k > 0 && !self.lockstep && judged.answered > 0 {
            self.board.round_trip.record(judged.rtt_ns);
        }
        judged.verdict = WkcVerdict::judge(judged.answered, self.n as u16);
        match judged.verdict {
            WkcVerdict::Complete => &self.board.wkc_complete,
            WkcVerdict::Incomplete => &self.board.wkc_incomplete,
            WkcVerdict::Zero => &self.board.wkc_zero,
        }
        .fetch_add(1, Relaxed);
        self.out.wkc.observe(self.k, judged.verdict);
        self.judged = judged;
    }

    /// Every joint silent at once while the master ran: the bus or the host stalled, not six
    /// joints failing. Ridden through (torques held) up to the loss budget; reported once.
    fn judge_losses(&mut self, answered: u16, lost_now: usize, active: usize) {
        let c = &mut self.counters;
        let mut ridden_through = 0;
        if answered == 0 && active > 0 && self.last_sent_cycle.is_some() {
            c.all_silent_cycles += 1;
        } else if c.all_silent_cycles > 0 {
            if c.all_silent_cycles >= 2 && lost_now == 0 && answered > 0 {
                ridden_through = c.all_silent_cycles;
            }
            c.all_silent_cycles = 0;
        }
        if ridden_through > 0 {
            self.emit(
                EventLevel::Warn,
                EventKind::BusStall,
                NO_JOINT,
                ridden_through as f64,
                0.0,
            );
        }
        let whole_bus_lost = lost_now >= 2 && lost_now == active;
        if whole_bus_lost {
            self.counters.quick_stops += self.control_start.is_some() as u64;
            let silent = self.counters.all_silent_cycles as f64;
            self.emit(
                EventLevel::Error,
                EventKind::BusStall,
                NO_JOINT,
                silent,
                1.0,
            );
            return;
        }
        for j in 0..self.n {
            if !self.joints.becoming_lost[j] {
                continue;
            }
            let silence_ms =
                self.joints.tracks[j].silence_periods(self.k) as f64 * self.period_ns as f64 * 1e-6;
            let replaced = self.joints.tracks[j].replaced_now as u8;
            self.emit(
                EventLevel::Error,
                EventKind::JointLost,
                j as u8,
                silence_ms,
                f64::from(replaced),
            );
            self.quick_stop_others(j, 0.0);
        }
    }

    /// A fault a drive raised (its watchdog while the master stalled, an AL error) is logged
    /// before anything acknowledges it, and in control it stops the others as a loss does.
    fn judge_faults(&mut self) {
        for j in 0..self.n {
            let t = &self.joints.tracks[j];
            let now_faulted = !t.lost && t.faulted();
            if now_faulted && !self.joints.faulted[j] {
                let tx = t.last.unwrap_or_default();
                let (al_code, cia_code) = (f64::from(tx.al_status_code), f64::from(tx.error_code));
                self.emit(
                    EventLevel::Error,
                    EventKind::DriveFault,
                    j as u8,
                    al_code,
                    cia_code,
                );
                if !self.stopping() {
                    self.quick_stop_others(j, 1.0);
                }
            }
            self.joints.faulted[j] = now_faulted;
        }
    }

    /// The configured reaction to joint `j` leaving control (`why`: 0 lost, 1 drive fault).
    fn quick_stop_others(&mut self, j: usize, why: f64) {
        if self.phase == Phase::Control
            && self.p.cfg.bus.on_joint_lost == LostJointReaction::QuickStopOthers
        {
            self.phase = Phase::QuickStop;
            self.counters.quick_stops += 1;
            self.emit(EventLevel::Warn, EventKind::QuickStop, j as u8, why, 0.0);
        }
    }

    fn all_ready(&self) -> bool {
        (0..self.n).all(|j| self.joints.tracks[j].ready())
    }

    /// The phase machine: what every joint is asked for this cycle, and whether control runs.
    fn supervise(&mut self, tick: &Tick) {
        let n = self.n;
        for j in 0..n {
            let id = &self.board.joints[j].identity;
            if self.joints.tracks[j].al() == Some(rtmaster_shared::bus::AlState::PreOp)
                && id.load(Relaxed) == identity::UNKNOWN
            {
                id.store(identity::REQUESTED, Relaxed);
            }
        }
        if !self.stopping()
            && (self.board.stop_requested() || rtmaster_shared::rt::signals::stop_requested())
        {
            self.shut_down();
        }
        if self.phase == Phase::QuickStop && self.all_ready() {
            self.phase = Phase::Control;
        }
        self.control_k = None;
        match self.phase {
            Phase::Shutdown { .. } => self.joints.wants[..n].fill(Want::Shutdown),
            Phase::Init { until } if self.k < until => self.joints.wants[..n].fill(Want::Init),
            Phase::Init { .. } | Phase::Startup => self.startup(tick),
            Phase::Control => {
                self.joints.wants[..n].fill(Want::Go);
                self.control_k = self.control_start.map(|s| self.k - s);
            }
            Phase::QuickStop => {
                for j in 0..n {
                    let t = &self.joints.tracks[j];
                    self.joints.wants[j] = if t.lost || !t.ready() {
                        Want::Ready
                    } else {
                        Want::QuickStop
                    };
                }
                self.control_k = self.control_start.map(|s| self.k - s);
            }
        }
        self.apply_commands();
    }

    /// The start-up walk: everyone to "switched on"; control begins when every joint is ready.
    fn startup(&mut self, tick: &Tick) {
        let n = self.n;
        self.phase = Phase::Startup;
        if self.all_ready() {
            self.control_start = Some(self.k);
            self.board.control_start.store(self.k + 1, Relaxed);
            self.control_started_ns = tick.wake_ns;
            self.board.phase.store(phase::RUNNING, Relaxed);
            let period = self.period_ns as f64;
            self.emit(
                EventLevel::Info,
                EventKind::RunStarted,
                NO_JOINT,
                period,
                0.0,
            );
            self.phase = Phase::Control;
            self.joints.wants[..n].fill(Want::Go);
            self.control_k = Some(0);
            return;
        }
        self.joints.wants[..n].fill(Want::Ready);
        let mismatch =
            (0..n).any(|j| self.board.joints[j].identity.load(Relaxed) == identity::MISMATCH);
        if mismatch || tick.wake_ns - self.started_ns > STARTUP_TIMEOUT_NS {
            self.out.end = EndReason::StartupFailed;
            if !mismatch {
                let hint = startup_hint(&self.p.cfg, &self.joints.tracks, self.board);
                self.out.error = Some(format!("start-up timed out: {hint}"));
            }
            self.shut_down();
            self.joints.wants[..n].fill(Want::Shutdown);
        }
    }

    /// The controller on the samples as latched; the output gate; the end of the trajectory.
    fn update(&mut self, tick: &Tick) {
        let n = self.n;
        let Some(kc) = self.control_k else {
            self.torque[..n].fill(0.0);
            self.bank.idle();
            return;
        };
        let start = self.control_start.unwrap_or(self.k);
        for j in 0..n {
            let js = &mut self.joints;
            // The reply to frame c latched its inputs at t_{c+1}.
            self.samples[j] = js.tracks[j].last.map(|tx| Sample {
                counts: tx.position_actual_inc,
                latch_k: (tx.cycle + 1).saturating_sub(start),
            });
            js.torque_on[j] = js.wants[j] == Want::Go && js.tracks[j].ready();
        }
        let mut fault = self
            .bank
            .step_gated(
                kc,
                &self.samples[..n],
                &self.joints.torque_on[..n],
                &mut self.torque[..n],
                &mut self.record.joints[..n],
            )
            .err();
        self.inject_nan(kc);
        // The last gate before the bus: a non-finite torque never leaves the master (an `as`
        // cast would silently turn NaN into 0 increments).
        if fault.is_none()
            && let Some(j) = (0..n).find(|&j| !self.torque[j].is_finite())
        {
            fault = Some(ControllerFault {
                joint: j,
                value: self.torque[j],
                what: "torque_nm",
            });
        }
        if let Some(f) = fault {
            self.emit(
                EventLevel::Error,
                EventKind::ControllerFault,
                f.joint as u8,
                f.value,
                0.0,
            );
            self.out.error = Some(format!("controller fault: {f}"));
            self.out.fault = Some(f);
            self.out.end = EndReason::ControllerFault;
            self.shut_down();
            self.joints.wants[..n].fill(Want::Shutdown);
            self.joints.torque_on[..n].fill(false);
            for j in 0..n {
                self.bank.switch_off(j, &mut self.torque[..n]);
            }
        }
        self.board.control_cycle.store(kc, Relaxed);
        if self.p.probes && kc >= WARMUP_CYCLES && self.probes.armed_at.is_none() {
            self.arm_probes();
        }
        if kc + 1 >= self.p.cfg.cycle_count() && !self.stopping() {
            self.out.completed = true;
            self.out.end = EndReason::Completed;
            self.out.control_cycles = kc + 1;
            self.out.control_wall_ns = tick.wake_ns - self.control_started_ns;
            self.shut_down();
            self.emit(
                EventLevel::Info,
                EventKind::RunFinished,
                NO_JOINT,
                (kc + 1) as f64,
                0.0,
            );
        }
    }

    /// `--inject-nan`: once, at the first control cycle at or after the one given.
    fn inject_nan(&mut self, kc: u64) {
        if let Some((at, j)) = self.inject.nan
            && kc >= at
        {
            self.inject.nan = None;
            if j < self.n {
                self.torque[j] = f64::NAN;
                self.record.joints[j].torque_cmd_nm = f64::NAN;
            }
        }
    }

    /// Once per run, not per cycle: the fault counters' baseline for the steady state.
    fn arm_probes(&mut self) {
        let f = page_faults();
        self.probes.faults_armed = f;
        self.board.rt_faults_base_minor.store(f.minor, Relaxed);
        self.board.rt_faults_base_major.store(f.major, Relaxed);
        self.board.rt_faults_armed.store(true, Relaxed);
        alloc_probe::arm();
        self.probes.armed_at = Some(self.k);
    }

    /// Frame k per leg: each joint's controlword, AL request and torque.
    fn send(&mut self, tick: &Tick) {
        let n = self.n;
        let res = self.p.cfg.drive.torque_resolution_nm;
        let header = FrameHeader {
            master_id: self.p.master_id,
            cycle: self.k,
            sync_time_ns: tick.sync_time_ns,
            period_ns: self.period_ns,
            clock: self.p.clock as u8,
            leg_index: 0,
            _pad: [0; 6],
        };
        // Start-up: OP only once every joint's identity has passed (at least once: a joint lost and
        // recovered without leaving SAFE-OP/OP keeps "unknown" until it is back in PRE-OP); a refused
        // one keeps everyone out. After the control phase began, a rejoining joint is checked on its
        // own at PRE-OP.
        let mut any_mismatch = false;
        for j in 0..n {
            let id = self.board.joints[j].identity.load(Relaxed);
            any_mismatch |= id == identity::MISMATCH;
            self.joints.identified_once[j] |= id == identity::OK;
        }
        let may_enter_op = !any_mismatch
            && (self.control_start.is_some()
                || self.joints.identified_once[..n].iter().all(|&b| b));
        for leg in 0..self.p.cfg.legs.len() {
            let f = &mut self.frames[leg];
            f.header = FrameHeader {
                leg_index: leg as u8,
                ..header
            };
            for s in 0..JOINTS_PER_LEG {
                let j = leg * JOINTS_PER_LEG + s;
                let id = self.board.joints[j].identity.load(Relaxed);
                let js = &mut self.joints;
                let (controlword, al) = js.tracks[j].command(js.wants[j], id, may_enter_op);
                f.joints[s] = RxPdo {
                    cycle: self.k,
                    sync_time_ns: tick.sync_time_ns,
                    controlword,
                    modes_of_operation: MODE_CYCLIC_SYNC_TORQUE,
                    requested_al_state: al,
                    target_torque_inc: if js.torque_on[j] {
                        torque_to_increments(self.torque[j], res)
                    } else {
                        0
                    },
                };
            }
            self.bus.send(leg, f);
        }
        self.last_send_ns = wait::monotonic_ns();
        self.last_sent_cycle = Some(self.k);
        self.board
            .compute
            .record(self.last_send_ns.saturating_sub(tick.wake_ns));
    }

    /// The cycle record into the log queue (never waits) and the figures onto the board.
    fn publish(&mut self, tick: &Tick) {
        let res = self.p.cfg.drive.torque_resolution_nm;
        let compute_ns = self.last_send_ns.saturating_sub(tick.wake_ns);
        let r = &mut self.record;
        r.cycle = self.k;
        r.scheduled_ns = if self.lockstep {
            self.k * self.period_ns
        } else {
            self.sched_offset_ns + self.k * self.period_ns
        };
        r.wake_latency_ns = tick.late_ns;
        r.compute_ns = compute_ns.min(u32::MAX as u64) as u32;
        r.round_trip_ns = self.judged.rtt_ns.min(u32::MAX as u64) as u32;
        r.missed_deadlines_total = self.counters.missed_total;
        r.log_drops_total = self.counters.log_drops;
        r.wkc_answered = self.judged.answered;
        r.wkc_verdict = self.judged.verdict as u8;
        for j in 0..self.n {
            let t = &self.joints.tracks[j];
            let d = &mut r.joints[j];
            if self.control_k.is_none() {
                *d = Default::default();
            }
            let tx = t.last.unwrap_or_default();
            d.torque_actual_nm =
                rtmaster_shared::bus::increments_to_torque(tx.torque_actual_inc, res);
            d.position_counts = tx.position_actual_inc;
            d.statusword = tx.statusword;
            d.al_status_code = tx.al_status_code;
            d.al_state = tx.al_state;
            d.reply_ok = (t.consecutive_misses == 0) as u8;
            d.consecutive_misses = t.consecutive_misses.min(u16::MAX as u32) as u16;
            d.error_code = tx.error_code;
            d.rejected_frames = t
                .last_reply
                .map_or(0, |r| r.rejects.total().min(u32::MAX as u64) as u32);
            self.board.joints[j].publish(t, &tx, d.consecutive_misses);
        }
        if !self.sink.push_cycle(r) {
            self.counters.log_drops += 1;
            self.board.log_drops.store(self.counters.log_drops, Relaxed);
        }
        self.board.cycle.store(self.k, Relaxed);
        self.board.heartbeat.beat(self.k);
    }

    fn finished(&self) -> bool {
        matches!(self.phase, Phase::Shutdown { until } if self.k >= until)
    }

    fn finish(mut self) -> RtOutcome {
        if let Some(a) = self.probes.armed_at {
            self.out.alloc = alloc_probe::disarm();
            self.out.armed_cycles = self.k - a;
        }
        if self.p.probes {
            let faults_end = page_faults();
            self.out.faults_loop = faults_end - self.probes.faults_loop_start;
            if self.probes.armed_at.is_some() {
                self.out.faults_steady = faults_end - self.probes.faults_armed;
            }
        }
        self.out.interruptions = self.counters.quick_stops;
        self.out.cycles = self.k + 1;
        self.out.wall_ns = wait::monotonic_ns() - self.started_ns;
        self.out
    }
}
