//! The tube in the route follower's proof (docs/routing.md, "Arrival"):
//! on the specs with a disturbance, launch levels and approach radii are
//! checked against the tightened constraints the runtime verifies.

mod common;

use common::arrival::{Lcg, compiled, launch_passes, selected, size};

/// The tube enters the launch check: on the specs with a disturbance the
/// stored level is `launch::level`'s; without the tube it is no lower;
/// with the tube inflated until it binds (every `ē` and `T` times
/// `INFLATE`, `κ`, quadratic in `ē`, times its square) it is lower on some edge and no higher on any, and states
/// sampled in the inflated level's set (boundary included) pass the
/// inflated checks along the corrected launch plan. Each part inflated
/// alone (the error boxes `ē`, the `κ`, the inputs' `T`) lowers some edge's
/// level too. The committed tubes alone do not bind (their levels are set
/// by `h_k` and the input box), so this is what shows each tightening is
/// checked at all.
#[test]
fn the_tube_tightens_launch_sets_and_approaches() {
    const INFLATE: f64 = 40.0;
    let samples = size("MPCBF_LAUNCH_SAMPLES", 16);
    let mut lowered_somewhere = false;
    for spec in ["double_integrator_robust", "van_der_pol_robust"] {
        if !selected(spec) {
            continue;
        }
        let c = compiled(spec);
        let l = &c.lowered;
        let model = c.model();
        let mut nominal = l.clone();
        nominal.tube = None;
        let mut inflated = l.clone();
        if let Some(t) = inflated.tube.as_mut() {
            for v in t.state.iter_mut().chain(&mut t.inputs).chain(&mut t.rows) {
                *v *= INFLATE;
            }
            // κ is quadratic in ē.
            for v in &mut t.safe {
                *v *= INFLATE * INFLATE;
            }
        }
        let nx = l.dims.nx;
        let mut rng = Lcg(3);
        for (j, a) in c.graph.arrival.iter().enumerate() {
            let (Some(plan), Some(eps), Some(k)) = (&a.plan, a.launch, a.next) else {
                continue;
            };
            let name = l.fixed_point(j);
            assert_eq!(
                mpcbf_codegen::route::launch::level(l, j, k, plan),
                Some(eps),
                "{spec} {name}"
            );
            let free = mpcbf_codegen::route::launch::level(&nominal, j, k, plan);
            assert!(
                free.is_some_and(|f| f >= eps),
                "{spec} {name}: {free:?} < {eps}"
            );
            let Some(tight) = mpcbf_codegen::route::launch::level(&inflated, j, k, plan) else {
                lowered_somewhere = true;
                continue;
            };
            assert!(tight <= eps, "{spec} {name}: inflated {tight} > {eps}");
            lowered_somewhere |= tight < eps;
            let set = &l.sets[j];
            for i in 0..samples {
                let e = rng.in_ellipsoid(&set.p, tight, i);
                let x: Vec<f64> = plan.states[..nx]
                    .iter()
                    .zip(&e)
                    .map(|(c, e)| c + e)
                    .collect();
                if let Err(why) = launch_passes(&model, &inflated, j, k, plan, &x) {
                    panic!("{spec} {name}: sample {i}: {why}");
                }
            }
        }
    }
    if std::env::var("MPCBF_ARRIVAL_SPECS").is_err() {
        assert!(lowered_somewhere, "the inflated tube never binds");
    }
    // Each part alone.
    type Part = fn(&mut mpcbf_codegen::lower::TubeData) -> &mut Vec<f64>;
    let parts: [(&str, Part, f64); 3] = [
        ("error boxes", |t| &mut t.state, INFLATE),
        ("kappa", |t| &mut t.safe, INFLATE * INFLATE),
        ("input tightening", |t| &mut t.inputs, INFLATE),
    ];
    for (what, part, by) in parts {
        let mut lowered = false;
        for spec in ["double_integrator_robust", "van_der_pol_robust"] {
            let c = compiled(spec);
            let mut one = c.lowered.clone();
            if let Some(t) = one.tube.as_mut() {
                part(t).iter_mut().for_each(|v| *v *= by);
            }
            for (j, a) in c.graph.arrival.iter().enumerate() {
                let (Some(plan), Some(eps), Some(k)) = (&a.plan, a.launch, a.next) else {
                    continue;
                };
                let tight = mpcbf_codegen::route::launch::level(&one, j, k, plan);
                assert!(tight.is_none_or(|t| t <= eps), "{spec}: {what}");
                lowered |= tight.is_none_or(|t| t < eps);
            }
        }
        assert!(lowered, "the {what} inflated never bind");
    }
    // The approaches' radii: the steering rollouts' inputs are checked
    // with the tightening of every stage.
    let mut narrowed = false;
    for spec in ["double_integrator_robust", "van_der_pol_robust"] {
        let c = compiled(spec);
        let mut one = c.lowered.clone();
        if let Some(t) = one.tube.as_mut() {
            t.inputs.iter_mut().for_each(|v| *v *= INFLATE);
        }
        let nx = one.dims.nx;
        for (j, a) in c.graph.arrival.iter().enumerate() {
            let (Some(plan), Some(eps), Some(ap)) = (&a.plan, a.launch, &a.approach) else {
                continue;
            };
            let e = mpcbf_codegen::route::graph::LaunchPoint {
                point: plan.states[..nx].to_vec(),
                input: plan.point_input.clone(),
            };
            let tight = if one.map.is_some() {
                mpcbf_codegen::route::approach_polynomial::approach(&one, j, &e, eps)
            } else {
                mpcbf_codegen::route::approach::approach(&one, j, &e, eps)
            };
            let r = tight.map_or(0.0, |t| t.radius);
            assert!(r <= ap.radius, "{spec}: radius {r} > {}", ap.radius);
            narrowed |= r < ap.radius;
        }
    }
    assert!(
        narrowed,
        "the input tightening inflated never narrows an approach"
    );
}
