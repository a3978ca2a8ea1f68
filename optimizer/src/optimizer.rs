//! The RTI step (prepare, feedback) and the converged SQP built on it.

use std::time::Instant;

use clarabel::solver::LinearSolverInfo;
use model::{
    ActuatorLimits, ConfigError, ControllerModel, CostWeights, Input, InputPolytope, Linearization,
    MAX_HORIZON, Road, RoadConfig, Scene, State, Trajectory, idx,
};

use crate::bounds::{PassingSides, StageBounds, required_slack, stage_bounds};
use crate::clarabel_qp::ClarabelQp;
use crate::config::{Objective, OptimizerConfig, QpSolverKind, SolverSettings};
use crate::essential::EssentialRows;
use crate::outcome::{QpStatus, SqpStatus};
use crate::qp::{INPUT_SCALE, NSLACK, NU, NX, QpLayout};
use crate::riccati::RiccatiQp;
use crate::solver::{Precision, QpSolver};

/// Wall-clock time of the phases of one RTI step, µs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepTimings {
    /// Linearising the model along the warm start (N Jacobian evaluations).
    pub linearize_us: f64,
    /// Writing the QP's numbers (dynamics, polytope, bounds, gradient) and handing them to the solver
    /// (for Clarabel an in-place update, or a fresh build with [`crate::QpRefresh::Rebuild`]).
    pub build_us: f64,
    /// The interior-point solve.
    pub solve_us: f64,
    /// Inside `solve_us`, the Riccati solver's split (zero for Clarabel, which does not report one):
    /// assembling the barrier Hessians and the Riccati factorisation, once per iteration;
    pub factor_us: f64,
    /// the back-substitutions (predictor and corrector), step recovery and update;
    pub kkt_solve_us: f64,
    /// residuals and termination tests.
    pub residuals_us: f64,
    /// Time spent inside `prepare` and `feedback`, including validation and extracting the result.
    pub total_us: f64,
}

/// Result of one RTI step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepResult {
    /// The input to apply now `[Fyf, Fx]`, N: the QP's `u*_0` when [`QpStatus::is_solved`], otherwise the
    /// warm start's `u^_0` (zero when that is not finite).
    pub input: Input,
    /// `X*`: the states the QP predicts along its linearised dynamics and its inputs, `len = N`. On a
    /// fallback, the warm start (first N steps).
    pub plan: Trajectory,
    /// The QP's slacks `[sigma_s, sigma_d, sigma_vx]` (m, m, m/s); on a fallback, `warm_start_slack`.
    pub slack: [f64; 3],
    /// `J(X*)` of DESIGN section 4 (without slack penalty).
    pub cost: f64,
    /// The QP's slack penalty `sum_i beta_i sigma_i^2 + l_i sigma_i` (quadratic and linear terms of
    /// `CostWeights`) at `slack`.
    pub slack_penalty: f64,
    /// The QP's objective at its solution, constants included: `cost + slack_penalty` for
    /// [`Objective::MinimizeCost`], the tracking cost plus `slack_penalty` for [`Objective::TrackWarmStart`].
    pub objective: f64,
    /// `J(X^)` of the warm start.
    pub warm_start_cost: f64,
    /// The least slack with which the warm start meets the soft bounds: zero for a warm start inside
    /// every bound.
    pub warm_start_slack: [f64; 3],
    /// The QP's objective at the warm start (`Delta = 0`) with `warm_start_slack`. When the warm start
    /// starts at the measured state and satisfies the model, that point is feasible, so
    /// `objective <= warm_start_objective` up to the solver's tolerance.
    pub warm_start_objective: f64,
    pub status: QpStatus,
    /// Whether `input` and `plan` are the warm start's because the QP failed.
    pub applied_fallback: bool,
    /// Interior-point iterations of the solve (0 when it was not attempted).
    pub iterations: u32,
    /// The solver that solved (or attempted) the QP.
    pub qp_solver: QpSolverKind,
    pub timings: StepTimings,
}

/// Result of [`Optimizer::solve_to_convergence`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SqpResult {
    pub status: SqpStatus,
    /// QPs solved.
    pub iterations: usize,
    /// Interior-point iterations summed over those QPs.
    pub qp_iterations: u32,
    /// The last iterate `(x_0..x_N, u_0..u_{N-1})`; at convergence it satisfies the model to about the
    /// tolerance (see `max_defect`).
    pub trajectory: Trajectory,
    /// The inputs of `trajectory` re-rolled through the nonlinear model from the initial state.
    pub rolled_out: Trajectory,
    /// `J(trajectory)`.
    pub cost: f64,
    /// `J(rolled_out)`.
    pub rolled_out_cost: f64,
    /// `J` of the initial guess.
    pub initial_cost: f64,
    /// The least slacks `[sigma_s, sigma_d, sigma_vx]` with which `trajectory` meets the last QP's bounds (at
    /// convergence, the QP's own slacks).
    pub slack: [f64; 3],
    /// Scaled size of the last full QP step (see [`max_scaled_difference`]): the convergence measure.
    pub last_step: f64,
    /// Step length `alpha` of the last accepted step (1 for a full step).
    pub last_step_length: f64,
    /// Largest `|x_{k+1} - step(x_k, u_k)|` over states and steps of `trajectory`, SI units.
    pub max_defect: f64,
    /// The side of each obstacle, fixed by the initial guess for every iteration.
    pub sides: PassingSides,
}

/// The largest scaled difference between two trajectories over `horizon` steps: states by
/// `|a - b| / (1 + |b|)` (SI units), inputs by `|a - b| / (1 kN + |b|)`. Below a tolerance `tol` means every
/// state agrees to `tol` absolutely near zero and relatively when large, every force to `tol` kN near zero.
/// This is the SQP's step size (`a` the new iterate, `b` the previous one).
pub fn max_scaled_difference(a: &Trajectory, b: &Trajectory, horizon: usize) -> f64 {
    let mut worst = 0.0_f64;
    for (xa, xb) in a.states.iter().zip(&b.states).take(horizon + 1) {
        for i in 0..NX {
            worst = worst.max((xa[i] - xb[i]).abs() / (1.0 + xb[i].abs()));
        }
    }
    for (ua, ub) in a.inputs.iter().zip(&b.inputs).take(horizon) {
        for j in 0..NU {
            worst = worst.max((ua[j] - ub[j]).abs() / (INPUT_SCALE + ub[j].abs()));
        }
    }
    worst
}

/// What `prepare` left for `feedback`.
#[derive(Debug, Clone, Copy)]
struct Prepared {
    /// `Some` when the QP is not ready (invalid input, setup failure).
    failure: Option<QpStatus>,
    linearize_us: f64,
    build_us: f64,
    s_ref: f64,
    reference_cost: f64,
    reference_slack: [f64; 3],
    reference_objective: f64,
    /// Time spent in `prepare`, µs.
    elapsed_us: f64,
}

impl Prepared {
    fn nothing() -> Self {
        Self {
            failure: Some(QpStatus::InvalidInput),
            linearize_us: 0.0,
            build_us: 0.0,
            s_ref: 0.0,
            reference_cost: f64::NAN,
            reference_slack: [0.0; 3],
            reference_objective: f64::NAN,
            elapsed_us: 0.0,
        }
    }
}

/// One RTI-SQP step of SAA-RTI (the paper's eq. 4) on a QP solver built once (`config.qp_solver`).
pub struct Optimizer {
    config: OptimizerConfig,
    settings: SolverSettings,
    model: ControllerModel,
    weights: CostWeights,
    /// The QP solver holding the QP's data.
    qp: Box<dyn QpSolver + Send>,
    /// Levenberg-Marquardt damping on P's state and input diagonal; nonzero only inside the SQP.
    proximal: f64,
    /// Inside `solve_to_convergence` (the RTI step limit is off there).
    sqp_active: bool,
    /// The linearisation point `(x_bar, u_bar)` and bound centres, `len = N`.
    point: Trajectory,
    /// The warm start `X^` (tracked by [`Objective::TrackWarmStart`], its `J` reported), `len = N`.
    reference: Trajectory,
    bounds: Vec<StageBounds>,
    linearizations: Vec<Linearization>,
    prepared: Prepared,
}

/// Friction of the nominal data the solver is first built with: mu_asm of DESIGN section 8.
const NOMINAL_FRICTION: f64 = 0.8;

/// How much a filter entry must be beaten by.
const FILTER_MARGIN: f64 = 1e-5;

/// Levenberg-Marquardt damping of the SQP: the smallest nonzero value, the factor it moves by, and the
/// largest (in objective units per squared QP unit: m, m/s, rad, kN).
const MIN_PROXIMAL: f64 = 1e-3;
const PROXIMAL_FACTOR: f64 = 10.0;
const MAX_PROXIMAL: f64 = 1e4;

/// `a + alpha (b - a)` over `horizon` steps.
fn blend(a: &Trajectory, b: &Trajectory, alpha: f64, horizon: usize) -> Trajectory {
    let mut out = *a;
    for k in 0..=horizon {
        for i in 0..NX {
            out.states[k][i] += alpha * (b.states[k][i] - a.states[k][i]);
        }
        if k < horizon {
            for j in 0..NU {
                out.inputs[k][j] += alpha * (b.inputs[k][j] - a.inputs[k][j]);
            }
        }
    }
    out
}

fn micros(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e6
}

fn all_finite(values: &[f64]) -> bool {
    values.iter().all(|v| v.is_finite())
}

fn trajectory_is_finite(t: &Trajectory, horizon: usize) -> bool {
    t.states[..=horizon].iter().all(|x| all_finite(x)) && t.inputs[..horizon].iter().all(|u| all_finite(u))
}

fn scene_is_finite(scene: &Scene) -> bool {
    scene.mu.is_finite()
        && scene.mu > 0.0
        && scene.s_ref.is_finite()
        && scene.road.d_min.is_finite()
        && scene.road.d_max.is_finite()
        && scene
            .obstacles()
            .iter()
            .all(|o| o.s.is_finite() && o.d.is_finite() && o.radius.is_finite() && o.radius >= 0.0)
}

fn polytope_is_usable(polytope: &InputPolytope) -> bool {
    let rows = polytope.rows();
    rows >= 1
        && rows <= polytope.offsets.len()
        && (0..rows).all(|i| {
            let ([a, b], h) = polytope.row(i);
            a.is_finite() && b.is_finite() && h.is_finite()
        })
}

/// Input rows per stage the `Fx` step limit adds.
fn step_limit_rows(config: &OptimizerConfig) -> usize {
    if config.fx_step_limit > 0.0 {
        crate::qp::STEP_LIMIT_ROWS
    } else {
        0
    }
}

impl Optimizer {
    /// Validate the configuration and build the QP pattern and the Clarabel solver for horizon N, with nominal
    /// data (a straight run at 15 m/s on a straight road, `mu = 0.8`) so every allocation happens here. With
    /// [`QpRefresh::Update`](crate::QpRefresh::Update) Clarabel's equilibration is computed from these nominal data once.
    pub fn new(
        config: OptimizerConfig,
        settings: SolverSettings,
        model: ControllerModel,
        limits: ActuatorLimits,
        weights: CostWeights,
    ) -> Result<Self, ConfigError> {
        config.validate().map_err(|e| e.within("optimizer"))?;
        settings.validate().map_err(|e| e.within("solver"))?;
        model.vehicle.validate().map_err(|e| e.within("vehicle"))?;
        limits.validate().map_err(|e| e.within("limits"))?;
        weights.validate().map_err(|e| e.within("weights"))?;
        model::error::check::in_range("ts", model.ts, 1e-3, 1.0).map_err(|e| e.within("model"))?;

        // Nominal data: a straight constant-speed run, with the friction the controller assumes before it
        // has an estimate (mu_asm of DESIGN section 8).
        let polytope = InputPolytope::new(&model.vehicle, &limits, NOMINAL_FRICTION, config.input_facets);
        let layout = QpLayout {
            horizon: config.horizon,
            input_rows: EssentialRows::of(&polytope).len() + step_limit_rows(&config),
        };
        let qp: Box<dyn QpSolver + Send> = match config.qp_solver {
            QpSolverKind::Riccati => Box::new(RiccatiQp::new(layout, config.input_facets, &settings.riccati)),
            QpSolverKind::Clarabel => Box::new(ClarabelQp::new(layout, &settings)),
        };
        let mut optimizer = Self {
            config,
            settings,
            model,
            weights,
            qp,
            proximal: 0.0,
            sqp_active: false,
            point: Trajectory::zeroed(),
            reference: Trajectory::zeroed(),
            bounds: vec![StageBounds::default(); MAX_HORIZON + 1],
            linearizations: Vec::with_capacity(config.horizon),
            prepared: Prepared::nothing(),
        };
        optimizer.set_hessian();

        let scene = Scene::new(Road::new(&RoadConfig::default()), &[], NOMINAL_FRICTION, 0.0);
        let mut nominal = Trajectory::zeroed();
        nominal.len = config.horizon as u32;
        let speed = 15.0;
        for k in 0..=config.horizon {
            nominal.states[k] = [speed * model.ts * k as f64, 0.0, 0.0, 0.0, speed, 0.0];
        }
        if optimizer.prepare(&nominal, &scene, &polytope).is_err() {
            return Err(ConfigError::new("solver", "the nominal QP could not be prepared"));
        }
        optimizer
            .qp
            .set_initial_state(&nominal.states[0], &nominal.states[0]);
        optimizer
            .qp
            .build()
            .map_err(|reason| ConfigError::new("solver", reason))?;
        optimizer.prepared = Prepared::nothing();
        Ok(optimizer)
    }

    pub fn config(&self) -> &OptimizerConfig {
        &self.config
    }

    pub fn settings(&self) -> &SolverSettings {
        &self.settings
    }

    /// Clarabel's description of the KKT factorisation (solver name, nonzeros of KKT and L), for
    /// diagnostics; `None` with the Riccati solver.
    pub fn linear_solver_info(&self) -> Option<&LinearSolverInfo> {
        self.qp.linear_solver_info()
    }

    /// The QP solver in use.
    pub fn qp_solver(&self) -> QpSolverKind {
        self.qp.kind()
    }

    /// Switch between SAA-RTI and the SSS-MPC baseline; takes effect at the next `prepare`.
    pub fn set_objective(&mut self, objective: Objective) {
        if self.config.objective != objective {
            self.config.objective = objective;
            self.set_hessian();
        }
    }

    /// One RTI step: [`Optimizer::prepare`] then [`Optimizer::feedback`].
    pub fn step(
        &mut self,
        x0: &State,
        warm: &Trajectory,
        scene: &Scene,
        polytope: &InputPolytope,
    ) -> StepResult {
        // A failed prepare is remembered and reported by feedback.
        let _ = self.prepare(warm, scene, polytope);
        self.feedback(x0)
    }

    /// RTI preparation, before the state is known: linearise the model along the warm start `warm`
    /// (at least N steps; only the first N are used), compute the soft bounds around it (obstacle sides as
    /// `warm` takes them) and write everything but the initial state into the solver. An `Err` names the
    /// failure that the following [`Optimizer::feedback`] will report with a fallback.
    pub fn prepare(
        &mut self,
        warm: &Trajectory,
        scene: &Scene,
        polytope: &InputPolytope,
    ) -> Result<(), QpStatus> {
        let started = Instant::now();
        let horizon = self.config.horizon;
        if warm.steps() < horizon || !trajectory_is_finite(warm, horizon) {
            self.fail_prepare(warm, QpStatus::InvalidInput);
            return Err(QpStatus::InvalidInput);
        }
        let sides = PassingSides::of(warm, horizon, scene, &self.model.vehicle);
        let prepared = self.prepare_at(warm, warm, scene, polytope, &sides);
        self.prepared.elapsed_us = micros(started);
        prepared
    }

    /// RTI feedback: set the initial state `x0`, solve, and return `u*_0` and `X*` (or the fallback).
    pub fn feedback(&mut self, x0: &State) -> StepResult {
        let started = Instant::now();
        let mut timings = StepTimings {
            linearize_us: self.prepared.linearize_us,
            build_us: self.prepared.build_us,
            ..StepTimings::default()
        };
        if let Some(failure) = self.prepared.failure {
            return self.fallback(failure, 0, timings, started);
        }
        let x0: [f64; 6] = (*x0).into();
        if !all_finite(&x0) {
            return self.fallback(QpStatus::InvalidInput, 0, timings, started);
        }

        self.qp.set_initial_state(&x0, &self.point.states[0]);
        // (Clarabel's update of b, or its rebuild, happens inside the solve and is timed with it.)
        let solve_started = Instant::now();
        let report = self.qp.solve();
        timings.solve_us = micros(solve_started);
        timings.factor_us = report.factor_us;
        timings.kkt_solve_us = report.kkt_solve_us;
        timings.residuals_us = report.residuals_us;
        let status = report.status.unwrap_or(QpStatus::SetupFailed);
        let iterations = report.iterations;
        if !status.is_solved() {
            return self.fallback(status, iterations, timings, started);
        }

        let horizon = self.config.horizon;
        let mut plan = self.point;
        for k in 0..=horizon {
            let dx = self.qp.state(k);
            for i in 0..NX {
                plan.states[k][i] += dx[i];
            }
            if k < horizon {
                let v = self.qp.input(k);
                for j in 0..NU {
                    plan.inputs[k][j] += INPUT_SCALE * v[j];
                }
            }
        }
        let mut slack = self.qp.slack();
        for s in &mut slack {
            // The interior point keeps sigma strictly positive; clip the last digits of a zero slack.
            *s = s.max(0.0);
        }
        if !trajectory_is_finite(&plan, horizon) || !all_finite(&slack) {
            return self.fallback(QpStatus::NumericalError, iterations, timings, started);
        }
        let cost = self.cost(&plan);
        let slack_penalty = self.slack_penalty(&slack);
        let objective = self.objective_value(&plan, &slack);
        // When the QP starts where the warm start does and the warm start satisfies the model (every RTI step:
        // candidates are roll-outs of the model), the warm start is one of its points, so a solution with a
        // larger objective is not an optimum: Clarabel met its relative tolerances on a badly scaled iterate
        // (seen with slacks of 1e4 m along an unstable low-speed linearisation). Refuse it. The converged
        // SQP's iterates need not satisfy the model, so there the warm start is no point of the QP.
        let reference = self.prepared.reference_objective;
        if !self.sqp_active
            && x0 == self.point.states[0]
            && objective > reference + 1e-3 * (1.0 + reference.abs())
        {
            return self.fallback(QpStatus::NumericalError, iterations, timings, started);
        }
        timings.total_us = self.prepared.elapsed_us + micros(started);
        StepResult {
            input: Input::from(plan.inputs[0]),
            plan,
            slack,
            cost,
            slack_penalty,
            objective,
            warm_start_cost: self.prepared.reference_cost,
            warm_start_slack: self.prepared.reference_slack,
            warm_start_objective: self.prepared.reference_objective,
            status,
            applied_fallback: false,
            iterations,
            qp_solver: self.qp.kind(),
            timings,
        }
    }

    /// Iterate the QP to convergence from `initial_guess` (at least N steps; its `x_0` is replaced by `x0`):
    /// each QP is linearised, and its bounds centred, at the latest iterate, while every obstacle keeps the
    /// side `initial_guess` takes. Uses the configured objective; each QP is solved to tight tolerances.
    ///
    /// Globalisation. Full steps alone oscillate: braking toward the friction limit collapses the rear
    /// tyre's lateral capacity, which the linearisation cannot foresee, and below about 11 m/s the Euler
    /// model's rear-slip mode is unstable, which makes the dynamics multipliers grow geometrically along the
    /// horizon and rules out an exact-penalty merit function. So steps are accepted by a filter on the pair
    /// (defect `theta = sum_k |x_{k+1} - f(x_k, u_k)|_1`, objective `f` with the least slack the QP's bounds
    /// need): a trial point is acceptable when it improves `theta` by a factor `1 - 1e-5` or `f` by
    /// `1e-5 theta` against the current point and every filter entry, and keeps `theta` below
    /// `max(10 theta_0, 1)`. Step lengths 1, 1/2, 1/4 are tried; when none is acceptable, a
    /// Levenberg-Marquardt term `mu |Delta|^2` (QP units: m, m/s, rad, kN) is added to P, raised tenfold
    /// per failure (from 1e-3 to 1e4) and lowered tenfold after each full step.
    ///
    /// Converged when an undamped QP step's [`max_scaled_difference`] is at most `tolerance` (the step is
    /// taken); stops as well after `max_iterations` QPs, when a QP fails, or when even the largest damping
    /// finds no acceptable step ([`SqpStatus::Stalled`]).
    pub fn solve_to_convergence(
        &mut self,
        x0: &State,
        initial_guess: &Trajectory,
        scene: &Scene,
        polytope: &InputPolytope,
        tolerance: f64,
        max_iterations: usize,
    ) -> SqpResult {
        self.sqp_active = true;
        let result = self.converge(x0, initial_guess, scene, polytope, tolerance, max_iterations);
        self.sqp_active = false;
        result
    }

    fn converge(
        &mut self,
        x0: &State,
        initial_guess: &Trajectory,
        scene: &Scene,
        polytope: &InputPolytope,
        tolerance: f64,
        max_iterations: usize,
    ) -> SqpResult {
        let horizon = self.config.horizon;
        let vehicle = self.model.vehicle;
        let x0_array: [f64; 6] = (*x0).into();
        let mut iterate = *initial_guess;
        iterate.len = horizon as u32;
        iterate.states[0] = x0_array;
        let valid = initial_guess.steps() >= horizon
            && trajectory_is_finite(initial_guess, horizon)
            && all_finite(&x0_array)
            && scene_is_finite(scene)
            && polytope_is_usable(polytope)
            && tolerance.is_finite()
            && tolerance > 0.0
            && max_iterations >= 1;
        let sides = PassingSides::of(&iterate, horizon, scene, &vehicle);
        let initial_cost = if valid {
            self.cost_with_ref(&iterate, scene.s_ref)
        } else {
            f64::NAN
        };
        let mut result = SqpResult {
            status: SqpStatus::InvalidInput,
            iterations: 0,
            qp_iterations: 0,
            trajectory: iterate,
            rolled_out: iterate,
            cost: initial_cost,
            rolled_out_cost: f64::NAN,
            initial_cost,
            slack: [0.0; 3],
            last_step: f64::INFINITY,
            last_step_length: 0.0,
            max_defect: f64::NAN,
            sides,
        };
        if !valid {
            return result;
        }
        let reference = iterate;
        result.status = SqpStatus::MaxIterations;
        if self.qp.set_precision(Precision::Sqp).is_err() {
            result.status = SqpStatus::QpFailed(QpStatus::SetupFailed);
            return result;
        }
        let mut filter: Vec<(f64, f64)> = Vec::new();
        let mut theta_max = f64::NAN;
        for _ in 0..max_iterations {
            if let Err(status) = self.prepare_at(&iterate, &reference, scene, polytope, &sides) {
                result.status = SqpStatus::QpFailed(status);
                break;
            }
            let step = self.feedback(x0);
            result.iterations += 1;
            result.qp_iterations += step.iterations;
            if step.applied_fallback {
                result.status = SqpStatus::QpFailed(step.status);
                break;
            }
            result.last_step = max_scaled_difference(&step.plan, &iterate, horizon);
            if result.last_step <= tolerance {
                iterate = step.plan;
                result.slack = step.slack;
                result.last_step_length = 1.0;
                if self.proximal == 0.0 {
                    result.status = SqpStatus::Converged;
                    break;
                }
                // A damped step is small for being damped: confirm with an undamped one.
                self.set_proximal(0.0);
                continue;
            }
            let (theta, f, _) = self.defect_and_objective(&iterate, scene);
            if theta_max.is_nan() {
                theta_max = (10.0 * theta).max(1.0);
            }
            let acceptable = |theta_new: f64, f_new: f64, filter: &[(f64, f64)]| {
                theta_new <= theta_max
                    && filter.iter().chain(std::iter::once(&(theta, f))).all(|&(t, v)| {
                        theta_new <= (1.0 - FILTER_MARGIN) * t || f_new <= v - FILTER_MARGIN * t
                    })
            };
            let mut accepted = None;
            for alpha in [1.0, 0.5, 0.25] {
                let candidate = blend(&iterate, &step.plan, alpha, horizon);
                let (theta_new, f_new, sigma) = self.defect_and_objective(&candidate, scene);
                if acceptable(theta_new, f_new, &filter) {
                    accepted = Some((alpha, candidate, theta_new, f_new, sigma));
                    break;
                }
            }
            let Some((alpha, candidate, _theta_new, f_new, sigma)) = accepted else {
                if self.proximal >= MAX_PROXIMAL {
                    result.status = SqpStatus::Stalled;
                    break;
                }
                // Damp harder and try again from the same iterate.
                self.set_proximal((self.proximal * PROXIMAL_FACTOR).max(MIN_PROXIMAL));
                continue;
            };
            // An iteration that did not lower the objective (it bought feasibility) enters the filter.
            if f_new >= f {
                filter.push((theta, f));
            }
            iterate = candidate;
            result.slack = sigma;
            result.last_step_length = alpha;
            let proximal = if alpha == 1.0 {
                let relaxed = self.proximal / PROXIMAL_FACTOR;
                if relaxed < MIN_PROXIMAL { 0.0 } else { relaxed }
            } else {
                (self.proximal * PROXIMAL_FACTOR).max(MIN_PROXIMAL)
            };
            self.set_proximal(proximal.min(MAX_PROXIMAL));
        }
        self.set_proximal(0.0);
        // A refusal leaves the solver to be rebuilt with the RTI settings at the next step.
        let _ = self.qp.set_precision(Precision::Rti);
        result.trajectory = iterate;
        result.cost = self.cost_with_ref(&iterate, scene.s_ref);
        result.rolled_out = self.roll_out(x0, &iterate, scene);
        result.rolled_out_cost = self.cost_with_ref(&result.rolled_out, scene.s_ref);
        result.max_defect = self.max_defect(&iterate, scene);
        result
    }

    /// The filter's pair at `t`: the defect `sum_k |x_{k+1} - f(x_k, u_k)|_1` and the objective with the least
    /// slack the current QP's bounds need (the obstacle windows move with `s`; holding them within one
    /// iteration keeps the comparison with the QP's own model), and that slack.
    fn defect_and_objective(&self, t: &Trajectory, scene: &Scene) -> (f64, f64, [f64; 3]) {
        let horizon = self.config.horizon;
        let sigma = required_slack(&self.bounds, t, horizon);
        let mut defect = 0.0;
        for k in 0..horizon {
            let x = t.state(k);
            let next = self
                .model
                .step(&x, &t.input(k), scene.mu, scene.road.curvature_at(x[idx::S]));
            defect += (next - t.state(k + 1)).abs().sum();
        }
        (defect, self.objective_value(t, &sigma), sigma)
    }

    /// Fill the QP around `point` (linearisation and bound centres) with `reference` as the tracked
    /// trajectory and the trajectory whose cost is reported.
    fn prepare_at(
        &mut self,
        point: &Trajectory,
        reference: &Trajectory,
        scene: &Scene,
        polytope: &InputPolytope,
        sides: &PassingSides,
    ) -> Result<(), QpStatus> {
        let horizon = self.config.horizon;
        if point.steps() < horizon
            || !trajectory_is_finite(point, horizon)
            || reference.steps() < horizon
            || !trajectory_is_finite(reference, horizon)
            || !scene_is_finite(scene)
            || !polytope_is_usable(polytope)
        {
            self.fail_prepare(reference, QpStatus::InvalidInput);
            return Err(QpStatus::InvalidInput);
        }
        let essential = EssentialRows::of(polytope);
        // The converged SQP has its own globalisation (filter and Levenberg-Marquardt damping), so its QPs
        // keep the step-limit rows (same pattern) but with a bound that never binds: 1 MN, where two inputs
        // of U(mu) differ by at most the actuator range (19 kN by default).
        let fx_step_limit = (self.config.fx_step_limit > 0.0).then(|| {
            if self.sqp_active {
                1e6
            } else {
                self.config.fx_step_limit * scene.mu * self.model.vehicle.weight()
            }
        });
        let input_rows = essential.len() + step_limit_rows(&self.config);
        if input_rows != self.qp.layout().input_rows {
            // Another number of essential rows needs another pattern (for Clarabel a new solver). This
            // happens only when mu crosses a value where a facet appears or disappears.
            self.qp.relayout(QpLayout { horizon, input_rows });
            self.set_hessian();
        }
        self.point = *point;
        self.point.len = horizon as u32;
        self.reference = *reference;
        self.reference.len = horizon as u32;

        let linearize_started = Instant::now();
        self.linearizations.clear();
        for k in 0..horizon {
            let x = self.point.state(k);
            let kappa = scene.road.curvature_at(x[idx::S]);
            self.linearizations
                .push(self.model.linearize(&x, &self.point.input(k), scene.mu, kappa));
        }
        let linearize_us = micros(linearize_started);

        let build_started = Instant::now();
        stage_bounds(
            &self.config,
            &self.model.vehicle,
            &self.point,
            scene,
            sides,
            &mut self.bounds,
        );
        for (k, lin) in self.linearizations.iter().enumerate() {
            self.qp.set_dynamics(k, lin, &self.point.states[k + 1]);
            self.qp
                .set_input_constraints(k, polytope, &essential, &self.point.inputs[k], fx_step_limit);
        }
        for k in 0..=horizon {
            self.qp.set_bounds(k, &self.bounds[k], &self.point.states[k]);
        }
        self.qp.set_gradient(
            self.config.objective,
            &self.weights,
            &self.config.tracking,
            &self.point,
            &self.reference,
            scene.s_ref,
        );
        let pushed = self.qp.finish_prepare();
        let reference_slack = required_slack(&self.bounds, &self.reference, horizon);
        let reference = self.reference;
        self.prepared = Prepared {
            failure: pushed.err().map(|_| QpStatus::SetupFailed),
            linearize_us,
            build_us: 0.0,
            s_ref: scene.s_ref,
            reference_cost: self.cost_with_ref(&reference, scene.s_ref),
            reference_slack,
            reference_objective: f64::NAN,
            elapsed_us: 0.0,
        };
        self.prepared.reference_objective = self.objective_value(&reference, &reference_slack);
        self.prepared.build_us = micros(build_started);
        match self.prepared.failure {
            Some(failure) => Err(failure),
            None => Ok(()),
        }
    }

    fn fail_prepare(&mut self, warm: &Trajectory, failure: QpStatus) {
        self.reference = *warm;
        self.reference.len = self.config.horizon as u32;
        self.prepared = Prepared {
            failure: Some(failure),
            ..Prepared::nothing()
        };
    }

    fn set_hessian(&mut self) {
        self.qp.set_hessian(
            self.config.objective,
            &self.weights,
            &self.config.tracking,
            self.proximal,
        );
    }

    fn set_proximal(&mut self, proximal: f64) {
        if self.proximal != proximal {
            self.proximal = proximal;
            self.set_hessian();
        }
    }

    fn fallback(
        &self,
        status: QpStatus,
        iterations: u32,
        mut timings: StepTimings,
        started: Instant,
    ) -> StepResult {
        let u0 = self.reference.inputs[0];
        let input = if all_finite(&u0) {
            Input::from(u0)
        } else {
            Input::zeros()
        };
        let slack = self.prepared.reference_slack;
        timings.total_us = self.prepared.elapsed_us + micros(started);
        StepResult {
            input,
            plan: self.reference,
            slack,
            cost: self.prepared.reference_cost,
            slack_penalty: self.slack_penalty(&slack),
            objective: self.prepared.reference_objective,
            warm_start_cost: self.prepared.reference_cost,
            warm_start_slack: slack,
            warm_start_objective: self.prepared.reference_objective,
            status,
            applied_fallback: true,
            iterations,
            qp_solver: self.qp.kind(),
            timings,
        }
    }

    fn cost(&self, t: &Trajectory) -> f64 {
        self.cost_with_ref(t, self.prepared.s_ref)
    }

    /// `J` of the first N steps of `t`.
    fn cost_with_ref(&self, t: &Trajectory, s_ref: f64) -> f64 {
        let horizon = self.config.horizon;
        let running: f64 = (0..horizon)
            .map(|k| self.weights.stage(&t.state(k), &t.input(k), s_ref))
            .sum();
        running + self.weights.terminal(&t.state(horizon), s_ref)
    }

    /// `sum_i beta_i sigma_i^2 + l_i sigma_i`.
    fn slack_penalty(&self, sigma: &[f64; 3]) -> f64 {
        (0..NSLACK)
            .map(|f| {
                self.weights.slack_quadratic[f] * sigma[f] * sigma[f]
                    + self.weights.slack_linear[f] * sigma[f]
            })
            .sum()
    }

    /// The QP's objective at `(t, sigma)`, constants included.
    fn objective_value(&self, t: &Trajectory, sigma: &[f64; 3]) -> f64 {
        let horizon = self.config.horizon;
        let base = match self.config.objective {
            Objective::MinimizeCost => self.cost(t),
            Objective::TrackWarmStart => {
                let w = &self.config.tracking;
                let mut total = 0.0;
                for k in 0..=horizon {
                    for i in 0..NX {
                        let e = t.states[k][i] - self.reference.states[k][i];
                        total += w.q[i] * e * e;
                    }
                    if k < horizon {
                        for j in 0..NU {
                            let e = t.inputs[k][j] - self.reference.inputs[k][j];
                            total += w.r[j] * e * e;
                        }
                    }
                }
                total
            }
        };
        base + self.slack_penalty(sigma)
    }

    /// The inputs of `t` rolled through the nonlinear model from `x0`.
    fn roll_out(&self, x0: &State, t: &Trajectory, scene: &Scene) -> Trajectory {
        let mut out = *t;
        let mut x = *x0;
        out.set_state(0, &x);
        for k in 0..self.config.horizon {
            let kappa = scene.road.curvature_at(x[idx::S]);
            x = self.model.step(&x, &t.input(k), scene.mu, kappa);
            out.set_state(k + 1, &x);
        }
        out
    }

    fn max_defect(&self, t: &Trajectory, scene: &Scene) -> f64 {
        let mut worst = 0.0_f64;
        for k in 0..self.config.horizon {
            let x = t.state(k);
            let kappa = scene.road.curvature_at(x[idx::S]);
            let next = self.model.step(&x, &t.input(k), scene.mu, kappa);
            worst = worst.max((next - t.state(k + 1)).amax());
        }
        worst
    }
}
