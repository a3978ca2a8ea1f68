//! `optimizer/plan`: the input to apply and the plan it comes from.

use model::Trajectory;

use crate::header::{MsgHeader, payload};
use crate::topic::Topic;
use crate::zero_copy::ZeroCopySend;

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("saarti::PlanMsg::v2")]
pub struct PlanMsg {
    pub header: MsgHeader,
    /// Input to apply now `(Fyf, Fx)`, N: u*_0, or the warm start's first input when the solver failed.
    pub input: [f64; 2],
    /// Friction coefficient the plan assumed (mu_t).
    pub mu: f64,
    /// X*: the optimizer's predicted states and inputs (the warm start when the solver failed).
    pub trajectory: Trajectory,
    /// Solver outcome, a [`QpStatusCode`] as a number.
    pub status: u32,
    /// Interior-point iterations.
    pub iterations: u32,
    /// 1 when the warm start's input was applied because the solver failed.
    pub fallback: u32,
    /// The QP solver that ran, a [`QpSolverCode`] as a number.
    pub qp_solver: u32,
    /// Slacks `(sigma_s, sigma_d, sigma_vx)`, m, m, m/s.
    pub slack: [f64; 3],
    /// J(X*) of the plan.
    pub cost: f64,
}

payload!(PlanMsg, Topic::Plan);

impl PlanMsg {
    fn check(&self) -> Result<(), crate::Invalid> {
        let c = crate::header::Checks::new("PlanMsg");
        c.header(&self.header)?;
        // the input is what the plant applies, the trajectory what a late tick applies next
        c.finite("input", &self.input)?;
        c.finite("mu", &[self.mu])?;
        c.trajectory("trajectory", &self.trajectory, true)?;
        c.not_nan("slack", &self.slack)?;
        c.count("status", u64::from(self.status), 0, 7)?;
        c.count("qp_solver", u64::from(self.qp_solver), 0, 1)?;
        c.count("fallback", u64::from(self.fallback), 0, 1)
    }
}

/// The outcome of a tick's QP as it travels in [`PlanMsg::status`] (the optimizer's `QpStatus`).
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpStatusCode {
    Solved = 0,
    AlmostSolved = 1,
    MaxIterations = 2,
    MaxTime = 3,
    Infeasible = 4,
    NumericalError = 5,
    InvalidInput = 6,
    SetupFailed = 7,
}

impl QpStatusCode {
    const ALL: [QpStatusCode; 8] = [
        QpStatusCode::Solved,
        QpStatusCode::AlmostSolved,
        QpStatusCode::MaxIterations,
        QpStatusCode::MaxTime,
        QpStatusCode::Infeasible,
        QpStatusCode::NumericalError,
        QpStatusCode::InvalidInput,
        QpStatusCode::SetupFailed,
    ];

    /// The code of a number read from shared memory, or `None` for a value no writer produces.
    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.get(code as usize).copied()
    }

    pub const fn name(self) -> &'static str {
        match self {
            QpStatusCode::Solved => "solved",
            QpStatusCode::AlmostSolved => "almost-solved",
            QpStatusCode::MaxIterations => "max-iterations",
            QpStatusCode::MaxTime => "max-time",
            QpStatusCode::Infeasible => "infeasible",
            QpStatusCode::NumericalError => "numerical-error",
            QpStatusCode::InvalidInput => "invalid-input",
            QpStatusCode::SetupFailed => "setup-failed",
        }
    }
}

/// The QP solver of a plan as it travels in [`PlanMsg::qp_solver`].
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpSolverCode {
    /// Clarabel's sparse interior point (the reference).
    Clarabel = 0,
    /// The structured Riccati interior point.
    Riccati = 1,
}

impl QpSolverCode {
    /// The code of a number read from shared memory, or `None` for a value no writer produces.
    pub fn from_code(code: u32) -> Option<Self> {
        match code {
            0 => Some(Self::Clarabel),
            1 => Some(Self::Riccati),
            _ => None,
        }
    }

    pub const fn name(self) -> &'static str {
        match self {
            QpSolverCode::Clarabel => "clarabel",
            QpSolverCode::Riccati => "riccati",
        }
    }
}
