//! The reachability test that skips terminal sets before they are solved
//! (`controller::select`): it is sound (no set it skips could have ended a
//! plan), so skipping changes the work of a step and nothing else, and it is
//! strong enough to skip the sets the double integrator and the quadrotor
//! cannot reach, which were most of their work.

use mpcbf_runtime::{Controller, Model, Settings, Status, Switches, step_affine, workspace_len};
use mpcbf_tests::{generated, root};

/// A status without its iteration count, which is work.
fn outcome(s: Status) -> Status {
    match s {
        Status::Optimal { set, robust, .. } => Status::Optimal {
            set,
            iterations: 0,
            robust,
        },
        Status::HorizonOnly { .. } => Status::HorizonOnly { iterations: 0 },
        other => other,
    }
}

/// One closed loop of the spec's first scenario, `steps` long at most, in
/// controller mode or (with `filter`) as a safety filter of a reference that
/// pushes toward the goal's far side: the inputs and outcomes of every step,
/// and the total iterations.
fn run<M: Model + Clone>(
    name: &str,
    m: M,
    steps: usize,
    filter: bool,
    skip: bool,
    route: bool,
) -> (Vec<Vec<u64>>, Vec<Status>, usize) {
    let p = mpcbf_codegen::load(&root().join(format!("specs/{name}.mpcbf"))).unwrap();
    let s = &p.scenarios[0];
    let d = m.dims();
    let mut buf = vec![0.0; workspace_len(d)];
    let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
    c.set_switches(Switches {
        skip_unreachable: skip,
        route,
        ..Switches::FIRMWARE
    });
    let (mut x, mut u, mut next) = (s.x0.clone(), vec![0.0; d.nu], vec![0.0; d.nx]);
    let (lo, hi) = (m.u_lower().to_vec(), m.u_upper().to_vec());
    let (mut inputs, mut outcomes, mut iterations) = (vec![], vec![], 0);
    for _ in 0..steps.min(s.steps) {
        let status = if filter {
            let u_ref: Vec<f64> = lo.iter().zip(&hi).map(|(l, h)| 0.1 * l + 0.9 * h).collect();
            c.filter(&x, &u_ref, &mut u)
        } else {
            c.step(&x, &mut u)
        };
        inputs.push(u.iter().map(|v| v.to_bits()).collect());
        outcomes.push(outcome(status));
        iterations += c.last_work().iterations;
        m.step(&x, &u, &mut next);
        std::mem::swap(&mut x, &mut next);
    }
    (inputs, outcomes, iterations)
}

/// Skipping changes no input (to the bit) and no outcome, in both modes,
/// with routing on and off; returns the iterations with and without
/// skipping in controller mode without routing, which tries every set, so
/// that the counts measure the test alone (routing's first pass leaves most
/// far sets alone anyway).
fn same_with_and_without<M: Model + Clone>(name: &str, m: M, steps: usize) -> (usize, usize) {
    let mut its = (0, 0);
    for route in [false, true] {
        for filter in [false, true] {
            let (u_on, s_on, i_on) = run(name, m.clone(), steps, filter, true, route);
            let (u_off, s_off, i_off) = run(name, m.clone(), steps, filter, false, route);
            let case = format!("{name} (filter: {filter}, route: {route})");
            assert_eq!(s_on, s_off, "{case}: outcomes");
            assert_eq!(u_on, u_off, "{case}: inputs, to the bit");
            assert!(i_on <= i_off, "{case}: {i_on} > {i_off} iterations");
            if !filter && !route {
                its = (i_on, i_off);
            }
        }
    }
    its
}

#[test]
fn skipping_unreachable_sets_changes_nothing_but_the_work() {
    let (on, off) = same_with_and_without(
        "double_integrator",
        generated::double_integrator::DoubleIntegrator,
        200,
    );
    // Behind the obstacle the mass cannot reach the far set in N steps;
    // solving it anyway costs more than half of all iterations (measured:
    // 6.9 against 16.9 per step; 21.7 before cold solves took separate
    // primal and dual steps, `ipm::Settings::split_cold`, and 23.0 before
    // the solver's infeasibility certificate, `ipm::farkas`, cut those
    // solves short).
    assert!(2 * on < off, "double integrator: {on} vs {off} iterations");
    let (on, off) = same_with_and_without("quadrotor", generated::quadrotor::Quadrotor, 40);
    // Neither far set can be reached in N = 20 steps of 0.02 s (measured over
    // these 40 steps: 6.2 against 17.5 iterations per step; 21.8 before
    // split cold steps and 49.6 before the infeasibility certificate, which
    // stops each of the two unreachable solves after a few iterations,
    // where the exploding duals took 22).
    assert!(2 * on < off, "quadrotor: {on} vs {off} iterations");
    // All of linear2d's and the superellipse's sets are within reach; the
    // equalities (and iterations never rising) are checked inside.
    same_with_and_without("linear2d", generated::linear2d::Linear2d, 80);
    same_with_and_without("superellipse", generated::superellipse::Superellipse, 80);
}

/// A deterministic stream of numbers in [0, 1).
fn uniform(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (*seed >> 11) as f64 / (1u64 << 53) as f64
}

/// Whether an input sequence, each stage's input clamped into the box,
/// ends in terminal set `j` after N steps from `x`; `law` picks the input
/// from the state and the stage.
fn ends_in<M: Model>(
    m: &M,
    x: &[f64],
    j: usize,
    mut law: impl FnMut(&[f64], usize, &mut [f64]),
) -> bool {
    let d = m.dims();
    let (mut x, mut next, mut u) = (x.to_vec(), vec![0.0; d.nx], vec![0.0; d.nu]);
    for k in 0..d.horizon {
        law(&x, k, &mut u);
        for ((u, l), h) in u.iter_mut().zip(m.u_lower()).zip(m.u_upper()) {
            *u = u.max(*l).min(*h);
        }
        step_affine(m, &x, &u, &mut next);
        std::mem::swap(&mut x, &mut next);
    }
    m.h(j, &x) >= 0.0
}

/// Sound: from states around each fixed point, whenever some input
/// sequence ends in a set (its own local law, or one of 40 random
/// sequences, corners of the box and inside it), the test lets the set
/// through. And it has teeth: the local laws do reach sets from some of
/// the states, and the test does skip sets from others.
fn sound_on<M: Model + Clone>(name: &str, m: M, states: usize) {
    let d = m.dims();
    let mut buf = vec![0.0; workspace_len(d)];
    let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
    let (lo, hi) = (m.u_lower().to_vec(), m.u_upper().to_vec());
    let mut seed = 7u64;
    let (mut skipped, mut reached) = (0, 0);
    for s in 0..states {
        // Around a fixed point, up to a unit away in every coordinate.
        let center = m.terminal(s % d.n_sets).center.to_vec();
        let x: Vec<f64> = center
            .iter()
            .map(|c| c + 2.0 * uniform(&mut seed) - 1.0)
            .collect();
        for j in 0..d.n_sets {
            let through = c.set_reachable(&x, j).unwrap();
            skipped += usize::from(!through);
            let by_law = ends_in(&m, &x, j, |x, _, u| m.local_law(j, x, u));
            reached += usize::from(by_law);
            assert!(
                through || !by_law,
                "{name}: set {j} skipped from {x:?}, its law reaches it"
            );
            for trial in 0..40 {
                let corners = trial % 2 == 0;
                let reaches = ends_in(&m, &x, j, |_, _, u| {
                    for ((u, l), h) in u.iter_mut().zip(&lo).zip(&hi) {
                        let r = uniform(&mut seed);
                        *u = match corners {
                            true if r < 0.5 => *l,
                            true => *h,
                            false => l + r * (h - l),
                        };
                    }
                });
                assert!(
                    through || !reaches,
                    "{name}: set {j} skipped from {x:?}, a sequence reaches it"
                );
            }
        }
    }
    assert!(skipped > 0, "{name}: the test never skipped a set");
    assert!(reached > 0, "{name}: no local law reached its set");
}

#[test]
fn the_test_never_skips_a_set_an_input_sequence_reaches() {
    sound_on(
        "double_integrator",
        generated::double_integrator::DoubleIntegrator,
        60,
    );
    sound_on("quadrotor", generated::quadrotor::Quadrotor, 30);
    sound_on("linear2d", generated::linear2d::Linear2d, 60);
}

/// The direction a step keeps for the next step's test of a set is a
/// proof at the state it was found from: along the quadrotor's takeoff,
/// every kept `p` (with `c = P p`) has every sampled input sequence's
/// `cᵀx_N` below `cᵀx̄ − √(pᵀPp)`, the ellipsoid's least value along `c`.
/// Some are proofs a cold search from the same state does not find: kept
/// from an earlier step's search, or left by a solve that found no plan
/// (`learn_separation`; on this loop 10 such, 2 with it turned off, checked
/// by mutation). Every one of them, learned ones included, is checked.
#[test]
fn kept_directions_separate_those_failed_solves_leave_included() {
    let m = generated::quadrotor::Quadrotor;
    let p = mpcbf_codegen::load(&root().join("specs/quadrotor.mpcbf")).unwrap();
    let d = m.dims();
    let nx = d.nx;
    let mut buf = vec![0.0; workspace_len(d)];
    let mut c = Controller::new(m, &mut buf, Settings::default()).unwrap();
    // A second controller for the cold searches, which clear the kept
    // directions of the one they run on.
    let mut probe_buf = vec![0.0; workspace_len(d)];
    let mut probe = Controller::new(m, &mut probe_buf, Settings::default()).unwrap();
    let (lo, hi) = (m.u_lower().to_vec(), m.u_upper().to_vec());
    let (mut x, mut u, mut next) = (p.scenarios[0].x0.clone(), vec![0.0; d.nu], vec![0.0; d.nx]);
    let mut seed = 11u64;
    let (mut kept, mut beyond_cold) = (0, 0);
    for _ in 0..60 {
        c.step(&x, &mut u);
        for j in 0..d.n_sets {
            let now = c.separating_direction(j).map(|s| s.to_vec());
            if let Some(dir) = &now {
                kept += 1;
                let set = m.terminal(j);
                let cvec: Vec<f64> = (0..nx)
                    .map(|i| (0..nx).map(|k| set.p[i * nx + k] * dir[k]).sum())
                    .collect();
                let r = dir
                    .iter()
                    .zip(&cvec)
                    .map(|(a, b)| a * b)
                    .sum::<f64>()
                    .sqrt();
                let least = cvec.iter().zip(set.center).map(|(a, b)| a * b).sum::<f64>() - r;
                for trial in 0..20 {
                    let corners = trial % 2 == 0;
                    let (mut xs, mut n2, mut v) = (x.clone(), vec![0.0; nx], vec![0.0; d.nu]);
                    for _ in 0..d.horizon {
                        for ((v, l), h) in v.iter_mut().zip(&lo).zip(&hi) {
                            let q = uniform(&mut seed);
                            *v = if corners {
                                if q < 0.5 { *l } else { *h }
                            } else {
                                l + q * (h - l)
                            };
                        }
                        step_affine(&m, &xs, &v, &mut n2);
                        std::mem::swap(&mut xs, &mut n2);
                    }
                    let along: f64 = cvec.iter().zip(&xs).map(|(a, b)| a * b).sum();
                    assert!(
                        along < least,
                        "set {j}: a sequence reaches {along} ≥ {least}"
                    );
                }
                // A proof that a cold search from this state (32 rounds
                // from `x̄ − e_N`) does not find: kept from an earlier
                // step's search, or left by a solve of `j` that found no
                // plan.
                if probe.set_reachable(&x, j) == Some(true) {
                    beyond_cold += 1;
                }
            }
        }
        m.step(&x, &u, &mut next);
        std::mem::swap(&mut x, &mut next);
    }
    assert!(
        kept > 0 && beyond_cold > 0,
        "kept {kept}, beyond a cold search {beyond_cold}"
    );
}
