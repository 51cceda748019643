//! Replays the first scenario's closed loop of a generated controller many
//! times, for instruction counts that do not depend on a noisy machine:
//!
//! ```text
//! cargo build --release -p mpcbf-tests --example step_profile
//! valgrind --tool=callgrind target/release/examples/step_profile linear2d 20
//! ```
//!
//! It prints the steps taken, the subproblems they solved and the
//! interior-point iterations those used, so an instruction count can be
//! divided into per-step and per-iteration figures (docs/runtime.md).
//! `SCP=n`, `TOL=x` and `GAP=x` override three settings (see `settings`);
//! `STEPS=n` replays `n` steps of the loop instead of 20 (more than 4
//! states) or 200. `C_API=1` makes every step a call of the generated
//! `extern "C"` entry point through a function pointer, as C calls it
//! (linear2d, double_integrator and van_der_pol), for the boundary's cost
//! beside the Rust call's (docs/runtime.md, "The C boundary"). `GENERIC=1`
//! solves with the generic products instead of the generated solver's
//! kernels (`mpcbf_tests::Reference`), for the two side by side.
//! `WARM=0` runs the interior point on every subproblem, without the warm
//! step (`Switches::warm_step`). `FILTER=1` replays the safety filter
//! (eq. 10) instead: the first filter scenario's start and reference input,
//! or the first scenario's start and a zero reference without one.

use mpcbf_runtime::ffi::{CSettings, CStatus};
use mpcbf_runtime::{Controller, Model, Settings, workspace_len};
use mpcbf_tests::generated;

/// The C entry points [`replay_c`] calls.
type Init<S> = unsafe extern "C" fn(*mut S, *const CSettings) -> CStatus;
type Step<S> = unsafe extern "C" fn(*mut S, *const f64, *mut f64) -> CStatus;
type Reset<S> = unsafe extern "C" fn(*mut S) -> CStatus;

/// The first scenario's start, a reference input, and the steps to replay
/// (`STEPS`, or 20 with more than 4 states and 200 otherwise). With
/// `FILTER=1`, the first filter scenario's start and reference input, or
/// the first scenario's start and a zero reference.
fn replay_of(name: &str, d: mpcbf_runtime::Dims) -> (Vec<f64>, Vec<f64>, usize) {
    let path = mpcbf_tests::root().join(format!("specs/{name}.mpcbf"));
    let p = mpcbf_codegen::load(&path).expect("the spec loads");
    let steps = match std::env::var("STEPS") {
        Ok(v) => v.parse().expect("STEPS is a count of steps"),
        Err(_) if d.nx > 4 => 20,
        Err(_) => 200,
    };
    let filtered = p.scenarios.iter().find(|s| s.reference_input.is_some());
    let s = filtered.filter(|_| filtering()).unwrap_or(&p.scenarios[0]);
    let u_ref = s.reference_input.clone().unwrap_or_else(|| vec![0.0; d.nu]);
    (s.x0.clone(), u_ref, steps)
}

fn filtering() -> bool {
    std::env::var("FILTER").as_deref() == Ok("1")
}

/// [`replay`] through the C entry points.
fn replay_c<M: Model, S>(m: M, name: &str, rounds: usize, entry: (Init<S>, Step<S>, Reset<S>)) {
    let d = m.dims();
    let (x0, _, steps) = replay_of(name, d);
    let (init, step, reset) = std::hint::black_box(entry);
    let mut slot = Box::new(std::mem::MaybeUninit::<S>::uninit());
    let c = slot.as_mut_ptr();
    let settings = CSettings::from_settings(&settings());
    // SAFETY: `c` is storage of the type the entry points take; the arrays
    // hold nx and nu doubles.
    unsafe {
        assert_eq!(init(c, &settings), CStatus::Ok);
        for _ in 0..rounds {
            reset(c);
            let mut x = x0.clone();
            let (mut u, mut next) = (vec![0.0; d.nu], vec![0.0; d.nx]);
            for _ in 0..steps {
                step(c, std::hint::black_box(x.as_ptr()), u.as_mut_ptr());
                m.step(&x, &u, &mut next);
                std::mem::swap(&mut x, &mut next);
            }
        }
    }
    println!("{name}: {} steps through the C API", rounds * steps);
}

fn replay<M: Model + Clone>(m: M, name: &str, rounds: usize) {
    let d = m.dims();
    let (x0, u_ref, steps) = replay_of(name, d);
    let filter = filtering();
    let mut buf = vec![0.0; workspace_len(d)];
    let mut c = Controller::new(m.clone(), &mut buf, settings()).expect("workspace fits");
    if std::env::var("WARM").as_deref() == Ok("0") {
        c.set_switches(mpcbf_runtime::Switches {
            warm_step: false,
            ..mpcbf_runtime::Switches::FIRMWARE
        });
    }
    let (mut iterations, mut subproblems, mut taken) = (0usize, 0usize, 0usize);
    let mut warm = 0usize;
    for _ in 0..rounds {
        c.reset();
        let mut x = x0.clone();
        let (mut u, mut next) = (vec![0.0; d.nu], vec![0.0; d.nx]);
        for _ in 0..steps {
            if filter {
                c.filter(std::hint::black_box(&x), &u_ref, &mut u);
            } else {
                c.step(std::hint::black_box(&x), &mut u);
            }
            // Every solve's iterations, the best-effort and retry rounds'
            // too, not only those of the plan a status reports.
            iterations += c.last_work().iterations;
            subproblems += c.last_work().subproblems;
            warm += c.last_work().warm_steps;
            m.step(&x, &u, &mut next);
            std::mem::swap(&mut x, &mut next);
            taken += 1;
        }
    }
    let ws = c.warm_stats();
    println!(
        "{name}: {taken} steps, {subproblems} subproblems ({warm} by the warm step, \
         {} rounds, refused {:?}), {iterations} interior-point iterations",
        ws.rounds, ws.refused
    );
}

fn main() {
    let mut args = std::env::args().skip(1);
    let name = args.next().unwrap_or_else(|| "linear2d".into());
    let rounds = args.next().and_then(|r| r.parse().ok()).unwrap_or(10);
    if std::env::var_os("C_API").is_some() {
        use generated::{double_integrator as di, linear2d as l2, van_der_pol as vdp};
        match name.as_str() {
            "linear2d" => {
                use l2::c_api::*;
                let e = (
                    linear2d_init as Init<Slot>,
                    linear2d_step as Step<Slot>,
                    linear2d_reset as Reset<Slot>,
                );
                replay_c(l2::Linear2d, &name, rounds, e)
            }
            "double_integrator" => {
                use di::c_api::*;
                let e = (
                    double_integrator_init as Init<Slot>,
                    double_integrator_step as Step<Slot>,
                    double_integrator_reset as Reset<Slot>,
                );
                replay_c(di::DoubleIntegrator, &name, rounds, e)
            }
            "van_der_pol" => {
                use vdp::c_api::*;
                let e = (
                    van_der_pol_init as Init<Slot>,
                    van_der_pol_step as Step<Slot>,
                    van_der_pol_reset as Reset<Slot>,
                );
                replay_c(vdp::VanDerPol, &name, rounds, e)
            }
            other => {
                eprintln!("C_API: linear2d, double_integrator or van_der_pol, not {other}");
                std::process::exit(2);
            }
        }
        return;
    }
    match name.as_str() {
        "linear2d" => pick(generated::linear2d::Linear2d, &name, rounds),
        "double_integrator" => pick(
            generated::double_integrator::DoubleIntegrator,
            &name,
            rounds,
        ),
        "superellipse" => pick(generated::superellipse::Superellipse, &name, rounds),
        "quadrotor" => pick(generated::quadrotor::Quadrotor, &name, rounds),
        "van_der_pol" => pick(generated::van_der_pol::VanDerPol, &name, rounds),
        "rigid_body" => pick(generated::rigid_body::RigidBody, &name, rounds),
        "maze" => pick(generated::maze::Maze, &name, rounds),
        "double_integrator_auto" => pick(
            generated::double_integrator_auto::DoubleIntegratorAuto,
            &name,
            rounds,
        ),
        other => {
            eprintln!(
                "unknown spec {other}: linear2d, double_integrator, double_integrator_auto, superellipse, quadrotor, van_der_pol, rigid_body, maze"
            );
            std::process::exit(2);
        }
    }
}

/// [`replay`] of the generated model, or with `GENERIC` set of the same
/// model on the solver's generic products.
fn pick<M: Model + Clone>(m: M, name: &str, rounds: usize) {
    if std::env::var_os("GENERIC").is_some() {
        replay(mpcbf_tests::Reference(m), name, rounds)
    } else {
        replay(m, name, rounds)
    }
}

/// The default settings, with three knobs for experiments: `SCP=n` sets
/// `scp_iters`, `TOL=x` the solver's residual tolerance and `GAP=x` its
/// duality-gap tolerance.
fn settings() -> Settings {
    let mut s = Settings::default();
    if let Ok(v) = std::env::var("SCP") {
        s.scp_iters = v.parse().expect("SCP is a count of rounds");
    }
    if let Ok(v) = std::env::var("TOL") {
        s.solver.tol = v.parse().expect("TOL is a number");
    }
    if let Ok(v) = std::env::var("GAP") {
        s.solver.gap_tol = v.parse().expect("GAP is a number");
    }
    s
}
