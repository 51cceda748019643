//! The check's panic handler, shared by `main.rs` and the canary: it calls
//! a symbol defined nowhere, so a binary links only if no panic path is
//! left for it to be called from.

unsafe extern "C" {
    /// Deliberately undefined: linking fails if any panic path survives.
    fn mpcbf_step_path_can_panic() -> !;
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    unsafe { mpcbf_step_path_can_panic() }
}

#[link(name = "c")]
unsafe extern "C" {}
