//! Running a scenario, in this process or across processes: both run the same nodes ([`crate::node`]) and
//! return the same [`RunOutcome`], assembled by the same recorder.

use crate::node::{NodeError, Recording};
use crate::options::{Clock, Mode, RunOptions};
use crate::record::{TickRecord, TickTiming};
use crate::scenario::Scenario;
use crate::stages::{RunEnd, StageError};
use crate::summary::{RunSummary, TimingSummary};

/// Everything a run produced.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    pub summary: RunSummary,
    pub records: Vec<TickRecord>,
    pub timings: Vec<TickTiming>,
    /// The plan of every tick (the optimizer's X*), for pictures and analysis.
    pub plans: Vec<model::Trajectory>,
}

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Stage(#[from] StageError),
    #[error(transparent)]
    Node(#[from] NodeError),
    #[error(transparent)]
    Link(#[from] crate::link::LinkError),
    /// In-process lockstep: a pass over the nodes produced nothing, so nothing will ever come.
    #[error("the in-process pipeline stalled at tick {tick}: no stage could proceed")]
    Stalled { tick: u64 },
    /// The multi-process pipeline failed (a child, the start-up, the namespace).
    #[error(transparent)]
    Pipeline(#[from] crate::launcher::PipelineError),
    /// The recording ended without the run's final state.
    #[error("the recording of the run is incomplete: {0}")]
    Incomplete(&'static str),
}

impl RunError {
    /// Whether the scenario itself is the problem (bad input: exit code 2) rather than the run.
    pub fn is_bad_scenario(&self) -> bool {
        matches!(self, RunError::Stage(StageError::Trim(_) | StageError::Config(_)))
    }
}

impl RunOutcome {
    /// The outcome of a finished recording.
    pub fn new(scenario: &Scenario, options: &RunOptions, recording: Recording) -> Result<Self, RunError> {
        let last = recording
            .final_state
            .ok_or(RunError::Incomplete("no final state"))?;
        let end = recording
            .end
            .ok_or(RunError::Incomplete("the final state ends no run"))?;
        let mut timing = TimingSummary::from_ticks(&recording.timings);
        if options.mode == Mode::Ipc {
            timing.hops_us = msg::Topic::CONTROL
                .iter()
                .filter(|t| !recording.hops_us[t.index()].is_empty())
                .map(|t| {
                    (
                        t.path().to_string(),
                        crate::record::Percentiles::of(&recording.hops_us[t.index()]),
                    )
                })
                .collect();
        }
        if options.clock == Clock::Realtime {
            timing.deadline_misses = Some(recording.records.iter().filter(|r| r.degraded).count() as u64);
        }
        let summary = RunSummary::new(
            &scenario.name,
            options.strategy,
            scenario.friction.at(0.0),
            options.mode,
            options.clock,
            &recording.records,
            end,
            last.state[0],
            last.time,
            scenario.vehicle.fz_front() / scenario.vehicle.weight(),
            timing,
        );
        Ok(Self {
            summary,
            records: recording.records,
            timings: recording.timings,
            plans: recording.plans,
        })
    }

    /// How the run ended.
    pub fn end(&self) -> RunEnd {
        self.summary.end
    }
}

/// Run the scenario with the given options.
pub fn run(scenario: &Scenario, options: &RunOptions) -> Result<RunOutcome, RunError> {
    match options.mode {
        Mode::Inproc => crate::inproc::run_inproc(scenario, options),
        Mode::Ipc => crate::launcher::run_ipc(scenario, options),
    }
}
