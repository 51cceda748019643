//! The online cost: one control step (all subproblems, verification and
//! fallback logic included) per spec, and, side by side in the same run,
//! the runtime's interior point and Clarabel on the identical convex
//! subproblem (same data), with the ratio and the objective agreement
//! printed at the end.
//!
//! Run with `cargo bench -p mpcbf-codegen --bench runtime`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use mpcbf_codegen::interp::Interpreted;
use mpcbf_runtime::{Controller, Model, Settings, workspace_len};

fn setup(name: &str) -> (mpcbf_dsl::Problem, Interpreted) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap();
    let p = mpcbf_dsl::compile(
        &std::fs::read_to_string(root.join(format!("specs/{name}.mpcbf"))).unwrap(),
        name,
    )
    .unwrap();
    let (cert, _) = mpcbf_codegen::synth::synthesize(&p, &Default::default()).unwrap();
    let m = Interpreted::new(&p, &cert);
    (p, m)
}

/// States along the first scenario's closed loop, so the benchmark sees the
/// states the controller really meets (warm starts included).
fn trajectory(p: &mpcbf_dsl::Problem, m: &Interpreted, steps: usize) -> Vec<Vec<f64>> {
    let d = m.dims();
    let mut buf = vec![0.0; workspace_len(d)];
    let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
    let (mut x, mut u, mut next) = (p.scenarios[0].x0.clone(), vec![0.0; d.nu], vec![0.0; d.nx]);
    let mut out = Vec::new();
    for _ in 0..steps {
        out.push(x.clone());
        c.step(&x, &mut u);
        m.step(&x, &u, &mut next);
        std::mem::swap(&mut x, &mut next);
    }
    out
}

fn bench(cr: &mut Criterion) {
    let mut g = cr.benchmark_group("step");
    g.measurement_time(Duration::from_secs(5));
    for name in ["linear2d", "double_integrator", "superellipse", "quadrotor"] {
        let (p, m) = setup(name);
        let d = m.dims();
        let states = trajectory(&p, &m, if d.nx > 4 { 20 } else { 200 });
        let mut buf = vec![0.0; workspace_len(d)];
        let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
        let mut u = vec![0.0; d.nu];
        let mut k = 0;
        g.bench_function(name, |b| {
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
    g.finish();

    // The identical subproblem, ours and Clarabel's, side by side.
    let mut g = cr.benchmark_group("subproblem");
    g.measurement_time(Duration::from_secs(5));
    for name in ["linear2d", "double_integrator"] {
        let (p, m) = setup(name);
        let d = m.dims();
        let x = p.scenarios[0].x0.clone();
        let set = (0..d.n_sets)
            .find(|&j| {
                let mut buf = vec![0.0; workspace_len(d)];
                let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
                c.solve_subproblem(&x, j).is_some()
            })
            .expect("some set is reachable from the first scenario's start");
        let mut buf = vec![0.0; workspace_len(d)];
        let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
        let ours = c.solve_subproblem(&x, set).unwrap();
        let theirs = mpcbf_codegen::reference::solve(&m, &c.subproblem(), set)
            .unwrap()
            .0;
        println!(
            "{name}: objective ours {ours:.12e}, Clarabel {theirs:.12e}, relative difference {:.2e}",
            (ours - theirs).abs() / (1.0 + theirs.abs())
        );
        g.bench_function(format!("{name}/mpcbf-runtime"), |b| {
            b.iter(|| {
                c.reset();
                c.solve_subproblem(black_box(&x), set)
            })
        });
        let sp_owned: Vec<Vec<f64>> = {
            let sp = c.subproblem();
            vec![
                sp.prediction.to_vec(),
                sp.free_response.to_vec(),
                sp.hessian.to_vec(),
                sp.linear.to_vec(),
                sp.lower.to_vec(),
                sp.upper.to_vec(),
                sp.reference.to_vec(),
                sp.solution.to_vec(),
            ]
        };
        let s = Settings::default();
        g.bench_function(format!("{name}/clarabel"), |b| {
            b.iter(|| {
                let sp = mpcbf_runtime::Subproblem {
                    prediction: &sp_owned[0],
                    free_response: &sp_owned[1],
                    hessian: &sp_owned[2],
                    linear: &sp_owned[3],
                    lower: &sp_owned[4],
                    upper: &sp_owned[5],
                    reference: &sp_owned[6],
                    solution: &sp_owned[7],
                    safe_margin: s.safe_margin,
                    terminal_margin: s.terminal_margin,
                };
                mpcbf_codegen::reference::solve(&m, black_box(&sp), set)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
