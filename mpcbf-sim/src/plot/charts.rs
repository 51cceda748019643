//! The figures of many runs: the region-of-attraction map, histograms and
//! log-log curves.

use mpcbf_dsl::Problem;

use super::svg::{Panel, Svg, color};
use crate::region::Bounds;
use crate::roa::Outcome;

/// The region-of-attraction map: one panel per controller, one square per
/// grid start.
pub fn roa(
    problem: &Problem,
    bounds: &Bounds,
    g: usize,
    panels: &[(String, Vec<Outcome>)],
    title: &str,
) -> String {
    let size = 240.0;
    let cols = panels.len().clamp(1, 4);
    let rows = panels.len().div_ceil(cols).max(1);
    let mut svg = Svg::new(
        cols as f64 * (size + 90.0) + 40.0,
        rows as f64 * (size + 90.0) + 90.0,
    );
    let yr = if bounds.len() > 1 {
        bounds[1]
    } else {
        (-1.0, 1.0)
    };
    for (idx, (name, cells)) in panels.iter().enumerate() {
        let p = Panel {
            left: 70.0 + (idx % cols) as f64 * (size + 90.0),
            top: 50.0 + (idx / cols) as f64 * (size + 90.0),
            width: size,
            height: size,
            x: bounds[0],
            y: yr,
        };
        let (cw, ch) = (size / g as f64, size / g as f64);
        for (i, o) in cells.iter().enumerate() {
            let (ix, iy) = (i % g, i / g);
            let fill = match o {
                Outcome::Unsafe => "#d0d0d0",
                Outcome::Reached => "#009e73",
                Outcome::Safe => "#56b4e9",
                Outcome::Violated => "#d55e00",
            };
            svg.rect(
                p.left + ix as f64 * cw,
                p.top + (g - 1 - iy) as f64 * ch,
                // A pixel of overlap: cells land on whole pixels, and scaled
                // renderings would otherwise show seams between them.
                cw + 1.0,
                ch + 1.0,
                fill,
                None,
            );
        }
        p.axes(
            &mut svg,
            &problem.states[0],
            problem.states.get(1).map_or("", String::as_str),
            name,
        );
    }
    let ly = rows as f64 * (size + 90.0) + 50.0;
    for (i, (fill, text)) in [
        ("#009e73", "safe, reached the goal"),
        ("#56b4e9", "safe, goal not reached"),
        ("#d55e00", "left the safe set"),
        ("#d0d0d0", "start outside the safe set"),
    ]
    .iter()
    .enumerate()
    {
        let x = 70.0 + i as f64 * 190.0;
        svg.rect(x, ly - 9.0, 14.0, 12.0, fill, None);
        svg.text(x + 20.0, ly + 2.0, text, 11.0, "start");
    }
    svg.text(20.0, 22.0, title, 14.0, "start");
    svg.finish()
}

/// A histogram of the positive `values` in `bins` bins of equal width on a
/// log axis (decade ticks with 2 and 5 between), so the bulk of fast steps
/// and the slow tail both show: solve times span decades.
pub fn histogram(values: &[f64], bins: usize, xlabel: &str, title: &str) -> String {
    histogram_svg(values, bins, xlabel, title).finish()
}

/// [`histogram`] as a document, for tests that read its labels.
pub fn histogram_svg(values: &[f64], bins: usize, xlabel: &str, title: &str) -> Svg {
    let mut svg = Svg::new(640.0, 380.0);
    let logs: Vec<f64> = values
        .iter()
        .filter(|v| **v > 0.0 && v.is_finite())
        .map(|v| v.log10())
        .collect();
    let xr = decades(&mut logs.iter().copied());
    let bins = bins.max(1);
    let mut counts = vec![0usize; bins];
    for v in &logs {
        let f = ((v - xr.0) / (xr.1 - xr.0) * bins as f64).floor();
        counts[(f.max(0.0) as usize).min(bins - 1)] += 1;
    }
    let top = counts.iter().copied().max().unwrap_or(1).max(1) as f64;
    let p = Panel {
        left: 90.0,
        top: 40.0,
        width: 500.0,
        height: 260.0,
        x: xr,
        y: (0.0, top * 1.05),
    };
    for (i, c) in counts.iter().enumerate() {
        let x0 = xr.0 + (xr.1 - xr.0) * i as f64 / bins as f64;
        let x1 = xr.0 + (xr.1 - xr.0) * (i + 1) as f64 / bins as f64;
        let (a, b) = (p.at(x0, *c as f64), p.at(x1, 0.0));
        svg.rect(
            a.0,
            a.1,
            (b.0 - a.0 - 1.0).max(0.5),
            b.1 - a.1,
            color(0),
            None,
        );
    }
    svg.rect(p.left, p.top, p.width, p.height, "none", Some("#444"));
    log_ticks(&mut svg, &p, Axis::X);
    for v in super::svg::ticks(p.y) {
        let (px, py) = p.at(p.x.0, v);
        svg.polyline(&[(px - 4.0, py), (px, py)], "#444", 1.0, None, 1.0);
        svg.text(px - 6.0, py + 4.0, &super::svg::label(v), 11.0, "end");
    }
    // As `Panel::labels` places them, but the count label further out:
    // counts reach five digits and it keeps clear of them.
    let (mid, bottom) = (p.left + p.width / 2.0, p.top + p.height);
    svg.text(
        mid,
        bottom + 34.0,
        &format!("{xlabel} (log scale)"),
        13.0,
        "middle",
    );
    svg.vtext(p.left - 58.0, p.top + p.height / 2.0, "count", 13.0);
    svg.text(mid, p.top - 10.0, title, 14.0, "middle");
    svg
}

/// Which axis of a panel.
#[derive(Clone, Copy, PartialEq)]
enum Axis {
    X,
    Y,
}

/// The range of log10 values, padded by 0.08 decades (0..1 when empty).
fn decades(it: &mut dyn Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = it.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
        (l.min(v), h.max(v))
    });
    if lo.is_finite() {
        (lo - 0.08, hi + 0.08)
    } else {
        (0.0, 1.0)
    }
}

/// Ticks of a log10 axis at 1, 2 and 5 times each power of ten inside its
/// range, labelled with their values.
fn log_ticks(svg: &mut Svg, p: &Panel, axis: Axis) {
    let (lo, hi) = if axis == Axis::X { p.x } else { p.y };
    for e in (lo.floor() as i32)..=(hi.ceil() as i32) {
        for m in [1.0, 2.0, 5.0] {
            let v = (m * 10f64.powi(e)).log10();
            if v < lo || v > hi {
                continue;
            }
            let text = format!("{}", m * 10f64.powi(e));
            if axis == Axis::X {
                let (px, py) = p.at(v, p.y.0);
                svg.polyline(&[(px, py), (px, py + 4.0)], "#444", 1.0, None, 1.0);
                svg.text(px, py + 16.0, &text, 11.0, "middle");
            } else {
                let (px, py) = p.at(p.x.0, v);
                svg.polyline(&[(px - 4.0, py), (px, py)], "#444", 1.0, None, 1.0);
                svg.text(px - 6.0, py + 4.0, &text, 11.0, "end");
            }
        }
    }
}

/// One line of a [`loglog`] plot: its legend label and `(x, y)` points.
pub struct Curve {
    /// Legend label.
    pub label: String,
    /// The points, all positive.
    pub points: Vec<(f64, f64)>,
}

/// Curves on log-log axes (the scaling benchmark's plot): decade ticks with
/// 2 and 5 in between labelled, so slopes read directly as exponents.
pub fn loglog(curves: &[Curve], xlabel: &str, ylabel: &str, title: &str) -> String {
    let mut svg = Svg::new(680.0, 420.0);
    let logs = |f: fn(&(f64, f64)) -> f64| {
        curves
            .iter()
            .flat_map(move |c| c.points.iter().map(f))
            .filter(|v| *v > 0.0 && v.is_finite())
            .map(f64::log10)
    };
    let p = Panel {
        left: 80.0,
        top: 40.0,
        width: 440.0,
        height: 300.0,
        x: decades(&mut logs(|p| p.0)),
        y: decades(&mut logs(|p| p.1)),
    };
    svg.rect(p.left, p.top, p.width, p.height, "none", Some("#444"));
    log_ticks(&mut svg, &p, Axis::X);
    log_ticks(&mut svg, &p, Axis::Y);
    p.labels(&mut svg, xlabel, ylabel, title);
    for (i, c) in curves.iter().enumerate() {
        let pts: Vec<(f64, f64)> = c
            .points
            .iter()
            .filter(|(x, y)| *x > 0.0 && *y > 0.0)
            .map(|(x, y)| (x.log10(), y.log10()))
            .collect();
        p.line(&mut svg, &pts, color(i), 2.0, None, 1.0);
        for &(x, y) in &pts {
            let (px, py) = p.at(x, y);
            svg.circle(px, py, 3.0, color(i), color(i));
        }
        let ly = p.top + 14.0 + 18.0 * i as f64;
        let lx = p.left + p.width + 16.0;
        svg.polyline(
            &[(lx, ly - 4.0), (lx + 20.0, ly - 4.0)],
            color(i),
            2.0,
            None,
            1.0,
        );
        svg.text(lx + 26.0, ly, &c.label, 12.0, "start");
    }
    svg.finish()
}
