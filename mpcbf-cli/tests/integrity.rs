//! Hardening of the build-time path as users meet it: a hand-edited
//! certificate is rejected with a clear error, a spec edited after its
//! certificate was made is re-synthesized (or refused when synthesis is
//! off), and generated crates are byte-identical whatever the working
//! directory.

use std::path::{Path, PathBuf};
use std::process::Command;

use mpcbf_codegen::{Builder, Synthesis};

mod common;
use common::root;

/// A fresh directory under target/ holding a copy of linear2d's spec and
/// certificate.
fn sandbox(name: &str) -> PathBuf {
    let dir = root().join("target").join("test-integrity").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for f in ["linear2d.mpcbf", "linear2d.cert.json"] {
        std::fs::copy(root().join("specs").join(f), dir.join(f)).unwrap();
    }
    dir
}

fn mpcbf_gen(cwd: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_mpcbf-gen"))
        .args(args)
        .current_dir(cwd)
        .output()
        .unwrap()
}

fn edit_cert(dir: &Path, f: impl FnOnce(&mut serde_json::Value)) {
    let path = dir.join("linear2d.cert.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(&path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

/// A named edit of a certificate's JSON.
type Edit = (&'static str, Box<dyn Fn(&mut serde_json::Value)>);

fn builder(dir: &Path) -> Result<Vec<PathBuf>, String> {
    Builder::new()
        .spec(dir.join("linear2d.mpcbf"))
        .out_dir(dir.join("out"))
        .synthesis(Synthesis::Never)
        .cargo_directives(false)
        .compile()
        .map_err(|e| e.to_string())
}

/// One changed entry of `P`, a changed gain, and wrong dimensions: each is
/// refused by the CLI (exit 1) and by the build-script builder, with a
/// message that says the certificate was edited or is malformed.
#[test]
fn hand_edited_certificates_are_rejected_clearly() {
    let edits: [Edit; 3] = [
        (
            "entry",
            Box::new(|v| {
                let e = &mut v["sets"][0]["x_inv"][0][0];
                *e = serde_json::json!(e.as_f64().unwrap() * 0.9);
            }),
        ),
        (
            "gain",
            Box::new(|v| {
                let e = &mut v["sets"][1]["k"][0][0];
                *e = serde_json::json!(e.as_f64().unwrap() + 100.0);
            }),
        ),
        (
            "dims",
            Box::new(|v| {
                v["sets"][2]["k"] = serde_json::json!([[0.0, 0.0, 0.0]]);
            }),
        ),
    ];
    for (name, edit) in edits {
        let dir = sandbox(&format!("edited-{name}"));
        edit_cert(&dir, |v| edit(v));
        let out = mpcbf_gen(&dir, &["linear2d.mpcbf", "-o", "crate"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{name}: {err}");
        assert!(
            err.contains("edited or corrupted")
                || err.contains("dimension")
                || err.contains("shape"),
            "{name}: unclear error: {err}"
        );
        assert!(
            !dir.join("crate").join("src").exists(),
            "{name}: a crate was written"
        );
        let e = builder(&dir).expect_err("the builder accepted an edited certificate");
        assert!(e.contains("linear2d.cert.json"), "{name}: {e}");
    }
}

/// A certificate whose recorded spec hash is wrong is stale: without the
/// solver it is an error that says how to regenerate it; with the solver
/// it is re-synthesized and verified (and the file is left alone unless
/// `synth --write` is asked for).
#[test]
fn a_stale_certificate_forces_resynthesis_or_an_error() {
    let dir = sandbox("stale-hash");
    edit_cert(&dir, |v| {
        v["spec_sha256"] = serde_json::json!("0".repeat(64))
    });
    let e = builder(&dir).expect_err("a stale certificate was used without synthesis");
    assert!(
        e.contains("another version of the spec") || e.contains("synth"),
        "{e}"
    );
    let out = mpcbf_gen(&dir, &["synth", "linear2d.mpcbf"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("verified the existing certificate"));
    // It says that it re-synthesized, and how to store the new certificate.
    assert!(
        err.contains("was made for another version of the spec; synthesized a new one")
            && err.contains("--write"),
        "{err}"
    );

    // Editing the spec itself makes its certificate stale in the same way.
    let dir = sandbox("edited-spec");
    let spec = dir.join("linear2d.mpcbf");
    let text = std::fs::read_to_string(&spec)
        .unwrap()
        .replace("horizon         = 10", "horizon         = 12");
    std::fs::write(&spec, text).unwrap();
    let e = builder(&dir).expect_err("an edited spec reused its old certificate");
    assert!(e.contains("another version of the spec"), "{e}");
    let out = mpcbf_gen(&dir, &["linear2d.mpcbf", "-o", "crate"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("synthesized and verified"));
    assert!(String::from_utf8_lossy(&out.stderr).contains("synthesized a new one"));
}

/// Generating a crate from two working directories, with the spec named by
/// a relative and by an absolute path, gives the same bytes in every file.
#[test]
fn crates_are_byte_identical_from_two_working_directories() {
    let base = root()
        .join("target")
        .join("test-integrity")
        .join("determinism");
    let _ = std::fs::remove_dir_all(&base);
    let (a, b) = (base.join("a"), base.join("b"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(b.join("nested")).unwrap();
    let spec = root().join("specs/linear2d.mpcbf");
    let out_a = a.join("crate");
    let out_b = b.join("crate");
    // From the workspace root with a relative spec path, and from a nested
    // directory with an absolute one.
    let r1 = mpcbf_gen(
        &root(),
        &["specs/linear2d.mpcbf", "-o", out_a.to_str().unwrap()],
    );
    let r2 = mpcbf_gen(
        &b.join("nested"),
        &[spec.to_str().unwrap(), "-o", "../crate"],
    );
    assert!(r1.status.success() && r2.status.success());
    let mut files = Vec::new();
    for entry in walk(&out_a) {
        files.push(entry.strip_prefix(&out_a).unwrap().to_path_buf());
    }
    files.sort();
    assert!(files.len() >= 4, "{files:?}");
    for f in &files {
        let (x, y) = (
            std::fs::read(out_a.join(f)).unwrap(),
            std::fs::read(out_b.join(f)).unwrap(),
        );
        assert!(
            x == y,
            "{} differs between the two working directories",
            f.display()
        );
    }
    assert_eq!(walk(&out_b).len(), files.len());
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

/// A build script's synthesis failure carries the diagnostics located in
/// the spec, which `BuildError::exit` prints: every failing point with its
/// code, not one line.
#[test]
fn a_build_that_cannot_synthesize_says_where_and_why() {
    let root = common::root();
    let out = std::env::temp_dir().join(format!("mpcbf-build-unsynth-{}", std::process::id()));
    let err = Builder::new()
        .spec(root.join("tests/unsynthesizable/input_on_bound.mpcbf"))
        .out_dir(&out)
        .cargo_directives(false)
        .compile()
        .unwrap_err();
    let _ = std::fs::remove_dir_all(&out);
    let mpcbf_codegen::BuildFailure::Certify(e) = &err.failure else {
        panic!("{err}");
    };
    let d = e.diagnostics().expect("located");
    assert_eq!(d.codes(), vec![mpcbf_dsl::Code::InputOnBound]);
    assert!(
        d.render_plain().contains("input_on_bound.mpcbf:20:16"),
        "{}",
        d.render_plain()
    );
}

/// A command that synthesizes because the certificate is missing says so
/// before it starts, then how long it took and how to keep the result; with
/// the certificate in place it says nothing of synthesis.
#[test]
fn synthesis_in_a_simulation_is_announced() {
    let dir = sandbox("announced");
    std::fs::remove_file(dir.join("linear2d.cert.json")).unwrap();
    let out = mpcbf_gen(&dir, &["simulate", "linear2d.mpcbf", "--steps", "3"]);
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    let before = err
        .find("there is no certificate beside it; synthesizing and verifying 3 invariant sets")
        .unwrap_or_else(|| panic!("{err}"));
    let after = err
        .find("synthesized 3 sets in")
        .unwrap_or_else(|| panic!("{err}"));
    assert!(before < after, "{err}");
    assert!(err.contains("--write` stores the certificate"), "{err}");
    // Stored, it is only verified: no word of synthesis.
    assert!(
        mpcbf_gen(&dir, &["synth", "linear2d.mpcbf", "--write"])
            .status
            .success()
    );
    let out = mpcbf_gen(&dir, &["simulate", "linear2d.mpcbf", "--steps", "3"]);
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("synthes"), "{err}");
}

/// The command itself writes the committed bytes: `synth --fresh --json`
/// prints what `--write` stores, and for a linear and a polynomial spec
/// (with the option it was made with) that is the committed certificate,
/// byte for byte. `tests/tests/resynthesis.rs` covers every committed
/// certificate through the same library calls.
#[test]
fn synth_fresh_prints_the_committed_certificate() {
    for (spec, extra) in [
        ("specs/linear2d.mpcbf", &[][..]),
        ("specs/van_der_pol.mpcbf", &["--feedback-degree", "1"][..]),
    ] {
        let mut args = vec!["synth", spec, "--fresh", "--json"];
        args.extend_from_slice(extra);
        let out = mpcbf_gen(&root(), &args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let committed = std::fs::read(root().join(spec.replace(".mpcbf", ".cert.json"))).unwrap();
        assert!(
            out.stdout == committed,
            "`mpcbf-gen {}` differs from the committed certificate",
            args.join(" ")
        );
    }
}
