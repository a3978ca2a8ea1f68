//! Telling "no feasible trajectory exists" from "the sampler missed it" (`saarti feasibility`): for a tick
//! without a feasible candidate, the converged SQP of the optimizer (`Optimizer::solve_to_convergence`, the
//! hard input constraints `U(mu_t)`, the soft bounds with their slack) is run from several sampled guesses;
//! a trajectory is taken to exist when one of them ends with zero slack (every slack at most
//! [`ZERO_SLACK`]) and its roll-out through the controller model passes the checker's exact test (inputs in
//! `U(mu_t)`, footprint on the road and clear of the obstacles, `vx >= 0`), the test a sampled candidate
//! must pass.
//!
//! The guesses are the [`GUESSES_PER_SIDE`] least-violating candidates of the tick's own sampled set on each
//! side of the first obstacle (or overall when there is none): the SQP's slacks start from their
//! violations. "None found" is evidence, not proof, that no trajectory exists: the SQP is a local method,
//! and the obstacle's side is fixed by each guess. Where a guess's SQP ended with zero slack and only its
//! roll-out was refused ([`RunDiagnosis::refused_rollouts`]), it is a near miss: the QP's linearised bounds
//! were met and the exact test was not.

use serde::Serialize;

use model::{Candidate, ControllerModel, Input, InputPolytope, Road, Scene, State};
use optimizer::{Optimizer, PassingSide, PassingSides};
use runtime::RunOptions;
use runtime::scenario::Scenario;

use crate::StudyError;

/// Every slack at most this (m, m/s) counts as zero: the converged SQP's tolerance scale, not a judgement.
pub const ZERO_SLACK: f64 = 1e-4;
/// Least-violating candidates tried on each side of the obstacle.
pub const GUESSES_PER_SIDE: usize = 2;
/// SQP iterations per guess.
pub const SQP_ITERATIONS: usize = 60;

/// The verdict on one tick.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TickDiagnosis {
    pub tick: u64,
    pub time: f64,
    pub vx: f64,
    /// Sampled candidates of the tick, and how many were feasible.
    pub candidates: usize,
    pub feasible_candidates: usize,
    /// Guesses tried.
    pub guesses: usize,
    /// Whether one guess's converged SQP ended with zero slack and a roll-out the checker accepts.
    pub exists: bool,
    /// The smallest largest-slack over the guesses (m, m/s).
    pub smallest_slack: f64,
    /// Why the checker refused the roll-outs of the zero-slack SQP results (bits of `sampler::reasons`, or
    /// of them; 0 when there was none or one was accepted).
    pub rollout_reasons: u32,
    /// The trajectory found (the accepted roll-out) when one exists, to see what the sampler missed.
    #[serde(skip)]
    pub found: Option<Box<model::Trajectory>>,
    /// The friction estimate `mu_t` (dimensionless) the tick was sampled with, to sample it again.
    #[serde(skip)]
    pub mu_t: f64,
    /// The command applied before the tick, `(Fyf, Fx)` in N (indexed by `model::idx::FYF`, `FX`), that
    /// the tick was sampled with, to sample it again.
    #[serde(skip)]
    pub last_input: Input,
}

/// The names of the checker's reason bits in a [`TickDiagnosis::rollout_reasons`], for the CLI.
pub use sampler::reasons::names as reason_names;

/// The diagnosis of one run: every tick without a feasible candidate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunDiagnosis {
    pub scenario: String,
    pub strategy: String,
    /// Whether the run ended in an accident.
    pub accident: bool,
    pub ticks: usize,
    pub infeasible_ticks: usize,
    /// Infeasible ticks where a trajectory was found (the sampler missed it) and where none was.
    pub sampler_missed: usize,
    pub none_found: usize,
    /// Of the `none_found` ticks, those where a guess's converged SQP ended with zero slack and only the
    /// checker's exact test refused its roll-out ([`TickDiagnosis::rollout_reasons`] not 0): the QP's
    /// linearised bounds were met, the exact geometry or `U(mu_t)` of the roll-out was not.
    pub refused_rollouts: usize,
    pub per_tick: Vec<TickDiagnosis>,
}

/// The parts one diagnosis needs, built once per scenario.
pub struct Diagnoser {
    scenario: Scenario,
    sampler: sampler::Sampler,
    checker: sampler::Checker,
    optimizer: Optimizer,
    model: ControllerModel,
    candidates: Vec<Candidate>,
}

impl Diagnoser {
    pub fn new(sc: &Scenario) -> Result<Self, StudyError> {
        let sampler = sc.build_sampler()?;
        let checker = sc.build_checker()?;
        let mut config = sc.optimizer;
        config.horizon = sc.discretization.horizon;
        config.input_facets = sc.polytope.n_facets;
        let model = ControllerModel::new(sc.vehicle, sc.discretization.ts);
        let optimizer = Optimizer::new(config, sc.solver.clone(), model, sc.limits, sc.cost)?;
        Ok(Self {
            scenario: sc.clone(),
            candidates: vec![Candidate::zeroed(); sc.sampler.max_candidates()],
            sampler,
            checker,
            optimizer,
            model,
        })
    }

    /// The tick at measured state `x` with the input applied last `last_input` and the friction estimate
    /// `mu` (the scene is the scenario's road and obstacles, `s_ref = 0`).
    pub fn diagnose(
        &mut self,
        tick: u64,
        time: f64,
        x: &State,
        last_input: &Input,
        mu: f64,
    ) -> Result<TickDiagnosis, StudyError> {
        let sc = &self.scenario;
        let scene = Scene::new(Road::new(&sc.road), &sc.obstacles(), mu, 0.0);
        let polytope = InputPolytope::new(&sc.vehicle, &sc.limits, mu, sc.polytope.n_facets);
        self.sampler.prepare(x, last_input, &scene, None)?;
        let count = self.sampler.candidate_count();
        let candidates = &mut self.candidates[..count];
        self.sampler.generate_parallel(0, candidates)?;
        let horizon = sc.discretization.horizon;
        // per side: the least-violating candidates, (violation, index)
        let mut sides: [Vec<(f64, usize)>; 2] = [Vec::new(), Vec::new()];
        let mut feasible = 0;
        for (i, c) in candidates.iter().enumerate() {
            let choice = self.checker.assess(c, &scene, &polytope);
            if choice.feasible() {
                feasible += 1;
            }
            let side = match PassingSides::of(&c.trajectory, horizon, &scene, &sc.vehicle)
                .as_slice()
                .first()
            {
                Some(PassingSide::Left) => 0,
                _ => 1,
            };
            let key = if choice.feasible() { 0.0 } else { choice.violation };
            if key.is_finite() {
                sides[side].push((key, i));
            }
        }
        let mut guesses = Vec::new();
        for side in &mut sides {
            side.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            guesses.extend(side.iter().take(GUESSES_PER_SIDE).map(|&(_, i)| i));
        }
        let mut exists = false;
        let mut smallest_slack = f64::INFINITY;
        let mut rollout_reasons = 0;
        let mut found = None;
        for &i in &guesses {
            let guess = self.candidates[i].trajectory;
            let result =
                self.optimizer
                    .solve_to_convergence(x, &guess, &scene, &polytope, 1e-6, SQP_ITERATIONS);
            let slack = result.slack.iter().fold(0.0_f64, |m, &v| m.max(v));
            smallest_slack = smallest_slack.min(slack);
            if slack <= ZERO_SLACK {
                let rolled = Candidate {
                    trajectory: self.roll_out(x, &result.trajectory, &scene),
                    ..Candidate::zeroed()
                };
                let verdict = self.checker.assess(&rolled, &scene, &polytope);
                if verdict.feasible() {
                    exists = true;
                    rollout_reasons = 0;
                    found = Some(Box::new(rolled.trajectory));
                    break;
                }
                rollout_reasons |= verdict.reasons;
            }
        }
        Ok(TickDiagnosis {
            tick,
            time,
            vx: x[model::idx::VX],
            candidates: count,
            feasible_candidates: feasible,
            guesses: guesses.len(),
            exists,
            smallest_slack,
            rollout_reasons,
            found,
            mu_t: mu,
            last_input: *last_input,
        })
    }
}

impl Diagnoser {
    /// The inputs of `plan` rolled out from `x` through the controller model with the sampler's rule that
    /// brakes cannot drive the car backwards (a braking force that would make `vx` negative is reduced so
    /// that `vx` drops to 1e-9 of its value), as a candidate is.
    fn roll_out(&self, x: &State, plan: &model::Trajectory, scene: &Scene) -> model::Trajectory {
        let mut out = *plan;
        let n = self.scenario.discretization.horizon;
        out.len = n as u32;
        let mut state = *x;
        out.states[0] = state.into();
        let mass_per_step = self.scenario.vehicle.mass / self.scenario.discretization.ts;
        for k in 0..n {
            let mut u = plan.input(k);
            let kappa = scene.road.curvature_at(state[model::idx::S]);
            let mut next = self.model.step(&state, &u, scene.mu, kappa);
            let (vx, fx) = (state[model::idx::VX], u[model::idx::FX]);
            if next[model::idx::VX] < 0.0 && vx >= 0.0 && fx < 0.0 {
                u[model::idx::FX] = -(mass_per_step * vx) * (1.0 - 1e-9);
                next = self.model.step(&state, &u, scene.mu, kappa);
            }
            out.inputs[k] = u.into();
            out.states[k + 1] = next.into();
            state = next;
        }
        out
    }
}

/// Run the scenario in closed loop (in-process, `options`) and diagnose every tick without a feasible
/// candidate.
pub fn diagnose_run(sc: &Scenario, options: &RunOptions) -> Result<RunDiagnosis, StudyError> {
    let outcome = runtime::inproc::run_inproc(sc, options)?;
    let trim = plant::steady_cornering(
        &sc.vehicle,
        sc.initial_speed,
        sc.initial_curvature(),
        sc.friction.at(0.0),
    )?;
    let mut diagnoser = Diagnoser::new(sc)?;
    let mut per_tick = Vec::new();
    for (t, r) in outcome.records.iter().enumerate() {
        if r.feasible > 0 {
            continue;
        }
        let x = State::new(r.s, r.d, r.dpsi, r.psidot, r.vx, r.vy);
        let last = match t {
            0 => trim.command,
            _ => {
                let p = &outcome.records[t - 1];
                Input::new(p.fyf_cmd, p.fx_cmd)
            }
        };
        per_tick.push(diagnoser.diagnose(r.tick, r.time, &x, &last, r.mu_t)?);
    }
    let sampler_missed = per_tick.iter().filter(|d| d.exists).count();
    let refused_rollouts = per_tick
        .iter()
        .filter(|d| !d.exists && d.rollout_reasons != 0)
        .count();
    Ok(RunDiagnosis {
        scenario: sc.name.clone(),
        strategy: options.strategy.name().to_string(),
        accident: outcome.summary.accident,
        ticks: outcome.records.len(),
        infeasible_ticks: per_tick.len(),
        sampler_missed,
        none_found: per_tick.len() - sampler_missed,
        refused_rollouts,
        per_tick,
    })
}

/// The split of one cell of the study (road x strategy, over the initial conditions).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CellSplit {
    pub road: String,
    pub strategy: String,
    pub ticks: usize,
    pub infeasible_ticks: usize,
    pub sampler_missed: usize,
    pub none_found: usize,
    /// Of `none_found`, the ticks with a zero-slack SQP plan whose roll-out was refused
    /// ([`RunDiagnosis::refused_rollouts`]).
    pub refused_rollouts: usize,
    /// The same over the cell's accident-free runs.
    pub accident_free_ticks: usize,
    pub accident_free_infeasible_ticks: usize,
    pub accident_free_sampler_missed: usize,
}

/// Diagnose every run of the Monte Carlo study of `base` (`runs_per_cell` draws per cell, `seed`) on `jobs`
/// threads (0: all cores): the split per road and strategy.
pub fn diagnose_study(
    base: &Scenario,
    runs_per_cell: usize,
    seed: u64,
    jobs: usize,
) -> Result<Vec<CellSplit>, StudyError> {
    use rayon::prelude::*;
    let specs = crate::montecarlo::table_specs(base, runs_per_cell, seed, None);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs).build()?;
    let runs = pool.install(|| {
        specs
            .par_iter()
            .map(|spec| {
                let sc = crate::montecarlo::run_scenario(base, spec);
                let diagnosis = diagnose_run(&sc, &RunOptions::inproc(spec.strategy))?;
                Ok((spec.road.name().to_string(), diagnosis.accident, diagnosis))
            })
            .collect::<Result<Vec<_>, StudyError>>()
    })?;
    let mut cells: Vec<CellSplit> = Vec::new();
    for (road, accident, d) in runs {
        let position = cells
            .iter()
            .position(|c| c.road == road && c.strategy == d.strategy);
        let cell = match position {
            Some(i) => &mut cells[i],
            None => {
                cells.push(CellSplit {
                    road: road.clone(),
                    strategy: d.strategy.clone(),
                    ticks: 0,
                    infeasible_ticks: 0,
                    sampler_missed: 0,
                    none_found: 0,
                    refused_rollouts: 0,
                    accident_free_ticks: 0,
                    accident_free_infeasible_ticks: 0,
                    accident_free_sampler_missed: 0,
                });
                cells.last_mut().expect("just pushed")
            }
        };
        cell.ticks += d.ticks;
        cell.infeasible_ticks += d.infeasible_ticks;
        cell.sampler_missed += d.sampler_missed;
        cell.none_found += d.none_found;
        cell.refused_rollouts += d.refused_rollouts;
        if !accident {
            cell.accident_free_ticks += d.ticks;
            cell.accident_free_infeasible_ticks += d.infeasible_ticks;
            cell.accident_free_sampler_missed += d.sampler_missed;
        }
    }
    Ok(cells)
}
