//! 3×3 linear solve by LU with partial pivoting, written out for the integrator's sub-step (it ran
//! nalgebra's generic `LU::new(..).solve(..)`, a sixth of the simulation's time).
//!
//! Every floating-point operation is the one nalgebra 0.35 performs, in the same order (pivot = first
//! largest |a|, a zero pivot column skipped, multipliers scaled by the reciprocal of the pivot,
//! updates y − p·x), so results are bit for bit the same; the test below checks that against nalgebra.

/// Solve `a x = b` (`a[row][col]`). `None` where nalgebra's solve returns `None` (a zero pivot in U).
///
/// Written out for 3×3 with the rows in locals, so the whole solve stays in registers (the loop form
/// kept its rows on the stack and was a third of the sub-step's time). The row swaps are applied to
/// `b` as they happen rather than after the factorisation, which is the same permutation in the
/// same order; `b` takes no other part in the factorisation.
#[inline(always)]
pub fn solve(a: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let [mut r0, mut r1, mut r2] = a;
    let [mut b0, mut b1, mut b2] = b;
    // Column 0: pivot = first largest |a|; a zero pivot skips the column (no swap, no update).
    let mut piv = 0;
    let mut max = r0[0].abs();
    if r1[0].abs() > max {
        max = r1[0].abs();
        piv = 1;
    }
    if r2[0].abs() > max {
        piv = 2;
    }
    let diag = [r0[0], r1[0], r2[0]][piv];
    if diag != 0.0 {
        if piv == 1 {
            std::mem::swap(&mut r0, &mut r1);
            std::mem::swap(&mut b0, &mut b1);
        } else if piv == 2 {
            std::mem::swap(&mut r0, &mut r2);
            std::mem::swap(&mut b0, &mut b2);
        }
        let inv_diag = 1.0 / diag;
        r1[0] *= inv_diag;
        r2[0] *= inv_diag;
        for k in 1..3 {
            let p = r0[k];
            r1[k] -= p * r1[0];
            r2[k] -= p * r2[0];
        }
    }
    // Column 1. A row chosen over the diagonal's has a larger |a|, so it is never a zero pivot:
    // swapping before the zero test is the same as nalgebra's swapping after it.
    if r2[1].abs() > r1[1].abs() {
        std::mem::swap(&mut r1, &mut r2);
        std::mem::swap(&mut b1, &mut b2);
    }
    let diag = r1[1];
    if diag != 0.0 {
        let inv_diag = 1.0 / diag;
        r2[1] *= inv_diag;
        let p = r1[2];
        r2[2] -= p * r2[1];
    }
    // Column 2 has no rows below its pivot: nothing to scale or update.
    // L has a unit diagonal.
    b1 -= b0 * r1[0];
    b2 -= b0 * r2[0];
    b2 -= b1 * r2[1];
    // Back substitution; a zero in U's diagonal has no solution.
    if r2[2] == 0.0 {
        return None;
    }
    b2 /= r2[2];
    b0 -= b2 * r0[2];
    b1 -= b2 * r1[2];
    if r1[1] == 0.0 {
        return None;
    }
    b1 /= r1[1];
    b0 -= b1 * r0[1];
    if r0[0] == 0.0 {
        return None;
    }
    b0 /= r0[0];
    Some([b0, b1, b2])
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
