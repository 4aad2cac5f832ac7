//! What a drive applies through a period without a fresh setpoint (a frame missing at its sync
//! instant: the master or the bus stalled).
//!
//! Holding the *last* setpoint is the obvious choice and a poor one for a time-delay law: its torque
//! chatters cycle to cycle by about one encoder count of velocity times M̄/L (docs/design.md,
//! "Holding through a stall"), so the last setpoint may be the top of that chatter, and holding it
//! for several periods is an impulse the leg really feels. The drive holds the mean of its last M
//! setpoints instead (`drive.hold_mean_of_setpoints`, default 8): the chatter averages out, while a
//! smooth command is lagged by (M − 1)/2 periods, a few mN·m on this trajectory. M = 1 is the
//! plain hold of the last setpoint. Both the emulators' replicas (`replica.rs`) and `sim`'s
//! in-process legs (`daemon/src/sim/plant.rs`) hold through this one type. `sim`'s modelled
//! transport delay (`--torque-delay-us`, the paper's delay study) is not a missing setpoint: the
//! previous one keeps acting until the delayed one arrives ([`SetpointHold::last_nm`]), as the
//! delay sweeps (docs/robustness.md) have always modelled it.

use rtmaster_shared::config::{JOINTS_PER_LEG, MAX_HOLD_SETPOINTS};

const N: usize = JOINTS_PER_LEG;
const CAP: usize = MAX_HOLD_SETPOINTS as usize;

/// The leg's most recent setpoints (N·m, 0 for a braked joint), one row per period.
#[derive(Debug, Clone, Copy)]
pub struct SetpointHold {
    recent: [[f64; N]; CAP],
    /// How many of the newest rows the mean takes (M).
    mean_of: usize,
    /// Rows written so far (saturating at CAP) and the next row to write.
    filled: usize,
    next: usize,
}

impl SetpointHold {
    /// `mean_of`: M, clamped to [1, MAX_HOLD_SETPOINTS] (the configuration refuses others).
    pub fn new(mean_of: u32) -> SetpointHold {
        SetpointHold {
            recent: [[0.0; N]; CAP],
            mean_of: (mean_of as usize).clamp(1, CAP),
            filled: 0,
            next: 0,
        }
    }

    /// A new session: nothing applied yet.
    pub fn reset(&mut self) {
        *self = SetpointHold::new(self.mean_of as u32);
    }

    /// The setpoints that act over the period starting now.
    pub fn push(&mut self, torque_nm: &[f64; N]) {
        self.recent[self.next] = *torque_nm;
        self.next = (self.next + 1) % CAP;
        self.filled = (self.filled + 1).min(CAP);
    }

    /// The newest setpoint (0 before any was pushed).
    pub fn last_nm(&self) -> [f64; N] {
        if self.filled == 0 {
            return [0.0; N];
        }
        self.recent[(self.next + CAP - 1) % CAP]
    }

    /// What the drive applies through a period without a fresh setpoint: the mean of the newest
    /// min(M, pushed) setpoints, summed newest first (0 before any was pushed).
    pub fn held_nm(&self) -> [f64; N] {
        let m = self.mean_of.min(self.filled);
        let mut sum = [0.0; N];
        if m == 0 {
            return sum;
        }
        for i in 0..m {
            let row = &self.recent[(self.next + CAP - 1 - i) % CAP];
            for (s, t) in sum.iter_mut().zip(row) {
                *s += t;
            }
        }
        sum.map(|s| s / m as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::SetpointHold;

    #[test]
    fn mean_of_one_is_the_last_setpoint_exactly() {
        let mut h = SetpointHold::new(1);
        for t in [0.1, -0.3, 0.123_456_789] {
            h.push(&[t, 2.0 * t, -t]);
        }
        assert_eq!(h.held_nm(), [0.123_456_789, 0.246_913_578, -0.123_456_789]);
    }

    #[test]
    fn an_alternating_chatter_averages_to_its_centre() {
        // ±0.4 N·m around −0.2 N·m, cycle to cycle (the ST-TDC chatter of docs/design.md).
        let mut h = SetpointHold::new(8);
        for k in 0..40 {
            let c = if k % 2 == 0 { 0.4 } else { -0.4 };
            h.push(&[-0.2 + c, -0.2 - c, 0.0]);
        }
        for (got, want) in h.held_nm().iter().zip([-0.2, -0.2, 0.0]) {
            assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        }
    }

    #[test]
    fn a_ramp_is_held_at_its_value_half_the_window_back() {
        // Setpoints 1, 2, …, 20: the mean of the last 8 is 16.5, (M − 1)/2 = 3.5 periods back.
        let mut h = SetpointHold::new(8);
        for k in 1..=20 {
            h.push(&[k as f64; 3]);
        }
        assert_eq!(h.held_nm(), [16.5; 3]);
    }

    #[test]
    fn before_the_window_fills_the_mean_takes_what_there_is_and_reset_forgets() {
        let mut h = SetpointHold::new(8);
        assert_eq!(h.held_nm(), [0.0; 3]);
        h.push(&[1.0; 3]);
        h.push(&[3.0; 3]);
        assert_eq!(h.held_nm(), [2.0; 3]);
        assert_eq!(h.last_nm(), [3.0; 3]);
        h.reset();
        assert_eq!(h.held_nm(), [0.0; 3]);
        assert_eq!(h.last_nm(), [0.0; 3]);
        h.push(&[5.0; 3]);
        assert_eq!(h.held_nm(), [5.0; 3]);
    }
}
