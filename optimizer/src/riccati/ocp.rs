//! The optimal-control QP in the stage-wise form the Riccati interior point solves:
//!
//! ```text
//! min  sum_{k<=N} 1/2 x_k' diag(q_k) x_k + gx_k' x_k  +  sum_{k<N} 1/2 u_k' diag(r_k) u_k + gu_k' u_k
//!      + 1/2 sigma' diag(beta) sigma + l' sigma
//! s.t. x_0 = x0 (fixed)
//!      x_{k+1} = A_k x_k + B_k u_k + c_k                      k = 0..N-1
//!      lb_i <= C_i x_k + D_i u_k <= ub_i   (- sigma_f on both sides when row i is softened by slack f)
//!      sigma >= 0
//! ```
//!
//! with `NX = 6` states, `NU = 2` inputs and `NS = 3` slacks shared by the whole horizon. Each stage holds
//! up to `row_capacity` general rows (HPIPM's `lg <= C x + D u <= ug`); a bound of a row may be infinite (that
//! side is then absent), and a row is either hard or softened by one of the three slacks. Box bounds on a
//! single state or input are rows with one nonzero coefficient: the solver keeps the nonzero pattern of every
//! row, so such a row costs one multiply-add instead of a dense row of eight.

use nalgebra::{Matrix6, Matrix6x2, SMatrix, Vector2, Vector3, Vector6};

/// States per stage.
pub const NX: usize = 6;
/// Inputs per stage.
pub const NU: usize = 2;
/// Horizon-wide slacks.
pub const NS: usize = 3;
/// States and inputs of a stage, `[x; u]`.
pub const NXU: usize = NX + NU;

pub type Matrix6x3 = SMatrix<f64, NX, NS>;
pub type Matrix2x3 = SMatrix<f64, NU, NS>;

/// One general stage row `lower <= coef' [x_k; u_k] <= upper`, optionally softened by a slack.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// Coefficients on `[x_k (6); u_k (2)]`.
    pub coef: [f64; NXU],
    /// Lower bound; `-inf` for none.
    pub lower: f64,
    /// Upper bound; `+inf` for none.
    pub upper: f64,
    /// The slack `sigma_f` (`f < NS`) that relaxes both bounds (`coef' z - sigma_f <= upper`,
    /// `coef' z + sigma_f >= lower`), or `None` for a hard row.
    pub slack: Option<usize>,
    /// Indices of the nonzero coefficients (the first `nnz`).
    pub(crate) nz: [u8; NXU],
    pub(crate) nnz: u8,
}

impl Row {
    /// A row with the nonzero pattern of `coef` recorded.
    pub fn new(coef: [f64; NXU], lower: f64, upper: f64, slack: Option<usize>) -> Self {
        let mut nz = [0u8; NXU];
        let mut nnz = 0u8;
        for (j, &c) in coef.iter().enumerate() {
            // A NaN coefficient is kept in the pattern so validation sees it.
            if c != 0.0 {
                nz[usize::from(nnz)] = j as u8;
                nnz += 1;
            }
        }
        Self {
            coef,
            lower,
            upper,
            slack,
            nz,
            nnz,
        }
    }

    /// A row on one state `x[i]` (`i < NX`) or input `u[i - NX]`.
    pub fn single(i: usize, lower: f64, upper: f64, slack: Option<usize>) -> Self {
        let mut coef = [0.0; NXU];
        coef[i] = 1.0;
        Self::new(coef, lower, upper, slack)
    }
}

impl Default for Row {
    fn default() -> Self {
        Self::new([0.0; NXU], f64::NEG_INFINITY, f64::INFINITY, None)
    }
}

/// Why a QP cannot be solved as given.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpDataError {
    /// A number is NaN or infinite where it must be finite (bounds may be infinite, never NaN).
    NonFinite,
    /// A cost weight is negative (the cost is not convex).
    Indefinite,
    /// A row or stage index outside the sizes the problem was built for, or an input coefficient at the
    /// terminal stage, which has no input.
    Size,
}

/// The data of one QP, sized once for a horizon and a row capacity per stage.
#[derive(Debug, Clone)]
pub struct OcpQp {
    horizon: usize,
    row_capacity: usize,
    /// `A_k`, `B_k`, `c_k` for `k < N`.
    pub a: Vec<Matrix6<f64>>,
    pub b: Vec<Matrix6x2<f64>>,
    pub c: Vec<Vector6<f64>>,
    /// Diagonal state weights and linear terms, `k <= N`.
    pub q: Vec<Vector6<f64>>,
    pub gx: Vec<Vector6<f64>>,
    /// Diagonal input weights and linear terms, `k < N`.
    pub r: Vec<Vector2<f64>>,
    pub gu: Vec<Vector2<f64>>,
    /// Diagonal slack weights `beta` and linear slack weights `l`.
    pub slack_quadratic: Vector3<f64>,
    pub slack_linear: Vector3<f64>,
    /// The fixed initial state `x_0`.
    pub x0: Vector6<f64>,
    rows: Vec<Row>,
    row_count: Vec<usize>,
}

impl OcpQp {
    /// Zero data (no rows) for horizon `horizon` (at least 1) and at most `row_capacity` rows per stage.
    pub fn new(horizon: usize, row_capacity: usize) -> Self {
        let horizon = horizon.max(1);
        Self {
            horizon,
            row_capacity,
            a: vec![Matrix6::identity(); horizon],
            b: vec![Matrix6x2::zeros(); horizon],
            c: vec![Vector6::zeros(); horizon],
            q: vec![Vector6::zeros(); horizon + 1],
            gx: vec![Vector6::zeros(); horizon + 1],
            r: vec![Vector2::repeat(1.0); horizon],
            gu: vec![Vector2::zeros(); horizon],
            slack_quadratic: Vector3::zeros(),
            slack_linear: Vector3::zeros(),
            x0: Vector6::zeros(),
            rows: vec![Row::default(); (horizon + 1) * row_capacity],
            row_count: vec![0; horizon + 1],
        }
    }

    pub fn horizon(&self) -> usize {
        self.horizon
    }

    pub fn row_capacity(&self) -> usize {
        self.row_capacity
    }

    /// Number of rows in use at stage `k`.
    #[inline]
    pub fn row_count(&self, k: usize) -> usize {
        self.row_count[k]
    }

    /// The rows of stage `k`.
    #[inline]
    pub fn rows(&self, k: usize) -> &[Row] {
        let first = k * self.row_capacity;
        &self.rows[first..first + self.row_count[k]]
    }

    /// Use `count` rows at stage `k` (rows beyond the previous count are left as they were: set them).
    pub fn set_row_count(&mut self, k: usize, count: usize) -> Result<(), QpDataError> {
        if k > self.horizon || count > self.row_capacity {
            return Err(QpDataError::Size);
        }
        self.row_count[k] = count;
        Ok(())
    }

    /// Write row `i` of stage `k` (within the capacity; counted once `set_row_count` covers it).
    pub fn set_row(&mut self, k: usize, i: usize, row: Row) -> Result<(), QpDataError> {
        if k > self.horizon || i >= self.row_capacity || row.slack.is_some_and(|f| f >= NS) {
            return Err(QpDataError::Size);
        }
        if k == self.horizon && row.coef[NX..].iter().any(|&c| c != 0.0) {
            return Err(QpDataError::Size);
        }
        self.rows[k * self.row_capacity + i] = row;
        Ok(())
    }

    /// Check every number: finite data, bounds not NaN, convex cost.
    pub fn validate(&self) -> Result<(), QpDataError> {
        let finite = |s: &[f64]| s.iter().all(|v| v.is_finite());
        let n = self.horizon;
        for k in 0..n {
            if !finite(self.a[k].as_slice())
                || !finite(self.b[k].as_slice())
                || !finite(self.c[k].as_slice())
                || !finite(self.r[k].as_slice())
                || !finite(self.gu[k].as_slice())
            {
                return Err(QpDataError::NonFinite);
            }
            if self.r[k].iter().any(|&w| w < 0.0) {
                return Err(QpDataError::Indefinite);
            }
        }
        for k in 0..=n {
            if !finite(self.q[k].as_slice()) || !finite(self.gx[k].as_slice()) {
                return Err(QpDataError::NonFinite);
            }
            if self.q[k].iter().any(|&w| w < 0.0) {
                return Err(QpDataError::Indefinite);
            }
            for row in self.rows(k) {
                if !finite(&row.coef) || row.lower.is_nan() || row.upper.is_nan() {
                    return Err(QpDataError::NonFinite);
                }
                if row.lower == f64::INFINITY || row.upper == f64::NEG_INFINITY {
                    return Err(QpDataError::NonFinite);
                }
            }
        }
        if !finite(self.slack_quadratic.as_slice())
            || !finite(self.slack_linear.as_slice())
            || !finite(self.x0.as_slice())
        {
            return Err(QpDataError::NonFinite);
        }
        if self.slack_quadratic.iter().any(|&w| w < 0.0) {
            return Err(QpDataError::Indefinite);
        }
        Ok(())
    }

    /// The objective at `(x, u, sigma)`, without constants.
    pub fn objective(&self, x: &[Vector6<f64>], u: &[Vector2<f64>], sigma: &Vector3<f64>) -> f64 {
        let mut f = 0.0;
        for k in 0..=self.horizon {
            f += 0.5 * x[k].dot(&self.q[k].component_mul(&x[k])) + self.gx[k].dot(&x[k]);
        }
        for k in 0..self.horizon {
            f += 0.5 * u[k].dot(&self.r[k].component_mul(&u[k])) + self.gu[k].dot(&u[k]);
        }
        f + 0.5 * sigma.dot(&self.slack_quadratic.component_mul(sigma)) + self.slack_linear.dot(sigma)
    }
}
