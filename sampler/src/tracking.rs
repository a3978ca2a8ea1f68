//! The lateral tracking law: a discrete LQR on the Euler-linearised lateral dynamics of the controller
//! model, gain-scheduled over the longitudinal speed.
//!
//! Why discrete and why scheduled: forward Euler at `Ts = 0.1 s` turns the rear tyre's stable continuous
//! lateral mode into an unstable discrete one at low speed (the factor `1 - Ts C_ar / (m vx)` drops below -1
//! under about 6 m/s with the default vehicle). A law designed in continuous time, or a pure feed-forward,
//! then makes braking candidates chatter at the rear tyre's saturation. The Riccati equation is solved on
//! the discrete model `A = I + Ts df/dx`, `B = Ts df/dFyf` itself (taken from
//! [`ControllerModel::linearize`] at straight running), so the closed loop is stable for the model the
//! candidates are rolled out with, at every speed of the grid.

use model::{ConfigError, ControllerModel, Input, State, idx};
use nalgebra::{Matrix4, RowVector4, Vector4};

use crate::config::TrackingConfig;

/// Indices of the lateral states `[d, dpsi, psidot, vy]` in the vehicle state.
const LATERAL: [usize; 4] = [idx::D, idx::DPSI, idx::PSIDOT, idx::VY];

/// LQR gains `K(vx)` on a uniform speed grid; `Fyf = Fyf_ff - K(vx) e`.
#[derive(Debug, Clone, PartialEq)]
pub struct GainSchedule {
    /// Spacing of the grid, m/s.
    step: f64,
    /// Gains at `vx = i step`, N/m, N/rad, N s/rad, N s/m.
    gains: Vec<[f64; 4]>,
}

/// Riccati iterations per grid point. At low speed the rear-axle slip mode is nearly uncontrollable by the
/// front force (see [`GainSchedule`]), so `P` is large and the iteration stalls at a rounding floor of about
/// 1e-7 relative instead of reaching machine precision; the design is accepted at [`ACCEPTED_CHANGE`] and
/// then checked for closed-loop stability.
const RICCATI_ITERATIONS: usize = 5_000;
/// Relative change of `P` per iteration below which the iteration has settled.
const SETTLED_CHANGE: f64 = 1e-13;
/// Relative change of `P` accepted when the iteration stalls at its rounding floor.
const ACCEPTED_CHANGE: f64 = 1e-5;

impl GainSchedule {
    /// Solve the discrete Riccati equation at every grid speed.
    pub fn new(model: &ControllerModel, config: &TrackingConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        let points = (config.schedule_max_speed / config.schedule_step).ceil() as usize + 1;
        let mut gains = Vec::with_capacity(points);
        for i in 0..points {
            let vx = i as f64 * config.schedule_step;
            let k = lqr_gain(model, config, vx).ok_or_else(|| {
                ConfigError::new(
                    "tracking.state_weights",
                    format!("the lateral Riccati equation did not converge at vx = {vx} m/s"),
                )
            })?;
            gains.push(k);
        }
        Ok(Self {
            step: config.schedule_step,
            gains,
        })
    }

    /// Gains at speed `vx` (m/s), interpolated linearly, held at the ends of the grid.
    #[inline]
    pub fn at(&self, vx: f64) -> [f64; 4] {
        let last = self.gains.len() - 1;
        // `f64::max` maps NaN to 0, so a NaN speed gets the standstill gains, never an out-of-range index.
        let pos = (vx / self.step).max(0.0);
        if pos >= last as f64 {
            return self.gains[last];
        }
        let i = pos as usize;
        let w = pos - i as f64;
        let (a, b) = (&self.gains[i], &self.gains[i + 1]);
        [
            a[0] + w * (b[0] - a[0]),
            a[1] + w * (b[1] - a[1]),
            a[2] + w * (b[2] - a[2]),
            a[3] + w * (b[3] - a[3]),
        ]
    }

    /// Speeds of the grid points, m/s, with their gains.
    pub fn points(&self) -> impl Iterator<Item = (f64, [f64; 4])> + '_ {
        self.gains
            .iter()
            .enumerate()
            .map(|(i, k)| (i as f64 * self.step, *k))
    }
}

/// The Euler-discretised lateral model `(A, B)` at straight running at speed `vx` (m/s), states
/// `[d, dpsi, psidot, vy]`, input `Fyf`.
pub fn lateral_model(model: &ControllerModel, vx: f64) -> (Matrix4<f64>, Vector4<f64>) {
    let x = State::new(0.0, 0.0, 0.0, 0.0, vx, 0.0);
    // Friction does not enter the linearisation at zero slip (the Fiala slope there is the cornering
    // stiffness), so any positive value gives the same matrices.
    let lin = model.linearize(&x, &Input::zeros(), 1.0, 0.0);
    let a = Matrix4::from_fn(|i, j| lin.a[(LATERAL[i], LATERAL[j])]);
    let b = Vector4::from_fn(|i, _| lin.b[(LATERAL[i], idx::FYF)]);
    (a, b)
}

/// State weights at speed `vx`: position and heading fade out below the fade speed.
pub fn state_weights(config: &TrackingConfig, vx: f64) -> [f64; 4] {
    let fade = (vx / config.fade_speed).clamp(0.0, 1.0);
    let f2 = fade * fade;
    let q = config.state_weights;
    [q[0] * f2, q[1] * f2, q[2], q[3]]
}

/// The infinite-horizon discrete LQR gain at speed `vx`, or `None` when the Riccati iteration does not
/// settle or its gain does not stabilise the discrete model (an unstabilisable design).
fn lqr_gain(model: &ControllerModel, config: &TrackingConfig, vx: f64) -> Option<[f64; 4]> {
    let (a, b) = lateral_model(model, vx);
    let q = Matrix4::from_diagonal(&Vector4::from(state_weights(config, vx)));
    let r = config.input_weight;
    let gain = |p: &Matrix4<f64>| -> RowVector4<f64> {
        let pb = p * b;
        // K = (r + B'PB)^-1 B'PA
        (pb.transpose() * a) / (r + b.dot(&pb))
    };
    let mut p = q;
    let mut change = f64::INFINITY;
    for _ in 0..RICCATI_ITERATIONS {
        let k = gain(&p);
        // Joseph form: P = Q + K'rK + (A - BK)' P (A - BK), symmetric and positive by construction.
        let closed = a - b * k;
        let next = q + k.transpose() * r * k + closed.transpose() * p * closed;
        let next = 0.5 * (next + next.transpose());
        change = (next - p).abs().max() / next.abs().max().max(f64::MIN_POSITIVE);
        p = next;
        if !change.is_finite() {
            return None;
        }
        if change <= SETTLED_CHANGE {
            break;
        }
    }
    if change > ACCEPTED_CHANGE {
        return None;
    }
    let k = gain(&p);
    // At a standstill position and heading carry no weight and the law has no authority over them: they
    // keep their eigenvalue 1. Everywhere else the closed loop must be strictly stable.
    let bound = if vx > 0.0 { 1.0 - 1e-9 } else { 1.0 + 1e-9 };
    if spectral_radius(&(a - b * k)) > bound {
        return None;
    }
    Some([k[0], k[1], k[2], k[3]])
}

/// Largest eigenvalue magnitude of a 4x4 matrix.
pub fn spectral_radius(m: &Matrix4<f64>) -> f64 {
    m.complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::VehicleParams;

    fn model() -> ControllerModel {
        ControllerModel::new(VehicleParams::default(), 0.1)
    }

    #[test]
    fn the_open_loop_euler_model_is_unstable_at_low_speed() {
        let (a, _) = lateral_model(&model(), 3.0);
        assert!(spectral_radius(&a) > 1.5, "{}", spectral_radius(&a));
    }

    #[test]
    fn the_closed_loop_is_stable_at_every_grid_speed() {
        let m = model();
        let config = TrackingConfig::default();
        let schedule = GainSchedule::new(&m, &config).expect("the default design converges");
        for (vx, k) in schedule.points() {
            let (a, b) = lateral_model(&m, vx);
            let closed = a - b * RowVector4::from(k);
            let rho = spectral_radius(&closed);
            if vx == 0.0 {
                // At a standstill position and heading have no weight and no authority: they are the
                // marginal modes (eigenvalue 1) the law leaves alone, and the law must not act on them.
                assert_eq!((k[0], k[1]), (0.0, 0.0));
                assert!(rho <= 1.0 + 1e-9, "vx {vx}: {rho}");
                let damped = Matrix4::from_fn(|i, j| if i >= 2 && j >= 2 { closed[(i, j)] } else { 0.0 });
                assert!(
                    spectral_radius(&damped) < 0.99,
                    "yaw and sideslip are damped at a standstill"
                );
            } else {
                assert!(rho < 1.0 - 1e-6, "vx {vx}: spectral radius {rho}");
            }
        }
    }

    #[test]
    fn interpolation_hits_the_grid_and_holds_at_the_ends() {
        let m = model();
        let config = TrackingConfig::default();
        let schedule = GainSchedule::new(&m, &config).unwrap();
        let pts: Vec<_> = schedule.points().collect();
        assert_eq!(schedule.at(pts[8].0), pts[8].1);
        let mid = schedule.at(0.5 * (pts[8].0 + pts[9].0));
        for ((m, a), b) in mid.iter().zip(pts[8].1).zip(pts[9].1) {
            assert!((m - 0.5 * (a + b)).abs() <= 1e-9 * (1.0 + m.abs()));
        }
        assert_eq!(schedule.at(1e6), pts.last().unwrap().1);
        assert_eq!(schedule.at(-3.0), pts[0].1);
        assert_eq!(schedule.at(f64::NAN), pts[0].1);
    }
}
