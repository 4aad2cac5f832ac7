//! Semi-implicit Euler at a fixed sub-step with switch-model stick–slip, for one leg.
//!
//! M(q) and C q̇ + g are re-evaluated at every sub-step: freezing them over a period acts like negative
//! damping (docs/control-notes.md). A joint whose velocity crosses zero is locked; each sub-step solves the
//! coupled system with the locked joints' columns of M replaced by −e_i, which yields the holding
//! friction of each locked joint together with the others' accelerations; a joint is released when its
//! holding torque exceeds the static level, and the system is solved again.

use super::{JointFriction, LegDynamics, lu3};
use crate::config::{Config, JOINTS_PER_LEG};
use nalgebra::{Matrix3, Vector3};

const N: usize = JOINTS_PER_LEG;

/// One joint's physical state: what a joint emulator publishes for its leg-mates' replicas.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct JointPhys {
    pub q_rad: f64,
    pub qd_rad_s: f64,
    /// Locked by static friction.
    pub stuck: bool,
    /// Direction (±1) the joint was released in; 0 before the first release.
    pub release_dir: i8,
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LegState {
    pub joints: [JointPhys; N],
}

impl LegState {
    /// Every joint at rest at `q_rad`, held by static friction.
    pub fn at_rest(q_rad: [f64; N]) -> Self {
        LegState {
            joints: std::array::from_fn(|j| JointPhys {
                q_rad: q_rad[j],
                qd_rad_s: 0.0,
                stuck: true,
                release_dir: 0,
            }),
        }
    }
    pub fn q(&self) -> Vector3<f64> {
        Vector3::from_fn(|i, _| self.joints[i].q_rad)
    }
    pub fn qd(&self) -> Vector3<f64> {
        Vector3::from_fn(|i, _| self.joints[i].qd_rad_s)
    }
}

/// The whole model of one leg: rigid-body dynamics, friction, torque limits.
#[derive(Debug, Clone, PartialEq)]
pub struct LegModel {
    pub dynamics: LegDynamics,
    pub friction: [JointFriction; N],
    pub torque_limit_nm: [f64; N],
}

impl LegModel {
    pub fn from_config(cfg: &Config) -> Self {
        LegModel {
            dynamics: LegDynamics::from_config(cfg),
            friction: std::array::from_fn(|j| JointFriction::from_config(&cfg.robot.drives[j])),
            torque_limit_nm: std::array::from_fn(|j| cfg.robot.drives[j].torque_limit_nm),
        }
    }

    /// Smallest effective inertia 1 / (M⁻¹)_ii of joint i at q: what a TDC gain is compared with
    /// (single-joint stability needs M̄ < 2 J_eff, docs/control-notes.md).
    pub fn effective_inertia_kgm2(&self, q: &Vector3<f64>, i: usize) -> f64 {
        Self::effective_inertia_of(&self.mass_matrix_inverse(q), i)
    }

    /// M(q)⁻¹ (None: singular), for several [`LegModel::effective_inertia_of`] at one q.
    pub fn mass_matrix_inverse(&self, q: &Vector3<f64>) -> Option<Matrix3<f64>> {
        self.dynamics.mass_matrix(q).try_inverse()
    }

    /// 1 / (M⁻¹)_ii from an inverse (NaN for a singular M).
    pub fn effective_inertia_of(inverse: &Option<Matrix3<f64>>, i: usize) -> f64 {
        match inverse {
            Some(inv) => 1.0 / inv[(i, i)],
            None => f64::NAN,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct LegIntegrator {
    pub model: LegModel,
    dt_s: f64,
    substeps_per_period: u32,
}

impl LegIntegrator {
    pub fn new(model: LegModel, substep_ns: u64, period_ns: u64) -> Self {
        LegIntegrator {
            model,
            dt_s: substep_ns as f64 * 1e-9,
            substeps_per_period: (period_ns / substep_ns) as u32,
        }
    }

    pub fn from_config(cfg: &Config) -> Self {
        LegIntegrator::new(
            LegModel::from_config(cfg),
            cfg.model.substep_ns,
            cfg.cycle.period_ns,
        )
    }

    pub fn substeps_per_period(&self) -> u32 {
        self.substeps_per_period
    }

    pub fn substep_s(&self) -> f64 {
        self.dt_s
    }

    /// Advance `substeps` sub-steps with the joint torques `torque_nm` held (already limited by the
    /// drive; they are applied as given).
    pub fn step(&self, state: &mut LegState, torque_nm: &[f64; N], substeps: u32) {
        for _ in 0..substeps {
            self.substep(state, torque_nm);
        }
    }

    /// A joint without static friction has nothing to hold it: it never locks.
    #[inline(always)]
    fn can_stick(&self, i: usize) -> bool {
        self.model.friction[i].static_nm() > 0.0
    }

    #[inline(always)]
    fn substep(&self, state: &mut LegState, torque_nm: &[f64; N]) {
        let q = state.q();
        let qd = state.qd();
        let mut stuck: [bool; N] = std::array::from_fn(|i| {
            let j = &state.joints[i];
            self.can_stick(i) && (j.stuck || (j.qd_rad_s == 0.0 && j.release_dir == 0))
        });
        let mut release_dir: [i8; N] = std::array::from_fn(|i| state.joints[i].release_dir);
        if !stuck.contains(&true) {
            // Every joint slides (most sub-steps): the first pass of the loop below, M q̈ = τ − C q̇
            // − g + τ_f, the same operations; with no locked joint there is nothing to release.
            // The friction comes first: its `exp` calls then have few values live across them
            // (after M and the bias they spilled and reloaded a dozen registers each).
            let friction_nm: [f64; N] = std::array::from_fn(|i| {
                self.model.friction[i].sliding_nm(qd[i], f64::from(release_dir[i]))
            });
            let (m, bias) = self.model.dynamics.mass_matrix_and_bias(&q, &qd);
            let a: [[f64; N]; N] = std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]));
            let b: [f64; N] = std::array::from_fn(|i| (torque_nm[i] - bias[i]) + friction_nm[i]);
            let x = Vector3::from(lu3::solve(a, b).unwrap_or([f64::NAN; N]));
            self.advance(state, &stuck, &release_dir, &x);
            return;
        }
        let (m, bias) = self.model.dynamics.mass_matrix_and_bias(&q, &qd);
        let rhs0 = Vector3::from_fn(|i, _| torque_nm[i] - bias[i]);
        let mut x = Vector3::zeros();
        // A sliding joint's friction depends on its velocity and release direction only, neither
        // of which changes once it slides: computed once per sub-step (the same value every pass).
        let mut sliding_nm: [Option<f64>; N] = [None; N];
        // Each pass releases at least one joint or ends; N + 1 passes bound it.
        for _ in 0..=N {
            let mut a: [[f64; N]; N] = std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]));
            let mut b: [f64; N] = std::array::from_fn(|i| rhs0[i]);
            for i in 0..N {
                if stuck[i] {
                    for (r, row) in a.iter_mut().enumerate() {
                        row[i] = if r == i { -1.0 } else { 0.0 };
                    }
                } else {
                    b[i] += *sliding_nm[i].get_or_insert_with(|| {
                        self.model.friction[i].sliding_nm(qd[i], f64::from(release_dir[i]))
                    });
                }
            }
            x = Vector3::from(lu3::solve(a, b).unwrap_or([f64::NAN; N]));
            // Release the locked joint whose holding torque exceeds its static level by the most.
            let mut worst: Option<(usize, f64)> = None;
            for i in 0..N {
                if stuck[i] {
                    let excess = x[i].abs() - self.model.friction[i].static_nm();
                    if excess > 0.0 && worst.is_none_or(|(_, e)| excess > e) {
                        worst = Some((i, excess));
                    }
                }
            }
            match worst {
                Some((i, _)) => {
                    stuck[i] = false;
                    // The holding torque x_i opposes the drive, so the joint moves against its sign.
                    release_dir[i] = if x[i] > 0.0 { -1 } else { 1 };
                }
                None => break,
            }
        }
        self.advance(state, &stuck, &release_dir, &x);
    }

    /// Semi-implicit Euler with the switch model: the joints' new velocities from the accelerations
    /// `x` (the holding torques for locked joints), then the positions from the new velocities.
    #[inline(always)]
    fn advance(
        &self,
        state: &mut LegState,
        stuck: &[bool; N],
        release_dir: &[i8; N],
        x: &Vector3<f64>,
    ) {
        let dt = self.dt_s;
        for i in 0..N {
            let j = &mut state.joints[i];
            if stuck[i] {
                j.qd_rad_s = 0.0;
                j.stuck = true;
            } else if !self.can_stick(i) {
                j.qd_rad_s += dt * x[i];
                j.stuck = false;
                j.q_rad += dt * j.qd_rad_s;
            } else {
                let v_old = j.qd_rad_s;
                let v_new = v_old + dt * x[i];
                let dir_before = if v_old != 0.0 {
                    v_old.signum()
                } else {
                    f64::from(release_dir[i])
                };
                if self.can_stick(i) && (v_new * dir_before < 0.0 || v_new == 0.0) {
                    // Velocity crossed zero: the switch model locks the joint.
                    j.qd_rad_s = 0.0;
                    j.stuck = true;
                } else {
                    j.qd_rad_s = v_new;
                    j.stuck = false;
                }
                j.q_rad += dt * j.qd_rad_s;
            }
            j.release_dir = release_dir[i];
        }
    }
}
