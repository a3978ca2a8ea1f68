//! The state-space sampler of DESIGN section 5: terminal grid, lateral quintics, speed profiles and the
//! roll-out of each reference through the controller model.

use model::math::each;
use model::{
    Candidate, CandidateOrigin, ConfigError, ControllerModel, Discretization, Input, MAX_HORIZON, Road,
    RoadConfig, Scene, State, Trajectory, VehicleParams, idx,
};
use rayon::prelude::*;

use crate::config::SamplerConfig;
use crate::error::SamplerError;
use crate::frenet::{FrenetState, LateralQuintic};
use crate::tracking::{LateralReference, TrackingLaw};

/// Candidates rolled out together on one thread (see `Sampler::fill_sampled`).
const LANES: usize = 4;

/// Makes the candidates of a tick. Everything is allocated in [`Sampler::new`]; [`Sampler::prepare`] and
/// [`Sampler::generate`] do not allocate.
#[derive(Debug, Clone)]
pub struct Sampler {
    config: SamplerConfig,
    model: ControllerModel,
    horizon: usize,
    law: TrackingLaw,
    /// m / Ts, kg/s: the force that changes vx by 1 m/s in one step.
    mass_per_step: f64,

    // Per tick, set by `prepare`.
    prepared: bool,
    x0: State,
    frenet: FrenetState,
    mu: f64,
    road: Road,
    lateral_targets: Vec<f64>,
    accelerations: Vec<f64>,
    /// Per duration and step, the quintic's part fixed by the initial state (target 0) and its part per
    /// metre of target: the reference of target d_T is `free + d_T unit`.
    references: Vec<[LateralReference; 2]>,
    previous: Trajectory,
    has_previous: bool,
}

impl Sampler {
    /// A sampler for the given vehicle and discretisation (`horizon` steps of `ts`). Validates all three.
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
        let horizon = discretization.horizon;
        Ok(Self {
            config: config.clone(),
            model,
            horizon,
            law: TrackingLaw::new(&model, &config.tracking),
            mass_per_step: vehicle.mass / discretization.ts,
            prepared: false,
            x0: State::zeros(),
            frenet: FrenetState::default(),
            mu: 0.0,
            road: Road::new(&RoadConfig::default()),
            lateral_targets: vec![0.0; config.lateral_targets],
            accelerations: vec![0.0; config.accelerations],
            references: vec![[LateralReference::default(); 2]; config.durations.len() * horizon],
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
        let (fr, ts, n) = (self.frenet, self.model.ts, self.horizon);
        for (i_dur, &duration) in self.config.durations.iter().enumerate() {
            let free = LateralQuintic::new(fr.d, fr.d_dot, fr.d_ddot, 0.0, duration);
            let unit = LateralQuintic::new(0.0, 0.0, 0.0, 1.0, duration);
            for (k, slot) in self.references[i_dur * n..(i_dur + 1) * n].iter_mut().enumerate() {
                let t = k as f64 * ts;
                *slot = [reference(&free, t, ts), reference(&unit, t, ts)];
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

    /// The lateral quintic of sampled candidate `index` this tick.
    pub fn quintic(&self, index: usize) -> Option<LateralQuintic> {
        let (target, duration, _) = self.grid_point(index)?;
        let fr = &self.frenet;
        Some(LateralQuintic::new(fr.d, fr.d_dot, fr.d_ddot, target, duration))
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
        let ts = self.model.ts;
        let mut references: [&[[LateralReference; 2]]; L] = [&[]; L];
        let mut targets = [0.0; L];
        let mut accelerations = [0.0; L];
        for (lane, candidate) in group.iter_mut().enumerate() {
            let index = first + lane;
            let (i_lat, i_dur, i_acc) = self.split(index);
            references[lane] = &self.references[i_dur * n..(i_dur + 1) * n];
            targets[lane] = self.lateral_targets[i_lat];
            accelerations[lane] = self.accelerations[i_acc];
            candidate.index = index as u32;
            candidate.origin = CandidateOrigin::Sampled as u32;
            candidate.lateral_target = targets[lane];
            candidate.duration = self.config.durations[i_dur];
            candidate.acceleration = accelerations[lane];
            candidate.trajectory.len = n as u32;
            candidate.trajectory.states[0] = self.x0.into();
        }
        // The lanes' states component by component (`x[j][lane]`), so that each quantity of the law and
        // the model is one vector operation over the lanes, with no regrouping from step to step.
        let mut x: [[f64; L]; 6] = std::array::from_fn(|j| [self.x0[j]; L]);
        let vx0 = self.x0[idx::VX];
        for k in 0..n {
            let t_next = (k + 1) as f64 * ts;
            // The curvature lookups (a search over the road's pieces) first, then the law of all lanes
            // together, each quantity of every lane in turn (vector instructions).
            let kappas: [f64; L] = std::array::from_fn(|lane| self.road.curvature_at(x[idx::S][lane]));
            // Piecewise-affine speed profile applied to vx, tracked deadbeat: vx_ref(t) = max(vx0 + a t, 0).
            let speed_target = each::<L>(|lane| (vx0 + accelerations[lane] * t_next).max(0.0));
            let fx = each::<L>(|lane| self.mass_per_step * (speed_target[lane] - x[idx::VX][lane]));
            let reference: [LateralReference; L] = std::array::from_fn(|lane| {
                let [free, unit] = references[lane][k];
                let target = targets[lane];
                LateralReference {
                    d: free.d + target * unit.d,
                    d_dot: free.d_dot + target * unit.d_dot,
                    d_ddot_ahead: free.d_ddot_ahead + target * unit.d_ddot_ahead,
                }
            });
            let capacity = each::<L>(|lane| self.model.rear_capacity(fx[lane], self.mu));
            let fyf = self
                .law
                .front_force_lanes(&x, &speed_target, &reference, &kappas, &capacity);
            // Brakes cannot drive the car backwards (`Sampler::roll`): the model's own speed update
            // (`ControllerModel::speed_after`, bit for bit the step's) says which lanes would reverse, and
            // their braking force is reduced before the step rather than the step taken twice.
            let fx_applied = each::<L>(|lane| {
                let vx = x[idx::VX][lane];
                if reverses(vx, fx[lane], self.model.speed_after(vx, fx[lane])) {
                    self.stopping_force(vx)
                } else {
                    fx[lane]
                }
            });
            let u = [fyf, fx_applied];
            // The model steps of all lanes together, each bit for bit `model.step`.
            let next = self.model.step_soa(&x, &u, self.mu, &kappas);
            for (lane, candidate) in group.iter_mut().enumerate() {
                let traj = &mut candidate.trajectory;
                traj.inputs[k] = [u[idx::FYF][lane], u[idx::FX][lane]];
                traj.states[k + 1] = std::array::from_fn(|j| next[j][lane]);
            }
            x = next;
        }
    }

    fn fill_previous(&self, index: usize, candidate: &mut Candidate) {
        let plan = &self.previous;
        let last = plan.len as usize - 1;
        candidate.index = index as u32;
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
        self.unreverse(x, u, kappa, next)
    }

    /// The rule of [`Sampler::roll`] applied to `next = model.step(x, u, mu, kappa)`.
    #[inline]
    fn unreverse(&self, x: &State, u: &mut Input, kappa: f64, next: State) -> State {
        if reverses(x[idx::VX], u[idx::FX], next[idx::VX]) {
            return self.stop_without_reversing(x, u, kappa);
        }
        next
    }

    /// The braking force reduced so that `vx` drops to 1e-9 of its value, and the model's step with it.
    #[inline]
    fn stop_without_reversing(&self, x: &State, u: &mut Input, kappa: f64) -> State {
        u[idx::FX] = self.stopping_force(x[idx::VX]);
        self.model.step(x, u, self.mu, kappa)
    }

    /// The braking force, N, that takes the speed `vx` (m/s) down to 1e-9 of itself in one step.
    #[inline(always)]
    fn stopping_force(&self, vx: f64) -> f64 {
        -(self.mass_per_step * vx) * (1.0 - 1e-9)
    }
}

/// Whether a step from speed `vx` (m/s) with the longitudinal force `fx` (N) to speed `vx_next` is brakes
/// driving the car backwards (see `Sampler::roll`).
#[inline(always)]
fn reverses(vx: f64, fx: f64, vx_next: f64) -> bool {
    vx_next < 0.0 && vx >= 0.0 && fx < 0.0
}

/// `d, d'` of a quintic at time `t` and `d''` one step `ts` later (s), see [`LateralReference`].
fn reference(quintic: &LateralQuintic, t: f64, ts: f64) -> LateralReference {
    let [d, d_dot, _, _] = quintic.evaluate(t);
    let [_, _, d_ddot_ahead, _] = quintic.evaluate(t + ts);
    LateralReference {
        d,
        d_dot,
        d_ddot_ahead,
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
