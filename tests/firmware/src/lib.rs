//! A firmware-like crate: `no_std`, no heap, the controllers generated at
//! build time from `specs/linear2d.mpcbf`, `specs/van_der_pol.mpcbf`
//! (polynomial dynamics) and `specs/double_integrator.mpcbf` (four states).
#![no_std]
#![deny(warnings, missing_docs)]

/// The generated controller for the paper's example.
pub mod linear2d {
    mpcbf_runtime::include_controller!("linear2d");
}

/// The generated controller of a polynomial plant: it linearizes the map
/// per stage and applies polynomial local laws.
pub mod van_der_pol {
    mpcbf_runtime::include_controller!("van_der_pol");
}

/// The generated controller of a four-state plant with two inputs: the
/// Riccati products run over the nonzero entries of A and B.
pub mod double_integrator {
    mpcbf_runtime::include_controller!("double_integrator");
}

use linear2d::Linear2d;
use mpcbf_runtime::{Controller, Status};

/// One control period: reads the state, returns the input to apply and
/// what the controller certified about it.
pub fn control_step(controller: &mut Controller<'_, Linear2d>, x: &[f64; 2]) -> ([f64; 1], Status) {
    let mut u = [0.0];
    let status = controller.step(x, &mut u);
    (u, status)
}

#[cfg(test)]
mod tests {
    extern crate std;

    use super::*;
    use mpcbf_runtime::Model;

    #[test]
    fn a_few_control_periods() {
        let mut storage = std::boxed::Box::new(linear2d::Storage::new());
        let mut c = storage
            .controller(mpcbf_runtime::Settings::default())
            .unwrap();
        let mut x = [-0.2, -0.5];
        for _ in 0..50 {
            let (u, status) = control_step(&mut c, &x);
            assert!(matches!(status, Status::Optimal { .. }), "{status:?}");
            let mut next = [0.0; 2];
            Linear2d.step(&x, &u, &mut next);
            x = next;
        }
    }
}
