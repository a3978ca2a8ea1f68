//! The checker's fast path (each candidate stopped at its first violation, the least-violating measure only
//! when nothing is feasible, in a second pass) against the reference full check, on the candidate sets of
//! closed-loop runs: every initial condition, wet and dry, adaptive and not. On every tick: the same feasible
//! set, the same chosen candidate (index and bits), the same cost and clearance, and, on ticks without a
//! feasible candidate, the same least-violating warm start with the same violation.

use model::Candidate;
use msg::{Payload, PlanMsg, PlantStateMsg, SceneMsg, WarmStartMsg};
use runtime::Strategy;
use runtime::scenario::{Preset, Scenario};
use runtime::stages::{
    BatchPlan, Command, OptimizerInput, OptimizerStage, PlantStage, PublisherStage, SamplerBatch,
    SamplerStage, Stage,
};
use sampler::{Selection, SelectionStatus};

#[test]
fn the_fast_path_chooses_what_the_full_check_chooses_on_closed_loop_ticks() {
    let mut ticks = 0;
    let mut without_feasible = 0;
    for preset in Preset::ALL {
        for mu in [0.55, 0.95] {
            for strategy in [Strategy::SaaRti, Strategy::NonAdaptive] {
                // obstacles near and far, on either side, as the Monte Carlo study draws them
                for (ds, d) in [(15.0, 0.0), (11.0, -1.0), (22.0, 1.2), (30.0, 0.4)] {
                    let mut scenario = Scenario::preset(preset);
                    scenario.friction = plant::FrictionMap::uniform(mu);
                    scenario.obstacles = vec![runtime::scenario::ObstacleSpec { ds, d, radius: 1.0 }];
                    let (n, empty) = compare_run(&scenario, strategy);
                    ticks += n;
                    without_feasible += empty;
                }
            }
        }
    }
    assert!(ticks >= 500, "{ticks} ticks");
    assert!(
        without_feasible >= 20,
        "only {without_feasible} ticks without a feasible candidate"
    );
}

/// One closed loop (driven by the fast path's warm start), comparing both checks on every tick; returns the
/// ticks and those without a feasible candidate.
fn compare_run(scenario: &Scenario, strategy: Strategy) -> (usize, usize) {
    let mut plant = PlantStage::new(scenario).unwrap();
    let mut publisher = PublisherStage::new(scenario, strategy);
    let mut sampler = SamplerStage::new(scenario).unwrap();
    let mut optimizer = OptimizerStage::new(scenario, strategy).unwrap();
    let checker = scenario.build_checker().unwrap();
    let batches = BatchPlan::of(scenario);
    let mut candidates = vec![Candidate::zeroed(); batches.total];
    let mut state = plant.initial_state();
    let mut scene = SceneMsg::zeroed();
    let mut warm = WarmStartMsg::zeroed();
    let mut plan = PlanMsg::zeroed();
    let (mut ticks, mut empty) = (0, 0);
    loop {
        publisher.step(&state, &mut scene).unwrap();
        let total = sampler.prepare(&state, &scene).unwrap();
        let layout = BatchPlan {
            total,
            per_batch: batches.per_batch,
        };
        let parts: Vec<std::ops::Range<usize>> = (0..layout.count()).map(|b| layout.range(b)).collect();
        for range in &parts {
            sampler
                .step(
                    SamplerBatch { first: range.start },
                    &mut candidates[range.clone()],
                )
                .unwrap();
        }
        let (s, u) = (&scene.scene, &scene.input_set);
        let mut full = Selection::new();
        let mut fast = Selection::new();
        let mut first_failures = sampler::FirstFailures::default();
        for range in &parts {
            checker.check_full(&candidates[range.clone()], s, u, &mut full);
            checker.screen(&candidates[range.clone()], s, u, &mut fast, &mut first_failures);
        }
        let batches = parts.iter().map(|r| &candidates[r.clone()]);
        let chosen = checker.finish(batches, &first_failures, s, u, &mut fast);
        let tick = state.header.tick;
        let what = format!(
            "{} mu {} {strategy} tick {tick}",
            scenario.name,
            scenario.friction.at(0.0)
        );
        assert_eq!(fast.status(), full.status(), "{what}");
        assert_eq!(fast.counts.total, full.counts.total, "{what}");
        assert_eq!(fast.counts.feasible, full.counts.feasible, "{what}");
        let (a, b) = (fast.chosen().unwrap(), full.chosen().unwrap());
        assert_eq!(a.index, b.index, "{what}");
        assert_eq!(a.cost.to_bits(), b.cost.to_bits(), "{what}");
        assert_eq!(a.min_clearance.to_bits(), b.min_clearance.to_bits(), "{what}");
        assert_eq!(a.violation.to_bits(), b.violation.to_bits(), "{what}");
        let reference = full.chosen_in(&candidates).unwrap();
        // the candidate's bits (Debug prints every f64 exactly and NaN as NaN; `==` would fail on NaN)
        assert!(
            format!("{:?}", chosen.unwrap_or(reference)) == format!("{reference:?}"),
            "{what}: the candidate differs"
        );
        for c in &candidates[..total] {
            assert_eq!(
                checker.screen_one(c, s, u).feasible(),
                checker.assess_full(c, s, u).feasible(),
                "{what}: candidate {}",
                c.index
            );
        }
        if full.status() == SelectionStatus::LeastViolating {
            empty += 1;
        }
        ticks += 1;

        // the loop goes on with the warm start both chose
        warm.header = msg::MsgHeader::new(tick);
        warm.candidate = *reference;
        optimizer
            .step(
                OptimizerInput {
                    state: &state,
                    scene: &scene,
                    warm_start: &warm,
                },
                &mut plan,
            )
            .unwrap();
        sampler.remember_plan(&plan);
        let mut next: PlantStateMsg = state;
        plant.step(Command::of_plan(&plan), &mut next).unwrap();
        state = next;
        if plant.end().is_some() {
            return (ticks, empty);
        }
    }
}
