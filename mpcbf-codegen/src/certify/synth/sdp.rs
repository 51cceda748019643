//! A small conic program builder, `minimize cᵀx` subject to affine
//! expressions lying in cones, and its translation to Clarabel's form
//! `A x + s = b, s ∈ K`.
// Without the `solver` feature nothing hands a program to Clarabel, so
// what only the solve reads goes unread.
#![cfg_attr(not(feature = "solver"), allow(dead_code))]

use super::affine::{AffMat, Affine};

/// A cone constraint on a list of affine expressions.
#[derive(Debug, Clone)]
pub enum Constraint {
    /// Every expression is zero.
    Zero(Vec<Affine>),
    /// Every expression is non-negative.
    Nonneg(Vec<Affine>),
    /// The symmetric matrix is positive semidefinite.
    Psd(AffMat),
    /// `(x, y, z)` with `y·exp(x/y) <= z`.
    Exp([Affine; 3]),
}

/// A conic program under construction.
#[derive(Debug, Clone, Default)]
pub struct Program {
    /// Number of scalar variables.
    pub nvars: usize,
    /// The linear objective, minimized.
    pub objective: Vec<(usize, f64)>,
    /// The constraints in order.
    pub constraints: Vec<Constraint>,
}

/// How a solve ended. No answer is trusted: each is only a candidate for
/// independent verification.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Solved to the requested accuracy.
    Solved(Vec<f64>),
    /// Solved to reduced accuracy (Clarabel's `AlmostSolved`): still a
    /// candidate, since verification decides, but not a reason to go on
    /// refining.
    Inaccurate(Vec<f64>),
    /// Proven infeasible.
    Infeasible,
    /// Anything else: inaccurate, iteration limit, numerical trouble.
    Failed(String),
}

impl Program {
    /// A fresh scalar variable.
    pub fn scalar(&mut self) -> usize {
        self.nvars += 1;
        self.nvars - 1
    }

    /// A symmetric n×n matrix variable (n(n+1)/2 scalars).
    pub fn symmetric(&mut self, n: usize) -> AffMat {
        let mut m = AffMat::zeros(n, n);
        for j in 0..n {
            for i in 0..=j {
                let v = Affine::var(self.scalar());
                *m.at_mut(i, j) = v.clone();
                *m.at_mut(j, i) = v;
            }
        }
        m
    }

    /// A general r×c matrix variable.
    pub fn matrix(&mut self, r: usize, c: usize) -> AffMat {
        let mut m = AffMat::zeros(r, c);
        for i in 0..r {
            for j in 0..c {
                *m.at_mut(i, j) = Affine::var(self.scalar());
            }
        }
        m
    }

    /// Adds a constraint.
    pub fn push(&mut self, c: Constraint) {
        self.constraints.push(c);
    }

    /// Adds scalars `t_i` with `Σ t_i <= log det(X)` for a symmetric matrix
    /// expression `X` and returns them; maximizing their sum maximizes the
    /// volume. Uses the standard construction
    /// `[[X, Z], [Zᵀ, diag(Z)]] ⪰ 0` with `Z` lower triangular and
    /// `t_i <= log Z_ii` through exponential cones.
    pub fn log_det(&mut self, x: &AffMat) -> Vec<usize> {
        let n = x.rows;
        let mut z = AffMat::zeros(n, n);
        for j in 0..n {
            for i in j..n {
                *z.at_mut(i, j) = Affine::var(self.scalar());
            }
        }
        let mut dz = AffMat::zeros(n, n);
        for i in 0..n {
            *dz.at_mut(i, i) = z.at(i, i).clone();
        }
        self.push(Constraint::Psd(AffMat::blocks(&[
            vec![x, &z],
            vec![&z.transpose(), &dz],
        ])));
        (0..n)
            .map(|i| {
                let ti = self.scalar();
                self.push(Constraint::Exp([
                    Affine::var(ti),
                    Affine::constant(1.0),
                    z.at(i, i).clone(),
                ]));
                ti
            })
            .collect()
    }
}

/// Packs a symmetric matrix the way Clarabel's PSD triangle cone expects:
/// the upper triangle column by column, off-diagonal entries times √2.
pub fn svec(m: &AffMat) -> Vec<Affine> {
    let mut out = Vec::with_capacity(m.rows * (m.rows + 1) / 2);
    for j in 0..m.cols {
        for i in 0..=j {
            if i == j {
                out.push(m.at(i, j).clone());
            } else {
                let mut a = Affine::default();
                // Average the two halves so a slightly asymmetric
                // expression is read as its symmetric part.
                a.add_scaled(m.at(i, j), std::f64::consts::FRAC_1_SQRT_2);
                a.add_scaled(m.at(j, i), std::f64::consts::FRAC_1_SQRT_2);
                out.push(a);
            }
        }
    }
    out
}

/// Clarabel calls these through the `blas-sys`/`lapack-sys` declarations,
/// which name no library. Referencing them from here puts mpcbf-lapack's
/// objects in the link whatever order the linker meets the archives in.
#[cfg(all(feature = "solver", not(feature = "openblas")))]
#[used]
static PROVIDER: Provider = Provider([
    mpcbf_lapack::dgemm_ as *const (),
    mpcbf_lapack::dgemv_ as *const (),
    mpcbf_lapack::dsymv_ as *const (),
    mpcbf_lapack::dsyrk_ as *const (),
    mpcbf_lapack::dsyr2k_ as *const (),
    mpcbf_lapack::dpotrf_ as *const (),
    mpcbf_lapack::dpotrs_ as *const (),
    mpcbf_lapack::dgesv_ as *const (),
    mpcbf_lapack::dsyevr_ as *const (),
    mpcbf_lapack::dgesdd_ as *const (),
    mpcbf_lapack::dgesvd_ as *const (),
]);

#[cfg(all(feature = "solver", not(feature = "openblas")))]
struct Provider(#[allow(dead_code)] [*const (); 11]);

// SAFETY: the addresses are only kept, never called through.
#[cfg(all(feature = "solver", not(feature = "openblas")))]
unsafe impl Sync for Provider {}

#[cfg(feature = "solver")]
mod clarabel_backend {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
    };

    use super::*;

    impl Program {
        /// Solves with Clarabel. Only `SolverStatus::Solved` counts as
        /// solved; `AlmostSolved` and the other inaccurate statuses are
        /// failures, because nothing downstream trusts solver tolerances.
        pub fn solve(&self) -> Outcome {
            let mut rows: Vec<&Affine> = Vec::new();
            let mut cones = Vec::new();
            let mut packed: Vec<Vec<Affine>> = Vec::new();
            for c in &self.constraints {
                match c {
                    Constraint::Psd(m) => packed.push(svec(m)),
                    _ => packed.push(Vec::new()),
                }
            }
            for (c, p) in self.constraints.iter().zip(&packed) {
                match c {
                    Constraint::Zero(v) => {
                        rows.extend(v.iter());
                        cones.push(SupportedConeT::ZeroConeT(v.len()));
                    }
                    Constraint::Nonneg(v) => {
                        rows.extend(v.iter());
                        cones.push(SupportedConeT::NonnegativeConeT(v.len()));
                    }
                    Constraint::Psd(m) => {
                        rows.extend(p.iter());
                        cones.push(SupportedConeT::PSDTriangleConeT(m.rows));
                    }
                    Constraint::Exp(v) => {
                        rows.extend(v.iter());
                        cones.push(SupportedConeT::ExponentialConeT());
                    }
                }
            }
            // s = b − A x must equal the expression const + Σ coeff·x.
            let m = rows.len();
            let mut triplets: Vec<(usize, usize, f64)> = Vec::new();
            let mut b = vec![0.0; m];
            for (r, e) in rows.iter().enumerate() {
                b[r] = e.constant;
                for (&k, &v) in &e.terms {
                    if v != 0.0 {
                        triplets.push((r, k, -v));
                    }
                }
            }
            let a = csc(m, self.nvars, triplets);
            let p = CscMatrix::zeros((self.nvars, self.nvars));
            let mut q = vec![0.0; self.nvars];
            for &(k, v) in &self.objective {
                q[k] += v;
            }
            let settings = DefaultSettings {
                verbose: false,
                max_iter: 400,
                ..DefaultSettings::default()
            };
            let mut solver = match DefaultSolver::new(&p, &q, &a, &b, &cones, settings) {
                Ok(s) => s,
                Err(e) => {
                    return Outcome::Failed(format!("the solver rejected the problem: {e:?}"));
                }
            };
            solver.solve();
            match solver.solution.status {
                SolverStatus::Solved => Outcome::Solved(solver.solution.x.clone()),
                SolverStatus::AlmostSolved => Outcome::Inaccurate(solver.solution.x.clone()),
                SolverStatus::PrimalInfeasible => Outcome::Infeasible,
                other => Outcome::Failed(format!("solver status {other:?}")),
            }
        }
    }

    fn csc(m: usize, n: usize, mut t: Vec<(usize, usize, f64)>) -> CscMatrix<f64> {
        t.sort_by_key(|&(r, c, _)| (c, r));
        let mut colptr = vec![0usize; n + 1];
        let mut rowval = Vec::with_capacity(t.len());
        let mut nzval = Vec::with_capacity(t.len());
        let mut last: Option<(usize, usize)> = None;
        for (r, c, v) in t {
            if last == Some((r, c)) {
                *nzval.last_mut().expect("a previous entry exists") += v;
                continue;
            }
            rowval.push(r);
            nzval.push(v);
            colptr[c + 1] += 1;
            last = Some((r, c));
        }
        for j in 0..n {
            colptr[j + 1] += colptr[j];
        }
        CscMatrix::new(m, n, colptr, rowval, nzval)
    }
}

#[cfg(not(feature = "solver"))]
impl Program {
    /// Without the `solver` feature there is no SDP solver.
    pub fn solve(&self) -> Outcome {
        Outcome::Failed("mpcbf-codegen was built without the `solver` feature".into())
    }
}
