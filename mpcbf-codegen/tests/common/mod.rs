//! Helpers shared by the integration tests.

use mpcbf_codegen::certificate::{Certificate, Verified};
use mpcbf_dsl::Problem;

/// A spec from `specs/` with its committed certificate, verified.
pub fn committed(name: &str) -> (Problem, Verified<Certificate>) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the crate sits in the workspace");
    let spec = root.join(format!("specs/{name}.mpcbf"));
    let p = mpcbf_codegen::load(&spec).unwrap();
    let cert =
        mpcbf_codegen::certificate::read(&mpcbf_codegen::certificate::path_for(&spec)).unwrap();
    let cert = mpcbf_codegen::verify::verify(&p, cert).unwrap();
    (p, cert)
}
