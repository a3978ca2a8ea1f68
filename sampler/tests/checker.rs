//! The checker: the same selection for any batch split and for serial and parallel checking; J is the
//! model's cost; counts by every reason; malformed input is refused rather than trusted.

mod common;

use common::*;
use model::{Candidate, CandidateOrigin, CostWeights, MAX_HORIZON, State, idx};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sampler::{FirstFailures, Selection, SelectionStatus, reasons};

/// A tick with feasible and infeasible candidates of every kind: the wet curve at 15 m/s with an
/// obstacle 25 m ahead, and the previous-plan slot filled.
fn busy_tick() -> (Vec<Candidate>, model::Scene) {
    let (x, u) = steady_cornering(15.0, 0.01, 0.0, WET);
    let scene = scene(0.01, WET, &[obstacle_ahead(0.0, 25.0, 0.0)], 0.0);
    let mut sampler = sampler();
    let mut plan = model::Trajectory::zeroed();
    plan.len = 50;
    for k in 0..50 {
        plan.inputs[k] = [1500.0, -4000.0];
    }
    sampler.prepare(&x, &u, &scene, Some(&plan)).unwrap();
    (generate_all(&sampler), scene)
}

#[test]
fn any_batch_split_and_serial_or_parallel_give_the_same_selection() {
    let (candidates, scene) = busy_tick();
    let checker = checker();
    let set = input_set(WET);
    let mut serial = Selection::new();
    checker.check_serial(&candidates, &scene, &set, &mut serial);
    let mut parallel = Selection::new();
    checker.check(&candidates, &scene, &set, &mut parallel);
    assert_eq!(serial, parallel);
    assert!(serial.counts.feasible > 0 && serial.counts.feasible < serial.counts.total);

    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for _ in 0..10 {
        // random batch boundaries, batches checked in a random order, some serially, some in parallel
        let mut cuts: Vec<usize> = (0..rng.random_range(1..20))
            .map(|_| rng.random_range(0..candidates.len()))
            .collect();
        cuts.push(0);
        cuts.push(candidates.len());
        cuts.sort_unstable();
        let mut batches: Vec<&[Candidate]> = cuts.windows(2).map(|w| &candidates[w[0]..w[1]]).collect();
        for i in (1..batches.len()).rev() {
            batches.swap(i, rng.random_range(0..=i));
        }
        let mut split = Selection::new();
        for batch in batches {
            if rng.random_bool(0.5) {
                checker.check(batch, &scene, &set, &mut split);
            } else {
                checker.check_serial(batch, &scene, &set, &mut split);
            }
        }
        assert_eq!(split, serial);
    }
    // and merging partial selections is the same as checking everything into one
    let (a, b) = candidates.split_at(400);
    let mut first = Selection::new();
    checker.check(a, &scene, &set, &mut first);
    let mut second = Selection::new();
    checker.check(b, &scene, &set, &mut second);
    second.merge(&first);
    assert_eq!(second, serial);
}

#[test]
fn the_selection_is_the_cheapest_feasible_candidate_with_the_models_cost() {
    let (candidates, scene) = busy_tick();
    let checker = checker();
    let set = input_set(WET);
    let mut selection = Selection::new();
    checker.check(&candidates, &scene, &set, &mut selection);
    assert_eq!(selection.status(), SelectionStatus::Feasible);
    let chosen = *selection.chosen().unwrap();
    assert!(chosen.feasible() && chosen.violation == 0.0);
    let weights = CostWeights::default();
    let cost_of = |c: &Candidate| {
        let n = c.trajectory.steps();
        let states: Vec<State> = (0..=n).map(|k| c.trajectory.state(k)).collect();
        let inputs: Vec<model::Input> = (0..n).map(|k| c.trajectory.input(k)).collect();
        weights.trajectory(&states, &inputs, scene.s_ref)
    };
    let mut cheapest = f64::INFINITY;
    for c in &candidates {
        let verdict = checker.assess(c, &scene, &set);
        // J is CostWeights::trajectory exactly, for every candidate
        assert_eq!(verdict.cost, cost_of(c), "candidate {}", c.index);
        // (a fallback ranks after the others, test below; here others are feasible)
        if verdict.feasible() && c.origin() != Some(CandidateOrigin::SampledFallback) {
            cheapest = cheapest.min(verdict.cost);
        }
    }
    assert_eq!(chosen.cost, cheapest);
    let picked = selection.chosen_in(&candidates).unwrap();
    assert_eq!(picked.index, chosen.index);
    // the reported clearance is the smallest over the horizon, from the model's own function
    let vehicle = vehicle();
    let obstacle = scene.obstacles()[0];
    let smallest = (0..=50)
        .map(|k| {
            let x = picked.trajectory.state(k);
            let pose = model::Pose {
                s: x[idx::S],
                d: x[idx::D],
                dpsi: x[idx::DPSI],
            };
            scene.road.obstacle_clearance(&vehicle, &pose, &obstacle)
        })
        .fold(f64::INFINITY, f64::min);
    assert!(
        (chosen.min_clearance - smallest).abs() < 1e-9,
        "{} vs {smallest}",
        chosen.min_clearance
    );
}

#[test]
fn counts_are_by_every_reason_and_add_up() {
    let (candidates, scene) = busy_tick();
    let checker = checker();
    let set = input_set(WET);
    let mut selection = Selection::new();
    checker.check(&candidates, &scene, &set, &mut selection);
    let mut by_reason = [0u32; 6];
    let mut several = 0;
    for c in &candidates {
        let r = checker.assess(c, &scene, &set).reasons;
        for (bit, slot) in by_reason.iter_mut().enumerate() {
            *slot += (r >> bit) & 1;
        }
        several += u32::from(r.count_ones() > 1);
    }
    let counts = selection.counts;
    assert_eq!(counts.total, candidates.len() as u32);
    assert_eq!(
        [
            counts.friction,
            counts.actuator,
            counts.off_road,
            counts.collision,
            counts.negative_speed,
            counts.malformed
        ],
        by_reason
    );
    assert!(several > 0, "some candidates fail for more than one reason");
    let pruned: u32 = by_reason.iter().sum();
    assert!(pruned >= counts.infeasible());
}

#[test]
fn an_input_outside_the_friction_ellipse_is_pruned_for_friction_only() {
    let (candidates, scene) = busy_tick();
    let checker = checker();
    let set = input_set(WET);
    let mut c = *candidates
        .iter()
        .find(|c| checker.assess(c, &scene, &set).feasible())
        .expect("a feasible candidate");
    // past the friction ellipse (|Fx| > mu m g = 8.1 kN) but inside the actuator box (15 kN of braking)
    c.trajectory.inputs[20] = [0.0, -9_000.0];
    let verdict = checker.assess(&c, &scene, &set);
    assert_eq!(verdict.reasons, reasons::FRICTION);
    // its violation is the excess in units of the friction budget
    let excess = set.violation(&model::Input::new(0.0, -9_000.0)).friction;
    assert!((verdict.violation - excess / set.semi_axis_fx).abs() < 1e-12);
    // past the actuator box too
    c.trajectory.inputs[20] = [0.0, -16_000.0];
    assert_eq!(
        checker.assess(&c, &scene, &set).reasons,
        reasons::FRICTION | reasons::ACTUATOR
    );
    // a negative speed
    let mut r = *candidates
        .iter()
        .find(|c| checker.assess(c, &scene, &set).feasible())
        .unwrap();
    r.trajectory.states[30][idx::VX] = -0.5;
    let verdict = checker.assess(&r, &scene, &set);
    assert_eq!(verdict.reasons, reasons::NEGATIVE_SPEED);
    assert!((verdict.violation - 0.5).abs() < 1e-12);
}

#[test]
fn without_a_feasible_candidate_the_least_violating_one_is_chosen_and_said_so() {
    let (candidates, scene) = busy_tick();
    let checker = checker();
    let set = input_set(WET);
    let infeasible: Vec<Candidate> = candidates
        .iter()
        .filter(|c| !checker.assess(c, &scene, &set).feasible())
        .copied()
        .collect();
    let mut selection = Selection::new();
    checker.check(&infeasible, &scene, &set, &mut selection);
    assert_eq!(selection.status(), SelectionStatus::LeastViolating);
    let chosen = selection.chosen().unwrap();
    assert!(!chosen.feasible() && chosen.violation > 0.0);
    let least = infeasible
        .iter()
        .map(|c| checker.assess(c, &scene, &set).violation)
        .fold(f64::INFINITY, f64::min);
    assert_eq!(chosen.violation, least);
    assert_eq!(Selection::new().status(), SelectionStatus::Empty);
    assert!(Selection::new().chosen().is_none());
}

#[test]
fn malformed_candidates_are_refused_and_never_preferred() {
    let (candidates, scene) = busy_tick();
    let checker = checker();
    let set = input_set(WET);
    let good = candidates
        .iter()
        .find(|c| !checker.assess(c, &scene, &set).feasible())
        .copied()
        .unwrap();
    let mut empty = good;
    empty.trajectory.len = 0;
    let mut too_long = good;
    too_long.trajectory.len = MAX_HORIZON as u32 + 1;
    let mut nan = good;
    nan.trajectory.states[7][idx::D] = f64::NAN;
    let mut inf = good;
    inf.trajectory.inputs[3][idx::FYF] = f64::INFINITY;
    for (i, bad) in [&mut empty, &mut too_long, &mut nan, &mut inf]
        .into_iter()
        .enumerate()
    {
        bad.index = 10_000 + i as u32;
        let verdict = checker.assess(bad, &scene, &set);
        assert_eq!(verdict.reasons, reasons::MALFORMED);
        assert_eq!(verdict.violation, f64::INFINITY);
    }
    let batch = [empty, too_long, good, nan, inf];
    let mut selection = Selection::new();
    checker.check(&batch, &scene, &set, &mut selection);
    assert_eq!(selection.counts.malformed, 4);
    assert_eq!(selection.chosen().unwrap().index, good.index);
}

#[test]
fn selection_and_counts_are_plain_data_without_padding() {
    // u32/f64 fields only, laid out without holes, so they can be copied into a shared-memory message
    assert_eq!(std::mem::size_of::<sampler::CheckCounts>(), 8 * 4);
    assert_eq!(std::mem::size_of::<sampler::Choice>(), 2 * 4 + 3 * 8 + 2 * 4);
    assert_eq!(std::mem::size_of::<Selection>(), 32 + 2 * 4 + 2 * 40);
    assert_eq!(std::mem::align_of::<Selection>(), 8);
}

#[test]
fn a_fallback_is_the_warm_start_only_where_nothing_else_is_feasible() {
    let (mut candidates, scene) = busy_tick();
    let checker = checker();
    let set = input_set(WET);
    // the fast path (pass 1 on the pool, then the finish) and the reference agree on every choice
    let check = |batch: &[Candidate]| {
        let mut fast = Selection::new();
        let mut first_failures = FirstFailures::default();
        checker.screen(batch, &scene, &set, &mut fast, &mut first_failures);
        checker.finish([batch], &first_failures, &scene, &set, &mut fast);
        let mut reference = Selection::new();
        checker.check_full(batch, &scene, &set, &mut reference);
        let (a, b) = (*fast.chosen().unwrap(), *reference.chosen().unwrap());
        assert_eq!((a.index, a.cost.to_bits()), (b.index, b.cost.to_bits()));
        assert_eq!((a.fallback, fast.status()), (b.fallback, reference.status()));
        (fast.status(), a)
    };
    let (status, cheapest) = check(&candidates);
    assert_eq!(status, SelectionStatus::Feasible);
    assert_eq!(cheapest.fallback, 0);
    // the cheapest feasible candidate made a fallback: another feasible one is chosen, dearer
    let at = candidates.iter().position(|c| c.index == cheapest.index).unwrap();
    candidates[at].origin = CandidateOrigin::SampledFallback as u32;
    let (status, chosen) = check(&candidates);
    assert_eq!(status, SelectionStatus::Feasible);
    assert_ne!(chosen.index, cheapest.index);
    assert!(chosen.cost > cheapest.cost && chosen.fallback == 0);
    // with only infeasible candidates beside it, the fallback is chosen, and said to be one
    let mut alone: Vec<Candidate> = candidates
        .iter()
        .filter(|c| c.index == cheapest.index || !checker.assess(c, &scene, &set).feasible())
        .copied()
        .collect();
    assert!(alone.len() > 100);
    let (status, chosen) = check(&alone);
    assert_eq!(status, SelectionStatus::Feasible);
    assert_eq!((chosen.index, chosen.fallback), (cheapest.index, 1));
    assert_eq!(chosen.cost.to_bits(), cheapest.cost.to_bits());
    // without it, every other made a fallback too: being one changes nothing among infeasible candidates
    alone.retain(|c| c.index != cheapest.index);
    let (status, least_violating) = check(&alone);
    assert_eq!(status, SelectionStatus::LeastViolating);
    for c in &mut alone {
        c.origin = CandidateOrigin::SampledFallback as u32;
    }
    let (status, chosen) = check(&alone);
    assert_eq!(status, SelectionStatus::LeastViolating);
    assert_eq!(chosen.fallback, 0);
    assert_eq!(
        (chosen.index, chosen.violation.to_bits()),
        (least_violating.index, least_violating.violation.to_bits())
    );
}
