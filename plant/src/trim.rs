//! Steady-state cornering trim of the plant: the state and command that keep the vehicle at constant speed
//! on the reference line (`d = 0`) of a constant-curvature road. Every run starts from it.
//!
//! Unknowns: lateral velocity `vy`, steering angle `delta` and total longitudinal force `Fx` (split by static
//! load). With `d = 0` and `ddot = 0` the heading is `dpsi = -atan(vy / vx)`, the speed along the line is
//! `sdot = hypot(vx, vy)` and `dpsidot = 0` gives `psidot = kappa sdot`. Newton's method on the remaining three
//! equations `psiddot = vxdot = vydot = 0` of the plant solves for the unknowns.

use model::{Input, RoadConfig, State, VehicleParams, idx};
use thiserror::Error;

use crate::actuator::ActuatorSetpoint;
use crate::friction::FrictionMap;
use crate::vehicle::{TyreForces, plant_derivative};

/// The steady cornering condition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trim {
    /// State at `s = 0`, `d = 0`.
    pub state: State,
    /// Command `(Fyf, Fx)` that holds it: the front lateral force the tyre delivers, and the total
    /// longitudinal force, N.
    pub command: Input,
    /// Steering angle and axle forces that hold it.
    pub setpoint: ActuatorSetpoint,
    /// Tyre forces in the trim, N.
    pub forces: TyreForces,
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum TrimError {
    #[error(
        "no steady cornering at {speed} m/s on curvature {curvature} 1/m with mu {mu}: lateral acceleration {demand:.2} m/s^2 exceeds what the tyres give"
    )]
    BeyondGrip {
        speed: f64,
        curvature: f64,
        mu: f64,
        demand: f64,
    },
    #[error("trim did not converge at {speed} m/s, curvature {curvature} 1/m (residual {residual:e})")]
    NoConvergence {
        speed: f64,
        curvature: f64,
        residual: f64,
    },
}

/// Steady cornering at longitudinal speed `speed` (m/s, vehicle frame) on curvature `curvature` (1/m) with
/// true friction `mu` (uniform).
pub fn steady_cornering(
    vehicle: &VehicleParams,
    speed: f64,
    curvature: f64,
    mu: f64,
) -> Result<Trim, TrimError> {
    let road = model::Road::new(&RoadConfig::constant_curvature(curvature));
    let friction = FrictionMap::uniform(mu);
    let weight = vehicle.weight();
    let state_of = |vy: f64| {
        let dpsi = -(vy / speed).atan();
        let sdot = speed.hypot(vy);
        State::new(0.0, 0.0, dpsi, curvature * sdot, speed, vy)
    };
    let setpoint_of = |delta: f64, fx: f64| ActuatorSetpoint {
        steer: delta,
        fx_front: fx * vehicle.fz_front() / weight,
        fx_rear: fx * vehicle.fz_rear() / weight,
    };
    let residual = |z: [f64; 3]| {
        let (xdot, _) = plant_derivative(
            vehicle,
            &road,
            &friction,
            &state_of(z[0]),
            &setpoint_of(z[1], z[2]),
        );
        // scale the rows to comparable magnitudes (rad/s^2 vs m/s^2)
        [xdot[idx::PSIDOT], xdot[idx::VX], xdot[idx::VY]]
    };
    let demand = speed * speed * curvature.abs();
    if demand >= 0.98 * mu * vehicle.gravity {
        return Err(TrimError::BeyondGrip {
            speed,
            curvature,
            mu,
            demand,
        });
    }
    // Linear-tyre initial guess.
    let r = curvature * speed;
    let fy_rear = vehicle.mass * speed * r * vehicle.lf / vehicle.wheelbase();
    let vy0 = vehicle.lr * r - speed * fy_rear / vehicle.cornering_stiffness_rear;
    let fy_front = vehicle.mass * speed * r * vehicle.lr / vehicle.wheelbase();
    let delta0 = ((vy0 + vehicle.lf * r) / speed).atan() + fy_front / vehicle.cornering_stiffness_front;
    let mut z = [vy0, delta0, 0.0];
    let steps = [1e-6, 1e-7, 1e-2];
    let mut norm = f64::INFINITY;
    for _ in 0..50 {
        let f0 = residual(z);
        norm = f0.iter().map(|v| v.abs()).fold(0.0, f64::max);
        if norm < 1e-12 {
            break;
        }
        let mut jac = nalgebra::Matrix3::<f64>::zeros();
        for j in 0..3 {
            let (mut zp, mut zm) = (z, z);
            zp[j] += steps[j];
            zm[j] -= steps[j];
            let (fp, fm) = (residual(zp), residual(zm));
            for i in 0..3 {
                jac[(i, j)] = (fp[i] - fm[i]) / (2.0 * steps[j]);
            }
        }
        let Some(dz) = jac.lu().solve(&nalgebra::Vector3::new(-f0[0], -f0[1], -f0[2])) else {
            break;
        };
        for j in 0..3 {
            z[j] += dz[j];
        }
    }
    if norm.is_nan() || norm >= 1e-9 || z[1].abs() > vehicle.max_steer {
        return Err(TrimError::NoConvergence {
            speed,
            curvature,
            residual: norm,
        });
    }
    let state = state_of(z[0]);
    let setpoint = setpoint_of(z[1], z[2]);
    let (_, forces) = plant_derivative(vehicle, &road, &friction, &state, &setpoint);
    Ok(Trim {
        state,
        command: Input::new(forces.fy_front, z[2]),
        setpoint,
        forces,
    })
}
