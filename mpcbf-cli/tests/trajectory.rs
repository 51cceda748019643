//! `simulate --json --trajectory`: the per-step arrays are documented in
//! docs/simulate.md, agree with the run's summary and with the states the
//! loop visits, and `--trajectory` without a JSON destination is refused.

mod common;
use common::{json, mpcbf_gen};

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// Every trajectory key is documented, and each array has the length and
/// meaning the page gives it (tolerances: exact, except `t`, 1e-15).
#[test]
fn trajectories_are_documented_and_agree_with_the_summary() {
    let v = json(&mpcbf_gen(&[
        "simulate",
        "specs/linear2d.mpcbf",
        "--x0",
        "0.75,-0.25",
        "--steps",
        "60",
        "--json",
        "--trajectory",
    ]));
    let run = &v.as_array().unwrap()[0];
    let t = &run["trajectory"];
    let doc = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/simulate.md"),
    )
    .unwrap();
    for k in t.as_object().unwrap().keys() {
        assert!(
            doc.contains(&format!("`trajectory.{k}`")),
            "docs/simulate.md does not document `trajectory.{k}`"
        );
    }
    let steps = 60;
    assert_eq!(t["dt"].as_f64(), Some(0.01));
    let time = floats(&t["t"]);
    assert_eq!(time.len(), steps + 1);
    for (k, tk) in time.iter().enumerate() {
        assert!((tk - 0.01 * k as f64).abs() <= 1e-15, "t[{k}] = {tk}");
    }
    let x = t["x"].as_array().unwrap();
    assert_eq!(x.len(), steps + 1);
    assert_eq!(x[0], run["x0"]);
    assert_eq!(x[steps], run["final_state"]);
    assert_eq!(t["u"].as_array().unwrap().len(), steps);
    let margin = floats(&t["margin"]);
    assert_eq!(margin.len(), steps);
    // NaN counts as a violation, as in the report.
    let violations = margin.iter().filter(|m| m.is_nan() || **m < 0.0).count();
    assert_eq!(violations as u64, run["violations"].as_u64().unwrap());
    let least = margin.iter().copied().fold(f64::INFINITY, f64::min);
    assert_eq!(least, run["min_margin"].as_f64().unwrap());
    let status: Vec<&str> = t["status"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap())
        .collect();
    assert_eq!(status.len(), steps);
    for (name, count) in run["statuses"].as_object().unwrap() {
        let n = status.iter().filter(|s| **s == name.as_str()).count();
        assert_eq!(n as u64, count.as_u64().unwrap(), "{name}");
    }
    let certified: Vec<bool> = t["certified"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b.as_bool().unwrap())
        .collect();
    let sets = t["set"].as_array().unwrap();
    let n_sets = t["sets"].as_array().unwrap().len();
    assert_eq!(n_sets, 3);
    for k in 0..steps {
        // A certified step names its set; an uncertified one none.
        assert_eq!(certified[k], status[k] != "not_certified", "step {k}");
        assert_eq!(certified[k], !sets[k].is_null(), "step {k}");
        if let Some(j) = sets[k].as_u64() {
            assert!((j as usize) < n_sets);
        }
    }
    // The paper's example: from this start no set is reachable at first.
    assert_eq!(status[0], "not_certified");
    assert!(certified[steps - 1]);
    assert!(t["margin_between"].as_array().unwrap().is_empty());
    assert_eq!(t["waypoint"].as_array().unwrap().len(), steps);
}

/// Without `--trajectory` the report is unchanged (no `trajectory` key).
#[test]
fn trajectories_only_when_asked() {
    let v = json(&mpcbf_gen(&[
        "simulate",
        "specs/linear2d.mpcbf",
        "--steps",
        "5",
        "--json",
    ]));
    assert!(v[0].get("trajectory").is_none());
}

/// `--trajectory` needs a JSON destination; the refusal names both.
#[test]
fn trajectory_without_json_is_refused() {
    let out = mpcbf_gen(&["simulate", "specs/linear2d.mpcbf", "--trajectory"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--json") && err.contains("--out"), "{err}");
}
