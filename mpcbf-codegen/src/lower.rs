//! Pass `lower`: a problem and its verified certificate as the data the
//! runtime's [`Model`](mpcbf_runtime::Model) serves, derived once.
//!
//! Assumes: a validated `Problem` and a `Verified` certificate of it.
//! Guarantees: a pure translation (no solver, no closed loop), row-major
//! matrices, coefficient tables whose evaluation order is fixed
//! ([`Table::eval`]), and constraint classes ([`classify`]).
//!
//! Both consumers read this and nothing else: `emit` writes it as constants
//! and unrolled code, and the interpreted model ([`crate::interp`]) evaluates it
//! directly. So the two cannot drift apart: a change to how a matrix is laid
//! out, a constraint classified or a polynomial ordered happens here, for
//! both. Matrices are row-major, as the runtime reads them.

use mpcbf_dsl::problem::Mode;
use mpcbf_dsl::{Polynomial, Problem};
use mpcbf_runtime::{Dims, Nonzeros, SafeKind};
use nalgebra::DMatrix;

use crate::certify::certificate::{Certificate, Invariance, SetFacts, Verified};
use crate::certify::linalg::{max_eig, min_eig};

/// Everything a controller for one spec is made of.
#[derive(Debug, Clone, PartialEq)]
pub struct Lowered {
    /// The system's name.
    pub name: String,
    /// SHA-256 of the spec.
    pub spec_sha256: String,
    /// The state names, in order.
    pub states: Vec<String>,
    /// The input names, in order.
    pub inputs: Vec<String>,
    /// How the model was discretized, in words (for documentation).
    pub discretization: String,
    /// The modes the spec runs in.
    pub modes: Vec<Mode>,
    /// The invariance condition synthesis imposed (documentation only:
    /// verification always checks the discretized model).
    pub invariance: Invariance,
    /// The dimensions, as the runtime's [`Dims`].
    pub dims: Dims,
    /// `A_d`, `nx × nx`.
    pub a_d: Vec<f64>,
    /// `B_d`, `nx × nu`.
    pub b_d: Vec<f64>,
    /// `c_d`.
    pub c_d: Vec<f64>,
    /// Lower input bounds.
    pub u_lower: Vec<f64>,
    /// Upper input bounds.
    pub u_upper: Vec<f64>,
    /// The polytopic input rows `G` of `G u ≤ w`, `n_rows × nu`.
    pub input_rows: Vec<f64>,
    /// Their right-hand sides `w`.
    pub input_rows_rhs: Vec<f64>,
    /// The safe-set constraints `g_i(x) ≥ 0`, in spec order.
    pub safe: Vec<SafeConstraint>,
    /// The certified terminal sets, in spec order.
    pub sets: Vec<TerminalData>,
    /// The stage and terminal costs.
    pub cost: CostData,
    /// With a declared disturbance: the tube (see `crate::certify::tube`).
    pub tube: Option<TubeData>,
    /// With polynomial dynamics: the map and its Jacobians. `a_d`, `b_d`
    /// and `c_d` are then the map's part of degree ≤ 1 about the origin.
    pub map: Option<MapData>,
    /// With continuous-time dynamics: the field `ẋ = f(x) + g(x) u` as the
    /// spec writes it, one table over `(x, u)` per state (the plant that
    /// `plant = continuous` certifies; the controller steps the map).
    pub field: Option<Vec<Table>>,
    /// The spec's scenarios, for the generated examples.
    pub scenarios: Vec<mpcbf_dsl::problem::Scenario>,
    /// The fixed point the goal names, if it names one.
    pub goal_fixed_point: Option<String>,
    /// The fixed points a controller may be sent to at run time, the
    /// goal's first (`mpc.goals`); empty when only `goal` is.
    pub goals: Vec<String>,
    /// The radius about a goal that counts as arrived (`mpc.goal_tolerance`).
    pub goal_tolerance: f64,
}

impl Lowered {
    /// The fixed point of terminal set `j`, for messages and docs (`?` for
    /// an index out of range).
    pub fn fixed_point(&self, j: usize) -> &str {
        self.sets.get(j).map_or("?", |s| s.fixed_point.as_str())
    }
}

/// A polynomial map `x⁺ = F(x, u)` as tables over the `nx + nu` variables
/// `(x, u)`, states first.
#[derive(Debug, Clone, PartialEq)]
pub struct MapData {
    /// `F_i`, one per state.
    pub step: Vec<Table>,
    /// `∂F_i/∂x_j`, row-major `nx × nx`.
    pub jac_x: Vec<Table>,
    /// `∂F_i/∂u_j`, row-major `nx × nu`.
    pub jac_u: Vec<Table>,
}

impl MapData {
    fn of(map: &mpcbf_dsl::problem::ControlAffine, n: usize, m: usize) -> MapData {
        // f_i(x) + Σ_j g_ij(x) u_j over (x, u).
        let lift = |p: &Polynomial, input: Option<usize>| {
            let mut out = Polynomial::zero(n + m);
            for (mono, c) in p.terms() {
                let mut e = mono.0.clone();
                e.resize(n + m, 0);
                if let Some(j) = input {
                    e[n + j] += 1;
                }
                out.add_term(mpcbf_dsl::Monomial(e), c);
            }
            out
        };
        let full: Vec<Polynomial> = (0..n)
            .map(|i| {
                let mut f = lift(&map.drift[i], None);
                for j in 0..m {
                    f = f.add(&lift(&map.input[i][j], Some(j)));
                }
                f
            })
            .collect();
        MapData {
            step: full.iter().map(Table::new).collect(),
            jac_x: full
                .iter()
                .flat_map(|f| (0..n).map(move |j| Table::new(&f.derivative(j))))
                .collect(),
            jac_u: full
                .iter()
                .flat_map(|f| (0..m).map(move |j| Table::new(&f.derivative(n + j))))
                .collect(),
        }
    }
}

/// The tube's tables as the runtime's [`mpcbf_runtime::Tube`] reads them,
/// flattened stage-major.
#[derive(Debug, Clone, PartialEq)]
pub struct TubeData {
    /// The disturbance's half-widths `m`, per state.
    pub half_width: Vec<f64>,
    /// `K_t`, `nu × nx`.
    pub gain: Vec<f64>,
    /// `ē_k`, `(N + 1) × nx`.
    pub state: Vec<f64>,
    /// `κ_k`, `(N + 1) × n_safe`.
    pub safe: Vec<f64>,
    /// `T_k` of the input bounds, `N × nu`.
    pub inputs: Vec<f64>,
    /// `T_k` of the input rows, `N × n_rows`.
    pub rows: Vec<f64>,
    /// With `plant = continuous`: the sampling bound's model gap (part of
    /// `half_width`) and segment bound (part of `state` from stage 1), per
    /// state.
    pub sampling: Option<(Vec<f64>, Vec<f64>)>,
}

impl TubeData {
    fn of(t: &crate::certify::tube::Tube) -> TubeData {
        TubeData {
            sampling: t.sampling.as_ref().map(|g| (g.model_gap(), g.segment())),
            half_width: t.half_width.clone(),
            gain: row_major(&t.gain),
            state: t.state.concat(),
            safe: t.safe.concat(),
            inputs: t.inputs.concat(),
            rows: t.rows.concat(),
        }
    }
}

/// One safe-set constraint with its derivatives and its class.
#[derive(Debug, Clone, PartialEq)]
pub struct SafeConstraint {
    /// The constraint as written.
    pub source: String,
    /// Its line in the spec.
    pub line: usize,
    /// `g_i`.
    pub g: Table,
    /// `∂g_i/∂x_k`, one per state.
    pub gradient: Vec<Table>,
    /// `∂²g_i/∂x_a∂x_b`, row-major `nx × nx`.
    pub hessian: Vec<Table>,
    /// How the online problem treats the constraint ([`classify`]).
    pub kind: SafeKind,
    /// Whether every Hessian entry is a constant.
    pub hessian_constant: bool,
}

/// One certified terminal set `C_j` and its local law.
#[derive(Debug, Clone, PartialEq)]
pub struct TerminalData {
    /// The fixed point's name.
    pub fixed_point: String,
    /// `x̄`.
    pub center: Vec<f64>,
    /// `ū`.
    pub input: Vec<f64>,
    /// `P = X⁻¹`, `nx × nx`: `h(x) = 1 − (x − x̄)ᵀ P (x − x̄)`.
    pub p: Vec<f64>,
    /// `K`, `nu × nx`: `u = ū + K (x − x̄)`.
    pub k: Vec<f64>,
    /// A polynomial law's terms of degree ≥ 2, one table per input over
    /// `δ = x − x̄`: `u = ū + K δ + law(δ)`.
    pub law: Option<Vec<Table>>,
    /// What verification measured of the set.
    pub facts: SetFacts,
}

/// The eq. 9 cost.
#[derive(Debug, Clone, PartialEq)]
pub struct CostData {
    /// Stage weight `Q` on `x − goal`.
    pub q: Vec<f64>,
    /// Stage weight `R` on `u − u_goal`.
    pub r: Vec<f64>,
    /// Rate weight `S` on `Δu`.
    pub s: Vec<f64>,
    /// Terminal weight `P` on `x_N − goal`.
    pub p: Vec<f64>,
    /// The goal state.
    pub goal: Vec<f64>,
    /// The goal's equilibrium input.
    pub goal_input: Vec<f64>,
}

/// A polynomial as a coefficient table: per term its coefficient and the
/// power of every variable, terms in graded order (constant first).
///
/// [`Table::eval`] defines the order of operations: each term is
/// `c · x_0 · … · x_0 · x_1 · …` left to right, and the terms are summed in
/// table order. Emitted code writes the same products in the same order,
/// which is what makes generated and interpreted controllers agree to the
/// bit.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    nvars: usize,
    coeffs: Vec<f64>,
    powers: Vec<u8>,
}

impl Table {
    /// The table of `p`. Degrees are capped (4 for safe sets, 3 for
    /// dynamics, 4 for a law) by validation and synthesis, so a power
    /// always fits a byte.
    pub fn new(p: &Polynomial) -> Self {
        let nvars = p.nvars();
        let mut coeffs = Vec::with_capacity(p.term_count());
        let mut powers = Vec::with_capacity(p.term_count() * nvars);
        for (m, c) in p.terms() {
            coeffs.push(c);
            powers.extend(m.0.iter().map(|e| u8::try_from(*e).unwrap_or(u8::MAX)));
        }
        Table {
            nvars,
            coeffs,
            powers,
        }
    }

    /// The terms: coefficient and the power of each variable.
    pub fn terms(&self) -> impl Iterator<Item = (f64, &[u8])> {
        self.coeffs
            .iter()
            .copied()
            .zip(self.powers.chunks(self.nvars.max(1)))
    }

    /// Whether the polynomial is a constant (or zero).
    pub fn is_constant(&self) -> bool {
        self.powers.iter().all(|e| *e == 0)
    }

    /// The value at `x` (`x` at least `nvars` long).
    pub fn eval(&self, x: &[f64]) -> f64 {
        self.eval_with(|i| x.get(i).copied().unwrap_or(f64::NAN))
    }

    /// The value where variable `i` is `var(i)`: the one order of
    /// operations every evaluation and the emitted code share.
    pub fn eval_with(&self, var: impl Fn(usize) -> f64) -> f64 {
        let mut acc = 0.0;
        for (c, powers) in self.terms() {
            let mut v = c;
            for (i, &e) in powers.iter().enumerate() {
                if e > 0 {
                    let xi = var(i);
                    for _ in 0..e {
                        v *= xi;
                    }
                }
            }
            acc += v;
        }
        acc
    }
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
        let (lo, hi) = (min_eig(&h), max_eig(&h));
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

/// A matrix's entries, row by row.
fn row_major(m: &DMatrix<f64>) -> Vec<f64> {
    m.row_iter()
        .flat_map(|r| r.iter().copied().collect::<Vec<_>>())
        .collect()
}

/// The runtime dimensions of a spec's controller with `n_sets` invariant
/// sets (one per fixed point once certified).
pub fn dims(p: &Problem, n_sets: usize) -> Dims {
    Dims {
        nx: p.n(),
        nu: p.m(),
        horizon: p.mpc.horizon,
        n_safe: p.safe_set.len(),
        n_rows: p.input_rows.len(),
        n_sets,
        nonlinear: p.polynomial.is_some(),
        rate: p.mpc.weights.rate.iter().any(|&v| v != 0.0),
    }
}

/// The structural nonzeros the worst-case budget counts the solver's work
/// by ([`mpcbf_runtime::budget_sparse`]): the states each safe-set `g_i`
/// depends on (a box row has one), and the nonzero entries of `A_d` and
/// `B_d` (all of them for polynomial dynamics, whose Jacobian changes).
pub fn nonzeros(p: &Problem) -> Nonzeros {
    let (n, m) = (p.n(), p.m());
    let count = |mat: &DMatrix<f64>| mat.iter().filter(|&&v| v != 0.0).count();
    let dense = p.polynomial.is_some();
    Nonzeros {
        safe_gradients: p
            .safe_set
            .iter()
            .map(|c| (0..n).filter(|&j| !c.g.derivative(j).is_zero()).count())
            .sum(),
        a: if dense { n * n } else { count(&p.discrete.a) },
        b: if dense { n * m } else { count(&p.discrete.b) },
        // The emitter writes the solver's products out for affine dynamics
        // (`emit::solver`).
        written: !dense,
    }
}

/// Lowers a problem and its verified certificate.
pub fn lower(p: &Problem, cert: &Verified<Certificate>) -> Lowered {
    let n = p.n();
    let safe = p
        .safe_set
        .iter()
        .map(|c| {
            let gradient: Vec<Polynomial> = (0..n).map(|i| c.g.derivative(i)).collect();
            let hessian: Vec<Table> = gradient
                .iter()
                .flat_map(|d| (0..n).map(move |j| Table::new(&d.derivative(j))))
                .collect();
            SafeConstraint {
                source: c.source.clone(),
                line: c.line,
                g: Table::new(&c.g),
                gradient: gradient.iter().map(Table::new).collect(),
                hessian_constant: hessian.iter().all(Table::is_constant),
                hessian,
                kind: classify(&c.g),
            }
        })
        .collect();
    let sets = cert
        .get()
        .sets
        .iter()
        .zip(cert.facts())
        .map(|(s, facts)| TerminalData {
            fixed_point: s.fixed_point.clone(),
            center: s.center.clone(),
            input: s.input.clone(),
            p: row_major(&s.x_inv),
            k: row_major(&s.k),
            law: s
                .law
                .as_ref()
                .map(|law| law.iter().map(Table::new).collect()),
            facts: facts.clone(),
        })
        .collect();
    let w = &p.mpc.weights;
    Lowered {
        name: p.name.clone(),
        spec_sha256: p.spec_sha256.clone(),
        states: p.states.clone(),
        inputs: p.inputs.clone(),
        discretization: p.discretization_text(),
        modes: p.mpc.modes.clone(),
        invariance: cert.get().invariance,
        dims: dims(p, cert.get().sets.len()),
        a_d: row_major(&p.discrete.a),
        b_d: row_major(&p.discrete.b),
        c_d: p.discrete.c.clone(),
        u_lower: p.u_lower(),
        u_upper: p.u_upper(),
        input_rows: p.input_rows.iter().flat_map(|r| r.coeffs.clone()).collect(),
        input_rows_rhs: p.input_rows.iter().map(|r| r.upper).collect(),
        safe,
        sets,
        cost: CostData {
            q: row_major(&w.state),
            r: row_major(&w.input),
            s: row_major(&w.rate),
            p: row_major(&w.terminal),
            goal: p.mpc.goal.clone(),
            goal_input: p.mpc.goal_input.clone(),
        },
        // The tube verification checked the sets against.
        tube: cert.tube().map(TubeData::of),
        map: p
            .polynomial
            .as_ref()
            .map(|poly| MapData::of(&poly.discrete, n, p.m())),
        field: continuous_field(p).map(|f| MapData::of(&f, n, p.m()).step),
        scenarios: p.scenarios.clone(),
        goal_fixed_point: p.mpc.goal_fixed_point.clone(),
        goals: p.mpc.goals.clone(),
        goal_tolerance: p.mpc.goal_tolerance,
    }
}

/// The continuous-time field the spec writes, as a control-affine
/// polynomial field: the polynomial dynamics as written, or `A x + c` and
/// `B` for matrix dynamics; `None` in discrete time.
fn continuous_field(p: &Problem) -> Option<mpcbf_dsl::problem::ControlAffine> {
    if p.dynamics.time != mpcbf_dsl::problem::Time::Continuous {
        return None;
    }
    if let Some(poly) = &p.polynomial {
        return Some(poly.written.clone());
    }
    let (n, m) = (p.n(), p.m());
    let a = &p.dynamics.model;
    Some(mpcbf_dsl::problem::ControlAffine {
        drift: (0..n)
            .map(|i| {
                (0..n).fold(Polynomial::constant(n, a.c[i]), |acc, j| {
                    acc.add(&Polynomial::var(n, j).scale(a.a[(i, j)]))
                })
            })
            .collect(),
        input: (0..n)
            .map(|i| {
                (0..m)
                    .map(|j| Polynomial::constant(n, a.b[(i, j)]))
                    .collect()
            })
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `x² − 2xy + 3`, built term by term.
    fn sample() -> Polynomial {
        let mut p = Polynomial::constant(2, 3.0);
        p.add_term(mpcbf_dsl::poly::Monomial(vec![2, 0]), 1.0);
        p.add_term(mpcbf_dsl::poly::Monomial(vec![1, 1]), -2.0);
        p
    }

    #[test]
    fn tables_evaluate_like_the_polynomial() {
        let p = sample();
        let t = Table::new(&p);
        for x in [[0.0, 0.0], [1.5, -0.25], [-3.0, 7.0]] {
            let exact = x[0] * x[0] - 2.0 * x[0] * x[1] + 3.0;
            // Products of a few small floats: rounding stays below 1e-14
            // relative.
            assert!(
                (t.eval(&x) - exact).abs() <= 1e-14 * (1.0 + exact.abs()),
                "at {x:?}"
            );
            assert!((t.eval(&x) - p.eval(&x)).abs() <= 1e-14 * (1.0 + exact.abs()));
        }
        assert!(!t.is_constant());
        assert!(Table::new(&p.derivative(0).derivative(1)).is_constant());
        assert!(Table::new(&Polynomial::zero(2)).is_constant());
    }

    #[test]
    fn quadratics_are_classified_by_their_hessian() {
        let mut disc = Polynomial::constant(2, 1.0);
        disc.add_term(mpcbf_dsl::poly::Monomial(vec![2, 0]), -1.0);
        disc.add_term(mpcbf_dsl::poly::Monomial(vec![0, 2]), -1.0);
        assert_eq!(classify(&disc), SafeKind::Concave);
        assert_eq!(classify(&disc.scale(-1.0)), SafeKind::Convex);
        let mut saddle = Polynomial::zero(2);
        saddle.add_term(mpcbf_dsl::poly::Monomial(vec![2, 0]), 1.0);
        saddle.add_term(mpcbf_dsl::poly::Monomial(vec![0, 2]), -1.0);
        assert_eq!(classify(&saddle), SafeKind::Other);
    }
}
