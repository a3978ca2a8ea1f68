//! Configuration of the sampler (terminal grid and tracking law) and of the checker, with validation that
//! names the offending field.

use model::ConfigError;
use model::error::check;
use serde::{Deserialize, Serialize};

/// Largest number of candidates (sampled grid plus the previous plan) one tick may produce. Fixed so that
/// shared-memory batches and every per-tick buffer have a known bound.
pub const MAX_CANDIDATES: usize = 4096;

/// The terminal-state grid of DESIGN section 5 and the law that turns each reference into inputs.
///
/// The grid has `lateral_targets x durations.len() x accelerations` points:
/// - lateral targets `d_T` evenly spaced over `[d_min + width/2 + edge_margin, d_max - width/2 - edge_margin]`
///   of the tick's road, so that the footprint of a vehicle aligned with the road at `d_T` stays inside the
///   drivable band (if the band is too narrow for that, every target is the band's centre);
/// - lateral manoeuvre durations `T`;
/// - accelerations `a` of the speed profile evenly spaced from `-deceleration_friction_share * mu_t * g` to
///   `max_acceleration` (a single acceleration is the strongest braking).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SamplerConfig {
    /// Number of lateral targets d_T across the drivable band. Default 15 (21 in DESIGN; the families take
    /// the difference).
    pub lateral_targets: usize,
    /// Gap kept between the footprint's side and the road edge at the outermost lateral targets, m. Default 0.1.
    pub edge_margin: f64,
    /// Lateral manoeuvre durations T, s; `d` holds `d_T` after T. Default [1.5, 2.5, 3.5, 4.5].
    pub durations: Vec<f64>,
    /// Number of accelerations of the speed profile. Default 10 (12 in DESIGN; the families take the difference).
    pub accelerations: usize,
    /// Largest acceleration of the speed profile, m/s^2. Default 1.0.
    pub max_acceleration: f64,
    /// The strongest braking is this share of the friction limit `mu_t g`. Default 1.0 (the paper's `-mu_t g`).
    pub deceleration_friction_share: f64,
    /// The candidate families beyond the grid (docs/CHOICES.md, "Candidate families").
    pub families: FamilyConfig,
    /// The lateral tracking law.
    pub tracking: TrackingConfig,
}

impl Default for SamplerConfig {
    fn default() -> Self {
        Self {
            lateral_targets: 15,
            edge_margin: 0.1,
            durations: vec![1.5, 2.5, 3.5, 4.5],
            accelerations: 10,
            max_acceleration: 1.0,
            deceleration_friction_share: 1.0,
            families: FamilyConfig::default(),
            tracking: TrackingConfig::default(),
        }
    }
}

impl SamplerConfig {
    /// The candidate set of DESIGN section 5 and of version 6 of the results: the grid 21 x 4 x 12 and the
    /// previous plan, no family.
    pub fn grid_only() -> Self {
        Self {
            lateral_targets: 21,
            accelerations: 12,
            families: FamilyConfig {
                adapted_targets: 0,
                perturb_previous_plan: false,
                ..FamilyConfig::default()
            },
            ..Self::default()
        }
    }

    /// Number of points of the terminal-state grid proper (`lateral_targets x durations x accelerations`).
    pub fn base_grid_size(&self) -> usize {
        self.lateral_targets
            .saturating_mul(self.durations.len())
            .saturating_mul(self.accelerations)
    }

    /// Number of sampled candidates: the grid and every family (without the previous plan and its
    /// perturbations).
    pub fn grid_size(&self) -> usize {
        self.base_grid_size()
            .saturating_add(self.families.size(self.durations.len(), self.lateral_targets))
    }

    /// Largest number of candidates of a tick: the sampled ones, the previous plan and its perturbations.
    pub fn max_candidates(&self) -> usize {
        self.grid_size()
            .saturating_add(1 + self.families.plan_perturbations())
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.lateral_targets == 0 {
            return Err(ConfigError::new("lateral_targets", "must be at least 1"));
        }
        check::non_negative("edge_margin", self.edge_margin)?;
        if self.durations.is_empty() {
            return Err(ConfigError::new("durations", "needs at least one duration"));
        }
        for (i, t) in self.durations.iter().enumerate() {
            check::positive(&format!("durations[{i}]"), *t)?;
        }
        if self.accelerations == 0 {
            return Err(ConfigError::new("accelerations", "must be at least 1"));
        }
        check::finite("max_acceleration", self.max_acceleration)?;
        check::in_range(
            "deceleration_friction_share",
            self.deceleration_friction_share,
            0.0,
            2.0,
        )?;
        self.families.validate().map_err(|e| e.within("families"))?;
        // Slots stay free for the previous plan and its perturbations.
        let grid = self.grid_size();
        let reserved = 1 + self.families.plan_perturbations();
        if grid > MAX_CANDIDATES - reserved {
            // name the largest factor of the grid: the one most likely mistyped
            let factors = [
                (self.lateral_targets, "lateral_targets"),
                (self.durations.len(), "durations"),
                (self.accelerations, "accelerations"),
            ];
            let field = factors
                .iter()
                .max_by_key(|(n, _)| *n)
                .map_or("lateral_targets", |(_, f)| *f);
            return Err(ConfigError::new(
                field,
                format!(
                    "the grid has {} x {} x {} = {} points and the families {}, {grid} in all, more than \
                     the {} a tick can hold (MAX_CANDIDATES = {MAX_CANDIDATES} less {reserved} for the \
                     previous plan and its perturbations)",
                    self.lateral_targets,
                    self.durations.len(),
                    self.accelerations,
                    self.base_grid_size(),
                    grid - self.base_grid_size(),
                    MAX_CANDIDATES - reserved
                ),
            ));
        }
        self.tracking.validate().map_err(|e| e.within("tracking"))
    }
}

/// The candidate families that cover what a driver at the limit does, beyond the terminal-state grid
/// (docs/CHOICES.md, "Candidate families", gives the why of each). Families 1-4 use the grid's durations
/// `T`; where a family has lateral targets they are *adapted*: `adapted_targets` offsets evenly spread over
/// the lateral reach `d_0 +- a_lat T^2 / (10/sqrt 3)` that the lateral acceleration budget `a_lat` gives a
/// rest-to-rest quintic (its peak acceleration is `10/sqrt(3) |d_T - d_0| / T^2`), intersected with the
/// grid's band. `a_lat = sqrt((mu_t g)^2 - a_x^2) - vx_0^2 |kappa_0|` (the friction circle less the
/// longitudinal acceleration `a_x` the family plans and the lateral acceleration the road's curvature
/// already takes at the current speed), at least `min_lateral_share mu_t g`.
///
/// "Limit braking" is braking on the boundary of `U(mu_t)`: at every step the front force comes from the
/// tracking law and `Fx` is the strongest braking the friction polygon (and the actuator box) allows with
/// it, `limit_inset` N inside; with no lateral force that is the polygon's braking vertex `-mu_t m g`.
///
/// Families, in index order after the grid:
/// 1. stop within the horizon: constant decelerations `vx_0 / T_stop` with `stop_times` stop times evenly
///    from the shortest one (`vx_0 / (limit_braking_share mu_t g)`) to the horizon,
///    x durations x adapted targets (`a_x = vx_0 / T_stop`);
/// 2. emergency braking: limit braking from the first step at each of `emergency_scales`, x durations x
///    adapted targets
///    (`a_x = limit_braking_share mu_t g`: the share of braking the family expects to keep while it steers);
/// 3. swerve then brake: the speed held for `switch_times[i]`, then limit braking, x durations x adapted
///    targets (`a_x = 0`);
/// 4. brake then swerve: limit braking from the first step, the lateral manoeuvre starting after
///    `swerve_delays[i]` (the offset held until then), x durations x adapted targets
///    (`a_x = limit_braking_share mu_t g`);
/// 5. limit swerves: every lateral target of the grid reached by a quintic over each of
///    `swerve_durations` (the short ones ask for more than the tyre has and the saturation puts the front
///    force at the limit, the way a driver swerves; the longer ones reach the far edge where friction is
///    low, `mu_t g T^2 / 4` at the limit), with the speed held or with limit braking (steering first,
///    braking with what the front tyre has left), `lateral_targets x swerve_durations x 2`;
/// 6. braking with the front tyre free: limit braking from the first step at each of
///    `free_front_scales` with no front lateral force at all (`Fyf = 0`, no tracking law), one candidate
///    per scale. Below about 11 m/s the Euler model's rear slip is unstable (crate::tracking), and a law
///    that steers against it asks the front tyre for more than it has; it then chatters between the limits
///    of `U(mu_t)` and gives up the braking (docs/CHOICES.md, "Braking with the front tyre free"). A
///    car braking to rest with its front tyre free stays on its course instead. Its candidates are
///    fallbacks (`model::CandidateOrigin::SampledFallback`): the checker ranks them after every other
///    feasible candidate, because a plan that does not steer is cheap and leaves the heading to drift.
///
/// Over its first `saturation_steps` steps every family's front force is held inside `U(mu_t)` at the
/// step's `Fx` ("saturated"; the grid's is
/// not: DESIGN section 5 leaves infeasible candidates to the checker, and the families are the driver who
/// never asks a tyre for more than it has).
///
/// Besides, the previous plan (when there is one) is followed by `PLAN_PERTURBATIONS` perturbed copies
/// when `perturb_previous_plan` is set (see [`crate::Sampler`]). Setting `adapted_targets = 0` and
/// `perturb_previous_plan = false` gives the grid alone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FamilyConfig {
    /// Adapted lateral targets per family, duration and profile (odd keeps `d_0` itself). Default 7; 0 turns
    /// every family off.
    pub adapted_targets: usize,
    /// Stop times of the stop-within-the-horizon family. Default 3.
    pub stop_times: usize,
    /// Times at which swerve-then-brake starts braking, s. Default [0.5, 1.0, 1.5, 2.0].
    pub switch_times: Vec<f64>,
    /// Times at which brake-then-swerve starts its lateral manoeuvre, s. Default [0.5, 1.0, 1.5].
    pub swerve_delays: Vec<f64>,
    /// Durations of the limit swerves, s. Default [0.6, 1.0, 1.5, 2.0].
    pub swerve_durations: Vec<f64>,
    /// Share of `mu_t g` the braking families expect to keep braking while they steer (sets their lateral
    /// reach). Default 0.7.
    pub limit_braking_share: f64,
    /// Scales of `U1(mu_t)` at whose boundary the emergency-braking family brakes (1: the polygon itself,
    /// its braking vertex `-mu_t m g` without lateral force). Default [1.0, 0.9].
    pub emergency_scales: Vec<f64>,
    /// Scales of `U1(mu_t)` at whose boundary the front-tyre-free family brakes (family 6). Default [1.0]:
    /// at the polygon's braking vertex the rear axle has no lateral capacity left, so the Euler model's
    /// unstable rear slip has no force to chatter with while the car slows; at 0.9 it chattered at the rear
    /// tyre's limit every step from 8 m/s on the wet curve (measured in the physics test's case,
    /// docs/CHOICES.md).
    pub free_front_scales: Vec<f64>,
    /// Scale of `U1(mu_t)` at whose boundary swerve-then-brake and brake-then-swerve brake, and the
    /// near-limit perturbation of the previous plan. Default 0.9: at the polygon's boundary the rear axle,
    /// loaded with its share of `Fx`, has exactly the lateral capacity steady cornering needs and none to
    /// correct a yaw error with.
    pub limit_scale: f64,
    /// Smallest lateral budget of the reach, as a share of `mu_t g`. Default 0.1.
    pub min_lateral_share: f64,
    /// Limit braking stays this far inside the polygon's boundary, N (the checker's tolerance is 1e-6 N).
    /// Default 1e-3.
    pub limit_inset: f64,
    /// Steps from the start over which a family's front force is held inside `U(mu_t)`. Default 10 (1 s):
    /// long enough for a state that asks more of the tyre than it has (after a hard manoeuvre) to be
    /// caught at the limit; later in the horizon a saturated law could no longer hold the Euler model's
    /// unstable rear slip below about 11 m/s, and candidates that would be infeasible spun to rest instead.
    pub saturation_steps: usize,
    /// Whether perturbed copies of the previous plan join the candidates. Default true.
    pub perturb_previous_plan: bool,
}

/// Number of perturbed copies of the previous plan (see [`crate::Sampler`]).
pub const PLAN_PERTURBATIONS: usize = 6;

impl Default for FamilyConfig {
    fn default() -> Self {
        Self {
            adapted_targets: 7,
            stop_times: 3,
            switch_times: vec![0.5, 1.0, 1.5, 2.0],
            swerve_delays: vec![0.5, 1.0, 1.5],
            swerve_durations: vec![0.6, 1.0, 1.5, 2.0],
            limit_braking_share: 0.7,
            emergency_scales: vec![1.0, 0.9],
            free_front_scales: vec![1.0],
            limit_scale: 0.9,
            min_lateral_share: 0.1,
            limit_inset: 1e-3,
            saturation_steps: 10,
            perturb_previous_plan: true,
        }
    }
}

impl FamilyConfig {
    /// Number of family candidates for `durations` lateral durations and `lateral_targets` grid targets.
    pub fn size(&self, durations: usize, lateral_targets: usize) -> usize {
        if self.adapted_targets == 0 {
            return 0;
        }
        let per_duration = self
            .stop_times
            .saturating_add(self.emergency_scales.len())
            .saturating_add(self.switch_times.len())
            .saturating_add(self.swerve_delays.len());
        let swerves = lateral_targets
            .saturating_mul(self.swerve_durations.len())
            .saturating_mul(2);
        self.adapted_targets
            .saturating_mul(durations)
            .saturating_mul(per_duration)
            .saturating_add(swerves)
            .saturating_add(self.free_front_scales.len())
    }

    /// Number of perturbed copies of the previous plan.
    pub fn plan_perturbations(&self) -> usize {
        if self.perturb_previous_plan {
            PLAN_PERTURBATIONS
        } else {
            0
        }
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        for (i, t) in self.switch_times.iter().enumerate() {
            check::positive(&format!("switch_times[{i}]"), *t)?;
        }
        for (i, t) in self.swerve_delays.iter().enumerate() {
            check::positive(&format!("swerve_delays[{i}]"), *t)?;
        }
        for (i, t) in self.swerve_durations.iter().enumerate() {
            check::positive(&format!("swerve_durations[{i}]"), *t)?;
        }
        check::in_range("limit_braking_share", self.limit_braking_share, 0.0, 1.0)?;
        for (i, v) in self.emergency_scales.iter().enumerate() {
            check::in_range(&format!("emergency_scales[{i}]"), *v, 0.1, 1.0)?;
        }
        for (i, v) in self.free_front_scales.iter().enumerate() {
            check::in_range(&format!("free_front_scales[{i}]"), *v, 0.1, 1.0)?;
        }
        check::in_range("limit_scale", self.limit_scale, 0.1, 1.0)?;
        check::in_range("min_lateral_share", self.min_lateral_share, 0.0, 1.0)?;
        check::in_range("limit_inset", self.limit_inset, 0.0, 100.0)?;
        Ok(())
    }
}

/// The lateral tracking law (see [`crate::tracking`]): an outer loop turns the lateral error into a desired
/// yaw rate, and an inner two-step plan reaches it while holding the rear axle's slip at its quasi-static
/// value, with the exact rear tyre force.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackingConfig {
    /// Natural frequency w of the outer loop on the lateral offset, rad/s. Default 2.0.
    pub path_frequency: f64,
    /// Damping ratio of the outer loop. Default 0.9.
    pub path_damping: f64,
    /// Share of the yaw-rate error the inner plan removes over its two steps, in (0, 1]. Default 0.3.
    pub yaw_rate_share: f64,
    /// Below this speed the path terms fade out (linearly in the gain, so quadratically in the stiffness),
    /// m/s. Default 3.
    pub fade_speed: f64,
    /// The law's front force command is limited to +- this, N. Default 20 000. Keep it above the actuator
    /// box (10 kN by default): then a candidate the limit acts on is infeasible anyway, and the limit only
    /// keeps a candidate whose tracking failed (typically a rear tyre sliding under braking near the
    /// friction limit, which leaves the rear axle no lateral capacity) finite instead of diverging.
    pub max_front_force: f64,
}

impl Default for TrackingConfig {
    fn default() -> Self {
        Self {
            path_frequency: 2.0,
            path_damping: 0.9,
            yaw_rate_share: 0.3,
            fade_speed: 3.0,
            max_front_force: 20_000.0,
        }
    }
}

impl TrackingConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        check::positive("path_frequency", self.path_frequency)?;
        check::positive("path_damping", self.path_damping)?;
        check::in_range("yaw_rate_share", self.yaw_rate_share, 1e-3, 1.0)?;
        check::positive("fade_speed", self.fade_speed)?;
        check::positive("max_front_force", self.max_front_force)?;
        Ok(())
    }
}

/// How the checker decides feasibility and ranks infeasible candidates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CheckerConfig {
    /// An input is in U(mu) when `H u <= h + input_tolerance`, N. Default 1e-6 (rounding, not slack).
    pub input_tolerance: f64,
    /// Weights of the violation measure used when no candidate is feasible.
    pub violation_weights: ViolationWeights,
}

impl Default for CheckerConfig {
    fn default() -> Self {
        Self {
            input_tolerance: 1e-6,
            violation_weights: ViolationWeights::default(),
        }
    }
}

impl CheckerConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        check::non_negative("input_tolerance", self.input_tolerance)?;
        self.violation_weights
            .validate()
            .map_err(|e| e.within("violation_weights"))
    }
}

/// Weights of the terms of the violation measure (see the crate documentation): each term is a
/// dimensionless excess summed over the horizon.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ViolationWeights {
    /// Weight of the input excess past U(mu), measured in units of the friction budget `mu m g`. Default 1.
    pub input: f64,
    /// Weight of the footprint's distance past the road edge, per m. Default 1.
    pub road: f64,
    /// Weight of the footprint's penetration into an obstacle, per m. Default 1.
    pub collision: f64,
    /// Weight of a negative longitudinal speed, per m/s. Default 1.
    pub speed: f64,
}

impl Default for ViolationWeights {
    fn default() -> Self {
        Self {
            input: 1.0,
            road: 1.0,
            collision: 1.0,
            speed: 1.0,
        }
    }
}

impl ViolationWeights {
    pub fn validate(&self) -> Result<(), ConfigError> {
        check::positive("input", self.input)?;
        check::positive("road", self.road)?;
        check::positive("collision", self.collision)?;
        check::positive("speed", self.speed)?;
        Ok(())
    }
}
