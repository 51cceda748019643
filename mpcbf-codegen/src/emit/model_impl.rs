//! The generated `Model` implementation: the dynamics, the safe set and
//! its derivatives, the terminal sets' `h`, the cost, the tube and the
//! routes, unrolled where the data is known.

use mpcbf_runtime::SafeKind;
use proc_macro2::{Ident, Literal, Span, TokenStream};
use quote::quote;

use super::{Lits, type_name, unrolled};
use crate::lower::Lowered;

/// `impl Model for <System>`, given the arms of `terminal` and the tube's
/// and the routes' methods.
pub(super) fn implementation(
    l: &Lowered,
    set_arms: &[TokenStream],
    tube_fn: &TokenStream,
    route_fn: &TokenStream,
) -> TokenStream {
    let ty = Ident::new(&type_name(&l.name), Span::call_site());
    let rt = quote!(::mpcbf_runtime);
    let kernels_ty = super::solver::kernels_type(l);
    let Lits {
        n: n_l,
        m: m_l,
        nn,
        n_safe: ns_l,
        ..
    } = Lits::of(l);
    // Polynomial dynamics: the map replaces the matrices in `step`, and the
    // model gains `jacobian` (and `local_law` for polynomial laws).
    let poly_map = unrolled::map(l);
    let step_body = match &poly_map {
        Some((step, _)) => step.clone(),
        None => unrolled::dynamics(l),
    };
    let safe_values = unrolled::safe_values(l);
    let kinds = safe_kinds(l);
    let (grad_arms, hess_arms, const_hess) = unrolled::derivatives(l);
    let (h_arms, h_grad_arms) = unrolled::cbf_arms(l);
    let jacobian_fn = match &poly_map {
        Some((_, body)) => jacobian_fn(l, body),
        None => quote!(),
    };
    let law_fn = law_fn(l);
    let doc_step = step_doc(l);
    let step_x = length_view(
        l.map.is_some() || l.a_d.iter().any(|v| *v != 0.0),
        "x",
        &n_l,
        "out",
    );
    let step_u = length_view(
        l.map.is_some() || l.b_d.iter().any(|v| *v != 0.0),
        "u",
        &m_l,
        "out",
    );
    let (safe_x, grad_x, hess_x) = safe_views(l);
    let doc_safe = safe_doc(l);
    quote! {
        impl #rt::Model for #ty {
            type Kernels = #kernels_ty;
            fn dims(&self) -> #rt::Dims { DIMS }
            fn a(&self) -> &[f64] { &A_D }
            fn b(&self) -> &[f64] { &B_D }
            fn c(&self) -> &[f64] { &C_D }
            #doc_step
            #[inline]
            fn step(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
                #step_x
                #step_u
                let Some(out) = out.first_chunk_mut::<#n_l>() else { return };
                #step_body
            }
            #jacobian_fn
            #law_fn
            fn u_lower(&self) -> &[f64] { &U_LOWER }
            fn u_upper(&self) -> &[f64] { &U_UPPER }
            fn rows(&self) -> &[f64] { &INPUT_ROWS }
            fn rows_rhs(&self) -> &[f64] { &INPUT_ROWS_RHS }
            fn safe_kind(&self, i: usize) -> #rt::SafeKind {
                match i {
                    #(#kinds)*
                    _ => #rt::SafeKind::Other,
                }
            }
            #[doc = #doc_safe]
            #[inline]
            fn safe_values(&self, x: &[f64], g: &mut [f64]) {
                #safe_x
                let Some(g) = g.first_chunk_mut::<#ns_l>() else { return };
                #safe_values
            }
            fn safe_gradient(&self, i: usize, x: &[f64], grad: &mut [f64]) {
                #grad_x
                let Some(grad) = grad.first_chunk_mut::<#n_l>() else { return };
                match i {
                    #grad_arms
                    _ => grad.fill(f64::NAN),
                }
            }
            fn safe_hessian(&self, i: usize, x: &[f64], hess: &mut [f64]) {
                #hess_x
                let Some(hess) = hess.first_chunk_mut::<#nn>() else { return };
                match i {
                    #hess_arms
                    _ => hess.fill(f64::NAN),
                }
            }
            #const_hess
            fn terminal(&self, j: usize) -> #rt::TerminalSet<'_> {
                match j {
                    #(#set_arms)*
                    _ => NO_SET,
                }
            }
            /// `h_j(x) = 1 − (x − x̄_j)ᵀ P_j (x − x̄_j)`, unrolled; NaN, which
            /// is outside every set, for a short `x` or a set out of range.
            #[inline]
            fn h(&self, j: usize, x: &[f64]) -> f64 {
                let Some(x) = x.first_chunk::<#n_l>() else { return f64::NAN };
                match j {
                    #h_arms
                    _ => f64::NAN,
                }
            }
            /// `∇h_j(x) = −2 P_j (x − x̄_j)`, unrolled.
            fn h_gradient(&self, j: usize, x: &[f64], out: &mut [f64]) {
                let Some(x) = x.first_chunk::<#n_l>() else {
                    out.fill(f64::NAN);
                    return;
                };
                let Some(out) = out.first_chunk_mut::<#n_l>() else { return };
                match j {
                    #h_grad_arms
                    _ => out.fill(f64::NAN),
                }
            }
            fn cost(&self) -> #rt::Cost<'_> {
                #rt::Cost { q: &Q, r: &R, s: &S, p: &P_TERMINAL, goal: &GOAL, goal_input: &GOAL_INPUT }
            }
            #tube_fn
            #route_fn
        }
    }
}

/// `safe_kind`'s arms: each safe-set constraint's class.
fn safe_kinds(l: &Lowered) -> Vec<TokenStream> {
    let rt = quote!(::mpcbf_runtime);
    l.safe
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let kind = match c.kind {
                SafeKind::Concave => quote!(Concave),
                SafeKind::Convex => quote!(Convex),
                SafeKind::Other => quote!(Other),
            };
            let i = Literal::usize_unsuffixed(i);
            quote!(#i => #rt::SafeKind::#kind,)
        })
        .collect()
}

/// A fixed-size view of an input slice, or, when the unrolled body never
/// reads it, only its length check: either way a short slice fills the
/// output with NaN and returns, and no name goes unused.
fn length_view(used: bool, name: &str, len: &Literal, out: &str) -> TokenStream {
    let id = Ident::new(name, Span::call_site());
    let out = Ident::new(out, Span::call_site());
    if used {
        quote! {
            let Some(#id) = #id.first_chunk::<#len>() else {
                #out.fill(f64::NAN);
                return;
            };
        }
    } else if len.to_string() == "1" {
        quote! {
            if #id.is_empty() {
                #out.fill(f64::NAN);
                return;
            }
        }
    } else {
        quote! {
            if #id.len() < #len {
                #out.fill(f64::NAN);
                return;
            }
        }
    }
}

/// `jacobian` of a polynomial map: `body` fills `a` and `b`.
fn jacobian_fn(l: &Lowered, body: &TokenStream) -> TokenStream {
    let (n, m) = (l.dims.nx, l.dims.nu);
    let Lits {
        n: n_l,
        m: m_l,
        nn,
        nm,
        ..
    } = Lits::of(l);
    let map = l.map.as_ref().expect("a map goes with its body");
    let used = |tables: &[crate::lower::Table], from: usize, to: usize| {
        tables.iter().any(|t| {
            t.terms().any(|(_, p)| {
                p.iter()
                    .enumerate()
                    .any(|(i, e)| *e > 0 && (from..to).contains(&i))
            })
        })
    };
    let nxu = n + m;
    let uses_x = used(&map.jac_x, 0, n) || used(&map.jac_u, 0, n);
    let uses_u = used(&map.jac_x, n, nxu) || used(&map.jac_u, n, nxu);
    let jx = length_view(uses_x, "x", &n_l, "a");
    let ju = length_view(uses_u, "u", &m_l, "a");
    quote! {
        /// `∂F/∂x` and `∂F/∂u` of the polynomial map, unrolled:
        /// entries that are identically zero are only zeroed.
        #[inline]
        fn jacobian(&self, x: &[f64], u: &[f64], a: &mut [f64], b: &mut [f64]) {
            #jx
            #ju
            let Some(a) = a.first_chunk_mut::<#nn>() else { return };
            let Some(b) = b.first_chunk_mut::<#nm>() else { return };
            #body
        }
    }
}

/// `local_law`, for a spec with a polynomial law; nothing otherwise (the
/// trait's default applies `ū + K (x − x̄)`).
fn law_fn(l: &Lowered) -> TokenStream {
    let rt = quote!(::mpcbf_runtime);
    let Lits { n: n_l, m: m_l, .. } = Lits::of(l);
    let law_arms = unrolled::law_arms(l);
    if law_arms.is_empty() {
        quote!()
    } else {
        quote! {
            /// The local law of set `j`: `ū + K (x − x̄)` plus, for the sets
            /// whose certificate holds one, the polynomial terms `law(x − x̄)`,
            /// unrolled.
            #[inline]
            fn local_law(&self, j: usize, x: &[f64], u: &mut [f64]) {
                #rt::backup_input(&self.terminal(j), x, u);
                let Some(x) = x.first_chunk::<#n_l>() else {
                    u.fill(f64::NAN);
                    return;
                };
                let Some(u) = u.first_chunk_mut::<#m_l>() else { return };
                match j {
                    #(#law_arms)*
                    _ => {}
                }
            }
        }
    }
}

/// The doc comment of `step`, line by line as a reviewer reads it.
fn step_doc(l: &Lowered) -> TokenStream {
    let disc = &l.discretization;
    let nonlinear = l.map.is_some();
    let _affine_part = if nonlinear {
        "; for these polynomial dynamics, the map's part of degree ≤ 1 about the origin (`step` is the whole map)"
    } else {
        ""
    };
    // Line by line, as a reviewer reads it in the generated file.
    if nonlinear {
        let first = format!(" `x⁺ = F(x, u)`, the polynomial map ({disc}) that the certificate");
        quote! {
            #[doc = #first]
            /// covers, unrolled, zero terms elided. Here and below,
            /// fixed-size views make every index provably in bounds: a slice
            /// shorter than the dimensions (the runtime never passes one)
            /// gives NaN, which every check rejects, and a shorter output is
            /// left as it is.
        }
    } else {
        quote! {
            /// `x⁺ = A_d x + B_d u + c_d`, unrolled, zero entries elided.
            /// Here and below, fixed-size views make every index provably in
            /// bounds: a slice shorter than the dimensions (the runtime
            /// never passes one) gives NaN, which every check rejects, and a
            /// shorter output is left as it is.
        }
    }
}

/// The length checks of `safe_values`, `safe_gradient` and
/// `safe_hessian`: each reads `x` only when some entry depends on it.
fn safe_views(l: &Lowered) -> (TokenStream, TokenStream, TokenStream) {
    let n_l = Lits::of(l).n;
    let safe_x = length_view(l.safe.iter().any(|c| !c.g.is_constant()), "x", &n_l, "g");
    let grad_x = length_view(
        l.safe
            .iter()
            .any(|c| c.gradient.iter().any(|t| !t.is_constant())),
        "x",
        &n_l,
        "grad",
    );
    let hess_x = length_view(
        l.safe.iter().any(|c| !c.hessian_constant),
        "x",
        &n_l,
        "hess",
    );
    (safe_x, grad_x, hess_x)
}

/// The doc comment of `safe_values`: each constraint as written, with its
/// line.
fn safe_doc(l: &Lowered) -> String {
    let safe_docs: Vec<String> = l
        .safe
        .iter()
        .map(|c| format!("`{}` (line {})", c.source, c.line))
        .collect();
    format!(
        " Safe set `g_i(x) ≥ 0`, in spec order: {}.",
        safe_docs.join("; ")
    )
}
