//! Every committed spec's generated controller with its C API, in one
//! `no_std` static library. The footprint test (`tests/tests/footprint.rs`)
//! links it into a C program that measures each step's stack high-water
//! mark, and walks the step functions' call graphs in the same executable
//! for their code size and worst stack depth.
#![no_std]
#![allow(missing_docs)]

include!(concat!(env!("OUT_DIR"), "/specs.rs"));

// The step paths cannot panic (tests/panic-check proves it for the
// firmware example); the handler only completes the library.
#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    loop {}
}
