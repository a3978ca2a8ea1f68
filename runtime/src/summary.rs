//! The result of a run: the JSON contract of DESIGN section 10 and a human-readable line.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::options::{Clock, Mode, Strategy};
use crate::record::{Percentiles, TickRecord, TickTiming};
use crate::stages::RunEnd;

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
    /// Realised closed-loop cost J_cl = sum_t q(x_t, u_t) + sigma_t' beta sigma_t.
    pub j_cl: f64,
    /// The slack part of J_cl, sum_t sigma_t' beta sigma_t.
    pub j_cl_slack: f64,
    pub accident: bool,
    pub collision: bool,
    pub off_road: bool,
    pub stopped: bool,
    pub end: RunEnd,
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
        end: RunEnd,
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
            j_cl: records.iter().map(|r| r.stage_cost).sum(),
            j_cl_slack: records.iter().map(|r| r.slack_cost).sum(),
            accident: collision || off_road,
            collision,
            off_road,
            stopped: end == RunEnd::Stopped,
            end,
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
        let outcome = if self.collision {
            "COLLISION".to_string()
        } else if self.off_road {
            "OFF ROAD".to_string()
        } else if self.stopped {
            format!("stopped after {:.1} m", self.stop_distance_m)
        } else {
            format!("not stopped after {:.1} s", self.duration_s)
        };
        format!(
            "{} {} mu_act={:.2} [{} {}]: {outcome}, J_cl={:.3}, {} ticks, min clearance {:.2} m, cycle p50 {:.0} us p99 {:.0} us",
            self.scenario,
            self.strategy,
            self.mu_act,
            self.mode,
            self.clock,
            self.j_cl,
            self.ticks,
            self.min_clearance_m,
            self.timing.cycle_us.p50,
            self.timing.cycle_us.p99
        )
    }
}
