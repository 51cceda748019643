//! The Riccati recursion's products with the dynamics, `P·A`, `P·B`,
//! `BᵀPB`, `BᵀPA` and `AᵀPA`, in two forms ([`super::riccati::factor`]
//! picks one by size, [`super::pattern::sparse`]):
//! - dense inner products, which unroll fully for small models;
//! - sums of outer products over the nonzero entries of `A` and `B`, found
//!   through their masks ([`super::pattern`]), so that no entry is tested
//!   in the loops.
//!
//! Both forms add every sum's terms in the same order, starting from the
//! same value; a skipped term is a product with an exact zero. So they
//! give the same results to the bit (the closed loops are identical).

use super::Shape;
use super::pattern::{Masks, mask, ones};

/// `pa = P A` (zero beyond column `na`) and `pb = P B`.
#[inline(always)]
pub(super) fn pa_pb(
    masks: Option<&Masks<'_>>,
    a: &[f64],
    b: &[f64],
    s: Shape,
    pm: &[f64],
    pa: &mut [f64],
    pb: &mut [f64],
) {
    let (nx, nu, na) = (s.nx, s.nu, s.na);
    let Some(mk) = masks else {
        for i in 0..nx {
            for j in 0..nx {
                let mut v = 0.0;
                if j < na {
                    for l in 0..na {
                        v += pm[i * nx + l] * a[l * nx + j];
                    }
                }
                pa[i * nx + j] = v;
            }
            for j in 0..nu {
                let mut v = 0.0;
                for l in 0..nx {
                    v += pm[i * nx + l] * b[l * nu + j];
                }
                pb[i * nu + j] = v;
            }
        }
        return;
    };
    pa.fill(0.0);
    pb.fill(0.0);
    for l in 0..na {
        for j in ones(mask(mk.a_rows, l), na) {
            let alj = a[l * nx + j];
            for i in 0..nx {
                pa[i * nx + j] += pm[i * nx + l] * alj;
            }
        }
    }
    for l in 0..nx {
        for j in ones(mask(mk.b_rows, l), nu) {
            let blj = b[l * nu + j];
            for i in 0..nx {
                pb[i * nu + j] += pm[i * nx + l] * blj;
            }
        }
    }
}

/// `ruu = R̃ + BᵀPB` and `rux = M̃ᵀ + BᵀPA` (zero beyond column `na` but
/// for `M̃ᵀ`).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn ruu_rux(
    masks: Option<&Masks<'_>>,
    b: &[f64],
    s: Shape,
    rt: &[f64],
    mt: &[f64],
    pb: &[f64],
    pa: &[f64],
    ruu: &mut [f64],
    rux: &mut [f64],
) {
    let (nx, nu, na) = (s.nx, s.nu, s.na);
    let Some(mk) = masks else {
        for a in 0..nu {
            for c in 0..nu {
                let mut v = rt[a * nu + c];
                for l in 0..nx {
                    v += b[l * nu + a] * pb[l * nu + c];
                }
                ruu[a * nu + c] = v;
            }
            for j in 0..nx {
                let mut v = mt[j * nu + a];
                if j < na {
                    for l in 0..nx {
                        v += b[l * nu + a] * pa[l * nx + j];
                    }
                }
                rux[a * nx + j] = v;
            }
        }
        return;
    };
    for a in 0..nu {
        for c in 0..nu {
            ruu[a * nu + c] = rt[a * nu + c];
        }
        for j in 0..nx {
            rux[a * nx + j] = mt[j * nu + a];
        }
    }
    for l in 0..nx {
        for a in ones(mask(mk.b_rows, l), nu) {
            let bla = b[l * nu + a];
            for c in 0..nu {
                ruu[a * nu + c] += bla * pb[l * nu + c];
            }
            for j in 0..na {
                rux[a * nx + j] += bla * pa[l * nx + j];
            }
        }
    }
}

/// `pn += AᵀPA` on the leading `na × na` block.
#[inline(always)]
pub(super) fn add_apa(masks: Option<&Masks<'_>>, a: &[f64], s: Shape, pa: &[f64], pn: &mut [f64]) {
    let (nx, na) = (s.nx, s.na);
    let Some(mk) = masks else {
        for i in 0..na {
            for j in 0..na {
                let mut v = pn[i * nx + j];
                for l in 0..na {
                    v += a[l * nx + i] * pa[l * nx + j];
                }
                pn[i * nx + j] = v;
            }
        }
        return;
    };
    for l in 0..na {
        for i in ones(mask(mk.a_rows, l), na) {
            let ali = a[l * nx + i];
            for j in 0..na {
                pn[i * nx + j] += ali * pa[l * nx + j];
            }
        }
    }
}
