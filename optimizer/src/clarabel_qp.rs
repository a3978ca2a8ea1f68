//! The reference solver: Clarabel's general sparse interior point on the QP in CSC form
//! ([`crate::qp::QpData`]), its data updated in place or rebuilt each tick ([`QpRefresh`]).

use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, LinearSolverInfo};
use model::{CostWeights, InputPolytope, Linearization, Trajectory};

use crate::bounds::StageBounds;
use crate::config::{Objective, QpRefresh, QpSolverKind, SolverSettings, TrackingWeights};
use crate::essential::EssentialRows;
use crate::outcome::QpStatus;
use crate::qp::{NSLACK, NU, NX, QpData, QpLayout};
use crate::solver::{Precision, QpSolver, SolveReport};

/// The settings of the SQP's QPs: the RTI settings with tight tolerances and iterative refinement, because
/// the SQP's convergence test and line search sit far below the RTI step's 1e-4 gap tolerance.
fn sqp_settings(rti: &DefaultSettings<f64>) -> DefaultSettings<f64> {
    DefaultSettings {
        tol_gap_abs: 1e-10,
        tol_gap_rel: 1e-10,
        tol_feas: 1e-10,
        iterative_refinement_enable: true,
        max_iter: rti.max_iter.max(100),
        ..rti.clone()
    }
}

pub(crate) struct ClarabelQp {
    qp: QpData,
    refresh: QpRefresh,
    /// The RTI settings, and the ones in use.
    rti_settings: DefaultSettings<f64>,
    settings: DefaultSettings<f64>,
    /// The solver holding the current pattern; `None` until built (and always rebuilt with
    /// [`QpRefresh::Rebuild`]).
    solver: Option<DefaultSolver<f64>>,
    /// P changed since the solver last saw it.
    hessian_dirty: bool,
}

impl ClarabelQp {
    pub fn new(layout: QpLayout, settings: &SolverSettings) -> Self {
        let clarabel = settings.to_clarabel();
        Self {
            qp: QpData::new(layout),
            refresh: settings.refresh,
            rti_settings: clarabel.clone(),
            settings: clarabel,
            solver: None,
            hessian_dirty: true,
        }
    }

    /// Hand P (when changed), A and q to the solver in place.
    fn push_matrices_and_q(&mut self) -> Result<(), String> {
        let solver = self.solver.as_mut().ok_or("no solver")?;
        if self.hessian_dirty {
            solver.update_P(&self.qp.p).map_err(|e| e.to_string())?;
            self.hessian_dirty = false;
        }
        solver.update_A(&self.qp.a.nzval).map_err(|e| e.to_string())?;
        solver.update_q(&self.qp.q).map_err(|e| e.to_string())
    }

    fn push_b(&mut self) -> Result<(), String> {
        let solver = self.solver.as_mut().ok_or("no solver")?;
        solver.update_b(&self.qp.b).map_err(|e| e.to_string())
    }

    /// Build a fresh solver from the current data (new equilibration, ordering, symbolic factorisation).
    fn build_solver(&mut self) -> Result<(), String> {
        let cones = self.qp.layout.cones();
        let solver = DefaultSolver::new(
            &self.qp.p,
            &self.qp.q,
            &self.qp.a,
            &self.qp.b,
            &cones,
            self.settings.clone(),
        )
        .map_err(|e| e.to_string())?;
        self.solver = Some(solver);
        self.hessian_dirty = false;
        Ok(())
    }

    fn solution(&self) -> &[f64] {
        self.solver.as_ref().map_or(&[], |s| &s.solution.x)
    }
}

impl QpSolver for ClarabelQp {
    fn kind(&self) -> QpSolverKind {
        QpSolverKind::Clarabel
    }

    fn layout(&self) -> QpLayout {
        self.qp.layout
    }

    fn relayout(&mut self, layout: QpLayout) {
        // Another pattern: allocate it and rebuild the solver at the next solve.
        self.qp = QpData::new(layout);
        self.solver = None;
        self.hessian_dirty = true;
    }

    fn set_hessian(
        &mut self,
        objective: Objective,
        weights: &CostWeights,
        tracking: &TrackingWeights,
        proximal: f64,
    ) {
        self.qp.set_hessian(objective, weights, tracking, proximal);
        self.hessian_dirty = true;
    }

    fn set_dynamics(&mut self, k: usize, lin: &Linearization, x_bar_next: &[f64; 6]) {
        self.qp.set_dynamics(k, lin, x_bar_next);
    }

    fn set_input_constraints(
        &mut self,
        k: usize,
        polytope: &InputPolytope,
        essential: &EssentialRows,
        u_bar: &[f64; 2],
        fx_step_limit: Option<f64>,
    ) {
        self.qp
            .set_input_constraints(k, polytope, essential, u_bar, fx_step_limit);
    }

    fn set_bounds(&mut self, k: usize, bounds: &StageBounds, x_bar: &[f64; 6]) {
        self.qp.set_bounds(k, bounds, x_bar);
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
        self.qp
            .set_gradient(objective, weights, tracking, point, reference, s_ref);
    }

    fn finish_prepare(&mut self) -> Result<(), String> {
        if self.refresh == QpRefresh::Update && self.solver.is_some() {
            self.push_matrices_and_q()
        } else {
            Ok(())
        }
    }

    fn set_initial_state(&mut self, x0: &[f64; 6], x_bar_0: &[f64; 6]) {
        self.qp.set_initial_state(x0, x_bar_0);
    }

    fn build(&mut self) -> Result<(), String> {
        self.build_solver()
    }

    fn set_precision(&mut self, precision: Precision) -> Result<(), String> {
        let settings = match precision {
            Precision::Rti => self.rti_settings.clone(),
            Precision::Sqp => sqp_settings(&self.rti_settings),
        };
        let updated = match self.solver.as_mut() {
            Some(solver) => solver
                .update_settings(settings.clone())
                .map_err(|e| e.to_string()),
            None => Ok(()),
        };
        if updated.is_err() {
            // The next solve rebuilds the solver with the settings.
            self.solver = None;
        }
        self.settings = settings;
        updated
    }

    fn solve(&mut self) -> SolveReport {
        let pushed = match self.refresh {
            QpRefresh::Update if self.solver.is_some() => self.push_b(),
            _ => self.build_solver(),
        };
        let mut report = SolveReport::default();
        let Some(solver) = self.solver.as_mut().filter(|_| pushed.is_ok()) else {
            report.status = Some(QpStatus::SetupFailed);
            return report;
        };
        solver.solve();
        report.status = Some(QpStatus::from_clarabel(solver.solution.status));
        report.iterations = solver.solution.iterations;
        report
    }

    fn state(&self, k: usize) -> [f64; 6] {
        let z = self.solution();
        let first = self.qp.layout.x(k);
        let mut out = [0.0; NX];
        if let Some(values) = z.get(first..first + NX) {
            out.copy_from_slice(values);
        }
        out
    }

    fn input(&self, k: usize) -> [f64; 2] {
        let z = self.solution();
        let first = self.qp.layout.u(k);
        let mut out = [0.0; NU];
        if let Some(values) = z.get(first..first + NU) {
            out.copy_from_slice(values);
        }
        out
    }

    fn slack(&self) -> [f64; 3] {
        let z = self.solution();
        let first = self.qp.layout.sigma();
        let mut out = [0.0; NSLACK];
        if let Some(values) = z.get(first..first + NSLACK) {
            out.copy_from_slice(values);
        }
        out
    }

    fn linear_solver_info(&self) -> Option<&LinearSolverInfo> {
        self.solver.as_ref().map(|s| &s.info.linsolver)
    }
}
