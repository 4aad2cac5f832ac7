//! Controllers behind one seam ([`Controller`], controller.rs): TDC, paper eq. (9)/(12) with
//! constant M̄; ST-TDC, eq. (12) with the gain law (18); PD with gravity compensation, eq. (G1) of
//! docs/design.md.
//!
//! [`ControllerBank`] is what every controller shares: the trajectory and each joint's re-entry
//! blend (the setpoints), encoder counts to angles, the drive's saturation and the bus's torque
//! quantisation (so that τ(t−L) in eq. (12) is the torque actually applied), the fault judgement,
//! and the log record's control fields, filled here only. Fixed-size state: `step` never allocates.

mod controller;
mod gain_law;
mod law;
mod pd_gravity;
mod time_delay;

pub use controller::{Controller, JointInput};
pub use gain_law::{AdaptiveGain, GainParams};
pub use law::{Gain, JointLaw, LawOutput};
pub use pd_gravity::PdGravity;
pub use time_delay::TimeDelay;

use crate::config::{Config, ControllerKind, JOINTS_PER_LEG, MAX_JOINTS};
use crate::model::Encoder;
use crate::record::JointCycle;
use crate::trajectory::{Quintic, ReentryBlend};
use crate::units::quantize_torque_nm;

/// The controller of `kind` for the configuration: the one place a kind becomes a law (allocated
/// once, before the first cycle).
pub fn build(cfg: &Config, kind: ControllerKind) -> Box<dyn Controller> {
    match kind {
        ControllerKind::Tdc | ControllerKind::StTdc => Box::new(TimeDelay::for_kind(cfg, kind)),
        ControllerKind::PdGravity => Box::new(PdGravity::new(cfg)),
    }
}

/// A controller output that must not reach a drive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerFault {
    pub joint: usize,
    pub value: f64,
    pub what: &'static str,
}

impl std::fmt::Display for ControllerFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "joint {}: {} = {}", self.joint, self.what, self.value)
    }
}

/// One joint's newest sample as the bus delivered it: encoder counts, and the control cycle at whose
/// instant they were latched (the TxPDO's latch: the reply to frame c is latched at t_{c+1}).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Sample {
    pub counts: i32,
    pub latch_k: u64,
}

pub struct ControllerBank {
    kind: ControllerKind,
    ctl: Box<dyn Controller>,
    /// Latch cycle of each joint's last sample used (None: none since start or re-entry).
    last_latch_k: [Option<u64>; MAX_JOINTS],
    /// Each joint's way back onto the trajectory after it was out of control (None: on it).
    reentry: [Option<ReentryBlend>; MAX_JOINTS],
    reentry_s: f64,
    /// Torque acted on joint j last cycle (the master's switch; see [`ControllerBank::step_gated`]).
    in_control: [bool; MAX_JOINTS],
    encoders: [Encoder; MAX_JOINTS],
    torque_limit_nm: [f64; MAX_JOINTS],
    joint_count: usize,
    trajectory: Quintic,
    period_s: f64,
    torque_resolution_nm: f64,
    inputs: [Option<JointInput>; MAX_JOINTS],
    outputs: [LawOutput; MAX_JOINTS],
}

impl ControllerBank {
    pub fn new(cfg: &Config, kind: ControllerKind) -> Self {
        let n = cfg.joint_count();
        ControllerBank {
            kind,
            ctl: build(cfg, kind),
            last_latch_k: [None; MAX_JOINTS],
            reentry: [None; MAX_JOINTS],
            reentry_s: cfg.controller.reentry_s,
            in_control: [false; MAX_JOINTS],
            encoders: std::array::from_fn(|j| Encoder::for_joint(cfg, j.min(n - 1))),
            torque_limit_nm: std::array::from_fn(|j| {
                cfg.robot.drives[j % JOINTS_PER_LEG].torque_limit_nm
            }),
            joint_count: n,
            trajectory: Quintic::from_config(&cfg.trajectory),
            period_s: cfg.period_s(),
            torque_resolution_nm: cfg.drive.torque_resolution_nm,
            inputs: [None; MAX_JOINTS],
            outputs: [LawOutput::default(); MAX_JOINTS],
        }
    }

    pub fn kind(&self) -> ControllerKind {
        self.kind
    }

    pub fn joint_count(&self) -> usize {
        self.joint_count
    }

    /// Cycle k (t_k = k·L) on the encoder counts latched at t_k (bus order): every sample is fresh
    /// and on time, as in `sim` and lockstep. Writes the saturated, quantised torques into
    /// `torque_nm` and the per-joint diagnostics into `diag`. On a non-finite output the faulting
    /// joint's torque is 0 and the first fault is returned; the others are computed.
    pub fn step(
        &mut self,
        k: u64,
        counts: &[i32],
        torque_nm: &mut [f64],
        diag: &mut [JointCycle],
    ) -> Result<(), ControllerFault> {
        let mut samples = [None; MAX_JOINTS];
        for (s, &c) in samples.iter_mut().zip(counts) {
            *s = Some(Sample {
                counts: c,
                latch_k: k,
            });
        }
        self.step_latched(k, &samples[..counts.len()], torque_nm, diag)
    }

    /// The torque that acts from t_{k_apply} on, from each joint's newest sample as the bus
    /// delivered it (docs/design.md, "Samples timed by their latch").
    ///
    /// A sample is used once: its spacing from the joint's previous one comes from their latch
    /// instants (not from the master's cycle index, which jumps over a stall while the sample in
    /// hand was latched before it), its error is taken against the desired state at its latch
    /// instant, and the feed-forward acceleration is the one for the interval the torque acts in.
    /// A joint without a sample newer than the last one used (`None`, or an old latch) holds its
    /// torque and its law does not advance, as its drive holds the torque when a frame is lost.
    pub fn step_latched(
        &mut self,
        k_apply: u64,
        samples: &[Option<Sample>],
        torque_nm: &mut [f64],
        diag: &mut [JointCycle],
    ) -> Result<(), ControllerFault> {
        let t_apply_s = k_apply as f64 * self.period_s;
        let nominal_apply = self.trajectory.sample(t_apply_s);
        for j in 0..self.joint_count {
            let d = &mut diag[j];
            let fresh = samples[j].filter(|s| self.last_latch_k[j].is_none_or(|l| s.latch_k > l));
            let Some(sample) = fresh else {
                self.inputs[j] = None;
                continue;
            };
            let t_latch_s = sample.latch_k as f64 * self.period_s;
            let nominal_latch = if sample.latch_k == k_apply {
                nominal_apply
            } else {
                self.trajectory.sample(t_latch_s)
            };
            let (sp, ff) = match &self.reentry[j] {
                Some(b) => (
                    b.apply(t_latch_s, nominal_latch),
                    b.apply(t_apply_s, nominal_apply).qdd_rad_s2,
                ),
                None => (nominal_latch, nominal_apply.qdd_rad_s2),
            };
            if self.reentry[j].is_some_and(|b| b.finished(t_latch_s)) {
                self.reentry[j] = None;
            }
            let q = self.encoders[j].angle_rad(sample.counts);
            d.q_des_rad = sp.q_rad;
            d.qd_des_rad_s = sp.qd_rad_s;
            d.qdd_des_rad_s2 = ff;
            d.q_meas_rad = q;
            d.error_rad = sp.q_rad - q;
            d.position_counts = sample.counts;
            let gap = self.last_latch_k[j].map_or(1, |last| {
                (sample.latch_k - last).clamp(1, u64::from(u32::MAX)) as u32
            });
            self.last_latch_k[j] = Some(sample.latch_k);
            self.inputs[j] = Some(JointInput {
                setpoint: sp,
                qdd_ff_rad_s2: ff,
                q_rad: q,
                gap,
            });
        }
        let n = self.joint_count;
        self.ctl.update(&self.inputs[..n], &mut self.outputs[..n]);
        let mut fault = None;
        for j in 0..n {
            let d = &mut diag[j];
            if self.inputs[j].is_none() {
                let held = self.ctl.held_nm(j);
                torque_nm[j] = held;
                d.torque_cmd_nm = held;
                continue;
            }
            let out = self.outputs[j];
            let limit = self.torque_limit_nm[j];
            let applied = if out.torque_nm.is_finite() && out.gain_kgm2.is_finite() {
                quantize_torque_nm(
                    out.torque_nm.clamp(-limit, limit),
                    self.torque_resolution_nm,
                )
            } else {
                if fault.is_none() {
                    let (what, value) = if out.gain_kgm2.is_finite() {
                        ("torque_nm", out.torque_nm)
                    } else {
                        ("gain_kgm2", out.gain_kgm2)
                    };
                    fault = Some(ControllerFault {
                        joint: j,
                        value,
                        what,
                    });
                }
                0.0
            };
            self.ctl.set_applied(j, applied);
            torque_nm[j] = applied;
            d.qd_meas_rad_s = out.velocity_rad_s;
            d.qdd_meas_rad_s2 = out.accel_rad_s2;
            d.error_rad = out.error_rad;
            d.error_rate_rad_s = out.error_rate_rad_s;
            d.torque_cmd_nm = applied;
            d.sliding = out.sliding;
            d.gain_kgm2 = out.gain_kgm2;
            d.tde_nm = out.tde_nm;
        }
        fault.map_or(Ok(()), Err)
    }

    /// The master's cycle: as [`ControllerBank::step_latched`], with each joint's switch `on[j]`
    /// (its drive is enabled and asked for torque). A joint switched on again after it was off
    /// re-enters the trajectory from its sample ([`ControllerBank::reenter`]; not at control cycle
    /// 0, where every joint starts on it); a joint that is off gets 0 N·m, and its law is told so.
    // Joint state lives in parallel fixed-size arrays indexed by bus order.
    #[allow(clippy::needless_range_loop)]
    pub fn step_gated(
        &mut self,
        k_apply: u64,
        samples: &[Option<Sample>],
        on: &[bool],
        torque_nm: &mut [f64],
        diag: &mut [JointCycle],
    ) -> Result<(), ControllerFault> {
        for j in 0..self.joint_count {
            if on[j]
                && !self.in_control[j]
                && k_apply > 0
                && let Some(sample) = samples[j]
            {
                self.reenter(j, sample);
            }
        }
        let result = self.step_latched(k_apply, samples, torque_nm, diag);
        for j in 0..self.joint_count {
            if !on[j] {
                self.switch_off(j, torque_nm);
            }
            self.in_control[j] = on[j];
        }
        result
    }

    /// Joint j's drive applies nothing from now on (torque off, a fault): its command is 0 and its
    /// law knows that τ(t−L) = 0.
    pub fn switch_off(&mut self, j: usize, torque_nm: &mut [f64]) {
        torque_nm[j] = 0.0;
        self.ctl.set_applied(j, 0.0);
        self.in_control[j] = false;
    }

    /// No control this cycle (start-up, shutdown): every joint is out of control.
    pub fn idle(&mut self) {
        self.in_control = [false; MAX_JOINTS];
    }

    /// Joint j comes back into control at cycle `k` (after a quick stop, a drive fault, a loss)
    /// from `sample`, where its brake held it: its history is forgotten (τ_{k−1} = 0: the drive
    /// applied nothing) and its reference re-enters the trajectory through a
    /// [`ReentryBlend`] from where the joint is, instead of jumping onto a trajectory that moved on.
    pub fn reenter(&mut self, j: usize, sample: Sample) {
        let q = self.encoders[j].angle_rad(sample.counts);
        self.ctl.reset(j, q);
        self.last_latch_k[j] = None;
        self.reentry[j] = (self.reentry_s > 0.0).then(|| {
            let t_s = sample.latch_k as f64 * self.period_s;
            ReentryBlend::new(t_s, self.reentry_s, q, &self.trajectory.sample(t_s))
        });
    }

    /// Tell the law what the drive applied last period when it differs from the command
    /// (torque off, quick stop, a lost frame).
    pub fn set_applied(&mut self, j: usize, torque_nm: f64) {
        self.ctl.set_applied(j, torque_nm);
    }

    /// Joint j's time-delay law, for `rtmaster gains` (read) and its runtime changes (between
    /// two steps); None for a controller without one.
    pub fn law(&self, j: usize) -> Option<&JointLaw> {
        self.ctl.law(j)
    }
    pub fn law_mut(&mut self, j: usize) -> Option<&mut JointLaw> {
        self.ctl.law_mut(j)
    }

    pub fn gain_kgm2(&self, j: usize) -> f64 {
        self.ctl.gain_kgm2(j)
    }
}

#[cfg(test)]
mod tests;
