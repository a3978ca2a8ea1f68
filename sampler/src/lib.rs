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
//!   exact (bit-identical), not approximate.
//! - **Previous plan**: the optimizer's last solution shifted by one step (its last input repeated), re-rolled
//!   from the measured state through the same model (with the same rule that brakes cannot reverse the car);
//!   origin `PreviousPlan`, grid fields NaN.
//!
//! ## Checker
//!
//! [`Checker::check`] reads a batch in place, in parallel with rayon, and folds the result into a running
//! [`Selection`]; the selection is identical for any batch split and for [`Checker::check_serial`]. A candidate
//! is feasible when every `u_k` is in `U(mu_t)` up to `input_tolerance` (1e-6 N), every footprint pose
//! `k = 0..N` has `road_margin >= 0` and `obstacle_clearance > 0` for every obstacle, and every `vx_k >= 0`.
//! Feasible candidates rank by `J` (ties by index); the cheapest is the warm start.
//!
//! - **Counts** ([`CheckCounts`]) are by **every** failing reason (friction polygon, actuator box, off-road,
//!   collision, negative `vx`, malformed), so a candidate can count under several; `total - feasible` is the
//!   number pruned.
//! - **Violation measure** (used only when nothing is feasible, to pick the least-violating candidate): the
//!   sum over the horizon of the input excess past `U1` and past `U2` in units of the friction budget
//!   `mu_t m g`, plus the footprint's distance past the road edge in m, plus its penetration into obstacles in m,
//!   plus negative `vx` in m/s, each with a configurable weight (default 1, [`ViolationWeights`]). Summing
//!   rather than taking the maximum prefers a brief small violation over a long one. It is computed in the
//!   same single pass as feasibility, at no extra cost.
//! - **Speed**: one pass per candidate and no early exit (every reason is counted and `J` is needed). The
//!   model's exact tests run only where they can decide something: the friction facets only outside the
//!   ellipse shrunk by `cos(pi/n)` (the inscribed polygon contains it); the road margin only when the
//!   corners, bounded by heading and the road's sagitta, can reach an edge, and then by the model's own
//!   corner formula with a series sine and cosine (the model's `road_margin` itself only within 1e-9 m of
//!   an edge); and for obstacles, within a
//!   per-tick s-window a road-frame formula (exact on a constant-curvature piece, equal to the model's
//!   Cartesian `obstacle_clearance` to 1e-12 m) decides, with the model's function called only when it is
//!   within 1 um of zero or the pose is on another piece. The verdict is always the model's.
//! - [`Selection`] and [`CheckCounts`] are `#[repr(C)]` plain data (u32/f64, no padding, no `Vec`), ready to be
//!   copied into a warm-start message.
//!
//! ## Performance
//!
//! `cargo bench -p benches --bench sample_check` (1009 candidates, N = 50, R = 100 m curve at 15 m/s, wet,
//! obstacle 15 m ahead), 2-core machine, quiet, 2026-12-12 21:15 UTC: a tick (prepare + generate + check)
//! takes 2.44 ms median on the rayon pool (generate 1.36 ms, check 1.31 ms) and 5.0 ms serially, against a
//! budget of 1 ms (docs/PERFORMANCE.md); with the tracking law's braking term at 23:15 UTC, on a VM that was
//! slower at waking processes then, 2.81 ms on the pool and 4.16 ms serially. Where it goes, serially: the
//! 50 400 `ControllerModel::step` calls took 1.15 ms on their own before the model evaluated its rear tyre on
//! `tan(alpha)` (no `atan`/`tan` round trip; about 17 ns instead of 31 ns per step since; the consistency
//! requirement forbids anything but that exact function), the tracking law and bookkeeping about as much
//! again, and the checker about 2 ms (51 000 poses). Candidates are rolled out four at a time so the
//! processor overlaps their dependency chains.

pub mod checker;
pub mod config;
pub mod error;
pub mod frenet;
pub mod sampler;
pub mod tracking;

pub use checker::{CheckCounts, Checker, Choice, Selection, SelectionStatus, reasons};
pub use config::{CheckerConfig, MAX_CANDIDATES, SamplerConfig, TrackingConfig, ViolationWeights};
pub use error::SamplerError;
pub use frenet::{FrenetState, LateralQuintic};
pub use sampler::Sampler;
pub use tracking::{LateralReference, TrackingLaw};

#[cfg(doc)]
use model::{Candidate, Scene};
