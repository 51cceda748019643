//! The island graph keeps only edges with a finite verified cost, so no
//! number without a literal reaches generated code. A double integrator
//! with automatic islands at dt = 0.5 has plans that verify although their
//! solve ended without an objective (an infinite cost); generating its
//! crate used to panic in the token builder.

use std::path::Path;

#[test]
fn a_verified_plan_without_a_finite_cost_is_no_edge() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let src = std::fs::read_to_string(root.join("specs/double_integrator_auto.mpcbf")).unwrap();
    let src = src.replace("dt = 0.1", "dt = 0.5");
    assert!(src.contains("dt = 0.5"));
    let problem = mpcbf_dsl::compile(&src, "point_mass.mpcbf").unwrap();
    let compiled = mpcbf_codegen::compile(problem, None, &Default::default()).unwrap();
    let g = &compiled.graph;
    assert!(g.edges.len() > 10, "{} edges", g.edges.len());
    for e in &g.edges {
        assert!(e.cost.is_finite(), "{e:?}");
    }
    assert!(g.cost_to_go.iter().all(|c| !c.is_nan()));
    let module = compiled.module("point_mass.mpcbf");
    syn::parse_file(&module).expect("the generated module parses");
    let files = mpcbf_codegen::emit::krate::files(
        &compiled.lowered,
        &compiled.graph,
        "{}",
        "point_mass.mpcbf",
        &mpcbf_codegen::emit::krate::Runtime::Path("../mpcbf-runtime".into()),
        &Default::default(),
    );
    assert_eq!(files.len(), 4);
}

/// Islands without a route are reported once, all named, not once each
/// with the same advice.
#[test]
fn islands_without_a_route_are_named_in_one_warning() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let c = mpcbf_codegen::compile_committed(&root.join("specs/linear2d_robust.mpcbf")).unwrap();
    let cut: Vec<usize> = c.graph.unrouted().collect();
    assert_eq!(cut.len(), 2, "{:?}", c.graph);
    let w = c.warnings();
    assert_eq!(w.len(), 1, "{w:?}");
    for j in cut {
        assert!(
            w[0].contains(&format!("`{}`", c.lowered.fixed_point(j))),
            "{}",
            w[0]
        );
    }
    assert!(w[0].contains("from 2 of 3 islands"), "{}", w[0]);
    // A spec whose islands are all routed says nothing.
    let c = mpcbf_codegen::compile_committed(&root.join("specs/double_integrator.mpcbf")).unwrap();
    assert!(c.warnings().is_empty());
}
