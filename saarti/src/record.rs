//! What a run records: one [`TickRecord`] per control tick (deterministic: the same seed and scenario give
//! the same records, in one process or across processes) and one [`TickTiming`] per tick (wall-clock, not
//! reproducible), plus the run's summary.

use serde::{Deserialize, Serialize};

use model::msg::{PlanMsg, PlantStateMsg};

/// Everything known about one control tick except wall-clock timings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TickRecord {
    pub tick: u64,
    /// Time at the start of the tick, s.
    pub time: f64,
    /// Measured state at the start of the tick.
    pub s: f64,
    pub d: f64,
    pub dpsi: f64,
    pub psidot: f64,
    pub vx: f64,
    pub vy: f64,
    /// Friction the controller assumed (mu_t) and the true friction under the vehicle.
    pub mu_t: f64,
    pub mu_act: f64,
    /// Applied command `(Fyf, Fx)`, N.
    pub fyf_cmd: f64,
    pub fx_cmd: f64,
    /// What the road delivered for it, N (front lateral, rear lateral, front and rear longitudinal).
    pub fyf_act: f64,
    pub fyr_act: f64,
    pub fxf_act: f64,
    pub fxr_act: f64,
    /// Steering angle the actuator held, rad.
    pub steer: f64,
    /// Body sideslip at the start of the tick, rad.
    pub sideslip: f64,
    /// Candidates: total, feasible, pruned by reason (a candidate counts under every reason it fails).
    pub candidates: u32,
    pub feasible: u32,
    pub pruned_friction: u32,
    pub pruned_actuator: u32,
    pub pruned_off_road: u32,
    pub pruned_collision: u32,
    pub pruned_reverse: u32,
    /// The warm start: index in the tick's set, 1 when it was the previous plan, its cost, feasibility.
    pub warm_start_index: u32,
    pub warm_start_previous_plan: bool,
    pub warm_start_feasible: bool,
    pub warm_start_cost: f64,
    /// Solver outcome, iterations, whether the warm start's input was applied instead, the plan's cost.
    pub solver_status: u32,
    pub solver_iterations: u32,
    pub fallback: bool,
    pub plan_cost: f64,
    pub slack_s: f64,
    pub slack_d: f64,
    pub slack_vx: f64,
    /// This tick's share of J_cl: q(x_t, u_t) + sigma' beta sigma.
    pub stage_cost: f64,
    /// The slack part of it, sigma' beta sigma.
    pub slack_cost: f64,
    /// Footprint margins during the tick, m: inside the road, clear of the obstacles.
    pub road_margin: f64,
    pub obstacle_clearance: f64,
    /// The same along the tick's plan (the optimizer's predicted trajectory, or the warm start it fell back
    /// to), by the plant's geometry, m: negative where the plan itself leaves the road or overlaps an
    /// obstacle. The plan's footprint is what the QP's bounds approximate; this shows how well they did.
    pub plan_road_margin: f64,
    pub plan_obstacle_clearance: f64,
    pub collision: bool,
    pub off_road: bool,
}

/// Wall-clock timings of one tick, µs.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TickTiming {
    pub tick: u64,
    pub publisher_us: f64,
    pub sampler_us: f64,
    pub checker_us: f64,
    pub optimizer_us: f64,
    /// The whole tick, from the measured state to the input to apply.
    pub cycle_us: f64,
}

/// p50 / p99 / max of a latency or compute time, µs.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Percentiles {
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

impl Percentiles {
    /// Nearest-rank percentiles of the samples (all zero when there are none).
    pub fn of(samples: &[f64]) -> Self {
        if samples.is_empty() {
            return Self::default();
        }
        let mut sorted = samples.to_vec();
        sorted.sort_by(f64::total_cmp);
        let rank = |p: f64| sorted[((p * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1];
        Self {
            p50: rank(0.50),
            p99: rank(0.99),
            max: sorted[sorted.len() - 1],
        }
    }
}

/// A tick's record from the plant's view of the tick (`state` measured at its start, `outcome` what the
/// plant did with the plan) and the plan: the same function serves in one process and across processes.
pub fn tick_record(
    state: &PlantStateMsg,
    plan: &PlanMsg,
    outcome: &PlantStateMsg,
    cost: crate::stages::TickCost,
    plan_margins: (f64, f64),
) -> TickRecord {
    let x = state.state;
    let c = &plan.counts;
    TickRecord {
        tick: state.header.tick,
        time: state.time,
        s: x[0],
        d: x[1],
        dpsi: x[2],
        psidot: x[3],
        vx: x[4],
        vy: x[5],
        mu_t: plan.mu,
        mu_act: state.mu_act,
        fyf_cmd: outcome.last_command[0],
        fx_cmd: outcome.last_command[1],
        fyf_act: outcome.actual_forces[0],
        fyr_act: outcome.actual_forces[1],
        fxf_act: outcome.actual_forces[2],
        fxr_act: outcome.actual_forces[3],
        steer: outcome.steer,
        sideslip: x[5].atan2(x[4].max(1.0)),
        candidates: c.total,
        feasible: c.feasible,
        pruned_friction: c.friction,
        pruned_actuator: c.actuator,
        pruned_off_road: c.off_road,
        pruned_collision: c.collision,
        pruned_reverse: c.negative_speed,
        warm_start_index: plan.warm_start_index,
        warm_start_previous_plan: plan.warm_start_origin == 1,
        warm_start_feasible: plan.warm_start_feasible == 1,
        warm_start_cost: plan.warm_start_cost,
        solver_status: plan.status,
        solver_iterations: plan.iterations,
        fallback: plan.fallback == 1,
        plan_cost: plan.cost,
        slack_s: plan.slack[0],
        slack_d: plan.slack[1],
        slack_vx: plan.slack[2],
        stage_cost: cost.total,
        slack_cost: cost.slack,
        road_margin: outcome.min_road_margin,
        obstacle_clearance: outcome.min_obstacle_clearance,
        plan_road_margin: plan_margins.0,
        plan_obstacle_clearance: plan_margins.1,
        collision: outcome.accident & 1 != 0,
        off_road: outcome.accident & 2 != 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_by_nearest_rank() {
        let samples: Vec<f64> = (1..=100).map(f64::from).collect();
        let p = Percentiles::of(&samples);
        assert_eq!((p.p50, p.p99, p.max), (50.0, 99.0, 100.0));
        assert_eq!(Percentiles::of(&[]), Percentiles::default());
        assert_eq!(Percentiles::of(&[3.0]).p99, 3.0);
    }
}
