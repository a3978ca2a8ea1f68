//! The road-aligned (Frenet) initial state of the sampler and the lateral quintic of the paper's
//! two-point boundary value problem.

use model::{ControllerModel, Input, State, idx};

/// `[s, d, sdot, ddot, sddot, dddot]` of the vehicle's centre of mass: m, m, m/s, m/s, m/s^2, m/s^2.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrenetState {
    /// Arc length, m.
    pub s: f64,
    /// Lateral offset, m.
    pub d: f64,
    /// Rate of arc length, m/s.
    pub s_dot: f64,
    /// Lateral rate, m/s.
    pub d_dot: f64,
    /// Rate of `s_dot`, m/s^2.
    pub s_ddot: f64,
    /// Lateral acceleration along the road normal, m/s^2.
    pub d_ddot: f64,
}

impl FrenetState {
    /// From the vehicle state `x` and the input `u` applied last (N), on a road of local curvature `kappa`
    /// (1/m) with friction `mu`. The rates are the model's own (`sdot`, `ddot` of [`ControllerModel::derivative`])
    /// and the accelerations their exact time derivatives along the model's flow:
    /// `dddot = vxdot sin dpsi + vx cos dpsi dpsidot + vydot cos dpsi - vy sin dpsi dpsidot` and
    /// `sddot = (d/dt (vx cos dpsi - vy sin dpsi) + sdot kappa ddot) / (1 - d kappa)`.
    pub fn from_vehicle(model: &ControllerModel, x: &State, u: &Input, mu: f64, kappa: f64) -> Self {
        let f = model.derivative(x, u, mu, kappa);
        let (d, dpsi, vx, vy) = (x[idx::D], x[idx::DPSI], x[idx::VX], x[idx::VY]);
        let (sin, cos) = dpsi.sin_cos();
        let (s_dot, d_dot, dpsi_dot, vx_dot, vy_dot) =
            (f[idx::S], f[idx::D], f[idx::DPSI], f[idx::VX], f[idx::VY]);
        let along_dot = vx_dot * cos - vx * sin * dpsi_dot - vy_dot * sin - vy * cos * dpsi_dot;
        let d_ddot = vx_dot * sin + vx * cos * dpsi_dot + vy_dot * cos - vy * sin * dpsi_dot;
        let s_ddot = (along_dot + s_dot * kappa * d_dot) / (1.0 - d * kappa);
        Self {
            s: x[idx::S],
            d,
            s_dot,
            d_dot,
            s_ddot,
            d_ddot,
        }
    }
}

/// `d(t) = a0 + a1 t + .. + a5 t^5` on `[0, T]` from `(d0, d0', d0'')` to `(d_T, 0, 0)`, held at `d_T` after T.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LateralQuintic {
    /// Coefficients `a0..a5`, m/s^i.
    pub coefficients: [f64; 6],
    /// Manoeuvre duration T, s.
    pub duration: f64,
    /// Target offset d_T, m.
    pub target: f64,
}

impl LateralQuintic {
    /// The closed-form solution of the paper's 6x6 boundary value system. With the free part
    /// `p(t) = d0 + d0' t + d0''/2 t^2` the remaining coefficients follow from the mismatch at T of position
    /// `e0 = d_T - p(T)`, rate `e1 = -p'(T)` and acceleration `e2 = -p''(T)`.
    pub fn new(d0: f64, d0_dot: f64, d0_ddot: f64, target: f64, duration: f64) -> Self {
        let t = duration;
        let (a0, a1, a2) = (d0, d0_dot, 0.5 * d0_ddot);
        let e0 = target - (a0 + a1 * t + a2 * t * t);
        let e1 = -(a1 + 2.0 * a2 * t);
        let e2 = -2.0 * a2;
        let t2 = t * t;
        let t3 = t2 * t;
        let a3 = (10.0 * e0 - 4.0 * e1 * t + 0.5 * e2 * t2) / t3;
        let a4 = (-15.0 * e0 + 7.0 * e1 * t - e2 * t2) / (t3 * t);
        let a5 = (6.0 * e0 - 3.0 * e1 * t + 0.5 * e2 * t2) / (t3 * t2);
        Self {
            coefficients: [a0, a1, a2, a3, a4, a5],
            duration,
            target,
        }
    }

    /// `(d, d', d'', d''')` at time `t` (s) in m, m/s, m/s^2, m/s^3.
    #[inline]
    pub fn evaluate(&self, t: f64) -> [f64; 4] {
        if t >= self.duration {
            return [self.target, 0.0, 0.0, 0.0];
        }
        let [a0, a1, a2, a3, a4, a5] = self.coefficients;
        let d = a0 + t * (a1 + t * (a2 + t * (a3 + t * (a4 + t * a5))));
        let d1 = a1 + t * (2.0 * a2 + t * (3.0 * a3 + t * (4.0 * a4 + t * 5.0 * a5)));
        let d2 = 2.0 * a2 + t * (6.0 * a3 + t * (12.0 * a4 + t * 20.0 * a5));
        let d3 = 6.0 * a3 + t * (24.0 * a4 + t * 60.0 * a5);
        [d, d1, d2, d3]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::VehicleParams;
    use nalgebra::{Matrix6, Vector6};

    #[test]
    fn quintic_solves_the_papers_boundary_value_system() {
        for &(d0, v0, a0, target, t) in &[
            (0.0, 0.0, 0.0, 2.5, 1.5),
            (0.7, -1.2, 0.8, -2.48, 2.5),
            (-1.0, 0.3, -2.0, 1.0, 4.5),
            (2.0, 0.0, 0.0, 2.0, 3.5),
        ] {
            let q = LateralQuintic::new(d0, v0, a0, target, t);
            let m = Matrix6::from_row_slice(&[
                1.0,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0, //
                0.0,
                1.0,
                0.0,
                0.0,
                0.0,
                0.0, //
                0.0,
                0.0,
                2.0,
                0.0,
                0.0,
                0.0, //
                1.0,
                t,
                t * t,
                t.powi(3),
                t.powi(4),
                t.powi(5), //
                0.0,
                1.0,
                2.0 * t,
                3.0 * t * t,
                4.0 * t.powi(3),
                5.0 * t.powi(4), //
                0.0,
                0.0,
                2.0,
                6.0 * t,
                12.0 * t * t,
                20.0 * t.powi(3),
            ]);
            let rhs = Vector6::new(d0, v0, a0, target, 0.0, 0.0);
            let solved = m
                .lu()
                .solve(&rhs)
                .expect("the boundary value system is regular for T > 0");
            for i in 0..6 {
                assert!(
                    (q.coefficients[i] - solved[i]).abs() <= 1e-9 * (1.0 + solved[i].abs()),
                    "a{i}: {} vs {}",
                    q.coefficients[i],
                    solved[i]
                );
            }
            let [d, d1, d2, d3] = q.evaluate(0.0);
            assert_eq!((d, d1, d2), (d0, v0, a0));
            assert!((d3 - 6.0 * solved[3]).abs() <= 1e-9 * (1.0 + d3.abs()));
            let [d, d1, d2, _] = q.evaluate(t * (1.0 - 1e-12));
            assert!((d - target).abs() < 1e-9 && d1.abs() < 1e-9 && d2.abs() < 1e-8);
            assert_eq!(q.evaluate(t + 1.0), [target, 0.0, 0.0, 0.0]);
        }
    }

    #[test]
    fn frenet_accelerations_are_the_time_derivatives_of_the_rates() {
        let model = ControllerModel::new(VehicleParams::default(), 0.1);
        let x = State::new(5.0, 0.8, 0.05, 0.12, 14.0, 0.3);
        let u = Input::new(1800.0, -4000.0);
        let (mu, kappa) = (0.8, 0.01);
        let fr = FrenetState::from_vehicle(&model, &x, &u, mu, kappa);
        // central difference of (sdot, ddot) along the continuous flow
        let h = 1e-6;
        let xdot = model.derivative(&x, &u, mu, kappa);
        let rates = |y: &State| {
            let f = model.derivative(y, &u, mu, kappa);
            (f[idx::S], f[idx::D])
        };
        let (sp, dp) = rates(&(x + h * xdot));
        let (sm, dm) = rates(&(x - h * xdot));
        assert!((fr.s_ddot - (sp - sm) / (2.0 * h)).abs() < 1e-5, "{}", fr.s_ddot);
        assert!((fr.d_ddot - (dp - dm) / (2.0 * h)).abs() < 1e-5, "{}", fr.d_ddot);
        assert_eq!((fr.s, fr.d), (5.0, 0.8));
        assert_eq!((fr.s_dot, fr.d_dot), (xdot[idx::S], xdot[idx::D]));
    }
}
