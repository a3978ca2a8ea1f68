//! The five stages of Algorithm 1 as plain library code over the pipeline's payload types: no transport
//! here. Each is a [`Stage`]: everything it needs is allocated in `new`, then `step(input, &mut output)`
//! writes its output in place (a loaned sample in shared memory, or a message of the in-memory link). The
//! tick protocol around them (which messages pair up, when a stage runs) is the nodes' ([`crate::node`]).

use model::{Candidate, Input, InputPolytope, Obstacle, Road, State, idx};
use msg::{
    CommandSource, FLAG_RUN_OVER, MsgHeader, PlanMsg, PlantStateMsg, QpSolverCode, QpStatusCode, SceneMsg,
    WarmStartMsg,
};
use plant::{FrictionMap, Plant, steady_cornering};
use publisher::{FrictionAdaptation, ScenePublisher};

use crate::options::Strategy;
use crate::scenario::{Scenario, Termination};

/// A stage of the pipeline: allocate in `new`, then one `step` per input, writing the output in place.
pub trait Stage {
    /// What one step reads (borrowed, usually in place from the transport).
    type Input<'a>;
    /// What one step writes, in place.
    type Output: ?Sized;
    fn step(&mut self, input: Self::Input<'_>, output: &mut Self::Output) -> Result<(), StageError>;
}

/// Why a stage could not be built, or could not take a step.
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    #[error("initial condition: {0}")]
    Trim(#[from] plant::TrimError),
    #[error(transparent)]
    Config(#[from] model::ConfigError),
    #[error("sampler: {0}")]
    Sampler(#[from] sampler::SamplerError),
    #[error("checker: no candidate to check at tick {0}")]
    NoCandidate(u64),
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RunEnd {
    /// Speed fell below the stop speed.
    Stopped,
    /// The footprint touched an obstacle or left the road.
    Accident,
    /// The scenario's time ran out first.
    Horizon,
}

/// How the run ends at `state`, the plant's state after a tick, if it does: an accident during the tick, the
/// speed below the stop speed, or the time limit.
pub fn run_end(state: &PlantStateMsg, termination: &Termination) -> Option<RunEnd> {
    if state.accident != 0 {
        Some(RunEnd::Accident)
    } else if state.state[idx::VX] < termination.stop_speed {
        Some(RunEnd::Stopped)
    } else if state.time >= termination.max_time - 1e-9 {
        Some(RunEnd::Horizon)
    } else {
        None
    }
}

/// Arc length where the run starts and the obstacle is detected: the cost's reference `s_0`, m.
pub const S_REF: f64 = 0.0;

/// The command the plant applies over one tick and where it came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// `(Fyf, Fx)`, N.
    pub input: [f64; 2],
    /// Friction the command's plan assumed (the actuator interface inverts the front tyre with it).
    pub mu: f64,
    pub source: CommandSource,
    /// Tick of the plan it came from.
    pub plan_tick: u64,
}

impl Command {
    /// `u*_0` of the tick's own plan.
    pub fn of_plan(plan: &PlanMsg) -> Self {
        Self {
            input: plan.input,
            mu: plan.mu,
            source: CommandSource::Plan,
            plan_tick: plan.header.tick,
        }
    }
}

/// How long the newest plan's inputs are used when plans stop coming (DESIGN section 12), s.
pub const PLAN_HOLD: f64 = 1.0;

/// Share of U(mu_t) a controlled stop may use (DESIGN section 12: brake as hard as 0.9 U(mu_t) allows).
const STOP_MARGIN: f64 = 0.9;

/// Lane-holding gains of the controlled stop: front force per metre of offset and per radian of heading
/// error, N. A car at 10 m/s 0.5 m off the lane centre turns back with about 1 kN.
const STOP_GAIN_D: f64 = 2000.0;
const STOP_GAIN_DPSI: f64 = 10_000.0;

/// What the plant applies when the plan of its tick is not in (realtime, or a stage down): the degraded-command
/// policy of DESIGN section 12.
pub struct DegradedPolicy {
    vehicle: model::VehicleParams,
    limits: model::ActuatorLimits,
    n_facets: usize,
    road: Road,
    ts: f64,
    mu_asm: f64,
}

impl DegradedPolicy {
    pub fn new(scenario: &Scenario) -> Self {
        Self {
            vehicle: scenario.vehicle,
            limits: scenario.limits,
            n_facets: scenario.polytope.n_facets,
            road: Road::new(&scenario.road),
            ts: scenario.discretization.ts,
            mu_asm: scenario.estimator.mu_asm,
        }
    }

    /// The command for `state`'s tick from the newest plan: its input for this tick (its step
    /// `tick - plan tick`) while the plan lasts and is younger than [`PLAN_HOLD`]; then a controlled stop in
    /// the lane; before any plan, the command held so far at the assumed friction `mu_asm`.
    pub fn command(&self, newest: Option<&PlanMsg>, state: &PlantStateMsg) -> Command {
        // a plan of an earlier soak episode was made for another vehicle state (never so in a plain run)
        let started = crate::episodes::episode_start(state, self.ts);
        let Some(p) = newest.filter(|p| p.header.tick >= started) else {
            return Command {
                input: state.last_command,
                mu: self.mu_asm,
                source: CommandSource::Held,
                plan_tick: state.header.tick,
            };
        };
        let steps = (p.trajectory.len as usize).min(model::MAX_HORIZON);
        let ahead = state.header.tick.saturating_sub(p.header.tick) as usize;
        if ahead < steps && ahead as f64 * self.ts <= PLAN_HOLD + 1e-9 {
            return Command {
                input: p.trajectory.inputs[ahead],
                mu: p.mu,
                source: CommandSource::PreviousPlan,
                plan_tick: p.header.tick,
            };
        }
        Command {
            input: self.controlled_stop(state, p.mu),
            mu: p.mu,
            source: CommandSource::ControlledStop,
            plan_tick: p.header.tick,
        }
    }

    /// Hold the road's heading and the lane (curvature feed-forward plus a PD on `dpsi` and `d`) and brake as
    /// hard as `0.9 U(mu)` allows beside that front force.
    fn controlled_stop(&self, state: &PlantStateMsg, mu: f64) -> [f64; 2] {
        let x = state.state;
        let (d, dpsi, vx) = (x[idx::D], x[idx::DPSI], x[idx::VX].max(0.0));
        let v = &self.vehicle;
        let kappa = self.road.curvature_at(x[idx::S]);
        let feed_forward = v.mass * vx * vx * kappa * v.lr / (v.lf + v.lr);
        let set = InputPolytope::new(v, &self.limits, mu, self.n_facets);
        // the polygon's lateral reach at Fx = 0 is at least its inscribed circle's: mu Fzf cos(pi / n)
        let lateral = STOP_MARGIN * set.semi_axis_fyf * (core::f64::consts::PI / self.n_facets as f64).cos();
        let fyf = (feed_forward - STOP_GAIN_D * d - STOP_GAIN_DPSI * dpsi).clamp(-lateral, lateral);
        // the most braking every row of 0.9 U(mu) allows beside fyf: n0 fyf + n1 fx <= 0.9 h
        let mut fx: f64 = 0.0;
        let mut lower = f64::NEG_INFINITY;
        for i in 0..set.rows() {
            let (n, h) = set.row(i);
            if n[1] < 0.0 {
                lower = lower.max((STOP_MARGIN * h - n[0] * fyf) / n[1]);
            }
        }
        if lower.is_finite() {
            fx = lower.min(0.0);
        }
        if vx <= 0.0 {
            fx = 0.0;
        }
        [fyf, fx]
    }
}

/// The plant's stage: integrates the vehicle under a command for one tick and reports the ground truth.
pub struct PlantStage {
    plant: Plant,
    initial: PlantStateMsg,
    termination: Termination,
    ts: f64,
    tick: u64,
    end: Option<RunEnd>,
    /// A soak: episodes back to back until its last tick.
    soak: Option<PlantSoak>,
}

/// The plant's part of a soak ([`crate::soak`]).
struct PlantSoak {
    episodes: crate::episodes::Episodes,
    ticks: u64,
    episode: u64,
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
            command_mu: mu0,
            command_plan_tick: 0,
            command_source: CommandSource::Held as u32,
            accident: 0,
        };
        Ok(Self {
            plant,
            initial,
            termination: scenario.termination,
            ts: scenario.discretization.ts,
            tick: 0,
            end: None,
            soak: None,
        })
    }

    /// Run `episodes` back to back (the scenario this stage was built from is episode 0's) until the state
    /// of tick `ticks`, which ends the run.
    pub fn with_soak(mut self, episodes: crate::episodes::Episodes, ticks: u64) -> Self {
        self.soak = Some(PlantSoak {
            episodes,
            ticks,
            episode: 0,
        });
        self
    }

    /// The tick after an episode's end: instead of applying the tick's command, put the vehicle in the next
    /// episode's initial condition (its draw's obstacle and friction), at the next tick and time 0.
    fn next_episode(&mut self, command: Command, next: &mut PlantStateMsg) -> Result<(), StageError> {
        let Some(soak) = self.soak.as_mut() else {
            return Ok(());
        };
        soak.episode += 1;
        let fresh = PlantStage::new(&soak.episodes.scenario(soak.episode))?;
        self.plant = fresh.plant;
        self.initial = fresh.initial;
        self.end = None;
        self.tick += 1;
        *next = self.initial;
        next.header = MsgHeader::new(self.tick);
        // where the command that was not applied came from: the record keeps saying whether the plan was late
        next.command_mu = command.mu;
        next.command_plan_tick = command.plan_tick;
        next.command_source = command.source as u32;
        self.mark_end(next);
        Ok(())
    }

    /// Flag the state that ends the run: the episode's end, or in a soak its last tick.
    fn mark_end(&mut self, next: &mut PlantStateMsg) {
        let over = match &self.soak {
            None => self.end.is_some(),
            Some(soak) => {
                if self.tick >= soak.ticks {
                    self.end = self.end.or(Some(RunEnd::Horizon));
                }
                self.tick >= soak.ticks
            }
        };
        if over {
            next.header.flags |= FLAG_RUN_OVER;
        }
    }

    /// The state message of tick 0: the vehicle in steady cornering with the trim command.
    pub fn initial_state(&self) -> PlantStateMsg {
        self.initial
    }

    /// How the run ended at the last step, if it did.
    pub fn end(&self) -> Option<RunEnd> {
        self.end
    }

    pub fn state(&self) -> &State {
        self.plant.state()
    }
}

impl Stage for PlantStage {
    type Input<'a> = Command;
    type Output = PlantStateMsg;

    /// Apply the command for one tick and write the state message of the next tick (flagged
    /// [`FLAG_RUN_OVER`] when the run ends there).
    fn step(&mut self, command: Command, next: &mut PlantStateMsg) -> Result<(), StageError> {
        if self.soak.is_some() && self.end.is_some() {
            return self.next_episode(command, next);
        }
        let u = Input::from(command.input);
        let sample = self.plant.advance(&u, command.mu, self.ts);
        self.tick += 1;
        let accident = u32::from(sample.collision) | (u32::from(sample.off_road) << 1);
        let a = sample.actual;
        *next = PlantStateMsg {
            header: MsgHeader::new(self.tick),
            time: sample.time,
            state: sample.state.into(),
            last_command: u.into(),
            actual_forces: [a.fy_front, a.fy_rear, a.fx_front, a.fx_rear],
            steer: sample.setpoint.steer,
            min_road_margin: sample.min_road_margin,
            min_obstacle_clearance: sample.min_obstacle_clearance,
            mu_act: self.plant.friction().at(sample.state[idx::S]),
            command_mu: command.mu,
            command_plan_tick: command.plan_tick,
            command_source: command.source as u32,
            accident,
        };
        self.end = run_end(next, &self.termination);
        self.mark_end(next);
        Ok(())
    }
}

/// The publisher's stage: the scene of each tick with the friction estimate and U(mu_t).
pub struct PublisherStage {
    publisher: ScenePublisher<Box<dyn Fn(f64) -> f64 + Send>>,
    vehicle: model::VehicleParams,
    limits: model::ActuatorLimits,
    n_facets: usize,
    /// A soak: the episodes' draws, and the episode under way with the tick it began at.
    soak: Option<(crate::episodes::Episodes, Strategy, u64, u64)>,
}

fn scene_publisher(
    scenario: &Scenario,
    strategy: Strategy,
) -> ScenePublisher<Box<dyn Fn(f64) -> f64 + Send>> {
    let friction: FrictionMap = scenario.friction.clone();
    let adaptation = if strategy.adapts() {
        FrictionAdaptation::Adaptive
    } else {
        FrictionAdaptation::Fixed
    };
    let obstacles: Vec<Obstacle> = scenario.obstacles();
    ScenePublisher::new(
        Road::new(&scenario.road),
        &obstacles,
        adaptation,
        scenario.estimator,
        Box::new(move |s| friction.at(s)),
        S_REF,
        scenario.discretization.ts,
    )
}

impl PublisherStage {
    pub fn new(scenario: &Scenario, strategy: Strategy) -> Self {
        Self {
            publisher: scene_publisher(scenario, strategy),
            vehicle: scenario.vehicle,
            limits: scenario.limits,
            n_facets: scenario.polytope.n_facets,
            soak: None,
        }
    }

    /// Follow the episodes of a soak, from `episode`, begun at `start_tick` (0 and 0 from the start; a
    /// restarted publisher is told the newest its runner knew of).
    pub fn with_soak(
        mut self,
        episodes: crate::episodes::Episodes,
        strategy: Strategy,
        episode: u64,
        start_tick: u64,
    ) -> Self {
        self.publisher = scene_publisher(&episodes.scenario(episode), strategy);
        self.soak = Some((episodes, strategy, episode, start_tick));
        self
    }

    /// Whether `state` belongs to the episode under way, moving on to the next one when it begins (a fresh
    /// delay line and the next draw's obstacle and friction); a state of an earlier episode (the history a
    /// restarted publisher is handed) does not.
    fn follow_episode(&mut self, state: &PlantStateMsg) -> bool {
        let Some((episodes, strategy, episode, start_tick)) = &mut self.soak else {
            return true;
        };
        let start = crate::episodes::episode_start(state, episodes.ts());
        if start < *start_tick {
            return false;
        }
        if start > *start_tick {
            *episode += 1;
            *start_tick = start;
            self.publisher = scene_publisher(&episodes.scenario(*episode), *strategy);
        }
        true
    }
}

impl PublisherStage {
    /// Remember the vehicle's position at the state's tick for the friction estimate's delay line.
    pub fn observe(&mut self, state: &PlantStateMsg) {
        if self.follow_episode(state) {
            self.publisher
                .observe(state.header.tick, &State::from(state.state));
        }
    }

    /// Ticks of state history the friction estimate needs (a restarted publisher gets them from the plant's
    /// service).
    pub fn delay_ticks(&self) -> usize {
        self.publisher.delay_ticks()
    }
}

impl Stage for PublisherStage {
    type Input<'a> = &'a PlantStateMsg;
    type Output = SceneMsg;

    /// The scene of the state's tick (its position observed, if it was not before).
    fn step(&mut self, state: &PlantStateMsg, out: &mut SceneMsg) -> Result<(), StageError> {
        self.observe(state);
        out.header = MsgHeader::new(state.header.tick);
        out.scene = self.publisher.scene_at(state.header.tick);
        out.input_set = InputPolytope::new(&self.vehicle, &self.limits, out.scene.mu, self.n_facets);
        Ok(())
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

    /// The split of a scenario's candidates (its grid plus the previous plan).
    pub fn of(scenario: &Scenario) -> Self {
        Self::new(scenario.sampler.max_candidates(), Self::DEFAULT_BATCHES)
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

/// The sampler's stage: candidates of each tick, written into caller-provided batches.
pub struct SamplerStage {
    sampler: sampler::Sampler,
    previous_plan: model::Trajectory,
    has_previous_plan: bool,
    previous_plan_tick: u64,
    ts: f64,
}

/// One batch of the sampler: candidates `first .. first + out.len()` of the tick [`SamplerStage::prepare`]d.
pub struct SamplerBatch {
    pub first: usize,
}

impl SamplerStage {
    pub fn new(scenario: &Scenario) -> Result<Self, StageError> {
        Ok(Self {
            sampler: scenario.build_sampler()?,
            previous_plan: model::Trajectory::zeroed(),
            has_previous_plan: false,
            previous_plan_tick: 0,
            ts: scenario.discretization.ts,
        })
    }

    /// Candidates per tick: the grid plus the previous plan.
    pub fn capacity(&self) -> usize {
        self.sampler.config().max_candidates()
    }

    /// Remember the optimizer's plan of the last tick: it becomes the last candidate of the next one.
    pub fn remember_plan(&mut self, plan: &PlanMsg) {
        self.previous_plan = plan.trajectory;
        self.has_previous_plan = plan.trajectory.len > 0;
        self.previous_plan_tick = plan.header.tick;
    }

    /// Set up the tick from the measured state and the scene; returns how many candidates it has.
    pub fn prepare(&mut self, state: &PlantStateMsg, scene: &SceneMsg) -> Result<usize, StageError> {
        // a plan of an earlier soak episode was made for another vehicle state (never so in a plain run)
        let current = self.previous_plan_tick >= crate::episodes::episode_start(state, self.ts);
        let previous = (self.has_previous_plan && current).then_some(&self.previous_plan);
        self.sampler.prepare(
            &State::from(state.state),
            &Input::from(state.last_command),
            &scene.scene,
            previous,
        )?;
        Ok(self.sampler.candidate_count())
    }
}

impl Stage for SamplerStage {
    type Input<'a> = SamplerBatch;
    type Output = [Candidate];

    /// Fill one batch in place, in parallel.
    fn step(&mut self, batch: SamplerBatch, out: &mut [Candidate]) -> Result<(), StageError> {
        Ok(self.sampler.generate_parallel(batch.first, out)?)
    }
}

/// The checker's stage: reads each batch in place and keeps the running selection; the output is the warm
/// start so far (the candidate is copied only when it becomes the best).
pub struct CheckerStage {
    checker: sampler::Checker,
    selection: sampler::Selection,
    /// Pass 1's first-failure steps of the tick's candidates, for pass 2.
    first_failures: sampler::FirstFailures,
    tick: u64,
    seen: usize,
}

impl CheckerStage {
    pub fn new(scenario: &Scenario) -> Result<Self, StageError> {
        Ok(Self {
            checker: scenario.build_checker()?,
            selection: sampler::Selection::new(),
            // sized for the scenario's largest tick once, so the tick path does not allocate
            first_failures: sampler::FirstFailures::with_capacity(scenario.sampler.max_candidates()),
            tick: 0,
            seen: 0,
        })
    }

    /// Start a tick.
    pub fn begin(&mut self, tick: u64) {
        self.selection = sampler::Selection::new();
        self.first_failures.clear();
        self.tick = tick;
        self.seen = 0;
    }

    /// Candidates checked this tick.
    pub fn seen(&self) -> usize {
        self.seen
    }

    /// Complete the tick's warm start. When no candidate of the tick was feasible, the least-violating one is
    /// found here, in a second pass over the tick's `batches` (which must then be all of them, in the order
    /// they were stepped, with the same scene; when some candidate was feasible they are not read). Fails
    /// when no candidate was checked.
    pub fn finish<'b, I>(
        &mut self,
        batches: I,
        scene: &SceneMsg,
        out: &mut WarmStartMsg,
    ) -> Result<(), StageError>
    where
        I: IntoIterator<Item = &'b [Candidate]>,
        I::IntoIter: Clone,
    {
        if let Some(candidate) = self.checker.finish(
            batches,
            &self.first_failures,
            &scene.scene,
            &scene.input_set,
            &mut self.selection,
        ) {
            out.candidate = *candidate;
        }
        let choice = self
            .selection
            .chosen()
            .ok_or(StageError::NoCandidate(self.tick))?;
        out.header = MsgHeader::new(self.tick);
        out.cost = choice.cost;
        out.feasible = u32::from(choice.feasible());
        out.min_clearance = choice.min_clearance;
        out.counts = self.selection.counts;
        Ok(())
    }
}

/// One batch of the checker, with the tick's scene (its U(mu_t) is the input set).
pub struct CheckerBatch<'a> {
    pub scene: &'a SceneMsg,
    pub candidates: &'a [Candidate],
}

impl Stage for CheckerStage {
    type Input<'a> = CheckerBatch<'a>;
    type Output = WarmStartMsg;

    /// The first pass over a batch: each candidate stops at its first violation; a feasible one is ranked
    /// by (fallback, within the preferred clearance, J, index) and, when it is the best so far, copied into
    /// the warm start.
    fn step(&mut self, batch: CheckerBatch<'_>, best: &mut WarmStartMsg) -> Result<(), StageError> {
        let before = self.selection.chosen().map(|c| c.index);
        self.checker.screen(
            batch.candidates,
            &batch.scene.scene,
            &batch.scene.input_set,
            &mut self.selection,
            &mut self.first_failures,
        );
        self.seen += batch.candidates.len();
        let after = self.selection.chosen().map(|c| c.index);
        if after != before
            && let Some(candidate) = self.selection.chosen_in(batch.candidates)
        {
            best.candidate = *candidate;
        }
        Ok(())
    }
}

/// The wire code of a QP outcome.
pub fn status_code(status: optimizer::QpStatus) -> QpStatusCode {
    use optimizer::QpStatus::*;
    match status {
        Solved => QpStatusCode::Solved,
        AlmostSolved => QpStatusCode::AlmostSolved,
        MaxIterations => QpStatusCode::MaxIterations,
        MaxTime => QpStatusCode::MaxTime,
        Infeasible => QpStatusCode::Infeasible,
        NumericalError => QpStatusCode::NumericalError,
        InvalidInput => QpStatusCode::InvalidInput,
        SetupFailed => QpStatusCode::SetupFailed,
    }
}

/// The optimizer's stage: one RTI step from the warm start.
pub struct OptimizerStage {
    optimizer: optimizer::Optimizer,
}

/// What one RTI step reads: the measured state, the scene (with U(mu_t)) and the checker's warm start.
pub struct OptimizerInput<'a> {
    pub state: &'a PlantStateMsg,
    pub scene: &'a SceneMsg,
    pub warm_start: &'a WarmStartMsg,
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
        })
    }
}

impl Stage for OptimizerStage {
    type Input<'a> = OptimizerInput<'a>;
    type Output = PlanMsg;

    /// Solve the tick's QP around the warm start and write the plan.
    fn step(&mut self, input: OptimizerInput<'_>, out: &mut PlanMsg) -> Result<(), StageError> {
        let scene = &input.scene.scene;
        let result = self.optimizer.step(
            &State::from(input.state.state),
            &input.warm_start.candidate.trajectory,
            scene,
            &input.scene.input_set,
        );
        out.header = MsgHeader::new(input.state.header.tick);
        out.input = result.input.into();
        out.mu = scene.mu;
        out.trajectory = result.plan;
        out.status = status_code(result.status) as u32;
        out.iterations = result.iterations;
        out.fallback = u32::from(result.applied_fallback);
        out.qp_solver = match result.qp_solver {
            optimizer::QpSolverKind::Riccati => QpSolverCode::Riccati,
            optimizer::QpSolverKind::Clarabel => QpSolverCode::Clarabel,
        } as u32;
        out.slack = result.slack;
        out.cost = result.cost;
        Ok(())
    }
}
