//! A minimal SVG writer: panels with linear axes, nice ticks, lines,
//! shapes and text. Written by hand rather than with a plotting crate so
//! that plots need no font files or system libraries and are byte-for-byte
//! deterministic (coordinates are printed with two decimals).

use std::fmt::Write;

/// A color-blind-safe palette (Okabe–Ito), cycled by index.
pub const PALETTE: [&str; 8] = [
    "#0072b2", "#d55e00", "#009e73", "#cc79a7", "#e69f00", "#56b4e9", "#f0e442", "#000000",
];

/// The palette color for index `i`.
pub fn color(i: usize) -> &'static str {
    PALETTE[i % PALETTE.len()]
}

/// `x,y x,y …` with two decimals.
fn points(pts: &[(f64, f64)]) -> String {
    let mut d = String::new();
    for (i, (x, y)) in pts.iter().enumerate() {
        let _ = write!(d, "{}{x:.2},{y:.2}", if i == 0 { "" } else { " " });
    }
    d
}

/// An SVG document being written.
pub struct Svg {
    width: f64,
    height: f64,
    body: String,
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

impl Svg {
    /// An empty document of this size in pixels.
    pub fn new(width: f64, height: f64) -> Self {
        Svg {
            width,
            height,
            body: String::new(),
        }
    }

    /// A polyline through pixel points.
    pub fn polyline(
        &mut self,
        pts: &[(f64, f64)],
        stroke: &str,
        width: f64,
        dash: Option<&str>,
        opacity: f64,
    ) {
        if pts.len() < 2 {
            return;
        }
        let d = points(pts);
        let dash = dash.map_or(String::new(), |d| format!(" stroke-dasharray=\"{d}\""));
        let _ = writeln!(
            self.body,
            "<polyline points=\"{d}\" fill=\"none\" stroke=\"{stroke}\" stroke-width=\"{width}\" stroke-opacity=\"{opacity}\" stroke-linejoin=\"round\"{dash}/>"
        );
    }

    /// A closed polygon.
    pub fn polygon(
        &mut self,
        pts: &[(f64, f64)],
        fill: &str,
        fill_opacity: f64,
        stroke: &str,
        dash: Option<&str>,
    ) {
        let d = points(pts);
        let dash = dash.map_or(String::new(), |d| format!(" stroke-dasharray=\"{d}\""));
        let _ = writeln!(
            self.body,
            "<polygon points=\"{d}\" fill=\"{fill}\" fill-opacity=\"{fill_opacity}\" stroke=\"{stroke}\" stroke-width=\"1.5\"{dash}/>"
        );
    }

    /// A rectangle.
    pub fn rect(&mut self, x: f64, y: f64, w: f64, h: f64, fill: &str, stroke: Option<&str>) {
        let stroke = stroke.map_or(String::new(), |s| format!(" stroke=\"{s}\""));
        let _ = writeln!(
            self.body,
            "<rect x=\"{x:.2}\" y=\"{y:.2}\" width=\"{w:.2}\" height=\"{h:.2}\" fill=\"{fill}\" shape-rendering=\"crispEdges\"{stroke}/>"
        );
    }

    /// A circle.
    pub fn circle(&mut self, x: f64, y: f64, r: f64, fill: &str, stroke: &str) {
        let _ = writeln!(
            self.body,
            "<circle cx=\"{x:.2}\" cy=\"{y:.2}\" r=\"{r}\" fill=\"{fill}\" stroke=\"{stroke}\"/>"
        );
    }

    /// A cross marker.
    pub fn cross(&mut self, x: f64, y: f64, r: f64, stroke: &str) {
        self.polyline(&[(x - r, y - r), (x + r, y + r)], stroke, 1.5, None, 1.0);
        self.polyline(&[(x - r, y + r), (x + r, y - r)], stroke, 1.5, None, 1.0);
    }

    /// Text; `anchor` is `start`, `middle` or `end`.
    pub fn text(&mut self, x: f64, y: f64, s: &str, size: f64, anchor: &str) {
        let _ = writeln!(
            self.body,
            "<text x=\"{x:.2}\" y=\"{y:.2}\" font-size=\"{size}\" text-anchor=\"{anchor}\">{}</text>",
            esc(s)
        );
    }

    /// Vertical text (axis labels).
    pub fn vtext(&mut self, x: f64, y: f64, s: &str, size: f64) {
        let _ = writeln!(
            self.body,
            "<text x=\"{x:.2}\" y=\"{y:.2}\" font-size=\"{size}\" text-anchor=\"middle\" transform=\"rotate(-90 {x:.2} {y:.2})\">{}</text>",
            esc(s)
        );
    }

    /// The finished document.
    pub fn finish(self) -> String {
        format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\">\n<rect width=\"{w}\" height=\"{h}\" fill=\"white\"/>\n{}</svg>\n",
            self.body,
            w = self.width,
            h = self.height
        )
    }
}

/// A rectangle of the document with linear data axes.
#[derive(Debug, Clone, Copy)]
pub struct Panel {
    /// Left edge, px.
    pub left: f64,
    /// Top edge, px.
    pub top: f64,
    /// Width, px.
    pub width: f64,
    /// Height, px.
    pub height: f64,
    /// Data range along x.
    pub x: (f64, f64),
    /// Data range along y.
    pub y: (f64, f64),
}

impl Panel {
    /// Data to pixels.
    pub fn at(&self, x: f64, y: f64) -> (f64, f64) {
        let fx = (x - self.x.0) / (self.x.1 - self.x.0);
        let fy = (y - self.y.0) / (self.y.1 - self.y.0);
        (
            self.left + fx * self.width,
            self.top + (1.0 - fy) * self.height,
        )
    }

    /// The frame, ticks with labels, axis labels and a title.
    pub fn axes(&self, svg: &mut Svg, xlabel: &str, ylabel: &str, title: &str) {
        svg.rect(
            self.left,
            self.top,
            self.width,
            self.height,
            "none",
            Some("#444"),
        );
        for t in ticks(self.x) {
            let (px, py) = self.at(t, self.y.0);
            svg.polyline(&[(px, py), (px, py + 4.0)], "#444", 1.0, None, 1.0);
            svg.text(px, py + 16.0, &label(t), 11.0, "middle");
        }
        for t in ticks(self.y) {
            let (px, py) = self.at(self.x.0, t);
            svg.polyline(&[(px - 4.0, py), (px, py)], "#444", 1.0, None, 1.0);
            svg.text(px - 6.0, py + 4.0, &label(t), 11.0, "end");
        }
        svg.text(
            self.left + self.width / 2.0,
            self.top + self.height + 34.0,
            xlabel,
            13.0,
            "middle",
        );
        svg.vtext(self.left - 44.0, self.top + self.height / 2.0, ylabel, 13.0);
        svg.text(
            self.left + self.width / 2.0,
            self.top - 10.0,
            title,
            14.0,
            "middle",
        );
    }

    /// A data-space polyline, clipped to the panel by dropping points
    /// outside it (plots here stay inside their ranges by construction).
    pub fn line(
        &self,
        svg: &mut Svg,
        pts: &[(f64, f64)],
        stroke: &str,
        width: f64,
        dash: Option<&str>,
        opacity: f64,
    ) {
        let px: Vec<(f64, f64)> = pts
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .map(|(x, y)| self.at(*x, *y))
            .collect();
        svg.polyline(&px, stroke, width, dash, opacity);
    }
}

/// Ticks at 1, 2 or 5 times a power of ten, about five of them.
pub fn ticks((lo, hi): (f64, f64)) -> Vec<f64> {
    let span = hi - lo;
    if !(span > 0.0) || !span.is_finite() {
        return vec![lo];
    }
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| span / s <= 7.0)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|i| i as f64 * step).collect()
}

fn label(v: f64) -> String {
    let v = if v.abs() < 1e-12 { 0.0 } else { v };
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_string()
    } else {
        s.to_string()
    }
}

/// A range covering `values` with 5 % padding (and a unit one if empty or flat).
pub fn range(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values {
        if v.is_finite() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if !(lo <= hi) {
        return (0.0, 1.0);
    }
    let pad = 0.05 * (hi - lo).max(1e-9);
    if hi - lo < 1e-9 {
        return (lo - 0.5, hi + 0.5);
    }
    (lo - pad, hi + pad)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_inside() {
        let t = ticks((-0.93, 1.07));
        assert!(t.len() >= 3 && t.len() <= 8, "{t:?}");
        assert!(t.iter().all(|v| (-0.93..=1.07).contains(v)));
        let step = t[1] - t[0];
        assert!(
            [0.2, 0.5, 0.25, 1.0]
                .iter()
                .any(|s| (step - s).abs() < 1e-12),
            "{step}"
        );
    }

    #[test]
    fn labels_are_short() {
        assert_eq!(label(0.5000000001), "0.5");
        assert_eq!(label(-1e-15), "0");
        assert_eq!(label(2.0), "2");
    }
}
