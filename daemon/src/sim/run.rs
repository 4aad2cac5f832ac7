//! One closed-loop run in one process: the controller at the cycle rate on encoder counts only, torque
//! held over each period, the exact coupled leg model integrated at the sub-step.
//!
//! The arithmetic is the one the joint emulators do in lockstep (same integrator calls, same torque
//! quantisation), so `launch --clock lockstep` reproduces it bit for bit.

use super::divergence::{Divergence, DivergenceCheck};
use rtmaster_shared::config::{Config, ControllerKind, JOINTS_PER_LEG, MAX_JOINTS};
use rtmaster_shared::control::{ControllerBank, Sample};
use rtmaster_shared::metrics::{TrackingAccumulator, TrackingTable};
use rtmaster_shared::model::{Encoder, LegIntegrator, LegState};
use rtmaster_shared::record::{CycleRecord, WkcVerdict};

/// AL state code of OP and the CiA 402 statusword of "operation enabled": what every joint of an
/// undisturbed simulation reports.
const AL_STATE_OP: u8 = 8;
const STATUSWORD_OPERATION_ENABLED: u16 = 0x0027;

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
/// the leg's physics does: what a realtime stall of the master does. The drives hold the last
/// torque; when the master runs again (at `at + periods`) the sample in hand is the one latched at
/// t_at, and the next one spans the whole gap.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Gap {
    pub at: u64,
    pub periods: u64,
}

impl Gap {
    fn covers(&self, k: u64) -> bool {
        k >= self.at && k - self.at < self.periods
    }
}

/// How a simulated run departs from the ideal bus.
#[derive(Debug, Clone, Copy, Default)]
pub struct SimOptions<'a> {
    /// Each new torque reaches the joints this many sub-steps after t_k.
    pub delay_substeps: u32,
    /// Stretches in which the master does not run (`--inject-gap`).
    pub gaps: &'a [Gap],
}

pub fn simulate_with(
    cfg: &Config,
    kind: ControllerKind,
    check: &DivergenceCheck,
    opts: &SimOptions,
    sink: &mut dyn FnMut(&CycleRecord),
) -> SimOutcome {
    let n = cfg.joint_count();
    let legs = cfg.legs.len();
    let integrator = LegIntegrator::from_config(cfg);
    let substeps = integrator.substeps_per_period();
    let encoders: Vec<Encoder> = (0..n).map(|j| Encoder::for_joint(cfg, j)).collect();
    let mut states = vec![LegState::at_rest([0.0; JOINTS_PER_LEG]); legs];
    let mut bank = ControllerBank::new(cfg, kind);
    let mut acc = TrackingAccumulator::new(cfg.period_s(), n);
    let mut record = CycleRecord {
        wkc_answered: n as u16,
        wkc_expected: n as u16,
        wkc_verdict: WkcVerdict::Complete as u8,
        controller: kind as u8,
        joint_count: n as u8,
        ..CycleRecord::default()
    };
    let mut samples = [None::<Sample>; MAX_JOINTS];
    let mut torque = [0.0f64; MAX_JOINTS];
    let mut previous = [0.0f64; MAX_JOINTS];
    let delay = opts.delay_substeps.min(substeps);
    let mut divergence = None;
    let total = cfg.cycle_count();
    let mut ran_last_cycle = true;
    let mut skipped = 0u64;
    let mut k = 0;
    while k < total {
        if ran_last_cycle {
            // The reply to frame k−1 latched the encoders at t_k.
            for (j, enc) in encoders.iter().enumerate() {
                let q = states[j / JOINTS_PER_LEG].joints[j % JOINTS_PER_LEG].q_rad;
                samples[j] = Some(Sample {
                    counts: enc.counts(q),
                    latch_k: k,
                });
            }
        }
        if opts.gaps.iter().any(|g| g.covers(k)) {
            // The master sleeps through t_k: no frame, the drives hold their torque.
            for (leg, state) in states.iter_mut().enumerate() {
                let t: [f64; JOINTS_PER_LEG] =
                    std::array::from_fn(|i| torque[leg * JOINTS_PER_LEG + i]);
                integrator.step(state, &t, substeps);
            }
            previous = torque;
            ran_last_cycle = false;
            skipped += 1;
            k += 1;
            continue;
        }
        ran_last_cycle = true;
        let fault = bank.step_latched(k, &samples[..n], &mut torque[..n], &mut record.joints[..n]);
        record.cycle = k;
        record.scheduled_ns = k * cfg.cycle.period_ns;
        record.missed_deadlines_total = skipped;
        for j in &mut record.joints[..n] {
            j.torque_actual_nm = j.torque_cmd_nm;
            j.al_state = AL_STATE_OP;
            j.statusword = STATUSWORD_OPERATION_ENABLED;
            j.reply_ok = 1;
        }
        acc.push(k, &record.joints[..n]);
        sink(&record);
        if let Err(f) = fault {
            divergence = Some(Divergence::from_fault(cfg, k, &f));
            break;
        }
        if let Some(d) = check.check(cfg, k, &states, &record.joints[..n], &integrator.model) {
            divergence = Some(d);
            break;
        }
        for (leg, state) in states.iter_mut().enumerate() {
            let t: [f64; JOINTS_PER_LEG] =
                std::array::from_fn(|i| torque[leg * JOINTS_PER_LEG + i]);
            if delay > 0 {
                let old: [f64; JOINTS_PER_LEG] =
                    std::array::from_fn(|i| previous[leg * JOINTS_PER_LEG + i]);
                integrator.step(state, &old, delay);
            }
            integrator.step(state, &t, substeps - delay);
        }
        previous = torque;
        k += 1;
    }
    let names: Vec<&str> = cfg.joint_names().collect();
    SimOutcome {
        kind,
        table: acc.finish(&names),
        divergence,
        cycles_run: k.min(total),
    }
}
