//! `saarti replay`: the planner run again on a recording's states and scenes, each tick checked to give the
//! recorded warm start and plan bit for bit: the determinism contract (record == replay) made usable.
//!
//! The sampler, the checker and the optimizer are the runtime's stages, driven as their nodes drive them
//! (the sampler's batches in the pipeline's split, each checked in turn, the checker's running warm start,
//! one RTI step), fed exactly what the recording says they were given: the tick's state and scene, and as
//! the sampler's previous-plan candidate the recorded plan it had. That plan is known wherever the plant's
//! state says its command came from the previous tick's plan (every tick of a lockstep run): the plan was
//! delivered before the state was published, so the sampler had it. A realtime tick after a late plan is
//! left unchecked and counted (the sampler may or may not have had that plan). Ticks replay in order, so
//! what a stage carries from tick to tick evolves as it did in the run.
//!
//! Compared: every field of the warm start and the plan the stages write, the in-horizon part of each
//! trajectory (entries past its length are unused, and in shared memory they hold whatever the sample's
//! memory held before), not the publish and compute times.

use model::{Candidate, MAX_HORIZON, Trajectory};
use msg::{CommandSource, Payload, PlanMsg, WarmStartMsg};
use runtime::stages::{
    BatchPlan, CheckerBatch, CheckerStage, OptimizerInput, OptimizerStage, SamplerBatch, SamplerStage, Stage,
    StageError,
};

use crate::recording::read::Recorded;

/// Why a replay could not run (bad input: exit code 2).
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("tick {tick}: the recording has no {what}")]
    Missing { tick: u64, what: &'static str },
    #[error("the recording has no plan: nothing to replay")]
    NoPlans,
    #[error("cannot rebuild the stages from the recorded scenario: {0}")]
    Stage(#[from] StageError),
}

/// The first thing a replay found different.
#[derive(Debug, Clone, PartialEq)]
pub struct Difference {
    pub tick: u64,
    /// `warm start` or `plan`, and the field: `plan: input[0]: recorded 1.5 (0x3ff8000000000000), replayed ...`.
    pub what: String,
}

/// What a replay found.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayReport {
    /// Ticks replayed and compared.
    pub checked: usize,
    /// Ticks left unchecked (realtime ticks whose previous plan is not known).
    pub unchecked: Vec<u64>,
    /// The first tick that differs, if any (the replay stops there).
    pub first_difference: Option<Difference>,
}

/// Compares two messages field by field and keeps the first difference.
struct Compare {
    first: Option<String>,
}

impl Compare {
    fn bits(&mut self, name: &str, index: Option<usize>, recorded: f64, replayed: f64) {
        if self.first.is_none() && recorded.to_bits() != replayed.to_bits() {
            let at = index.map(|i| format!("[{i}]")).unwrap_or_default();
            self.first = Some(format!(
                "{name}{at}: recorded {recorded:?} ({:#018x}), replayed {replayed:?} ({:#018x})",
                recorded.to_bits(),
                replayed.to_bits()
            ));
        }
    }

    fn f64s(&mut self, name: &str, recorded: &[f64], replayed: &[f64]) {
        for (i, (a, b)) in recorded.iter().zip(replayed).enumerate() {
            self.bits(name, Some(i), *a, *b);
        }
    }

    fn int(&mut self, name: &str, recorded: u64, replayed: u64) {
        if self.first.is_none() && recorded != replayed {
            self.first = Some(format!("{name}: recorded {recorded}, replayed {replayed}"));
        }
    }

    fn trajectory(&mut self, name: &str, recorded: &Trajectory, replayed: &Trajectory) {
        self.int(&format!("{name}.len"), recorded.len.into(), replayed.len.into());
        let n = (recorded.len as usize).min(MAX_HORIZON);
        if self.first.is_some() {
            return;
        }
        for k in 0..=n {
            self.f64s(
                &format!("{name}.states[{k}]"),
                &recorded.states[k],
                &replayed.states[k],
            );
        }
        for k in 0..n {
            self.f64s(
                &format!("{name}.inputs[{k}]"),
                &recorded.inputs[k],
                &replayed.inputs[k],
            );
        }
    }
}

fn warm_start_difference(recorded: &WarmStartMsg, replayed: &WarmStartMsg) -> Option<String> {
    let mut c = Compare { first: None };
    c.int("tick", recorded.header.tick, replayed.header.tick);
    c.int(
        "flags",
        recorded.header.flags.into(),
        replayed.header.flags.into(),
    );
    let (a, b) = (&recorded.candidate, &replayed.candidate);
    c.int("candidate.index", a.index.into(), b.index.into());
    c.int("candidate.origin", a.origin.into(), b.origin.into());
    c.bits(
        "candidate.lateral_target",
        None,
        a.lateral_target,
        b.lateral_target,
    );
    c.bits("candidate.duration", None, a.duration, b.duration);
    c.bits("candidate.acceleration", None, a.acceleration, b.acceleration);
    c.trajectory("candidate.trajectory", &a.trajectory, &b.trajectory);
    c.bits("cost", None, recorded.cost, replayed.cost);
    c.int("feasible", recorded.feasible.into(), replayed.feasible.into());
    c.bits(
        "min_clearance",
        None,
        recorded.min_clearance,
        replayed.min_clearance,
    );
    let (a, b) = (&recorded.counts, &replayed.counts);
    for (name, x, y) in [
        ("counts.total", a.total, b.total),
        ("counts.feasible", a.feasible, b.feasible),
        ("counts.friction", a.friction, b.friction),
        ("counts.actuator", a.actuator, b.actuator),
        ("counts.off_road", a.off_road, b.off_road),
        ("counts.collision", a.collision, b.collision),
        ("counts.negative_speed", a.negative_speed, b.negative_speed),
        ("counts.malformed", a.malformed, b.malformed),
    ] {
        c.int(name, x.into(), y.into());
    }
    c.first.map(|f| format!("warm start: {f}"))
}

fn plan_difference(recorded: &PlanMsg, replayed: &PlanMsg) -> Option<String> {
    let mut c = Compare { first: None };
    c.int("tick", recorded.header.tick, replayed.header.tick);
    c.int(
        "flags",
        recorded.header.flags.into(),
        replayed.header.flags.into(),
    );
    c.f64s("input", &recorded.input, &replayed.input);
    c.bits("mu", None, recorded.mu, replayed.mu);
    c.trajectory("trajectory", &recorded.trajectory, &replayed.trajectory);
    c.int("status", recorded.status.into(), replayed.status.into());
    c.int(
        "iterations",
        recorded.iterations.into(),
        replayed.iterations.into(),
    );
    c.int("fallback", recorded.fallback.into(), replayed.fallback.into());
    c.int("qp_solver", recorded.qp_solver.into(), replayed.qp_solver.into());
    c.f64s("slack", &recorded.slack, &replayed.slack);
    c.bits("cost", None, recorded.cost, replayed.cost);
    c.first.map(|f| format!("plan: {f}"))
}

fn find<T: Payload>(items: &[T], tick: u64) -> Option<&T> {
    items.iter().find(|m| m.header().tick == tick)
}

/// Replay the recording: every tick with a recorded plan, in order, until the first that differs.
pub fn replay(recorded: &Recorded) -> Result<ReplayReport, ReplayError> {
    let scenario = &recorded.scenario;
    if recorded.plans.is_empty() {
        return Err(ReplayError::NoPlans);
    }
    let mut sampler = SamplerStage::new(scenario)?;
    let mut checker = CheckerStage::new(scenario)?;
    let mut optimizer = OptimizerStage::new(scenario, recorded.strategy)?;
    let split = BatchPlan::of(scenario);
    let per_batch = split.per_batch;
    // the whole tick, batch by batch, as the checker's node holds it until the tick is done
    let mut batch = vec![Candidate::zeroed(); split.total];
    // kept across ticks as the checker's node keeps it
    let mut best = WarmStartMsg::zeroed();
    let mut plan = PlanMsg::zeroed();
    let mut report = ReplayReport {
        checked: 0,
        unchecked: Vec::new(),
        first_difference: None,
    };
    let mut ticks: Vec<u64> = recorded.plans.iter().map(|p| p.header.tick).collect();
    ticks.sort_unstable();
    ticks.dedup();
    for tick in ticks {
        let missing = |what| ReplayError::Missing { tick, what };
        let state = find(&recorded.states, tick).ok_or(missing("plant state"))?;
        let scene = find(&recorded.scenes, tick).ok_or(missing("scene"))?;
        let recorded_plan = find(&recorded.plans, tick).ok_or(missing("plan"))?;
        if tick > 0 {
            let from_previous_plan =
                state.command_source() == Some(CommandSource::Plan) && state.command_plan_tick + 1 == tick;
            if !from_previous_plan {
                report.unchecked.push(tick);
                continue;
            }
            let previous = find(&recorded.plans, tick - 1).ok_or(missing("plan of the tick before"))?;
            sampler.remember_plan(previous);
        }
        let total = sampler.prepare(state, scene)?;
        let layout = BatchPlan { total, per_batch };
        checker.begin(tick);
        for b in 0..layout.count() {
            let range = layout.range(b);
            let candidates = &mut batch[range.clone()];
            sampler.step(SamplerBatch { first: range.start }, candidates)?;
            checker.step(
                CheckerBatch {
                    scene,
                    candidates: &batch[range],
                },
                &mut best,
            )?;
        }
        // the tick's batches, for the second pass when nothing was feasible
        let batches = (0..layout.count()).map(|b| &batch[layout.range(b)]);
        checker.finish(batches, scene, &mut best)?;
        optimizer.step(
            OptimizerInput {
                state,
                scene,
                warm_start: &best,
            },
            &mut plan,
        )?;
        report.checked += 1;
        let warm_difference = find(&recorded.warm_starts, tick).and_then(|w| warm_start_difference(w, &best));
        if let Some(what) = warm_difference.or_else(|| plan_difference(recorded_plan, &plan)) {
            report.first_difference = Some(Difference { tick, what });
            return Ok(report);
        }
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_differing_field_is_named_with_both_values() {
        let mut a = PlanMsg::zeroed();
        a.trajectory.len = 2;
        let mut b = a;
        assert_eq!(plan_difference(&a, &b), None);
        b.trajectory.states[2][1] = 0.5;
        b.cost = 1.0;
        let what = plan_difference(&a, &b).unwrap();
        assert!(
            what.starts_with("plan: trajectory.states[2][1]: recorded 0.0"),
            "{what}"
        );
        // entries past the trajectory's length are not compared
        let mut c = a;
        c.trajectory.states[5][0] = 9.0;
        assert_eq!(plan_difference(&a, &c), None);
        // a sign is a difference
        let mut d = a;
        d.input[1] = -0.0;
        assert!(plan_difference(&a, &d).unwrap().contains("input[1]"));
    }
}
