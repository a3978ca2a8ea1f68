//! The stage loop driven by hand: the five nodes and the recorder over the in-memory link, no processes and
//! no driver, each polled in pipeline order. Three ticks of the default scenario equal the first three ticks
//! of the run `saarti run` makes ([`runtime::run`] with the default options), bit for bit.

use runtime::link::mem::MemLink;
use runtime::node::{
    CheckerNode, Node, OptimizerNode, PlantNode, Poll, PublisherNode, Recorder, SamplerNode,
};
use runtime::scenario::Scenario;
use runtime::stages::{
    BatchPlan, CheckerStage, DegradedPolicy, OptimizerStage, PlantStage, PublisherStage, SamplerStage,
};
use runtime::{Clock, RunOptions, Strategy};

#[test]
fn three_ticks_driven_by_hand_equal_the_first_three_of_a_run() {
    let scenario = Scenario::default();
    let strategy = Strategy::SaaRti;
    let link = MemLink::new();
    let mut plant = PlantNode::new(
        PlantStage::new(&scenario).unwrap(),
        DegradedPolicy::new(&scenario),
        Clock::Lockstep,
        scenario.discretization.ts,
    );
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
