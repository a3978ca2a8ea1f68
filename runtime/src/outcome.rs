//! What a run produced: its records, timings, plans and summary, in one process or across processes alike.

use crate::error::RunError;
use crate::node::Recording;
use crate::options::{Clock, Mode, RunOptions};
use crate::record::{TickRecord, TickTiming};
use crate::scenario::Scenario;
use crate::stages::RunEnd;
use crate::summary::{RunSummary, TimingSummary};

/// Everything a run produced.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    pub summary: RunSummary,
    pub records: Vec<TickRecord>,
    pub timings: Vec<TickTiming>,
    /// The plan of every tick (the optimizer's X*), for pictures and analysis.
    pub plans: Vec<model::Trajectory>,
    /// The control messages as the stages published them (for recordings that replay bit for bit).
    pub messages: crate::node::Messages,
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
            messages: recording.messages,
        })
    }

    /// How the run ended.
    pub fn end(&self) -> RunEnd {
        self.summary.end
    }
}
