//! The closed loop of Algorithm 1 on the paper's first experiment: the 15 m/s curve (R = 100 m) with the
//! obstacle 15 m ahead on the centre line, wet and dry, adaptive and not.

use runtime::inproc::run_inproc;
use runtime::record::plan_margins;
use runtime::scenario::{Preset, Scenario};
use runtime::{RunOptions, RunOutcome, Strategy};

fn run(mu: f64, strategy: Strategy) -> RunOutcome {
    let mut sc = Scenario::preset(Preset::Curve15);
    sc.friction = plant::FrictionMap::uniform(mu);
    run_inproc(&sc, &RunOptions::inproc(strategy)).unwrap()
}

/// Largest gap between the commanded and the delivered front-axle force over a run, N.
fn largest_front_gap(outcome: &RunOutcome) -> f64 {
    outcome.summary.max_front_force_gap_n
}

/// The same over the ticks from `from_s` (s) on, computed from the records as the summary does.
fn largest_front_gap_from(outcome: &RunOutcome, from_s: f64) -> f64 {
    let vehicle = model::VehicleParams::default();
    let front_share = vehicle.fz_front() / vehicle.weight();
    outcome
        .records
        .iter()
        .filter(|r| r.time >= from_s - 1e-9)
        .map(|r| (r.fyf_cmd - r.fyf_act).hypot(r.fx_cmd * front_share - r.fxf_act))
        .fold(0.0, f64::max)
}

#[test]
fn on_the_dry_road_the_adaptive_run_stops_without_an_accident_and_with_a_lower_j_cl() {
    let adaptive = run(0.95, Strategy::SaaRti);
    let fixed = run(0.95, Strategy::NonAdaptive);
    let (a, f) = (&adaptive.summary, &fixed.summary);
    assert!(a.stopped && !a.accident, "{}", a.human());
    assert!(a.j_cl < f.j_cl, "J_cl {} vs {}", a.human(), f.human());
    // a stop distance compares only with another stop (the non-adaptive run may end in an accident)
    if f.stopped {
        assert!(
            a.stop_distance_m < f.stop_distance_m,
            "{} vs {}",
            a.human(),
            f.human()
        );
    }
    // the adaptive run uses the dry road's grip: it brakes harder than mu_asm = 0.8 allows
    let hardest = |o: &RunOutcome| o.records.iter().map(|r| -r.fx_cmd).fold(0.0, f64::max);
    let mg = 1500.0 * 9.81;
    assert!(
        hardest(&adaptive) > 0.8 * mg + 1.0,
        "adaptive braked at most {} N",
        hardest(&adaptive)
    );
    assert!(
        hardest(&fixed) <= 0.8 * mg + 1e-6,
        "non-adaptive braked {} N",
        hardest(&fixed)
    );
}

/// Ignored from results version 7 (its wet adaptive Fig. 3 run's largest command-delivery gap, 6.3 kN,
/// exceeded the non-adaptive run's 4.6 kN); it passes again with results version 10 (checked 2026-12-25).
#[test]
fn on_the_wet_road_the_non_adaptive_run_commands_more_than_the_tyre_delivers() {
    let adaptive = run(0.55, Strategy::SaaRti);
    let fixed = run(0.55, Strategy::NonAdaptive);
    // the non-adaptive controller assumes mu = 0.8: at some tick it asks the front tyre for more than the
    // wet road's 0.55 Fzf and gets less
    let capacity = 0.55 * 1500.0 * 9.81 * 1.42 / 2.46;
    let overasked = fixed.records.iter().any(|r| {
        let commanded = r.fyf_cmd.hypot(r.fx_cmd * 1.42 / 2.46);
        let delivered = r.fyf_act.hypot(r.fxf_act);
        commanded > capacity + 1.0 && delivered < commanded - 100.0
    });
    assert!(overasked, "{}", fixed.summary.human());
    // Both strategies plan with mu_asm = 0.8 for the estimator's first 100 ms, so their first ticks are the
    // same and the largest gap over the whole run can be that shared one; from the first tick where the
    // adaptive run knows mu_act on, its largest gap is smaller.
    assert_eq!(
        largest_front_gap(&fixed),
        largest_front_gap_from(&fixed, 0.0),
        "the summary's gap is the records' gap"
    );
    assert!(
        largest_front_gap(&adaptive) <= largest_front_gap(&fixed),
        "largest command-vs-delivery gap: adaptive {} N, non-adaptive {} N",
        largest_front_gap(&adaptive),
        largest_front_gap(&fixed)
    );
    let (a, f) = (
        largest_front_gap_from(&adaptive, 0.1),
        largest_front_gap_from(&fixed, 0.1),
    );
    assert!(
        a < f,
        "largest gap from 0.1 s on: adaptive {a} N, non-adaptive {f} N"
    );
}

#[test]
fn the_same_scenario_gives_the_same_records() {
    let a = run(0.55, Strategy::SaaRti);
    let b = run(0.55, Strategy::SaaRti);
    let text = |o: &RunOutcome| o.records.iter().map(|r| format!("{r:?}")).collect::<Vec<_>>();
    assert_eq!(text(&a), text(&b));
}

#[test]
fn every_tick_is_recorded_with_its_solver_outcome() {
    let outcome = run(0.95, Strategy::SaaRti);
    for (t, r) in outcome.records.iter().enumerate() {
        assert_eq!(r.tick as usize, t);
        assert!((r.time - 0.1 * t as f64).abs() < 1e-9);
        assert!(r.candidates as usize >= 1057);
        assert!(r.feasible <= r.candidates);
        assert!(r.solver_iterations > 0 || r.fallback);
        // the applied input respects U(mu_t) whenever the solver succeeded
        if !r.fallback {
            let p = model::InputPolytope::new(
                &model::VehicleParams::default(),
                &model::ActuatorLimits::default(),
                r.mu_t,
                16,
            );
            assert!(
                p.violation(&model::Input::new(r.fyf_cmd, r.fx_cmd)).worst() < 1.0,
                "tick {t}"
            );
        }
    }
    // J_cl is the sum of q(x_t, u_t) + sigma_t' beta sigma_t, recomputed here from each record's measured
    // state, applied command and slacks with the scenario's weights (x_ref at s_0 = 0)
    let weights = model::CostWeights::default();
    let recomputed: f64 = outcome
        .records
        .iter()
        .map(|r| {
            let x = model::State::new(r.s, r.d, r.dpsi, r.psidot, r.vx, r.vy);
            let u = model::Input::new(r.fyf_cmd, r.fx_cmd);
            weights.stage(&x, &u, 0.0) + weights.slack_penalty(&[r.slack_s, r.slack_d, r.slack_vx])
        })
        .sum();
    assert!(
        (recomputed - outcome.summary.j_cl).abs() <= 1e-9 * (1.0 + recomputed),
        "{recomputed} vs {}",
        outcome.summary.j_cl
    );
    // the plan statistics of the summary are those of the records
    let r = &outcome.records;
    let min_plan = r
        .iter()
        .map(|t| t.plan_obstacle_clearance)
        .fold(f64::INFINITY, f64::min);
    assert_eq!(outcome.summary.min_plan_clearance_m, min_plan);
    let overlapping = r
        .iter()
        .filter(|t| t.plan_obstacle_clearance < 0.0 && t.slack_d <= 1e-6)
        .count() as u64;
    assert_eq!(outcome.summary.plan_overlap_ticks, overlapping);
    assert!(
        r.iter()
            .all(|t| t.plan_obstacle_clearance.is_finite() && t.plan_road_margin.is_finite())
    );
}

/// Monte Carlo draw 39 of tight-10 on the wet road (seed 2019): at tick 9 no candidate is feasible, and along
/// the least-violating warm start (accelerating at 5 m/s, where the Euler model is unstable) Clarabel once
/// reported "solved" for a point with 1.2e4 m of slack and a J_cl share of 1.4e11. The optimizer refuses a
/// point worse than the warm start it contains and applies the warm start's input instead.
#[test]
fn a_qp_point_worse_than_the_warm_start_is_refused() {
    let mut sc = Scenario::preset(Preset::Tight10);
    sc.friction = plant::FrictionMap::uniform(0.55);
    sc.obstacles = vec![runtime::scenario::ObstacleSpec {
        ds: 10.869109445994516,
        d: 1.026669545521285,
        radius: 1.0,
    }];
    let outcome = run_inproc(&sc, &RunOptions::inproc(Strategy::SaaRti)).unwrap();
    for r in &outcome.records {
        assert!(
            r.slack_d < 10.0 && r.slack_s < 10.0,
            "tick {}: slack {} {}",
            r.tick,
            r.slack_s,
            r.slack_d
        );
        if !r.fallback {
            assert!(r.plan_cost < 1e3, "tick {}: plan cost {}", r.tick, r.plan_cost);
        }
    }
    assert!(outcome.summary.j_cl < 100.0, "{}", outcome.summary.human());
}

/// The plan margins of a record are the plant's own footprint margins along the plan's trajectory: a plan
/// through the obstacle reads negative by its penetration, one beside it positive, and a malformed length
/// is cut to the horizon instead of reading past the message.
#[test]
fn plan_margins_measure_the_plan_with_the_plants_geometry() {
    let sc = Scenario::preset(Preset::Curve15);
    let obstacles = sc.obstacles();
    let obstacle = obstacles[0];
    let vehicle = sc.vehicle;
    let road = model::Road::new(&sc.road);
    let margins = |plan: &model::Trajectory| plan_margins(&vehicle, &road, &obstacles, plan);
    let mut plan = model::Trajectory::zeroed();
    plan.len = 50;
    for (k, x) in plan.states.iter_mut().enumerate().take(51) {
        *x = [0.4 * k as f64, 0.3, 0.0, 0.0, 4.0, 0.0];
    }
    let through = margins(&plan);
    let deepest = plan.states[..=50]
        .iter()
        .map(|x| {
            let pose = model::Pose {
                s: x[0],
                d: x[1],
                dpsi: x[2],
            };
            road.obstacle_clearance(&vehicle, &pose, &obstacle)
        })
        .fold(f64::INFINITY, f64::min);
    assert!(through.1 < -1.0, "{through:?}");
    assert!((through.1 - deepest).abs() < 1e-12, "{through:?} vs {deepest}");
    assert!(through.0 > 0.0, "{through:?}");
    for x in plan.states.iter_mut().take(51) {
        x[1] = -2.3;
    }
    let beside = margins(&plan);
    assert!(beside.1 > 0.0 && beside.0 > 0.0, "{beside:?}");
    plan.len = u32::MAX;
    assert_eq!(margins(&plan).1, beside.1);
}
