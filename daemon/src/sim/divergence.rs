//! Divergence: a run that has left the regime in which its numbers mean anything is reported as
//! such (time, joint, reason), never as a table of numbers.

use rtmaster_shared::config::{Config, JOINTS_PER_LEG, MAX_LEGS};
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
        // M(q)⁻¹ of each leg, computed at most once per check (None: not needed yet).
        let mut inverses = [None; MAX_LEGS];
        for (j, d) in joints.iter().enumerate() {
            if d.error_rad.abs() > self.error_bound_rad {
                return Some(make(
                    j,
                    "error-past-bound",
                    rad_to_deg(d.error_rad),
                    rad_to_deg(self.error_bound_rad),
                ));
            }
            let i = j % JOINTS_PER_LEG;
            // Only a gain comparable with the inertia can cross the bound: skip the 3×3 inverse
            // below 0.01 kg·m² and below the bound's floor (`gain_cannot_cross`).
            if d.gain_kgm2 > 0.01 && !self.gain_cannot_cross(d.gain_kgm2, model, i) {
                let leg = j / JOINTS_PER_LEG;
                let inv =
                    inverses[leg].get_or_insert_with(|| model.mass_matrix_inverse(&legs[leg].q()));
                let bound = self.gain_bound_factor * LegModel::effective_inertia_of(inv, i);
                if d.gain_kgm2 > bound {
                    return Some(make(j, "gain-past-stability-bound", d.gain_kgm2, bound));
                }
            }
        }
        None
    }

    /// True when `gain_kgm2` is provably below the bound for joint `i` of a leg at any q, so the
    /// inverse need not be computed: M(q) = Tᵀ M_φ T + N²J_m (shared/control/src/model/dynamics.rs) with
    /// M_φ positive semi-definite (½ φ̇ᵀ M_φ φ̇ is the links' kinetic energy), hence M ⪰ diag(N²J_m),
    /// M⁻¹ ⪯ diag(N²J_m)⁻¹, (M⁻¹)_ii ≤ 1/(N²J_m)_i and J_eff,i = 1/(M⁻¹)_ii ≥ (N²J_m)_i. The margin
    /// of 10⁻⁹ covers the inverse's rounding (M is well conditioned: its smallest eigenvalue is at
    /// least the smallest rotor inertia). A gain above the floor is checked as before.
    fn gain_cannot_cross(&self, gain_kgm2: f64, model: &LegModel, i: usize) -> bool {
        let floor = self.gain_bound_factor * model.dynamics.rotor_kgm2()[i] * (1.0 - 1e-9);
        gain_kgm2 <= floor
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rtmaster_shared::config::ScenarioName;
    use rtmaster_shared::model::JointPhys;

    /// The floor `gain_cannot_cross` relies on, at angles all over the joints' range (upright and
    /// paper gravity, which M does not depend on), and the check's verdict with the floor equals
    /// the verdict of computing every joint's bound.
    #[test]
    fn effective_inertia_is_at_least_the_rotor_inertia_and_the_skip_changes_no_verdict() {
        let check = DivergenceCheck::default();
        for cfg in [
            Config::default_config(),
            Config::default_config().with_scenario(ScenarioName::Upright),
        ] {
            let model = LegModel::from_config(&cfg);
            let mut x = 0x9E37_79B9_7F4A_7C15u64;
            let mut rnd = move || {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                (x >> 11) as f64 / (1u64 << 53) as f64
            };
            for _ in 0..2000 {
                let legs: Vec<LegState> = (0..2)
                    .map(|_| LegState {
                        joints: std::array::from_fn(|_| JointPhys {
                            q_rad: (rnd() - 0.5) * 2.0 * std::f64::consts::PI,
                            ..Default::default()
                        }),
                    })
                    .collect();
                for leg in &legs {
                    for i in 0..JOINTS_PER_LEG {
                        let eff = model.effective_inertia_kgm2(&leg.q(), i);
                        assert!(
                            eff >= model.dynamics.rotor_kgm2()[i],
                            "{eff} at {:?}",
                            leg.q()
                        );
                    }
                }
                // Gains from 0 to 3x the largest rotor inertia: below, at and past the floor.
                let joints: Vec<JointCycle> = (0..2 * JOINTS_PER_LEG)
                    .map(|_| JointCycle {
                        gain_kgm2: rnd() * 0.12,
                        ..Default::default()
                    })
                    .collect();
                let got = check.check(&cfg, 7, &legs, &joints, &model);
                let every_bound = joints.iter().enumerate().find_map(|(j, d)| {
                    let leg = &legs[j / JOINTS_PER_LEG];
                    let bound = check.gain_bound_factor
                        * model.effective_inertia_kgm2(&leg.q(), j % JOINTS_PER_LEG);
                    (d.gain_kgm2 > 0.01 && d.gain_kgm2 > bound)
                        .then(|| (j, d.gain_kgm2.to_bits(), bound.to_bits()))
                });
                assert_eq!(
                    got.map(|d| (
                        joint_index(&cfg, &d.joint),
                        d.value.to_bits(),
                        d.bound.to_bits()
                    )),
                    every_bound
                );
            }
        }
    }

    fn joint_index(cfg: &Config, name: &str) -> usize {
        cfg.joint_names().position(|n| n == name).unwrap()
    }
}
