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
//! - **Tracking law** (inputs are never clipped; infeasible candidates are the checker's to prune):
//!   - `Fx_k = m (vx_ref(t_{k+1}) - vx_k) / Ts`: deadbeat on the speed profile, so the first input of a
//!     candidate is exactly `m a`. Brakes cannot drive the car backwards: a braking force that would make
//!     `vx` negative (deadbeat to zero, or rounding) is reduced so that `vx` drops to 1e-9 of its value.
//!   - `Fyf_k = Fyf_ff - K(vx_k) e_k`: `e = [d, dpsi, psidot, vy] - reference`, with the reference from the
//!     quintic by small-angle kinematics (course `ddot_ref / vx`, yaw rate `kappa sdot + dddot_ref / vx`,
//!     linear-tyre steady-state sideslip `vy = r (lr - m lf vx^2 / (L C_ar))`) and the steady-state front
//!     force `Fyf_ff = m lr vx r / L`. `K(vx)` is a discrete LQR gain of the Euler-discretised lateral model
//!     (from `ControllerModel::linearize`), precomputed on a speed grid (0..40 m/s every 0.25 m/s) and
//!     interpolated. The discrete design matters: Euler at `Ts = 0.1 s` makes the rear tyre's lateral mode
//!     unstable below about 6 m/s, so braking candidates would otherwise chatter at the rear tyre's
//!     saturation. Below 3 m/s the position and heading terms (weights and references) fade out like
//!     `(vx / 3)^2`: at a standstill the law only damps yaw rate and sideslip. See [`TrackingConfig`].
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
//! - **Speed**: one pass per candidate and no early exit (every reason is counted and `J` is needed). Exact
//!   tests run only where they can fail: the friction facets only outside the ellipse shrunk by `cos(pi/n)`
//!   (the inscribed polygon contains it), `road_margin` only when `|d|` is within the footprint radius of
//!   an edge, `obstacle_clearance` only where `Road::obstacle_in_reach` says so (itself skipped outside a
//!   per-tick s-window).
//! - [`Selection`] and [`CheckCounts`] are `#[repr(C)]` plain data (u32/f64, no padding, no `Vec`), ready to be
//!   copied into a warm-start message.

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
