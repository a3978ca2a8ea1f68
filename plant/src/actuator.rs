//! The vehicle's low-level force control (DESIGN section 2): turns the controller's command
//! `(Fyf_cmd, Fx_cmd)` into a steering angle and per-axle longitudinal forces, held over the tick.

use model::{Input, State, VehicleParams, idx, tyre};

/// What the actuators hold over one control tick (zero-order hold).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorSetpoint {
    /// Road-wheel steering angle, rad, within the steering limit.
    pub steer: f64,
    /// Commanded front axle longitudinal force, N.
    pub fx_front: f64,
    /// Commanded rear axle longitudinal force, N.
    pub fx_rear: f64,
}

/// Invert the front Fiala tyre with the controller's friction `mu_ctrl` to find the slip angle that gives
/// `Fyf_cmd`, steer so the front axle sees it (`delta = atan((vy + lf psidot) / max(vx, v_min)) - alpha`,
/// clipped to the limit), and split `Fx_cmd` over the axles by static load.
pub fn setpoint(vehicle: &VehicleParams, x: &State, command: &Input, mu_ctrl: f64) -> ActuatorSetpoint {
    let weight = vehicle.weight();
    let fx = command[idx::FX];
    let fx_front = fx * vehicle.fz_front() / weight;
    let fx_rear = fx * vehicle.fz_rear() / weight;
    let peak = mu_ctrl * vehicle.fz_front();
    let capacity = (peak * peak - fx_front * fx_front).max(0.0).sqrt();
    let alpha = tyre::fiala_inverse(command[idx::FYF], vehicle.cornering_stiffness_front, capacity);
    let vx = x[idx::VX].max(vehicle.v_min);
    let steer = ((x[idx::VY] + vehicle.lf * x[idx::PSIDOT]) / vx).atan() - alpha;
    ActuatorSetpoint {
        steer: steer.clamp(-vehicle.max_steer, vehicle.max_steer),
        fx_front,
        fx_rear,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steering_is_clipped_to_the_limit() {
        let v = VehicleParams::default();
        // at low speed with a large yaw rate the front axle's kinematic angle alone exceeds the limit
        let x = State::new(0.0, 0.0, 0.0, 1.0, 2.0, 0.0);
        let sp = setpoint(&v, &x, &Input::new(-2_000.0, 0.0), 0.9);
        assert_eq!(sp.steer, v.max_steer);
        let x = State::new(0.0, 0.0, 0.0, -1.0, 2.0, 0.0);
        let sp = setpoint(&v, &x, &Input::new(2_000.0, 0.0), 0.9);
        assert_eq!(sp.steer, -v.max_steer);
    }

    #[test]
    fn longitudinal_force_is_split_by_static_load() {
        let v = VehicleParams::default();
        let sp = setpoint(
            &v,
            &State::new(0.0, 0.0, 0.0, 0.0, 10.0, 0.0),
            &Input::new(0.0, -6000.0),
            0.8,
        );
        assert!((sp.fx_front + sp.fx_rear + 6000.0).abs() < 1e-9);
        assert!((sp.fx_front / sp.fx_rear - v.lr / v.lf).abs() < 1e-12);
    }
}
