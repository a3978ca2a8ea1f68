//! Every candidate satisfies the controller model exactly: x_0 is the measured state and each next state is
//! `model.step` of the stored state and input, bit for bit; and the way a tick is generated (serial,
//! parallel, in batches) does not change a single bit.

mod common;

use common::*;
use model::{
    Candidate, CandidateOrigin, ControllerModel, Input, Road, RoadConfig, Scene, SegmentConfig, State,
    Trajectory, idx,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sampler::Instructions;

/// A measured state near steady cornering, perturbed: lateral offset, heading, yaw rate and lateral
/// velocity away from the trim, speeds 5-25 m/s.
fn random_tick(rng: &mut ChaCha8Rng) -> (State, Input, f64, f64) {
    let kappa: f64 = [0.0, 0.01, 0.025, -0.01][rng.random_range(0..4)];
    let mu: f64 = [0.55, 0.8, 0.95][rng.random_range(0..3)];
    let vx = rng.random_range(5.0..25.0);
    // R = 40 m at 25 m/s needs more than a wet road has: keep the trim within the friction.
    let vx = if kappa.abs() * vx * vx > 0.7 * mu * 9.81 {
        (0.7 * mu * 9.81 / kappa.abs()).sqrt()
    } else {
        vx
    };
    let (mut x, mut u) = steady_cornering(vx, kappa, rng.random_range(-1.0..1.0), mu);
    x[idx::S] = rng.random_range(0.0..50.0);
    x[idx::DPSI] += rng.random_range(-0.05..0.05);
    x[idx::PSIDOT] += rng.random_range(-0.05..0.05);
    x[idx::VY] += rng.random_range(-0.1..0.1);
    u[idx::FX] = rng.random_range(-5000.0..1000.0);
    (x, u, mu, kappa)
}

/// A plan of the optimizer's kind: moderate braking and steering.
fn random_plan(rng: &mut ChaCha8Rng, len: u32) -> Trajectory {
    let mut plan = Trajectory::zeroed();
    plan.len = len;
    for k in 0..len as usize {
        plan.inputs[k] = [rng.random_range(-2000.0..2000.0), rng.random_range(-3000.0..0.0)];
    }
    plan
}

fn assert_consistent(model: &ControllerModel, road: &Road, mu: f64, x0: &State, candidates: &[Candidate]) {
    for c in candidates {
        let t = &c.trajectory;
        assert_eq!(t.steps(), 50);
        assert_eq!(t.states[0], <[f64; 6]>::from(*x0), "x_0 of candidate {}", c.index);
        for k in 0..t.steps() {
            let x = t.state(k);
            let next = model.step(&x, &t.input(k), mu, road.curvature_at(x[idx::S]));
            // Bit for bit: the stored next state is the model's own result, not a re-computation of it.
            assert_eq!(
                <[f64; 6]>::from(next),
                t.states[k + 1],
                "candidate {} step {k}",
                c.index
            );
        }
    }
}

#[test]
fn every_candidate_satisfies_the_model_exactly_from_the_measured_state() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut sampler = sampler();
    for tick in 0..10 {
        let (x, u, mu, kappa) = random_tick(&mut rng);
        let scene = scene(kappa, mu, &[], 0.0);
        let plan = random_plan(&mut rng, 50);
        let previous = (tick % 2 == 0).then_some(&plan);
        sampler.prepare(&x, &u, &scene, previous).expect("valid tick");
        let candidates = generate_all(&sampler);
        assert_eq!(candidates.len(), 1057 + 7 * usize::from(previous.is_some()));
        assert_consistent(sampler.model(), &scene.road, mu, &x, &candidates);
    }
}

#[test]
fn consistency_holds_across_road_pieces_of_different_curvature() {
    // Straight for 20 m, then a left curve of R = 40 m, then a right curve: candidates cross the joins,
    // so the curvature of each step is looked up where that step starts.
    let config = RoadConfig {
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
    };
    let road = Road::new(&config);
    let (mut x, u) = steady_cornering(16.0, 0.0, 0.3, DRY);
    x[idx::S] = 5.0;
    x[idx::VY] = 0.05;
    x[idx::PSIDOT] = -0.03;
    let scene = Scene::new(road, &[], DRY, 5.0);
    let mut sampler = sampler();
    sampler.prepare(&x, &u, &scene, None).unwrap();
    let candidates = generate_all(&sampler);
    let crossing = candidates
        .iter()
        .filter(|c| c.trajectory.states[50][idx::S] > 45.0)
        .count();
    assert!(crossing > 100, "only {crossing} candidates reach the second join");
    assert_consistent(sampler.model(), &road, DRY, &x, &candidates);
}

#[test]
fn serial_parallel_and_batched_generation_agree_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (x, u, mu, kappa) = random_tick(&mut rng);
    let scene = scene(kappa, mu, &[], 0.0);
    let plan = random_plan(&mut rng, 50);
    let mut sampler = sampler();
    sampler.prepare(&x, &u, &scene, Some(&plan)).unwrap();
    let n = sampler.candidate_count();
    let serial = generate_all(&sampler);
    let mut parallel = vec![Candidate::zeroed(); n];
    sampler.generate_parallel(0, &mut parallel).unwrap();
    // uneven batches, each starting anywhere (not on a multiple of the interleaving width)
    let mut batched = vec![Candidate::zeroed(); n];
    let mut first = 0;
    for size in [1, 7, 130, 3, 333, 2, 500, 1000].iter().cycle() {
        if first == n {
            break;
        }
        let end = (first + size).min(n);
        sampler
            .generate_parallel(first, &mut batched[first..end])
            .unwrap();
        first = end;
    }
    for i in 0..n {
        assert!(
            same_bits(&serial[i], &parallel[i]),
            "candidate {i}: serial vs parallel"
        );
        assert!(
            same_bits(&serial[i], &batched[i]),
            "candidate {i}: serial vs batched"
        );
    }
}

#[test]
fn candidates_carry_their_grid_point_and_the_previous_plan_comes_after_the_families() {
    let (x, u) = steady_cornering(15.0, 0.01, 0.0, WET);
    let scene = scene(0.01, WET, &[], 0.0);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let plan = random_plan(&mut rng, 50);
    let mut sampler = sampler();
    sampler.prepare(&x, &u, &scene, Some(&plan)).unwrap();
    let candidates = generate_all(&sampler);
    let grid = sampler.grid_size();
    assert_eq!(sampler.previous_plan_index(), Some(grid));
    assert_eq!(candidates.len(), grid + 1 + sampler::PLAN_PERTURBATIONS);
    let set = input_set(WET);
    let mut families = std::collections::BTreeMap::new();
    for (i, c) in candidates.iter().enumerate() {
        assert_eq!(c.index as usize, i);
        if i < grid {
            let spec = sampler.spec(i).unwrap();
            let origin = if spec.free_front() {
                CandidateOrigin::SampledFallback
            } else {
                CandidateOrigin::Sampled
            };
            assert_eq!(c.origin(), Some(origin), "candidate {i}");
            *families.entry(format!("{:?}", spec.family)).or_insert(0) += 1;
            let (d_t, t, a) = sampler.grid_point(i).unwrap();
            assert_eq!((c.lateral_target, c.duration, c.acceleration), (d_t, t, a));
            let fx0 = c.trajectory.inputs[0][idx::FX];
            if spec.free_front() {
                // no front lateral force at any step, and no lateral reference to follow
                assert!(
                    c.trajectory.inputs[..50].iter().all(|u| u[idx::FYF] == 0.0),
                    "candidate {i}"
                );
                assert!(sampler.quintic(i).is_none());
            }
            if spec.limit_from == 0 {
                // limit braking: on the boundary of scale U1(mu) = U1(scale mu) (the box does not bind on
                // the wet road), limit_inset (1e-3 N) inside it
                let u0 = c.trajectory.input(0);
                let scaled = input_set(WET * spec.limit_scale);
                assert!(set.contains(&u0, 0.0), "candidate {i}: {u0:?} outside U(mu)");
                assert!(
                    scaled.contains(&u0, 1e-9),
                    "candidate {i}: {u0:?} outside the scaled set"
                );
                let pushed = Input::new(u0[idx::FYF], fx0 - 0.01);
                assert!(
                    !scaled.contains(&pushed, 1e-6),
                    "candidate {i}: not at the boundary"
                );
            } else {
                // deadbeat speed tracking: the first input brakes or drives at exactly m a (rounding aside)
                assert!((fx0 - 1500.0 * a).abs() < 1e-6, "candidate {i}");
            }
        } else {
            assert_eq!(c.origin(), Some(CandidateOrigin::PreviousPlan));
            assert!(c.lateral_target.is_nan() && c.duration.is_nan() && c.acceleration.is_nan());
        }
    }
    let expected = [
        ("Grid", 15 * 4 * 10),
        ("StopWithinHorizon", 7 * 4 * 3),
        ("EmergencyBraking", 7 * 4 * 2),
        ("SwerveThenBrake", 7 * 4 * 4),
        ("BrakeThenSwerve", 7 * 4 * 3),
        ("LimitSwerve", 15 * 4 * 2),
        ("FreeFrontBraking", 1),
    ];
    for (family, n) in expected {
        assert_eq!(families.get(family), Some(&n), "{family}");
    }
    // The grid: 15 targets across the band with the footprint inside, 4 durations, 10 accelerations
    // from -mu g to +1 m/s^2.
    let targets = sampler.lateral_targets();
    assert_eq!(targets.len(), 15);
    assert_eq!(
        (targets[0], targets[7], targets[14]),
        (-3.5 + 0.92 + 0.1, 0.0, 3.5 - 0.92 - 0.1)
    );
    let accelerations = sampler.accelerations();
    assert_eq!((accelerations[0], accelerations[9]), (-WET * 9.81, 1.0));
    // The adapted targets stay within what the friction left after the curve allows: at 15 m/s on
    // R = 100 m the road takes 2.25 of the 5.40 m/s^2, so a 1.5 s swerve at full lateral budget reaches
    // (5.40 - 2.25) 1.5^2 / 5.77 = 1.23 m.
    let reach: f64 = (WET * 9.81 - 15.0 * 15.0 * 0.01) * 1.5 * 1.5 / (10.0 / 3f64.sqrt());
    let first_swerve = (0..grid)
        .find(|&i| sampler.spec(i).unwrap().family == sampler::Family::SwerveThenBrake)
        .unwrap();
    let widest = (first_swerve..first_swerve + 7)
        .map(|i| sampler.spec(i).unwrap().target.abs())
        .fold(0.0, f64::max);
    assert!((widest - reach).abs() < 1e-9, "{widest} vs {reach}");
}

#[test]
fn the_previous_plan_is_shifted_by_one_step_and_rolled_from_the_measured_state() {
    let (x, u) = steady_cornering(12.0, 0.0, 0.2, DRY);
    let scene = scene(0.0, DRY, &[], 0.0);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    // A plan with gentle braking that does not stop the car within the horizon, so no input is changed by
    // the rule that brakes cannot reverse the car.
    let mut plan = random_plan(&mut rng, 50);
    for k in 0..50 {
        plan.inputs[k][idx::FX] = -500.0 - 10.0 * k as f64;
    }
    let mut sampler = sampler();
    sampler.prepare(&x, &u, &scene, Some(&plan)).unwrap();
    let index = sampler.previous_plan_index().unwrap();
    let mut out = [Candidate::zeroed()];
    sampler.generate(index, &mut out).unwrap();
    let t = &out[0].trajectory;
    assert_eq!(t.states[0], <[f64; 6]>::from(x));
    for k in 0..50 {
        let expected = plan.inputs[(k + 1).min(49)];
        assert_eq!(t.inputs[k], expected, "step {k}");
    }
    assert_eq!(t.inputs[48], t.inputs[49], "the last input is repeated");
    assert_consistent(sampler.model(), &scene.road, DRY, &x, &out);

    // A plan that would brake the car backwards is cut off at the stop.
    let mut hard = plan;
    for k in 0..50 {
        hard.inputs[k][idx::FX] = -14_000.0;
    }
    sampler.prepare(&x, &u, &scene, Some(&hard)).unwrap();
    sampler.generate(index, &mut out).unwrap();
    let t = &out[0].trajectory;
    assert!((0..=50).all(|k| t.states[k][idx::VX] >= 0.0));
    assert!(t.inputs[49][idx::FX] > -1.0, "at rest the brakes no longer push");
    assert_consistent(sampler.model(), &scene.road, DRY, &x, &out);
}

#[test]
fn braking_to_a_stop_never_reverses_the_car() {
    let mut sampler = sampler();
    for (vx, mu) in [(6.0, WET), (15.0, DRY), (25.0, WET)] {
        let (x, u) = steady_cornering(vx, 0.0, 0.0, mu);
        sampler.prepare(&x, &u, &scene(0.0, mu, &[], 0.0), None).unwrap();
        for c in generate_all(&sampler) {
            assert!(
                (0..=50).all(|k| c.trajectory.states[k][idx::VX] >= 0.0),
                "candidate {}",
                c.index
            );
        }
    }
}

/// The vectorised roll-out (candidates in groups of four lanes, eight in AVX2 and AVX-512:
/// `ControllerModel::step_soa`, the law and `model::math::sin_cos` across the lanes) against the scalar path
/// (each candidate generated alone, one lane): the same bits, on straight and curved roads, wet and dry, from
/// perturbed states, candidates braking to a stop (the no-reverse rule) included.
#[test]
fn the_lanes_roll_out_every_candidate_as_the_scalar_path_does_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let mut sampler = sampler();
    let mut stopped = 0;
    for _ in 0..6 {
        let (x, u, mu, kappa) = random_tick(&mut rng);
        let scene = scene(kappa, mu, &[], 0.0);
        sampler.prepare(&x, &u, &scene, None).unwrap();
        let grouped = generate_all(&sampler);
        for (i, group_made) in grouped.iter().enumerate() {
            let mut alone = [Candidate::zeroed()];
            sampler.generate(i, &mut alone).unwrap();
            assert!(same_bits(&alone[0], group_made), "candidate {i}");
            stopped += usize::from(group_made.trajectory.states[50][idx::VX] < 1e-6);
        }
        // The sampled set's last eight together, so that the front-tyre-free candidate (the last) shares a
        // group with seven that follow the law (in a whole set it lands in the tail, alone).
        let grid = sampler.grid_size();
        assert!(sampler.spec(grid - 1).unwrap().free_front());
        for instructions in [Instructions::Portable, Instructions::Avx2, Instructions::Avx512] {
            let mut window = [Candidate::zeroed(); 8];
            sampler.generate_in(instructions, grid - 8, &mut window).unwrap();
            for (lane, made) in window.iter().enumerate() {
                assert!(
                    same_bits(made, &grouped[grid - 8 + lane]),
                    "candidate {} in a group, {instructions:?}",
                    grid - 8 + lane
                );
            }
        }
    }
    assert!(stopped > 100, "only {stopped} candidates came to a stop");
}

/// The roll-out compiled for AVX2 and for AVX-512 (chosen at run time where the processor has them)
/// against the portable build (SSE2 on x86-64): the same bits for every candidate, the families and the
/// perturbed previous plans included, from perturbed states on straight and curved roads, wet and dry. On a
/// processor without them the calls fall back (AVX-512 to AVX2, AVX2 to portable) and the test says so.
#[test]
fn the_avx2_and_avx512_roll_outs_give_the_portable_bits() {
    let mut rng = ChaCha8Rng::seed_from_u64(29);
    let mut sampler = sampler();
    let n = sampler.config().max_candidates();
    let mut portable = vec![Candidate::zeroed(); n];
    let mut wide = vec![Candidate::zeroed(); n];
    let mut compared = 0;
    for _ in 0..8 {
        let (x, u, mu, kappa) = random_tick(&mut rng);
        let plan = random_plan(&mut rng, 50);
        let scene = scene(kappa, mu, &[], 0.0);
        sampler.prepare(&x, &u, &scene, Some(&plan)).unwrap();
        let count = sampler.candidate_count();
        sampler
            .generate_in(Instructions::Portable, 0, &mut portable[..count])
            .unwrap();
        for instructions in [Instructions::Avx2, Instructions::Avx512] {
            // cleared first, so that a path which wrote nothing cannot pass on the previous one's output
            wide[..count].fill(Candidate::zeroed());
            sampler.generate_in(instructions, 0, &mut wide[..count]).unwrap();
            for (i, (a, b)) in portable[..count].iter().zip(&wide[..count]).enumerate() {
                assert!(same_bits(a, b), "candidate {i} in {instructions:?}");
            }
        }
        compared += count;
    }
    assert!(compared > 7000, "compared {compared} candidates");
    match Instructions::detect() {
        Instructions::Avx512 => {}
        Instructions::Avx2 => eprintln!("this processor has no AVX-512: that roll-out ran the AVX2 path"),
        Instructions::Portable => {
            eprintln!("this processor has no AVX2: every roll-out ran the portable path")
        }
    }
}
