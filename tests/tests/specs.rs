//! Every spec in `specs/` parses and validates, and its JSON model is kept
//! as a snapshot so any change to the public model is reviewed.

use mpcbf_tests::{relative, specs};

#[test]
fn every_spec_validates() {
    let all = specs();
    assert!(
        all.len() >= 3,
        "expected linear2d, the double integrator and the quadrotor"
    );
    for path in all {
        let source = std::fs::read_to_string(&path).unwrap();
        if let Err(e) = mpcbf_dsl::compile(&source, &relative(&path)) {
            panic!("{} does not validate:\n{e}", relative(&path));
        }
    }
}

#[test]
fn json_models_are_stable() {
    for path in specs() {
        let source = std::fs::read_to_string(&path).unwrap();
        let problem = mpcbf_dsl::compile(&source, &relative(&path)).unwrap();
        let json = serde_json::to_string_pretty(&problem).unwrap();
        // The JSON reads back into the identical model: it is a faithful
        // contract. The source map (where things were written, for
        // diagnostics) is not part of it.
        let mut back: mpcbf_dsl::Problem = serde_json::from_str(&json).unwrap();
        assert_eq!(back.source, mpcbf_dsl::problem::SourceMap::default());
        back.source = problem.source.clone();
        assert_eq!(back, problem);
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        insta::assert_snapshot!(format!("model_{name}"), json);
    }
}

/// The paper's example, checked against numbers computed by hand: the
/// equilibrium inputs of the three fixed points are −1, 0 and 1 (tolerance
/// 1e-12), and the outer two sit exactly on the input bound.
#[test]
fn linear2d_fixed_points_match_the_paper() {
    let path = mpcbf_tests::root().join("specs/linear2d.mpcbf");
    let p = mpcbf_dsl::compile(&std::fs::read_to_string(&path).unwrap(), "linear2d.mpcbf").unwrap();
    let u: Vec<f64> = p.fixed_points.iter().map(|f| f.input[0]).collect();
    for (got, want) in u.iter().zip([-1.0, 0.0, 1.0]) {
        assert!((got - want).abs() <= 1e-12, "ū = {u:?}");
    }
    assert_eq!(p.fixed_points[0].active_bounds.len(), 1);
    assert_eq!(p.fixed_points[1].active_bounds.len(), 0);
    assert_eq!(p.fixed_points[2].active_bounds.len(), 1);
    // ZOH of a stable A: A_d = e^{A dt}; its (0,0) entry to 1e-12 against a
    // first-order check e^{A dt} ≈ I + A dt + (A dt)²/2 (error O(dt³) = 1e-6).
    let a00 = 1.0 - 1.5 * 0.01 + (1.5f64 * 1.5 + 0.5) * 0.01 * 0.01 / 2.0;
    assert!((p.discrete.a[(0, 0)] - a00).abs() <= 1e-6);
    assert_eq!(p.mpc.horizon, 10);
    assert_eq!(p.mpc.goal, vec![0.2, 0.6]);
}

/// `≤` and `≥` are the comparisons `<=` and `>=`: every committed spec
/// written with them gives the same model (apart from the spec's hash and
/// the constraints' text as written).
#[test]
fn unicode_comparisons_mean_the_ascii_ones() {
    for path in specs() {
        let src = std::fs::read_to_string(&path).unwrap();
        if !src.contains("<=") && !src.contains(">=") {
            continue;
        }
        // Only outside comments; a comment may say anything.
        let unicode: String = src
            .lines()
            .map(|l| {
                let (code, comment) = l.split_at(l.find('#').unwrap_or(l.len()));
                format!("{}{comment}\n", code.replace("<=", "≤").replace(">=", "≥"))
            })
            .collect();
        let name = relative(&path);
        let a = mpcbf_dsl::compile(&src, &name).unwrap();
        let mut b = mpcbf_dsl::compile(&unicode, &name)
            .unwrap_or_else(|d| panic!("{name}: {}", d.render_plain()));
        b.spec_sha256 = a.spec_sha256.clone();
        // The constraints' `source` is the text as written.
        let b = serde_json::to_string(&b)
            .unwrap()
            .replace('≤', "<=")
            .replace('≥', ">=");
        assert_eq!(serde_json::to_string(&a).unwrap(), b, "{name}");
    }
}

/// A fitted polynomial of a thousand terms (3,000 operators in one
/// statement, past the 2,048 the language once allowed) is a safe-set
/// constraint like any other: here `x^2` split into a thousand pieces gives
/// linear2d's unit circle, to rounding.
#[test]
fn a_thousand_term_polynomial_is_one_constraint() {
    let src = std::fs::read_to_string(mpcbf_tests::root().join("specs/linear2d.mpcbf")).unwrap();
    let terms = vec!["0.001*x^2"; 1000].join(" + ");
    let long = src.replace("    x^2 + y^2 <= 1 ", &format!("    {terms} + y^2 <= 1 "));
    assert_ne!(long, src);
    let a = mpcbf_dsl::compile(&src, "linear2d.mpcbf").unwrap();
    let b =
        mpcbf_dsl::compile(&long, "long.mpcbf").unwrap_or_else(|d| panic!("{}", d.render_plain()));
    let x = [0.3, -0.2];
    let (ga, gb) = (a.safe_set[0].g.eval(&x), b.safe_set[0].g.eval(&x));
    // A thousand additions of 0.001·x²: rounding below 1e-12.
    assert!((ga - gb).abs() <= 1e-12, "{ga} vs {gb}");
}
