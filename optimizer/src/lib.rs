//! One RTI-SQP step of SAA-RTI (Svensson et al., IROS 2019, eq. 4 and Algorithm 1), solved by a structured
//! interior point (a Riccati recursion over the stages, [`riccati`]) or by Clarabel, the reference.
//!
//! # QP solvers
//!
//! `OptimizerConfig::qp_solver` ([`QpSolverKind`], scenario key `optimizer.qp_solver = "riccati" |
//! "clarabel"`) picks the solver for the RTI step, the converged SQP and SSS-MPC alike; both sit behind one
//! crate-private trait (`solver::QpSolver`) that the optimizer writes the QP through, stage by stage, with
//! the same numbers for either. Default: `riccati`.
//!
//! The Riccati solver ([`riccati`], settings [`RiccatiSettings`]) is Mehrotra's predictor-corrector on the
//! QP in HPIPM's stage form: per stage the dynamics and general rows `lb <= C x + D u <= ub`, each hard or
//! softened by one of the three horizon-wide slacks (the polytope rows are hard rows in `u`, the `Fx` step
//! limit one two-sided hard row, the `s`, `d`, `vx` windows soft rows on one state each; rows in `(s, d,
//! dpsi)` fit unchanged). The slacks are eliminated by a 3x3 Schur complement carried through the
//! recursion (the value function is affine-quadratic in sigma), not appended as states: appending makes every
//! stage product 9x9 instead of 6x6 (about 3.4 times the flops of `A'PA`) for the same banded result. One
//! factorisation per iteration serves the predictor's and the corrector's back-substitution; primal and
//! dual step lengths are separate. Every buffer is sized when the optimizer is built; a solve allocates
//! nothing.
//!
//! Where the time goes, and the layout that follows from it (measured with callgrind and `perf record -e
//! cpu-clock` on `benches/src/bin/rti_profile.rs`, the `rti_step` scene; the VM has no hardware counters).
//! Before this layout a step cost 11.9 M instructions (16 iterations, 745 k each) and 794 µs: the rows
//! were arrays of structs with a dense 8-vector each, every pass recomputed `C x + D u` with eight
//! multiplies and bounds checks, and seven passes per iteration went over 870 rows. Now the rows are sorted
//! by kind when a solve starts: input rows (hard, on `u` only: `U(mu)` and the step limit) and two-sided
//! box rows (the soft windows) as *pairs of sides* in structure-of-arrays form, processed two sides per
//! SSE2 instruction, and general rows (dense, any mix of states and inputs, hard or soft). Three passes per
//! iteration remain, each fused with the stage-level work (update + residuals + barrier Hessian +
//! predictor right-hand side; predictor recovery with the sums that give the corrector's right-hand side
//! without another pass; corrector recovery). The dense stage products (`P [A B]`, `S = H + [A B]'P[A
//! B]` down to the diagonal, the gains) run on columns of two-lane pairs (`riccati/lanes.rs`: SSE2
//! intrinsics on x86-64, which every x86-64 CPU has, so nothing is dispatched at run time; plain pairs
//! elsewhere; additions and multiplications only, never fused, so both give the same bits): nalgebra's
//! generic fixed-size products had stayed mostly scalar (factorisation 161 k -> 90 k instructions per
//! iteration). Per iteration now: step update and residuals 31 %, factorisation 23 %, the two
//! back-substitutions 16 %, the two recoveries 17 % of the time. Figures: docs/PERFORMANCE.md.
//!
//! faer is not used, by measurement (`cargo run --release --manifest-path benches/faer_probe/Cargo.toml`,
//! kept out of the workspace's lock file). The place where it could do real work is partial condensing
//! (HPIPM's option): `M` stages condensed into one block of `6 + 2 M` variables, factorised densely. At
//! those sizes (8-16) faer's in-place Cholesky and solve cost 1.45 times nalgebra's fixed-size ones
//! (callgrind: 7.3 k against 5.0 k instructions on average over `n = 8..16`; wall clock, machine loaded:
//! 0.50-1.35 µs against 0.30-1.18 µs), and its 6 x n product matches nalgebra's (0.9 k against 1.05 k
//! instructions) only through kernels that pulp picks at run time (AVX2 or AVX-512 with FMA here), which
//! makes the bits depend on the CPU: pinning it to scalar code loses that. Condensing would also make each
//! stage's three soft state rows dense rows over the block's inputs, and the per-side bookkeeping is over
//! half of an iteration while the factorisation is 23 %. So the stage blocks stay fixed-size (nalgebra
//! types at the interface, two-lane kernels inside).
//!
//! Tolerances (defaults of [`RiccatiSettings`]): duality gap `sum lambda t <= max(1e-8, 1e-6 |f|)` with `f`
//! the QP's objective in deviations from the warm start (the stated objective tolerance: 1e-6 relative or
//! 1e-8 absolute, the loosest issue 11 allows; 1e-8 relative took 15.0 iterations on average on the test
//! QPs against 13.9, before separate step lengths took it to 12.4); stationarity, dynamics and inequality
//! residuals 1e-9 relative (stationarity relative to its largest term, as Clarabel's); reduced tolerances
//! 5e-5 gap, 1e-6 feasibility for `AlmostSolved`; the last iterate that met the reduced tolerances is kept
//! and returned if a later iteration fails numerically (the barrier weights reach 1e13-1e15 in the last
//! iterations and can spoil a step). Infeasibility: a dual ray `||E'pi + G'lambda|| <= 1e-9 (-(e'pi +
//! h'lambda))` while the primal is not feasible, or a hard row with `lower > upper`.
//!
//! Polish (`RiccatiSettings::polish`, always on for the converged SQP's QPs): after the interior point,
//! Newton steps on the equality-constrained QP of the active sides (`lambda > t`), regularised (`W =
//! 1e6`) and refined, sides joining or leaving the active set until it is consistent; kept only if the KKT
//! conditions hold to tolerance. It matters where the objective is nearly flat: the inputs are weighted
//! 2e-4 per kN^2, so an interior point stopped at a residual `eps` can sit `eps / 2e-4` from the optimum
//! along late inputs at low speed; the polish brings the KKT residuals to 1e-13..1e-15.
//!
//! Agreement (`tests/agreement.rs`, 257 QPs of closed-loop ticks, fixture file written by
//! `cargo run --release -p benches --bin qp_fixtures`; 2026-12-16): the production solver against Clarabel
//! at gap 1e-9 with refinement: the same outcomes, objective within 4.5e-7 relative, `u*_0` within 0.14 N,
//! 12 iterations (median, 20 at most). The solutions, which at those tolerances differ by up to 1.5e-3 m
//! (Clarabel at gap 1e-9 is itself up to 4.8e-4 m and 8 N from the optimum), with both converged further
//! (polished Riccati; Clarabel at 1e-13 with refinement): states within 5.6e-6, slacks 3e-12, inputs 1e-5
//! kN except on 38 QPs along directions the objective does not resolve (at most 8.3e-5 kN = 0.08 N, with
//! the objectives equal to 1e-11 relative; Clarabel's inputs there move by 1.2e-4 kN or more when only its
//! static regularisation changes).
//!
//! Converged SQP with Riccati (`tests/sqp.rs`, the dry R = 100 m curve braking in lane): without the
//! polish it ended at the 300-QP limit with its last step at 6e-13. A step that small taken with
//! Levenberg-Marquardt damping is confirmed by an undamped QP before the SQP reports convergence, and the
//! undamped QPs' solutions still moved: at the interior point's own tolerances its solutions are uncertain
//! by up to 1e-3 m along the flat directions (the agreement figures above), far above the SQP's 1e-6.
//! Polished, the same run converges in 75 QPs (Clarabel, whose SQP settings are gap 1e-10 with
//! refinement: 77), and in 4-5 QPs on the straight road.
//!
//! The problem ([`OptimizerConfig`]: horizon, bound widths, obstacle clearance, objective) is kept apart
//! from the solver ([`SolverSettings`]: Clarabel's tolerances and switches). An [`Optimizer`] is built once
//! per horizon; each tick [`Optimizer::step`] (or [`Optimizer::prepare`] before the state is known and
//! [`Optimizer::feedback`] after) linearises the controller model along the warm start `X^`, writes the QP's
//! numbers into the solver in place, solves, and returns `u*_0`, `X*`, slacks, costs, status and timings
//! ([`StepResult`]). [`Optimizer::solve_to_convergence`] iterates the same QP to a fixed point (converged
//! SQP). The public API is in SI units; the scaling below is internal.
//!
//! # The QP
//!
//! Variables are deviations from the linearisation point `(x_bar, u_bar)` (the warm start in an RTI step):
//! `dx_k = x_k - x_bar_k` (SI), `v_k = (u_k - u_bar_k) / 1000` (kN), and the slacks
//! `sigma = [sigma_s, sigma_d, sigma_vx]` (m, m, m/s). They are ordered stage by stage,
//!
//! ```text
//! z = [dx_0 (6), v_0 (2), dx_1, v_1, ..., dx_{N-1}, v_{N-1}, dx_N (6), sigma (3)]   n = 8 N + 9
//! ```
//!
//! and the rows of `A z + s = b` are
//!
//! | rows | count | cone | meaning |
//! |---|---|---|---|
//! | initial state | 6 | zero | `dx_0 = x_t - x_bar_0` |
//! | dynamics `k = 0..N-1` | 6 N | zero | `dx_{k+1} - A_k dx_k - 1000 B_k v_k = f(x_bar_k, u_bar_k) - x_bar_{k+1}` |
//! | input polytope `k = 0..N-1` | r N | nonnegative | `H v_k <= (h - H u_bar_k) / 1000` over the `r` essential rows, then the 2 rows of the `Fx` step limit `|v_k[Fx]| <= fx_step_limit mu m g / 1000` (when on, the default) |
//! | soft bounds `k = 0..N` | 6 (N + 1) | nonnegative | `±(x_k - x_bar_k) - sigma_f <= ...` for `s`, `d`, `vx` |
//! | slacks | 3 | nonnegative | `-sigma <= 0` |
//!
//! so `x_{k+1} = A_k (x_k - x^_k) + B_k (u_k - u^_k) + f(x^_k, u^_k)` holds exactly as in eq. 4, with the
//! defect term vanishing for a warm start that satisfies the model. `A_k`, `B_k` keep the 21 + 5 entries
//! the model can make nonzero (a test checks the model never leaves them), `H` both normal components per
//! row; structural zeros stay explicit, so the pattern depends only on `N` and `r`. The soft bounds are
//! those of DESIGN section 7 ([`bounds::stage_bounds`]): `s` and `vx` windows around the warm start, the `d`
//! window cut to the footprint's road band and, where the footprint could overlap an obstacle's `s`-range
//! within the step's `s` window, to the side the warm start passes on, each relaxed by one slack shared over
//! the horizon.
//!
//! The objective is `1/2 z'Pz + q'z` with a diagonal `P`: for [`Objective::MinimizeCost`],
//! `J = sum_{k<N} e_k'Q e_k + u_k'R u_k + e_N'Qf e_N` (`e = x - [s_ref, 0, ...]`, DESIGN section 4) expanded
//! around `x_bar`, plus the slack penalty `sum_f beta_f sigma_f^2 + l_f sigma_f` (`CostWeights::
//! slack_quadratic` and `slack_linear`: the quadratic term is the paper's `sigma' beta sigma`; the linear
//! term makes the penalty exact, so small violations are not traded for cost). `P` does not depend on the
//! linearisation point, so only `q` changes from tick to tick. [`Objective::TrackWarmStart`] (the SSS-MPC
//! baseline) replaces `J` by `sum (x - x^)'Qt (x - x^) + (u - u^)'Rt (u - u^)` with the same constraints.
//!
//! Scaling: forces in N (~1e4) against states of ~1-10 would spread the KKT matrix over eight more orders
//! of magnitude; with inputs in kN the entries of `A` lie within 1e-3..1e2 before Clarabel's equilibration.
//! Deviation variables also keep `s` (tens of metres) small.
//!
//! Essential rows ([`essential::EssentialRows`]): an interior-point iteration costs about 90 ns per KKT row
//! here (factorisation, two solves, residuals), and `U(mu)` has 20 rows by default of which only 11-13 bound the set for `mu <= 1` (the
//! steering and braking box rows lie outside the friction polygon; the polygon's facets above the 4 kN drive
//! limit lie outside the box). The QP keeps only the rows that contribute an edge, which leaves the set, and
//! so the QP, unchanged and cuts the KKT from 2024 to 1674 rows at N = 50 on a wet road. The pattern depends
//! on their number, so a change of `mu` that uncovers or covers a facet rebuilds the solver once.
//!
//! # Update or rebuild
//!
//! Clarabel's data can be overwritten in place (`update_P`, `update_A`, `update_q`, `update_b`, which need
//! presolve off and structural zeros kept) or the solver rebuilt from the data every tick ([`QpRefresh`]).
//! Measured with `cargo bench -p benches --bench rti_step` (2026-12-12 20:27 UTC, 1-min load 0.6-1.5 on the
//! 2-core machine; medians): writing the data and updating in place takes 11 µs
//! (`rti_step/phase/build`), a rebuild 675 µs (`rti_step/phase/build_rebuild`: Ruiz equilibration, AMD
//! ordering, symbolic factorisation), and the whole step 2.15 ms against 3.09 ms
//! (`rti_step/refresh/{update,rebuild}`), with the same solution. So [`QpRefresh::Update`] is the default:
//! the solver is built once in [`Optimizer::new`] from nominal data (straight road, 15 m/s, `mu = 0.8`) and
//! rebuilt only when the number of essential rows changes; the equilibration computed at that build is kept.
//! The test `an_updated_solver_gives_the_same_solution_as_a_freshly_built_one` checks that an updated
//! solver and a fresh one agree to 1e-6.
//!
//! # Performance
//!
//! (Clarabel's figures from before the Riccati solver; both solvers' current ones are in
//! docs/PERFORMANCE.md.) Same run, benchmark scene (N = 50, R = 100 m curve at 15 m/s, mu = 0.55, obstacle 15 m ahead, active
//! lateral slack; 13 interior-point iterations): one RTI step `rti_step/step` 2.05 ms median
//! (linearise 3.3 µs, build 11 µs, solve 2.24 ms), above the 1.2 ms budget; after the `Fx` step limit added
//! 2 rows per stage, 1.98 ms with 11 iterations (2026-12-12 21:15 UTC, docs/PERFORMANCE.md), and 2.06 ms
//! with 12 with the obstacle bound over the reachable window (23:15 UTC). Before that
//! the KKT system had 1674 rows
//! and 6295 nonzeros in L; a profile puts 31 % of the step in QDLDL's factorisation (~46 µs per iteration)
//! and 24 % in its triangular solves (~17 µs each, two per iteration), the rest in Clarabel's
//! residuals and cone updates, all proportional to the KKT size; this crate's own code is under 2 %. Half
//! the rows per stage are `U(mu)`: with an 8-facet polygon (7 essential rows instead of 13) the step takes
//! 1.66 ms (`rti_step/variant/8_facets`). Tolerances looser than the defaults save one or two iterations
//! at most, equilibration settings none.
//!
//! # Settings
//!
//! Each default of [`SolverSettings`] says why on its field (measured on the benchmark scene while tuning).
//! In short: iterative refinement off (it ran its 10 steps on every solve against Clarabel's 1e-13 target
//! and nearly tripled the time, 6.2 ms against 2.2 ms, without changing the objective beyond 1e-8), gap tolerances 1e-4 relative / 1e-5 absolute and
//! feasibility 1e-6 (2-3 iterations fewer than 1e-8; the objective moves by < 3e-6 relative), equilibration
//! on (without it the slack-heavy QPs take 17-19 iterations instead of 15), presolve off (nothing to remove,
//! and it forbids updates), QDLDL, static regularisation 1e-8, iteration limit 30, no time limit (lockstep
//! runs must not depend on the machine's load).
//!
//! # Outcomes
//!
//! [`QpStatus`] documents each outcome. `Solved` and `AlmostSolved` apply `u*_0`. Every other outcome
//! (`MaxIterations`, `MaxTime`, `Infeasible`, `NumericalError`, `InvalidInput`, `SetupFailed`) applies the
//! warm start's `u^_0` and returns the warm start as the plan, with `applied_fallback = true`: the warm start
//! satisfies the same model and, when the checker found it feasible, the same `U(mu)`, so it is the safe
//! thing to do (paper, section IV-B).
//!
//! # Converged SQP
//!
//! [`Optimizer::solve_to_convergence`] relinearises and recentres the bounds at each iterate, keeps the
//! obstacle sides of the initial guess, solves each QP to tight tolerances, and accepts steps with a filter
//! on (model defect, objective) and Levenberg-Marquardt damping. It converges to 1e-6 and beyond where the
//! optimum is smooth (braking in lane, the dry 100 m curve: 5-160 QPs). Where the optimum brakes at the
//! friction polygon's pure-braking vertex `Fx = -mu m g` while the vehicle moves sideways, the controller
//! model's rear capacity `sqrt(max(0, (mu Fzr)^2 - Fxr^2))` is zero there and not differentiable, and below
//! about 11 m/s its Euler-discretised rear-slip mode is unstable (multiplier -1.3 at 10 m/s, -27 at
//! `v_min`); the SQP then ends within about 1e-1..1e-4 of a fixed point with a much lower cost than its
//! initial guess and reports [`SqpStatus::Stalled`] or [`SqpStatus::MaxIterations`].

// Index loops over fixed-size state and input components read like the maths they implement.
#![allow(clippy::needless_range_loop)]

pub mod bounds;
mod clarabel_qp;
pub mod config;
pub mod essential;
pub mod fixtures;
mod optimizer;
pub mod outcome;
mod qp;
pub mod riccati;
mod solver;

pub use bounds::{PassingSide, PassingSides, StageBounds};
pub use config::{
    BoundWidth, Objective, OptimizerConfig, QpRefresh, QpSolverKind, RiccatiSettings, SolverSettings,
    TrackingWeights,
};
pub use optimizer::{Optimizer, SqpResult, StepResult, StepTimings, max_scaled_difference};
pub use outcome::{QpStatus, SqpStatus};
