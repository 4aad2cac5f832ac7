//! One joint's time-delay control law, paper eq. (12):
//! τ_k = τ_{k−1} + M̄_k (q̈_d,k + 2λ ė_k + λ² e_k − a_{k−1}),
//! with v_k = (q_k − q_{k−1}) / L and a_{k−1} = (q_k − 2q_{k−1} + q_{k−2}) / L², eq. (8), from the
//! encoder alone; s_k = c_u (ė_k + λ e_k), eq. (10). Conventional TDC, eq. (9), keeps M̄ constant;
//! ST-TDC updates it by the gain law (18) before it is used.
//!
//! A real loop does not always sample every L: a master that wakes after a deadline has passed skips
//! it, and a reply that did not arrive leaves a stale count. Dividing such differences by L turns one
//! late cycle into a velocity error of a whole q̇ and an acceleration spike of q̇/L — a torque kick of
//! M̄·q̇/L that ST-TDC then reads as TDE error and answers by raising its gain. So each step knows how
//! many periods passed since the last fresh sample (`gap`), the differences use the real spacing, and
//! a stale sample is not used at all (the torque is held, as a drive holds it when a frame is lost).
//! With gap = 1 throughout, the arithmetic is exactly eq. (8)/(12) above.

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
    /// Periods between q_prev2 and q_prev.
    gap_prev: u32,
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
            gap_prev: 1,
            torque_applied_nm: 0.0,
            primed: false,
        }
    }

    pub fn lambda_per_s(&self) -> f64 {
        self.lambda_per_s
    }
    /// λ from the next step on (`rtmaster gains --set`; the caller checked the value).
    pub fn set_lambda_per_s(&mut self, lambda_per_s: f64) {
        self.lambda_per_s = lambda_per_s;
    }

    /// Forget the history: the next step treats `q_rad` as the last two samples and τ_{k−1} = 0.
    pub fn reset(&mut self, q_rad: f64) {
        self.q_prev = q_rad;
        self.q_prev2 = q_rad;
        self.gap_prev = 1;
        self.torque_applied_nm = 0.0;
        self.primed = true;
    }

    /// One period with the measured position `q_rad` latched at t_k.
    pub fn step(&mut self, sp: &Setpoint, q_rad: f64) -> LawOutput {
        self.step_after(sp, q_rad, 1)
    }

    /// A step whose sample comes `gap` ≥ 1 periods after the previous fresh one.
    pub fn step_after(&mut self, sp: &Setpoint, q_rad: f64, gap: u32) -> LawOutput {
        self.step_timed(sp, sp.qdd_rad_s2, q_rad, gap)
    }

    /// The general step. `sp` is the desired state at the instant `q_rad` was latched (the error
    /// and its rate compare like with like); `qdd_ff_rad_s2` is the desired acceleration over the
    /// interval in which the torque will act. They are the same instant unless the master woke
    /// late: after a stall the sample in hand was latched before it, while the torque acts from now
    /// on. τ(t−L) stays the last torque applied (crediting the acceleration measured across a gap to
    /// the mean torque over the gap instead was tried and measured worse: docs/design.md).
    pub fn step_timed(
        &mut self,
        sp: &Setpoint,
        qdd_ff_rad_s2: f64,
        q_rad: f64,
        gap: u32,
    ) -> LawOutput {
        if !self.primed {
            self.reset(q_rad);
        }
        let gap = gap.max(1);
        let l = self.period_s;
        let lambda = self.lambda_per_s;
        let (v, a_prev) = if gap == 1 && self.gap_prev == 1 {
            (
                (q_rad - self.q_prev) / l,
                (q_rad - 2.0 * self.q_prev + self.q_prev2) / (l * l),
            )
        } else {
            // Divided differences on the real, non-uniform spacing.
            let dt = gap as f64 * l;
            let dt_prev = self.gap_prev as f64 * l;
            let v = (q_rad - self.q_prev) / dt;
            let v_prev = (self.q_prev - self.q_prev2) / dt_prev;
            (v, (v - v_prev) / (0.5 * (dt + dt_prev)))
        };
        let e = sp.q_rad - q_rad;
        let e_dot = sp.qd_rad_s - v;
        let s = self.sliding_factor * (e_dot + lambda * e);
        let m = match &mut self.gain {
            Gain::Constant(m) => *m,
            Gain::Adaptive(g) => g.update_after(s, gap),
        };
        let tde = self.torque_applied_nm - m * a_prev;
        let torque = tde + m * (qdd_ff_rad_s2 + 2.0 * lambda * e_dot + lambda * lambda * e);
        self.q_prev2 = self.q_prev;
        self.q_prev = q_rad;
        self.gap_prev = gap;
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

    /// A cycle without a fresh sample: no new information, so the torque is held and neither the
    /// differentiator nor the gain moves. Returns the held torque.
    pub fn hold(&self) -> f64 {
        self.torque_applied_nm
    }

    /// The torque the drive actually applied over the last period (after saturation and quantisation):
    /// the τ(t−L) of eq. (12).
    pub fn set_applied(&mut self, torque_nm: f64) {
        self.torque_applied_nm = torque_nm;
    }
}
