//! The state-space sampler of DESIGN section 5: terminal grid, lateral quintics, speed profiles and the
//! roll-out of each reference through the controller model.

use model::math::{each, larger, smaller};
use model::{
    ActuatorLimits, Candidate, CandidateOrigin, ConfigError, ControllerModel, Discretization, Input,
    InputPolytope, MAX_HORIZON, Road, RoadConfig, Scene, State, Trajectory, VehicleParams, idx,
};
use rayon::prelude::*;

use crate::config::SamplerConfig;

const MAX_POLYTOPE_ROWS: usize = model::polytope::MAX_POLYTOPE_ROWS;
use crate::error::SamplerError;
use crate::frenet::{FrenetState, LateralQuintic};
use crate::tracking::{LateralReference, TrackingLaw};

/// Candidates rolled out together on one thread in the portable instructions (see `Sampler::fill_sampled`;
/// four lanes are two SSE2 registers per quantity), and the group the AVX2 and AVX-512 paths roll out the
/// grid's tail in.
const LANES: usize = 4;
/// Candidates rolled out together in AVX2: eight lanes are two 256-bit registers per quantity, two
/// independent chains the processor interleaves (measured in docs/PERFORMANCE.md against four).
#[cfg(target_arch = "x86_64")]
const AVX2_LANES: usize = 8;
/// Candidates rolled out together in AVX-512: eight lanes, one 512-bit register per quantity outside the
/// model's derivative (which `ControllerModel::step_soa` takes in groups of four, then in 256-bit registers
/// with AVX-512's 32 of them). Measured against 16 lanes and against the derivative in one 8-lane group
/// (docs/PERFORMANCE.md, sixth session): both slower.
#[cfg(target_arch = "x86_64")]
const AVX512_LANES: usize = 8;
/// Candidates per task of [`Sampler::generate_parallel`]: a multiple of every lane count, so that a task
/// splits into full groups wherever the batch allows.
const TASK_CANDIDATES: usize = 8;
const _: () = assert!(TASK_CANDIDATES.is_multiple_of(LANES));
#[cfg(target_arch = "x86_64")]
const _: () = assert!(TASK_CANDIDATES.is_multiple_of(AVX2_LANES) && AVX2_LANES >= LANES);
#[cfg(target_arch = "x86_64")]
const _: () = assert!(TASK_CANDIDATES.is_multiple_of(AVX512_LANES) && AVX512_LANES >= LANES);

/// A step index past every horizon: "never" for [`Spec::limit_from`].
const NEVER: usize = usize::MAX;

/// The family of a sampled candidate (see [`crate::FamilyConfig`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Family {
    /// The terminal-state grid of DESIGN section 5.
    Grid,
    /// A constant deceleration that stops within the horizon, adapted lateral targets.
    StopWithinHorizon,
    /// Braking at the boundary of `U(mu_t)` from the first step, adapted lateral targets.
    EmergencyBraking,
    /// The speed held, then braking at the boundary of `U(mu_t)`.
    SwerveThenBrake,
    /// Braking at the boundary of `U(mu_t)`, the lateral manoeuvre starting later.
    BrakeThenSwerve,
    /// A short lateral manoeuvre to a grid target, the front force saturated at `U(mu_t)`.
    LimitSwerve,
    /// Braking at the boundary of `U(mu_t)` from the first step with no front lateral force.
    FreeFrontBraking,
}

/// How one sampled candidate is made: its lateral reference (a profile of the tick's table and a target)
/// and its speed profile (`vx_ref(t) = max(vx_0 + a t, 0)` until step `limit_from`, braking at the boundary
/// of `U(mu_t)` from then on).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spec {
    pub family: Family,
    /// Index of the lateral profile (delay, duration) in the tick's reference table.
    pub profile: usize,
    /// Lateral target d_T, m.
    pub target: f64,
    /// Lateral manoeuvre duration T, s.
    pub duration: f64,
    /// Lateral manoeuvre start, s (0 but for brake-then-swerve).
    pub delay: f64,
    /// Acceleration of the speed profile before `limit_from`, m/s^2 (for limit braking from the first step:
    /// the braking vertex's deceleration, for information).
    pub acceleration: f64,
    /// First step braking at the boundary of `U(mu_t)`; [`NEVER`] for a plain speed profile.
    pub limit_from: usize,
    /// Limit braking brakes on the boundary of `limit_scale U(mu_t)` (1: the set itself).
    pub limit_scale: f64,
    /// Whether the front force is held within `U(mu_t)` at the step's `Fx` (every family but the grid).
    pub saturate: bool,
}

impl Spec {
    const EMPTY: Spec = Spec {
        family: Family::Grid,
        profile: 0,
        target: 0.0,
        duration: 0.0,
        delay: 0.0,
        acceleration: 0.0,
        limit_from: NEVER,
        limit_scale: 1.0,
        saturate: true,
    };

    /// Whether the front force is zero at every step instead of the tracking law's (the front-tyre-free
    /// family, a fallback); the lateral reference is then unused.
    pub fn free_front(&self) -> bool {
        self.family == Family::FreeFrontBraking
    }
}

/// The lower rows of `U(mu_t)` as `Fx >= offset + slope Fyf` (rows whose normal has a negative `Fx` part):
/// the strongest braking the polygon and the box allow with a front force, N; and its left rows as
/// `Fyf <= side_offset + side_slope Fx` (normal with a positive `Fyf` part; the set is symmetric in `Fyf`).
#[derive(Debug, Clone, Copy)]
struct BrakingBoundary {
    rows: usize,
    slope: [f64; MAX_POLYTOPE_ROWS],
    offset: [f64; MAX_POLYTOPE_ROWS],
    side_rows: usize,
    side_slope: [f64; MAX_POLYTOPE_ROWS],
    side_offset: [f64; MAX_POLYTOPE_ROWS],
}

impl BrakingBoundary {
    const EMPTY: Self = Self {
        rows: 0,
        slope: [0.0; MAX_POLYTOPE_ROWS],
        offset: [0.0; MAX_POLYTOPE_ROWS],
        side_rows: 0,
        side_slope: [0.0; MAX_POLYTOPE_ROWS],
        side_offset: [0.0; MAX_POLYTOPE_ROWS],
    };

    fn of(set: &InputPolytope) -> Self {
        let mut out = Self::EMPTY;
        for i in 0..set.rows() {
            let ([n_fyf, n_fx], h) = set.row(i);
            if n_fx < -1e-12 {
                // n_fyf Fyf + n_fx Fx <= h  <=>  Fx >= (h - n_fyf Fyf) / n_fx
                out.slope[out.rows] = -n_fyf / n_fx;
                out.offset[out.rows] = h / n_fx;
                out.rows += 1;
            }
            if n_fyf > 1e-12 {
                // n_fyf Fyf + n_fx Fx <= h  <=>  Fyf <= (h - n_fx Fx) / n_fyf
                out.side_slope[out.side_rows] = -n_fx / n_fyf;
                out.side_offset[out.side_rows] = h / n_fyf;
                out.side_rows += 1;
            }
        }
        out
    }

    /// The most negative `Fx` in the set scaled by `scale` (about the origin) for front force `fyf`, N
    /// (above zero when `fyf` is outside it).
    #[inline(always)]
    fn strongest_braking(&self, fyf: f64, scale: f64) -> f64 {
        self.strongest_braking_lanes(&[fyf], &[scale])[0]
    }

    /// The largest `|Fyf|` in the set scaled by `scale[i]` at longitudinal force `fx[i]`, N (negative
    /// when `fx[i]` is outside it), for `L` lanes: the rows in the outer loop, so each row is one
    /// vector operation over the lanes, and every lane takes the minimum over the rows in the same order as
    /// one lane alone (the same bits).
    #[inline(always)]
    fn lateral_capacity_lanes<const L: usize>(&self, fx: &[f64; L], scale: &[f64; L]) -> [f64; L] {
        let mut fyf = [f64::INFINITY; L];
        for i in 0..self.side_rows {
            let (offset, slope) = (self.side_offset[i], self.side_slope[i]);
            fyf = each::<L>(|lane| smaller(fyf[lane], scale[lane] * offset + slope * fx[lane]));
        }
        fyf
    }

    /// [`BrakingBoundary::strongest_braking`] of `L` lanes, as [`BrakingBoundary::lateral_capacity_lanes`].
    #[inline(always)]
    fn strongest_braking_lanes<const L: usize>(&self, fyf: &[f64; L], scale: &[f64; L]) -> [f64; L] {
        let mut fx = [f64::NEG_INFINITY; L];
        for i in 0..self.rows {
            let (offset, slope) = (self.offset[i], self.slope[i]);
            fx = each::<L>(|lane| larger(fx[lane], scale[lane] * offset + slope * fyf[lane]));
        }
        fx
    }
}

/// Makes the candidates of a tick. Everything is allocated in [`Sampler::new`]; [`Sampler::prepare`] and
/// [`Sampler::generate`] do not allocate.
#[derive(Debug, Clone)]
pub struct Sampler {
    config: SamplerConfig,
    /// `config.families`, shared: a tick reads its lists while it fills `specs` (a `&mut self` borrow)
    /// without copying them, so the tick does not allocate.
    families: std::sync::Arc<crate::FamilyConfig>,
    model: ControllerModel,
    horizon: usize,
    law: TrackingLaw,
    /// m / Ts, kg/s: the force that changes vx by 1 m/s in one step.
    mass_per_step: f64,

    // Per tick, set by `prepare`.
    prepared: bool,
    x0: State,
    /// Front force of the input applied last, N.
    last_fyf: f64,
    frenet: FrenetState,
    mu: f64,
    road: Road,
    lateral_targets: Vec<f64>,
    accelerations: Vec<f64>,
    /// Per duration and step, the quintic's part fixed by the initial state (target 0) and its part per
    /// metre of target: the reference of target d_T is `free + d_T unit`.
    references: Vec<[LateralReference; 2]>,
    /// How each sampled candidate of this tick is made, by index.
    specs: Vec<Spec>,
    /// Adapted lateral targets, reused per family and duration.
    scratch: Vec<f64>,
    limits: ActuatorLimits,
    input_facets: usize,
    /// The lower boundary of this tick's `U(mu_t)`.
    braking: BrakingBoundary,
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
        Self::with_input_limits(config, vehicle, discretization, ActuatorLimits::default(), 16)
    }

    /// As [`Sampler::new`] with the actuator box and the number of friction facets of the tick's `U(mu_t)`
    /// (the limit-braking families brake at its boundary; [`Sampler::new`] uses the defaults, 16 facets).
    pub fn with_input_limits(
        config: &SamplerConfig,
        vehicle: VehicleParams,
        discretization: Discretization,
        limits: ActuatorLimits,
        input_facets: usize,
    ) -> Result<Self, ConfigError> {
        config.validate()?;
        limits.validate().map_err(|e| e.within("limits"))?;
        vehicle.validate().map_err(|e| e.within("vehicle"))?;
        discretization
            .validate()
            .map_err(|e| e.within("discretization"))?;
        let model = ControllerModel::new(vehicle, discretization.ts);
        let horizon = discretization.horizon;
        let families = &config.families;
        let profiles =
            config.durations.len() * (1 + families.swerve_delays.len()) + families.swerve_durations.len();
        Ok(Self {
            config: config.clone(),
            families: std::sync::Arc::new(config.families.clone()),
            model,
            horizon,
            law: TrackingLaw::new(&model, &config.tracking),
            mass_per_step: vehicle.mass / discretization.ts,
            prepared: false,
            x0: State::zeros(),
            last_fyf: 0.0,
            frenet: FrenetState::default(),
            mu: 0.0,
            road: Road::new(&RoadConfig::default()),
            lateral_targets: vec![0.0; config.lateral_targets],
            accelerations: vec![0.0; config.accelerations],
            references: vec![[LateralReference::default(); 2]; profiles * horizon],
            specs: vec![Spec::EMPTY; config.grid_size()],
            scratch: vec![0.0; families.adapted_targets],
            limits,
            input_facets,
            braking: BrakingBoundary::EMPTY,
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
        self.last_fyf = last_input[idx::FYF];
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
        // Delayed profiles (brake then swerve): the offset brought to rest at d_0 over the delay, then the
        // quintic from (d_0, 0, 0) to d_T over T; still `free + d_T unit`.
        let n_dur = self.config.durations.len();
        for (i_delay, &delay) in self.config.families.swerve_delays.iter().enumerate() {
            let hold = LateralQuintic::new(fr.d, fr.d_dot, fr.d_ddot, fr.d, delay);
            for (i_dur, &duration) in self.config.durations.iter().enumerate() {
                let free = LateralQuintic::new(fr.d, 0.0, 0.0, 0.0, duration);
                let unit = LateralQuintic::new(0.0, 0.0, 0.0, 1.0, duration);
                let profile = (1 + i_delay) * n_dur + i_dur;
                for (k, slot) in self.references[profile * n..(profile + 1) * n]
                    .iter_mut()
                    .enumerate()
                {
                    let t = k as f64 * ts;
                    *slot = delayed_reference(&hold, &free, &unit, delay, t, ts);
                }
            }
        }
        // Limit swerves: quintics of `swerve_durations` from the measured lateral state, after the delayed
        // profiles.
        let first_swerve = n_dur * (1 + self.config.families.swerve_delays.len());
        for (i, &duration) in self.config.families.swerve_durations.iter().enumerate() {
            let free = LateralQuintic::new(fr.d, fr.d_dot, fr.d_ddot, 0.0, duration);
            let unit = LateralQuintic::new(0.0, 0.0, 0.0, 1.0, duration);
            let profile = first_swerve + i;
            for (k, slot) in self.references[profile * n..(profile + 1) * n]
                .iter_mut()
                .enumerate()
            {
                let t = k as f64 * ts;
                *slot = [reference(&free, t, ts), reference(&unit, t, ts)];
            }
        }
        let input_set = InputPolytope::new(vehicle, &self.limits, scene.mu, self.input_facets);
        self.braking = BrakingBoundary::of(&input_set);
        self.fill_specs(kappa);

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

    /// The specs of this tick's candidates: the grid, then the families in the order of
    /// [`crate::FamilyConfig`].
    fn fill_specs(&mut self, kappa: f64) {
        let grid = self.config.base_grid_size();
        let n_dur = self.config.durations.len();
        for index in 0..grid {
            let (i_lat, i_dur, i_acc) = self.split(index);
            self.specs[index] = Spec {
                family: Family::Grid,
                profile: i_dur,
                target: self.lateral_targets[i_lat],
                duration: self.config.durations[i_dur],
                delay: 0.0,
                acceleration: self.accelerations[i_acc],
                limit_from: NEVER,
                limit_scale: 1.0,
                saturate: false,
            };
        }
        let families = std::sync::Arc::clone(&self.families);
        if families.adapted_targets == 0 {
            return;
        }
        let g = self.model.vehicle.gravity;
        let friction = self.mu * g;
        let vx0 = self.x0[idx::VX].max(0.0);
        let ts = self.model.ts;
        let horizon_time = self.horizon as f64 * ts;
        let mass = self.model.vehicle.mass;
        let limit_share = families.limit_braking_share * friction;
        let mut next = grid;
        let mut push = |sampler: &mut Self, base: Spec, longitudinal: f64| {
            for i_dur in 0..n_dur {
                let duration = sampler.config.durations[i_dur];
                let delay = base.delay;
                sampler.adapted_targets(duration, longitudinal, kappa);
                let profile = if delay > 0.0 {
                    let i_delay = families
                        .swerve_delays
                        .iter()
                        .position(|&d| d == delay)
                        .unwrap_or(0);
                    (1 + i_delay) * n_dur + i_dur
                } else {
                    i_dur
                };
                for i in 0..sampler.scratch.len() {
                    sampler.specs[next] = Spec {
                        profile,
                        target: sampler.scratch[i],
                        duration,
                        ..base
                    };
                    next += 1;
                }
            }
        };
        // 1. stop within the horizon
        // the shortest at the braking share: nearer the polygon's vertex the rear axle, loaded with its share
        // of Fx, has too little lateral capacity left to hold the yaw while the car slows through the range
        // where the Euler model's rear slip is unstable (candidates spun to rest at 0.9 mu g)
        let shortest = vx0 / (families.limit_braking_share * friction).max(1e-9);
        for i in 0..families.stop_times {
            let stop_time = if families.stop_times == 1 {
                shortest.min(horizon_time)
            } else {
                let f = i as f64 / (families.stop_times - 1) as f64;
                (shortest + f * (horizon_time - shortest)).max(shortest)
            };
            let a = if stop_time > 0.0 { -vx0 / stop_time } else { 0.0 };
            let base = Spec {
                family: Family::StopWithinHorizon,
                acceleration: a,
                ..Spec::EMPTY
            };
            push(self, base, a);
        }
        // 2. emergency braking, at the polygon itself and at each scale
        for &scale in &families.emergency_scales {
            let base = Spec {
                family: Family::EmergencyBraking,
                acceleration: self.braking.strongest_braking(0.0, scale) / mass,
                limit_from: 0,
                limit_scale: scale,
                ..Spec::EMPTY
            };
            push(self, base, limit_share);
        }
        // 3. swerve then brake
        for &switch in &families.switch_times {
            let base = Spec {
                family: Family::SwerveThenBrake,
                acceleration: 0.0,
                limit_from: (switch / ts).round() as usize,
                limit_scale: families.limit_scale,
                ..Spec::EMPTY
            };
            push(self, base, 0.0);
        }
        // 4. brake then swerve
        for &delay in &families.swerve_delays {
            let base = Spec {
                family: Family::BrakeThenSwerve,
                delay,
                acceleration: self.braking.strongest_braking(0.0, families.limit_scale) / mass,
                limit_from: 0,
                limit_scale: families.limit_scale,
                ..Spec::EMPTY
            };
            push(self, base, limit_share);
        }
        // 5. limit swerves: every lateral target of the grid over each swerve duration, the front force held
        // within U(mu_t) (saturated), the speed held or limit braking with what the steering leaves
        let first_swerve = n_dur * (1 + families.swerve_delays.len());
        for (i, &duration) in families.swerve_durations.iter().enumerate() {
            for braking in [false, true] {
                for i_lat in 0..self.lateral_targets.len() {
                    self.specs[next] = Spec {
                        family: Family::LimitSwerve,
                        profile: first_swerve + i,
                        target: self.lateral_targets[i_lat],
                        duration,
                        acceleration: if braking {
                            self.braking.strongest_braking(0.0, families.limit_scale) / mass
                        } else {
                            0.0
                        },
                        limit_from: if braking { 0 } else { NEVER },
                        limit_scale: families.limit_scale,
                        ..Spec::EMPTY
                    };
                    next += 1;
                }
            }
        }
        // 6. braking with the front tyre free, at each scale
        for &scale in &families.free_front_scales {
            self.specs[next] = Spec {
                family: Family::FreeFrontBraking,
                acceleration: self.braking.strongest_braking(0.0, scale) / mass,
                limit_from: 0,
                limit_scale: scale,
                ..Spec::EMPTY
            };
            next += 1;
        }
        debug_assert_eq!(next, self.config.grid_size());
    }

    /// `scratch` := the adapted lateral targets for a manoeuvre of `duration` s while accelerating at
    /// `longitudinal` m/s^2 on a road of curvature `kappa` (see [`crate::FamilyConfig`]).
    fn adapted_targets(&mut self, duration: f64, longitudinal: f64, kappa: f64) {
        let friction = self.mu * self.model.vehicle.gravity;
        let vx0 = self.x0[idx::VX];
        let budget = ((friction * friction - longitudinal * longitudinal)
            .max(0.0)
            .sqrt()
            - vx0 * vx0 * kappa.abs())
        .max(self.config.families.min_lateral_share * friction);
        // a rest-to-rest quintic over T peaks at 10/sqrt(3) |d_T - d_0| / T^2
        let reach = budget * duration * duration / (10.0 / 3f64.sqrt());
        let inner = 0.5 * self.model.vehicle.width + self.config.edge_margin;
        let (band_lo, band_hi) = (self.road.d_min + inner, self.road.d_max - inner);
        let d0 = self.frenet.d;
        let (lo, hi) = ((d0 - reach).max(band_lo), (d0 + reach).min(band_hi));
        if lo <= hi && self.scratch.len() > 1 {
            fill_evenly(&mut self.scratch, lo, hi);
        } else {
            let centre = if band_lo <= band_hi {
                d0.clamp(band_lo, band_hi)
            } else {
                0.5 * (self.road.d_min + self.road.d_max)
            };
            self.scratch.fill(centre);
        }
    }

    /// Fill `out` with candidates `first_index .. first_index + out.len()` of this tick, one after another
    /// on the calling thread. Entries of a trajectory past the horizon are left as they were.
    pub fn generate(&self, first_index: usize, out: &mut [Candidate]) -> Result<(), SamplerError> {
        self.generate_in(Instructions::detect(), first_index, out)
    }

    /// As [`Sampler::generate`], spread over the rayon pool; the result is bit-identical (each candidate is
    /// computed by the same code from the same inputs, independently of the others).
    pub fn generate_parallel(&self, first_index: usize, out: &mut [Candidate]) -> Result<(), SamplerError> {
        self.check_range(first_index, out.len())?;
        let instructions = Instructions::detect();
        out.par_chunks_mut(TASK_CANDIDATES)
            .enumerate()
            .for_each(|(i, chunk)| self.fill_run_in(instructions, first_index + i * TASK_CANDIDATES, chunk));
        Ok(())
    }

    /// As [`Sampler::generate`] in the given instructions rather than the fastest the processor has (for
    /// comparing them). Where the processor lacks them, [`Instructions::Avx512`] falls back to AVX2 and
    /// [`Instructions::Avx2`] to the portable path.
    pub fn generate_in(
        &self,
        instructions: Instructions,
        first_index: usize,
        out: &mut [Candidate],
    ) -> Result<(), SamplerError> {
        self.check_range(first_index, out.len())?;
        self.fill_run_in(instructions, first_index, out);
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

    /// Number of candidates of this tick: the grid and the families, plus the previous plan and its
    /// perturbed copies when a plan was given to `prepare`.
    pub fn candidate_count(&self) -> usize {
        if self.has_previous {
            self.config.max_candidates()
        } else {
            self.grid_size()
        }
    }

    /// Index of the previous-plan candidate this tick, if there is one (right after the sampled ones; its
    /// perturbed copies follow it).
    pub fn previous_plan_index(&self) -> Option<usize> {
        self.has_previous.then(|| self.grid_size())
    }

    /// Grid point of sampled candidate `index`: `(d_T in m, T in s, a in m/s^2)` (for a family: its
    /// target, duration and the acceleration of [`Spec::acceleration`]).
    pub fn grid_point(&self, index: usize) -> Option<(f64, f64, f64)> {
        let spec = self.spec(index)?;
        Some((spec.target, spec.duration, spec.acceleration))
    }

    /// How sampled candidate `index` is made this tick.
    pub fn spec(&self, index: usize) -> Option<Spec> {
        if !self.prepared || index >= self.grid_size() {
            return None;
        }
        Some(self.specs[index])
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

    /// The lateral quintic of sampled candidate `index` this tick (None for a delayed manoeuvre, whose
    /// reference is two pieces, and for the front-tyre-free family, which has none).
    pub fn quintic(&self, index: usize) -> Option<LateralQuintic> {
        let spec = self.spec(index)?;
        if spec.delay > 0.0 || spec.free_front() {
            return None;
        }
        let fr = &self.frenet;
        Some(LateralQuintic::new(
            fr.d,
            fr.d_dot,
            fr.d_ddot,
            spec.target,
            spec.duration,
        ))
    }

    /// `(lateral target, duration, acceleration)` grid indices of sampled candidate `index`; the
    /// acceleration varies fastest, then the duration, then the lateral target.
    fn split(&self, index: usize) -> (usize, usize, usize) {
        let n_acc = self.config.accelerations;
        let n_dur = self.config.durations.len();
        let pair = index / n_acc;
        (pair / n_dur, pair % n_dur, index % n_acc)
    }

    /// Fill `out` with candidates `first..first + out.len()` ([`Sampler::fill_run`]) in `instructions`, or in
    /// the fastest the processor has below them ([`Instructions::path`]).
    ///
    /// On x86-64 processors with AVX2 the same code is compiled a second time for them, in groups of
    /// [`AVX2_LANES`]: each operation of four lanes is then one instruction instead of two; and a third
    /// time for AVX-512 in groups of [`AVX512_LANES`], eight lanes per instruction. The bits do not
    /// change: the roll-out uses only IEEE operations that are correctly rounded (+, -, *, /, sqrt, min,
    /// max, comparisons, selects, and AVX-512's masked forms of these) in every instruction set, and Rust
    /// never fuses a multiply and an add unless asked to (`mul_add`), so enabling FMA lets nothing be
    /// contracted (tests/consistency.rs compares the three paths bit for bit).
    fn fill_run_in(&self, instructions: Instructions, first: usize, out: &mut [Candidate]) {
        match Instructions::path(instructions, Instructions::detect()) {
            #[cfg(target_arch = "x86_64")]
            Instructions::Avx512 => {
                // SAFETY: `path` gives AVX-512 only where `detect` found it, with every feature
                // `fill_run_avx512` is compiled for.
                unsafe { self.fill_run_avx512(first, out) }
            }
            #[cfg(target_arch = "x86_64")]
            Instructions::Avx2 => {
                // SAFETY: `path` gives AVX2 only where `detect` found AVX2 or AVX-512, and both include
                // AVX2 and FMA, the features `fill_run_avx2` is compiled for.
                unsafe { self.fill_run_avx2(first, out) }
            }
            _ => self.fill_run_portable(first, out),
        }
    }

    /// [`Sampler::fill_run_in`] compiled for AVX-512 (see there).
    ///
    /// # Safety
    /// The processor must support AVX-512 F, DQ and VL, AVX2 and FMA ([`Instructions::detect`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
    unsafe fn fill_run_avx512(&self, first: usize, out: &mut [Candidate]) {
        self.fill_run::<AVX512_LANES>(first, out)
    }

    /// [`Sampler::fill_run_in`] compiled for AVX2 (see there).
    ///
    /// # Safety
    /// The processor must support AVX2 and FMA ([`Instructions::detect`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn fill_run_avx2(&self, first: usize, out: &mut [Candidate]) {
        self.fill_run::<AVX2_LANES>(first, out)
    }

    /// [`Sampler::fill_run_in`] in the instructions of the build's target (SSE2 on a default x86-64 build).
    fn fill_run_portable(&self, first: usize, out: &mut [Candidate]) {
        self.fill_run::<LANES>(first, out)
    }

    /// Fill `out` from candidate `first` on: sampled candidates `L` (at least [`LANES`]) at a time while a
    /// whole group is left in the grid, then [`LANES`] at a time, then one by one (the grid's tail), and the
    /// previous plan and its copies one by one. Inlined into each caller so that [`Sampler::fill_run_avx2`]
    /// and [`Sampler::fill_run_avx512`] compile all of it in their instructions.
    #[inline(always)]
    fn fill_run<const L: usize>(&self, first: usize, out: &mut [Candidate]) {
        let grid = self.grid_size();
        let sampled = grid.saturating_sub(first).min(out.len());
        let (sampled_out, rest) = out.split_at_mut(sampled);
        let mut index = first;
        let (groups, tail) = sampled_out.as_chunks_mut::<L>();
        for group in groups {
            self.fill_sampled(index, group);
            index += L;
        }
        let (small_groups, singles) = tail.as_chunks_mut::<LANES>();
        for group in small_groups {
            self.fill_sampled(index, group);
            index += LANES;
        }
        for candidate in singles {
            self.fill_sampled(index, std::array::from_mut(candidate));
            index += 1;
        }
        for candidate in rest {
            self.fill_previous(index, candidate);
            index += 1;
        }
    }

    /// Roll out the `L` sampled candidates `first..first + L` together. Each step of one candidate depends
    /// on the one before, so a single roll-out is bound by the latency of the model step (its `atan`,
    /// `tan` and `sin_cos` calls); interleaving independent candidates lets the processor overlap them.
    /// Every lane runs exactly the operations a lone candidate would, so the result does not depend on `L`.
    // Step k of every lane is taken before step k + 1 of any, so the loop is over k, not over one lane's items.
    #[allow(clippy::needless_range_loop)]
    #[inline(always)]
    fn fill_sampled<const L: usize>(&self, first: usize, group: &mut [Candidate; L]) {
        let n = self.horizon;
        let ts = self.model.ts;
        let mut references: [&[[LateralReference; 2]]; L] = [&[]; L];
        let mut targets = [0.0; L];
        let mut accelerations = [0.0; L];
        let mut limit_from = [NEVER; L];
        let mut limit_scale = [1.0; L];
        let mut saturate = [false; L];
        let mut free_front = [false; L];
        for (lane, candidate) in group.iter_mut().enumerate() {
            let index = first + lane;
            let spec = &self.specs[index];
            references[lane] = &self.references[spec.profile * n..(spec.profile + 1) * n];
            targets[lane] = spec.target;
            accelerations[lane] = spec.acceleration;
            limit_from[lane] = spec.limit_from;
            limit_scale[lane] = spec.limit_scale;
            saturate[lane] = spec.saturate;
            free_front[lane] = spec.free_front();
            candidate.index = index as u32;
            candidate.origin = if free_front[lane] {
                CandidateOrigin::SampledFallback
            } else {
                CandidateOrigin::Sampled
            } as u32;
            candidate.lateral_target = targets[lane];
            candidate.duration = spec.duration;
            candidate.acceleration = accelerations[lane];
            candidate.trajectory.len = n as u32;
            candidate.trajectory.states[0] = self.x0.into();
        }
        // The lanes' states component by component (`x[j][lane]`), so that each quantity of the law and
        // the model is one vector operation over the lanes, with no regrouping from step to step.
        let mut x: [[f64; L]; 6] = std::array::from_fn(|j| [self.x0[j]; L]);
        let vx0 = self.x0[idx::VX];
        let any_limit = limit_from.iter().any(|&k| k < n);
        let any_saturated = saturate.iter().any(|&s| s);
        let any_free_front = free_front.iter().any(|&f| f);
        // The front force of the step before, from which limit braking predicts its force.
        let mut last_fyf = [self.last_fyf; L];
        for k in 0..n {
            let t_next = (k + 1) as f64 * ts;
            // The curvatures under the lanes first, then the law of all lanes together, each quantity of
            // every lane in turn (vector instructions).
            let kappas: [f64; L] = self.road.curvature_lanes(&x[idx::S]);
            // Piecewise-affine speed profile applied to vx, tracked deadbeat: vx_ref(t) = max(vx0 + a t, 0).
            let mut speed_target = each::<L>(|lane| (vx0 + accelerations[lane] * t_next).max(0.0));
            let mut fx = each::<L>(|lane| self.mass_per_step * (speed_target[lane] - x[idx::VX][lane]));
            // Limit braking: the law plans with the braking the boundary gives at the last front force.
            // The boundary is evaluated for every lane in vector operations and kept where a lane limits.
            let limiting = each::<L>(|lane| if k >= limit_from[lane] { 1.0 } else { 0.0 });
            if any_limit {
                let braking = self.limit_braking_lanes(&last_fyf, &limit_scale);
                fx = each::<L>(|lane| {
                    if limiting[lane] > 0.0 {
                        braking[lane]
                    } else {
                        fx[lane]
                    }
                });
                // every lane's value, then the select: a division under the condition stayed scalar
                let limited = each::<L>(|lane| (x[idx::VX][lane] + fx[lane] / self.mass_per_step).max(0.0));
                speed_target = each::<L>(|lane| {
                    if limiting[lane] > 0.0 {
                        limited[lane]
                    } else {
                        speed_target[lane]
                    }
                });
            }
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
            let mut fyf = self
                .law
                .front_force_lanes(&x, &speed_target, &reference, &kappas, &capacity);
            if any_free_front {
                // no front force at all, also at rest (docs/CHOICES.md, "Braking with the front tyre free")
                fyf = each::<L>(|lane| if free_front[lane] { 0.0 } else { fyf[lane] });
            }
            if any_limit || any_saturated {
                // A limiting lane holds its front force within what the set leaves with no braking, and then
                // brakes with what the set leaves beside that force; a saturated one within what the set
                // leaves at its own Fx.
                let inset = self.config.families.limit_inset;
                let saturating = k < self.config.families.saturation_steps;
                let capacity_fx = each::<L>(|lane| if limiting[lane] > 0.0 { 0.0 } else { fx[lane] });
                let capacity_scale = each::<L>(|lane| {
                    if limiting[lane] > 0.0 {
                        limit_scale[lane]
                    } else {
                        1.0
                    }
                });
                let capacity = self.braking.lateral_capacity_lanes(&capacity_fx, &capacity_scale);
                let most = each::<L>(|lane| (capacity[lane] - inset).max(0.0));
                fyf = each::<L>(|lane| {
                    if saturate[lane] && saturating {
                        smaller(larger(fyf[lane], -most[lane]), most[lane])
                    } else {
                        fyf[lane]
                    }
                });
                if any_limit {
                    let braking = self.limit_braking_lanes(&fyf, &limit_scale);
                    fx = each::<L>(|lane| {
                        if limiting[lane] > 0.0 {
                            braking[lane]
                        } else {
                            fx[lane]
                        }
                    });
                }
                last_fyf = fyf;
            }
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

    /// The previous plan (`index == grid_size()`) or its perturbed copy `index - grid_size() - 1`:
    /// 1/2: `Fx` lowered/raised by 0.1 `mu_t m g` (brakes harder/softer, capped by the box and the
    /// no-reverse rule); 3/4: `Fyf` lowered/raised by 0.05 `mu_t Fzf` (steers right/left); 5: `Fx` at the
    /// boundary of `U(mu_t)` for the plan's `Fyf` (limit braking along the plan's steering); 6: at the
    /// boundary of `limit_scale U1(mu_t)` (near-limit braking). The plan's inputs are perturbed open loop and re-rolled.
    #[inline(always)]
    fn fill_previous(&self, index: usize, candidate: &mut Candidate) {
        let plan = &self.previous;
        let last = plan.len as usize - 1;
        let perturbation = index - self.grid_size();
        let weight = self.mu * self.model.vehicle.weight();
        let front = self.mu * self.model.vehicle.fz_front();
        let limit_scale = self.config.families.limit_scale;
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
            match perturbation {
                1 => u[idx::FX] = (u[idx::FX] - 0.1 * weight).max(-self.limits.max_brake_force),
                2 => u[idx::FX] = (u[idx::FX] + 0.1 * weight).min(self.limits.max_drive_force),
                3 => u[idx::FYF] -= 0.05 * front,
                4 => u[idx::FYF] += 0.05 * front,
                5 => u[idx::FX] = self.limit_braking(u[idx::FYF], 1.0),
                6 => u[idx::FX] = self.limit_braking(u[idx::FYF], limit_scale),
                _ => {}
            }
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

    /// Limit braking with front force `fyf`: the strongest braking `U(mu_t)` allows with it, `limit_inset`
    /// N inside the boundary, and never a driving force, N.
    #[inline(always)]
    fn limit_braking(&self, fyf: f64, scale: f64) -> f64 {
        self.limit_braking_lanes(&[fyf], &[scale])[0]
    }

    /// [`Sampler::limit_braking`] of `L` lanes, each bit for bit the one-lane value.
    #[inline(always)]
    fn limit_braking_lanes<const L: usize>(&self, fyf: &[f64; L], scale: &[f64; L]) -> [f64; L] {
        let strongest = self.braking.strongest_braking_lanes(fyf, scale);
        let inset = self.config.families.limit_inset;
        each::<L>(|lane| (strongest[lane] + inset).min(0.0))
    }

    /// The braking force, N, that takes the speed `vx` (m/s) down to 1e-9 of itself in one step.
    #[inline(always)]
    fn stopping_force(&self, vx: f64) -> f64 {
        -(self.mass_per_step * vx) * (1.0 - 1e-9)
    }
}

/// The instructions the roll-out runs in (see `Sampler::fill_run_in`): the same operations and the same bits
/// on every path, only the speed differs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Instructions {
    /// The build's target (SSE2 on a default x86-64 build): two lanes of f64 per instruction.
    Portable,
    /// AVX2 (x86-64 only, where the processor has it): four lanes of f64 per instruction.
    Avx2,
    /// AVX-512 F, DQ and VL (x86-64 only, where the processor has them): eight lanes of f64 per
    /// instruction and 32 vector registers.
    Avx512,
}

impl Instructions {
    /// What runs when `requested` is asked for on a processor whose fastest is `available`: the requested
    /// instructions where the processor has them, else the fastest it has below them (AVX-512 -> AVX2 ->
    /// portable).
    pub fn path(requested: Self, available: Self) -> Self {
        match (requested, available) {
            (Self::Portable, _) | (_, Self::Portable) => Self::Portable,
            (Self::Avx512, Self::Avx512) => Self::Avx512,
            _ => Self::Avx2,
        }
    }

    /// The fastest the processor runs (detected once, then cached by std).
    #[inline]
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            if std::is_x86_feature_detected!("avx512f")
                && std::is_x86_feature_detected!("avx512dq")
                && std::is_x86_feature_detected!("avx512vl")
            {
                return Self::Avx512;
            }
            return Self::Avx2;
        }
        Self::Portable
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

/// The delayed lateral reference at time `t` (s): `hold` until `delay`, then `free + d_T unit` shifted by
/// the delay; `[free, unit]` parts as in [`reference`].
fn delayed_reference(
    hold: &LateralQuintic,
    free: &LateralQuintic,
    unit: &LateralQuintic,
    delay: f64,
    t: f64,
    ts: f64,
) -> [LateralReference; 2] {
    let at = |t: f64| -> ([f64; 4], [f64; 4]) {
        if t < delay {
            (hold.evaluate(t), [0.0; 4])
        } else {
            (free.evaluate(t - delay), unit.evaluate(t - delay))
        }
    };
    let (f_now, u_now) = at(t);
    let (f_ahead, u_ahead) = at(t + ts);
    [
        LateralReference {
            d: f_now[0],
            d_dot: f_now[1],
            d_ddot_ahead: f_ahead[2],
        },
        LateralReference {
            d: u_now[0],
            d_dot: u_now[1],
            d_ddot_ahead: u_ahead[2],
        },
    ]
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
    fn a_path_is_the_requested_one_or_the_fastest_below_it_the_processor_has() {
        use Instructions::{Avx2, Avx512, Portable};
        for (requested, available, runs) in [
            (Portable, Portable, Portable),
            (Portable, Avx2, Portable),
            (Portable, Avx512, Portable),
            (Avx2, Portable, Portable),
            (Avx2, Avx2, Avx2),
            (Avx2, Avx512, Avx2),
            (Avx512, Portable, Portable),
            (Avx512, Avx2, Avx2),
            (Avx512, Avx512, Avx512),
        ] {
            assert_eq!(
                Instructions::path(requested, available),
                runs,
                "{requested:?} on {available:?}"
            );
        }
    }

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
