//! Scenes, steady states and batches shared by the integration tests.
#![allow(dead_code)]

use model::{
    Candidate, ControllerModel, CostWeights, Discretization, Input, InputPolytope, Obstacle, Road,
    RoadConfig, Scene, State, VehicleParams, idx,
};
use sampler::{Checker, CheckerConfig, Sampler, SamplerConfig};

pub const WET: f64 = 0.55;
pub const DRY: f64 = 0.95;

pub fn vehicle() -> VehicleParams {
    VehicleParams::default()
}

pub fn sampler() -> Sampler {
    Sampler::new(&SamplerConfig::default(), vehicle(), Discretization::default()).expect("default sampler")
}

pub fn checker() -> Checker {
    Checker::new(&CheckerConfig::default(), vehicle(), CostWeights::default()).expect("default checker")
}

pub fn input_set(mu: f64) -> InputPolytope {
    InputPolytope::new(&vehicle(), &model::ActuatorLimits::default(), mu, 16)
}

pub fn scene(curvature: f64, mu: f64, obstacles: &[Obstacle], s_ref: f64) -> Scene {
    Scene::new(
        Road::new(&RoadConfig::constant_curvature(curvature)),
        obstacles,
        mu,
        s_ref,
    )
}

/// Steady cornering of the controller model at speed `vx` (m/s) on a road of curvature `kappa` (1/m) at
/// offset `d`: `[s, d, dpsi, psidot, vx, vy]` and the input holding it (Fx = 0), by Newton's method on
/// `ddot = dpsidot = psiddot = vydot = 0` over `(dpsi, psidot, vy, Fyf)`.
pub fn steady_cornering(vx: f64, kappa: f64, d: f64, mu: f64) -> (State, Input) {
    let model = ControllerModel::new(vehicle(), 0.1);
    let p = vehicle();
    // Start from the linear-tyre steady state, which is close enough for Newton's method to converge.
    let r = kappa * vx / (1.0 - d * kappa);
    let vy = r * (p.lr - p.mass * p.lf * vx * vx / (p.wheelbase() * p.cornering_stiffness_rear));
    let mut z = [-(vy / vx).atan(), r, vy, p.mass * p.lr / p.wheelbase() * vx * r];
    let residual = |z: &[f64; 4]| {
        let x = State::new(0.0, d, z[0], z[1], vx, z[2]);
        let f = model.derivative(&x, &Input::new(z[3], 0.0), mu, kappa);
        [f[idx::D], f[idx::DPSI], f[idx::PSIDOT], f[idx::VY]]
    };
    for _ in 0..50 {
        let r0 = residual(&z);
        if r0.iter().all(|v| v.abs() < 1e-12) {
            return (State::new(0.0, d, z[0], z[1], vx, z[2]), Input::new(z[3], 0.0));
        }
        let mut jac = nalgebra::Matrix4::zeros();
        for j in 0..4 {
            let h = if j == 3 { 1e-3 } else { 1e-7 };
            let mut zp = z;
            zp[j] += h;
            let rp = residual(&zp);
            for i in 0..4 {
                jac[(i, j)] = (rp[i] - r0[i]) / h;
            }
        }
        let step = jac
            .lu()
            .solve(&nalgebra::Vector4::from(r0))
            .expect("the trim Jacobian is regular");
        for i in 0..4 {
            z[i] -= step[i];
        }
    }
    panic!("no steady cornering at {vx} m/s on curvature {kappa} 1/m with friction {mu}");
}

/// All candidates of one tick, generated serially.
pub fn generate_all(sampler: &Sampler) -> Vec<Candidate> {
    let mut out = vec![Candidate::zeroed(); sampler.candidate_count()];
    sampler.generate(0, &mut out).expect("in range");
    out
}

/// The obstacle 15 m ahead of `s` on the centre line, radius 1 m.
pub fn obstacle_ahead(s: f64, ds: f64, d: f64) -> Obstacle {
    Obstacle {
        s: s + ds,
        d,
        radius: 1.0,
    }
}

/// Whether two candidates are the same bit for bit (NaN grid fields of the previous plan included), over
/// the entries in use.
pub fn same_bits(a: &Candidate, b: &Candidate) -> bool {
    let n = a.trajectory.len as usize;
    a.index == b.index
        && a.origin == b.origin
        && a.lateral_target.to_bits() == b.lateral_target.to_bits()
        && a.duration.to_bits() == b.duration.to_bits()
        && a.acceleration.to_bits() == b.acceleration.to_bits()
        && a.trajectory.len == b.trajectory.len
        && (0..=n).all(|k| {
            (0..6).all(|i| a.trajectory.states[k][i].to_bits() == b.trajectory.states[k][i].to_bits())
        })
        && (0..n).all(|k| {
            (0..2).all(|i| a.trajectory.inputs[k][i].to_bits() == b.trajectory.inputs[k][i].to_bits())
        })
}
