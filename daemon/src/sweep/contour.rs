//! The zero contour of a field sampled at cell centres (marching squares, linear interpolation):
//! where the TDC/ST-TDC ratio crosses 1, where runs stop diverging.

/// Line segments ((x0, y0), (x1, y1)) in cell-index coordinates. `field[iy][ix]`; NaN samples are
/// skipped (no contour is drawn through a square with a missing corner).
pub fn zero_contour(field: &[Vec<f64>]) -> Vec<((f64, f64), (f64, f64))> {
    let mut out = Vec::new();
    let ny = field.len();
    let nx = field.first().map_or(0, Vec::len);
    for iy in 0..ny.saturating_sub(1) {
        for ix in 0..nx.saturating_sub(1) {
            // Corners counter-clockwise from bottom-left.
            let c = [
                (ix as f64, iy as f64, field[iy][ix]),
                ((ix + 1) as f64, iy as f64, field[iy][ix + 1]),
                ((ix + 1) as f64, (iy + 1) as f64, field[iy + 1][ix + 1]),
                (ix as f64, (iy + 1) as f64, field[iy + 1][ix]),
            ];
            if c.iter().any(|p| !p.2.is_finite()) {
                continue;
            }
            let mut crossings = Vec::with_capacity(4);
            for e in 0..4 {
                let (a, b) = (c[e], c[(e + 1) % 4]);
                if (a.2 > 0.0) != (b.2 > 0.0) {
                    let t = a.2 / (a.2 - b.2);
                    crossings.push((a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)));
                }
            }
            // Two crossings: one segment; four (a saddle): pair them along the edges' order.
            for pair in crossings.chunks_exact(2) {
                out.push((pair[0], pair[1]));
            }
        }
    }
    out
}

/// The cell edges between neighbours of opposite sign (a boundary drawn exactly where the grid
/// changes, for yes/no fields such as "diverged").
pub fn sign_edges(field: &[Vec<f64>]) -> Vec<((f64, f64), (f64, f64))> {
    let mut out = Vec::new();
    let differ = |a: f64, b: f64| a.is_finite() && b.is_finite() && (a > 0.0) != (b > 0.0);
    for (iy, row) in field.iter().enumerate() {
        for (ix, &v) in row.iter().enumerate() {
            let (x, y) = (ix as f64, iy as f64);
            if row.get(ix + 1).is_some_and(|&r| differ(v, r)) {
                out.push(((x + 0.5, y - 0.5), (x + 0.5, y + 0.5)));
            }
            if field
                .get(iy + 1)
                .and_then(|up| up.get(ix))
                .is_some_and(|&u| differ(v, u))
            {
                out.push(((x - 0.5, y + 0.5), (x + 0.5, y + 0.5)));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_vertical_boundary_lies_halfway_between_the_columns() {
        let field = vec![vec![-1.0, 1.0], vec![-1.0, 1.0]];
        let segs = zero_contour(&field);
        assert_eq!(segs.len(), 1);
        let ((x0, _), (x1, _)) = segs[0];
        assert_eq!((x0, x1), (0.5, 0.5));
    }

    #[test]
    fn sign_edges_follow_the_cells() {
        // Diverged (−1) in the top-right cell only: its left and bottom edges.
        let field = vec![vec![1.0, 1.0], vec![1.0, -1.0]];
        let mut segs = sign_edges(&field);
        segs.sort_by(|a, b| a.partial_cmp(b).unwrap());
        assert_eq!(
            segs,
            vec![((0.5, 0.5), (0.5, 1.5)), ((0.5, 0.5), (1.5, 0.5))]
        );
    }

    #[test]
    fn no_crossing_no_contour_and_nan_squares_are_skipped() {
        assert!(zero_contour(&[vec![1.0, 2.0], vec![3.0, 4.0]]).is_empty());
        assert!(zero_contour(&[vec![-1.0, f64::NAN], vec![1.0, 1.0]]).is_empty());
    }
}
