//! Reference trajectories: the paper's fifth-order rest-to-rest moves, 0 → A → 0 → …, one move every
//! `move_duration_s` (paper Fig. 4: 20° every 3 s, the same for every joint).

mod reentry;

pub use reentry::ReentryBlend;

use crate::config::TrajectoryConfig;
use crate::units::deg_to_rad;

/// Desired position, velocity and acceleration at one instant, rad, rad/s, rad/s².
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Setpoint {
    pub q_rad: f64,
    pub qd_rad_s: f64,
    pub qdd_rad_s2: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quintic {
    amplitude_rad: f64,
    move_duration_s: f64,
}

impl Quintic {
    pub fn new(amplitude_rad: f64, move_duration_s: f64) -> Self {
        Quintic {
            amplitude_rad,
            move_duration_s,
        }
    }

    pub fn from_config(cfg: &TrajectoryConfig) -> Self {
        Quintic::new(deg_to_rad(cfg.amplitude_deg), cfg.move_duration_s)
    }

    /// The setpoint at `t_s` ≥ 0 (before 0: at rest at the start).
    pub fn sample(&self, t_s: f64) -> Setpoint {
        if t_s <= 0.0 {
            return Setpoint::default();
        }
        let period = self.move_duration_s;
        let n = (t_s / period).floor();
        let tau = t_s / period - n;
        // Even moves go 0 → A, odd moves A → 0.
        let (start, span) = if (n as u64).is_multiple_of(2) {
            (0.0, self.amplitude_rad)
        } else {
            (self.amplitude_rad, -self.amplitude_rad)
        };
        // s(τ) = 10τ³ − 15τ⁴ + 6τ⁵: zero velocity and acceleration at both ends.
        let t2 = tau * tau;
        let t3 = t2 * tau;
        let s = t3 * (10.0 - 15.0 * tau + 6.0 * t2);
        let ds = 30.0 * t2 * (1.0 - 2.0 * tau + t2);
        let dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2);
        Setpoint {
            q_rad: start + span * s,
            qd_rad_s: span * ds / period,
            qdd_rad_s2: span * dds / (period * period),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> Quintic {
        Quintic::new(deg_to_rad(20.0), 3.0)
    }

    #[test]
    fn end_points_are_at_rest_and_alternate() {
        let tr = paper();
        for (t, q) in [(0.0, 0.0), (3.0, 20.0), (6.0, 0.0), (9.0, 20.0)] {
            let p = tr.sample(t);
            assert!((p.q_rad.to_degrees() - q).abs() < 1e-9, "t={t}: {p:?}");
            assert!(
                p.qd_rad_s.abs() < 1e-12 && p.qdd_rad_s2.abs() < 1e-12,
                "t={t}: {p:?}"
            );
        }
        assert!((tr.sample(1.5).q_rad.to_degrees() - 10.0).abs() < 1e-9);
    }

    #[test]
    fn peaks_match_the_closed_form() {
        // Peak velocity 15A/(8T) at mid-move; peak acceleration 10A/(√3 T²) at τ = (3 − √3)/6.
        let tr = paper();
        let a = deg_to_rad(20.0);
        assert!((tr.sample(1.5).qd_rad_s - 15.0 * a / 24.0).abs() < 1e-12);
        let tau = (3.0 - 3f64.sqrt()) / 6.0;
        assert!((tr.sample(3.0 * tau).qdd_rad_s2 - 10.0 * a / (3f64.sqrt() * 9.0)).abs() < 1e-12);
        assert!((tr.sample(1.5).qd_rad_s - 0.218).abs() < 0.001);
    }

    #[test]
    fn position_velocity_acceleration_are_continuous_and_consistent() {
        let tr = paper();
        let h = 1e-6;
        let mut t = 0.0005;
        while t < 12.0 {
            let (a, b) = (tr.sample(t - h), tr.sample(t + h));
            let mid = tr.sample(t);
            assert!((b.q_rad - a.q_rad).abs() < 1e-6, "q jumps at {t}");
            assert!((b.qd_rad_s - a.qd_rad_s).abs() < 1e-5, "qd jumps at {t}");
            assert!(
                (b.qdd_rad_s2 - a.qdd_rad_s2).abs() < 1e-4,
                "qdd jumps at {t}"
            );
            // Derivatives by central differences.
            assert!(
                ((b.q_rad - a.q_rad) / (2.0 * h) - mid.qd_rad_s).abs() < 1e-6,
                "qd at {t}"
            );
            assert!(
                ((b.qd_rad_s - a.qd_rad_s) / (2.0 * h) - mid.qdd_rad_s2).abs() < 1e-5,
                "qdd at {t}"
            );
            t += 0.0999;
        }
        // Across the move boundaries themselves.
        for tb in [3.0, 6.0, 9.0] {
            let (a, b) = (tr.sample(tb - h), tr.sample(tb + h));
            assert!((b.q_rad - a.q_rad).abs() < 1e-9 && (b.qd_rad_s - a.qd_rad_s).abs() < 1e-9);
            assert!((b.qdd_rad_s2 - a.qdd_rad_s2).abs() < 1e-4);
        }
    }
}
