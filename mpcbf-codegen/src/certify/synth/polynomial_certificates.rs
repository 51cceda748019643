//! The SOS certificates a set of polynomial dynamics carries, found for a
//! given `P` and law: shared by the linearized program (`nominal`) and the
//! polynomial one (`polynomial`), which both end in them.

use mpcbf_dsl::Problem;
use nalgebra::DMatrix;

use super::sos_sdp;
use crate::certify::certificate::{CertifiedSet, Sos};
use crate::certify::linalg::spd_inverse;
use crate::certify::polynomial_loop;
use crate::certify::robust_poly;
use crate::certify::tube::Tube;

/// The slack the level of a robust set leaves below what the backup and
/// terminal conditions need, so that their margins clear `MIN_MARGIN`.
const LEVEL_SLACK: f64 = 1e-6;

/// The SOS certificates of a set of polynomial dynamics: invariance of
/// the exact map under the set's law, and, for a polynomial law, its input
/// constraints. Where the solver finds none, the certificate is left empty
/// and verification fails, so the set shrinks.
pub(super) fn poly_certificates(
    problem: &Problem,
    map: &mpcbf_dsl::problem::ControlAffine,
    tube: Option<&Tube>,
    set: &mut CertifiedSet,
) {
    // With a tube, invariance is proven at the level that leaves room for
    // the disturbance; without room, no certificate (verification refuses).
    let level = match tube {
        None => 1.0,
        Some(t) => {
            let level = spd_inverse(&set.x_inv)
                .and_then(|x| robust_poly::needed_level(map, t, set, &x, LEVEL_SLACK));
            set.level = level;
            match level {
                Some(l) => l,
                None => return,
            }
        }
    };
    let p = &set.x_inv;
    let empty = || Sos {
        s_factor: DMatrix::zeros(0, 0),
        gram: DMatrix::zeros(0, 0),
    };
    let find = |q: &mpcbf_dsl::Polynomial| -> Sos {
        let d = crate::certify::sos::degree_for(q.degree());
        match sos_sdp::certificate_of_degree(q, p, d) {
            Some((s_factor, gram, _)) => Sos { s_factor, gram },
            None => empty(),
        }
    };
    let law = polynomial_loop::law(&set.k, set.law.as_deref());
    let next = polynomial_loop::deviation_map(map, &set.center, &set.input, &law);
    let q = polynomial_loop::level_polynomial(&next, p, level);
    set.invariance = Some(find(&q.value));
    if set.law.is_some() {
        set.input_certificates = polynomial_loop::input_polynomials(problem, &law, &set.input)
            .iter()
            .map(|q| {
                if q.value.is_zero() {
                    empty()
                } else {
                    find(&q.value)
                }
            })
            .collect();
    }
}

/// `λ` of the polynomial invariance condition, `δ⁺ᵀX⁻¹δ⁺ ≤ λ δᵀX⁻¹δ` on
/// the region: a strict decrease leaves the scalar SOS certificate of the
/// stored set (which verification checks) a margin of `1 − λ` at the
/// boundary.
pub(super) const POLY_CONTRACTION: f64 = 0.98;
