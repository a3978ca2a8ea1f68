//! Configuration: defaults, refusals that name the field, and the file format.

use model::{ActuatorLimits, ControllerModel, CostWeights, MAX_HORIZON, VehicleParams};
use optimizer::{BoundWidth, Objective, Optimizer, OptimizerConfig, QpRefresh, SolverSettings};

fn build(
    config: OptimizerConfig,
    settings: SolverSettings,
    weights: CostWeights,
) -> Result<Optimizer, String> {
    let model = ControllerModel::new(VehicleParams::default(), 0.1);
    Optimizer::new(config, settings, model, ActuatorLimits::default(), weights).map_err(|e| e.field)
}

fn refused(config: OptimizerConfig) -> String {
    build(config, SolverSettings::default(), CostWeights::default())
        .err()
        .expect("must be refused")
}

fn refused_settings(settings: SolverSettings) -> String {
    build(OptimizerConfig::default(), settings, CostWeights::default())
        .err()
        .expect("must be refused")
}

#[test]
fn the_defaults_build() {
    assert!(
        build(
            OptimizerConfig::default(),
            SolverSettings::default(),
            CostWeights::default()
        )
        .is_ok()
    );
    let short = OptimizerConfig {
        horizon: 1,
        ..OptimizerConfig::default()
    };
    assert!(build(short, SolverSettings::default(), CostWeights::default()).is_ok());
    let longest = OptimizerConfig {
        horizon: MAX_HORIZON,
        ..OptimizerConfig::default()
    };
    assert!(build(longest, SolverSettings::default(), CostWeights::default()).is_ok());
}

#[test]
fn a_bad_horizon_is_refused_by_name() {
    for horizon in [0, MAX_HORIZON + 1] {
        let config = OptimizerConfig {
            horizon,
            ..OptimizerConfig::default()
        };
        assert_eq!(refused(config), "optimizer.horizon");
    }
}

#[test]
fn negative_or_non_finite_widths_are_refused_by_name() {
    let mut config = OptimizerConfig::default();
    config.s_bound.at_start = -1.0;
    assert_eq!(refused(config), "optimizer.s_bound.at_start");
    let mut config = OptimizerConfig::default();
    config.d_bound.per_step = f64::NAN;
    assert_eq!(refused(config), "optimizer.d_bound.per_step");
    let config = OptimizerConfig {
        vx_bound: BoundWidth {
            at_start: f64::INFINITY,
            per_step: 0.1,
        },
        ..OptimizerConfig::default()
    };
    assert_eq!(refused(config), "optimizer.vx_bound.at_start");
    let config = OptimizerConfig {
        obstacle_clearance_margin: -0.1,
        ..OptimizerConfig::default()
    };
    assert_eq!(refused(config), "optimizer.obstacle_clearance_margin");
    let config = OptimizerConfig {
        obstacle_window_margin: f64::NAN,
        ..OptimizerConfig::default()
    };
    assert_eq!(refused(config), "optimizer.obstacle_window_margin");
    let mut config = OptimizerConfig::default();
    config.tracking.r[0] = 0.0;
    assert_eq!(refused(config), "optimizer.tracking.r[0]");
    let config = OptimizerConfig {
        input_facets: 3,
        ..OptimizerConfig::default()
    };
    assert_eq!(refused(config), "optimizer.input_facets");
}

#[test]
fn bad_solver_settings_and_weights_are_refused_by_name() {
    let settings = SolverSettings {
        max_iter: 0,
        ..SolverSettings::default()
    };
    assert_eq!(refused_settings(settings), "solver.max_iter");
    let settings = SolverSettings {
        tol_feas: -1e-6,
        ..SolverSettings::default()
    };
    assert_eq!(refused_settings(settings), "solver.tol_feas");
    let settings = SolverSettings {
        time_limit: 0.0,
        ..SolverSettings::default()
    };
    assert_eq!(refused_settings(settings), "solver.time_limit");
    let settings = SolverSettings {
        direct_solve_method: "bogus".to_string(),
        ..SolverSettings::default()
    };
    assert_eq!(refused_settings(settings), "solver.direct_solve_method");
    let settings = SolverSettings {
        presolve: true,
        ..SolverSettings::default()
    };
    assert_eq!(refused_settings(settings), "solver.presolve");
    // presolve is allowed when the solver is rebuilt every tick
    let settings = SolverSettings {
        presolve: true,
        refresh: QpRefresh::Rebuild,
        ..SolverSettings::default()
    };
    assert!(build(OptimizerConfig::default(), settings, CostWeights::default()).is_ok());
    let mut weights = CostWeights::default();
    weights.q[0] = -1.0;
    assert_eq!(
        build(OptimizerConfig::default(), SolverSettings::default(), weights)
            .err()
            .as_deref(),
        Some("weights.q[0]")
    );
}

#[test]
fn configuration_files_fill_defaults_and_refuse_unknown_fields() {
    let config: OptimizerConfig =
        toml::from_str("horizon = 40\nobjective = \"track-warm-start\"\n[s_bound]\nat_start = 3.0\n")
            .expect("a partial file is valid");
    assert_eq!(config.horizon, 40);
    assert_eq!(config.objective, Objective::TrackWarmStart);
    assert_eq!(config.s_bound.at_start, 3.0);
    assert_eq!(config.s_bound.per_step, 0.2, "missing fields take their defaults");
    assert_eq!(config.d_bound, OptimizerConfig::default().d_bound);
    assert!(toml::from_str::<OptimizerConfig>("horizon = 40\nhorizont = 3\n").is_err());
    assert!(toml::from_str::<OptimizerConfig>("[d_bound]\nwidth = 3.0\n").is_err());

    let settings: SolverSettings = toml::from_str("max_iter = 20\nrefresh = \"rebuild\"\n").expect("valid");
    assert_eq!(settings.max_iter, 20);
    assert_eq!(settings.refresh, QpRefresh::Rebuild);
    assert_eq!(settings.tol_gap_rel, SolverSettings::default().tol_gap_rel);
    assert!(toml::from_str::<SolverSettings>("max_iterations = 20\n").is_err());
}
