//! The solver written out for one model: the interior point's products
//! with `A_d` and `B_d` (`mpcbf_runtime::ipm::Kernels`) as straight-line
//! code over fixed-size arrays, the matrices' entries as literals.
//!
//! What the generator knows and the generic solver finds out at run time:
//! - which entries are zero (their terms are not written);
//! - which entries are one (a term is the operand alone, `−1` its
//!   negation);
//! - the solver's state `ξ = (x, u_prev)`: the rate block's identity in
//!   `B̄` and the zero rows of `Ā` are structure, not data.
//!
//! Every sum is written with the generic code's terms in its order and
//! grouping, starting from the same value (`mpcbf_runtime::ipm::products`,
//! the rollouts and the adjoint recursion), so the two solvers agree to the
//! bit up to the sign of an exact zero. Affine dynamics only: a polynomial
//! model's solver linearizes along the horizon, so its matrices change
//! every stage and it keeps the generic products.

use proc_macro2::{Ident, Literal, Span, TokenStream};
use quote::{format_ident, quote};

use super::{lit, type_name};
use crate::lower::Lowered;

/// The solver's matrices in its state `ξ`: `Ā` (`xi × xi`), `B̄`
/// (`xi × nu`), `c̄` (`xi`), as the runtime's controller builds them from
/// the model's `A_d`, `B_d`, `c_d` (`controller/setup.rs`).
pub(crate) struct XiModel {
    pub xi: usize,
    pub nx: usize,
    pub nu: usize,
    pub a: Vec<f64>,
    pub b: Vec<f64>,
    pub c: Vec<f64>,
}

impl XiModel {
    pub(crate) fn of(l: &Lowered) -> XiModel {
        let d = l.dims;
        let (nx, nu) = (d.nx, d.nu);
        let xi = nx + if d.rate { nu } else { 0 };
        let mut a = vec![0.0; xi * xi];
        let mut b = vec![0.0; xi * nu];
        let mut c = vec![0.0; xi];
        for i in 0..nx {
            for j in 0..nx {
                a[i * xi + j] = l.a_d.get(i * nx + j).copied().unwrap_or(0.0);
            }
            for j in 0..nu {
                b[i * nu + j] = l.b_d.get(i * nu + j).copied().unwrap_or(0.0);
            }
            c[i] = l.c_d.get(i).copied().unwrap_or(0.0);
        }
        if d.rate {
            for j in 0..nu {
                b[(nx + j) * nu + j] = 1.0;
            }
        }
        XiModel {
            xi,
            nx,
            nu,
            a,
            b,
            c,
        }
    }

    fn a(&self, i: usize, j: usize) -> f64 {
        self.a[i * self.xi + j]
    }

    fn b(&self, i: usize, j: usize) -> f64 {
        self.b[i * self.nu + j]
    }
}

/// The name of a model's kernel type.
pub(super) fn kernels_name(l: &Lowered) -> Ident {
    format_ident!("{}Kernels", type_name(&l.name))
}

/// The `type Kernels` of the model: the written-out kernels for affine
/// dynamics, the generic products otherwise.
pub(super) fn kernels_type(l: &Lowered) -> TokenStream {
    if l.dims.nonlinear {
        quote!(::mpcbf_runtime::ipm::Generic)
    } else {
        let k = kernels_name(l);
        quote!(#k)
    }
}

/// `operand[index]`.
fn at(operand: &str, index: usize) -> TokenStream {
    let o = Ident::new(operand, Span::call_site());
    let i = Literal::usize_unsuffixed(index);
    quote!(#o[#i])
}

/// A left-to-right sum: `start` (or the first term) and then each term
/// `coefficient · operand`, with zero coefficients left out (their products
/// are exact zeros), ones as the operand alone and minus ones as its
/// negation. `None` when there is nothing to add and no start.
fn sum(start: Option<TokenStream>, terms: &[(f64, TokenStream)]) -> Option<TokenStream> {
    let mut acc = start;
    for (k, v) in terms {
        let k = *k;
        if k == 0.0 {
            continue;
        }
        let neg = k < 0.0;
        let product = product(k.abs(), v);
        acc = Some(match (acc, neg) {
            (None, false) => product,
            (None, true) => quote!(-#product),
            (Some(a), false) => quote!(#a + #product),
            (Some(a), true) => quote!(#a - #product),
        });
    }
    acc
}

/// `magnitude · v`, or `v` alone for a unit magnitude (exact).
fn product(magnitude: f64, v: &TokenStream) -> TokenStream {
    if magnitude == 1.0 {
        v.clone()
    } else {
        let l = lit(magnitude);
        quote!(#l * #v)
    }
}

/// A sum that starts from the exact zero of the generic code's
/// accumulator, which the generic code then adds to others as one value,
/// with its number of terms; `None` when every term is zero.
fn group(terms: &[(f64, TokenStream)]) -> Option<(TokenStream, usize)> {
    let n = terms.iter().filter(|(k, _)| *k != 0.0).count();
    sum(None, terms).map(|s| (s, n))
}

/// `a + b + …` of optional parts, `0.0` for none. Sums are left to right, so
/// the first part needs no parentheses and later ones of several terms do.
fn plus(parts: &[Option<(TokenStream, usize)>]) -> TokenStream {
    let mut acc: Option<TokenStream> = None;
    for (p, n) in parts.iter().flatten() {
        acc = Some(match acc {
            None => p.clone(),
            Some(a) if *n > 1 => quote!(#a + (#p)),
            Some(a) => quote!(#a + #p),
        });
    }
    acc.unwrap_or(quote!(0.0))
}

/// Fixed-size views of the slices, or `false` when a length differs.
fn views(inputs: &[(&str, usize)], outputs: &[(&str, usize)]) -> TokenStream {
    let names: Vec<Ident> = inputs
        .iter()
        .chain(outputs)
        .map(|(n, _)| Ident::new(n, Span::call_site()))
        .collect();
    let conv = inputs
        .iter()
        .map(|(n, len)| {
            let n = Ident::new(n, Span::call_site());
            let len = Literal::usize_unsuffixed(*len);
            quote!(<&[f64; #len]>::try_from(#n))
        })
        .chain(outputs.iter().map(|(n, len)| {
            let n = Ident::new(n, Span::call_site());
            let len = Literal::usize_unsuffixed(*len);
            quote!(<&mut [f64; #len]>::try_from(#n))
        }));
    let pats = names.iter().map(|n| quote!(Ok(#n)));
    quote! {
        let (#(#pats),*) = (#(#conv),*) else {
            return false;
        };
    }
}

/// The kernels' type and its `Kernels` implementation, or nothing for a
/// polynomial model.
pub(super) fn kernels(l: &Lowered) -> TokenStream {
    if l.dims.nonlinear {
        return TokenStream::new();
    }
    let m = XiModel::of(l);
    let (xi, nx, nu) = (m.xi, m.nx, m.nu);
    let name = kernels_name(l);
    let ty = type_name(&l.name);
    let rt = quote!(::mpcbf_runtime);
    let arr = |v: &[f64]| {
        let items = v.iter().map(|x| lit(*x));
        quote!([#(#items),*])
    };
    let (a_arr, b_arr, c_arr) = (arr(&m.a), arr(&m.b), arr(&m.c));
    let (xx, xu) = (
        Literal::usize_unsuffixed(xi * xi),
        Literal::usize_unsuffixed(xi * nu),
    );
    let xi_l = Literal::usize_unsuffixed(xi);

    let (roll, fwd) = rollout_rows(&m);
    let (adj_u, adj_x) = adjoint_rows(&m);
    let papb = pa_pb_rows(&m);
    let rr = ruu_rux_rows(&m);
    let apa = apa_rows(&m);
    let curvature = curvature(l, xi);
    let v_roll = views(&[("x", xi), ("u", nu)], &[("next", xi)]);
    let v_fwd = views(&[("dx", xi), ("du", nu)], &[("next", xi)]);
    let v_adj_u = views(&[("gu", nu), ("lam", xi)], &[("out", nu)]);
    let v_adj_x = views(&[("gx", xi), ("lam", xi)], &[("out", xi)]);
    let v_papb = views(&[("pm", xi * xi)], &[("pa", xi * xi), ("pb", xi * nu)]);
    let v_rr = views(
        &[
            ("rt", nu * nu),
            ("mt", xi * nu),
            ("pb", xi * nu),
            ("pa", xi * xi),
        ],
        &[("ruu", nu * nu), ("rux", nu * xi)],
    );
    let v_apa = views(&[("pa", xi * xi)], &[("pn", xi * xi)]);
    let doc = format!(
        " The interior point's products with [`{ty}`]'s dynamics, written out: \
         the solver's state has {xi} entries ({nx} states{}), {nu} input(s). \
         Zero entries of `A_d` and `B_d` have no term, unit entries no \
         multiplication; every sum keeps the generic solver's order, so both \
         give the same numbers (`mpcbf_runtime::ipm::Kernels`).",
        if xi > nx {
            " and the previous input"
        } else {
            ""
        }
    );
    quote! {
        #[doc = #doc]
        #[derive(Debug, Clone, Copy)]
        pub struct #name;

        impl #name {
            /// `Ā`, the solver's state matrix (row-major).
            const A_BAR: [f64; #xx] = #a_arr;
            /// `B̄`.
            const B_BAR: [f64; #xu] = #b_arr;
            /// `c̄`.
            const C_BAR: [f64; #xi_l] = #c_arr;
        }

        impl #rt::ipm::Kernels for #name {
            const WRITTEN: bool = true;

            #[inline(always)]
            fn matches(a: &[f64], b: &[f64], c: &[f64]) -> bool {
                a == Self::A_BAR.as_slice()
                    && b == Self::B_BAR.as_slice()
                    && c == Self::C_BAR.as_slice()
            }

            #[inline(always)]
            fn rollout(x: &[f64], u: &[f64], next: &mut [f64]) -> bool {
                #v_roll
                #(#roll)*
                true
            }

            #[inline(always)]
            fn forward(dx: &[f64], du: &[f64], next: &mut [f64]) -> bool {
                #v_fwd
                #(#fwd)*
                true
            }

            #[inline(always)]
            fn adjoint_u(gu: &[f64], lam: &[f64], out: &mut [f64]) -> bool {
                #v_adj_u
                #(#adj_u)*
                true
            }

            #[inline(always)]
            fn adjoint_x(gx: &[f64], lam: &[f64], out: &mut [f64]) -> bool {
                #v_adj_x
                #(#adj_x)*
                true
            }

            #[inline(always)]
            fn pa_pb(pm: &[f64], pa: &mut [f64], pb: &mut [f64]) -> bool {
                #v_papb
                #(#papb)*
                true
            }

            #[inline(always)]
            fn ruu_rux(
                rt: &[f64],
                mt: &[f64],
                pb: &[f64],
                pa: &[f64],
                ruu: &mut [f64],
                rux: &mut [f64],
            ) -> bool {
                #v_rr
                #(#rr)*
                true
            }

            #[inline(always)]
            fn add_apa(pa: &[f64], pn: &mut [f64]) -> bool {
                #v_apa
                #(#apa)*
                true
            }

            #curvature
        }
    }
}

/// x⁺ = c + A x + B u and Δx⁺ = A Δx + B Δu, row by row.
fn rollout_rows(m: &XiModel) -> (Vec<TokenStream>, Vec<TokenStream>) {
    let (xi, nx, nu) = (m.xi, m.nx, m.nu);
    let mut roll = Vec::new();
    let mut fwd = Vec::new();
    for i in 0..xi {
        let ax: Vec<_> = (0..nx).map(|l| (m.a(i, l), at("x", l))).collect();
        let bu: Vec<_> = (0..nu).map(|j| (m.b(i, j), at("u", j))).collect();
        let (ax, bu) = (group(&ax), group(&bu));
        let c = (m.c[i] != 0.0).then(|| (lit(m.c[i]), 1));
        let out = at("next", i);
        let r = plus(&[c, ax.clone(), bu.clone()]);
        roll.push(quote!(#out = #r;));
        let dax: Vec<_> = (0..nx).map(|l| (m.a(i, l), at("dx", l))).collect();
        let dbu: Vec<_> = (0..nu).map(|j| (m.b(i, j), at("du", j))).collect();
        let f = plus(&[group(&dax), group(&dbu)]);
        fwd.push(quote!(#out = #f;));
    }
    (roll, fwd)
}

/// gu + B̄ᵀλ and gx + Āᵀλ, column by column.
fn adjoint_rows(m: &XiModel) -> (Vec<TokenStream>, Vec<TokenStream>) {
    let (xi, nx, nu) = (m.xi, m.nx, m.nu);
    let adj_u: Vec<_> = (0..nu)
        .map(|j| {
            let t: Vec<_> = (0..xi).map(|i| (m.b(i, j), at("lam", i))).collect();
            let (o, s) = (at("out", j), sum(Some(at("gu", j)), &t));
            quote!(#o = #s;)
        })
        .collect();
    let adj_x: Vec<_> = (0..xi)
        .map(|j| {
            let t: Vec<_> = (0..nx)
                .filter(|_| j < nx)
                .map(|i| (m.a(i, j), at("lam", i)))
                .collect();
            let (o, s) = (at("out", j), sum(Some(at("gx", j)), &t));
            quote!(#o = #s;)
        })
        .collect();
    (adj_u, adj_x)
}

/// P A (zero beyond column nx) and P B.
fn pa_pb_rows(m: &XiModel) -> Vec<TokenStream> {
    let (xi, nx, nu) = (m.xi, m.nx, m.nu);
    let mut papb = Vec::new();
    for i in 0..xi {
        for j in 0..xi {
            let t: Vec<_> = (0..nx)
                .filter(|_| j < nx)
                .map(|l| (m.a(l, j), at("pm", i * xi + l)))
                .collect();
            let (o, s) = (at("pa", i * xi + j), sum(None, &t).unwrap_or(quote!(0.0)));
            papb.push(quote!(#o = #s;));
        }
        for j in 0..nu {
            let t: Vec<_> = (0..xi).map(|l| (m.b(l, j), at("pm", i * xi + l))).collect();
            let (o, s) = (at("pb", i * nu + j), sum(None, &t).unwrap_or(quote!(0.0)));
            papb.push(quote!(#o = #s;));
        }
    }
    papb
}

/// R̃ + B̄ᵀPB̄ and M̃ᵀ + B̄ᵀPĀ.
fn ruu_rux_rows(m: &XiModel) -> Vec<TokenStream> {
    let (xi, nx, nu) = (m.xi, m.nx, m.nu);
    let mut rr = Vec::new();
    for a in 0..nu {
        for c in 0..nu {
            let t: Vec<_> = (0..xi).map(|l| (m.b(l, a), at("pb", l * nu + c))).collect();
            let (o, s) = (at("ruu", a * nu + c), sum(Some(at("rt", a * nu + c)), &t));
            rr.push(quote!(#o = #s;));
        }
        for j in 0..xi {
            let t: Vec<_> = (0..xi)
                .filter(|_| j < nx)
                .map(|l| (m.b(l, a), at("pa", l * xi + j)))
                .collect();
            let (o, s) = (at("rux", a * xi + j), sum(Some(at("mt", j * nu + a)), &t));
            rr.push(quote!(#o = #s;));
        }
    }
    rr
}

/// pn += ĀᵀPĀ on the leading block.
fn apa_rows(m: &XiModel) -> Vec<TokenStream> {
    let (xi, nx) = (m.xi, m.nx);
    let mut apa = Vec::new();
    for i in 0..nx {
        for j in 0..nx {
            let t: Vec<_> = (0..nx).map(|l| (m.a(l, i), at("pa", l * xi + j))).collect();
            let o = at("pn", i * xi + j);
            let nonzero: Vec<&(f64, TokenStream)> = t.iter().filter(|(k, _)| *k != 0.0).collect();
            match nonzero[..] {
                [] => {}
                // One term is `+=` or `-=`: the same single addition.
                [(k, v)] => {
                    let p = product(k.abs(), v);
                    apa.push(if *k < 0.0 {
                        quote!(#o -= #p;)
                    } else {
                        quote!(#o += #p;)
                    });
                }
                _ => {
                    let s = sum(Some(o.clone()), &t);
                    apa.push(quote!(#o = #s;));
                }
            }
        }
    }
    apa
}

/// `add_curvature` when every concave safe-set row has a constant Hessian
/// and one of them is curved, else nothing (the generic classes run). The
/// generic code adds `(−w_i)·H_ab` to every entry, row after row; each
/// written term is that product (`w_i·|H_ab|` added or subtracted, exact),
/// in the same order, and zero entries have none.
fn curvature(l: &Lowered, xi: usize) -> TokenStream {
    use mpcbf_runtime::SafeKind;
    let nx = l.dims.nx;
    let concave: Vec<(usize, &crate::lower::SafeConstraint)> = l
        .safe
        .iter()
        .enumerate()
        .filter(|(_, c)| c.kind == SafeKind::Concave)
        .collect();
    if concave.is_empty() || concave.iter().any(|(_, c)| !c.hessian_constant) {
        return TokenStream::new();
    }
    let (mut lines, origin) = (Vec::new(), vec![0.0; nx]);
    for (i, c) in &concave {
        for (idx, t) in c.hessian.iter().enumerate().take(nx * nx) {
            // A constant Hessian: its value anywhere.
            let h = t.eval(&origin);
            if h == 0.0 {
                continue;
            }
            let (a, b) = (idx / nx, idx % nx);
            let o = at("hxx", a * xi + b);
            let p = product(h.abs(), &at("w", *i));
            // −w·H: added for a negative entry, subtracted for a positive.
            lines.push(if h < 0.0 {
                quote!(#o += #p;)
            } else {
                quote!(#o -= #p;)
            });
        }
    }
    if lines.is_empty() {
        return TokenStream::new();
    }
    let v = views(&[("w", l.dims.n_safe)], &[("hxx", xi * xi)]);
    quote! {
        #[inline(always)]
        fn add_curvature(w: &[f64], hxx: &mut [f64]) -> bool {
            #v
            #(#lines)*
            true
        }
    }
}
