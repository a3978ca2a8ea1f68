//! The stage loop driven by hand: the five nodes and the recorder over the in-memory link, no processes and
//! no driver, each polled in pipeline order. Three ticks of the default scenario equal the first three ticks
//! of the run `saarti run` makes ([`runtime::run`] with the default options), bit for bit. And the checker
//! node on its own, fed by hand: a tick is checked against the scene it had at the tick's first batch.

use runtime::link::mem::MemLink;
use runtime::node::{
    CheckerNode, Node, OptimizerNode, PlantNode, Poll, PublisherNode, Recorder, SamplerNode,
};
use runtime::scenario::Scenario;
use runtime::stages::{
    BatchPlan, CheckerStage, DegradedPolicy, OptimizerStage, PlantStage, PublisherStage, SamplerStage,
};
use runtime::{Clock, RunOptions, Strategy};

/// The plant node of `scenario` on the lockstep clock.
fn lockstep_plant(scenario: &Scenario) -> PlantNode {
    PlantNode::new(
        PlantStage::new(scenario).unwrap(),
        DegradedPolicy::new(scenario),
        Clock::Lockstep,
        scenario.discretization.ts,
    )
}

#[test]
fn three_ticks_driven_by_hand_equal_the_first_three_of_a_run() {
    let scenario = Scenario::default();
    let strategy = Strategy::SaaRti;
    let link = MemLink::new();
    let mut plant = lockstep_plant(&scenario);
    let mut publisher = PublisherNode::<MemLink>::new(PublisherStage::new(&scenario, strategy));
    let mut sampler = SamplerNode::<MemLink>::new(
        SamplerStage::new(&scenario).unwrap(),
        Clock::Lockstep,
        BatchPlan::of(&scenario),
    );
    let mut checker = CheckerNode::<MemLink>::new(CheckerStage::new(&scenario).unwrap());
    let mut optimizer = OptimizerNode::<MemLink>::new(OptimizerStage::new(&scenario, strategy).unwrap());
    let mut recorder = Recorder::<MemLink>::new(&scenario);
    let ports = (
        Node::<MemLink>::open(&plant, &link).unwrap(),
        publisher.open(&link).unwrap(),
        sampler.open(&link).unwrap(),
        checker.open(&link).unwrap(),
        optimizer.open(&link).unwrap(),
        recorder.open(&link).unwrap(),
    );

    // A pass: the plant applies the last plan and publishes the state, each stage works on it, the recorder
    // records the tick that ended. The first pass only publishes the initial state and plans for it.
    let mut passes = 0;
    while recorder.recording().records.len() < 3 {
        let polls = [
            Node::<MemLink>::poll(&mut plant, &ports.0).unwrap(),
            publisher.poll(&ports.1).unwrap(),
            sampler.poll(&ports.2).unwrap(),
            checker.poll(&ports.3).unwrap(),
            optimizer.poll(&ports.4).unwrap(),
            recorder.poll(&ports.5).unwrap(),
        ];
        // every stage has its inputs of the tick at its turn: all of them work in every pass
        assert!(polls.iter().all(|p| *p == Poll::Busy), "pass {passes}: {polls:?}");
        passes += 1;
        assert!(passes <= 4, "three ticks took more than four passes");
    }
    assert_eq!(passes, 4);
    let by_hand = &recorder.recording().records;

    let run = runtime::run(&scenario, &RunOptions::inproc(strategy)).unwrap();
    assert!(run.records.len() > 3);
    for (t, (hand, cli)) in by_hand.iter().zip(&run.records).take(3).enumerate() {
        // Debug prints every f64 exactly (and NaN as NaN)
        assert_eq!(format!("{hand:?}"), format!("{cli:?}"), "tick {t}");
        assert_eq!(hand.tick, t as u64);
        assert_eq!(recorder.recording().plans[t], run.plans[t], "plan of tick {t}");
    }
}

/// The checker checks every batch of a tick, and the tick's second pass, against the scene it had when the
/// tick's first batch came: a scene of the same tick sent again between two batches (a restarted or a forged
/// writer) changes nothing, since the second pass relies on the first pass's tests.
#[test]
fn a_tick_is_checked_against_the_scene_of_its_first_batch() {
    use model::Candidate;
    use msg::{CandidateBatchHeader, MsgHeader, SceneMsg, WarmStartMsg};
    use runtime::link::{BatchOutlet, Inlet, Link, Outlet};
    use runtime::stages::{SamplerBatch, Stage};

    let scenario = Scenario::default();
    // the first tick's state and scene, as the plant and the publisher make them
    let link = MemLink::new();
    let mut plant = lockstep_plant(&scenario);
    let mut publisher = PublisherNode::<MemLink>::new(PublisherStage::new(&scenario, Strategy::SaaRti));
    let (plant_ports, publisher_ports) = (
        Node::<MemLink>::open(&plant, &link).unwrap(),
        publisher.open(&link).unwrap(),
    );
    let states = link.inlet::<msg::PlantStateMsg>().unwrap();
    let scenes = link.inlet::<SceneMsg>().unwrap();
    Node::<MemLink>::poll(&mut plant, &plant_ports).unwrap();
    publisher.poll(&publisher_ports).unwrap();
    let state = *states.try_receive().unwrap().expect("a state").message;
    let scene = *scenes.try_receive().unwrap().expect("a scene").message;
    // its candidates, in two batches; the same tick's scene without the obstacle is the one sent again
    let mut sampler = SamplerStage::new(&scenario).unwrap();
    let total = sampler.prepare(&state, &scene).unwrap();
    let mut candidates = vec![Candidate::zeroed(); total];
    sampler.step(SamplerBatch { first: 0 }, &mut candidates).unwrap();
    let half = total / 2;
    let mut cleared = scene;
    cleared.scene.obstacle_count = 0;

    // the warm start of a checker given `first` before the first batch and `between` (if any) before the
    // second
    let warm_start = |first: &SceneMsg, between: Option<&SceneMsg>| -> WarmStartMsg {
        let link = MemLink::new();
        let mut checker = CheckerNode::<MemLink>::new(CheckerStage::new(&scenario).unwrap());
        let ports = checker.open(&link).unwrap();
        let (scene_out, batch_out) = (
            link.outlet::<SceneMsg>().unwrap(),
            link.batch_outlet(total).unwrap(),
        );
        let warm_starts = link.inlet::<WarmStartMsg>().unwrap();
        scene_out.publish(|m| *m = *first).unwrap();
        for (b, range) in [0..half, half..total].into_iter().enumerate() {
            if b == 1
                && let Some(again) = between
            {
                scene_out.publish(|m| *m = *again).unwrap();
            }
            batch_out
                .publish(range.len(), |header, out| {
                    *header = CandidateBatchHeader {
                        header: MsgHeader::new(state.header.tick),
                        batch: b as u32,
                        batch_count: 2,
                        first_index: range.start as u32,
                        total_candidates: total as u32,
                    };
                    out.copy_from_slice(&candidates[range.clone()]);
                })
                .unwrap();
            checker.poll(&ports).unwrap();
        }
        *warm_starts
            .try_receive()
            .unwrap()
            .expect("the tick's warm start")
            .message
    };
    // what the checker chose, without the header's clock readings
    let choice = |w: &WarmStartMsg| {
        format!(
            "{:?}",
            (w.candidate, w.cost, w.feasible, w.min_clearance, w.counts)
        )
    };
    let once = warm_start(&scene, None);
    let resent = warm_start(&scene, Some(&cleared));
    assert_eq!(choice(&resent), choice(&once));
    // the other scene alone gives another warm start, so the comparison above can tell them apart
    let other = warm_start(&cleared, None);
    assert_ne!(choice(&other), choice(&once));
}
