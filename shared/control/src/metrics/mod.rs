//! Tracking statistics shaped like the paper's Table 1, computed the same way by `rtmaster sim`
//! (from the records it produces) and `rtmaster inspect` (from the logged messages), so the two agree
//! to the printed digit.
//!
//! Time of cycle k is k·L. The transient window is t < 0.5 s, the main window t ≥ 0.5 s to the end.
//! Errors are encoder-measured (e = q_d − counts·Δ), as in the paper. Sums run in f64 in cycle order.

use crate::record::JointCycle;
use crate::units::DEG_PER_RAD;
use serde::Serialize;

/// End of the transient window, s (paper Table 1: "t = 0–0.5 s").
pub const TRANSIENT_END_S: f64 = 0.5;

#[derive(Debug, Clone, Copy, Default)]
struct JointAcc {
    sum_sq_main: f64,
    n_main: u64,
    sum_sq_transient: f64,
    n_transient: u64,
    sum_sq_vel_main: f64,
    gain_at_transient_end: f64,
    gain_end: f64,
    peak_abs_rad: f64,
    peak_cycle: u64,
}

/// Feed it every cycle's joints in order; `finish` gives the table.
#[derive(Debug, Clone)]
pub struct TrackingAccumulator {
    period_s: f64,
    transient_cycles: u64,
    joints: Vec<JointAcc>,
    cycles: u64,
}

/// One joint's row of Table 1 (and a few more columns). Keys are stable: `--json` prints them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointTracking {
    pub joint: String,
    /// RMS of e over t ≥ 0.5 s, 10⁻³ deg.
    pub rms_error_mdeg: f64,
    /// RMS of e over t < 0.5 s, 10⁻³ deg.
    pub rms_error_transient_mdeg: f64,
    /// RMS of ė over t ≥ 0.5 s, deg/s.
    pub rms_velocity_error_deg_s: f64,
    /// M̄ at t = 0.5 s, kg·m².
    pub gain_at_0_5_s_kgm2: f64,
    /// M̄ at the last cycle, kg·m².
    pub gain_end_kgm2: f64,
    /// Largest |e| over the run, 10⁻³ deg, and when.
    pub peak_error_mdeg: f64,
    pub peak_error_time_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrackingTable {
    pub cycles: u64,
    pub duration_s: f64,
    pub joints: Vec<JointTracking>,
}

impl TrackingAccumulator {
    pub fn new(period_s: f64, joint_count: usize) -> Self {
        TrackingAccumulator {
            period_s,
            transient_cycles: (TRANSIENT_END_S / period_s).round() as u64,
            joints: vec![JointAcc::default(); joint_count],
            cycles: 0,
        }
    }

    /// Cycle `k`'s joint data (bus order).
    pub fn push(&mut self, k: u64, joints: &[JointCycle]) {
        for (acc, j) in self.joints.iter_mut().zip(joints) {
            let e2 = j.error_rad * j.error_rad;
            if k < self.transient_cycles {
                acc.sum_sq_transient += e2;
                acc.n_transient += 1;
            } else {
                acc.sum_sq_main += e2;
                acc.n_main += 1;
                acc.sum_sq_vel_main += j.error_rate_rad_s * j.error_rate_rad_s;
            }
            if k == self.transient_cycles {
                acc.gain_at_transient_end = j.gain_kgm2;
            }
            acc.gain_end = j.gain_kgm2;
            if j.error_rad.abs() > acc.peak_abs_rad {
                acc.peak_abs_rad = j.error_rad.abs();
                acc.peak_cycle = k;
            }
        }
        self.cycles = self.cycles.max(k + 1);
    }

    pub fn finish<S: AsRef<str>>(&self, names: &[S]) -> TrackingTable {
        let rms = |sum: f64, n: u64| {
            if n == 0 {
                f64::NAN
            } else {
                (sum / n as f64).sqrt()
            }
        };
        let joints = self
            .joints
            .iter()
            .zip(names)
            .map(|(a, name)| JointTracking {
                joint: name.as_ref().to_string(),
                rms_error_mdeg: rms(a.sum_sq_main, a.n_main) * DEG_PER_RAD * 1e3,
                rms_error_transient_mdeg: rms(a.sum_sq_transient, a.n_transient)
                    * DEG_PER_RAD
                    * 1e3,
                rms_velocity_error_deg_s: rms(a.sum_sq_vel_main, a.n_main) * DEG_PER_RAD,
                gain_at_0_5_s_kgm2: if self.cycles > self.transient_cycles {
                    a.gain_at_transient_end
                } else {
                    f64::NAN
                },
                gain_end_kgm2: a.gain_end,
                peak_error_mdeg: a.peak_abs_rad * DEG_PER_RAD * 1e3,
                peak_error_time_s: a.peak_cycle as f64 * self.period_s,
            })
            .collect();
        TrackingTable {
            cycles: self.cycles,
            duration_s: self.cycles as f64 * self.period_s,
            joints,
        }
    }
}

impl TrackingTable {
    /// The table as text, one row per joint, the paper's layout: main window, (transient) in brackets.
    pub fn render(&self, title: &str) -> String {
        let mut s = String::new();
        s.push_str(&format!(
            "{title}  ({} cycles, {:.3} s)\n",
            self.cycles, self.duration_s
        ));
        // 80 columns (issue 16): joint names are at most 13 characters in the shipped configs.
        s.push_str(&format!(
            "  {:<13} {:>18} {:>8} {:>9} {:>9} {:>16}\n",
            "joint", "RMS e [1e-3 deg]", "RMS ė", "M̄(0.5 s)", "M̄(end)", "peak |e|"
        ));
        s.push_str(&format!(
            "  {:<13} {:>18} {:>8} {:>9} {:>9} {:>16}\n",
            "", "≥0.5 s (0–0.5 s)", "[deg/s]", "[kg m²]", "[kg m²]", "[1e-3 deg] at s"
        ));
        for j in &self.joints {
            s.push_str(&format!(
                "  {:<13} {:>8.3} ({:>7.3}) {:>8.4} {:>9.5} {:>9.5} {:>8.2} @{:>6.3}\n",
                j.joint,
                j.rms_error_mdeg,
                j.rms_error_transient_mdeg,
                j.rms_velocity_error_deg_s,
                j.gain_at_0_5_s_kgm2,
                j.gain_end_kgm2,
                j.peak_error_mdeg,
                j.peak_error_time_s
            ));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_split_at_half_a_second_and_rms_is_exact() {
        let mut acc = TrackingAccumulator::new(1e-3, 1);
        for k in 0..1000u64 {
            let e = if k < 500 {
                2e-3
            } else {
                if k % 2 == 0 { 1e-3 } else { -1e-3 }
            };
            let j = JointCycle {
                error_rad: e,
                error_rate_rad_s: 0.5,
                gain_kgm2: k as f64,
                ..Default::default()
            };
            acc.push(k, &[j]);
        }
        let t = acc.finish(&["hip"]);
        let row = &t.joints[0];
        assert!((row.rms_error_mdeg - 1e-3f64.to_degrees() * 1e3).abs() < 1e-9);
        assert!((row.rms_error_transient_mdeg - 2e-3f64.to_degrees() * 1e3).abs() < 1e-9);
        assert!((row.rms_velocity_error_deg_s - 0.5f64.to_degrees()).abs() < 1e-12);
        assert_eq!(row.gain_at_0_5_s_kgm2, 500.0);
        assert_eq!(row.gain_end_kgm2, 999.0);
        assert_eq!(row.peak_error_time_s, 0.0);
        assert_eq!(t.cycles, 1000);
    }
}
