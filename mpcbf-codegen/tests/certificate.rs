//! The certificate holds only what verification checks: an older layout
//! still verifies, the numbers it stored beside the proof never reach
//! generated code, and unknown layouts are refused with instructions.

use std::path::{Path, PathBuf};

use mpcbf_codegen::certify::certificate::{self, CERTIFICATE_FORMAT, ReadError};
use mpcbf_codegen::{CertifyError, Provenance, certify, compile, load};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the crate sits in the workspace")
        .to_path_buf()
}

/// A scratch directory holding `specs/linear2d.mpcbf` and, beside it, the
/// given certificate text.
fn scratch(name: &str, cert: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mpcbf-cert-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let spec = dir.join("linear2d.mpcbf");
    std::fs::copy(root().join("specs/linear2d.mpcbf"), &spec).unwrap();
    std::fs::write(certificate::path_for(&spec), cert).unwrap();
    spec
}

fn format1() -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/linear2d.format1.cert.json"),
    )
    .unwrap()
}

/// The module generated from the committed (format 2) certificate.
fn committed_module() -> String {
    mpcbf_codegen::compile_committed(&root().join("specs/linear2d.mpcbf"))
        .unwrap()
        .module("linear2d.mpcbf")
}

#[test]
fn a_format_1_certificate_still_verifies_and_says_so() {
    let spec = scratch("v1", &format1());
    let p = load(&spec).unwrap();
    let c = compile(p, Some(&certificate::path_for(&spec)), &Default::default())
        .expect("a format 1 certificate of the same spec verifies");
    assert_eq!(c.provenance, Provenance::Reused { format: 1 });
    let cert = &c.certificate;
    assert_eq!(
        c.module("linear2d.mpcbf"),
        committed_module(),
        "the same proof gives the same code, whatever layout it was stored in"
    );
    // Written again, it is format 2 and carries no unchecked number.
    certificate::write(&certificate::path_for(&spec), cert).unwrap();
    let text = std::fs::read_to_string(certificate::path_for(&spec)).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["format_version"], CERTIFICATE_FORMAT);
    for field in ["margins", "log_det", "volume", "semi_axes", "shrink"] {
        assert!(v["sets"][0].get(field).is_none(), "`{field}` was written");
    }
    std::fs::remove_dir_all(spec.parent().unwrap()).unwrap();
}

#[test]
fn numbers_verification_does_not_check_never_reach_generated_code() {
    // Inflate every stored size and margin of a format 1 file: they are
    // ignored, and the generated module still shows the verified ones.
    let mut v: serde_json::Value = serde_json::from_str(&format1()).unwrap();
    for set in v["sets"].as_array_mut().unwrap() {
        set["volume"] = serde_json::json!(1e9);
        set["log_det"] = serde_json::json!(42.0);
        set["semi_axes"] = serde_json::json!([1e3, 1e3]);
        set["margins"]["invariance"] = serde_json::json!(0.5);
        set["shrink"] = serde_json::json!(7.0);
    }
    let spec = scratch("edited", &serde_json::to_string_pretty(&v).unwrap());
    let p = load(&spec).unwrap();
    let module = compile(p, Some(&certificate::path_for(&spec)), &Default::default())
        .unwrap()
        .module("linear2d.mpcbf");
    assert_eq!(module, committed_module());
    for forged in [
        "1000000000",
        "1.000e9",
        "log det X 42",
        "invariance 0.5,",
        "1000",
    ] {
        assert!(!module.contains(forged), "`{forged}` reached the module");
    }
    std::fs::remove_dir_all(spec.parent().unwrap()).unwrap();
}

#[test]
fn an_unknown_format_is_refused_with_instructions() {
    let mut v: serde_json::Value = serde_json::from_str(&format1()).unwrap();
    v["format_version"] = serde_json::json!(99);
    let spec = scratch("v99", &serde_json::to_string(&v).unwrap());
    let p = load(&spec).unwrap();
    let err = certify(&p, Some(&certificate::path_for(&spec)), &Default::default()).unwrap_err();
    assert!(
        matches!(err, CertifyError::Read(ReadError::Format { found: 99, .. })),
        "{err:?}"
    );
    assert!(
        err.to_string().contains("mpcbf-gen synth SPEC --write"),
        "{err}"
    );
    std::fs::remove_dir_all(spec.parent().unwrap()).unwrap();
}

/// A caller that never synthesizes gets one error for "needs synthesis",
/// saying whether the certificate is missing or for another version, and
/// the command that makes it for this very spec; `load_committed` and the
/// builder's `Synthesis::Never` go through the same `reuse`.
#[test]
fn a_missing_or_stale_certificate_is_one_error_naming_the_command() {
    use mpcbf_codegen::{Found, NoSynthesis};
    let committed = std::fs::read_to_string(root().join("specs/linear2d.cert.json")).unwrap();
    let spec = scratch("needs", &committed);
    let cert = certificate::path_for(&spec);
    let p = load(&spec).unwrap();
    assert!(mpcbf_codegen::certify::reuse(&p, &cert).is_ok());
    let command = format!("run `mpcbf-gen synth {} --write`", spec.display());
    // Another version: the spec edited after the certificate was made.
    let edited =
        std::fs::read_to_string(&spec)
            .unwrap()
            .replacen("horizon", "# edited\n  horizon", 1);
    std::fs::write(&spec, edited).unwrap();
    let p = load(&spec).unwrap();
    let stale = mpcbf_codegen::certify::reuse(&p, &cert).unwrap_err();
    assert!(
        matches!(
            stale,
            CertifyError::NeedsSynthesis {
                found: Found::OtherVersion,
                why: NoSynthesis::NotAllowed,
                ..
            }
        ),
        "{stale:?}"
    );
    assert!(stale.to_string().contains(&command), "{stale}");
    let committed_err = mpcbf_codegen::load_committed(&spec)
        .unwrap_err()
        .to_string();
    assert_eq!(committed_err, stale.to_string());
    // Missing.
    std::fs::remove_file(&cert).unwrap();
    let missing = mpcbf_codegen::certify::reuse(&p, &cert).unwrap_err();
    assert!(
        matches!(
            missing,
            CertifyError::NeedsSynthesis {
                found: Found::Missing,
                ..
            }
        ),
        "{missing:?}"
    );
    assert!(missing.to_string().contains("is missing") && missing.to_string().contains(&command));
    std::fs::remove_dir_all(spec.parent().unwrap()).unwrap();
}
