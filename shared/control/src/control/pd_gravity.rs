//! PD control with gravity compensation from the nominal model, the conventional baseline the
//! time-delay laws are compared with (Takegaki & Arimoto 1981; docs/design.md, eq. (G1)):
//!
//! τ_k = K_p e_k + K_d ė_k + ĝ(q_k),    e_k = q_d − q_k,  ė_k = q̇_d − v_k,  v_k = (q_k − q_{k−1}) / (gap·L)
//!
//! with ĝ the gravity torque of the configured leg model (shared/control/src/model/dynamics.rs,
//! `LegDynamics::gravity`) at the measured angles of the joint's leg. No feed-forward of q̈_d and no
//! estimate of friction: what a PD loop without time-delay estimation leaves as tracking error is
//! what the comparison shows.

use super::LawOutput;
use super::controller::{Controller, JointInput};
use crate::config::{Config, JOINTS_PER_LEG, MAX_JOINTS};
use crate::model::LegDynamics;
use nalgebra::Vector3;

pub struct PdGravity {
    kp_nm_per_rad: [f64; MAX_JOINTS],
    kd_nms_per_rad: [f64; MAX_JOINTS],
    dynamics: LegDynamics,
    period_s: f64,
    lambda_per_s: f64,
    sliding_factor: f64,
    /// Each joint's newest measured angle (the leg-mates' gravity uses it when a sample is stale).
    q_prev: [f64; MAX_JOINTS],
    v_prev: [f64; MAX_JOINTS],
    primed: [bool; MAX_JOINTS],
    applied_nm: [f64; MAX_JOINTS],
}

impl PdGravity {
    pub fn new(cfg: &Config) -> PdGravity {
        let pd = &cfg.controller.pd_gravity;
        PdGravity {
            kp_nm_per_rad: std::array::from_fn(|j| pd.kp_nm_per_rad[j % JOINTS_PER_LEG]),
            kd_nms_per_rad: std::array::from_fn(|j| pd.kd_nms_per_rad[j % JOINTS_PER_LEG]),
            dynamics: LegDynamics::from_config(cfg),
            period_s: cfg.period_s(),
            lambda_per_s: cfg.controller.lambda_per_s,
            sliding_factor: cfg.controller.st_tdc.sliding_unit.factor(),
            q_prev: [0.0; MAX_JOINTS],
            v_prev: [0.0; MAX_JOINTS],
            primed: [false; MAX_JOINTS],
            applied_nm: [0.0; MAX_JOINTS],
        }
    }
}

impl Controller for PdGravity {
    fn update(&mut self, inputs: &[Option<JointInput>], out: &mut [LawOutput]) {
        for (leg, leg_inputs) in inputs.chunks(JOINTS_PER_LEG).enumerate() {
            let base = leg * JOINTS_PER_LEG;
            // The leg's angles: fresh where sampled, else the newest known.
            let q: [f64; JOINTS_PER_LEG] = std::array::from_fn(|s| {
                leg_inputs
                    .get(s)
                    .and_then(|i| i.map(|i| i.q_rad))
                    .unwrap_or(self.q_prev[base + s])
            });
            let g = self.dynamics.gravity(&Vector3::from(q));
            for (s, input) in leg_inputs.iter().enumerate() {
                let Some(i) = input else { continue };
                let j = base + s;
                if !self.primed[j] {
                    self.reset(j, i.q_rad);
                }
                let dt = f64::from(i.gap.max(1)) * self.period_s;
                let v = (i.q_rad - self.q_prev[j]) / dt;
                let e = i.setpoint.q_rad - i.q_rad;
                let e_dot = i.setpoint.qd_rad_s - v;
                let torque = self.kp_nm_per_rad[j] * e + self.kd_nms_per_rad[j] * e_dot + g[s];
                out[j] = LawOutput {
                    torque_nm: torque,
                    velocity_rad_s: v,
                    accel_rad_s2: (v - self.v_prev[j]) / dt,
                    error_rad: e,
                    error_rate_rad_s: e_dot,
                    sliding: self.sliding_factor * (e_dot + self.lambda_per_s * e),
                    gain_kgm2: 0.0,
                    tde_nm: 0.0,
                };
                self.q_prev[j] = i.q_rad;
                self.v_prev[j] = v;
                self.applied_nm[j] = torque;
            }
        }
    }

    fn held_nm(&self, j: usize) -> f64 {
        self.applied_nm[j]
    }

    fn set_applied(&mut self, j: usize, torque_nm: f64) {
        self.applied_nm[j] = torque_nm;
    }

    fn reset(&mut self, j: usize, q_rad: f64) {
        self.q_prev[j] = q_rad;
        self.v_prev[j] = 0.0;
        self.applied_nm[j] = 0.0;
        self.primed[j] = true;
    }

    fn gain_kgm2(&self, _j: usize) -> f64 {
        0.0
    }
}
