//! Divergence: a run that has left the regime in which its numbers mean anything is reported as
//! such (time, joint, reason), never as a table of numbers.

use rtmaster_shared::config::{Config, JOINTS_PER_LEG};
use rtmaster_shared::control::ControllerFault;
use rtmaster_shared::model::{LegModel, LegState};
use rtmaster_shared::record::JointCycle;
use rtmaster_shared::units::rad_to_deg;
use serde::Serialize;

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Divergence {
    pub time_s: f64,
    pub cycle: u64,
    pub joint: String,
    /// `non-finite-state`, `non-finite-output`, `gain-past-stability-bound` or `error-past-bound`.
    pub reason: &'static str,
    pub value: f64,
    pub bound: f64,
}

impl std::fmt::Display for Divergence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "DIVERGED at t = {:.3} s (cycle {}), joint {}: {} (value {:.6e}, bound {:.6e})",
            self.time_s, self.cycle, self.joint, self.reason, self.value, self.bound
        )
    }
}

/// What counts as divergence.
#[derive(Debug, Clone, Copy)]
pub struct DivergenceCheck {
    /// |e| beyond this is divergence, rad.
    pub error_bound_rad: f64,
    /// Declare divergence when M̄ exceeds this multiple of the joint's effective inertia
    /// 1/(M⁻¹)_ii (2 is the single-joint TDE stability limit, docs/control-notes.md).
    pub gain_bound_factor: f64,
}

impl Default for DivergenceCheck {
    fn default() -> Self {
        DivergenceCheck {
            error_bound_rad: 10f64.to_radians(),
            gain_bound_factor: 2.0,
        }
    }
}

fn joint_name(cfg: &Config, j: usize) -> String {
    cfg.joint_names().nth(j).unwrap_or("?").to_string()
}

impl Divergence {
    pub fn from_fault(cfg: &Config, k: u64, f: &ControllerFault) -> Divergence {
        Divergence {
            time_s: k as f64 * cfg.period_s(),
            cycle: k,
            joint: joint_name(cfg, f.joint),
            reason: "non-finite-output",
            value: f.value,
            bound: f64::INFINITY,
        }
    }
}

impl DivergenceCheck {
    pub fn check(
        &self,
        cfg: &Config,
        k: u64,
        legs: &[LegState],
        joints: &[JointCycle],
        model: &LegModel,
    ) -> Option<Divergence> {
        let t = k as f64 * cfg.period_s();
        let make = |j: usize, reason, value, bound| Divergence {
            time_s: t,
            cycle: k,
            joint: joint_name(cfg, j),
            reason,
            value,
            bound,
        };
        for (li, leg) in legs.iter().enumerate() {
            for (i, p) in leg.joints.iter().enumerate() {
                if !p.q_rad.is_finite() || !p.qd_rad_s.is_finite() {
                    return Some(make(
                        li * JOINTS_PER_LEG + i,
                        "non-finite-state",
                        p.q_rad,
                        f64::INFINITY,
                    ));
                }
            }
        }
        for (j, d) in joints.iter().enumerate() {
            if d.error_rad.abs() > self.error_bound_rad {
                return Some(make(
                    j,
                    "error-past-bound",
                    rad_to_deg(d.error_rad),
                    rad_to_deg(self.error_bound_rad),
                ));
            }
            // Only a gain comparable with the inertia can cross the bound: skip the 3×3 inverse otherwise.
            if d.gain_kgm2 > 0.01 {
                let leg = &legs[j / JOINTS_PER_LEG];
                let bound = self.gain_bound_factor
                    * model.effective_inertia_kgm2(&leg.q(), j % JOINTS_PER_LEG);
                if d.gain_kgm2 > bound {
                    return Some(make(j, "gain-past-stability-bound", d.gain_kgm2, bound));
                }
            }
        }
        None
    }
}
