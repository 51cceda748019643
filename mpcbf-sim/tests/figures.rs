//! Figures as a reader sees them: every label on the page and clear of the
//! others (by the text boxes `Svg::text_boxes` estimates, at 0.62 em per
//! character, wider than the fonts a viewer uses), a maze's automatic
//! islands left unlabelled, and the controller under study drawn on top.
//! Each figure is also rasterized to PNG (`--format png`) and checked the
//! same way on the pixels, by the ink of every label in the shipped font.

mod common;
use common::load;
use mpcbf_sim::plot::{self, Series};
use mpcbf_sim::{Kind, Options, region, run, scenarios};

/// Whether two boxes `(left, top, right, bottom)` overlap.
fn overlap(a: &[f64; 4], b: &[f64; 4]) -> bool {
    a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3]
}

/// Every box lies on the `w × h` page, and no two overlap.
fn on_the_page_and_apart(boxes: &[(String, [f64; 4])], (w, h): (f64, f64), what: &str) {
    for (text, b) in boxes {
        assert!(
            b[0] >= 0.0 && b[1] >= 0.0 && b[2] <= w && b[3] <= h,
            "{what}: `{text}` {b:?} runs off the {w}×{h} page"
        );
    }
    for (i, (ta, a)) in boxes.iter().enumerate() {
        for (tb, b) in &boxes[i + 1..] {
            assert!(
                !overlap(a, b),
                "{what}: `{ta}` {a:?} overprints `{tb}` {b:?}"
            );
        }
    }
}

/// Every label of a figure lies on its page, and no two overlap; and the
/// same of its PNG.
fn legible(svg: &mpcbf_sim::plot::svg::Svg, what: &str) {
    legible_png(&svg.clone().finish(), what);
    on_the_page_and_apart(&svg.text_boxes(), svg.size(), what);
}

/// The contents of the SVG document's `<text>` elements, unescaped.
fn svg_texts(svg: &str) -> Vec<String> {
    svg.split("<text")
        .skip(1)
        .filter_map(|t| {
            // XML white space around the content is not drawn.
            let body = t[t.find('>')? + 1..t.find("</text>")?].trim();
            Some(
                body.replace("&lt;", "<")
                    .replace("&gt;", ">")
                    .replace("&quot;", "\"")
                    .replace("&apos;", "'")
                    .replace("&amp;", "&"),
            )
        })
        .collect()
}

/// The figure as a PNG: a PNG of the stated size, every text of the SVG
/// drawn, no character missing from the shipped font, and every label's
/// ink on the page, clear of the others' ink and really on the pixels.
fn legible_png(svg: &str, what: &str) {
    let labels = svg_texts(svg);
    let r = plot::raster::rasterize(svg).unwrap();
    assert_eq!(&r.png[..8], b"\x89PNG\r\n\x1a\n", "{what}: not a PNG");
    let be = |i: usize| u32::from_be_bytes(r.png[i..i + 4].try_into().unwrap());
    assert_eq!((be(16), be(20)), r.size, "{what}: the PNG's header size");
    assert!(
        r.missing.is_empty(),
        "{what}: the font lacks {:?}",
        r.missing
    );
    let mut drawn: Vec<&str> = r.text_boxes.iter().map(|(t, _)| t.as_str()).collect();
    let mut wanted: Vec<&str> = labels
        .iter()
        .map(String::as_str)
        .filter(|t| !t.trim().is_empty())
        .collect();
    drawn.sort_unstable();
    wanted.sort_unstable();
    assert_eq!(drawn, wanted, "{what}: the PNG's labels");
    let s = f64::from(plot::raster::SCALE);
    let (pw, ph) = (r.size.0 as usize, r.size.1 as usize);
    on_the_page_and_apart(
        &r.text_boxes,
        (pw as f64 / s, ph as f64 / s),
        &format!("{what} (PNG)"),
    );
    for (text, b) in &r.text_boxes {
        let (x0, y0) = ((b[0] * s) as usize, (b[1] * s) as usize);
        let (x1, y1) = (
            ((b[2] * s).ceil() as usize).min(pw),
            ((b[3] * s).ceil() as usize).min(ph),
        );
        let inked = (y0..y1)
            .any(|y| (x0..x1).any(|x| r.pixels[(y * pw + x) * 4..][..3].iter().any(|&c| c < 200)));
        assert!(inked, "{what} (PNG): `{text}` left no ink at {b:?}");
    }
}

#[test]
fn the_maze_stays_legible_with_its_53_islands() {
    let maze = load("maze");
    let (p, cert) = (&maze.problem, &maze.certificate);
    let start = scenarios(p).remove(0);
    let (r, t) = run(&maze, Kind::Mpcbf, &start, &Options::default());
    let series = [Series {
        label: format!("{} ({})", r.controller, r.start),
        trace: &t,
    }];
    let bounds = region::bounds(p, cert);
    let svg = plot::phase_svg(&maze, &bounds, &series, "maze: mpcbf from through_the_maze");
    legible(&svg, "maze");
    // Only the named fixed point (the goal) is labelled; the note says how
    // many islands there are and where the others are named.
    let labels = plot::labelled(&maze);
    assert!(labels.len() > plot::LABEL_ALL, "{} islands", labels.len());
    assert_eq!(labels.iter().filter(|l| **l).count(), 1);
    let texts: Vec<String> = svg.text_boxes().into_iter().map(|(t, _)| t).collect();
    assert!(
        texts
            .iter()
            .any(|t| t.starts_with("C") && t.ends_with(" goal"))
    );
    let note = format!("1 of {} islands labelled", labels.len());
    assert!(texts.iter().any(|t| t.starts_with(&note)), "{texts:?}");
    // The legend keeps the whole label of the run.
    assert!(texts.contains(&"mpcbf (through_the_maze)".to_string()));
}

#[test]
fn comparisons_draw_the_controller_under_study_on_top_and_stay_legible() {
    for name in ["van_der_pol", "double_integrator", "linear2d"] {
        let c = load(name);
        let (p, cert) = (&c.problem, &c.certificate);
        let bounds = region::bounds(p, cert);
        let start = &scenarios(p)[0];
        let runs: Vec<_> = Kind::for_problem(p)
            .into_iter()
            .map(|k| run(&c, k, start, &Options::default()))
            .collect();
        let series: Vec<Series<'_>> = runs
            .iter()
            .map(|(r, t)| Series {
                label: r.controller.clone(),
                trace: t,
            })
            .collect();
        let svg = plot::phase_svg(&c, &bounds, &series, name);
        legible(&svg, name);
        // The last trajectory drawn is the first series' (MPCBF), so no
        // baseline hides it: its colour's first stroke (the trajectories
        // come before the legend's swatches) follows every other series'.
        let text = svg.finish().to_uppercase();
        let first = |i: usize| {
            let stroke = format!("STROKE=\"{}\"", plot::svg::color(i).to_uppercase());
            text.find(&stroke)
                .unwrap_or_else(|| panic!("{name}: no stroke {stroke}"))
        };
        for i in 1..series.len() {
            assert!(
                first(0) > first(i),
                "{name}: series {i} is drawn over MPCBF"
            );
        }
    }
}

/// A run's time series names each set function after its island and puts
/// time in seconds (the step count in the label), and stays legible.
#[test]
fn time_series_name_the_islands_and_count_seconds() {
    for (name, dt) in [("linear2d", "0.01"), ("van_der_pol", "0.05")] {
        let c = load(name);
        let start = &scenarios(&c.problem)[0];
        let (_, t) = run(&c, Kind::Mpcbf, start, &Options::default());
        let svg = plot::timeseries_svg(&c, &t, &format!("{name}: mpcbf"));
        legible(&svg, name);
        let texts: Vec<String> = svg.text_boxes().into_iter().map(|(t, _)| t).collect();
        for set in &c.certificate.get().sets {
            let label = format!("h: {}", set.fixed_point);
            assert!(texts.contains(&label), "{name}: no `{label}` in {texts:?}");
        }
        assert!(!texts.iter().any(|t| t.starts_with("h_")), "{texts:?}");
        let axis = format!("time t (s), step k = t / {dt}");
        assert_eq!(texts.iter().filter(|t| **t == axis).count(), 3, "{texts:?}");
        // The last tick is the run's length in seconds: 400 × 0.01 s = 4 s
        // for linear2d, 300 × 0.05 s = 15 s for Van der Pol.
        let end = if name == "linear2d" { "4" } else { "15" };
        assert!(texts.iter().any(|t| t == end), "{name}: {texts:?}");
    }
}

/// The solve-time histogram has a log time axis: its ticks are 1, 2 and 5
/// times powers of ten across the times' decades, every bar's count is
/// there, and no label crowds another.
#[test]
fn the_solve_time_histogram_has_a_log_axis() {
    // Times over three decades, as a Monte Carlo run's are: a bulk near
    // 20 µs and a tail to 2 ms.
    let times: Vec<f64> = (0..2000)
        .map(|i| 20.0 * (1.0 + (i % 97) as f64 / 97.0) * if i % 50 == 0 { 50.0 } else { 1.0 })
        .collect();
    let svg = plot::histogram_svg(&times, 40, "µs per step", "solve times");
    legible(&svg, "histogram");
    let texts: Vec<String> = svg.text_boxes().into_iter().map(|(t, _)| t).collect();
    assert!(
        texts.contains(&"µs per step (log scale)".to_string()),
        "{texts:?}"
    );
    for tick in ["20", "50", "100", "200", "500", "1000", "2000"] {
        assert!(texts.iter().any(|t| t == tick), "no tick {tick}: {texts:?}");
    }
}

/// A dip of −3·10⁻⁴ below zero on margins that range over about one is a
/// pixel on a linear axis; the margin figure then puts y on a symmetric-log
/// scale (linear within 10⁻⁴), which draws the dip at least 20 px below
/// the zero line, says so on the axis, and stays legible. Margins without
/// such a dip keep the linear axis.
#[test]
fn a_small_dip_below_zero_is_visible_on_the_margin_figure() {
    let sys = load("linear2d");
    let start = scenarios(&sys.problem).remove(0);
    let (_, t) = run(&sys, Kind::Mpcbf, &start, &Options::default());
    let mut dipped = t.clone();
    let n = dipped.margins.len();
    for (k, m) in dipped.margins.iter_mut().enumerate() {
        *m = 0.9 * (1.0 - k as f64 / n as f64);
    }
    dipped.margins[n / 2] = -3e-4;
    let series = [Series {
        label: "dipped".into(),
        trace: &dipped,
    }];
    let svg = plot::margins_svg(&series, Some(0.01), "dip");
    legible(&svg, "margins with a dip");
    let texts: Vec<String> = svg.text_boxes().into_iter().map(|(t, _)| t).collect();
    assert!(texts.iter().any(|t| t == "-1e-4"), "{texts:?}");
    // The dashed zero line is the first polyline drawn across the panel;
    // the data is the longest one.
    let lines = svg.lines();
    let data = lines.iter().max_by_key(|l| l.len()).unwrap();
    let zero_y = lines
        .iter()
        .find(|l| l.len() == 2 && (l[0].1 - l[1].1).abs() < 1e-9 && l[1].0 - l[0].0 > 5.0)
        .unwrap()[0]
        .1;
    let dip_y = data.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
    assert!(
        dip_y - zero_y >= 20.0,
        "the dip is {} px below zero",
        dip_y - zero_y
    );
    // The (vertical) axis label says the scale.
    assert!(svg.finish().contains("symlog, linear within 1e-4"));
    // Without a dip: the linear axis.
    let series = [Series {
        label: "plain".into(),
        trace: &t,
    }];
    let plain = plot::margins_svg(&series, Some(0.01), "plain");
    assert!(!plain.finish().contains("symlog"));
}
