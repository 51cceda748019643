//! Closed-loop simulation: MPCBF stays safe on every spec's scenarios, the
//! double integrator shows why terminal sets matter, the baselines differ
//! from MPCBF only where the paper says they should, and the CLI's JSON is
//! the documented contract.

mod common;
use common::{json, load, mpcbf_gen};
use mpcbf_sim::{self as sim, Kind, Options};

/// Zero safety violations (margin tolerance 0: every state has
/// `min_i g_i ≥ 0`) for MPCBF on every scenario of every spec, over the
/// scenarios' full lengths.
#[test]
fn mpcbf_never_violates_on_any_scenario() {
    for name in ["linear2d", "double_integrator", "superellipse", "quadrotor"] {
        let compiled = load(name);
        let p = &compiled.problem;
        for start in sim::scenarios(p) {
            let (r, t) = sim::run(&compiled, Kind::Mpcbf, &start, &Options::default());
            assert_eq!(r.violations, 0, "{name}/{}: {r:?}", start.label);
            assert!(
                r.min_margin >= 0.0,
                "{name}/{}: {}",
                start.label,
                r.min_margin
            );
            let c = r.statuses;
            let total = c.optimal
                + c.horizon_only
                + c.fallback
                + c.backup_law
                + c.follower
                + c.not_certified
                + c.invalid_state;
            assert_eq!(total, start.steps);
            assert_eq!(c.horizon_only, 0, "MPCBF never plans without terminal sets");
            assert_eq!(t.states.len(), start.steps + 1);
            // The margins the report summarizes are the trace's, recomputed
            // here from the states.
            let least = t.states[1..]
                .iter()
                .map(|x| p.safe_margin(x))
                .fold(f64::INFINITY, f64::min);
            assert_eq!(least, r.min_margin);
        }
    }
}

/// Paper §IV's point on the double integrator: filtering the reckless
/// reference with a horizon-only predictive filter (eq. 10 without a
/// terminal set) lets the mass reach a speed from which it cannot stop
/// before the wall, while the MPCBF filter never leaves the safe set.
#[test]
fn double_integrator_horizon_only_filter_violates_and_mpcbf_does_not() {
    let compiled = load("double_integrator");
    let p = &compiled.problem;
    let start = sim::scenarios(p)
        .into_iter()
        .find(|s| s.label == "reckless")
        .expect("the spec has the reckless scenario");
    let opts = Options::default();
    let (mpcbf, _) = sim::run(&compiled, Kind::Mpcbf, &start, &opts);
    let (classic, _) = sim::run(&compiled, Kind::Classic, &start, &opts);
    assert_eq!(mpcbf.violations, 0, "{mpcbf:?}");
    assert!(
        classic.violations > 0,
        "the horizon-only filter stayed safe: {classic:?}"
    );
    assert!(classic.min_margin < 0.0);
    // The classic filter's plans were verified over the horizon only.
    assert!(classic.statuses.horizon_only > 0 && classic.statuses.optimal == 0);
    // Once unsafe, no horizon plan exists any more.
    assert!(classic.infeasible_steps > 0);
}

/// CBF-only control (the one-step condition x₁ ∈ C_j) is safe but more
/// conservative: on linear2d and the superellipse it pays more and, on the
/// superellipse, reaches the goal much later than MPCBF.
#[test]
fn cbf_only_is_safe_but_more_conservative() {
    let opts = Options::default();
    for name in ["linear2d", "superellipse"] {
        let compiled = load(name);
        let p = &compiled.problem;
        let start = sim::scenarios(p).remove(0);
        let (m, _) = sim::run(&compiled, Kind::Mpcbf, &start, &opts);
        let (c, _) = sim::run(&compiled, Kind::Cbf, &start, &opts);
        assert_eq!(c.violations, 0, "{name}: {c:?}");
        assert!(
            c.cost > 1.2 * m.cost,
            "{name}: CBF cost {} vs MPCBF {}",
            c.cost,
            m.cost
        );
        assert_eq!(c.horizon, 1);
    }
    let compiled = load("superellipse");
    let p = &compiled.problem;
    let start = sim::scenarios(p).remove(0);
    let (m, _) = sim::run(&compiled, Kind::Mpcbf, &start, &opts);
    let (c, _) = sim::run(&compiled, Kind::Cbf, &start, &opts);
    let (mk, ck) = (m.goal_reached_at.unwrap(), c.goal_reached_at.unwrap());
    assert!(ck > 2 * mk, "CBF reached the goal at {ck}, MPCBF at {mk}");
}

/// The long-horizon baseline plans over its own horizon, and the report's
/// cost is the closed-loop cost recomputed from the trace.
#[test]
fn baselines_use_their_horizons_and_costs_add_up() {
    let compiled = load("linear2d");
    let p = &compiled.problem;
    let mut start = sim::scenarios(p).remove(0);
    start.steps = 30;
    let opts = Options {
        long_horizon: 40,
        ..Options::default()
    };
    let (r, t) = sim::run(&compiled, Kind::ClassicLong, &start, &opts);
    assert_eq!(r.horizon, 40);
    assert!(
        t.predictions
            .iter()
            .all(|pr| pr.states.len() == 41 && pr.set.is_none())
    );
    let w = &p.mpc.weights;
    let mut cost = 0.0;
    for k in 0..start.steps {
        let dx = nalgebra::DVector::from_iterator(
            2,
            t.states[k].iter().zip(&p.mpc.goal).map(|(a, b)| a - b),
        );
        let du = nalgebra::DVector::from_iterator(
            1,
            t.inputs[k]
                .iter()
                .zip(&p.mpc.goal_input)
                .map(|(a, b)| a - b),
        );
        cost +=
            (dx.transpose() * &w.state * &dx)[(0, 0)] + (du.transpose() * &w.input * &du)[(0, 0)];
        if k > 0 {
            let dd = nalgebra::DVector::from_iterator(
                1,
                t.inputs[k].iter().zip(&t.inputs[k - 1]).map(|(a, b)| a - b),
            );
            cost += (dd.transpose() * &w.rate * &dd)[(0, 0)];
        }
    }
    assert!(
        (cost - r.cost).abs() <= 1e-9 * (1.0 + cost),
        "{cost} vs {}",
        r.cost
    );
}

/// Every key of the `simulate --json` report is documented in
/// docs/simulate.md, and every documented key is there.
#[test]
fn simulate_json_is_the_documented_contract() {
    let v = json(&mpcbf_gen(&[
        "simulate",
        "specs/linear2d.mpcbf",
        "--steps",
        "20",
        "--json",
    ]));
    let runs = v.as_array().unwrap();
    assert_eq!(runs.len(), 3, "one run per scenario");
    let doc = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/simulate.md"),
    )
    .unwrap();
    let mut keys = Vec::new();
    fn collect(prefix: &str, v: &serde_json::Value, keys: &mut Vec<String>) {
        if let Some(o) = v.as_object() {
            for (k, val) in o {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                keys.push(key.clone());
                collect(&key, val, keys);
            }
        }
    }
    collect("", &runs[0], &mut keys);
    for k in &keys {
        assert!(
            doc.contains(&format!("`{k}`")),
            "docs/simulate.md does not document `{k}`"
        );
    }
    assert_eq!(runs[0]["steps"], 20);
    assert_eq!(runs[0]["controller"], "mpcbf");
}

/// `simulate` with starts from the command line, the filter and the
/// plots; plots are deterministic (the same bytes twice).
#[test]
fn simulate_takes_starts_and_writes_deterministic_plots() {
    let dir = std::env::temp_dir().join(format!("mpcbf-sim-{}", std::process::id()));
    let args = [
        "simulate",
        "specs/linear2d.mpcbf",
        "--x0",
        "0.75,-0.25",
        "--x0",
        "-0.2,-0.5",
        "--steps",
        "30",
        "--controller",
        "filter",
        "--json",
        "--out",
    ];
    let mut a: Vec<&str> = args.to_vec();
    let d = dir.to_string_lossy().to_string();
    a.push(&d);
    let v = json(&mpcbf_gen(&a));
    let runs = v.as_array().unwrap();
    assert_eq!(runs.len(), 2);
    assert!(
        runs.iter()
            .all(|r| r["mode"] == "filter" && r["violations"] == 0)
    );
    let first = std::fs::read(dir.join("phase.svg")).unwrap();
    assert!(String::from_utf8_lossy(&first).starts_with("<svg"));
    assert!(dir.join("x0-mpcbf-timeseries.svg").exists());
    json(&mpcbf_gen(&a));
    assert_eq!(first, std::fs::read(dir.join("phase.svg")).unwrap());
    let bad = mpcbf_gen(&["simulate", "specs/linear2d.mpcbf", "--x0", "1,2,3"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--x0 takes 2"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--format png` writes every figure as a PNG (and no SVG), the same bytes
/// on a second run, with the same tables beside them.
#[test]
fn the_png_format_writes_deterministic_pngs_instead_of_svgs() {
    let dir = std::env::temp_dir().join(format!("mpcbf-png-{}", std::process::id()));
    let d = dir.to_string_lossy().to_string();
    let args = [
        "compare",
        "specs/linear2d.mpcbf",
        "--steps",
        "40",
        "--format",
        "png",
        "--out",
        &d,
    ];
    let out = mpcbf_gen(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    names.sort();
    let pngs: Vec<&String> = names.iter().filter(|n| n.ends_with(".png")).collect();
    assert!(!names.iter().any(|n| n.ends_with(".svg")), "{names:?}");
    // One phase plane and one margin figure per scenario.
    assert_eq!(
        pngs.len(),
        2 * sim::scenarios(&load("linear2d").problem).len(),
        "{names:?}"
    );
    assert!(names.contains(&"compare.md".to_string()));
    let first: Vec<Vec<u8>> = pngs
        .iter()
        .map(|n| std::fs::read(dir.join(n)).unwrap())
        .collect();
    for (n, bytes) in pngs.iter().zip(&first) {
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{n}");
    }
    assert!(mpcbf_gen(&args).status.success());
    for (n, bytes) in pngs.iter().zip(&first) {
        assert_eq!(
            bytes,
            &std::fs::read(dir.join(n)).unwrap(),
            "{n} changed on a second run"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `compare` covers every controller on every scenario.
#[test]
fn compare_covers_every_controller_and_scenario() {
    let v = json(&mpcbf_gen(&[
        "compare",
        "specs/superellipse.mpcbf",
        "--steps",
        "40",
        "--long-horizon",
        "30",
        "--json",
    ]));
    let runs = v["runs"].as_array().unwrap();
    let names: Vec<&str> = runs
        .iter()
        .map(|r| r["controller"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["mpcbf", "classic", "classic-long", "cbf"]);
    assert_eq!(runs[2]["horizon"], 30);
    let md = mpcbf_gen(&[
        "compare",
        "specs/superellipse.mpcbf",
        "--steps",
        "40",
        "--long-horizon",
        "30",
    ]);
    let text = String::from_utf8(md.stdout).unwrap();
    assert_eq!(text.lines().count(), 2 + 4, "{text}");
}

/// The region-of-attraction map and Monte Carlo: MPCBF never leaves the
/// safe set under a certified input. (From a start that no plan can save,
/// e.g. one drifting into an obstacle faster than the bounded input can
/// steer, every controller leaves the safe set; MPCBF says `not_certified`
/// there, so the map compares it with the classic baseline instead.)
#[test]
fn roa_and_monte_carlo_report_no_certified_violations() {
    let v = json(&mpcbf_gen(&[
        "roa",
        "specs/linear2d.mpcbf",
        "--grid",
        "5",
        "--steps",
        "30",
        "--long-horizon",
        "20",
        "--json",
    ]));
    let rows = v["controllers"].as_array().unwrap();
    assert_eq!(rows.len(), 4);
    for r in rows {
        assert_eq!(r["cells"].as_array().unwrap().len(), 25);
    }
    assert_eq!(rows[0]["controller"], "mpcbf");
    assert!(rows[0]["violated"].as_u64().unwrap() <= rows[1]["violated"].as_u64().unwrap());
    assert!(rows[0]["reached"].as_u64().unwrap() + rows[0]["safe"].as_u64().unwrap() > 0);
    let v = json(&mpcbf_gen(&[
        "montecarlo",
        "specs/linear2d.mpcbf",
        "--runs",
        "25",
        "--steps",
        "40",
        "--json",
    ]));
    assert_eq!(v["runs"], 25);
    assert_eq!(v["violations_under_certified_inputs"], 0);
    assert!(v["solve_us"]["p50"].as_f64().unwrap() > 0.0);
}

/// The `roa` table puts every grid point in one column, unsafe starts
/// included, so each controller's row adds up to the grid.
#[test]
fn the_roa_table_adds_up_to_the_grid() {
    let out = mpcbf_gen(&[
        "roa",
        "specs/linear2d.mpcbf",
        "--grid",
        "5",
        "--steps",
        "20",
        "--long-horizon",
        "20",
    ]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("5×5 starts, 20 steps each"), "{text}");
    let rows: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| controller"))
        .collect();
    assert_eq!(rows.len(), 4, "{text}");
    for row in rows {
        let counts: Vec<usize> = row
            .split('|')
            .map(str::trim)
            .filter_map(|c| c.parse().ok())
            .collect();
        assert_eq!(counts.len(), 4, "{row}");
        assert_eq!(counts.iter().sum::<usize>(), 25, "{row}");
    }
}

/// `--goal` sends every run to a goal of the spec's `mpc.goals` (the JSON
/// reports the leg with its proven bound; the documented keys hold), an
/// unknown goal is a usage error that lists the goals, and `--reference`
/// reads a CSV file whose bad rows are usage errors naming the line.
#[test]
fn simulate_takes_a_goal_and_a_reference_file() {
    let spec = "tests/goals/double_integrator_goals.mpcbf";
    let v = json(&mpcbf_gen(&[
        "simulate",
        spec,
        "--x0",
        "-1.2,0,0,0",
        "--goal",
        "north",
        "--steps",
        "120",
        "--json",
    ]));
    let run = &v.as_array().unwrap()[0];
    let leg = &run["goals"][0];
    assert_eq!(leg["goal"], "north");
    assert_eq!(leg["from"], 0);
    let (bound, entered) = (
        leg["bound"].as_u64().unwrap(),
        leg["island_reached_at"].as_u64().unwrap(),
    );
    assert!(entered <= bound, "{leg}");
    let doc = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/simulate.md"),
    )
    .unwrap();
    for key in [
        "goals",
        "reference_error",
        "bound",
        "island_reached_at",
        "reached_at",
    ] {
        assert!(
            doc.contains(&format!("`{key}`")) || doc.contains(key),
            "{key} undocumented"
        );
    }

    let out = mpcbf_gen(&["simulate", spec, "--goal", "up"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("east, west, north, south"), "{err}");

    let dir = std::env::temp_dir().join(format!("mpcbf-reference-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = dir.join("ref.csv");
    std::fs::write(&good, "px,py,vx,vy\n0.9,0.9,0,0\n1.2,0,0,0\n").unwrap();
    let v = json(&mpcbf_gen(&[
        "simulate",
        spec,
        "--x0",
        "1.2,0,0,0",
        "--reference",
        good.to_str().unwrap(),
        "--steps",
        "60",
        "--json",
    ]));
    let run = &v.as_array().unwrap()[0];
    assert_eq!(run["violations"], 0);
    assert!(run["reference_error"].as_f64().unwrap() < 0.5, "{run}");
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "1.2,0,0,0\n1.2,0,0\n").unwrap();
    let out = mpcbf_gen(&["simulate", spec, "--reference", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("line 2"));
    std::fs::remove_dir_all(&dir).ok();
}
