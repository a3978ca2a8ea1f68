//! The controller model of DESIGN section 2 (the paper's eq. 1): a dynamic bicycle model in the road-aligned
//! frame with the rear lateral force from a Fiala tyre driven by the controller's friction value, discretised
//! by forward Euler, with analytic Jacobians of the discrete step.
//!
//! State `x = [s, d, dpsi, psidot, vx, vy]` (m, m, rad, rad/s, m/s, m/s), input `u = [Fyf, Fx]` (N, N).

use nalgebra::{Matrix6, Matrix6x2, Vector2, Vector6};
use serde::{Deserialize, Serialize};

use crate::error::{ConfigError, check};
use crate::math;
use crate::params::VehicleParams;
use crate::tyre::{fiala_tan, fiala_tan_with_derivatives};

/// Lanes of f64 in one 256-bit vector register: the width [`ControllerModel::step_soa`] splits wider steps
/// into.
const GROUP: usize = 4;

/// Vehicle state `[s, d, dpsi, psidot, vx, vy]` in m, m, rad, rad/s, m/s, m/s.
pub type State = Vector6<f64>;
/// Input `[Fyf, Fx]`: front lateral force and total longitudinal force, N.
pub type Input = Vector2<f64>;

/// Indices into [`State`] and [`Input`].
pub mod idx {
    /// Arc length along the reference line, m.
    pub const S: usize = 0;
    /// Lateral offset from the reference line, positive left, m.
    pub const D: usize = 1;
    /// Heading relative to the reference line tangent, rad.
    pub const DPSI: usize = 2;
    /// Yaw rate, rad/s.
    pub const PSIDOT: usize = 3;
    /// Longitudinal velocity in the vehicle frame, m/s.
    pub const VX: usize = 4;
    /// Lateral velocity in the vehicle frame, m/s.
    pub const VY: usize = 5;
    /// Front lateral tyre force, N.
    pub const FYF: usize = 0;
    /// Total longitudinal force, N.
    pub const FX: usize = 1;
}

/// Discretisation of the controller model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Discretization {
    /// Control and prediction step Ts, s. Default 0.1.
    pub ts: f64,
    /// Prediction horizon N, steps. Default 50 (5 s).
    pub horizon: usize,
}

/// Largest horizon any fixed-capacity buffer (candidates, plans, shared-memory payloads) holds, steps.
pub const MAX_HORIZON: usize = 64;

impl Default for Discretization {
    fn default() -> Self {
        Self { ts: 0.1, horizon: 50 }
    }
}

impl Discretization {
    pub fn validate(&self) -> Result<(), ConfigError> {
        check::in_range("ts", self.ts, 1e-3, 1.0)?;
        if self.horizon == 0 || self.horizon > MAX_HORIZON {
            return Err(ConfigError::new(
                "horizon",
                format!("must be in 1..={MAX_HORIZON} steps, got {}", self.horizon),
            ));
        }
        Ok(())
    }
}

/// The forward-Euler step `x+ = x + Ts f(x, u)` linearised at a point: `x+ ~ next + a (x - x0) + b (u - u0)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linearization {
    /// `d x+ / d x = I + Ts df/dx`.
    pub a: Matrix6<f64>,
    /// `d x+ / d u = Ts df/du`.
    pub b: Matrix6x2<f64>,
    /// `x+` at the linearisation point.
    pub next: State,
}

/// The controller model with its constants folded in once, so evaluation on the hot path is a few flops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerModel {
    pub vehicle: VehicleParams,
    /// Step Ts, s.
    pub ts: f64,
    fz_rear: f64,
    /// Fzr / (m g): the rear share of the total longitudinal force under the static-load split.
    rear_share: f64,
}

impl ControllerModel {
    pub fn new(vehicle: VehicleParams, ts: f64) -> Self {
        Self {
            vehicle,
            ts,
            fz_rear: vehicle.fz_rear(),
            rear_share: vehicle.fz_rear() / vehicle.weight(),
        }
    }

    /// Rear lateral force Fyr, N: `fiala(alpha_r; C_ar, sqrt((mu Fzr)^2 - Fxr^2))` with `Fxr = Fx Fzr / (m g)`
    /// and `alpha_r = atan((vy - lr psidot) / max(vx, v_min))`, evaluated on `tan(alpha_r)` directly
    /// ([`fiala_tan`]): the same curve without two transcendental calls on the hot path of every roll-out.
    /// When `|Fxr|` exceeds `mu Fzr` the rear tyre has no lateral capacity left and the force is zero.
    #[inline(always)]
    pub fn rear_lateral_force(&self, x: &State, u: &Input, mu: f64) -> f64 {
        let p = &self.vehicle;
        let tan_alpha_r = (x[idx::VY] - p.lr * x[idx::PSIDOT]) / x[idx::VX].max(p.v_min);
        fiala_tan(
            tan_alpha_r,
            p.cornering_stiffness_rear,
            self.rear_capacity(u[idx::FX], mu),
        )
    }

    /// Lateral capacity left on the rear axle, N, after the longitudinal force `fx` (N) is split by static load.
    #[inline(always)]
    pub fn rear_capacity(&self, fx: f64, mu: f64) -> f64 {
        let fxr = fx * self.rear_share;
        let peak = mu * self.fz_rear;
        (peak * peak - fxr * fxr).max(0.0).sqrt()
    }

    /// Continuous-time dynamics `f_c(x, u)` on a road of local curvature `kappa` (1/m, > 0 left). The
    /// heading's sine and cosine are [`math::sin_cos`]'s, the same bits in every build and every lane.
    #[inline]
    pub fn derivative(&self, x: &State, u: &Input, mu: f64, kappa: f64) -> State {
        let f = self.derivative_soa(
            &x.data.0[0].map(|v| [v]),
            &u.data.0[0].map(|v| [v]),
            mu,
            &[kappa],
            math::sin_cos_lanes,
        );
        State::from(f.map(|v| v[0]))
    }

    /// `f_c` of `L` independent points given component by component (`x[j][i]` is component `j` of lane
    /// `i`), lane by lane the very operations of one point, each quantity of all lanes in turn and without
    /// branches, so that the compiler computes the lanes in vector instructions.
    /// [`ControllerModel::derivative`] is its one-lane case, so every lane is bit for bit the scalar result.
    #[inline(always)]
    fn derivative_soa<const L: usize>(
        &self,
        x: &[[f64; L]; 6],
        u: &[[f64; L]; 2],
        mu: f64,
        kappa: &[f64; L],
        sin_cos_lanes: impl Fn([f64; L]) -> ([f64; L], [f64; L]),
    ) -> [[f64; L]; 6] {
        let p = &self.vehicle;
        let (d, dpsi, r, vx, vy) = (
            &x[idx::D],
            &x[idx::DPSI],
            &x[idx::PSIDOT],
            &x[idx::VX],
            &x[idx::VY],
        );
        let (fyf, fx) = (&u[idx::FYF], &u[idx::FX]);
        let (sin, cos) = sin_cos_lanes(*dpsi);
        let sdot = math::each::<L>(|i| (vx[i] * cos[i] - vy[i] * sin[i]) / (1.0 - d[i] * kappa[i]));
        // the rear tyre: `rear_lateral_force`, step by step
        let tan_alpha_r = math::each::<L>(|i| (vy[i] - p.lr * r[i]) / vx[i].max(p.v_min));
        let capacity = math::each::<L>(|i| self.rear_capacity(fx[i], mu));
        let fyr = math::each::<L>(|i| fiala_tan(tan_alpha_r[i], p.cornering_stiffness_rear, capacity[i]));
        [
            sdot,
            math::each::<L>(|i| vx[i] * sin[i] + vy[i] * cos[i]),
            math::each::<L>(|i| r[i] - kappa[i] * sdot[i]),
            math::each::<L>(|i| (p.lf * fyf[i] - p.lr * fyr[i]) / p.yaw_inertia),
            math::each::<L>(|i| fx[i] / p.mass),
            math::each::<L>(|i| (fyf[i] + fyr[i]) / p.mass - vx[i] * r[i]),
        ]
    }

    /// The longitudinal speed after one step from speed `vx` (m/s) under the longitudinal force `fx` (N):
    /// `vx + Ts Fx / m`, bit for bit the `VX` component of [`ControllerModel::step`] (which does not depend
    /// on the rest of the state), so a caller can tell what the step will do before taking it.
    #[inline(always)]
    pub fn speed_after(&self, vx: f64, fx: f64) -> f64 {
        vx + self.ts * (fx / self.vehicle.mass)
    }

    /// One forward-Euler step `x + Ts f_c(x, u)`.
    #[inline]
    pub fn step(&self, x: &State, u: &Input, mu: f64, kappa: f64) -> State {
        x + self.ts * self.derivative(x, u, mu, kappa)
    }

    /// [`ControllerModel::step`] of `L` independent states at once (the sampler's interleaved roll-outs):
    /// lane `i` is `step(&x[i], &u[i], mu, kappa[i])` bit for bit, the same operations on the same
    /// values, each quantity of all lanes in vector instructions. See [`ControllerModel::step_soa`] for the
    /// states given component by component, which saves the regrouping.
    #[inline]
    pub fn step_lanes<const L: usize>(
        &self,
        x: &[State; L],
        u: &[Input; L],
        mu: f64,
        kappa: &[f64; L],
    ) -> [State; L] {
        let xs: [[f64; L]; 6] = std::array::from_fn(|j| std::array::from_fn(|i| x[i][j]));
        let us: [[f64; L]; 2] = std::array::from_fn(|j| std::array::from_fn(|i| u[i][j]));
        let next = self.step_soa(&xs, &us, mu, kappa);
        std::array::from_fn(|i| State::from_fn(|j, _| next[j][i]))
    }

    /// [`ControllerModel::step`] of `L` independent states given component by component: `x[j][i]` is
    /// component `j` (`idx::S` ...) of lane `i`, likewise `u` and the result. Lane `i` is bit for bit
    /// `step` of that lane (`x_j + Ts f_j`, the same operations as the scalar step).
    #[inline(always)]
    pub fn step_soa<const L: usize>(
        &self,
        x: &[[f64; L]; 6],
        u: &[[f64; L]; 2],
        mu: f64,
        kappa: &[f64; L],
    ) -> [[f64; L]; 6] {
        let f = if L > GROUP && L.is_multiple_of(GROUP) {
            // Wider than one 256-bit register: the derivative in groups of four lanes, each with the
            // sine and cosine inlined. Left to itself, the compiler put half of the 8-lane derivative
            // in scalar instructions (docs/PERFORMANCE.md: the AVX2 roll-out 1.58 -> 1.15 ms per tick).
            let mut f = [[0.0; L]; 6];
            for first in (0..L).step_by(GROUP) {
                let x: [[f64; GROUP]; 6] = std::array::from_fn(|j| std::array::from_fn(|i| x[j][first + i]));
                let u: [[f64; GROUP]; 2] = std::array::from_fn(|j| std::array::from_fn(|i| u[j][first + i]));
                let kappa: [f64; GROUP] = std::array::from_fn(|i| kappa[first + i]);
                let part = self.derivative_soa(&x, &u, mu, &kappa, math::sin_cos_lanes_inlined);
                for (whole, part) in f.iter_mut().zip(&part) {
                    whole[first..first + GROUP].copy_from_slice(part);
                }
            }
            f
        } else {
            self.derivative_soa(x, u, mu, kappa, math::sin_cos_lanes)
        };
        std::array::from_fn(|j| math::each::<L>(|i| x[j][i] + self.ts * f[j][i]))
    }

    /// The Euler step and its analytic Jacobians at `(x, u)`. The curvature is piecewise constant along the
    /// road, so its derivative with respect to `s` is zero wherever it is defined.
    pub fn linearize(&self, x: &State, u: &Input, mu: f64, kappa: f64) -> Linearization {
        let p = &self.vehicle;
        let (d, dpsi, r, vx, vy) = (x[idx::D], x[idx::DPSI], x[idx::PSIDOT], x[idx::VX], x[idx::VY]);
        let (fyf, fx) = (u[idx::FYF], u[idx::FX]);
        let (sin, cos) = math::sin_cos(dpsi);
        let den = 1.0 - d * kappa;
        let along = vx * cos - vy * sin;
        let sdot = along / den;

        // Rear tyre on q = tan(alpha_r) = (vy - lr r) / max(vx, v_min).
        let vx_c = vx.max(p.v_min);
        let q = (vy - p.lr * r) / vx_c;
        let dq_dvx = if vx > p.v_min { -q / vx_c } else { 0.0 };
        let fxr = fx * self.rear_share;
        let peak = mu * self.fz_rear;
        let cap2 = peak * peak - fxr * fxr;
        let (fmax_r, dfmax_dfx) = if cap2 > 0.0 {
            let fmax = cap2.sqrt();
            (fmax, -fxr * self.rear_share / fmax)
        } else {
            (0.0, 0.0)
        };
        let (fyr, dfyr_dq, dfyr_dfmax) = fiala_tan_with_derivatives(q, p.cornering_stiffness_rear, fmax_r);
        let dfyr_dvy = dfyr_dq / vx_c;
        let dfyr_dr = -dfyr_dq * p.lr / vx_c;
        let dfyr_dvx = dfyr_dq * dq_dvx;
        let dfyr_dfx = dfyr_dfmax * dfmax_dfx;

        let mut jx = Matrix6::<f64>::zeros();
        // sdot
        let dsdot = [
            0.0,
            along * kappa / (den * den),
            (-vx * sin - vy * cos) / den,
            0.0,
            cos / den,
            -sin / den,
        ];
        for (j, v) in dsdot.iter().enumerate() {
            jx[(idx::S, j)] = *v;
            // dpsidot = psidot - kappa sdot
            jx[(idx::DPSI, j)] = -kappa * v;
        }
        jx[(idx::DPSI, idx::PSIDOT)] += 1.0;
        // ddot
        jx[(idx::D, idx::DPSI)] = vx * cos - vy * sin;
        jx[(idx::D, idx::VX)] = sin;
        jx[(idx::D, idx::VY)] = cos;
        // psiddot
        let iz = p.yaw_inertia;
        jx[(idx::PSIDOT, idx::PSIDOT)] = -p.lr * dfyr_dr / iz;
        jx[(idx::PSIDOT, idx::VX)] = -p.lr * dfyr_dvx / iz;
        jx[(idx::PSIDOT, idx::VY)] = -p.lr * dfyr_dvy / iz;
        // vydot
        let m = p.mass;
        jx[(idx::VY, idx::PSIDOT)] = dfyr_dr / m - vx;
        jx[(idx::VY, idx::VX)] = dfyr_dvx / m - r;
        jx[(idx::VY, idx::VY)] = dfyr_dvy / m;

        let mut ju = Matrix6x2::<f64>::zeros();
        ju[(idx::PSIDOT, idx::FYF)] = p.lf / iz;
        ju[(idx::PSIDOT, idx::FX)] = -p.lr * dfyr_dfx / iz;
        ju[(idx::VX, idx::FX)] = 1.0 / m;
        ju[(idx::VY, idx::FYF)] = 1.0 / m;
        ju[(idx::VY, idx::FX)] = dfyr_dfx / m;

        let xdot = State::new(
            sdot,
            vx * sin + vy * cos,
            r - kappa * sdot,
            (p.lf * fyf - p.lr * fyr) / iz,
            fx / m,
            (fyf + fyr) / m - vx * r,
        );
        Linearization {
            a: Matrix6::identity() + self.ts * jx,
            b: self.ts * ju,
            next: x + self.ts * xdot,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn model() -> ControllerModel {
        ControllerModel::new(VehicleParams::default(), 0.1)
    }

    /// Random states over the operating envelope; a third of them are pushed near or past the rear
    /// sliding limit, some with large sideslip, some at low speed around v_min.
    fn random_point(rng: &mut ChaCha8Rng, m: &ControllerModel) -> (State, Input, f64, f64) {
        let p = &m.vehicle;
        let mu = rng.random_range(0.3..1.2);
        let kappa = [0.0, 0.01, -0.025, 0.025][rng.random_range(0..4)];
        let vx = match rng.random_range(0..4) {
            0 => rng.random_range(1.2..3.0),
            _ => rng.random_range(3.0..25.0),
        };
        let r = rng.random_range(-0.6..0.6);
        let fx = rng.random_range(-0.9..0.9) * mu * p.weight();
        let vy = match rng.random_range(0..3) {
            // near the sliding limit of the rear tyre
            0 => {
                let fmax = m.rear_capacity(fx, mu);
                let alpha_sl = (3.0 * fmax / p.cornering_stiffness_rear).atan();
                let alpha =
                    alpha_sl * rng.random_range(0.9..0.999) * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                alpha.tan() * vx + p.lr * r
            }
            // large sideslip (sliding)
            1 => rng.random_range(-0.4..0.4) * vx,
            _ => rng.random_range(-1.0..1.0),
        };
        let x = State::new(
            rng.random_range(0.0..100.0),
            rng.random_range(-3.0..3.0),
            rng.random_range(-0.5..0.5),
            r,
            vx,
            vy,
        );
        let u = Input::new(rng.random_range(-8000.0..8000.0), fx);
        (x, u, mu, kappa)
    }

    #[test]
    fn jacobians_match_central_finite_differences() {
        let m = model();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut checked = 0;
        for _ in 0..3000 {
            let (x, u, mu, kappa) = random_point(&mut rng, &m);
            let lin = m.linearize(&x, &u, mu, kappa);
            assert!((lin.next - m.step(&x, &u, mu, kappa)).norm() == 0.0);
            // Central differences are only meaningful where the model is smooth on both sides of the
            // probe: skip points within a probe step of a kink (sliding limit, vx = v_min, zero capacity).
            let p = &m.vehicle;
            let alpha_r = ((x[5] - p.lr * x[3]) / x[4].max(p.v_min)).atan();
            let fmax = m.rear_capacity(u[1], mu);
            let alpha_sl = (3.0 * fmax / p.cornering_stiffness_rear).atan();
            if (alpha_r.abs() - alpha_sl).abs() < 1e-4 || (x[4] - p.v_min).abs() < 1e-3 || fmax < 1.0 {
                continue;
            }
            for j in 0..6 {
                let h = 1e-6 * (1.0 + x[j].abs());
                let mut xp = x;
                let mut xm = x;
                xp[j] += h;
                xm[j] -= h;
                let fd = (m.step(&xp, &u, mu, kappa) - m.step(&xm, &u, mu, kappa)) / (2.0 * h);
                for i in 0..6 {
                    let an = lin.a[(i, j)];
                    assert!(
                        (an - fd[i]).abs() <= 1e-6 * (1.0 + an.abs()),
                        "A[{i},{j}] analytic {an} vs fd {} at x {x:?} u {u:?} mu {mu} kappa {kappa}",
                        fd[i]
                    );
                }
            }
            for j in 0..2 {
                let h = 1e-4 * (1.0 + u[j].abs());
                let mut up = u;
                let mut um = u;
                up[j] += h;
                um[j] -= h;
                let fd = (m.step(&x, &up, mu, kappa) - m.step(&x, &um, mu, kappa)) / (2.0 * h);
                for i in 0..6 {
                    let an = lin.b[(i, j)];
                    assert!(
                        (an - fd[i]).abs() <= 1e-6 * (1e-4 + an.abs()) + 1e-12,
                        "B[{i},{j}] analytic {an} vs fd {} at x {x:?} u {u:?} mu {mu}",
                        fd[i]
                    );
                }
            }
            checked += 1;
        }
        assert!(checked > 2000, "only {checked} points were away from kinks");
    }

    #[test]
    fn the_step_of_lanes_is_the_scalar_step_bit_for_bit() {
        let m = model();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..2000 {
            let points: [(State, Input, f64, f64); 4] = std::array::from_fn(|_| random_point(&mut rng, &m));
            // one friction value per call, as the sampler has; curvatures per lane
            let mu = points[0].2;
            let x = points.map(|p| p.0);
            let u = points.map(|p| p.1);
            let kappa = points.map(|p| p.3);
            let lanes = m.step_lanes(&x, &u, mu, &kappa);
            for i in 0..4 {
                let scalar = m.step(&x[i], &u[i], mu, kappa[i]);
                assert!(
                    (0..6).all(|j| lanes[i][j].to_bits() == scalar[j].to_bits()),
                    "lane {i}: {:?} vs {scalar:?}",
                    lanes[i]
                );
            }
            for i in 0..4 {
                let vx = m.speed_after(x[i][idx::VX], u[i][idx::FX]);
                assert_eq!(vx.to_bits(), lanes[i][idx::VX].to_bits());
            }
            let two = m.step_lanes(&[x[0], x[1]], &[u[0], u[1]], mu, &[kappa[0], kappa[1]]);
            assert_eq!([two[0], two[1]], [lanes[0], lanes[1]]);
            // eight lanes take the grouped path (two groups of four, the sine and cosine inlined)
            let more: [(State, Input, f64, f64); 4] = std::array::from_fn(|_| random_point(&mut rng, &m));
            let x8: [State; 8] = std::array::from_fn(|i| if i < 4 { x[i] } else { more[i - 4].0 });
            let u8: [Input; 8] = std::array::from_fn(|i| if i < 4 { u[i] } else { more[i - 4].1 });
            let kappa8: [f64; 8] = std::array::from_fn(|i| if i < 4 { kappa[i] } else { more[i - 4].3 });
            let eight = m.step_lanes(&x8, &u8, mu, &kappa8);
            for i in 0..8 {
                let scalar = m.step(&x8[i], &u8[i], mu, kappa8[i]);
                assert!(
                    (0..6).all(|j| eight[i][j].to_bits() == scalar[j].to_bits()),
                    "lane {i} of 8: {:?} vs {scalar:?}",
                    eight[i]
                );
            }
        }
    }

    #[test]
    fn straight_running_is_an_equilibrium_of_the_lateral_dynamics() {
        let m = model();
        let x = State::new(0.0, 0.0, 0.0, 0.0, 15.0, 0.0);
        let xdot = m.derivative(&x, &Input::zeros(), 0.8, 0.0);
        assert_eq!(xdot, State::new(15.0, 0.0, 0.0, 0.0, 0.0, 0.0));
    }
}
