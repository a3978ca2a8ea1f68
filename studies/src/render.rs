//! Pictures of runs, like the paper's Fig. 3: the road, the obstacle and vehicle footprints along the path,
//! and the front-force plot with commanded vs actual forces inside the true and assumed friction ellipses.

use model::{Obstacle, Road, VehicleParams};

use crate::svg::{Panel, Svg, nice_ticks};
use runtime::record::TickRecord;

/// One path to draw on the map: poses `(s, d, dpsi)`, a colour and a legend label.
pub struct PathLayer<'a> {
    pub label: &'a str,
    pub colour: &'a str,
    pub poses: Vec<(f64, f64, f64)>,
    /// Draw a footprint every this many poses (0: none).
    pub footprint_every: usize,
}

/// The four corners of the footprint at a pose, Cartesian, m.
pub(crate) fn footprint_polygon(
    road: &Road,
    vehicle: &VehicleParams,
    pose: (f64, f64, f64),
) -> Vec<(f64, f64)> {
    let (x, y, heading_ref) = road.to_cartesian(pose.0, pose.1);
    let h = heading_ref + pose.2;
    let (sin, cos) = h.sin_cos();
    let c = vehicle.footprint_center_offset();
    let (hl, hw) = (0.5 * vehicle.length, 0.5 * vehicle.width);
    [(c + hl, hw), (c + hl, -hw), (c - hl, -hw), (c - hl, hw)]
        .iter()
        .map(|(lx, ly)| (x + lx * cos - ly * sin, y + lx * sin + ly * cos))
        .collect()
}

fn draw_map(
    svg: &mut Svg,
    area: (f64, f64, f64, f64),
    road: &Road,
    vehicle: &VehicleParams,
    obstacles: &[Obstacle],
    layers: &[PathLayer],
) {
    let (s_lo, s_hi) = layers
        .iter()
        .flat_map(|l| l.poses.iter().map(|p| p.0))
        .chain(obstacles.iter().map(|o| o.s))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| {
            (lo.min(s), hi.max(s))
        });
    let (s_lo, s_hi) = if s_lo.is_finite() {
        (s_lo - 5.0, s_hi + 8.0)
    } else {
        (0.0, 50.0)
    };
    let edge = |d: f64| -> Vec<(f64, f64)> {
        let n = 200;
        (0..=n)
            .map(|i| {
                let s = s_lo + (s_hi - s_lo) * f64::from(i) / f64::from(n);
                let (x, y, _) = road.to_cartesian(s, d);
                (x, y)
            })
            .collect()
    };
    let (left, right, centre) = (edge(road.d_max), edge(road.d_min), edge(0.0));
    let all: Vec<(f64, f64)> = left.iter().chain(right.iter()).copied().collect();
    let xr = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
        (a.min(p.0), b.max(p.0))
    });
    let yr = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
        (a.min(p.1), b.max(p.1))
    });
    let panel = Panel::equal_aspect(
        area.0,
        area.1,
        area.2,
        area.3,
        (xr.0 - 1.0, xr.1 + 1.0),
        (yr.0 - 1.0, yr.1 + 1.0),
    );
    let mut band = left.clone();
    band.extend(right.iter().rev());
    svg.polygon(&panel, &band, "#eeeeee", "none", 1.0);
    svg.polyline(&panel, &left, "#222", 1.5, None);
    svg.polyline(&panel, &right, "#222", 1.5, None);
    svg.polyline(&panel, &centre, "#999", 0.8, Some("6 4"));
    for o in obstacles {
        let (x, y, _) = road.to_cartesian(o.s, o.d);
        svg.circle(&panel, x, y, o.radius * panel.scale_x(), "#d62728", "#8b0000");
    }
    // footprints first, every path on top of them
    for layer in layers.iter().filter(|l| l.footprint_every > 0) {
        for pose in layer.poses.iter().step_by(layer.footprint_every) {
            let corners = footprint_polygon(road, vehicle, *pose);
            svg.polygon(&panel, &corners, "#888888", layer.colour, 0.35);
        }
    }
    for layer in layers {
        let path: Vec<(f64, f64)> = layer
            .poses
            .iter()
            .map(|p| {
                let (x, y, _) = road.to_cartesian(p.0, p.1);
                (x, y)
            })
            .collect();
        svg.polyline(&panel, &path, layer.colour, 1.8, None);
    }
    let ticks = nice_ticks(panel.xmin, panel.xmax, 6);
    let yticks = nice_ticks(panel.ymin, panel.ymax, 5);
    svg.axes(&panel, "x [m]", "y [m]", &ticks, &yticks);
    for (i, layer) in layers.iter().enumerate() {
        let y = area.1 + 14.0 + 16.0 * i as f64;
        svg.text_fill(area.0 + 8.0, y, 12.0, "start", layer.colour, "\u{25A0}");
        svg.text(area.0 + 22.0, y, 12.0, "start", layer.label);
    }
}

fn ellipse(a: f64, b: f64) -> Vec<(f64, f64)> {
    (0..=120)
        .map(|i| {
            let t = std::f64::consts::TAU * f64::from(i) / 120.0;
            (a * t.cos(), b * t.sin())
        })
        .collect()
}

/// The Fig. 3-like picture of one run: map with footprints on the left, front forces on the right.
pub fn run_picture(
    title: &str,
    road: &Road,
    vehicle: &VehicleParams,
    obstacles: &[Obstacle],
    records: &[TickRecord],
    mu_true: f64,
    mu_assumed: f64,
) -> String {
    let mut svg = Svg::new(1100.0, 470.0);
    svg.text(550.0, 22.0, 15.0, "middle", title);
    let poses: Vec<(f64, f64, f64)> = records.iter().map(|r| (r.s, r.d, r.dpsi)).collect();
    let layer = PathLayer {
        label: "vehicle (footprint every 0.3 s)",
        colour: "#1f3a93",
        poses,
        footprint_every: 3,
    };
    draw_map(
        &mut svg,
        (60.0, 40.0, 620.0, 380.0),
        road,
        vehicle,
        obstacles,
        &[layer],
    );

    // Front force plot in kN: Fyf horizontal, Fx vertical (total longitudinal force).
    let kn = 1e-3;
    let big = mu_true.max(mu_assumed) * vehicle.weight() * kn * 1.1;
    let side = mu_true.max(mu_assumed) * vehicle.fz_front() * kn * 1.25;
    let panel = Panel {
        x0: 770.0,
        y0: 80.0,
        w: 300.0,
        h: 340.0,
        xmin: -side,
        xmax: side,
        ymin: -big,
        ymax: big * 0.6,
    };
    svg.clip_to(&panel);
    let clip = |v: f64, lo: f64, hi: f64| v.clamp(lo, hi);
    svg.polyline(
        &panel,
        &ellipse(mu_true * vehicle.fz_front() * kn, mu_true * vehicle.weight() * kn),
        "#000",
        1.5,
        None,
    );
    svg.polyline(
        &panel,
        &ellipse(
            mu_assumed * vehicle.fz_front() * kn,
            mu_assumed * vehicle.weight() * kn,
        ),
        "#000",
        1.2,
        Some("6 4"),
    );
    for r in records {
        let (cx, cy) = (
            clip(r.fyf_cmd * kn, -side, side),
            clip(r.fx_cmd * kn, -big, big * 0.6),
        );
        svg.cross(&panel, cx, cy, 3.5, "#1f77b4");
        let (ax, ay) = (r.fyf_act * kn, (r.fxf_act + r.fxr_act) * kn);
        svg.circle(&panel, ax, ay, 3.0, "none", "#d62dbf");
    }
    svg.end_clip();
    svg.axes(
        &panel,
        "front lateral force Fyf [kN]",
        "longitudinal force Fx [kN]",
        &nice_ticks(-side, side, 4),
        &nice_ticks(-big, big * 0.6, 6),
    );
    svg.text_fill(770.0, 52.0, 11.0, "start", "#1f77b4", "x commanded");
    svg.text_fill(
        850.0,
        52.0,
        11.0,
        "start",
        "#d62dbf",
        "o delivered (front Fyf, total Fx)",
    );
    svg.text(
        770.0,
        68.0,
        11.0,
        "start",
        &format!("solid: true mu {mu_true:.2}   dashed: assumed mu {mu_assumed:.2}"),
    );
    svg.finish()
}

/// Several paths on one map (SAA-RTI vs SSS-MPC, or the local-minima trajectories).
pub fn paths_picture(
    title: &str,
    road: &Road,
    vehicle: &VehicleParams,
    obstacles: &[Obstacle],
    layers: &[PathLayer],
) -> String {
    let mut svg = Svg::new(760.0, 470.0);
    svg.text(380.0, 22.0, 15.0, "middle", title);
    draw_map(
        &mut svg,
        (60.0, 40.0, 660.0, 380.0),
        road,
        vehicle,
        obstacles,
        layers,
    );
    svg.finish()
}
