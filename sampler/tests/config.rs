//! Bad configuration is refused with the field named; bad per-tick input is refused with a reason, never a
//! panic.

// Each case reads as "the defaults, with one field broken".
#![allow(clippy::field_reassign_with_default)]

mod common;

use common::*;
use model::{Candidate, CostWeights, Discretization, Input, State, VehicleParams};
use sampler::{
    Checker, CheckerConfig, MAX_CANDIDATES, PLAN_PERTURBATIONS, Sampler, SamplerConfig, SamplerError,
};

fn field_of(config: &SamplerConfig) -> String {
    config.validate().expect_err("the configuration is refused").field
}

#[test]
fn the_defaults_are_valid_and_give_1064_candidates() {
    let config = SamplerConfig::default();
    config.validate().unwrap();
    // the grid 15 x 4 x 10, the families: 7 adapted targets x 4 durations x (3 stop times, emergency
    // braking at 2 scales, 4 switch times, 3 delays), the limit swerves 15 targets x 4 durations x 2,
    // braking with the front tyre free at 1 scale; the previous plan and its 6 perturbations
    assert_eq!(config.base_grid_size(), 15 * 4 * 10);
    assert_eq!(config.grid_size(), 15 * 4 * 10 + 7 * 4 * 12 + 15 * 4 * 2 + 1);
    assert_eq!(config.max_candidates(), 1057 + 1 + PLAN_PERTURBATIONS);
    CheckerConfig::default().validate().unwrap();
}

#[test]
fn a_grid_without_candidates_is_refused() {
    let mut c = SamplerConfig::default();
    c.lateral_targets = 0;
    assert_eq!(field_of(&c), "lateral_targets");
    let mut c = SamplerConfig::default();
    c.durations.clear();
    assert_eq!(field_of(&c), "durations");
    let mut c = SamplerConfig::default();
    c.accelerations = 0;
    assert_eq!(field_of(&c), "accelerations");
}

#[test]
fn a_grid_beyond_the_capacity_is_refused() {
    let mut c = SamplerConfig::default();
    c.lateral_targets = 41;
    c.durations = vec![1.0, 2.0, 3.0, 4.0, 5.0];
    c.accelerations = 20; // 4100 > MAX_CANDIDATES - 1
    let err = c.validate().unwrap_err();
    // the largest factor of the grid is named
    assert_eq!(err.field, "lateral_targets");
    assert!(err.reason.contains(&MAX_CANDIDATES.to_string()), "{}", err.reason);
    let mut wide = SamplerConfig::default();
    wide.lateral_targets = 100_000;
    assert_eq!(wide.validate().unwrap_err().field, "lateral_targets");
    let mut long = SamplerConfig::default();
    long.accelerations = 100_000;
    assert_eq!(long.validate().unwrap_err().field, "accelerations");
    // exactly at the capacity, with the slot of the previous plan, is fine (the grid alone)
    c.families.adapted_targets = 0;
    c.families.perturb_previous_plan = false;
    c.lateral_targets = 4095;
    c.durations = vec![2.0];
    c.accelerations = 1;
    c.validate().unwrap();
    c.lateral_targets = 4096;
    assert_eq!(field_of(&c), "lateral_targets");
}

#[test]
fn bad_family_settings_are_refused_with_the_field_named() {
    let mut c = SamplerConfig::default();
    c.families.switch_times[2] = -1.0;
    assert_eq!(field_of(&c), "families.switch_times[2]");
    let mut c = SamplerConfig::default();
    c.families.swerve_delays[0] = f64::NAN;
    assert_eq!(field_of(&c), "families.swerve_delays[0]");
    let mut c = SamplerConfig::default();
    c.families.limit_braking_share = 1.5;
    assert_eq!(field_of(&c), "families.limit_braking_share");
    let mut c = SamplerConfig::default();
    c.families.adapted_targets = 1000;
    assert!(c.validate().is_err());
    let mut c = SamplerConfig::default();
    c.families.free_front_scales = vec![1.0, 0.05];
    assert_eq!(field_of(&c), "families.free_front_scales[1]");
    // no scale turns the front-tyre-free family off: version 10's set
    let mut c = SamplerConfig::default();
    c.families.free_front_scales.clear();
    c.validate().unwrap();
    assert_eq!(c.max_candidates(), 1063);
}

#[test]
fn values_that_are_not_finite_or_not_positive_are_refused() {
    let mut c = SamplerConfig::default();
    c.durations[1] = 0.0;
    assert_eq!(field_of(&c), "durations[1]");
    c.durations[1] = f64::NAN;
    assert_eq!(field_of(&c), "durations[1]");
    let mut c = SamplerConfig::default();
    c.max_acceleration = f64::INFINITY;
    assert_eq!(field_of(&c), "max_acceleration");
    let mut c = SamplerConfig::default();
    c.edge_margin = -0.1;
    assert_eq!(field_of(&c), "edge_margin");
    let mut c = SamplerConfig::default();
    c.deceleration_friction_share = f64::NAN;
    assert_eq!(field_of(&c), "deceleration_friction_share");
    let mut c = SamplerConfig::default();
    c.tracking.path_frequency = f64::NAN;
    assert_eq!(field_of(&c), "tracking.path_frequency");
    let mut c = SamplerConfig::default();
    c.tracking.yaw_rate_share = 1.5;
    assert_eq!(field_of(&c), "tracking.yaw_rate_share");
    let mut c = SamplerConfig::default();
    c.tracking.max_front_force = 0.0;
    assert_eq!(field_of(&c), "tracking.max_front_force");

    let mut k = CheckerConfig::default();
    k.input_tolerance = -1e-6;
    assert_eq!(k.validate().unwrap_err().field, "input_tolerance");
    let mut k = CheckerConfig::default();
    k.violation_weights.road = f64::NAN;
    assert_eq!(k.validate().unwrap_err().field, "violation_weights.road");
}

#[test]
fn the_constructors_name_the_part_that_is_wrong() {
    let mut vehicle = VehicleParams::default();
    vehicle.mass = -1.0;
    let err = Sampler::new(&SamplerConfig::default(), vehicle, Discretization::default()).unwrap_err();
    assert_eq!(err.field, "vehicle.mass");
    let err = Sampler::new(
        &SamplerConfig::default(),
        VehicleParams::default(),
        Discretization { ts: 0.1, horizon: 0 },
    )
    .unwrap_err();
    assert_eq!(err.field, "discretization.horizon");
    let err = Checker::new(&CheckerConfig::default(), vehicle, CostWeights::default()).unwrap_err();
    assert_eq!(err.field, "vehicle.mass");
    let mut weights = CostWeights::default();
    weights.q[1] = f64::NAN;
    let err = Checker::new(&CheckerConfig::default(), VehicleParams::default(), weights).unwrap_err();
    assert_eq!(err.field, "cost.q[1]");
}

#[test]
fn configuration_files_are_strict_and_partial_ones_take_the_defaults() {
    let partial: SamplerConfig =
        toml::from_str("lateral_targets = 11\n[tracking]\npath_frequency = 1.5\n").unwrap();
    assert_eq!(partial.lateral_targets, 11);
    assert_eq!(partial.tracking.path_frequency, 1.5);
    assert_eq!(partial.durations, SamplerConfig::default().durations);
    let err = toml::from_str::<SamplerConfig>("lateral_target = 11\n").unwrap_err();
    assert!(err.to_string().contains("lateral_target"), "{err}");
    assert!(toml::from_str::<CheckerConfig>("tolerance = 1.0\n").is_err());
}

#[test]
fn bad_input_at_a_tick_is_refused_not_trusted() {
    let mut s = sampler();
    let mut out = vec![Candidate::zeroed(); 4];
    assert_eq!(s.generate(0, &mut out), Err(SamplerError::NotPrepared));
    let (x, u) = steady_cornering(15.0, 0.0, 0.0, WET);
    let scene = scene(0.0, WET, &[], 0.0);
    let mut nan = x;
    nan[2] = f64::NAN;
    assert!(matches!(
        s.prepare(&nan, &u, &scene, None),
        Err(SamplerError::NonFiniteState(_))
    ));
    assert!(matches!(
        s.prepare(&x, &Input::new(f64::INFINITY, 0.0), &scene, None),
        Err(SamplerError::NonFiniteInput(_))
    ));
    let mut no_friction = scene;
    no_friction.mu = 0.0;
    assert_eq!(
        s.prepare(&x, &u, &no_friction, None),
        Err(SamplerError::InvalidFriction(0.0))
    );
    // a refused tick leaves the sampler unprepared rather than half set up
    assert_eq!(s.generate(0, &mut out), Err(SamplerError::NotPrepared));
    s.prepare(&x, &u, &scene, None).unwrap();
    assert_eq!(
        s.generate(1055, &mut out),
        Err(SamplerError::OutOfRange {
            first: 1055,
            end: 1059,
            count: 1057
        })
    );
    s.generate(1053, &mut out).unwrap();
    // a standing car is a valid tick
    s.prepare(
        &State::new(3.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        &Input::zeros(),
        &scene,
        None,
    )
    .unwrap();
    s.generate(0, &mut out).unwrap();
}

#[test]
fn a_band_too_narrow_for_the_margin_puts_every_target_on_its_centre() {
    let mut config = SamplerConfig::default();
    config.edge_margin = 5.0;
    let mut s = Sampler::new(&config, VehicleParams::default(), Discretization::default()).unwrap();
    let (x, u) = steady_cornering(10.0, 0.0, 0.0, DRY);
    s.prepare(&x, &u, &scene(0.0, DRY, &[], 0.0), None).unwrap();
    assert!(s.lateral_targets().iter().all(|&d| d == 0.0));
}
