//! The five stages of Algorithm 1 as plain library code operating on the pipeline's payload types: no IPC
//! here. `--mode inproc` calls them in sequence on in-memory messages; the `plant`, `publisher`, `sampler`,
//! `checker` and `optimizer` processes call the very same code on messages in shared memory. That is what
//! makes the two modes give identical records.

use model::msg::{MsgHeader, PlanMsg, PlantStateMsg, SceneMsg, WarmStartMsg};
use model::{CostWeights, Input, Obstacle, Road, State, idx};
use plant::{FrictionMap, Plant, steady_cornering};
use publisher::{FrictionAdaptation, ScenePublisher};

use crate::scenario::{Scenario, Termination};
use crate::strategy::Strategy;

/// Why a stage could not be built from a scenario.
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    #[error("initial condition: {0}")]
    Trim(#[from] plant::TrimError),
    #[error(transparent)]
    Config(#[from] model::ConfigError),
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RunEnd {
    /// Speed fell below the stop speed.
    Stopped,
    /// The footprint touched an obstacle or left the road.
    Accident,
    /// The time limit passed first.
    TimeOut,
}

/// A tick's share of J_cl: `q(x_t, u_t) + sigma_t' beta sigma_t`, and the slack part of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickCost {
    pub total: f64,
    pub slack: f64,
}

/// The plant process's stage: integrates the vehicle under the plan's input and reports the ground truth.
pub struct PlantStage {
    plant: Plant,
    initial: PlantStateMsg,
    weights: CostWeights,
    termination: Termination,
    ts: f64,
    s_ref: f64,
    tick: u64,
}

impl PlantStage {
    pub fn new(scenario: &Scenario) -> Result<Self, StageError> {
        let road = Road::new(&scenario.road);
        let mu0 = scenario.friction.at(0.0);
        let trim = steady_cornering(
            &scenario.vehicle,
            scenario.initial_speed,
            scenario.initial_curvature(),
            mu0,
        )?;
        let plant = Plant::new(
            scenario.vehicle,
            road,
            scenario.friction.clone(),
            &scenario.obstacles(),
            trim.state,
        );
        let (margin, clearance) = plant.safety_margins(&trim.state);
        let initial = PlantStateMsg {
            header: MsgHeader::new(0),
            time: 0.0,
            state: trim.state.into(),
            last_command: trim.command.into(),
            actual_forces: [
                trim.forces.fy_front,
                trim.forces.fy_rear,
                trim.forces.fx_front,
                trim.forces.fx_rear,
            ],
            steer: trim.setpoint.steer,
            min_road_margin: margin,
            min_obstacle_clearance: clearance,
            mu_act: mu0,
            accident: 0,
            run_over: 0,
        };
        Ok(Self {
            plant,
            initial,
            weights: scenario.cost,
            termination: scenario.termination,
            ts: scenario.discretization.ts,
            s_ref: 0.0,
            tick: 0,
        })
    }

    /// The state message of tick 0: the vehicle in steady cornering with the trim command.
    pub fn initial_state(&self) -> PlantStateMsg {
        self.initial
    }

    /// Apply the plan of the current tick for one step: returns the share of J_cl of this tick and the state
    /// message of the next tick (flagged `run_over` when the run ends there).
    pub fn apply(&mut self, plan: &PlanMsg) -> (TickCost, PlantStateMsg, Option<RunEnd>) {
        let x_now = *self.plant.state();
        let u = Input::from(plan.input);
        let slack_cost = self.weights.slack_penalty(&plan.slack);
        let stage_cost = self.weights.stage(&x_now, &u, self.s_ref) + slack_cost;
        let sample = self.plant.advance(&u, plan.mu, self.ts);
        self.tick += 1;
        let accident = u32::from(sample.collision) | (u32::from(sample.off_road) << 1);
        let end = if accident != 0 {
            Some(RunEnd::Accident)
        } else if sample.state[idx::VX] < self.termination.stop_speed {
            Some(RunEnd::Stopped)
        } else if sample.time >= self.termination.max_time - 1e-9 {
            Some(RunEnd::TimeOut)
        } else {
            None
        };
        let a = sample.actual;
        let next = PlantStateMsg {
            header: MsgHeader::new(self.tick),
            time: sample.time,
            state: sample.state.into(),
            last_command: u.into(),
            actual_forces: [a.fy_front, a.fy_rear, a.fx_front, a.fx_rear],
            steer: sample.setpoint.steer,
            min_road_margin: sample.min_road_margin,
            min_obstacle_clearance: sample.min_obstacle_clearance,
            mu_act: self.plant.friction().at(sample.state[idx::S]),
            accident,
            run_over: u32::from(end.is_some()),
        };
        (
            TickCost {
                total: stage_cost,
                slack: slack_cost,
            },
            next,
            end,
        )
    }

    pub fn state(&self) -> &State {
        self.plant.state()
    }

    /// The smallest road margin and obstacle clearance of the footprint along `plan`'s trajectory, m, by the
    /// plant's geometry (negative: the plan itself leaves the road or overlaps an obstacle). A length beyond
    /// `MAX_HORIZON` (a malformed message) is cut to it; states that are not finite are skipped.
    pub fn plan_margins(&self, plan: &PlanMsg) -> (f64, f64) {
        let steps = (plan.trajectory.len as usize).min(model::MAX_HORIZON);
        plan.trajectory.states[..=steps]
            .iter()
            .filter(|x| x.iter().all(|v| v.is_finite()))
            .map(|x| self.plant.safety_margins(&State::from(*x)))
            .fold((f64::INFINITY, f64::INFINITY), |(m, c), (dm, dc)| {
                (m.min(dm), c.min(dc))
            })
    }
}

/// The publisher process's stage: the scene of each tick with the friction estimate.
pub struct PublisherStage {
    publisher: ScenePublisher<Box<dyn Fn(f64) -> f64 + Send>>,
}

impl PublisherStage {
    pub fn new(scenario: &Scenario, strategy: Strategy) -> Self {
        let friction: FrictionMap = scenario.friction.clone();
        let adaptation = if strategy.adapts() {
            FrictionAdaptation::Adaptive
        } else {
            FrictionAdaptation::Fixed
        };
        let obstacles: Vec<Obstacle> = scenario.obstacles();
        Self {
            publisher: ScenePublisher::new(
                Road::new(&scenario.road),
                &obstacles,
                adaptation,
                scenario.estimator,
                Box::new(move |s| friction.at(s)),
                0.0,
                scenario.discretization.ts,
            ),
        }
    }

    pub fn process(&mut self, state: &PlantStateMsg, out: &mut SceneMsg) {
        out.header = MsgHeader::new(state.header.tick);
        out.scene = self.publisher.scene(state.header.tick, &State::from(state.state));
    }
}

/// How the sampler's candidates of one tick are split into shared-memory batches (DESIGN section 9: several
/// batches per tick so the checker starts while the next is being made).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BatchPlan {
    /// Candidates of the tick, the previous plan included.
    pub total: usize,
    /// Candidates per batch (the last one may be shorter).
    pub per_batch: usize,
}

impl BatchPlan {
    /// Batches per tick by default.
    pub const DEFAULT_BATCHES: usize = 4;

    pub fn new(total: usize, batches: usize) -> Self {
        let batches = batches.clamp(1, total.max(1));
        Self {
            total,
            per_batch: total.div_ceil(batches).max(1),
        }
    }

    pub fn count(&self) -> usize {
        self.total.div_ceil(self.per_batch)
    }

    /// Index range of batch `b`.
    pub fn range(&self, b: usize) -> std::ops::Range<usize> {
        let start = (b * self.per_batch).min(self.total);
        start..(start + self.per_batch).min(self.total)
    }
}

/// The sampler process's stage: candidates of each tick, written into caller-provided batches.
pub struct SamplerStage {
    sampler: sampler::Sampler,
    previous_plan: model::Trajectory,
    has_previous_plan: bool,
}

impl SamplerStage {
    pub fn new(scenario: &Scenario) -> Result<Self, StageError> {
        Ok(Self {
            sampler: sampler::Sampler::new(&scenario.sampler, scenario.vehicle, scenario.discretization)?,
            previous_plan: model::Trajectory::zeroed(),
            has_previous_plan: false,
        })
    }

    /// Candidates per tick: the grid plus the previous plan.
    pub fn capacity(&self) -> usize {
        self.sampler.grid_size() + 1
    }

    /// Remember the optimizer's plan of the last tick: it becomes the last candidate of the next one.
    pub fn remember_plan(&mut self, plan: &PlanMsg) {
        self.previous_plan = plan.trajectory;
        self.has_previous_plan = plan.trajectory.len > 0;
    }

    /// Set up the tick from the measured state and the scene; returns how many candidates it has.
    pub fn prepare(
        &mut self,
        state: &PlantStateMsg,
        scene: &SceneMsg,
    ) -> Result<usize, sampler::SamplerError> {
        let previous = self.has_previous_plan.then_some(&self.previous_plan);
        self.sampler.prepare(
            &State::from(state.state),
            &Input::from(state.last_command),
            &scene.scene,
            previous,
        )?;
        Ok(self.sampler.candidate_count())
    }

    /// Fill one batch in place (candidates `first .. first + out.len()`), in parallel.
    pub fn fill(&self, first: usize, out: &mut [model::Candidate]) -> Result<(), sampler::SamplerError> {
        self.sampler.generate_parallel(first, out)
    }
}

/// The checker process's stage: reads each batch in place, keeps the running selection, and copies out
/// only the candidate that is the best so far.
pub struct CheckerStage {
    checker: sampler::Checker,
    vehicle: model::VehicleParams,
    limits: model::ActuatorLimits,
    n_facets: usize,
    selection: sampler::Selection,
    chosen: model::Candidate,
    polytope: model::InputPolytope,
    tick: u64,
    seen: usize,
}

impl CheckerStage {
    pub fn new(scenario: &Scenario) -> Result<Self, StageError> {
        let polytope = model::InputPolytope::new(
            &scenario.vehicle,
            &scenario.limits,
            1.0,
            scenario.polytope.n_facets,
        );
        Ok(Self {
            checker: sampler::Checker::new(&scenario.checker, scenario.vehicle, scenario.cost)?,
            vehicle: scenario.vehicle,
            limits: scenario.limits,
            n_facets: scenario.polytope.n_facets,
            selection: sampler::Selection::new(),
            chosen: model::Candidate::zeroed(),
            polytope,
            tick: 0,
            seen: 0,
        })
    }

    /// Start a tick: U(mu_t) from the scene's friction estimate.
    pub fn begin(&mut self, tick: u64, scene: &SceneMsg) {
        self.polytope = model::InputPolytope::new(&self.vehicle, &self.limits, scene.scene.mu, self.n_facets);
        self.selection = sampler::Selection::new();
        self.tick = tick;
        self.seen = 0;
    }

    /// Check one batch in place.
    pub fn check(&mut self, scene: &SceneMsg, batch: &[model::Candidate]) {
        let before = self.selection.chosen().map(|c| c.index);
        self.checker
            .check(batch, &scene.scene, &self.polytope, &mut self.selection);
        self.seen += batch.len();
        let after = self.selection.chosen().map(|c| c.index);
        if after != before
            && let Some(candidate) = self.selection.chosen_in(batch)
        {
            self.chosen = *candidate;
        }
    }

    /// Candidates checked this tick.
    pub fn seen(&self) -> usize {
        self.seen
    }

    /// The warm start of the tick. `None` when no candidate was checked.
    pub fn finish(&self, out: &mut WarmStartMsg) -> Option<()> {
        let choice = self.selection.chosen()?;
        let c = &self.selection.counts;
        out.header = MsgHeader::new(self.tick);
        out.candidate = self.chosen;
        out.cost = choice.cost;
        out.feasible = u32::from(choice.feasible());
        out.min_clearance = choice.min_clearance;
        out.counts = *c;
        Some(())
    }
}

/// Numeric code of a QP outcome as it travels in [`PlanMsg::status`].
pub fn status_code(status: optimizer::QpStatus) -> u32 {
    use optimizer::QpStatus::*;
    match status {
        Solved => 0,
        AlmostSolved => 1,
        MaxIterations => 2,
        MaxTime => 3,
        Infeasible => 4,
        NumericalError => 5,
        InvalidInput => 6,
        SetupFailed => 7,
    }
}

/// Name of a [`status_code`].
pub fn status_name(code: u32) -> &'static str {
    match code {
        0 => "solved",
        1 => "almost-solved",
        2 => "max-iterations",
        3 => "max-time",
        4 => "infeasible",
        5 => "numerical-error",
        6 => "invalid-input",
        7 => "setup-failed",
        _ => "unknown",
    }
}

/// The optimizer process's stage: one RTI step from the warm start.
pub struct OptimizerStage {
    optimizer: optimizer::Optimizer,
    vehicle: model::VehicleParams,
    limits: model::ActuatorLimits,
    n_facets: usize,
}

impl OptimizerStage {
    pub fn new(scenario: &Scenario, strategy: Strategy) -> Result<Self, StageError> {
        let mut config = scenario.optimizer;
        config.horizon = scenario.discretization.horizon;
        config.objective = strategy.objective();
        config.input_facets = scenario.polytope.n_facets;
        let model = model::ControllerModel::new(scenario.vehicle, scenario.discretization.ts);
        Ok(Self {
            optimizer: optimizer::Optimizer::new(
                config,
                scenario.solver.clone(),
                model,
                scenario.limits,
                scenario.cost,
            )?,
            vehicle: scenario.vehicle,
            limits: scenario.limits,
            n_facets: scenario.polytope.n_facets,
        })
    }

    /// Solve the tick's QP around the warm start and write the plan.
    pub fn process(
        &mut self,
        state: &PlantStateMsg,
        scene: &SceneMsg,
        warm: &WarmStartMsg,
        out: &mut PlanMsg,
    ) {
        let polytope = model::InputPolytope::new(&self.vehicle, &self.limits, scene.scene.mu, self.n_facets);
        let result = self.optimizer.step(
            &State::from(state.state),
            &warm.candidate.trajectory,
            &scene.scene,
            &polytope,
        );
        out.header = MsgHeader::new(state.header.tick);
        out.input = result.input.into();
        out.mu = scene.scene.mu;
        out.trajectory = result.plan;
        out.status = status_code(result.status);
        out.iterations = result.iterations;
        out.fallback = u32::from(result.applied_fallback);
        out.warm_start_feasible = warm.feasible;
        out.slack = result.slack;
        out.cost = result.cost;
        out.warm_start_cost = warm.cost;
        out.warm_start_index = warm.candidate.index;
        out.warm_start_origin = warm.candidate.origin;
        out.warm_start_clearance = warm.min_clearance;
        out.counts = warm.counts;
    }
}
