//! The structured solver: a primal-dual interior point (Mehrotra predictor-corrector) whose Newton systems
//! are solved by a Riccati recursion over the stages, as HPIPM does.
//!
//! # The problem
//!
//! [`OcpQp`] holds the QP stage by stage: dynamics `x_{k+1} = A_k x_k + B_k u_k + c_k` from a fixed `x_0`,
//! a diagonal cost, and up to `row_capacity` general rows per stage `lb <= C x_k + D u_k <= ub` ([`Row`]),
//! each hard or softened by one of the three horizon-wide slacks `sigma >= 0` (`C x + D u - sigma_f <= ub`,
//! `C x + D u + sigma_f >= lb`). The optimizer's QP maps onto it as: the essential rows of `U(mu)` are hard
//! rows in `u` (`D` = the normal, upper bound only), the `Fx` step limit is one two-sided hard row on `Fx`,
//! and the soft `s`, `d`, `vx` windows are two-sided rows on one state each, softened by `sigma_s`,
//! `sigma_d`, `sigma_vx`. Rows in `(s, d, dpsi)` (a heading-aware obstacle row) are rows with three
//! nonzero coefficients: nothing in the solver changes for them. When a solve starts the rows are sorted
//! by kind ([`ipm`]): hard rows on the inputs only and two-sided rows on one variable are kept as pairs of
//! sides (two per SIMD instruction), everything else as general rows with dense coefficients.
//!
//! # One iteration
//!
//! With `t`, `lambda` the slack and multiplier of every inequality side and `W = Lambda / T`, the Newton
//! system reduces (eliminating `dt`, `dlambda`) to an equality-constrained LQ problem in `(dx, du,
//! dsigma)`: per stage the Hessian `H_k + G_k' W G_k` (8 x 8, states and inputs), a cross term with the
//! slacks `G_k,xu' W G_k,sigma` (8 x 3), and for the slacks a diagonal. It is solved by a backward Riccati
//! recursion on the value function
//!
//! ```text
//! V_k(x, sigma) = 1/2 x'P_k x + x'(p_k + M_k sigma) + 1/2 sigma'W_k sigma + w_k'sigma
//! ```
//!
//! (`P_k` 6 x 6, `M_k` 6 x 3, `W_k` 3 x 3): each stage minimises over `u_k` (a 2 x 2 positive definite
//! pivot `R + B'PB + ...`), giving `du_k = K_k dx_k + k_k + K^sigma_k dsigma`. At stage 0 (`dx_0 = 0`:
//! `x_0` is fixed) the recursion leaves `1/2 sigma'(S + W_0) sigma + (s + w_0)'sigma`, a 3 x 3 system, the
//! Schur complement of the slacks: solved by Cholesky, then one forward sweep gives `du`, `dx` and the
//! multipliers of the dynamics. The matrix part of the recursion (`P`, `M`, `W`, gains) is factored once
//! per iteration and used for both the predictor and the corrector right-hand side.
//!
//! Slacks: eliminated by this 3 x 3 Schur complement carried through the recursion, not appended to the
//! state. Appending them (`sigma_{k+1} = sigma_k`, 9 states) keeps the recursion banded too, but makes
//! every stage's products 9 x 9 instead of 6 x 6 (about (9/6)^3 = 3.4 times the flops of the dominant
//! `A'PA`), while the Schur form adds only the 6 x 3 `M_k` and 2 x 3 `K^sigma_k` updates per stage and
//! one 3 x 3 Cholesky per iteration; the value function above is exactly what the augmented recursion would
//! compute, without the identity dynamics of `sigma`.
//!
//! Dense blocks: the data come in as nalgebra `SMatrix` of sizes fixed at compile time (6 x 6, 6 x 2);
//! inside, the stage products run on columns of two-lane pairs (`lanes`: SSE2, part of the x86-64
//! baseline, chosen at compile time; two scalars elsewhere; never fused), straight-line code with no
//! runtime CPU dispatch and the same bits on any machine. faer is not used (measured: crate
//! documentation).
//!
//! Polish ([`IpmSettings::polish`]): after the interior point, regularised and refined Newton steps on the
//! QP with the active sides as equalities (see [`Ipm`]'s `polish`), for solutions accurate along the
//! nearly flat directions of the objective (the converged SQP, the agreement test).
//!
//! Every buffer is sized when the solver is built for a horizon ([`OcpQp::new`], [`Ipm::new`]); a solve
//! allocates nothing.

pub mod ipm;
mod lanes;
pub mod ocp;

pub use ipm::{Ipm, IpmInfo, IpmSettings, IpmStatus, IpmTimings};
pub use ocp::{NS, NU, NX, OcpQp, QpDataError, Row};

use model::polytope::BOX_ROWS;
use model::{CostWeights, InputPolytope, Linearization, Trajectory, idx};

use crate::bounds::{CORNER_ROWS, StageBounds};
use crate::config::{Objective, QpSolverKind, RiccatiSettings, TrackingWeights};
use crate::essential::EssentialRows;
use crate::outcome::QpStatus;
use crate::qp::{INPUT_SCALE, QpLayout, slack_hessian, stage_gradient, stage_hessian};
use crate::solver::{Precision, QpSolver, SolveReport};

/// Rows per stage before the input rows: the soft windows on `s`, `d` and `vx`.
const BOUND_ROWS: usize = 3;
/// The states the soft windows bound, in slack order.
const BOUNDED_STATES: [usize; 3] = [idx::S, idx::D, idx::VX];

/// The optimizer's QP on the Riccati interior point.
pub(crate) struct RiccatiQp {
    layout: QpLayout,
    qp: OcpQp,
    ipm: Ipm,
    rti: IpmSettings,
    settings: IpmSettings,
    /// Per stage, the row count after the input rows (where the corner rows go).
    input_end: Vec<usize>,
}

impl RiccatiQp {
    /// Sized for `layout`'s horizon and for `input_facets` facets of `U1(mu)`: every row `U(mu)` can have,
    /// plus the step limit, fits without reallocation.
    pub fn new(layout: QpLayout, input_facets: usize, settings: &RiccatiSettings) -> Self {
        let capacity = BOUND_ROWS + (input_facets + BOX_ROWS).max(layout.input_rows) + 1 + CORNER_ROWS;
        let rti = *settings;
        Self {
            layout,
            qp: OcpQp::new(layout.horizon, capacity),
            ipm: Ipm::new(layout.horizon, capacity),
            rti,
            settings: rti,
            input_end: vec![BOUND_ROWS; layout.horizon + 1],
        }
    }
}

impl QpSolver for RiccatiQp {
    fn kind(&self) -> QpSolverKind {
        QpSolverKind::Riccati
    }

    fn layout(&self) -> QpLayout {
        self.layout
    }

    fn relayout(&mut self, layout: QpLayout) {
        self.layout = layout;
        let needed = BOUND_ROWS + layout.input_rows + CORNER_ROWS;
        self.input_end.resize(layout.horizon + 1, BOUND_ROWS);
        if needed > self.qp.row_capacity() {
            // A polytope with more rows than the configured facets: grow once (the data are rewritten
            // by the next preparation anyway).
            let mut grown = OcpQp::new(layout.horizon, needed);
            grown.q.clone_from(&self.qp.q);
            grown.r.clone_from(&self.qp.r);
            grown.slack_quadratic = self.qp.slack_quadratic;
            self.qp = grown;
            self.ipm = Ipm::new(layout.horizon, needed);
        }
    }

    fn set_hessian(
        &mut self,
        objective: Objective,
        weights: &CostWeights,
        tracking: &TrackingWeights,
        proximal: f64,
    ) {
        let n = self.layout.horizon;
        for k in 0..=n {
            let (x, u) = stage_hessian(objective, weights, tracking, proximal, k, n);
            self.qp.q[k] = x.into();
            if k < n {
                self.qp.r[k] = u.into();
            }
        }
        self.qp.slack_quadratic = slack_hessian(weights).into();
    }

    fn set_dynamics(&mut self, k: usize, lin: &Linearization, x_bar_next: &[f64; 6]) {
        self.qp.a[k] = lin.a;
        self.qp.b[k] = lin.b * INPUT_SCALE;
        for i in 0..NX {
            self.qp.c[k][i] = lin.next[i] - x_bar_next[i];
        }
    }

    fn set_input_constraints(
        &mut self,
        k: usize,
        polytope: &InputPolytope,
        essential: &EssentialRows,
        u_bar: &[f64; 2],
        fx_step_limit: Option<f64>,
    ) {
        let mut i = BOUND_ROWS;
        for &r in essential.as_slice() {
            let (normal, offset) = polytope.row(r);
            let upper = (offset - normal[0] * u_bar[0] - normal[1] * u_bar[1]) / INPUT_SCALE;
            let mut coef = [0.0; ocp::NXU];
            coef[NX] = normal[0];
            coef[NX + 1] = normal[1];
            // Within the capacity by construction; a refusal leaves the row out, and the count below then
            // covers a stale row only if the capacity check failed, which relayout rules out.
            let _ = self
                .qp
                .set_row(k, i, Row::new(coef, f64::NEG_INFINITY, upper, None));
            i += 1;
        }
        if let Some(limit) = fx_step_limit {
            let limit = limit / INPUT_SCALE;
            let _ = self
                .qp
                .set_row(k, i, Row::single(NX + idx::FX, -limit, limit, None));
            i += 1;
        }
        // More rows than the capacity (impossible after relayout) would be refused here; the solve then
        // reports the size error as invalid input.
        if self.qp.set_row_count(k, i).is_err() {
            let _ = self.qp.set_row_count(k, 0);
        }
        self.input_end[k] = i;
    }

    fn set_bounds(&mut self, k: usize, bounds: &StageBounds, x_bar: &[f64; 6]) {
        let windows = [bounds.s, bounds.d, bounds.vx];
        for (f, ([lo, hi], &state)) in windows.into_iter().zip(&BOUNDED_STATES).enumerate() {
            let centre = x_bar[state];
            let _ = self
                .qp
                .set_row(k, f, Row::single(state, lo - centre, hi - centre, Some(f)));
        }
        // The active heading-aware obstacle rows after the input rows (an inactive one is left out).
        let mut i = if k == self.layout.horizon {
            BOUND_ROWS
        } else {
            self.input_end[k]
        };
        for corner in bounds.corners.iter().filter(|c| c.active) {
            let mut coef = [0.0; ocp::NXU];
            let mut shift = 0.0;
            for (j, &state) in [idx::S, idx::D, idx::DPSI].iter().enumerate() {
                coef[state] = corner.coef[j];
                shift += corner.coef[j] * (x_bar[state] - corner.centre[j]);
            }
            let row = Row::new(coef, f64::NEG_INFINITY, corner.upper - shift, Some(1));
            if self.qp.set_row(k, i, row).is_ok() {
                i += 1;
            }
        }
        if self.qp.set_row_count(k, i).is_err() {
            let _ = self.qp.set_row_count(k, 0);
        }
    }

    fn set_gradient(
        &mut self,
        objective: Objective,
        weights: &CostWeights,
        tracking: &TrackingWeights,
        point: &Trajectory,
        reference: &Trajectory,
        s_ref: f64,
    ) {
        let n = self.layout.horizon;
        for k in 0..=n {
            let (x, u) = stage_gradient(objective, weights, tracking, point, reference, s_ref, k, n);
            self.qp.gx[k] = x.into();
            if k < n {
                self.qp.gu[k] = u.into();
            }
        }
        self.qp.slack_linear = weights.slack_linear.into();
    }

    fn finish_prepare(&mut self) -> Result<(), String> {
        Ok(())
    }

    fn set_initial_state(&mut self, x0: &[f64; 6], x_bar_0: &[f64; 6]) {
        for i in 0..NX {
            self.qp.x0[i] = x0[i] - x_bar_0[i];
        }
    }

    fn build(&mut self) -> Result<(), String> {
        Ok(())
    }

    fn set_precision(&mut self, precision: Precision) -> Result<(), String> {
        self.settings = match precision {
            Precision::Rti => self.rti,
            // Tight, but within what the last iterations' conditioning allows (at 1e-10 the ill-conditioned
            // final steps spoil the stationarity residual before the gap gets there).
            // and polished on the active set: the SQP's fixed-point test compares successive QP solutions,
            // which the interior point alone leaves uncertain along nearly flat directions.
            Precision::Sqp => IpmSettings {
                tol_gap_abs: 1e-9,
                tol_gap_rel: 1e-9,
                tol_feas: 1e-9,
                max_iter: self.rti.max_iter.max(100),
                polish: true,
                ..self.rti
            },
        };
        Ok(())
    }

    fn solve(&mut self) -> SolveReport {
        let info = self.ipm.solve(&self.qp, &self.settings);
        SolveReport {
            status: Some(match info.status {
                IpmStatus::Solved => QpStatus::Solved,
                IpmStatus::AlmostSolved => QpStatus::AlmostSolved,
                IpmStatus::MaxIterations => QpStatus::MaxIterations,
                IpmStatus::Infeasible => QpStatus::Infeasible,
                IpmStatus::NumericalError => QpStatus::NumericalError,
                IpmStatus::InvalidInput(_) => QpStatus::InvalidInput,
            }),
            iterations: info.iterations,
            factor_us: info.timings.factor_us,
            kkt_solve_us: info.timings.solve_us,
            residuals_us: info.timings.residuals_us,
        }
    }

    fn state(&self, k: usize) -> [f64; 6] {
        self.ipm.x.get(k).map_or([0.0; NX], |x| (*x).into())
    }

    fn input(&self, k: usize) -> [f64; 2] {
        self.ipm.u.get(k).map_or([0.0; NU], |u| (*u).into())
    }

    fn slack(&self) -> [f64; 3] {
        self.ipm.sigma.into()
    }
}
