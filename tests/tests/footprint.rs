//! The firmware footprint of every committed spec's step path (issue #49,
//! docs/codegen.md, "Firmware footprint"): code size, worst stack depth,
//! checked against a measured high-water mark, and the controller's storage.
//!
//! `tests/footprint` builds the generated controllers with their C API as
//! one `no_std` static library, in the generated crate's release profile,
//! with non-PIC code as firmware has and `-Z emit-stack-sizes` (LLVM writes
//! each function's frame size into a `.stack_sizes` section; stable rustc
//! accepts the flag under `RUSTC_BOOTSTRAP=1`, for this measurement build
//! only, so the code measured is the one the workspace's compiler emits).
//! A C program generated here links it, runs every scenario's closed loop
//! through `<name>_step` and `<name>_filter`, and measures each call's stack
//! by painting the stack below it. In that same executable the call graph
//! of each entry point is walked from the disassembly (`objdump`, `nm`):
//! the code is the sum of the reachable functions' sizes, and the stack
//! bound the deepest path's sum of frames, each with its return address.
//! The walk refuses recursion and calls through pointers, which would make
//! the bound unsound; jumps through registers are the switches' jump
//! tables, within a function. libc's `memcpy`/`memset` are leaves whose
//! frames are their return addresses (firmware links compiler-builtins'
//! own instead).
//!
//! The default run measures the firmware example's three specs;
//! `MPCBF_FOOTPRINT_SPECS=all` (or a list separated by commas) measures
//! more, and `MPCBF_FOOTPRINT_WRITE=1` rewrites their rows of the table.
//! Each documented number must be within 10 % of the measured one.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use mpcbf_tests::root;

/// How far a documented number may be from the measured one.
const DRIFT: f64 = 0.10;
/// The stack target for linear2d's step path (its code target,
/// 64 kB, is not met: docs/codegen.md says by how much and why).
const LINEAR2D_STACK_MAX: u64 = 8 * 1024;
/// The stack painted below each measured call.
const PAINT: usize = 256 * 1024;
const DEFAULT_SPECS: &str = "double_integrator,linear2d,van_der_pol";
const TABLE_BEGIN: &str = "<!-- footprint: begin (tests/tests/footprint.rs) -->";
const TABLE_END: &str = "<!-- footprint: end -->";

fn run(cmd: &mut Command) -> String {
    let out = cmd.output().expect("the command runs");
    assert!(
        out.status.success(),
        "{cmd:?} failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn work_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target"))
        .join("footprint")
}

/// The committed specs to measure, sorted.
fn picked() -> Vec<String> {
    let wanted = std::env::var("MPCBF_FOOTPRINT_SPECS").unwrap_or_else(|_| DEFAULT_SPECS.into());
    let mut all: Vec<String> = std::fs::read_dir(root().join("specs"))
        .unwrap()
        .filter_map(|e| {
            let name = e.ok()?.file_name().into_string().ok()?;
            Some(name.strip_suffix(".mpcbf")?.to_owned())
        })
        .collect();
    all.sort();
    if wanted.trim() == "all" {
        return all;
    }
    let mut names: Vec<String> = wanted.split(',').map(|s| s.trim().to_owned()).collect();
    names.sort();
    for n in &names {
        assert!(
            all.contains(n),
            "MPCBF_FOOTPRINT_SPECS names `{n}`, which is no committed spec"
        );
    }
    names
}

/// Builds the static library of `names`, returns its path.
fn build_library(names: &[String]) -> PathBuf {
    let target = work_dir().join("target");
    let triple = "x86_64-unknown-linux-gnu";
    run(Command::new(env!("CARGO"))
        .args([
            "build",
            "--release",
            "--quiet",
            "--offline",
            "--target",
            triple,
        ])
        .current_dir(root().join("tests/footprint"))
        .env("CARGO_TARGET_DIR", &target)
        .env("MPCBF_FOOTPRINT_SPECS", names.join(","))
        .env("RUSTC_BOOTSTRAP", "1")
        .env(
            "RUSTFLAGS",
            "-Z emit-stack-sizes -Z plt=yes -C relocation-model=static",
        ));
    target.join(triple).join("release/libmpcbf_footprint.a")
}

/// The C program: for each spec, every scenario's closed loop through the
/// step and through the filter, each call measured by a painted stack.
fn measuring_program(names: &[String]) -> String {
    let mut c = String::from(include_str!("../footprint/measure_head.c"));
    let mut calls = String::new();
    for name in names {
        let problem = mpcbf_codegen::load(&root().join(format!("specs/{name}.mpcbf"))).unwrap();
        let (nx, nu) = (problem.states.len(), problem.inputs.len());
        writeln!(
            c,
            "DECLARE({name})\nstatic const struct scenario {name}_scenarios[] = {{"
        )
        .unwrap();
        for s in &problem.scenarios {
            let list = |v: &[f64]| {
                v.iter()
                    .map(|a| format!("{a:e}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            let reference = s.reference_input.clone().unwrap_or_else(|| vec![0.0; nu]);
            writeln!(
                c,
                "    {{ {{ {} }}, {{ {} }}, {} }},",
                list(&s.x0),
                list(&reference),
                s.steps
            )
            .unwrap();
        }
        writeln!(c, "}};").unwrap();
        writeln!(
            calls,
            "    MEASURE({name}, {nx}, sizeof {name}_scenarios / sizeof {name}_scenarios[0]);"
        )
        .unwrap();
    }
    write!(
        c,
        "static void *measure_all(void *unused) {{\n    (void)unused;\n{calls}    return 0;\n}}\n\n{}",
        include_str!("../footprint/measure_main.c")
    )
    .unwrap();
    c.replace("@PAINT@", &PAINT.to_string())
}

/// One spec's measured high-water marks and storage.
#[derive(Debug, Default)]
struct Measured {
    storage: u64,
    step: u64,
    filter: u64,
}

fn measure(exe: &Path) -> BTreeMap<String, Measured> {
    let mut out = BTreeMap::<String, Measured>::new();
    for line in run(&mut Command::new(exe)).lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        let [name, storage, step, filter] = w[..] else {
            panic!("unexpected line from the measuring program: {line}")
        };
        let n = |s: &str| s.parse::<u64>().unwrap();
        let m = Measured {
            storage: n(storage),
            step: n(step),
            filter: n(filter),
        };
        assert!(
            m.step < PAINT as u64 && m.filter < PAINT as u64,
            "{name}: the stack reached the painted limit"
        );
        out.insert(name.to_owned(), m);
    }
    out
}

#[path = "footprint/graph.rs"]
mod graph;

/// One row of the table.
#[derive(Debug, Clone, PartialEq)]
struct Row {
    storage: u64,
    step_code: u64,
    step_stack: u64,
    step_measured: u64,
    filter_code: u64,
    filter_stack: u64,
    filter_measured: u64,
}

impl Row {
    fn cells(&self) -> [u64; 7] {
        [
            self.storage,
            self.step_code,
            self.step_stack,
            self.step_measured,
            self.filter_code,
            self.filter_stack,
            self.filter_measured,
        ]
    }
}

const COLUMNS: [&str; 7] = [
    "storage (RAM)",
    "step code",
    "step stack bound",
    "step stack measured",
    "filter code",
    "filter stack bound",
    "filter stack measured",
];

/// The documented rows of docs/codegen.md's table, by spec.
fn documented(doc: &str) -> BTreeMap<String, [u64; 7]> {
    let (_, rest) = doc
        .split_once(TABLE_BEGIN)
        .expect("docs/codegen.md holds the footprint table");
    let (table, _) = rest.split_once(TABLE_END).expect("the table's end marker");
    table
        .lines()
        .filter_map(|l| {
            let cells: Vec<&str> = l
                .trim()
                .trim_matches('|')
                .split('|')
                .map(str::trim)
                .collect();
            let name = cells.first()?.strip_prefix('`')?.strip_suffix('`')?;
            let nums: Vec<u64> = cells[1..].iter().filter_map(|c| c.parse().ok()).collect();
            Some((name.to_owned(), nums.try_into().ok()?))
        })
        .collect()
}

/// The table between its markers, a row per spec.
fn table(rows: &BTreeMap<String, [u64; 7]>) -> String {
    let mut t = format!("{TABLE_BEGIN}\n| spec | {} |\n|---|", COLUMNS.join(" | "));
    t.push_str(&"---:|".repeat(COLUMNS.len()));
    t.push('\n');
    for (name, cells) in rows {
        let cells: Vec<String> = cells.iter().map(u64::to_string).collect();
        writeln!(t, "| `{name}` | {} |", cells.join(" | ")).unwrap();
    }
    t.push_str(TABLE_END);
    t
}

#[test]
fn every_step_path_fits_its_documented_footprint() {
    let names = picked();
    let lib = build_library(&names);
    let dir = work_dir();
    let source = dir.join("measure.c");
    std::fs::write(&source, measuring_program(&names)).unwrap();
    let exe = dir.join("measure");
    run(Command::new("cc")
        .args(["-O2", "-std=c11", "-no-pie", "-Wall", "-Werror", "-o"])
        .arg(&exe)
        .arg(&source)
        .arg(&lib)
        .args(["-lm", "-lpthread"]));
    let measured = measure(&exe);
    let disassembly = run(Command::new("objdump")
        .args(["-d", "--no-show-raw-insn"])
        .arg(&exe));
    let bytes = std::fs::read(&exe).unwrap();
    let elf = graph::Elf::parse(&bytes);
    let funcs = graph::parse_disassembly(&disassembly, &elf);
    let sizes = graph::parse_sizes(&run(Command::new("nm")
        .args(["-S", "--defined-only"])
        .arg(&exe)));
    let frames = elf.stack_sizes();
    let mut rows = BTreeMap::new();
    for name in &names {
        let m = &measured[name];
        let reach = |entry: &str| {
            graph::walk(&funcs, &sizes, &frames, &format!("{name}_{entry}"))
                .unwrap_or_else(|e| panic!("{name}_{entry}: {e}"))
        };
        let (step, filter) = (reach("step"), reach("filter"));
        for (entry, bound, seen) in [("step", &step, m.step), ("filter", &filter, m.filter)] {
            assert!(seen > 0, "{name}_{entry}: no stack use was measured");
            assert!(
                bound.stack >= seen,
                "{name}_{entry}: the walked bound {} B is below the measured high-water mark {seen} B",
                bound.stack
            );
        }
        let row = Row {
            storage: m.storage,
            step_code: step.code,
            step_stack: step.stack,
            step_measured: m.step,
            filter_code: filter.code,
            filter_stack: filter.stack,
            filter_measured: m.filter,
        };
        if name == "linear2d" {
            assert!(
                row.step_stack <= LINEAR2D_STACK_MAX,
                "linear2d's step path: {row:?}"
            );
        }
        rows.insert(name.clone(), row);
    }
    let doc_path = root().join("docs/codegen.md");
    let doc = std::fs::read_to_string(&doc_path).unwrap();
    if std::env::var_os("MPCBF_FOOTPRINT_WRITE").is_some() {
        let (head, rest) = doc
            .split_once(TABLE_BEGIN)
            .expect("the table's begin marker");
        let (_, tail) = rest.split_once(TABLE_END).expect("the table's end marker");
        let mut cells = documented(&doc);
        for (name, row) in &rows {
            cells.insert(name.clone(), row.cells());
        }
        std::fs::write(&doc_path, format!("{head}{}{tail}", table(&cells))).unwrap();
        return;
    }
    let docs = documented(&doc);
    let mut drifted = Vec::new();
    for (name, row) in &rows {
        let Some(cells) = docs.get(name) else {
            drifted.push(format!("`{name}` has no row"));
            continue;
        };
        for ((col, &doc), seen) in COLUMNS.iter().zip(cells).zip(row.cells()) {
            if (seen as f64 - doc as f64).abs() > DRIFT * doc as f64 {
                drifted.push(format!("`{name}` {col}: documented {doc}, measured {seen}"));
            }
        }
    }
    assert!(
        drifted.is_empty(),
        "docs/codegen.md's footprint table is off by more than {}%:\n{}\n\
         (MPCBF_FOOTPRINT_WRITE=1 rewrites the measured rows)",
        DRIFT * 100.0,
        drifted.join("\n")
    );
}

#[test]
fn the_walk_refuses_recursion_and_calls_through_pointers() {
    let text = "\
0000000000401000 <a>:\n  401000:\tcall   401100 <b>\n  401005:\tjmp    401200 <c>\n  40100a:\tjne    401003 <a+0x3>\n\
0000000000401100 <b>:\n  401100:\tcall   401000 <a>\n\
0000000000401200 <c>:\n  401200:\tcall   401300 <memcpy@plt>\n  401205:\tjmp    *%rax\n\
0000000000401300 <memcpy@plt>:\n  401300:\tjmp    *0x2fe2(%rip)\n\
0000000000401310 <printf@plt>:\n  401310:\tjmp    *0x2fea(%rip)\n\
0000000000401320 <p>:\n  401320:\tcall   401310 <printf@plt>\n\
0000000000401400 <d>:\n  401400:\tcall   *%rbx\n\
0000000000401500 <e>:\n  401500:\tmov    0x100(%rip),%r13        # 404000 <memset@GLIBC_2.2.5>\n\
  401507:\tmov    %r13,0x8(%rsp)\n  40150c:\tcall   *%r13\n\
  40150f:\tcall   *0x200(%rip)        # 404008 <memcpy@GLIBC_2.14>\n\
0000000000401600 <g>:\n  401600:\tmov    0x100(%rip),%r13        # 404000 <memset@GLIBC_2.2.5>\n\
  401607:\tje     40160f <g+0xf>\n  40160c:\tlea    0x8(%rsp),%r13\n  40160f:\tcall   *%r13\n\
0000000000401700 <h>:\n  401700:\tmov    0x100(%rip),%r13        # 404000 <memset@GLIBC_2.2.5>\n\
  401707:\tmov    %rax,%r13\n  40170a:\tcall   *%r13\n";
    // Function j's jump table (at 0x500000) lands at 0x401808, between
    // its first load and call; its second load and call have no landing
    // in between.
    let table: Vec<u8> = [0x401804u64, 0x401808, 0x900000]
        .iter()
        .flat_map(|a| a.to_le_bytes())
        .collect();
    let elf = minimal_elf(&[(".rodata", 0x500000, table)]);
    let text = format!(
        "{text}\
0000000000401800 <j>:\n  401800:\tjmp    *0x500000(,%rax,8)\n\
  401804:\tmov    0x100(%rip),%rbx        # 404000 <memset@GLIBC_2.2.5>\n\
  401808:\tcall   *%rbx\n  40180a:\tmov    0x100(%rip),%rbx        # 404000 <memset@GLIBC_2.2.5>\n\
  401810:\tcall   *%rbx\n\
0000000000401900 <k>:\n  401900:\tmov    0x100(%rip),%rax        # 404000 <memset@GLIBC_2.2.5>\n\
  401907:\tmov    $0x100,%edx\n  40190c:\tcall   *%rax\n\
  40190e:\tmov    0x100(%rip),%rax        # 404000 <memset@GLIBC_2.2.5>\n\
  401915:\tcall   401800 <j>\n  40191a:\tcall   *%rax\n"
    );
    let funcs = graph::parse_disassembly(&text, &graph::Elf::parse(&elf));
    assert_eq!(funcs["j"].unresolved_calls, 1);
    assert_eq!(funcs["j"].calls, BTreeSet::from(["memset@libc".to_owned()]));
    // k's rax survives a move, not a call.
    assert_eq!(funcs["k"].unresolved_calls, 1);
    assert!(funcs["k"].calls.contains("memset@libc"));
    assert_eq!(
        funcs["a"].calls,
        BTreeSet::from(["b".to_owned(), "c".to_owned()])
    );
    let sizes = BTreeMap::from([
        (0x401000, 16),
        (0x401100, 8),
        (0x401200, 32),
        (0x401500, 20),
    ]);
    let frames = BTreeMap::from([
        (0x401000, 40),
        (0x401100, 24),
        (0x401200, 56),
        (0x401320, 0),
        (0x401400, 0),
        (0x401500, 16),
        (0x401600, 0),
        (0x401700, 0),
    ]);
    // c: its frame and return address, then memcpy's return address.
    let c = graph::walk(&funcs, &sizes, &frames, "c").unwrap();
    assert_eq!(
        c,
        graph::Reach {
            code: 32,
            stack: 8 + 56 + 8,
            functions: 2
        }
    );
    let a = graph::walk(&funcs, &sizes, &frames, "a").unwrap_err();
    assert!(a.contains("recursion: a -> b -> a"), "{a}");
    // A PLT stub of anything but a libc leaf has no bound.
    let p = graph::walk(&funcs, &sizes, &frames, "p").unwrap_err();
    assert!(p.contains("printf@plt"), "{p}");
    let d = graph::walk(&funcs, &sizes, &frames, "d").unwrap_err();
    assert!(d.contains("through a pointer"), "{d}");
    // e calls memset through a register loaded from its GOT slot, and
    // memcpy through its slot.
    let e = graph::walk(&funcs, &sizes, &frames, "e").unwrap();
    assert_eq!(
        e,
        graph::Reach {
            code: 20,
            stack: 8 + 16 + 8,
            functions: 1
        }
    );
    assert_eq!(
        funcs["e"].calls,
        BTreeSet::from(["memcpy@libc".to_owned(), "memset@libc".to_owned()])
    );
    // g's call is also reached by a jump past the load; h overwrites it.
    for f in ["g", "h"] {
        let err = graph::walk(&funcs, &sizes, &frames, f).unwrap_err();
        assert!(err.contains("through a pointer 1 times"), "{f}: {err}");
    }
}

/// A minimal ELF64 holding `sections` (name, address, contents) after its
/// section-name table.
fn minimal_elf(sections: &[(&str, u64, Vec<u8>)]) -> Vec<u8> {
    let mut names = b"\0.shstrtab\0".to_vec();
    let mut elf = vec![0u8; 64];
    elf[..5].copy_from_slice(b"\x7fELF\x02");
    let mut headers = vec![(0u32, 0u64, 0usize, 0usize), (1, 0, 0, 0)];
    for (name, addr, body) in sections {
        headers.push((names.len() as u32, *addr, elf.len(), body.len()));
        names.extend_from_slice(name.as_bytes());
        names.push(0);
        elf.extend_from_slice(body);
    }
    headers[1].2 = elf.len();
    headers[1].3 = names.len();
    elf.extend_from_slice(&names);
    let shoff = elf.len();
    for (name, addr, off, size) in &headers {
        let mut h = vec![0u8; 64];
        h[..4].copy_from_slice(&name.to_le_bytes());
        h[16..24].copy_from_slice(&addr.to_le_bytes());
        h[24..32].copy_from_slice(&(*off as u64).to_le_bytes());
        h[32..40].copy_from_slice(&(*size as u64).to_le_bytes());
        elf.extend(h);
    }
    elf[0x28..0x30].copy_from_slice(&(shoff as u64).to_le_bytes());
    elf[0x3a..0x3c].copy_from_slice(&64u16.to_le_bytes());
    elf[0x3c..0x3e].copy_from_slice(&(headers.len() as u16).to_le_bytes());
    elf[0x3e..0x40].copy_from_slice(&1u16.to_le_bytes());
    elf
}

#[test]
fn the_stack_sizes_section_is_read_as_llvm_writes_it() {
    // Two entries, the second frame needing two ULEB128 bytes.
    let mut body = Vec::new();
    body.extend_from_slice(&0x401000u64.to_le_bytes());
    body.push(40);
    body.extend_from_slice(&0x401100u64.to_le_bytes());
    body.extend_from_slice(&[0x90, 0x03]); // 400
    let elf = minimal_elf(&[(".stack_sizes", 0, body)]);
    assert_eq!(
        graph::Elf::parse(&elf).stack_sizes(),
        BTreeMap::from([(0x401000, 40), (0x401100, 400)])
    );
}
