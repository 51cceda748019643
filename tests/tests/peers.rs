//! The runtime bench's peers solve the same problem as mpcbf: on each
//! spec's classic box QP (`benches/peers/mod.rs`), along mpcbf's classic closed
//! loop, OSQP's and TinyMPC's plans reach mpcbf's objective and apply its
//! first input, to the tolerances their settings ask for.
//!
//! Tolerances, and why: mpcbf's interior point stops at a duality gap of
//! 10⁻⁷ of `1 + |J|`, so its objective is the optimum's to about that.
//! OSQP (ε = 10⁻⁵) and TinyMPC (residuals 10⁻⁴) are first-order methods
//! that stop at those residuals: their inputs may leave the box by about
//! the residual and their objectives land within a few residuals of the
//! optimum, on either side. So a peer's objective must be within 10⁻³ of
//! `1 + J` of mpcbf's, its first input within 10⁻² of the box's width, and
//! its inputs inside the box to 10⁻³ of its width: loose enough for what
//! the settings promise, tight enough that a different QP (another
//! terminal cost, a dropped goal input, a missing bound) fails.

#[path = "../benches/peers/mod.rs"]
mod peers;

use mpcbf_runtime::{Model, Status};
use mpcbf_tests::generated;
use peers::{BoxQp, Mpcbf, Osqp, QpModel, Tiny};

fn x0(name: &str) -> Vec<f64> {
    let path = mpcbf_tests::root().join(format!("specs/{name}.mpcbf"));
    mpcbf_codegen::load(&path).unwrap().scenarios[0].x0.clone()
}

fn check<M: Model + Clone, const NX: usize, const NU: usize, const HX: usize, const HU: usize>(
    name: &str,
    model: M,
    steps: usize,
) {
    let qp = BoxQp::of::<_, NX, NU>(&model, peers::TINY_RHO);
    let mut ours = Mpcbf::new(QpModel::new(model.clone(), qp.clone()));
    let mut c = ours.controller();
    // The closed loop, and its mirror images through the goal, at full
    // size and shrunk to a twentieth: linear2d's loop saturates every input
    // (its goal's input is on the bound), and near the goal on the other
    // side its plans leave the bound, so both kinds are checked. Each is
    // a path of its own: every solver starts it cold, then warm-starts
    // along it, as a controller does.
    let states = peers::trajectory(&mut c, &x0(name), steps);
    let mirror = |s: f64| -> Vec<Vec<f64>> {
        states
            .iter()
            .map(|x| {
                x.iter()
                    .zip(&qp.goal)
                    .map(|(x, g)| g - s * (x - g))
                    .collect()
            })
            .collect()
    };
    let paths = [mirror(1.0), mirror(0.05), states];
    let width: Vec<f64> = (0..NU).map(|i| qp.upper[i] - qp.lower[i]).collect();
    let (mut worst_osqp, mut worst_tiny) = (0.0f64, 0.0f64);
    let (mut active, mut interior) = (0, 0);
    // Iterations of mpcbf, OSQP and TinyMPC, summed over the states.
    let mut work = [0usize; 3];
    let (mut osqp, mut tiny) = (Osqp::new(&qp), Tiny::<NX, NU, HX, HU>::new(&qp));
    for (k, x) in paths.iter().flatten().enumerate() {
        if k % steps == 0 {
            c.reset();
            osqp = Osqp::new(&qp);
            tiny = Tiny::<NX, NU, HX, HU>::new(&qp);
        }
        let (st, plan) = peers::mpcbf_plan(&mut c, x);
        assert!(
            matches!(st, Status::HorizonOnly { .. }),
            "{name} step {k}: {st:?}"
        );
        let (j, inside) = qp.objective(x, &plan, 0.0);
        assert!(inside, "{name} step {k}: mpcbf's plan leaves the box");
        let on_bound = |(i, u): (usize, &f64)| {
            let l = i % NU;
            (u - qp.lower[l]).abs() < 1e-6 || (u - qp.upper[l]).abs() < 1e-6
        };
        active += plan.iter().enumerate().any(on_bound) as usize;
        interior += !plan.iter().enumerate().all(on_bound) as usize;
        let (o, io) = osqp
            .solve(x)
            .unwrap_or_else(|| panic!("{name} step {k}: OSQP did not solve"));
        let (t, converged, it) = tiny.solve(x);
        if let Status::HorizonOnly { iterations } = st {
            work[0] += iterations;
        }
        work[1] += io as usize;
        work[2] += it;
        assert!(converged, "{name} step {k}: TinyMPC did not converge");
        for (who, u) in [("OSQP", &o), ("TinyMPC", &t)] {
            let slack = 1e-3 * width.iter().cloned().fold(0.0, f64::max);
            let (jp, inside) = qp.objective(x, u, slack);
            assert!(inside, "{name} step {k}: {who}'s plan leaves the box");
            let gap = (jp - j).abs() / (1.0 + j.abs());
            assert!(
                gap <= 1e-3,
                "{name} step {k}: {who}'s objective {jp:.9e} against mpcbf's {j:.9e}"
            );
            for i in 0..NU {
                let d = (u[i] - plan[i]).abs() / width[i];
                assert!(
                    d <= 1e-2,
                    "{name} step {k}: {who}'s first input {} against mpcbf's {}",
                    u[i],
                    plan[i]
                );
            }
            let w = if who == "OSQP" {
                &mut worst_osqp
            } else {
                &mut worst_tiny
            };
            *w = w.max(gap);
        }
    }
    // Plans on a bound and plans off it, or the check says little.
    assert!(active > 0, "{name}: no plan touches a bound");
    assert!(
        interior > 0,
        "{name}: every input of every plan is on a bound"
    );
    println!(
        "{name}: {} states, {active} plans touch a bound, {interior} have inputs off them; worst objective gap OSQP {worst_osqp:.2e}, TinyMPC {worst_tiny:.2e}; iterations per state mpcbf {:.1}, OSQP {:.1}, TinyMPC {:.1}",
        3 * steps,
        work[0] as f64 / (3 * steps) as f64,
        work[1] as f64 / (3 * steps) as f64,
        work[2] as f64 / (3 * steps) as f64,
    );
}

#[test]
fn peers_solve_the_classic_qp_of_linear2d() {
    check::<_, 2, 1, 11, 10>("linear2d", generated::linear2d::Linear2d, 60);
}

#[test]
fn peers_solve_the_classic_qp_of_the_double_integrator() {
    check::<_, 4, 2, 9, 8>(
        "double_integrator",
        generated::double_integrator::DoubleIntegrator,
        60,
    );
}

#[test]
fn peers_solve_the_classic_qp_of_the_quadrotor() {
    check::<_, 12, 4, 21, 20>("quadrotor", generated::quadrotor::Quadrotor, 30);
}
