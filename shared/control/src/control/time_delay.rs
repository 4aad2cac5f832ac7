//! TDC and ST-TDC behind the [`Controller`] seam: one [`JointLaw`] (paper eq. (12)) per joint, the
//! gain constant (eq. (9)) or adapted by the gain law (18).

use super::controller::{Controller, JointInput};
use super::{AdaptiveGain, Gain, GainParams, JointLaw, LawOutput};
use crate::config::{Config, ControllerKind, JOINTS_PER_LEG, MAX_JOINTS};

pub struct TimeDelay {
    laws: [JointLaw; MAX_JOINTS],
}

impl TimeDelay {
    /// `adaptive`: ST-TDC (gain law 18) instead of TDC's constant M̄.
    pub fn new(cfg: &Config, adaptive: bool) -> TimeDelay {
        let c = &cfg.controller;
        let st = &c.st_tdc;
        let period_s = cfg.period_s();
        let sliding_factor = st.sliding_unit.factor();
        let laws = std::array::from_fn(|j| {
            let role = j % JOINTS_PER_LEG;
            let gain = if adaptive {
                Gain::Adaptive(AdaptiveGain::new(
                    GainParams {
                        kappa: st.kappa[role],
                        delta: st.delta[role],
                        sigma: st.sigma_kgm2,
                        ceiling: st.gain_ceiling_kgm2[role],
                        law: st.law,
                        filter_alpha: GainParams::filter_alpha_for(
                            st.adaptation_filter_hz,
                            period_s,
                        ),
                        period_s,
                    },
                    st.initial_gain_kgm2,
                ))
            } else {
                Gain::Constant(c.tdc.gain_kgm2[role])
            };
            JointLaw::new(gain, c.lambda_per_s, period_s, sliding_factor)
        });
        TimeDelay { laws }
    }

    pub fn for_kind(cfg: &Config, kind: ControllerKind) -> TimeDelay {
        TimeDelay::new(cfg, kind == ControllerKind::StTdc)
    }
}

impl Controller for TimeDelay {
    fn update(&mut self, inputs: &[Option<JointInput>], out: &mut [LawOutput]) {
        for (j, input) in inputs.iter().enumerate() {
            if let Some(i) = input {
                out[j] = self.laws[j].step_timed(&i.setpoint, i.qdd_ff_rad_s2, i.q_rad, i.gap);
            }
        }
    }

    fn held_nm(&self, j: usize) -> f64 {
        self.laws[j].hold()
    }

    fn set_applied(&mut self, j: usize, torque_nm: f64) {
        self.laws[j].set_applied(torque_nm);
    }

    fn reset(&mut self, j: usize, q_rad: f64) {
        self.laws[j].reset(q_rad);
    }

    fn gain_kgm2(&self, j: usize) -> f64 {
        match &self.laws[j].gain {
            Gain::Constant(m) => *m,
            Gain::Adaptive(g) => g.gain(),
        }
    }

    fn law(&self, j: usize) -> Option<&JointLaw> {
        Some(&self.laws[j])
    }

    fn law_mut(&mut self, j: usize) -> Option<&mut JointLaw> {
        Some(&mut self.laws[j])
    }
}
