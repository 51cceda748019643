//! The online cost, measured on the *generated* controllers (what firmware
//! runs): one control step per spec (all subproblems, verification and
//! fallback logic included), and, side by side in the same run, the
//! runtime's interior point and Clarabel on the identical convex subproblem
//! (same data), with the objectives' agreement printed.
//!
//! Run with `cargo bench -p mpcbf-tests --bench runtime`; the `classic`
//! group, with OSQP and TinyMPC beside mpcbf, needs `--features peers`
//! (and CMake, for OSQP).

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use mpcbf_runtime::ffi::{CSettings, CStatus};
use mpcbf_runtime::{Controller, Model, Settings, Switches, workspace_len};
use mpcbf_tests::{Reference, generated};

// The peers (OSQP needs CMake) come with the `peers` feature:
// `cargo bench -p mpcbf-tests --features peers --bench runtime`.
#[cfg(feature = "peers")]
mod peers;
#[cfg(feature = "peers")]
use peers::{BoxQp, Mpcbf, Osqp, QpModel, Tiny};

fn problem(name: &str) -> mpcbf_dsl::Problem {
    let path = mpcbf_tests::root().join(format!("specs/{name}.mpcbf"));
    mpcbf_codegen::load(&path).unwrap()
}

/// States along the first scenario's closed loop, so the benchmark sees the
/// states the controller really meets (warm starts included).
fn trajectory<M: Model + Clone>(m: &M, x0: &[f64], steps: usize) -> Vec<Vec<f64>> {
    let d = m.dims();
    let mut buf = vec![0.0; workspace_len(d)];
    let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
    let (mut x, mut u, mut next) = (x0.to_vec(), vec![0.0; d.nu], vec![0.0; d.nx]);
    let mut out = Vec::new();
    for _ in 0..steps {
        out.push(x.clone());
        c.step(&x, &mut u);
        m.step(&x, &u, &mut next);
        std::mem::swap(&mut x, &mut next);
    }
    out
}

fn bench_step<M: Model + Clone>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    m: M,
) {
    bench_step_with(g, name, name, m, Switches::FIRMWARE);
}

/// [`bench_step`] with other switches, under `label`; the replayed states
/// are the default controller's, so both replay the same states.
fn bench_step_with<M: Model + Clone>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    label: &str,
    m: M,
    switches: Switches,
) {
    let p = problem(name);
    let d = m.dims();
    let states = trajectory(&m, &p.scenarios[0].x0, if d.nx > 4 { 20 } else { 200 });
    let mut buf = vec![0.0; workspace_len(d)];
    let mut c = Controller::new(m, &mut buf, Settings::default()).unwrap();
    c.set_switches(switches);
    let mut u = vec![0.0; d.nu];
    let mut k = 0;
    g.bench_function(label, |b| {
        b.iter(|| {
            // Replays the closed loop in order so warm starts are realistic.
            if k % states.len() == 0 {
                c.reset();
            }
            let st = c.step(black_box(&states[k % states.len()]), &mut u);
            k += 1;
            st
        })
    });
}

/// [`bench_step`] of the same model on the solver's generic products,
/// under `{name}/generic`.
fn generic_step<M: Model + Clone>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    m: M,
) {
    let label = format!("{name}/generic");
    bench_step_with(g, name, &label, Reference(m), Switches::FIRMWARE);
}

/// A generated controller's C entry points, for [`bench_step_c`].
struct CEntry<S> {
    init: unsafe extern "C" fn(*mut S, *const CSettings) -> CStatus,
    step: unsafe extern "C" fn(*mut S, *const f64, *mut f64) -> CStatus,
    reset: unsafe extern "C" fn(*mut S) -> CStatus,
}

/// [`bench_step`] through the C API (issue #36): the same replay, each step
/// a call of the `extern "C"` entry point through a function pointer the
/// optimizer cannot see through, as a C caller linking the static library
/// makes it. Beside the Rust call, the difference is the boundary: the
/// pointer checks, the copies in and out, and the call itself.
fn bench_step_c<M: Model + Clone, S>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    m: M,
    entry: CEntry<S>,
) {
    let p = problem(name);
    let d = m.dims();
    let states = trajectory(&m, &p.scenarios[0].x0, if d.nx > 4 { 20 } else { 200 });
    let mut slot = Box::new(std::mem::MaybeUninit::<S>::uninit());
    let c = slot.as_mut_ptr();
    let CEntry { init, step, reset } = black_box(entry);
    // SAFETY: `c` is storage for the slot type the entry points take.
    assert_eq!(unsafe { init(c, std::ptr::null()) }, CStatus::Ok);
    let mut u = vec![0.0; d.nu];
    let mut k = 0;
    g.bench_function(format!("{name}/c_api"), |b| {
        b.iter(|| {
            // SAFETY: as above; `x` holds nx doubles and `u` nu.
            unsafe {
                if k % states.len() == 0 {
                    reset(c);
                }
                let st = step(
                    c,
                    black_box(states[k % states.len()].as_ptr()),
                    u.as_mut_ptr(),
                );
                k += 1;
                st
            }
        })
    });
}

/// The safety filter on a spec's filter scenario (the first with a
/// reference input), replaying its closed loop in order.
fn bench_filter<M: Model + Clone>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    m: M,
    switches: Switches,
    label: &str,
) {
    let p = problem(name);
    let sc = p
        .scenarios
        .iter()
        .find(|s| s.reference_input.is_some())
        .expect("a filter scenario");
    let u_ref = sc.reference_input.clone().unwrap();
    let d = m.dims();
    let mut buf = vec![0.0; workspace_len(d)];
    let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
    c.set_switches(switches);
    let (mut x, mut u, mut next) = (sc.x0.clone(), vec![0.0; d.nu], vec![0.0; d.nx]);
    let mut states = Vec::new();
    for _ in 0..sc.steps {
        states.push(x.clone());
        c.filter(&x, &u_ref, &mut u);
        m.step(&x, &u, &mut next);
        std::mem::swap(&mut x, &mut next);
    }
    c.reset();
    let mut k = 0;
    g.bench_function(label, |b| {
        b.iter(|| {
            if k % states.len() == 0 {
                c.reset();
            }
            let st = c.filter(black_box(&states[k % states.len()]), &u_ref, &mut u);
            k += 1;
            st
        })
    });
}

fn bench_subproblem<M: Model + Clone>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    m: M,
) {
    let p = problem(name);
    let d = m.dims();
    let x = p.scenarios[0].x0.clone();
    let mut buf = vec![0.0; workspace_len(d)];
    let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
    let set = (0..d.n_sets)
        .find(|&j| {
            c.reset();
            c.solve_subproblem(&x, j).is_some()
        })
        .expect("some set is reachable from the first scenario's start");
    c.reset();
    let ours = c.solve_subproblem(&x, set).unwrap();
    let iterations = c.last_iterations();
    let sp = c.subproblem();
    let owned = [
        sp.state.to_vec(),
        sp.reference.to_vec(),
        sp.lower.to_vec(),
        sp.upper.to_vec(),
        sp.solution.to_vec(),
    ];
    let s = Settings::default();
    let data = mpcbf_runtime::SubproblemData {
        state: &owned[0],
        previous_input: None,
        reference: &owned[1],
        lower: &owned[2],
        upper: &owned[3],
        solution: &owned[4],
        safe_margin: s.safe_margin,
        terminal_margin: s.terminal_margin,
    };
    let theirs = mpcbf_sim::clarabel_oracle::solve(&m, &data, set).unwrap().0;
    println!(
        "{name}: set {set}, {iterations} interior-point iterations; objective ours {ours:.12e}, Clarabel {theirs:.12e}, relative difference {:.2e}",
        (ours - theirs).abs() / (1.0 + theirs.abs())
    );
    g.bench_function(format!("{name}/mpcbf-runtime"), |b| {
        b.iter(|| {
            c.reset();
            c.solve_subproblem(black_box(&x), set)
        })
    });
    // The same subproblem on the solver's generic products.
    let mut gbuf = vec![0.0; workspace_len(d)];
    let mut gc = Controller::new(Reference(m.clone()), &mut gbuf, Settings::default()).unwrap();
    g.bench_function(format!("{name}/mpcbf-runtime-generic"), |b| {
        b.iter(|| {
            gc.reset();
            gc.solve_subproblem(black_box(&x), set)
        })
    });
    g.bench_function(format!("{name}/clarabel"), |b| {
        b.iter(|| mpcbf_sim::clarabel_oracle::solve(&m, black_box(&data), set))
    });
}

/// The classic box QP of a spec (`peers/mod.rs`) solved by mpcbf's classic
/// controller, OSQP and TinyMPC, each replaying the states of mpcbf's
/// classic closed loop in order with its own warm starts, as a controller
/// would. `tests/tests/peers.rs` checks that the three agree on these
/// states.
#[cfg(feature = "peers")]
fn bench_classic<
    M: Model + Clone,
    const NX: usize,
    const NU: usize,
    const HX: usize,
    const HU: usize,
>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    m: M,
) {
    let p = problem(name);
    let qp = BoxQp::of::<_, NX, NU>(&m, peers::TINY_RHO);
    let mut ours = Mpcbf::new(QpModel::new(m, qp.clone()));
    let mut c = ours.controller();
    let states = peers::trajectory(&mut c, &p.scenarios[0].x0, if NX > 4 { 20 } else { 200 });
    let mut u = vec![0.0; NU];
    let mut k = 0;
    g.bench_function(format!("{name}/mpcbf"), |b| {
        b.iter(|| {
            if k % states.len() == 0 {
                c.reset();
            }
            let st = c.step(black_box(&states[k % states.len()]), &mut u);
            k += 1;
            st
        })
    });
    let mut osqp = Osqp::new(&qp);
    let mut k = 0;
    g.bench_function(format!("{name}/osqp"), |b| {
        b.iter(|| {
            if k % states.len() == 0 {
                osqp = Osqp::new(&qp);
            }
            let u = osqp.solve(black_box(&states[k % states.len()]));
            k += 1;
            u
        })
    });
    let mut tiny = Tiny::<NX, NU, HX, HU>::new(&qp);
    let mut k = 0;
    g.bench_function(format!("{name}/tinympc"), |b| {
        b.iter(|| {
            if k % states.len() == 0 {
                tiny = Tiny::new(&qp);
            }
            let u = tiny.first(black_box(&states[k % states.len()]));
            k += 1;
            u
        })
    });
}

/// The replayed step under `{name}/goal`, and the same replay with a
/// reference set before every step under `{name}/reference`: the goal at
/// every stage. Both run without routes (a reference has none to follow,
/// and a routed goal step tracks other targets), so they solve the same
/// problems and the ratio is the reference's own cost (per-stage cost
/// terms and the copy in).
fn bench_reference<M: Model + Clone>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    m: M,
) {
    let p = problem(name);
    let d = m.dims();
    let states = trajectory(&m, &p.scenarios[0].x0, 200);
    let x_ref: Vec<f64> = (0..=d.horizon).flat_map(|_| p.mpc.goal.clone()).collect();
    let u_ref: Vec<f64> = (0..d.horizon)
        .flat_map(|_| p.mpc.goal_input.clone())
        .collect();
    for with in [false, true] {
        let mut buf = vec![0.0; workspace_len(d)];
        let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
        c.set_switches(Switches {
            route: false,
            ..Switches::FIRMWARE
        });
        let mut u = vec![0.0; d.nu];
        let mut k = 0;
        let label = format!("{name}/{}", if with { "reference" } else { "goal" });
        g.bench_function(label, |b| {
            b.iter(|| {
                if k % states.len() == 0 {
                    c.reset();
                }
                if with {
                    let _ = c.set_reference(black_box(&x_ref), black_box(&u_ref));
                }
                let st = c.step(black_box(&states[k % states.len()]), &mut u);
                k += 1;
                st
            })
        });
    }
}

/// Steps along a closed loop toward the spec's goal under `{name}/steady`,
/// and the same states with the goal switched before every step (to the
/// next of the others in turn) under `{name}/switch`: `set_goal` and the
/// step after it, whose duals start cold and whose costs track the new
/// goal.
fn bench_switch<M: Model + Clone>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    m: M,
) {
    let d = m.dims();
    let x0 = [-1.5, 0.1, 0.0, 0.0];
    let states = trajectory(&m, &x0, 200);
    let goals = m.goals();
    for switch in [false, true] {
        let mut buf = vec![0.0; workspace_len(d)];
        let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
        let mut u = vec![0.0; d.nu];
        let mut k = 0;
        let label = format!("{name}/{}", if switch { "switch" } else { "steady" });
        g.bench_function(label, |b| {
            b.iter(|| {
                if k % states.len() == 0 {
                    c.reset();
                    let _ = c.set_goal(mpcbf_runtime::Goal(0));
                }
                if switch {
                    let _ = c.set_goal(mpcbf_runtime::Goal(1 + k % (goals - 1)));
                }
                let st = c.step(black_box(&states[k % states.len()]), &mut u);
                if switch {
                    // Back to the replay's goal, so the next switch is one.
                    let _ = c.set_goal(mpcbf_runtime::Goal(0));
                }
                k += 1;
                st
            })
        });
    }
}

fn bench(cr: &mut Criterion) {
    let mut g = cr.benchmark_group("step");
    g.measurement_time(Duration::from_secs(5));
    bench_step(&mut g, "linear2d", generated::linear2d::Linear2d);
    // The generated solver's kernels against the generic products, on the
    // same model and replay (`mpcbf_tests::Reference`).
    generic_step(&mut g, "linear2d", generated::linear2d::Linear2d);
    {
        use generated::linear2d::c_api::*;
        let entry = CEntry {
            init: linear2d_init,
            step: linear2d_step,
            reset: linear2d_reset,
        };
        bench_step_c(&mut g, "linear2d", generated::linear2d::Linear2d, entry);
    }
    // The robust specs beside their nominal twins: the same system with a
    // declared disturbance, so the ratio is the tube's cost.
    bench_step(
        &mut g,
        "linear2d_robust",
        generated::linear2d_robust::Linear2dRobust,
    );
    bench_step(
        &mut g,
        "double_integrator",
        generated::double_integrator::DoubleIntegrator,
    );
    generic_step(
        &mut g,
        "double_integrator",
        generated::double_integrator::DoubleIntegrator,
    );
    {
        use generated::double_integrator::c_api::*;
        let entry = CEntry {
            init: double_integrator_init,
            step: double_integrator_step,
            reset: double_integrator_reset,
        };
        bench_step_c(
            &mut g,
            "double_integrator",
            generated::double_integrator::DoubleIntegrator,
            entry,
        );
    }
    // The same point mass with 33 automatic islands beside its 4
    // hand-placed ones, on the same scenario, and the maze's 54
    // (docs/routing.md).
    bench_step(
        &mut g,
        "double_integrator_auto",
        generated::double_integrator_auto::DoubleIntegratorAuto,
    );
    bench_step(&mut g, "maze", generated::maze::Maze);
    // The route follower's cost (docs/routing.md, "Arrival"): the same
    // replays without it, for the specs whose islands have bounds.
    let unfollowed = Switches {
        follow: false,
        ..Switches::FIRMWARE
    };
    bench_step_with(
        &mut g,
        "double_integrator_auto",
        "double_integrator_auto/no_follow",
        generated::double_integrator_auto::DoubleIntegratorAuto,
        unfollowed,
    );
    bench_step_with(
        &mut g,
        "maze",
        "maze/no_follow",
        generated::maze::Maze,
        unfollowed,
    );
    bench_step(
        &mut g,
        "double_integrator_robust",
        generated::double_integrator_robust::DoubleIntegratorRobust,
    );
    bench_step(
        &mut g,
        "superellipse",
        generated::superellipse::Superellipse,
    );
    // Polynomial dynamics: the map linearized per stage in every SCP round.
    // Van der Pol (2 states, N = 10) is the one to hold against linear2d.
    bench_step(&mut g, "van_der_pol", generated::van_der_pol::VanDerPol);
    // Its islands have arrival bounds along a curved manifold: the
    // follower's cost on a polynomial model.
    bench_step_with(
        &mut g,
        "van_der_pol",
        "van_der_pol/no_follow",
        generated::van_der_pol::VanDerPol,
        unfollowed,
    );
    {
        use generated::van_der_pol::c_api::*;
        let entry = CEntry {
            init: van_der_pol_init,
            step: van_der_pol_step,
            reset: van_der_pol_reset,
        };
        bench_step_c(
            &mut g,
            "van_der_pol",
            generated::van_der_pol::VanDerPol,
            entry,
        );
    }
    // The same oscillator with a declared disturbance: the nonlinear tube's
    // cost (docs/robust.md, "Polynomial dynamics").
    bench_step(
        &mut g,
        "van_der_pol_robust",
        generated::van_der_pol_robust::VanDerPolRobust,
    );
    bench_step(&mut g, "rigid_body", generated::rigid_body::RigidBody);
    bench_step_with(
        &mut g,
        "rigid_body",
        "rigid_body/no_follow",
        generated::rigid_body::RigidBody,
        unfollowed,
    );
    bench_step(&mut g, "quadrotor", generated::quadrotor::Quadrotor);
    generic_step(&mut g, "quadrotor", generated::quadrotor::Quadrotor);
    // The interior point on every subproblem, without the warm step
    // (docs/runtime.md, "The warm step"): the step as it was before it.
    let cold = Switches {
        warm_step: false,
        ..Switches::FIRMWARE
    };
    bench_step_with(
        &mut g,
        "linear2d",
        "linear2d/no_warm",
        generated::linear2d::Linear2d,
        cold,
    );
    bench_step_with(
        &mut g,
        "double_integrator",
        "double_integrator/no_warm",
        generated::double_integrator::DoubleIntegrator,
        cold,
    );
    bench_step_with(
        &mut g,
        "quadrotor",
        "quadrotor/no_warm",
        generated::quadrotor::Quadrotor,
        cold,
    );
    g.finish();

    // The safety filter with 4 hand-placed islands and with 33 automatic
    // ones, and the same without its neighbourhoods (docs/routing.md,
    // "The filter").
    let mut g = cr.benchmark_group("filter");
    g.measurement_time(Duration::from_secs(5));
    let everywhere = Switches {
        route: false,
        ..Switches::FIRMWARE
    };
    bench_filter(
        &mut g,
        "double_integrator",
        generated::double_integrator::DoubleIntegrator,
        Switches::FIRMWARE,
        "double_integrator",
    );
    bench_filter(
        &mut g,
        "double_integrator_auto",
        generated::double_integrator_auto::DoubleIntegratorAuto,
        Switches::FIRMWARE,
        "double_integrator_auto",
    );
    bench_filter(
        &mut g,
        "double_integrator_auto",
        generated::double_integrator_auto::DoubleIntegratorAuto,
        everywhere,
        "double_integrator_auto/every_set",
    );
    g.finish();

    // The classic box QP, with OSQP and TinyMPC beside mpcbf (benches/peers/mod.rs).
    #[cfg(feature = "peers")]
    {
        let mut g = cr.benchmark_group("classic");
        g.measurement_time(Duration::from_secs(5));
        bench_classic::<_, 2, 1, 11, 10>(&mut g, "linear2d", generated::linear2d::Linear2d);
        bench_classic::<_, 4, 2, 9, 8>(
            &mut g,
            "double_integrator",
            generated::double_integrator::DoubleIntegrator,
        );
        bench_classic::<_, 12, 4, 21, 20>(&mut g, "quadrotor", generated::quadrotor::Quadrotor);
        g.finish();
    }

    // Goals and references at run time (docs/routing.md, "Goals at run
    // time"): the step with a reference beside the same step without, and
    // the step right after a goal switch beside a steady one.
    let mut g = cr.benchmark_group("goals");
    g.measurement_time(Duration::from_secs(5));
    bench_reference(&mut g, "linear2d", generated::linear2d::Linear2d);
    bench_reference(
        &mut g,
        "double_integrator",
        generated::double_integrator::DoubleIntegrator,
    );
    bench_switch(
        &mut g,
        "double_integrator_goals",
        generated::double_integrator_goals::DoubleIntegratorGoals,
    );
    g.finish();

    let mut g = cr.benchmark_group("subproblem");
    g.measurement_time(Duration::from_secs(5));
    bench_subproblem(&mut g, "linear2d", generated::linear2d::Linear2d);
    bench_subproblem(
        &mut g,
        "double_integrator",
        generated::double_integrator::DoubleIntegrator,
    );
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
