//! Re-entry onto a trajectory that moved on while a joint was not in control (quick stop, drive
//! fault, lost and back).
//!
//! A joint that comes back sits at rest where its brake held it, while q_d(t) has moved on. Jumping
//! back onto q_d(t) makes the law see the whole offset as error at once (a 2-s freeze ended with
//! errors of 7–8° and −39.7 N·m at the hips). Instead the reference becomes q_d(t) + p(t − t_r),
//! where p is the quintic offset that starts at the joint's state (p(0) = q − q_d, ṗ(0) = −q̇_d,
//! p̈(0) = −q̈_d: the reference starts at rest where the joint is) and ends at zero with zero
//! velocity and acceleration after `duration_s`, so the reference is C² and lands on q_d exactly.
//!
//! Coefficients: the quintic from (x₀, v₀, a₀) to (0, 0, 0) over T,
//! c₃ = −(20x₀ + 12v₀T + 3a₀T²)/(2T³), c₄ = (30x₀ + 16v₀T + 3a₀T²)/(2T⁴),
//! c₅ = −(12x₀ + 6v₀T + a₀T²)/(2T⁵).

use super::Setpoint;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReentryBlend {
    start_s: f64,
    duration_s: f64,
    c: [f64; 6],
}

impl ReentryBlend {
    /// A blend starting at `start_s` from a joint at `q_rad` at rest, onto `nominal` (the
    /// trajectory's setpoint at `start_s`).
    pub fn new(start_s: f64, duration_s: f64, q_rad: f64, nominal: &Setpoint) -> ReentryBlend {
        let t = duration_s;
        let (x0, v0, a0) = (
            q_rad - nominal.q_rad,
            -nominal.qd_rad_s,
            -nominal.qdd_rad_s2,
        );
        ReentryBlend {
            start_s,
            duration_s,
            c: [
                x0,
                v0,
                0.5 * a0,
                -(20.0 * x0 + 12.0 * v0 * t + 3.0 * a0 * t * t) / (2.0 * t.powi(3)),
                (30.0 * x0 + 16.0 * v0 * t + 3.0 * a0 * t * t) / (2.0 * t.powi(4)),
                -(12.0 * x0 + 6.0 * v0 * t + a0 * t * t) / (2.0 * t.powi(5)),
            ],
        }
    }

    /// True once the blend has landed on the nominal trajectory (from then on it adds nothing).
    pub fn finished(&self, t_s: f64) -> bool {
        t_s >= self.start_s + self.duration_s
    }

    /// The nominal setpoint at `t_s` plus the offset.
    pub fn apply(&self, t_s: f64, nominal: Setpoint) -> Setpoint {
        let tau = (t_s - self.start_s).clamp(0.0, self.duration_s);
        if t_s >= self.start_s + self.duration_s {
            return nominal;
        }
        let c = &self.c;
        let p = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))));
        let dp =
            c[1] + tau * (2.0 * c[2] + tau * (3.0 * c[3] + tau * (4.0 * c[4] + tau * 5.0 * c[5])));
        let ddp = 2.0 * c[2] + tau * (6.0 * c[3] + tau * (12.0 * c[4] + tau * 20.0 * c[5]));
        Setpoint {
            q_rad: nominal.q_rad + p,
            qd_rad_s: nominal.qd_rad_s + dp,
            qdd_rad_s2: nominal.qdd_rad_s2 + ddp,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::Quintic;

    #[test]
    fn starts_at_rest_where_the_joint_is_and_lands_on_the_trajectory() {
        let tr = Quintic::new(20f64.to_radians(), 3.0);
        let t_r = 1.2; // mid-move: q̇_d and q̈_d are far from zero
        let q = 0.02;
        let b = ReentryBlend::new(t_r, 0.8, q, &tr.sample(t_r));
        let s0 = b.apply(t_r, tr.sample(t_r));
        assert!((s0.q_rad - q).abs() < 1e-15, "{s0:?}");
        assert!(
            s0.qd_rad_s.abs() < 1e-12 && s0.qdd_rad_s2.abs() < 1e-10,
            "{s0:?}"
        );
        for t in [t_r + 0.8, t_r + 0.9, 5.0] {
            let (a, n) = (b.apply(t, tr.sample(t)), tr.sample(t));
            assert_eq!(a, n, "at {t}");
        }
        // Just before the end the offset and its derivatives vanish continuously.
        let t = t_r + 0.8 - 1e-6;
        let (a, n) = (b.apply(t, tr.sample(t)), tr.sample(t));
        assert!((a.q_rad - n.q_rad).abs() < 1e-12);
        assert!((a.qd_rad_s - n.qd_rad_s).abs() < 1e-8);
        assert!((a.qdd_rad_s2 - n.qdd_rad_s2).abs() < 1e-4);
    }

    #[test]
    fn derivatives_are_consistent_with_the_position() {
        let tr = Quintic::new(20f64.to_radians(), 3.0);
        let b = ReentryBlend::new(0.7, 1.0, -0.1, &tr.sample(0.7));
        let h = 1e-6;
        let mut t = 0.71;
        while t < 1.69 {
            let (lo, mid, hi) = (
                b.apply(t - h, tr.sample(t - h)),
                b.apply(t, tr.sample(t)),
                b.apply(t + h, tr.sample(t + h)),
            );
            assert!(((hi.q_rad - lo.q_rad) / (2.0 * h) - mid.qd_rad_s).abs() < 1e-6);
            assert!(((hi.qd_rad_s - lo.qd_rad_s) / (2.0 * h) - mid.qdd_rad_s2).abs() < 1e-5);
            t += 0.0137;
        }
    }
}
