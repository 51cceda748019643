//! Helpers shared by the sampled checks of `polynomial.rs` and
//! `contraction.rs`: the committed specs and certificates, and samples of a
//! set with its local law, evaluated directly from the problem model and the
//! certificate (independent of the verifier's code).

#![allow(dead_code)]

pub mod arrival;
pub mod cargo_tree;

use std::path::{Path, PathBuf};

use mpcbf_codegen::certify::certificate::{Certificate, CertifiedSet};
use mpcbf_dsl::Problem;
use nalgebra::DVector;
use rand::{Rng, SeedableRng};

pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the crate sits in the workspace")
        .to_path_buf()
}

/// A committed spec and its certificate, read but not verified.
pub fn load(name: &str) -> (Problem, Certificate) {
    let spec = root().join(format!("specs/{name}.mpcbf"));
    let p = mpcbf_dsl::compile(&std::fs::read_to_string(&spec).unwrap(), name).unwrap();
    let cert = mpcbf_codegen::certify::certificate::read(
        &mpcbf_codegen::certify::certificate::path_for(&spec),
    )
    .unwrap();
    (p, cert)
}

/// `samples` offsets `δ` of the set `δᵀPδ ≤ 1`: uniform directions, on the
/// boundary (where the conditions are tightest) for every other sample and
/// uniform in the interior for the rest. Deterministic in `seed`.
pub fn set_samples(set: &CertifiedSet, samples: usize, seed: u64) -> Vec<DVector<f64>> {
    let n = set.center.len();
    let chol = nalgebra::Cholesky::new(set.x_inv.clone()).unwrap();
    let l_inv_t = chol.l().try_inverse().unwrap().transpose();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(samples);
    for k in 0..samples {
        let dir = DVector::from_fn(n, |_, _| rng.random::<f64>() * 2.0 - 1.0);
        if dir.norm() == 0.0 {
            continue;
        }
        let radius = if k % 2 == 0 {
            1.0
        } else {
            rng.random::<f64>().powf(1.0 / n as f64)
        };
        out.push(&l_inv_t * (dir.normalize() * radius));
    }
    out
}

/// The set's local law at offset `δ`: `ū + Kδ + law(δ)`, term by term.
pub fn law_input(set: &CertifiedSet, delta: &DVector<f64>) -> Vec<f64> {
    let n = delta.len();
    (0..set.input.len())
        .map(|i| {
            let linear: f64 = (0..n).map(|j| set.k[(i, j)] * delta[j]).sum();
            let higher = set
                .law
                .as_ref()
                .map_or(0.0, |l| l[i].eval(delta.as_slice()));
            set.input[i] + linear + higher
        })
        .collect()
}
