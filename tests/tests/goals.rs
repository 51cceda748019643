//! The generated controller of a spec with several goals
//! (`tests/goals/double_integrator_goals.mpcbf`): its source is a reviewed
//! snapshot and what the build compiled, and its goals are the
//! interpreted model's, to the bit, in a closed loop that switches them.
//! A spec with one goal emits none of this: the snapshots of `specs/`
//! (tests/tests/generated.rs) hold its code as it was.

use mpcbf_runtime::{Controller, Goal, Model, Settings, workspace_len};
use mpcbf_tests::generated::double_integrator_goals::{
    DoubleIntegratorGoals, GOAL_EAST, GOAL_NAMES, GOAL_NORTH, GOAL_SOUTH, GOAL_WEST,
};
use mpcbf_tests::root;

fn compiled() -> mpcbf_codegen::Compiled {
    let path = root().join("tests/goals/double_integrator_goals.mpcbf");
    mpcbf_codegen::compile_committed(&path).unwrap()
}

#[test]
fn the_generated_goals_are_snapshotted_and_what_was_compiled() {
    let c = compiled();
    let opts = mpcbf_codegen::emit::Options { c_api: true };
    let src = c.module_with("double_integrator_goals.mpcbf", &opts);
    let built = include_str!(concat!(env!("OUT_DIR"), "/double_integrator_goals.rs"));
    assert_eq!(
        src, built,
        "the compiled module differs from the emitter's output"
    );
    insta::assert_snapshot!("generated_double_integrator_goals", src);
    let header = mpcbf_codegen::emit::c_header::header(&c.lowered, "double_integrator_goals.mpcbf");
    for (i, name) in ["EAST", "WEST", "NORTH", "SOUTH"].iter().enumerate() {
        let define = format!("#define DOUBLE_INTEGRATOR_GOALS_GOAL_{name} {i}");
        assert!(header.contains(&define), "the header lacks `{define}`");
    }
    assert!(header.contains("#define DOUBLE_INTEGRATOR_GOALS_N_GOALS 4"));
}

#[test]
fn every_generated_goal_is_the_interpreted_ones() {
    let (c, gen_model) = (compiled(), DoubleIntegratorGoals);
    let interp = c.model();
    assert_eq!(GOAL_NAMES, ["east", "west", "north", "south"]);
    assert_eq!(
        [GOAL_EAST, GOAL_WEST, GOAL_NORTH, GOAL_SOUTH],
        [Goal(0), Goal(1), Goal(2), Goal(3)]
    );
    assert_eq!(gen_model.goals(), 4);
    assert_eq!(interp.goals(), 4);
    for g in 0..5 {
        let (a, b) = (gen_model.goal(g), interp.goal(g));
        assert_eq!(a.is_some(), b.is_some(), "goal {g}");
        let (Some(a), Some(b)) = (a, b) else { continue };
        assert_eq!((a.state, a.input), (b.state, b.input), "goal {g}'s target");
        let (ra, rb) = (a.routes.unwrap(), b.routes.unwrap());
        assert_eq!((ra.goal, ra.next), (rb.goal, rb.next), "goal {g}'s routes");
        assert_eq!(
            (ra.neighbors, ra.neighbor_start),
            (rb.neighbors, rb.neighbor_start)
        );
        let (aa, ab) = (ra.arrival.unwrap(), rb.arrival.unwrap());
        assert_eq!(
            (aa.bound, aa.next, aa.steer, aa.launch, aa.inputs, aa.states),
            (ab.bound, ab.next, ab.steer, ab.launch, ab.inputs, ab.states),
            "goal {g}'s follower tables"
        );
        assert_eq!(
            (aa.hops, aa.radius, aa.point_inputs, aa.refs, aa.ref_start),
            (ab.hops, ab.radius, ab.point_inputs, ab.refs, ab.ref_start)
        );
    }
    // A tour with both models: the same inputs to the bit.
    let d = interp.dims();
    let (mut b1, mut b2) = (vec![0.0; workspace_len(d)], vec![0.0; workspace_len(d)]);
    let mut c1 = Controller::new(gen_model, &mut b1, Settings::default()).unwrap();
    let mut c2 = Controller::new(interp.clone(), &mut b2, Settings::default()).unwrap();
    let (mut x, mut u1, mut u2, mut next) =
        (vec![-1.5, 0.1, 0.0, 0.0], [0.0; 2], [0.0; 2], [0.0; 4]);
    for k in 0..240 {
        if k % 60 == 0 {
            let g = GOAL_NAMES.len() - 1 - (k / 60) % GOAL_NAMES.len();
            c1.set_goal(Goal(g)).unwrap();
            c2.set_goal(Goal(g)).unwrap();
        }
        let (s1, s2) = (c1.step(&x, &mut u1), c2.step(&x, &mut u2));
        assert_eq!(s1, s2, "step {k}");
        assert_eq!(u1, u2, "step {k}");
        assert!(s1.is_certified(), "step {k}: {s1:?}");
        assert_eq!(c1.arrival(), c2.arrival(), "step {k}");
        interp.step(&x, &u1, &mut next);
        x.copy_from_slice(&next);
    }
}
