//! Unrolled arithmetic: the dynamics and the safe-set polynomials with their
//! derivatives as straight-line expressions, zero terms elided.

use mpcbf_dsl::{Polynomial, Problem};
use nalgebra::DMatrix;
use proc_macro2::{Literal, TokenStream};
use quote::quote;

use super::lit;

/// `x[i] * x[i] * x[j]` for a monomial over the variable slice `var`.
fn monomial(powers: &[u32], var: &TokenStream) -> Option<TokenStream> {
    let mut factors = Vec::new();
    for (i, &e) in powers.iter().enumerate() {
        let i = Literal::usize_unsuffixed(i);
        for _ in 0..e {
            factors.push(quote!(#var[#i]));
        }
    }
    if factors.is_empty() {
        None
    } else {
        Some(join(&factors))
    }
}

fn join(factors: &[TokenStream]) -> TokenStream {
    let mut it = factors.iter();
    let first = it.next().cloned().unwrap_or_default();
    it.fold(first, |acc, f| quote!(#acc * #f))
}

/// `Σ c · monomial` as one expression, signs folded in, `0.0` if empty.
pub fn expression(terms: &[(f64, Option<TokenStream>)]) -> TokenStream {
    let mut out: Option<TokenStream> = None;
    for (c, m) in terms {
        if *c == 0.0 {
            continue;
        }
        let mag = c.abs();
        let magl = lit(mag);
        let term = match m {
            None => magl,
            Some(m) if mag == 1.0 => m.clone(),
            Some(m) => quote!(#magl * #m),
        };
        out = Some(match out {
            None if *c < 0.0 => quote!(-#term),
            None => term,
            Some(acc) if *c < 0.0 => quote!(#acc - #term),
            Some(acc) => quote!(#acc + #term),
        });
    }
    out.unwrap_or_else(|| quote!(0.0))
}

/// Terms in graded order (constant first) and each term as
/// `c * x[i] * x[i] * x[j]`, left to right: exactly the operations of the
/// interpreted model and of `Polynomial::eval`, so generated and
/// interpreted controllers compute bit-identical values. (Folding `−c`
/// into a subtraction and eliding zero terms are exact in IEEE arithmetic.)
fn poly_expr(p: &Polynomial) -> TokenStream {
    let x = quote!(x);
    let terms: Vec<(f64, Option<TokenStream>)> =
        p.terms().map(|(m, c)| (c, monomial(&m.0, &x))).collect();
    expression(&terms)
}

/// The body of `step`: `out[i] = c_i + Σ A_ij x[j] + Σ B_ij u[j]`, summed in
/// the order of `Model::step`'s default so both agree to the bit.
pub fn dynamics(a: &DMatrix<f64>, b: &DMatrix<f64>, c: &[f64]) -> TokenStream {
    let lines = (0..a.nrows()).map(|i| {
        let mut terms: Vec<(f64, Option<TokenStream>)> = vec![(c[i], None)];
        for j in 0..a.ncols() {
            let jl = Literal::usize_unsuffixed(j);
            terms.push((a[(i, j)], Some(quote!(x[#jl]))));
        }
        for j in 0..b.ncols() {
            let jl = Literal::usize_unsuffixed(j);
            terms.push((b[(i, j)], Some(quote!(u[#jl]))));
        }
        let e = expression(&terms);
        let il = Literal::usize_unsuffixed(i);
        quote!(out[#il] = #e;)
    });
    quote!(#(#lines)*)
}

/// The body of `safe_values`.
pub fn safe_values(p: &Problem) -> TokenStream {
    let lines = p.safe_set.iter().enumerate().map(|(i, c)| {
        let e = poly_expr(&c.g);
        let il = Literal::usize_unsuffixed(i);
        quote!(g[#il] = #e;)
    });
    quote!(#(#lines)*)
}

/// Match arms of `safe_gradient` and `safe_hessian`, and the body of
/// `safe_hessian_constant`.
pub fn derivatives(p: &Problem) -> (TokenStream, TokenStream, TokenStream) {
    let n = p.n();
    let mut grads = Vec::new();
    let mut hessians = Vec::new();
    let mut constant = Vec::new();
    for (i, c) in p.safe_set.iter().enumerate() {
        let il = Literal::usize_unsuffixed(i);
        let g_lines = (0..n).map(|k| {
            let e = poly_expr(&c.g.derivative(k));
            let kl = Literal::usize_unsuffixed(k);
            quote!(grad[#kl] = #e;)
        });
        grads.push(quote!(#il => { #(#g_lines)* }));
        let mut all_constant = true;
        let h_lines: Vec<TokenStream> = (0..n)
            .flat_map(|a| (0..n).map(move |b| (a, b)))
            .map(|(a, b)| {
                let d = c.g.derivative(a).derivative(b);
                all_constant &= d.degree() == 0;
                let e = poly_expr(&d);
                let idx = Literal::usize_unsuffixed(a * n + b);
                quote!(hess[#idx] = #e;)
            })
            .collect();
        hessians.push(quote!(#il => { #(#h_lines)* }));
        if all_constant {
            constant.push(i);
        }
    }
    // Runs of consecutive indices become range tests, which is what a
    // reviewer (and clippy) would write; macro arguments would not be
    // formatted by prettyplease, so plain comparisons are emitted.
    let mut pats = Vec::new();
    let mut k = 0;
    while k < constant.len() {
        let start = constant[k];
        let mut end = start;
        while k + 1 < constant.len() && constant[k + 1] == end + 1 {
            k += 1;
            end += 1;
        }
        let (a, b) = (
            Literal::usize_unsuffixed(start),
            Literal::usize_unsuffixed(end),
        );
        pats.push(match (start, end) {
            (s, e) if s == e => quote!(i == #a),
            (0, _) => quote!(i <= #b),
            _ => quote!((#a..=#b).contains(&i)),
        });
        k += 1;
    }
    let const_body = if pats.is_empty() {
        quote!(let _ = i; false)
    } else {
        quote!(#(#pats)||*)
    };
    (quote!(#(#grads)*), quote!(#(#hessians)*), const_body)
}

/// Match arms of `h` and `h_gradient`: `h_j(x) = 1 − dᵀ P d` with
/// `d = x − x̄_j`, unrolled, summed in the order of `Model::h`'s default
/// (row by row, zero entries elided) so both agree to the bit.
pub fn cbf_arms(cert: &crate::certificate::Certificate) -> (TokenStream, TokenStream) {
    let mut h_arms = Vec::new();
    let mut g_arms = Vec::new();
    let last = cert.sets.len().saturating_sub(1);
    for (j, set) in cert.sets.iter().enumerate() {
        let n = set.center.len();
        let d_items = (0..n).map(|i| {
            let il = Literal::usize_unsuffixed(i);
            let c = set.center[i];
            if c == 0.0 {
                quote!(x[#il])
            } else {
                let cl = lit(c.abs());
                if c > 0.0 {
                    quote!(x[#il] - #cl)
                } else {
                    quote!(x[#il] + #cl)
                }
            }
        });
        let rows: Vec<TokenStream> = (0..n)
            .map(|i| {
                let terms: Vec<(f64, Option<TokenStream>)> = (0..n)
                    .map(|k| {
                        let kl = Literal::usize_unsuffixed(k);
                        (set.x_inv[(i, k)], Some(quote!(d[#kl])))
                    })
                    .collect();
                expression(&terms)
            })
            .collect();
        let quad = rows.iter().enumerate().map(|(i, r)| {
            let il = Literal::usize_unsuffixed(i);
            quote!(d[#il] * (#r))
        });
        let quad = join_sum(quad.collect());
        let pat = if j == last {
            quote!(_)
        } else {
            let jl = Literal::usize_unsuffixed(j);
            quote!(#jl)
        };
        let d_items: Vec<TokenStream> = d_items.collect();
        h_arms.push(quote!(#pat => {
            let d = [#(#d_items),*];
            1.0 - (#quad)
        }));
        let g_lines = rows.iter().enumerate().map(|(i, r)| {
            let il = Literal::usize_unsuffixed(i);
            quote!(out[#il] = -2.0 * (#r);)
        });
        g_arms.push(quote!(#pat => {
            let d = [#(#d_items),*];
            #(#g_lines)*
        }));
    }
    (quote!(#(#h_arms)*), quote!(#(#g_arms)*))
}

fn join_sum(terms: Vec<TokenStream>) -> TokenStream {
    let mut it = terms.into_iter();
    let first = it.next().unwrap_or_else(|| quote!(0.0));
    it.fold(first, |acc, t| quote!(#acc + #t))
}
