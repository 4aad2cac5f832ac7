//! Joint friction, link side: Coulomb + viscous + Stribeck while sliding; static friction while stuck
//! (switch model: the holding torque comes from the coupled constrained solve in `integrator.rs`).

use crate::config::DriveJointConfig;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointFriction {
    pub coulomb_nm: f64,
    pub static_nm: f64,
    pub stribeck_velocity_rad_s: f64,
    pub viscous_nms_per_rad: f64,
}

impl JointFriction {
    pub fn from_config(d: &DriveJointConfig) -> Self {
        JointFriction {
            coulomb_nm: d.coulomb_friction_nm,
            static_nm: d.coulomb_friction_nm * d.static_friction_ratio,
            stribeck_velocity_rad_s: d.stribeck_velocity_rad_s,
            viscous_nms_per_rad: d.viscous_friction_nms_per_rad,
        }
    }

    /// Sliding friction torque acting on the joint (opposes motion), N·m. At exactly zero velocity
    /// the joint is sliding in `direction` (±1) from a release, where the Stribeck curve gives the
    /// full static level.
    #[inline]
    pub fn sliding_nm(&self, velocity_rad_s: f64, direction: f64) -> f64 {
        let dir = if velocity_rad_s > 0.0 {
            1.0
        } else if velocity_rad_s < 0.0 {
            -1.0
        } else {
            direction
        };
        let x = velocity_rad_s / self.stribeck_velocity_rad_s;
        // exp(−746) and below round to exactly 0 (the smallest subnormal is e^−744.4), so skipping
        // the call there changes no bit; fast joints are past it, and exp was a tenth of the cost.
        let stribeck = if x * x > 746.0 { 0.0 } else { (-x * x).exp() };
        let level = self.coulomb_nm + (self.static_nm - self.coulomb_nm) * stribeck;
        -dir * level - self.viscous_nms_per_rad * velocity_rad_s
    }
}
