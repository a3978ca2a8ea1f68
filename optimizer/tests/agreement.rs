//! The Riccati interior point against Clarabel at tight tolerances on QPs of real closed-loop ticks
//! (`tests/data/qp_fixtures.bin`, written by `cargo run --release -p benches --bin qp_fixtures`): every
//! initial condition, wet and dry, adaptive, non-adaptive and SSS-MPC, ticks with and without active slack
//! and at low speed. The QPs are rebuilt from the stored step inputs by the optimizer's own builder.
//!
//! Two comparisons (issue 11):
//!
//! - the production Riccati solver (RTI settings) against Clarabel at gap 1e-9 with iterative refinement:
//!   the same outcome, the objective within the Riccati solver's stated tolerance (1e-6 relative or 1e-8
//!   absolute) and `u*_0` within 1 N;
//! - the solutions, which the objective alone does not pin down: the inputs are weighted 2e-4 per kN^2,
//!   so along the flattest directions (late inputs, low speed) an interior point stopped at a gap or a
//!   stationarity residual `eps` may sit `eps / 2e-4` away from the optimum. At those tolerances the two
//!   solvers' points differ by up to 1.5e-3 m and 25 N (2026-12-15), and Clarabel at gap 1e-9 is itself
//!   up to 4.8e-4 m and 8 N from the optimum. So here both converge further: Riccati with its active-set
//!   polish after converging to 1e-9 (KKT residuals
//!   down to 1e-13, `RiccatiSettings::polish`), Clarabel at gap and feasibility
//!   1e-13 with refinement. States (m, m/s, rad) and slacks must then agree to 1e-5, inputs to 1e-5 kN.
//!   Clarabel's inputs still move by 1.2e-4 kN or more when only its static regularisation changes
//!   (1e-8 to 1e-12, same tolerances) while the objective changes in the 14th digit: there, a 1e-4 kN
//!   move along the flattest direction changes J by about 1e-12 relative, below what its termination
//!   resolves (nor does the polish's own feasibility tolerance, 1e-9 of the bounds). So an input
//!   difference above 1e-5 kN is accepted (up to 2.5e-4 kN) only where the two objectives agree to 1e-11
//!   relative: both points are optimal to that precision, and the polished Riccati point satisfies the
//!   KKT conditions to 1e-13 or better. The test counts those QPs.

use model::{ActuatorLimits, InputPolytope, VehicleParams, idx};
use optimizer::fixtures::QpFixture;
use optimizer::{Optimizer, QpSolverKind, RiccatiSettings, SolverSettings};

fn fixtures() -> Vec<QpFixture> {
    let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/qp_fixtures.bin"))
        .expect("the fixture file is in the repository");
    QpFixture::decode(&bytes).expect("a valid fixture file")
}

/// The fixtures' optimizer with the centre-of-mass obstacle band: the tolerances below were calibrated on
/// it (2026-12-15). With the heading-aware obstacle rows (results version 7) the two solvers still give the
/// same outcomes and objectives, but a few QPs differ by 1.6-2.1e-5 in the states and 4e-5 kN in the inputs
/// at objectives below 1e-9, past these tolerances; `tests/rti.rs` compares the solvers with the rows on.
fn optimizer(solver: QpSolverKind, objective: optimizer::Objective, settings: SolverSettings) -> Optimizer {
    let config = optimizer::OptimizerConfig {
        qp_solver: solver,
        objective,
        heading_aware_obstacles: false,
        ..optimizer::OptimizerConfig::default()
    };
    let model = model::ControllerModel::new(VehicleParams::default(), 0.1);
    Optimizer::new(
        config,
        settings,
        model,
        ActuatorLimits::default(),
        model::CostWeights::default(),
    )
    .expect("the default configuration is valid")
}

/// Clarabel at the given gap and feasibility tolerances, with iterative refinement.
fn clarabel(gap: f64, feas: f64) -> SolverSettings {
    SolverSettings {
        tol_gap_abs: gap,
        tol_gap_rel: gap,
        tol_feas: feas,
        iterative_refinement: true,
        max_iter: 200,
        ..SolverSettings::default()
    }
}

/// The Riccati solver at the converged SQP's tolerances (gap and feasibility 1e-9), polished on the
/// active set.
fn polished_riccati() -> SolverSettings {
    SolverSettings {
        riccati: RiccatiSettings {
            tol_gap_abs: 1e-9,
            tol_gap_rel: 1e-9,
            tol_feas: 1e-9,
            polish: true,
            ..RiccatiSettings::default()
        },
        ..SolverSettings::default()
    }
}

/// The largest differences of two plans in the scaled variables: states, inputs (kN).
fn plan_difference(a: &optimizer::StepResult, b: &optimizer::StepResult) -> (f64, f64) {
    let (mut states, mut inputs) = (0.0_f64, 0.0_f64);
    for k in 0..=50 {
        for i in 0..6 {
            states = states.max((a.plan.states[k][i] - b.plan.states[k][i]).abs());
        }
        if k < 50 {
            for j in 0..2 {
                inputs = inputs.max((a.plan.inputs[k][j] - b.plan.inputs[k][j]).abs() / 1000.0);
            }
        }
    }
    (states, inputs)
}

#[test]
fn the_riccati_solver_agrees_with_clarabel_on_closed_loop_qps() {
    let fixtures = fixtures();
    assert!(fixtures.len() >= 200, "{} QPs", fixtures.len());
    let vehicle = VehicleParams::default();
    let limits = ActuatorLimits::default();
    let (mut with_slack, mut low_speed, mut tracking) = (0, 0, 0);
    let mut cells = std::collections::BTreeSet::new();
    let (mut worst_objective, mut worst_u0) = (0.0_f64, 0.0_f64);
    let (mut worst_state, mut worst_input, mut worst_slack) = (0.0_f64, 0.0_f64, 0.0_f64);
    let mut flat = 0;
    let mut iterations = Vec::new();
    let mut unsolved = 0;
    for (n, f) in fixtures.iter().enumerate() {
        let scene = f.scene();
        let polytope = InputPolytope::new(&vehicle, &limits, scene.mu, 16);
        let x0 = model::State::from(f.x0);
        let c = optimizer(QpSolverKind::Clarabel, f.objective, clarabel(1e-9, 1e-10))
            .step(&x0, &f.warm, &scene, &polytope);
        let r = optimizer(QpSolverKind::Riccati, f.objective, SolverSettings::default())
            .step(&x0, &f.warm, &scene, &polytope);
        let what = format!(
            "QP {n} (initial condition {}, mu {}, strategy {}, tick {})",
            f.initial_condition, f.mu_act, f.strategy, f.tick
        );
        assert_eq!(r.qp_solver, QpSolverKind::Riccati);
        // Both solved, or both refused the same way (e.g. both found the optimum above the warm start's
        // objective, which the optimizer reports as a numerical error).
        if !c.status.is_solved() || !r.status.is_solved() {
            assert_eq!(
                c.status, r.status,
                "{what}: Clarabel {:?}, Riccati {:?}",
                c.status, r.status
            );
            unsolved += 1;
            continue;
        }
        iterations.push(r.iterations);
        // The objective within the Riccati solver's stated tolerance: 1e-6 relative or 1e-8 absolute. The
        // QP's objective is in deviations from the warm start (its gap tolerance is relative to that), so
        // "relative" is to the larger of the optimum's and the warm start's objective.
        let d_obj = (r.objective - c.objective).abs();
        let scale = c.objective.abs().max(c.warm_start_objective.abs());
        assert!(
            d_obj <= 1e-6 * scale || d_obj <= 1e-8,
            "{what}: objective {} vs {}",
            r.objective,
            c.objective
        );
        worst_objective = worst_objective.max(d_obj / scale.max(1e-2));
        worst_u0 = worst_u0.max((r.input - c.input).amax());

        // The solutions, both converged further.
        let ct = optimizer(QpSolverKind::Clarabel, f.objective, clarabel(1e-13, 1e-13))
            .step(&x0, &f.warm, &scene, &polytope);
        let rp = optimizer(QpSolverKind::Riccati, f.objective, polished_riccati())
            .step(&x0, &f.warm, &scene, &polytope);
        assert!(
            ct.status.is_solved() && rp.status.is_solved(),
            "{what}: {:?} {:?}",
            ct.status,
            rp.status
        );
        let (states, inputs) = plan_difference(&rp, &ct);
        assert!(states <= 1e-5, "{what}: states differ by {states}");
        let slacks = (0..3)
            .map(|i| (rp.slack[i] - ct.slack[i]).abs())
            .fold(0.0, f64::max);
        assert!(slacks <= 1e-5, "{what}: slacks differ by {slacks}");
        if inputs > 1e-5 {
            // Along a direction the objective does not resolve (see the module documentation).
            let scale = ct.objective.abs().max(1.0);
            assert!(
                inputs <= 2.5e-4 && (rp.objective - ct.objective).abs() <= 1e-11 * scale,
                "{what}: inputs differ by {inputs} kN, objectives {} (Riccati) and {} (Clarabel)",
                rp.objective,
                ct.objective
            );
            flat += 1;
        }
        worst_state = worst_state.max(states);
        worst_input = worst_input.max(inputs);
        worst_slack = worst_slack.max(slacks);

        with_slack += usize::from(c.slack.iter().any(|&s| s > 1e-6));
        low_speed += usize::from(f.x0[idx::VX] < 5.0);
        tracking += usize::from(f.objective == optimizer::Objective::TrackWarmStart);
        cells.insert((f.initial_condition, (f.mu_act * 100.0) as u32, f.strategy));
    }
    iterations.sort_unstable();
    eprintln!(
        "{} QPs: objective {worst_objective:.1e} (relative), u0 {worst_u0:.2e} N; iterations median {} max {}; \
         converged further: states {worst_state:.1e}, inputs {worst_input:.1e} kN ({flat} QPs above 1e-5 kN \
         along unresolved directions), slacks {worst_slack:.1e}; {with_slack} with slack, {low_speed} below \
         5 m/s, {tracking} SSS-MPC",
        fixtures.len(),
        iterations[iterations.len() / 2],
        iterations[iterations.len() - 1],
    );
    eprintln!("{unsolved} QPs that neither solver solved");
    assert!(unsolved <= fixtures.len() / 50, "{unsolved} unsolved");
    assert!(worst_u0 <= 1.0, "u0 differs by {worst_u0} N");
    // The data cover what they should.
    assert_eq!(
        cells.len(),
        3 * 2 * 3,
        "every initial condition, road and strategy"
    );
    assert!(
        with_slack >= 20 && fixtures.len() - with_slack >= 20,
        "{with_slack} with slack"
    );
    assert!(low_speed >= 10, "{low_speed} at low speed");
}
