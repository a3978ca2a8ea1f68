//! Scenarios: every number of DESIGN.md in one serde structure, loadable from TOML with every field
//! validated, plus the three initial conditions of the paper as named presets.

use std::path::Path;

use serde::{Deserialize, Serialize};

use model::error::{ConfigError, check};
use model::{
    ActuatorLimits, CostWeights, Discretization, Obstacle, PolytopeConfig, RoadConfig, SegmentConfig,
    VehicleParams,
};
use plant::FrictionMap;
use publisher::EstimatorConfig;

/// Wet and dry road friction of the paper's evaluation.
pub const MU_WET: f64 = 0.55;
pub const MU_DRY: f64 = 0.95;

/// An obstacle placed relative to the vehicle's start.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    /// Distance ahead of the start along the road, m.
    pub ds: f64,
    /// Lateral offset of the centre, m (positive left).
    pub d: f64,
    /// Radius, m. Default 1.0.
    #[serde(default = "default_radius")]
    pub radius: f64,
}

fn default_radius() -> f64 {
    1.0
}

/// When a run ends (besides an accident).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Termination {
    /// Longest run, s. Default 10.
    pub max_time: f64,
    /// The vehicle counts as stopped below this speed, m/s. Default 0.5.
    pub stop_speed: f64,
}

impl Default for Termination {
    fn default() -> Self {
        Self {
            max_time: 10.0,
            stop_speed: 0.5,
        }
    }
}

/// How the Monte Carlo study draws its obstacles and which road conditions it compares.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MonteCarloConfig {
    /// Obstacle distance ahead, uniform in [lo, hi], m. Default [10, 30].
    pub obstacle_ds: [f64; 2],
    /// Obstacle lateral offset, uniform in [lo, hi], m. Default [-1.5, 1.5].
    pub obstacle_d: [f64; 2],
    /// Obstacle radius, m. Default 1.0.
    pub obstacle_radius: f64,
    /// True friction of the wet road. Default 0.55.
    pub mu_wet: f64,
    /// True friction of the dry road. Default 0.95.
    pub mu_dry: f64,
}

impl Default for MonteCarloConfig {
    fn default() -> Self {
        Self {
            obstacle_ds: [10.0, 30.0],
            obstacle_d: [-1.5, 1.5],
            obstacle_radius: 1.0,
            mu_wet: MU_WET,
            mu_dry: MU_DRY,
        }
    }
}

/// Largest obstacle radius accepted, m (the paper's is 1 m; anything wider than the road is a typo).
pub const MAX_OBSTACLE_RADIUS: f64 = 10.0;

/// Arc length after which the road has turned through a full circle (infinite if it never does): beyond it
/// the road's Cartesian line passes near its start again.
pub fn first_lap_length(road: &RoadConfig) -> f64 {
    let mut s = 0.0;
    let mut turned = 0.0;
    let full = 2.0 * core::f64::consts::PI;
    let count = road.segments.len();
    for (i, piece) in road.segments.iter().enumerate() {
        let k = piece.curvature.abs();
        // the last piece extends without end
        let length = if i + 1 == count {
            f64::INFINITY
        } else {
            piece.length
        };
        if k > 0.0 && turned + k * length >= full {
            return s + (full - turned) / k;
        }
        turned += k * length;
        s += length;
    }
    f64::INFINITY
}

/// Everything a run needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// Name used in records and pictures.
    pub name: String,
    /// Longitudinal speed of the steady cornering the run starts in, m/s.
    pub initial_speed: f64,
    pub road: RoadConfig,
    /// True friction mu_act(s) of the road.
    pub friction: FrictionMap,
    /// Obstacles, detected at t = 0.
    pub obstacles: Vec<ObstacleSpec>,
    pub vehicle: VehicleParams,
    pub limits: ActuatorLimits,
    pub discretization: Discretization,
    pub polytope: PolytopeConfig,
    pub cost: CostWeights,
    pub estimator: EstimatorConfig,
    pub sampler: sampler::SamplerConfig,
    pub checker: sampler::CheckerConfig,
    pub optimizer: optimizer::OptimizerConfig,
    pub solver: optimizer::SolverSettings,
    pub termination: Termination,
    pub montecarlo: MonteCarloConfig,
}

impl Default for Scenario {
    fn default() -> Self {
        Self::preset(Preset::Curve15)
    }
}

/// The three initial conditions of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Preset {
    /// Straight road at 20 m/s.
    #[serde(rename = "straight-20")]
    Straight20,
    /// Curve of radius 100 m at 15 m/s.
    #[serde(rename = "curve-15")]
    Curve15,
    /// Tight curve of radius 40 m at 10 m/s.
    #[serde(rename = "tight-10")]
    Tight10,
}

impl Preset {
    pub const ALL: [Preset; 3] = [Preset::Straight20, Preset::Curve15, Preset::Tight10];

    pub fn name(self) -> &'static str {
        match self {
            Preset::Straight20 => "straight-20",
            Preset::Curve15 => "curve-15",
            Preset::Tight10 => "tight-10",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// (speed m/s, curvature 1/m)
    fn initial_condition(self) -> (f64, f64) {
        match self {
            Preset::Straight20 => (20.0, 0.0),
            Preset::Curve15 => (15.0, 1.0 / 100.0),
            Preset::Tight10 => (10.0, 1.0 / 40.0),
        }
    }
}

impl Scenario {
    /// A preset on the wet road with the paper's obstacle 15 m ahead on the line.
    pub fn preset(preset: Preset) -> Self {
        let (speed, curvature) = preset.initial_condition();
        Self {
            name: preset.name().to_string(),
            initial_speed: speed,
            road: RoadConfig {
                segments: vec![SegmentConfig {
                    length: 1000.0,
                    curvature,
                }],
                ..RoadConfig::default()
            },
            friction: FrictionMap::uniform(MU_WET),
            obstacles: vec![ObstacleSpec {
                ds: 15.0,
                d: 0.0,
                radius: 1.0,
            }],
            vehicle: VehicleParams::default(),
            limits: ActuatorLimits::default(),
            discretization: Discretization::default(),
            polytope: PolytopeConfig::default(),
            cost: CostWeights::default(),
            estimator: EstimatorConfig::default(),
            sampler: sampler::SamplerConfig::default(),
            checker: sampler::CheckerConfig::default(),
            optimizer: optimizer::OptimizerConfig::default(),
            solver: optimizer::SolverSettings::default(),
            termination: Termination::default(),
            montecarlo: MonteCarloConfig::default(),
        }
    }

    /// A preset by name, or a TOML file.
    pub fn load(name_or_path: &str) -> Result<Self, ScenarioError> {
        if let Some(preset) = Preset::from_name(name_or_path) {
            return Ok(Self::preset(preset));
        }
        let path = Path::new(name_or_path);
        let read_error = |message: String| ScenarioError::Read {
            path: name_or_path.to_string(),
            message,
        };
        let looks_like_a_file = name_or_path.ends_with(".toml") || name_or_path.contains('/');
        let meta = match std::fs::metadata(path) {
            Ok(meta) => meta,
            Err(e) if looks_like_a_file => return Err(read_error(e.to_string())),
            Err(_) => return Err(ScenarioError::Unknown(name_or_path.to_string())),
        };
        // a named pipe, a device or a folder would block or make no sense: only regular files
        if !meta.is_file() {
            return Err(read_error("not a regular file".into()));
        }
        if meta.len() > MAX_SCENARIO_BYTES {
            return Err(read_error(format!(
                "{} bytes; a scenario file is at most {MAX_SCENARIO_BYTES} bytes",
                meta.len()
            )));
        }
        let text = std::fs::read_to_string(path).map_err(|e| read_error(e.to_string()))?;
        Self::from_toml(&text).map_err(|e| e.in_file(name_or_path))
    }

    /// Parse and validate a TOML scenario; fields left out take the defaults of the `curve-15` preset.
    pub fn from_toml(text: &str) -> Result<Self, ScenarioError> {
        let scenario: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            file: None,
            message: parse_message(&e),
        })?;
        scenario.validate()?;
        Ok(scenario)
    }

    /// The obstacles in the road frame (the run starts at s = 0).
    pub fn obstacles(&self) -> Vec<Obstacle> {
        self.obstacles
            .iter()
            .map(|o| Obstacle {
                s: o.ds,
                d: o.d,
                radius: o.radius,
            })
            .collect()
    }

    /// The state-space sampler of the scenario: its sampler settings, vehicle and discretisation, with the
    /// actuator box and the friction facets of U(mu_t) the limit-braking families brake at (the sampler
    /// stage and the studies that sample outside a run build the same one).
    pub fn build_sampler(&self) -> Result<sampler::Sampler, ConfigError> {
        sampler::Sampler::with_input_limits(
            &self.sampler,
            self.vehicle,
            self.discretization,
            self.limits,
            self.polytope.n_facets,
        )
    }

    /// The candidate checker of the scenario: its checker settings, vehicle and cost, preferring warm
    /// starts that keep the QP's obstacle margin (`optimizer.obstacle_corner_margin`, see
    /// [`sampler::Checker::with_preferred_clearance`]); the checker stage and the studies that check
    /// outside a run build the same one.
    pub fn build_checker(&self) -> Result<sampler::Checker, ConfigError> {
        sampler::Checker::new(&self.checker, self.vehicle, self.cost)?
            .with_preferred_clearance(self.optimizer.obstacle_corner_margin)
    }

    /// Ticks a run of the scenario can last (the time limit over the tick, and the final state).
    pub fn max_ticks(&self) -> usize {
        (self.termination.max_time / self.discretization.ts).ceil() as usize + 2
    }

    /// Curvature at the start, 1/m.
    pub fn initial_curvature(&self) -> f64 {
        self.road.segments.first().map_or(0.0, |s| s.curvature)
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        check::in_range("initial_speed", self.initial_speed, 0.5, 60.0)?;
        self.vehicle.validate().map_err(|e| e.within("vehicle"))?;
        self.limits.validate().map_err(|e| e.within("limits"))?;
        self.road.validate(&self.vehicle).map_err(|e| e.within("road"))?;
        self.friction.validate().map_err(|e| e.within("friction"))?;
        if self.obstacles.len() > model::MAX_OBSTACLES {
            return Err(ConfigError::new(
                "obstacles",
                format!(
                    "at most {} obstacles, got {}",
                    model::MAX_OBSTACLES,
                    self.obstacles.len()
                ),
            ));
        }
        let first_lap = first_lap_length(&self.road);
        for (i, o) in self.obstacles.iter().enumerate() {
            check::non_negative(&format!("obstacles[{i}].ds"), o.ds)?;
            check::finite(&format!("obstacles[{i}].d"), o.d)?;
            check::in_range(
                &format!("obstacles[{i}].radius"),
                o.radius,
                1e-3,
                MAX_OBSTACLE_RADIUS,
            )?;
            // the obstacle's centre on the road band (one beside the road is no obstacle to it)
            check::in_range(
                &format!("obstacles[{i}].d"),
                o.d,
                self.road.d_min,
                self.road.d_max,
            )?;
            if o.ds >= first_lap {
                return Err(ConfigError::new(
                    format!("obstacles[{i}].ds"),
                    format!(
                        "{} m is beyond the road's first lap ({first_lap:.1} m): the road comes back round and the \
                         obstacle would be next to the start (keep obstacles within the first lap)",
                        o.ds
                    ),
                ));
            }
        }
        self.discretization
            .validate()
            .map_err(|e| e.within("discretization"))?;
        self.polytope.validate().map_err(|e| e.within("polytope"))?;
        self.cost.validate().map_err(|e| e.within("cost"))?;
        self.estimator.validate().map_err(|e| e.within("estimator"))?;
        self.sampler.validate().map_err(|e| e.within("sampler"))?;
        self.checker.validate().map_err(|e| e.within("checker"))?;
        self.optimizer.validate().map_err(|e| e.within("optimizer"))?;
        self.solver.validate().map_err(|e| e.within("solver"))?;
        // a run holds its records in memory: a bound keeps a mistyped value from asking for gigabytes
        check::in_range("termination.max_time", self.termination.max_time, 1e-3, 600.0)?;
        check::non_negative("termination.stop_speed", self.termination.stop_speed)?;
        let mc = &self.montecarlo;
        for (name, range) in [("obstacle_ds", mc.obstacle_ds), ("obstacle_d", mc.obstacle_d)] {
            check::finite(&format!("montecarlo.{name}[0]"), range[0])?;
            check::finite(&format!("montecarlo.{name}[1]"), range[1])?;
            if range[0] > range[1] {
                return Err(ConfigError::new(
                    format!("montecarlo.{name}"),
                    "lower bound above upper bound",
                ));
            }
        }
        check::non_negative("montecarlo.obstacle_ds[0]", mc.obstacle_ds[0])?;
        check::positive("montecarlo.obstacle_radius", mc.obstacle_radius)?;
        check::friction("montecarlo.mu_wet", mc.mu_wet)?;
        check::friction("montecarlo.mu_dry", mc.mu_dry)?;
        Ok(())
    }
}

/// Largest scenario file read, bytes (a scenario is a few kB; this keeps a wrong path from filling memory).
pub const MAX_SCENARIO_BYTES: u64 = 1 << 20;

/// Longest excerpt of a TOML parse error kept, characters: the parser quotes the offending line, which may be
/// megabytes long.
const MAX_PARSE_MESSAGE: usize = 400;

/// A TOML parse error with its quoted lines cut to [`MAX_PARSE_MESSAGE`] characters each.
fn parse_message(e: &toml::de::Error) -> String {
    let text = e.to_string();
    text.lines()
        .map(|line| {
            if line.chars().count() > MAX_PARSE_MESSAGE {
                let cut: String = line.chars().take(MAX_PARSE_MESSAGE).collect();
                format!(
                    "{cut}... ({} more characters)",
                    line.chars().count() - MAX_PARSE_MESSAGE
                )
            } else {
                line.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// Why a scenario could not be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    #[error("unknown scenario `{0}`: use straight-20, curve-15, tight-10 or the path of a TOML file")]
    Unknown(String),
    #[error("cannot read scenario file {path}: {message}")]
    Read { path: String, message: String },
    #[error("{}{message}", file.as_ref().map(|f| format!("scenario file {f}: ")).unwrap_or_default())]
    Parse { file: Option<String>, message: String },
    #[error("{}{error}", file.as_ref().map(|f| format!("scenario file {f}: ")).unwrap_or_default())]
    Invalid {
        file: Option<String>,
        error: ConfigError,
    },
}

impl From<ConfigError> for ScenarioError {
    fn from(error: ConfigError) -> Self {
        ScenarioError::Invalid { file: None, error }
    }
}

impl ScenarioError {
    fn in_file(self, path: &str) -> Self {
        match self {
            ScenarioError::Parse { message, .. } => ScenarioError::Parse {
                file: Some(path.to_string()),
                message,
            },
            ScenarioError::Invalid { error, .. } => ScenarioError::Invalid {
                file: Some(path.to_string()),
                error,
            },
            other => other,
        }
    }
}
