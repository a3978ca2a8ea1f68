//! A small SVG writer: enough for the run pictures (road, obstacle, footprints, force plots) with no system
//! packages needed to render them.

use std::fmt::Write;

/// An SVG document built in memory, with user coordinates mapped to pixels by panels.
pub struct Svg {
    width: f64,
    height: f64,
    body: String,
    clips: usize,
}

/// A rectangular plot area with a linear map from data to pixel coordinates (y up).
#[derive(Debug, Clone, Copy)]
pub struct Panel {
    /// Pixel origin and size of the plotting area.
    pub x0: f64,
    pub y0: f64,
    pub w: f64,
    pub h: f64,
    /// Data ranges shown.
    pub xmin: f64,
    pub xmax: f64,
    pub ymin: f64,
    pub ymax: f64,
}

impl Panel {
    /// A panel whose data ranges are grown to keep x and y at the same scale (for maps).
    pub fn equal_aspect(x0: f64, y0: f64, w: f64, h: f64, xr: (f64, f64), yr: (f64, f64)) -> Self {
        let (mut xmin, mut xmax, mut ymin, mut ymax) = (xr.0, xr.1, yr.0, yr.1);
        let scale = ((xmax - xmin) / w).max((ymax - ymin) / h);
        let (cx, cy) = (0.5 * (xmin + xmax), 0.5 * (ymin + ymax));
        xmin = cx - 0.5 * scale * w;
        xmax = cx + 0.5 * scale * w;
        ymin = cy - 0.5 * scale * h;
        ymax = cy + 0.5 * scale * h;
        Self {
            x0,
            y0,
            w,
            h,
            xmin,
            xmax,
            ymin,
            ymax,
        }
    }

    pub fn px(&self, x: f64) -> f64 {
        self.x0 + (x - self.xmin) / (self.xmax - self.xmin) * self.w
    }

    pub fn py(&self, y: f64) -> f64 {
        self.y0 + self.h - (y - self.ymin) / (self.ymax - self.ymin) * self.h
    }

    /// Pixels per data unit along x.
    pub fn scale_x(&self) -> f64 {
        self.w / (self.xmax - self.xmin)
    }
}

impl Svg {
    pub fn new(width: f64, height: f64) -> Self {
        Self {
            width,
            height,
            body: String::new(),
            clips: 0,
        }
    }

    pub fn polyline(
        &mut self,
        panel: &Panel,
        points: &[(f64, f64)],
        stroke: &str,
        width: f64,
        dash: Option<&str>,
    ) {
        if points.is_empty() {
            return;
        }
        let mut d = String::new();
        for (i, (x, y)) in points.iter().enumerate() {
            let _ = write!(
                d,
                "{}{:.2},{:.2} ",
                if i == 0 { "M" } else { "L" },
                panel.px(*x),
                panel.py(*y)
            );
        }
        let dash = dash
            .map(|d| format!(" stroke-dasharray=\"{d}\""))
            .unwrap_or_default();
        let _ = writeln!(
            self.body,
            "<path d=\"{d}\" fill=\"none\" stroke=\"{stroke}\" stroke-width=\"{width}\"{dash}/>"
        );
    }

    pub fn polygon(&mut self, panel: &Panel, points: &[(f64, f64)], fill: &str, stroke: &str, opacity: f64) {
        let pts: Vec<String> = points
            .iter()
            .map(|(x, y)| format!("{:.2},{:.2}", panel.px(*x), panel.py(*y)))
            .collect();
        let _ = writeln!(
            self.body,
            "<polygon points=\"{}\" fill=\"{fill}\" fill-opacity=\"{opacity}\" stroke=\"{stroke}\" stroke-width=\"0.8\"/>",
            pts.join(" ")
        );
    }

    pub fn circle(&mut self, panel: &Panel, x: f64, y: f64, r_px: f64, fill: &str, stroke: &str) {
        let _ = writeln!(
            self.body,
            "<circle cx=\"{:.2}\" cy=\"{:.2}\" r=\"{r_px:.2}\" fill=\"{fill}\" stroke=\"{stroke}\" stroke-width=\"1\"/>",
            panel.px(x),
            panel.py(y)
        );
    }

    pub fn cross(&mut self, panel: &Panel, x: f64, y: f64, size_px: f64, stroke: &str) {
        let (cx, cy) = (panel.px(x), panel.py(y));
        let _ = writeln!(
            self.body,
            "<path d=\"M{:.2},{:.2} L{:.2},{:.2} M{:.2},{:.2} L{:.2},{:.2}\" stroke=\"{stroke}\" stroke-width=\"1.2\"/>",
            cx - size_px,
            cy - size_px,
            cx + size_px,
            cy + size_px,
            cx - size_px,
            cy + size_px,
            cx + size_px,
            cy - size_px
        );
    }

    /// Clip what follows (until [`Svg::end_clip`]) to the panel's plotting area.
    pub fn clip_to(&mut self, panel: &Panel) {
        self.clips += 1;
        let id = format!("clip{}", self.clips);
        let _ = writeln!(
            self.body,
            "<clipPath id=\"{id}\"><rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\"/></clipPath><g clip-path=\"url(#{id})\">",
            panel.x0, panel.y0, panel.w, panel.h
        );
    }

    pub fn end_clip(&mut self) {
        self.body.push_str("</g>\n");
    }

    pub fn text(&mut self, x_px: f64, y_px: f64, size: f64, anchor: &str, text: &str) {
        self.text_fill(x_px, y_px, size, anchor, "#000", text);
    }

    pub fn text_fill(&mut self, x_px: f64, y_px: f64, size: f64, anchor: &str, fill: &str, text: &str) {
        let escaped = text
            .replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;");
        let _ = writeln!(
            self.body,
            "<text x=\"{x_px:.1}\" y=\"{y_px:.1}\" font-family=\"sans-serif\" font-size=\"{size}\" text-anchor=\"{anchor}\" fill=\"{fill}\">{escaped}</text>"
        );
    }

    /// A frame with ticks and labels around a panel.
    pub fn axes(&mut self, panel: &Panel, xlabel: &str, ylabel: &str, xticks: &[f64], yticks: &[f64]) {
        let _ = writeln!(
            self.body,
            "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"none\" stroke=\"#444\" stroke-width=\"0.8\"/>",
            panel.x0, panel.y0, panel.w, panel.h
        );
        for &t in xticks {
            let x = panel.px(t);
            let _ = writeln!(
                self.body,
                "<line x1=\"{x:.1}\" y1=\"{:.1}\" x2=\"{x:.1}\" y2=\"{:.1}\" stroke=\"#444\" stroke-width=\"0.8\"/>",
                panel.y0 + panel.h,
                panel.y0 + panel.h + 4.0
            );
            self.text(x, panel.y0 + panel.h + 16.0, 11.0, "middle", &format_tick(t));
        }
        for &t in yticks {
            let y = panel.py(t);
            let _ = writeln!(
                self.body,
                "<line x1=\"{:.1}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"#444\" stroke-width=\"0.8\"/>",
                panel.x0 - 4.0,
                panel.x0
            );
            self.text(panel.x0 - 6.0, y + 4.0, 11.0, "end", &format_tick(t));
        }
        self.text(
            panel.x0 + panel.w / 2.0,
            panel.y0 + panel.h + 32.0,
            12.0,
            "middle",
            xlabel,
        );
        let (lx, ly) = (panel.x0 - 44.0, panel.y0 + panel.h / 2.0);
        let escaped = ylabel.replace('&', "&amp;").replace('<', "&lt;");
        let _ = writeln!(
            self.body,
            "<text x=\"{lx:.1}\" y=\"{ly:.1}\" font-family=\"sans-serif\" font-size=\"12\" text-anchor=\"middle\" transform=\"rotate(-90 {lx:.1} {ly:.1})\">{escaped}</text>"
        );
    }

    pub fn finish(self) -> String {
        format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n{}</svg>\n",
            self.body,
            w = self.width,
            h = self.height
        )
    }
}

fn format_tick(t: f64) -> String {
    if t == t.round() {
        format!("{t:.0}")
    } else {
        format!("{t:.1}")
    }
}

/// About `n` round tick values covering [lo, hi].
pub fn nice_ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let span = (hi - lo).max(1e-9);
    let raw = span / n.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let start = (lo / step).ceil() * step;
    (0..)
        .map(|i| start + f64::from(i) * step)
        .take_while(|t| *t <= hi + 1e-9 * span)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(nice_ticks(0.0, 10.0, 5), vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        let t = nice_ticks(-7300.0, 7300.0, 4);
        assert!(t.contains(&0.0) && t.iter().all(|v| (v / 5000.0).fract() == 0.0));
    }

    #[test]
    fn panel_maps_corners() {
        let p = Panel {
            x0: 10.0,
            y0: 20.0,
            w: 100.0,
            h: 50.0,
            xmin: 0.0,
            xmax: 1.0,
            ymin: 0.0,
            ymax: 1.0,
        };
        assert_eq!((p.px(0.0), p.py(0.0)), (10.0, 70.0));
        assert_eq!((p.px(1.0), p.py(1.0)), (110.0, 20.0));
        let svg = Svg::new(10.0, 10.0).finish();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    }
}
