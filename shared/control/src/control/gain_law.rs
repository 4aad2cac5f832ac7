//! The ST-TDC gain dynamics, paper eq. (18), discretised every period L:
//! m_k = max(σ, m_{k−1} + L κ |s_k| sgn(|s_k| − δ))          (law "clamped", docs/control-notes.md step 3)
//! or, literally, ṁ = κ|s| sgn(|s| − δ) if m > σ, else ṁ = σ  (law "literal").
//! s may pass a first-order low-pass in this path only (the control law always uses the raw s).

use crate::config::GainLaw;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GainParams {
    pub kappa: f64,
    pub delta: f64,
    pub sigma: f64,
    /// 0 = no ceiling.
    pub ceiling: f64,
    pub law: GainLaw,
    /// Low-pass coefficient α = 1 − exp(−2π f_c L); 1 = no filter.
    pub filter_alpha: f64,
    pub period_s: f64,
}

impl GainParams {
    pub fn filter_alpha_for(cutoff_hz: f64, period_s: f64) -> f64 {
        if cutoff_hz <= 0.0 {
            1.0
        } else {
            1.0 - (-std::f64::consts::TAU * cutoff_hz * period_s).exp()
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveGain {
    pub params: GainParams,
    m: f64,
    s_filtered: f64,
}

impl AdaptiveGain {
    pub fn new(params: GainParams, m0: f64) -> Self {
        AdaptiveGain {
            params,
            m: m0,
            s_filtered: 0.0,
        }
    }

    pub fn gain(&self) -> f64 {
        self.m
    }

    /// The s the law saw last (after the optional filter).
    pub fn s_adapt(&self) -> f64 {
        self.s_filtered
    }

    /// One period of eq. (18) with the sliding variable `s` (in the configured unit); returns m_k.
    pub fn update(&mut self, s: f64) -> f64 {
        self.update_after(s, 1)
    }

    /// Eq. (18) over `gap` periods since the last update (a skipped deadline or a stale sample).
    pub fn update_after(&mut self, s: f64, gap: u32) -> f64 {
        let p = &self.params;
        let alpha = if gap <= 1 {
            p.filter_alpha
        } else {
            1.0 - (1.0 - p.filter_alpha).powi(gap as i32)
        };
        let dt = p.period_s * f64::from(gap.max(1));
        self.s_filtered += alpha * (s - self.s_filtered);
        let abs_s = self.s_filtered.abs();
        let sgn = if abs_s > p.delta {
            1.0
        } else if abs_s < p.delta {
            -1.0
        } else {
            0.0
        };
        let rate = p.kappa * abs_s * sgn;
        self.m = match p.law {
            GainLaw::Clamped => (self.m + dt * rate).max(p.sigma),
            GainLaw::Literal => {
                if self.m > p.sigma {
                    self.m + dt * rate
                } else {
                    self.m + dt * p.sigma
                }
            }
        };
        if p.ceiling > 0.0 {
            self.m = self.m.min(p.ceiling);
        }
        self.m
    }
}
