//! The result of a run: the JSON contract of DESIGN section 10 and a human-readable line.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::options::{Clock, Mode, Strategy};
use crate::record::{Percentiles, TickRecord, TickTiming};
use crate::stages::RunEnd;

/// How a run ended (the summary's `end`, DESIGN section 12).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum End {
    /// The vehicle came to a stop.
    Stopped,
    /// The footprint touched an obstacle or left the road.
    Accident,
    /// The scenario's time ran out.
    Horizon,
    /// A stage failed and the run could not go on (the plant died, `--on-failure stop`, a write error, ...):
    /// exit code 1.
    Failed,
    /// SIGINT or SIGTERM stopped the run: exit code 130 or 143.
    Interrupted,
}

impl From<RunEnd> for End {
    fn from(end: RunEnd) -> Self {
        match end {
            RunEnd::Stopped => End::Stopped,
            RunEnd::Accident => End::Accident,
            RunEnd::Horizon => End::Horizon,
        }
    }
}

/// One injected fault and what became of it (ticks of the run).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FaultReport {
    /// kill, term, stall or corrupt.
    pub kind: String,
    pub stage: String,
    /// The tick at which it was injected.
    pub at_tick: u64,
    /// The tick at which the supervisor (or, for a corrupt message, a reader) noticed it: the newest plant
    /// state the runner had seen then, as `at_tick` is the newest at the injection.
    pub detected_tick: Option<u64>,
    /// Wall time from the injection (the signal sent) to the supervisor's noticing it, µs; what "within two
    /// ticks" means in lockstep, where the plant waits and the ticks do not advance. None for a corrupt
    /// message (its own stage sends it; a reader notices it).
    #[serde(default)]
    pub detection_us: Option<u64>,
    /// The tick from which the stage worked again.
    pub recovered_tick: Option<u64>,
}

/// How a run went beside what the recording shows: a failure or interrupt, the faults and restarts.
#[derive(Debug, Clone, Default)]
pub struct Ending {
    /// The run failed or was interrupted: the end and why.
    pub abort: Option<(End, String)>,
    pub signal: Option<i32>,
    pub faults: Vec<FaultReport>,
    pub restarts: u32,
}

/// Wall-clock timing summary of a run, µs.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TimingSummary {
    /// The whole tick, from the measured state to the input to apply.
    pub cycle_us: Percentiles,
    /// Compute time per stage: publisher, sampler, checker, optimizer.
    pub stages_us: BTreeMap<String, Percentiles>,
    /// One-way latency per service (ipc mode only).
    #[serde(skip_serializing_if = "BTreeMap::is_empty", default)]
    pub hops_us: BTreeMap<String, Percentiles>,
    /// Ticks whose plan was late (realtime clock only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub deadline_misses: Option<u64>,
}

impl TimingSummary {
    pub fn from_ticks(timings: &[TickTiming]) -> Self {
        let column = |f: fn(&TickTiming) -> f64| -> Vec<f64> { timings.iter().map(f).collect() };
        let mut stages_us = BTreeMap::new();
        stages_us.insert(
            "publisher".to_string(),
            Percentiles::of(&column(|t| t.publisher_us)),
        );
        stages_us.insert("sampler".to_string(), Percentiles::of(&column(|t| t.sampler_us)));
        stages_us.insert("checker".to_string(), Percentiles::of(&column(|t| t.checker_us)));
        stages_us.insert(
            "optimizer".to_string(),
            Percentiles::of(&column(|t| t.optimizer_us)),
        );
        Self {
            cycle_us: Percentiles::of(&column(|t| t.cycle_us)),
            stages_us,
            hops_us: BTreeMap::new(),
            deadline_misses: None,
        }
    }
}

/// The summary of one closed-loop run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    pub scenario: String,
    pub strategy: Strategy,
    /// True friction at the start of the road.
    pub mu_act: f64,
    pub mode: Mode,
    pub clock: Clock,
    /// The optimizer's QP solver (`optimizer.qp_solver`, `--qp-solver`).
    #[serde(default)]
    pub qp_solver: optimizer::QpSolverKind,
    /// Realised closed-loop cost J_cl = sum_t q(x_t, u_t) + sigma_t' beta sigma_t.
    pub j_cl: f64,
    /// The slack part of J_cl, sum_t sigma_t' beta sigma_t.
    pub j_cl_slack: f64,
    pub accident: bool,
    pub collision: bool,
    pub off_road: bool,
    pub stopped: bool,
    pub end: End,
    /// Why the run failed or was interrupted (empty otherwise).
    #[serde(skip_serializing_if = "String::is_empty", default)]
    pub failure: String,
    /// The signal that interrupted the run (2 SIGINT, 15 SIGTERM).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub signal: Option<i32>,
    /// Faults injected (`--inject`) and when they were noticed and recovered from.
    pub faults: Vec<FaultReport>,
    /// Stages the supervisor restarted.
    pub restarts: u32,
    /// Ticks commanded by anything but the tick's own plan (the degraded-command policy).
    pub degraded_ticks: u64,
    /// Arc length covered from the detection to the end of the run, m.
    pub stop_distance_m: f64,
    /// Control ticks run.
    pub ticks: u64,
    /// Duration of the run, s.
    pub duration_s: f64,
    /// Smallest footprint-obstacle clearance of the run, m.
    pub min_clearance_m: f64,
    /// Largest gap between commanded and delivered front force (Fyf, Fxf) over the run, N.
    pub max_front_force_gap_n: f64,
    /// Ticks at which the solver failed and the warm start's input was applied.
    pub fallbacks: u64,
    /// Ticks at which no candidate was feasible.
    pub infeasible_ticks: u64,
    /// Smallest footprint-obstacle clearance along any tick's plan (the records' `plan_obstacle_clearance`),
    /// m: negative when some plan overlaps an obstacle.
    pub min_plan_clearance_m: f64,
    /// Ticks whose plan overlaps an obstacle although the QP used no lateral slack (`slack_d <= 1e-6` m): the
    /// QP's obstacle bounds let it through (docs/CHOICES.md).
    pub plan_overlap_ticks: u64,
    pub timing: TimingSummary,
}

/// Lateral slack below which a tick's QP counts as having used none, m (the solver's slacks at an inactive
/// bound are of order 1e-9).
const PLAN_SLACK_FREE: f64 = 1e-6;

impl RunSummary {
    /// Summarise a run from its records (the deterministic part) and its timings.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        scenario: &str,
        strategy: Strategy,
        mu_act: f64,
        mode: Mode,
        clock: Clock,
        records: &[TickRecord],
        end: End,
        final_s: f64,
        final_time: f64,
        fx_front_share: f64,
        timing: TimingSummary,
    ) -> Self {
        let collision = records.iter().any(|r| r.collision);
        let off_road = records.iter().any(|r| r.off_road);
        let gap = records
            .iter()
            .map(|r| (r.fyf_cmd - r.fyf_act).hypot(r.fx_cmd * fx_front_share - r.fxf_act))
            .fold(0.0, f64::max);
        Self {
            scenario: scenario.to_string(),
            strategy,
            mu_act,
            mode,
            clock,
            qp_solver: optimizer::QpSolverKind::default(),
            j_cl: records.iter().map(|r| r.stage_cost).sum(),
            j_cl_slack: records.iter().map(|r| r.slack_cost).sum(),
            accident: collision || off_road,
            collision,
            off_road,
            stopped: end == End::Stopped,
            end,
            failure: String::new(),
            signal: None,
            faults: Vec::new(),
            restarts: 0,
            degraded_ticks: records.iter().filter(|r| r.degraded).count() as u64,
            stop_distance_m: final_s - records.first().map_or(0.0, |r| r.s),
            ticks: records.len() as u64,
            duration_s: final_time,
            min_clearance_m: records
                .iter()
                .map(|r| r.obstacle_clearance)
                .fold(f64::INFINITY, f64::min),
            max_front_force_gap_n: gap,
            fallbacks: records.iter().filter(|r| r.fallback).count() as u64,
            infeasible_ticks: records.iter().filter(|r| !r.warm_start_feasible).count() as u64,
            min_plan_clearance_m: records
                .iter()
                .map(|r| r.plan_obstacle_clearance)
                .fold(f64::INFINITY, f64::min),
            plan_overlap_ticks: records
                .iter()
                .filter(|r| r.plan_obstacle_clearance < 0.0 && r.slack_d <= PLAN_SLACK_FREE)
                .count() as u64,
            timing,
        }
    }

    /// One line for people.
    pub fn human(&self) -> String {
        let outcome = if self.end == End::Failed {
            format!("FAILED after {} ticks ({})", self.ticks, self.failure)
        } else if self.end == End::Interrupted {
            format!("INTERRUPTED after {} ticks", self.ticks)
        } else if self.collision {
            "COLLISION".to_string()
        } else if self.off_road {
            "OFF ROAD".to_string()
        } else if self.stopped {
            format!("stopped after {:.1} m", self.stop_distance_m)
        } else {
            format!("not stopped after {:.1} s", self.duration_s)
        };
        format!(
            "{} {} mu_act={:.2} [{} {} {}]: {outcome}, J_cl={:.3}, {} ticks, min clearance {:.2} m, cycle p50 {:.0} us p99 {:.0} us",
            self.scenario,
            self.strategy,
            self.mu_act,
            self.mode,
            self.clock,
            self.qp_solver.name(),
            self.j_cl,
            self.ticks,
            self.min_clearance_m,
            self.timing.cycle_us.p50,
            self.timing.cycle_us.p99
        )
    }
}
