//! The control step never touches the heap: a counting global allocator
//! sees zero allocations across hundreds of `step` and `filter` calls,
//! including the fallback and best-effort paths.

mod common;
use common::synthesized;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use mpcbf_runtime::{Controller, Model, Settings, workspace_len};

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
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn step_and_filter_do_not_allocate() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap();
    for name in ["linear2d", "double_integrator"] {
        let src = std::fs::read_to_string(root.join(format!("specs/{name}.mpcbf"))).unwrap();
        let p = mpcbf_dsl::compile(&src, name).unwrap();
        let m = synthesized(p.clone()).model();
        let d = m.dims();
        let mut buf = vec![0.0; workspace_len(d)];
        let mut c = Controller::new(m.clone(), &mut buf, Settings::default()).unwrap();
        let mut x = p.scenarios[0].x0.clone();
        let mut next = vec![0.0; d.nx];
        let mut u = vec![0.0; d.nu];
        let u_ref = vec![0.5; d.nu];
        COUNTING.with(|c| c.set(true));
        let before = ALLOCATIONS.load(Ordering::SeqCst);
        for k in 0..300 {
            // Cover the solver, the fallback and the filter.
            c.inject_solver_failure((100..120).contains(&k));
            if k % 3 == 0 {
                c.filter(&x, &u_ref, &mut u);
            } else {
                c.step(&x, &mut u);
            }
            m.step(&x, &u, &mut next);
            std::mem::swap(&mut x, &mut next);
        }
        c.step(&[f64::NAN; 4][..d.nx], &mut u);
        let after = ALLOCATIONS.load(Ordering::SeqCst);
        assert_eq!(
            after - before,
            0,
            "{name}: the control step allocated {} times",
            after - before
        );
        // The counter does see allocations, so the assertion above can fail.
        let probe = std::hint::black_box(Box::new(k_probe()));
        assert!(
            ALLOCATIONS.load(Ordering::SeqCst) > after,
            "the counting allocator is not active"
        );
        drop(probe);
    }
}

fn k_probe() -> u64 {
    42
}
