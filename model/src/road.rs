//! The road: a reference line of piecewise-constant curvature with a drivable band `d in [d_min, d_max]`,
//! the vehicle footprint at a pose, and the off-road and obstacle tests used by the checker, the optimizer's
//! bounds and the plant's accident flags.
//!
//! Frenet convention (DESIGN section 1): `s` along the line, `d` to the left, `kappa > 0` a left turn. The
//! Cartesian frame starts at `s = 0` at the origin heading along +x.

#[cfg(feature = "zero-copy")]
use crate::zero_copy::ZeroCopySend;
use serde::{Deserialize, Serialize};

use crate::error::{ConfigError, check};
use crate::params::VehicleParams;

/// Largest number of constant-curvature pieces of a road (fixed so the road travels in shared memory).
pub const MAX_ROAD_SEGMENTS: usize = 16;

/// One constant-curvature piece of the reference line, with its Cartesian start pose.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "zero-copy", derive(ZeroCopySend))]
pub struct RoadSegment {
    /// Arc length where the piece starts, m.
    pub s_start: f64,
    /// Curvature, 1/m (> 0 turns left).
    pub curvature: f64,
    /// Cartesian position of the start, m.
    pub x_start: f64,
    pub y_start: f64,
    /// Heading of the reference line at the start, rad.
    pub heading_start: f64,
}

/// The road as the stages see it; `Copy` and `#[repr(C)]` so it can sit inside a shared-memory payload.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "zero-copy", derive(ZeroCopySend))]
pub struct Road {
    /// Right edge of the drivable band, m (negative: right of the line).
    pub d_min: f64,
    /// Left edge of the drivable band, m.
    pub d_max: f64,
    /// Number of pieces in use; the last one extends without end.
    pub segment_count: u32,
    _pad: u32,
    pub segments: [RoadSegment; MAX_ROAD_SEGMENTS],
}

/// A constant-curvature piece in a road description.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentConfig {
    /// Length of the piece, m. The last piece extends past its length without end.
    pub length: f64,
    /// Curvature, 1/m (> 0 turns left; 1/R for a left curve of radius R).
    pub curvature: f64,
}

/// A road description as written in a scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RoadConfig {
    /// Right edge of the drivable band, m. Default -3.5.
    pub d_min: f64,
    /// Left edge of the drivable band, m. Default 3.5.
    pub d_max: f64,
    /// Pieces of the reference line from s = 0. Default: one straight piece.
    pub segments: Vec<SegmentConfig>,
}

impl Default for RoadConfig {
    fn default() -> Self {
        Self {
            d_min: -3.5,
            d_max: 3.5,
            segments: vec![SegmentConfig {
                length: 1000.0,
                curvature: 0.0,
            }],
        }
    }
}

impl RoadConfig {
    /// A single constant-curvature road (0 for straight, 1/R for a left curve of radius R).
    pub fn constant_curvature(curvature: f64) -> Self {
        Self {
            segments: vec![SegmentConfig {
                length: 1000.0,
                curvature,
            }],
            ..Self::default()
        }
    }

    pub fn validate(&self, vehicle: &VehicleParams) -> Result<(), ConfigError> {
        check::finite("d_min", self.d_min)?;
        check::finite("d_max", self.d_max)?;
        if self.d_max - self.d_min < vehicle.width {
            return Err(ConfigError::new(
                "d_max",
                format!(
                    "the drivable band [{}, {}] m is narrower than the vehicle ({} m)",
                    self.d_min, self.d_max, vehicle.width
                ),
            ));
        }
        if self.segments.is_empty() || self.segments.len() > MAX_ROAD_SEGMENTS {
            return Err(ConfigError::new(
                "segments",
                format!(
                    "needs 1..={MAX_ROAD_SEGMENTS} pieces, got {}",
                    self.segments.len()
                ),
            ));
        }
        let edge = self.d_min.abs().max(self.d_max.abs()) + vehicle.length;
        for (i, seg) in self.segments.iter().enumerate() {
            check::positive(&format!("segments[{i}].length"), seg.length)?;
            check::finite(&format!("segments[{i}].curvature"), seg.curvature)?;
            if seg.curvature.abs() * edge >= 0.9 {
                return Err(ConfigError::new(
                    format!("segments[{i}].curvature"),
                    format!(
                        "radius {} m is too tight for a band reaching {edge} m from the line",
                        1.0 / seg.curvature.abs()
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// Position and heading of the vehicle's centre of mass in the road frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Arc length, m.
    pub s: f64,
    /// Lateral offset, m.
    pub d: f64,
    /// Heading relative to the line, rad.
    pub dpsi: f64,
}

/// A static circular obstacle placed in the road frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "zero-copy", derive(ZeroCopySend))]
#[serde(deny_unknown_fields)]
pub struct Obstacle {
    /// Arc length of the centre, m.
    pub s: f64,
    /// Lateral offset of the centre, m.
    pub d: f64,
    /// Radius, m.
    pub radius: f64,
}

impl Road {
    /// Build the road from a validated description.
    pub fn new(config: &RoadConfig) -> Self {
        let mut segments = [RoadSegment::default(); MAX_ROAD_SEGMENTS];
        let (mut s, mut x, mut y, mut heading) = (0.0, 0.0, 0.0, 0.0);
        let count = config.segments.len().min(MAX_ROAD_SEGMENTS);
        for (slot, seg) in segments.iter_mut().zip(&config.segments) {
            *slot = RoadSegment {
                s_start: s,
                curvature: seg.curvature,
                x_start: x,
                y_start: y,
                heading_start: heading,
            };
            let (dx, dy, dh) = arc_displacement(heading, seg.curvature, seg.length);
            x += dx;
            y += dy;
            heading += dh;
            s += seg.length;
        }
        Self {
            d_min: config.d_min,
            d_max: config.d_max,
            segment_count: count as u32,
            _pad: 0,
            segments,
        }
    }

    /// The pieces in use (at least one).
    #[inline(always)]
    fn used_segments(&self) -> &[RoadSegment] {
        &self.segments[..(self.segment_count as usize).clamp(1, MAX_ROAD_SEGMENTS)]
    }

    /// The piece that holds `s` (the first one for `s < 0`, the last one past the end).
    #[inline]
    pub fn segment_at(&self, s: f64) -> &RoadSegment {
        let used = self.used_segments();
        let i = used.iter().rposition(|seg| seg.s_start <= s).unwrap_or(0);
        &used[i]
    }

    /// Curvature of the reference line at `s`, 1/m.
    #[inline]
    pub fn curvature_at(&self, s: f64) -> f64 {
        self.segment_at(s).curvature
    }

    /// [`Road::curvature_at`] of `L` arc lengths `s[i]` (m), 1/m, bit for bit, without a branch: every
    /// piece after the first is tested in order and the last one that starts at or before `s[i]` is kept
    /// (the piece `segment_at` finds from the end), so the lanes stay in vector instructions.
    #[inline(always)]
    pub fn curvature_lanes<const L: usize>(&self, s: &[f64; L]) -> [f64; L] {
        let used = self.used_segments();
        let mut kappa = [used[0].curvature; L];
        for seg in &used[1..] {
            kappa = crate::math::each::<L>(|i| {
                if seg.s_start <= s[i] {
                    seg.curvature
                } else {
                    kappa[i]
                }
            });
        }
        kappa
    }

    /// Cartesian position of the road-frame point `(s, d)` and the heading of the reference line there.
    pub fn to_cartesian(&self, s: f64, d: f64) -> (f64, f64, f64) {
        let seg = self.segment_at(s);
        let (dx, dy, dh) = arc_displacement(seg.heading_start, seg.curvature, s - seg.s_start);
        let heading = seg.heading_start + dh;
        let (sin, cos) = heading.sin_cos();
        (seg.x_start + dx - d * sin, seg.y_start + dy + d * cos, heading)
    }

    /// Lateral offsets of the four footprint corners at `pose`, m, exact for a footprint whose corners
    /// project onto the piece under the centre of mass (the corners are within 2.5 m of it).
    #[inline]
    pub fn footprint_corner_offsets(&self, vehicle: &VehicleParams, pose: &Pose) -> [f64; 4] {
        let kappa = self.curvature_at(pose.s);
        let (sin, cos) = pose.dpsi.sin_cos();
        let front = vehicle.footprint_center_offset() + 0.5 * vehicle.length;
        let rear = vehicle.footprint_center_offset() - 0.5 * vehicle.length;
        let half_w = 0.5 * vehicle.width;
        let corner = |lx: f64, ly: f64| body_point_offset(kappa, sin, cos, pose.d, lx, ly);
        [
            corner(front, half_w),
            corner(front, -half_w),
            corner(rear, half_w),
            corner(rear, -half_w),
        ]
    }

    /// Lateral offset of the vehicle-frame point `(lx, ly)` (m from the centre of mass, x forward, y left)
    /// at `pose`, m: the formula of [`Road::footprint_corner_offsets`] for any point of the body.
    #[inline]
    pub fn point_offset(&self, pose: &Pose, lx: f64, ly: f64) -> f64 {
        let (sin, cos) = pose.dpsi.sin_cos();
        body_point_offset(self.curvature_at(pose.s), sin, cos, pose.d, lx, ly)
    }

    /// How far the footprint stays inside the drivable band, m: the smallest distance from a corner to an
    /// edge, negative when a corner is outside (off-road).
    #[inline]
    pub fn road_margin(&self, vehicle: &VehicleParams, pose: &Pose) -> f64 {
        let mut margin = f64::INFINITY;
        for d in self.footprint_corner_offsets(vehicle, pose) {
            margin = margin.min(d - self.d_min).min(self.d_max - d);
        }
        margin
    }

    /// Signed distance between the footprint at `pose` and the obstacle, m: positive clearance, negative
    /// penetration. Computed in Cartesian coordinates so curvature is exact.
    pub fn obstacle_clearance(&self, vehicle: &VehicleParams, pose: &Pose, obstacle: &Obstacle) -> f64 {
        let (xv, yv, heading_ref) = self.to_cartesian(pose.s, pose.d);
        let (xo, yo, _) = self.to_cartesian(obstacle.s, obstacle.d);
        let heading = heading_ref + pose.dpsi;
        let (sin, cos) = heading.sin_cos();
        // obstacle centre in the footprint's frame (origin at the footprint centre)
        let (dx, dy) = (xo - xv, yo - yv);
        let lx = cos * dx + sin * dy - vehicle.footprint_center_offset();
        let ly = -sin * dx + cos * dy;
        let (hx, hy) = (0.5 * vehicle.length, 0.5 * vehicle.width);
        let (qx, qy) = (lx.abs() - hx, ly.abs() - hy);
        let outside = qx.max(0.0).hypot(qy.max(0.0));
        let inside = qx.max(qy).min(0.0);
        outside + inside - obstacle.radius
    }

    /// A cheap conservative filter: can the footprint with its centre of mass at arc length `s` come within
    /// `margin` (m) of the obstacle? Between two points of the band on an arc of radius R the Cartesian
    /// distance is at least `(2 / pi) |ds| (1 - |kappa| band)` for `|ds| <= pi R` (chord of the inner edge),
    /// so when that bound exceeds the reach of the footprint the exact test can be skipped.
    #[inline]
    pub fn obstacle_in_reach(
        &self,
        vehicle: &VehicleParams,
        s: f64,
        obstacle: &Obstacle,
        margin: f64,
    ) -> bool {
        let reach = 0.5 * vehicle.length.hypot(vehicle.width)
            + vehicle.footprint_center_offset().abs()
            + obstacle.radius
            + margin;
        let band = self.d_min.abs().max(self.d_max.abs()).max(obstacle.d.abs()) + reach;
        let shrink = (1.0
            - self
                .curvature_at(s)
                .abs()
                .max(self.curvature_at(obstacle.s).abs())
                * band)
            .max(0.05);
        (s - obstacle.s).abs() * std::f64::consts::FRAC_2_PI * shrink <= reach
    }
}

/// Cartesian displacement and heading change along an arc of curvature `kappa` and length `ds` that starts
/// with `heading`, stable for `kappa -> 0` (chord length `ds sinc(kappa ds / 2)` along the mean heading).
fn arc_displacement(heading: f64, kappa: f64, ds: f64) -> (f64, f64, f64) {
    let dh = kappa * ds;
    let half = 0.5 * dh;
    let sinc = if half.abs() < 1e-6 {
        1.0 - half * half / 6.0
    } else {
        half.sin() / half
    };
    let chord = ds * sinc;
    let (sin, cos) = (heading + half).sin_cos();
    (chord * cos, chord * sin, dh)
}

/// Lateral offset, m, of the vehicle-frame point `(lx, ly)` (m) of a body at offset `d` (m) with heading
/// `(sin, cos)` relative to a line of local curvature `kappa` (1/m): the point in the line's tangent/normal
/// frame at the centre of mass's foot point, then its distance from the arc, written so it is exact and
/// stable for `kappa -> 0`: `(1 - sqrt((kappa pt)^2 + (1 - kappa pn)^2)) / kappa`.
#[inline(always)]
fn body_point_offset(kappa: f64, sin: f64, cos: f64, d: f64, lx: f64, ly: f64) -> f64 {
    let pt = lx * cos - ly * sin;
    let pn = d + lx * sin + ly * cos;
    let root = ((kappa * pt).powi(2) + (1.0 - kappa * pn).powi(2)).sqrt();
    (2.0 * pn - kappa * (pt * pt + pn * pn)) / (1.0 + root)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vehicle() -> VehicleParams {
        VehicleParams::default()
    }

    #[test]
    fn a_left_curve_turns_left() {
        let road = Road::new(&RoadConfig::constant_curvature(0.01));
        let quarter = std::f64::consts::FRAC_PI_2 * 100.0;
        let (x, y, h) = road.to_cartesian(quarter, 0.0);
        assert!((x - 100.0).abs() < 1e-9 && (y - 100.0).abs() < 1e-9);
        assert!((h - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // the left offset points toward the centre of the circle
        let (xl, yl, _) = road.to_cartesian(quarter, 2.0);
        assert!((xl - 98.0).abs() < 1e-9 && (yl - 100.0).abs() < 1e-9);
    }

    #[test]
    fn pieces_join_continuously() {
        let config = RoadConfig {
            segments: vec![
                SegmentConfig {
                    length: 30.0,
                    curvature: 0.0,
                },
                SegmentConfig {
                    length: 40.0,
                    curvature: 0.02,
                },
                SegmentConfig {
                    length: 50.0,
                    curvature: -0.01,
                },
            ],
            ..RoadConfig::default()
        };
        let road = Road::new(&config);
        for s_join in [30.0, 70.0] {
            let a = road.to_cartesian(s_join - 1e-9, 1.0);
            let b = road.to_cartesian(s_join + 1e-9, 1.0);
            assert!((a.0 - b.0).abs() < 1e-6 && (a.1 - b.1).abs() < 1e-6 && (a.2 - b.2).abs() < 1e-9);
        }
        assert_eq!(road.curvature_at(69.0), 0.02);
        assert_eq!(road.curvature_at(500.0), -0.01);
        assert_eq!(road.curvature_at(-5.0), 0.0);
    }

    #[test]
    fn the_curvature_of_lanes_is_the_curvature_at_each_lane() {
        let pieces = |curvatures: &[f64]| RoadConfig {
            segments: curvatures
                .iter()
                .map(|&curvature| SegmentConfig {
                    length: 25.0,
                    curvature,
                })
                .collect(),
            ..RoadConfig::default()
        };
        let roads = [
            Road::new(&RoadConfig::default()),
            Road::new(&pieces(&[0.0])),
            Road::new(&pieces(&[0.0, 0.02, -0.01, 0.005, 0.015])),
        ];
        // every join and its neighbours, before the start, far past the end, and not a number
        let mut s: Vec<f64> = (0..=6)
            .flat_map(|j| {
                let join = 25.0 * j as f64;
                [join.next_down(), join, join.next_up(), join + 12.5]
            })
            .collect();
        s.extend([-5.0, -0.0, 1e9, f64::NAN, f64::INFINITY, f64::NEG_INFINITY]);
        while !s.len().is_multiple_of(8) {
            s.push(3.0);
        }
        for road in &roads {
            for lanes in s.chunks_exact(8) {
                let lanes: [f64; 8] = lanes.try_into().unwrap();
                let got = road.curvature_lanes(&lanes);
                for (i, &si) in lanes.iter().enumerate() {
                    assert_eq!(got[i].to_bits(), road.curvature_at(si).to_bits(), "s = {si}");
                }
            }
        }
    }

    #[test]
    fn corner_offsets_match_cartesian_projection_on_a_curve() {
        let v = vehicle();
        for kappa in [0.0, 0.01, 0.025, -0.025] {
            let road = Road::new(&RoadConfig::constant_curvature(kappa));
            let pose = Pose {
                s: 30.0,
                d: 1.2,
                dpsi: 0.3,
            };
            let offsets = road.footprint_corner_offsets(&v, &pose);
            let (xv, yv, href) = road.to_cartesian(pose.s, pose.d);
            let h = href + pose.dpsi;
            let c = v.footprint_center_offset();
            let corners = [
                (c + 2.0, 0.92),
                (c + 2.0, -0.92),
                (c - 2.0, 0.92),
                (c - 2.0, -0.92),
            ];
            for (k, (lx, ly)) in corners.iter().enumerate() {
                let x = xv + lx * h.cos() - ly * h.sin();
                let y = yv + lx * h.sin() + ly * h.cos();
                let d = if kappa == 0.0 {
                    y
                } else {
                    // distance from the circle of radius 1/kappa centred at (0, 1/kappa)
                    let r = 1.0 / kappa;
                    r - r.signum() * (x * x + (y - r).powi(2)).sqrt()
                };
                assert!(
                    (offsets[k] - d).abs() < 1e-9,
                    "kappa {kappa} corner {k}: {} vs {d}",
                    offsets[k]
                );
            }
        }
    }

    #[test]
    fn off_road_when_a_corner_crosses_the_edge() {
        let road = Road::new(&RoadConfig::default());
        let v = vehicle();
        let centred = Pose {
            s: 0.0,
            d: 0.0,
            dpsi: 0.0,
        };
        assert!((road.road_margin(&v, &centred) - (3.5 - 0.92)).abs() < 1e-12);
        let at_edge = Pose {
            s: 0.0,
            d: 3.5 - 0.92 + 0.01,
            dpsi: 0.0,
        };
        assert!(road.road_margin(&v, &at_edge) < 0.0);
        let yawed = Pose {
            s: 0.0,
            d: 2.4,
            dpsi: 0.2,
        };
        assert!(road.road_margin(&v, &yawed) < 0.0, "the front corner swings out");
    }

    #[test]
    fn obstacle_clearance_is_a_signed_distance() {
        let road = Road::new(&RoadConfig::default());
        let v = vehicle();
        let obstacle = Obstacle {
            s: 20.0,
            d: 0.0,
            radius: 1.0,
        };
        let c = v.footprint_center_offset();
        // straight ahead: the front face is at s + c + 2
        let pose = Pose {
            s: 20.0 - 1.0 - 2.0 - c - 0.5,
            d: 0.0,
            dpsi: 0.0,
        };
        assert!((road.obstacle_clearance(&v, &pose, &obstacle) - 0.5).abs() < 1e-9);
        let beside = Pose {
            s: 20.0,
            d: 1.0 + 0.92 + 0.3,
            dpsi: 0.0,
        };
        assert!((road.obstacle_clearance(&v, &beside, &obstacle) - 0.3).abs() < 1e-9);
        let hit = Pose {
            s: 20.0,
            d: 0.5,
            dpsi: 0.0,
        };
        assert!(road.obstacle_clearance(&v, &hit, &obstacle) < -1.0);
        assert!(road.obstacle_in_reach(&v, beside.s, &obstacle, 0.0));
        assert!(!road.obstacle_in_reach(&v, 0.0, &obstacle, 0.0));
    }

    #[test]
    fn validation_names_the_field() {
        let v = vehicle();
        let mut c = RoadConfig {
            d_min: 1.0,
            d_max: 2.0,
            ..RoadConfig::default()
        };
        assert_eq!(c.validate(&v).unwrap_err().field, "d_max");
        c = RoadConfig::default();
        c.segments[0].length = -1.0;
        assert_eq!(c.validate(&v).unwrap_err().field, "segments[0].length");
        c = RoadConfig::constant_curvature(f64::NAN);
        assert_eq!(c.validate(&v).unwrap_err().field, "segments[0].curvature");
        c = RoadConfig::constant_curvature(0.5);
        assert_eq!(c.validate(&v).unwrap_err().field, "segments[0].curvature");
        c.segments.clear();
        assert_eq!(c.validate(&v).unwrap_err().field, "segments");
    }
}
