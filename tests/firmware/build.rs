//! One line of build.rs turns the spec and its committed certificate into
//! the controller module.

fn main() {
    mpcbf_codegen::Builder::new()
        .spec("../../specs/linear2d.mpcbf")
        .spec("../../specs/van_der_pol.mpcbf")
        .spec("../../specs/double_integrator.mpcbf")
        .synthesis(mpcbf_codegen::Synthesis::Never)
        // The C entry points too: the panic-free link check calls them.
        .c_api(true)
        .compile()
        .unwrap_or_else(|e| e.exit());
}
