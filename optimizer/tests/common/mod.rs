//! Scenes shared by the integration tests: steady-state cornering, a braking roll-out of the controller
//! model steering to a lateral offset, and a check that the roll-out is a feasible candidate.

#![allow(dead_code)]

use model::{
    ActuatorLimits, ControllerModel, CostWeights, InputPolytope, Pose, Scene, State, Trajectory,
    VehicleParams,
};
use optimizer::fixtures::{Evasion, scene, steady_state_cornering};
use optimizer::{Optimizer, OptimizerConfig, QpSolverKind, SolverSettings};

/// The default problem solved by `solver`.
pub fn config(solver: QpSolverKind) -> OptimizerConfig {
    OptimizerConfig {
        qp_solver: solver,
        ..OptimizerConfig::default()
    }
}

/// One test scene: road curvature (1/m), initial speed (m/s), friction, lateral target of the warm start
/// (m), braking fraction of `mu m g`, and an obstacle `(s, d)` of radius 1 m.
#[derive(Debug, Clone, Copy)]
pub struct Case {
    pub name: &'static str,
    pub kappa: f64,
    pub speed: f64,
    pub mu: f64,
    pub target_d: f64,
    pub brake_fraction: f64,
    pub obstacle: Option<(f64, f64)>,
}

/// Straight and curved roads, wet and dry, with and without an obstacle; every warm start is feasible.
pub const FEASIBLE_CASES: [Case; 6] = [
    Case {
        name: "straight, wet, obstacle passed on the left",
        kappa: 0.0,
        speed: 20.0,
        mu: 0.55,
        target_d: 2.2,
        brake_fraction: 0.5,
        obstacle: Some((30.0, 0.0)),
    },
    Case {
        name: "straight, dry, braking in lane",
        kappa: 0.0,
        speed: 20.0,
        mu: 0.95,
        target_d: 0.0,
        brake_fraction: 0.5,
        obstacle: None,
    },
    Case {
        name: "curve R = 100 m, dry, to the left",
        kappa: 0.01,
        speed: 15.0,
        mu: 0.95,
        target_d: 2.2,
        brake_fraction: 0.5,
        obstacle: None,
    },
    Case {
        name: "curve R = 100 m, wet, obstacle passed on the right",
        kappa: 0.01,
        speed: 15.0,
        mu: 0.55,
        target_d: -2.2,
        brake_fraction: 0.3,
        obstacle: Some((30.0, 0.0)),
    },
    Case {
        name: "curve R = 40 m, dry, obstacle passed on the right",
        kappa: 0.025,
        speed: 10.0,
        mu: 0.95,
        target_d: -2.0,
        brake_fraction: 0.5,
        obstacle: Some((15.0, 0.5)),
    },
    Case {
        name: "curve R = 40 m, wet, to the left",
        kappa: 0.025,
        speed: 10.0,
        mu: 0.55,
        target_d: 2.0,
        brake_fraction: 0.5,
        obstacle: None,
    },
];

/// The benchmark's scene: curve R = 100 m at 15 m/s, wet, obstacle 15 m ahead on the line, warm start
/// steering to d = 2.2 m. The obstacle is too close to clear on a wet road, so the warm start needs slack.
pub const TIGHT_CASE: Case = Case {
    name: "curve R = 100 m, wet, obstacle 15 m ahead",
    kappa: 0.01,
    speed: 15.0,
    mu: 0.55,
    target_d: 2.2,
    brake_fraction: 0.5,
    obstacle: Some((15.0, 0.0)),
};

pub struct Setup {
    pub model: ControllerModel,
    pub limits: ActuatorLimits,
    pub polytope: InputPolytope,
    pub scene: Scene,
    pub x0: State,
    pub warm: Trajectory,
}

pub fn setup(case: &Case) -> Setup {
    let model = ControllerModel::new(VehicleParams::default(), 0.1);
    let limits = ActuatorLimits::default();
    let polytope = InputPolytope::new(&model.vehicle, &limits, case.mu, 16);
    let scene = scene(case.kappa, case.mu, case.obstacle);
    let (x0, _) = steady_state_cornering(&model, case.mu, case.kappa, case.speed);
    let warm = Evasion::new(case.target_d, case.brake_fraction).roll_out(&model, &scene, &polytope, &x0, 50);
    Setup {
        model,
        limits,
        polytope,
        scene,
        x0,
        warm,
    }
}

pub fn optimizer(setup: &Setup, config: OptimizerConfig, settings: SolverSettings) -> Optimizer {
    Optimizer::new(
        config,
        settings,
        setup.model,
        setup.limits,
        CostWeights::default(),
    )
    .expect("the default configuration is valid")
}

/// The checker's feasibility test on the warm start: model satisfied, inputs in U(mu), footprint on the
/// road and clear of every obstacle, vx >= 0. Panics with the step that fails.
pub fn assert_feasible_candidate(s: &Setup, case: &Case) {
    let t = &s.warm;
    for k in 0..t.steps() {
        let x = t.state(k);
        let next = s
            .model
            .step(&x, &t.input(k), s.scene.mu, s.scene.road.curvature_at(x[0]));
        assert!(
            (next - t.state(k + 1)).amax() == 0.0,
            "{}: model broken at {k}",
            case.name
        );
        assert!(
            s.polytope.contains(&t.input(k), 0.0),
            "{}: input {k} outside U(mu)",
            case.name
        );
    }
    for k in 0..=t.steps() {
        let x = t.state(k);
        let pose = Pose {
            s: x[0],
            d: x[1],
            dpsi: x[2],
        };
        assert!(
            s.scene.road.road_margin(&s.model.vehicle, &pose) > 0.0,
            "{}: off road at {k}",
            case.name
        );
        for o in s.scene.obstacles() {
            let clearance = s.scene.road.obstacle_clearance(&s.model.vehicle, &pose, o);
            assert!(clearance > 0.0, "{}: hits the obstacle at {k}", case.name);
        }
        assert!(x[4] >= 0.0, "{}: reverses at {k}", case.name);
    }
}
