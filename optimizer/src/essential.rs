//! The rows of `H u <= h` that shape `U(mu)`.
//!
//! `U(mu) = U1(mu) ∩ U2` has 20 rows by default, but for `mu` below about 1 the steering and braking rows
//! of the actuator box lie outside the friction polygon, and the polygon's facets above the 4 kN drive
//! limit lie outside the box: only 11-13 rows bound the set. Every row is a KKT row per stage, and the
//! KKT factorisation dominates the solve, so the QP keeps only the rows that contribute an edge of the
//! polygon; the set, and so the QP, is unchanged.

use model::InputPolytope;
use model::polytope::MAX_POLYTOPE_ROWS;

/// Indices of the rows of a polytope that contribute an edge of positive length, in the polytope's order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EssentialRows {
    count: usize,
    rows: [usize; MAX_POLYTOPE_ROWS],
}

impl EssentialRows {
    /// The essential rows of `polytope` (unit normals, offsets in N). A row is essential when its boundary
    /// line meets every other half-plane in a segment longer than a length tolerance (1e-9 of the largest
    /// offset); of duplicate rows the first is kept. When the test leaves fewer than three rows (a degenerate
    /// or empty set) every row is kept, so the QP sees the polytope as given.
    pub fn of(polytope: &InputPolytope) -> Self {
        let n = polytope.rows().min(MAX_POLYTOPE_ROWS);
        let scale = (0..n).map(|i| polytope.row(i).1.abs()).fold(1.0, f64::max);
        let tolerance = 1e-9 * scale;
        let mut rows = [0; MAX_POLYTOPE_ROWS];
        let mut count = 0;
        for i in 0..n {
            let ([a, b], h) = polytope.row(i);
            // The boundary line: p0 + t dir, with p0 the foot of the normal.
            let p0 = [a * h, b * h];
            let dir = [-b, a];
            let (mut t_lo, mut t_hi) = (f64::NEG_INFINITY, f64::INFINITY);
            let mut essential = true;
            for j in (0..n).filter(|&j| j != i) {
                let ([aj, bj], hj) = polytope.row(j);
                let slope = aj * dir[0] + bj * dir[1];
                let room = hj - (aj * p0[0] + bj * p0[1]);
                if slope.abs() <= 1e-12 {
                    let same_direction = aj * a + bj * b > 0.0;
                    // Parallel: the line is cut away entirely, or row j is a duplicate seen first.
                    if room < -tolerance || (same_direction && room.abs() <= tolerance && j < i) {
                        essential = false;
                        break;
                    }
                } else if slope > 0.0 {
                    t_hi = t_hi.min(room / slope);
                } else {
                    t_lo = t_lo.max(room / slope);
                }
                if t_hi - t_lo <= tolerance {
                    essential = false;
                    break;
                }
            }
            if essential {
                rows[count] = i;
                count += 1;
            }
        }
        if count < 3 {
            for (i, slot) in rows.iter_mut().enumerate().take(n) {
                *slot = i;
            }
            count = n;
        }
        Self { count, rows }
    }

    pub fn len(&self) -> usize {
        self.count
    }

    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    pub fn as_slice(&self) -> &[usize] {
        &self.rows[..self.count]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::{ActuatorLimits, Input, VehicleParams};

    fn polytope(mu: f64) -> InputPolytope {
        InputPolytope::new(&VehicleParams::default(), &ActuatorLimits::default(), mu, 16)
    }

    #[test]
    fn dropping_the_inessential_rows_keeps_the_set() {
        for mu in [0.2, 0.3, 0.55, 0.8, 0.95, 1.1, 1.5, 2.0] {
            let p = polytope(mu);
            let essential = EssentialRows::of(&p);
            assert!(essential.len() < p.rows(), "mu {mu}: nothing dropped");
            // a dense grid over the box: membership by all rows equals membership by the essential rows
            for i in -120..=120 {
                for j in -160..=60 {
                    let u = Input::new(f64::from(i) * 100.0, f64::from(j) * 100.0);
                    let by_essential = essential.as_slice().iter().all(|&r| {
                        let ([a, b], h) = p.row(r);
                        a * u[0] + b * u[1] <= h
                    });
                    let margin = 1e-6;
                    if by_essential {
                        assert!(
                            p.contains(&u, margin),
                            "mu {mu}: {u:?} inside the essential rows only"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn wet_and_dry_keep_the_facets_below_the_drive_limit() {
        // mu 0.55: the four facets between 45 and 135 degrees lie above Fx = 4 kN, and three box rows are
        // outside the polygon: 16 - 4 + 1 rows remain.
        assert_eq!(EssentialRows::of(&polytope(0.55)).len(), 13);
        // mu 0.95: six facets above the drive limit.
        assert_eq!(EssentialRows::of(&polytope(0.95)).len(), 11);
    }
}
