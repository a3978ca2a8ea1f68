//! The lateral tracking law that turns a candidate's lateral reference into front forces.
//!
//! ## The difficulty: the Euler-discretised rear axle
//!
//! Write `z = vy - lr psidot` for the lateral velocity of the rear axle. One forward-Euler step of the
//! controller model gives
//! `z+ = z + Ts (c2 Fyr(z) + c1 Fyf - vx psidot)`, `psidot+ = psidot + Ts (lf Fyf - lr Fyr(z)) / Iz`,
//! with `c2 = 1/m + lr^2/Iz`, `c1 = 1/m - lf lr/Iz` and `Fyr(z) ~ -C_ar z / max(vx, v_min)`. In continuous
//! time `z` is a fast, stable mode (time constant `vx / (c2 C_ar)`, 3-50 ms); at `Ts = 0.1 s` its Euler
//! factor `1 - Ts c2 C_ar / vx` drops below -1 under about 14 m/s with the default vehicle (-27 at a
//! standstill), and the discrete yaw/sideslip block as a whole is unstable below about 11 m/s. (It is
//! again, mildly, above about 25 m/s, where the lightly damped yaw oscillation's Euler factor passes 1;
//! the law's feedback covers that.) And the front force hardly reaches it: `m lf lr / Iz = 0.985`, so `c1` is 1.5 % of `1/m`.
//! Any fixed linear gain that keeps this mode bounded at low speed is large (1e6 N per m/s below 3 m/s)
//! and only works for the tyre slope it was designed for: a speed-scheduled LQR, and a finite-horizon LQ
//! tracking law with preview along the speed profile, were both tried; with a rear tyre slope 10 % below
//! its cornering stiffness (a quarter of its capacity in use, common under braking on a wet road) their
//! closed loops are unstable below 7 m/s, and most candidates braking through that range chattered between
//! the command limits.
//!
//! ## The law
//!
//! It uses what a fixed gain cannot: the exact rear force. `Fyr` depends on the state and `Fx` but not on
//! `Fyf`, so one step is affine in `Fyf`, and the next one nearly so (through `Fyr(z+)`, linearised with the
//! tyre's actual slope at the predicted slip). Each step plans two front forces `(F_k, F_k+1)` so that two
//! steps ahead
//! - the rear-axle slip is at its quasi-static value `z* = -vx vc psidot_des / (c2 C_ar)` for the desired
//!   yaw rate (this is what keeps the unstable mode bounded), and
//! - the yaw rate has closed a share `yaw_rate_share` of its error to `psidot_des`,
//!
//! and applies `F_k` (receding horizon). The desired yaw rate comes from an outer loop on the path:
//! `a_des = d''_ref(t_k+1) - vx' sin(dpsi) + 2 zeta w (d'_ref - d') + w^2 (d_ref - d)` and
//! `psidot_des = kappa vx (1 + kappa d) + a_des / vx`, with `w = path_frequency` and `vx'` the speed
//! profile's acceleration over the step (the part of `d''` that braking or driving gives at a heading needs
//! no yaw). Below `fade_speed` the
//! path terms fade out (`w` and `1/vx` scale with `vx / fade_speed`): at a standstill the vehicle cannot
//! follow a path, and the law then only brings yaw rate and rear-axle slip to rest.
//!
//! The law only shapes the inputs: the states are always the model's own roll-out of them, so its
//! approximations (small angles in `d'`, the rear tyre evaluated on `tan(alpha) = z / vc` directly, the
//! next step's `Fx` taken equal to this one's) cost tracking accuracy, never consistency.

use model::math::{each, larger, sign_of, smaller};
use model::{ControllerModel, Input, State, idx};
use nalgebra::{Matrix4, Vector4};

use crate::config::TrackingConfig;

/// Indices of the lateral states `[d, dpsi, psidot, vy]` in the vehicle state.
const LATERAL: [usize; 4] = [idx::D, idx::DPSI, idx::PSIDOT, idx::VY];

/// The lateral reference of step k: offset and rate at `t_k` (m, m/s) and the acceleration at `t_k+1`
/// (m/s^2). The acceleration is taken one step ahead because the front force planned at step k changes
/// the yaw rate from step k + 1 on; without the lead the car trails the reference by about a step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LateralReference {
    pub d: f64,
    pub d_dot: f64,
    pub d_ddot_ahead: f64,
}

/// The tracking law with the vehicle's constants folded in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingLaw {
    ts: f64,
    lr: f64,
    iz: f64,
    /// Rear cornering stiffness C_ar, N/rad.
    c_rear: f64,
    v_min: f64,
    /// `1/m + lr^2/Iz`, 1/kg.
    c2: f64,
    /// `Ts lf / Iz`: yaw-rate change per N of front force over one step, 1/(N s).
    beta: f64,
    /// `Ts (1/m - lf lr/Iz)`: rear-slip change per N of front force over one step, s/kg.
    gamma: f64,
    /// `Ts lr / Iz`.
    ts_lr_per_iz: f64,
    /// Lower bound of the two-step system's determinant (its value at 0.01 m/s with a sliding rear tyre).
    min_determinant: f64,
    /// `1 / fade_speed`, s/m.
    inv_fade_speed: f64,
    /// `Ts beta^2`: the two-step system's determinant per m/s of speed.
    det_per_speed: f64,
    /// `gamma (k gamma + Ts c2 beta)`: its part per unit of (negative) rear slope.
    det_per_slope: f64,
    /// `1 / (c2 C_ar)`, kg rad/N.
    inv_c2_c_rear: f64,
    config: TrackingConfig,
}

impl TrackingLaw {
    pub fn new(model: &ControllerModel, config: &TrackingConfig) -> Self {
        let p = &model.vehicle;
        let ts = model.ts;
        let beta = ts * p.lf / p.yaw_inertia;
        Self {
            ts,
            lr: p.lr,
            iz: p.yaw_inertia,
            c_rear: p.cornering_stiffness_rear,
            v_min: p.v_min,
            c2: 1.0 / p.mass + p.lr * p.lr / p.yaw_inertia,
            beta,
            gamma: ts * (1.0 / p.mass - p.lf * p.lr / p.yaw_inertia),
            ts_lr_per_iz: ts * p.lr / p.yaw_inertia,
            min_determinant: ts * 0.01 * beta * beta,
            inv_fade_speed: 1.0 / config.fade_speed,
            det_per_speed: ts * beta * beta,
            det_per_slope: {
                let gamma = ts * (1.0 / p.mass - p.lf * p.lr / p.yaw_inertia);
                let c2 = 1.0 / p.mass + p.lr * p.lr / p.yaw_inertia;
                gamma * (ts * p.lr / p.yaw_inertia * gamma + ts * c2 * beta)
            },
            inv_c2_c_rear: 1.0 / ((1.0 / p.mass + p.lr * p.lr / p.yaw_inertia) * p.cornering_stiffness_rear),
            config: *config,
        }
    }

    /// Front lateral force `Fyf` (N) for state `x`, this step's longitudinal force `fx` (N), the speed the
    /// speed profile sets for the next step `vx_next` (m/s), the lateral reference of this step, the road
    /// curvature `kappa` (1/m) and the rear axle's lateral capacity under `fx` (`rear_capacity`, N). Limited
    /// to `max_front_force`. The one-lane case of [`TrackingLaw::front_force_lanes`].
    #[inline]
    pub fn front_force(
        &self,
        x: &State,
        vx_next: f64,
        reference: &LateralReference,
        kappa: f64,
        rear_capacity: f64,
    ) -> f64 {
        let x = x.data.0[0].map(|v| [v]);
        self.front_force_lanes(&x, &[vx_next], &[*reference], &[kappa], &[rear_capacity])[0]
    }

    /// [`TrackingLaw::front_force`] of `L` independent candidates, lane `i` from the `i`-th of each argument
    /// (the states component by component: `x[j][i]` is component `j` of lane `i`).
    /// Each quantity is computed for all lanes in turn, in straight-line code (selects, no branches), so
    /// that the compiler puts the lanes into vector instructions; every lane does the operations of a lone
    /// candidate, so the result is bit for bit the one-lane result.
    #[inline(always)]
    pub fn front_force_lanes<const L: usize>(
        &self,
        x: &[[f64; L]; 6],
        vx_next: &[f64; L],
        reference: &[LateralReference; L],
        kappa: &[f64; L],
        rear_capacity: &[f64; L],
    ) -> [f64; L] {
        let ts = self.ts;
        let cfg = &self.config;
        let (d, dpsi, r, vx, vy) = (
            &x[idx::D],
            &x[idx::DPSI],
            &x[idx::PSIDOT],
            &x[idx::VX],
            &x[idx::VY],
        );
        let speed = each::<L>(|i| vx[i].max(0.0));

        // Free response of this step (Fyf = 0), with the rear force the model will use. Divisions are
        // few and shared: each step of a roll-out waits for the one before, so latency is what counts.
        let rear = each_axle::<L>(|i| RearAxle::new(rear_capacity[i], self.c_rear));
        let inv_vc0 = each::<L>(|i| 1.0 / larger(vx[i], self.v_min));
        let z0 = each::<L>(|i| vy[i] - self.lr * r[i]);
        let (y0, _) = RearAxle::force_lanes(&rear, &each::<L>(|i| z0[i] * inv_vc0[i]));
        let r1 = each::<L>(|i| r[i] - self.ts_lr_per_iz * y0[i]);
        let z1 = each::<L>(|i| z0[i] + ts * (self.c2 * y0[i] - vx[i] * r[i]));
        // The next step's rear force and slope at the predicted slip (same Fx assumed).
        let vc1 = each::<L>(|i| larger(vx_next[i], self.v_min));
        let inv_vc1 = each::<L>(|i| 1.0 / vc1[i]);
        let (y1, dy_dq) = RearAxle::force_lanes(&rear, &each::<L>(|i| z1[i] * inv_vc1[i]));
        let slope = each::<L>(|i| dy_dq[i] * inv_vc1[i]);

        // Outer loop: the yaw rate that makes the lateral offset follow the reference.
        let w = each::<L>(|i| cfg.path_frequency * (speed[i] * self.inv_fade_speed).min(1.0));
        let s = each::<L>(|i| small_angle_sin_cos(dpsi[i]).0);
        let c = each::<L>(|i| small_angle_sin_cos(dpsi[i]).1);
        let d_dot = each::<L>(|i| speed[i] * s[i] + vy[i] * c[i]);
        // The lateral acceleration the path needs, less the part the speed change itself gives at this
        // heading (`d'' = vx' sin(dpsi) + vx cos(dpsi) dpsi' + ...`): braking while heading off the line
        // bends the path towards it without any yaw. Left to the yaw rate, that part made every candidate of
        // one tick of the dry-curve run (7 m/s, 0.22 rad, braking at the polygon's vertex) start with 9-16 kN
        // of front force (1-3 kN with it), and none was feasible.
        let longitudinal_accel = each::<L>(|i| (vx_next[i] - vx[i]) / ts);
        let lateral_accel = each::<L>(|i| {
            let reference = &reference[i];
            reference.d_ddot_ahead - longitudinal_accel[i] * s[i]
                + 2.0 * cfg.path_damping * w[i] * (reference.d_dot - d_dot[i])
                + w[i] * w[i] * (reference.d - d[i])
        });
        // 1 / max(speed, fade_speed), from the reciprocal already taken when it is the same number
        let inv_v_eff = each::<L>(|i| {
            if speed[i] >= cfg.fade_speed && speed[i] >= self.v_min {
                inv_vc0[i]
            } else {
                self.inv_fade_speed
            }
        });
        let yaw_rate_des = each::<L>(|i| {
            kappa[i] * speed[i] * (1.0 + kappa[i] * d[i])
                + lateral_accel[i] * speed[i] * inv_v_eff[i] * inv_v_eff[i]
        });
        let slip_des = each::<L>(|i| -vx_next[i].max(0.0) * vc1[i] * yaw_rate_des[i] * self.inv_c2_c_rear);
        let yaw_rate_target = each::<L>(|i| r[i] + cfg.yaw_rate_share * (yaw_rate_des[i] - r[i]));

        // Two-step plan (F, G): yaw rate and rear slip two steps ahead are linear in (F, G),
        //   [beta - k S gamma,                 beta ] [F]   [r_t - r1 + k y1              ]
        //   [gamma (1 + Ts c2 S) - Ts v1 beta, gamma] [G] = [z* - z1 - Ts (c2 y1 - v1 r1)]
        // with k = Ts lr / Iz and S the rear slope; by Cramer's rule F = (gamma rhs_r - beta rhs_z) / det,
        // det = Ts v1 beta^2 - S gamma (k gamma + Ts c2 beta) > 0 (S <= 0).
        let rhs_r = each::<L>(|i| yaw_rate_target[i] - r1[i] + self.ts_lr_per_iz * y1[i]);
        let rhs_z = each::<L>(|i| slip_des[i] - (z1[i] + ts * (self.c2 * y1[i] - vx_next[i] * r1[i])));
        let det = each::<L>(|i| {
            larger(
                self.det_per_speed * vx_next[i] - self.det_per_slope * slope[i],
                self.min_determinant,
            )
        });
        each::<L>(|i| {
            let force = (self.gamma * rhs_r[i] - self.beta * rhs_z[i]) / det[i];
            smaller(larger(force, -cfg.max_front_force), cfg.max_front_force)
        })
    }

    pub fn config(&self) -> &TrackingConfig {
        &self.config
    }
}

/// The rear axle's Fiala tyre at a given lateral capacity, evaluated on `q = tan(alpha_r)` directly.
#[derive(Debug, Clone, Copy)]
struct RearAxle {
    capacity: f64,
    /// `C_ar / (3 Fmax)`: `1 / q_sl`, where the tyre starts to slide at `|q| = q_sl`.
    inv_q_sl: f64,
    c_rear: f64,
}

impl RearAxle {
    #[inline(always)]
    fn new(capacity: f64, c_rear: f64) -> Self {
        let inv_q_sl = if capacity > 0.0 {
            c_rear / (3.0 * capacity)
        } else {
            0.0
        };
        Self {
            capacity,
            inv_q_sl,
            c_rear,
        }
    }

    /// The force (N) and its slope with respect to `q` (N) of each lane:
    /// `-sign(q) Fmax (1 - (1 - |q|/q_sl)^3)` below `q_sl = 3 Fmax / C`, `-sign(q) Fmax` above. Without
    /// branches (both values computed, one selected: the value a branch would give), so the lanes vectorise.
    #[inline(always)]
    fn force_lanes<const L: usize>(axles: &[RearAxle; L], q: &[f64; L]) -> ([f64; L], [f64; L]) {
        let rest = each::<L>(|i| 1.0 - q[i].abs() * axles[i].inv_q_sl);
        let force = each::<L>(|i| {
            let axle = &axles[i];
            let force = if rest[i] > 0.0 {
                -sign_of(q[i]) * axle.capacity * (1.0 - rest[i] * rest[i] * rest[i])
            } else {
                -sign_of(q[i]) * axle.capacity
            };
            if axle.capacity <= 0.0 { 0.0 } else { force }
        });
        let slope = each::<L>(|i| {
            let axle = &axles[i];
            let slope = if rest[i] > 0.0 {
                -axle.c_rear * rest[i] * rest[i]
            } else {
                0.0
            };
            if axle.capacity <= 0.0 { 0.0 } else { slope }
        });
        (force, slope)
    }

    /// One lane of [`RearAxle::force_lanes`].
    #[cfg(test)]
    fn force(&self, q: f64) -> (f64, f64) {
        let (force, slope) = Self::force_lanes(&[*self], &[q]);
        (force[0], slope[0])
    }
}

/// `[f(0), .., f(L - 1)]` for the rear axles of `L` lanes.
#[inline(always)]
fn each_axle<const L: usize>(f: impl Fn(usize) -> RearAxle) -> [RearAxle; L] {
    std::array::from_fn(f)
}

/// `(sin, cos)` to third and second order: the law's kinematics are small-angle anyway.
#[inline(always)]
fn small_angle_sin_cos(a: f64) -> (f64, f64) {
    let a2 = a * a;
    (a * (1.0 - a2 / 6.0), 1.0 - 0.5 * a2)
}

/// The Euler-discretised lateral model `(A, B)` at straight running at speed `vx` (m/s), states
/// `[d, dpsi, psidot, vy]`, input `Fyf`, from [`ControllerModel::linearize`].
pub fn lateral_model(model: &ControllerModel, vx: f64) -> (Matrix4<f64>, Vector4<f64>) {
    let x = State::new(0.0, 0.0, 0.0, 0.0, vx, 0.0);
    // Friction does not enter the linearisation at zero slip (the Fiala slope there is the cornering
    // stiffness), so any positive value gives the same matrices.
    let lin = model.linearize(&x, &Input::zeros(), 1.0, 0.0);
    let a = Matrix4::from_fn(|i, j| lin.a[(LATERAL[i], LATERAL[j])]);
    let b = Vector4::from_fn(|i, _| lin.b[(LATERAL[i], idx::FYF)]);
    (a, b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::{VehicleParams, tyre};

    fn model() -> ControllerModel {
        ControllerModel::new(VehicleParams::default(), 0.1)
    }

    fn spectral_radius(m: &Matrix4<f64>) -> f64 {
        m.complex_eigenvalues()
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max)
    }

    // The law as it was written before it was laid out across lanes (branches, one candidate at a time):
    // the lane layout must not have changed a single bit of it.
    fn branchy_force(axle: &RearAxle, q: f64) -> (f64, f64) {
        if axle.capacity <= 0.0 {
            return (0.0, 0.0);
        }
        let rest = 1.0 - q.abs() * axle.inv_q_sl;
        if rest > 0.0 {
            let force = -q.signum() * axle.capacity * (1.0 - rest * rest * rest);
            (force, -axle.c_rear * rest * rest)
        } else {
            (-q.signum() * axle.capacity, 0.0)
        }
    }

    fn front_force_branchy(
        law: &TrackingLaw,
        x: &State,
        vx_next: f64,
        reference: &LateralReference,
        kappa: f64,
        rear_capacity: f64,
    ) -> f64 {
        let ts = law.ts;
        let cfg = &law.config;
        let (d, dpsi, r, vx, vy) = (x[idx::D], x[idx::DPSI], x[idx::PSIDOT], x[idx::VX], x[idx::VY]);
        let speed = vx.max(0.0);

        // Free response of this step (Fyf = 0), with the rear force the model will use. Divisions are
        // few and shared: each step of a roll-out waits for the one before, so latency is what counts.
        let rear = RearAxle::new(rear_capacity, law.c_rear);
        let inv_vc0 = 1.0 / vx.max(law.v_min);
        let z0 = vy - law.lr * r;
        let (y0, _) = branchy_force(&rear, z0 * inv_vc0);
        let r1 = r - law.ts_lr_per_iz * y0;
        let z1 = z0 + ts * (law.c2 * y0 - vx * r);
        // The next step's rear force and slope at the predicted slip (same Fx assumed).
        let vc1 = vx_next.max(law.v_min);
        let inv_vc1 = 1.0 / vc1;
        let (y1, dy_dq) = branchy_force(&rear, z1 * inv_vc1);
        let slope = dy_dq * inv_vc1;

        // Outer loop: the yaw rate that makes the lateral offset follow the reference.
        let fade = (speed * law.inv_fade_speed).min(1.0);
        let w = cfg.path_frequency * fade;
        let (s, c) = small_angle_sin_cos(dpsi);
        let d_dot = speed * s + vy * c;
        // The lateral acceleration the path needs, less the part the speed change itself gives at this
        // heading (`d'' = vx' sin(dpsi) + vx cos(dpsi) dpsi' + ...`): braking while heading off the line
        // bends the path towards it without any yaw. Left to the yaw rate, that part made every candidate of
        // one tick of the dry-curve run (7 m/s, 0.22 rad, braking at the polygon's vertex) start with 9-16 kN
        // of front force (1-3 kN with it), and none was feasible.
        let longitudinal_accel = (vx_next - vx) / ts;
        let lateral_accel = reference.d_ddot_ahead - longitudinal_accel * s
            + 2.0 * cfg.path_damping * w * (reference.d_dot - d_dot)
            + w * w * (reference.d - d);
        // 1 / max(speed, fade_speed), from the reciprocal already taken when it is the same number
        let inv_v_eff = if speed >= cfg.fade_speed && speed >= law.v_min {
            inv_vc0
        } else {
            law.inv_fade_speed
        };
        let yaw_rate_des = kappa * speed * (1.0 + kappa * d) + lateral_accel * speed * inv_v_eff * inv_v_eff;
        let slip_des = -vx_next.max(0.0) * vc1 * yaw_rate_des * law.inv_c2_c_rear;
        let yaw_rate_target = r + cfg.yaw_rate_share * (yaw_rate_des - r);

        // Two-step plan (F, G): yaw rate and rear slip two steps ahead are linear in (F, G),
        //   [beta - k S gamma,                 beta ] [F]   [r_t - r1 + k y1              ]
        //   [gamma (1 + Ts c2 S) - Ts v1 beta, gamma] [G] = [z* - z1 - Ts (c2 y1 - v1 r1)]
        // with k = Ts lr / Iz and S the rear slope; by Cramer's rule F = (gamma rhs_r - beta rhs_z) / det,
        // det = Ts v1 beta^2 - S gamma (k gamma + Ts c2 beta) > 0 (S <= 0).
        let rhs_r = yaw_rate_target - r1 + law.ts_lr_per_iz * y1;
        let rhs_z = slip_des - (z1 + ts * (law.c2 * y1 - vx_next * r1));
        let det = (law.det_per_speed * vx_next - law.det_per_slope * slope).max(law.min_determinant);
        let force = (law.gamma * rhs_r - law.beta * rhs_z) / det;
        force.clamp(-cfg.max_front_force, cfg.max_front_force)
    }

    #[test]
    fn the_law_across_lanes_is_the_law_of_one_candidate_bit_for_bit() {
        use rand::{Rng, SeedableRng};
        let m = model();
        let law = TrackingLaw::new(&m, &TrackingConfig::default());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        for _ in 0..5000 {
            let mu = rng.random_range(0.3..1.0);
            let args: [(State, f64, LateralReference, f64, f64); 4] = std::array::from_fn(|_| {
                let vx = rng.random_range(-0.5..25.0);
                let x = State::new(
                    rng.random_range(0.0..50.0),
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-0.5..0.5),
                    rng.random_range(-0.8..0.8),
                    vx,
                    rng.random_range(-3.0..3.0),
                );
                let vx_next = (vx + rng.random_range(-1.0..0.2)).max(0.0);
                let reference = LateralReference {
                    d: rng.random_range(-3.0..3.0),
                    d_dot: rng.random_range(-3.0..3.0),
                    d_ddot_ahead: rng.random_range(-5.0..5.0),
                };
                // sometimes no lateral capacity left at all
                let fx = rng.random_range(-1.2..0.3) * mu * m.vehicle.weight();
                (
                    x,
                    vx_next,
                    reference,
                    [0.0, 0.01, -0.025][rng.random_range(0..3)],
                    m.rear_capacity(fx, mu),
                )
            });
            let states = args.map(|a| a.0);
            let lanes = law.front_force_lanes(
                &std::array::from_fn(|j| std::array::from_fn(|i| states[i][j])),
                &args.map(|a| a.1),
                &args.map(|a| a.2),
                &args.map(|a| a.3),
                &args.map(|a| a.4),
            );
            for (i, (x, vx_next, reference, kappa, capacity)) in args.iter().enumerate() {
                let one = law.front_force(x, *vx_next, reference, *kappa, *capacity);
                let before = front_force_branchy(&law, x, *vx_next, reference, *kappa, *capacity);
                assert_eq!(lanes[i].to_bits(), one.to_bits(), "lane {i}");
                assert_eq!(one.to_bits(), before.to_bits(), "{x:?}");
            }
        }
    }

    /// The premise of the law: the discrete lateral model is unstable at low speed and stable at speed.
    #[test]
    fn the_euler_lateral_model_is_unstable_at_low_speed() {
        let m = model();
        let slip_block = |vx: f64| {
            let (a, _) = lateral_model(&m, vx);
            Matrix4::from_fn(|i, j| if i >= 2 && j >= 2 { a[(i, j)] } else { 0.0 })
        };
        assert!(spectral_radius(&slip_block(0.0)) > 20.0);
        assert!(spectral_radius(&slip_block(5.0)) > 3.0);
        let threshold = (1..400)
            .map(|i| 0.1 * f64::from(i))
            .find(|&v| spectral_radius(&slip_block(v)) < 1.0)
            .expect("stable at some speed");
        assert!((6.0..=14.0).contains(&threshold), "stable from {threshold} m/s");
        assert!(spectral_radius(&slip_block(20.0)) < 1.0);
    }

    #[test]
    fn the_rear_force_on_tan_alpha_is_the_models_fiala() {
        let m = model();
        let c = m.vehicle.cornering_stiffness_rear;
        for capacity in [0.0, 500.0, 3400.0, 6200.0] {
            let rear = RearAxle::new(capacity, c);
            for i in -100..=100 {
                let alpha = 0.002 * f64::from(i);
                let (force, slope) = rear.force(alpha.tan());
                let (want, dalpha, _) = tyre::fiala_with_derivatives(alpha, c, capacity);
                assert!(
                    (force - want).abs() <= 1e-9 * (1.0 + want.abs()),
                    "{alpha}: {force} vs {want}"
                );
                // dF/dq = dF/dalpha * cos^2(alpha)
                let want_slope = dalpha * alpha.cos().powi(2);
                assert!((slope - want_slope).abs() <= 1e-6 * (1.0 + want_slope.abs()));
            }
        }
    }

    /// At a standstill with a residual yaw rate (the car pivoting about its rear axle, as it does when it
    /// stops in a turn) and a small rear-axle slip, the law brings both to rest with small forces, rather
    /// than leaving the car turning on the spot or letting the unstable slip mode grow. (A slip much larger
    /// than this cannot be held at a standstill by any admissible force: the Euler factor there is -27 and a
    /// front force moves the slip by only 1e-6 m/s per N over a step.)
    #[test]
    fn a_stopped_car_stops_turning() {
        let m = model();
        let law = TrackingLaw::new(&m, &TrackingConfig::default());
        let mu = 0.55;
        let mut x = State::new(20.0, 0.5, 0.05, 0.03, 0.0, 0.03 * 1.42 + 1e-5);
        let hold = LateralReference {
            d: 0.5,
            ..LateralReference::default()
        };
        let mut largest = 0.0f64;
        for _ in 0..50 {
            let capacity = m.rear_capacity(0.0, mu);
            let fyf = law.front_force(&x, 0.0, &hold, 0.0, capacity);
            largest = largest.max(fyf.abs());
            x = m.step(&x, &Input::new(fyf, 0.0), mu, 0.0);
        }
        assert!(x[idx::PSIDOT].abs() < 1e-4 && x[idx::VY].abs() < 1e-4, "{x:?}");
        assert!(largest < 1_000.0, "largest front force {largest} N");
    }

    /// Braking while heading off the line bends the path towards it without any yaw (`d'' = vx' sin(dpsi)`
    /// on a straight road): a reference that asks exactly that lateral acceleration needs no more front force
    /// than holding a straight path at constant speed. Without the term the law asked the yaw rate for it: at
    /// 7.2 m/s, 0.2 rad and 0.95 g, 1.1 kN more in this one step.
    #[test]
    fn the_lateral_acceleration_braking_gives_at_a_heading_needs_no_yaw() {
        let m = model();
        let law = TrackingLaw::new(&m, &TrackingConfig::default());
        let mu = 0.95;
        let (vx, dpsi, decel) = (7.2, -0.2_f64, 0.95 * 9.81);
        let x = State::new(10.0, -1.0, dpsi, 0.0, vx, 0.0);
        let d_dot = vx * dpsi.sin();
        let vx_next = vx - decel * m.ts;
        let braking = LateralReference {
            d: -1.0,
            d_dot,
            d_ddot_ahead: -decel * dpsi.sin(),
        };
        let fx = m.vehicle.mass * (vx_next - vx) / m.ts;
        let with_braking = law.front_force(&x, vx_next, &braking, 0.0, m.rear_capacity(fx, mu));
        let coasting = LateralReference {
            d: -1.0,
            d_dot,
            d_ddot_ahead: 0.0,
        };
        let without = law.front_force(&x, vx, &coasting, 0.0, m.rear_capacity(0.0, mu));
        assert!(
            (with_braking - without).abs() < 300.0,
            "braking {with_braking} N against coasting {without} N"
        );
    }
}
