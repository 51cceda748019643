//! The opt-in C API of a generated controller: the `c_api` module of
//! `extern "C"` functions, thin calls into `mpcbf_runtime::ffi` with the
//! system's type and sizes. `c_header` declares the same functions in C.

use proc_macro2::{Ident, Literal, Span, TokenStream};
use quote::{format_ident, quote};

use super::type_name;
use crate::lower::Lowered;

/// The prefix of every C name: the system's name in lower case, with any
/// character C does not allow in an identifier as `_`.
pub fn prefix(system: &str) -> String {
    let mut p: String = system
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .collect();
    if p.starts_with(|c: char| c.is_ascii_digit()) {
        p.insert(0, '_');
    }
    p
}

/// The bytes C reserves for the controller's storage: the runtime's slot
/// for this workspace, as this generator's runtime lays it out, rounded up
/// to 64 bytes. The generated code asserts at compile time that the slot
/// fits, so a runtime or compiler that lays it out larger fails the build
/// instead of overrunning the caller's storage.
pub fn storage_size(l: &Lowered) -> usize {
    let workspace = mpcbf_runtime::workspace_len(l.dims) * core::mem::size_of::<f64>();
    let slot = mpcbf_runtime::ffi::storage_size::<probe::Probe, 0>() + workspace;
    slot.div_ceil(64) * 64
}

/// The alignment C gives the storage (that of `double` and pointers on the
/// targets mpcbf supports); asserted like [`storage_size`].
pub const STORAGE_ALIGN: usize = 8;

/// The `c_api` module.
pub(super) fn module(l: &Lowered) -> TokenStream {
    let ty = Ident::new(&type_name(&l.name), Span::call_site());
    let p = prefix(&l.name);
    let f = |s: &str| format_ident!("{p}_{s}");
    let (init, step, filter, reset, plan, info) = (
        f("init"),
        f("step"),
        f("filter"),
        f("reset"),
        f("plan"),
        f("info"),
    );
    let defaults = f("default_settings");
    let steering = steering(l);
    let d = l.dims;
    let us = Literal::usize_unsuffixed;
    let (nx, nu) = (us(d.nx), us(d.nu));
    let (identity, stateless) = (identity(l), stateless(l));
    let (xs, uss) = (us((d.horizon + 1) * d.nx), us(d.horizon * d.nu));
    let bytes = us(storage_size(l));
    let align_l = us(STORAGE_ALIGN);
    let header = format!("include/{p}_controller.h");
    let doc_mod = format!(
        " The C API: `extern \"C\"` functions declared by `{header}`, each a call into \
         `mpcbf_runtime::ffi` (which says what holds at the boundary)."
    );
    let doc_size = format!(
        " Bytes of storage a controller takes in C (`{}_STORAGE_SIZE`).",
        p.to_ascii_uppercase()
    );
    let doc_slot = format!(" The storage of a `{ty}` controller as C holds it.");
    quote! {
        #[doc = #doc_mod]
        pub mod c_api {
            use ::mpcbf_runtime::ffi::{self, CSettings, CStatus, CStepInfo};

            #[doc = #doc_slot]
            pub type Slot = ffi::Slot<super::#ty, { super::WORKSPACE_LEN }>;

            #[doc = #doc_size]
            pub const STORAGE_SIZE: usize = #bytes;

            /// The storage's alignment in C.
            pub const STORAGE_ALIGN: usize = #align_l;

            /// Whether the slot fits the header's storage as this compiler lays
            /// it out; the build fails if not (regenerate the controller).
            const FITS: bool = ffi::storage_size::<super::#ty, { super::WORKSPACE_LEN }>() <= STORAGE_SIZE
                && ffi::storage_align::<super::#ty, { super::WORKSPACE_LEN }>() <= STORAGE_ALIGN;
            const _: () = assert!(FITS, "the C header's storage is too small for this runtime: regenerate the controller");

            #identity

            /// Writes the default settings to `out`.
            ///
            /// # Safety
            /// `out` is null or points to a writable `CSettings`.
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn #defaults(out: *mut CSettings) -> CStatus {
                // SAFETY: the caller's contract.
                unsafe { ffi::default_settings(out) }
            }

            /// Builds a controller in `c` with `settings` (null: the defaults).
            ///
            /// # Safety
            /// `c` is null or points to `STORAGE_SIZE` writable bytes that stay
            /// in place while the controller is used; `settings` is null or
            /// points to a readable `CSettings`.
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn #init(c: *mut Slot, settings: *const CSettings) -> CStatus {
                // SAFETY: the caller's contract.
                unsafe { ffi::init(c, settings) }
            }

            /// One control step (eq. 9): the input for state `x` into `u_out`.
            ///
            /// # Safety
            /// `c` as for init; `x` is null or points to `NX` doubles, `u_out`
            /// to `NU` writable ones.
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn #step(c: *mut Slot, x: *const f64, u_out: *mut f64) -> CStatus {
                // SAFETY: the caller's contract.
                unsafe { ffi::step::<_, { super::WORKSPACE_LEN }, #nx, #nu>(c, x, u_out) }
            }

            /// One safety-filter step (eq. 10): the verified input closest to `u_ref`.
            ///
            /// # Safety
            /// As for step; `u_ref` is null or points to `NU` doubles.
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn #filter(
                c: *mut Slot,
                x: *const f64,
                u_ref: *const f64,
                u_out: *mut f64,
            ) -> CStatus {
                // SAFETY: the caller's contract.
                unsafe { ffi::filter::<_, { super::WORKSPACE_LEN }, #nx, #nu>(c, x, u_ref, u_out) }
            }

            /// Forgets the plan and the previous input.
            ///
            /// # Safety
            /// `c` as for init.
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn #reset(c: *mut Slot) -> CStatus {
                // SAFETY: the caller's contract.
                unsafe { ffi::reset(c) }
            }

            /// Copies the verified plan: its states, inputs and terminal set
            /// (each output may be null).
            ///
            /// # Safety
            /// `c` as for init; `states` is null or points to `(N + 1)·NX`
            /// writable doubles, `inputs` to `N·NU`, `set` to one `u32`.
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn #plan(
                c: *const Slot,
                states: *mut f64,
                inputs: *mut f64,
                set: *mut u32,
            ) -> CStatus {
                // SAFETY: the caller's contract.
                unsafe { ffi::plan::<_, { super::WORKSPACE_LEN }, #xs, #uss>(c, states, inputs, set) }
            }

            #steering

            /// What the last step did.
            ///
            /// # Safety
            /// `c` as for init; `out` is null or points to a writable `CStepInfo`.
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn #info(c: *const Slot, out: *mut CStepInfo) -> CStatus {
                // SAFETY: the caller's contract.
                unsafe { ffi::info(c, out) }
            }

            #stateless
        }
    }
}

/// The entry points that choose where the controller goes: `set_goal`,
/// `set_reference` and `clear_reference`.
fn steering(l: &Lowered) -> TokenStream {
    let p = prefix(&l.name);
    let f = |s: &str| format_ident!("{p}_{s}");
    let (set_goal, set_reference, clear_reference) =
        (f("set_goal"), f("set_reference"), f("clear_reference"));
    let d = l.dims;
    let us = Literal::usize_unsuffixed;
    let (xs, uss) = (us((d.horizon + 1) * d.nx), us(d.horizon * d.nu));
    quote! {
            /// Sends the controller to goal `goal` (a `GOAL_…` constant).
            ///
            /// # Safety
            /// `c` as for init.
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn #set_goal(c: *mut Slot, goal: i32) -> CStatus {
                // SAFETY: the caller's contract.
                unsafe { ffi::set_goal(c, goal) }
            }

            /// Makes the stage costs track a reference: `(N + 1)·NX` states
            /// and `N·NU` inputs, copied in.
            ///
            /// # Safety
            /// `c` as for init; `x_ref` is null or points to `(N + 1)·NX`
            /// doubles, `u_ref` to `N·NU`.
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn #set_reference(c: *mut Slot, x_ref: *const f64, u_ref: *const f64) -> CStatus {
                // SAFETY: the caller's contract.
                unsafe { ffi::set_reference::<_, { super::WORKSPACE_LEN }, #xs, #uss>(c, x_ref, u_ref) }
            }

            /// Goes back to tracking the goal.
            ///
            /// # Safety
            /// `c` as for init.
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn #clear_reference(c: *mut Slot) -> CStatus {
                // SAFETY: the caller's contract.
                unsafe { ffi::clear_reference(c) }
            }
    }
}

/// What identifies the library to C: the storage's exact size and
/// alignment as laid out here, the spec's hash and the generator's version.
fn identity(l: &Lowered) -> TokenStream {
    let ty = Ident::new(&type_name(&l.name), Span::call_site());
    let p = prefix(&l.name);
    let (size, align, sha, version) = (
        format_ident!("{p}_storage_size"),
        format_ident!("{p}_storage_align"),
        format_ident!("{p}_spec_sha256"),
        format_ident!("{p}_version"),
    );
    let nul = |s: &str| {
        let mut b = s.as_bytes().to_vec();
        b.push(0);
        (Literal::byte_string(&b), Literal::usize_unsuffixed(b.len()))
    };
    let (sha_l, sha_n) = nul(&l.spec_sha256);
    let (ver_l, ver_n) = nul(super::GENERATOR_VERSION);
    quote! {
    static SPEC_SHA256: [u8; #sha_n] = *#sha_l;
    static VERSION: [u8; #ver_n] = *#ver_l;

    /// The bytes the storage takes as laid out here (at most `STORAGE_SIZE`).
    #[unsafe(no_mangle)]
    pub extern "C" fn #size() -> usize {
        ffi::storage_size::<super::#ty, { super::WORKSPACE_LEN }>()
    }

    /// The alignment the storage needs (at most `STORAGE_ALIGN`).
    #[unsafe(no_mangle)]
    pub extern "C" fn #align() -> usize {
        ffi::storage_align::<super::#ty, { super::WORKSPACE_LEN }>()
    }

    /// The spec's SHA-256, hex, NUL-terminated.
    #[unsafe(no_mangle)]
    pub extern "C" fn #sha() -> *const ::core::ffi::c_char {
        SPEC_SHA256.as_ptr().cast()
    }

    /// The generator's version, NUL-terminated.
    #[unsafe(no_mangle)]
    pub extern "C" fn #version() -> *const ::core::ffi::c_char {
        VERSION.as_ptr().cast()
    }
    }
}

/// The entry points that need no controller (as `mpcbf_runtime::ffi`'s
/// `stateless` module has them): the model's step, the safe set's margins
/// and a status's name.
fn stateless(l: &Lowered) -> TokenStream {
    let ty = Ident::new(&type_name(&l.name), Span::call_site());
    let p = prefix(&l.name);
    let (model_step, safe_margin, status_name) = (
        format_ident!("{p}_model_step"),
        format_ident!("{p}_safe_margin"),
        format_ident!("{p}_status_name"),
    );
    let us = Literal::usize_unsuffixed;
    let (nx, nu, ns) = (us(l.dims.nx), us(l.dims.nu), us(l.dims.n_safe));
    let field = l.field.as_ref().map(|_| {
        let name = format_ident!("{p}_field");
        quote! {
            /// The continuous-time field `x_dot = f(x) + g(x) u` as the spec
            /// writes it (the plant `plant = continuous` certifies).
            ///
            /// # Safety
            /// `x` and `x_dot` are null or point to `NX` doubles (`x_dot`
            /// writable), `u` to `NU`.
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn #name(x: *const f64, u: *const f64, x_dot: *mut f64) -> CStatus {
                // SAFETY: the caller's contract.
                unsafe { ffi::field::<#nx, #nu>(super::field, x, u, x_dot) }
            }
        }
    });
    quote! {
    #field

    /// One step of the exact discretized model, `x_next = f(x, u)`.
    ///
    /// # Safety
    /// `x` and `x_next` are null or point to `NX` doubles (`x_next`
    /// writable), `u` to `NU`.
    #[unsafe(no_mangle)]
    pub unsafe extern "C" fn #model_step(x: *const f64, u: *const f64, x_next: *mut f64) -> CStatus {
        // SAFETY: the caller's contract.
        unsafe { ffi::model_step::<super::#ty, #nx, #nu>(x, u, x_next) }
    }

    /// Each safe-set row's margin `g_i(x)` (safe when every one is
    /// at least 0) and the least of them.
    ///
    /// # Safety
    /// `x` is null or points to `NX` doubles; `margins` is null or
    /// points to `N_SAFE` writable doubles, `least` to one.
    #[unsafe(no_mangle)]
    pub unsafe extern "C" fn #safe_margin(x: *const f64, margins: *mut f64, least: *mut f64) -> CStatus {
        // SAFETY: the caller's contract.
        unsafe { ffi::safe_margin::<super::#ty, #nx, #ns>(x, margins, least) }
    }

    /// The name of a status code (`"OPTIMAL"`, …; `"UNKNOWN"` for
    /// none), a static string. The code is an `int`, since a C enum
    /// may hold any value.
    #[unsafe(no_mangle)]
    pub extern "C" fn #status_name(code: i32) -> *const ::core::ffi::c_char {
        ffi::status_name(code)
    }
    }
}

/// A model of no size, for the layout of the runtime's slot: a generated
/// system type is a unit struct too, so its slot is this one's plus the
/// workspace.
mod probe {
    use mpcbf_runtime::{Cost, Dims, Model, SafeKind, TerminalSet};

    pub struct Probe;

    impl Model for Probe {
        type Kernels = mpcbf_runtime::ipm::Generic;
        fn dims(&self) -> Dims {
            Dims {
                nx: 0,
                nu: 0,
                horizon: 0,
                n_safe: 0,
                n_rows: 0,
                n_sets: 0,
                nonlinear: false,
                rate: false,
            }
        }
        fn a(&self) -> &[f64] {
            &[]
        }
        fn b(&self) -> &[f64] {
            &[]
        }
        fn c(&self) -> &[f64] {
            &[]
        }
        fn u_lower(&self) -> &[f64] {
            &[]
        }
        fn u_upper(&self) -> &[f64] {
            &[]
        }
        fn rows(&self) -> &[f64] {
            &[]
        }
        fn rows_rhs(&self) -> &[f64] {
            &[]
        }
        fn safe_kind(&self, _: usize) -> SafeKind {
            SafeKind::Concave
        }
        fn safe_values(&self, _: &[f64], _: &mut [f64]) {}
        fn safe_gradient(&self, _: usize, _: &[f64], _: &mut [f64]) {}
        fn safe_hessian(&self, _: usize, _: &[f64], _: &mut [f64]) {}
        fn terminal(&self, _: usize) -> TerminalSet<'_> {
            TerminalSet {
                center: &[],
                input: &[],
                p: &[],
                k: &[],
            }
        }
        fn cost(&self) -> Cost<'_> {
            Cost {
                q: &[],
                r: &[],
                s: &[],
                p: &[],
                goal: &[],
                goal_input: &[],
            }
        }
    }
}
