//! The cost J of DESIGN section 4, shared by the checker (ranking), the optimizer (QP objective) and the
//! closed-loop metric J_cl.
//!
//! `J(X) = sum_{k<N} (e_k' Q e_k + u_k' R u_k) + e_N' Qf e_N`, `e_k = x_k - x_ref`,
//! `x_ref = [s_0, 0, 0, 0, 0, 0]` with `s_0` where the critical situation was detected.
//!
//! The weights are diagonal. They are chosen so that a typical emergency stop gives J_cl of order 1-10, as
//! in the paper: stopping from 15 m/s in about 3 s accumulates roughly sum vx^2 ~ 2000 (m/s)^2 and
//! sum (s - s_0)^2 ~ 7000 m^2 over 30 ticks, so `q_vx = 1e-3` and `q_s = 1e-4` put each near 1, while a
//! 2 m evasive offset held for 2 s costs about 0.8 with `q_d = 1e-2`. Forces are weighted lightly
//! (`1e-9` per N^2 lateral, `1e-10` per N^2 longitudinal) so that using the tyres fully is cheap compared
//! with being slow or far from the stop. These weights were fixed before any strategy was compared.

use serde::{Deserialize, Serialize};

use crate::dynamics::{Input, State};
use crate::error::{ConfigError, check};

/// Diagonal weights of J and of the slack penalty.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CostWeights {
    /// Stage weights on `[s - s_0, d, dpsi, psidot, vx, vy]` in 1/m^2, 1/m^2, 1/rad^2, s^2/rad^2, s^2/m^2, s^2/m^2.
    pub q: [f64; 6],
    /// Terminal weights, same units as `q`.
    pub qf: [f64; 6],
    /// Input weights on `[Fyf, Fx]`, 1/N^2.
    pub r: [f64; 2],
    /// Quadratic slack weights beta on `[sigma_s, sigma_d, sigma_vx]`, 1/m^2, 1/m^2, s^2/m^2.
    pub slack_quadratic: [f64; 3],
    /// Linear slack weights on `[sigma_s, sigma_d, sigma_vx]` (an exact-penalty term), 1/m, 1/m, s/m.
    pub slack_linear: [f64; 3],
}

impl Default for CostWeights {
    fn default() -> Self {
        Self {
            q: [1e-4, 1e-2, 1e-1, 1e-2, 1e-3, 1e-2],
            qf: [1e-3, 1e-1, 1.0, 1e-1, 1e-2, 1e-1],
            r: [1e-9, 1e-10],
            slack_quadratic: [1e3, 1e3, 1e3],
            slack_linear: [1e2, 1e2, 1e2],
        }
    }
}

impl CostWeights {
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (name, values) in [
            ("q", &self.q[..]),
            ("qf", &self.qf[..]),
            ("r", &self.r[..]),
            ("slack_quadratic", &self.slack_quadratic[..]),
            ("slack_linear", &self.slack_linear[..]),
        ] {
            for (i, v) in values.iter().enumerate() {
                check::non_negative(&format!("{name}[{i}]"), *v)?;
            }
        }
        for (i, v) in self.r.iter().enumerate() {
            check::positive(&format!("r[{i}]"), *v)?;
        }
        Ok(())
    }

    /// Stage cost `e' Q e + u' R u` with `e = x - [s_ref, 0, ...]`.
    #[inline]
    pub fn stage(&self, x: &State, u: &Input, s_ref: f64) -> f64 {
        self.state_term(&self.q, x, s_ref) + self.r[0] * u[0] * u[0] + self.r[1] * u[1] * u[1]
    }

    /// Terminal cost `e' Qf e`.
    #[inline]
    pub fn terminal(&self, x: &State, s_ref: f64) -> f64 {
        self.state_term(&self.qf, x, s_ref)
    }

    /// Slack penalty `sigma' beta sigma` as it enters J_cl (the linear term only shapes the QP).
    #[inline]
    pub fn slack_penalty(&self, sigma: &[f64; 3]) -> f64 {
        (0..3)
            .map(|i| self.slack_quadratic[i] * sigma[i] * sigma[i])
            .sum()
    }

    #[inline]
    fn state_term(&self, w: &[f64; 6], x: &State, s_ref: f64) -> f64 {
        let e0 = x[0] - s_ref;
        let mut j = w[0] * e0 * e0;
        for i in 1..6 {
            j += w[i] * x[i] * x[i];
        }
        j
    }

    /// J of a trajectory given as `states[0..=n]` and `inputs[0..n]`.
    pub fn trajectory(&self, states: &[State], inputs: &[Input], s_ref: f64) -> f64 {
        debug_assert_eq!(states.len(), inputs.len() + 1);
        let running: f64 = states
            .iter()
            .zip(inputs)
            .map(|(x, u)| self.stage(x, u, s_ref))
            .sum();
        running + self.terminal(&states[inputs.len()], s_ref)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cost_is_zero_at_rest_at_the_reference() {
        let w = CostWeights::default();
        let x = State::new(12.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        assert_eq!(w.stage(&x, &Input::zeros(), 12.0), 0.0);
        assert_eq!(w.terminal(&x, 12.0), 0.0);
    }

    #[test]
    fn trajectory_sums_stages_and_terminal() {
        let w = CostWeights::default();
        let states = [
            State::new(0.0, 1.0, 0.0, 0.0, 10.0, 0.0),
            State::new(1.0, 1.0, 0.0, 0.0, 9.0, 0.0),
        ];
        let inputs = [Input::new(100.0, -1000.0)];
        let expect = 1e-2 + 1e-3 * 100.0 + 1e-9 * 1e4 + 1e-10 * 1e6 + (1e-3 + 1e-1 + 1e-2 * 81.0);
        assert!((w.trajectory(&states, &inputs, 0.0) - expect).abs() < 1e-12);
    }

    #[test]
    fn negative_weights_are_refused_with_the_field_named() {
        let mut w = CostWeights::default();
        w.q[4] = -1.0;
        assert_eq!(w.validate().unwrap_err().field, "q[4]");
        w = CostWeights::default();
        w.r[1] = 0.0;
        assert_eq!(w.validate().unwrap_err().field, "r[1]");
    }
}
