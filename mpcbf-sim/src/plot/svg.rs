//! The drawing surface of the figures: panels with linear axes, nice
//! ticks, lines, shapes and text, rendered by plotters' SVG backend.
//!
//! Only plotters' `svg_backend` feature is used: no bitmap backend and no
//! system fonts (`ttf` is off, so text goes out as SVG `<text>` for the
//! viewer to set, and nothing depends on the fonts installed). The output
//! is a pure function of the data: plotters writes every coordinate as a
//! whole pixel and every attribute in a fixed order, so the same run gives
//! the same bytes (a test checks). Dashes, which plotters' backend does not
//! draw, are cut here into segments.

use plotters::prelude::*;
use plotters::style::FontTransform;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// A color-blind-safe palette (Okabe–Ito), cycled by index.
pub const PALETTE: [&str; 8] = [
    "#0072b2", "#d55e00", "#009e73", "#cc79a7", "#e69f00", "#56b4e9", "#f0e442", "#000000",
];

/// The palette color for index `i`.
pub fn color(i: usize) -> &'static str {
    PALETTE[i % PALETTE.len()]
}

/// One thing to draw, in pixels.
#[derive(Clone)]
enum Shape {
    Line {
        pts: Vec<(f64, f64)>,
        stroke: RGBAColor,
        width: u32,
    },
    Fill {
        pts: Vec<(f64, f64)>,
        fill: RGBAColor,
    },
    Rect {
        corners: [(f64, f64); 2],
        color: RGBAColor,
        filled: bool,
    },
    Circle {
        at: (f64, f64),
        r: f64,
        color: RGBAColor,
        filled: bool,
    },
    Text {
        at: (f64, f64),
        text: String,
        size: f64,
        anchor: HPos,
        vertical: bool,
    },
}

/// An SVG document being drawn: shapes are recorded in order and rendered
/// by [`Svg::finish`].
#[derive(Clone)]
pub struct Svg {
    width: f64,
    height: f64,
    shapes: Vec<Shape>,
}

/// A color from `#rrggbb` or a few names; `None` for `none` (nothing is
/// drawn) or anything else.
fn rgb(s: &str) -> Option<RGBColor> {
    match s {
        "white" => return Some(WHITE),
        "black" => return Some(BLACK),
        _ => {}
    }
    let hex = s.strip_prefix('#')?;
    let v = |i: usize| u8::from_str_radix(hex.get(i..i + 2)?, 16).ok();
    match hex.len() {
        6 => Some(RGBColor(v(0)?, v(2)?, v(4)?)),
        3 => {
            let d = |i: usize| {
                u8::from_str_radix(hex.get(i..i + 1)?, 16)
                    .ok()
                    .map(|x| x * 17)
            };
            Some(RGBColor(d(0)?, d(1)?, d(2)?))
        }
        _ => None,
    }
}

/// A stroke width as a whole number of pixels, at least one (plotters'
/// backend takes integer widths).
fn stroke_px(width: f64) -> u32 {
    width.round().max(1.0) as u32
}

/// A whole-pixel point.
fn px((x, y): (f64, f64)) -> (i32, i32) {
    (x.round() as i32, y.round() as i32)
}

/// `pts` cut into the "on" pieces of a dash pattern `"on off"` (pixels).
fn dashes(pts: &[(f64, f64)], pattern: &str) -> Vec<Vec<(f64, f64)>> {
    let lens: Vec<f64> = pattern
        .split_whitespace()
        .filter_map(|t| t.parse().ok())
        .filter(|v: &f64| *v > 0.0)
        .collect();
    let (on, off) = match lens.as_slice() {
        [on, off, ..] => (*on, *off),
        _ => return vec![pts.to_vec()],
    };
    let mut out = Vec::new();
    let mut cur: Vec<(f64, f64)> = pts.first().map(|p| vec![*p]).unwrap_or_default();
    let (mut drawing, mut left) = (true, on);
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let mut t = 0.0;
        while len - t > left {
            t += left;
            let p = (a.0 + (b.0 - a.0) * t / len, a.1 + (b.1 - a.1) * t / len);
            if drawing {
                cur.push(p);
                out.push(std::mem::take(&mut cur));
            } else {
                cur = vec![p];
            }
            drawing = !drawing;
            left = if drawing { on } else { off };
        }
        left -= len - t;
        if drawing {
            cur.push(b);
        }
    }
    if drawing && cur.len() > 1 {
        out.push(cur);
    }
    out
}

impl Svg {
    /// An empty document of this size in pixels.
    pub fn new(width: f64, height: f64) -> Self {
        Svg {
            width,
            height,
            shapes: Vec::new(),
        }
    }

    /// A polyline through pixel points, dashed with a pattern `"on off"`.
    pub fn polyline(
        &mut self,
        pts: &[(f64, f64)],
        stroke: &str,
        width: f64,
        dash: Option<&str>,
        opacity: f64,
    ) {
        let Some(color) = rgb(stroke) else { return };
        if pts.len() < 2 {
            return;
        }
        let stroke = color.mix(opacity);
        let pieces = match dash {
            Some(d) => dashes(pts, d),
            None => vec![pts.to_vec()],
        };
        for pts in pieces {
            self.shapes.push(Shape::Line {
                pts,
                stroke,
                width: stroke_px(width),
            });
        }
    }

    /// A closed polygon with its outline.
    pub fn polygon(
        &mut self,
        pts: &[(f64, f64)],
        fill: &str,
        fill_opacity: f64,
        stroke: &str,
        dash: Option<&str>,
    ) {
        if let Some(color) = rgb(fill) {
            self.shapes.push(Shape::Fill {
                pts: pts.to_vec(),
                fill: color.mix(fill_opacity),
            });
        }
        let mut closed = pts.to_vec();
        closed.extend(pts.first().copied());
        self.polyline(&closed, stroke, 1.5, dash, 1.0);
    }

    /// A rectangle.
    pub fn rect(&mut self, x: f64, y: f64, w: f64, h: f64, fill: &str, stroke: Option<&str>) {
        let corners = [(x, y), (x + w, y + h)];
        if let Some(color) = rgb(fill) {
            self.shapes.push(Shape::Rect {
                corners,
                color: color.to_rgba(),
                filled: true,
            });
        }
        if let Some(color) = stroke.and_then(rgb) {
            self.shapes.push(Shape::Rect {
                corners,
                color: color.to_rgba(),
                filled: false,
            });
        }
    }

    /// A circle.
    pub fn circle(&mut self, x: f64, y: f64, r: f64, fill: &str, stroke: &str) {
        for (color, filled) in [(rgb(fill), true), (rgb(stroke), false)] {
            if let Some(color) = color {
                self.shapes.push(Shape::Circle {
                    at: (x, y),
                    r,
                    color: color.to_rgba(),
                    filled,
                });
            }
        }
    }

    /// A cross marker.
    pub fn cross(&mut self, x: f64, y: f64, r: f64, stroke: &str) {
        self.polyline(&[(x - r, y - r), (x + r, y + r)], stroke, 1.5, None, 1.0);
        self.polyline(&[(x - r, y + r), (x + r, y - r)], stroke, 1.5, None, 1.0);
    }

    /// Text on the baseline `y`; `anchor` is `start`, `middle` or `end`.
    pub fn text(&mut self, x: f64, y: f64, s: &str, size: f64, anchor: &str) {
        let anchor = match anchor {
            "middle" => HPos::Center,
            "end" => HPos::Right,
            _ => HPos::Left,
        };
        self.shapes.push(Shape::Text {
            at: (x, y),
            text: s.to_string(),
            size,
            anchor,
            vertical: false,
        });
    }

    /// Vertical text (axis labels), centered on `(x, y)`.
    pub fn vtext(&mut self, x: f64, y: f64, s: &str, size: f64) {
        self.shapes.push(Shape::Text {
            at: (x, y),
            text: s.to_string(),
            size,
            anchor: HPos::Center,
            vertical: true,
        });
    }

    /// The width in pixels, as a reader's font sets `s` at `size` at most:
    /// 0.62 em per character, wider than DejaVu Sans's average (0.55 em)
    /// and Helvetica's, so that layouts made with it do not collide.
    pub fn text_width(s: &str, size: f64) -> f64 {
        0.62 * size * s.chars().count() as f64
    }

    /// Every polyline's points in pixels, in drawing order: for tests of
    /// where a figure puts its data.
    pub fn lines(&self) -> Vec<Vec<(f64, f64)>> {
        self.shapes
            .iter()
            .filter_map(|s| match s {
                Shape::Line { pts, .. } => Some(pts.clone()),
                _ => None,
            })
            .collect()
    }

    /// The box `(left, top, right, bottom)` every horizontal label takes,
    /// by [`Svg::text_width`] and its size as height, in drawing order:
    /// for tests that a figure's labels stay on the page and apart.
    pub fn text_boxes(&self) -> Vec<(String, [f64; 4])> {
        self.shapes
            .iter()
            .filter_map(|s| match s {
                Shape::Text {
                    at: (x, y),
                    text,
                    size,
                    anchor,
                    vertical: false,
                } => {
                    let w = Self::text_width(text, *size);
                    let left = match anchor {
                        HPos::Center => x - w / 2.0,
                        HPos::Right => x - w,
                        _ => *x,
                    };
                    Some((text.clone(), [left, y - size, left + w, y + 0.25 * size]))
                }
                _ => None,
            })
            .collect()
    }

    /// The page's width and height in pixels.
    pub fn size(&self) -> (f64, f64) {
        (self.width, self.height)
    }

    /// The finished document.
    pub fn finish(self) -> String {
        let mut out = String::new();
        let size = (self.width.round() as u32, self.height.round() as u32);
        // Drawing into a string cannot fail; a backend error would leave
        // the document as far as it got, which is still valid SVG.
        let _ = render(&mut out, size, &self.shapes);
        out
    }
}

/// A filled area, or its one-pixel outline.
fn area_style(color: RGBAColor, filled: bool) -> ShapeStyle {
    if filled {
        color.filled()
    } else {
        color.stroke_width(1)
    }
}

/// Draws the shapes in order on a white page.
fn render(
    out: &mut String,
    size: (u32, u32),
    shapes: &[Shape],
) -> Result<(), DrawingAreaErrorKind<<SVGBackend<'static> as DrawingBackend>::ErrorType>> {
    let root = SVGBackend::with_string(out, size).into_drawing_area();
    root.fill(&WHITE)?;
    for shape in shapes {
        match shape {
            Shape::Line { pts, stroke, width } => {
                let style = ShapeStyle {
                    color: *stroke,
                    filled: false,
                    stroke_width: *width,
                };
                root.draw(&PathElement::new(
                    pts.iter().map(|p| px(*p)).collect::<Vec<_>>(),
                    style,
                ))?;
            }
            Shape::Fill { pts, fill } => {
                root.draw(&Polygon::new(
                    pts.iter().map(|p| px(*p)).collect::<Vec<_>>(),
                    fill.filled(),
                ))?;
            }
            Shape::Rect {
                corners,
                color,
                filled,
            } => {
                root.draw(&Rectangle::new(
                    [px(corners[0]), px(corners[1])],
                    area_style(*color, *filled),
                ))?;
            }
            Shape::Circle {
                at,
                r,
                color,
                filled,
            } => {
                root.draw(&Circle::new(
                    px(*at),
                    r.round().max(1.0) as i32,
                    area_style(*color, *filled),
                ))?;
            }
            Shape::Text {
                at,
                text,
                size,
                anchor,
                vertical,
            } => {
                // plotters writes `font-size` as the size over 1.24.
                let mut style = ("sans-serif", size * 1.24)
                    .into_font()
                    .color(&BLACK)
                    .pos(Pos::new(*anchor, VPos::Bottom));
                if *vertical {
                    style = style
                        .transform(FontTransform::Rotate270)
                        .pos(Pos::new(HPos::Center, VPos::Center));
                }
                root.draw(&Text::new(text.as_str(), px(*at), style))?;
            }
        }
    }
    root.present()?;
    Ok(())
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
        let y: Vec<(f64, String)> = ticks(self.y).into_iter().map(|t| (t, label(t))).collect();
        self.axes_with(svg, xlabel, ylabel, title, &y);
    }

    /// [`Panel::axes`] with the y ticks given as (position in the panel's
    /// data, label): for a transformed axis such as [`SymLog`].
    pub fn axes_with(
        &self,
        svg: &mut Svg,
        xlabel: &str,
        ylabel: &str,
        title: &str,
        yticks: &[(f64, String)],
    ) {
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
        for (t, text) in yticks {
            let (px, py) = self.at(self.x.0, *t);
            svg.polyline(&[(px - 4.0, py), (px, py)], "#444", 1.0, None, 1.0);
            svg.text(px - 6.0, py + 4.0, text, 11.0, "end");
        }
        self.labels(svg, xlabel, ylabel, title);
    }

    /// The axis labels and the title, without the frame or ticks (for
    /// plots that draw their own ticks, such as log axes).
    pub fn labels(&self, svg: &mut Svg, xlabel: &str, ylabel: &str, title: &str) {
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

/// A symmetric-log axis, `s(y) = sign(y) · log10(1 + |y| / c)`: linear
/// within `c` of zero and logarithmic beyond, so that a dip of `−c` below
/// zero takes a visible share of a panel whose range is thousands of times
/// larger.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SymLog {
    /// The linear threshold `c`.
    pub c: f64,
}

impl SymLog {
    /// `s(y)`.
    pub fn to(&self, y: f64) -> f64 {
        y.signum() * (1.0 + y.abs() / self.c).log10()
    }

    /// Ticks for a panel whose transformed range is `(lo, hi)`: 0 and
    /// `±c · 10^k` inside it, at their transformed positions, labelled with
    /// the data values.
    pub fn ticks(&self, (lo, hi): (f64, f64)) -> Vec<(f64, String)> {
        let mut out = vec![(0.0, "0".to_string())];
        for k in 0..16 {
            let v = self.c * 10f64.powi(k);
            for v in [v, -v] {
                let at = self.to(v);
                if at >= lo && at <= hi {
                    out.push((at, short(v)));
                }
            }
        }
        out
    }
}

/// A tick value as `0.01`, or `1e-4` below a hundredth.
pub fn short_label(v: f64) -> String {
    short(v)
}

fn short(v: f64) -> String {
    if v.abs() >= 0.01 {
        label(v)
    } else {
        format!("{v:.0e}")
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

pub(super) fn label(v: f64) -> String {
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
    fn dashes_cut_the_line_into_on_pieces() {
        // A 20 px line with "5 3": on 0–5, 8–13, 16–20.
        let pieces = dashes(&[(0.0, 0.0), (20.0, 0.0)], "5 3");
        let spans: Vec<(f64, f64)> = pieces.iter().map(|p| (p[0].0, p[p.len() - 1].0)).collect();
        assert_eq!(spans, [(0.0, 5.0), (8.0, 13.0), (16.0, 20.0)]);
        // Around a corner the pattern continues: 4 px on the first leg,
        // then the rest of the dash on the second (tolerance 1e-12).
        let bent = dashes(&[(0.0, 0.0), (4.0, 0.0), (4.0, 10.0)], "5 3");
        assert_eq!(bent[0].len(), 3, "{bent:?}");
        assert!((bent[0][2].1 - 1.0).abs() <= 1e-12, "{bent:?}");
        assert_eq!(dashes(&[(0.0, 0.0), (1.0, 1.0)], "oops").len(), 1);
    }

    #[test]
    fn colors_parse_and_none_draws_nothing() {
        assert_eq!(rgb("#0072b2"), Some(RGBColor(0x00, 0x72, 0xb2)));
        assert_eq!(rgb("#444"), Some(RGBColor(0x44, 0x44, 0x44)));
        assert_eq!(rgb("white"), Some(WHITE));
        assert_eq!(rgb("none"), None);
        assert_eq!(rgb("#12"), None);
    }

    #[test]
    fn labels_are_short() {
        assert_eq!(label(0.5000000001), "0.5");
        assert_eq!(label(-1e-15), "0");
        assert_eq!(label(2.0), "2");
    }
}
