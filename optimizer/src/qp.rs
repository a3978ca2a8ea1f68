//! The QP's layout (variable and row indices), its fixed sparsity pattern and the routines that write one
//! tick's numbers into it. Variables are deviations from the linearisation point, inputs in kN; see the
//! crate documentation for the full layout.

use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT::{self, NonnegativeConeT, ZeroConeT};
use model::{CostWeights, InputPolytope, Linearization, Trajectory, idx};

use crate::bounds::{CORNER_ROWS, StageBounds};
use crate::config::{Objective, TrackingWeights};
use crate::essential::EssentialRows;

/// States per stage.
pub(crate) const NX: usize = 6;
/// Inputs per stage.
pub(crate) const NU: usize = 2;
/// Slacks `[sigma_s, sigma_d, sigma_vx]`.
pub(crate) const NSLACK: usize = 3;
/// Soft-bound rows per stage: `s` upper, `s` lower, `d` upper, `d` lower, `vx` upper, `vx` lower, then the
/// [`CORNER_ROWS`] heading-aware obstacle rows (on `s`, `d`, `dpsi` and `sigma_d`; an inactive one has zero
/// coefficients but on `d` and a right-hand side of 100 m, which it never reaches).
pub(crate) const BOUND_ROWS: usize = 6 + CORNER_ROWS;
/// Right-hand side of an inactive corner row, m (see `QpData::set_bounds`).
const INACTIVE_CORNER_ROW: f64 = 100.0;
/// The states the corner rows have coefficients on, in their order.
const CORNER_STATES: [usize; 3] = [idx::S, idx::D, idx::DPSI];
/// The QP's input variables are in kN: `u = u_bar + INPUT_SCALE * v`. Forces of ~1e4 N next to states of
/// ~1-10 would otherwise spread the KKT matrix over eight more orders of magnitude.
pub(crate) const INPUT_SCALE: f64 = 1000.0;

/// Entries `(row, column)` of `A_k = dx+/dx` that the controller model can make nonzero, read off
/// `ControllerModel::linearize` (a test checks it over the operating envelope). Entries that vanish at a
/// given point (e.g. curvature terms on a straight road) stay in the pattern as explicit zeros.
pub(crate) const A_PATTERN: [(usize, usize); 21] = [
    (idx::S, idx::S),
    (idx::S, idx::D),
    (idx::S, idx::DPSI),
    (idx::S, idx::VX),
    (idx::S, idx::VY),
    (idx::D, idx::D),
    (idx::D, idx::DPSI),
    (idx::D, idx::VX),
    (idx::D, idx::VY),
    (idx::DPSI, idx::D),
    (idx::DPSI, idx::DPSI),
    (idx::DPSI, idx::PSIDOT),
    (idx::DPSI, idx::VX),
    (idx::DPSI, idx::VY),
    (idx::PSIDOT, idx::PSIDOT),
    (idx::PSIDOT, idx::VX),
    (idx::PSIDOT, idx::VY),
    (idx::VX, idx::VX),
    (idx::VY, idx::PSIDOT),
    (idx::VY, idx::VX),
    (idx::VY, idx::VY),
];

/// Entries `(row, column)` of `B_k = dx+/du` the controller model can make nonzero.
pub(crate) const B_PATTERN: [(usize, usize); 5] = [
    (idx::PSIDOT, idx::FYF),
    (idx::PSIDOT, idx::FX),
    (idx::VX, idx::FX),
    (idx::VY, idx::FYF),
    (idx::VY, idx::FX),
];

/// Rows per stage of the step limit on `Fx` (upper and lower), when it is on.
pub(crate) const STEP_LIMIT_ROWS: usize = 2;

/// Index arithmetic of the QP for a horizon `N` and `input_rows` input rows per stage: the essential rows
/// of the input polytope, then the [`STEP_LIMIT_ROWS`] of the `Fx` step limit when it is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct QpLayout {
    pub horizon: usize,
    pub input_rows: usize,
}

impl QpLayout {
    /// Number of variables `n = 6 (N + 1) + 2 N + 3`.
    pub fn variables(&self) -> usize {
        (NX + NU) * self.horizon + NX + NSLACK
    }
    /// First variable of `x_k` (`k <= N`).
    pub fn x(&self, k: usize) -> usize {
        (NX + NU) * k
    }
    /// First variable of `v_k` (`k < N`), the input deviation in kN.
    pub fn u(&self, k: usize) -> usize {
        (NX + NU) * k + NX
    }
    /// First slack variable.
    pub fn sigma(&self) -> usize {
        (NX + NU) * self.horizon + NX
    }
    /// Equality rows: the initial state and the dynamics, `6 + 6 N`.
    pub fn equality_rows(&self) -> usize {
        NX * (self.horizon + 1)
    }
    /// First row of the dynamics of step `k` (`x_{k+1} = ...`).
    pub fn dynamics_row(&self, k: usize) -> usize {
        NX + NX * k
    }
    /// First row of `H v_k <= ...` at step `k`.
    pub fn input_row(&self, k: usize) -> usize {
        self.equality_rows() + self.input_rows * k
    }
    /// First soft-bound row at step `k` (`k <= N`).
    pub fn bound_row(&self, k: usize) -> usize {
        self.equality_rows() + self.input_rows * self.horizon + BOUND_ROWS * k
    }
    /// First row of `-sigma <= 0`.
    pub fn sigma_row(&self) -> usize {
        self.bound_row(self.horizon + 1)
    }
    /// Number of constraint rows.
    pub fn rows(&self) -> usize {
        self.sigma_row() + NSLACK
    }
    pub fn cones(&self) -> [SupportedConeT<f64>; 2] {
        [
            ZeroConeT(self.equality_rows()),
            NonnegativeConeT(self.rows() - self.equality_rows()),
        ]
    }
}

/// Appends CSC columns whose rows arrive in increasing order; returns the `nzval` index of each entry.
struct CscBuilder {
    colptr: Vec<usize>,
    rowval: Vec<usize>,
    nzval: Vec<f64>,
}

impl CscBuilder {
    fn with_capacity(columns: usize, entries: usize) -> Self {
        let mut colptr = Vec::with_capacity(columns + 1);
        colptr.push(0);
        Self {
            colptr,
            rowval: Vec::with_capacity(entries),
            nzval: Vec::with_capacity(entries),
        }
    }

    fn push(&mut self, row: usize, value: f64) -> usize {
        debug_assert!(
            self.rowval.len() == *self.colptr.last().unwrap_or(&0)
                || self.rowval.last().is_none_or(|&last| last < row),
            "rows must increase within a column"
        );
        self.rowval.push(row);
        self.nzval.push(value);
        self.nzval.len() - 1
    }

    fn end_column(&mut self) {
        self.colptr.push(self.rowval.len());
    }

    fn finish(self, rows: usize) -> CscMatrix<f64> {
        let cols = self.colptr.len() - 1;
        CscMatrix::new(rows, cols, self.colptr, self.rowval, self.nzval)
    }
}

/// The QP data in Clarabel's form `min 1/2 z'Pz + q'z  s.t.  A z + s = b, s in K`, with the `nzval` indices
/// of every entry that changes from tick to tick.
pub(crate) struct QpData {
    pub layout: QpLayout,
    /// Upper triangle of P; diagonal, every diagonal entry stored.
    pub p: CscMatrix<f64>,
    pub q: Vec<f64>,
    pub a: CscMatrix<f64>,
    pub b: Vec<f64>,
    /// `a.nzval` index of `-A_k[A_PATTERN[e]]` at `k * A_PATTERN.len() + e`.
    a_jacobian: Vec<usize>,
    /// `a.nzval` index of `-INPUT_SCALE B_k[B_PATTERN[e]]` at `k * B_PATTERN.len() + e`.
    b_jacobian: Vec<usize>,
    /// `a.nzval` index of `H[i][j]` at stage `k`: `(k * input_rows + i) * NU + j`.
    input_normals: Vec<usize>,
    /// `a.nzval` index of corner row `c`'s coefficient on `CORNER_STATES[j]` at stage `k`:
    /// `(k * CORNER_ROWS + c) * 3 + j`.
    corner_coefs: Vec<usize>,
}

impl QpData {
    /// The pattern for `layout` with every changing entry zero and every constant entry set.
    pub fn new(layout: QpLayout) -> Self {
        let n = layout.variables();
        let m = layout.rows();
        let horizon = layout.horizon;

        let mut p = CscBuilder::with_capacity(n, n);
        for j in 0..n {
            p.push(j, 0.0);
            p.end_column();
        }

        let entries = horizon * (NX + A_PATTERN.len() + B_PATTERN.len() + NU * layout.input_rows)
            + NX
            + (horizon + 1) * (6 * 2 + CORNER_ROWS * (CORNER_STATES.len() + 1))
            + NSLACK;
        let mut a = CscBuilder::with_capacity(n, entries);
        let mut a_jacobian = vec![0; horizon * A_PATTERN.len()];
        let mut b_jacobian = vec![0; horizon * B_PATTERN.len()];
        let mut input_normals = vec![0; horizon * layout.input_rows * NU];
        let mut corner_coefs = vec![0; (horizon + 1) * CORNER_ROWS * CORNER_STATES.len()];

        for k in 0..=horizon {
            // x_k: initial-state row (k = 0) or identity in the previous step's dynamics, then -A_k, then the
            // soft bounds on s, d, vx.
            for i in 0..NX {
                if k == 0 {
                    a.push(i, 1.0);
                } else {
                    a.push(layout.dynamics_row(k - 1) + i, 1.0);
                }
                if k < horizon {
                    for (e, &(r, c)) in A_PATTERN.iter().enumerate() {
                        if c == i {
                            a_jacobian[k * A_PATTERN.len() + e] = a.push(layout.dynamics_row(k) + r, 0.0);
                        }
                    }
                }
                let bound = layout.bound_row(k);
                let family = match i {
                    idx::S => Some(0),
                    idx::D => Some(1),
                    idx::VX => Some(2),
                    _ => None,
                };
                if let Some(f) = family {
                    a.push(bound + 2 * f, 1.0);
                    a.push(bound + 2 * f + 1, -1.0);
                }
                if let Some(j) = CORNER_STATES.iter().position(|&c| c == i) {
                    for c in 0..CORNER_ROWS {
                        corner_coefs[(k * CORNER_ROWS + c) * CORNER_STATES.len() + j] =
                            a.push(bound + 6 + c, 0.0);
                    }
                }
                a.end_column();
            }
            if k == horizon {
                break;
            }
            // v_k: -B_k in the dynamics, then H.
            for j in 0..NU {
                for (e, &(r, c)) in B_PATTERN.iter().enumerate() {
                    if c == j {
                        b_jacobian[k * B_PATTERN.len() + e] = a.push(layout.dynamics_row(k) + r, 0.0);
                    }
                }
                for i in 0..layout.input_rows {
                    input_normals[(k * layout.input_rows + i) * NU + j] =
                        a.push(layout.input_row(k) + i, 0.0);
                }
                a.end_column();
            }
        }
        // sigma_f relaxes both bounds of family f at every step and is itself >= 0.
        for f in 0..NSLACK {
            for k in 0..=horizon {
                let bound = layout.bound_row(k);
                a.push(bound + 2 * f, -1.0);
                a.push(bound + 2 * f + 1, -1.0);
                if f == 1 {
                    // the corner rows are lateral: softened by sigma_d
                    for c in 0..CORNER_ROWS {
                        a.push(bound + 6 + c, -1.0);
                    }
                }
            }
            a.push(layout.sigma_row() + f, -1.0);
            a.end_column();
        }

        Self {
            layout,
            p: p.finish(n),
            q: vec![0.0; n],
            a: a.finish(m),
            b: vec![0.0; m],
            a_jacobian,
            b_jacobian,
            input_normals,
            corner_coefs,
        }
    }

    /// Dynamics of step `k` linearised at `(x_bar_k, u_bar_k)`:
    /// `dx_{k+1} - A_k dx_k - B_k INPUT_SCALE v_k = f(x_bar_k, u_bar_k) - x_bar_{k+1}`.
    pub fn set_dynamics(&mut self, k: usize, lin: &Linearization, x_bar_next: &[f64; 6]) {
        let base = k * A_PATTERN.len();
        for (e, &(r, c)) in A_PATTERN.iter().enumerate() {
            self.a.nzval[self.a_jacobian[base + e]] = -lin.a[(r, c)];
        }
        let base = k * B_PATTERN.len();
        for (e, &(r, c)) in B_PATTERN.iter().enumerate() {
            self.a.nzval[self.b_jacobian[base + e]] = -INPUT_SCALE * lin.b[(r, c)];
        }
        let row = self.layout.dynamics_row(k);
        for (i, (b, next)) in self.b[row..row + NX].iter_mut().zip(x_bar_next).enumerate() {
            *b = lin.next[i] - next;
        }
    }

    /// `H (u_bar_k + INPUT_SCALE v_k) <= h` over the essential rows, written as
    /// `H v_k <= (h - H u_bar_k) / INPUT_SCALE` (kN), then, with `fx_step_limit` (N), the step limit
    /// `|INPUT_SCALE v_k[Fx]| <= fx_step_limit` in the remaining [`STEP_LIMIT_ROWS`] rows of the stage.
    pub fn set_input_constraints(
        &mut self,
        k: usize,
        polytope: &InputPolytope,
        essential: &EssentialRows,
        u_bar: &[f64; 2],
        fx_step_limit: Option<f64>,
    ) {
        let rows = self.layout.input_rows;
        let first = self.layout.input_row(k);
        debug_assert_eq!(
            essential.len() + fx_step_limit.map_or(0, |_| STEP_LIMIT_ROWS),
            rows
        );
        let mut write = |i: usize, normal: [f64; 2], rhs: f64| {
            let base = (k * rows + i) * NU;
            self.a.nzval[self.input_normals[base]] = normal[0];
            self.a.nzval[self.input_normals[base + 1]] = normal[1];
            self.b[first + i] = rhs;
        };
        for (i, &row) in essential.as_slice().iter().enumerate() {
            let (normal, offset) = polytope.row(row);
            write(
                i,
                normal,
                (offset - normal[0] * u_bar[0] - normal[1] * u_bar[1]) / INPUT_SCALE,
            );
        }
        if let Some(limit) = fx_step_limit {
            let n = essential.len();
            write(n, [0.0, 1.0], limit / INPUT_SCALE);
            write(n + 1, [0.0, -1.0], limit / INPUT_SCALE);
        }
    }

    /// Soft bounds at step `k` relative to the linearisation point `x_bar_k`.
    pub fn set_bounds(&mut self, k: usize, bounds: &StageBounds, x_bar: &[f64; 6]) {
        let row = self.layout.bound_row(k);
        let pairs = [
            (bounds.s, x_bar[idx::S]),
            (bounds.d, x_bar[idx::D]),
            (bounds.vx, x_bar[idx::VX]),
        ];
        for (f, ([lo, hi], centre)) in pairs.into_iter().enumerate() {
            self.b[row + 2 * f] = hi - centre;
            self.b[row + 2 * f + 1] = centre - lo;
        }
        for (c, corner) in bounds.corners.iter().enumerate() {
            // The row is linearised at the bound's centre, which is the linearisation point x_bar.
            let shift: f64 = CORNER_STATES
                .iter()
                .enumerate()
                .map(|(j, &i)| corner.coef[j] * (x_bar[i] - corner.centre[j]))
                .sum();
            // An inactive row is `dx_d - sigma_d <= INACTIVE_CORNER_ROW`, never binding (the d window keeps
            // |dx_d| within a few metres) and, unlike a zero row, of the scale of an active one, so that
            // Clarabel's equilibration, computed when the solver is built, suits the rows whether an obstacle
            // is in reach then or only later (a zero row at build time moved the solution of an updated
            // solver by 5e-6 from a fresh one's).
            for j in 0..CORNER_STATES.len() {
                let at = self.corner_coefs[(k * CORNER_ROWS + c) * CORNER_STATES.len() + j];
                self.a.nzval[at] = if corner.active {
                    corner.coef[j]
                } else if CORNER_STATES[j] == idx::D {
                    1.0
                } else {
                    0.0
                };
            }
            self.b[row + 6 + c] = if corner.active {
                corner.upper - shift
            } else {
                INACTIVE_CORNER_ROW
            };
        }
    }

    /// The initial-state rows `dx_0 = x_0 - x_bar_0`.
    pub fn set_initial_state(&mut self, x0: &[f64; 6], x_bar_0: &[f64; 6]) {
        for i in 0..NX {
            self.b[i] = x0[i] - x_bar_0[i];
        }
    }

    /// P's diagonal for `objective` (P does not depend on the linearisation point), plus `proximal` on every
    /// state and input variable (the SQP's Levenberg-Marquardt damping; 0 for an RTI step).
    pub fn set_hessian(
        &mut self,
        objective: Objective,
        weights: &CostWeights,
        tracking: &TrackingWeights,
        proximal: f64,
    ) {
        let layout = self.layout;
        let diag = &mut self.p.nzval;
        for k in 0..=layout.horizon {
            let (x, u) = stage_hessian(objective, weights, tracking, proximal, k, layout.horizon);
            diag[layout.x(k)..layout.x(k) + NX].copy_from_slice(&x);
            if k < layout.horizon {
                diag[layout.u(k)..layout.u(k) + NU].copy_from_slice(&u);
            }
        }
        diag[layout.sigma()..layout.sigma() + NSLACK].copy_from_slice(&slack_hessian(weights));
    }

    /// The linear term: the gradient of the objective at the linearisation point `point`, with `reference`
    /// the trajectory tracked by [`Objective::TrackWarmStart`] and `s_ref` the cost's reference arc length.
    pub fn set_gradient(
        &mut self,
        objective: Objective,
        weights: &CostWeights,
        tracking: &TrackingWeights,
        point: &Trajectory,
        reference: &Trajectory,
        s_ref: f64,
    ) {
        let layout = self.layout;
        for k in 0..=layout.horizon {
            let (x, u) = stage_gradient(
                objective,
                weights,
                tracking,
                point,
                reference,
                s_ref,
                k,
                layout.horizon,
            );
            self.q[layout.x(k)..layout.x(k) + NX].copy_from_slice(&x);
            if k < layout.horizon {
                self.q[layout.u(k)..layout.u(k) + NU].copy_from_slice(&u);
            }
        }
        self.q[layout.sigma()..layout.sigma() + NSLACK].copy_from_slice(&weights.slack_linear);
        // The sigma >= 0 rows never change; set them here so a fresh pattern is complete after one tick.
        let row = layout.sigma_row();
        self.b[row..row + NSLACK].fill(0.0);
    }
}

/// The Hessian's diagonal at stage `k` of a horizon `horizon`: on `dx_k` (6) and on `v_k` (2, kN; unused at
/// `k = N`), for `objective`, plus `proximal` on every state and input (the SQP's Levenberg-Marquardt
/// damping; 0 in an RTI step). The objective is `1/2 z'Pz + q'z`, so a weight `w` enters as `2 w`.
pub(crate) fn stage_hessian(
    objective: Objective,
    weights: &CostWeights,
    tracking: &TrackingWeights,
    proximal: f64,
    k: usize,
    horizon: usize,
) -> ([f64; NX], [f64; NU]) {
    let (wx, wu) = match objective {
        Objective::MinimizeCost if k < horizon => (&weights.q, &weights.r),
        Objective::MinimizeCost => (&weights.qf, &weights.r),
        Objective::TrackWarmStart => (&tracking.q, &tracking.r),
    };
    let mut x = [0.0; NX];
    for i in 0..NX {
        x[i] = 2.0 * wx[i] + proximal;
    }
    let mut u = [0.0; NU];
    if k < horizon {
        for j in 0..NU {
            u[j] = 2.0 * wu[j] * INPUT_SCALE * INPUT_SCALE + proximal;
        }
    }
    (x, u)
}

/// The slacks' Hessian diagonal `2 beta`.
pub(crate) fn slack_hessian(weights: &CostWeights) -> [f64; NSLACK] {
    weights.slack_quadratic.map(|b| 2.0 * b)
}

/// The objective's gradient at stage `k` at the linearisation point `point`: on `dx_k` and on `v_k` (kN;
/// unused at `k = N`).
#[allow(clippy::too_many_arguments)]
pub(crate) fn stage_gradient(
    objective: Objective,
    weights: &CostWeights,
    tracking: &TrackingWeights,
    point: &Trajectory,
    reference: &Trajectory,
    s_ref: f64,
    k: usize,
    horizon: usize,
) -> ([f64; NX], [f64; NU]) {
    let x_bar = &point.states[k];
    let (target, wx, wu) = match objective {
        Objective::MinimizeCost => {
            let wx = if k < horizon { &weights.q } else { &weights.qf };
            ([s_ref, 0.0, 0.0, 0.0, 0.0, 0.0], wx, &weights.r)
        }
        Objective::TrackWarmStart => (reference.states[k], &tracking.q, &tracking.r),
    };
    let mut x = [0.0; NX];
    for i in 0..NX {
        x[i] = 2.0 * wx[i] * (x_bar[i] - target[i]);
    }
    let mut u = [0.0; NU];
    if k < horizon {
        let u_bar = &point.inputs[k];
        let u_target = match objective {
            Objective::MinimizeCost => [0.0, 0.0],
            Objective::TrackWarmStart => reference.inputs[k],
        };
        for j in 0..NU {
            u[j] = 2.0 * wu[j] * (u_bar[j] - u_target[j]) * INPUT_SCALE;
        }
    }
    (x, u)
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::{ControllerModel, Input, State, VehicleParams};

    /// The fixed pattern drops every entry outside A_PATTERN and B_PATTERN, so the model must never make
    /// one nonzero: checked over speeds from standstill to 30 m/s, both tyre regimes, braking to the friction
    /// limit, curvature of both signs and large headings.
    #[test]
    fn the_pattern_covers_every_entry_the_model_can_make_nonzero() {
        let model = ControllerModel::new(VehicleParams::default(), 0.1);
        let mut checked = 0;
        for &vx in &[0.0, 0.5, 1.0, 3.0, 15.0, 30.0] {
            for &vy in &[-2.0, -0.05, 0.0, 0.3] {
                for &r in &[-0.8, 0.0, 0.2] {
                    for &(d, dpsi) in &[(0.0, 0.0), (2.5, 0.4), (-3.0, -0.7)] {
                        for &kappa in &[0.0, 0.025, -0.01] {
                            for &u in &[
                                [0.0, 0.0],
                                [6000.0, -14_000.0],
                                [-3000.0, 4000.0],
                                [100.0, -8093.0],
                            ] {
                                for &mu in &[0.3, 0.55, 1.0] {
                                    let x = State::new(12.0, d, dpsi, r, vx, vy);
                                    let lin = model.linearize(&x, &Input::from(u), mu, kappa);
                                    for i in 0..NX {
                                        for j in 0..NX {
                                            if !A_PATTERN.contains(&(i, j)) {
                                                assert_eq!(lin.a[(i, j)], 0.0, "A[{i},{j}] at {x:?} {u:?}");
                                            }
                                        }
                                        for j in 0..NU {
                                            if !B_PATTERN.contains(&(i, j)) {
                                                assert_eq!(lin.b[(i, j)], 0.0, "B[{i},{j}] at {x:?} {u:?}");
                                            }
                                        }
                                    }
                                    checked += 1;
                                }
                            }
                        }
                    }
                }
            }
        }
        assert_eq!(checked, 6 * 4 * 3 * 3 * 3 * 4 * 3);
    }

    #[test]
    fn layout_indices_tile_the_variables_and_rows() {
        let layout = QpLayout {
            horizon: 3,
            input_rows: 20,
        };
        assert_eq!(layout.x(3) + NX, layout.sigma());
        assert_eq!(layout.variables(), 6 * 4 + 2 * 3 + 3);
        assert_eq!(layout.dynamics_row(2) + NX, layout.equality_rows());
        assert_eq!(layout.input_row(3), layout.bound_row(0));
        // equality, input rows, 6 window rows and 2 corner rows per stage, sigma >= 0
        assert_eq!(layout.rows(), 24 + 60 + 4 * 8 + 3);
        let cones: usize = layout
            .cones()
            .iter()
            .map(|c| match c {
                ZeroConeT(n) | NonnegativeConeT(n) => *n,
                _ => unreachable!("the QP uses only zero and nonnegative cones"),
            })
            .sum();
        assert_eq!(cones, layout.rows());
    }

    #[test]
    fn the_pattern_is_a_valid_csc_matrix_with_every_entry_mapped_once() {
        let layout = QpLayout {
            horizon: 4,
            input_rows: 20,
        };
        let qp = QpData::new(layout);
        assert!(qp.a.check_format().is_ok());
        assert!(qp.p.check_format().is_ok());
        assert_eq!(qp.p.nnz(), layout.variables());
        let mut seen = vec![false; qp.a.nnz()];
        for &i in qp
            .a_jacobian
            .iter()
            .chain(&qp.b_jacobian)
            .chain(&qp.input_normals)
        {
            assert!(!seen[i], "nzval index {i} mapped twice");
            seen[i] = true;
        }
        let mapped = seen.iter().filter(|s| **s).count();
        assert_eq!(mapped, 4 * (21 + 5 + 40));
    }
}
