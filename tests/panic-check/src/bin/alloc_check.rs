//! The generated controllers' steps (linear2d, the double integrator and
//! Van der Pol's polynomial one, and linear2d's C entry points) make zero heap allocations, counted by a
//! global allocator, with their storage in a `Storage` value. It lives
//! beside the panic-free link check so that it builds as firmware does:
//! without the runtime's `lab` feature, which the main workspace's lab
//! crates turn on. `tests/tests/panic_free.rs` runs it.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use mpcbf_firmware_example::double_integrator::{DoubleIntegrator, Storage as DiStorage};
use mpcbf_firmware_example::linear2d::{Linear2d, Storage};
use mpcbf_firmware_example::van_der_pol::{Storage as VdpStorage, VanDerPol};
use mpcbf_runtime::{Model, Settings};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// The binary is single-threaded: every allocation counted is the loop's.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn main() -> std::process::ExitCode {
    let mut storage = Box::new(Storage::new());
    let mut di_storage = Box::new(DiStorage::new());
    let mut vdp_storage = Box::new(VdpStorage::new());
    let mut slot = Box::new(std::mem::MaybeUninit::<
        mpcbf_firmware_example::linear2d::c_api::Slot,
    >::uninit());
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    let mut c = storage.controller(Settings::default()).unwrap();
    let (mut x, mut u, mut next) = ([-0.2, -0.5], [0.0], [0.0; 2]);
    for k in 0..200 {
        if k % 4 == 0 {
            c.filter(&x, &[0.5], &mut u);
        } else {
            c.step(&x, &mut u);
        }
        Linear2d.step(&x, &u, &mut next);
        x = next;
    }
    let mut c = di_storage.controller(Settings::default()).unwrap();
    let (mut x, mut u, mut next) = ([-1.0, 1.0, 0.0, 0.0], [0.0; 2], [0.0; 4]);
    for _ in 0..50 {
        c.filter(&x, &[1.0, 0.0], &mut u);
        DoubleIntegrator.step(&x, &u, &mut next);
        x = next;
    }
    // A polynomial controller: per-stage linearization and polynomial laws.
    let mut c = vdp_storage.controller(Settings::default()).unwrap();
    let (mut x, mut u, mut next) = ([-1.0, 0.5], [0.0], [0.0; 2]);
    for k in 0..100 {
        if k % 5 == 0 {
            c.filter(&x, &[0.5], &mut u);
        } else {
            c.step(&x, &mut u);
        }
        VanDerPol.step(&x, &u, &mut next);
        x = next;
    }
    // The C entry points, on storage placed as C would place it.
    let c = slot.as_mut_ptr();
    let (mut x, mut u) = ([-0.2, -0.5], [0.0]);
    let (mut states, mut inputs, mut set) = ([0.0; 22], [0.0; 10], 0u32);
    let mut info = std::mem::MaybeUninit::uninit();
    unsafe {
        use mpcbf_firmware_example::linear2d::c_api::*;
        linear2d_init(c, std::ptr::null());
        for k in 0..100 {
            if k % 4 == 0 {
                linear2d_filter(c, x.as_ptr(), [0.5].as_ptr(), u.as_mut_ptr());
            } else {
                linear2d_step(c, x.as_ptr(), u.as_mut_ptr());
            }
            linear2d_plan(c, states.as_mut_ptr(), inputs.as_mut_ptr(), &mut set);
            linear2d_info(c, info.as_mut_ptr());
            linear2d_model_step(x.as_ptr(), u.as_ptr(), x.as_mut_ptr());
        }
        linear2d_reset(c);
    }
    std::hint::black_box((&states, &inputs, set));
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    // The counter must see an allocation, or its zero means nothing.
    let probe = std::hint::black_box(Box::new(1u8));
    let counted = ALLOCATIONS.load(Ordering::SeqCst) > after;
    drop(probe);
    if !counted {
        println!("the counting allocator is not active");
        return std::process::ExitCode::from(2);
    }
    if after != before {
        println!(
            "the generated controllers allocated {} times",
            after - before
        );
        return std::process::ExitCode::from(1);
    }
    println!("the generated controllers' steps made no allocation");
    std::process::ExitCode::SUCCESS
}
