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
    /// Number of lateral targets d_T across the drivable band. Default 21.
    pub lateral_targets: usize,
    /// Gap kept between the footprint's side and the road edge at the outermost lateral targets, m. Default 0.1.
    pub edge_margin: f64,
    /// Lateral manoeuvre durations T, s; `d` holds `d_T` after T. Default [1.5, 2.5, 3.5, 4.5].
    pub durations: Vec<f64>,
    /// Number of accelerations of the speed profile. Default 12.
    pub accelerations: usize,
    /// Largest acceleration of the speed profile, m/s^2. Default 1.0.
    pub max_acceleration: f64,
    /// The strongest braking is this share of the friction limit `mu_t g`. Default 1.0 (the paper's `-mu_t g`).
    pub deceleration_friction_share: f64,
    /// The lateral tracking law.
    pub tracking: TrackingConfig,
}

impl Default for SamplerConfig {
    fn default() -> Self {
        Self {
            lateral_targets: 21,
            edge_margin: 0.1,
            durations: vec![1.5, 2.5, 3.5, 4.5],
            accelerations: 12,
            max_acceleration: 1.0,
            deceleration_friction_share: 1.0,
            tracking: TrackingConfig::default(),
        }
    }
}

impl SamplerConfig {
    /// Number of sampled candidates (without the previous plan).
    pub fn grid_size(&self) -> usize {
        self.lateral_targets
            .saturating_mul(self.durations.len())
            .saturating_mul(self.accelerations)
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
        // One slot stays free for the previous plan.
        let grid = self.grid_size();
        if grid > MAX_CANDIDATES - 1 {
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
                    "the grid has {} x {} x {} = {grid} points, more than the {} a tick can hold \
                     (MAX_CANDIDATES = {MAX_CANDIDATES} less one for the previous plan)",
                    self.lateral_targets,
                    self.durations.len(),
                    self.accelerations,
                    MAX_CANDIDATES - 1
                ),
            ));
        }
        self.tracking.validate().map_err(|e| e.within("tracking"))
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
