//! # sampler: state-space sampling and the parallel checker of SAA-RTI
//!
//! Plain library code (no IPC): the pipeline wraps it in processes. Paper section IV-A, DESIGN sections 5-6.
//!
//! ## Sampler
//!
//! [`Sampler::prepare`] takes the measured state `x`, the input applied last and the tick's [`Scene`];
//! [`Sampler::generate`] (or [`Sampler::generate_parallel`], bit-identical) then fills any caller-provided
//! slice of [`Candidate`]s, e.g. a loaned shared-memory batch, so one tick can be written in several batches.
//! Nothing is allocated after [`Sampler::new`].
//!
//! - **Frenet initial state** `[s, d, sdot, ddot, sddot, dddot]`: rates from the model's derivative at
//!   `(x, u_last)`, accelerations their exact time derivatives along the model's flow ([`FrenetState`]).
//! - **Grid** (defaults of DESIGN section 5, 21 x 4 x 12 = 1008 candidates): lateral targets `d_T` evenly over
//!   `[d_min + width/2 + edge_margin, d_max - width/2 - edge_margin]` (edge margin 0.1 m: with the default road
//!   +-2.48 m), so the footprint of a vehicle aligned with the road at `d_T` is inside the band; durations
//!   `T` = 1.5, 2.5, 3.5, 4.5 s; accelerations evenly from `-mu_t g` to `+1 m/s^2`. Candidate `index` is
//!   `(i_lat * n_T + i_T) * n_a + i_a`; the previous plan, when given, is the last index.
//! - **References**: the lateral quintic of the paper's 6x6 system from `(d0, ddot0, dddot0)` to
//!   `(d_T, 0, 0)` over `T`, holding `d_T` after `T` ([`LateralQuintic`], closed form); the piecewise-affine
//!   speed profile `max(v0 + a t, 0)` is applied to **`vx`** (not `sdot`), because `Fx` acts on `vx`
//!   directly and `vx >= 0` is what the checker tests; `sdot = (vx cos dpsi - vy sin dpsi)/(1 - d kappa)`
//!   follows within a fraction of a percent for the small heading errors of a manoeuvre.
//! - **Tracking law** ([`TrackingLaw`], module [`tracking`]; inputs are not clipped to `U(mu)`, infeasible
//!   candidates are the checker's to prune):
//!   - `Fx_k = m (vx_ref(t_{k+1}) - vx_k) / Ts`: deadbeat on the speed profile, so the first input of a
//!     candidate is exactly `m a`. Brakes cannot drive the car backwards: a braking force that would make
//!     `vx` negative (deadbeat to zero, or rounding) is reduced so that `vx` drops to 1e-9 of its value.
//!   - `Fyf_k`: an outer loop turns the lateral error into a desired yaw rate
//!     (`a_des = d''_ref - vx' sin(dpsi) + 2 zeta w (d'_ref - d') + w^2 (d_ref - d)`, with `d''_ref` one
//!     step ahead and `vx' sin(dpsi)` the part braking or driving at a heading gives without yaw,
//!     `psidot_des = kappa vx + a_des / vx`,
//!     `w` = 2 rad/s, `zeta` = 0.9, fading out below 3 m/s); an inner two-step plan, re-solved every step,
//!     picks the front force that brings the yaw rate 30 % of the way to it while putting the rear axle's
//!     lateral velocity `vy - lr psidot` at its quasi-static value, using the exact rear tyre force.
//!     Why not an LQR: forward Euler at `Ts = 0.1 s` makes the rear axle's slip mode unstable below about
//!     11 m/s (factor -27 at a standstill), and the front force barely reaches it (`m lf lr / Iz = 0.985`),
//!     so any fixed gain that holds it is huge and tuned to one tyre slope. A speed-scheduled LQR and a
//!     finite-horizon LQ tracking law with preview along the speed profile were both built and measured:
//!     with the rear tyre 10 % below its cornering stiffness (a quarter of its capacity in use) they go
//!     unstable below 7 m/s, and most candidates braking through that range chattered between the command
//!     limits. With this law 66-89 % of the 1008 candidates are feasible without an obstacle from 4 to
//!     20 m/s, straight and on R = 100 m and 40 m curves, wet and dry (12-60 % with the scheduled LQR,
//!     15-80 % with the preview LQ, both worst at low speed); feasible candidates do not chatter, and a
//!     car braking to a stop ends at rest. The law's command is limited to +-20 kN (twice the steering box), which only
//!     keeps failed candidates finite.
//! - **Dynamic consistency**: `x_0` is the measured state and `x_{k+1} = model.step(x_k, u_k, mu_t,
//!   road.curvature_at(s_k))` is the stored next state, the very value the model returns, so the check is
//!   exact (bit-identical), not approximate. The lanes of a group (four on the portable path, eight on the
//!   AVX2 and AVX-512 ones) are stepped together by `ControllerModel::step_soa`, which is `step` bit for bit;
//!   the heading's sine and cosine come from `model::math::sin_cos` (own code, plain IEEE multiplications and
//!   additions, the same bits on every CPU and in every lane, <= 0.78 ulp), which the model uses everywhere,
//!   so the optimizer's linearisation and every test that re-steps a candidate see the same function.
//! - **Previous plan**: the optimizer's last solution shifted by one step (its last input repeated), re-rolled
//!   from the measured state through the same model (with the same rule that brakes cannot reverse the car);
//!   origin `PreviousPlan`, grid fields NaN.
//!
//! ## Checker
//!
//! A candidate is feasible when every `u_k` is in `U(mu_t)` up to `input_tolerance` (1e-6 N), every footprint
//! pose `k = 0..N` has `road_margin >= 0` and `obstacle_clearance > 0` for every obstacle, and every
//! `vx_k >= 0`. Feasible candidates rank by `J` (ties by index); the cheapest is the warm start. A checker
//! with a preferred clearance ([`Checker::with_preferred_clearance`]; a scenario's prefers the QP's obstacle
//! margin) ranks those that come nearer an obstacle after all others, and fallbacks
//! (`model::CandidateOrigin::SampledFallback`, braking with the front tyre free) rank after every other
//! feasible candidate, before that. When none is feasible, the least-violating one (smallest violation
//! measure, ties by index) is.
//!
//! ### The fast path: two passes (what the runtime calls)
//!
//! 1. [`Checker::screen`] (rayon; [`Checker::screen_serial`] on the calling thread) on each batch as it
//!    arrives, in place, folding into the tick's running [`Selection`]. Each candidate is scanned step by
//!    step and **stops at its first violation**; within step `k` the tests run in this order: a non-finite
//!    state (malformed), `vx_k < 0`, a non-finite input (malformed), `u_k` past the actuator box, past the
//!    friction polygon, the footprint off the road, touching an obstacle (obstacles in scene order). A
//!    candidate that passes everything gets its `J` and smallest clearance by the reference's operations in
//!    the reference's order, so its [`Choice`] is the reference's bit for bit, and it is ranked. The step
//!    of each candidate's first violation goes into the tick's [`FirstFailures`], by position.
//! 2. [`Checker::finish`] ([`Checker::finish_serial`]) once at the end of the tick, with all the tick's
//!    batches (`impl IntoIterator<Item = &[Candidate]>`, the batches still held in place, in the order
//!    screened) and the [`FirstFailures`] pass 1 filled. Only if nothing was feasible, it computes the
//!    violation measure of every candidate (in parallel) and sets the
//!    least-violating one with its full reference [`Choice`] (`assess_full`); it returns the chosen
//!    candidate when it is in the batches. When something was feasible it computes nothing (it only looks
//!    the chosen candidate up), so a caller that copied the best candidate out as batches went by
//!    ([`Selection::chosen_in`] after each `screen`) may release every batch early and pass none.
//!    Before `finish`, a tick with no feasible candidate has no choice ([`SelectionStatus::Empty`]).
//!
//! The feasible set, the chosen candidate (index and bits), its cost, clearance and verdict are exactly those
//! of the reference, for any batch split, order, and serial or parallel checking (tests/fast_path.rs).
//!
//! - **Counts** ([`CheckCounts`]) of the fast path are **first-failure counts**: each pruned candidate counts
//!   once, under the reason of its first violation in the scan order above (so the six reason counts add up
//!   to `total - feasible`). `total` and `feasible` are the reference's. A candidate with a non-finite value
//!   after an earlier violation counts under that violation, not as malformed; it is infeasible either way.
//! - **Violation measure** (only when nothing is feasible): the sum over the horizon of the input excess
//!   past `U1` and past `U2` in units of the friction budget `mu_t m g`, plus the footprint's distance past
//!   the road edge in m, plus its penetration into obstacles in m, plus negative `vx` in m/s, each with a
//!   configurable weight (default 1, [`ViolationWeights`]); infinite when malformed. Summing rather than
//!   taking the maximum prefers a brief small violation over a long one. Pass 2 computes it bit for bit as
//!   the reference does ([`Checker::violation_of`]), and stops a candidate as soon as its partial measure
//!   ranks it after the best one found so far (exact: the terms are >= 0, the sums only grow, rounding is
//!   monotonic). It measures the steps from pass 1's first failure on first: before that step only input
//!   excess within the tolerance adds anything, and a sum over some of its terms in order never exceeds
//!   the whole, so most candidates are ranked out from those steps alone; the few that may win are then
//!   measured whole, with the state, road, obstacle and speed tests not evaluated before the first failure
//!   (pass 1 passed the very same tests there, so they would add nothing).
//! - **Cheap tests first**; an exact test runs only where the cheap one cannot decide, so the verdict is
//!   always the model's: the actuator box (four rows) before the friction polygon; the friction facets only
//!   outside the ellipse shrunk by `cos(pi/n)` (the inscribed polygon contains it), and there the `n/4`
//!   facets of the input's quadrant first (with `n` divisible by 4 the facet it is farthest past is one of
//!   them); the road margin only when the corners, bounded by heading and the road's sagitta, can reach an
//!   edge, and then by the model's own corner formula with a series sine and cosine (the model's
//!   `road_margin` itself within 1e-9 m of an edge); for obstacles, a per-tick s-window, then a lateral
//!   bound (on the obstacle's constant-curvature piece the offset from its arc is 1-Lipschitz, so the
//!   footprint, within `spread + sagitta` of `d`, is clear when `|d - d_obs|` exceeds that plus the radius
//!   and 1 um), then a road-frame formula (exact on a constant-curvature piece, equal to the model's
//!   Cartesian `obstacle_clearance` to 1e-12 m), with the model's function called only when that is within
//!   1 um of zero or the pose is on another piece.
//!
//! ### The reference
//!
//! [`Checker::check_full`] ([`Checker::check_full_serial`], [`Checker::assess_full`] for one candidate):
//! one full pass per candidate, every step, every reason, `J` and the violation measure of every candidate.
//! Its counts are by **every** failing reason (a candidate can count under several). It is what the fast
//! path is tested against, and what the runtime's equivalence test should compare with. `check`,
//! `check_serial` and `assess` are its former names, kept so the runtime builds unchanged until it moves to
//! `screen` + `finish`.
//!
//! [`Selection`] and [`CheckCounts`] are `#[repr(C)]` plain data (u32/f64, no padding, no `Vec`), ready to be
//! copied into a warm-start message.
//!
//! ## Performance
//!
//! Measured 2026-12-15 (19:50-20:40 UTC) on the 2-core machine while two other engineers compiled (load
//! average 2.5-5), so wall-clock figures are noisy and the parallel ones barely beat the serial ones (the
//! second core was mostly taken): variants are compared within one criterion run, or by instruction
//! counts, which do not depend on the load. The lead re-measures on a quiet machine.
//!
//! **Instruction counts per tick**, one thread, `valgrind --tool=callgrind
//! target/release/examples/profile_tick blocked|40 2` (`cargo build --release -p sampler --example
//! profile_tick`; the benchmark's scene, trimmed by the controller model; inclusive counts of the example's
//! `work_*` functions divided by the two ticks):
//!
//! | per tick (1009 candidates, N = 50) | before (6f8e2ed) | now |
//! |---|---|---|
//! | generate | 29.2 M | 20.8 M |
//! | full check (`check_full`), obstacle 15 m ahead, nothing feasible | 24.6 M | 16.9 M |
//! | fast path (`screen` x 5 batches + `finish`), same scene | - | 8.2 M |
//! | full check, obstacle 40 m ahead, 251 feasible | 24.2 M | 16.1 M |
//! | fast path, same scene | - | 9.9 M |
//!
//! Generate: the library `sin_cos` (about 90 instructions per call on this machine's glibc) replaced by
//! `model::math::sin_cos` in four lanes (51 per value, two lanes per SSE2 instruction): 29.2 -> 27.4 M;
//! the model's derivative and the tracking law laid out across the lanes (each quantity of all four lanes
//! in turn, branch-free): -> 21.3 M; the lanes' states kept component by component from step to step and
//! the no-reverse rule applied before the one model step: -> 20.8 M. The full check lost 7 M because the
//! compiler had hoisted the library `sin_cos` out of its branch in the checker's series and called it on
//! every pose; it is out of line now.
//!
//! Wall clock of the parts on one thread (`target/release/examples/profile_tick blocked 300`, medians,
//! 20:40-20:50 UTC): generate 1.58-1.65 ms, fast check 0.42-0.49 ms, full check 1.17-1.38 ms. The same
//! roll-out with one lane (no interleaving) takes 3.06 ms, with eight lanes the same as with four
//! (portable; in AVX2 eight are faster since, docs/PERFORMANCE.md "fourth session"); a build
//! for `-C target-cpu=x86-64-v3` (AVX2, FMA available) executes 30 % fewer instructions (generate 15.1 M)
//! in the same time and rolls out the same bits (equal candidate hashes, see the example); five fewer
//! divisions per step (an experiment, not kept: it would change the model's last bits) saved 4 %. So the
//! roll-out is bound neither by the instruction count nor by the dependency chains of one lane; what is
//! left is spread over the law, the model and the bookkeeping, and this machine gives no hardware counters
//! to say more.
//!
//! **criterion** (`cargo bench -p benches --bench sample_check`; medians; commit 518e42c, 20:25 UTC, load
//! average 3.4; the final code ran at 20:52 under load 3.3-3.8 with the serial figures within 10 % of these
//! and the parallel ones above the serial ones, the second core being taken):
//!
//! | | serial | rayon pool |
//! |---|---|---|
//! | `tick` (15 m, nothing feasible; before: 4.40 / 2.89 ms at 19:53, load 1.3) | 2.19 ms | 1.59 ms |
//! | `tick_*_full_check` (the same tick with the reference check) | 3.04 ms | 1.88 ms |
//! | `tick_*_feasible` (40 m, 251 of 1009 feasible) | 2.37 ms | 2.32 ms |
//! | `generate` (before: 2.98 / 1.46 ms) | 1.62 ms | 2.36 ms (second core busy) |
//! | `check` (fast path) / `check_full`, 15 m | 0.50 / 1.96 ms | 0.79 / 1.81 ms |
//! | `check` / `check_full`, 40 m | 0.57 / 1.44 ms | 0.71 / 1.08 ms |
//!
//! Against the budgets (0.5 ms where candidates are feasible, 1.0 ms where none is, on the pool): missed.
//! With both cores free the pool roughly halves the serial figures (2.20 ms against 3.95 ms before), which
//! would put both ticks near 1.0-1.2 ms: the roll-out is three quarters of it. Where a lane-step (one
//! candidate, one step) of the roll-out goes, about 410 instructions: the tracking law about 115,
//! `sin_cos` 51, the rest of the model step about 100 (eight divisions, three of them in the rear tyre),
//! and the remaining 150 or so the sampler's bookkeeping (curvature lookup, reference, stores into the
//! candidate, the no-reverse rule). The build targets baseline x86-64 (SSE2: two doubles per vector
//! instruction); there is no runtime dispatch to AVX by design.
//!
//! **`sin_cos`: own code against the `wide` crate** (a scratch program, 2^16 values of `|a| <= 0.8` in lanes
//! of four, instruction counts under callgrind; wall clock per value under load in brackets): own 56
//! instructions per value (8.8 ns), `wide::f64x4::sin_cos` 82 (10.5-11.3 ns), the C library one value at
//! a time 118 (10.9 ns). Kept: the own function, for being cheaper, for its accuracy (within 1 ulp of the
//! C library where `wide` is within 2, 0.78 ulp of the true value) and because `wide` is not the same
//! function on every CPU: its `mul_add` is a fused multiply-add where the target has one (aarch64, or x86
//! built with FMA) and a multiply and an add elsewhere, so the same source gives other bits there.
//!
//! **Closed loop**: `saarti montecarlo --runs-per-cell 10` (120 runs; the runtime still calls the full
//! check) before and after the model's own `sin_cos`: the table is identical; 108 of the 120 rows of
//! runs.csv differ in some value, most only in the last digits (the new function differs from glibc's in
//! the last bit for about 6 % of arguments, and the optimizer's linearisation and QP iterations carry that
//! on); five runs, all on the wet road where the plans run at the friction limit, moved by more than 1e-6
//! relative: curve-15 non-adaptive draws 2 and 3 (`j_cl` 271.73 -> 271.54 in draw 3), curve-15 saa-rti
//! draw 1 (smallest clearance 0.4163 -> 0.4127 m, stop 1.8 mm later), straight-20 saa-rti draw 8 (stop
//! 4.7 mm later, one infeasible tick fewer: 0 instead of 1), tight-10 non-adaptive draw 6 (`j_cl` 2.8238 ->
//! 2.8223). No accident, collision, off-road, stop or tick count changed. Laying the law and the model
//! out across lanes (everything after the `sin_cos` change) changed no bit of any run.

pub mod checker;
pub mod config;
pub mod error;
pub mod frenet;
pub mod sampler;
pub mod tracking;

pub use checker::{CheckCounts, Checker, Choice, FirstFailures, Selection, SelectionStatus, reasons};
pub use config::{
    CheckerConfig, FamilyConfig, MAX_CANDIDATES, PLAN_PERTURBATIONS, SamplerConfig, TrackingConfig,
    ViolationWeights,
};
pub use error::SamplerError;
pub use frenet::{FrenetState, LateralQuintic};
pub use sampler::{Family, Instructions, Sampler, Spec};
pub use tracking::{LateralReference, TrackingLaw};

#[cfg(doc)]
use model::{Candidate, Scene};
