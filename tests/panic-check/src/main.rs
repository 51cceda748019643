//! Links the generated linear2d, van_der_pol (polynomial) and
//! double_integrator (four states, two inputs) controllers'
//! step paths into a `no_std`,
//! `no_main` binary whose panic handler calls a symbol that is defined
//! nowhere. If the optimizer can prove that no panic is reachable from
//! `main` (one control step), the handler is dropped and the binary links;
//! otherwise linking fails with `undefined symbol: mpcbf_step_path_can_panic`.
//! `run.sh` builds it and, when it fails, counts the panic call sites left.
#![no_std]
#![no_main]

use mpcbf_firmware_example::{control_step, double_integrator, linear2d, van_der_pol};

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
static mut POLY_STORAGE: van_der_pol::Storage = van_der_pol::Storage::new();
static mut DI_STORAGE: double_integrator::Storage = double_integrator::Storage::new();

#[unsafe(no_mangle)]
pub extern "C" fn main(argc: i32, _argv: *const *const u8) -> i32 {
    #[allow(static_mut_refs)]
    let storage = unsafe { &mut STORAGE };
    let Ok(mut c) = storage.controller(mpcbf_runtime::Settings::default()) else { return 2 };
    // Everything the optimizer cannot see through: a state of run-time
    // length and value, both modes, a reset, and the firmware example's
    // fixed-size path.
    let a = argc as f64;
    let xs = [a * 0.01, -0.5, a];
    let x = xs.get(..argc as usize).unwrap_or(&xs);
    let (mut u, u_ref) = ([0.0; 1], [a * 0.1]);
    let mut acc = 0;
    for _ in 0..argc {
        let s1 = c.step(x, &mut u);
        let s2 = c.filter(x, &u_ref, &mut u);
        acc += matches!(s1, mpcbf_runtime::Status::Optimal { .. }) as i32
            + matches!(s2, mpcbf_runtime::Status::Optimal { .. }) as i32;
        if argc > 3 {
            c.reset();
        }
    }
    let (v, _) = control_step(&mut c, &[a * 0.01, -0.5]);
    // The polynomial controller: per-stage linearization, the polynomial
    // map in verification, polynomial local laws in the fallback.
    #[allow(static_mut_refs)]
    let poly = unsafe { &mut POLY_STORAGE };
    let Ok(mut p) = poly.controller(mpcbf_runtime::Settings::default()) else { return 3 };
    let mut w = [0.0; 1];
    for _ in 0..argc {
        let s = p.step(x, &mut w);
        acc += matches!(s, mpcbf_runtime::Status::Optimal { .. }) as i32;
        let s = p.filter(x, &u_ref, &mut w);
        acc += matches!(s, mpcbf_runtime::Status::Fallback { .. }) as i32;
    }
    // Four states and two inputs: the Riccati products over the nonzero
    // entries of A and B, and a rate term in the solver state.
    #[allow(static_mut_refs)]
    let di = unsafe { &mut DI_STORAGE };
    let Ok(mut d) = di.controller(mpcbf_runtime::Settings::default()) else { return 4 };
    let ys = [a * 0.01, -0.5, a, 0.25, -a];
    let y = ys.get(..argc as usize).unwrap_or(&ys);
    let mut z = [0.0; 2];
    for _ in 0..argc {
        let s = d.step(y, &mut z);
        acc += matches!(s, mpcbf_runtime::Status::Optimal { .. }) as i32;
        let s = d.filter(y, &[a, -a], &mut z);
        acc += matches!(s, mpcbf_runtime::Status::Fallback { .. }) as i32;
        if argc > 4 {
            d.reset();
        }
    }
    // The canary: an index the optimizer cannot prove in bounds.
    #[cfg(feature = "canary")]
    let acc = acc + xs[argc as usize] as i32;
    acc + (u[0] * 100.0) as i32 + (v[0] * 100.0) as i32 + (w[0] * 100.0) as i32 + (z[1] * 100.0) as i32
}
