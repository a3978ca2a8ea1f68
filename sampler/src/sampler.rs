//! The state-space sampler of DESIGN section 5: terminal grid, lateral quintics, speed profiles and the
//! roll-out of each reference through the controller model.

use model::{
    Candidate, CandidateOrigin, ConfigError, ControllerModel, Discretization, Input, MAX_HORIZON, Road,
    RoadConfig, Scene, State, Trajectory, VehicleParams, idx,
};
use rayon::prelude::*;

use crate::config::SamplerConfig;
use crate::error::SamplerError;
use crate::frenet::{FrenetState, LateralQuintic};
use crate::tracking::GainSchedule;

/// Candidates rolled out together on one thread (see `Sampler::fill_sampled`).
const LANES: usize = 4;

/// Makes the candidates of a tick. Everything is allocated in [`Sampler::new`]; [`Sampler::prepare`] and
/// [`Sampler::generate`] do not allocate.
#[derive(Debug, Clone)]
pub struct Sampler {
    config: SamplerConfig,
    model: ControllerModel,
    horizon: usize,
    schedule: GainSchedule,
    feed_forward: FeedForward,

    // Per tick, set by `prepare`.
    prepared: bool,
    x0: State,
    frenet: FrenetState,
    mu: f64,
    road: Road,
    lateral_targets: Vec<f64>,
    accelerations: Vec<f64>,
    quintics: Vec<LateralQuintic>,
    /// `(d, d', d'', d''')` of quintic `q` at step `k` is `references[q * horizon + k]`.
    references: Vec<[f64; 4]>,
    previous: Trajectory,
    has_previous: bool,
}

/// Constants of the steady-state feed-forward of the tracking law.
#[derive(Debug, Clone, Copy, PartialEq)]
struct FeedForward {
    /// Mass m, kg.
    mass: f64,
    /// Step Ts, s.
    ts: f64,
    /// m / Ts, kg/s: the force that changes vx by 1 m/s in one step.
    mass_per_step: f64,
    /// Distance CoM to rear axle lr, m.
    lr: f64,
    /// `m lr / L`: steady-state front force per unit of lateral acceleration `vx r`, kg.
    front_share_mass: f64,
    /// `Iz / L`: front force per unit of yaw acceleration, kg m.
    yaw_inertia_per_wheelbase: f64,
    /// Largest magnitude of the law's front force command, N.
    max_front_force: f64,
    /// `m lf / (L C_ar)`: how steady-state sideslip `vy = r (lr - k vx^2)` falls with speed, s^2/m.
    sideslip_gradient: f64,
    /// Speed below which position and heading tracking fade out, m/s.
    fade_speed: f64,
}

impl Sampler {
    /// A sampler for the given vehicle and discretisation (`horizon` steps of `ts`). Validates all three and
    /// solves the tracking law's Riccati equations.
    pub fn new(
        config: &SamplerConfig,
        vehicle: VehicleParams,
        discretization: Discretization,
    ) -> Result<Self, ConfigError> {
        config.validate()?;
        vehicle.validate().map_err(|e| e.within("vehicle"))?;
        discretization
            .validate()
            .map_err(|e| e.within("discretization"))?;
        let model = ControllerModel::new(vehicle, discretization.ts);
        let schedule = GainSchedule::new(&model, &config.tracking)?;
        let horizon = discretization.horizon;
        let pairs = config.lateral_targets * config.durations.len();
        let feed_forward = FeedForward {
            mass: vehicle.mass,
            ts: discretization.ts,
            mass_per_step: vehicle.mass / discretization.ts,
            lr: vehicle.lr,
            front_share_mass: vehicle.mass * vehicle.lr / vehicle.wheelbase(),
            yaw_inertia_per_wheelbase: vehicle.yaw_inertia / vehicle.wheelbase(),
            max_front_force: config.tracking.max_front_force,
            sideslip_gradient: vehicle.mass * vehicle.lf
                / (vehicle.wheelbase() * vehicle.cornering_stiffness_rear),
            fade_speed: config.tracking.fade_speed,
        };
        Ok(Self {
            config: config.clone(),
            model,
            horizon,
            schedule,
            feed_forward,
            prepared: false,
            x0: State::zeros(),
            frenet: FrenetState::default(),
            mu: 0.0,
            road: Road::new(&RoadConfig::default()),
            lateral_targets: vec![0.0; config.lateral_targets],
            accelerations: vec![0.0; config.accelerations],
            quintics: vec![LateralQuintic::default(); pairs],
            references: vec![[0.0; 4]; pairs * horizon],
            previous: Trajectory::zeroed(),
            has_previous: false,
        })
    }

    /// Set up the tick: the measured state `x`, the input applied last `last_input` (for the Frenet
    /// accelerations), the scene (friction `mu_t`, road) and optionally the optimizer's previous solution,
    /// which becomes the last candidate (ignored when its length is zero).
    pub fn prepare(
        &mut self,
        x: &State,
        last_input: &Input,
        scene: &Scene,
        previous_plan: Option<&Trajectory>,
    ) -> Result<(), SamplerError> {
        self.prepared = false;
        if !x.iter().all(|v| v.is_finite()) {
            return Err(SamplerError::NonFiniteState((*x).into()));
        }
        if !last_input.iter().all(|v| v.is_finite()) {
            return Err(SamplerError::NonFiniteInput((*last_input).into()));
        }
        if !(scene.mu.is_finite() && scene.mu > 0.0) {
            return Err(SamplerError::InvalidFriction(scene.mu));
        }
        let road = scene.road;
        if !(road.d_min.is_finite() && road.d_max.is_finite()) {
            return Err(SamplerError::InvalidRoad(road.d_min, road.d_max));
        }
        self.x0 = *x;
        self.mu = scene.mu;
        self.road = road;
        let kappa = road.curvature_at(x[idx::S]);
        self.frenet = FrenetState::from_vehicle(&self.model, x, last_input, scene.mu, kappa);

        // Lateral targets: keep the footprint of a vehicle aligned with the road inside the band.
        let vehicle = &self.model.vehicle;
        let inner = 0.5 * vehicle.width + self.config.edge_margin;
        let (lo, hi) = (road.d_min + inner, road.d_max - inner);
        if lo <= hi && self.lateral_targets.len() > 1 {
            fill_evenly(&mut self.lateral_targets, lo, hi);
        } else {
            // A single target, or a band too narrow for the margin: the band's centre.
            self.lateral_targets.fill(0.5 * (road.d_min + road.d_max));
        }
        let strongest_braking = -self.config.deceleration_friction_share * scene.mu * vehicle.gravity;
        fill_evenly(
            &mut self.accelerations,
            strongest_braking,
            self.config.max_acceleration,
        );

        let fr = self.frenet;
        let n_dur = self.config.durations.len();
        let ts = self.model.ts;
        for (i_lat, &target) in self.lateral_targets.iter().enumerate() {
            for (i_dur, &duration) in self.config.durations.iter().enumerate() {
                let pair = i_lat * n_dur + i_dur;
                let q = LateralQuintic::new(fr.d, fr.d_dot, fr.d_ddot, target, duration);
                self.quintics[pair] = q;
                let refs = &mut self.references[pair * self.horizon..(pair + 1) * self.horizon];
                for (k, r) in refs.iter_mut().enumerate() {
                    *r = q.evaluate(k as f64 * ts);
                }
            }
        }

        self.has_previous = false;
        if let Some(plan) = previous_plan
            && plan.len > 0
        {
            self.previous = *plan;
            self.previous.len = plan.len.min(MAX_HORIZON as u32);
            self.has_previous = true;
        }
        self.prepared = true;
        Ok(())
    }

    /// Fill `out` with candidates `first_index .. first_index + out.len()` of this tick, one after another
    /// on the calling thread. Entries of a trajectory past the horizon are left as they were.
    pub fn generate(&self, first_index: usize, out: &mut [Candidate]) -> Result<(), SamplerError> {
        self.check_range(first_index, out.len())?;
        self.fill_run(first_index, out);
        Ok(())
    }

    /// As [`Sampler::generate`], spread over the rayon pool; the result is bit-identical (each candidate is
    /// computed by the same code from the same inputs, independently of the others).
    pub fn generate_parallel(&self, first_index: usize, out: &mut [Candidate]) -> Result<(), SamplerError> {
        self.check_range(first_index, out.len())?;
        out.par_chunks_mut(LANES)
            .with_min_len(2)
            .enumerate()
            .for_each(|(i, chunk)| self.fill_run(first_index + i * LANES, chunk));
        Ok(())
    }

    fn check_range(&self, first: usize, len: usize) -> Result<(), SamplerError> {
        if !self.prepared {
            return Err(SamplerError::NotPrepared);
        }
        let count = self.candidate_count();
        let end = first.saturating_add(len);
        if end > count {
            return Err(SamplerError::OutOfRange { first, end, count });
        }
        Ok(())
    }

    /// Number of sampled candidates (the grid).
    pub fn grid_size(&self) -> usize {
        self.config.grid_size()
    }

    /// Number of candidates of this tick: the grid, plus the previous plan when one was given to `prepare`.
    pub fn candidate_count(&self) -> usize {
        self.grid_size() + usize::from(self.has_previous)
    }

    /// Index of the previous-plan candidate this tick, if there is one (always the last).
    pub fn previous_plan_index(&self) -> Option<usize> {
        self.has_previous.then(|| self.grid_size())
    }

    /// Grid point of sampled candidate `index`: `(d_T in m, T in s, a in m/s^2)`.
    pub fn grid_point(&self, index: usize) -> Option<(f64, f64, f64)> {
        if !self.prepared || index >= self.grid_size() {
            return None;
        }
        let (i_lat, i_dur, i_acc) = self.split(index);
        Some((
            self.lateral_targets[i_lat],
            self.config.durations[i_dur],
            self.accelerations[i_acc],
        ))
    }

    /// The controller model candidates are rolled out with.
    pub fn model(&self) -> &ControllerModel {
        &self.model
    }

    /// Horizon N, steps.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    pub fn config(&self) -> &SamplerConfig {
        &self.config
    }

    /// The tracking law's gain schedule.
    pub fn gains(&self) -> &GainSchedule {
        &self.schedule
    }

    /// Frenet initial state of this tick.
    pub fn frenet_state(&self) -> &FrenetState {
        &self.frenet
    }

    /// Lateral targets of this tick, m.
    pub fn lateral_targets(&self) -> &[f64] {
        &self.lateral_targets
    }

    /// Accelerations of this tick's speed profiles, m/s^2.
    pub fn accelerations(&self) -> &[f64] {
        &self.accelerations
    }

    /// Lateral quintic of (lateral target `i_lat`, duration `i_dur`) this tick.
    pub fn quintic(&self, i_lat: usize, i_dur: usize) -> Option<&LateralQuintic> {
        if i_lat >= self.lateral_targets.len() || i_dur >= self.config.durations.len() {
            return None;
        }
        self.quintics.get(i_lat * self.config.durations.len() + i_dur)
    }

    /// `(lateral target, duration, acceleration)` grid indices of sampled candidate `index`; the
    /// acceleration varies fastest, then the duration, then the lateral target.
    fn split(&self, index: usize) -> (usize, usize, usize) {
        let n_acc = self.config.accelerations;
        let n_dur = self.config.durations.len();
        let pair = index / n_acc;
        (pair / n_dur, pair % n_dur, index % n_acc)
    }

    /// Fill `out` with candidates `first..first + out.len()`: sampled ones `LANES` at a time, the rest
    /// (a short tail, the previous plan) one by one.
    fn fill_run(&self, first: usize, out: &mut [Candidate]) {
        let grid = self.grid_size();
        let mut index = first;
        for chunk in out.chunks_mut(LANES) {
            match <&mut [Candidate; LANES]>::try_from(&mut *chunk) {
                Ok(group) if index + LANES <= grid => self.fill_sampled(index, group),
                _ => {
                    for (j, candidate) in chunk.iter_mut().enumerate() {
                        self.fill(index + j, candidate);
                    }
                }
            }
            index += chunk.len();
        }
    }

    fn fill(&self, index: usize, candidate: &mut Candidate) {
        if index < self.grid_size() {
            self.fill_sampled(index, std::array::from_mut(candidate));
        } else {
            self.fill_previous(index, candidate);
        }
    }

    /// Roll out the `L` sampled candidates `first..first + L` together. Each step of one candidate depends
    /// on the one before, so a single roll-out is bound by the latency of the model step (its `atan`,
    /// `tan` and `sin_cos` calls); interleaving independent candidates lets the processor overlap them.
    /// Every lane runs exactly the operations a lone candidate would, so the result does not depend on `L`.
    // Step k of every lane is taken before step k + 1 of any, so the loop is over k, not over one lane's items.
    #[allow(clippy::needless_range_loop)]
    fn fill_sampled<const L: usize>(&self, first: usize, group: &mut [Candidate; L]) {
        let n = self.horizon;
        let n_dur = self.config.durations.len();
        let mut refs: [&[[f64; 4]]; L] = [&[]; L];
        let mut accelerations = [0.0; L];
        for (lane, candidate) in group.iter_mut().enumerate() {
            let index = first + lane;
            let (i_lat, i_dur, i_acc) = self.split(index);
            let pair = i_lat * n_dur + i_dur;
            refs[lane] = &self.references[pair * n..(pair + 1) * n];
            accelerations[lane] = self.accelerations[i_acc];
            candidate.index = index as u32;
            candidate.origin = CandidateOrigin::Sampled as u32;
            candidate.lateral_target = self.lateral_targets[i_lat];
            candidate.duration = self.config.durations[i_dur];
            candidate.acceleration = self.accelerations[i_acc];
            candidate.trajectory.len = n as u32;
            candidate.trajectory.states[0] = self.x0.into();
        }
        let mut x = [self.x0; L];
        let (vx0, ts) = (self.x0[idx::VX], self.model.ts);
        for k in 0..n {
            let t_next = (k + 1) as f64 * ts;
            for lane in 0..L {
                let xl = &x[lane];
                let kappa = self.road.curvature_at(xl[idx::S]);
                // Piecewise-affine speed profile applied to vx: vx_ref(t) = max(vx0 + a t, 0).
                let speed_target = (vx0 + accelerations[lane] * t_next).max(0.0);
                let mut u = self.tracking_input(xl, kappa, &refs[lane][k], speed_target);
                let next = self.roll(xl, &mut u, kappa);
                let traj = &mut group[lane].trajectory;
                traj.inputs[k] = u.into();
                traj.states[k + 1] = next.into();
                x[lane] = next;
            }
        }
    }

    fn fill_previous(&self, index: usize, candidate: &mut Candidate) {
        let plan = &self.previous;
        candidate.index = index as u32;
        let last = plan.len as usize - 1;
        candidate.origin = CandidateOrigin::PreviousPlan as u32;
        candidate.lateral_target = f64::NAN;
        candidate.duration = f64::NAN;
        candidate.acceleration = f64::NAN;
        let traj = &mut candidate.trajectory;
        traj.len = self.horizon as u32;
        let mut x = self.x0;
        traj.states[0] = x.into();
        for k in 0..self.horizon {
            // Shifted by one step; the last input is repeated to fill the horizon.
            let mut u = plan.input((k + 1).min(last));
            let kappa = self.road.curvature_at(x[idx::S]);
            let next = self.roll(&x, &mut u, kappa);
            traj.inputs[k] = u.into();
            traj.states[k + 1] = next.into();
            x = next;
        }
    }

    /// One model step. Brakes stop a vehicle but cannot drive it backwards: when a braking force would take
    /// `vx` from >= 0 to < 0 (deadbeat speed tracking to zero, or rounding), it is reduced so the vehicle
    /// keeps a speed of 1e-9 of the current one. The state returned is `model.step` of the input returned.
    #[inline]
    fn roll(&self, x: &State, u: &mut Input, kappa: f64) -> State {
        let next = self.model.step(x, u, self.mu, kappa);
        if next[idx::VX] < 0.0 && x[idx::VX] >= 0.0 && u[idx::FX] < 0.0 {
            let ff = &self.feed_forward;
            u[idx::FX] = -(ff.mass * x[idx::VX] / ff.ts) * (1.0 - 1e-9);
            return self.model.step(x, u, self.mu, kappa);
        }
        next
    }

    /// The tracking law (see the crate documentation): `Fx` tracks the speed profile deadbeat, `Fyf` is the
    /// front force the reference path needs (steady cornering plus yaw acceleration) plus LQR feedback on
    /// the lateral error, limited to `max_front_force`.
    #[inline]
    fn tracking_input(&self, x: &State, kappa: f64, reference: &[f64; 4], speed_target: f64) -> Input {
        let ff = &self.feed_forward;
        let [d_ref, d_ref_dot, d_ref_ddot, d_ref_jerk] = *reference;
        let vx = x[idx::VX].max(0.0);
        let v_eff = vx.max(ff.fade_speed);
        // 1/vx at speed, fading to 0 at a standstill where the path cannot be followed anyway.
        let inv_speed = vx / (v_eff * v_eff);
        // sdot ~ vx / (1 - d kappa) ~ vx (1 + d kappa) for |d kappa| << 1 (at most 0.09 on a valid road).
        let s_rate = vx * (1.0 + x[idx::D] * kappa);
        // Small-angle kinematics of the reference path: course d'/vx, yaw rate kappa sdot + d''/vx, and the
        // linear-tyre steady-state sideslip vy = r (lr - m lf vx^2 / (L C_ar)).
        let yaw_rate_ref = kappa * s_rate + d_ref_ddot * inv_speed;
        let yaw_accel_ref = d_ref_jerk * inv_speed;
        let sideslip_per_yaw_rate = ff.lr - ff.sideslip_gradient * vx * vx;
        let sideslip_ref = yaw_rate_ref * sideslip_per_yaw_rate;
        let course_ref = d_ref_dot * inv_speed;
        let heading_ref = course_ref - sideslip_ref * inv_speed;
        // From Iz r' = lf Fyf - lr Fyr and m (vy' + vx r) = Fyf + Fyr with vy' = r' vy/r:
        // Fyf = Iz r' / L + m lr / L (vy' + vx r).
        let front_ff = ff.yaw_inertia_per_wheelbase * yaw_accel_ref
            + ff.front_share_mass * (sideslip_per_yaw_rate * yaw_accel_ref + vx * yaw_rate_ref);
        let k = self.schedule.at(vx);
        let feedback = k[0] * (x[idx::D] - d_ref)
            + k[1] * (x[idx::DPSI] - heading_ref)
            + k[2] * (x[idx::PSIDOT] - yaw_rate_ref)
            + k[3] * (x[idx::VY] - sideslip_ref);
        let fyf = (front_ff - feedback).clamp(-ff.max_front_force, ff.max_front_force);
        let fx = ff.mass_per_step * (speed_target - x[idx::VX]);
        Input::new(fyf, fx)
    }
}

/// `out[i]` evenly from `lo` (i = 0) to `hi` (last), exact at both ends and symmetric about the middle; a
/// single value is `lo`.
fn fill_evenly(out: &mut [f64], lo: f64, hi: f64) {
    let n = out.len();
    if n == 1 {
        out[0] = lo;
        return;
    }
    let span = (n - 1) as f64;
    for (i, v) in out.iter_mut().enumerate() {
        *v = if i == 0 {
            lo
        } else if i == n - 1 {
            hi
        } else {
            ((n - 1 - i) as f64 * lo + i as f64 * hi) / span
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn even_fill_is_exact_at_the_ends_and_centred() {
        let mut v = [0.0; 21];
        fill_evenly(&mut v, -2.48, 2.48);
        assert_eq!((v[0], v[10], v[20]), (-2.48, 0.0, 2.48));
        let mut a = [0.0; 12];
        fill_evenly(&mut a, -0.55 * 9.81, 1.0);
        assert_eq!((a[0], a[11]), (-0.55 * 9.81, 1.0));
        assert!(a.windows(2).all(|w| w[1] > w[0]));
        let mut one = [7.0];
        fill_evenly(&mut one, -3.0, 4.0);
        assert_eq!(one[0], -3.0);
    }
}
