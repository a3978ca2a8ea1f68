//! The plant against independent reference values and the physics the issue asks for.

use model::{Input, Obstacle, Road, RoadConfig, State, VehicleParams, idx};
use plant::{ActuatorSetpoint, FrictionMap, Plant, setpoint, steady_cornering};
use serde_json::Value;

fn vectors() -> Value {
    serde_json::from_str(include_str!("../../model/tests/data/reference_vectors.json")).unwrap()
}

fn nums(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

#[test]
fn actuator_matches_reference_vectors() {
    let vehicle = VehicleParams::default();
    for case in vectors()["actuator"].as_array().unwrap() {
        let x = State::from_vec(nums(&case["x"]));
        let u = Input::from_vec(nums(&case["u"]));
        let sp = setpoint(&vehicle, &x, &u, num(&case["mu_ctrl"]));
        for (got, key) in [(sp.steer, "delta"), (sp.fx_front, "Fxf"), (sp.fx_rear, "Fxr")] {
            let want = num(&case[key]);
            assert!(
                (got - want).abs() <= 1e-9 * want.abs().max(1e-3),
                "{key}: {got} vs {want} in {case}"
            );
        }
    }
}

#[test]
fn one_plant_step_matches_reference_vectors() {
    let vehicle = VehicleParams::default();
    for case in vectors()["plant_step"].as_array().unwrap() {
        let road = Road::new(&RoadConfig::constant_curvature(num(&case["kappa"])));
        let x = State::from_vec(nums(&case["x"]));
        let mut plant = Plant::new(vehicle, road, FrictionMap::uniform(num(&case["mu_act"])), &[], x);
        let sp = ActuatorSetpoint {
            steer: num(&case["delta"]),
            fx_front: num(&case["Fxf"]),
            fx_rear: num(&case["Fxr"]),
        };
        let out = plant.advance_setpoint(&Input::zeros(), &sp, num(&case["Ts"]));
        for (i, want) in nums(&case["x_next"]).into_iter().enumerate() {
            let got = out.state[i];
            assert!(
                (got - want).abs() <= 1e-7 * want.abs().max(1.0),
                "x_next[{i}]: {got} vs {want} in {case}"
            );
        }
    }
}

fn straight_plant(mu_act: f64, v0: f64) -> Plant {
    let road = Road::new(&RoadConfig::default());
    Plant::new(
        VehicleParams::default(),
        road,
        FrictionMap::uniform(mu_act),
        &[],
        State::new(0.0, 0.0, 0.0, 0.0, v0, 0.0),
    )
}

#[test]
fn forces_match_moderate_commands_when_the_controller_knows_the_friction() {
    let vehicle = VehicleParams::default();
    for mu in [0.55, 0.8, 0.95] {
        let trim = steady_cornering(&vehicle, 15.0, 0.01, mu).unwrap();
        let road = Road::new(&RoadConfig::constant_curvature(0.01));
        for (fyf_share, fx_share) in [(0.3, -0.3), (-0.4, 0.0), (0.5, -0.5), (0.2, 0.1), (0.0, -0.6)] {
            let mut plant = Plant::new(vehicle, road, FrictionMap::uniform(mu), &[], trim.state);
            let command = Input::new(
                fyf_share * mu * vehicle.fz_front(),
                fx_share * mu * vehicle.weight(),
            );
            let out = plant.advance(&command, mu, 0.1);
            let got = Input::new(out.actual.fy_front, out.actual.fx_total());
            let err = (got - command).norm();
            assert!(
                err <= 0.02 * command.norm(),
                "mu {mu}: command {command:?} delivered {got:?}"
            );
        }
    }
}

#[test]
fn front_force_saturates_at_the_true_friction_when_the_controller_overestimates_it() {
    let vehicle = VehicleParams::default();
    let (mu_ctrl, mu_act) = (0.8, 0.45);
    let trim = steady_cornering(&vehicle, 12.0, 0.0, mu_act).unwrap();
    let road = Road::new(&RoadConfig::default());
    // commands near the controller's own capacity: it asks for slip past the true sliding limit
    for command in [
        Input::new(6_600.0, 0.0),
        Input::new(-6_600.0, -1_000.0),
        Input::new(6_000.0, -3_000.0),
    ] {
        let mut plant = Plant::new(vehicle, road, FrictionMap::uniform(mu_act), &[], trim.state);
        let out = plant.advance(&command, mu_ctrl, 0.1);
        let front = out.actual.fy_front.hypot(out.actual.fx_front);
        let cap = mu_act * vehicle.fz_front();
        let commanded_front = command[idx::FYF].hypot(out.setpoint.fx_front);
        assert!(
            commanded_front > cap,
            "the test needs a command beyond the true capacity"
        );
        assert!(
            (front - cap).abs() <= 1e-6 * cap,
            "front force {front} vs capacity {cap}"
        );
    }
}

#[test]
fn full_braking_stops_within_the_friction_limited_distance() {
    for mu in [0.55, 0.95] {
        for v0 in [10.0, 20.0] {
            let mut plant = straight_plant(mu, v0);
            let mut ticks = 0;
            while plant.state()[idx::VX] > 0.0 && ticks < 200 {
                plant.advance(&Input::new(0.0, -15_000.0), mu, 0.1);
                ticks += 1;
            }
            let distance = plant.state()[idx::S];
            let ideal = v0 * v0 / (2.0 * mu * 9.81);
            assert!(
                (distance - ideal).abs() <= 0.05 * ideal,
                "mu {mu}, v0 {v0}: stopped in {distance} m, ideal {ideal} m"
            );
            assert!(
                plant.state()[idx::D].abs() < 1e-9,
                "straight braking stays on the line"
            );
        }
    }
}

#[test]
fn the_trim_holds_the_vehicle_on_the_curve() {
    let vehicle = VehicleParams::default();
    for (speed, radius, mu) in [
        (15.0, 100.0, 0.95),
        (15.0, 100.0, 0.55),
        (10.0, 40.0, 0.95),
        (20.0, f64::INFINITY, 0.55),
    ] {
        let kappa = 1.0 / radius;
        let trim = steady_cornering(&vehicle, speed, kappa, mu).unwrap();
        let road = Road::new(&RoadConfig::constant_curvature(kappa));
        let mut plant = Plant::new(vehicle, road, FrictionMap::uniform(mu), &[], trim.state);
        for _ in 0..20 {
            plant.advance(&trim.command, mu, 0.1);
        }
        let x = plant.state();
        assert!(x[idx::D].abs() < 0.01, "R {radius}: d drifted to {} m", x[idx::D]);
        assert!(
            (x[idx::DPSI] - trim.state[idx::DPSI]).abs() < 1e-3,
            "R {radius}: dpsi drifted by {} rad",
            x[idx::DPSI] - trim.state[idx::DPSI]
        );
        assert!((x[idx::S] - 2.0 * trim.state[idx::VX].hypot(trim.state[idx::VY])).abs() < 0.01);
    }
}

#[test]
fn trim_beyond_grip_is_refused() {
    let err = steady_cornering(&VehicleParams::default(), 25.0, 1.0 / 40.0, 0.55).unwrap_err();
    assert!(err.to_string().contains("exceeds"), "{err}");
}

#[test]
fn accident_flags() {
    let vehicle = VehicleParams::default();
    let road = Road::new(&RoadConfig::default());
    let obstacle = Obstacle {
        s: 10.0,
        d: 0.0,
        radius: 1.0,
    };
    let mut plant = Plant::new(
        vehicle,
        road,
        FrictionMap::uniform(0.9),
        &[obstacle],
        State::new(0.0, 0.0, 0.0, 0.0, 15.0, 0.0),
    );
    let mut collided = false;
    for _ in 0..10 {
        collided |= plant.advance(&Input::zeros(), 0.9, 0.1).collision;
    }
    assert!(collided, "driving straight into the obstacle is a collision");
    // steering hard left runs off the road
    let mut plant = straight_plant(0.9, 15.0);
    let mut off = false;
    for _ in 0..20 {
        let out = plant.advance(&Input::new(5_000.0, 0.0), 0.9, 0.1);
        assert!(!out.collision);
        off |= out.off_road;
    }
    assert!(off);
}
