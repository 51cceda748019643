//! The generated controllers from C (issue #36): `mpcbf-gen --c-api`
//! crates build as static libraries; the generated C closed loop compiles
//! as C99 and as C++ with `-Wall -Wextra -Werror -pedantic` and links
//! against them; and its inputs equal the Rust controller's bit for bit
//! over every scenario. The entry points' error statuses are checked from
//! Rust on the same functions (the tests crate's modules carry the C API).
//!
//! The three specs cover a linear plant (linear2d), a polynomial one with a
//! filter scenario (van_der_pol) and two inputs with routes between islands
//! (double_integrator).

use std::path::PathBuf;
use std::process::Command;

use mpcbf_codegen::emit::{Options, krate};
use mpcbf_dsl::problem::Mode;
use mpcbf_runtime::ffi::{CSettings, CStatus, CStepInfo};
use mpcbf_runtime::{Controller, Model, Settings, workspace_len};
use mpcbf_tests::generated::{double_integrator, linear2d, van_der_pol};
use mpcbf_tests::root;

/// Where the generated crates and their builds go.
fn work_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target"))
        .join("c-api")
}

fn run(cmd: &mut Command) -> String {
    let out = cmd.output().expect("the command runs");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{cmd:?} failed:\n{text}");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Generates `specs/<name>.mpcbf` as a crate with the C API (its runtime
/// vendored, as users get it), builds its static library, and compiles the
/// C example as C99 and as C++ against it. Returns the two executables.
fn build(name: &str) -> (PathBuf, PathBuf) {
    let spec = root().join(format!("specs/{name}.mpcbf"));
    let compiled = mpcbf_codegen::compile_committed(&spec).unwrap();
    let json = mpcbf_codegen::certify::certificate::to_json(&compiled.certificate).unwrap();
    let label = format!("{name}.mpcbf");
    let files = krate::files(
        &compiled.lowered,
        &compiled.graph,
        &json,
        &label,
        &krate::Runtime::Vendored,
        &Options { c_api: true },
    );
    let dir = work_dir().join(name);
    krate::write(&dir, &files).unwrap();
    let target = work_dir().join("target");
    run(Command::new(env!("CARGO"))
        .args(["build", "--release", "--quiet", "--offline"])
        .current_dir(&dir)
        .env("CARGO_TARGET_DIR", &target)
        .env_remove("RUSTFLAGS"));
    let krate_name = mpcbf_dsl::naming::crate_name(&compiled.problem.name);
    let lib = target.join(format!("release/lib{krate_name}.a"));
    assert!(lib.exists(), "{} was not built", lib.display());
    let flags = ["-Wall", "-Wextra", "-Werror", "-pedantic"];
    let example = dir.join("examples/c/closed_loop.c");
    let include = dir.join("include");
    // The C99 build is the generated Makefile's (its flags are the ones
    // above), which finds the library through CARGO_TARGET_DIR as cargo
    // wrote it.
    run(Command::new("make")
        .arg("-s")
        .arg("-B")
        .arg("-C")
        .arg(dir.join("examples/c"))
        .env("CARGO_TARGET_DIR", &target)
        .env_remove("LIB")
        .env_remove("CFLAGS")
        .env_remove("CC"));
    let c_bin = dir.join("examples/c/closed_loop");
    let cpp_bin = dir.join("closed_loop_cpp");
    run(Command::new("c++")
        .arg("-std=c++11")
        .args(flags)
        .arg("-I")
        .arg(&include)
        .args(["-x", "c++"])
        .arg(&example)
        .args(["-x", "none"])
        .arg(&lib)
        .arg("-o")
        .arg(&cpp_bin));
    (c_bin, cpp_bin)
}

/// One line of the example's output: scenario, step, status, inputs.
#[derive(Debug, PartialEq)]
struct Line {
    scenario: String,
    step: usize,
    status: i32,
    inputs: Vec<u64>,
}

fn parse(out: &str) -> Vec<Line> {
    out.lines()
        .map(|l| {
            let mut w = l.split(' ');
            Line {
                scenario: w.next().unwrap().to_string(),
                step: w.next().unwrap().parse().unwrap(),
                status: w.next().unwrap().parse().unwrap(),
                inputs: w.map(|v| v.parse::<f64>().unwrap().to_bits()).collect(),
            }
        })
        .collect()
}

/// The same closed loops in Rust: the controller through its Rust API on
/// a fresh workspace per scenario, the model stepped by `Model::step`.
fn rust_loops<M: Model + Copy>(model: M, name: &str) -> Vec<Line> {
    let spec = root().join(format!("specs/{name}.mpcbf"));
    let problem = mpcbf_codegen::load(&spec).unwrap();
    let d = model.dims();
    let mut lines = Vec::new();
    for s in &problem.scenarios {
        let mut buf = vec![0.0; workspace_len(d)];
        let mut c = Controller::new(model, &mut buf, Settings::default()).unwrap();
        let (mut x, mut u, mut next) = (s.x0.clone(), vec![0.0; d.nu], vec![0.0; d.nx]);
        let reference = s.reference_input.clone().unwrap_or(vec![0.0; d.nu]);
        for k in 0..s.steps {
            let status = if s.mode == Mode::Filter {
                c.filter(&x, &reference, &mut u)
            } else {
                c.step(&x, &mut u)
            };
            lines.push(Line {
                scenario: s.name.clone(),
                step: k,
                status: CStatus::of(&status) as i32,
                inputs: u.iter().map(|v| v.to_bits()).collect(),
            });
            model.step(&x, &u, &mut next);
            x.clone_from(&next);
        }
    }
    lines
}

/// Both languages' runs equal the Rust controller's, line for line and bit
/// for bit. Both sides run the same Rust code on the same doubles (the C
/// side through the static library, built in release), and Rust never
/// contracts `a·b + c` into a fused multiply-add on its own, so nothing
/// may differ: the tolerance is zero.
fn same_loops<M: Model + Copy>(model: M, name: &str) {
    let rust = rust_loops(model, name);
    assert!(!rust.is_empty(), "{name} has no scenario");
    let (c_bin, cpp_bin) = build(name);
    for bin in [c_bin, cpp_bin] {
        let c = parse(&run(&mut Command::new(&bin)));
        assert_eq!(c.len(), rust.len(), "{name}: {} steps", bin.display());
        for (a, b) in c.iter().zip(&rust) {
            assert_eq!(a, b, "{name} ({}): C against Rust", bin.display());
        }
    }
}

#[test]
fn c_closed_loops_equal_the_rust_controller_bit_for_bit() {
    same_loops(linear2d::Linear2d, "linear2d");
    same_loops(van_der_pol::VanDerPol, "van_der_pol");
    same_loops(double_integrator::DoubleIntegrator, "double_integrator");
}

/// Storage for the entry points below, aligned as C aligns it.
fn slot() -> Box<std::mem::MaybeUninit<linear2d::c_api::Slot>> {
    Box::new(std::mem::MaybeUninit::uninit())
}

#[test]
fn bad_pointers_and_settings_come_back_as_statuses() {
    use linear2d::c_api::*;
    let mut s = slot();
    let c = s.as_mut_ptr();
    let (x, mut u) = ([-0.2, -0.5], [7.0]);
    let null = std::ptr::null_mut::<Slot>();
    unsafe {
        // Before init: not initialized, nothing written.
        assert_eq!(
            linear2d_step(c, x.as_ptr(), u.as_mut_ptr()),
            CStatus::NotInitialized
        );
        assert_eq!(u, [7.0]);
        assert_eq!(linear2d_init(null, std::ptr::null()), CStatus::NullPointer);
        let odd = c.cast::<u8>().wrapping_add(4).cast::<Slot>();
        assert_eq!(linear2d_init(odd, std::ptr::null()), CStatus::Misaligned);
        // Settings out of range.
        let mut settings = std::mem::MaybeUninit::<CSettings>::uninit();
        assert_eq!(
            linear2d_default_settings(settings.as_mut_ptr()),
            CStatus::Ok
        );
        let good = settings.assume_init();
        assert_eq!(good, CSettings::from_settings(&Settings::default()));
        for bad in [
            CSettings {
                tol: f64::NAN,
                ..good
            },
            CSettings {
                max_iter: 0,
                ..good
            },
            CSettings {
                scp_iters: 101,
                ..good
            },
            CSettings {
                safe_margin: -1.0,
                ..good
            },
            CSettings {
                gap_tol: 1.0,
                ..good
            },
        ] {
            assert_eq!(linear2d_init(c, &bad), CStatus::InvalidSettings);
        }
        assert_eq!(linear2d_init(c, &good), CStatus::Ok);
        // Null or misaligned arrays: an error, and nothing written.
        assert_eq!(
            linear2d_step(c, std::ptr::null(), u.as_mut_ptr()),
            CStatus::NullPointer
        );
        assert_eq!(
            linear2d_step(c, x.as_ptr(), std::ptr::null_mut()),
            CStatus::NullPointer
        );
        let bytes = [0u8; 24];
        let odd_x = bytes.as_ptr().wrapping_add(1).cast::<f64>();
        assert_eq!(linear2d_step(c, odd_x, u.as_mut_ptr()), CStatus::Misaligned);
        assert_eq!(
            linear2d_filter(c, x.as_ptr(), std::ptr::null(), u.as_mut_ptr()),
            CStatus::NullPointer
        );
        assert_eq!(u, [7.0]);
        // Nothing planned yet.
        assert_eq!(
            linear2d_plan(
                c,
                std::ptr::null_mut(),
                std::ptr::null_mut(),
                std::ptr::null_mut()
            ),
            CStatus::NoPlan
        );
        // A NaN state is a status with a bounded input, not a NaN input.
        let nan = [f64::NAN, 0.0];
        assert_eq!(
            linear2d_step(c, nan.as_ptr(), u.as_mut_ptr()),
            CStatus::InvalidState
        );
        assert!(u[0].is_finite() && u[0].abs() <= 1.0, "{u:?}");
        // A copy of initialized storage is not initialized: the controller
        // inside it would borrow the original's workspace.
        let mut moved = slot();
        std::ptr::copy_nonoverlapping(c, moved.as_mut_ptr(), 1);
        assert_eq!(
            linear2d_step(moved.as_mut_ptr(), x.as_ptr(), u.as_mut_ptr()),
            CStatus::NotInitialized
        );
        assert_eq!(linear2d_reset(moved.as_mut_ptr()), CStatus::NotInitialized);
        // Storage as the header sizes it.
        assert!(linear2d_storage_size() <= STORAGE_SIZE);
        assert!(linear2d_storage_align() <= STORAGE_ALIGN);
        let sha = std::ffi::CStr::from_ptr(linear2d_spec_sha256());
        assert_eq!(sha.to_str().unwrap().len(), 64);
    }
}

#[test]
fn plan_and_info_are_the_controllers() {
    use linear2d::c_api::*;
    let mut s = slot();
    let c = s.as_mut_ptr();
    let mut buf = vec![0.0; linear2d::WORKSPACE_LEN];
    let mut r = Controller::new(linear2d::Linear2d, &mut buf, Settings::default()).unwrap();
    let mut x = [-0.2, -0.5];
    let (mut u, mut v) = ([0.0], [0.0]);
    unsafe {
        assert_eq!(linear2d_init(c, std::ptr::null()), CStatus::Ok);
        let mut info = std::mem::MaybeUninit::<CStepInfo>::uninit();
        assert_eq!(linear2d_info(c, info.as_mut_ptr()), CStatus::Ok);
        assert_eq!(info.assume_init().status, CStatus::Ok);
        for _ in 0..30 {
            let status = linear2d_step(c, x.as_ptr(), u.as_mut_ptr());
            let rust = r.step(&x, &mut v);
            assert_eq!(status, CStatus::of(&rust));
            assert_eq!(u[0].to_bits(), v[0].to_bits());
            let (mut states, mut inputs, mut set) = ([0.0; 22], [0.0; 10], 0u32);
            assert_eq!(
                linear2d_plan(c, states.as_mut_ptr(), inputs.as_mut_ptr(), &mut set),
                CStatus::Ok
            );
            let p = r.plan().unwrap();
            assert_eq!(&states[..], p.states);
            assert_eq!(&inputs[..], p.inputs);
            assert_eq!(set as usize, p.set);
            assert_eq!(linear2d_info(c, info.as_mut_ptr()), CStatus::Ok);
            let i = info.assume_init();
            assert_eq!(i.status, status);
            assert_eq!(i.set as usize, p.set);
            assert_eq!(i.iterations as usize, r.last_work().iterations);
            assert_eq!(i.arrival, r.arrival().map_or(-1, |a| a as i32));
            // The state stepped in place: the arrays may overlap.
            assert_eq!(
                linear2d_model_step(x.as_ptr(), u.as_ptr(), x.as_mut_ptr()),
                CStatus::Ok
            );
        }
        assert_eq!(linear2d_reset(c), CStatus::Ok);
        assert_eq!(
            linear2d_plan(
                c,
                std::ptr::null_mut(),
                std::ptr::null_mut(),
                std::ptr::null_mut()
            ),
            CStatus::NoPlan
        );
    }
}

/// The fenced block of `lang` in docs/codegen.md's "C API" section.
fn docs_block(lang: &str) -> String {
    let docs = std::fs::read_to_string(root().join("docs/codegen.md")).unwrap();
    let section = &docs[docs
        .find("## C API")
        .expect("docs/codegen.md has a C API section")..];
    let start = section
        .find(&format!("```{lang}\n"))
        .unwrap_or_else(|| panic!("no {lang} block in the C API section"))
        + lang.len()
        + 4;
    let len = section[start..].find("```").unwrap();
    section[start..start + len].to_string()
}

/// A firmware folder as docs/codegen.md's "C API" section has it: the
/// `--c-api` crate of linear2d in `linear2d-controller/` and the generated
/// closed loop as `main.c`. Returns the folder and the scenarios' steps.
fn firmware(name: &str) -> (PathBuf, usize) {
    let dir = work_dir().join(name);
    let _ = std::fs::remove_dir_all(&dir);
    let spec = root().join("specs/linear2d.mpcbf");
    let compiled = mpcbf_codegen::compile_committed(&spec).unwrap();
    let json = mpcbf_codegen::certify::certificate::to_json(&compiled.certificate).unwrap();
    let files = krate::files(
        &compiled.lowered,
        &compiled.graph,
        &json,
        "linear2d.mpcbf",
        &krate::Runtime::Vendored,
        &Options { c_api: true },
    );
    krate::write(&dir.join("linear2d-controller"), &files).unwrap();
    let main = files
        .iter()
        .find(|(p, _)| p == "examples/c/closed_loop.c")
        .map(|(_, t)| t.clone())
        .unwrap();
    std::fs::write(dir.join("main.c"), main).unwrap();
    let steps = compiled.problem.scenarios.iter().map(|s| s.steps).sum();
    (dir, steps)
}

/// `cargo build --release` in the firmware folder's crate, into the
/// crate's own target directory, as docs/codegen.md's lines expect.
fn build_in_place(dir: &std::path::Path) {
    run(Command::new(env!("CARGO"))
        .args(["build", "--release", "--quiet", "--offline"])
        .current_dir(dir.join("linear2d-controller"))
        .env_remove("CARGO_TARGET_DIR")
        .env_remove("RUSTFLAGS"));
}

/// The Makefile line of docs/codegen.md links the library `cargo build
/// --release` writes in the crate (its own target directory, as the line
/// expects), and the program (the generated closed loop as `main.c`) runs
/// every scenario.
#[test]
fn the_docs_make_line_links_the_library() {
    let (dir, steps) = firmware("firmware-make");
    build_in_place(&dir);
    std::fs::write(
        dir.join("Makefile"),
        format!("CFLAGS = -std=c99 -O2\n{}", docs_block("make")),
    )
    .unwrap();
    run(Command::new("make")
        .arg("-s")
        .arg("-C")
        .arg(&dir)
        .arg("firmware")
        .env_remove("CFLAGS")
        .env_remove("CC"));
    let out = run(&mut Command::new(dir.join("firmware")));
    assert_eq!(out.lines().count(), steps);
}

/// The CMake snippet of docs/codegen.md links the crate exactly as
/// written: CMake runs `cargo build --release` in the crate and links the
/// library it wrote, and the program runs every scenario. CMake is not
/// part of Rust, so this test comes with the `cmake` feature of
/// mpcbf-tests, which `.ci/run` turns on after installing CMake.
#[cfg(feature = "cmake")]
#[test]
fn the_docs_cmake_snippet_links_the_library() {
    let (dir, steps) = firmware("firmware-cmake");
    std::fs::write(
        dir.join("CMakeLists.txt"),
        format!(
            "cmake_minimum_required(VERSION 3.13)\nproject(firmware C)\nadd_executable(firmware main.c)\n{}",
            docs_block("cmake")
        ),
    )
    .unwrap();
    let build = dir.join("build");
    run(Command::new("cmake")
        .arg("-S")
        .arg(&dir)
        .arg("-B")
        .arg(&build)
        .env_remove("CARGO_TARGET_DIR"));
    run(Command::new("cmake")
        .arg("--build")
        .arg(&build)
        .env_remove("CARGO_TARGET_DIR")
        .env_remove("RUSTFLAGS"));
    let out = run(&mut Command::new(build.join("firmware")));
    assert_eq!(out.lines().count(), steps);
}

/// The generated CMake package config, as docs/codegen.md uses it:
/// `find_package(linear2d_controller)` with the crate on
/// `CMAKE_PREFIX_PATH` imports `linear2d_controller::linear2d_controller`,
/// builds the library with cargo before linking, and the program runs
/// every scenario. Behind the `cmake` feature, like the snippet above.
#[cfg(feature = "cmake")]
#[test]
fn the_cmake_package_config_finds_and_builds_the_library() {
    let (dir, steps) = firmware("firmware-find-package");
    let docs = std::fs::read_to_string(root().join("docs/codegen.md")).unwrap();
    let start = docs
        .find("```cmake\ncmake_minimum_required")
        .expect("docs/codegen.md has the find_package CMakeLists.txt")
        + "```cmake\n".len();
    let len = docs[start..].find("```").unwrap();
    std::fs::write(dir.join("CMakeLists.txt"), &docs[start..start + len]).unwrap();
    let build = dir.join("build");
    run(Command::new("cmake")
        .arg("-S")
        .arg(&dir)
        .arg("-B")
        .arg(&build)
        .arg(format!(
            "-DCMAKE_PREFIX_PATH={}",
            dir.join("linear2d-controller").display()
        ))
        .env_remove("CARGO_TARGET_DIR"));
    run(Command::new("cmake")
        .arg("--build")
        .arg(&build)
        .env_remove("CARGO_TARGET_DIR")
        .env_remove("RUSTFLAGS"));
    let out = run(&mut Command::new(build.join("firmware")));
    assert_eq!(out.lines().count(), steps);
}

/// The helpers a C program needs so as not to retype the spec, called from
/// a C program that includes only the header: each status code's name
/// (and `UNKNOWN` for other ints), and the safe set's margins at a state,
/// equal to the spec's own `g_i(x)` (1e-12; the generated rows are the same
/// polynomials unrolled), with NaN refused as a status.
#[test]
fn the_c_helpers_need_only_the_header() {
    let (dir, _) = firmware("helpers");
    build_in_place(&dir);
    // The crate's own Makefile finds the library the in-place build wrote,
    // with CARGO_TARGET_DIR unset and set relative to the crate.
    for target_dir in [None, Some("target")] {
        let mut make = Command::new("make");
        make.args(["-s", "-B", "-C"])
            .arg(dir.join("linear2d-controller/examples/c"))
            .env_remove("LIB")
            .env_remove("CFLAGS")
            .env_remove("CC");
        match target_dir {
            Some(t) => make.env("CARGO_TARGET_DIR", t),
            None => make.env_remove("CARGO_TARGET_DIR"),
        };
        run(&mut make);
    }
    let main = r#"#include <math.h>
#include <stdio.h>
#include "linear2d_controller.h"

int main(void) {
    const int codes[] = {0, 1, 2, 3, 4, 5, 6, 7, 16, 17, 18, 19, 20, 8, 99, -1};
    const double x[LINEAR2D_NX] = {0.1, -0.2};
    const double bad[LINEAR2D_NX] = {NAN, 0.0};
    double margins[LINEAR2D_N_SAFE], least = 0.0;
    size_t i;
    linear2d_status s;
    for (i = 0; i < sizeof codes / sizeof codes[0]; ++i) {
        printf("name %d %s\n", codes[i], linear2d_status_name(codes[i]));
    }
    s = linear2d_safe_margin(x, margins, &least);
    printf("margin %d %.17g", (int)s, least);
    for (i = 0; i < LINEAR2D_N_SAFE; ++i) {
        printf(" %.17g", margins[i]);
    }
    printf("\n");
    least = 7.0;
    s = linear2d_safe_margin(bad, margins, &least);
    printf("nan %d %.17g\n", (int)s, least);
    s = linear2d_safe_margin(x, NULL, &least);
    printf("least-only %d %.17g\n", (int)s, least);
    s = linear2d_safe_margin(NULL, margins, &least);
    printf("null %d\n", (int)s);
    {
        const double u[LINEAR2D_NU] = {0.5};
        double x_dot[LINEAR2D_NX];
        s = linear2d_field(x, u, x_dot);
        printf("field %d %.17g %.17g\n", (int)s, x_dot[0], x_dot[1]);
        s = linear2d_field(x, u, NULL);
        printf("field-null %d\n", (int)s);
    }
    return 0;
}
"#;
    std::fs::write(dir.join("helpers.c"), main).unwrap();
    let bin = dir.join("helpers");
    run(Command::new("cc")
        .args(["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"])
        .arg("-I")
        .arg(dir.join("linear2d-controller/include"))
        .arg(dir.join("helpers.c"))
        .arg(dir.join("linear2d-controller/target/release/liblinear2d_controller.a"))
        .arg("-lm")
        .arg("-o")
        .arg(&bin));
    let out = run(&mut Command::new(&bin));
    let lines: Vec<Vec<&str>> = out.lines().map(|l| l.split(' ').collect()).collect();
    let names: Vec<&Vec<&str>> = lines.iter().filter(|l| l[0] == "name").collect();
    assert_eq!(names.len(), 16);
    for l in &names {
        let code: i32 = l[1].parse().unwrap();
        let want = CStatus::from_code(code).map_or("UNKNOWN", |s| s.name().to_str().unwrap());
        assert_eq!(l[2], want, "code {code}");
    }
    assert_eq!(names[1][2], "OPTIMAL");
    assert_eq!(names[13][2], "UNKNOWN");
    // The margins are the spec's rows at x = (0.1, -0.2).
    let problem = mpcbf_codegen::load(&root().join("specs/linear2d.mpcbf")).unwrap();
    let x = [0.1, -0.2];
    let rows: Vec<f64> = problem.safe_set.iter().map(|c| c.g.eval(&x)).collect();
    let margin = lines.iter().find(|l| l[0] == "margin").unwrap();
    assert_eq!(margin[1], (CStatus::Ok as i32).to_string());
    let least: f64 = margin[2].parse().unwrap();
    assert!((least - problem.safe_margin(&x)).abs() <= 1e-12, "{least}");
    let got: Vec<f64> = margin[3..].iter().map(|v| v.parse().unwrap()).collect();
    assert_eq!(got.len(), rows.len());
    for (a, b) in got.iter().zip(&rows) {
        assert!((a - b).abs() <= 1e-12, "{a} against {b}");
    }
    // NaN is a status and writes nothing; a null output is allowed, a null
    // state is not.
    let nan = lines.iter().find(|l| l[0] == "nan").unwrap();
    assert_eq!(nan[1], (CStatus::InvalidState as i32).to_string());
    assert_eq!(nan[2], "7");
    let only = lines.iter().find(|l| l[0] == "least-only").unwrap();
    assert_eq!(only[1], "0");
    assert_eq!(only[2].parse::<f64>().unwrap(), least);
    let null = lines.iter().find(|l| l[0] == "null").unwrap();
    assert_eq!(null[1], (CStatus::NullPointer as i32).to_string());
    // The continuous field from C is the generated `field`, to the bit.
    let field = lines.iter().find(|l| l[0] == "field").unwrap();
    assert_eq!(field[1], "0");
    let mut want = [0.0; 2];
    linear2d::field(&x, &[0.5], &mut want);
    let got: Vec<f64> = field[2..].iter().map(|v| v.parse().unwrap()).collect();
    assert_eq!(got, want);
    let null = lines.iter().find(|l| l[0] == "field-null").unwrap();
    assert_eq!(null[1], (CStatus::NullPointer as i32).to_string());
}

/// A hostile C caller (`tests/c/hostile.c`), built with
/// `-fsanitize=address,undefined` against the generated linear2d library:
/// states and references of NaN, ±∞, subnormals and 1e308, settings out of
/// range, null and misaligned pointers, storage copied or overwritten after
/// `init` (`NOT_INITIALIZED`), calls after `reset`, and one controller per
/// thread from 8 threads at once (each run equal to the sequential one to
/// the bit). Every call must return a documented status.
///
/// The library itself is instrumented too where nightly Rust is installed
/// (`-Zsanitizer=address`), so an access out of bounds inside it aborts the
/// program; a canary build that hands the library arrays shorter than the
/// header's must then be stopped by the sanitizer, or the check would
/// prove nothing. Without nightly the C side alone is instrumented, and the
/// test says so.
#[test]
fn a_hostile_c_caller_gets_statuses_under_the_sanitizers() {
    let (dir, _) = firmware("hostile");
    let krate = dir.join("linear2d-controller");
    let instrumented = nightly_asan_library(&krate);
    let lib = match &instrumented {
        Some(lib) => lib.clone(),
        None => {
            eprintln!(
                "note: no nightly Rust: the library is not instrumented, only the C caller is"
            );
            build_in_place(&dir);
            krate.join("target/release/liblinear2d_controller.a")
        }
    };
    let compile = |bin: &std::path::Path, canary: bool| {
        let mut cc = Command::new("cc");
        cc.args(["-std=c99", "-Wall", "-Wextra", "-pedantic", "-g"])
            .args(["-fsanitize=address,undefined", "-fno-sanitize-recover=all"])
            .arg("-fno-omit-frame-pointer")
            .arg("-I")
            .arg(krate.join("include"));
        if canary {
            // The short arrays are the point; gcc sees them too.
            cc.args([
                "-DHOSTILE_CANARY",
                "-Wno-stringop-overflow",
                "-Wno-stringop-overread",
            ]);
        } else {
            cc.arg("-Werror");
        }
        run(cc
            .arg(root().join("tests/c/hostile.c"))
            .arg(&lib)
            .args(["-lm", "-lpthread", "-ldl"])
            .arg("-o")
            .arg(bin));
    };
    let sanitized = |bin: &std::path::Path| {
        Command::new(bin)
            .env("ASAN_OPTIONS", "abort_on_error=1:detect_leaks=1")
            .env("UBSAN_OPTIONS", "print_stacktrace=1:halt_on_error=1")
            .output()
            .expect("the program runs")
    };
    let bin = dir.join("hostile");
    compile(&bin, false);
    let out = sanitized(&bin);
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        text.lines().collect::<Vec<_>>(),
        [
            "values 144",
            "settings",
            "pointers",
            "moved",
            "goals and references",
            "threads 8",
            "ok"
        ],
        "{text}"
    );
    if instrumented.is_some() {
        let canary = dir.join("hostile_canary");
        compile(&canary, true);
        let out = sanitized(&canary);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains("AddressSanitizer"),
            "the canary was not stopped:\n{}{err}",
            String::from_utf8_lossy(&out.stdout)
        );
    }
}

/// The crate's static library built by nightly Rust with
/// `-Zsanitizer=address`, into its own target directory; `None` where no
/// nightly toolchain is installed.
fn nightly_asan_library(krate: &std::path::Path) -> Option<PathBuf> {
    let clean = |c: &mut Command| {
        c.env_remove("RUSTUP_TOOLCHAIN")
            .env_remove("RUSTC")
            .env_remove("RUSTFLAGS")
            .env_remove("CARGO_TARGET_DIR");
    };
    let mut probe = Command::new("cargo");
    clean(&mut probe);
    let has_nightly = probe
        .args(["+nightly", "--version"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_nightly {
        return None;
    }
    let target = krate.join("asan-target");
    let mut build = Command::new("cargo");
    clean(&mut build);
    run(build
        .args(["+nightly", "build", "--release", "--quiet", "--offline"])
        .args(["--target", "x86_64-unknown-linux-gnu"])
        .current_dir(krate)
        .env("CARGO_TARGET_DIR", &target)
        .env("RUSTFLAGS", "-Zsanitizer=address"));
    Some(target.join("x86_64-unknown-linux-gnu/release/liblinear2d_controller.a"))
}

/// A value a hostile caller may pass: one of the edge cases, or any f64
/// at all (every bit pattern, NaNs with payloads and subnormals included).
fn hostile_value() -> impl proptest::strategy::Strategy<Value = f64> {
    use proptest::prelude::*;
    prop_oneof![
        prop::sample::select(vec![
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
            5e-324,
            -5e-324,
            1e308,
            -1e308,
            f64::MAX,
            0.0,
            -0.0,
        ]),
        any::<u64>().prop_map(f64::from_bits),
        -1.5f64..1.5,
    ]
}

/// One call of a hostile sequence.
#[derive(Debug, Clone)]
enum Call {
    Step([f64; 2]),
    Filter([f64; 2], f64),
    Reset,
    Plan,
    Info,
    Init {
        max_iter: u32,
        tol: f64,
        margin: f64,
    },
}

fn call() -> impl proptest::strategy::Strategy<Value = Call> {
    use proptest::prelude::*;
    let x = || [hostile_value(), hostile_value()];
    prop_oneof![
        4 => x().prop_map(Call::Step),
        2 => (x(), hostile_value()).prop_map(|(x, r)| Call::Filter(x, r)),
        1 => Just(Call::Reset),
        1 => Just(Call::Plan),
        1 => Just(Call::Info),
        1 => (0u32..1200, hostile_value(), hostile_value())
            .prop_map(|(max_iter, tol, margin)| Call::Init { max_iter, tol, margin }),
    ]
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]

    /// Property test through the `extern "C"` entry points: any sequence of
    /// calls with any values returns a documented status every time; an
    /// input is written only by a status that computes one, and is then
    /// finite and inside the box; an error leaves it untouched; settings
    /// out of their documented ranges are refused and leave the controller
    /// as it was. No call panics (a panic across `extern "C"` aborts the
    /// test binary).
    #[test]
    fn any_call_sequence_gets_documented_statuses(calls in proptest::collection::vec(call(), 1..40)) {
        use linear2d::c_api::*;
        let mut s = slot();
        let c = s.as_mut_ptr();
        let mut defaults = std::mem::MaybeUninit::<CSettings>::uninit();
        unsafe {
            proptest::prop_assert_eq!(linear2d_default_settings(defaults.as_mut_ptr()), CStatus::Ok);
            let defaults = defaults.assume_init();
            proptest::prop_assert_eq!(linear2d_init(c, std::ptr::null()), CStatus::Ok);
            let (mut states, mut inputs, mut set) = ([0.0; 22], [0.0; 10], 0u32);
            let mut info = std::mem::MaybeUninit::<CStepInfo>::uninit();
            for call in &calls {
                let mut u = [7.0];
                let status = match call {
                    Call::Step(x) => linear2d_step(c, x.as_ptr(), u.as_mut_ptr()),
                    Call::Filter(x, r) => linear2d_filter(c, x.as_ptr(), [*r].as_ptr(), u.as_mut_ptr()),
                    Call::Reset => linear2d_reset(c),
                    Call::Plan => linear2d_plan(c, states.as_mut_ptr(), inputs.as_mut_ptr(), &mut set),
                    Call::Info => linear2d_info(c, info.as_mut_ptr()),
                    Call::Init { max_iter, tol, margin } => {
                        let settings = CSettings { max_iter: *max_iter, tol: *tol, safe_margin: *margin, ..defaults };
                        let valid = (1..=1000).contains(max_iter)
                            && *tol > 0.0 && *tol < 1.0
                            && margin.is_finite() && *margin >= 0.0;
                        let status = linear2d_init(c, &settings);
                        proptest::prop_assert_eq!(
                            status,
                            if valid { CStatus::Ok } else { CStatus::InvalidSettings },
                            "{:?}", call
                        );
                        status
                    }
                };
                let code = status as i32;
                proptest::prop_assert!(CStatus::from_code(code).is_some(), "{:?}: code {}", call, code);
                match call {
                    Call::Step(x) | Call::Filter(x, _) => {
                        let computed = (CStatus::Optimal as i32..=CStatus::InvalidState as i32).contains(&code);
                        proptest::prop_assert!(computed, "{:?}: {:?}", call, status);
                        proptest::prop_assert!(u[0].is_finite() && u[0].abs() <= 1.0, "{:?}: u = {:?}", call, u);
                        if !x.iter().all(|v| v.is_finite()) {
                            proptest::prop_assert_eq!(status, CStatus::InvalidState);
                        }
                    }
                    _ => proptest::prop_assert_eq!(u, [7.0]),
                }
            }
        }
    }
}
