//! The adaptive input set `U(mu) = U1(mu) ∩ U2 = {u : H u <= h}` of DESIGN section 3.
//!
//! With `Fx` split over the axles by static load, the front friction circle is exactly the ellipse
//! `(Fyf / (mu Fzf))^2 + (Fx / (mu m g))^2 <= 1`. `U1(mu)` is the polygon inscribed in it with `n` vertices
//! at the angles `2 pi i / n`, so that for `n` divisible by 4 the pure-braking and pure-cornering extremes are
//! vertices. `U2` is the actuator box. Every row is scaled to a unit normal, so `H u - h` is a distance in N.

use serde::{Deserialize, Serialize};

use crate::dynamics::{Input, idx};
use crate::error::ConfigError;
use crate::params::{ActuatorLimits, VehicleParams};
#[cfg(feature = "zero-copy")]
use crate::zero_copy::ZeroCopySend;

/// Largest number of facets of the inscribed friction polygon.
pub const MAX_FRICTION_FACETS: usize = 64;
/// Rows of the actuator box U2.
pub const BOX_ROWS: usize = 4;
/// Largest number of rows of `H`.
pub const MAX_POLYTOPE_ROWS: usize = MAX_FRICTION_FACETS + BOX_ROWS;

/// `U(mu)` as `H u <= h`, fixed capacity so it can travel in shared memory. The first `friction_rows` rows
/// are the facets of U1(mu), the next [`BOX_ROWS`] rows the actuator box U2; rows past `rows()` are zero.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "zero-copy", derive(ZeroCopySend))]
pub struct InputPolytope {
    /// Friction coefficient the polytope was computed for.
    pub mu: f64,
    /// Semi-axis of the friction ellipse along Fyf, `mu Fzf`, N.
    pub semi_axis_fyf: f64,
    /// Semi-axis of the friction ellipse along Fx, `mu m g`, N.
    pub semi_axis_fx: f64,
    /// Number of facets of U1(mu).
    pub friction_rows: u32,
    _pad: u32,
    /// Unit outward normals `[n_Fyf, n_Fx]` of each row.
    pub normals: [[f64; 2]; MAX_POLYTOPE_ROWS],
    /// Offsets `h`, N.
    pub offsets: [f64; MAX_POLYTOPE_ROWS],
}

/// Where an input sits with respect to `U(mu)`: the largest signed distance past a friction facet and past
/// the actuator box, N. Values <= 0 mean inside.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputViolation {
    pub friction: f64,
    pub actuator: f64,
}

impl InputViolation {
    pub fn worst(&self) -> f64 {
        self.friction.max(self.actuator)
    }
}

/// How the polytope is built.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PolytopeConfig {
    /// Number of vertices (and facets) of the polygon inscribed in the friction ellipse. Default 16.
    pub n_facets: usize,
}

impl Default for PolytopeConfig {
    fn default() -> Self {
        Self { n_facets: 16 }
    }
}

impl PolytopeConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.n_facets < 4 || self.n_facets > MAX_FRICTION_FACETS {
            return Err(ConfigError::new(
                "n_facets",
                format!("must be in 4..={MAX_FRICTION_FACETS}, got {}", self.n_facets),
            ));
        }
        Ok(())
    }
}

impl InputPolytope {
    /// `U(mu)` for the given vehicle and actuator limits. `n_facets` must be in `4..=MAX_FRICTION_FACETS`
    /// and `mu` positive (both are validated with the configuration that supplies them).
    pub fn new(vehicle: &VehicleParams, limits: &ActuatorLimits, mu: f64, n_facets: usize) -> Self {
        let n = n_facets.clamp(4, MAX_FRICTION_FACETS);
        let a = mu * vehicle.fz_front();
        let b = mu * vehicle.weight();
        let mut normals = [[0.0; 2]; MAX_POLYTOPE_ROWS];
        let mut offsets = [0.0; MAX_POLYTOPE_ROWS];
        let vertex = |i: usize| {
            let theta = std::f64::consts::TAU * i as f64 / n as f64;
            [a * theta.cos(), b * theta.sin()]
        };
        for i in 0..n {
            let v0 = vertex(i);
            let v1 = vertex(i + 1);
            // Counter-clockwise edge; its right-hand normal points out of the polygon.
            let (ex, ey) = (v1[0] - v0[0], v1[1] - v0[1]);
            let len = ex.hypot(ey);
            let nrm = [ey / len, -ex / len];
            normals[i] = nrm;
            offsets[i] = nrm[0] * v0[0] + nrm[1] * v0[1];
        }
        let boxes = [
            ([1.0, 0.0], limits.max_front_lateral_force),
            ([-1.0, 0.0], limits.max_front_lateral_force),
            ([0.0, 1.0], limits.max_drive_force),
            ([0.0, -1.0], limits.max_brake_force),
        ];
        for (k, (nrm, off)) in boxes.into_iter().enumerate() {
            normals[n + k] = nrm;
            offsets[n + k] = off;
        }
        Self {
            mu,
            semi_axis_fyf: a,
            semi_axis_fx: b,
            friction_rows: n as u32,
            _pad: 0,
            normals,
            offsets,
        }
    }

    /// Number of rows of `H`.
    pub fn rows(&self) -> usize {
        self.friction_rows as usize + BOX_ROWS
    }

    /// Row `i` as `(normal, offset)`.
    pub fn row(&self, i: usize) -> ([f64; 2], f64) {
        (self.normals[i], self.offsets[i])
    }

    /// The i-th vertex of U1(mu), `[Fyf, Fx]`, N.
    pub fn friction_vertex(&self, i: usize) -> [f64; 2] {
        let theta = std::f64::consts::TAU * i as f64 / f64::from(self.friction_rows);
        [self.semi_axis_fyf * theta.cos(), self.semi_axis_fx * theta.sin()]
    }

    #[inline]
    fn excess(&self, range: std::ops::Range<usize>, u: &Input) -> f64 {
        let (fyf, fx) = (u[idx::FYF], u[idx::FX]);
        let mut worst = f64::NEG_INFINITY;
        for i in range {
            let [n0, n1] = self.normals[i];
            worst = worst.max(n0 * fyf + n1 * fx - self.offsets[i]);
        }
        worst
    }

    /// Signed distance past the friction polygon and past the actuator box, N.
    #[inline]
    pub fn violation(&self, u: &Input) -> InputViolation {
        let n = self.friction_rows as usize;
        InputViolation {
            friction: self.excess(0..n, u),
            actuator: self.excess(n..n + BOX_ROWS, u),
        }
    }

    /// Whether `H u <= h + tolerance` (tolerance in N).
    #[inline]
    pub fn contains(&self, u: &Input, tolerance: f64) -> bool {
        self.violation(u).worst() <= tolerance
    }

    /// Value of the friction ellipse's quadratic form at `u`: 1 on the ellipse, < 1 inside.
    pub fn ellipse_level(&self, u: &Input) -> f64 {
        (u[idx::FYF] / self.semi_axis_fyf).powi(2) + (u[idx::FX] / self.semi_axis_fx).powi(2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn polytope(mu: f64, n: usize) -> InputPolytope {
        InputPolytope::new(&VehicleParams::default(), &ActuatorLimits::default(), mu, n)
    }

    #[test]
    fn every_vertex_lies_on_the_ellipse() {
        for n in [4, 8, 16, 33, 64] {
            for mu in [0.3, 0.55, 0.8, 0.95, 1.5] {
                let p = polytope(mu, n);
                for i in 0..n {
                    let v = p.friction_vertex(i);
                    let level = p.ellipse_level(&Input::new(v[0], v[1]));
                    assert!((level - 1.0).abs() < 1e-12, "n {n} mu {mu} vertex {i}: {level}");
                    // and on both facets that meet there
                    let prev = (i + n - 1) % n;
                    for f in [prev, i] {
                        let (nrm, off) = p.row(f);
                        assert!((nrm[0] * v[0] + nrm[1] * v[1] - off).abs() < 1e-8 * off.abs().max(1.0));
                    }
                }
            }
        }
    }

    #[test]
    fn every_facet_is_inside_the_ellipse() {
        for n in [4, 16, 64] {
            let p = polytope(0.8, n);
            for i in 0..n {
                let (v0, v1) = (p.friction_vertex(i), p.friction_vertex(i + 1));
                for k in 0..=100 {
                    let t = f64::from(k) / 100.0;
                    let u = Input::new(v0[0] + t * (v1[0] - v0[0]), v0[1] + t * (v1[1] - v0[1]));
                    assert!(p.ellipse_level(&u) <= 1.0 + 1e-12);
                }
            }
        }
    }

    #[test]
    fn a_larger_friction_never_shrinks_the_set() {
        let mus = [0.2, 0.4, 0.55, 0.8, 0.95, 1.3, 2.0];
        for w in mus.windows(2) {
            let (small, large) = (polytope(w[0], 16), polytope(w[1], 16));
            // every vertex of the smaller polytope (friction vertices clipped by the box, box corners clipped
            // by the polygon) is in the larger one: check a dense grid instead of enumerating vertices
            for i in -100..=100 {
                for j in -100..=100 {
                    let u = Input::new(f64::from(i) * 120.0, f64::from(j) * 200.0);
                    if small.contains(&u, 0.0) {
                        assert!(large.contains(&u, 1e-9), "mu {} -> {}: {u:?}", w[0], w[1]);
                    }
                }
            }
            for i in 0..16 {
                let v = small.friction_vertex(i);
                assert!(large.violation(&Input::new(v[0], v[1])).friction < 0.0);
            }
        }
    }

    #[test]
    fn the_box_cuts_braking_and_drive() {
        let p = polytope(0.95, 16);
        assert!(p.contains(&Input::new(0.0, -13_000.0), 0.0));
        assert!(
            !p.contains(&Input::new(0.0, 5_000.0), 0.0),
            "drive is limited to 4 kN"
        );
        let v = p.violation(&Input::new(0.0, 5_000.0));
        assert!((v.actuator - 1_000.0).abs() < 1e-9);
        let wet = polytope(0.55, 16);
        let brake = wet.violation(&Input::new(0.0, -9_000.0));
        assert!(brake.friction > 0.0 && brake.actuator < 0.0);
    }
}
