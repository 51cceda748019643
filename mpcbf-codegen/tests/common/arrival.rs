//! What the arrival checks share (`arrival.rs`, `arrival_tube.rs`): the
//! specs compiled, the size knobs, a deterministic sampler of ellipsoids,
//! and the runtime's verification checks restated from the lowered data
//! (independent of its code).

use std::path::Path;

use mpcbf_codegen::Compiled;
use mpcbf_codegen::lower::Lowered;
use mpcbf_codegen::route::graph::EdgePlan;
use mpcbf_runtime::Model;
use nalgebra::{DMatrix, DVector};

/// A committed spec with its certificate, or a fixture (`fixtures/…`,
/// synthesized here).
pub fn compiled(spec: &str) -> Compiled {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    if let Some(name) = spec.strip_prefix("fixtures/") {
        let path = root.join("tests").join(format!("{spec}.mpcbf"));
        let text = std::fs::read_to_string(&path).unwrap();
        let p = mpcbf_dsl::compile(&text, &format!("{name}.mpcbf")).unwrap();
        return mpcbf_codegen::compile(p, None, &Default::default()).unwrap();
    }
    let root = root.join("..");
    mpcbf_codegen::compile_committed(&root.join(format!("specs/{spec}.mpcbf"))).unwrap()
}

/// Whether `spec` is among `MPCBF_ARRIVAL_SPECS` (comma-separated names,
/// for full-size runs of some; every spec when unset).
pub fn selected(spec: &str) -> bool {
    match std::env::var("MPCBF_ARRIVAL_SPECS") {
        Ok(v) => v.split(',').any(|s| s == spec),
        Err(_) => true,
    }
}

pub fn size(var: &str, default: usize) -> usize {
    std::env::var(var)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// A deterministic generator (64-bit LCG, top bits).
pub struct Lcg(pub u64);
impl Lcg {
    pub fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    /// A point of `{δ : δᵀPδ ≤ level}`: uniform direction, radius
    /// `√level · s` with `s` drawn, or 1 − 1e-12 (the boundary) every
    /// fourth draw.
    pub fn in_ellipsoid(&mut self, p: &[f64], level: f64, i: usize) -> Vec<f64> {
        let n = (p.len() as f64).sqrt() as usize;
        let pm = DMatrix::from_row_slice(n, n, p);
        let l = pm.cholesky().unwrap().l();
        let z = DVector::from_fn(n, |_, _| 2.0 * self.next() - 1.0);
        let z = z.normalize();
        let s = if i % 4 == 0 {
            1.0 - 1e-12
        } else {
            self.next().powf(1.0 / n as f64)
        };
        let e = l.transpose().try_inverse().unwrap() * z * (level.sqrt() * s);
        e.iter().copied().collect()
    }
}

/// Every safe-set value at `x` is ≥ 0.
pub fn safe(model: &impl Model, x: &[f64]) -> bool {
    let mut g = vec![0.0; model.dims().n_safe];
    model.safe_values(x, &mut g);
    g.iter().all(|v| *v >= 0.0)
}

/// Whether input `u` passes stage `t`'s check of the runtime's
/// verification: the box and the rows, with a tube tightened by its `T_t`
/// (`t = None`: by the largest over the horizon, for a law's rollout).
pub fn inputs_pass(l: &Lowered, t: Option<usize>, u: &[f64]) -> bool {
    let (nu, nr, n) = (l.dims.nu, l.dims.n_rows, l.dims.horizon);
    let stages: Vec<usize> = match t {
        Some(t) => vec![t],
        None => (0..n).collect(),
    };
    stages.into_iter().all(|t| {
        let tight = |table: &[f64], w: usize, i: usize| table[t * w + i];
        let boxed = (0..nu).all(|i| {
            let c = l.tube.as_ref().map_or(0.0, |b| tight(&b.inputs, nu, i));
            u[i] >= l.u_lower[i] + c && u[i] <= l.u_upper[i] - c
        });
        let rows = (0..nr).all(|r| {
            let c = l.tube.as_ref().map_or(0.0, |b| tight(&b.rows, nr, r));
            let v: f64 = (0..nu).map(|i| l.input_rows[r * nu + i] * u[i]).sum();
            v + c <= l.input_rows_rhs[r]
        });
        boxed && rows
    })
}

/// Whether state `x` passes stage `t`'s safe-set check of the runtime's
/// verification: `g_i ≥ 0`, with a tube `g_i − Σ_l ē_{t,l} |∂_l g_i| − κ_t ≥ 0`.
pub fn state_passes(model: &impl Model, l: &Lowered, t: usize, x: &[f64]) -> bool {
    let (nx, ns) = (l.dims.nx, l.dims.n_safe);
    let mut g = vec![0.0; ns];
    model.safe_values(x, &mut g);
    let Some(b) = &l.tube else {
        return g.iter().all(|v| *v >= 0.0);
    };
    let mut grad = vec![0.0; nx];
    (0..ns).all(|i| {
        model.safe_gradient(i, x, &mut grad);
        let e = &b.state[t * nx..(t + 1) * nx];
        let spread: f64 = e.iter().zip(&grad).map(|(e, g)| e * g.abs()).sum();
        g[i] - spread - b.safe[t * ns + i] >= 0.0
    })
}

/// `(x − y)ᵀ P (x − y)`.
pub fn form(p: &[f64], x: &[f64], y: &[f64]) -> f64 {
    let n = x.len();
    (0..n)
        .map(|a| (x[a] - y[a]) * (0..n).map(|b| p[a * n + b] * (x[b] - y[b])).sum::<f64>())
        .sum()
}

/// Rolls island `j`'s launch plan, corrected by `K_j`, out from `x0` on the
/// nominal model and checks what the runtime would verify with `checks`'s
/// tube (the spec's own, or an altered one): every input at its stage,
/// every state at its stage, and the last in `C_k`. The first failure.
pub fn launch_passes(
    model: &impl Model,
    checks: &Lowered,
    j: usize,
    k: usize,
    plan: &EdgePlan,
    x0: &[f64],
) -> Result<(), String> {
    let (nx, nu, n) = (checks.dims.nx, checks.dims.nu, checks.dims.horizon);
    let set = &checks.sets[j];
    let mut x = x0.to_vec();
    for t in 0..n {
        let (xp, up) = (
            &plan.states[t * nx..(t + 1) * nx],
            &plan.inputs[t * nu..(t + 1) * nu],
        );
        let u = corrected(&set.k, up, &x, xp);
        if !inputs_pass(checks, Some(t), &u) {
            return Err(format!("stage {t}: input {u:?} fails its check"));
        }
        let mut next = vec![0.0; nx];
        model.step(&x, &u, &mut next);
        x = next;
        if !state_passes(model, checks, t + 1, &x) {
            return Err(format!("stage {}: unsafe", t + 1));
        }
    }
    let h = model.h(k, &x);
    if h >= 0.0 {
        Ok(())
    } else {
        Err(format!("ends outside, h = {h}"))
    }
}

/// A law about a reference: `u = ū + K (x − x̄)`, `K` row-major.
pub fn corrected(k: &[f64], u_ref: &[f64], x: &[f64], x_ref: &[f64]) -> Vec<f64> {
    let nx = x.len();
    (0..u_ref.len())
        .map(|r| {
            u_ref[r]
                + (0..nx)
                    .map(|q| k[r * nx + q] * (x[q] - x_ref[q]))
                    .sum::<f64>()
        })
        .collect()
}
