//! Joint friction, link side: Coulomb + viscous + Stribeck while sliding; static friction while stuck
//! (switch model: the holding torque comes from the coupled constrained solve in `integrator.rs`).

use crate::config::DriveJointConfig;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointFriction {
    coulomb_nm: f64,
    static_nm: f64,
    stribeck_velocity_rad_s: f64,
    viscous_nms_per_rad: f64,
    /// Above this x² = (v / v_s)² the Stribeck term cannot change a bit of the friction level
    /// (see [`JointFriction::stribeck_negligible_x2`]), so `exp` is not called there. Derived
    /// from the other fields once, which is why they are private.
    negligible_x2: f64,
}

impl JointFriction {
    pub fn new(
        coulomb_nm: f64,
        static_nm: f64,
        stribeck_velocity_rad_s: f64,
        viscous_nms_per_rad: f64,
    ) -> Self {
        JointFriction {
            coulomb_nm,
            static_nm,
            stribeck_velocity_rad_s,
            viscous_nms_per_rad,
            negligible_x2: Self::stribeck_negligible_x2(coulomb_nm, static_nm - coulomb_nm),
        }
    }

    pub fn from_config(d: &DriveJointConfig) -> Self {
        JointFriction::new(
            d.coulomb_friction_nm,
            d.coulomb_friction_nm * d.static_friction_ratio,
            d.stribeck_velocity_rad_s,
            d.viscous_friction_nms_per_rad,
        )
    }

    pub fn coulomb_nm(&self) -> f64 {
        self.coulomb_nm
    }
    pub fn static_nm(&self) -> f64 {
        self.static_nm
    }
    pub fn stribeck_velocity_rad_s(&self) -> f64 {
        self.stribeck_velocity_rad_s
    }
    pub fn viscous_nms_per_rad(&self) -> f64 {
        self.viscous_nms_per_rad
    }

    /// The x² beyond which c + d·exp(−x²) rounds to exactly c (c = Coulomb level, d = static −
    /// Coulomb), so skipping `exp` there changes no bit of the level.
    ///
    /// With u = ulp(|c|) (the spacing above |c|; the one below is u or u/2) and
    /// T = ln(8|d| / u) + 1: for fl(x²) > T, glibc's exp (error < 1 ulp) gives
    /// e ≤ e^−T (1 + 2⁻⁵²), the product fl(d·e) has |d·e| (1 + 2⁻⁵³) ≤ u / (8e) (1 + 2⁻⁵¹) < u/4, and
    /// an addend smaller than half the spacing on either side rounds c + d·e back to c. The margin
    /// of 1 in T (a factor e ≈ 2.7) absorbs the rounding of T itself (relative 10⁻¹⁶). Beyond x² =
    /// 746, exp(−x²) is exactly 0 (the smallest subnormal is e^−744.4), so T never exceeds that.
    /// d = 0 gives T = −∞ (the level is c at every velocity); c = 0 gives 746.
    pub fn stribeck_negligible_x2(coulomb_nm: f64, excess_nm: f64) -> f64 {
        let c = coulomb_nm.abs();
        let ulp = f64::from_bits(c.to_bits() + 1) - c;
        ((8.0 * excess_nm.abs() / ulp).ln() + 1.0).min(746.0)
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
        let x2 = x * x;
        // Past `negligible_x2` the Stribeck term adds nothing (bit for bit, see above): exp was
        // called for every sliding joint at every sub-step, a sixth of the simulation's time.
        let level = if x2 > self.negligible_x2 {
            self.coulomb_nm
        } else {
            self.coulomb_nm + (self.static_nm - self.coulomb_nm) * exp_neg(x2)
        };
        -dir * level - self.viscous_nms_per_rad * velocity_rad_s
    }
}

/// exp(−x2), out of line on purpose: inlined, `exp` is an intrinsic the optimiser may execute
/// speculatively, and it hoisted the calls of all three joints above their branches (every joint
/// paid for its `exp` at every sub-step, stuck or past the threshold). A call to an ordinary
/// function is not speculated.
#[inline(never)]
fn exp_neg(x2: f64) -> f64 {
    (-x2).exp()
}
