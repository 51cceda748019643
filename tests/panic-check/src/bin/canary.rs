//! The panic-free link check's canary: the same profile, panic handler and
//! undefined symbol as `main.rs`, around one generated control step, plus
//! one index the optimizer cannot prove in bounds. Its link must fail with
//! `undefined symbol: mpcbf_step_path_can_panic`, which shows that a
//! reachable panic path does survive to the link in this configuration, so
//! the check's successful link means something. It is a small program of
//! its own (built only with the `canary` feature) so that proving it costs
//! seconds, not another whole-program LTO of every controller.
#![no_std]
#![no_main]

use mpcbf_firmware_example::{control_step, linear2d};

#[path = "../handler.rs"]
mod handler;

static mut STORAGE: linear2d::Storage = linear2d::Storage::new();

#[unsafe(no_mangle)]
pub extern "C" fn main(argc: i32, _argv: *const *const u8) -> i32 {
    #[allow(static_mut_refs)]
    let storage = unsafe { &mut STORAGE };
    let Ok(mut c) = storage.controller(mpcbf_runtime::Settings::default()) else {
        return 2;
    };
    let (u, _) = control_step(&mut c, &[argc as f64 * 0.01, -0.5]);
    // The canary: an index the optimizer cannot prove in bounds.
    let xs = [u[0], 1.0, 2.0];
    xs[argc as usize] as i32
}
