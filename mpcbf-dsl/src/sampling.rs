//! How a problem's plant is sampled, read in one place: the sample time
//! ([`Problem::sampling`], the one reader of `discretization.dt`), the
//! words generated code and the summaries describe the discretization with
//! ([`Problem::discretization_text`]), and the continuous-time field that
//! both the sampling-gap proof and the lab's continuous plant integrate
//! ([`Problem::continuous_field`]).

use crate::display::num;
use crate::poly::Polynomial;
use crate::problem::{ControlAffine, Method, Problem, Time};

/// A plant's sampling.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sampling {
    /// Continuous-time dynamics, sampled every `dt` seconds with the input
    /// held (validation gives every continuous-time spec a positive `dt`).
    Continuous {
        /// The sample time in seconds.
        dt: f64,
    },
    /// Discrete-time dynamics: one step per sample, of `dt` seconds when
    /// the spec gives it (it then only labels time axes).
    Discrete {
        /// The sample time in seconds, if given.
        dt: Option<f64>,
    },
}

impl Sampling {
    /// The sample time in seconds, if the spec gives one.
    pub fn seconds(self) -> Option<f64> {
        match self {
            Sampling::Continuous { dt } => Some(dt),
            Sampling::Discrete { dt } => dt,
        }
    }

    /// The time of sample `k`: in seconds, or counted in steps when the
    /// spec gives no sample time.
    pub fn time_of(self, k: usize) -> f64 {
        k as f64 * self.seconds().unwrap_or(1.0)
    }
}

impl Problem {
    /// How the plant is sampled. A continuous-time problem without a sample
    /// time (which validation never builds) reads as untimed discrete steps:
    /// it has no continuous plant to integrate.
    pub fn sampling(&self) -> Sampling {
        match (self.dynamics.time, self.discretization.dt) {
            (Time::Continuous, Some(dt)) => Sampling::Continuous { dt },
            (_, dt) => Sampling::Discrete { dt },
        }
    }

    /// How the discrete-time model was reached, in the words generated code
    /// and the summaries use: "zero-order hold with dt = 0.1 s", "forward
    /// Euler with dt = 0.05 s", "given in discrete time" (with the sample
    /// time when the spec gives one).
    pub fn discretization_text(&self) -> String {
        match (self.sampling(), self.discretization.method) {
            (Sampling::Continuous { dt }, Method::Zoh) => {
                format!("zero-order hold with dt = {} s", num(dt))
            }
            (Sampling::Continuous { dt }, _) => format!("forward Euler with dt = {} s", num(dt)),
            (Sampling::Discrete { dt: Some(dt) }, _) => {
                format!("given in discrete time, sampled every {} s", num(dt))
            }
            (Sampling::Discrete { dt: None }, _) => "given in discrete time".to_string(),
        }
    }

    /// The continuous-time field `ẋ = f(x) + g(x) u` as polynomials: the
    /// written field of polynomial dynamics, or `A x + B u + c` of matrix
    /// dynamics; `None` for discrete-time dynamics.
    pub fn continuous_field(&self) -> Option<ControlAffine> {
        let Sampling::Continuous { .. } = self.sampling() else {
            return None;
        };
        if let Some(poly) = &self.polynomial {
            return Some(poly.written.clone());
        }
        let (n, m) = (self.n(), self.m());
        let model = &self.dynamics.model;
        let drift = (0..n)
            .map(|i| {
                (0..n).fold(Polynomial::constant(n, model.c[i]), |acc, j| {
                    acc.add(&Polynomial::var(n, j).scale(model.a[(i, j)]))
                })
            })
            .collect();
        let input = (0..n)
            .map(|i| {
                (0..m)
                    .map(|j| Polynomial::constant(n, model.b[(i, j)]))
                    .collect()
            })
            .collect();
        Some(ControlAffine { drift, input })
    }
}

#[cfg(test)]
mod tests {
    use crate::problem::{Method, Time};

    fn linear2d() -> crate::problem::Problem {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../specs/linear2d.mpcbf");
        let text = std::fs::read_to_string(path).expect("the spec");
        crate::compile(&text, path).unwrap_or_else(|e| panic!("{e:?}"))
    }

    /// The matrix field as polynomials equals `A x + B u + c` at a point
    /// (to 1e-15), and the sampling and its words follow the section.
    #[test]
    fn the_matrix_field_is_the_affine_model() {
        let p = linear2d();
        assert_eq!(p.sampling(), super::Sampling::Continuous { dt: 0.01 });
        assert_eq!(p.discretization_text(), "zero-order hold with dt = 0.01 s");
        let f = p.continuous_field().expect("continuous time");
        let (x, u) = ([0.3, -0.7], [0.4]);
        let expected = [-1.5 * 0.3 + 0.5 * -0.7, 0.3 - 2.0 * -0.7 + 0.4];
        for (got, want) in f.eval(&x, &u).iter().zip(expected) {
            assert!((got - want).abs() <= 1e-15, "{got} vs {want}");
        }
        let mut d = p.clone();
        d.dynamics.time = Time::Discrete;
        d.discretization.method = Method::None;
        assert_eq!(d.sampling(), super::Sampling::Discrete { dt: Some(0.01) });
        assert_eq!(d.sampling().time_of(3), 3.0 * 0.01);
        assert_eq!(
            d.discretization_text(),
            "given in discrete time, sampled every 0.01 s"
        );
        assert!(d.continuous_field().is_none());
        d.discretization.dt = None;
        assert_eq!(d.discretization_text(), "given in discrete time");
        assert_eq!(d.sampling().time_of(3), 3.0);
    }
}
