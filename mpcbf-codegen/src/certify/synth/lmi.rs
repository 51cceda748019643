//! The semidefinite program of one shape step: maximize `log det X` over
//! `X ≻ 0` and `Y = K X` subject to invariance, the input bounds and the
//! safe set, with the safe-set treatment chosen by [`Containment`].

use nalgebra::{DMatrix, DVector};

use super::affine::{AffMat, Affine};
use super::polynomial_lmi::{self, PolyStep};
use super::sdp::{Constraint, Program};
use crate::certify::certificate::Invariance;
use crate::certify::quadratic::Quadratic;
use mpcbf_dsl::Monomial;

/// How one safe-set constraint enters a shape step.
#[derive(Debug, Clone)]
pub enum Containment {
    /// `c − 2 sqrt(bᵀ X b) ≥ 0`, i.e. `4 bᵀ X b ≤ c²`: exact and linear.
    Halfspace {
        /// Half the linear part.
        b: DVector<f64>,
        /// The value at the center.
        c: f64,
    },
    /// `X ⪯ ρ² I`: the set stays in the ball of radius `ρ` that lies inside
    /// the constraint (an inner approximation).
    Ball {
        /// The ball's radius.
        radius: f64,
    },
    /// The exact S-lemma condition with fixed multiplier `λ`, written in `X`
    /// (`[[XQX + λX, Xb], [bᵀX, c − λ]] ⪰ 0`). The convex part `X Q₊ X` is
    /// replaced by its tangent at `X_k`, a lower bound, so the step is an
    /// inner approximation that is exact at `X_k`; the concave part
    /// `−X Q₋ X` enters exactly through a Schur complement.
    SLemma {
        /// The constraint.
        quad: Quadratic,
        /// The fixed multiplier.
        lambda: f64,
        /// The shape the convex part is linearized at.
        x_k: DMatrix<f64>,
    },
}

/// The data of one shape step.
pub struct Step<'a> {
    /// The model the invariance condition is written for.
    pub a: &'a DMatrix<f64>,
    /// Its input matrix.
    pub b: &'a DMatrix<f64>,
    /// Discrete or continuous time.
    pub invariance: Invariance,
    /// The contraction margin `ε` of the discrete condition.
    pub epsilon: f64,
    /// Per input: the room `min(hi − ū, ū − lo)`; zero forces `K_i = 0`.
    pub input_room: &'a [f64],
    /// Polytopic rows `(a, room)`.
    pub rows: &'a [(DVector<f64>, f64)],
    /// Safe-set constraints.
    pub containment: &'a [Containment],
    /// With a disturbance: the robust conditions (docs/robust.md).
    pub robust: Option<&'a RobustLmi>,
    /// With polynomial dynamics: the polynomial conditions that replace
    /// invariance (and, for a polynomial feedback, the input bounds).
    pub poly: Option<&'a PolyStep>,
}

/// The robust conditions of one shape step, for a fixed contraction `λ`
/// and inflation `s`: `‖A_cl‖_P ≤ λ` (replacing the `1 − ε` contraction),
/// `‖v‖_P ≤ 1 − λ` for every vertex `v = r + w` of `W`, `‖v‖_P ≤ (1 −
/// λ)/λ` for every vertex of `Φ^{N−1} W` (then `‖A_cl v‖_P ≤ 1 − λ`), and
/// `‖e‖_P ≤ s` for every vertex of the last error box. Each is a 2×2-block
/// LMI in `X`. Verification checks the exact conditions these imply.
#[derive(Debug, Clone)]
pub struct RobustLmi {
    /// `λ`.
    pub lambda: f64,
    /// The vertices `r + w` of the disturbance.
    pub disturbance: Vec<DVector<f64>>,
    /// The vertices of `Φ^{N−1} W`.
    pub terminal: Vec<DVector<f64>>,
    /// The vertices of the last error box `B_N`.
    pub last_box: Vec<DVector<f64>>,
    /// `s`.
    pub inflation: f64,
}

/// `vᵀ X⁻¹ v ≤ t²` as `[[t², vᵀ], [v, X]] ⪰ 0`.
fn norm_lmi(pr: &mut Program, x: &AffMat, v: &DVector<f64>, t: f64) {
    let n = v.len();
    let t2 = AffMat::constant(&DMatrix::from_element(1, 1, t * t));
    let col = AffMat::constant(&DMatrix::from_column_slice(n, 1, v.as_slice()));
    pr.push(Constraint::Psd(AffMat::blocks(&[
        vec![&t2, &col.transpose()],
        vec![&col, x],
    ])));
}

/// The program and where its matrices live in the solution vector.
pub struct Built {
    /// The program.
    pub program: Program,
    /// `X`.
    pub x: AffMat,
    /// `Y = K X`; for a polynomial feedback, `Y(0)`.
    pub y: AffMat,
    /// The higher terms `Y_β` of a polynomial feedback.
    pub higher: Vec<(Monomial, AffMat)>,
}

fn sym_part(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

/// Splits a symmetric matrix into `Q₊ − W Wᵀ` with `Q₊ ⪰ 0`: by its
/// eigenvalues, or, if their iteration does not converge, by a diagonal
/// shift. Either split only shapes a candidate that verification decides,
/// so the shift's looser `Q₊` costs conservatism, never soundness.
///
/// The eigen-iteration has a cap: nalgebra's `SymmetricEigen::new` has
/// none, and its Schur sibling once never returned on a matrix of huge
/// entries (`mpcbf_dsl::linalg`). Within the cap it is `new`'s iteration,
/// to the bit.
fn split(q: &DMatrix<f64>) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = q.nrows();
    let sym = sym_part(q);
    let Some(e) = nalgebra::SymmetricEigen::try_new(sym.clone(), f64::EPSILON, 10_000) else {
        return shift_split(&sym);
    };
    let mut plus = DMatrix::zeros(n, n);
    let mut w_cols = Vec::new();
    for (k, &l) in e.eigenvalues.iter().enumerate() {
        let v = e.eigenvectors.column(k);
        if l > 0.0 {
            plus += v * v.transpose() * l;
        } else if l < 0.0 {
            w_cols.push(v * (-l).sqrt());
        }
    }
    let w = if w_cols.is_empty() {
        DMatrix::zeros(n, 0)
    } else {
        DMatrix::from_columns(&w_cols)
    };
    (plus, w)
}

/// `Q = (Q + σI) − (√σ I)(√σ I)ᵀ` with `σ` the Gershgorin bound of `Q`'s
/// most negative eigenvalue, so that `Q + σI ⪰ 0`.
fn shift_split(sym: &DMatrix<f64>) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = sym.nrows();
    let sigma = (0..n)
        .map(|i| {
            let off: f64 = (0..n).filter(|&j| j != i).map(|j| sym[(i, j)].abs()).sum();
            off - sym[(i, i)]
        })
        .fold(0.0, f64::max);
    if sigma == 0.0 {
        return (sym.clone(), DMatrix::zeros(n, 0));
    }
    (
        sym + DMatrix::identity(n, n) * sigma,
        DMatrix::identity(n, n) * sigma.sqrt(),
    )
}

/// Builds the program of one step.
pub fn build(step: &Step<'_>) -> Built {
    let n = step.a.nrows();
    let m = step.b.ncols();
    let mut pr = Program::default();
    let x = pr.symmetric(n);
    let y = pr.matrix(m, n);
    let ts = pr.log_det(&x);
    pr.objective = ts.iter().map(|&t| (t, -1.0)).collect();

    let ax_by = x.left_mul(step.a).add(&y.left_mul(step.b));
    let higher = match step.poly {
        Some(p) => polynomial_lmi::constrain(&mut pr, &x, &y, p, step.input_room, step.rows),
        None => Vec::new(),
    };
    let linear_inputs = step.poly.is_none_or(|p| p.degree == 0);
    match step.invariance {
        _ if step.poly.is_some() => {}
        Invariance::Discrete => {
            // [[(1−ε) X, (AX + BY)ᵀ], [AX + BY, X]] ⪰ 0
            // ⇔ (A + BK)ᵀ X⁻¹ (A + BK) ⪯ (1 − ε) X⁻¹; with a disturbance
            // the factor is λ².
            let factor = match step.robust {
                Some(r) => r.lambda * r.lambda,
                None => 1.0 - step.epsilon,
            };
            let top = x.scale(factor);
            pr.push(Constraint::Psd(AffMat::blocks(&[
                vec![&top, &ax_by.transpose()],
                vec![&ax_by, &x],
            ])));
        }
        Invariance::Continuous => {
            // −(AX + XAᵀ + BY + YᵀBᵀ) ⪰ 0.
            let lyap = ax_by.add(&ax_by.transpose()).scale(-1.0);
            pr.push(Constraint::Psd(lyap));
        }
    }

    // Inputs: [[room², Y_i], [Y_iᵀ, X]] ⪰ 0, or Y_i = 0 without room.
    let row_of = |mat: &AffMat, coeffs: &DVector<f64>| -> AffMat {
        let c = DMatrix::from_row_slice(1, coeffs.len(), coeffs.as_slice());
        mat.left_mul(&c)
    };
    for (i, &room) in step.input_room.iter().enumerate().filter(|_| linear_inputs) {
        let mut e = DVector::zeros(m);
        e[i] = 1.0;
        let yi = row_of(&y, &e);
        input_lmi(&mut pr, &x, &yi, room);
    }
    for (a, room) in step.rows.iter().filter(|_| linear_inputs) {
        input_lmi(&mut pr, &x, &row_of(&y, a), *room);
    }

    if let Some(r) = step.robust {
        let (l, s) = (r.lambda, r.inflation);
        for v in &r.disturbance {
            norm_lmi(&mut pr, &x, v, 1.0 - l);
        }
        for v in &r.terminal {
            norm_lmi(&mut pr, &x, v, (1.0 - l) / l);
        }
        for v in &r.last_box {
            norm_lmi(&mut pr, &x, v, s);
        }
    }

    for c in step.containment {
        match c {
            Containment::Halfspace { b, c } => {
                // c² − 4 bᵀ X b ≥ 0
                let bx = x.left_mul(&DMatrix::from_row_slice(1, n, b.as_slice()));
                let bxb = bx.right_mul(&DMatrix::from_column_slice(n, 1, b.as_slice()));
                let mut e = Affine::constant(c * c);
                e.add_scaled(bxb.at(0, 0), -4.0);
                pr.push(Constraint::Nonneg(vec![e]));
            }
            Containment::Ball { radius } => {
                let r2 = AffMat::constant(&(DMatrix::identity(n, n) * (radius * radius)));
                pr.push(Constraint::Psd(r2.add(&x.scale(-1.0))));
            }
            Containment::SLemma { quad, lambda, x_k } => {
                let (qp, w) = split(&quad.q);
                // Tangent of X Q₊ X at X_k: X_k Q₊ X + X Q₊ X_k − X_k Q₊ X_k.
                let lin = x
                    .left_mul(&(x_k * &qp))
                    .add(&x.right_mul(&(&qp * x_k)))
                    .add(&AffMat::constant(&(-(x_k * &qp * x_k))))
                    .add(&x.scale(*lambda));
                let xb = x.right_mul(&DMatrix::from_column_slice(n, 1, quad.b.as_slice()));
                let corner = AffMat::constant(&DMatrix::from_element(1, 1, quad.c - lambda));
                let r = w.ncols();
                if r == 0 {
                    pr.push(Constraint::Psd(AffMat::blocks(&[
                        vec![&lin, &xb],
                        vec![&xb.transpose(), &corner],
                    ])));
                } else {
                    let xw = x.right_mul(&w);
                    let zero_row = AffMat::zeros(1, r);
                    let eye = AffMat::constant(&DMatrix::identity(r, r));
                    pr.push(Constraint::Psd(AffMat::blocks(&[
                        vec![&lin, &xb, &xw],
                        vec![&xb.transpose(), &corner, &zero_row],
                        vec![&xw.transpose(), &zero_row.transpose(), &eye],
                    ])));
                }
            }
        }
    }
    Built {
        program: pr,
        x,
        y,
        higher,
    }
}

fn input_lmi(pr: &mut Program, x: &AffMat, yi: &AffMat, room: f64) {
    if room <= 0.0 {
        pr.push(Constraint::Zero(
            (0..yi.cols).map(|j| yi.at(0, j).clone()).collect(),
        ));
    } else {
        let r2 = AffMat::constant(&DMatrix::from_element(1, 1, room * room));
        pr.push(Constraint::Psd(AffMat::blocks(&[
            vec![&r2, yi],
            vec![&yi.transpose(), x],
        ])));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `Q₊ − WWᵀ` gives back `Q`, and `Q₊` is positive semidefinite, for
    /// both splits; tolerances relative to `max|qᵢⱼ|`.
    #[test]
    fn splits_give_back_the_matrix() {
        let q = DMatrix::from_row_slice(3, 3, &[2.0, -3.0, 0.5, -3.0, 1.0, 4.0, 0.5, 4.0, -2.0]);
        for (name, (plus, w)) in [("eigen", split(&q)), ("shift", shift_split(&q))] {
            let back = &plus - &w * w.transpose();
            assert!((back - &q).amax() <= 1e-12 * q.amax(), "{name}");
            let min = nalgebra::SymmetricEigen::new(plus.clone())
                .eigenvalues
                .min();
            assert!(min >= -1e-12 * q.amax(), "{name}: Q₊ has eigenvalue {min}");
            assert!(w.ncols() > 0, "{name}: Q is indefinite, so W is not empty");
        }
        // Entries near the largest float: the capped iteration ends.
        let (plus, w) = split(&(&q * 1e300));
        assert_eq!(plus.nrows(), 3);
        assert_eq!(w.nrows(), 3);
    }
}
