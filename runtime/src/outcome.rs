//! What a run produced: its records, timings, plans and summary, in one process or across processes alike.

use crate::error::RunError;
use crate::node::Recording;
use crate::options::{Clock, Mode, RunOptions};
use crate::record::{TickRecord, TickTiming};
use crate::scenario::Scenario;
use crate::summary::{End, Ending, RunSummary, TimingSummary};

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
        Self::ended(scenario, options, recording, Ending::default())
    }

    /// The outcome of a recording that may have ended early (`ending.abort`): every tick recorded so far,
    /// and the end it came to.
    pub fn ended(
        scenario: &Scenario,
        options: &RunOptions,
        recording: Recording,
        ending: Ending,
    ) -> Result<Self, RunError> {
        let (end, failure) = match (&ending.abort, recording.end) {
            (Some((end, why)), _) => (*end, why.clone()),
            (None, Some(end)) => (End::from(end), String::new()),
            (None, None) => return Err(RunError::Incomplete("the recording has no final state")),
        };
        // the run's last state: the final one, or (a run ended early) the last tick's outcome
        let (final_s, final_time) = match (&recording.final_state, recording.records.last()) {
            (Some(last), _) => (last.state[0], last.time),
            (None, Some(r)) => (r.s, r.time),
            (None, None) => (0.0, 0.0),
        };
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
            final_s,
            final_time,
            scenario.vehicle.fz_front() / scenario.vehicle.weight(),
            timing,
        );
        let mut summary = summary;
        summary.qp_solver = scenario.optimizer.qp_solver;
        summary.failure = failure;
        summary.signal = ending.signal;
        summary.faults = ending.faults;
        summary.restarts = ending.restarts;
        Ok(Self {
            summary,
            records: recording.records,
            timings: recording.timings,
            plans: recording.plans,
            messages: recording.messages,
        })
    }

    /// How the run ended.
    pub fn end(&self) -> End {
        self.summary.end
    }
}
