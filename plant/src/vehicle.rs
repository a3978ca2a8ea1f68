//! The "real" vehicle: a richer bicycle model than the controller's (steering geometry, per-axle forces,
//! coupling of vx and vy through the yaw rate) with tyre forces from the true local friction, integrated by
//! RK4 with 1 ms substeps under a zero-order hold of the actuator setpoint.

use model::{Input, Obstacle, Pose, Road, State, VehicleParams, idx, tyre};

use crate::actuator::{ActuatorSetpoint, setpoint};
use crate::friction::FrictionMap;

/// Tyre forces the road actually delivers, N, in each axle's wheel frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TyreForces {
    /// Front lateral force.
    pub fy_front: f64,
    /// Rear lateral force.
    pub fy_rear: f64,
    /// Front longitudinal force.
    pub fx_front: f64,
    /// Rear longitudinal force.
    pub fx_rear: f64,
}

impl TyreForces {
    /// Total longitudinal force, N, the quantity the controller commands as `Fx`.
    pub fn fx_total(&self) -> f64 {
        self.fx_front + self.fx_rear
    }

    fn scaled_add(&mut self, other: &TyreForces, weight: f64) {
        self.fy_front += weight * other.fy_front;
        self.fy_rear += weight * other.fy_rear;
        self.fx_front += weight * other.fx_front;
        self.fx_rear += weight * other.fx_rear;
    }
}

/// Ground truth of one control tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantSample {
    /// Time at the end of the tick, s.
    pub time: f64,
    /// State at the end of the tick.
    pub state: State,
    /// The controller's command `(Fyf_cmd, Fx_cmd)` held over the tick, N.
    pub command: Input,
    /// What the actuators held.
    pub setpoint: ActuatorSetpoint,
    /// Tyre forces the road delivers the moment the setpoint is applied, N: what the actuator interface
    /// achieved for the command (the force plot compares these with `command`).
    pub actual: TyreForces,
    /// Tyre forces averaged over the tick's substeps, N (they drift from `actual` as the state moves under
    /// the held setpoint).
    pub actual_mean: TyreForces,
    /// True friction under the vehicle at the start of the tick.
    pub mu_act: f64,
    /// Body sideslip atan(vy / vx) at the end of the tick, rad.
    pub sideslip: f64,
    /// Smallest distance of the footprint inside the drivable band during the tick, m (< 0: off-road).
    pub min_road_margin: f64,
    /// Smallest footprint-obstacle clearance during the tick, m (< 0: overlap; +inf without obstacles).
    pub min_obstacle_clearance: f64,
    /// The footprint touched an obstacle during the tick.
    pub collision: bool,
    /// The footprint left the drivable band during the tick.
    pub off_road: bool,
}

/// The simulated vehicle on its road.
#[derive(Debug, Clone)]
pub struct Plant {
    vehicle: VehicleParams,
    road: Road,
    friction: FrictionMap,
    obstacles: Vec<Obstacle>,
    /// RK4 substep, s.
    substep: f64,
    state: State,
    time: f64,
}

/// RK4 substep of the plant, s (DESIGN section 2).
pub const DEFAULT_SUBSTEP: f64 = 1e-3;

impl Plant {
    pub fn new(
        vehicle: VehicleParams,
        road: Road,
        friction: FrictionMap,
        obstacles: &[Obstacle],
        x0: State,
    ) -> Self {
        Self {
            vehicle,
            road,
            friction,
            obstacles: obstacles.to_vec(),
            substep: DEFAULT_SUBSTEP,
            state: x0,
            time: 0.0,
        }
    }

    pub fn state(&self) -> &State {
        &self.state
    }

    pub fn time(&self) -> f64 {
        self.time
    }

    pub fn vehicle(&self) -> &VehicleParams {
        &self.vehicle
    }

    pub fn road(&self) -> &Road {
        &self.road
    }

    pub fn friction(&self) -> &FrictionMap {
        &self.friction
    }

    /// Apply the controller's command for `duration` seconds: the actuator interface inverts the front tyre
    /// with `mu_ctrl` once at the start of the tick and holds the setpoint (zero-order hold).
    pub fn advance(&mut self, command: &Input, mu_ctrl: f64, duration: f64) -> PlantSample {
        let sp = setpoint(&self.vehicle, &self.state, command, mu_ctrl);
        self.advance_setpoint(command, &sp, duration)
    }

    /// Integrate with a given actuator setpoint (used by `advance` and by tests that drive the axles directly).
    pub fn advance_setpoint(&mut self, command: &Input, sp: &ActuatorSetpoint, duration: f64) -> PlantSample {
        let mu_start = self.friction.at(self.state[idx::S]);
        let steps = ((duration / self.substep).round() as usize).max(1);
        let h = duration / steps as f64;
        let mut mean = TyreForces::default();
        let (_, at_start) = plant_derivative(&self.vehicle, &self.road, &self.friction, &self.state, sp);
        let (mut min_margin, mut min_clearance) = self.safety_margins(&self.state);
        for _ in 0..steps {
            let x = self.state;
            let (k1, forces) = plant_derivative(&self.vehicle, &self.road, &self.friction, &x, sp);
            let (k2, _) =
                plant_derivative(&self.vehicle, &self.road, &self.friction, &(x + 0.5 * h * k1), sp);
            let (k3, _) =
                plant_derivative(&self.vehicle, &self.road, &self.friction, &(x + 0.5 * h * k2), sp);
            let (k4, _) = plant_derivative(&self.vehicle, &self.road, &self.friction, &(x + h * k3), sp);
            let mut next = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
            // A braked wheel stops the car; it does not drive it backwards.
            if next[idx::VX] < 0.0 && sp.fx_front + sp.fx_rear <= 0.0 {
                next[idx::VX] = 0.0;
            }
            self.state = next;
            mean.scaled_add(&forces, 1.0 / steps as f64);
            let (margin, clearance) = self.safety_margins(&self.state);
            min_margin = min_margin.min(margin);
            min_clearance = min_clearance.min(clearance);
        }
        self.time += duration;
        let x = self.state;
        PlantSample {
            time: self.time,
            state: x,
            command: *command,
            setpoint: *sp,
            actual: at_start,
            actual_mean: mean,
            mu_act: mu_start,
            sideslip: x[idx::VY].atan2(x[idx::VX].max(self.vehicle.v_min)),
            min_road_margin: min_margin,
            min_obstacle_clearance: min_clearance,
            collision: min_clearance <= 0.0,
            off_road: min_margin < 0.0,
        }
    }

    /// Road margin and smallest obstacle clearance of the footprint at `x`, m.
    pub fn safety_margins(&self, x: &State) -> (f64, f64) {
        safety_margins(&self.vehicle, &self.road, &self.obstacles, x)
    }
}

/// Road margin and smallest obstacle clearance of the vehicle's footprint at `x` on `road`, m, by the plant's
/// geometry (what the accident flags use): negative where the footprint leaves the road or overlaps an
/// obstacle. Also measures a plan's footprint (the records' plan margins).
pub fn safety_margins(vehicle: &VehicleParams, road: &Road, obstacles: &[Obstacle], x: &State) -> (f64, f64) {
    let pose = Pose {
        s: x[idx::S],
        d: x[idx::D],
        dpsi: x[idx::DPSI],
    };
    let margin = road.road_margin(vehicle, &pose);
    let clearance = obstacles
        .iter()
        .map(|o| road.obstacle_clearance(vehicle, &pose, o))
        .fold(f64::INFINITY, f64::min);
    (margin, clearance)
}

/// The plant's continuous dynamics at `x` under the setpoint, with the tyre forces it used.
pub fn plant_derivative(
    vehicle: &VehicleParams,
    road: &Road,
    friction: &FrictionMap,
    x: &State,
    sp: &ActuatorSetpoint,
) -> (State, TyreForces) {
    let p = vehicle;
    let (s, d, dpsi, r, vx, vy) = (x[0], x[1], x[2], x[3], x[4], x[5]);
    let mu = friction.at(s);
    let kappa = road.curvature_at(s);
    let (fz_f, fz_r) = (p.fz_front(), p.fz_rear());
    let fx_f = sp.fx_front.clamp(-mu * fz_f, mu * fz_f);
    let fx_r = sp.fx_rear.clamp(-mu * fz_r, mu * fz_r);
    let vx_c = vx.max(p.v_min);
    let alpha_f = ((vy + p.lf * r) / vx_c).atan() - sp.steer;
    let alpha_r = ((vy - p.lr * r) / vx_c).atan();
    let cap_f = ((mu * fz_f).powi(2) - fx_f * fx_f).max(0.0).sqrt();
    let cap_r = ((mu * fz_r).powi(2) - fx_r * fx_r).max(0.0).sqrt();
    let fy_f = tyre::fiala(alpha_f, p.cornering_stiffness_front, cap_f);
    let fy_r = tyre::fiala(alpha_r, p.cornering_stiffness_rear, cap_r);
    let (sin_d, cos_d) = sp.steer.sin_cos();
    let (sin, cos) = dpsi.sin_cos();
    let sdot = (vx * cos - vy * sin) / (1.0 - d * kappa);
    let front_lateral = fy_f * cos_d + fx_f * sin_d;
    let xdot = State::new(
        sdot,
        vx * sin + vy * cos,
        r - kappa * sdot,
        (p.lf * front_lateral - p.lr * fy_r) / p.yaw_inertia,
        (fx_f * cos_d - fy_f * sin_d + fx_r) / p.mass + vy * r,
        (front_lateral + fy_r) / p.mass - vx * r,
    );
    (
        xdot,
        TyreForces {
            fy_front: fy_f,
            fy_rear: fy_r,
            fx_front: fx_f,
            fx_rear: fx_r,
        },
    )
}
