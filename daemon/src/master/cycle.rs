//! The real-time loop: at t_k read the replies to frame k−1, judge the working counter, run the
//! controller on the inputs latched at t_k, send frame k per leg, push the cycle record, sleep.
//!
//! Everything is allocated before the first cycle; the loop itself only reads the clock, sleeps,
//! and exchanges samples and events over iceoryx2.

// Joint state lives in parallel fixed-size arrays indexed by bus order; index loops read best here.
#![allow(clippy::needless_range_loop)]

use super::alloc_probe::{self, AllocCount};
use super::board::{Board, identity, phase};
use super::joints::{JointTrack, Seen, Want};
use super::ports::Ports;
use super::sink::LogSink;
use rtmaster_shared::bus::wait::{self, FdWait};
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
}

/// Fault injection (`--inject-stall`, `--inject-nan`), each fired once, at the first control
/// cycle at or after the one given (a spontaneous skip must not make it miss its cycle).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Injections {
    /// (control cycle, ns): after that cycle's wake-up the loop sleeps this long, as a late
    /// wake-up would (one `clock_nanosleep`, no allocation).
    pub stall: Option<(u64, u64)>,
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

/// Why start-up has not finished: every joint not ready, with its states.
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
    let cfg = &p.cfg;
    let mut out = RtOutcome::default();
    let ports = match Ports::create(cfg) {
        Ok(ports) => ports,
        Err(e) => {
            out.error = Some(e);
            out.end = EndReason::BusSetup;
            return out;
        }
    };
    board.bus_ready.store(true, Relaxed);
    let n = cfg.joint_count();
    let legs = cfg.legs.len();
    let period = cfg.cycle.period_ns;
    let total = cfg.cycle_count();
    // The silence budget in periods (at least one): a joint silent this long is lost.
    let lost_after_periods = (u64::from(cfg.bus.lost_after_silence_ms) * 1_000_000)
        .div_ceil(period)
        .max(1);
    let res = cfg.drive.torque_resolution_nm;
    let lockstep = p.clock == ClockMode::Lockstep;
    let reply_timeout_ns = cfg.bus.lockstep_reply_timeout_ms as u64 * 1_000_000;
    let mut bank = ControllerBank::new(cfg, p.kind);
    let mut tracks = [JointTrack::default(); MAX_JOINTS];
    let mut ever = [false; MAX_JOINTS];
    let mut newest: [Option<JointReply>; MAX_JOINTS] = [None; MAX_JOINTS];
    let mut wants = [Want::Init; MAX_JOINTS];
    let mut torque_on = [false; MAX_JOINTS];
    let mut in_control = [false; MAX_JOINTS];
    let mut samples = [None::<Sample>; MAX_JOINTS];
    let mut identified_once = [false; MAX_JOINTS];
    let mut faulted = [false; MAX_JOINTS];
    let mut becoming_lost = [false; MAX_JOINTS];
    // Cycles in a row in which no joint answered although the master had sent a frame.
    let mut all_silent_cycles = 0u64;
    let mut torque = [0.0f64; MAX_JOINTS];
    let mut frames = [LegFrame::default(); rtmaster_shared::config::MAX_LEGS];
    let mut record = CycleRecord {
        joint_count: n as u8,
        wkc_expected: n as u16,
        controller: p.kind as u8,
        ..Default::default()
    };
    let mut k0: Option<u64> = None;
    let mut stop_at: Option<u64> = None;
    let mut quick_stop = false;
    let mut quick_stops = 0u64;
    let mut missed_total = 0u64;
    let mut last_send_ns = 0u64;
    let mut last_sent_cycle: Option<u64> = None;
    let mut armed_at: Option<u64> = None;
    let mut control_started_ns = 0u64;
    let mut log_drops = 0u64;
    let mut stall = p.inject.stall;
    let mut nan = p.inject.nan;
    let mut faults_armed = PageFaults::default();

    ports.update_connections();
    let started_ns = wait::monotonic_ns();
    let t0 = started_ns + 2 * period;
    // Realtime records count from the start instant in the log's metadata (t0 is a little later).
    let sched_offset = t0.saturating_sub(p.start_mono_ns);
    let scheduled = |k: u64| {
        if lockstep {
            k * period
        } else {
            sched_offset + k * period
        }
    };
    let faults_loop_start = page_faults();
    let mut k: u64 = 0;
    loop {
        // ---- wait for t_k
        let deadline = t0 + k * period;
        if !lockstep {
            wait::sleep_until(deadline);
        }
        if let Some((at, ns)) = stall
            && k0.is_some_and(|s| k - s >= at)
        {
            stall = None;
            if lockstep {
                // Virtual time: the deadlines the stall would pass are skipped outright (the
                // joints' physics runs through them with the torque held), as `sim --inject-gap`.
                let skipped = ns / period;
                k += skipped;
                missed_total += skipped;
                board.missed_deadlines.store(missed_total, Relaxed);
                let _ = sink.push_event(&event(
                    k,
                    scheduled(k),
                    EventLevel::Warn,
                    EventKind::DeadlineMissed,
                    NO_JOINT,
                    skipped as f64,
                    (skipped * period) as f64,
                ));
            } else {
                // As if the wake-up had come `ns` late (one clock_nanosleep).
                wait::sleep_until(wait::monotonic_ns() + ns);
            }
        }
        let (wake, late_ns) = if lockstep {
            (wait::monotonic_ns(), 0i64)
        } else {
            let mut wake = wait::monotonic_ns();
            let mut late = wake.saturating_sub(deadline);
            if late >= period {
                // Overrun: skip the deadlines that passed, explicitly, and say so.
                let skipped = late / period;
                k += skipped;
                missed_total += skipped;
                board.missed_deadlines.store(missed_total, Relaxed);
                let _ = sink.push_event(&event(
                    k,
                    scheduled(k),
                    EventLevel::Warn,
                    EventKind::DeadlineMissed,
                    NO_JOINT,
                    skipped as f64,
                    late as f64,
                ));
                wake = wait::monotonic_ns();
                late = wake.saturating_sub(t0 + k * period);
            }
            board.latency.record(late);
            (wake, late as i64)
        };
        let sync_time_ns = if lockstep {
            k * period
        } else {
            t0 + k * period
        };

        // ---- 1. replies to frame k−1
        for j in 0..n {
            newest[j] = None;
        }
        let wait_until = wake + reply_timeout_ns;
        let mut continue_pacing = false;
        loop {
            for j in 0..n {
                while let Ok(Some(s)) = ports.reply_subs[j].receive() {
                    let r = *s.payload();
                    if r.master_id == p.master_id {
                        newest[j] = Some(r);
                    }
                }
            }
            if !lockstep || k == 0 {
                break;
            }
            if !(0..n).any(|j| ever[j] && !tracks[j].lost) {
                // Nobody to wait for (start-up, or every joint lost): pace at the real period
                // instead of spinning.
                wait::sleep_until(wake + period);
                continue_pacing = true;
                break;
            }
            let all_in = (0..n).all(|j| {
                !ever[j]
                    || tracks[j].lost
                    || newest[j].is_some_and(|r| Some(r.tx.cycle) == last_sent_cycle)
            });
            if all_in {
                break;
            }
            let now = wait::monotonic_ns();
            if now >= wait_until {
                break;
            }
            if wait::wait_readable(ports.reply_fd, wait_until - now) == FdWait::Ready {
                let _ = ports.reply_listener.try_wait(|_| {});
            }
        }
        if continue_pacing {
            for j in 0..n {
                while let Ok(Some(s)) = ports.reply_subs[j].receive() {
                    let r = *s.payload();
                    if r.master_id == p.master_id {
                        newest[j] = Some(r);
                    }
                }
            }
        }
        let mut answered = 0u16;
        let mut rtt_ns = 0u64;
        let mut lost_now = 0usize;
        let mut active = 0usize;
        for j in 0..n {
            let was_active = ever[j] && !tracks[j].lost;
            active += was_active as usize;
            let seen =
                tracks[j].observe(newest[j].as_ref(), k, last_sent_cycle, lost_after_periods);
            becoming_lost[j] = false;
            let jb = &board.joints[j];
            match seen {
                Seen::Answered | Seen::Returned(_) => {
                    answered += 1;
                    if let Some(r) = newest[j] {
                        rtt_ns = rtt_ns.max(r.reply_tx_ns.saturating_sub(last_send_ns));
                    }
                    if let Seen::Returned(lost_for) = seen
                        && ever[j]
                    {
                        jb.recoveries.fetch_add(1, Relaxed);
                        let _ = sink.push_event(&event(
                            k,
                            scheduled(k),
                            EventLevel::Info,
                            EventKind::JointRecovered,
                            j as u8,
                            lost_for as f64,
                            0.0,
                        ));
                    }
                    if !ever[j] {
                        jb.seen.store(true, Relaxed);
                    }
                    ever[j] = true;
                }
                Seen::BecameLost if ever[j] => {
                    jb.lost_events.fetch_add(1, Relaxed);
                    jb.identity.store(identity::UNKNOWN, Relaxed);
                    becoming_lost[j] = true;
                    lost_now += 1;
                }
                _ => {}
            }
        }
        // Every joint silent at once while the master ran: the bus or the host stalled, not six
        // joints failing. Ridden through (torques held) up to the loss budget; reported once.
        if answered == 0 && active > 0 && last_sent_cycle.is_some() {
            all_silent_cycles += 1;
        } else if all_silent_cycles > 0 {
            if all_silent_cycles >= 2 && lost_now == 0 && answered > 0 {
                let _ = sink.push_event(&event(
                    k,
                    scheduled(k),
                    EventLevel::Warn,
                    EventKind::BusStall,
                    NO_JOINT,
                    all_silent_cycles as f64,
                    0.0,
                ));
            }
            all_silent_cycles = 0;
        }
        let whole_bus_lost = lost_now >= 2 && lost_now == active;
        if whole_bus_lost {
            quick_stops += k0.is_some() as u64;
            let _ = sink.push_event(&event(
                k,
                scheduled(k),
                EventLevel::Error,
                EventKind::BusStall,
                NO_JOINT,
                all_silent_cycles as f64,
                1.0,
            ));
        }
        for j in 0..n {
            if !becoming_lost[j] {
                continue;
            }
            if !whole_bus_lost {
                let _ = sink.push_event(&event(
                    k,
                    scheduled(k),
                    EventLevel::Error,
                    EventKind::JointLost,
                    j as u8,
                    tracks[j].silence_periods(k) as f64 * period as f64 * 1e-6,
                    0.0,
                ));
            }
            if k0.is_some()
                && cfg.bus.on_joint_lost == LostJointReaction::QuickStopOthers
                && !quick_stop
                && !whole_bus_lost
            {
                quick_stop = true;
                quick_stops += 1;
                let _ = sink.push_event(&event(
                    k,
                    scheduled(k),
                    EventLevel::Warn,
                    EventKind::QuickStop,
                    j as u8,
                    0.0,
                    0.0,
                ));
            }
        }
        // A fault a drive raised (its watchdog while the master stalled, an AL error) is logged
        // before anything acknowledges it, and in control it stops the others as a loss does.
        for j in 0..n {
            let now_faulted = !tracks[j].lost && tracks[j].faulted();
            if now_faulted && !faulted[j] {
                let tx = tracks[j].last.unwrap_or_default();
                let _ = sink.push_event(&event(
                    k,
                    scheduled(k),
                    EventLevel::Error,
                    EventKind::DriveFault,
                    j as u8,
                    f64::from(tx.al_status_code),
                    f64::from(tx.error_code),
                ));
                if k0.is_some()
                    && stop_at.is_none()
                    && cfg.bus.on_joint_lost == LostJointReaction::QuickStopOthers
                    && !quick_stop
                {
                    quick_stop = true;
                    quick_stops += 1;
                    let _ = sink.push_event(&event(
                        k,
                        scheduled(k),
                        EventLevel::Warn,
                        EventKind::QuickStop,
                        j as u8,
                        1.0,
                        0.0,
                    ));
                }
            }
            faulted[j] = now_faulted;
        }
        if k > 0 && !lockstep && answered > 0 {
            board.round_trip.record(rtt_ns);
        }
        let verdict = WkcVerdict::judge(answered, n as u16);
        match verdict {
            WkcVerdict::Complete => &board.wkc_complete,
            WkcVerdict::Incomplete => &board.wkc_incomplete,
            WkcVerdict::Zero => &board.wkc_zero,
        }
        .fetch_add(1, Relaxed);

        // ---- 2. decide: start-up walk, control, quick stop, shutdown
        for j in 0..n {
            let id = &board.joints[j].identity;
            if tracks[j].al() == Some(rtmaster_shared::bus::AlState::PreOp)
                && id.load(Relaxed) == identity::UNKNOWN
            {
                id.store(identity::REQUESTED, Relaxed);
            }
        }
        if stop_at.is_none()
            && (board.stop_requested() || rtmaster_shared::rt::signals::stop_requested())
        {
            stop_at = Some(k + SHUTDOWN_CYCLES);
            board.phase.store(phase::STOPPING, Relaxed);
        }
        let stopping = stop_at.is_some();
        let mut control_k: Option<u64> = None;
        if stopping {
            wants[..n].fill(Want::Shutdown);
        } else if let Some(start) = k0 {
            let kc = k - start;
            if quick_stop && (0..n).all(|j| tracks[j].ready()) {
                quick_stop = false;
            }
            for j in 0..n {
                wants[j] = if !quick_stop {
                    Want::Go
                } else if tracks[j].lost || !tracks[j].ready() {
                    Want::Ready
                } else {
                    Want::QuickStop
                };
            }
            control_k = Some(kc);
        } else if k < INIT_CYCLES {
            wants[..n].fill(Want::Init);
        } else if (0..n).all(|j| tracks[j].ready()) {
            k0 = Some(k);
            board.control_start.store(k + 1, Relaxed);
            control_started_ns = wake;
            board.phase.store(phase::RUNNING, Relaxed);
            let _ = sink.push_event(&event(
                k,
                scheduled(k),
                EventLevel::Info,
                EventKind::RunStarted,
                NO_JOINT,
                period as f64,
                0.0,
            ));
            wants[..n].fill(Want::Go);
            control_k = Some(0);
        } else {
            wants[..n].fill(Want::Ready);
            let mismatch =
                (0..n).any(|j| board.joints[j].identity.load(Relaxed) == identity::MISMATCH);
            if mismatch || wake - started_ns > STARTUP_TIMEOUT_NS {
                out.end = EndReason::StartupFailed;
                if !mismatch {
                    out.error = Some(format!(
                        "start-up timed out: {}",
                        startup_hint(cfg, &tracks, board)
                    ));
                }
                stop_at = Some(k + SHUTDOWN_CYCLES);
                board.phase.store(phase::STOPPING, Relaxed);
                wants[..n].fill(Want::Shutdown);
            }
        }

        // ---- controller on the inputs latched at t_k
        if let Some(kc) = control_k {
            let start = k0.unwrap_or(k);
            for j in 0..n {
                // The reply to frame c latched its inputs at t_{c+1}.
                samples[j] = tracks[j].last.map(|tx| Sample {
                    counts: tx.position_actual_inc,
                    latch_k: (tx.cycle + 1).saturating_sub(start),
                });
                torque_on[j] = wants[j] == Want::Go && tracks[j].ready();
                if torque_on[j]
                    && !in_control[j]
                    && kc > 0
                    && let Some(sample) = samples[j]
                {
                    bank.reenter(j, sample);
                }
            }
            let mut fault = bank
                .step_latched(kc, &samples[..n], &mut torque[..n], &mut record.joints[..n])
                .err();
            if let Some((at, j)) = nan
                && kc >= at
            {
                nan = None;
                if j < n {
                    torque[j] = f64::NAN;
                    record.joints[j].torque_cmd_nm = f64::NAN;
                }
            }
            // The last gate before the bus: a non-finite torque never leaves the master (an `as`
            // cast would silently turn NaN into 0 increments).
            if fault.is_none()
                && let Some(j) = (0..n).find(|&j| !torque[j].is_finite())
            {
                fault = Some(ControllerFault {
                    joint: j,
                    value: torque[j],
                    what: "torque_nm",
                });
            }
            if let Some(f) = fault {
                let _ = sink.push_event(&event(
                    k,
                    scheduled(k),
                    EventLevel::Error,
                    EventKind::ControllerFault,
                    f.joint as u8,
                    f.value,
                    0.0,
                ));
                out.error = Some(format!("controller fault: {f}"));
                out.end = EndReason::ControllerFault;
                stop_at = Some(k + SHUTDOWN_CYCLES);
                board.phase.store(phase::STOPPING, Relaxed);
                wants[..n].fill(Want::Shutdown);
                torque_on[..n].fill(false);
            }
            for j in 0..n {
                if !torque_on[j] {
                    torque[j] = 0.0;
                    bank.set_applied(j, 0.0);
                }
                in_control[j] = torque_on[j];
            }
            board.control_cycle.store(kc, Relaxed);
            if kc >= WARMUP_CYCLES && armed_at.is_none() {
                // Once per run, not per cycle: the fault counters' baseline for the steady state.
                faults_armed = page_faults();
                board
                    .rt_faults_base_minor
                    .store(faults_armed.minor, Relaxed);
                board
                    .rt_faults_base_major
                    .store(faults_armed.major, Relaxed);
                board.rt_faults_armed.store(true, Relaxed);
                alloc_probe::arm();
                armed_at = Some(k);
            }
            if kc + 1 >= total && stop_at.is_none() {
                out.completed = true;
                out.end = EndReason::Completed;
                out.control_cycles = kc + 1;
                out.control_wall_ns = wake - control_started_ns;
                stop_at = Some(k + SHUTDOWN_CYCLES);
                board.phase.store(phase::STOPPING, Relaxed);
                let _ = sink.push_event(&event(
                    k,
                    scheduled(k),
                    EventLevel::Info,
                    EventKind::RunFinished,
                    NO_JOINT,
                    (kc + 1) as f64,
                    0.0,
                ));
            }
        } else {
            torque[..n].fill(0.0);
            in_control[..n].fill(false);
        }

        // ---- 3. send frame k per leg, wake the joints
        let header = FrameHeader {
            master_id: p.master_id,
            cycle: k,
            sync_time_ns,
            period_ns: period,
            clock: p.clock as u8,
            leg_index: 0,
            _pad: [0; 6],
        };
        // Start-up: OP only once every joint's identity has passed (at least once: a joint lost and
        // recovered without leaving SAFE-OP/OP keeps "unknown" until it is back in PRE-OP); a refused
        // one keeps everyone out. After the control phase began, a rejoining joint is checked on its
        // own at PRE-OP.
        let mut any_mismatch = false;
        for j in 0..n {
            let id = board.joints[j].identity.load(Relaxed);
            any_mismatch |= id == identity::MISMATCH;
            identified_once[j] |= id == identity::OK;
        }
        let may_enter_op =
            !any_mismatch && (k0.is_some() || identified_once[..n].iter().all(|&b| b));
        for leg in 0..legs {
            let f = &mut frames[leg];
            f.header = FrameHeader {
                leg_index: leg as u8,
                ..header
            };
            for s in 0..JOINTS_PER_LEG {
                let j = leg * JOINTS_PER_LEG + s;
                let id = board.joints[j].identity.load(Relaxed);
                let (controlword, al) = tracks[j].command(wants[j], id, may_enter_op);
                f.joints[s] = RxPdo {
                    cycle: k,
                    sync_time_ns,
                    controlword,
                    modes_of_operation: MODE_CYCLIC_SYNC_TORQUE,
                    requested_al_state: al,
                    target_torque_inc: if torque_on[j] {
                        torque_to_increments(torque[j], res)
                    } else {
                        0
                    },
                };
            }
            ports.send_frame(leg, f);
        }
        last_send_ns = wait::monotonic_ns();
        last_sent_cycle = Some(k);
        let compute_ns = last_send_ns.saturating_sub(wake);
        board.compute.record(compute_ns);

        // ---- 4. record (never waits)
        record.cycle = k;
        record.scheduled_ns = scheduled(k);
        record.wake_latency_ns = late_ns;
        record.compute_ns = compute_ns.min(u32::MAX as u64) as u32;
        record.round_trip_ns = rtt_ns.min(u32::MAX as u64) as u32;
        record.missed_deadlines_total = missed_total;
        record.log_drops_total = log_drops;
        record.wkc_answered = answered;
        record.wkc_verdict = verdict as u8;
        for j in 0..n {
            let t = &tracks[j];
            let d = &mut record.joints[j];
            if control_k.is_none() {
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
            let jb = &board.joints[j];
            jb.al_state.store(tx.al_state, Relaxed);
            jb.statusword.store(tx.statusword, Relaxed);
            jb.al_status_code.store(tx.al_status_code, Relaxed);
            jb.error_code.store(tx.error_code, Relaxed);
            jb.consecutive_misses.store(d.consecutive_misses, Relaxed);
            jb.lost.store(t.lost, Relaxed);
            jb.misses_total.store(t.misses_total, Relaxed);
            jb.position_counts
                .store(tx.position_actual_inc as u32 as u64, Relaxed);
            if let Some(r) = t.last_reply {
                jb.rejected_frames.store(r.rejects.total(), Relaxed);
            }
        }
        if !sink.push_cycle(&record) {
            log_drops += 1;
            board.log_drops.store(log_drops, Relaxed);
        }
        board.cycle.store(k, Relaxed);
        board.heartbeat.beat(k);

        if stop_at.is_some_and(|s| k >= s) {
            break;
        }
        k += 1;
    }
    if let Some(a) = armed_at {
        out.alloc = alloc_probe::disarm();
        out.armed_cycles = k - a;
    }
    let faults_end = page_faults();
    out.faults_loop = faults_end - faults_loop_start;
    if armed_at.is_some() {
        out.faults_steady = faults_end - faults_armed;
    }
    out.interruptions = quick_stops;
    out.cycles = k + 1;
    out.wall_ns = wait::monotonic_ns() - started_ns;
    out
}
