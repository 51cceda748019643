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

mod handler;

static mut STORAGE: linear2d::Storage = linear2d::Storage::new();
static mut POLY_STORAGE: van_der_pol::Storage = van_der_pol::Storage::new();
static mut DI_STORAGE: double_integrator::Storage = double_integrator::Storage::new();
static mut C_SLOT: core::mem::MaybeUninit<linear2d::c_api::Slot> = core::mem::MaybeUninit::uninit();

/// Every C entry point of the linear2d controller once or more.
fn c_entry_points(argc: i32) -> i32 {
    use linear2d::c_api::*;
    use mpcbf_runtime::ffi::{CSettings, CStepInfo};
    let pick = |p: *mut u8| match argc {
        1 => core::ptr::null_mut(),
        2 => p.wrapping_add(1),
        _ => p,
    };
    #[allow(static_mut_refs)]
    let slot = unsafe { C_SLOT.as_mut_ptr() };
    let c = pick(slot.cast()).cast::<Slot>();
    let mut settings = core::mem::MaybeUninit::<CSettings>::uninit();
    let mut info = core::mem::MaybeUninit::<CStepInfo>::uninit();
    let (mut x, mut u, mut states, mut inputs, mut set) = (
        [argc as f64 * 0.01, -0.5],
        [0.0; 1],
        [0.0; 22],
        [0.0; 10],
        0u32,
    );
    let mut acc = 0;
    unsafe {
        acc += linear2d_default_settings(settings.as_mut_ptr()) as i32;
        if argc > 3 {
            acc += linear2d_init(c, core::ptr::null()) as i32;
        }
        acc += linear2d_init(c, settings.as_ptr()) as i32;
        for _ in 0..argc {
            let xp = pick(x.as_mut_ptr().cast()).cast::<f64>();
            acc += linear2d_step(c, xp, u.as_mut_ptr()) as i32;
            acc += linear2d_filter(c, xp, x.as_ptr(), u.as_mut_ptr()) as i32;
            acc += linear2d_plan(c, states.as_mut_ptr(), inputs.as_mut_ptr(), &mut set) as i32;
            acc += linear2d_info(c, info.as_mut_ptr()) as i32;
            acc += linear2d_model_step(x.as_ptr(), u.as_ptr(), x.as_mut_ptr()) as i32;
        }
        if argc > 4 {
            acc += linear2d_reset(c) as i32;
        }
        acc += linear2d_set_goal(c, argc - 2) as i32;
        let (xr, ur) = ([argc as f64 * 0.01; 22], [0.0; 10]);
        let xrp = pick(xr.as_ptr() as *mut u8).cast::<f64>();
        acc += linear2d_set_reference(c, xrp, ur.as_ptr()) as i32;
        acc += linear2d_step(c, x.as_ptr(), u.as_mut_ptr()) as i32;
        if argc > 5 {
            acc += linear2d_clear_reference(c) as i32;
        }
        acc += (linear2d_storage_size() + linear2d_storage_align()) as i32;
        acc += *linear2d_spec_sha256() as i32 + *linear2d_version() as i32;
    }
    acc + set as i32 + (states[argc as usize % 22] + inputs[0] + u[0]) as i32
}

#[unsafe(no_mangle)]
pub extern "C" fn main(argc: i32, _argv: *const *const u8) -> i32 {
    #[allow(static_mut_refs)]
    let storage = unsafe { &mut STORAGE };
    let Ok(mut c) = storage.controller(mpcbf_runtime::Settings::default()) else {
        return 2;
    };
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
    // A goal handle and a reference of run-time value and length: the
    // reference's stage costs are on the step path too.
    let _ = c.set_goal(mpcbf_runtime::Goal(argc as usize));
    let refs = [a * 0.01; 23];
    let x_ref = refs.get(..(argc as usize * 11).min(23)).unwrap_or(&refs);
    if c.set_reference(x_ref, &[0.0; 10]).is_ok() {
        let s = c.step(x, &mut u);
        acc += matches!(s, mpcbf_runtime::Status::Optimal { .. }) as i32;
        c.clear_reference();
    }
    let (v, _) = control_step(&mut c, &[a * 0.01, -0.5]);
    // The polynomial controller: per-stage linearization, the polynomial
    // map in verification, polynomial local laws in the fallback.
    #[allow(static_mut_refs)]
    let poly = unsafe { &mut POLY_STORAGE };
    let Ok(mut p) = poly.controller(mpcbf_runtime::Settings::default()) else {
        return 3;
    };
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
    let Ok(mut d) = di.controller(mpcbf_runtime::Settings::default()) else {
        return 4;
    };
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
    // The C entry points, with pointers the optimizer cannot see through:
    // null, misaligned or valid by `argc`, storage initialized or not.
    acc += c_entry_points(argc);
    acc + (u[0] * 100.0) as i32
        + (v[0] * 100.0) as i32
        + (w[0] * 100.0) as i32
        + (z[1] * 100.0) as i32
}
