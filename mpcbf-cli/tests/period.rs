//! The budget held against the control period: `budget` and `synth` say
//! whether a step's worst case fits the spec's `dt` at a stated rate, and
//! `simulate` counts the steps that overran it; reports say what each row's
//! guarantee covers.

mod common;
use common::{json, mpcbf_gen};

fn text(out: &std::process::Output) -> String {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The JSON's period fields follow from its step time and the spec's dt
/// (to 1e-12 relative), at either spelling of the rate; the verdict flips
/// where the worst case crosses dt.
#[test]
fn budget_compares_the_worst_case_with_dt() {
    let v = json(&mpcbf_gen(&[
        "budget",
        "specs/linear2d.mpcbf",
        "--json",
        "--flops-per-second",
        "2e9",
    ]));
    let get = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}"));
    assert_eq!(get("dt"), 0.01);
    assert_eq!(get("gflops"), 2.0);
    let t = get("max_flops") / 2e9;
    assert!((get("max_step_seconds") - t).abs() <= 1e-12 * t);
    assert!((get("period_fraction") - t / 0.01).abs() <= 1e-12 * t / 0.01);
    assert_eq!(v["fits_period"], true);
    // The same rate in Gflop/s gives the same numbers.
    let g = json(&mpcbf_gen(&[
        "budget",
        "specs/linear2d.mpcbf",
        "--json",
        "--gflops",
        "2",
    ]));
    assert_eq!(g["max_step_seconds"], v["max_step_seconds"]);
    // At 10 Mflop/s (a small microcontroller) the worst case, 1.86 Mflop
    // with the warm step's, takes 186 ms: 18.6 periods of 10 ms.
    let slow = mpcbf_gen(&[
        "budget",
        "specs/linear2d.mpcbf",
        "--flops-per-second",
        "1e7",
    ]);
    let out = text(&slow);
    assert!(
        out.contains("control period       does NOT fit dt = 0.01 s: 18.62× the period"),
        "{out}"
    );
    let fast = text(&mpcbf_gen(&["budget", "specs/linear2d.mpcbf"]));
    assert!(
        fast.contains("control period       fits dt = 0.01 s (18.6 % of the period)"),
        "{fast}"
    );
    // Two spellings of one rate are refused together.
    let both = mpcbf_gen(&[
        "budget",
        "specs/linear2d.mpcbf",
        "--gflops",
        "1",
        "--flops-per-second",
        "1e9",
    ]);
    assert_eq!(both.status.code(), Some(2));
}

/// Polynomial dynamics run no reachability test; the budget says so
/// rather than "at most 0 flops".
#[test]
fn budget_says_why_there_is_no_reachability_test() {
    let out = text(&mpcbf_gen(&["budget", "specs/van_der_pol.mpcbf"]));
    assert!(
        out.contains("reachability tests   none: with polynomial dynamics"),
        "{out}"
    );
    assert!(!out.contains("at most 0 flops"), "{out}");
}

/// `synth` ends with the same budget `budget` prints, and its headline says
/// what the sets are invariant for: the exact model, the model under the
/// declared box, or the sampled continuous plant.
#[test]
fn synth_summary_states_what_it_covers_and_the_budget() {
    let budget = json(&mpcbf_gen(&["budget", "specs/linear2d.mpcbf", "--json"]));
    let out = text(&mpcbf_gen(&["synth", "specs/linear2d.mpcbf"]));
    assert!(
        out.contains("(discrete-time invariance of the exact model)"),
        "{out}"
    );
    let line = format!("step budget: at most {} flops", budget["max_flops"]);
    assert!(out.contains(&line), "{line} not in\n{out}");
    assert!(out.contains("fits dt = 0.01 s"), "{out}");
    let robust = text(&mpcbf_gen(&[
        "synth",
        "specs/double_integrator_robust.mpcbf",
    ]));
    assert!(
        robust.contains(
            "robust discrete-time invariance: the model plus every disturbance in the declared box"
        ),
        "{robust}"
    );
    let cont = text(&mpcbf_gen(&["synth", "specs/van_der_pol_continuous.mpcbf"]));
    assert!(
        cont.contains("robust invariance of the sampled continuous plant"),
        "{cont}"
    );
}

/// `steps_over_dt` counts the steps slower than dt; on this spec (dt =
/// 10 ms, steps of tens of µs) a run has none unless the machine stalls,
/// and the count never exceeds the steps.
#[test]
fn simulate_counts_steps_over_dt() {
    let v = json(&mpcbf_gen(&[
        "simulate",
        "specs/linear2d.mpcbf",
        "--steps",
        "50",
        "--json",
    ]));
    for r in v.as_array().unwrap() {
        let k = r["steps_over_dt"].as_u64().expect("linear2d has a dt");
        assert!(k <= 50);
        // The slowest step is over dt exactly when some step is.
        let slowest = r["solve_time"]["max_us"].as_f64().unwrap() * 1e-6;
        assert_eq!(k > 0, slowest > 0.01, "{r}");
    }
}

/// `compare --json` says per row whether the certificate covers it: the
/// baselines without terminal sets never, the nominal controllers only on
/// the exact model without disturbance, MPCBF whenever the plant and the
/// drawn disturbance are inside what its tube holds.
#[test]
fn compare_says_which_rows_the_certificate_covers() {
    let rows = |args: &[&str]| -> Vec<(String, bool)> {
        let v = json(&mpcbf_gen(args));
        v["runs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| {
                (
                    r["controller"].as_str().unwrap().to_string(),
                    r["covered"].as_bool().unwrap(),
                )
            })
            .collect()
    };
    let check = |rows: &[(String, bool)], expected: &[(&str, bool)]| {
        for (name, want) in expected {
            for (c, got) in rows.iter().filter(|(c, _)| c == name) {
                assert_eq!(got, want, "{c}: {rows:?}");
            }
        }
    };
    let robust = "specs/double_integrator_robust.mpcbf";
    let under_box = rows(&[
        "compare",
        robust,
        "--steps",
        "5",
        "--disturbance",
        "spec",
        "--json",
    ]);
    check(
        &under_box,
        &[
            ("mpcbf", true),
            ("mpcbf-nominal", false),
            ("classic", false),
            ("classic-long", false),
            ("cbf", false),
        ],
    );
    let exact = rows(&["compare", robust, "--steps", "5", "--json"]);
    check(
        &exact,
        &[
            ("mpcbf", true),
            ("mpcbf-nominal", true),
            ("cbf", true),
            ("classic", false),
        ],
    );
    // A disturbance beyond the declared box is covered by nothing.
    let beyond = rows(&[
        "compare",
        robust,
        "--steps",
        "5",
        "--disturbance",
        "0.5",
        "--json",
    ]);
    check(&beyond, &[("mpcbf", false), ("mpcbf-nominal", false)]);
    // The sampled continuous plant: covered for MPCBF with `plant =
    // continuous`, not for the nominal controllers.
    let cont = rows(&[
        "compare",
        "specs/van_der_pol_continuous.mpcbf",
        "--steps",
        "5",
        "--plant",
        "continuous",
        "--json",
    ]);
    check(
        &cont,
        &[("mpcbf", true), ("cbf", false), ("classic", false)],
    );
    let vdp = rows(&[
        "compare",
        "specs/linear2d.mpcbf",
        "--steps",
        "5",
        "--plant",
        "continuous",
        "--json",
    ]);
    // linear2d certifies the model only: its continuous plant is not covered.
    check(&vdp, &[("mpcbf", false)]);
}
