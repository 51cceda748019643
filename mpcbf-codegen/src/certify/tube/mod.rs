//! The tube of a spec with a `disturbance` section: how far the real state
//! can drift from a nominal plan under every disturbance sequence in `W`,
//! and the constraint tightening that makes plans robust (constraint
//! restriction, Chisci, Rossiter & Zappa 2001).
//!
//! Notation (docs/robust.md has the argument in full). The plant is
//! `x⁺ = A x + B u + c + w` with `|w_l| ≤ m_l`. A tube gain `K_t` gives
//! `Φ = A + B K_t`. The error of stage `k` of a plan made now lies in the
//! box `B_k` of half-widths
//!
//! ```text
//! ē_0 = 0,   ē_{k+1} = ē_k + |Φ^k| m          (|·| entrywise)
//! ```
//!
//! A safe-set row `g ≥ 0` of degree ≤ 2, with constant Hessian `H`, is
//! checked at stage `k` as
//!
//! ```text
//! g(z) − Σ_l ē_{k,l} |∂_l g(z)| − κ_k ≥ 0,   κ_k = ½ ē_kᵀ |H| ē_k,
//! ```
//!
//! which implies `g(z + e) ≥ 0` for every `e ∈ B_k`. An input bound or row
//! `aᵀu ≤ b` is checked at stage `k` as `aᵀv + T_k(a) ≤ b` with
//! `T_k(a) = Σ_{j<k} Σ_l |(aᵀ K_t Φ^j)_l| m_l`. Every number here is a
//! function of the problem alone, so verification, lowering and the
//! generated code all read the same tables.

pub mod linear;
pub mod nonlinear;

use mpcbf_dsl::Problem;
use mpcbf_dsl::problem::Plant;
use nalgebra::{DMatrix, DVector};

use crate::certify::interval::up;
use crate::certify::linalg::{lqr, spectral_radius};
use crate::certify::quadratic::Quadratic;
use crate::certify::sampling_gap::{self, NoGap, SamplingGap};

/// Generators beyond which the maximum of a norm over a box's vertices is
/// bounded by the triangle inequality instead of enumerated (2¹² vertices).
pub const MAX_ENUMERATED: usize = 12;

/// The tube of a problem with a disturbance.
#[derive(Debug, Clone, PartialEq)]
pub struct Tube {
    /// `m`: the half-widths of the disturbance's symmetric box.
    pub half_width: Vec<f64>,
    /// The part of `m` the `disturbance` section declares (zeros without
    /// one); the rest is the sampling gap.
    pub declared: Vec<f64>,
    /// `K_t`, m×n: zero when `A` is Schur stable, else the LQR gain of
    /// the spec's state and input weights.
    pub gain: DMatrix<f64>,
    /// `Φ = A + B K_t`.
    pub phi: DMatrix<f64>,
    /// `ē_k` for `k = 0 … N` (N + 1 rows of n).
    pub state: Vec<Vec<f64>>,
    /// `κ_k` per safe-set row, for `k = 0 … N` (N + 1 rows of n_safe).
    pub safe: Vec<Vec<f64>>,
    /// `T_k` per input bound (both sides are tightened alike), for
    /// `k = 0 … N − 1`.
    pub inputs: Vec<Vec<f64>>,
    /// `T_k` per polytopic input row, for `k = 0 … N − 1`.
    pub rows: Vec<Vec<f64>>,
    /// `Φ^{N−1} diag(m)`: the generators of the disturbance's effect on
    /// the last stage of a shifted plan (only the columns of nonzero `m`).
    pub terminal: DMatrix<f64>,
    /// Half-widths of a box that, added to the set `terminal` spans,
    /// covers the exact `Φ^{N−1} W` (the rounding of the f64 generators;
    /// zero for the nonlinear tube, whose generators are a rounded-up box).
    pub terminal_slack: Vec<f64>,
    /// `diag(ē_N)`: the generators of the last stage's error box
    /// (only the nonzero columns).
    pub last_box: DMatrix<f64>,
    /// `diag(m)` (only the nonzero columns): the disturbance itself.
    pub disturbance: DMatrix<f64>,
    /// With `plant = continuous`: the proven sampling bound, whose model
    /// gap is part of `m` and whose segment bound and motion widen the
    /// safe-set checks (`Tube::between_samples`).
    pub sampling: Option<SamplingGap>,
}

/// The parts of the disturbance box `W` (half-widths per state) and what
/// else widens the tube, so that a message can name the lever that moves
/// each: the box the spec declares (a smaller box), and with
/// `plant = continuous` the sampling gap's model share of `W` and the
/// segment bound that widens every stage's box (a smaller dt). `total` is
/// `W` itself (declared + gap, rounded up).
#[derive(Debug, Clone, PartialEq)]
pub struct Shares {
    /// What the `disturbance` section declares (zeros without one).
    pub declared: Vec<f64>,
    /// The sampling gap's model share of `W`.
    pub gap: Vec<f64>,
    /// How far the path between samples may leave the segment, added to
    /// every stage's box.
    pub segment: Vec<f64>,
    /// `W`.
    pub total: Vec<f64>,
}

impl Shares {
    /// The sampling gap's part of `W`, as a fraction of the sum of its
    /// half-widths (0 without a gap).
    pub fn gap_fraction(&self) -> f64 {
        let total: f64 = self.total.iter().sum();
        if total > 0.0 {
            (self.gap.iter().sum::<f64>() / total).min(1.0)
        } else {
            0.0
        }
    }
}

/// Why a tube could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TubeError {
    /// The open loop is not Schur stable and the LQR iteration failed.
    #[error(
        "the model is not Schur stable and no stabilizing tube gain was found (the LQR iteration on the spec's weights did not converge)"
    )]
    NoGain,
    /// A safe-set row has degree above 2 (validation refuses these).
    #[error("safe-set constraint `{0}` has degree above 2, which the tube does not cover")]
    Degree(String),
    /// Polynomial dynamics: no box around the safe set was found from its
    /// constraints, so the Jacobian of the map has no bound.
    #[error(
        "the tube of polynomial dynamics bounds the map's Jacobian over a box around the safe set, and the safe set's constraints bound no box (give every state a bound, or a disc or ellipsoid around all of them)"
    )]
    Unbounded,
    /// `plant = continuous`: the sampling bound could not be proven.
    #[error("{}", sampling_reason(.0))]
    Sampling(NoGap),
}

impl Tube {
    /// The tube of `problem`, or `None` for a spec without a disturbance
    /// that certifies its model. With `plant = continuous`, `m` is the
    /// declared box (or zero) plus the sampling bound's model gap, and the
    /// safe-set checks cover the path between samples.
    pub fn of(problem: &Problem) -> Result<Option<Tube>, TubeError> {
        let n = problem.n();
        let continuous = problem.discretization.plant == Plant::Continuous;
        let declared = match &problem.disturbance {
            Some(w) => w.half_width(),
            None if continuous => vec![0.0; n],
            None => return Ok(None),
        };
        let sampling = if continuous {
            Some(
                sampling_gap::gap(problem, sampling_gap::default_cuts(n))
                    .map_err(TubeError::Sampling)?,
            )
        } else {
            None
        };
        let half_width = match &sampling {
            Some(g) => declared
                .iter()
                .zip(g.model_gap())
                .map(|(d, g)| if g == 0.0 { *d } else { up(d + g) })
                .collect(),
            None => declared.clone(),
        };
        let tube = match &problem.polynomial {
            Some(poly) => {
                let t =
                    crate::certify::tube::nonlinear::tables(problem, &poly.discrete, &half_width)
                        .ok_or(TubeError::Unbounded)?;
                Tube {
                    declared,
                    safe: curvature(problem, &t.state)?,
                    disturbance: diagonal(&half_width),
                    terminal: diagonal(&t.terminal),
                    // The generators are a box of rounded-up half-widths.
                    terminal_slack: vec![0.0; n],
                    last_box: diagonal(&t.state[t.state.len() - 1]),
                    half_width,
                    gain: t.gain,
                    phi: t.bound,
                    state: t.state,
                    inputs: t.inputs,
                    rows: t.rows,
                    sampling: None,
                }
            }
            None => Tube::linear(problem, half_width, declared)?,
        };
        Ok(Some(match sampling {
            Some(g) => tube.between_samples(problem, g)?,
            None => tube,
        }))
    }

    /// The tube of matrix dynamics for half-widths `half_width`, of which
    /// the spec declares `declared`.
    fn linear(
        problem: &Problem,
        half_width: Vec<f64>,
        declared: Vec<f64>,
    ) -> Result<Tube, TubeError> {
        let (n, nu, horizon) = (problem.n(), problem.m(), problem.mpc.horizon);
        let a = &problem.discrete.a;
        let b = &problem.discrete.b;
        let gain = if spectral_radius(a) < 1.0 - 1e-9 {
            DMatrix::zeros(nu, n)
        } else {
            lqr(a, b, &problem.mpc.weights.state, &problem.mpc.weights.input)
                .ok_or(TubeError::NoGain)?
        };
        let phi = a + b * &gain;
        let rows = DMatrix::from_fn(problem.input_rows.len(), nu, |r, j| {
            problem.input_rows[r].coeffs[j]
        });
        let t = crate::certify::tube::linear::tables(a, b, &gain, &half_width, &rows, horizon);
        let safe = curvature(problem, &t.state)?;
        let disturbance = diagonal(&half_width);
        let terminal = &t.power * &disturbance;
        let last_box = diagonal(&t.state[horizon]);
        let (state, inputs, rows, terminal_slack) = (t.state, t.inputs, t.rows, t.terminal_slack);
        Ok(Tube {
            declared,
            half_width,
            gain,
            phi,
            state,
            safe,
            inputs,
            rows,
            terminal,
            terminal_slack,
            last_box,
            disturbance,
            sampling: None,
        })
    }

    /// The tube widened to keep the continuous plant safe between samples
    /// (docs/robust.md, "The sampled continuous plant"): the path over a
    /// sample lies within `σ_seg` (the gap's segment bound) of the segment
    /// from the sample to the model's next state, so every stage's box
    /// grows by `σ_seg`, and a row whose Hessian is not negative
    /// semidefinite loses `⅛ Dᵀ|H|D` more along a segment of length `D`
    /// (the motion bound). Stage 0 is not checked and stays as it was.
    fn between_samples(mut self, problem: &Problem, g: SamplingGap) -> Result<Tube, TubeError> {
        let segment = g.segment();
        for e in self.state.iter_mut().skip(1) {
            for (e, s) in e.iter_mut().zip(&segment) {
                *e = up(*e + s);
            }
        }
        let mut safe = curvature(problem, &self.state)?;
        let n = problem.n();
        let d = DVector::from_column_slice(&g.between);
        for (i, c) in problem.safe_set.iter().enumerate() {
            let q = Quadratic::around(&c.g, &vec![0.0; n])
                .ok_or_else(|| TubeError::Degree(c.source.clone()))?;
            // H = 2Q; concave rows lose nothing along a segment.
            let concave = nalgebra::SymmetricEigen::new(q.q.clone())
                .eigenvalues
                .iter()
                .all(|l| *l <= 0.0);
            if concave {
                continue;
            }
            let h = q.q.map(|v| 2.0 * v.abs());
            let sag = up(0.125 * (d.transpose() * h * &d)[(0, 0)] * (1.0 + 1e-12));
            for k in safe.iter_mut().skip(1) {
                k[i] = up(k[i] + sag);
            }
        }
        self.safe = safe;
        self.last_box = diagonal(&self.state[self.horizon()]);
        self.sampling = Some(g);
        Ok(self)
    }

    /// `diag(ρ)` of [`Tube::terminal_slack`] (only the nonzero columns):
    /// verification adds this box's worst case to every use of
    /// `terminal`, so conditions 2 and 4 hold for the exact `Φ^{N−1} W`.
    pub fn terminal_box(&self) -> DMatrix<f64> {
        diagonal(&self.terminal_slack)
    }

    /// Where `W` and the boxes come from (`Shares`).
    pub fn shares(&self) -> Shares {
        let n = self.half_width.len();
        Shares {
            declared: self.declared.clone(),
            gap: self
                .sampling
                .as_ref()
                .map_or_else(|| vec![0.0; n], |g| g.model_gap()),
            segment: self
                .sampling
                .as_ref()
                .map_or_else(|| vec![0.0; n], |g| g.segment()),
            total: self.half_width.clone(),
        }
    }

    /// The horizon the tables were made for.
    pub fn horizon(&self) -> usize {
        self.state.len() - 1
    }
}

/// Why a sampling bound is missing, in words.
fn sampling_reason(why: &NoGap) -> &'static str {
    match why {
        NoGap::DiscreteTime => "`plant = continuous` needs continuous-time dynamics",
        NoGap::Unbounded => {
            "`plant = continuous` bounds the sampling gap over a box around the safe set, and the safe set's constraints bound no box (give every state a bound, or a disc or ellipsoid around all of them)"
        }
        NoGap::NoEnclosure => {
            "`plant = continuous`: no enclosure of one sample's flow was found on part of the box around the safe set (the field grows too fast over dt there); a shorter dt helps"
        }
    }
}

/// `κ_k = ½ ē_kᵀ |H| ē_k` per stage and safe-set row, `H` the row's
/// (constant) Hessian: the curvature term of the tightened check, rounded
/// outward (a sum of `n²` nonnegative triple products, `2n + 1` roundings
/// deep).
pub(crate) fn curvature(problem: &Problem, state: &[Vec<f64>]) -> Result<Vec<Vec<f64>>, TubeError> {
    let n = problem.n();
    let hessians = problem
        .safe_set
        .iter()
        .map(|c| {
            Quadratic::around(&c.g, &vec![0.0; n])
                .map(|q| q.q.map(|v| 2.0 * v.abs()))
                .ok_or_else(|| TubeError::Degree(c.source.clone()))
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(state
        .iter()
        .map(|e| {
            let e = DVector::from_column_slice(e);
            hessians
                .iter()
                .map(|h| {
                    crate::certify::rigor::outward(
                        0.5 * (e.transpose() * h * &e)[(0, 0)],
                        2 * n + 1,
                    )
                })
                .collect()
        })
        .collect())
}

/// `diag(v)` with only its nonzero columns: the generators of the box of
/// half-widths `v`.
pub(crate) fn diagonal(v: &[f64]) -> DMatrix<f64> {
    let nonzero: Vec<usize> = (0..v.len()).filter(|&l| v[l] > 0.0).collect();
    DMatrix::from_fn(v.len(), nonzero.len(), |i, j| {
        if i == nonzero[j] { v[i] } else { 0.0 }
    })
}

/// A part of the room around a fixed point that the tube's last stage
/// takes up entirely, so that no robust set can be centered there.
#[derive(Debug, Clone, PartialEq)]
pub enum Crowding {
    /// At the corner `x̄ + e` of the last error box `B_N`, the safe-set
    /// row is `value`, not above the `2 κ_N` a robust set keeps from it.
    SafeSet {
        /// The row as written.
        constraint: String,
        /// The corner.
        corner: Vec<f64>,
        /// The row's value there.
        value: f64,
        /// `2 κ_N`.
        needed: f64,
    },
    /// An input (`row: false`, by name) or input row (by its text) has
    /// `room` between its equilibrium value and its bound, and the tube
    /// tightens the bound by `spent` by the last stage of a plan.
    Input {
        /// The input or row.
        what: String,
        /// Whether it is a polytopic row.
        row: bool,
        /// The room at the equilibrium.
        room: f64,
        /// `T_{N−1}`.
        spent: f64,
    },
}

/// What the tube leaves no room for around fixed point `j`: conditions
/// that every robust set centered there must meet, whatever its shape.
///
/// A robust set `E` is checked inflated by `1 + s`, `s = max_{e ∈ B_N}
/// ‖e‖_P`, in each safe-set row tightened by `2 κ_N` (verify.rs), and
/// `x̄ + B_N ⊆ x̄ + (1 + s) E`; so a corner of `B_N` where a row is at most
/// `2 κ_N` is a witness that none exists. The corner tried is the one
/// against the row's gradient at `x̄`, where an affine row is smallest.
/// The local law gives `ū` at `x̄`, which must clear every bound tightened
/// by `T_{N−1}`.
pub fn crowding(problem: &Problem, tube: &Tube, j: usize) -> Vec<Crowding> {
    let fp = &problem.fixed_points[j];
    let last = &tube.state[tube.horizon()];
    let mut out = Vec::new();
    for (i, c) in problem.safe_set.iter().enumerate() {
        let grad = c.g.gradient(&fp.state);
        let corner: Vec<f64> = fp
            .state
            .iter()
            .zip(&grad)
            .zip(last)
            .map(|((x, g), e)| if *g > 0.0 { x - e } else { x + e })
            .collect();
        let value = c.g.eval(&corner).min(c.g.eval(&fp.state));
        let needed = 2.0 * tube.safe[tube.horizon()][i];
        if !(value > needed) {
            out.push(Crowding::SafeSet {
                constraint: c.source.clone(),
                corner,
                value,
                needed,
            });
        }
    }
    let stage = tube.horizon() - 1;
    let no_room = |room: f64, spent: f64| {
        if room == 0.0 {
            spent > 0.0
        } else {
            !(room - spent > 0.0)
        }
    };
    for (i, b) in problem.input_bounds.iter().enumerate() {
        let u = fp.input[i];
        let room = (b.upper - u).min(u - b.lower);
        let spent = tube.inputs[stage][i];
        if no_room(room, spent) {
            out.push(Crowding::Input {
                what: b.input.clone(),
                row: false,
                room,
                spent,
            });
        }
    }
    for (r, row) in problem.input_rows.iter().enumerate() {
        let room = row.upper
            - row
                .coeffs
                .iter()
                .zip(&fp.input)
                .map(|(a, u)| a * u)
                .sum::<f64>();
        let spent = tube.rows[stage][r];
        if no_room(room, spent) {
            out.push(Crowding::Input {
                what: row.source.clone(),
                row: true,
                room,
                spent,
            });
        }
    }
    out
}

/// `max over s ∈ {−1, 1}^k of ‖c + G s‖_P`, the largest `P`-norm over the
/// vertices of the box (zonotope) `c + G [−1, 1]^k`, which is the maximum
/// over the whole box because a norm is convex. Enumerated for
/// `k ≤ MAX_ENUMERATED`; beyond, the triangle inequality's upper bound
/// `‖c‖_P + Σ_j ‖g_j‖_P`, which is sound but looser.
pub fn max_norm(p: &DMatrix<f64>, c: &DVector<f64>, g: &DMatrix<f64>) -> f64 {
    let norm = |v: &DVector<f64>| (v.transpose() * p * v)[(0, 0)].max(0.0).sqrt();
    let k = g.ncols();
    if k > MAX_ENUMERATED {
        return norm(c) + (0..k).map(|j| norm(&g.column(j).into_owned())).sum::<f64>();
    }
    vertices(c, g).iter().map(norm).fold(0.0, f64::max)
}

/// The `2^k` vertices `c + G s`, `s ∈ {−1, 1}^k`, of the zonotope with
/// center `c` and the `k` generators of `G`.
pub fn vertices(c: &DVector<f64>, g: &DMatrix<f64>) -> Vec<DVector<f64>> {
    let k = g.ncols();
    (0..(1usize << k))
        .map(|bits| {
            let mut v = c.clone();
            for j in 0..k {
                let sign = if bits >> j & 1 == 1 { 1.0 } else { -1.0 };
                v.axpy(sign, &g.column(j), 1.0);
            }
            v
        })
        .collect()
}

/// `max over s ∈ [−1, 1]^k of aᵀ G s = Σ_j |aᵀ g_j|`: the support function
/// of the zonotope `G [−1, 1]^k` in direction `a`.
pub fn support(a: &DVector<f64>, g: &DMatrix<f64>) -> f64 {
    (0..g.ncols()).map(|j| a.dot(&g.column(j)).abs()).sum()
}

/// The constraint a robust set must satisfy instead of `q ≥ 0`: the set
/// inflated by `1 + s` lies in `{q ≥ margin}`. In the set's own
/// coordinates (`δ = (1 + s) δ'`) that is `q'(δ') ≥ 0` with
/// `q' = ((1 + s)² Q, (1 + s) b, c − margin)`.
pub fn inflated(q: &Quadratic, s: f64, margin: f64) -> Quadratic {
    let f = 1.0 + s;
    Quadratic {
        q: &q.q * (f * f),
        b: &q.b * f,
        c: q.c - margin,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The triangle bound is never below the enumerated maximum, and the
    /// enumeration of one generator is exact: ‖c ± g‖ (tolerance 1e-12).
    #[test]
    fn vertex_maximum_and_bound() {
        let p = DMatrix::from_row_slice(2, 2, &[2.0, 0.3, 0.3, 1.0]);
        let c = DVector::from_column_slice(&[0.1, -0.2]);
        let g = DMatrix::from_row_slice(2, 1, &[0.5, 0.25]);
        let norm = |v: DVector<f64>| (v.transpose() * &p * &v)[(0, 0)].sqrt();
        let exact = norm(&c + g.column(0)).max(norm(&c - g.column(0)));
        assert!((max_norm(&p, &c, &g) - exact).abs() < 1e-12);
        let g2 = DMatrix::from_row_slice(2, 2, &[0.5, 0.1, 0.25, -0.3]);
        let bound = norm(c.clone()) + (0..2).map(|j| norm(g2.column(j).into_owned())).sum::<f64>();
        assert!(max_norm(&p, &c, &g2) <= bound + 1e-12);
    }

    /// The support function of a box is the weighted 1-norm.
    #[test]
    fn support_of_a_box() {
        let g = DMatrix::from_row_slice(2, 2, &[0.5, 0.0, 0.0, 2.0]);
        let a = DVector::from_column_slice(&[-1.0, 3.0]);
        assert!((support(&a, &g) - 6.5).abs() < 1e-15);
    }

    /// The LQR gain of a double integrator stabilizes it.
    #[test]
    fn lqr_stabilizes_a_double_integrator() {
        let a = DMatrix::from_row_slice(2, 2, &[1.0, 0.1, 0.0, 1.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.005, 0.1]);
        let k = lqr(&a, &b, &DMatrix::identity(2, 2), &DMatrix::identity(1, 1)).unwrap();
        assert!(spectral_radius(&(&a + &b * &k)) < 1.0);
    }
}
