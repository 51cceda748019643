//! The contraction claims synthesis makes (checked by
//! [`crate::contraction`]): closed form for linear dynamics, an SOS
//! certificate found by the solver for polynomial ones.

use mpcbf_dsl::Problem;

use crate::certificate::{Certificate, CertifiedSet, Contraction, Sos, Verified};
use crate::contraction::{
    linear_claim, linear_margin, linear_norms, next_of, polynomial, polynomial_margin,
};
use crate::sos;
use crate::verify::{self, MIN_MARGIN};

/// The rates a polynomial claim tries, fastest first: the first one whose
/// certificate verifies is kept. Synthesis imposes `λ = 0.98` on the
/// linearization (`synth::polynomial::POLY_CONTRACTION`); the exact map
/// often does better near the center and worse at the boundary.
const POLY_RATES: [f64; 9] = [0.5, 0.7, 0.8, 0.9, 0.95, 0.98, 0.99, 0.995, 0.999];

/// `μ` of a polynomial claim: the Gram matrix's room at the center. Then
/// `{V ≤ ε}` is reached for every `ε > μ/(1 − λ)`, `5·10⁻⁵` at `λ = 0.98`.
const POLY_MU: f64 = 1e-6;

/// The claim synthesis makes for a set: closed form for linear dynamics,
/// an SOS certificate for polynomial ones (needs the solver); `None` where
/// nothing is proven.
pub fn claim(problem: &Problem, set: &CertifiedSet) -> Option<Contraction> {
    match &problem.polynomial {
        None => {
            let (rho, r_p) = linear_norms(problem, set)?;
            let c = linear_claim(rho, r_p)?;
            (linear_margin(&c, rho, r_p) > MIN_MARGIN).then_some(c)
        }
        Some(poly) => {
            let next = next_of(&poly.discrete, set);
            POLY_RATES.iter().find_map(|&lambda| {
                let q = polynomial(&next, &set.x_inv, lambda, POLY_MU);
                let d = sos::degree_for(q.value.degree());
                let (s_factor, gram, _) =
                    super::sos_sdp::certificate_of_degree(&q.value, &set.x_inv, d)?;
                let c = Contraction {
                    lambda,
                    mu: POLY_MU,
                    sos: Some(Sos { s_factor, gram }),
                };
                (polynomial_margin(&c, &poly.discrete, set) > MIN_MARGIN).then_some(c)
            })
        }
    }
}

/// A verified certificate with a contraction claim added to every set that
/// lacks one (a format 2 certificate, say), the sets themselves unchanged,
/// and verified again. For polynomial dynamics this runs the SDP solver.
pub fn attach(
    problem: &Problem,
    cert: Verified<Certificate>,
) -> Result<Verified<Certificate>, Vec<verify::Failure>> {
    if cert.get().sets.iter().all(|s| s.contraction.is_some()) {
        return Ok(cert);
    }
    let mut inner = cert.into_inner();
    for set in &mut inner.sets {
        if set.contraction.is_none() {
            set.contraction = claim(problem, set);
        }
    }
    verify::verify(problem, inner)
}
