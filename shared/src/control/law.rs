//! One joint's time-delay control law, paper eq. (12):
//! τ_k = τ_{k−1} + M̄_k (q̈_d,k + 2λ ė_k + λ² e_k − a_{k−1}),
//! with v_k = (q_k − q_{k−1}) / L and a_{k−1} = (q_k − 2q_{k−1} + q_{k−2}) / L², eq. (8), from the
//! encoder alone; s_k = c_u (ė_k + λ e_k), eq. (10). Conventional TDC, eq. (9), keeps M̄ constant;
//! ST-TDC updates it by the gain law (18) before it is used.

use super::gain_law::AdaptiveGain;
use crate::trajectory::Setpoint;

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Gain {
    Constant(f64),
    Adaptive(AdaptiveGain),
}

/// Everything one step computes, for the log.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LawOutput {
    /// τ_k before the drive's saturation and quantisation, N·m.
    pub torque_nm: f64,
    pub velocity_rad_s: f64,
    pub accel_rad_s2: f64,
    pub error_rad: f64,
    pub error_rate_rad_s: f64,
    /// s in the configured unit.
    pub sliding: f64,
    pub gain_kgm2: f64,
    /// ψ̂ = τ_{k−1} − M̄ a_{k−1}, eq. (8).
    pub tde_nm: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLaw {
    pub gain: Gain,
    lambda_per_s: f64,
    period_s: f64,
    sliding_factor: f64,
    q_prev: f64,
    q_prev2: f64,
    torque_applied_nm: f64,
    primed: bool,
}

impl JointLaw {
    pub fn new(gain: Gain, lambda_per_s: f64, period_s: f64, sliding_factor: f64) -> Self {
        JointLaw {
            gain,
            lambda_per_s,
            period_s,
            sliding_factor,
            q_prev: 0.0,
            q_prev2: 0.0,
            torque_applied_nm: 0.0,
            primed: false,
        }
    }

    /// Forget the history: the next step treats `q_rad` as the last two samples and τ_{k−1} = 0.
    pub fn reset(&mut self, q_rad: f64) {
        self.q_prev = q_rad;
        self.q_prev2 = q_rad;
        self.torque_applied_nm = 0.0;
        self.primed = true;
    }

    /// One period with the measured position `q_rad` latched at t_k.
    pub fn step(&mut self, sp: &Setpoint, q_rad: f64) -> LawOutput {
        if !self.primed {
            self.reset(q_rad);
        }
        let l = self.period_s;
        let lambda = self.lambda_per_s;
        let v = (q_rad - self.q_prev) / l;
        let a_prev = (q_rad - 2.0 * self.q_prev + self.q_prev2) / (l * l);
        let e = sp.q_rad - q_rad;
        let e_dot = sp.qd_rad_s - v;
        let s = self.sliding_factor * (e_dot + lambda * e);
        let m = match &mut self.gain {
            Gain::Constant(m) => *m,
            Gain::Adaptive(g) => g.update(s),
        };
        let tde = self.torque_applied_nm - m * a_prev;
        let torque = tde + m * (sp.qdd_rad_s2 + 2.0 * lambda * e_dot + lambda * lambda * e);
        self.q_prev2 = self.q_prev;
        self.q_prev = q_rad;
        // Until told otherwise the command is what gets applied.
        self.torque_applied_nm = torque;
        LawOutput {
            torque_nm: torque,
            velocity_rad_s: v,
            accel_rad_s2: a_prev,
            error_rad: e,
            error_rate_rad_s: e_dot,
            sliding: s,
            gain_kgm2: m,
            tde_nm: tde,
        }
    }

    /// The torque the drive actually applied over the last period (after saturation and quantisation):
    /// the τ(t−L) of eq. (12).
    pub fn set_applied(&mut self, torque_nm: f64) {
        self.torque_applied_nm = torque_nm;
    }
}
