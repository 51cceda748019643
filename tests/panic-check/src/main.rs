//! Links the generated linear2d controller's step path into a `no_std`,
//! `no_main` binary whose panic handler calls a symbol that is defined
//! nowhere. If the optimizer can prove that no panic is reachable from
//! `main` (one control step), the handler is dropped and the binary links;
//! otherwise linking fails with `undefined symbol: mpcbf_step_path_can_panic`.
//! `run.sh` builds it and, when it fails, counts the panic call sites left.
#![no_std]
#![no_main]

use mpcbf_firmware_example::{control_step, linear2d};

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

static mut STORAGE: linear2d::Storage = linear2d::Storage::new();

#[unsafe(no_mangle)]
pub extern "C" fn main(argc: i32, _argv: *const *const u8) -> i32 {
    #[allow(static_mut_refs)]
    let storage = unsafe { &mut STORAGE };
    let Ok(mut c) = storage.controller(mpcbf_runtime::Settings::default()) else { return 2 };
    let x = [argc as f64 * 0.01, -0.5];
    let (u, _) = control_step(&mut c, &x);
    (u[0] * 100.0) as i32
}
