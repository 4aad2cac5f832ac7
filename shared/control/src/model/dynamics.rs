//! Rigid-body dynamics of one planar leg, paper eq. (1) without friction:
//! τ = M(q) q̈ + C(q,q̇) q̇ + g(q).
//!
//! Worked in absolute link angles φ = T q (T lower-triangular ones), where a planar chain has the
//! closed form M_φ[a][b] = P_ab cos(φ_b − φ_a) + Q_ab sin(φ_b − φ_a) (+ I_a on the diagonal) and the
//! velocity product h_φ,a = Σ_b D_ab φ̇_b², D_ab = ∂M_ab/∂(φ_b − φ_a). Then M(q) = Tᵀ M_φ T + N²J_m,
//! C q̇ = Tᵀ h_φ, g(q) = Tᵀ g_φ. Angles: q = 0 hangs straight down; link frames x forward, z along the
//! link (negative down); rotation about the pitch axis maps (x, z) to (x cos φ + z sin φ, −x sin φ + z cos φ).

use crate::config::{Config, JOINTS_PER_LEG};
use nalgebra::{Matrix3, Vector3};

const N: usize = JOINTS_PER_LEG;

/// The bodies of one link lumped into one rigid body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkLump {
    pub mass_kg: f64,
    /// COM in the link frame, m.
    pub com_x_m: f64,
    pub com_z_m: f64,
    /// Inertia about the lumped COM, kg·m².
    pub inertia_com_kgm2: f64,
}

impl LinkLump {
    /// Lump bodies (mass, COM, own inertia about own COM) with the parallel-axis theorem.
    pub fn lump(bodies: impl Iterator<Item = (f64, f64, f64, f64)>) -> LinkLump {
        let parts: Vec<_> = bodies.collect();
        let m: f64 = parts.iter().map(|p| p.0).sum();
        if m == 0.0 {
            return LinkLump {
                mass_kg: 0.0,
                com_x_m: 0.0,
                com_z_m: 0.0,
                inertia_com_kgm2: 0.0,
            };
        }
        let cx = parts.iter().map(|p| p.0 * p.1).sum::<f64>() / m;
        let cz = parts.iter().map(|p| p.0 * p.2).sum::<f64>() / m;
        let i = parts
            .iter()
            .map(|&(mi, x, z, ii)| ii + mi * ((x - cx).powi(2) + (z - cz).powi(2)))
            .sum();
        LinkLump {
            mass_kg: m,
            com_x_m: cx,
            com_z_m: cz,
            inertia_com_kgm2: i,
        }
    }
}

/// Precomputed constants of one leg's rigid-body dynamics.
#[derive(Debug, Clone, PartialEq)]
pub struct LegDynamics {
    p: Matrix3<f64>,
    q: Matrix3<f64>,
    /// M_φ's diagonal P_aa + I_a, a constant (the same sum the sub-step computed every time).
    m_phi_diag: [f64; N],
    /// Σ_{i≥a} m_i u_ia (x and z parts), for gravity and potential energy.
    gx: [f64; N],
    gz: [f64; N],
    rotor_kgm2: [f64; N],
    gravity_mps2: f64,
}

/// Lever vector of link a's rotation as seen by the COM of link i (i ≥ a): the joint-to-joint vector
/// (0, −l_a) for a < i, the COM for a = i.
fn lever(links: &[LinkLump; N], lengths: &[f64; 2], i: usize, a: usize) -> (f64, f64) {
    if a < i {
        (0.0, -lengths[a])
    } else {
        (links[i].com_x_m, links[i].com_z_m)
    }
}

impl LegDynamics {
    pub fn new(
        links: [LinkLump; N],
        link_lengths_m: [f64; 2],
        rotor_kgm2: [f64; N],
        gravity_mps2: f64,
    ) -> Self {
        let mut p = Matrix3::zeros();
        let mut q = Matrix3::zeros();
        let mut gx = [0.0; N];
        let mut gz = [0.0; N];
        for a in 0..N {
            for b in 0..N {
                for i in a.max(b)..N {
                    let (ux, uz) = lever(&links, &link_lengths_m, i, a);
                    let (wx, wz) = lever(&links, &link_lengths_m, i, b);
                    let m = links[i].mass_kg;
                    p[(a, b)] += m * (ux * wx + uz * wz);
                    q[(a, b)] += m * (ux * wz - uz * wx);
                }
            }
            for (i, link) in links.iter().enumerate().skip(a) {
                let (ux, uz) = lever(&links, &link_lengths_m, i, a);
                gx[a] += link.mass_kg * ux;
                gz[a] += link.mass_kg * uz;
            }
        }
        let inertia = [
            links[0].inertia_com_kgm2,
            links[1].inertia_com_kgm2,
            links[2].inertia_com_kgm2,
        ];
        LegDynamics {
            m_phi_diag: std::array::from_fn(|a| p[(a, a)] + inertia[a]),
            p,
            q,
            gx,
            gz,
            rotor_kgm2,
            gravity_mps2,
        }
    }

    /// The leg of a configuration, with the scenario's gravity.
    pub fn from_config(cfg: &Config) -> Self {
        let links: [LinkLump; N] = std::array::from_fn(|l| {
            LinkLump::lump(
                cfg.robot
                    .bodies
                    .iter()
                    .filter(|b| b.link == l)
                    .map(|b| (b.mass_kg, b.com_x_m, b.com_z_m, b.inertia_yy_kgm2)),
            )
        });
        let rotor = std::array::from_fn(|j| cfg.robot.drives[j].reflected_rotor_inertia_kgm2);
        LegDynamics::new(
            links,
            cfg.robot.link_lengths_m,
            rotor,
            cfg.effective_gravity_mps2(),
        )
    }

    /// The reflected rotor inertias N²J_m on M's diagonal, kg·m² (a floor of each joint's
    /// effective inertia: M ⪰ diag(N²J_m)).
    pub fn rotor_kgm2(&self) -> &[f64; N] {
        &self.rotor_kgm2
    }

    #[inline(always)]
    fn absolute(q: &Vector3<f64>) -> Vector3<f64> {
        Vector3::new(q[0], q[0] + q[1], q[0] + q[1] + q[2])
    }

    /// Tᵀ v: joint-space torque from absolute-angle torque (suffix sums).
    #[inline(always)]
    fn to_joint(v: Vector3<f64>) -> Vector3<f64> {
        Vector3::new(v[0] + v[1] + v[2], v[1] + v[2], v[2])
    }

    /// M(q), kg·m², including the reflected rotor inertia N²J_m on the diagonal.
    pub fn mass_matrix(&self, q: &Vector3<f64>) -> Matrix3<f64> {
        let (s, c) = sin_cos3(&Self::absolute(q));
        self.mass_matrix_sc(&s, &c)
    }

    /// M(q) and C(q,q̇)q̇ + g(q) together: one set of sines and cosines for both (the integrator
    /// needs both at every sub-step, and the trigonometry was its largest cost).
    #[inline(always)]
    pub fn mass_matrix_and_bias(
        &self,
        q: &Vector3<f64>,
        qd: &Vector3<f64>,
    ) -> (Matrix3<f64>, Vector3<f64>) {
        let (s, c) = sin_cos3(&Self::absolute(q));
        (self.mass_matrix_sc(&s, &c), self.bias_sc(&s, &c, qd))
    }

    #[inline(always)]
    fn mass_matrix_sc(&self, s: &[f64; N], c: &[f64; N]) -> Matrix3<f64> {
        let m_phi = self.m_phi(s, c);
        let m_phi: [[f64; N]; N] = std::array::from_fn(|a| std::array::from_fn(|b| m_phi[(a, b)]));
        // Tᵀ M_φ T with T lower-triangular ones: entry (i, j) = Σ_{a≥i, b≥j} M_φ[a][b] (plain arrays
        // with constant bounds, so the compiler unrolls it; same order of additions).
        let mut m = [[0.0; N]; N];
        for i in 0..N {
            for j in 0..N {
                let mut acc = 0.0;
                for row in &m_phi[i..] {
                    for v in &row[j..] {
                        acc += v;
                    }
                }
                m[i][j] = acc;
            }
            m[i][i] += self.rotor_kgm2[i];
        }
        Matrix3::from_fn(|i, j| m[i][j])
    }

    #[inline(always)]
    fn m_phi(&self, s: &[f64; N], c: &[f64; N]) -> Matrix3<f64> {
        let mut m = Matrix3::zeros();
        for a in 0..N {
            m[(a, a)] = self.m_phi_diag[a];
            for b in (a + 1)..N {
                // cos(φb − φa), sin(φb − φa) from the angles' own sines and cosines.
                let cd = c[b] * c[a] + s[b] * s[a];
                let sd = s[b] * c[a] - c[b] * s[a];
                let v = self.p[(a, b)] * cd + self.q[(a, b)] * sd;
                m[(a, b)] = v;
                m[(b, a)] = v;
            }
        }
        m
    }

    /// C(q,q̇)q̇ + g(q), N·m: everything but inertia and friction.
    pub fn bias(&self, q: &Vector3<f64>, qd: &Vector3<f64>) -> Vector3<f64> {
        let (s, c) = sin_cos3(&Self::absolute(q));
        self.bias_sc(&s, &c, qd)
    }

    #[inline(always)]
    fn bias_sc(&self, s: &[f64; N], c: &[f64; N], qd: &Vector3<f64>) -> Vector3<f64> {
        let phid = Self::absolute(qd);
        let mut h = Vector3::zeros();
        for a in 0..N {
            let mut acc = 0.0;
            for b in 0..N {
                if a == b {
                    continue;
                }
                let cd = c[b] * c[a] + s[b] * s[a];
                let sd = s[b] * c[a] - c[b] * s[a];
                // D_ab = −P_ab sin(φb − φa) + Q_ab cos(φb − φa).
                let d = -self.p[(a, b)] * sd + self.q[(a, b)] * cd;
                acc += d * phid[b] * phid[b];
            }
            h[a] = acc + self.gravity_phi(a, s[a], c[a]);
        }
        Self::to_joint(h)
    }

    #[inline(always)]
    fn gravity_phi(&self, a: usize, s: f64, c: f64) -> f64 {
        -self.gravity_mps2 * (self.gx[a] * c + self.gz[a] * s)
    }

    /// g(q), N·m.
    pub fn gravity(&self, q: &Vector3<f64>) -> Vector3<f64> {
        let (s, c) = sin_cos3(&Self::absolute(q));
        Self::to_joint(Vector3::from_fn(|a, _| self.gravity_phi(a, s[a], c[a])))
    }

    /// Kinetic plus potential energy, J (potential zero at the hip height with gravity along −z).
    pub fn energy_j(&self, q: &Vector3<f64>, qd: &Vector3<f64>) -> f64 {
        let m = self.mass_matrix(q);
        let (s, c) = sin_cos3(&Self::absolute(q));
        let v: f64 = (0..N)
            .map(|a| self.gravity_mps2 * (-self.gx[a] * s[a] + self.gz[a] * c[a]))
            .sum();
        0.5 * qd.dot(&(m * qd)) + v
    }
}

#[inline(always)]
fn sin_cos3(phi: &Vector3<f64>) -> ([f64; N], [f64; N]) {
    let (s0, c0) = phi[0].sin_cos();
    let (s1, c1) = phi[1].sin_cos();
    let (s2, c2) = phi[2].sin_cos();
    ([s0, s1, s2], [c0, c1, c2])
}
