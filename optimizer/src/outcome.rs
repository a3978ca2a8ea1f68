//! What came of one QP, and what the step did about it.

use clarabel::solver::SolverStatus;

/// Outcome of one RTI step's QP. Only [`QpStatus::Solved`] and [`QpStatus::AlmostSolved`] apply the QP's
/// `u*_0`; every other variant is a failure that applies the warm start's first input `u^_0` (which lies
/// in `U(mu)` whenever the warm start was a feasible candidate) and sets `applied_fallback`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpStatus {
    /// Clarabel met the full tolerances of [`crate::SolverSettings`]. Applies `u*_0`.
    Solved,
    /// Clarabel met only its reduced tolerances (about 1e-4 feasibility, 5e-5 relative gap) before it
    /// stalled: a usable but less accurate optimum. Applies `u*_0`.
    AlmostSolved,
    /// The iteration limit `max_iter` was reached first. Fallback to the warm start.
    MaxIterations,
    /// The time limit `time_limit` was reached first. Fallback to the warm start.
    MaxTime,
    /// Clarabel returned a primal or dual infeasibility certificate (full or reduced accuracy). The slacks
    /// make the QP feasible and bounded for any finite data, so this signals numerical trouble, not a
    /// problem without solution. Fallback to the warm start.
    Infeasible,
    /// Clarabel stopped on a numerical error or for lack of progress, returned a non-finite point, or
    /// returned a point whose objective exceeds the warm start's although the warm start is a point of the
    /// same QP (so it is no optimum). Fallback to the warm start.
    NumericalError,
    /// The QP was not attempted: the state, the warm start (non-finite, or shorter than the horizon), the
    /// scene or the polytope held values the QP cannot use. Fallback to the warm start's `u^_0`, or to zero
    /// force when that is not finite either.
    InvalidInput,
    /// Clarabel refused to build or update the problem (it cannot with validated settings and the fixed
    /// pattern; kept so such a refusal is a reported failure rather than a panic). Fallback to the warm start.
    SetupFailed,
}

impl QpStatus {
    /// Whether the QP's solution is applied.
    pub fn is_solved(&self) -> bool {
        matches!(self, QpStatus::Solved | QpStatus::AlmostSolved)
    }

    pub(crate) fn from_clarabel(status: SolverStatus) -> Self {
        match status {
            SolverStatus::Solved => QpStatus::Solved,
            SolverStatus::AlmostSolved => QpStatus::AlmostSolved,
            SolverStatus::MaxIterations => QpStatus::MaxIterations,
            SolverStatus::MaxTime => QpStatus::MaxTime,
            SolverStatus::PrimalInfeasible
            | SolverStatus::DualInfeasible
            | SolverStatus::AlmostPrimalInfeasible
            | SolverStatus::AlmostDualInfeasible => QpStatus::Infeasible,
            // NumericalError, InsufficientProgress, and the states a finished solve cannot be in
            // (Unsolved, CallbackTerminated: no callback is installed).
            _ => QpStatus::NumericalError,
        }
    }
}

/// Outcome of [`crate::Optimizer::solve_to_convergence`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SqpStatus {
    /// The last step's scaled size fell below the tolerance.
    Converged,
    /// `max_iterations` QPs were solved without the step falling below the tolerance; the result holds the
    /// last iterate.
    MaxIterations,
    /// A QP failed (its status inside); the result holds the last iterate before it.
    QpFailed(QpStatus),
    /// No step length down to 1/64 of the QP step decreased the merit function; the result holds the last
    /// iterate.
    Stalled,
    /// The state, the initial guess, the scene, the polytope or the tolerance could not be used; the result
    /// holds the initial guess.
    InvalidInput,
}
