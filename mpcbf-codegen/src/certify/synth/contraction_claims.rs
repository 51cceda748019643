//! The contraction claims synthesis makes (checked by
//! [`crate::certify::contraction`]): closed form for linear dynamics, an SOS
//! certificate found by the solver for polynomial ones.

use mpcbf_dsl::Problem;

use crate::certify::certificate::{Certificate, CertifiedSet, Contraction, Sos, Verified};
use crate::certify::contraction::{
    linear_claim, linear_loop, linear_margin, next_of, polynomial, polynomial_margin,
};
use crate::certify::sos;
use crate::certify::verify::{self, MIN_MARGIN};

/// The rates a polynomial claim tries, fastest first: the first one whose
/// certificate verifies is kept. Synthesis imposes `λ = 0.98` on the
/// linearization (`synth::polynomial_certificates::POLY_CONTRACTION`); the exact map
/// often does better near the center and worse at the boundary.
const POLY_RATES: [f64; 9] = [0.5, 0.7, 0.8, 0.9, 0.95, 0.98, 0.99, 0.995, 0.999];

/// The `μ` a polynomial claim tries at each rate, smallest first: the Gram
/// matrix's room at the center, which the proof needs above `MIN_MARGIN`
/// (on the unstable plant of `validate::auto_poly`'s tests `10⁻⁶` leaves
/// `10⁻⁹`, `10⁻⁴` leaves `10⁻⁷`). `{V ≤ ε}` is then reached for every
/// `ε > μ/(1 − λ)`: `5·10⁻⁵` at `λ = 0.98` and `μ = 10⁻⁶`.
const POLY_MUS: [f64; 3] = [1e-6, 1e-5, 1e-4];

/// The claim synthesis makes for a set: closed form for linear dynamics,
/// an SOS certificate for polynomial ones (needs the solver); `None` where
/// nothing is proven.
pub fn claim(problem: &Problem, set: &CertifiedSet) -> Option<Contraction> {
    match &problem.polynomial {
        None => {
            let l = linear_loop(problem, set)?;
            let c = linear_claim(l.rho_bound, l.r_p_bound)?;
            (linear_margin(&c, l.rho_bound, l.r_p_bound) > MIN_MARGIN).then_some(c)
        }
        Some(poly) => {
            let next = next_of(&poly.discrete, set);
            let rates = POLY_RATES
                .iter()
                .flat_map(|&l| POLY_MUS.iter().map(move |&m| (l, m)));
            rates.into_iter().find_map(|(lambda, mu)| {
                let q = polynomial(&next, &set.x_inv, lambda, mu);
                let d = sos::degree_for(q.value.degree());
                let (s_factor, gram, _) =
                    super::sos_sdp::certificate_of_degree(&q.value, &set.x_inv, d)?;
                let c = Contraction {
                    lambda,
                    mu,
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

/// `attach`, its failures listed one per line as verification prints
/// them: what `synth --write` reports when an older certificate's added
/// claims do not verify.
pub fn attach_listed(
    problem: &Problem,
    cert: Verified<Certificate>,
) -> Result<Verified<Certificate>, String> {
    attach(problem, cert).map_err(|f| verify::list(&f))
}
