//! The checker's fast path (pass 1 `screen` with early exit on every batch, then `finish`) against the
//! reference full check (`check_full`), on many generated ticks: straight roads, curves of R = 100 m and
//! R = 40 m, a road of three pieces, wet and dry, 2-25 m/s, perturbed states, obstacles near and far or
//! none, with and without a previous plan, and ticks where no candidate is feasible. Both must give the
//! same feasible set, the same chosen candidate (index and bits), the same cost and the same `Choice`; pass
//! 2's violation measure is the reference's bit for bit; and neither the batch split nor the pool matters.

mod common;

use common::*;
use model::{Candidate, InputPolytope, Obstacle, Road, RoadConfig, Scene, SegmentConfig, Trajectory, idx};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sampler::{Checker, Choice, FirstFailures, Selection, SelectionStatus, reasons};

/// One generated tick: its candidates, scene and U(mu_t).
struct Tick {
    candidates: Vec<Candidate>,
    scene: Scene,
    set: InputPolytope,
}

fn road_of(rng: &mut ChaCha8Rng) -> Road {
    match rng.random_range(0..6) {
        0 => Road::new(&RoadConfig::constant_curvature(0.0)),
        1 => Road::new(&RoadConfig::constant_curvature(0.01)),
        2 => Road::new(&RoadConfig::constant_curvature(-0.01)),
        3 => Road::new(&RoadConfig::constant_curvature(0.025)),
        4 => Road::new(&RoadConfig::constant_curvature(-0.025)),
        _ => Road::new(&RoadConfig {
            segments: vec![
                SegmentConfig {
                    length: 20.0,
                    curvature: 0.0,
                },
                SegmentConfig {
                    length: 25.0,
                    curvature: 0.025,
                },
                SegmentConfig {
                    length: 100.0,
                    curvature: -0.01,
                },
            ],
            ..RoadConfig::default()
        }),
    }
}

/// A tick from a perturbed steady state. `blocked` puts an obstacle of 1.4 m radius 10-16 m ahead on the
/// centre line of a slow-enough-to-matter car (the benchmark's kind of scene: mostly nothing is feasible).
fn random_tick(rng: &mut ChaCha8Rng, blocked: bool) -> Tick {
    let road = road_of(rng);
    let mu: f64 = [0.3, 0.55, 0.8, 0.95][rng.random_range(0..4)];
    let s0 = rng.random_range(0.0..30.0);
    let kappa = road.curvature_at(s0);
    let mut vx = rng.random_range(2.0..25.0);
    if kappa.abs() * vx * vx > 0.7 * mu * 9.81 {
        vx = (0.7 * mu * 9.81 / kappa.abs()).sqrt();
    }
    let (mut x, mut u) = steady_cornering(vx, kappa, rng.random_range(-1.2..1.2), mu);
    x[idx::S] = s0;
    x[idx::DPSI] += rng.random_range(-0.08..0.08);
    x[idx::PSIDOT] += rng.random_range(-0.08..0.08);
    x[idx::VY] += rng.random_range(-0.2..0.2);
    u[idx::FX] = rng.random_range(-6000.0..1000.0);
    let mut obstacles = Vec::new();
    if blocked {
        obstacles.push(Obstacle {
            s: s0 + rng.random_range(10.0..16.0),
            d: rng.random_range(-0.3..0.3),
            radius: 1.4,
        });
    } else {
        for _ in 0..rng.random_range(0..=2) {
            obstacles.push(Obstacle {
                s: s0 + rng.random_range(4.0..45.0),
                d: rng.random_range(-2.0..2.0),
                radius: rng.random_range(0.5..1.5),
            });
        }
    }
    let scene = Scene::new(road, &obstacles, mu, s0 - rng.random_range(0.0..10.0));
    let mut plan = Trajectory::zeroed();
    plan.len = 50;
    for k in 0..50 {
        plan.inputs[k] = [rng.random_range(-3000.0..3000.0), rng.random_range(-6000.0..0.0)];
    }
    let mut sampler = sampler();
    let previous = rng.random_bool(0.5).then_some(&plan);
    sampler.prepare(&x, &u, &scene, previous).expect("a valid tick");
    Tick {
        candidates: generate_all(&sampler),
        scene,
        set: input_set(mu),
    }
}

fn same_choice(a: &Choice, b: &Choice) -> bool {
    a.index == b.index
        && a.reasons == b.reasons
        && a.cost.to_bits() == b.cost.to_bits()
        && a.violation.to_bits() == b.violation.to_bits()
        && a.min_clearance.to_bits() == b.min_clearance.to_bits()
        && a.within_margin == b.within_margin
        && a.fallback == b.fallback
}

/// The tick's candidates cut at random places into batches.
fn random_batches<'a>(rng: &mut ChaCha8Rng, candidates: &'a [Candidate]) -> Vec<&'a [Candidate]> {
    let mut cuts: Vec<usize> = (0..rng.random_range(0..8))
        .map(|_| rng.random_range(0..=candidates.len()))
        .collect();
    cuts.push(0);
    cuts.push(candidates.len());
    cuts.sort_unstable();
    cuts.windows(2).map(|w| &candidates[w[0]..w[1]]).collect()
}

/// The fast path on `batches`, serially or on the pool, and the candidate `finish` returns. With
/// `recorded`, pass 2 starts from pass 1's first-failure steps, as the checker stage runs it; without,
/// from step 0 (what it does for a position with no step recorded).
fn fast<'a>(
    checker: &Checker,
    t: &Tick,
    batches: &[&'a [Candidate]],
    parallel: bool,
    recorded: bool,
) -> (Selection, Option<&'a Candidate>) {
    screen_then_finish(checker, t, batches, || parallel, recorded)
}

/// [`fast`] with each call (every batch's screen, then the finish) on the pool where `on_pool()` says so.
fn screen_then_finish<'a>(
    checker: &Checker,
    t: &Tick,
    batches: &[&'a [Candidate]],
    mut on_pool: impl FnMut() -> bool,
    recorded: bool,
) -> (Selection, Option<&'a Candidate>) {
    let mut selection = Selection::new();
    let mut first_failures = FirstFailures::default();
    for batch in batches {
        if on_pool() {
            checker.screen(batch, &t.scene, &t.set, &mut selection, &mut first_failures);
        } else {
            checker.screen_serial(batch, &t.scene, &t.set, &mut selection, &mut first_failures);
        }
    }
    assert_eq!(
        first_failures.len(),
        batches.iter().map(|b| b.len()).sum::<usize>()
    );
    if !recorded {
        first_failures.clear();
    }
    let batches = batches.iter().copied();
    let chosen = if on_pool() {
        checker.finish(batches, &first_failures, &t.scene, &t.set, &mut selection)
    } else {
        checker.finish_serial(batches, &first_failures, &t.scene, &t.set, &mut selection)
    };
    (selection, chosen)
}

/// Everything the fast path must share with the reference on one tick; returns whether any candidate
/// was feasible.
fn assert_equivalent(checker: &Checker, t: &Tick, rng: &mut ChaCha8Rng, what: &str) -> bool {
    let mut full = Selection::new();
    checker.check_full(&t.candidates, &t.scene, &t.set, &mut full);
    let batches = random_batches(rng, &t.candidates);
    let parallel = rng.random_bool(0.5);
    let (selection, chosen) = fast(checker, t, &batches, parallel, true);
    // pass 2 from step 0 (no steps recorded) chooses the same
    let (from_step_0, _) = fast(checker, t, &batches, parallel, false);
    assert!(
        same_choice(
            from_step_0.chosen().expect("a choice"),
            selection.chosen().expect("a choice")
        ),
        "{what}: pass 2 from step 0"
    );

    // the same chosen candidate, with the same verdict, cost and clearance, bit for bit
    assert_eq!(selection.status(), full.status(), "{what}");
    let (want, got) = (
        full.chosen().expect("a choice"),
        selection.chosen().expect("a choice"),
    );
    assert!(
        same_choice(want, got),
        "{what}: {got:?} vs the reference {want:?}"
    );
    let chosen = chosen.expect("finish finds the chosen candidate in the batches");
    assert!(
        same_bits(chosen, full.chosen_in(&t.candidates).unwrap()),
        "{what}"
    );

    // the same feasible set; each first failure is one of the reference's reasons; pass 2's measure
    let mut first_failures = [0u32; 6];
    for c in &t.candidates {
        let reference = checker.assess_full(c, &t.scene, &t.set);
        let screened = checker.screen_one(c, &t.scene, &t.set);
        assert_eq!(
            screened.feasible(),
            reference.feasible(),
            "{what}: candidate {}",
            c.index
        );
        if reference.feasible() {
            assert!(
                same_choice(&screened, &reference),
                "{what}: candidate {}",
                c.index
            );
        } else {
            assert_eq!(screened.reasons.count_ones(), 1, "{what}: candidate {}", c.index);
            assert_ne!(
                screened.reasons & reference.reasons,
                0,
                "{what}: candidate {}",
                c.index
            );
            first_failures[screened.reasons.trailing_zeros() as usize] += 1;
        }
        let measure = checker.violation_of(c, &t.scene, &t.set);
        assert_eq!(
            measure.to_bits(),
            reference.violation.to_bits(),
            "{what}: candidate {}",
            c.index
        );
    }
    // first-failure counts: one reason per pruned candidate
    let counts = selection.counts;
    assert_eq!(
        (counts.total, counts.feasible),
        (full.counts.total, full.counts.feasible),
        "{what}"
    );
    assert_eq!(
        [
            counts.friction,
            counts.actuator,
            counts.off_road,
            counts.collision,
            counts.negative_speed,
            counts.malformed
        ],
        first_failures,
        "{what}"
    );
    assert_eq!(first_failures.iter().sum::<u32>(), counts.infeasible(), "{what}");
    full.has_feasible != 0
}

/// The clearance a scenario's checker prefers (the QP's obstacle margin, `optimizer.obstacle_corner_margin`).
const PREFERRED_CLEARANCE: f64 = 0.11;

#[test]
fn the_fast_path_chooses_what_the_full_check_chooses_on_many_ticks() {
    // every tick with and without the scenarios' preferred clearance, so the ranking of both paths is
    // compared with and without it, and the ticks where the preference decides are counted
    let checkers = [
        checker(),
        checker().with_preferred_clearance(PREFERRED_CLEARANCE).unwrap(),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    let (mut with_feasible, mut without) = (0, 0);
    let mut pruned_by = [0u32; 3]; // off-road, collision, friction or actuator as first failure
    let mut preference_decided = 0;
    for tick in 0..160 {
        let t = random_tick(&mut rng, tick % 4 == 3);
        let mut feasible = false;
        for (which, checker) in checkers.iter().enumerate() {
            feasible |= assert_equivalent(checker, &t, &mut rng, &format!("tick {tick}, checker {which}"));
        }
        if feasible {
            with_feasible += 1;
        } else {
            without += 1;
        }
        let (mut plain, mut preferring) = (Selection::new(), Selection::new());
        let mut first_failures = FirstFailures::default();
        checkers[0].screen(&t.candidates, &t.scene, &t.set, &mut plain, &mut first_failures);
        checkers[1].screen(
            &t.candidates,
            &t.scene,
            &t.set,
            &mut preferring,
            &mut first_failures,
        );
        if plain.chosen().map(|c| c.index) != preferring.chosen().map(|c| c.index) {
            preference_decided += 1;
        }
        pruned_by[0] += plain.counts.off_road;
        pruned_by[1] += plain.counts.collision;
        pruned_by[2] += plain.counts.friction + plain.counts.actuator;
    }
    // the fast path followed the preference where it changed the choice (each checker's fast path equals
    // its own full check above)
    assert!(
        preference_decided > 0,
        "the preferred clearance changed no choice of {} ticks",
        with_feasible + without
    );
    // the generated ticks cover both outcomes and every common way to fail
    assert!(
        with_feasible >= 60 && without >= 20,
        "{with_feasible} with, {without} without"
    );
    assert!(
        pruned_by.iter().all(|&n| n > 1000),
        "first failures {pruned_by:?}"
    );
}

#[test]
fn the_benchmark_scene_has_no_feasible_candidate_and_the_same_least_violating_one() {
    // the wet R = 100 m curve at 15 m/s with an obstacle 15 m ahead on the line (benches/sample_check.rs)
    let (x, u) = steady_cornering(15.0, 0.01, 0.0, WET);
    let scene = scene(0.01, WET, &[obstacle_ahead(0.0, 15.0, 0.0)], 0.0);
    let mut sampler = sampler();
    sampler.prepare(&x, &u, &scene, None).unwrap();
    let t = Tick {
        candidates: generate_all(&sampler),
        scene,
        set: input_set(WET),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    assert!(!assert_equivalent(&checker(), &t, &mut rng, "benchmark scene"));
}

#[test]
fn any_batch_split_serial_or_parallel_gives_the_same_fast_selection() {
    let checker = checker();
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    for tick in 0..6 {
        let t = random_tick(&mut rng, tick % 2 == 1);
        let whole = [&t.candidates[..]];
        let (reference, chosen) = fast(&checker, &t, &whole, false, true);
        for _ in 0..8 {
            let mut batches = random_batches(&mut rng, &t.candidates);
            // batches checked in any order, each serially or on the pool
            for i in (1..batches.len()).rev() {
                batches.swap(i, rng.random_range(0..=i));
            }
            let (selection, got) = screen_then_finish(&checker, &t, &batches, || rng.random_bool(0.5), true);
            assert_eq!(selection.counts, reference.counts);
            assert!(same_choice(
                selection.chosen().unwrap(),
                reference.chosen().unwrap()
            ));
            assert_eq!(got.map(|c| c.index), chosen.map(|c| c.index));
        }
    }
}

/// A random tick with some feasible candidate (`feasible`) or with none.
fn tick_where(checker: &Checker, rng: &mut ChaCha8Rng, feasible: bool) -> Tick {
    loop {
        let t = random_tick(rng, !feasible);
        let mut s = Selection::new();
        let mut steps = FirstFailures::default();
        checker.screen(&t.candidates, &t.scene, &t.set, &mut s, &mut steps);
        if (s.has_feasible != 0) == feasible {
            return t;
        }
    }
}

#[test]
fn finish_needs_the_batches_only_when_nothing_is_feasible() {
    let checker = checker();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    // a tick with feasible candidates: finish without batches keeps the feasible choice
    let t = tick_where(&checker, &mut rng, true);
    let mut selection = Selection::new();
    let mut first_failures = FirstFailures::default();
    checker.screen(
        &t.candidates,
        &t.scene,
        &t.set,
        &mut selection,
        &mut first_failures,
    );
    let before = selection;
    assert!(
        checker
            .finish([], &first_failures, &t.scene, &t.set, &mut selection)
            .is_none()
    );
    assert_eq!(selection, before);
    assert_eq!(selection.status(), SelectionStatus::Feasible);

    // a tick without: until finish there is no choice; after it, the least-violating one
    let blocked = tick_where(&checker, &mut rng, false);
    let mut selection = Selection::new();
    let mut first_failures = FirstFailures::default();
    checker.screen(
        &blocked.candidates,
        &blocked.scene,
        &blocked.set,
        &mut selection,
        &mut first_failures,
    );
    assert_eq!(selection.status(), SelectionStatus::Empty);
    let chosen = checker
        .finish(
            [&blocked.candidates[..]],
            &first_failures,
            &blocked.scene,
            &blocked.set,
            &mut selection,
        )
        .expect("a least-violating candidate");
    assert_eq!(selection.status(), SelectionStatus::LeastViolating);
    assert_eq!(chosen.index, selection.chosen().unwrap().index);
    // finishing again changes nothing
    let once = selection;
    checker.finish(
        [&blocked.candidates[..]],
        &first_failures,
        &blocked.scene,
        &blocked.set,
        &mut selection,
    );
    assert_eq!(selection, once);
    // and nothing screened, nothing chosen
    let mut empty = Selection::new();
    assert!(
        checker
            .finish([], &FirstFailures::default(), &t.scene, &t.set, &mut empty)
            .is_none()
    );
    assert_eq!(empty.status(), SelectionStatus::Empty);
}

/// Pass 2 trusts pass 1's steps only for speed: given steps that belong to other candidates (another tick's,
/// too few or too many), it stays in bounds and still returns one of the tick's own candidates.
#[test]
fn pass_2_with_first_failures_of_other_candidates_stays_safe() {
    let checker = checker();
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let (a, b) = (
        tick_where(&checker, &mut rng, false),
        tick_where(&checker, &mut rng, false),
    );
    let half = a.candidates.len() / 2;
    for other in [
        &a.candidates[..half],
        &a.candidates[..],
        &[a.candidates.clone(), a.candidates.clone()].concat(),
    ] {
        let mut foreign = FirstFailures::default();
        checker.screen(other, &a.scene, &a.set, &mut Selection::new(), &mut foreign);
        let mut selection = Selection::new();
        checker.screen(
            &b.candidates,
            &b.scene,
            &b.set,
            &mut selection,
            &mut FirstFailures::default(),
        );
        let chosen = checker
            .finish([&b.candidates[..]], &foreign, &b.scene, &b.set, &mut selection)
            .expect("one of the tick's candidates");
        assert_eq!(selection.status(), SelectionStatus::LeastViolating);
        assert!(b.candidates.iter().any(|c| same_bits(c, chosen)));
    }
}

#[test]
fn a_malformed_candidate_stops_at_its_first_failure_and_is_never_preferred() {
    let checker = checker();
    let (x, u) = steady_cornering(15.0, 0.01, 0.0, WET);
    let scene = scene(0.01, WET, &[obstacle_ahead(0.0, 15.0, 0.0)], 0.0);
    let set = input_set(WET);
    let mut sampler = sampler();
    sampler.prepare(&x, &u, &scene, None).unwrap();
    let candidates = generate_all(&sampler);
    let mut nan_early = candidates[0];
    nan_early.trajectory.states[0][idx::D] = f64::NAN;
    let mut nan_late = candidates[1];
    nan_late.trajectory.states[49][idx::VY] = f64::NAN;
    let mut short = candidates[2];
    short.trajectory.len = 0;
    assert_eq!(
        checker.screen_one(&nan_early, &scene, &set).reasons,
        reasons::MALFORMED
    );
    assert_eq!(
        checker.screen_one(&short, &scene, &set).reasons,
        reasons::MALFORMED
    );
    // a late NaN after an earlier violation counts under that violation, and is still infeasible
    let late = checker.screen_one(&nan_late, &scene, &set);
    assert!(!late.feasible() && late.reasons != reasons::MALFORMED);
    // the measure of pass 2 refuses all three, as the reference does
    for c in [&nan_early, &nan_late, &short] {
        assert_eq!(checker.violation_of(c, &scene, &set), f64::INFINITY);
        assert_eq!(checker.assess_full(c, &scene, &set).reasons, reasons::MALFORMED);
    }
    let batch = [nan_early, nan_late, short, candidates[3]];
    let mut selection = Selection::new();
    let mut first_failures = FirstFailures::default();
    checker.screen(&batch, &scene, &set, &mut selection, &mut first_failures);
    let chosen = checker
        .finish([&batch[..]], &first_failures, &scene, &set, &mut selection)
        .unwrap();
    assert_eq!(chosen.index, candidates[3].index);
}

/// The preferred clearance changes only the ranking: the feasible set and the counts stay, the chosen
/// candidate is the cheapest feasible one that keeps the clearance whenever one does, and otherwise the
/// cheapest feasible one; without feasible candidates the least-violating choice does not change.
#[test]
fn a_preferred_clearance_picks_the_cheapest_candidate_that_keeps_it() {
    let plain = checker();
    let preferring = checker().with_preferred_clearance(PREFERRED_CLEARANCE).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2019);
    let mut changed = 0;
    let mut checked = 0;
    let (mut fallback_passed_over, mut fallback_chosen) = (0, 0);
    while checked < 400 {
        let t = random_tick(&mut rng, checked % 4 == 3);
        checked += 1;
        let (mut a, mut b) = (Selection::new(), Selection::new());
        plain.check_full(&t.candidates, &t.scene, &t.set, &mut a);
        preferring.check_full(&t.candidates, &t.scene, &t.set, &mut b);
        assert_eq!(a.counts, b.counts, "tick {checked}");
        assert_eq!(a.status(), b.status(), "tick {checked}");
        if a.has_feasible == 0 {
            assert!(same_choice(a.chosen().unwrap(), b.chosen().unwrap()));
            continue;
        }
        // the reference by hand: every feasible verdict, fallbacks only if nothing else is feasible, and
        // of those the ones keeping the clearance first
        let feasible: Vec<Choice> = t
            .candidates
            .iter()
            .map(|c| preferring.assess_full(c, &t.scene, &t.set))
            .filter(Choice::feasible)
            .collect();
        let steering: Vec<Choice> = feasible.iter().filter(|v| v.fallback == 0).copied().collect();
        let cheapest_of_all = feasible
            .iter()
            .min_by(|x, y| x.cost.total_cmp(&y.cost).then(x.index.cmp(&y.index)))
            .unwrap();
        if cheapest_of_all.fallback == 1 {
            if steering.is_empty() {
                fallback_chosen += 1;
            } else {
                fallback_passed_over += 1;
            }
        }
        let verdicts = if steering.is_empty() { feasible } else { steering };
        let keeping: Vec<&Choice> = verdicts
            .iter()
            .filter(|v| v.min_clearance >= PREFERRED_CLEARANCE)
            .collect();
        let pool: Vec<&Choice> = if keeping.is_empty() {
            verdicts.iter().collect()
        } else {
            keeping
        };
        let cheapest = pool
            .iter()
            .min_by(|x, y| x.cost.total_cmp(&y.cost).then(x.index.cmp(&y.index)))
            .unwrap();
        let got = b.chosen().unwrap();
        assert_eq!(got.index, cheapest.index, "tick {checked}");
        assert_eq!(
            got.within_margin,
            u32::from(got.min_clearance < PREFERRED_CLEARANCE)
        );
        assert!(got.cost >= a.chosen().unwrap().cost);
        // the fast path over a random batch split, serially or on the pool, ranks the same way
        let batches = random_batches(&mut rng, &t.candidates);
        let (fast_selection, _) = fast(&preferring, &t, &batches, rng.random_bool(0.5), true);
        assert!(
            same_choice(fast_selection.chosen().unwrap(), got),
            "tick {checked}: the fast path chose {:?}",
            fast_selection.chosen()
        );
        if a.chosen().unwrap().index != got.index {
            changed += 1;
            assert!(a.chosen().unwrap().min_clearance < PREFERRED_CLEARANCE);
            assert!(got.min_clearance >= PREFERRED_CLEARANCE);
        }
    }
    // the generated ticks include warm starts that pass within the clearance
    assert!(
        changed >= 3,
        "the preference changed {changed} of {checked} choices"
    );
    // and ticks where braking with the front tyre free is the cheapest feasible candidate: passed over
    // where one that steers is feasible, chosen where none is
    assert!(
        fallback_passed_over >= 3 && fallback_chosen >= 3,
        "the fallback was cheapest and passed over in {fallback_passed_over}, chosen in {fallback_chosen}"
    );
}

#[test]
fn a_preferred_clearance_must_be_a_distance() {
    for bad in [-0.01, f64::NAN, f64::INFINITY] {
        let Err(err) = checker().with_preferred_clearance(bad) else {
            panic!("{bad} m accepted as a preferred clearance");
        };
        assert!(err.to_string().contains("preferred_clearance"), "{err}");
    }
    assert_eq!(
        checker()
            .with_preferred_clearance(0.0)
            .unwrap()
            .preferred_clearance(),
        0.0
    );
}
