//! The plant a closed loop runs on and what disturbs it: the exact
//! discretized model, or the continuous-time field integrated by RK4 with
//! the input held over each sample; and the disturbance drawn per step from
//! a box (uniform, its vertices, or the adversary's worst vertex).

use mpcbf_dsl::problem::ControlAffine;
use mpcbf_dsl::{Problem, Sampling};
use rand::Rng;

/// The plant a closed loop runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Plant {
    /// The exact discrete-time model.
    #[default]
    Model,
    /// The continuous-time vector field as the spec writes it
    /// (`ẋ = f(x) + g(x)u`, or `A x + B u + c`), integrated over each
    /// sample time by classic fourth-order Runge–Kutta in this many
    /// substeps, the input held (the paper's Remark 1: the certificate
    /// covers the discrete model, not this plant).
    Continuous {
        /// RK4 substeps per sample.
        substeps: usize,
    },
}

impl Plant {
    /// The name in reports: `model` or `continuous`.
    pub fn name(self) -> &'static str {
        match self {
            Plant::Model => "model",
            Plant::Continuous { .. } => "continuous",
        }
    }
}

/// Why a plant cannot be simulated for a spec.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlantError {
    /// The spec gives its dynamics in discrete time: there is no
    /// continuous-time field to integrate.
    #[error(
        "the spec's dynamics are in discrete time: there is no continuous-time plant to integrate"
    )]
    DiscreteTime,
    /// Zero substeps.
    #[error("the continuous plant needs at least one RK4 substep")]
    NoSubsteps,
}

/// Checks that `plant` can be simulated for `problem`.
pub fn check_plant(problem: &Problem, plant: Plant) -> Result<(), PlantError> {
    match plant {
        Plant::Model => Ok(()),
        Plant::Continuous { substeps: 0 } => Err(PlantError::NoSubsteps),
        Plant::Continuous { .. } => ContinuousPlant::of(problem).map(|_| ()),
    }
}

/// A spec's continuous-time plant: the field `ẋ = f(x) + g(x)u` the
/// sampling-gap proof bounds (`Problem::continuous_field`, one function
/// for both) and the sample time the input is held over.
#[derive(Debug, Clone)]
pub struct ContinuousPlant<'p> {
    problem: &'p Problem,
    field: ControlAffine,
    dt: f64,
}

impl<'p> ContinuousPlant<'p> {
    /// The continuous plant of `problem`, or why it has none.
    pub fn of(problem: &'p Problem) -> Result<Self, PlantError> {
        match (problem.continuous_field(), problem.sampling()) {
            (Some(field), Sampling::Continuous { dt }) => {
                Ok(ContinuousPlant { problem, field, dt })
            }
            _ => Err(PlantError::DiscreteTime),
        }
    }

    /// One sample: RK4 over `dt` in `substeps` steps with `u` held.
    pub fn step(&self, x: &[f64], u: &[f64], substeps: usize) -> Vec<f64> {
        self.path(x, u, substeps).0
    }

    /// One sample and the least safe-set margin over its substeps (the
    /// states strictly between the two samples and the last one): how close
    /// the path between samples came to the safe set's edge.
    pub fn path(&self, x: &[f64], u: &[f64], substeps: usize) -> (Vec<f64>, f64) {
        let h = self.dt / substeps.max(1) as f64;
        let axpy = |x: &[f64], k: &[f64], a: f64| -> Vec<f64> {
            x.iter().zip(k).map(|(x, k)| x + a * k).collect()
        };
        let field = |x: &[f64]| self.field.eval(x, u);
        let mut x = x.to_vec();
        let mut least = f64::INFINITY;
        for _ in 0..substeps.max(1) {
            let k1 = field(&x);
            let k2 = field(&axpy(&x, &k1, h / 2.0));
            let k3 = field(&axpy(&x, &k2, h / 2.0));
            let k4 = field(&axpy(&x, &k3, h));
            for i in 0..x.len() {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            least = least.min(self.problem.safe_margin(&x));
        }
        (x, least)
    }
}

/// How a step's disturbance is drawn from its box.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Draw {
    /// Uniformly.
    #[default]
    Uniform,
    /// A random vertex (each state at its lower or upper bound).
    Vertex,
    /// The worst vertex for safety: the one that leaves the least
    /// safe-set margin after the step (a greedy adversary that pushes
    /// towards the nearest constraint every step).
    Adversarial,
}

impl Draw {
    /// The name in reports and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Draw::Uniform => "uniform",
            Draw::Vertex => "vertex",
            Draw::Adversarial => "adversarial",
        }
    }
}

/// Vertices the adversary tries per step at most; a box with more has a
/// random sample of this many examined.
const MAX_ADVERSARY_VERTICES: usize = 1 << 10;

/// How a run disturbs the plant: the part of the run's options the plant
/// reads (`closed_loop::Options::disturbance_draw`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Disturbance {
    /// `d` of the box `[−d, d]` per state, unless `from_spec`.
    pub amplitude: f64,
    /// The box the spec declares instead of `[−d, d]`.
    pub from_spec: bool,
    /// How each step's disturbance is drawn from its box.
    pub draw: Draw,
}

/// The disturbance box of a run: `[lower, upper]` per state, or `None` for
/// the exact model.
pub(crate) fn disturbance_box(
    problem: &Problem,
    opts: &Disturbance,
) -> Option<(Vec<f64>, Vec<f64>)> {
    let n = problem.n();
    let (lo, hi) = if opts.from_spec {
        let w = problem.disturbance.as_ref()?;
        (w.lower.clone(), w.upper.clone())
    } else {
        (vec![-opts.amplitude; n], vec![opts.amplitude; n])
    };
    lo.iter().zip(&hi).any(|(l, h)| h > l).then_some((lo, hi))
}

/// Adds one step's disturbance to `next`.
pub(crate) fn disturb(
    problem: &Problem,
    opts: &Disturbance,
    (lo, hi): (&[f64], &[f64]),
    rng: &mut rand_chacha::ChaCha8Rng,
    next: &mut [f64],
) {
    match opts.draw {
        // The historical formula for `[−d, d]`, so that earlier runs repeat.
        Draw::Uniform if !opts.from_spec => {
            for v in next.iter_mut() {
                *v += opts.amplitude * (2.0 * rng.random::<f64>() - 1.0);
            }
        }
        Draw::Uniform => {
            for ((v, l), h) in next.iter_mut().zip(lo).zip(hi) {
                *v += l + (h - l) * rng.random::<f64>();
            }
        }
        Draw::Vertex => {
            for ((v, l), h) in next.iter_mut().zip(lo).zip(hi) {
                *v += if rng.random::<bool>() { *h } else { *l };
            }
        }
        Draw::Adversarial => {
            let free: Vec<usize> = (0..lo.len()).filter(|&i| hi[i] > lo[i]).collect();
            let count = 1usize.checked_shl(free.len() as u32).unwrap_or(usize::MAX);
            let vertex = |bits: usize, out: &mut Vec<f64>| {
                out.clear();
                out.extend(next.iter().zip(lo).map(|(v, l)| v + l));
                for (b, &i) in free.iter().enumerate() {
                    if bits >> b & 1 == 1 {
                        out[i] += hi[i] - lo[i];
                    }
                }
            };
            let mut best = (f64::INFINITY, next.to_vec());
            let mut cand = Vec::with_capacity(next.len());
            for t in 0..count.min(MAX_ADVERSARY_VERTICES) {
                let bits = if count <= MAX_ADVERSARY_VERTICES {
                    t
                } else {
                    rng.random::<u64>() as usize
                };
                vertex(bits, &mut cand);
                let m = problem.safe_margin(&cand);
                if m < best.0 {
                    best = (m, cand.clone());
                }
            }
            next.copy_from_slice(&best.1);
        }
    }
}
