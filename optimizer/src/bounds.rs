//! The soft state bounds of DESIGN section 7 around a trajectory: `s`, `d` and `vx` windows that grow along
//! the horizon, the road band and the obstacle-free side.

use model::{MAX_OBSTACLES, Obstacle, Scene, Trajectory, VehicleParams, idx};

use crate::config::OptimizerConfig;

/// Which side of an obstacle a trajectory passes on (`d` positive to the left).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PassingSide {
    /// The centre of mass passes at `d > d_obs`: the bound is `d_k >= d_obs + clearance`.
    Left,
    /// The centre of mass passes at `d <= d_obs`: the bound is `d_k <= d_obs - clearance`.
    Right,
}

/// The side chosen for each obstacle of a scene, in the scene's order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PassingSides {
    /// Number of obstacles in use.
    pub count: usize,
    pub sides: [PassingSide; MAX_OBSTACLES],
}

impl PassingSides {
    /// The sides `trajectory` takes (first `horizon + 1` states). For each obstacle the side is read at the
    /// step whose footprint centre is nearest the obstacle in `s`, and then applies at every step of the
    /// obstacle's window. For a trajectory that is clear of the obstacle this equals deciding step by step
    /// (`d^_k > d_obs`), and it never gives contradictory sides at neighbouring steps of a trajectory that
    /// grazes the window while crossing `d_obs`.
    pub fn of(trajectory: &Trajectory, horizon: usize, scene: &Scene, vehicle: &VehicleParams) -> Self {
        let mut sides = [PassingSide::Right; MAX_OBSTACLES];
        let obstacles = scene.obstacles();
        for (side, obstacle) in sides.iter_mut().zip(obstacles) {
            let mut nearest = (f64::INFINITY, 0.0);
            for x in &trajectory.states[..=horizon] {
                let gap = (footprint_centre_s(vehicle, x) - obstacle.s).abs();
                if gap < nearest.0 {
                    nearest = (gap, x[idx::D]);
                }
            }
            *side = if nearest.1 > obstacle.d {
                PassingSide::Left
            } else {
                PassingSide::Right
            };
        }
        Self {
            count: obstacles.len(),
            sides,
        }
    }

    pub fn as_slice(&self) -> &[PassingSide] {
        &self.sides[..self.count]
    }
}

/// Heading-aware obstacle rows per stage: the two corners of the footprint on the obstacle's side.
pub const CORNER_ROWS: usize = 2;

/// One heading-aware obstacle row: a footprint corner's lateral offset, linearised in `(s, d, dpsi)` at the
/// bound's centre (exact there), kept on the obstacle-free side: `coef . (x - centre) - sigma_d <= upper`
/// over `x = (s, d, dpsi)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CornerRow {
    /// Whether the row applies at this step (an obstacle's window is within reach).
    pub active: bool,
    /// Coefficients on `(s, d, dpsi)`: the corner's offset's gradient (passing right) or its negative.
    pub coef: [f64; 3],
    /// `(s, d, dpsi)` of the centre the row is linearised at.
    pub centre: [f64; 3],
    /// Right-hand side, m.
    pub upper: f64,
}

impl CornerRow {
    /// By how much state `x` exceeds the row (positive: the slack needed), m; `-inf` when inactive.
    #[inline]
    pub fn excess(&self, x: &[f64; 6]) -> f64 {
        if !self.active {
            return f64::NEG_INFINITY;
        }
        let dx = [
            x[idx::S] - self.centre[0],
            x[idx::D] - self.centre[1],
            x[idx::DPSI] - self.centre[2],
        ];
        self.coef[0] * dx[0] + self.coef[1] * dx[1] + self.coef[2] * dx[2] - self.upper
    }
}

/// Absolute soft bounds `[lower, upper]` at one step, before slack: `s` (m), `d` (m), `vx` (m/s), and the
/// heading-aware obstacle rows (softened by `sigma_d` too).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StageBounds {
    pub s: [f64; 2],
    pub d: [f64; 2],
    pub vx: [f64; 2],
    pub corners: [CornerRow; CORNER_ROWS],
}

/// Arc length of the footprint centre of a state, m.
#[inline]
fn footprint_centre_s(vehicle: &VehicleParams, x: &[f64; 6]) -> f64 {
    x[idx::S] + vehicle.footprint_center_offset() * x[idx::DPSI].cos()
}

/// Half the obstacle's window in `s` around its centre for the footprint at state `x`, widened by `margin`,
/// m: the footprint's `s`-extent (the rectangle rotated by `dpsi`) plus the radius. Curvature's stretching of
/// `s` at an offset `d` (a factor `1 - kappa d`, 2 % at 2 m on a 100 m radius) is neglected.
#[inline]
fn window_half_width(vehicle: &VehicleParams, x: &[f64; 6], obstacle: &Obstacle, margin: f64) -> f64 {
    let (sin, cos) = x[idx::DPSI].sin_cos();
    0.5 * vehicle.length * cos.abs() + 0.5 * vehicle.width * sin.abs() + obstacle.radius + margin
}

/// Whether the footprint at state `x` overlaps the obstacle's `s`-range widened by `margin` (m).
#[inline]
fn in_window(vehicle: &VehicleParams, x: &[f64; 6], obstacle: &Obstacle, margin: f64) -> bool {
    (footprint_centre_s(vehicle, x) - obstacle.s).abs() <= window_half_width(vehicle, x, obstacle, margin)
}

/// How far the footprint's corners reach past the centre of mass to the left and to the right, m, at the pose
/// of state `x` on `road` (the model's exact corner offsets, curvature included). At zero heading on a
/// straight road both are `w / 2`.
#[inline]
pub fn lateral_reach(road: &model::Road, vehicle: &VehicleParams, x: &[f64; 6]) -> (f64, f64) {
    let pose = model::Pose {
        s: x[idx::S],
        d: x[idx::D],
        dpsi: x[idx::DPSI],
    };
    let corners = road.footprint_corner_offsets(vehicle, &pose);
    let left = corners.iter().fold(f64::NEG_INFINITY, |m, c| m.max(c - pose.d));
    let right = corners.iter().fold(f64::NEG_INFINITY, |m, c| m.max(pose.d - c));
    (left, right)
}

/// Bounds at every step `0..=horizon` around `centre`, written to `out[..=horizon]`:
/// - `s_k` in `s_bar_k ± s_bound(k)`, `vx_k` in `[max(0, vx_bar_k - vx_bound(k)), vx_bar_k + vx_bound(k)]`;
/// - `d_k` in `d_bar_k ± d_bound(k)`, cut to the band where the footprint stays on the road,
///   `[d_min + reach_right, d_max - reach_left]` with the corners' reach at the pose of `centre` at that step
///   ([`lateral_reach`]), and, at the steps where the footprint could overlap an obstacle's window, to the
///   side in `sides`: `d_k >= d_obs + clearance` (left) or `d_k <= d_obs - clearance` (right), with
///   `clearance = radius + w/2 + obstacle_clearance_margin`.
///
/// "Could overlap": the footprint of `centre` is within the obstacle's window widened by the step's `s`
/// bound `s_bound(k)`. DESIGN's window is that of `X^` alone; but the QP may move `s_k` by up to
/// `s_bound(k)`, and a plan that brakes harder than its warm start is beside the obstacle at steps where the
/// warm start has already passed it. With `X^`'s window only, those steps had no side bound and the QP's
/// plans on the dry curve swung back through the obstacle by 0.1-0.5 m (exact footprint test), so the
/// previous plan was never a feasible candidate and the ticks after were left with none.
///
/// Where the warm start is clear of an obstacle (exact footprint test) but its centre of mass is on the
/// obstacle's side of the band, the side bound is relaxed to the warm start's own `d^_k`:
/// `d_k <= max(d_obs - clearance, d^_k)` (right; mirrored for left). This happens at the widened window's steps, where the warm
/// start is still before or already past the obstacle, and where it passes at an angle, its centre of mass
/// nearer than `clearance` while the footprint is clear (DESIGN's band assumes a footprint aligned with the
/// road). The QP may then not move nearer the obstacle in `d` than the warm start. At the relaxed steps
/// outside the obstacle's own window, `d^_k` is not a position beside the obstacle, so the step also keeps
/// its side of the window in `s`: `s_k` at most (before the obstacle) or at least (past it) where the
/// footprint, at the warm start's heading, would reach the window. Delta = 0 stays feasible without slack.
/// Left open: inside the window, a plan that turns the footprint or slides along `s` at the relaxed `d` can
/// still overlap the obstacle (the bounds are in `s` and `d` only): up to 0.34 m in the dry Fig. 3 runs
/// (docs/CHOICES.md).
///
/// DESIGN section 7 keeps the centre of mass half a width inside the road edges; that is the reach at zero
/// heading. At a heading of 0.25 rad the front corner reaches 0.5 m further out, and a QP that ignored it
/// planned the footprint off the road on the dry curve. The reach is that of the warm start's own pose, so a
/// warm start on the road still meets the bound with zero slack (the Delta = 0 guarantee holds).
///
/// The intervals may be empty or exclude `centre` (a warm start that leaves the road or passes too close):
/// the slacks then absorb the difference, so the QP stays feasible.
pub fn stage_bounds(
    config: &OptimizerConfig,
    vehicle: &VehicleParams,
    centre: &Trajectory,
    scene: &Scene,
    sides: &PassingSides,
    out: &mut [StageBounds],
) {
    let half_width = 0.5 * vehicle.width;
    let obstacles = scene.obstacles();
    for (k, (x, bound)) in centre
        .states
        .iter()
        .zip(out.iter_mut())
        .take(config.horizon + 1)
        .enumerate()
    {
        let ws = config.s_bound.at(k);
        let wd = config.d_bound.at(k);
        let wv = config.vx_bound.at(k);
        let (reach_left, reach_right) = lateral_reach(&scene.road, vehicle, x);
        let (road_lo, road_hi) = (scene.road.d_min + reach_right, scene.road.d_max - reach_left);
        let mut d = [(x[idx::D] - wd).max(road_lo), (x[idx::D] + wd).min(road_hi)];
        let mut s_window = [x[idx::S] - ws, x[idx::S] + ws];
        let mut corners = [CornerRow::default(); CORNER_ROWS];
        for (obstacle, side) in obstacles.iter().zip(sides.as_slice()) {
            if !in_window(vehicle, x, obstacle, config.obstacle_window_margin + ws) {
                continue;
            }
            let clearance = obstacle.radius + half_width + config.obstacle_clearance_margin;
            let pose = model::Pose {
                s: x[idx::S],
                d: x[idx::D],
                dpsi: x[idx::DPSI],
            };
            let warm_start_clear =
                scene.road.obstacle_clearance(vehicle, &pose, obstacle) > config.obstacle_clearance_margin;
            // A warm start that is clear keeps its own `d^_k` admissible (Delta = 0 without slack); one that
            // touches the obstacle gets the band, and the slack measures how far it is off.
            let relaxed = warm_start_clear
                && match side {
                    PassingSide::Left => x[idx::D] < obstacle.d + clearance,
                    PassingSide::Right => x[idx::D] > obstacle.d - clearance,
                };
            // The heading-aware rows replace the centre-of-mass band for the first obstacle within reach
            // at this step; a second one at the same step keeps the band.
            if config.heading_aware_obstacles && !corners[0].active {
                corners = corner_rows(config, vehicle, &scene.road, x, obstacle, *side, warm_start_clear);
                // A corner held at its own offset past the band is clear only by being before or after the
                // obstacle in s: keep the side of the footprint that is past the band out of the obstacle's
                // s-range too, or a plan that moves along s with its corners held runs into it.
                let limit = warm_start_clear
                    .then(|| past_band_s_limit(config, vehicle, &scene.road, x, obstacle, *side))
                    .flatten();
                if let Some(limit) = limit {
                    match limit {
                        SLimit::AtMost(s_max) => s_window[1] = s_window[1].min(s_max),
                        SLimit::AtLeast(s_min) => s_window[0] = s_window[0].max(s_min),
                    }
                }
            } else {
                match side {
                    PassingSide::Left => {
                        let band = obstacle.d + clearance;
                        d[0] = d[0].max(if relaxed { x[idx::D] } else { band });
                    }
                    PassingSide::Right => {
                        let band = obstacle.d - clearance;
                        d[1] = d[1].min(if relaxed { x[idx::D] } else { band });
                    }
                }
            }
            // Where the band is relaxed to d^_k because the warm start is still before the obstacle (or
            // already past it) at this step, d^_k is not beside the obstacle: keep the step on its side of
            // the obstacle's window in s too, or a plan that moves along s at that d runs into it.
            if relaxed && !in_window(vehicle, x, obstacle, config.obstacle_window_margin) {
                let (edge, before) = window_edge(vehicle, x, obstacle, config.obstacle_window_margin);
                if before {
                    s_window[1] = s_window[1].min(edge);
                } else {
                    s_window[0] = s_window[0].max(edge);
                }
            }
        }
        *bound = StageBounds {
            s: s_window,
            d,
            vx: [(x[idx::VX] - wv).max(0.0), x[idx::VX] + wv],
            corners,
        };
    }
}

/// The obstacle-side edge of the footprint and the band it must keep to, for `obstacle` passed on `side` at
/// arc length `s`: passing right, the left edge (`ly = +w/2`) stays at most `band = d_obs - r - margin`
/// (`sign` +1); passing left, the right edge at least `d_obs + r + margin` (`sign` -1), with
/// `margin = obstacle_corner_margin + |kappa| length^2 / 8`.
struct ObstacleBand {
    sign: f64,
    band: f64,
    /// Lateral position of the edge in the vehicle frame, m.
    ly: f64,
    margin: f64,
}

impl ObstacleBand {
    fn new(
        config: &OptimizerConfig,
        vehicle: &VehicleParams,
        road: &model::Road,
        s: f64,
        obstacle: &Obstacle,
        side: PassingSide,
    ) -> Self {
        let margin = config.obstacle_corner_margin
            + road.curvature_at(s).abs() * vehicle.length * vehicle.length / 8.0;
        let (sign, band, ly) = match side {
            PassingSide::Right => (1.0, obstacle.d - obstacle.radius - margin, 0.5 * vehicle.width),
            PassingSide::Left => (-1.0, obstacle.d + obstacle.radius + margin, -0.5 * vehicle.width),
        };
        Self {
            sign,
            band,
            ly,
            margin,
        }
    }

    /// How far the edge's point at `lx` (m ahead of the centre of mass) is past the band at `pose`, m
    /// (positive: past).
    fn past(&self, road: &model::Road, pose: &model::Pose, lx: f64) -> f64 {
        self.sign * (road.point_offset(pose, lx, self.ly) - self.band)
    }
}

/// The heading-aware obstacle rows at state `x` (the bound's centre) for `obstacle` passed on `side`:
/// passing right, the two left corners' lateral offsets stay at most `d_obs - r - margin`; passing left,
/// the two right corners' at least `d_obs + r + margin`. Each offset is the model's exact corner formula
/// (`Road::footprint_corner_offsets`, curvature included), linearised in `(s, d, dpsi)` at `x` by central
/// differences, so the row is exact at `x`. `margin = obstacle_corner_margin + |kappa| length^2 / 8`
/// (the linearisation error and the sagitta of the footprint's long side in road coordinates; see
/// docs/CHOICES.md). Where the warm start is clear of the obstacle (exact footprint test) with one corner
/// past the band (the corner is not beside the obstacle in `s`), that corner's row holds the point where
/// the edge crosses the band instead (results version 8); with both past, each corner's bound is its own
/// offset. So `Delta = 0` needs no slack and the QP may not move them nearer.
fn corner_rows(
    config: &OptimizerConfig,
    vehicle: &VehicleParams,
    road: &model::Road,
    x: &[f64; 6],
    obstacle: &Obstacle,
    side: PassingSide,
    warm_start_clear: bool,
) -> [CornerRow; CORNER_ROWS] {
    let (s, d, dpsi) = (x[idx::S], x[idx::D], x[idx::DPSI]);
    let edge = ObstacleBand::new(config, vehicle, road, s, obstacle, side);
    let (sign, band) = (edge.sign, edge.band);
    let front = vehicle.footprint_center_offset() + 0.5 * vehicle.length;
    let rear = vehicle.footprint_center_offset() - 0.5 * vehicle.length;
    let offset =
        |lx: f64, s: f64, d: f64, dpsi: f64| road.point_offset(&model::Pose { s, d, dpsi }, lx, edge.ly);
    let pose = model::Pose { s, d, dpsi };
    let (past_front, past_rear) = (edge.past(road, &pose, front), edge.past(road, &pose, rear));
    // The points the two rows hold: the corners; for a clear warm start with one corner past the band, that
    // corner's row moves to the point of the edge where it crosses the band (the edge is straight, so the
    // rows keep everything between that point and the other corner inside the band; the part past it is
    // kept out of the obstacle's s-range by `past_band_s_limit`).
    let mut points = [front, rear];
    if warm_start_clear && (past_front > 0.0) != (past_rear > 0.0) {
        let t = (past_rear / (past_rear - past_front)).clamp(0.0, 1.0);
        let crossing = rear + t * (front - rear);
        points[usize::from(past_rear > 0.0)] = crossing;
    }
    const H: f64 = 1e-6;
    points.map(|lx| {
        let value = offset(lx, s, d, dpsi);
        // a clear warm start's point already past the band (both corners past it, or the crossing point by
        // rounding) is held at its own offset, so `Delta = 0` needs no slack
        let past_band = sign * (value - band) > 0.0;
        let bound = if warm_start_clear && past_band {
            value
        } else {
            band
        };
        let grad = [
            (offset(lx, s + H, d, dpsi) - offset(lx, s - H, d, dpsi)) / (2.0 * H),
            (offset(lx, s, d + H, dpsi) - offset(lx, s, d - H, dpsi)) / (2.0 * H),
            (offset(lx, s, d, dpsi + H) - offset(lx, s, d, dpsi - H)) / (2.0 * H),
        ]
        // central differences carry rounding of about 1e-10 (eps |offset| / H): a coefficient below 1e-8
        // is that noise (on a constant-curvature piece the offset does not depend on s), not a slope
        .map(|c| if c.abs() < 1e-8 { 0.0 } else { c });
        CornerRow {
            active: true,
            coef: grad.map(|c| sign * c),
            centre: [s, d, dpsi],
            upper: sign * (bound - value),
        }
    })
}

/// A bound on a step's arc length, m.
#[derive(Debug, Clone, Copy, PartialEq)]
enum SLimit {
    AtMost(f64),
    AtLeast(f64),
}

/// The arc-length bound that keeps the part of the footprint's obstacle-side edge that is past the band
/// (`d_obs - r - margin` passing right) out of the obstacle's s-range `s_obs +- (r + margin)`, for a clear
/// warm start whose corner rows were relaxed to a corner's own offset (`corner_rows`); `None` when no
/// corner is past the band. The edge between the two corners is a straight segment: the part past the band runs from
/// the point where it crosses the band to the corner past it (the whole edge when both are). Its s-extent
/// at the warm start, `[lo, hi]`, is before the obstacle or after it (the warm start is clear); a plan may
/// move along s by `s_obs - r - margin - hi` at most (before) or by `s_obs + r + margin - lo` at least
/// (after), never excluding its own position, so `Delta = 0` stays feasible. Corner arc lengths are the
/// tangent offsets divided by `1 - kappa d`; the heading's change within one QP step moves them by
/// `|l| dpsi`, which the margin covers with the lateral one.
fn past_band_s_limit(
    config: &OptimizerConfig,
    vehicle: &VehicleParams,
    road: &model::Road,
    x: &[f64; 6],
    obstacle: &Obstacle,
    side: PassingSide,
) -> Option<SLimit> {
    let pose = model::Pose {
        s: x[idx::S],
        d: x[idx::D],
        dpsi: x[idx::DPSI],
    };
    let edge = ObstacleBand::new(config, vehicle, road, pose.s, obstacle, side);
    let (front, rear) = (
        vehicle.footprint_center_offset() + 0.5 * vehicle.length,
        vehicle.footprint_center_offset() - 0.5 * vehicle.length,
    );
    let (past_front, past_rear) = (edge.past(road, &pose, front), edge.past(road, &pose, rear));
    if past_front <= 0.0 && past_rear <= 0.0 {
        return None;
    }
    let (sin, cos) = pose.dpsi.sin_cos();
    let ly = edge.ly;
    let stretch = 1.0 / (1.0 - road.curvature_at(pose.s) * pose.d).max(0.5);
    let corner_s = |lx: f64| pose.s + (lx * cos - ly * sin) * stretch;
    let (s_front, s_rear) = (corner_s(front), corner_s(rear));
    // the s-extent of the part past the band: the whole edge, or from where it crosses the band (a share
    // `t` of the way from the rear corner to the front one) to the corner past it
    let (from, to) = if past_front > 0.0 && past_rear > 0.0 {
        (s_rear, s_front)
    } else {
        let t = (-past_rear / (past_front - past_rear)).clamp(0.0, 1.0);
        let s_cross = s_rear + t * (s_front - s_rear);
        (s_cross, if past_front > 0.0 { s_front } else { s_rear })
    };
    let (lo, hi) = (from.min(to), from.max(to));
    let reach = obstacle.radius + edge.margin;
    if 0.5 * (lo + hi) < obstacle.s {
        Some(SLimit::AtMost(pose.s + (obstacle.s - reach - hi).max(0.0)))
    } else {
        Some(SLimit::AtLeast(pose.s + (obstacle.s + reach - lo).min(0.0)))
    }
}

/// For a state whose footprint is outside the obstacle's window (widened by `margin`, m): the arc length of
/// the centre of mass at which the footprint, at the state's heading, would reach the window, m, and whether
/// the state is before the obstacle (then that is an upper bound on `s`, else a lower one).
fn window_edge(vehicle: &VehicleParams, x: &[f64; 6], obstacle: &Obstacle, margin: f64) -> (f64, bool) {
    let reach = window_half_width(vehicle, x, obstacle, margin);
    let centre = footprint_centre_s(vehicle, x);
    let centre_offset = centre - x[idx::S];
    if centre < obstacle.s {
        (obstacle.s - reach - centre_offset, true)
    } else {
        (obstacle.s + reach - centre_offset, false)
    }
}

/// The smallest slacks `[sigma_s, sigma_d, sigma_vx]` with which `trajectory` satisfies `bounds` at steps
/// `0..=horizon`: zero for a trajectory inside every bound.
pub fn required_slack(bounds: &[StageBounds], trajectory: &Trajectory, horizon: usize) -> [f64; 3] {
    let mut sigma = [0.0_f64; 3];
    for (b, x) in bounds.iter().zip(&trajectory.states).take(horizon + 1) {
        for (f, (interval, value)) in [(b.s, x[idx::S]), (b.d, x[idx::D]), (b.vx, x[idx::VX])]
            .into_iter()
            .enumerate()
        {
            sigma[f] = sigma[f].max(interval[0] - value).max(value - interval[1]);
        }
        for row in &b.corners {
            sigma[1] = sigma[1].max(row.excess(x));
        }
    }
    sigma
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::{Road, RoadConfig};

    fn straight_at(d: f64, vx: f64, horizon: usize) -> Trajectory {
        let mut t = Trajectory::zeroed();
        t.len = horizon as u32;
        for k in 0..=horizon {
            t.states[k] = [vx * 0.1 * k as f64, d, 0.0, 0.0, vx, 0.0];
        }
        t
    }

    /// A horizon of `horizon` steps, the default vehicle and one obstacle of radius 1 m at `(s, d)` on the
    /// default straight road, with the centre-of-mass band (the heading-aware rows off: the tests below
    /// are of the band; the rows have their own).
    fn one_obstacle(horizon: usize, s: f64, d: f64) -> (OptimizerConfig, VehicleParams, Obstacle, Scene) {
        let config = OptimizerConfig {
            horizon,
            heading_aware_obstacles: false,
            ..OptimizerConfig::default()
        };
        let obstacle = Obstacle { s, d, radius: 1.0 };
        let scene = Scene::new(Road::new(&RoadConfig::default()), &[obstacle], 0.8, 0.0);
        (config, VehicleParams::default(), obstacle, scene)
    }

    #[test]
    fn lateral_reach_is_half_the_width_straight_and_grows_with_heading() {
        let v = VehicleParams::default();
        let road = Road::new(&RoadConfig::default());
        let (l, r) = lateral_reach(&road, &v, &[0.0, 0.5, 0.0, 0.0, 10.0, 0.0]);
        assert!((l - 0.92).abs() < 1e-12 && (r - 0.92).abs() < 1e-12);
        // heading right: the front corner swings out to the right, the rear corner to the left
        let (l, r) = lateral_reach(&road, &v, &[0.0, 0.5, -0.25, 0.0, 10.0, 0.0]);
        let front = v.footprint_center_offset() + 2.0;
        let rear = 2.0 - v.footprint_center_offset();
        assert!((r - (front * 0.25f64.sin() + 0.92 * 0.25f64.cos())).abs() < 1e-12);
        assert!((l - (rear * 0.25f64.sin() + 0.92 * 0.25f64.cos())).abs() < 1e-12);
        // the bound it gives is where road_margin reaches zero, on a curve too
        for kappa in [0.0, 0.025] {
            let road = Road::new(&RoadConfig::constant_curvature(kappa));
            let x = [10.0, -1.5, -0.25, 0.0, 10.0, 0.0];
            let (_, r) = lateral_reach(&road, &v, &x);
            let pose = model::Pose {
                s: 10.0,
                d: -1.5,
                dpsi: -0.25,
            };
            assert!((road.road_margin(&v, &pose) - (-1.5 - r - road.d_min)).abs() < 1e-12);
        }
    }

    #[test]
    fn bounds_grow_along_the_horizon_and_respect_the_road() {
        let config = OptimizerConfig {
            horizon: 10,
            ..OptimizerConfig::default()
        };
        let vehicle = VehicleParams::default();
        let scene = Scene::new(Road::new(&RoadConfig::default()), &[], 0.8, 0.0);
        let t = straight_at(2.0, 0.5, 10);
        let sides = PassingSides::of(&t, 10, &scene, &vehicle);
        let mut out = [StageBounds::default(); 11];
        stage_bounds(&config, &vehicle, &t, &scene, &sides, &mut out);
        assert_eq!(out[0].s, [-2.0, 2.0]);
        assert!((out[10].s[1] - (0.5 + 4.0)).abs() < 1e-12);
        // the road's left edge at 3.5 - 0.92 cuts d + 2
        assert!((out[0].d[1] - 2.58).abs() < 1e-12);
        assert!((out[10].d[0] - (2.0 - 2.4)).abs() < 1e-12);
        // vx never below 0
        assert_eq!(out[3].vx[0], 0.0);
        assert_eq!(required_slack(&out, &t, 10), [0.0; 3]);
    }

    #[test]
    fn an_obstacle_cuts_d_on_the_side_the_trajectory_takes_where_the_qp_could_reach_it() {
        let (config, vehicle, _, scene) = one_obstacle(20, 10.0, 0.0);
        let t = straight_at(-2.2, 10.0, 20);
        let sides = PassingSides::of(&t, 20, &scene, &vehicle);
        assert_eq!(sides.as_slice(), &[PassingSide::Right]);
        let mut out = [StageBounds::default(); 21];
        stage_bounds(&config, &vehicle, &t, &scene, &sides, &mut out);
        let clearance = 1.0 + 0.92;
        let mut beyond_warm_start_window = 0;
        for (k, b) in out.iter().enumerate() {
            let centre = t.states[k][0] - 0.19;
            // the footprint's s-range (half length 2) meets the obstacle's within the step's s bound
            let reachable = (centre - 10.0).abs() <= 2.0 + 1.0 + config.s_bound.at(k);
            if reachable {
                // the path is right of the band everywhere, so the band itself is the bound
                assert!((b.d[1] + clearance).abs() < 1e-12, "step {k}: {:?}", b.d);
                beyond_warm_start_window += usize::from((centre - 10.0).abs() > 3.0);
            } else {
                let free = -2.2 + config.d_bound.at(k);
                assert!((b.d[1] - free).abs() < 1e-12, "step {k}: {:?}", b.d);
            }
        }
        // steps where X^ itself is clear of the obstacle's s-range but a plan braking harder is not
        assert!(beyond_warm_start_window >= 4, "{beyond_warm_start_window}");
        assert_eq!(required_slack(&out, &t, 20), [0.0; 3]);
        // the same path 0.5 m closer to the obstacle needs 0.22 m of lateral slack beside it
        let close = straight_at(-1.7, 10.0, 20);
        let sigma = required_slack(&out, &close, 20);
        assert!((sigma[1] - 0.22).abs() < 1e-9, "{sigma:?}");
    }

    /// A warm start that is clear of the obstacle with its centre of mass on the obstacle's side of the band
    /// (still on the centre line before it swerves, or past it and back) keeps its own `d^_k` admissible:
    /// Delta = 0 needs no slack, and the QP may not move nearer the obstacle than the warm start there.
    #[test]
    fn a_clear_warm_start_inside_the_band_bounds_d_at_its_own_offset() {
        let (config, vehicle, _, scene) = one_obstacle(20, 20.0, 0.0);
        // on the centre line until 14 m (6 m before the obstacle), then right of it
        let mut t = straight_at(-2.2, 10.0, 20);
        for x in t.states.iter_mut().take(21) {
            if x[0] <= 14.0 {
                x[1] = 0.0;
            }
        }
        let sides = PassingSides::of(&t, 20, &scene, &vehicle);
        assert_eq!(sides.as_slice(), &[PassingSide::Right]);
        let mut out = [StageBounds::default(); 21];
        stage_bounds(&config, &vehicle, &t, &scene, &sides, &mut out);
        let early = (0..=20)
            .filter(|&k| t.states[k][0] <= 14.0 && t.states[k][0] - 0.19 >= 20.0 - 3.0 - config.s_bound.at(k))
            .collect::<Vec<_>>();
        assert!(!early.is_empty());
        for k in early {
            assert!(out[k].d[1].abs() < 1e-12, "step {k}: {:?}", out[k].d);
        }
        assert_eq!(required_slack(&out, &t, 20), [0.0; 3]);
    }

    /// A warm start that swerves right past the obstacle and then returns towards the centre line: before
    /// and after the obstacle its `d` is on the obstacle's side of the band, and there the step is kept on
    /// its side of the obstacle's window in `s` (a plan braking harder at that `d` would run into the
    /// obstacle from behind the warm start's position, or sit on it after). Delta = 0 still needs no slack.
    #[test]
    fn where_the_band_is_relaxed_outside_the_window_the_step_keeps_its_side_in_s() {
        let (config, vehicle, _, scene) = one_obstacle(40, 20.0, 0.0);
        let mut t = straight_at(-2.2, 10.0, 40);
        for x in t.states.iter_mut().take(41) {
            if x[0] < 14.0 {
                x[1] = 0.0;
            } else if x[0] > 24.0 {
                x[1] = -0.6;
            }
        }
        let sides = PassingSides::of(&t, 40, &scene, &vehicle);
        assert_eq!(sides.as_slice(), &[PassingSide::Right]);
        let mut out = [StageBounds::default(); 41];
        stage_bounds(&config, &vehicle, &t, &scene, &sides, &mut out);
        let reach = 2.0 + 1.0;
        let (mut before, mut after) = (0, 0);
        for (k, b) in out.iter().enumerate() {
            let x = t.states[k];
            let centre = x[0] - 0.19;
            let reachable = (centre - 20.0).abs() <= reach + config.s_bound.at(k);
            if !reachable || (centre - 20.0).abs() <= reach || x[1] < -1.92 {
                continue;
            }
            // relaxed to the warm start's own d, and cut in s at the window's edge
            assert!((b.d[1] - x[1]).abs() < 1e-12, "step {k}: {:?}", b.d);
            if centre < 20.0 {
                assert!(
                    (b.s[1] - (20.0 - reach + 0.19)).abs() < 1e-9,
                    "step {k}: {:?}",
                    b.s
                );
                before += 1;
            } else {
                assert!(
                    (b.s[0] - (20.0 + reach + 0.19)).abs() < 1e-9,
                    "step {k}: {:?}",
                    b.s
                );
                after += 1;
            }
        }
        assert!(before >= 1 && after >= 3, "{before} {after}");
        assert_eq!(required_slack(&out, &t, 40), [0.0; 3]);
        // a plan 3 m shorter than the warm start everywhere (braking harder) at the same d needs slack in s
        let mut shorter = t;
        for x in shorter.states.iter_mut().take(41) {
            x[0] -= 3.0;
        }
        assert!(required_slack(&out, &shorter, 40)[0] > 0.5);
    }

    /// Inside the obstacle's window a warm start that passes at an angle, with its centre of mass nearer the
    /// obstacle than the band while its footprint is clear, keeps its own `d` admissible (no slack) and is
    /// not cut in `s`.
    #[test]
    fn a_warm_start_passing_at_an_angle_inside_the_window_keeps_its_d() {
        let (config, vehicle, obstacle, scene) = one_obstacle(20, 10.0, 0.0);
        // the front beside the obstacle, heading 0.3 rad right: the front-left corner turns away from it
        let mut t = straight_at(-1.85, 0.0, 20);
        for x in t.states.iter_mut().take(21) {
            x[0] = 9.0;
            x[2] = -0.3;
        }
        let pose = model::Pose {
            s: 9.0,
            d: -1.85,
            dpsi: -0.3,
        };
        let clearance = scene.road.obstacle_clearance(&vehicle, &pose, &obstacle);
        assert!(clearance > 0.0, "{clearance}");
        let sides = PassingSides::of(&t, 20, &scene, &vehicle);
        let mut out = [StageBounds::default(); 21];
        stage_bounds(&config, &vehicle, &t, &scene, &sides, &mut out);
        for (k, b) in out.iter().enumerate() {
            assert!((b.d[1] + 1.85).abs() < 1e-12, "step {k}: {:?}", b.d);
            let ws = config.s_bound.at(k);
            assert!((b.s[0] - (9.0 - ws)).abs() < 1e-12 && (b.s[1] - (9.0 + ws)).abs() < 1e-12);
        }
        assert_eq!(required_slack(&out, &t, 20), [0.0; 3]);
    }

    /// The heading-aware rows: a warm start driving straight past the obstacle on its right with a clear
    /// footprint keeps Delta = 0 feasible with zero slack; a plan at the same offsets that turns the
    /// footprint towards the obstacle (its front-left corner into it) is cut off (needs lateral slack),
    /// while the centre-of-mass band alone lets it through. The rows are exact at the warm start.
    #[test]
    fn the_heading_aware_rows_cut_off_a_plan_that_turns_the_footprint_into_the_obstacle() {
        let (mut config, vehicle, obstacle, scene) = one_obstacle(20, 10.0, 0.0);
        config.heading_aware_obstacles = true;
        // right of the obstacle with 0.12 m between the footprint's side and it (more than the margin),
        // aligned with the road
        let d = -(1.0 + 0.92 + 0.12);
        let warm = straight_at(d, 10.0, 20);
        let sides = PassingSides::of(&warm, 20, &scene, &vehicle);
        assert_eq!(sides.as_slice(), &[PassingSide::Right]);
        let mut out = [StageBounds::default(); 21];
        stage_bounds(&config, &vehicle, &warm, &scene, &sides, &mut out);
        // Delta = 0: no slack
        assert_eq!(required_slack(&out, &warm, 20), [0.0; 3]);
        let beside = (0..=20).filter(|&k| out[k].corners[0].active).collect::<Vec<_>>();
        assert!(!beside.is_empty());
        // exact at the warm start: the row's value there is the corner's offset less the bound
        for &k in &beside {
            let pose = model::Pose {
                s: warm.states[k][0],
                d,
                dpsi: 0.0,
            };
            let left_front = scene.road.footprint_corner_offsets(&vehicle, &pose)[0];
            let bound = 0.0 - 1.0 - config.obstacle_corner_margin;
            assert!((out[k].corners[0].excess(&warm.states[k]) - (left_front - bound)).abs() < 1e-9);
        }
        // The same offsets, the footprint turned 0.15 rad to the left (towards the obstacle) at the steps
        // beside it: the front-left corner reaches 2.19 sin(0.15) - 0.92 (1 - cos 0.15) = 0.32 m further
        // left, into the obstacle by the exact test.
        let mut turned = warm;
        for &k in &beside {
            turned.states[k][2] = 0.15;
        }
        let overlapping = beside.iter().any(|&k| {
            let pose = model::Pose {
                s: turned.states[k][0],
                d,
                dpsi: 0.15,
            };
            scene.road.obstacle_clearance(&vehicle, &pose, &obstacle) < 0.0
        });
        assert!(overlapping, "the turned plan overlaps the obstacle");
        let sigma = required_slack(&out, &turned, 20);
        assert!(sigma[1] > 0.2, "cut off: needs lateral slack {sigma:?}");
        // the centre-of-mass band alone does not see it
        config.heading_aware_obstacles = false;
        let mut band = [StageBounds::default(); 21];
        stage_bounds(&config, &vehicle, &warm, &scene, &sides, &mut band);
        assert_eq!(required_slack(&band, &turned, 20), [0.0; 3]);
    }

    /// A clear warm start after the obstacle, turning back to the left, with its front-left corner past the
    /// band (beyond the obstacle in s) and its rear-left corner inside it: Delta = 0 needs no slack; the
    /// front row holds the point where the edge crosses the band (at the band there), so a plan that turns
    /// the footprint about the front corner and brings that point past the band needs slack (version 7's
    /// rows held the corner at its own offset and let it through); a plan that slides back along s into the
    /// obstacle at the warm start's offsets overlaps it by the exact test and is cut off by the s bound.
    #[test]
    fn a_corner_past_the_band_holds_the_edge_where_it_crosses_and_keeps_it_out_of_the_obstacle_in_s() {
        let (mut config, vehicle, obstacle, scene) = one_obstacle(20, 10.0, 0.0);
        config.heading_aware_obstacles = true;
        let horizon = 20;
        let (d, dpsi, s) = (-1.9, 0.2, 12.5);
        let mut warm = Trajectory::zeroed();
        warm.len = horizon as u32;
        for k in 0..=horizon {
            warm.states[k] = [s, d, dpsi, 0.0, 0.0, 0.0];
        }
        let pose = |x: &[f64; 6]| model::Pose {
            s: x[idx::S],
            d: x[idx::D],
            dpsi: x[idx::DPSI],
        };
        let clearance = |x: &[f64; 6]| scene.road.obstacle_clearance(&vehicle, &pose(x), &obstacle);
        assert!(clearance(&warm.states[0]) > 0.1, "the warm start is clear");
        let band = obstacle.d - obstacle.radius - config.obstacle_corner_margin;
        let corners = scene
            .road
            .footprint_corner_offsets(&vehicle, &pose(&warm.states[0]));
        assert!(
            corners[0] > band && corners[2] < band,
            "front-left past the band, rear-left inside it"
        );
        let sides = PassingSides::of(&warm, horizon, &scene, &vehicle);
        assert_eq!(sides.as_slice(), &[PassingSide::Right]);
        let mut out = [StageBounds::default(); 21];
        stage_bounds(&config, &vehicle, &warm, &scene, &sides, &mut out);
        assert_eq!(
            required_slack(&out, &warm, horizon),
            [0.0; 3],
            "Delta = 0 needs no slack"
        );
        assert!(out[0].corners[0].active && out[0].corners[0].excess(&warm.states[0]).abs() < 1e-9);
        // the s bound: the edge's part past the band must stay after the obstacle's s-range
        assert!(
            out[0].s[0] > s - 2.0,
            "a lower bound on s nearer than the step's window: {:?}",
            out[0].s
        );

        // turned 0.06 rad to the right about the front-left corner, which keeps its offset: the rear-left
        // corner swings 0.26 m left and stays inside the band, so version 7's rows (the corner past the
        // band held at its own offset, the other at the band) let it through; the point of the edge that
        // crossed the band moves 0.16 m past it
        let turn = -0.06;
        let (front, half_width) = (
            vehicle.footprint_center_offset() + 0.5 * vehicle.length,
            0.5 * vehicle.width,
        );
        let mut turned = warm;
        for x in turned.states.iter_mut().take(horizon + 1) {
            let offset_at = |dd: f64, h: f64| {
                scene.road.point_offset(
                    &model::Pose {
                        s: x[idx::S],
                        d: dd,
                        dpsi: h,
                    },
                    front,
                    half_width,
                )
            };
            let held = offset_at(x[idx::D], dpsi);
            x[idx::D] += held - offset_at(x[idx::D], dpsi + turn);
            x[idx::DPSI] = dpsi + turn;
        }
        let turned_corners = scene
            .road
            .footprint_corner_offsets(&vehicle, &pose(&turned.states[0]));
        assert!(
            (turned_corners[0] - corners[0]).abs() < 1e-9 && turned_corners[2] < band,
            "{turned_corners:?}"
        );
        let sigma = required_slack(&out, &turned, horizon);
        assert!(sigma[1] > 0.1, "the turned plan is cut off: {sigma:?}");

        // slid back 2.5 m along s at the warm start's offsets and heading
        let mut slid = warm;
        for x in slid.states.iter_mut().take(horizon + 1) {
            x[idx::S] -= 2.5;
        }
        assert!(
            clearance(&slid.states[0]) < 0.0,
            "the slid plan overlaps: {}",
            clearance(&slid.states[0])
        );
        let sigma = required_slack(&out, &slid, horizon);
        assert!(sigma[0] > 0.5, "the slid plan is cut off in s: {sigma:?}");
    }
}
