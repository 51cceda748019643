//! The interpreted model: the runtime's `Model` built at run time from a
//! problem and its verified certificate, for the CLI and tests. Generated
//! crates implement the same trait with constants; equivalence tests hold
//! the two together.

use mpcbf_dsl::{Polynomial, Problem};
use mpcbf_runtime::{Cost, Dims, Model, SafeKind, TerminalSet};
use nalgebra::DMatrix;

use crate::certificate::{Certificate, Verified};

/// A polynomial flattened for fast evaluation: coefficients and, per term,
/// the exponent of every variable, contiguous.
#[derive(Debug, Clone)]
struct Flat {
    n: usize,
    coeffs: Vec<f64>,
    exps: Vec<u8>,
}

impl Flat {
    fn new(p: &Polynomial) -> Self {
        let n = p.nvars();
        let mut coeffs = Vec::new();
        let mut exps = Vec::new();
        for (m, c) in p.terms() {
            coeffs.push(c);
            // Degrees are at most 4 (validation), so u8 always fits.
            exps.extend(m.0.iter().map(|e| *e as u8));
        }
        Flat { n, coeffs, exps }
    }

    fn eval(&self, x: &[f64]) -> f64 {
        let mut acc = 0.0;
        for (t, c) in self.coeffs.iter().enumerate() {
            let mut v = *c;
            for (i, &e) in self.exps[t * self.n..(t + 1) * self.n].iter().enumerate() {
                for _ in 0..e {
                    v *= x[i];
                }
            }
            acc += v;
        }
        acc
    }
}

/// A `Model` backed by heap data.
#[derive(Debug, Clone)]
pub struct Interpreted {
    dims: Dims,
    a: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    rows: Vec<f64>,
    rhs: Vec<f64>,
    safe: Vec<Flat>,
    grad: Vec<Vec<Flat>>,
    hess: Vec<Vec<Flat>>,
    kinds: Vec<SafeKind>,
    sets: Vec<[Vec<f64>; 4]>,
    cost: [Vec<f64>; 6],
}

fn flat(m: &DMatrix<f64>) -> Vec<f64> {
    m.row_iter()
        .flat_map(|r| r.iter().copied().collect::<Vec<_>>())
        .collect()
}

/// How the online problem should treat `g ≥ 0`: exactly when `g` is
/// concave, by tangent halfspaces (an inner approximation) when it is
/// convex. Quadratics are classified by the eigenvalues of their Hessian;
/// higher degrees only when every term of degree ≥ 2 is an even power of a
/// single variable with one sign (a separable superellipse-like `g`).
pub fn classify(g: &Polynomial) -> SafeKind {
    let n = g.nvars();
    if g.degree() <= 2 {
        let h = DMatrix::from_fn(n, n, |i, j| {
            g.derivative(i).derivative(j).eval(&vec![0.0; n])
        });
        let (lo, hi) = (
            crate::synth_linalg::min_eig(&h),
            crate::synth_linalg::max_eig(&h),
        );
        return if hi <= 0.0 {
            SafeKind::Concave
        } else if lo >= 0.0 {
            SafeKind::Convex
        } else {
            SafeKind::Other
        };
    }
    let mut sign = 0.0f64;
    for (m, c) in g.terms() {
        if m.degree() < 2 {
            continue;
        }
        let vars = m.0.iter().filter(|e| **e > 0).count();
        if vars != 1 || m.degree() % 2 != 0 {
            return SafeKind::Other;
        }
        if sign == 0.0 {
            sign = c.signum();
        } else if sign != c.signum() {
            return SafeKind::Other;
        }
    }
    if sign < 0.0 {
        SafeKind::Concave
    } else {
        SafeKind::Convex
    }
}

impl Interpreted {
    /// Builds the model from a problem and its verified certificate.
    pub fn new(p: &Problem, cert: &Verified<Certificate>) -> Self {
        let n = p.n();
        let safe: Vec<Polynomial> = p.safe_set.iter().map(|c| c.g.clone()).collect();
        let grad: Vec<Vec<Polynomial>> = safe
            .iter()
            .map(|g| (0..n).map(|i| g.derivative(i)).collect())
            .collect();
        let hess: Vec<Vec<Polynomial>> = grad
            .iter()
            .map(|gr| {
                gr.iter()
                    .flat_map(|d| (0..n).map(move |j| d.derivative(j)))
                    .collect()
            })
            .collect();
        let kinds = safe.iter().map(classify).collect();
        let safe = safe.iter().map(Flat::new).collect();
        let grad: Vec<Vec<Flat>> = grad
            .iter()
            .map(|g| g.iter().map(Flat::new).collect())
            .collect();
        let hess = hess
            .iter()
            .map(|h| h.iter().map(Flat::new).collect())
            .collect();
        let sets = cert
            .get()
            .sets
            .iter()
            .map(|s| {
                [
                    s.center.clone(),
                    s.input.clone(),
                    flat(&s.x_inv),
                    flat(&s.k),
                ]
            })
            .collect();
        let w = &p.mpc.weights;
        Interpreted {
            dims: Dims {
                nx: n,
                nu: p.m(),
                horizon: p.mpc.horizon,
                n_safe: p.safe_set.len(),
                n_rows: p.input_rows.len(),
                n_sets: cert.get().sets.len(),
            },
            a: flat(&p.discrete.a),
            b: flat(&p.discrete.b),
            c: p.discrete.c.clone(),
            lo: p.u_lower(),
            hi: p.u_upper(),
            rows: p.input_rows.iter().flat_map(|r| r.coeffs.clone()).collect(),
            rhs: p.input_rows.iter().map(|r| r.upper).collect(),
            safe,
            grad,
            hess,
            kinds,
            sets,
            cost: [
                flat(&w.state),
                flat(&w.input),
                flat(&w.rate),
                flat(&w.terminal),
                p.mpc.goal.clone(),
                p.mpc.goal_input.clone(),
            ],
        }
    }
}

impl Interpreted {
    /// The same model planning over another horizon (the baselines of
    /// `mpcbf_codegen::sim`).
    pub fn with_horizon(mut self, horizon: usize) -> Self {
        self.dims.horizon = horizon;
        self
    }
}

impl Model for Interpreted {
    fn dims(&self) -> Dims {
        self.dims
    }
    fn a(&self) -> &[f64] {
        &self.a
    }
    fn b(&self) -> &[f64] {
        &self.b
    }
    fn c(&self) -> &[f64] {
        &self.c
    }
    fn u_lower(&self) -> &[f64] {
        &self.lo
    }
    fn u_upper(&self) -> &[f64] {
        &self.hi
    }
    fn rows(&self) -> &[f64] {
        &self.rows
    }
    fn rows_rhs(&self) -> &[f64] {
        &self.rhs
    }
    fn safe_kind(&self, i: usize) -> SafeKind {
        self.kinds[i]
    }
    fn safe_values(&self, x: &[f64], g: &mut [f64]) {
        for (gi, p) in g.iter_mut().zip(&self.safe) {
            *gi = p.eval(x);
        }
    }
    fn safe_gradient(&self, i: usize, x: &[f64], grad: &mut [f64]) {
        for (o, p) in grad.iter_mut().zip(&self.grad[i]) {
            *o = p.eval(x);
        }
    }
    fn safe_hessian(&self, i: usize, x: &[f64], hess: &mut [f64]) {
        for (o, p) in hess.iter_mut().zip(&self.hess[i]) {
            *o = p.eval(x);
        }
    }
    fn safe_hessian_constant(&self, i: usize) -> bool {
        self.hess[i]
            .iter()
            .all(|h| h.coeffs.len() <= 1 && h.exps.iter().all(|e| *e == 0))
    }
    fn terminal(&self, j: usize) -> TerminalSet<'_> {
        let s = &self.sets[j];
        TerminalSet {
            center: &s[0],
            input: &s[1],
            p: &s[2],
            k: &s[3],
        }
    }
    fn cost(&self) -> Cost<'_> {
        let c = &self.cost;
        Cost {
            q: &c[0],
            r: &c[1],
            s: &c[2],
            p: &c[3],
            goal: &c[4],
            goal_input: &c[5],
        }
    }
}
