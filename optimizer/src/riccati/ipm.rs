//! Mehrotra's predictor-corrector interior point on an [`OcpQp`], with every Newton system solved by a
//! Riccati recursion over the stages (the three horizon-wide slacks eliminated by a 3x3 Schur complement
//! inside the recursion). See the module documentation of [`crate::riccati`] for the derivation.
//!
//! Notation. Every finite bound of a row is one *side* `j`, written one-sided as `g_j(z) <= h_j` (an upper
//! bound `c'z - s sigma_f <= ub`, a lower bound `-c'z - s sigma_f <= -lb`, `s` 1 for a softened row and
//! 0 for a hard one), with slack `t_j > 0` and multiplier `lambda_j > 0`; the slacks' own sides are
//! `-sigma_f <= 0`. Residuals of the current iterate:
//!
//! ```text
//! r_x,k = q_k x_k + gx_k + A_k' pi_k - pi_{k-1} + G_x,k' lambda_k                  k = 1..N
//! r_u,k = r_k u_k + gu_k + B_k' pi_k + G_u,k' lambda_k                               k = 0..N-1
//! r_s   = beta sigma + l + G_sigma' lambda
//! r_e,k = A_k x_k + B_k u_k + c_k - x_{k+1}
//! r_t   = g(z) + t - h
//! ```
//!
//! # Layout and passes
//!
//! When a solve starts, the rows are sorted per stage by kind: *input* sides (hard rows with input
//! coefficients only: the rows of `U(mu)` and the `Fx` step limit; value `d0 u[0] + d1 u[1]`) and *box
//! pairs* (the two sides of a row on one variable with both bounds finite: the soft `s`, `d`, `vx`
//! windows; value `+-c z[var] - sigma[f]`) are kept as pairs of sides in structure-of-arrays form
//! (`InputSides`), so every pass treats two sides per SSE2 instruction (`lanes`); a stage with an odd
//! number of input sides is padded with the redundant side `0 <= 1`. *General* sides (anything else:
//! dense 8-vectors, hard or soft, such as a heading-aware obstacle row in `(s, d, dpsi)`, or a one-sided
//! row on one variable) are one `Side` each. A box side costs one multiply where a dense row costs
//! eight, an input side two.
//!
//! One iteration makes three passes over the sides, each fused with the stage-level work:
//!
//! 1. *assemble*: take the previous step (`t += alpha_p dt`, `lambda += alpha_d dlambda`, ...), the
//!    residual `r_t`, complementarity, the barrier weight `w = lambda / t` (one division per side for
//!    `1 / t` and `1 / lambda`), the predictor's right-hand side `rho = w r_t - lambda`, and per stage the
//!    sums `G'lambda`, `G'W G` (the barrier Hessian), `G'rho` and `G' T^-1`, then the stage's
//!    stationarity and dynamics residuals and the objective;
//! 2. after the factorisation and the predictor's back-substitution, *predictor recovery*: `dt`, `dlambda`,
//!    the primal and dual steps to the boundary, the complementarity after them, and `G' (dt dlambda /
//!    t)`, which with `G' T^-1` gives the corrector's right-hand side stage by stage inside its
//!    back-substitution, without another pass;
//! 3. after the corrector's back-substitution, *corrector recovery*: `dt`, `dlambda` and the primal and
//!    dual step lengths (separate: `z`, `t` move by `alpha_p`, `lambda`, `pi` by `alpha_d`).
//!
//! The matrix part of the recursion is factored once per iteration and used by both back-substitutions.

use std::time::Instant;

use nalgebra::{Matrix3, Vector2, Vector3, Vector6};

use super::lanes::{self, Col, F2, broadcast};
use super::ocp::{NS, NU, NX, NXU, OcpQp, QpDataError, Row};

/// Slack index of a hard side: a fourth slot that holds zero (values) or is discarded (sums), so the
/// loops index instead of branching.
const HARD: u8 = NS as u8;

/// The interior point's tolerances and limits: a scenario's `[solver.riccati]` as it is (validated there).
pub type IpmSettings = crate::config::RiccatiSettings;

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IpmStatus {
    /// Residuals and gap within the full tolerances.
    Solved,
    /// Within the reduced tolerances when the iteration stopped (limit or numerical trouble).
    AlmostSolved,
    MaxIterations,
    /// A certificate of primal infeasibility (hard rows that contradict each other or the dynamics), or a
    /// hard row with `lower > upper`.
    Infeasible,
    /// A Riccati pivot or the slack Schur complement was not positive definite, a number became non-finite,
    /// or the step length collapsed.
    NumericalError,
    /// The data were refused before iterating.
    InvalidInput(QpDataError),
}

/// Wall-clock split of one solve, µs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct IpmTimings {
    /// The Riccati factorisation (matrix recursion and the slacks' Schur complement).
    pub factor_us: f64,
    /// The two back-substitutions per iteration (predictor, corrector) and the recovery of `dt`,
    /// `dlambda` and the step lengths after each.
    pub solve_us: f64,
    /// Sorting the rows and the cold start, then per iteration the step update fused with the residuals,
    /// the barrier Hessians, the predictor's right-hand side and the termination tests.
    pub residuals_us: f64,
}

/// What a solve reports besides the iterate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IpmInfo {
    pub status: IpmStatus,
    pub iterations: u32,
    /// Primal objective (without constants) at the final iterate.
    pub objective: f64,
    /// `sum lambda t` at the final iterate.
    pub gap: f64,
    pub timings: IpmTimings,
}

/// Norms of one iterate's residuals.
#[derive(Debug, Clone, Copy, Default)]
struct Residuals {
    stationarity: f64,
    /// The largest term in the stationarity residual (objective gradient or multiplier term), the scale the
    /// stationarity tolerance is relative to (as Clarabel's).
    stationarity_scale: f64,
    equality: f64,
    inequality: f64,
    gap: f64,
    objective: f64,
    /// `||E' pi + G' lambda||_inf` over the free variables.
    ray: f64,
    /// `pi' r_e + lambda' (g(z) - h) - z' (E' pi + G' lambda)`: positive and large against `ray` for a
    /// primal infeasibility certificate.
    ray_value: f64,
}

/// A state vector.
type V6 = [f64; NX];
/// A stage vector `[x; u]`.
type V8 = [f64; NXU];
/// A slack vector, and the slack vectors of the sums with a fourth slot for the hard sides' terms.
type V3 = [f64; NS];
type V4 = [f64; NS + 1];
/// A state vector and a stage vector as columns of lane pairs.
type C6 = Col<3>;
type C8 = Col<4>;

/// Where a stage's sides lie: `[boxes, boxes_end)` its pairs of box sides, `[inputs, inputs_end)` its
/// pairs of input sides, `[general, end)` its general sides (coefficients from `coef` on).
#[derive(Debug, Clone, Copy, Default)]
struct StageSides {
    boxes: usize,
    boxes_end: usize,
    inputs: usize,
    inputs_end: usize,
    general: usize,
    end: usize,
    coef: usize,
}

/// The interior point's numbers for one side.
#[derive(Debug, Clone, Copy, Default)]
struct Side {
    /// The bound `h`.
    h: f64,
    t: f64,
    lam: f64,
    /// `r_t = g(z) + t - h`.
    res: f64,
    inv_t: f64,
    inv_lam: f64,
    /// `w = lambda / t`.
    w: f64,
    dt: f64,
    dl: f64,
    /// `dt dlambda` of the predictor, for the corrector.
    aff: f64,
}

/// A general side's value `coef' z - sigma[slack]`.
#[derive(Debug, Clone, Copy, Default)]
struct GeneralSide {
    coef: V8,
    slack: u8,
}

/// The general sides' numbers and the data of their value (coefficients compact: a stage's first in
/// [`StageSides::coef`]).
#[derive(Debug, Clone)]
struct Sides {
    side: Vec<Side>,
    general: Vec<GeneralSide>,
}

impl Sides {
    fn new(capacity: usize) -> Self {
        Self {
            side: vec![Side::default(); capacity],
            general: vec![GeneralSide::default(); capacity],
        }
    }
}

/// Sides in pairs, in structure-of-arrays form so that the passes treat two sides per instruction (fields
/// as in [`Side`]). Input sides (hard, coefficients on the inputs only: the rows of `U(mu)` and the `Fx`
/// step limit) have the value `d0 u[0] + d1 u[1]`, and a stage with an odd number of them is padded with
/// the redundant side `0 <= 1`. Box pairs are the two sides of a row on one variable with both bounds
/// finite (the soft `s`, `d`, `vx` windows): value `d0 z[var] - sigma[slack]` with `d0 = [c, -c]`.
#[derive(Debug, Clone)]
struct InputSides {
    h: Vec<[f64; 2]>,
    t: Vec<[f64; 2]>,
    lam: Vec<[f64; 2]>,
    res: Vec<[f64; 2]>,
    inv_t: Vec<[f64; 2]>,
    inv_lam: Vec<[f64; 2]>,
    w: Vec<[f64; 2]>,
    dt: Vec<[f64; 2]>,
    dl: Vec<[f64; 2]>,
    aff: Vec<[f64; 2]>,
    d0: Vec<[f64; 2]>,
    d1: Vec<[f64; 2]>,
}

impl InputSides {
    fn new(pairs: usize) -> Self {
        let zeros = vec![[0.0; 2]; pairs];
        Self {
            h: zeros.clone(),
            t: zeros.clone(),
            lam: zeros.clone(),
            res: zeros.clone(),
            inv_t: zeros.clone(),
            inv_lam: zeros.clone(),
            w: zeros.clone(),
            dt: zeros.clone(),
            dl: zeros.clone(),
            aff: zeros.clone(),
            d0: zeros.clone(),
            d1: zeros,
        }
    }

    /// Start side `i` at the cold start: bound `h`, coefficients `d`, slack `t` and multiplier `lam`.
    fn set(&mut self, i: usize, h: f64, d: [f64; 2], t: f64, lam: f64) {
        let (p, l) = (i / 2, i % 2);
        self.h[p][l] = h;
        self.d0[p][l] = d[0];
        self.d1[p][l] = d[1];
        self.t[p][l] = t;
        self.lam[p][l] = lam;
        self.dt[p][l] = 0.0;
        self.dl[p][l] = 0.0;
    }
}

/// The slacks' own sides `-sigma_f <= 0` (`t = sigma` at a primal feasible point).
#[derive(Debug, Clone, Copy, Default)]
struct SlackSides {
    t: V3,
    lam: V3,
    res: V3,
    inv_t: V3,
    w: V3,
    dt: V3,
    dl: V3,
    aff: V3,
}

/// The matrix part of the Riccati recursion (matrices as arrays of columns).
#[derive(Debug, Clone)]
struct Factor {
    /// Barrier Hessian per stage: `diag(q, r) + G'WG` on `[x; u]` (symmetric), and its cross term with sigma.
    h: Vec<[V8; NXU]>,
    hs: Vec<[V8; NS]>,
    /// The slacks' diagonal: `beta` plus the barrier weights of every side that involves them.
    s_diag: V3,
    /// Value function `1/2 x'P x + x'M sigma + ...` per stage (`P` symmetric).
    p: Vec<[C6; NX]>,
    m: Vec<[C6; NS]>,
    /// Input pivot `R + B'PB + ... = L L'`: `l00, l10, l11, 1 / l00, 1 / l11`, and its inverse
    /// `[h00, h01, h11]` (the back-substitution's feedforward term in two independent products instead of
    /// two chained triangular solves).
    chol: Vec<[f64; 5]>,
    pivot_inv: Vec<[f64; 3]>,
    /// `du = K dx + K^s dsigma + k`: the rows of `K` and of `K^s`.
    gain: Vec<[C6; NU]>,
    gain_s: Vec<[V3; NU]>,
    /// Cholesky factor of the slack Schur complement.
    schur: Matrix3<f64>,
}

/// A right-hand side reduced to `(dx, du, dsigma)` (stage vectors `r + G'rho`), or a stage-wise sum of
/// the same shape.
#[derive(Debug, Clone)]
struct Rhs {
    z: Vec<V8>,
    s: V3,
}

impl Rhs {
    fn new(n: usize) -> Self {
        Self {
            z: vec![[0.0; NXU]; n + 1],
            s: [0.0; NS],
        }
    }
}

/// A Newton direction `dz_k = [dx_k; du_k]` (`du_N = 0`), `dsigma`, `dpi`, and the back-substitution's
/// vectors.
#[derive(Debug, Clone)]
struct Direction {
    dz: Vec<V8>,
    dsigma: V3,
    dpi: Vec<V6>,
    pvec: Vec<V6>,
    kff: Vec<[f64; NU]>,
}

/// What a recovery of `dt` and `dlambda` learnt: the largest ratio `-dv / v` over all sides (the step to
/// the boundary is its inverse), and the sums that give the complementarity after a step `alpha`:
/// `sum (lambda + alpha dl)(t + alpha dt) = gap + alpha s1 + alpha^2 s2`.
#[derive(Debug, Clone, Copy)]
struct StepInfo {
    ratio_t: f64,
    ratio_l: f64,
    s1t: f64,
    s1l: f64,
    s2: f64,
}

/// `max` without NaN handling (one `maxsd`): the loops check finiteness once at the end instead.
#[inline(always)]
fn max_plain(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}

#[inline(always)]
fn amax<const N: usize>(v: &[f64; N]) -> f64 {
    v.iter().fold(0.0, |m, &x| max_plain(m, x.abs()))
}

#[inline(always)]
fn dot<const N: usize>(a: &[f64; N], b: &[f64; N]) -> f64 {
    let mut v = 0.0;
    for i in 0..N {
        v += a[i] * b[i];
    }
    v
}

/// `y += a x`.
#[inline(always)]
fn axpy<const N: usize>(y: &mut [f64; N], a: f64, x: &[f64; N]) {
    for i in 0..N {
        y[i] += a * x[i];
    }
}

/// The first six entries of a stage vector.
#[inline(always)]
fn head6(v: &V8) -> V6 {
    [v[0], v[1], v[2], v[3], v[4], v[5]]
}

#[inline(always)]
fn v6(v: &Vector6<f64>) -> V6 {
    v.data.0[0]
}

/// `[x; u]` of a stage.
#[inline(always)]
fn stage_vector(x: &Vector6<f64>, u: &Vector2<f64>) -> V8 {
    [x[0], x[1], x[2], x[3], x[4], x[5], u[0], u[1]]
}

#[inline]
fn micros(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e6
}

/// `0` when every value is finite, NaN otherwise (branch-free: `inf * 0` and `NaN * 0` are NaN).
#[inline]
fn nonfinite(values: &[f64]) -> f64 {
    values.iter().fold(0.0, |acc, &v| acc + v * 0.0)
}

/// Lower Cholesky factor of a 3x3 matrix, `None` when it is not positive definite.
fn cholesky3(a: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let mut l = Matrix3::zeros();
    for j in 0..3 {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if d.is_nan() || d <= 0.0 || !d.is_finite() {
            return None;
        }
        let d = d.sqrt();
        l[(j, j)] = d;
        for i in j + 1..3 {
            let mut v = a[(i, j)];
            for k in 0..j {
                v -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = v / d;
        }
    }
    Some(l)
}

/// Solve `L L' x = b`.
fn cholesky3_solve(l: &Matrix3<f64>, b: &V3) -> V3 {
    let mut y = [0.0; 3];
    for i in 0..3 {
        let mut v = b[i];
        for k in 0..i {
            v -= l[(i, k)] * y[k];
        }
        y[i] = v / l[(i, i)];
    }
    let mut x = [0.0; 3];
    for i in (0..3).rev() {
        let mut v = y[i];
        for k in i + 1..3 {
            v -= l[(k, i)] * x[k];
        }
        x[i] = v / l[(i, i)];
    }
    x
}

/// Cholesky factor `[l00, l10, l11, 1 / l00, 1 / l11]` of a symmetric 2x2 matrix `[a b; b c]`, `None` when
/// it is not (numerically) positive definite.
#[inline]
fn cholesky2(a: f64, b: f64, c: f64) -> Option<[f64; 5]> {
    if !(a > 0.0 && a.is_finite()) {
        return None;
    }
    let l00 = a.sqrt();
    let i00 = 1.0 / l00;
    let l10 = b * i00;
    let d = c - l10 * l10;
    // A pivot lost to cancellation is not positive definite in any useful sense.
    if !(d > 1e-14 * c.abs() && d.is_finite()) {
        return None;
    }
    let l11 = d.sqrt();
    Some([l00, l10, l11, i00, 1.0 / l11])
}

/// `a x` for a column.
#[inline(always)]
fn mul_col<const N: usize>(a: F2, x: &Col<N>) -> Col<N> {
    let mut out = [F2::zero(); N];
    for i in 0..N {
        out[i] = a.mul(x[i]);
    }
    out
}

#[inline(always)]
fn add_col<const N: usize>(a: &Col<N>, b: &Col<N>) -> Col<N> {
    let mut out = [F2::zero(); N];
    for i in 0..N {
        out[i] = a[i].add(b[i]);
    }
    out
}

/// `sum_{l < 6} term(l)`, summed pairwise (three levels instead of a chain of five additions).
#[inline(always)]
fn sum6<const N: usize>(term: impl Fn(usize) -> Col<N>) -> Col<N> {
    let t: [Col<N>; 6] = std::array::from_fn(term);
    let a = add_col(&t[0], &t[1]);
    let b = add_col(&t[2], &t[3]);
    let c = add_col(&t[4], &t[5]);
    add_col(&add_col(&a, &b), &c)
}

/// Column `j` of `S = H + [A B]' P [A B]` down to row pair `PAIRS - 1` (the pair of its diagonal).
#[inline(always)]
fn s_column<const PAIRS: usize>(s: &mut [C8; NXU], j: usize, h: &[V8; NXU], abt: &[C8; NX], p: &[C6; NX]) {
    let mut x: C6 = [F2::zero(); 3];
    for l in 0..NX {
        lanes::axpy(&mut x, broadcast(&abt[l], j), &p[l]);
    }
    let hj = &h[j];
    let mut col = [F2::zero(); PAIRS];
    for i in 0..PAIRS {
        col[i] = F2::new(hj[2 * i], hj[2 * i + 1]);
    }
    for l in 0..NX {
        let a = broadcast(&x, l);
        for i in 0..PAIRS {
            col[i] = col[i].add(a.mul(abt[l][i]));
        }
    }
    s[j][..PAIRS].copy_from_slice(&col);
}

/// A symmetric 6x6 matrix of columns from its upper triangle (by 2x2 blocks: the row pairs down to each
/// column's diagonal).
#[inline(always)]
fn mirror_upper(p: &[C6; NX]) -> [C6; NX] {
    let mut out = *p;
    for bj in 0..3 {
        // Diagonal block: its lower entry from its upper one.
        out[2 * bj][bj] = p[2 * bj][bj].join_lo(p[2 * bj + 1][bj]);
        for bi in 0..bj {
            // Block (bj, bi) below the diagonal is the transpose of block (bi, bj).
            let (c0, c1) = (p[2 * bj][bi], p[2 * bj + 1][bi]);
            out[2 * bi][bj] = c0.join_lo(c1);
            out[2 * bi + 1][bj] = c0.join_hi(c1);
        }
    }
    out
}

/// Data norms the tolerances are relative to.
#[derive(Debug, Clone, Copy)]
struct Scales {
    gradient: f64,
    equality: f64,
    bounds: f64,
}

/// The solver's workspace: the iterate, the sides, the factorisation and the directions, sized once.
#[derive(Debug, Clone)]
pub struct Ipm {
    horizon: usize,
    capacity: usize,
    // iterate
    pub x: Vec<Vector6<f64>>,
    pub u: Vec<Vector2<f64>>,
    pub sigma: Vector3<f64>,
    pi: Vec<V6>,
    /// The primal part of the last iterate that met the reduced tolerances, returned when a later
    /// iteration fails numerically (the ill-conditioning of the last iterations can spoil a step).
    backup_x: Vec<Vector6<f64>>,
    backup_u: Vec<Vector2<f64>>,
    backup_sigma: Vector3<f64>,
    /// The rows of `[A_k B_k]` and the columns of `A_k`, `B_k` (copied once per solve: the products run
    /// along them).
    abt: Vec<[C8; NX]>,
    acol: Vec<[C6; NXU]>,
    stages: Vec<StageSides>,
    sides: Sides,
    inputs: InputSides,
    boxes: InputSides,
    /// Per box pair: the variable (index in `[x; u]`) and the slack (`HARD`: none).
    box_var: Vec<[u8; 2]>,
    /// Number of sides in use (rows' sides and the three slacks').
    side_count: usize,
    slack: SlackSides,
    /// The predictor's right-hand side.
    pred: Rhs,
    /// Per stage `G' T^-1` and `G' (dt dlambda / t)` (the corrector's right-hand side is the predictor's
    /// minus the second plus the centring target times the first).
    inv_t_sum: Rhs,
    aff_sum: Rhs,
    res_e: Vec<V6>,
    factor: Factor,
    dir: Direction,
}

impl Ipm {
    pub fn new(horizon: usize, capacity: usize) -> Self {
        let n = horizon.max(1);
        let sides = 2 * (n + 1) * capacity;
        Self {
            horizon: n,
            capacity,
            x: vec![Vector6::zeros(); n + 1],
            u: vec![Vector2::zeros(); n],
            sigma: Vector3::zeros(),
            pi: vec![[0.0; NX]; n],
            backup_x: vec![Vector6::zeros(); n + 1],
            backup_u: vec![Vector2::zeros(); n],
            backup_sigma: Vector3::zeros(),
            abt: vec![[[F2::zero(); 4]; NX]; n],
            acol: vec![[[F2::zero(); 3]; NXU]; n],
            stages: vec![StageSides::default(); n + 1],
            sides: Sides::new(sides),
            inputs: InputSides::new((n + 1) * (capacity + 1)),
            boxes: InputSides::new((n + 1) * capacity),
            box_var: vec![[0, HARD]; (n + 1) * capacity],
            side_count: NS,
            slack: SlackSides::default(),
            pred: Rhs::new(n),
            inv_t_sum: Rhs::new(n),
            aff_sum: Rhs::new(n),
            res_e: vec![[0.0; NX]; n],
            factor: Factor {
                h: vec![[[0.0; NXU]; NXU]; n + 1],
                hs: vec![[[0.0; NXU]; NS]; n + 1],
                s_diag: [0.0; NS],
                p: vec![[[F2::zero(); 3]; NX]; n + 1],
                m: vec![[[F2::zero(); 3]; NS]; n + 1],
                chol: vec![[1.0, 0.0, 1.0, 1.0, 1.0]; n],
                pivot_inv: vec![[1.0, 0.0, 1.0]; n],
                gain: vec![[[F2::zero(); 3]; NU]; n],
                gain_s: vec![[[0.0; NS]; NU]; n],
                schur: Matrix3::identity(),
            },
            dir: Direction {
                dz: vec![[0.0; NXU]; n + 1],
                dsigma: [0.0; NS],
                dpi: vec![[0.0; NX]; n],
                pvec: vec![[0.0; NX]; n + 1],
                kff: vec![[0.0; NU]; n],
            },
        }
    }

    /// Whether this workspace fits `qp`.
    pub fn fits(&self, qp: &OcpQp) -> bool {
        self.horizon == qp.horizon() && self.capacity == qp.row_capacity()
    }

    /// Solve `qp` from a cold start. Deterministic: the same data give the same bits.
    pub fn solve(&mut self, qp: &OcpQp, settings: &IpmSettings) -> IpmInfo {
        let mut timings = IpmTimings::default();
        let mut info = IpmInfo {
            status: IpmStatus::NumericalError,
            iterations: 0,
            objective: f64::NAN,
            gap: f64::NAN,
            timings,
        };
        if !self.fits(qp) {
            info.status = IpmStatus::InvalidInput(QpDataError::Size);
            return info;
        }
        let started = Instant::now();
        if let Err(e) = qp.validate() {
            info.status = IpmStatus::InvalidInput(e);
            return info;
        }
        let scales = match self.initialize(qp, settings) {
            Ok(scales) => scales,
            Err(status) => {
                info.status = status;
                return info;
            }
        };
        let sides = self.side_count as f64;
        let mut res = self.assemble(qp, None);
        timings.residuals_us += micros(started);
        let mut iterations = 0;
        // (objective, gap) of the saved iterate, when one is saved.
        let mut backup: Option<(f64, f64)> = None;
        let trace = trace();
        let status = loop {
            info.objective = res.objective;
            info.gap = res.gap;
            if trace {
                eprintln!(
                    "it {iterations:2} stat {:.2e}/{:.1e} eq {:.2e} ineq {:.2e} gap {:.2e} obj {:.12e} ray {:.2e} val {:.2e}",
                    res.stationarity,
                    res.stationarity_scale,
                    res.equality,
                    res.inequality,
                    res.gap,
                    res.objective,
                    res.ray,
                    res.ray_value
                );
            }
            let finite = res.stationarity.is_finite() && res.gap.is_finite() && res.equality.is_finite();
            let converged = |feas: f64, gap_abs: f64, gap_rel: f64| {
                finite
                    && res.stationarity <= feas * scales.gradient.max(res.stationarity_scale)
                    && res.equality <= feas * scales.equality
                    && res.inequality <= feas * scales.bounds
                    && res.gap <= gap_abs.max(gap_rel * res.objective.abs())
            };
            if converged(settings.tol_feas, settings.tol_gap_abs, settings.tol_gap_rel) {
                break IpmStatus::Solved;
            }
            let reduced = converged(
                settings.reduced_tol_feas,
                settings.reduced_tol_gap_abs,
                settings.reduced_tol_gap_rel,
            );
            // Ends other than convergence: the current iterate if it meets the reduced tolerances, else the
            // saved one, else the failure.
            let saved = backup;
            let mut give_up = |this: &mut Self, failure: IpmStatus| {
                if reduced {
                    IpmStatus::AlmostSolved
                } else if let Some((objective, gap)) = saved {
                    this.restore_backup();
                    info.objective = objective;
                    info.gap = gap;
                    IpmStatus::AlmostSolved
                } else {
                    failure
                }
            };
            if !finite {
                break give_up(self, IpmStatus::NumericalError);
            }
            let not_primal_feasible = res.equality > settings.tol_feas * scales.equality
                || res.inequality > settings.tol_feas * scales.bounds;
            if not_primal_feasible
                && res.ray_value > 0.0
                && res.ray <= settings.tol_infeasible * res.ray_value
            {
                break IpmStatus::Infeasible;
            }
            if iterations >= settings.max_iter {
                break give_up(self, IpmStatus::MaxIterations);
            }
            if reduced {
                self.save_backup();
                backup = Some((res.objective, res.gap));
            }

            let started = Instant::now();
            let factored = self.factorize();
            timings.factor_us += micros(started);
            if !factored {
                if trace {
                    eprintln!("factorisation failed");
                }
                break give_up(self, IpmStatus::NumericalError);
            }

            let started = Instant::now();
            // Predictor (affine scaling).
            self.substitute(None);
            let predictor_finite = self.direction_is_finite();
            let predictor = self.recover_predictor();
            // Separate primal (z, t) and dual (lambda, pi) step lengths: on the closed-loop test QPs 12.4
            // iterations on average against 13.9 with one step length for both.
            let (ap_aff, ad_aff) = (1.0 / predictor.ratio_t, 1.0 / predictor.ratio_l);
            let alpha_aff = ap_aff.min(ad_aff);
            let mu = res.gap / sides;
            let mu_aff =
                (res.gap + ap_aff * predictor.s1t + ad_aff * predictor.s1l + ap_aff * ad_aff * predictor.s2)
                    / sides;
            let centering = (mu_aff / mu).clamp(0.0, 1.0).powi(3);
            let target = centering * mu;
            // Corrector.
            self.substitute(Some(target));
            let (ratio_t, ratio_l) = self.recover_corrector(target);
            let finite = predictor_finite
                && self.direction_is_finite()
                && (predictor.ratio_t + predictor.ratio_l).is_finite()
                && (ratio_t + ratio_l).is_finite();
            let alpha_p = (settings.max_step_fraction / ratio_t).min(1.0);
            let alpha_d = (settings.max_step_fraction / ratio_l).min(1.0);
            let alpha = alpha_p.min(alpha_d);
            timings.solve_us += micros(started);
            if trace {
                eprintln!(
                    "   alpha_aff {alpha_aff:.3e} centering {centering:.3e} alpha {alpha_p:.3e} / {alpha_d:.3e}"
                );
            }
            if !finite || alpha < 1e-12 {
                if trace {
                    eprintln!("step failed");
                }
                break give_up(self, IpmStatus::NumericalError);
            }

            let started = Instant::now();
            res = self.assemble(qp, Some((alpha_p, alpha_d)));
            timings.residuals_us += micros(started);
            iterations += 1;
        };
        info.status = status;
        info.iterations = iterations;
        if settings.polish && matches!(status, IpmStatus::Solved | IpmStatus::AlmostSolved) {
            let started = Instant::now();
            if let Some(objective) = self.polish(qp, &scales, settings) {
                info.objective = objective;
                info.gap = 0.0;
            }
            timings.solve_us += micros(started);
        }
        info.timings = timings;
        info
    }

    fn save_backup(&mut self) {
        self.backup_x.copy_from_slice(&self.x);
        self.backup_u.copy_from_slice(&self.u);
        self.backup_sigma = self.sigma;
    }

    fn restore_backup(&mut self) {
        self.x.copy_from_slice(&self.backup_x);
        self.u.copy_from_slice(&self.backup_u);
        self.sigma = self.backup_sigma;
    }

    /// Sort the rows into the side arrays by kind and cold-start (HPIPM's scheme): the linearisation point
    /// (`z = 0`, `x_0` fixed), `t` the distance to each bound floored at `initial_slack_floor`,
    /// `lambda = initial_mu / t`. `Err(Infeasible)` for a hard row with `lower > upper`.
    #[inline(never)]
    fn initialize(&mut self, qp: &OcpQp, settings: &IpmSettings) -> Result<Scales, IpmStatus> {
        let n = self.horizon;
        for k in 0..n {
            let (a, b) = (&qp.a[k], &qp.b[k]);
            for l in 0..NX {
                let row = [
                    a[(l, 0)],
                    a[(l, 1)],
                    a[(l, 2)],
                    a[(l, 3)],
                    a[(l, 4)],
                    a[(l, 5)],
                    b[(l, 0)],
                    b[(l, 1)],
                ];
                self.abt[k][l] = lanes::from_array(&row);
            }
            for j in 0..NX {
                self.acol[k][j] = lanes::from_array(&a.data.0[j]);
            }
            for j in 0..NU {
                self.acol[k][NX + j] = lanes::from_array(&b.data.0[j]);
            }
        }
        // assemble writes only the diagonal and input blocks where a stage has no general side.
        self.factor.h.fill([[0.0; NXU]; NXU]);
        self.x[0] = qp.x0;
        self.x[1..].fill(Vector6::zeros());
        self.u.fill(Vector2::zeros());
        self.pi.fill([0.0; NX]);
        self.sigma = Vector3::zeros();
        let floor = settings.initial_slack_floor;
        let mu0 = settings.initial_mu;
        let s = &mut self.sides;
        let mut j = 0;
        let mut i = 0;
        let mut nb = 0;
        let mut coef_at = 0;
        let mut bounds = 0.0_f64;
        // At z = 0 only stage 0's state is nonzero.
        let z0 = stage_vector(&qp.x0, &Vector2::zeros());
        let start = |h: f64, value: f64| {
            let t = (h - value).max(floor);
            Side {
                h,
                t,
                lam: mu0 / t,
                ..Side::default()
            }
        };
        for k in 0..=n {
            let rows = qp.rows(k);
            let z = if k == 0 { z0 } else { [0.0; NXU] };
            let mut stage = StageSides {
                coef: coef_at,
                inputs: i / 2,
                ..StageSides::default()
            };
            // Input sides: hard, coefficients on the inputs only.
            let input_row = |r: &&Row| r.slack.is_none() && r.nnz >= 1 && r.nz[0] >= NX as u8;
            for row in rows.iter().filter(input_row) {
                if row.lower > row.upper {
                    return Err(IpmStatus::Infeasible);
                }
                for (sign, bound) in [(1.0, row.upper), (-1.0, -row.lower)] {
                    if bound.is_finite() {
                        let t = bound.max(floor);
                        let d = [sign * row.coef[NX], sign * row.coef[NX + 1]];
                        self.inputs.set(i, bound, d, t, mu0 / t);
                        bounds = bounds.max(bound.abs());
                        i += 1;
                    }
                }
            }
            if i % 2 == 1 {
                // The redundant side 0 <= 1 completes the pair.
                let t = 1.0_f64.max(floor);
                self.inputs.set(i, 1.0, [0.0; 2], t, mu0 / t);
                i += 1;
            }
            stage.inputs_end = i / 2;
            // Box pairs: one nonzero coefficient, both bounds finite.
            stage.boxes = nb;
            let box_row =
                |r: &&Row| r.nnz == 1 && !input_row(r) && r.lower.is_finite() && r.upper.is_finite();
            for row in rows.iter().filter(box_row) {
                if row.slack.is_none() && row.lower > row.upper {
                    return Err(IpmStatus::Infeasible);
                }
                let var = row.nz[0];
                let c = row.coef[usize::from(var)];
                let slack = row.slack.map_or(HARD, |f| f as u8);
                let a = c * z[usize::from(var)];
                self.box_var[nb] = [var, slack];
                for (l, (sign, bound)) in [(1.0, row.upper), (-1.0, -row.lower)].into_iter().enumerate() {
                    let t = (bound - sign * a).max(floor);
                    self.boxes.set(2 * nb + l, bound, [sign * c, 0.0], t, mu0 / t);
                    bounds = bounds.max(bound.abs());
                }
                nb += 1;
            }
            stage.boxes_end = nb;
            stage.general = j;
            // General sides: the rest (several coefficients with a state among them, or softened, or none,
            // or one coefficient and one bound).
            for row in rows.iter().filter(|r| !input_row(r) && !box_row(r)) {
                if row.slack.is_none() && row.lower > row.upper {
                    return Err(IpmStatus::Infeasible);
                }
                let slack = row.slack.map_or(HARD, |f| f as u8);
                let a = dot(&row.coef, &z);
                for (sign, bound) in [(1.0, row.upper), (-1.0, -row.lower)] {
                    if bound.is_finite() {
                        let mut coef = row.coef;
                        for v in &mut coef {
                            *v *= sign;
                        }
                        s.general[coef_at] = GeneralSide { coef, slack };
                        coef_at += 1;
                        s.side[j] = start(bound, sign * a);
                        bounds = bounds.max(bound.abs());
                        j += 1;
                    }
                }
            }
            stage.end = j;
            self.stages[k] = stage;
        }
        self.side_count = j + i + 2 * nb + NS;
        self.slack = SlackSides {
            t: [floor; NS],
            lam: [mu0 / floor; NS],
            ..SlackSides::default()
        };

        let mut gradient = qp.slack_linear.amax();
        let mut equality = qp.x0.amax();
        for k in 0..=n {
            gradient = gradient.max(qp.gx[k].amax());
            if k < n {
                gradient = gradient.max(qp.gu[k].amax());
                equality = equality.max(qp.c[k].amax());
            }
        }
        Ok(Scales {
            gradient: gradient.max(1.0),
            equality: equality.max(1.0),
            bounds: bounds.max(1.0),
        })
    }

    /// Take the step `alpha` of the last direction (none at the cold start), then compute the residuals
    /// and their norms, the barrier Hessians, the predictor's right-hand side and `G' T^-1`, stage by stage.
    #[inline(never)]
    fn assemble(&mut self, qp: &OcpQp, alpha: Option<(f64, f64)>) -> Residuals {
        let n = self.horizon;
        let step = alpha.is_some();
        // Primal (z, t) and dual (lambda, pi) step lengths.
        let (alpha, alpha_d) = alpha.unwrap_or((0.0, 0.0));
        if step {
            for f in 0..NS {
                self.sigma[f] += alpha * self.dir.dsigma[f];
            }
        }
        let sigma: V4 = [self.sigma[0], self.sigma[1], self.sigma[2], 0.0];
        let mut out = Residuals::default();
        // Sums over the stages of the slack components: G_sigma' lambda, G_sigma' rho, G_sigma' T^-1, and
        // the barrier weights on the slacks (a fourth slot takes the hard sides' terms).
        let mut lam_s: V4 = [0.0; NS + 1];
        let mut rho_s: V4 = [0.0; NS + 1];
        let mut inv_s: V4 = [0.0; NS + 1];
        let mut w_s: V4 = [0.0; NS + 1];
        let s = &mut self.sides;
        for k in 0..=n {
            if step && k < n {
                let d = &self.dir.dz;
                let x = &mut self.x[k + 1];
                for i in 0..NX {
                    x[i] += alpha * d[k + 1][i];
                }
                self.u[k][0] += alpha * d[k][NX];
                self.u[k][1] += alpha * d[k][NX + 1];
                axpy(&mut self.pi[k], alpha_d, &self.dir.dpi[k]);
            }
            let u = if k < n { self.u[k] } else { Vector2::zeros() };
            let z = stage_vector(&self.x[k], &u);
            let st = self.stages[k];
            // Per stage: G'lambda, G'rho, G'T^-1 on [x; u]; barrier Hessian diagonal, input block, cross.
            let mut lam_z: V8 = [0.0; NXU];
            let mut rho_z: V8 = [0.0; NXU];
            let mut inv_z: V8 = [0.0; NXU];
            let mut diag: V8 = [0.0; NXU];
            let mut cross = [[0.0; NXU]; NS + 1];
            let (mut huu00, mut huu01, mut huu11) = (0.0, 0.0, 0.0);
            let (mut worst, mut gap, mut value) = (0.0_f64, 0.0, 0.0);
            // Only general sides fill the off-diagonal blocks (zero from the start of the solve otherwise).
            let has_general = st.general < st.end;
            let h = &mut self.factor.h[k];
            if has_general {
                *h = [[0.0; NXU]; NXU];
            }

            // One side's update, residual and barrier terms; gives (lambda, w, rho, 1/t) for the sums.
            macro_rules! side {
                ($sd:expr, $g:expr) => {{
                    let sd: &mut Side = $sd;
                    let (mut t, mut lam) = (sd.t, sd.lam);
                    if step {
                        t += alpha * sd.dt;
                        lam += alpha_d * sd.dl;
                        sd.t = t;
                        sd.lam = lam;
                    }
                    let r = $g + t - sd.h;
                    sd.res = r;
                    worst = max_plain(worst, r.abs());
                    let lt = lam * t;
                    gap += lt;
                    value += lam * r - lt;
                    // One division for both inverses.
                    let q = 1.0 / lt;
                    let inv_t = lam * q;
                    let w = lam * inv_t;
                    sd.inv_t = inv_t;
                    sd.inv_lam = t * q;
                    sd.w = w;
                    (lam, w, w * r - lam, inv_t)
                }};
            }

            {
                // Box pairs [upper, lower] of one variable's row.
                let bx = &mut self.boxes;
                let r = st.boxes..st.boxes_end;
                let count = r.len();
                let (ih, cs, idt, idl) = (
                    &bx.h[r.clone()],
                    &bx.d0[r.clone()],
                    &bx.dt[r.clone()],
                    &bx.dl[r.clone()],
                );
                let (it, il, ires) = (
                    &mut bx.t[r.clone()],
                    &mut bx.lam[r.clone()],
                    &mut bx.res[r.clone()],
                );
                let (iinv_t, iinv_l, iw) = (
                    &mut bx.inv_t[r.clone()],
                    &mut bx.inv_lam[r.clone()],
                    &mut bx.w[r.clone()],
                );
                let vars = &self.box_var[r];
                let (a2, ad2, one) = (F2::splat(alpha), F2::splat(alpha_d), F2::splat(1.0));
                let zero = F2::zero();
                let (mut worst2, mut gap2, mut value2) = (zero, zero, zero);
                for p in 0..count {
                    let (var, f) = (usize::from(vars[p][0]) & 7, usize::from(vars[p][1]) & 3);
                    let (mut t, mut lam) = (F2::from(it[p]), F2::from(il[p]));
                    if step {
                        t = t.add(a2.mul(F2::from(idt[p])));
                        lam = lam.add(ad2.mul(F2::from(idl[p])));
                        it[p] = t.into();
                        il[p] = lam.into();
                    }
                    let c2 = F2::from(cs[p]);
                    let r = c2
                        .mul(F2::splat(z[var]))
                        .sub(F2::splat(sigma[f]))
                        .add(t)
                        .sub(F2::from(ih[p]));
                    ires[p] = r.into();
                    worst2 = worst2.max(r.abs());
                    let lt = lam.mul(t);
                    gap2 = gap2.add(lt);
                    value2 = value2.add(lam.mul(r).sub(lt));
                    let q = one.div(lt);
                    let inv_t = lam.mul(q);
                    let w = lam.mul(inv_t);
                    iinv_t[p] = inv_t.into();
                    iinv_l[p] = t.mul(q).into();
                    iw[p] = w.into();
                    let rho = w.mul(r).sub(lam);
                    // G' v for the pair: c (v_up - v_lo) on the variable, -(v_up + v_lo) on the slack.
                    let c = cs[p][0];
                    lam_z[var] += c * (lam.lo() - lam.hi());
                    rho_z[var] += c * (rho.lo() - rho.hi());
                    inv_z[var] += c * (inv_t.lo() - inv_t.hi());
                    let wsum = lanes::sum(w);
                    diag[var] += c * c * wsum;
                    cross[f][var] -= c * (w.lo() - w.hi());
                    lam_s[f] -= lanes::sum(lam);
                    rho_s[f] -= lanes::sum(rho);
                    inv_s[f] -= lanes::sum(inv_t);
                    w_s[f] += wsum;
                }
                worst = max_plain(worst, max_plain(worst2.lo(), worst2.hi()));
                gap += lanes::sum(gap2);
                value += lanes::sum(value2);
            }
            {
                // Input sides, two at a time.
                let inp = &mut self.inputs;
                let r = st.inputs..st.inputs_end;
                let count = r.len();
                let (ih, d0s, d1s, idt, idl) = (
                    &inp.h[r.clone()],
                    &inp.d0[r.clone()],
                    &inp.d1[r.clone()],
                    &inp.dt[r.clone()],
                    &inp.dl[r.clone()],
                );
                let (it, il, ires) = (
                    &mut inp.t[r.clone()],
                    &mut inp.lam[r.clone()],
                    &mut inp.res[r.clone()],
                );
                let (iinv_t, iinv_l, iw) = (
                    &mut inp.inv_t[r.clone()],
                    &mut inp.inv_lam[r.clone()],
                    &mut inp.w[r],
                );
                let (u0, u1) = (F2::splat(z[NX]), F2::splat(z[NX + 1]));
                let (a2, ad2, one) = (F2::splat(alpha), F2::splat(alpha_d), F2::splat(1.0));
                let zero = F2::zero();
                let (mut worst2, mut gap2, mut value2) = (zero, zero, zero);
                let (mut l0, mut l1, mut r0, mut r1, mut i0, mut i1) = (zero, zero, zero, zero, zero, zero);
                let (mut h00, mut h01, mut h11) = (zero, zero, zero);
                for p in 0..count {
                    let (mut t, mut lam) = (F2::from(it[p]), F2::from(il[p]));
                    if step {
                        t = t.add(a2.mul(F2::from(idt[p])));
                        lam = lam.add(ad2.mul(F2::from(idl[p])));
                        it[p] = t.into();
                        il[p] = lam.into();
                    }
                    let (d0, d1) = (F2::from(d0s[p]), F2::from(d1s[p]));
                    let r = d0.mul(u0).add(d1.mul(u1)).add(t).sub(F2::from(ih[p]));
                    ires[p] = r.into();
                    worst2 = worst2.max(r.abs());
                    let lt = lam.mul(t);
                    gap2 = gap2.add(lt);
                    value2 = value2.add(lam.mul(r).sub(lt));
                    let q = one.div(lt);
                    let inv_t = lam.mul(q);
                    let w = lam.mul(inv_t);
                    iinv_t[p] = inv_t.into();
                    iinv_l[p] = t.mul(q).into();
                    iw[p] = w.into();
                    let rho = w.mul(r).sub(lam);
                    l0 = l0.add(d0.mul(lam));
                    l1 = l1.add(d1.mul(lam));
                    r0 = r0.add(d0.mul(rho));
                    r1 = r1.add(d1.mul(rho));
                    i0 = i0.add(d0.mul(inv_t));
                    i1 = i1.add(d1.mul(inv_t));
                    let wd0 = w.mul(d0);
                    h00 = h00.add(wd0.mul(d0));
                    h01 = h01.add(wd0.mul(d1));
                    h11 = h11.add(w.mul(d1).mul(d1));
                }
                worst = max_plain(worst, max_plain(worst2.lo(), worst2.hi()));
                gap += lanes::sum(gap2);
                value += lanes::sum(value2);
                lam_z[NX] += lanes::sum(l0);
                lam_z[NX + 1] += lanes::sum(l1);
                rho_z[NX] += lanes::sum(r0);
                rho_z[NX + 1] += lanes::sum(r1);
                inv_z[NX] += lanes::sum(i0);
                inv_z[NX + 1] += lanes::sum(i1);
                huu00 += lanes::sum(h00);
                huu01 += lanes::sum(h01);
                huu11 += lanes::sum(h11);
            }
            let general = &s.general[st.coef..st.coef + (st.end - st.general)];
            for (sd, g) in s.side[st.general..st.end].iter_mut().zip(general) {
                let c = &g.coef;
                let f = usize::from(g.slack) & 3;
                let (lam, w, rho, inv_t) = side!(sd, dot(c, &z) - sigma[f]);
                axpy(&mut lam_z, lam, c);
                axpy(&mut rho_z, rho, c);
                axpy(&mut inv_z, inv_t, c);
                for e in 0..NXU {
                    let wc = w * c[e];
                    axpy(&mut h[e], wc, c);
                    cross[f][e] -= wc;
                }
                lam_s[f] -= lam;
                rho_s[f] -= rho;
                inv_s[f] -= inv_t;
                w_s[f] += w;
            }
            out.inequality = max_plain(out.inequality, worst);
            out.gap += gap;
            out.ray_value += value;

            // The stage's barrier Hessian and cross term.
            let q = v6(&qp.q[k]);
            let base = |v: f64| if has_general { v } else { 0.0 };
            for i in 0..NX {
                h[i][i] = base(h[i][i]) + q[i] + diag[i];
            }
            if k < n {
                h[NX][NX] = base(h[NX][NX]) + qp.r[k][0] + diag[NX] + huu00;
                h[NX + 1][NX] = base(h[NX + 1][NX]) + huu01;
                h[NX][NX + 1] = base(h[NX][NX + 1]) + huu01;
                h[NX + 1][NX + 1] = base(h[NX + 1][NX + 1]) + qp.r[k][1] + diag[NX + 1] + huu11;
            }
            let hs = &mut self.factor.hs[k];
            hs.copy_from_slice(&cross[..NS]);

            // Stationarity, dynamics, objective and the certificate's terms: ray = E'pi + G'lambda,
            // r = grad + ray.
            let x = v6(&self.x[k]);
            let gx = v6(&qp.gx[k]);
            let mut grad = [0.0; NXU];
            for i in 0..NX {
                grad[i] = q[i] * x[i] + gx[i];
                out.objective += (0.5 * q[i] * x[i] + gx[i]) * x[i];
            }
            let mut ray = lam_z;
            if k < n {
                let (r, gu) = (&qp.r[k], &qp.gu[k]);
                for i in 0..NU {
                    grad[NX + i] = r[i] * u[i] + gu[i];
                    out.objective += (0.5 * r[i] * u[i] + gu[i]) * u[i];
                }
                // [A B]' pi_k along the rows of [A B].
                let pi = &self.pi[k];
                let abt = &self.abt[k];
                let mut acc: C8 = lanes::from_array(&ray);
                for l in 0..NX {
                    lanes::axpy(&mut acc, F2::splat(pi[l]), &abt[l]);
                }
                ray = lanes::to_array(&acc);
            }
            if k > 0 {
                let prev = &self.pi[k - 1];
                for i in 0..NX {
                    ray[i] -= prev[i];
                }
            }
            if k == 0 {
                // x_0 is fixed: no stationarity in it.
                for i in 0..NX {
                    grad[i] = 0.0;
                    ray[i] = 0.0;
                }
            }
            // (At k = N the input entries are zero: no input, no input rows.)
            let (g8, y8): (C8, C8) = (lanes::from_array(&grad), lanes::from_array(&ray));
            let mut r8 = g8;
            let mut scale8 = [F2::zero(); 4];
            let mut ray_abs = [F2::zero(); 4];
            let mut r_abs = [F2::zero(); 4];
            let rho8: C8 = lanes::from_array(&rho_z);
            let mut pred8 = rho8;
            for i in 0..4 {
                r8[i] = g8[i].add(y8[i]);
                pred8[i] = r8[i].add(rho8[i]);
                r_abs[i] = r8[i].abs();
                ray_abs[i] = y8[i].abs();
                scale8[i] = g8[i].abs().max(ray_abs[i]);
            }
            self.pred.z[k] = lanes::to_array(&pred8);
            let hmax = |v: [F2; 4]| {
                let m = v[0].max(v[1]).max(v[2].max(v[3]));
                max_plain(m.lo(), m.hi())
            };
            out.stationarity = max_plain(out.stationarity, hmax(r_abs));
            out.stationarity_scale = max_plain(out.stationarity_scale, hmax(scale8));
            out.ray = max_plain(out.ray, hmax(ray_abs));
            out.ray_value -= dot(&z, &ray);
            self.inv_t_sum.z[k] = inv_z;
            if k < n {
                // r_e = A x + B u + c - x_{k+1}, along the columns of A and B.
                let mut e = v6(&qp.c[k]);
                let next = v6(&self.x[k + 1]);
                for i in 0..NX {
                    e[i] -= next[i];
                }
                let mut acc: C6 = lanes::from_array(&e);
                let acol = &self.acol[k];
                for j in 0..NXU {
                    lanes::axpy(&mut acc, F2::splat(z[j]), &acol[j]);
                }
                let e: V6 = lanes::to_array(&acc);
                self.res_e[k] = e;
                out.equality = max_plain(out.equality, amax(&e));
                out.ray_value += dot(&self.pi[k], &e);
            }
        }

        // The slacks: their objective, their own sides -sigma <= 0, their stationarity.
        let sl = &mut self.slack;
        let mut s_diag = [0.0; NS];
        for f in 0..NS {
            if step {
                sl.t[f] += alpha * sl.dt[f];
                sl.lam[f] += alpha_d * sl.dl[f];
            }
            let (t, lam) = (sl.t[f], sl.lam[f]);
            let r = t - sigma[f];
            sl.res[f] = r;
            out.inequality = max_plain(out.inequality, r.abs());
            out.gap += lam * t;
            out.ray_value += lam * (r - t);
            let inv_t = 1.0 / t;
            let w = lam * inv_t;
            sl.inv_t[f] = inv_t;
            sl.w[f] = w;
            let rho = w * r - lam;
            let grad = qp.slack_quadratic[f] * sigma[f] + qp.slack_linear[f];
            out.objective += (0.5 * qp.slack_quadratic[f] * sigma[f] + qp.slack_linear[f]) * sigma[f];
            let ray = lam_s[f] - lam;
            let r_s = grad + ray;
            out.stationarity = max_plain(out.stationarity, r_s.abs());
            out.stationarity_scale = max_plain(out.stationarity_scale, max_plain(grad.abs(), ray.abs()));
            out.ray = max_plain(out.ray, ray.abs());
            out.ray_value -= sigma[f] * ray;
            self.pred.s[f] = r_s + rho_s[f] - rho;
            self.inv_t_sum.s[f] = inv_s[f] - inv_t;
            s_diag[f] = qp.slack_quadratic[f] + w_s[f] + w;
        }
        self.factor.s_diag = s_diag;
        // A NaN anywhere ends up in one of these; `max_plain` would have dropped it from the maxima.
        let poison = nonfinite(&[out.objective, out.gap, out.ray_value]);
        out.stationarity += poison;
        out.equality += poison;
        out
    }

    /// The Riccati factorisation of the barrier Hessians assembled last. `false` when a pivot is not
    /// positive definite.
    #[inline(never)]
    fn factorize(&mut self) -> bool {
        let n = self.horizon;
        let fa = &mut self.factor;
        // Terminal stage: the value function's Hessian and its cross term with sigma.
        for j in 0..NX {
            fa.p[n][j] = lanes::from_array(&head6(&fa.h[n][j]));
        }
        for f in 0..NS {
            fa.m[n][f] = lanes::from_array(&head6(&fa.hs[n][f]));
        }
        let mut w = [[0.0; NS]; NS];
        for k in (0..n).rev() {
            let abt = &self.abt[k];
            let (p, m) = (&fa.p[k + 1], &fa.m[k + 1]);
            // X = P [A B] (columns), S = H + [A B]' X, T = Hs + [A B]' M: every product runs along
            // columns of P, M or rows of [A B], two lanes at a time.
            // S is symmetric: column j is computed down to the row pair of its diagonal only.
            let mut s = [[F2::zero(); 4]; NXU];
            let h = &fa.h[k];
            s_column::<1>(&mut s, 0, h, abt, p);
            s_column::<1>(&mut s, 1, h, abt, p);
            s_column::<2>(&mut s, 2, h, abt, p);
            s_column::<2>(&mut s, 3, h, abt, p);
            s_column::<3>(&mut s, 4, h, abt, p);
            s_column::<3>(&mut s, 5, h, abt, p);
            s_column::<4>(&mut s, 6, h, abt, p);
            s_column::<4>(&mut s, 7, h, abt, p);
            let mut t = [[F2::zero(); 4]; NS];
            for f in 0..NS {
                let mut col: C8 = lanes::from_array(&fa.hs[k][f]);
                for l in 0..NX {
                    lanes::axpy(&mut col, broadcast(&m[f], l), &abt[l]);
                }
                t[f] = col;
            }
            // The input pivot (S symmetric: its input rows are the heads of its input columns).
            let (su, sv) = (s[NX][3], s[NX + 1][3]);
            let Some(l) = cholesky2(su.lo(), 0.5 * (su.hi() + sv.lo()), sv.hi()) else {
                return false;
            };
            // Y = L^-1 [S_ux, T_u], K = -L'^-1 Y (rows), for the state and the slack columns.
            let (i00, l10, i11) = (F2::splat(l[3]), F2::splat(l[1]), F2::splat(l[4]));
            let mut y0: C6 = [F2::zero(); 3];
            let mut y1: C6 = [F2::zero(); 3];
            let mut k0: C6 = [F2::zero(); 3];
            let mut k1: C6 = [F2::zero(); 3];
            for i in 0..3 {
                let a = s[NX][i].mul(i00);
                let b = s[NX + 1][i].sub(l10.mul(a)).mul(i11);
                y0[i] = a;
                y1[i] = b;
                let g1 = F2::zero().sub(b).mul(i11);
                k1[i] = g1;
                k0[i] = F2::zero().sub(a).sub(l10.mul(g1)).mul(i00);
            }
            let mut ys0 = [0.0; NS];
            let mut ys1 = [0.0; NS];
            let mut ks0 = [0.0; NS];
            let mut ks1 = [0.0; NS];
            for f in 0..NS {
                let a = t[f][3].lo() * l[3];
                let b = (t[f][3].hi() - l[1] * a) * l[4];
                ys0[f] = a;
                ys1[f] = b;
                let g1 = -b * l[4];
                ks1[f] = g1;
                ks0[f] = (-a - l[1] * g1) * l[3];
            }
            if k > 0 {
                // P = S_xx - Y'Y (upper triangle, mirrored: exactly symmetric), M = T_x - Y'Ys.
                let mut pk = [[F2::zero(); 3]; NX];
                for j in 0..NX {
                    let (a, b) = (broadcast(&y0, j), broadcast(&y1, j));
                    for i in 0..3 {
                        pk[j][i] = s[j][i].sub(y0[i].mul(a)).sub(y1[i].mul(b));
                    }
                }
                // (Entries below the diagonal's row pair are garbage until mirrored.)
                fa.p[k] = mirror_upper(&pk);
                let mk = &mut fa.m[k];
                for f in 0..NS {
                    let (a, b) = (F2::splat(ys0[f]), F2::splat(ys1[f]));
                    for i in 0..3 {
                        mk[f][i] = t[f][i].sub(y0[i].mul(a)).sub(y1[i].mul(b));
                    }
                }
            }
            for f in 0..NS {
                for g in 0..NS {
                    w[f][g] -= ys0[f] * ys0[g] + ys1[f] * ys1[g];
                }
            }
            fa.gain[k] = [k0, k1];
            fa.gain_s[k] = [ks0, ks1];
            fa.chol[k] = l;
            // (L L')^-1 = L'^-1 L^-1 with L^-1 = [i00 0; -l10 i00 i11, i11].
            let m10 = -l[1] * l[3] * l[4];
            fa.pivot_inv[k] = [l[3] * l[3] + m10 * m10, m10 * l[4], l[4] * l[4]];
        }
        // The slacks' Schur complement: their own (diagonal) Hessian plus what the stages contribute.
        let mut schur = Matrix3::zeros();
        for f in 0..NS {
            for g in 0..NS {
                schur[(f, g)] = 0.5 * (w[f][g] + w[g][f]);
            }
            schur[(f, f)] += fa.s_diag[f];
        }
        match cholesky3(&schur) {
            Some(l) => {
                fa.schur = l;
                true
            }
            None => false,
        }
    }

    /// Back-substitution of the factorisation for the predictor's or the corrector's right-hand side:
    /// `(dz, dsigma, dpi)`. Both sweeps are chains from stage to stage; the sums are arranged so that
    /// only a few dependent operations per stage lie on the chain (pairwise sums; whatever does not depend
    /// on the previous stage is summed first).
    #[inline(never)]
    fn substitute(&mut self, corrector: Option<f64>) {
        let n = self.horizon;
        // The corrector's right-hand side is the predictor's with `r_c = lambda t + dt_aff dlambda_aff -
        // target`, that is `rho` lowered by `(dt_aff dlambda_aff - target) / t`: per stage the predictor's
        // minus `G' (dt_aff dlambda_aff / t)` plus `target G' T^-1`.
        let target = corrector.unwrap_or(0.0);
        let (pred, aff, inv) = (&self.pred, &self.aff_sum, &self.inv_t_sum);
        let rhs_z = |k: usize| -> C8 {
            let p: C8 = lanes::from_array(&pred.z[k]);
            if corrector.is_none() {
                return p;
            }
            let (a, i): (C8, C8) = (lanes::from_array(&aff.z[k]), lanes::from_array(&inv.z[k]));
            let t = F2::splat(target);
            let mut out = p;
            for e in 0..4 {
                out[e] = p[e].sub(a[e]).add(t.mul(i[e]));
            }
            out
        };
        let fa = &self.factor;
        let d = &mut self.dir;
        // Backward: the value function's gradient p_k and the slacks' linear term.
        let mut pnext: C6 = [rhs_z(n)[0], rhs_z(n)[1], rhs_z(n)[2]];
        let mut w = pred.s;
        if corrector.is_some() {
            for f in 0..NS {
                w[f] = pred.s[f] - aff.s[f] + target * inv.s[f];
            }
        }
        for k in (0..n).rev() {
            let c: C6 = lanes::from_array(&self.res_e[k]);
            // v = P c + p (P c off the chain), then [hx; hu] = rhs + [A B]' v.
            let p = &fa.p[k + 1];
            let pc = sum6(|l| mul_col(broadcast(&c, l), &p[l]));
            let v = add_col(&pc, &pnext);
            d.pvec[k + 1] = lanes::to_array(&pnext);
            let abt = &self.abt[k];
            let av = sum6(|l| mul_col(broadcast(&v, l), &abt[l]));
            let hz = add_col(&av, &rhs_z(k));
            let (hu0, hu1) = (hz[3].lo(), hz[3].hi());
            let h = &fa.pivot_inv[k];
            d.kff[k] = [-(h[0] * hu0 + h[1] * hu1), -(h[1] * hu0 + h[2] * hu1)];
            let [g0, g1] = &fa.gain[k];
            let (a, b) = (F2::splat(hu0), F2::splat(hu1));
            for i in 0..3 {
                pnext[i] = hz[i].add(g0[i].mul(a).add(g1[i].mul(b)));
            }
            let m = &fa.m[k + 1];
            let [s0, s1] = &fa.gain_s[k];
            for f in 0..NS {
                w[f] += lanes::dot(&m[f], &c) + (s0[f] * hu0 + s1[f] * hu1);
            }
        }
        let ds = cholesky3_solve(&fa.schur, &w);
        let dsigma = [-ds[0], -ds[1], -ds[2]];
        d.dsigma = dsigma;

        // Forward: inputs by the gains, states by the dynamics, multipliers by the value gradients.
        let mut dx: C6 = [F2::zero(); 3];
        for k in 0..n {
            let [g0, g1] = &fa.gain[k];
            let [s0, s1] = &fa.gain_s[k];
            let du0 = lanes::dot(g0, &dx) + (d.kff[k][0] + dot(s0, &dsigma));
            let du1 = lanes::dot(g1, &dx) + (d.kff[k][1] + dot(s1, &dsigma));
            let x: V6 = lanes::to_array(&dx);
            d.dz[k] = [x[0], x[1], x[2], x[3], x[4], x[5], du0, du1];
            let acol = &self.acol[k];
            let ax = sum6(|j| mul_col(broadcast(&dx, j), &acol[j]));
            let e: C6 = lanes::from_array(&self.res_e[k]);
            let mut bu = mul_col(F2::splat(du0), &acol[NX]);
            lanes::axpy(&mut bu, F2::splat(du1), &acol[NX + 1]);
            let next = add_col(&add_col(&ax, &e), &bu);
            let p = &fa.p[k + 1];
            let pn = sum6(|l| mul_col(broadcast(&next, l), &p[l]));
            let mut dpi: C6 = lanes::from_array(&d.pvec[k + 1]);
            let m = &fa.m[k + 1];
            for f in 0..NS {
                lanes::axpy(&mut dpi, F2::splat(dsigma[f]), &m[f]);
            }
            d.dpi[k] = lanes::to_array(&add_col(&pn, &dpi));
            dx = next;
        }
        let x: V6 = lanes::to_array(&dx);
        d.dz[n] = [x[0], x[1], x[2], x[3], x[4], x[5], 0.0, 0.0];
    }

    /// After the predictor's back-substitution: `dt = -r_t - G dz`, `dlambda = -lambda - w dt`, the largest
    /// ratio `-dv / v`, the complementarity sums, `dt dlambda` per side and its sums `G' (dt dlambda / t)`
    /// per stage. `dt`, `dlambda` themselves are not kept.
    #[inline(never)]
    fn recover_predictor(&mut self) -> StepInfo {
        let n = self.horizon;
        let ds = self.dir.dsigma;
        let dsigma: V4 = [ds[0], ds[1], ds[2], 0.0];
        let s = &mut self.sides;
        let (mut ratio_t, mut ratio_l) = (1.0_f64, 1.0_f64);
        let (mut s1t, mut s1l, mut s2) = (0.0, 0.0, 0.0);
        let mut aff_s: V4 = [0.0; NS + 1];
        for k in 0..=n {
            let dz = &self.dir.dz[k];
            let st = self.stages[k];
            let mut aff_z: V8 = [0.0; NXU];
            let (mut stage_ratio_t, mut stage_ratio_l) = (0.0_f64, 0.0_f64);
            let (mut stage_s1t, mut stage_s1l, mut stage_s2) = (0.0, 0.0, 0.0);
            macro_rules! side {
                ($sd:expr, $dg:expr) => {{
                    let sd: &mut Side = $sd;
                    let (lam, inv_t) = (sd.lam, sd.inv_t);
                    let dt = -sd.res - $dg;
                    let dl = -lam - sd.w * dt;
                    stage_ratio_t = max_plain(stage_ratio_t, -dt * inv_t);
                    stage_ratio_l = max_plain(stage_ratio_l, -dl * sd.inv_lam);
                    stage_s1t += lam * dt;
                    stage_s1l += sd.t * dl;
                    let a = dt * dl;
                    stage_s2 += a;
                    sd.aff = a;
                    a * inv_t
                }};
            }
            {
                // Box pairs.
                let bx = &mut self.boxes;
                let r = st.boxes..st.boxes_end;
                let count = r.len();
                let (cs, it, il, ires) = (
                    &bx.d0[r.clone()],
                    &bx.t[r.clone()],
                    &bx.lam[r.clone()],
                    &bx.res[r.clone()],
                );
                let (iinv_t, iinv_l, iw) = (&bx.inv_t[r.clone()], &bx.inv_lam[r.clone()], &bx.w[r.clone()]);
                let iaff = &mut bx.aff[r.clone()];
                let vars = &self.box_var[r];
                let zero = F2::zero();
                let (mut ratio_t2, mut ratio_l2, mut s1t_2, mut s1l_2, mut s2_2) =
                    (zero, zero, zero, zero, zero);
                for p in 0..count {
                    let (var, f) = (usize::from(vars[p][0]) & 7, usize::from(vars[p][1]) & 3);
                    let c2 = F2::from(cs[p]);
                    let (lam, inv_t) = (F2::from(il[p]), F2::from(iinv_t[p]));
                    let dg = c2.mul(F2::splat(dz[var])).sub(F2::splat(dsigma[f]));
                    let dt = zero.sub(F2::from(ires[p])).sub(dg);
                    let dl = zero.sub(lam).sub(F2::from(iw[p]).mul(dt));
                    ratio_t2 = ratio_t2.max(zero.sub(dt).mul(inv_t));
                    ratio_l2 = ratio_l2.max(zero.sub(dl).mul(F2::from(iinv_l[p])));
                    s1t_2 = s1t_2.add(lam.mul(dt));
                    s1l_2 = s1l_2.add(F2::from(it[p]).mul(dl));
                    let a = dt.mul(dl);
                    s2_2 = s2_2.add(a);
                    iaff[p] = a.into();
                    let v = a.mul(inv_t);
                    aff_z[var] += cs[p][0] * (v.lo() - v.hi());
                    aff_s[f] -= lanes::sum(v);
                }
                stage_ratio_t = max_plain(stage_ratio_t, max_plain(ratio_t2.lo(), ratio_t2.hi()));
                stage_ratio_l = max_plain(stage_ratio_l, max_plain(ratio_l2.lo(), ratio_l2.hi()));
                stage_s1t += lanes::sum(s1t_2);
                stage_s1l += lanes::sum(s1l_2);
                stage_s2 += lanes::sum(s2_2);
            }
            {
                // Input sides, two at a time.
                let inp = &mut self.inputs;
                let r = st.inputs..st.inputs_end;
                let count = r.len();
                let (d0s, d1s, it, il, ires) = (
                    &inp.d0[r.clone()],
                    &inp.d1[r.clone()],
                    &inp.t[r.clone()],
                    &inp.lam[r.clone()],
                    &inp.res[r.clone()],
                );
                let (iinv_t, iinv_l, iw) =
                    (&inp.inv_t[r.clone()], &inp.inv_lam[r.clone()], &inp.w[r.clone()]);
                let iaff = &mut inp.aff[r];
                let (du0, du1) = (F2::splat(dz[NX]), F2::splat(dz[NX + 1]));
                let zero = F2::zero();
                let (mut ratio_t2, mut ratio_l2, mut s1t_2, mut s1l_2, mut s2_2) =
                    (zero, zero, zero, zero, zero);
                let (mut a0, mut a1) = (zero, zero);
                for p in 0..count {
                    let (d0, d1) = (F2::from(d0s[p]), F2::from(d1s[p]));
                    let (lam, inv_t) = (F2::from(il[p]), F2::from(iinv_t[p]));
                    let dt = zero.sub(F2::from(ires[p])).sub(d0.mul(du0).add(d1.mul(du1)));
                    let dl = zero.sub(lam).sub(F2::from(iw[p]).mul(dt));
                    ratio_t2 = ratio_t2.max(zero.sub(dt).mul(inv_t));
                    ratio_l2 = ratio_l2.max(zero.sub(dl).mul(F2::from(iinv_l[p])));
                    s1t_2 = s1t_2.add(lam.mul(dt));
                    s1l_2 = s1l_2.add(F2::from(it[p]).mul(dl));
                    let a = dt.mul(dl);
                    s2_2 = s2_2.add(a);
                    iaff[p] = a.into();
                    let v = a.mul(inv_t);
                    a0 = a0.add(d0.mul(v));
                    a1 = a1.add(d1.mul(v));
                }
                stage_ratio_t = max_plain(stage_ratio_t, max_plain(ratio_t2.lo(), ratio_t2.hi()));
                stage_ratio_l = max_plain(stage_ratio_l, max_plain(ratio_l2.lo(), ratio_l2.hi()));
                stage_s1t += lanes::sum(s1t_2);
                stage_s1l += lanes::sum(s1l_2);
                stage_s2 += lanes::sum(s2_2);
                aff_z[NX] += lanes::sum(a0);
                aff_z[NX + 1] += lanes::sum(a1);
            }
            let general = &s.general[st.coef..st.coef + (st.end - st.general)];
            for (sd, g) in s.side[st.general..st.end].iter_mut().zip(general) {
                let f = usize::from(g.slack) & 3;
                let v = side!(sd, dot(&g.coef, dz) - dsigma[f]);
                axpy(&mut aff_z, v, &g.coef);
                aff_s[f] -= v;
            }
            ratio_t = max_plain(ratio_t, stage_ratio_t);
            ratio_l = max_plain(ratio_l, stage_ratio_l);
            s1t += stage_s1t;
            s1l += stage_s1l;
            s2 += stage_s2;
            self.aff_sum.z[k] = aff_z;
        }
        let sl = &mut self.slack;
        for f in 0..NS {
            let (lam, t) = (sl.lam[f], sl.t[f]);
            let dt = -sl.res[f] + dsigma[f];
            let dl = -lam - sl.w[f] * dt;
            ratio_t = ratio_t.max(-dt * sl.inv_t[f]);
            ratio_l = ratio_l.max(-dl / lam);
            s1t += lam * dt;
            s1l += t * dl;
            let a = dt * dl;
            s2 += a;
            sl.aff[f] = a;
            self.aff_sum.s[f] = aff_s[f] - a * sl.inv_t[f];
        }
        StepInfo {
            ratio_t,
            ratio_l,
            s1t,
            s1l,
            s2,
        }
    }

    /// After the corrector's back-substitution: `dt = -r_t - G dz`, `dlambda = -lambda - (dt_aff
    /// dlambda_aff - target) / t - w dt`, kept for the update; returns the largest ratio `-dv / v`.
    #[inline(never)]
    fn recover_corrector(&mut self, target: f64) -> (f64, f64) {
        let n = self.horizon;
        let ds = self.dir.dsigma;
        let dsigma: V4 = [ds[0], ds[1], ds[2], 0.0];
        let s = &mut self.sides;
        let (mut ratio_t, mut ratio_l) = (1.0_f64, 1.0_f64);
        for k in 0..=n {
            let dz = &self.dir.dz[k];
            let st = self.stages[k];
            let (mut stage_ratio_t, mut stage_ratio_l) = (0.0_f64, 0.0_f64);
            macro_rules! side {
                ($sd:expr, $dg:expr) => {{
                    let sd: &mut Side = $sd;
                    let inv_t = sd.inv_t;
                    let dt = -sd.res - $dg;
                    let dl = -sd.lam - (sd.aff - target) * inv_t - sd.w * dt;
                    sd.dt = dt;
                    sd.dl = dl;
                    stage_ratio_t = max_plain(stage_ratio_t, -dt * inv_t);
                    stage_ratio_l = max_plain(stage_ratio_l, -dl * sd.inv_lam);
                }};
            }
            {
                // Box pairs.
                let bx = &mut self.boxes;
                let r = st.boxes..st.boxes_end;
                let count = r.len();
                let (cs, il, ires, iaff) = (
                    &bx.d0[r.clone()],
                    &bx.lam[r.clone()],
                    &bx.res[r.clone()],
                    &bx.aff[r.clone()],
                );
                let (iinv_t, iinv_l, iw) = (&bx.inv_t[r.clone()], &bx.inv_lam[r.clone()], &bx.w[r.clone()]);
                let (idt, idl) = (&mut bx.dt[r.clone()], &mut bx.dl[r.clone()]);
                let vars = &self.box_var[r];
                let (zero, target2) = (F2::zero(), F2::splat(target));
                let (mut ratio_t2, mut ratio_l2) = (zero, zero);
                for p in 0..count {
                    let (var, f) = (usize::from(vars[p][0]) & 7, usize::from(vars[p][1]) & 3);
                    let inv_t = F2::from(iinv_t[p]);
                    let dg = F2::from(cs[p]).mul(F2::splat(dz[var])).sub(F2::splat(dsigma[f]));
                    let dt = zero.sub(F2::from(ires[p])).sub(dg);
                    let dl = zero
                        .sub(F2::from(il[p]))
                        .sub(F2::from(iaff[p]).sub(target2).mul(inv_t))
                        .sub(F2::from(iw[p]).mul(dt));
                    idt[p] = dt.into();
                    idl[p] = dl.into();
                    ratio_t2 = ratio_t2.max(zero.sub(dt).mul(inv_t));
                    ratio_l2 = ratio_l2.max(zero.sub(dl).mul(F2::from(iinv_l[p])));
                }
                stage_ratio_t = max_plain(stage_ratio_t, max_plain(ratio_t2.lo(), ratio_t2.hi()));
                stage_ratio_l = max_plain(stage_ratio_l, max_plain(ratio_l2.lo(), ratio_l2.hi()));
            }
            {
                // Input sides, two at a time.
                let inp = &mut self.inputs;
                let r = st.inputs..st.inputs_end;
                let count = r.len();
                let (d0s, d1s, il, ires, iaff) = (
                    &inp.d0[r.clone()],
                    &inp.d1[r.clone()],
                    &inp.lam[r.clone()],
                    &inp.res[r.clone()],
                    &inp.aff[r.clone()],
                );
                let (iinv_t, iinv_l, iw) =
                    (&inp.inv_t[r.clone()], &inp.inv_lam[r.clone()], &inp.w[r.clone()]);
                let (idt, idl) = (&mut inp.dt[r.clone()], &mut inp.dl[r]);
                let (du0, du1) = (F2::splat(dz[NX]), F2::splat(dz[NX + 1]));
                let (zero, target2) = (F2::zero(), F2::splat(target));
                let (mut ratio_t2, mut ratio_l2) = (zero, zero);
                for p in 0..count {
                    let (d0, d1) = (F2::from(d0s[p]), F2::from(d1s[p]));
                    let inv_t = F2::from(iinv_t[p]);
                    let dt = zero.sub(F2::from(ires[p])).sub(d0.mul(du0).add(d1.mul(du1)));
                    let dl = zero
                        .sub(F2::from(il[p]))
                        .sub(F2::from(iaff[p]).sub(target2).mul(inv_t))
                        .sub(F2::from(iw[p]).mul(dt));
                    idt[p] = dt.into();
                    idl[p] = dl.into();
                    ratio_t2 = ratio_t2.max(zero.sub(dt).mul(inv_t));
                    ratio_l2 = ratio_l2.max(zero.sub(dl).mul(F2::from(iinv_l[p])));
                }
                stage_ratio_t = max_plain(stage_ratio_t, max_plain(ratio_t2.lo(), ratio_t2.hi()));
                stage_ratio_l = max_plain(stage_ratio_l, max_plain(ratio_l2.lo(), ratio_l2.hi()));
            }
            let general = &s.general[st.coef..st.coef + (st.end - st.general)];
            for (sd, g) in s.side[st.general..st.end].iter_mut().zip(general) {
                let f = usize::from(g.slack) & 3;
                side!(sd, dot(&g.coef, dz) - dsigma[f]);
            }
            ratio_t = max_plain(ratio_t, stage_ratio_t);
            ratio_l = max_plain(ratio_l, stage_ratio_l);
        }
        let sl = &mut self.slack;
        for f in 0..NS {
            let lam = sl.lam[f];
            let dt = -sl.res[f] + dsigma[f];
            let dl = -lam - (sl.aff[f] - target) * sl.inv_t[f] - sl.w[f] * dt;
            sl.dt[f] = dt;
            sl.dl[f] = dl;
            ratio_t = ratio_t.max(-dt * sl.inv_t[f]);
            ratio_l = ratio_l.max(-dl / lam);
        }
        (ratio_t, ratio_l)
    }

    /// Whether the last back-substitution gave finite numbers (the side recoveries' maxima drop NaN; with
    /// a finite `dz` and finite residuals, `dt` and `dlambda` are finite or overflow into the ratio).
    fn direction_is_finite(&self) -> bool {
        let d = &self.dir;
        let sum = d.dz.iter().map(|v| nonfinite(v)).sum::<f64>() + nonfinite(&d.dsigma);
        sum == 0.0
    }
}

/// The regularisation of the polish's active rows (`W = 1 / POLISH_DELTA`).
const POLISH_DELTA: f64 = 1e-6;
/// Refinement steps of the polish per active set, and active sets tried.
const POLISH_STEPS: usize = 3;
const POLISH_ROUNDS: usize = 8;

impl Ipm {
    /// Zero every side's `dt_aff dlambda_aff` (a corrector recovery then gives the affine direction).
    fn zero_aff(&mut self) {
        self.inputs.aff.fill([0.0; 2]);
        self.boxes.aff.fill([0.0; 2]);
        for sd in &mut self.sides.side {
            sd.aff = 0.0;
        }
        self.slack.aff = [0.0; NS];
    }

    /// Every side's `(t, lambda, dlambda, r_t)`, in storage order.
    fn for_each_side(&mut self, mut f: impl FnMut(&mut f64, &mut f64, f64, f64)) {
        let n = self.horizon;
        let last = self.stages[n];
        for (set, count) in [
            (&mut self.inputs, last.inputs_end),
            (&mut self.boxes, last.boxes_end),
        ] {
            for p in 0..count {
                for l in 0..2 {
                    f(&mut set.t[p][l], &mut set.lam[p][l], set.dl[p][l], set.res[p][l]);
                }
            }
        }
        for sd in &mut self.sides.side[..last.end] {
            f(&mut sd.t, &mut sd.lam, sd.dl, sd.res);
        }
        let sl = &mut self.slack;
        for i in 0..NS {
            f(&mut sl.t[i], &mut sl.lam[i], sl.dl[i], sl.res[i]);
        }
    }

    /// Polish the interior point's solution on its active set (the sides with `lambda > t`), as OSQP
    /// does: Newton steps on the equality-constrained QP with the active sides as equalities, regularised
    /// (`W = 1 / delta`, `delta` = 1e-8) and refined, so the residuals the interior point leaves (whose
    /// effect along nearly flat directions of the objective is their size over the curvature) vanish. A
    /// side the polished point violates joins the active set, an active side whose multiplier turns
    /// negative leaves it, and the polish repeats (at most `POLISH_ROUNDS` times). The polished point is
    /// kept only when it is at least as good: stationarity and dynamics within the tolerance, every
    /// inactive side satisfied, every active multiplier nonnegative. Returns its objective, or `None`
    /// (the interior point's solution stays).
    fn polish(&mut self, qp: &OcpQp, scales: &Scales, settings: &IpmSettings) -> Option<f64> {
        self.save_backup();
        // Active sides: t = delta lambda (so w = 1 / delta and rho = (g - h) / delta, whatever the sign of
        // lambda); inactive sides: lambda = INACTIVE (w, rho ~ 1e-200), t = 1.
        const INACTIVE: f64 = 1e-200;
        self.for_each_side(|t, lam, _, _| {
            if *lam > *t {
                *t = POLISH_DELTA * *lam;
            } else {
                *lam = INACTIVE;
                *t = 1.0;
            }
        });
        let trace = trace();
        let tol = settings.tol_feas * scales.bounds;
        let mut res = self.assemble(qp, None);
        let mut accepted = false;
        for round in 0..POLISH_ROUNDS {
            if !self.factorize() {
                break;
            }
            let mut finite = true;
            for step in 0..POLISH_STEPS {
                if trace {
                    eprintln!(
                        "polish {round}.{step}: stat {:.2e} eq {:.2e} obj {:.12e}",
                        res.stationarity, res.equality, res.objective
                    );
                }
                self.substitute(None);
                if !self.direction_is_finite() {
                    finite = false;
                    break;
                }
                self.zero_aff();
                let _ = self.recover_corrector(0.0);
                // Full step; the active multipliers move, the inactive stay at ~0.
                let n = self.horizon;
                for k in 0..n {
                    for i in 0..NX {
                        self.x[k + 1][i] += self.dir.dz[k + 1][i];
                    }
                    self.u[k][0] += self.dir.dz[k][NX];
                    self.u[k][1] += self.dir.dz[k][NX + 1];
                    axpy(&mut self.pi[k], 1.0, &self.dir.dpi[k]);
                }
                for f in 0..NS {
                    self.sigma[f] += self.dir.dsigma[f];
                }
                self.for_each_side(|t, lam, dl, _| {
                    if *lam != INACTIVE {
                        *lam += dl;
                        *t = POLISH_DELTA * *lam;
                    }
                });
                res = self.assemble(qp, None);
            }
            if !finite {
                break;
            }
            // The active set: violated inactive sides join (`res - t = g - h` for them), active sides with
            // a negative multiplier leave.
            let (mut joined, mut left) = (0, 0);
            self.for_each_side(|t, lam, _, r| {
                if *lam == INACTIVE {
                    if r - *t > tol {
                        *lam = 1.0;
                        *t = POLISH_DELTA;
                        joined += 1;
                    }
                } else if *lam < 0.0 {
                    *lam = INACTIVE;
                    *t = 1.0;
                    left += 1;
                }
            });
            if trace {
                eprintln!("polish {round}: {joined} sides joined, {left} left the active set");
            }
            if joined + left == 0 {
                accepted = res.stationarity.is_finite()
                    && res.stationarity <= settings.tol_feas * scales.gradient.max(res.stationarity_scale)
                    && res.equality <= settings.tol_feas * scales.equality;
                break;
            }
            res = self.assemble(qp, None);
        }
        if trace {
            eprintln!(
                "polish {}: stat {:.2e} eq {:.2e} obj {:.12e}",
                if accepted { "accepted" } else { "refused" },
                res.stationarity,
                res.equality,
                res.objective
            );
        }
        if accepted {
            Some(res.objective)
        } else {
            self.restore_backup();
            None
        }
    }
}

/// `RICCATI_TRACE` set: print every iteration's residuals to stderr (read once per process).
fn trace() -> bool {
    static TRACE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *TRACE.get_or_init(|| std::env::var_os("RICCATI_TRACE").is_some())
}
