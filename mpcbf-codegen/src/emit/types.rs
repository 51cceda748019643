//! The generated system type and its `Storage`: the static workspace a
//! controller runs in.

use proc_macro2::{Ident, Span, TokenStream};
use quote::quote;

use super::type_name;
use crate::lower::Lowered;
use mpcbf_dsl::problem::Mode;

/// The unit struct that implements `Model`, documented with its states,
/// inputs, sets and modes.
pub(super) fn system(l: &Lowered) -> TokenStream {
    let d = l.dims;
    let (n, m) = (d.nx, d.nu);
    let ty = Ident::new(&type_name(&l.name), Span::call_site());
    let name = &l.name;
    let states = l.states.join(", ");
    let inputs = l.inputs.join(", ");
    let n_sets = d.n_sets;
    let modes: Vec<&str> = l
        .modes
        .iter()
        .map(|m| {
            if *m == Mode::Controller {
                "controller (eq. 9)"
            } else {
                "safety filter (eq. 10)"
            }
        })
        .collect();
    let plural = |k: usize, w: &str| format!("{k} {w}{}", if k == 1 { "" } else { "s" });
    let doc_ty = format!(
        " The `{name}` system ({}: {states}; {}: {inputs}) as an [`::mpcbf_runtime::Model`],",
        plural(n, "state"),
        plural(m, "input")
    );
    let doc_ty2 = format!(
        " with its {} and the modes {}.",
        plural(n_sets, "certified terminal set"),
        modes.join(", ")
    );
    quote! {
        #[doc = #doc_ty]
        #[doc = #doc_ty2]
        #[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
        pub struct #ty;
    }
}

/// `Storage`: the workspace as a `const`-constructible array, and the
/// controller over it.
pub(super) fn storage(l: &Lowered) -> TokenStream {
    let ty = Ident::new(&type_name(&l.name), Span::call_site());
    let rt = quote!(::mpcbf_runtime);
    let doc_store =
        format!(" Static storage for a `{ty}` controller: [`WORKSPACE_LEN`] floats, no heap.");
    quote! {
        #[doc = #doc_store]
        pub struct Storage {
            buf: [f64; WORKSPACE_LEN],
        }

        impl Storage {
            /// Zeroed storage; `const`, so it can live in a `static`.
            pub const fn new() -> Self {
                Storage { buf: [0.0; WORKSPACE_LEN] }
            }

            /// A controller over this storage. It cannot fail for the
            /// generated dimensions, but errors stay values, not panics.
            pub fn controller(&mut self, settings: #rt::Settings) -> Result<#rt::Controller<'_, #ty>, #rt::BuildError> {
                #rt::Controller::new(#ty, &mut self.buf, settings)
            }
        }

        impl Default for Storage {
            fn default() -> Self {
                Self::new()
            }
        }
    }
}
