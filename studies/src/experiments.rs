//! The paper's two SAA-RTI experiments besides Table II: SAA-RTI against planning + tracking (SSS-MPC), and
//! the local minima of a converged SQP that sampling avoids.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use model::{Candidate, ControllerModel, InputPolytope, Road, Scene, Trajectory};
use optimizer::{Optimizer, PassingSide, PassingSides};

use crate::montecarlo::obstacle_draw;
use crate::render::{PathLayer, paths_picture};
use runtime::RunError;

use crate::StudyError;
use crate::stats::mean_ci;
use runtime::scenario::{ObstacleSpec, Preset, Scenario};
use runtime::{RunOptions, Strategy};

/// One draw of the SSS-MPC comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ComparisonRow {
    pub draw: usize,
    pub obstacle_ds: f64,
    pub obstacle_d: f64,
    pub j_cl_saa_rti: f64,
    pub accident_saa_rti: bool,
    pub j_cl_sss_mpc: f64,
    pub accident_sss_mpc: bool,
}

/// SAA-RTI vs SSS-MPC over random obstacles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    pub scenario: String,
    pub mu_act: f64,
    pub runs: usize,
    pub seed: u64,
    /// Mean J_cl over the draws where neither strategy had an accident (paired), with 95 % t intervals.
    pub j_cl_saa_rti: f64,
    pub j_cl_saa_rti_ci95: [f64; 2],
    pub j_cl_sss_mpc: f64,
    pub j_cl_sss_mpc_ci95: [f64; 2],
    /// `1 - j_cl_saa_rti / j_cl_sss_mpc` (the paper: 0.422).
    pub reduction: f64,
    /// Mean of the per-draw reductions `1 - J_saa / J_sss` over the same draws.
    pub mean_paired_reduction: f64,
    pub paired_runs: usize,
    pub accidents_saa_rti: usize,
    pub accidents_sss_mpc: usize,
}

/// The scenario with one obstacle at `ds`, `d` (radius from the Monte Carlo settings).
fn with_obstacle(base: &Scenario, ds: f64, d: f64) -> Scenario {
    let mut sc = base.clone();
    sc.obstacles = vec![ObstacleSpec {
        ds,
        d,
        radius: base.montecarlo.obstacle_radius,
    }];
    sc
}

/// Run both strategies on `runs` obstacle draws of the base scenario's initial condition and road.
pub fn compare_sss(
    base: &Scenario,
    runs: usize,
    seed: u64,
    jobs: usize,
) -> Result<(Comparison, Vec<ComparisonRow>), StudyError> {
    let preset_index = Preset::from_name(&base.name)
        .and_then(|p| Preset::ALL.iter().position(|q| *q == p))
        .unwrap_or(0);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs).build()?;
    let rows: Vec<Result<ComparisonRow, RunError>> = pool.install(|| {
        (0..runs)
            .into_par_iter()
            .map(|draw| {
                let o = obstacle_draw(base, seed, preset_index, draw);
                let sc = with_obstacle(base, o.ds, o.d);
                let saa = runtime::inproc::run_inproc(&sc, &RunOptions::inproc(Strategy::SaaRti))?.summary;
                let sss = runtime::inproc::run_inproc(&sc, &RunOptions::inproc(Strategy::SssMpc))?.summary;
                Ok(ComparisonRow {
                    draw,
                    obstacle_ds: o.ds,
                    obstacle_d: o.d,
                    j_cl_saa_rti: saa.j_cl,
                    accident_saa_rti: saa.accident,
                    j_cl_sss_mpc: sss.j_cl,
                    accident_sss_mpc: sss.accident,
                })
            })
            .collect()
    });
    let rows: Vec<ComparisonRow> = rows.into_iter().collect::<Result<_, _>>()?;
    let paired: Vec<&ComparisonRow> = rows
        .iter()
        .filter(|r| !r.accident_saa_rti && !r.accident_sss_mpc)
        .collect();
    let saa = mean_ci(&paired.iter().map(|r| r.j_cl_saa_rti).collect::<Vec<_>>());
    let sss = mean_ci(&paired.iter().map(|r| r.j_cl_sss_mpc).collect::<Vec<_>>());
    let per_draw: Vec<f64> = paired
        .iter()
        .map(|r| 1.0 - r.j_cl_saa_rti / r.j_cl_sss_mpc)
        .collect();
    let comparison = Comparison {
        scenario: base.name.clone(),
        mu_act: base.friction.at(0.0),
        runs,
        seed,
        j_cl_saa_rti: saa.value,
        j_cl_saa_rti_ci95: [saa.ci95_low, saa.ci95_high],
        j_cl_sss_mpc: sss.value,
        j_cl_sss_mpc_ci95: [sss.ci95_low, sss.ci95_high],
        reduction: 1.0 - saa.value / sss.value,
        mean_paired_reduction: mean_ci(&per_draw).value,
        paired_runs: paired.len(),
        accidents_saa_rti: rows.iter().filter(|r| r.accident_saa_rti).count(),
        accidents_sss_mpc: rows.iter().filter(|r| r.accident_sss_mpc).count(),
    };
    Ok((comparison, rows))
}

impl Comparison {
    pub fn render(&self) -> String {
        format!(
            "SAA-RTI vs SSS-MPC on {} (mu_act {:.2}), {} obstacle draws (seed {}):\n  mean J_cl over the {} draws without an accident for either: SAA-RTI {:.3} [{:.3}, {:.3}], SSS-MPC {:.3} [{:.3}, {:.3}]\n  reduction {:.1}% (paper: 42.2%); mean per-draw reduction {:.1}%\n  accidents: SAA-RTI {}, SSS-MPC {}\n",
            self.scenario,
            self.mu_act,
            self.runs,
            self.seed,
            self.paired_runs,
            self.j_cl_saa_rti,
            self.j_cl_saa_rti_ci95[0],
            self.j_cl_saa_rti_ci95[1],
            self.j_cl_sss_mpc,
            self.j_cl_sss_mpc_ci95[0],
            self.j_cl_sss_mpc_ci95[1],
            100.0 * self.reduction,
            100.0 * self.mean_paired_reduction,
            self.accidents_saa_rti,
            self.accidents_sss_mpc
        )
    }
}

/// The local-minima experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LocalMinima {
    pub scenario: String,
    pub mu_act: f64,
    pub obstacle_ds: f64,
    pub obstacle_d: f64,
    /// J of the converged SQP from the cheapest sampled guess passing left / right of the obstacle.
    pub sqp_left: f64,
    pub sqp_right: f64,
    /// J_cl of SAA-RTI in closed loop from the same state.
    pub saa_rti: f64,
    pub saa_rti_accident: bool,
    /// Side SAA-RTI passed on (`left`/`right`).
    pub saa_rti_side: String,
    pub sqp_left_status: String,
    pub sqp_right_status: String,
    pub sqp_left_iterations: usize,
    pub sqp_right_iterations: usize,
    /// J of the two initial guesses, and whether each was a feasible candidate.
    pub guess_left: f64,
    pub guess_right: f64,
    pub guess_left_feasible: bool,
    pub guess_right_feasible: bool,
    /// Slacks the converged SQPs needed `[sigma_s, sigma_d, sigma_vx]` (m, m, m/s).
    /// The largest of the converged SQP's slacks from the left guess (`sigma_s`, `sigma_d` in m, `sigma_vx`
    /// in m/s): zero when it ended feasible.
    pub sqp_left_slack: f64,
    pub sqp_right_slack: f64,
    /// The three slacks `[sigma_s, sigma_d, sigma_vx]` of each.
    pub sqp_left_slacks: [f64; 3],
    pub sqp_right_slacks: [f64; 3],
}

/// The situation of the experiment: the 15 m/s curve on the dry road with the obstacle 14 m ahead, 0.5 m left
/// of the centre line. Braking alone stops the front of the car after about 13.9 m, past the obstacle's near
/// edge at 13 m, so the car must pass it; passing left needs the centre of mass at d >= 2.42 m of the 2.58 m
/// the road allows, passing right at d <= -1.42 m, so the two sides differ. Two earlier choices are reported
/// in docs/RESULTS.md: 20 m ahead at d = 0.75 m left little decision (the car stops before the obstacle), and
/// 12 m ahead at d = 0.5 m SAA-RTI itself collided in the first version of the code.
pub fn local_minima_scenario() -> Scenario {
    let mut sc = Scenario::preset(Preset::Curve15);
    sc.friction = plant::FrictionMap::uniform(runtime::scenario::MU_DRY);
    sc.obstacles = vec![ObstacleSpec {
        ds: 14.0,
        d: 0.5,
        radius: 1.0,
    }];
    sc
}

/// The scan rule for a local-minima situation where both sides are feasible (docs/RESULTS.md, "Local
/// minima", written before the scan was run): on the paper's situation class (`local_minima_scenario`: the
/// R = 100 m curve at 15 m/s on the dry road), obstacle offsets in the order `SCAN_OFFSETS` (the paper's
/// 0.5 m first, then towards the centre line) and, for each, distances `SCAN_DISTANCES` from the nearest;
/// the chosen situation is the first for which the converged SQP from each side ends with every slack at
/// most `SCAN_ZERO_SLACK`.
pub const SCAN_OFFSETS: [f64; 5] = [0.5, 0.25, 0.0, -0.25, -0.5];
/// Obstacle distances of the scan, m: 14 to 30 by 1.
pub const SCAN_DISTANCES: std::ops::RangeInclusive<u32> = 14..=30;
/// "Zero slack" for the scan, m (and m/s): the SQP's tight tolerance, not a judgement of the result.
pub const SCAN_ZERO_SLACK: f64 = 1e-4;

/// One point of the scan.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScanPoint {
    pub obstacle_ds: f64,
    pub obstacle_d: f64,
    pub sqp_left: f64,
    pub sqp_right: f64,
    pub sqp_left_slack: f64,
    pub sqp_right_slack: f64,
}

/// Run the scan of [`SCAN_OFFSETS`] x [`SCAN_DISTANCES`] on `base` in the rule's order until a situation with
/// both sides feasible; returns the points looked at and the full experiment on the chosen one (None when
/// no point qualifies).
pub fn local_minima_scan(
    base: &Scenario,
) -> Result<(Vec<ScanPoint>, Option<LocalMinimaOutcome>), StudyError> {
    let mut points = Vec::new();
    for d in SCAN_OFFSETS {
        for ds in SCAN_DISTANCES {
            let mut sc = base.clone();
            sc.obstacles = vec![ObstacleSpec {
                ds: f64::from(ds),
                d,
                radius: 1.0,
            }];
            let outcome = match local_minima(&sc) {
                Ok(outcome) => outcome,
                // no guess on one side: not a two-sided situation
                Err(StudyError::NoGuess) => continue,
                Err(e) => return Err(e),
            };
            let r = &outcome.result;
            points.push(ScanPoint {
                obstacle_ds: f64::from(ds),
                obstacle_d: d,
                sqp_left: r.sqp_left,
                sqp_right: r.sqp_right,
                sqp_left_slack: r.sqp_left_slack,
                sqp_right_slack: r.sqp_right_slack,
            });
            if r.sqp_left_slack <= SCAN_ZERO_SLACK && r.sqp_right_slack <= SCAN_ZERO_SLACK {
                return Ok((points, Some(outcome)));
            }
        }
    }
    Ok((points, None))
}

/// Pictures and numbers of the experiment.
pub struct LocalMinimaOutcome {
    pub result: LocalMinima,
    pub picture: String,
}

fn side_of(traj: &Trajectory, horizon: usize, scene: &Scene, sc: &Scenario) -> Option<PassingSide> {
    PassingSides::of(traj, horizon, scene, &sc.vehicle)
        .as_slice()
        .first()
        .copied()
}

fn poses(traj: &Trajectory) -> Vec<(f64, f64, f64)> {
    (0..=traj.steps())
        .map(|k| (traj.states[k][0], traj.states[k][1], traj.states[k][2]))
        .collect()
}

pub fn local_minima(sc: &Scenario) -> Result<LocalMinimaOutcome, StudyError> {
    let mu = sc.friction.at(0.0);
    let trim = plant::steady_cornering(&sc.vehicle, sc.initial_speed, sc.initial_curvature(), mu)?;
    // The friction estimate has converged here: the SQP and the guesses use the true friction.
    let scene = Scene::new(Road::new(&sc.road), &sc.obstacles(), mu, 0.0);
    let polytope = InputPolytope::new(&sc.vehicle, &sc.limits, mu, sc.polytope.n_facets);
    let horizon = sc.discretization.horizon;

    // The guesses: the cheapest feasible sampled candidate on each side of the obstacle (a fallback only
    // where it is the side's only feasible one, as the checker ranks), or, where no candidate on that side
    // is feasible, the least-violating one (the SQP's slacks absorb the violation).
    let mut sampler = sc.build_sampler()?;
    sampler.prepare(&trim.state, &trim.command, &scene, None)?;
    let mut candidates = vec![Candidate::zeroed(); sampler.candidate_count()];
    sampler.generate(0, &mut candidates)?;
    let checker = sc.build_checker()?;
    // per side: (feasible, fallback, key, index) where the key is the cost for feasible and the violation
    // otherwise (an infeasible verdict is no fallback)
    let mut best: [Option<(bool, u32, f64, usize)>; 2] = [None, None];
    for (i, c) in candidates.iter().enumerate() {
        let choice = checker.assess(c, &scene, &polytope);
        let slot = match side_of(&c.trajectory, horizon, &scene, sc) {
            Some(PassingSide::Left) => 0,
            Some(PassingSide::Right) => 1,
            None => continue,
        };
        let entry = (
            choice.feasible(),
            choice.fallback,
            if choice.feasible() {
                choice.cost
            } else {
                choice.violation
            },
            i,
        );
        let better = match best[slot] {
            None => true,
            Some((feasible, fallback, key, _)) => {
                (entry.0 && !feasible)
                    || (entry.0 == feasible && (entry.1 < fallback || (entry.1 == fallback && entry.2 < key)))
            }
        };
        if better {
            best[slot] = Some(entry);
        }
    }
    let [Some(left), Some(right)] = best else {
        return Err(StudyError::NoGuess);
    };
    let guess_cost = |i: usize| {
        let t = &candidates[i].trajectory;
        let states: Vec<model::State> = (0..=t.steps()).map(|k| t.state(k)).collect();
        let inputs: Vec<model::Input> = (0..t.steps()).map(|k| t.input(k)).collect();
        sc.cost.trajectory(&states, &inputs, 0.0)
    };
    let (left, right) = (
        (left.0, guess_cost(left.3), left.3),
        (right.0, guess_cost(right.3), right.3),
    );

    let mut config = sc.optimizer;
    config.horizon = horizon;
    config.input_facets = sc.polytope.n_facets;
    let model = ControllerModel::new(sc.vehicle, sc.discretization.ts);
    let mut optimizer = Optimizer::new(config, sc.solver.clone(), model, sc.limits, sc.cost)?;
    let mut solve =
        |guess: &Trajectory| optimizer.solve_to_convergence(&trim.state, guess, &scene, &polytope, 1e-6, 100);
    let sqp_left = solve(&candidates[left.2].trajectory);
    let sqp_right = solve(&candidates[right.2].trajectory);

    let closed = runtime::inproc::run_inproc(sc, &RunOptions::inproc(Strategy::SaaRti))?;
    let path: Vec<(f64, f64, f64)> = closed.records.iter().map(|r| (r.s, r.d, r.dpsi)).collect();
    let obstacle = sc.obstacles()[0];
    let passed_left = closed
        .records
        .iter()
        .min_by(|a, b| (a.s - obstacle.s).abs().total_cmp(&(b.s - obstacle.s).abs()))
        .is_some_and(|r| r.d > obstacle.d);

    let result = LocalMinima {
        scenario: sc.name.clone(),
        mu_act: mu,
        obstacle_ds: obstacle.s,
        obstacle_d: obstacle.d,
        sqp_left: sqp_left.cost,
        sqp_right: sqp_right.cost,
        saa_rti: closed.summary.j_cl,
        saa_rti_accident: closed.summary.accident,
        saa_rti_side: if passed_left { "left" } else { "right" }.to_string(),
        sqp_left_status: format!("{:?}", sqp_left.status),
        sqp_right_status: format!("{:?}", sqp_right.status),
        sqp_left_iterations: sqp_left.iterations,
        sqp_right_iterations: sqp_right.iterations,
        guess_left: left.1,
        guess_right: right.1,
        guess_left_feasible: left.0,
        guess_right_feasible: right.0,
        sqp_left_slack: sqp_left.slack.iter().fold(0.0, |m, &v| m.max(v)),
        sqp_right_slack: sqp_right.slack.iter().fold(0.0, |m, &v| m.max(v)),
        sqp_left_slacks: sqp_left.slack,
        sqp_right_slacks: sqp_right.slack,
    };
    let left_label = format!(
        "converged SQP from a guess left of the obstacle, J = {:.2}",
        result.sqp_left
    );
    let right_label = format!(
        "converged SQP from a guess right of the obstacle, J = {:.2}",
        result.sqp_right
    );
    let closed_label = format!("SAA-RTI in closed loop, J_cl = {:.2}", result.saa_rti);
    let picture = paths_picture(
        "Local minima: converged SQP from either side vs SAA-RTI",
        &Road::new(&sc.road),
        &sc.vehicle,
        &sc.obstacles(),
        &[
            PathLayer {
                label: &left_label,
                colour: "#ff7f0e",
                poses: poses(&sqp_left.trajectory),
                footprint_every: 0,
            },
            PathLayer {
                label: &right_label,
                colour: "#1f77b4",
                poses: poses(&sqp_right.trajectory),
                footprint_every: 0,
            },
            PathLayer {
                label: &closed_label,
                colour: "#555555",
                poses: path,
                footprint_every: 3,
            },
        ],
    );
    Ok(LocalMinimaOutcome { result, picture })
}

impl LocalMinima {
    pub fn render(&self) -> String {
        format!(
            "Local minima on {} (mu_act {:.2}, obstacle {:.1} m ahead at d = {:.2} m):\n  converged SQP from the left guess:  J = {:.3} ({}, {} QPs, slack {:?}; guess J = {:.3}{})\n  converged SQP from the right guess: J = {:.3} ({}, {} QPs, slack {:?}; guess J = {:.3}{})\n  SAA-RTI in closed loop:             J_cl = {:.3}, passed {}{}\n  (paper: 7.94, 3.05, 3.156)\n",
            self.scenario,
            self.mu_act,
            self.obstacle_ds,
            self.obstacle_d,
            self.sqp_left,
            self.sqp_left_status,
            self.sqp_left_iterations,
            self.sqp_left_slacks,
            self.guess_left,
            if self.guess_left_feasible {
                ""
            } else {
                ", least-violating"
            },
            self.sqp_right,
            self.sqp_right_status,
            self.sqp_right_iterations,
            self.sqp_right_slacks,
            self.guess_right,
            if self.guess_right_feasible {
                ""
            } else {
                ", least-violating"
            },
            self.saa_rti,
            self.saa_rti_side,
            if self.saa_rti_accident { ", ACCIDENT" } else { "" }
        )
    }
}
