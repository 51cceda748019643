//! Writing a crate with the vendored runtime over an older one: a runtime
//! source the current runtime no longer has (here `ffi.rs`, which became
//! `ffi/mod.rs`) is removed, since `mod ffi;` would find both and fail
//! (E0761); files outside the vendored sources are left alone.

use mpcbf_codegen::emit::{Options, krate};
use std::path::Path;

#[test]
fn rewriting_a_vendored_crate_removes_runtime_sources_that_are_gone() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let compiled = mpcbf_codegen::compile_committed(&root.join("specs/linear2d.mpcbf")).unwrap();
    let json = mpcbf_codegen::certify::certificate::to_json(&compiled.certificate).unwrap();
    let files = krate::files(
        &compiled.lowered,
        &compiled.graph,
        &json,
        "linear2d.mpcbf",
        &krate::Runtime::Vendored,
        &Options { c_api: false },
    );
    assert!(
        files
            .iter()
            .any(|(rel, _)| rel == "mpcbf-runtime/src/ffi/mod.rs")
    );
    let dir = std::env::temp_dir().join(format!("mpcbf-vendored-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let stale = dir.join("mpcbf-runtime/src/ffi.rs");
    let mine = dir.join("notes.rs");
    std::fs::create_dir_all(stale.parent().unwrap()).unwrap();
    std::fs::write(&stale, "// an older runtime's module\n").unwrap();
    std::fs::write(&mine, "// the user's\n").unwrap();
    krate::write(&dir, &files).unwrap();
    assert!(!stale.exists(), "the stale runtime source is still there");
    assert!(
        mine.exists(),
        "a file outside the vendored sources was removed"
    );
    for (rel, text) in &files {
        assert_eq!(
            &std::fs::read_to_string(dir.join(rel)).unwrap(),
            text,
            "{rel}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
