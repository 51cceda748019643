//! Unrolled arithmetic: the dynamics and the safe-set polynomials with their
//! derivatives as straight-line expressions, zero terms elided.

use proc_macro2::{Literal, TokenStream};
use quote::quote;

use super::lit;
use crate::lower::{Lowered, Table};

/// `x[i] * x[i] * x[j]` for a monomial over the variable slice `var`.
fn monomial(powers: &[u8], var: &TokenStream) -> Option<TokenStream> {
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

/// Terms in table order (graded, constant first) and each term as
/// `c * x[i] * x[i] * x[j]`, left to right: exactly the operations of
/// [`Table::eval`], so generated and interpreted controllers compute
/// bit-identical values. (Folding `−c` into a subtraction and eliding zero
/// terms are exact in IEEE arithmetic.)
fn poly_expr(p: &Table) -> TokenStream {
    poly_expr_in(p, &quote!(x))
}

/// [`poly_expr`] over the variable slice `var`.
fn poly_expr_in(p: &Table, var: &TokenStream) -> TokenStream {
    let terms: Vec<(f64, Option<TokenStream>)> = p
        .terms()
        .map(|(c, powers)| (c, monomial(powers, var)))
        .collect();
    expression(&terms)
}

/// A table over `(x, u)` (states first) as an expression: the variables
/// `x[i]` for `i < nx`, then `u[i − nx]`, in table order, as
/// [`Table::eval_with`] multiplies them.
fn map_expr(p: &Table, nx: usize) -> TokenStream {
    let terms: Vec<(f64, Option<TokenStream>)> = p
        .terms()
        .map(|(c, powers)| {
            let mut factors = Vec::new();
            for (i, &e) in powers.iter().enumerate() {
                let v = if i < nx {
                    let il = Literal::usize_unsuffixed(i);
                    quote!(x[#il])
                } else {
                    let il = Literal::usize_unsuffixed(i - nx);
                    quote!(u[#il])
                };
                for _ in 0..e {
                    factors.push(v.clone());
                }
            }
            (c, (!factors.is_empty()).then(|| join(&factors)))
        })
        .collect();
    expression(&terms)
}

/// For polynomial dynamics: the body of `step` (`out[i] = F_i(x, u)`) and
/// of `jacobian` (every entry of `∂F/∂x` and `∂F/∂u` that is not
/// identically zero, after zeroing both).
pub fn map(l: &Lowered) -> Option<(TokenStream, TokenStream)> {
    let map = l.map.as_ref()?;
    let nx = l.dims.nx;
    let step = map.step.iter().enumerate().map(|(i, t)| {
        let e = map_expr(t, nx);
        let il = Literal::usize_unsuffixed(i);
        quote!(out[#il] = #e;)
    });
    let entries = |tables: &[Table], name: &str| -> Vec<TokenStream> {
        let id = proc_macro2::Ident::new(name, proc_macro2::Span::call_site());
        tables
            .iter()
            .enumerate()
            .filter(|(_, t)| t.terms().next().is_some())
            .map(|(k, t)| {
                let e = map_expr(t, nx);
                let kl = Literal::usize_unsuffixed(k);
                quote!(#id[#kl] = #e;)
            })
            .collect()
    };
    let a = entries(&map.jac_x, "a");
    let b = entries(&map.jac_u, "b");
    Some((
        quote!(#(#step)*),
        quote! {
            a.fill(0.0);
            b.fill(0.0);
            #(#a)*
            #(#b)*
        },
    ))
}

/// With continuous-time dynamics: `pub fn field`, the field as the spec
/// writes it, unrolled like the map.
pub fn field(l: &Lowered) -> Option<TokenStream> {
    let tables = l.field.as_ref()?;
    let nx = l.dims.nx;
    let (n, m) = (
        Literal::usize_unsuffixed(nx),
        Literal::usize_unsuffixed(l.dims.nu),
    );
    let rows = tables.iter().enumerate().map(|(i, t)| {
        let e = map_expr(t, nx);
        let il = Literal::usize_unsuffixed(i);
        quote!(out[#il] = #e;)
    });
    // A field that reads no state (or no input) names the argument `_x`
    // (`_u`), so the generated code stays warning-free.
    let uses = |range: std::ops::Range<usize>| {
        tables.iter().any(|t| {
            t.terms()
                .any(|(_, p)| p[range.clone()].iter().any(|&e| e > 0))
        })
    };
    let xa = if uses(0..nx) { quote!(x) } else { quote!(_x) };
    let ua = if uses(nx..nx + l.dims.nu) {
        quote!(u)
    } else {
        quote!(_u)
    };
    Some(quote! {
        /// The continuous-time field `ẋ = f(x) + g(x)·u` as the spec writes
        /// it: the plant that `plant = continuous` certifies, for simulating
        /// it and for tests. The controller plans and verifies on the
        /// discretized model (`Model::step`).
        pub fn field(#xa: &[f64; #n], #ua: &[f64; #m], out: &mut [f64; #n]) {
            #(#rows)*
        }
    })
}

/// Match arms of `local_law` for the sets whose law has terms of degree
/// ≥ 2: `u_i += law_i(d)` with `d = x − x̄`, after the linear law.
pub fn law_arms(l: &Lowered) -> Vec<TokenStream> {
    let d = quote!(d);
    l.sets
        .iter()
        .enumerate()
        .filter_map(|(j, set)| {
            let law = set.law.as_ref()?;
            let d_items = (0..set.center.len()).map(|i| {
                let il = Literal::usize_unsuffixed(i);
                let c = set.center[i];
                if c == 0.0 {
                    quote!(x[#il])
                } else if c > 0.0 {
                    let cl = lit(c);
                    quote!(x[#il] - #cl)
                } else {
                    let cl = lit(-c);
                    quote!(x[#il] + #cl)
                }
            });
            let lines = law
                .iter()
                .enumerate()
                .filter(|(_, t)| t.terms().next().is_some())
                .map(|(i, t)| {
                    let e = poly_expr_in(t, &d);
                    let il = Literal::usize_unsuffixed(i);
                    quote!(u[#il] += #e;)
                });
            let pat = Literal::usize_unsuffixed(j);
            Some(quote!(#pat => {
                let d = [#(#d_items),*];
                #(#lines)*
            }))
        })
        .collect()
}

/// The body of `step`: `out[i] = c_i + Σ A_ij x[j] + Σ B_ij u[j]`, summed in
/// the order of `Model::step`'s default so both agree to the bit.
pub fn dynamics(l: &Lowered) -> TokenStream {
    let (n, m) = (l.dims.nx, l.dims.nu);
    let lines = (0..n).map(|i| {
        let mut terms: Vec<(f64, Option<TokenStream>)> = vec![(l.c_d[i], None)];
        for j in 0..n {
            let jl = Literal::usize_unsuffixed(j);
            terms.push((l.a_d[i * n + j], Some(quote!(x[#jl]))));
        }
        for j in 0..m {
            let jl = Literal::usize_unsuffixed(j);
            terms.push((l.b_d[i * m + j], Some(quote!(u[#jl]))));
        }
        let e = expression(&terms);
        let il = Literal::usize_unsuffixed(i);
        quote!(out[#il] = #e;)
    });
    quote!(#(#lines)*)
}

/// The body of `safe_values`.
pub fn safe_values(l: &Lowered) -> TokenStream {
    let lines = l.safe.iter().enumerate().map(|(i, c)| {
        let e = poly_expr(&c.g);
        let il = Literal::usize_unsuffixed(i);
        quote!(g[#il] = #e;)
    });
    quote!(#(#lines)*)
}

/// Match arms of `safe_gradient` and `safe_hessian`, and the whole
/// `safe_hessian_constant` method.
pub fn derivatives(l: &Lowered) -> (TokenStream, TokenStream, TokenStream) {
    let mut grads = Vec::new();
    let mut hessians = Vec::new();
    let mut constant = Vec::new();
    for (i, c) in l.safe.iter().enumerate() {
        let il = Literal::usize_unsuffixed(i);
        let g_lines = c.gradient.iter().enumerate().map(|(k, d)| {
            let e = poly_expr(d);
            let kl = Literal::usize_unsuffixed(k);
            quote!(grad[#kl] = #e;)
        });
        grads.push(quote!(#il => { #(#g_lines)* }));
        let h_lines = c.hessian.iter().enumerate().map(|(idx, d)| {
            let e = poly_expr(d);
            let idx = Literal::usize_unsuffixed(idx);
            quote!(hess[#idx] = #e;)
        });
        hessians.push(quote!(#il => { #(#h_lines)* }));
        if c.hessian_constant {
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
    // With no constant Hessian the index is not read, so it is not named.
    let method = if pats.is_empty() {
        quote!(
            fn safe_hessian_constant(&self, _: usize) -> bool {
                false
            }
        )
    } else {
        quote!(fn safe_hessian_constant(&self, i: usize) -> bool { #(#pats)||* })
    };
    (quote!(#(#grads)*), quote!(#(#hessians)*), method)
}

/// Match arms of `h` and `h_gradient`: `h_j(x) = 1 − dᵀ P d` with
/// `d = x − x̄_j`, unrolled, summed in the order of `Model::h`'s default
/// (row by row, zero entries elided) so both agree to the bit.
pub fn cbf_arms(l: &Lowered) -> (TokenStream, TokenStream) {
    let mut h_arms = Vec::new();
    let mut g_arms = Vec::new();
    for (j, set) in l.sets.iter().enumerate() {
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
                        (set.p[i * n + k], Some(quote!(d[#kl])))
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
        let pat = Literal::usize_unsuffixed(j);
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
