//! 3×3 linear solve by LU with partial pivoting, written out for the integrator's sub-step (it ran
//! nalgebra's generic `LU::new(..).solve(..)`, a sixth of the simulation's time).
//!
//! Every floating-point operation is the one nalgebra 0.35 performs, in the same order (pivot = first
//! largest |a|, a zero pivot column skipped, multipliers scaled by the reciprocal of the pivot,
//! updates y − p·x), so results are bit for bit the same; the test below checks that against nalgebra.

/// Solve `a x = b` (`a[row][col]`). `None` where nalgebra's solve returns `None` (a zero pivot in U).
// Index loops mirror nalgebra's, whose order of operations the bit identity depends on.
#[allow(clippy::needless_range_loop)]
pub fn solve(mut a: [[f64; 3]; 3], mut b: [f64; 3]) -> Option<[f64; 3]> {
    let mut swaps = [(0usize, 0usize); 3];
    let mut n_swaps = 0;
    for i in 0..3 {
        let mut piv = i;
        let mut max = a[i][i].abs();
        for (r, row) in a.iter().enumerate().skip(i + 1) {
            if row[i].abs() > max {
                max = row[i].abs();
                piv = r;
            }
        }
        let diag = a[piv][i];
        if diag == 0.0 {
            continue;
        }
        if piv != i {
            swaps[n_swaps] = (i, piv);
            n_swaps += 1;
            a.swap(i, piv);
        }
        let inv_diag = 1.0 / diag;
        for r in (i + 1)..3 {
            a[r][i] *= inv_diag;
        }
        for k in (i + 1)..3 {
            let p = a[i][k];
            for r in (i + 1)..3 {
                a[r][k] -= p * a[r][i];
            }
        }
    }
    for &(i, piv) in &swaps[..n_swaps] {
        b.swap(i, piv);
    }
    // L has a unit diagonal.
    for i in 0..2 {
        let c = b[i];
        for r in (i + 1)..3 {
            b[r] -= c * a[r][i];
        }
    }
    for i in (0..3).rev() {
        let d = a[i][i];
        if d == 0.0 {
            return None;
        }
        let c = b[i] / d;
        b[i] = c;
        for r in 0..i {
            b[r] -= c * a[r][i];
        }
    }
    Some(b)
}

#[cfg(test)]
mod tests {
    use super::solve;
    use nalgebra::{Matrix3, Vector3};

    /// nalgebra's answer, the one the integrator used before.
    fn reference(a: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
        let m = Matrix3::from_fn(|r, c| a[r][c]);
        m.lu().solve(&Vector3::from(b)).map(|x| [x[0], x[1], x[2]])
    }

    fn bits(x: Option<[f64; 3]>) -> Option<[u64; 3]> {
        x.map(|v| v.map(f64::to_bits))
    }

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn bit_for_bit_nalgebra_on_mass_matrices_locked_columns_and_degenerate_ones() {
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let mut rnd = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let mut checked = 0;
        for case in 0..200_000 {
            let mut a: [[f64; 3]; 3] = std::array::from_fn(|_| std::array::from_fn(|_| rnd()));
            // Symmetric positive definite like M(q), sometimes with locked columns (−e_i) as the
            // stick–slip solve builds them, sometimes with exact zeros and repeated magnitudes.
            if case % 3 == 0 {
                for r in 0..3 {
                    for c in 0..r {
                        a[r][c] = a[c][r];
                    }
                    a[r][r] = a[r][r].abs() + 1.5;
                }
            }
            for col in 0..3 {
                if case % 5 == col {
                    for (r, row) in a.iter_mut().enumerate() {
                        row[col] = if r == col { -1.0 } else { 0.0 };
                    }
                }
            }
            if case % 7 == 0 {
                a[(case / 7) % 3][(case / 21) % 3] = 0.0;
            }
            if case % 11 == 0 {
                a[1][0] = -a[0][0];
            }
            if case % 13 == 0 {
                a[2] = a[1];
            }
            let b: [f64; 3] = std::array::from_fn(|_| rnd() * 40.0);
            assert_eq!(bits(solve(a, b)), bits(reference(a, b)), "{a:?} {b:?}");
            checked += 1;
        }
        assert_eq!(checked, 200_000);
        // Zero and non-finite matrices.
        for a in [
            [[0.0; 3]; 3],
            [[f64::NAN; 3]; 3],
            [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [1.0, 0.0, 1.0]],
        ] {
            assert_eq!(
                bits(solve(a, [1.0, 2.0, 3.0])),
                bits(reference(a, [1.0, 2.0, 3.0]))
            );
        }
    }
}
