//! The candidates and the checker behave like the vehicle: braking at the friction limit is the cheapest
//! way to stop, more friction never removes a feasible candidate, feasible candidates pass an obstacle on
//! one side with the footprint clear (checked here independently of the checker), forces outside the
//! friction ellipse are pruned for friction, and braking to a stop ends at rest without chatter.

mod common;

use common::*;
use model::{Candidate, Input, Pose, Scene, idx};
use sampler::{Selection, reasons};

fn pose(c: &Candidate, k: usize) -> Pose {
    let x = c.trajectory.states[k];
    Pose {
        s: x[idx::S],
        d: x[idx::D],
        dpsi: x[idx::DPSI],
    }
}

fn tick(vx: f64, kappa: f64, mu: f64, obstacles: &[model::Obstacle]) -> (Vec<Candidate>, Scene) {
    let (x, u) = steady_cornering(vx, kappa, 0.0, mu);
    let scene = scene(kappa, mu, obstacles, 0.0);
    let mut sampler = sampler();
    sampler.prepare(&x, &u, &scene, None).unwrap();
    (generate_all(&sampler), scene)
}

#[test]
fn on_a_dry_road_the_cheapest_candidate_brakes_at_the_friction_limit() {
    let (candidates, scene) = tick(20.0, 0.0, DRY, &[]);
    let mut selection = Selection::new();
    checker().check(&candidates, &scene, &input_set(DRY), &mut selection);
    assert!(selection.counts.feasible > 500, "{:?}", selection.counts);
    let chosen = selection.chosen_in(&candidates).unwrap();
    let full_braking = DRY * 1500.0 * 9.81; // 13.98 kN, inside the 15 kN brake limit
    let fx0 = chosen.trajectory.inputs[0][idx::FX];
    assert!(
        (fx0 + full_braking).abs() <= 0.15 * full_braking,
        "first Fx {fx0} N"
    );
    assert!(
        chosen.trajectory.states[50][idx::VX] < 1e-3,
        "it stops within the horizon"
    );
}

#[test]
fn on_the_wet_curve_the_cheapest_candidate_brakes_hard_but_keeps_the_curve() {
    // Braking at the full -mu g leaves nothing for cornering, so the cheapest feasible candidate brakes a
    // little less, and stays on the road.
    let (candidates, scene) = tick(15.0, 0.01, WET, &[]);
    let mut selection = Selection::new();
    checker().check(&candidates, &scene, &input_set(WET), &mut selection);
    let chosen = selection.chosen_in(&candidates).unwrap();
    let full_braking = WET * 1500.0 * 9.81;
    let fx0 = chosen.trajectory.inputs[0][idx::FX];
    assert!(
        fx0 < -0.75 * full_braking && fx0 > -full_braking,
        "first Fx {fx0} N"
    );
}

#[test]
fn more_friction_never_shrinks_the_feasible_set_of_the_same_candidates() {
    let checker = checker();
    for (vx, kappa, mu_gen) in [(15.0, 0.01, WET), (20.0, 0.0, DRY), (10.0, 0.025, 0.8)] {
        let (candidates, scene) = tick(vx, kappa, mu_gen, &[obstacle_ahead(0.0, 30.0, 0.5)]);
        let mus = [0.3, 0.45, WET, 0.7, 0.8, DRY, 1.2];
        let feasible: Vec<Vec<bool>> = mus
            .iter()
            .map(|&mu| {
                let set = input_set(mu);
                candidates
                    .iter()
                    .map(|c| checker.assess(c, &scene, &set).feasible())
                    .collect()
            })
            .collect();
        for w in 0..mus.len() - 1 {
            for (i, (&low, &high)) in feasible[w].iter().zip(&feasible[w + 1]).enumerate() {
                assert!(
                    !low || high,
                    "candidate {i} feasible at mu {} but not at {}",
                    mus[w],
                    mus[w + 1]
                );
            }
        }
        let count = |v: &Vec<bool>| v.iter().filter(|&&f| f).count();
        assert!(
            count(&feasible[0]) < count(&feasible[mus.len() - 1]),
            "friction matters"
        );
    }
}

/// Independently of the checker: every input in U(mu), every pose on the road and clear of the obstacle,
/// vx >= 0; and the car passes the obstacle on one side.
fn assert_clears(c: &Candidate, scene: &Scene, mu: f64) {
    let vehicle = vehicle();
    let set = input_set(mu);
    let obstacle = scene.obstacles()[0];
    let mut side = 0.0f64;
    for k in 0..=50 {
        let p = pose(c, k);
        let clearance = scene.road.obstacle_clearance(&vehicle, &p, &obstacle);
        assert!(
            clearance > 0.0,
            "candidate {} hits the obstacle at step {k}",
            c.index
        );
        assert!(scene.road.road_margin(&vehicle, &p) >= 0.0);
        assert!(c.trajectory.states[k][idx::VX] >= 0.0);
        if k < 50 {
            assert!(set.contains(&Input::from(c.trajectory.inputs[k]), 1e-6));
        }
        // where the footprint's s-range overlaps the obstacle's, the side must not change
        let reach = 0.5 * vehicle.length + vehicle.footprint_center_offset().abs() + obstacle.radius;
        if (p.s - obstacle.s).abs() <= reach {
            let this = (p.d - obstacle.d).signum();
            assert!(
                side == 0.0 || this == side,
                "candidate {} changes sides beside the obstacle",
                c.index
            );
            side = this;
        }
    }
}

#[test]
fn feasible_candidates_pass_an_obstacle_on_one_side_with_the_footprint_clear() {
    let checker = checker();
    // 15 m/s on the wet road: straight, and the R = 100 m curve in steady cornering
    for kappa in [0.0, 0.01] {
        for ds in [15.0, 25.0] {
            let (candidates, scene) = tick(15.0, kappa, WET, &[obstacle_ahead(0.0, ds, 0.0)]);
            let set = input_set(WET);
            let vehicle = vehicle();
            let obstacle = scene.obstacles()[0];
            let mut feasible = 0;
            let (mut left, mut right) = (0, 0);
            for c in &candidates {
                let verdict = checker.assess(c, &scene, &set);
                // the collision verdict agrees with the model's clearance at every pose
                let touches =
                    (0..=50).any(|k| scene.road.obstacle_clearance(&vehicle, &pose(c, k), &obstacle) <= 0.0);
                assert_eq!(
                    verdict.reasons & reasons::COLLISION != 0,
                    touches,
                    "candidate {}",
                    c.index
                );
                if verdict.feasible() {
                    assert_clears(c, &scene, WET);
                    feasible += 1;
                    let passing = (0..=50)
                        .map(|k| pose(c, k))
                        .find(|p| (p.s - obstacle.s).abs() < 1.0);
                    match passing {
                        Some(p) if p.d > obstacle.d => left += 1,
                        Some(_) => right += 1,
                        None => {}
                    }
                }
            }
            if ds == 15.0 {
                // 15 m at 15 m/s on a wet road is beyond the grid: the quickest quintic (1.5 s) reaches
                // 1.6 m of the 1.9 m needed by the time the front reaches the obstacle, and stopping takes
                // 21 m. Every candidate is refused for a collision that really happens.
                assert_eq!(feasible, 0, "kappa {kappa}");
            } else {
                assert!(feasible > 0, "kappa {kappa}: no feasible candidate 25 m ahead");
                assert!(
                    left + right > 0,
                    "the feasible candidates reach the obstacle and pass it"
                );
            }
        }
    }
}

#[test]
fn forces_outside_the_friction_ellipse_are_pruned_for_friction() {
    // Candidates made for a dry road, checked against the wet road's U(mu): strong braking no longer fits.
    let (candidates, scene) = tick(20.0, 0.0, DRY, &[]);
    let checker = checker();
    let wet = input_set(WET);
    let mut outside = 0;
    for c in &candidates {
        let leaves = (0..50).any(|k| wet.ellipse_level(&Input::from(c.trajectory.inputs[k])) > 1.0);
        let verdict = checker.assess(c, &scene, &wet);
        if leaves {
            outside += 1;
            assert!(verdict.reasons & reasons::FRICTION != 0, "candidate {}", c.index);
        }
    }
    assert!(outside > 300, "{outside}");
}

/// Three steps in a row with the rear tyre at its limit, alternating in sign.
fn chatters(c: &Candidate, mu: f64) -> bool {
    chatters_over(c, mu, 50)
}

/// [`chatters`] over the first `steps` steps.
fn chatters_over(c: &Candidate, mu: f64, steps: usize) -> bool {
    let model = model::ControllerModel::new(vehicle(), 0.1);
    let saturated: Vec<f64> = (0..steps)
        .map(|k| {
            let (x, u) = (c.trajectory.state(k), c.trajectory.input(k));
            let force = model.rear_lateral_force(&x, &u, mu);
            let capacity = model.rear_capacity(u[idx::FX], mu);
            if capacity > 0.0 && force.abs() >= 0.98 * capacity {
                force.signum()
            } else {
                0.0
            }
        })
        .collect();
    saturated
        .windows(3)
        .any(|w| w[0] != 0.0 && w[1] == -w[0] && w[2] == w[0])
}

#[test]
fn braking_to_a_stop_ends_at_rest_without_chatter() {
    // Below about 11 m/s the Euler-discretised rear axle is unstable; candidates braking through that range,
    // from a state a little off the trim, must still come to rest smoothly. The yaw rate is off by 0.01
    // rad/s with the rear axle's slip (vy - lr psidot) 1 mm/s off its quasi-static value, as in a real car
    // where that fast mode has settled. (Centimetres per second off it at 6 m/s cannot be held by any
    // admissible force in the Euler model: it grows by a factor of 3.7 per step, and the front force moves
    // it by 1e-6 m/s per N.)
    let checker = checker();
    for (vx, kappa, mu) in [(8.0, 0.01, WET), (6.0, 0.0, DRY), (10.0, 0.025, WET)] {
        let (mut x, u) = steady_cornering(vx, kappa, 0.0, mu);
        x[idx::PSIDOT] -= 0.01;
        x[idx::VY] += -0.01 * vehicle().lr + 0.001;
        let scene = scene(kappa, mu, &[], 0.0);
        let mut sampler = sampler();
        sampler.prepare(&x, &u, &scene, None).unwrap();
        let candidates = generate_all(&sampler);
        let set = input_set(mu);
        let mut feasible = 0;
        let mut feasible_families = 0;
        let mut chattering_families = Vec::new();
        let mut stopped = 0;
        let mut free_front_feasible = 0;
        let grid = sampler.config().base_grid_size();
        for c in &candidates {
            if !checker.assess(c, &scene, &set).feasible() {
                continue;
            }
            if let Some(spec) = sampler.spec(c.index as usize).filter(|s| s.free_front()) {
                // Braking with the front tyre free does not steer, so nothing holds the Euler model's rear
                // slip at rest, where it chatters whatever the front does (sampler::tracking). What it
                // promises is the stop without chatter while moving: at rest within the time its braking
                // gives, plus a step for the last, smaller force.
                feasible_families += 1;
                free_front_feasible += 1;
                let stop = vx / (spec.limit_scale * mu * 9.81);
                let rest = (0..=50).find(|&k| c.trajectory.states[k][idx::VX] < 1e-6);
                assert!(
                    rest.is_some_and(|k| k as f64 * 0.1 <= stop + 0.1 + 1e-9),
                    "candidate {}: at rest at step {rest:?}, braking stops in {stop} s",
                    c.index
                );
                assert!(!chatters_over(c, mu, rest.unwrap_or(50)), "candidate {}", c.index);
                continue;
            }
            if (c.index as usize) < grid {
                feasible += 1;
                assert!(
                    !chatters(c, mu),
                    "candidate {} chatters at the rear tyre's limit",
                    c.index
                );
            } else {
                feasible_families += 1;
                if chatters(c, mu) {
                    chattering_families.push(c.index);
                }
            }
            let end = c.trajectory.state(50);
            if end[idx::VX] < 1e-3 {
                stopped += 1;
                // at rest: at most a slow residual pivot, decaying, held with small forces
                assert!(
                    end[idx::PSIDOT].abs() < 0.05 && end[idx::VY].abs() < 0.07,
                    "candidate {}: {end:?}",
                    c.index
                );
                assert!(c.trajectory.inputs[49][idx::FYF].abs() < 500.0);
            }
        }
        // the grid: most of it; the families (which brake at the friction limit or swerve at the edge of
        // the lateral reach): a good part
        assert!(
            feasible > grid / 2,
            "{vx} m/s: only {feasible} of the grid feasible"
        );
        let families = candidates.len() - grid;
        eprintln!(
            "{vx} m/s: grid {feasible} of {grid}, families {feasible_families} of {families}, chattering {:?}",
            chattering_families
                .iter()
                .map(|&i| (i, format!("{:?}", sampler.spec(i as usize).map(|s| s.family))))
                .collect::<Vec<_>>()
        );
        assert!(chattering_families.is_empty(), "family candidates chatter");
        // braking with the front tyre free holds its promise where it is feasible: from 8 m/s on the wet
        // curve and 6 m/s on the dry straight it is (from 10 m/s on the tight wet curve it is not)
        if vx < 9.0 {
            assert_eq!(free_front_feasible, 1, "{vx} m/s");
        }
        assert!(
            feasible_families > families / 4,
            "{vx} m/s: only {feasible_families} of the families feasible"
        );
        assert!(stopped > 100, "{vx} m/s: only {stopped} stop");
    }
}

#[test]
fn at_walking_pace_near_the_edge_braking_with_the_front_tyre_free_is_feasible_where_the_law_is_not() {
    // Tick 35 of `saarti run --scenario straight-20 --mu-act 0.55 --obstacle-ds 28.640243303579766
    // --obstacle-d 0.0607080714696866` (results version 10, an accident-free adaptive run): the car at
    // 2.8 m/s, braking, 0.6 m from the right edge and heading back left at 0.19 rad, the obstacle behind it.
    // Every candidate whose front force comes from the tracking law fails: the law steers against the
    // Euler model's unstable rear slip, saturates at U(mu_t), chatters between its limits and gives up the
    // braking. The feasibility diagnostic found a trajectory there; braking with the front tyre free is one.
    let x = model::State::new(
        40.40007029317867,
        -1.549510986585069,
        0.19397307977591963,
        0.08693774900663324,
        2.7871099406486377,
        0.04634979169480926,
    );
    let u = Input::new(0.016860946047408162, -8093.24416835273);
    let obstacle = model::Obstacle {
        s: 28.640243303579766,
        d: 0.0607080714696866,
        radius: 1.0,
    };
    let scene = scene(0.0, WET, &[obstacle], 0.0);
    let mut sampler = sampler();
    sampler.prepare(&x, &u, &scene, None).unwrap();
    let candidates = generate_all(&sampler);
    let checker = checker();
    let set = input_set(WET);
    let mut free_front_feasible = 0;
    for c in &candidates {
        let spec = sampler.spec(c.index as usize).unwrap();
        let feasible = checker.assess(c, &scene, &set).feasible();
        if spec.free_front() {
            free_front_feasible += usize::from(feasible);
            // it stops: 2.8 m/s at the braking vertex's 5.4 m/s^2 takes 0.52 s
            let rest = (0..=50).find(|&k| c.trajectory.states[k][idx::VX] < 1e-6);
            assert_eq!(rest, Some(6), "candidate {}", c.index);
        } else {
            assert!(!feasible, "candidate {} ({:?})", c.index, spec.family);
        }
    }
    assert_eq!(free_front_feasible, 1);
}
