//! The bound on the gap between the Euler model and the sampled
//! continuous-time plant (`mpcbf_codegen::certify::sampling_gap`) holds where it is
//! claimed: on random states of its box and inputs of the input box, the
//! flow (RK4 with 400 substeps, whose own error is below 1e-12 here) is
//! within the bound of the Euler map, and within the "between samples"
//! bound of the start at every substep. The bound is also not vacuous: the
//! largest gap measured is at least a twentieth of it.

use std::path::Path;

use mpcbf_codegen::certify::sampling_gap::{NoGap, gap};
use mpcbf_dsl::problem::ControlAffine;
use rand::{Rng, SeedableRng};

fn problem(name: &str) -> mpcbf_dsl::Problem {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    mpcbf_codegen::load(&root.join(format!("specs/{name}.mpcbf"))).unwrap()
}

/// One RK4 step of `ẋ = F(x, u)`.
fn rk4(w: &ControlAffine, x: &[f64], u: &[f64], h: f64) -> Vec<f64> {
    let add = |a: &[f64], b: &[f64], s: f64| -> Vec<f64> {
        a.iter().zip(b).map(|(a, b)| a + s * b).collect()
    };
    let k1 = w.eval(x, u);
    let k2 = w.eval(&add(x, &k1, 0.5 * h), u);
    let k3 = w.eval(&add(x, &k2, 0.5 * h), u);
    let k4 = w.eval(&add(x, &k3, h), u);
    (0..x.len())
        .map(|i| x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
        .collect()
}

fn holds_on_samples(name: &str, cuts: usize) {
    let p = problem(name);
    let g = gap(&p, cuts).unwrap_or_else(|e| panic!("{name}: {e:?}"));
    let w = &p.continuous_field().unwrap();
    let (lo, hi) = (p.u_lower(), p.u_upper());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(31);
    let n = p.n();
    let (mut worst_step, mut worst_between) = (vec![0.0f64; n], vec![0.0f64; n]);
    let mut worst_segment = vec![0.0f64; n];
    let substeps = 400;
    for _ in 0..2000 {
        let x: Vec<f64> = g
            .states
            .iter()
            .map(|&(l, h)| l + rng.random::<f64>() * (h - l))
            .collect();
        let u: Vec<f64> = (0..p.m())
            .map(|j| lo[j] + rng.random::<f64>() * (hi[j] - lo[j]))
            .collect();
        let f = w.eval(&x, &u);
        let euler: Vec<f64> = x.iter().zip(&f).map(|(x, f)| x + g.dt * f).collect();
        let mut y = x.clone();
        for s in 1..=substeps {
            y = rk4(w, &y, &u, g.dt / substeps as f64);
            let t = g.dt * s as f64 / substeps as f64;
            for i in 0..n {
                worst_between[i] = worst_between[i].max((y[i] - x[i]).abs());
                // The path against the Euler line `x + tF`, at every t ≤ h.
                worst_segment[i] = worst_segment[i].max((y[i] - x[i] - t * f[i]).abs());
            }
        }
        // The zero-order hold is the flow: the model's own error is RK4's.
        if g.method == mpcbf_dsl::problem::Method::Zoh {
            let d = &p.discrete;
            for (i, yi) in y.iter().enumerate() {
                let model = (0..n).map(|j| d.a[(i, j)] * x[j]).sum::<f64>()
                    + (0..p.m()).map(|j| d.b[(i, j)] * u[j]).sum::<f64>()
                    + d.c[i];
                assert!((model - yi).abs() < 1e-12, "{name}: ZOH against RK4");
            }
        }
        for i in 0..n {
            worst_step[i] = worst_step[i].max((y[i] - euler[i]).abs());
        }
    }
    for i in 0..n {
        // Tolerance 1e-12: RK4's own error at h/400, far below the gaps.
        assert!(
            worst_step[i] <= g.step[i] + 1e-12,
            "{name}: state {i}: gap {} above the bound {}",
            worst_step[i],
            g.step[i]
        );
        assert!(
            worst_segment[i] <= g.step[i] + 1e-12,
            "{name}: state {i}: the path left the Euler line by {}, bound {}",
            worst_segment[i],
            g.step[i]
        );
        assert!(
            worst_between[i] <= g.between[i] + 1e-12,
            "{name}: state {i}: moved {} between samples, bound {}",
            worst_between[i],
            g.between[i]
        );
        assert!(
            worst_step[i] >= g.step[i] / 20.0,
            "{name}: state {i}: bound {} is vacuous against {}",
            g.step[i],
            worst_step[i]
        );
    }
}

#[test]
fn van_der_pol_gap_bound_holds_and_is_tight() {
    let g = gap(&problem("van_der_pol"), 16).unwrap();
    // The disc x² + v² ≤ 2.25 gives the box [-1.5, 1.5]², rounded outward.
    for &(l, h) in &g.states {
        assert!((l + 1.5).abs() < 1e-9 && (h - 1.5).abs() < 1e-9, "{l} {h}");
    }
    holds_on_samples("van_der_pol", 16);
}

#[test]
fn rigid_body_gap_bound_holds() {
    holds_on_samples("rigid_body", 8);
}

/// A linear field is bounded the same way; its zero-order hold has no
/// model gap and twice the segment bound.
#[test]
fn linear2d_gap_bound_holds() {
    holds_on_samples("linear2d", 16);
    let g = gap(&problem("linear2d"), 16).unwrap();
    assert!(g.model_gap().iter().all(|v| *v == 0.0));
    assert!(g.segment().iter().zip(&g.step).all(|(s, e)| *s >= 2.0 * e));
}

#[test]
fn discrete_time_specs_have_no_continuous_plant() {
    let mut p = problem("double_integrator");
    p.dynamics.time = mpcbf_dsl::problem::Time::Discrete;
    assert_eq!(gap(&p, 4), Err(NoGap::DiscreteTime));
}
