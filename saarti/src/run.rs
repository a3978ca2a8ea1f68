//! Running a scenario: the in-process closed loop of Algorithm 1 (`--mode inproc`) and the multi-process
//! pipeline (`--mode ipc`), both over the same stage code of [`crate::stages`].

use std::time::Instant;

use model::Candidate;
use model::ipc::Namespace;
use model::msg::{MsgHeader, PlanMsg, PlantStateMsg, SceneMsg, WarmStartMsg};

use crate::record::{TickRecord, TickTiming, tick_record};
use crate::scenario::Scenario;
use crate::stages::{
    BatchPlan, CheckerStage, OptimizerStage, PlantStage, PublisherStage, RunEnd, SamplerStage, StageError,
};
use crate::strategy::Strategy;
use crate::summary::{RunSummary, TimingSummary};

/// Where the stages run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// All stages in this process, called in sequence.
    Inproc,
    /// One process per stage over iceoryx2 shared memory.
    Ipc,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Inproc => "inproc",
            Mode::Ipc => "ipc",
        }
    }
}

/// How the plant's ticks are paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Clock {
    /// The plant waits for the plan of each tick: deterministic, bit-identical across modes.
    Lockstep,
    /// The plant ticks on the wall clock and uses the newest plan.
    Realtime,
}

impl Clock {
    pub fn name(self) -> &'static str {
        match self {
            Clock::Lockstep => "lockstep",
            Clock::Realtime => "realtime",
        }
    }
}

#[derive(Debug, Clone)]
pub struct RunOptions {
    pub strategy: Strategy,
    pub mode: Mode,
    pub clock: Clock,
    pub namespace: Namespace,
    pub spin: bool,
    /// Extra readers of `optimizer/plan` to wait for before the run starts (ipc mode).
    pub observers: usize,
}

impl RunOptions {
    pub fn inproc(strategy: Strategy) -> Self {
        Self {
            strategy,
            mode: Mode::Inproc,
            clock: Clock::Lockstep,
            namespace: Namespace::default(),
            spin: false,
            observers: 0,
        }
    }
}

/// Everything a run produced.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    pub summary: RunSummary,
    pub records: Vec<TickRecord>,
    pub timings: Vec<TickTiming>,
    /// The plan of every tick (the optimizer's X*), for pictures and analysis.
    pub plans: Vec<model::Trajectory>,
}

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Stage(#[from] StageError),
    #[error("sampler: {0}")]
    Sampler(#[from] sampler::SamplerError),
    #[error("checker: no candidate to check at tick {0}")]
    NoCandidate(u64),
    #[error("{0}")]
    Pipeline(String),
}

/// Run the scenario with the given options.
pub fn run(scenario: &Scenario, options: &RunOptions) -> Result<RunOutcome, RunError> {
    match options.mode {
        Mode::Inproc => run_inproc(scenario, options.strategy),
        Mode::Ipc => crate::pipeline::run_ipc(scenario, options),
    }
}

/// The stages of one in-process closed loop, with their message buffers allocated once.
pub struct InprocLoop {
    pub plant: PlantStage,
    publisher: PublisherStage,
    sampler: SamplerStage,
    checker: CheckerStage,
    optimizer: OptimizerStage,
    batch: Vec<Candidate>,
    state: PlantStateMsg,
    scene: SceneMsg,
    warm: WarmStartMsg,
    plan: PlanMsg,
}

/// A scene message with no obstacles, to be overwritten.
pub fn empty_scene() -> SceneMsg {
    let road = model::Road::new(&model::RoadConfig::default());
    SceneMsg {
        header: MsgHeader::new(0),
        scene: model::Scene::new(road, &[], 1.0, 0.0),
    }
}

/// A zeroed warm-start message, to be overwritten.
pub fn empty_warm_start() -> WarmStartMsg {
    WarmStartMsg {
        header: MsgHeader::new(0),
        candidate: Candidate::zeroed(),
        cost: 0.0,
        feasible: 0,
        _pad: 0,
        min_clearance: 0.0,
        counts: Default::default(),
        upstream_compute_ns: [0; 2],
    }
}

/// A zeroed plan message, to be overwritten.
pub fn empty_plan() -> PlanMsg {
    PlanMsg {
        header: MsgHeader::new(0),
        input: [0.0; 2],
        mu: 0.0,
        trajectory: model::Trajectory::zeroed(),
        status: 0,
        iterations: 0,
        fallback: 0,
        warm_start_feasible: 0,
        slack: [0.0; 3],
        cost: 0.0,
        warm_start_cost: 0.0,
        warm_start_index: 0,
        warm_start_origin: 0,
        warm_start_clearance: 0.0,
        counts: Default::default(),
        upstream_compute_ns: [0; 3],
    }
}

/// One tick's outcome in the in-process loop.
pub struct TickOutcome {
    pub record: TickRecord,
    pub timing: TickTiming,
    pub end: Option<RunEnd>,
}

impl InprocLoop {
    pub fn new(scenario: &Scenario, strategy: Strategy) -> Result<Self, RunError> {
        let plant = PlantStage::new(scenario)?;
        let sampler = SamplerStage::new(scenario)?;
        let state = plant.initial_state();
        Ok(Self {
            publisher: PublisherStage::new(scenario, strategy),
            checker: CheckerStage::new(scenario)?,
            optimizer: OptimizerStage::new(scenario, strategy)?,
            batch: vec![Candidate::zeroed(); sampler.capacity()],
            sampler,
            plant,
            state,
            scene: empty_scene(),
            warm: empty_warm_start(),
            plan: empty_plan(),
        })
    }

    /// The plan of the last tick.
    pub fn plan(&self) -> &PlanMsg {
        &self.plan
    }

    /// The warm start of the last tick.
    pub fn warm_start(&self) -> &WarmStartMsg {
        &self.warm
    }

    /// The scene of the last tick.
    pub fn scene(&self) -> &SceneMsg {
        &self.scene
    }

    /// One tick of Algorithm 1: scene, candidates in batches, check, optimise, apply.
    pub fn tick(&mut self) -> Result<TickOutcome, RunError> {
        let tick = self.state.header.tick;
        let started = Instant::now();
        self.publisher.process(&self.state, &mut self.scene);
        let t_publisher = Instant::now();

        let total = self.sampler.prepare(&self.state, &self.scene)?;
        let t_prepared = Instant::now();
        let plan = BatchPlan::new(total, BatchPlan::DEFAULT_BATCHES);
        self.checker.begin(tick, &self.scene);
        let mut sampler_s = (t_prepared - t_publisher).as_secs_f64();
        let mut checker_s = t_prepared.elapsed().as_secs_f64();
        for b in 0..plan.count() {
            let range = plan.range(b);
            let t0 = Instant::now();
            self.sampler.fill(range.start, &mut self.batch[range.clone()])?;
            let t1 = Instant::now();
            self.checker.check(&self.scene, &self.batch[range]);
            let t2 = Instant::now();
            sampler_s += (t1 - t0).as_secs_f64();
            checker_s += (t2 - t1).as_secs_f64();
        }
        let t_finish = Instant::now();
        if self.checker.finish(&mut self.warm).is_none() {
            return Err(RunError::NoCandidate(tick));
        }
        let t_checked = Instant::now();
        checker_s += (t_checked - t_finish).as_secs_f64();
        self.optimizer
            .process(&self.state, &self.scene, &self.warm, &mut self.plan);
        let t_planned = Instant::now();
        self.sampler.remember_plan(&self.plan);

        let margins = self.plant.plan_margins(&self.plan);
        let (cost, next, end) = self.plant.apply(&self.plan);
        let record = tick_record(&self.state, &self.plan, &next, cost, margins);
        let us = |s: f64| s * 1e6;
        let timing = TickTiming {
            tick,
            publisher_us: us((t_publisher - started).as_secs_f64()),
            sampler_us: us(sampler_s),
            checker_us: us(checker_s),
            optimizer_us: us((t_planned - t_checked).as_secs_f64()),
            cycle_us: us((t_planned - started).as_secs_f64()),
        };
        self.state = next;
        Ok(TickOutcome { record, timing, end })
    }

    pub fn state_msg(&self) -> &PlantStateMsg {
        &self.state
    }
}

/// The closed loop in this process.
pub fn run_inproc(scenario: &Scenario, strategy: Strategy) -> Result<RunOutcome, RunError> {
    let mut lp = InprocLoop::new(scenario, strategy)?;
    let max_ticks = (scenario.termination.max_time / scenario.discretization.ts).ceil() as usize + 1;
    let mut records = Vec::with_capacity(max_ticks);
    let mut timings = Vec::with_capacity(max_ticks);
    let mut plans = Vec::with_capacity(max_ticks);
    let end = loop {
        let outcome = lp.tick()?;
        records.push(outcome.record);
        timings.push(outcome.timing);
        plans.push(lp.plan().trajectory);
        if let Some(end) = outcome.end {
            break end;
        }
    };
    let last = lp.state_msg();
    let summary = RunSummary::new(
        &scenario.name,
        strategy.name(),
        scenario.friction.at(0.0),
        Mode::Inproc.name(),
        Clock::Lockstep.name(),
        &records,
        end,
        last.state[0],
        last.time,
        scenario.vehicle.fz_front() / scenario.vehicle.weight(),
        TimingSummary::from_ticks(&timings),
    );
    Ok(RunOutcome {
        summary,
        records,
        timings,
        plans,
    })
}
