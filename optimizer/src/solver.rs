//! The one interface both QP solvers sit behind: the optimizer writes a tick's QP through it stage by
//! stage (the same calls for either solver), solves, and reads the solution in the QP's scaled deviation
//! variables (`dx_k` in SI units, `v_k` in kN, `sigma`).

use clarabel::solver::LinearSolverInfo;
use model::{CostWeights, InputPolytope, Linearization, Trajectory};

use crate::bounds::StageBounds;
use crate::config::{Objective, QpSolverKind, TrackingWeights};
use crate::essential::EssentialRows;
use crate::outcome::QpStatus;
use crate::qp::QpLayout;

/// What one solve reports besides the solution.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct SolveReport {
    pub status: Option<QpStatus>,
    /// Interior-point iterations.
    pub iterations: u32,
    /// The solver's own split, µs (zero where a solver does not report it).
    pub factor_us: f64,
    pub kkt_solve_us: f64,
    pub residuals_us: f64,
}

/// Which tolerances a solve uses: the RTI step's, or the converged SQP's tight ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Precision {
    Rti,
    Sqp,
}

/// A QP solver for the QP of [`crate::qp`] (see the crate documentation for its variables and rows).
///
/// The setters have the semantics of [`crate::qp::QpData`]'s (which the Clarabel solver uses as they are):
/// the same numbers, whichever solver holds them.
pub(crate) trait QpSolver {
    fn kind(&self) -> QpSolverKind;
    fn layout(&self) -> QpLayout;
    /// Lay the QP out for another number of input rows per stage (the essential rows of `U(mu)` changed).
    fn relayout(&mut self, layout: QpLayout);
    /// The Hessian (diagonal; it does not depend on the linearisation point).
    fn set_hessian(
        &mut self,
        objective: Objective,
        weights: &CostWeights,
        tracking: &TrackingWeights,
        proximal: f64,
    );
    fn set_dynamics(&mut self, k: usize, lin: &Linearization, x_bar_next: &[f64; 6]);
    fn set_input_constraints(
        &mut self,
        k: usize,
        polytope: &InputPolytope,
        essential: &EssentialRows,
        u_bar: &[f64; 2],
        fx_step_limit: Option<f64>,
    );
    fn set_bounds(&mut self, k: usize, bounds: &StageBounds, x_bar: &[f64; 6]);
    fn set_gradient(
        &mut self,
        objective: Objective,
        weights: &CostWeights,
        tracking: &TrackingWeights,
        point: &Trajectory,
        reference: &Trajectory,
        s_ref: f64,
    );
    /// End of the preparation: hand what was written to a solver that keeps its own copy.
    fn finish_prepare(&mut self) -> Result<(), String>;
    fn set_initial_state(&mut self, x0: &[f64; 6], x_bar_0: &[f64; 6]);
    /// Build whatever the solver precomputes from the data (called once in `Optimizer::new`).
    fn build(&mut self) -> Result<(), String>;
    fn set_precision(&mut self, precision: Precision) -> Result<(), String>;
    fn solve(&mut self) -> SolveReport;
    /// `dx_k` of the last solution (`k <= N`), SI units.
    fn state(&self, k: usize) -> [f64; 6];
    /// `v_k` of the last solution (`k < N`), kN.
    fn input(&self, k: usize) -> [f64; 2];
    /// `sigma` of the last solution.
    fn slack(&self) -> [f64; 3];
    /// Clarabel's description of its KKT factorisation; `None` for the Riccati solver.
    fn linear_solver_info(&self) -> Option<&LinearSolverInfo> {
        None
    }
}
