//! Planner competence (results versions 7 and 8): the two known failures of version 6 as regression cases, and the
//! feasibility diagnostic on constructed ticks whose answer is known.

use model::{Input, State};
use runtime::RunOptions;
use runtime::options::Strategy;
use runtime::scenario::{ObstacleSpec, Preset, Scenario};
use studies::feasibility::{Diagnoser, diagnose_run};

fn scenario(preset: Preset, mu: f64, ds: f64, d: f64) -> Scenario {
    let mut sc = Scenario::preset(preset);
    sc.friction = plant::FrictionMap::uniform(mu);
    sc.obstacles = vec![ObstacleSpec { ds, d, radius: 1.0 }];
    sc
}

/// `saarti run --scenario tight-10 --mu-act 0.95 --obstacle-ds 8.489491892919375
/// --obstacle-d=-0.8475266962744428` (adaptive, dry): in version 6 the plans overlapped the obstacle by
/// 0.10 m with no lateral slack and the car collided at tick 7. It must end without a collision, with every
/// plan that used no lateral slack clear of the obstacle.
///
/// In results version 8 every plan was clear (0.017-0.095 m) and none overlapped at zero slack, but the car
/// collided at tick 7 (-0.016 m): the warm starts passed within the clearance margin, where the QP keeps
/// their own clearance (so `Delta = 0` needs no slack), and the plant's one-tick deviation (0.04 m there)
/// was larger than what was left. Since version 9 the checker prefers warm starts that keep the margin.
#[test]
fn the_tight_curve_run_of_version_6_ends_without_a_collision_and_with_its_plans_clear() {
    let sc = scenario(Preset::Tight10, 0.95, 8.489491892919375, -0.8475266962744428);
    let outcome = runtime::inproc::run_inproc(&sc, &RunOptions::inproc(Strategy::SaaRti)).unwrap();
    let s = &outcome.summary;
    assert!(!s.collision, "collision: {s:?}");
    assert_eq!(
        s.plan_overlap_ticks, 0,
        "plans overlapping the obstacle with zero slack"
    );
}

/// `saarti run --scenario straight-20 --mu-act 0.55 --obstacle-ds 19.690589478005947
/// --obstacle-d 0.3022471291056128` (adaptive, wet): at every tick where the diagnostic finds a feasible
/// trajectory, the sampler must have had a feasible candidate.
///
/// In results version 7 this failed at tick 0 (friction assumed 0.8, the obstacle 19.7 m ahead at 20 m/s:
/// the converged SQP from a least-violating candidate ended feasible while none of the 996 candidates
/// was); since version 8 the diagnostic finds no trajectory the sampler missed in this run.
#[test]
fn the_straight_wet_run_has_a_feasible_candidate_wherever_one_exists() {
    let sc = scenario(Preset::Straight20, 0.55, 19.690589478005947, 0.3022471291056128);
    let diagnosis = diagnose_run(&sc, &RunOptions::inproc(Strategy::SaaRti)).unwrap();
    let missed: Vec<u64> = diagnosis
        .per_tick
        .iter()
        .filter(|t| t.exists)
        .map(|t| t.tick)
        .collect();
    assert!(
        missed.is_empty(),
        "ticks where the sampler missed a feasible trajectory: {missed:?}"
    );
}

/// An obstacle on the lane a metre ahead of the footprint at 20 m/s on the dry straight: neither braking
/// (21 m) nor swerving (2 m sideways in 0.05 s) avoids it, so no trajectory exists and the diagnostic finds
/// none.
#[test]
fn the_diagnostic_finds_no_trajectory_where_none_exists() {
    let sc = scenario(Preset::Straight20, 0.95, 2.19 + 1.0 + 1.0, 0.0);
    let mut diagnoser = Diagnoser::new(&sc).unwrap();
    let x = State::new(0.0, 0.0, 0.0, 0.0, 20.0, 0.0);
    let verdict = diagnoser.diagnose(0, 0.0, &x, &Input::zeros(), 0.95).unwrap();
    assert_eq!(verdict.feasible_candidates, 0);
    assert!(!verdict.exists, "{verdict:?}");
    assert!(verdict.smallest_slack > 0.1, "{verdict:?}");
}

/// A sampler made to miss: a single lateral target (the lane's centre) and no family, so every candidate
/// runs into an obstacle on the lane (0.5 m left of its centre) 25 m ahead of a car at 20 m/s on the dry
/// straight (braking takes 21.5 m, the footprint's front reaches the obstacle's range after 22 m), while
/// swerving right is easy. The diagnostic must find the trajectory the sampler missed. (Version 7 had the
/// obstacle on the centre line; with version 8's 0.11 m clearance margin the swerve around it comes within
/// reach of the road's edge and the 60-QP SQP ends with 3e-4 m of slack: the scene, not the diagnostic, is
/// what changed.)
#[test]
fn the_diagnostic_finds_the_trajectory_a_sampler_made_to_miss_misses() {
    let mut sc = scenario(Preset::Straight20, 0.95, 25.0, 0.5);
    sc.sampler = sampler::SamplerConfig {
        lateral_targets: 1,
        ..sampler::SamplerConfig::grid_only()
    };
    let mut diagnoser = Diagnoser::new(&sc).unwrap();
    let x = State::new(0.0, 0.0, 0.0, 0.0, 20.0, 0.0);
    let verdict = diagnoser.diagnose(0, 0.0, &x, &Input::zeros(), 0.95).unwrap();
    assert_eq!(verdict.feasible_candidates, 0, "{verdict:?}");
    assert!(verdict.exists, "{verdict:?}");
}

/// The split's third count: of the ticks with none found, those where a guess's converged SQP ended with
/// zero slack and only the checker's exact test refused its roll-out. `saarti feasibility --scenario curve-15
/// --mu-act 0.55 --obstacle-ds 14.405939723112962 --obstacle-d 0.05518662690322995` (results version 11,
/// wet adaptive draw 18) has such ticks: the QP's linearised road band was met, the exact footprint left the
/// road.
#[test]
fn the_diagnostic_counts_the_zero_slack_plans_whose_roll_out_the_checker_refused() {
    let sc = scenario(Preset::Curve15, 0.55, 14.405939723112962, 0.05518662690322995);
    let d = diagnose_run(&sc, &RunOptions::inproc(Strategy::SaaRti)).unwrap();
    let refused: Vec<_> = d
        .per_tick
        .iter()
        .filter(|t| !t.exists && t.rollout_reasons != 0)
        .collect();
    assert_eq!(d.refused_rollouts, refused.len());
    assert!(
        d.refused_rollouts >= 1 && d.refused_rollouts <= d.none_found,
        "{d:?}"
    );
    for t in &refused {
        assert!(t.smallest_slack <= studies::feasibility::ZERO_SLACK, "{t:?}");
        assert!(t.found.is_none());
    }
    assert!(
        refused
            .iter()
            .any(|t| t.rollout_reasons & sampler::reasons::OFF_ROAD != 0)
    );
    // every tick with a trajectory found has no refusal left standing
    assert!(
        d.per_tick
            .iter()
            .filter(|t| t.exists)
            .all(|t| t.rollout_reasons == 0)
    );
    assert_eq!(
        sampler::reasons::names(sampler::reasons::OFF_ROAD | sampler::reasons::COLLISION),
        "off road, collision"
    );
}
