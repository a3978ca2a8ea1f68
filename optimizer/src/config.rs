//! The problem description ([`OptimizerConfig`]) and the solver settings ([`SolverSettings`]), kept apart as
//! in acados: the first says which QP is solved, the second how Clarabel solves it.

use clarabel::solver::DefaultSettings;
use clarabel::solver::traits::Settings;
use model::error::check;
use model::polytope::MAX_FRICTION_FACETS;
use model::{ConfigError, MAX_HORIZON};
use serde::{Deserialize, Serialize};

/// Half-width of a soft bound around the warm start that grows along the horizon:
/// at step `k` the bound is `centre ± (at_start + per_step k)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoundWidth {
    /// Half-width at step 0, in the unit of the bounded state (m or m/s).
    pub at_start: f64,
    /// Growth of the half-width per step, same unit per step.
    pub per_step: f64,
}

impl Default for BoundWidth {
    fn default() -> Self {
        Self {
            at_start: 2.0,
            per_step: 0.2,
        }
    }
}

impl BoundWidth {
    /// Half-width at step `k`.
    #[inline]
    pub fn at(&self, k: usize) -> f64 {
        self.at_start + self.per_step * k as f64
    }

    fn validate(&self) -> Result<(), ConfigError> {
        check::non_negative("at_start", self.at_start)?;
        check::non_negative("per_step", self.per_step)
    }
}

/// What the QP minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Objective {
    /// SAA-RTI: the cost `J` of DESIGN section 4 plus the slack penalty.
    #[default]
    MinimizeCost,
    /// The SSS-MPC baseline: the same QP and constraints, but the cost tracks the warm start,
    /// `sum_{k<=N} (x_k - x^_k)' Qt (x_k - x^_k) + sum_{k<N} (u_k - u^_k)' Rt (u_k - u^_k)` plus the slack
    /// penalty (weights in [`TrackingWeights`]).
    TrackWarmStart,
}

/// Diagonal weights of the [`Objective::TrackWarmStart`] cost.
///
/// The defaults make one metre of longitudinal error as expensive as 0.1 m of lateral error, 0.1 rad of
/// heading, 1 rad/s of yaw rate or 1 m/s of speed error, and a 10 kN input deviation as expensive as 1 m
/// of `s` error: states are followed closely, while inputs may move to bring a perturbed initial state back
/// onto the warm start.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackingWeights {
    /// Weights on `x - x^` = `[s, d, dpsi, psidot, vx, vy]`, in 1/m^2, 1/m^2, 1/rad^2, s^2/rad^2, s^2/m^2,
    /// s^2/m^2. Applied at every step `0..=N`.
    pub q: [f64; 6],
    /// Weights on `u - u^` = `[Fyf, Fx]`, 1/N^2.
    pub r: [f64; 2],
}

impl Default for TrackingWeights {
    fn default() -> Self {
        Self {
            q: [1.0, 100.0, 100.0, 1.0, 1.0, 1.0],
            r: [1e-8, 1e-8],
        }
    }
}

impl TrackingWeights {
    fn validate(&self) -> Result<(), ConfigError> {
        for (i, v) in self.q.iter().enumerate() {
            check::non_negative(&format!("q[{i}]"), *v)?;
        }
        for (i, v) in self.r.iter().enumerate() {
            check::positive(&format!("r[{i}]"), *v)?;
        }
        Ok(())
    }
}

/// Which solver solves the QP (`optimizer.qp_solver` in a scenario file: `"riccati"` or `"clarabel"`).
/// The RTI step, the converged SQP ([`crate::Optimizer::solve_to_convergence`]) and the SSS-MPC baseline
/// ([`Objective::TrackWarmStart`]) all use the one chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum QpSolverKind {
    /// The structured interior point of [`crate::riccati`]: Mehrotra predictor-corrector with a Riccati
    /// recursion over the stages (settings in [`RiccatiSettings`]). Default: it agrees with Clarabel on
    /// the closed-loop test QPs and is several times faster (crate documentation).
    #[default]
    Riccati,
    /// Clarabel's general sparse interior point (settings in [`SolverSettings`]): the reference.
    Clarabel,
}

impl QpSolverKind {
    pub const ALL: [QpSolverKind; 2] = [QpSolverKind::Riccati, QpSolverKind::Clarabel];

    /// The name used in scenario files and records.
    pub fn name(self) -> &'static str {
        match self {
            QpSolverKind::Riccati => "riccati",
            QpSolverKind::Clarabel => "clarabel",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }
}

/// The QP of one RTI step (the paper's eq. 4): horizon, soft-bound widths of DESIGN section 7, obstacle
/// clearance and the objective. Everything here describes the problem; nothing says how it is solved.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OptimizerConfig {
    /// Prediction horizon N, steps, in `1..=MAX_HORIZON`. Default 50 (5 s at Ts = 0.1 s).
    pub horizon: usize,
    /// Soft bound on `s_k` around `s^_k`, m. Default `2 + 0.2 k`.
    pub s_bound: BoundWidth,
    /// Soft bound on `d_k` around `d^_k`, m, before the road and the obstacles cut it. Default `2 + 0.04 k`.
    pub d_bound: BoundWidth,
    /// Soft bound on `vx_k` around `vx^_k`, m/s, never below 0. Default `1 + 0.1 k`.
    pub vx_bound: BoundWidth,
    /// Lateral clearance kept from an obstacle's centre beyond `radius + width / 2`, m. Default 0: the
    /// centre of mass keeps `radius + width / 2`, which clears the obstacle with a footprint aligned with the
    /// road; heading adds corner reach that this bound does not see (the checker does).
    pub obstacle_clearance_margin: f64,
    /// Whether the obstacle bound sees the footprint's heading: two rows per step on the corners on the
    /// obstacle's side, linearised in `(s, d, dpsi)` at the warm start (`bounds::CornerRow`), in place of
    /// the centre-of-mass band (which then serves only a second obstacle at the same step). Default true.
    pub heading_aware_obstacles: bool,
    /// Clearance the heading-aware rows keep between a corner and the obstacle's lateral extent, m, on top
    /// of the sagitta `|kappa| length^2 / 8` of the footprint's side on a curve. Default 0.11 (results
    /// version 8): the linearisation's error in the heading for a heading change of 0.15 rad from the warm
    /// start (`rho dpsi^2 / 2` with the corner radius `rho` = 2.38 m: 0.027 m), the bow of a corner's path
    /// between two steps (`a Ts^2 / 8` at 10 m/s^2: 0.0125 m), together 0.04 (version 7), and the plant's
    /// one-tick deviation from the plan's first step at the corners (at most 0.072 m over version 7's
    /// runs, `cargo run --release -p studies --example plan_geometry`), 0.07; docs/CHOICES.md.
    pub obstacle_corner_margin: f64,
    /// Longitudinal margin added to the window where an obstacle's bound applies, m, on top of the step's `s`
    /// bound `s_bound(k)` (the window covers every step where the QP can bring the footprint into the
    /// obstacle's `s`-range). Default 0.
    pub obstacle_window_margin: f64,
    /// Largest change of `Fx` from the linearisation point at any step of one QP, as a share of the friction
    /// budget `mu m g` (0 turns the limit off). Default 0.25. Why: with the static-load split, braking near
    /// `-mu m g` leaves the rear tyre no lateral capacity (`sqrt((mu Fzr)^2 - Fxr^2) -> 0`), a loss the
    /// linearisation at a moderately braking warm start does not see; unlimited, one QP jumped from
    /// -3.7 m/s^2 to full braking and the car ploughed off the dry curve. The limit is a hard input box
    /// around the warm start's inputs, so `Delta = 0` stays feasible; successive ticks still reach full
    /// braking when it pays, each re-linearised where the tyre actually is.
    pub fx_step_limit: f64,
    /// What the QP minimises. Default [`Objective::MinimizeCost`].
    pub objective: Objective,
    /// Weights of [`Objective::TrackWarmStart`].
    pub tracking: TrackingWeights,
    /// Number of facets of U1(mu) the QP's sparsity pattern is laid out for (as `PolytopeConfig::n_facets`).
    /// A polytope with another row count is accepted, at the price of a one-off rebuild. Default 16.
    pub input_facets: usize,
    /// The QP solver. Default [`QpSolverKind::Riccati`]. (Here rather than in [`SolverSettings`] so that
    /// the scenario key is `optimizer.qp_solver`; each solver's own settings stay in `solver`.)
    pub qp_solver: QpSolverKind,
}

impl Default for OptimizerConfig {
    fn default() -> Self {
        Self {
            horizon: 50,
            s_bound: BoundWidth {
                at_start: 2.0,
                per_step: 0.2,
            },
            d_bound: BoundWidth {
                at_start: 2.0,
                per_step: 0.04,
            },
            vx_bound: BoundWidth {
                at_start: 1.0,
                per_step: 0.1,
            },
            obstacle_clearance_margin: 0.0,
            heading_aware_obstacles: true,
            obstacle_corner_margin: 0.11,
            fx_step_limit: 0.25,
            obstacle_window_margin: 0.0,
            objective: Objective::MinimizeCost,
            tracking: TrackingWeights::default(),
            input_facets: 16,
            qp_solver: QpSolverKind::Riccati,
        }
    }
}

impl OptimizerConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.horizon == 0 || self.horizon > MAX_HORIZON {
            return Err(ConfigError::new(
                "horizon",
                format!("must be in 1..={MAX_HORIZON} steps, got {}", self.horizon),
            ));
        }
        self.s_bound.validate().map_err(|e| e.within("s_bound"))?;
        self.d_bound.validate().map_err(|e| e.within("d_bound"))?;
        self.vx_bound.validate().map_err(|e| e.within("vx_bound"))?;
        check::non_negative("obstacle_clearance_margin", self.obstacle_clearance_margin)?;
        check::in_range("obstacle_corner_margin", self.obstacle_corner_margin, 0.0, 1.0)?;
        check::in_range("fx_step_limit", self.fx_step_limit, 0.0, 10.0)?;
        check::non_negative("obstacle_window_margin", self.obstacle_window_margin)?;
        self.tracking.validate().map_err(|e| e.within("tracking"))?;
        if self.input_facets < 4 || self.input_facets > MAX_FRICTION_FACETS {
            return Err(ConfigError::new(
                "input_facets",
                format!("must be in 4..={MAX_FRICTION_FACETS}, got {}", self.input_facets),
            ));
        }
        Ok(())
    }
}

/// How the QP data reaches Clarabel each tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum QpRefresh {
    /// Build the solver once and overwrite its data in place (`update_A`, `update_q`, `update_b`): no
    /// allocation, no symbolic factorisation per tick. Measured faster (see the crate doc).
    #[default]
    Update,
    /// Build a fresh solver from the data every tick: new equilibration, ordering and symbolic factorisation.
    Rebuild,
}

/// Clarabel settings, chosen for speed on this QP. Every field maps onto a `clarabel::DefaultSettings` field;
/// the rest keep Clarabel's defaults. The measurements behind the defaults are in the crate documentation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSettings {
    /// Interior-point iteration limit. Default 30: the QP takes 9-16 iterations; a solve that needs twice
    /// that is treated as a failure (the warm start is applied), which bounds the step's time at ~4 ms.
    pub max_iter: u32,
    /// Wall-clock limit of one solve, s. Default infinity: a time limit makes the outcome depend on the
    /// machine's load and would break bit-identical lockstep runs; the iteration limit bounds time instead.
    pub time_limit: f64,
    /// Absolute duality-gap tolerance, in units of the objective. Default 1e-5 (Clarabel: 1e-8).
    pub tol_gap_abs: f64,
    /// Relative duality-gap tolerance. Default 1e-4 (Clarabel: 1e-8): J is of order 1-20, so the optimum
    /// is resolved to ~1e-3 or better, far below what separates candidate plans, and it saves 2-3 of
    /// ~15 iterations (measured: objective changes by < 3e-6 relative against 1e-8).
    pub tol_gap_rel: f64,
    /// Primal and dual feasibility tolerance (relative to the data norms). Default 1e-6 (Clarabel: 1e-8):
    /// the linearised dynamics and `H u <= h` hold to about 1e-6 of the data's magnitude (< 0.01 N on the
    /// inputs), far below the model's own error.
    pub tol_feas: f64,
    /// kappa/tau tolerance used to detect infeasibility. Default 1e-6 (Clarabel's default).
    pub tol_ktratio: f64,
    /// Ruiz equilibration of the data. Default on: P's diagonal spans 2e-4 (s) to 2e3 (slacks), and without
    /// equilibration the slack-heavy QPs take 17-19 iterations instead of 15. With [`QpRefresh::Update`] the
    /// scaling is computed when the solver is built (nominal data, or the tick that changed the pattern).
    pub equilibrate: bool,
    /// Equilibration sweeps. Default 10 (Clarabel's default); they run only when the solver is built.
    pub equilibrate_max_iter: u32,
    /// Clarabel's presolve, which drops rows with infinite bounds. Default off: every bound of this QP is
    /// finite, so there is nothing to drop, and an active presolve forbids in-place data updates.
    pub presolve: bool,
    /// Direct solver for the KKT system: `"qdldl"` (Clarabel's own LDL; `"faer"` needs Clarabel's
    /// `faer-sparse` feature, which this workspace does not enable) or `"auto"` (= qdldl here).
    /// Default `"qdldl"`.
    pub direct_solve_method: String,
    /// Static regularisation added to the KKT diagonal. Default 1e-8 (Clarabel's default): it keeps the
    /// KKT quasi-definite when some state weight is zero; turning it off saved nothing measurable.
    pub static_regularization_constant: f64,
    /// Iterative refinement of each KKT solve. Default off: refinement stalled against Clarabel's 1e-13
    /// target on this KKT and ran its 10 steps on every solve, nearly tripling the solve time (measured
    /// 6.2 ms against 2.2 ms; one step: 3.9 ms), while the objective agreed to 1e-8 relative without it.
    pub iterative_refinement: bool,
    /// Refinement steps per KKT solve at most, when refinement is on. Default 10 (Clarabel's default).
    pub iterative_refinement_max_iter: u32,
    /// Largest fraction of the step to the cone boundary the interior-point method takes. Default 0.99
    /// (Clarabel's default; 0.995 and 0.999 changed nothing measurable).
    pub max_step_fraction: f64,
    /// How the data reaches the solver each tick. Default [`QpRefresh::Update`].
    pub refresh: QpRefresh,
    /// Clarabel's per-iteration printout. Default off.
    pub verbose: bool,
    /// Settings of the Riccati interior point (`[solver.riccati]`); the fields above are Clarabel's.
    pub riccati: RiccatiSettings,
}

impl Default for SolverSettings {
    fn default() -> Self {
        Self {
            max_iter: 30,
            time_limit: f64::INFINITY,
            tol_gap_abs: 1e-5,
            tol_gap_rel: 1e-4,
            tol_feas: 1e-6,
            tol_ktratio: 1e-6,
            equilibrate: true,
            equilibrate_max_iter: 10,
            presolve: false,
            direct_solve_method: "qdldl".to_string(),
            static_regularization_constant: 1e-8,
            iterative_refinement: false,
            iterative_refinement_max_iter: 10,
            max_step_fraction: 0.99,
            refresh: QpRefresh::Update,
            verbose: false,
            riccati: RiccatiSettings::default(),
        }
    }
}

impl SolverSettings {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.max_iter == 0 || self.max_iter > 1000 {
            return Err(ConfigError::new(
                "max_iter",
                format!("must be in 1..=1000, got {}", self.max_iter),
            ));
        }
        if self.equilibrate_max_iter > 1000 {
            return Err(ConfigError::new(
                "equilibrate_max_iter",
                format!("must be at most 1000, got {}", self.equilibrate_max_iter),
            ));
        }
        if self.iterative_refinement_max_iter > 1000 {
            return Err(ConfigError::new(
                "iterative_refinement_max_iter",
                format!("must be at most 1000, got {}", self.iterative_refinement_max_iter),
            ));
        }
        if self.time_limit.is_nan() || self.time_limit <= 0.0 {
            return Err(ConfigError::new(
                "time_limit",
                format!("must be > 0 s (infinity for none), got {}", self.time_limit),
            ));
        }
        check::positive("tol_gap_abs", self.tol_gap_abs)?;
        check::positive("tol_gap_rel", self.tol_gap_rel)?;
        check::positive("tol_feas", self.tol_feas)?;
        check::positive("tol_ktratio", self.tol_ktratio)?;
        self.riccati.validate().map_err(|e| e.within("riccati"))?;
        check::non_negative(
            "static_regularization_constant",
            self.static_regularization_constant,
        )?;
        if !(self.max_step_fraction > 0.0 && self.max_step_fraction < 1.0) {
            return Err(ConfigError::new(
                "max_step_fraction",
                format!("must be in (0, 1), got {}", self.max_step_fraction),
            ));
        }
        if self.equilibrate && self.equilibrate_max_iter == 0 {
            return Err(ConfigError::new(
                "equilibrate_max_iter",
                "must be at least 1 when equilibrate is on",
            ));
        }
        if self.presolve && self.refresh == QpRefresh::Update {
            return Err(ConfigError::new(
                "presolve",
                "Clarabel refuses in-place data updates after presolve; use refresh = \"rebuild\" or turn it off",
            ));
        }
        self.to_clarabel().validate().map_err(|e| {
            ConfigError::new(
                "direct_solve_method",
                format!("Clarabel refused the settings: {e}"),
            )
        })
    }

    /// The Clarabel settings these map onto.
    pub fn to_clarabel(&self) -> DefaultSettings<f64> {
        DefaultSettings {
            max_iter: self.max_iter,
            time_limit: self.time_limit,
            verbose: self.verbose,
            tol_gap_abs: self.tol_gap_abs,
            tol_gap_rel: self.tol_gap_rel,
            tol_feas: self.tol_feas,
            tol_ktratio: self.tol_ktratio,
            equilibrate_enable: self.equilibrate,
            equilibrate_max_iter: self.equilibrate_max_iter,
            presolve_enable: self.presolve,
            direct_kkt_solver: true,
            direct_solve_method: self.direct_solve_method.clone(),
            static_regularization_enable: self.static_regularization_constant > 0.0,
            static_regularization_constant: self.static_regularization_constant,
            iterative_refinement_enable: self.iterative_refinement,
            iterative_refinement_max_iter: self.iterative_refinement_max_iter,
            max_step_fraction: self.max_step_fraction,
            // Structural zeros carry the fixed pattern that in-place updates rely on.
            input_sparse_dropzeros: false,
            // Only the faer and Pardiso back ends use threads; pin them to one so they never contend with the
            // sampler's rayon pool on a 2-core machine.
            max_threads: 1,
            ..DefaultSettings::default()
        }
    }
}

/// Settings of the Riccati interior point ([`crate::riccati`]). Tolerances are on the QP's scaled deviation
/// variables (m, m/s, rad, kN, and the slacks); "relative" means relative to the largest of 1 and the data's
/// magnitude (gradient, dynamics defects and initial state, finite bounds). The measurements behind the
/// defaults are in the crate documentation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RiccatiSettings {
    /// Iteration limit. Default 50: the closed-loop QPs take 9-20 iterations at the default tolerances; a
    /// solve that needs more is a failure (the warm start is applied), which bounds the step's time.
    pub max_iter: u32,
    /// Absolute duality-gap tolerance `sum lambda t`, in units of the objective. Default 1e-8 (the
    /// loosest the agreement test, issue 11, allows; the SSS-MPC objective is often below 1e-2).
    pub tol_gap_abs: f64,
    /// Duality gap relative to `|objective|` (objective without constants). Default 1e-6, the stated
    /// objective tolerance (the loosest issue 11 allows): on the 257 closed-loop test QPs the objective is
    /// within 4.3e-7 of Clarabel's tight optimum, at 13.9 iterations on average against 15.0 with 1e-8
    /// (crate documentation).
    pub tol_gap_rel: f64,
    /// Stationarity, dynamics and inequality residuals, relative. Default 1e-9.
    pub tol_feas: f64,
    /// The reduced tolerances for [`crate::QpStatus::AlmostSolved`] when the iteration stops early (limit
    /// or numerical trouble). Defaults 5e-5 (gap, absolute and relative) and 1e-6 (feasibility).
    pub reduced_tol_gap_abs: f64,
    pub reduced_tol_gap_rel: f64,
    pub reduced_tol_feas: f64,
    /// Infeasibility: the iterate's multipliers form a certificate when `||E'pi + G'lambda||_inf` is at most
    /// this share of the certificate's value `-(e'pi + h'lambda)`. Default 1e-9: far below what a solvable
    /// QP of this size can show (its ratio is at least 1 / ||z||_1, ~1e-4 here).
    pub tol_infeasible: f64,
    /// Fraction of the step to the boundary taken. Default 0.995.
    pub max_step_fraction: f64,
    /// Barrier parameter of the cold start (`lambda t = initial_mu` on every side). Default 1.
    pub initial_mu: f64,
    /// Least initial slack `t` of a side (at the linearisation point, a side closer to its bound than this
    /// starts at this distance). Default 1.
    pub initial_slack_floor: f64,
    /// Polish the solution on its active set after the interior point (a few regularised, refined Newton
    /// steps with the active sides as equalities; kept only when it is feasible and optimal to the
    /// tolerances). Default off for the RTI step; the converged SQP's QPs always polish.
    pub polish: bool,
}

impl Default for RiccatiSettings {
    fn default() -> Self {
        Self {
            max_iter: 50,
            tol_gap_abs: 1e-8,
            tol_gap_rel: 1e-6,
            tol_feas: 1e-9,
            reduced_tol_gap_abs: 5e-5,
            reduced_tol_gap_rel: 5e-5,
            reduced_tol_feas: 1e-6,
            tol_infeasible: 1e-9,
            max_step_fraction: 0.995,
            initial_mu: 1.0,
            initial_slack_floor: 1.0,
            polish: false,
        }
    }
}

impl RiccatiSettings {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.max_iter == 0 || self.max_iter > 1000 {
            return Err(ConfigError::new(
                "max_iter",
                format!("must be in 1..=1000, got {}", self.max_iter),
            ));
        }
        check::positive("tol_gap_abs", self.tol_gap_abs)?;
        check::positive("tol_gap_rel", self.tol_gap_rel)?;
        check::positive("tol_feas", self.tol_feas)?;
        check::positive("reduced_tol_gap_abs", self.reduced_tol_gap_abs)?;
        check::positive("reduced_tol_gap_rel", self.reduced_tol_gap_rel)?;
        check::positive("reduced_tol_feas", self.reduced_tol_feas)?;
        check::positive("tol_infeasible", self.tol_infeasible)?;
        if !(self.max_step_fraction > 0.0 && self.max_step_fraction < 1.0) {
            return Err(ConfigError::new(
                "max_step_fraction",
                format!("must be in (0, 1), got {}", self.max_step_fraction),
            ));
        }
        check::positive("initial_mu", self.initial_mu)?;
        check::positive("initial_slack_floor", self.initial_slack_floor)
    }
}
