//! Mehrotra's predictor-corrector interior point on an [`OcpQp`], with every Newton system solved by a
//! Riccati recursion over the stages (the three horizon-wide slacks eliminated by a 3x3 Schur complement
//! inside the recursion). See the module documentation of [`crate::riccati`] for the derivation.
//!
//! Notation (per inequality side `j`): slack `t_j > 0`, multiplier `lambda_j > 0`; the sides are the upper
//! and lower bound of every row with a finite bound, and `sigma_f >= 0`. Residuals of the current iterate:
//!
//! ```text
//! r_x,k = q_k x_k + gx_k + A_k' pi_k - pi_{k-1} + C_k' (lam_up - lam_lo)            k = 1..N
//! r_u,k = r_k u_k + gu_k + B_k' pi_k + D_k' (lam_up - lam_lo)                        k = 0..N-1
//! r_s   = beta sigma + l - sum_soft (lam_up + lam_lo) - lam_s
//! r_e,k = A_k x_k + B_k u_k + c_k - x_{k+1}
//! r_t   = g(z) + t - h     (g_up = a - sigma_f, g_lo = -a - sigma_f, g_s = -sigma_f; h = ub, -lb, 0)
//! ```

use std::time::Instant;

use nalgebra::{Matrix2, Matrix2x6, Matrix3, Matrix6, SMatrix, Vector2, Vector3, Vector6};

use super::ocp::{Matrix2x3, Matrix6x3, NS, NX, NXU, OcpQp, QpDataError, Row};

type Matrix8 = SMatrix<f64, NXU, NXU>;
type Matrix8x3 = SMatrix<f64, NXU, NS>;

/// The interior point's tolerances and limits (validated by [`crate::RiccatiSettings`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IpmSettings {
    pub max_iter: u32,
    pub tol_gap_abs: f64,
    pub tol_gap_rel: f64,
    pub tol_feas: f64,
    pub reduced_tol_gap_abs: f64,
    pub reduced_tol_gap_rel: f64,
    pub reduced_tol_feas: f64,
    pub tol_infeasible: f64,
    pub max_step_fraction: f64,
    pub initial_mu: f64,
    pub initial_slack_floor: f64,
}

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
    /// Assembling the barrier Hessians and the Riccati factorisation (matrix recursion).
    pub factor_us: f64,
    /// The two back-substitutions per iteration (predictor, corrector), step recovery and update.
    pub solve_us: f64,
    /// Residuals, norms and the termination tests.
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
#[derive(Debug, Clone, Copy)]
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

/// The solver's workspace: the iterate, residuals, step and factorisation, sized once. Inequality data are
/// kept per row `j = k * capacity + i` in flat arrays, an upper and a lower side each; a side whose bound
/// is infinite has mask 0, `t = 1` and `lambda = 0` throughout, so every loop runs without branching on it.
#[derive(Debug, Clone)]
pub struct Ipm {
    horizon: usize,
    capacity: usize,
    // iterate
    pub x: Vec<Vector6<f64>>,
    pub u: Vec<Vector2<f64>>,
    pub sigma: Vector3<f64>,
    pi: Vec<Vector6<f64>>,
    /// The primal part of the last iterate that met the reduced tolerances, returned when a later
    /// iteration fails numerically (the ill-conditioning of the last iterations can spoil a step).
    backup_x: Vec<Vector6<f64>>,
    backup_u: Vec<Vector2<f64>>,
    backup_sigma: Vector3<f64>,
    /// Per row `j = k * capacity + i`: the interior point's state of its two sides.
    state: Vec<RowState>,
    // the slacks' sides sigma >= 0
    t_s: Vector3<f64>,
    lam_s: Vector3<f64>,
    res_ts: Vector3<f64>,
    rc_s: Vector3<f64>,
    dt_s: Vector3<f64>,
    dlam_s: Vector3<f64>,
    aff_s: Vector3<f64>,
    // residuals of the stages
    res_x: Vec<Vector6<f64>>,
    res_u: Vec<Vector2<f64>>,
    res_s: Vector3<f64>,
    res_e: Vec<Vector6<f64>>,
    // direction
    dx: Vec<Vector6<f64>>,
    du: Vec<Vector2<f64>>,
    dsigma: Vector3<f64>,
    dpi: Vec<Vector6<f64>>,
    // factorisation
    h: Vec<Matrix8>,
    g: Vec<Matrix8x3>,
    s_diag: Vector3<f64>,
    p: Vec<Matrix6<f64>>,
    m: Vec<Matrix6x3>,
    gain: Vec<Matrix2x6<f64>>,
    gain_s: Vec<Matrix2x3>,
    huu_inv: Vec<Matrix2<f64>>,
    /// Cholesky factor of the slack Schur complement.
    schur: Matrix3<f64>,
    // back-substitution
    rhs_x: Vec<Vector6<f64>>,
    rhs_u: Vec<Vector2<f64>>,
    rhs_s: Vector3<f64>,
    pvec: Vec<Vector6<f64>>,
    kff: Vec<Vector2<f64>>,
}

/// The interior point's numbers for one row, `[upper, lower]` side by side (so that the compiler can treat
/// the pair as one two-lane vector).
#[derive(Debug, Clone, Copy, Default)]
struct RowState {
    /// 1 where the side's bound is finite, 0 where it is absent.
    mask: [f64; 2],
    /// `ub` and `-lb` (0 where absent).
    h: [f64; 2],
    /// The row's slack as a one-hot triple (all zero for a hard row): the loops accumulate the three
    /// slacks' terms in registers instead of through an indexed store.
    onehot: [f64; NS],
    t: [f64; 2],
    lam: [f64; 2],
    /// `r_t = g(z) + t - h`.
    res: [f64; 2],
    inv_t: [f64; 2],
    /// `1 / lambda` (0 on an absent side).
    inv_lam: [f64; 2],
    /// The complementarity right-hand side of the current direction.
    rc: [f64; 2],
    dt: [f64; 2],
    dlam: [f64; 2],
    /// `dt dlambda` of the predictor, for the corrector.
    aff: [f64; 2],
}

/// Which right-hand side a direction is for.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Rhs {
    /// Affine scaling: `r_c = lambda t`.
    Predictor,
    /// Mehrotra's corrector with centring target `mu_target`: `r_c = lambda t + dt_aff dlambda_aff - mu_target`.
    Corrector(f64),
}

/// What the recovery of `dt`, `dlambda` learnt: the largest step to the boundary, and the sums that give
/// the complementarity after a step `alpha`: `sum (lambda + alpha dl)(t + alpha dt) = gap + alpha s1 +
/// alpha^2 s2`.
#[derive(Debug, Clone, Copy)]
struct StepInfo {
    alpha_max: f64,
    s1: f64,
    s2: f64,
}

/// `max` without NaN handling (one `maxsd`): the loops check finiteness once at the end instead.
#[inline]
fn max_plain(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}

#[inline]
fn dot8(c: &[f64; NXU], z: &[f64; NXU]) -> f64 {
    let mut v = 0.0;
    for j in 0..NXU {
        v += c[j] * z[j];
    }
    v
}

/// `[x; u]` of a stage.
#[inline]
fn stage_vector(x: &Vector6<f64>, u: &Vector2<f64>) -> [f64; NXU] {
    [x[0], x[1], x[2], x[3], x[4], x[5], u[0], u[1]]
}

#[inline]
fn micros(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e6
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
fn cholesky3_solve(l: &Matrix3<f64>, b: &Vector3<f64>) -> Vector3<f64> {
    let mut y = Vector3::zeros();
    for i in 0..3 {
        let mut v = b[i];
        for k in 0..i {
            v -= l[(i, k)] * y[k];
        }
        y[i] = v / l[(i, i)];
    }
    let mut x = Vector3::zeros();
    for i in (0..3).rev() {
        let mut v = y[i];
        for k in i + 1..3 {
            v -= l[(k, i)] * x[k];
        }
        x[i] = v / l[(i, i)];
    }
    x
}

/// The inverse of a symmetric positive definite 2x2 matrix, `None` when it is not (numerically) one.
#[inline]
fn spd_inverse2(a: &Matrix2<f64>) -> Option<Matrix2<f64>> {
    let (a00, a01, a11) = (a[(0, 0)], 0.5 * (a[(0, 1)] + a[(1, 0)]), a[(1, 1)]);
    let det = a00 * a11 - a01 * a01;
    // Positive pivots with a determinant that is not lost to cancellation.
    if !(a00 > 0.0 && a11 > 0.0 && det > 1e-14 * a00 * a11 && det.is_finite()) {
        return None;
    }
    let inv = 1.0 / det;
    Some(Matrix2::new(a11 * inv, -a01 * inv, -a01 * inv, a00 * inv))
}

impl Ipm {
    pub fn new(horizon: usize, capacity: usize) -> Self {
        let n = horizon.max(1);
        let rows = (n + 1) * capacity;
        Self {
            horizon: n,
            capacity,
            x: vec![Vector6::zeros(); n + 1],
            u: vec![Vector2::zeros(); n],
            sigma: Vector3::zeros(),
            pi: vec![Vector6::zeros(); n],
            backup_x: vec![Vector6::zeros(); n + 1],
            backup_u: vec![Vector2::zeros(); n],
            backup_sigma: Vector3::zeros(),
            state: vec![
                RowState {
                    t: [1.0; 2],
                    inv_t: [1.0; 2],
                    ..RowState::default()
                };
                rows
            ],
            t_s: Vector3::repeat(1.0),
            lam_s: Vector3::zeros(),
            res_ts: Vector3::zeros(),
            rc_s: Vector3::zeros(),
            dt_s: Vector3::zeros(),
            dlam_s: Vector3::zeros(),
            aff_s: Vector3::zeros(),
            res_x: vec![Vector6::zeros(); n + 1],
            res_u: vec![Vector2::zeros(); n],
            res_s: Vector3::zeros(),
            res_e: vec![Vector6::zeros(); n],
            dx: vec![Vector6::zeros(); n + 1],
            du: vec![Vector2::zeros(); n],
            dsigma: Vector3::zeros(),
            dpi: vec![Vector6::zeros(); n],
            h: vec![Matrix8::zeros(); n + 1],
            g: vec![Matrix8x3::zeros(); n + 1],
            s_diag: Vector3::zeros(),
            p: vec![Matrix6::zeros(); n + 1],
            m: vec![Matrix6x3::zeros(); n + 1],
            gain: vec![Matrix2x6::zeros(); n],
            gain_s: vec![Matrix2x3::zeros(); n],
            huu_inv: vec![Matrix2::zeros(); n],
            schur: Matrix3::identity(),
            rhs_x: vec![Vector6::zeros(); n + 1],
            rhs_u: vec![Vector2::zeros(); n],
            rhs_s: Vector3::zeros(),
            pvec: vec![Vector6::zeros(); n + 1],
            kff: vec![Vector2::zeros(); n],
        }
    }

    /// Whether this workspace fits `qp`.
    pub fn fits(&self, qp: &OcpQp) -> bool {
        self.horizon == qp.horizon() && self.capacity == qp.row_capacity()
    }

    /// The range of stage `k`'s rows in the per-row arrays.
    #[inline]
    fn rows(&self, qp: &OcpQp, k: usize) -> std::ops::Range<usize> {
        let first = k * self.capacity;
        first..first + qp.row_count(k)
    }

    /// `[x_k; u_k]` (`u_N = 0`).
    #[inline]
    fn z(&self, k: usize) -> [f64; NXU] {
        let u = if k < self.horizon {
            self.u[k]
        } else {
            Vector2::zeros()
        };
        stage_vector(&self.x[k], &u)
    }

    /// `[dx_k; du_k]`.
    #[inline]
    fn dz(&self, k: usize) -> [f64; NXU] {
        let du = if k < self.horizon {
            self.du[k]
        } else {
            Vector2::zeros()
        };
        stage_vector(&self.dx[k], &du)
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
        if let Err(e) = qp.validate() {
            info.status = IpmStatus::InvalidInput(e);
            return info;
        }
        // A hard row whose bounds contradict each other needs no iteration to be found infeasible.
        for k in 0..=self.horizon {
            if qp.rows(k).iter().any(|r| r.slack.is_none() && r.lower > r.upper) {
                info.status = IpmStatus::Infeasible;
                return info;
            }
        }
        let scales = Scales::of(qp);
        self.initialize(qp, settings);
        let sides = self.sides(qp);
        let mut iterations = 0;
        // (objective, gap) of the saved iterate, when one is saved.
        let mut backup: Option<(f64, f64)> = None;
        let trace = std::env::var_os("RICCATI_TRACE").is_some();
        let status = loop {
            let started = Instant::now();
            let res = self.residuals(qp);
            timings.residuals_us += micros(started);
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
            let factored = self.factor(qp);
            timings.factor_us += micros(started);
            if !factored {
                if trace {
                    eprintln!("factorisation failed");
                }
                break give_up(self, IpmStatus::NumericalError);
            }
            let started = Instant::now();
            let stepped = self.step(qp, res.gap, sides, settings);
            timings.solve_us += micros(started);
            if !stepped {
                if trace {
                    eprintln!("step failed");
                }
                break give_up(self, IpmStatus::NumericalError);
            }
            iterations += 1;
        };
        info.status = status;
        info.iterations = iterations;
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

    /// Cold start (HPIPM's scheme): the linearisation point (`z = 0`), `t` the distance to each bound
    /// floored at `initial_slack_floor`, `lambda = initial_mu / t`; and the solve's per-row constants.
    fn initialize(&mut self, qp: &OcpQp, settings: &IpmSettings) {
        let n = self.horizon;
        self.x[0] = qp.x0;
        self.x[1..].fill(Vector6::zeros());
        self.u.fill(Vector2::zeros());
        self.pi.fill(Vector6::zeros());
        self.sigma = Vector3::zeros();
        let floor = settings.initial_slack_floor;
        let mu0 = settings.initial_mu;
        for k in 0..=n {
            let z = self.z(k);
            let range = self.rows(qp, k);
            for (row, st) in qp.rows(k).iter().zip(&mut self.state[range]) {
                let a = dot8(&row.coef, &z);
                let mut onehot = [0.0; NS];
                if let Some(f) = row.slack {
                    onehot[f] = 1.0;
                }
                let bounds = [(row.upper, row.upper - a), (-row.lower, a - row.lower)];
                *st = RowState {
                    onehot,
                    ..RowState::default()
                };
                for (side, (h, distance)) in bounds.into_iter().enumerate() {
                    if h.is_finite() {
                        st.mask[side] = 1.0;
                        st.h[side] = h;
                        st.t[side] = distance.max(floor);
                        st.lam[side] = mu0 / st.t[side];
                    } else {
                        st.t[side] = 1.0;
                    }
                    st.inv_t[side] = 1.0 / st.t[side];
                }
            }
        }
        self.t_s = Vector3::repeat(floor);
        self.lam_s = Vector3::repeat(mu0 / floor);
    }

    /// Number of inequality sides with a finite bound.
    fn sides(&self, qp: &OcpQp) -> usize {
        let mut count = NS;
        for k in 0..=self.horizon {
            for st in &self.state[self.rows(qp, k)] {
                count += st.mask.iter().filter(|&&m| m > 0.0).count();
            }
        }
        count
    }

    /// Residuals of the current iterate and their norms.
    fn residuals(&mut self, qp: &OcpQp) -> Residuals {
        let n = self.horizon;
        let mut out = Residuals {
            stationarity: 0.0,
            stationarity_scale: 0.0,
            equality: 0.0,
            inequality: 0.0,
            gap: 0.0,
            objective: qp.objective(&self.x, &self.u, &self.sigma),
            ray: 0.0,
            ray_value: 0.0,
        };
        let mut ray_s = -self.lam_s;
        let sigma: [f64; NS] = self.sigma.into();
        for k in 0..=n {
            let z = self.z(k);
            // G' lambda at [x_k; u_k] ...
            let mut ray = [0.0; NXU];
            let mut ray_sk = [0.0; NS];
            let (mut worst, mut gap, mut value) = (0.0_f64, 0.0, 0.0);
            let range = self.rows(qp, k);
            for (row, st) in qp.rows(k).iter().zip(&mut self.state[range]) {
                let a = dot8(&row.coef, &z);
                let oh = st.onehot;
                let s = oh[0] * sigma[0] + oh[1] * sigma[1] + oh[2] * sigma[2];
                let [lu, ll] = st.lam;
                let net = lu - ll;
                for e in 0..NXU {
                    ray[e] += row.coef[e] * net;
                }
                let both = lu + ll;
                for f in 0..NS {
                    ray_sk[f] -= oh[f] * both;
                }
                let g = [a - s, -a - s];
                let mut row_worst = 0.0_f64;
                for side in 0..2 {
                    let r = st.mask[side] * (g[side] + st.t[side] - st.h[side]);
                    st.res[side] = r;
                    row_worst = max_plain(row_worst, r.abs());
                    gap += st.lam[side] * st.t[side];
                    value += st.lam[side] * (r - st.t[side]);
                }
                if row_worst > worst || row_worst.is_nan() {
                    worst = row_worst;
                }
            }
            out.inequality = out.inequality.max(worst);
            out.gap += gap;
            out.ray_value += value;
            for f in 0..NS {
                ray_s[f] += ray_sk[f];
            }
            // ... plus E' pi.
            let mut ray_x = Vector6::new(ray[0], ray[1], ray[2], ray[3], ray[4], ray[5]);
            let mut ray_u = Vector2::new(ray[6], ray[7]);
            if k < n {
                ray_x += qp.a[k].tr_mul(&self.pi[k]);
                ray_u += qp.b[k].tr_mul(&self.pi[k]);
            }
            if k > 0 {
                ray_x -= self.pi[k - 1];
                let x = self.x[k];
                let grad = qp.q[k].component_mul(&x) + qp.gx[k];
                self.res_x[k] = grad + ray_x;
                out.stationarity = out.stationarity.max(self.res_x[k].amax());
                out.stationarity_scale = out.stationarity_scale.max(grad.amax()).max(ray_x.amax());
                out.ray = out.ray.max(ray_x.amax());
                out.ray_value -= x.dot(&ray_x);
            }
            if k < n {
                let (x, u) = (self.x[k], self.u[k]);
                let grad = qp.r[k].component_mul(&u) + qp.gu[k];
                self.res_u[k] = grad + ray_u;
                out.stationarity = out.stationarity.max(self.res_u[k].amax());
                out.stationarity_scale = out.stationarity_scale.max(grad.amax()).max(ray_u.amax());
                out.ray = out.ray.max(ray_u.amax());
                out.ray_value -= u.dot(&ray_u);
                let e = qp.a[k] * x + qp.b[k] * u + qp.c[k] - self.x[k + 1];
                self.res_e[k] = e;
                out.equality = out.equality.max(e.amax());
                out.ray_value += self.pi[k].dot(&e);
            }
        }
        let grad_s = qp.slack_quadratic.component_mul(&self.sigma) + qp.slack_linear;
        self.res_s = grad_s + ray_s;
        out.stationarity = out.stationarity.max(self.res_s.amax());
        out.stationarity_scale = out.stationarity_scale.max(grad_s.amax()).max(ray_s.amax());
        out.ray = out.ray.max(ray_s.amax());
        out.ray_value -= self.sigma.dot(&ray_s);
        self.res_ts = self.t_s - self.sigma;
        out.inequality = out.inequality.max(self.res_ts.amax());
        out.gap += self.lam_s.dot(&self.t_s);
        out.ray_value += self.lam_s.dot(&(self.res_ts - self.t_s));
        out
    }

    /// Barrier Hessians `H + G' (Lambda / T) G` per stage and the Riccati factorisation. `false` when a
    /// pivot is not positive definite.
    fn factor(&mut self, qp: &OcpQp) -> bool {
        let n = self.horizon;
        self.s_diag = qp.slack_quadratic + self.lam_s.component_div(&self.t_s);
        for k in 0..=n {
            let mut h = Matrix8::zeros();
            for i in 0..NX {
                h[(i, i)] = qp.q[k][i];
            }
            if k < n {
                h[(NX, NX)] = qp.r[k][0];
                h[(NX + 1, NX + 1)] = qp.r[k][1];
            }
            let mut g = Matrix8x3::zeros();
            let mut s_diag = [0.0; NS];
            let range = self.rows(qp, k);
            for (row, st) in qp.rows(k).iter().zip(&mut self.state[range]) {
                let mut w = [0.0; 2];
                for side in 0..2 {
                    st.inv_t[side] = 1.0 / st.t[side];
                    st.inv_lam[side] = if st.lam[side] > 0.0 {
                        1.0 / st.lam[side]
                    } else {
                        0.0
                    };
                    w[side] = st.lam[side] * st.inv_t[side];
                }
                add_row_hessian(&mut h, row, w[0] + w[1]);
                if let Some(f) = row.slack {
                    let cross = w[1] - w[0];
                    for (e, c) in row.entries() {
                        g[(e, f)] += cross * c;
                    }
                    s_diag[f] += w[0] + w[1];
                }
            }
            self.s_diag += Vector3::from(s_diag);
            self.h[k] = h;
            self.g[k] = g;
        }

        // Terminal stage: the value function's Hessian and its cross term with sigma.
        self.p[n] = self.h[n].fixed_view::<NX, NX>(0, 0).into_owned();
        self.m[n] = self.g[n].fixed_view::<NX, NS>(0, 0).into_owned();
        let mut w = Matrix3::zeros();
        for k in (0..n).rev() {
            let a = &qp.a[k];
            let b = &qp.b[k];
            let p_next = &self.p[k + 1];
            let m_next = &self.m[k + 1];
            let pa = p_next * a;
            let pb = p_next * b;
            let huu = self.h[k].fixed_view::<2, 2>(NX, NX) + b.tr_mul(&pb);
            let hux = self.h[k].fixed_view::<2, NX>(NX, 0) + b.tr_mul(&pa);
            let gu = self.g[k].fixed_view::<2, NS>(NX, 0) + b.tr_mul(m_next);
            let Some(inv) = spd_inverse2(&huu) else {
                return false;
            };
            let gain = -(inv * hux);
            let gain_s = -(inv * gu);
            if k > 0 {
                let hxx = self.h[k].fixed_view::<NX, NX>(0, 0) + a.tr_mul(&pa);
                let gx = self.g[k].fixed_view::<NX, NS>(0, 0) + a.tr_mul(m_next);
                let p = hxx + hux.tr_mul(&gain);
                // Keep P exactly symmetric: rounding otherwise drifts it apart over 50 stages.
                self.p[k] = 0.5 * (p + p.transpose());
                self.m[k] = gx + hux.tr_mul(&gain_s);
            }
            w += gu.tr_mul(&gain_s);
            self.gain[k] = gain;
            self.gain_s[k] = gain_s;
            self.huu_inv[k] = inv;
        }
        // The slacks' Schur complement: their own (diagonal) Hessian plus what the stages contribute.
        let mut schur = w + Matrix3::from_diagonal(&self.s_diag);
        schur = 0.5 * (schur + schur.transpose());
        match cholesky3(&schur) {
            Some(l) => {
                self.schur = l;
                true
            }
            None => false,
        }
    }

    /// One Mehrotra predictor-corrector step at the current gap `gap` over `sides` sides. `false` on a
    /// non-finite direction or a collapsed step.
    fn step(&mut self, qp: &OcpQp, gap: f64, sides: usize, settings: &IpmSettings) -> bool {
        let predictor = self.direction(qp, Rhs::Predictor);
        if !predictor.alpha_max.is_finite() {
            return false;
        }
        let alpha = predictor.alpha_max;
        let mu = gap / sides as f64;
        let mu_aff = (gap + alpha * predictor.s1 + alpha * alpha * predictor.s2) / sides as f64;
        let centering = (mu_aff / mu).clamp(0.0, 1.0).powi(3);
        let corrector = self.direction(qp, Rhs::Corrector(centering * mu));
        if !corrector.alpha_max.is_finite() {
            return false;
        }
        let alpha = (settings.max_step_fraction * corrector.alpha_max).min(1.0);
        if alpha < 1e-12 {
            return false;
        }
        self.update(qp, alpha);
        true
    }

    /// The Newton direction for the right-hand side `rhs`: eliminate `dt` and `dlambda`, solve the
    /// stage-wise system by the Riccati recursion, recover `dt` and `dlambda`.
    fn direction(&mut self, qp: &OcpQp, rhs: Rhs) -> StepInfo {
        let n = self.horizon;
        // r_c per side, rho = (lambda r_t - r_c) / t, and the reduced right-hand side r_d + G' rho.
        let target = match rhs {
            Rhs::Predictor => 0.0,
            Rhs::Corrector(target) => target,
        };
        let corrector = f64::from(u8::from(matches!(rhs, Rhs::Corrector(_))));
        self.rhs_s = self.res_s;
        for f in 0..NS {
            self.rc_s[f] = self.lam_s[f] * self.t_s[f] + corrector * (self.aff_s[f] - target);
            self.rhs_s[f] -= (self.lam_s[f] * self.res_ts[f] - self.rc_s[f]) / self.t_s[f];
        }
        for k in 0..=n {
            let mut acc = [0.0; NXU];
            if k > 0 {
                acc[..NX].copy_from_slice(self.res_x[k].as_slice());
            }
            if k < n {
                acc[NX..].copy_from_slice(self.res_u[k].as_slice());
            }
            let mut acc_s = [0.0; NS];
            let range = self.rows(qp, k);
            for (row, st) in qp.rows(k).iter().zip(&mut self.state[range]) {
                let mut rho = [0.0; 2];
                for side in 0..2 {
                    let rc = st.lam[side] * st.t[side] + corrector * st.mask[side] * (st.aff[side] - target);
                    st.rc[side] = rc;
                    rho[side] = (st.lam[side] * st.res[side] - rc) * st.inv_t[side];
                }
                let net = rho[0] - rho[1];
                for e in 0..NXU {
                    acc[e] += row.coef[e] * net;
                }
                let both = rho[0] + rho[1];
                for f in 0..NS {
                    acc_s[f] -= st.onehot[f] * both;
                }
            }
            self.rhs_s += Vector3::from(acc_s);
            self.rhs_x[k] = Vector6::new(acc[0], acc[1], acc[2], acc[3], acc[4], acc[5]);
            if k < n {
                self.rhs_u[k] = Vector2::new(acc[6], acc[7]);
            }
        }

        // Backward: the value function's gradient p_k and the slacks' linear term.
        self.pvec[n] = self.rhs_x[n];
        let mut w = Vector3::zeros();
        for k in (0..n).rev() {
            let c = &self.res_e[k];
            let v = self.p[k + 1] * c + self.pvec[k + 1];
            let hu = self.rhs_u[k] + qp.b[k].tr_mul(&v);
            self.kff[k] = -(self.huu_inv[k] * hu);
            if k > 0 {
                let hx = self.rhs_x[k] + qp.a[k].tr_mul(&v);
                self.pvec[k] = hx + self.gain[k].tr_mul(&hu);
            }
            w += self.m[k + 1].tr_mul(c) + self.gain_s[k].tr_mul(&hu);
        }
        self.dsigma = -cholesky3_solve(&self.schur, &(self.rhs_s + w));

        // Forward: inputs by the gains, states by the dynamics, multipliers by the value gradients.
        self.dx[0] = Vector6::zeros();
        for k in 0..n {
            let du = self.gain[k] * self.dx[k] + self.kff[k] + self.gain_s[k] * self.dsigma;
            let next = qp.a[k] * self.dx[k] + qp.b[k] * du + self.res_e[k];
            self.dpi[k] = self.p[k + 1] * next + self.pvec[k + 1] + self.m[k + 1] * self.dsigma;
            self.du[k] = du;
            self.dx[k + 1] = next;
        }

        // dt = -r_t - G dz, dlambda = (-r_c - lambda dt) / t; the step to the boundary as the largest
        // ratio -dv / v (no division per side), and the complementarity sums.
        let mut ratio = 1.0_f64;
        let (mut s1, mut s2) = (0.0, 0.0);
        let dsigma: [f64; NS] = self.dsigma.into();
        let predictor = rhs == Rhs::Predictor;
        for k in 0..=n {
            let dz = self.dz(k);
            let (mut stage_ratio, mut stage_s1, mut stage_s2) = (0.0_f64, 0.0, 0.0);
            let range = self.rows(qp, k);
            for (row, st) in qp.rows(k).iter().zip(&mut self.state[range]) {
                let da = dot8(&row.coef, &dz);
                let oh = st.onehot;
                let ds = oh[0] * dsigma[0] + oh[1] * dsigma[1] + oh[2] * dsigma[2];
                let dg = [da - ds, -da - ds];
                let mut dt = [0.0; 2];
                let mut dl = [0.0; 2];
                let mut r = [0.0; 2];
                for side in 0..2 {
                    dt[side] = st.mask[side] * (-st.res[side] - dg[side]);
                    dl[side] = (-st.rc[side] - st.lam[side] * dt[side]) * st.inv_t[side];
                    // Ratios -dv / v (an absent side has dt = dlambda = 0 and 1 / lambda = 0: ratio 0).
                    r[side] = max_plain(-dt[side] * st.inv_t[side], -dl[side] * st.inv_lam[side]);
                    stage_s1 += st.lam[side] * dt[side] + st.t[side] * dl[side];
                    stage_s2 += dt[side] * dl[side];
                }
                st.dt = dt;
                st.dlam = dl;
                if predictor {
                    st.aff = [dt[0] * dl[0], dt[1] * dl[1]];
                }
                stage_ratio = max_plain(stage_ratio, max_plain(r[0], r[1]));
            }
            ratio = max_plain(ratio, stage_ratio);
            s1 += stage_s1;
            s2 += stage_s2;
        }
        self.dt_s = -self.res_ts + self.dsigma;
        for f in 0..NS {
            self.dlam_s[f] = (-self.rc_s[f] - self.lam_s[f] * self.dt_s[f]) / self.t_s[f];
            ratio = ratio
                .max(-self.dt_s[f] / self.t_s[f])
                .max(-self.dlam_s[f] / self.lam_s[f]);
            s1 += self.lam_s[f] * self.dt_s[f] + self.t_s[f] * self.dlam_s[f];
            s2 += self.dt_s[f] * self.dlam_s[f];
            if rhs == Rhs::Predictor {
                self.aff_s[f] = self.dt_s[f] * self.dlam_s[f];
            }
        }
        let finite = ratio.is_finite()
            && self.dsigma.iter().all(|v| v.is_finite())
            && self.dx.iter().all(|v| v.iter().all(|e| e.is_finite()));
        StepInfo {
            alpha_max: if finite { 1.0 / ratio } else { f64::NAN },
            s1,
            s2,
        }
    }

    fn update(&mut self, qp: &OcpQp, alpha: f64) {
        let n = self.horizon;
        for k in 0..n {
            self.x[k + 1] += alpha * self.dx[k + 1];
            self.u[k] += alpha * self.du[k];
            self.pi[k] += alpha * self.dpi[k];
        }
        self.sigma += alpha * self.dsigma;
        for k in 0..=n {
            let range = self.rows(qp, k);
            for st in &mut self.state[range] {
                for side in 0..2 {
                    st.t[side] += alpha * st.dt[side];
                    st.lam[side] += alpha * st.dlam[side];
                }
            }
        }
        self.t_s += alpha * self.dt_s;
        self.lam_s += alpha * self.dlam_s;
    }
}

/// `h += w a a'` over the nonzero coefficients of `row`.
#[inline]
fn add_row_hessian(h: &mut Matrix8, row: &Row, w: f64) {
    for (e1, c1) in row.entries() {
        let wc = w * c1;
        for (e2, c2) in row.entries() {
            h[(e1, e2)] += wc * c2;
        }
    }
}

/// Data norms the tolerances are relative to.
struct Scales {
    gradient: f64,
    equality: f64,
    bounds: f64,
}

impl Scales {
    fn of(qp: &OcpQp) -> Self {
        let n = qp.horizon();
        let mut gradient = qp.slack_linear.amax();
        let mut equality = qp.x0.amax();
        let mut bounds = 0.0_f64;
        for k in 0..=n {
            gradient = gradient.max(qp.gx[k].amax());
            if k < n {
                gradient = gradient.max(qp.gu[k].amax());
                equality = equality.max(qp.c[k].amax());
            }
            for row in qp.rows(k) {
                for b in [row.lower, row.upper] {
                    if b.is_finite() {
                        bounds = bounds.max(b.abs());
                    }
                }
            }
        }
        Self {
            gradient: gradient.max(1.0),
            equality: equality.max(1.0),
            bounds: bounds.max(1.0),
        }
    }
}
