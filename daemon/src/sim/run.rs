//! One closed-loop run in one process: the master's own loop (`Master`, daemon/src/master/cycle.rs:
//! start-up walk, WKC judgement, control, shutdown) over the in-process bus (`plant.rs`: the drives
//! and the exact coupled leg model integrated at the sub-step), in virtual time.
//!
//! It is `launch --clock lockstep` without the processes: the same loop, the same drive logic, the
//! same integrator calls and torque quantisation, so the two agree bit for bit.

use super::divergence::{Divergence, DivergenceCheck};
use super::plant::InProcessBus;
use crate::master::board::{Board, identity};
use crate::master::{Injections, LogSink, MAX_STALLS, Master, RunParams};
use rtmaster_shared::bus::ClockMode;
use rtmaster_shared::config::{Config, ControllerKind, MAX_LEGS};
use rtmaster_shared::metrics::{TrackingAccumulator, TrackingTable};
use rtmaster_shared::model::LegState;
use rtmaster_shared::record::{CycleRecord, EventRecord};
use std::sync::atomic::Ordering::Relaxed;

/// The session nonce of every simulated run (any non-zero value: the run is alone on its bus).
const SIM_MASTER_ID: u64 = 1;

#[derive(Debug, Clone)]
pub struct SimOutcome {
    pub kind: ControllerKind,
    pub table: TrackingTable,
    pub divergence: Option<Divergence>,
    pub cycles_run: u64,
}

/// Run `cfg.cycle_count()` cycles with controller `kind`, handing every cycle's record to `sink`.
pub fn simulate(
    cfg: &Config,
    kind: ControllerKind,
    check: &DivergenceCheck,
    sink: &mut dyn FnMut(&CycleRecord),
) -> SimOutcome {
    simulate_with_delay(cfg, kind, check, 0, sink)
}

/// As [`simulate`], with each new torque reaching the joints `delay_substeps` sub-steps after t_k
/// (the previous torque acts until then): the transport delay of a real bus, without its jitter.
pub fn simulate_with_delay(
    cfg: &Config,
    kind: ControllerKind,
    check: &DivergenceCheck,
    delay_substeps: u32,
    sink: &mut dyn FnMut(&CycleRecord),
) -> SimOutcome {
    let opts = SimOptions {
        delay_substeps,
        gaps: &[],
    };
    simulate_with(cfg, kind, check, &opts, sink)
}

/// A stretch of `periods` cycles from control cycle `at` in which the master does not run while
/// the leg's physics does: what a realtime stall of the master does (the master's stall injection
/// in virtual time; at most `MAX_STALLS` per run). The drives hold the last
/// torque; when the master runs again (at `at + periods`) the sample in hand is the one latched at
/// t_at, and the next one spans the whole gap.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Gap {
    pub at: u64,
    pub periods: u64,
}

/// How a simulated run departs from the ideal bus.
#[derive(Debug, Clone, Copy, Default)]
pub struct SimOptions<'a> {
    /// Each new torque reaches the joints this many sub-steps after t_k.
    pub delay_substeps: u32,
    /// Stretches in which the master does not run (`--inject-gap`).
    pub gaps: &'a [Gap],
}

/// The control cycles' records, numbered from control cycle 0 as `sim` has always logged them,
/// into Table 1 and the caller's hook. Start-up and shutdown cycles stay inside the run.
struct ControlCycles<'a> {
    board: &'a Board,
    period_ns: u64,
    total: u64,
    acc: TrackingAccumulator,
    hook: &'a mut dyn FnMut(&CycleRecord),
}

impl LogSink for ControlCycles<'_> {
    fn push_cycle(&mut self, r: &CycleRecord) -> bool {
        let k0 = match self.board.control_start.load(Relaxed) {
            0 => return true,
            s => s - 1,
        };
        let Some(kc) = r.cycle.checked_sub(k0).filter(|&kc| kc < self.total) else {
            return true;
        };
        let mut rec = *r;
        rec.cycle = kc;
        rec.scheduled_ns = kc * self.period_ns;
        // Virtual time: the host's own timing is no part of the result.
        rec.compute_ns = 0;
        rec.round_trip_ns = 0;
        rec.wake_latency_ns = 0;
        self.acc.push(kc, rec.joints());
        (self.hook)(&rec);
        true
    }

    fn push_event(&mut self, _e: &EventRecord) -> bool {
        true
    }
}

pub fn simulate_with(
    cfg: &Config,
    kind: ControllerKind,
    check: &DivergenceCheck,
    opts: &SimOptions,
    sink: &mut dyn FnMut(&CycleRecord),
) -> SimOutcome {
    let n = cfg.joint_count();
    let legs = cfg.legs.len().min(MAX_LEGS);
    let total = cfg.cycle_count();
    let board = Board::default();
    // No mailbox in process: every joint is the one the configuration describes.
    for j in 0..n {
        board.joints[j].identity.store(identity::OK, Relaxed);
    }
    let mut inject = Injections::default();
    let mut gaps = opts.gaps.to_vec();
    gaps.sort_by_key(|g| g.at);
    for (slot, g) in inject.stalls.iter_mut().zip(gaps.iter().take(MAX_STALLS)) {
        *slot = Some((g.at, g.periods * cfg.cycle.period_ns));
    }
    let params = RunParams {
        cfg: cfg.clone(),
        kind,
        clock: ClockMode::Lockstep,
        master_id: SIM_MASTER_ID,
        start_mono_ns: 0,
        inject,
        probes: false,
    };
    let mut records = ControlCycles {
        board: &board,
        period_ns: cfg.cycle.period_ns,
        total,
        acc: TrackingAccumulator::new(cfg.period_s(), n),
        hook: sink,
    };
    let bus = InProcessBus::new(cfg, opts.delay_substeps);
    let mut m = Master::new(&params, &board, &mut records, bus);
    let mut divergence = None;
    let mut cycles_run = 0;
    loop {
        let more = m.cycle();
        if let Some(kc) = m.control_cycle().filter(|&kc| kc < total) {
            cycles_run = kc + 1;
            if let Some(f) = m.fault() {
                divergence = Some(Divergence::from_fault(cfg, kc, &f));
            } else {
                let mut states = [LegState::default(); MAX_LEGS];
                for (s, leg) in states.iter_mut().zip(m.bus().legs()) {
                    *s = *leg.state();
                }
                let model = &m.bus().integrator().model;
                divergence = check.check(cfg, kc, &states[..legs], &m.record().joints[..n], model);
            }
            if divergence.is_some() {
                cycles_run = kc;
                break;
            }
        }
        if !more {
            break;
        }
    }
    drop(m);
    let names: Vec<&str> = cfg.joint_names().collect();
    SimOutcome {
        kind,
        table: records.acc.finish(&names),
        divergence,
        cycles_run: cycles_run.min(total),
    }
}
