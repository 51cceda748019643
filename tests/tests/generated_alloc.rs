//! The generated controllers' steps (linear and polynomial) make zero heap allocations (counting
//! global allocator), with its storage in a `Storage` value.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use mpcbf_runtime::{Model, Settings};
use mpcbf_tests::generated::double_integrator::{DoubleIntegrator, Storage as DiStorage};
use mpcbf_tests::generated::linear2d::{Linear2d, Storage};
use mpcbf_tests::generated::van_der_pol::{Storage as VdpStorage, VanDerPol};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Only the test's own thread is counted: the test harness's other
    /// threads may allocate at any time.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if COUNTING.with(|c| c.get()) {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn generated_step_does_not_allocate() {
    let mut storage = Box::new(Storage::new());
    let mut di_storage = Box::new(DiStorage::new());
    let mut vdp_storage = Box::new(VdpStorage::new());
    COUNTING.with(|c| c.set(true));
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
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    assert_eq!(
        after - before,
        0,
        "the generated controller allocated {} times",
        after - before
    );
    let probe = std::hint::black_box(Box::new(1u8));
    assert!(
        ALLOCATIONS.load(Ordering::SeqCst) > after,
        "the counting allocator is not active"
    );
    drop(probe);
}
