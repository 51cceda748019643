//! How far the sampled continuous-time plant can move from the Euler map
//! the certificate speaks about (issue #31, its first part): a rigorous
//! bound, per state, on the one-step gap `|φ_h(x, u) − (x + h·F(x, u))|`,
//! where `φ_h` is the flow of `ẋ = F(x, u) = f(x) + g(x)u` over one sample
//! `h` with `u` held, for every `x` in a box around the safe set and every
//! `u` in the input box; and on how far the state moves between samples.
//!
//! The argument, per sub-box `X_s` of the box:
//! 1. **Enclosure.** A box `B ⊇ X_s` with `X_s + [0, h]·F(B, U) ⊆ B`
//!    contains every trajectory from `X_s` over `[0, h]` (the Picard
//!    operator maps `B`-valued paths to `B`-valued paths, and `F` is
//!    polynomial, so locally Lipschitz: the solution exists and is that
//!    fixed point).
//! 2. **Remainder.** `φ_h − x − hF(x) = ∫₀^h (F(φ_s) − F(x)) ds` and
//!    `F(φ_s) − F(x) = ∫₀^s J(φ_r) F(φ_r) dr` with `J = ∂F/∂x` (u fixed),
//!    so `|gap_i| ≤ h²/2 · sup_{B×U} |(J F)_i|`.
//! 3. **Between samples.** `|φ_s − x|_i ≤ h · sup_{B×U} |F_i|`.
//!
//! The suprema are interval evaluations, each operation rounded outward by
//! one ulp, so the bound holds for the exact field despite floating point.
//! Subdividing the box keeps each enclosure small; the bound is the
//! largest over the sub-boxes.

use mpcbf_dsl::problem::{ControlAffine, Method};
use mpcbf_dsl::poly::Polynomial;
use mpcbf_dsl::{Problem, Sampling};

use super::interval::{Interval, down, eval, input_box, safe_box, sub_boxes, up};

/// What [`gap`] proves, for one sample time.
#[derive(Debug, Clone, PartialEq)]
pub struct SamplingGap {
    /// The state box the bound holds on (a box around the safe set).
    pub states: Vec<(f64, f64)>,
    /// The sample time `h`.
    pub dt: f64,
    /// Per state: `|φ_h − (x + hF)|` at most this, the Euler model's error
    /// over one sample.
    pub step: Vec<f64>,
    /// Per state: `|φ_s − x|` at most this for `s ∈ [0, h]`, how far the
    /// state moves between two samples.
    pub between: Vec<f64>,
    /// Sub-boxes per state the box was cut into.
    pub cuts: usize,
    /// The spec's discretization: Euler (the model is `x + hF`) or the
    /// exact zero-order hold of a linear field.
    pub method: Method,
}

impl SamplingGap {
    /// Per state, how far the plant's next sample can be from the model's:
    /// the Euler remainder `step` for an Euler model, and zero for the
    /// zero-order hold of a linear field, which is the flow itself (up to
    /// the rounding of its matrix exponential, see docs/robust.md).
    pub fn model_gap(&self) -> Vec<f64> {
        match self.method {
            Method::Zoh => vec![0.0; self.step.len()],
            _ => self.step.clone(),
        }
    }

    /// Per state, how far the path between two samples can be from the
    /// segment joining the sample to the model's next state: `|φ_t − x −
    /// tF| ≤ step` for every `t ≤ h` (the same remainder), plus, for the
    /// zero-order hold, the distance `step` between `x + hF` and the flow.
    pub fn segment(&self) -> Vec<f64> {
        match self.method {
            Method::Zoh => self.step.iter().map(|s| up(2.0 * s)).collect(),
            _ => self.step.clone(),
        }
    }
}

/// Why no bound was computed.
#[derive(Debug, Clone, PartialEq)]
pub enum NoGap {
    /// Discrete-time dynamics: there is no continuous plant.
    DiscreteTime,
    /// No box around the safe set was found from its constraints (box
    /// bounds, or a concave quadratic).
    Unbounded,
    /// No enclosure of one sample's trajectories was found on some
    /// sub-box: the field grows too fast over `h` there.
    NoEnclosure,
}

/// Sub-boxes per state [`gap`] cuts the box into by default: 16 for one or
/// two states, 8 for three, 4 beyond, so the work stays under 4096 boxes
/// up to six states (and `4^n` beyond).
pub fn default_cuts(n: usize) -> usize {
    match n {
        0..=2 => 16,
        3 => 8,
        _ => 4,
    }
}

/// The bound for a continuous-time spec, with the box cut into `cuts`
/// pieces per state.
pub fn gap(p: &Problem, cuts: usize) -> Result<SamplingGap, NoGap> {
    let (Some(written), Sampling::Continuous { dt }) = (p.continuous_field(), p.sampling()) else {
        return Err(NoGap::DiscreteTime);
    };
    let n = p.n();
    let states = safe_box(&p.safe_set, n).ok_or(NoGap::Unbounded)?;
    let inputs = input_box(p);
    let field = Field::of(&written, n);
    let cuts = cuts.max(1);
    let (mut step, mut between) = (vec![0.0f64; n], vec![0.0f64; n]);
    cuts.checked_pow(n as u32).ok_or(NoGap::NoEnclosure)?;
    for sub in sub_boxes(&states, cuts) {
        let b = field
            .enclosure(&sub, &inputs, dt)
            .ok_or(NoGap::NoEnclosure)?;
        for i in 0..n {
            let jf = field.jf(i, &b, &inputs).mag();
            step[i] = step[i].max(up(0.5 * dt * dt * jf));
            between[i] = between[i].max(up(dt * field.f(i, &b, &inputs).mag()));
        }
    }
    Ok(SamplingGap {
        states,
        dt,
        step,
        between,
        cuts,
        method: p.discretization.method,
    })
}

/// The continuous field `F_i = f_i + Σ_j g_ij u_j` and the polynomials of
/// `(J F)_i = Σ_k ∂F_i/∂x_k · F_k`, kept in the state variables with the
/// inputs as intervals.
pub(crate) struct Field {
    drift: Vec<Polynomial>,
    input: Vec<Vec<Polynomial>>,
    /// `∂f_i/∂x_k`, row-major.
    d_drift: Vec<Polynomial>,
    /// `∂g_ij/∂x_k`, `[(i·n + k)][j]`.
    d_input: Vec<Vec<Polynomial>>,
    n: usize,
}

impl Field {
    pub(crate) fn of(w: &ControlAffine, n: usize) -> Field {
        let mut d_drift = Vec::new();
        let mut d_input = Vec::new();
        for i in 0..n {
            for k in 0..n {
                d_drift.push(w.drift[i].derivative(k));
                d_input.push(w.input[i].iter().map(|g| g.derivative(k)).collect());
            }
        }
        Field {
            drift: w.drift.clone(),
            input: w.input.clone(),
            d_drift,
            d_input,
            n,
        }
    }

    pub(crate) fn f(&self, i: usize, x: &[Interval], u: &[Interval]) -> Interval {
        let mut v = eval(&self.drift[i], x);
        for (g, uj) in self.input[i].iter().zip(u) {
            v = v.add(eval(g, x).mul(*uj));
        }
        v
    }

    /// `g_ij` over the box.
    pub(crate) fn g(&self, i: usize, j: usize, x: &[Interval]) -> Interval {
        eval(&self.input[i][j], x)
    }

    /// `∂F_i/∂x_k + Σ_l g_il K_lk` over a box of states and inputs: an
    /// entry of the Jacobian of `x ↦ F(x, v + K x)`.
    pub(crate) fn closed(
        &self,
        gain: &nalgebra::DMatrix<f64>,
        i: usize,
        k: usize,
        x: &[Interval],
        u: &[Interval],
    ) -> Interval {
        let mut v = self.df(i, k, x, u);
        for l in 0..gain.nrows() {
            v = v.add(self.g(i, l, x).mul(Interval::point(gain[(l, k)])));
        }
        v
    }

    pub(crate) fn df(&self, i: usize, k: usize, x: &[Interval], u: &[Interval]) -> Interval {
        let mut v = eval(&self.d_drift[i * self.n + k], x);
        for (g, uj) in self.d_input[i * self.n + k].iter().zip(u) {
            v = v.add(eval(g, x).mul(*uj));
        }
        v
    }

    fn jf(&self, i: usize, x: &[Interval], u: &[Interval]) -> Interval {
        let mut v = Interval::point(0.0);
        for k in 0..self.n {
            v = v.add(self.df(i, k, x, u).mul(self.f(k, x, u)));
        }
        v
    }

    /// A box `B ⊇ x0` with `x0 + [0, h]·F(B, U) ⊆ B`, by inflating the
    /// first Picard image and checking.
    fn enclosure(&self, x0: &[Interval], u: &[Interval], h: f64) -> Option<Vec<Interval>> {
        let t = Interval::new(0.0, h);
        let image = |b: &[Interval]| -> Vec<Interval> {
            (0..self.n)
                .map(|i| x0[i].add(t.mul(self.f(i, b, u))))
                .collect()
        };
        let mut b: Vec<Interval> = x0.to_vec();
        for _ in 0..30 {
            let next = image(&b);
            if next.iter().zip(&b).all(|(n, b)| b.contains(*n)) {
                return Some(b);
            }
            // Inflate the image by a tenth of its width (and a little more
            // for a point), the usual step of such a search.
            b = next
                .iter()
                .zip(&b)
                .map(|(n, b)| {
                    let h = n.hull(*b);
                    let w = 0.1 * (h.hi - h.lo) + 1e-12;
                    Interval::new(down(h.lo - w), up(h.hi + w))
                })
                .collect();
            if b.iter().any(|i| !(i.lo.is_finite() && i.hi.is_finite())) {
                return None;
            }
        }
        None
    }
}
