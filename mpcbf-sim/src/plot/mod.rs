//! Plots of closed-loop runs as SVG: the phase plane with the safe set, the
//! invariant sets, trajectories and predicted horizons (the paper's
//! Figs. 2 and 3); time series of the inputs, the safe-set margin and
//! `h_j`; the region-of-attraction map; histograms.
//!
//! Phase planes show the first two states. For specs with more, the safe
//! set is the slice with the other states at the goal, and the invariant
//! ellipsoids are projected (their shadow: every state of a set lands
//! inside its drawn ellipse).

mod charts;
pub mod raster;
pub mod svg;

pub use charts::{Curve, histogram, histogram_svg, loglog, roa};

use mpcbf_dsl::Problem;

use crate::closed_loop::Trace;
use crate::region::Bounds;
use mpcbf_codegen::Certificate;
use mpcbf_codegen::Compiled;
use svg::{Panel, Svg, color, range};

/// One run to draw: its legend label and trace.
pub struct Series<'a> {
    /// Legend label.
    pub label: String,
    /// The run.
    pub trace: &'a Trace,
}

/// Shades the unsafe part of the slice through the goal on a 200 × 200
/// grid, merging each row's unsafe cells into runs.
fn shade_unsafe(svg: &mut Svg, p: &Panel, problem: &Problem) {
    let g = 200;
    let (cw, ch) = (p.width / g as f64, p.height / g as f64);
    let mut x = problem.mpc.goal.clone();
    for iy in 0..g {
        let y = p.y.1 - (iy as f64 + 0.5) / g as f64 * (p.y.1 - p.y.0);
        let mut run_start: Option<usize> = None;
        for ix in 0..=g {
            let unsafe_cell = ix < g && {
                x[0] = p.x.0 + (ix as f64 + 0.5) / g as f64 * (p.x.1 - p.x.0);
                if x.len() > 1 {
                    x[1] = y;
                }
                problem.safe_margin(&x) < 0.0
            };
            match (unsafe_cell, run_start) {
                (true, None) => run_start = Some(ix),
                (false, Some(s)) => {
                    svg.rect(
                        p.left + s as f64 * cw,
                        p.top + iy as f64 * ch,
                        (ix - s) as f64 * cw + 1.0,
                        ch + 1.0,
                        "#d0d0d0",
                        None,
                    );
                    run_start = None;
                }
                _ => {}
            }
        }
    }
}

/// The boundary of set `j` projected on the first two states.
fn ellipse(cert: &Certificate, j: usize) -> Vec<(f64, f64)> {
    let s = &cert.sets[j];
    projected_ellipse(
        (s.center[0], s.center[1]),
        s.x[(0, 0)],
        s.x[(0, 1)],
        s.x[(1, 1)],
    )
}

/// The projection of `{(x−x̄)ᵀX⁻¹(x−x̄) ≤ 1}` onto two coordinates is
/// `{(y−ȳ)ᵀE⁻¹(y−ȳ) ≤ 1}` with `E = [[a, b], [b, c]]` the matching 2 × 2
/// block of `X`; `E = LLᵀ` maps the unit circle onto its boundary.
fn projected_ellipse(center: (f64, f64), a: f64, b: f64, c: f64) -> Vec<(f64, f64)> {
    let l11 = a.max(0.0).sqrt();
    let l21 = if l11 > 0.0 { b / l11 } else { 0.0 };
    let l22 = (c - l21 * l21).max(0.0).sqrt();
    (0..=120)
        .map(|i| {
            let t = i as f64 / 120.0 * std::f64::consts::TAU;
            let (u, v) = (t.cos(), t.sin());
            (center.0 + l11 * u, center.1 + l21 * u + l22 * v)
        })
        .collect()
}

/// The phase plane: unsafe region, invariant sets, trajectories, and for
/// the first series its predicted horizons with `x_{N|k}` marked. The first
/// series is the controller under study: it is drawn last, on top.
pub fn phase(c: &Compiled, bounds: &Bounds, series: &[Series<'_>], title: &str) -> String {
    phase_svg(c, bounds, series, title).finish()
}

/// Up to this many islands every one is labelled; with more, only the
/// named ones and the goal's, so that a maze of automatic islands stays
/// readable (the others are named in the certificate and `synth`'s table).
pub const LABEL_ALL: usize = 12;

/// Which islands the phase plane labels (see [`LABEL_ALL`]).
pub fn labelled(c: &Compiled) -> Vec<bool> {
    let sets = &c.certificate.get().sets;
    if sets.len() <= LABEL_ALL {
        return vec![true; sets.len()];
    }
    let auto = |name: &str| {
        c.problem
            .fixed_points
            .iter()
            .any(|f| f.auto && f.name == name)
    };
    sets.iter()
        .enumerate()
        .map(|(j, s)| j == c.graph.goal || !auto(&s.fixed_point))
        .collect()
}

/// [`phase`] before it is written out, for tests of its layout.
pub fn phase_svg(c: &Compiled, bounds: &Bounds, series: &[Series<'_>], title: &str) -> Svg {
    let (problem, cert, graph) = (&c.problem, c.certificate.get(), &c.graph);
    let labels = labelled(c);
    let yr = if bounds.len() > 1 {
        bounds[1]
    } else {
        (-1.0, 1.0)
    };
    let p = Panel {
        left: 70.0,
        top: 40.0,
        width: 400.0,
        height: 400.0 * ((yr.1 - yr.0) / (bounds[0].1 - bounds[0].0)).clamp(0.5, 1.3),
        x: bounds[0],
        y: yr,
    };
    // The legend's column is as wide as its longest label.
    let lx = p.left + p.width + 20.0;
    let widest = series.iter().map(|s| Svg::text_width(&s.label, 11.0)).fold(
        Svg::text_width("routes to the goal's island", 11.0),
        f64::max,
    );
    let unlabelled = labels.iter().filter(|l| !**l).count();
    let notes = usize::from(problem.n() > 2) + usize::from(unlabelled > 0);
    let mut svg = Svg::new(
        (lx + 30.0 + widest + 10.0).max(660.0),
        p.top + p.height + 56.0 + 14.0 * notes.max(1) as f64,
    );
    shade_unsafe(&mut svg, &p, problem);
    draw_graph(&mut svg, &p, cert, graph);
    for (j, &label) in labels.iter().enumerate() {
        let pts: Vec<(f64, f64)> = ellipse(cert, j).iter().map(|(x, y)| p.at(*x, *y)).collect();
        svg.polygon(&pts, "#2ca02c", 0.08, "#2ca02c", Some("5 3"));
        let (cx, cy) = p.at(cert.sets[j].center[0], cert.sets[j].center[1]);
        svg.circle(cx, cy, 2.5, "#2ca02c", "#2ca02c");
        if !label {
            continue;
        }
        svg.text(
            cx + 5.0,
            cy - 5.0,
            &format!("C{} {}", j + 1, cert.sets[j].fixed_point),
            11.0,
            "start",
        );
    }
    if let Some(first) = series.first() {
        for pred in &first.trace.predictions {
            let pts: Vec<(f64, f64)> = pred.states.iter().map(|x| (x[0], x[1])).collect();
            p.line(&mut svg, &pts, "#7f7f7f", 1.0, None, 0.7);
            if let Some(last) = pred.states.last() {
                let (px, py) = p.at(last[0], last[1]);
                svg.cross(px, py, 3.0, "#7f7f7f");
            }
        }
    }
    for (i, s) in series.iter().enumerate().rev() {
        let pts: Vec<(f64, f64)> = s.trace.states.iter().map(|x| (x[0], x[1])).collect();
        p.line(&mut svg, &pts, color(i), 2.0, None, 1.0);
        if let Some(x0) = s.trace.states.first() {
            let (px, py) = p.at(x0[0], x0[1]);
            svg.circle(px, py, 4.0, "white", color(i));
        }
    }
    let goal = &problem.mpc.goal;
    let (gx, gy) = p.at(goal[0], goal[1]);
    svg.circle(gx, gy, 4.5, "#000", "#000");
    p.axes(
        &mut svg,
        &problem.states[0],
        problem.states.get(1).map_or("", String::as_str),
        title,
    );
    // Legend.
    let mut ly = p.top + 10.0;
    let entry = |svg: &mut Svg, stroke: &str, dash: Option<&str>, text: &str, ly: &mut f64| {
        svg.polyline(&[(lx, *ly), (lx + 24.0, *ly)], stroke, 2.0, dash, 1.0);
        svg.text(lx + 30.0, *ly + 4.0, text, 11.0, "start");
        *ly += 18.0;
    };
    for (i, s) in series.iter().enumerate() {
        entry(&mut svg, color(i), None, &s.label, &mut ly);
    }
    entry(
        &mut svg,
        "#2ca02c",
        Some("5 3"),
        "invariant sets C_j",
        &mut ly,
    );
    if !graph.edges.is_empty() {
        entry(&mut svg, EDGE, None, "island graph edges", &mut ly);
        entry(
            &mut svg,
            ROUTE,
            None,
            "routes to the goal's island",
            &mut ly,
        );
    }
    if series
        .first()
        .is_some_and(|s| !s.trace.predictions.is_empty())
    {
        entry(&mut svg, "#7f7f7f", None, "predictions (x: x_N|k)", &mut ly);
    }
    svg.rect(lx, ly - 6.0, 24.0, 10.0, "#d0d0d0", None);
    svg.text(lx + 30.0, ly + 4.0, "outside the safe set", 11.0, "start");
    let mut note_y = p.top + p.height + 56.0;
    if problem.n() > 2 {
        svg.text(
            p.left,
            note_y,
            "other states at the goal for the safe set; invariant sets projected",
            11.0,
            "start",
        );
        note_y += 14.0;
    }
    if unlabelled > 0 {
        let note = format!(
            "{} of {} islands labelled; `mpcbf-gen synth` names them all",
            labels.len() - unlabelled,
            labels.len()
        );
        svg.text(p.left, note_y, &note, 11.0, "start");
    }
    svg
}

/// The colour of the island graph's edges.
const EDGE: &str = "#9ecae1";
/// The colour of its route edges.
const ROUTE: &str = "#1f77b4";

/// The island graph between the set centers (projected on the first two
/// states): every edge thin and light, the route edges (each island to the
/// next on its route) dark, with an arrowhead at the target.
fn draw_graph(svg: &mut Svg, p: &Panel, cert: &Certificate, g: &mpcbf_codegen::Graph) {
    let at = |j: usize| {
        let c = &cert.sets[j].center;
        p.at(c[0], c.get(1).copied().unwrap_or(0.0))
    };
    for e in &g.edges {
        let routed = g.next.get(e.from) == Some(&e.to);
        let (a, b) = (at(e.from), at(e.to));
        // Solid, not dashed: the SVG backend draws a dash pattern as one
        // segment per dash, which made the maze's 687 edges a megabyte.
        let (stroke, width, dash) = if routed {
            (ROUTE, 1.6, None)
        } else {
            (EDGE, 0.6, None)
        };
        svg.polyline(&[a, b], stroke, width, dash, 0.9);
        if routed {
            // An arrowhead a little short of the target's center dot.
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let len = (dx * dx + dy * dy).sqrt().max(1e-9);
            let (ux, uy) = (dx / len, dy / len);
            let tip = (b.0 - 5.0 * ux, b.1 - 5.0 * uy);
            let left = (tip.0 - 7.0 * ux + 3.5 * uy, tip.1 - 7.0 * uy - 3.5 * ux);
            let right = (tip.0 - 7.0 * ux - 3.5 * uy, tip.1 - 7.0 * uy + 3.5 * ux);
            svg.polygon(&[tip, left, right], ROUTE, 0.9, ROUTE, None);
        }
    }
}

/// Legend entry `i` to the right of a panel: a swatch, then the label.
fn legend(svg: &mut Svg, p: &Panel, i: usize, stroke: &str, text: &str) {
    let y = p.top + 10.0 + 16.0 * i as f64;
    let x = p.left + p.width + 12.0;
    svg.polyline(&[(x, y), (x + 20.0, y)], stroke, 2.0, None, 1.0);
    svg.text(x + 26.0, y + 4.0, text, 11.0, "start");
}

/// Time series of one run: inputs, the safe-set margin, and `h_j` of every
/// set, each labelled with its island's name.
pub fn timeseries(c: &Compiled, trace: &Trace, title: &str) -> String {
    timeseries_svg(c, trace, title).finish()
}

/// [`timeseries`] as a document, for tests that read its labels.
pub fn timeseries_svg(c: &Compiled, trace: &Trace, title: &str) -> Svg {
    let problem = &c.problem;
    let (w, ph) = (720.0, 150.0);
    let mut svg = Svg::new(w, 3.0 * (ph + 70.0) + 30.0);
    let clock = Clock::of(problem.sampling().seconds());
    let steps = clock.at(trace.inputs.len().max(1));
    // The three panels share their left edge, width, height and time axis.
    let row = |top: f64, y: (f64, f64)| Panel {
        left: 80.0,
        top,
        width: 480.0,
        height: ph,
        x: (0.0, steps),
        y,
    };
    let mut top = 40.0;
    // Inputs.
    let nu = problem.m();
    let p = row(
        top,
        range(
            trace
                .inputs
                .iter()
                .flatten()
                .copied()
                .chain(problem.u_lower())
                .chain(problem.u_upper()),
        ),
    );
    for i in 0..nu {
        let pts: Vec<(f64, f64)> = trace
            .inputs
            .iter()
            .enumerate()
            .map(|(k, u)| (clock.at(k), u[i]))
            .collect();
        p.line(&mut svg, &pts, color(i), 1.5, None, 1.0);
        legend(&mut svg, &p, i, color(i), &problem.inputs[i]);
    }
    for (lo, hi) in problem.u_lower().iter().zip(problem.u_upper()) {
        p.line(
            &mut svg,
            &[(0.0, *lo), (steps, *lo)],
            "#999",
            1.0,
            Some("4 3"),
            1.0,
        );
        p.line(
            &mut svg,
            &[(0.0, hi), (steps, hi)],
            "#999",
            1.0,
            Some("4 3"),
            1.0,
        );
    }
    p.axes(
        &mut svg,
        &clock.label,
        "input",
        &format!("{title}: inputs (bounds dashed)"),
    );
    top += ph + 70.0;
    // Margin.
    let p = row(top, range(trace.margins.iter().copied().chain([0.0])));
    p.line(
        &mut svg,
        &[(0.0, 0.0), (steps, 0.0)],
        "#d62728",
        1.0,
        Some("4 3"),
        1.0,
    );
    let pts: Vec<(f64, f64)> = trace
        .margins
        .iter()
        .enumerate()
        .map(|(k, m)| (clock.at(k), *m))
        .collect();
    p.line(&mut svg, &pts, color(0), 1.5, None, 1.0);
    p.axes(
        &mut svg,
        &clock.label,
        "min_i g_i(x_k)",
        "safe-set margin (unsafe below 0)",
    );
    top += ph + 70.0;
    // h_j.
    let n_sets = trace.h.first().map_or(0, Vec::len);
    let p = row(
        top,
        range(
            trace
                .h
                .iter()
                .flatten()
                .copied()
                .map(|v| v.max(-5.0))
                .chain([0.0, 1.0]),
        ),
    );
    p.line(
        &mut svg,
        &[(0.0, 0.0), (steps, 0.0)],
        "#999",
        1.0,
        Some("4 3"),
        1.0,
    );
    for j in 0..n_sets {
        let pts: Vec<(f64, f64)> = trace
            .h
            .iter()
            .enumerate()
            .map(|(k, h)| (clock.at(k), h[j].max(-5.0)))
            .collect();
        p.line(&mut svg, &pts, color(j + 1), 1.5, None, 1.0);
        let name = c.certificate.get().sets.get(j).map_or_else(
            || format!("h_{}", j + 1),
            |s| format!("h: {}", s.fixed_point),
        );
        legend(&mut svg, &p, j, color(j + 1), &name);
    }
    p.axes(
        &mut svg,
        &clock.label,
        "h_j(x_k)",
        "invariant-set functions (inside C_j when ≥ 0; clipped at −5)",
    );
    svg
}

/// The safe-set margin of several runs over time, with the unsafe region
/// below zero marked; `dt` (seconds) puts the time axis in seconds.
pub fn margins(series: &[Series<'_>], dt: Option<f64>, title: &str) -> String {
    margins_svg(series, dt, title).finish()
}

/// [`margins`] as a drawing, for tests. A dip below zero smaller than 2 %
/// of the margins' range (a −3·10⁻⁴ dip on a range of 1 is one pixel on a
/// linear axis) puts the y axis on a symmetric-log scale whose linear part
/// ends at the dip's power of ten, and the axis label says so.
pub fn margins_svg(series: &[Series<'_>], dt: Option<f64>, title: &str) -> Svg {
    let mut svg = Svg::new(720.0, 330.0);
    let all = || series.iter().flat_map(|s| s.trace.margins.iter().copied());
    let data = range(all().chain([0.0]));
    let least = all()
        .filter(|v| v.is_finite())
        .fold(f64::INFINITY, f64::min);
    let symlog = (least < 0.0 && -least < 0.02 * (data.1 - data.0)).then(|| svg::SymLog {
        c: 10f64.powf((-least).log10().floor()),
    });
    let f = |y: f64| symlog.map_or(y, |s| s.to(y));
    let clock = Clock::of(dt);
    let steps = clock.at(series
        .iter()
        .map(|s| s.trace.margins.len())
        .max()
        .unwrap_or(1)
        .max(2)
        - 1);
    let p = Panel {
        left: 80.0,
        top: 40.0,
        width: 460.0,
        height: 230.0,
        x: (0.0, steps),
        y: range(all().map(f).chain([0.0])),
    };
    let (zl, zr) = (p.at(0.0, 0.0), p.at(steps, p.y.0));
    if zr.1 > zl.1 {
        svg.rect(zl.0, zl.1, zr.0 - zl.0, zr.1 - zl.1, "#fbe3d6", None);
    }
    p.line(
        &mut svg,
        &[(0.0, 0.0), (steps, 0.0)],
        "#d55e00",
        1.0,
        Some("4 3"),
        1.0,
    );
    // The first series, the controller under study, is drawn last, on top.
    for (i, s) in series.iter().enumerate().rev() {
        let pts: Vec<(f64, f64)> = s
            .trace
            .margins
            .iter()
            .enumerate()
            .map(|(k, m)| (clock.at(k), f(*m)))
            .collect();
        p.line(&mut svg, &pts, color(i), 1.8, None, 1.0);
        let ly = p.top + 10.0 + 18.0 * i as f64;
        svg.polyline(
            &[(p.left + p.width + 16.0, ly), (p.left + p.width + 40.0, ly)],
            color(i),
            2.0,
            None,
            1.0,
        );
        svg.text(p.left + p.width + 46.0, ly + 4.0, &s.label, 11.0, "start");
    }
    let title = format!("{title}: safe-set margin (unsafe below 0)");
    match symlog {
        Some(s) => p.axes_with(
            &mut svg,
            &clock.label,
            &format!(
                "min_i g_i(x_k), symlog, linear within {}",
                svg::short_label(s.c)
            ),
            &title,
            &s.ticks(p.y),
        ),
        None => p.axes(&mut svg, &clock.label, "min_i g_i(x_k)", &title),
    }
    svg
}

/// The time axis of a run's figures: seconds when the spec has a sample
/// time, else steps.
struct Clock {
    dt: f64,
    label: String,
}

impl Clock {
    fn of(dt: Option<f64>) -> Clock {
        match dt {
            // The step count stays readable from the label: k = t / dt.
            Some(dt) if dt > 0.0 && dt.is_finite() => Clock {
                dt,
                label: format!("time t (s), step k = t / {}", mpcbf_dsl::display::num(dt)),
            },
            _ => Clock {
                dt: 1.0,
                label: "step k".to_string(),
            },
        }
    }

    /// The axis position of step `k`.
    fn at(&self, k: usize) -> f64 {
        k as f64 * self.dt
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The drawn boundary is exactly the projected ellipse (tolerance
    /// 1e-12), and points of a 3-D ellipsoid project inside it.
    #[test]
    fn projected_ellipse_is_the_shadow() {
        // X = M Mᵀ for a fixed M, so X is positive definite.
        let m = nalgebra::Matrix3::new(0.5, 0.1, 0.0, -0.2, 0.3, 0.1, 0.05, 0.0, 0.4);
        let x = m * m.transpose();
        let e = x.fixed_view::<2, 2>(0, 0).into_owned();
        let einv = e.try_inverse().unwrap();
        for (px, py) in projected_ellipse((1.0, -2.0), e[(0, 0)], e[(0, 1)], e[(1, 1)]) {
            let y = nalgebra::Vector2::new(px - 1.0, py + 2.0);
            assert!(((y.transpose() * einv * y)[(0, 0)] - 1.0).abs() < 1e-12);
        }
        // Points on the 3-D boundary, x = M s with ‖s‖ = 1, project inside.
        for i in 0..50 {
            let (t, p) = (i as f64 * 0.7, i as f64 * 1.3);
            let s = nalgebra::Vector3::new(t.cos() * p.sin(), t.sin() * p.sin(), p.cos());
            let v = m * s;
            let y = nalgebra::Vector2::new(v[0], v[1]);
            assert!((y.transpose() * einv * y)[(0, 0)] <= 1.0 + 1e-12);
        }
    }
}
