//! Controllers: TDC, paper eq. (9)/(12) with constant M̄, and ST-TDC, eq. (12) with the gain law (18).
//!
//! [`ControllerBank`] runs one [`JointLaw`] per joint of the configuration on encoder counts alone,
//! with the trajectory inside, and applies the drive's saturation and the bus's torque quantisation
//! so that τ(t−L) in eq. (12) is the torque actually applied. Fixed-size state: `step` never allocates.

mod gain_law;
mod law;

pub use gain_law::{AdaptiveGain, GainParams};
pub use law::{Gain, JointLaw, LawOutput};

use crate::config::{Config, ControllerKind, JOINTS_PER_LEG, MAX_JOINTS};
use crate::model::Encoder;
use crate::record::JointCycle;
use crate::trajectory::Quintic;
use crate::units::quantize_torque_nm;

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

pub struct ControllerBank {
    kind: ControllerKind,
    laws: [JointLaw; MAX_JOINTS],
    encoders: [Encoder; MAX_JOINTS],
    torque_limit_nm: [f64; MAX_JOINTS],
    joint_count: usize,
    trajectory: Quintic,
    period_s: f64,
    torque_resolution_nm: f64,
}

impl ControllerBank {
    pub fn new(cfg: &Config, kind: ControllerKind) -> Self {
        let c = &cfg.controller;
        let st = &c.st_tdc;
        let period_s = cfg.period_s();
        let sliding_factor = st.sliding_unit.factor();
        let laws = std::array::from_fn(|j| {
            let role = j % JOINTS_PER_LEG;
            let gain = match kind {
                ControllerKind::Tdc => Gain::Constant(c.tdc.gain_kgm2[role]),
                ControllerKind::StTdc => Gain::Adaptive(AdaptiveGain::new(
                    GainParams {
                        kappa: st.kappa[role],
                        delta: st.delta[role],
                        sigma: st.sigma_kgm2,
                        ceiling: st.gain_ceiling_kgm2,
                        law: st.law,
                        filter_alpha: GainParams::filter_alpha_for(
                            st.adaptation_filter_hz,
                            period_s,
                        ),
                        period_s,
                    },
                    st.initial_gain_kgm2,
                )),
            };
            JointLaw::new(gain, c.lambda_per_s, period_s, sliding_factor)
        });
        let n = cfg.joint_count();
        ControllerBank {
            kind,
            laws,
            encoders: std::array::from_fn(|j| Encoder::for_joint(cfg, j.min(n - 1))),
            torque_limit_nm: std::array::from_fn(|j| {
                cfg.robot.drives[j % JOINTS_PER_LEG].torque_limit_nm
            }),
            joint_count: n,
            trajectory: Quintic::from_config(&cfg.trajectory),
            period_s,
            torque_resolution_nm: cfg.drive.torque_resolution_nm,
        }
    }

    pub fn kind(&self) -> ControllerKind {
        self.kind
    }

    pub fn joint_count(&self) -> usize {
        self.joint_count
    }

    /// Cycle k (t_k = k·L) on the encoder counts latched at t_k (bus order). Writes the saturated,
    /// quantised torques into `torque_nm` and the per-joint diagnostics into `diag`. On a non-finite
    /// output the faulting joint's torque is 0 and the first fault is returned; the others are computed.
    pub fn step(
        &mut self,
        k: u64,
        counts: &[i32],
        torque_nm: &mut [f64],
        diag: &mut [JointCycle],
    ) -> Result<(), ControllerFault> {
        let sp = self.trajectory.sample(k as f64 * self.period_s);
        let mut fault = None;
        for j in 0..self.joint_count {
            let q = self.encoders[j].angle_rad(counts[j]);
            let out = self.laws[j].step(&sp, q);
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
            self.laws[j].set_applied(applied);
            torque_nm[j] = applied;
            let d = &mut diag[j];
            d.q_des_rad = sp.q_rad;
            d.qd_des_rad_s = sp.qd_rad_s;
            d.qdd_des_rad_s2 = sp.qdd_rad_s2;
            d.q_meas_rad = q;
            d.qd_meas_rad_s = out.velocity_rad_s;
            d.qdd_meas_rad_s2 = out.accel_rad_s2;
            d.error_rad = out.error_rad;
            d.error_rate_rad_s = out.error_rate_rad_s;
            d.torque_cmd_nm = applied;
            d.sliding = out.sliding;
            d.gain_kgm2 = out.gain_kgm2;
            d.tde_nm = out.tde_nm;
            d.position_counts = counts[j];
        }
        fault.map_or(Ok(()), Err)
    }

    /// Forget joint j's history (it was not in control) so its next step starts from `counts`.
    pub fn reset_joint(&mut self, j: usize, counts: i32) {
        let q = self.encoders[j].angle_rad(counts);
        self.laws[j].reset(q);
    }

    /// Tell the law what the drive applied last period when it differs from the command
    /// (torque off, quick stop, a lost frame).
    pub fn set_applied(&mut self, j: usize, torque_nm: f64) {
        self.laws[j].set_applied(torque_nm);
    }

    pub fn gain_kgm2(&self, j: usize) -> f64 {
        match &self.laws[j].gain {
            Gain::Constant(m) => *m,
            Gain::Adaptive(g) => g.gain(),
        }
    }
}

#[cfg(test)]
mod tests;
