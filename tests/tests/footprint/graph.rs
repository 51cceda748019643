//! The call graph of an executable from `objdump -d`, its functions' sizes
//! from `nm -S`, their frames from the `.stack_sizes` section, and the walk
//! that bounds an entry point's code and stack.

use std::collections::{BTreeMap, BTreeSet};

/// libc's routines the step path may call, as leaves that use no stack
/// beyond their return address (x86_64's memcpy and memset keep
/// everything in registers).
const LIBC_LEAVES: [&str; 5] = ["memcpy", "memset", "memmove", "memcmp", "bcmp"];
/// Registers a call preserves: an address loaded into one of them is still
/// there after the calls in between.
const CALLEE_SAVED: [&str; 6] = ["rbx", "rbp", "r12", "r13", "r14", "r15"];

#[derive(Debug, Default)]
pub struct Function {
    pub addr: u64,
    /// Functions called or tail-called, and libc leaves (`memcpy@...`).
    pub calls: BTreeSet<String>,
    /// Calls through a pointer this parse could not resolve.
    pub unresolved_calls: usize,
}

/// One instruction: its address, mnemonic, operands, and the symbol
/// objdump names in its comment (a GOT slot such as `memcpy@GLIBC_2.14`).
struct Insn {
    addr: u64,
    mnemonic: String,
    operands: Vec<String>,
    slot: Option<String>,
}

/// Splits AT&T operands at the commas outside parentheses.
fn operands(text: &str) -> Vec<String> {
    let (mut out, mut depth, mut cur) = (Vec::new(), 0, String::new());
    for ch in text.chars() {
        match ch {
            '(' => depth += 1,
            ')' => depth -= 1,
            ',' if depth == 0 => {
                out.push(std::mem::take(&mut cur));
                continue;
            }
            _ => {}
        }
        cur.push(ch);
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// The 64-bit register an operand names (`%r13d` is `r13`, `%bl` is
/// `rbx`), or `None` for memory and immediates.
fn register(op: &str) -> Option<String> {
    let r = op.strip_prefix('%')?;
    let legacy = [
        ("rax", ["eax", "ax", "al", "ah"]),
        ("rbx", ["ebx", "bx", "bl", "bh"]),
        ("rcx", ["ecx", "cx", "cl", "ch"]),
        ("rdx", ["edx", "dx", "dl", "dh"]),
        ("rsi", ["esi", "si", "sil", "sil"]),
        ("rdi", ["edi", "di", "dil", "dil"]),
        ("rbp", ["ebp", "bp", "bpl", "bpl"]),
    ];
    for (full, parts) in legacy {
        if r == full || parts.contains(&r) {
            return Some(full.to_owned());
        }
    }
    let n = r.trim_end_matches(['d', 'w', 'b']);
    (n.starts_with('r') && n[1..].parse::<u8>().is_ok()).then(|| n.to_owned())
}

/// The libc leaf a GOT slot's comment names, if it is one.
fn leaf(slot: &str) -> Option<&str> {
    let base = slot.split('@').next()?;
    LIBC_LEAVES.contains(&base).then_some(base)
}

/// Resolves `call *%reg` at `at`: the register must be loaded from a libc
/// leaf's GOT slot earlier in straight-line code, with no instruction in
/// between that writes it and no jump landing between the load and the
/// call. A register a call clobbers must have only moves in between.
/// Anything else stays unresolved.
fn resolve(insns: &[Insn], at: usize, reg: &str, targets: &BTreeSet<u64>) -> Option<String> {
    if targets.contains(&insns[at].addr) {
        return None;
    }
    let kept = CALLEE_SAVED.contains(&reg);
    for i in (0..at).rev() {
        let insn = &insns[i];
        if !kept && !["mov", "movl", "movq", "lea"].contains(&insn.mnemonic.as_str()) {
            return None;
        }
        let writes = match insn.mnemonic.as_str() {
            "push" | "call" | "cmp" | "test" => false,
            "xchg" => insn
                .operands
                .iter()
                .any(|o| register(o).as_deref() == Some(reg)),
            _ => insn.operands.last().and_then(|o| register(o)).as_deref() == Some(reg),
        };
        if writes {
            let load = insn.mnemonic == "mov" && insn.operands[0].ends_with("(%rip)");
            return load
                .then(|| insn.slot.as_deref().and_then(leaf))
                .flatten()
                .map(str::to_owned);
        }
        if targets.contains(&insn.addr) || insn.mnemonic.starts_with("ret") {
            return None;
        }
    }
    None
}

/// The edges of one function's instructions.
fn edges(name: &str, insns: &[Insn], elf: &Elf<'_>, funcs: &mut BTreeMap<String, Function>) {
    // Where jumps within the function land. A jump table's entries are read
    // from the executable until one leaves the function (reading on into a
    // neighbouring table only adds targets); a jump through a register
    // lands anywhere, which no straight-line resolution survives.
    let (first, last) = (
        insns.first().map_or(0, |i| i.addr),
        insns.last().map_or(0, |i| i.addr),
    );
    let mut targets = BTreeSet::new();
    let mut tables = false;
    for insn in insns {
        if insn.mnemonic.starts_with('j') {
            match insn.operands.first().map(String::as_str) {
                Some(op) if op.starts_with('*') => {
                    let base = op
                        .strip_prefix("*0x")
                        .and_then(|t| t.strip_suffix(",8)"))
                        .and_then(|t| t.split_once("(,%"))
                        .and_then(|(disp, _)| u64::from_str_radix(disp, 16).ok());
                    let Some(base) = base else {
                        tables = true;
                        continue;
                    };
                    let mut at = base;
                    while let Some(t) = elf.read_u64(at).filter(|t| (first..=last).contains(t)) {
                        targets.insert(t);
                        at += 8;
                    }
                }
                Some(op) => {
                    if let Some(addr) = op
                        .split_whitespace()
                        .next()
                        .and_then(|a| u64::from_str_radix(a, 16).ok())
                    {
                        targets.insert(addr);
                    }
                }
                None => {}
            }
        }
    }
    let f = funcs.get_mut(name).unwrap();
    for (i, insn) in insns.iter().enumerate() {
        let is_call = insn.mnemonic.starts_with("call");
        if !(is_call || insn.mnemonic.starts_with('j')) {
            continue;
        }
        let Some(op) = insn.operands.first() else {
            continue;
        };
        if let Some(through) = op.strip_prefix('*') {
            if !is_call {
                continue; // a switch's jump table, within the function
            }
            let resolved = match (&insn.slot, register(through)) {
                (Some(slot), None) => leaf(slot).map(str::to_owned),
                (None, Some(reg)) if !tables => resolve(insns, i, &reg, &targets),
                _ => None,
            };
            match resolved {
                Some(leaf) => {
                    f.calls.insert(format!("{leaf}@libc"));
                }
                None => f.unresolved_calls += 1,
            }
            continue;
        }
        let Some(target) = op.split_once('<').and_then(|(_, t)| t.strip_suffix('>')) else {
            continue;
        };
        if !target.contains('+') && target != name {
            f.calls.insert(target.to_owned());
        }
    }
}

/// Functions from `objdump -d --no-show-raw-insn` output: direct calls,
/// jumps to another function's start (tail calls) and calls to libc's
/// leaves through the GOT are edges.
pub fn parse_disassembly(text: &str, elf: &Elf<'_>) -> BTreeMap<String, Function> {
    let mut funcs = BTreeMap::<String, Function>::new();
    let mut bodies: Vec<(String, Vec<Insn>)> = Vec::new();
    for line in text.lines() {
        if let Some((addr, name)) = line.strip_suffix(">:").and_then(|h| h.split_once(" <"))
            && let Ok(addr) = u64::from_str_radix(addr.trim(), 16)
        {
            funcs.insert(
                name.to_owned(),
                Function {
                    addr,
                    ..Default::default()
                },
            );
            bodies.push((name.to_owned(), Vec::new()));
            continue;
        }
        let (Some((_, body)), Some((addr, insn))) = (bodies.last_mut(), line.split_once(":\t"))
        else {
            continue;
        };
        let Ok(addr) = u64::from_str_radix(addr.trim(), 16) else {
            continue;
        };
        let (code, comment) = insn.split_once('#').unwrap_or((insn, ""));
        let code = code.trim();
        let (mnemonic, rest) = code.split_once(char::is_whitespace).unwrap_or((code, ""));
        let slot = comment
            .split_once('<')
            .and_then(|(_, s)| s.strip_suffix('>'))
            .map(str::to_owned);
        let rest = rest.trim();
        // A direct target keeps its `addr <sym>` together.
        let operands = if rest.contains('<') {
            vec![rest.to_owned()]
        } else {
            operands(rest)
        };
        body.push(Insn {
            addr,
            mnemonic: mnemonic.to_owned(),
            operands,
            slot,
        });
    }
    for (name, insns) in &bodies {
        edges(name, insns, elf, &mut funcs);
    }
    funcs
}

/// Sizes of the text symbols from `nm -S` output, by address.
pub fn parse_sizes(text: &str) -> BTreeMap<u64, u64> {
    text.lines()
        .filter_map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            let [addr, size, kind, _] = w[..] else {
                return None;
            };
            if !kind.eq_ignore_ascii_case("t") {
                return None;
            }
            Some((
                u64::from_str_radix(addr, 16).ok()?,
                u64::from_str_radix(size, 16).ok()?,
            ))
        })
        .collect()
}

/// A section of an ELF64 file: its name, address, file offset and size.
struct Section {
    name: Vec<u8>,
    addr: u64,
    offset: usize,
    size: usize,
}

/// The sections of an ELF64 executable, to read its `.stack_sizes` and its
/// jump tables.
pub struct Elf<'a> {
    bytes: &'a [u8],
    sections: Vec<Section>,
}

impl<'a> Elf<'a> {
    pub fn parse(bytes: &'a [u8]) -> Self {
        let u16_at = |o: usize| u16::from_le_bytes(bytes[o..o + 2].try_into().unwrap()) as usize;
        let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap()) as usize;
        let u64_at = |o: usize| u64::from_le_bytes(bytes[o..o + 8].try_into().unwrap());
        assert_eq!(&bytes[..5], b"\x7fELF\x02", "an ELF64 file");
        let (shoff, shentsize, shnum, shstrndx) = (
            u64_at(0x28) as usize,
            u16_at(0x3a),
            u16_at(0x3c),
            u16_at(0x3e),
        );
        let header = |i: usize| shoff + i * shentsize;
        let strtab = u64_at(header(shstrndx) + 24) as usize;
        let sections = (0..shnum)
            .map(|i| {
                let h = header(i);
                let name_at = strtab + u32_at(h);
                let end = bytes[name_at..].iter().position(|&b| b == 0).unwrap();
                Section {
                    name: bytes[name_at..name_at + end].to_vec(),
                    addr: u64_at(h + 16),
                    offset: u64_at(h + 24) as usize,
                    size: u64_at(h + 32) as usize,
                }
            })
            .collect();
        Elf { bytes, sections }
    }

    /// The 8 bytes at virtual address `addr`, if a loaded section holds them.
    fn read_u64(&self, addr: u64) -> Option<u64> {
        let s = self
            .sections
            .iter()
            .find(|s| s.addr != 0 && addr >= s.addr && addr + 8 <= s.addr + s.size as u64)?;
        let at = s.offset + (addr - s.addr) as usize;
        Some(u64::from_le_bytes(
            self.bytes.get(at..at + 8)?.try_into().ok()?,
        ))
    }

    /// The `.stack_sizes` section: (address, ULEB128 frame size) pairs, as
    /// LLVM writes them.
    pub fn stack_sizes(&self) -> BTreeMap<u64, u64> {
        let mut out = BTreeMap::new();
        for s in self.sections.iter().filter(|s| s.name == b".stack_sizes") {
            let body = &self.bytes[s.offset..s.offset + s.size];
            let mut p = 0;
            while p < body.len() {
                let addr = u64::from_le_bytes(body[p..p + 8].try_into().unwrap());
                p += 8;
                let (mut frame, mut shift) = (0u64, 0);
                loop {
                    let b = body[p];
                    p += 1;
                    frame |= u64::from(b & 0x7f) << shift;
                    shift += 7;
                    if b & 0x80 == 0 {
                        break;
                    }
                }
                out.insert(addr, frame);
            }
        }
        out
    }
}

/// What an entry point reaches.
#[derive(Debug, PartialEq)]
pub struct Reach {
    /// Bytes of code: the sizes of every reachable function.
    pub code: u64,
    /// Bytes of stack on the deepest path, return addresses included.
    pub stack: u64,
    pub functions: usize,
}

/// The deepest stack below `f`, memoized; `path` is the chain of callers,
/// for recursion.
fn deepest(
    f: &str,
    funcs: &BTreeMap<String, Function>,
    frames: &BTreeMap<u64, u64>,
    path: &mut Vec<String>,
    memo: &mut BTreeMap<String, u64>,
) -> Result<u64, String> {
    if let Some(&d) = memo.get(f) {
        return Ok(d);
    }
    if path.iter().any(|p| p == f) {
        return Err(format!("recursion: {} -> {f}", path.join(" -> ")));
    }
    let Some(func) = funcs.get(f) else {
        return match f.split_once('@').map(|(base, _)| base) {
            Some(base) if LIBC_LEAVES.contains(&base) => Ok(8),
            _ => Err(format!(
                "calls `{f}`, which is neither in the executable nor a libc leaf"
            )),
        };
    };
    if func.unresolved_calls > 0 {
        return Err(format!(
            "`{f}` calls through a pointer {} times",
            func.unresolved_calls
        ));
    }
    let frame = match frames.get(&func.addr) {
        Some(&s) => s,
        // A PLT stub only jumps on: what it reaches must be a leaf.
        None if f
            .strip_suffix("@plt")
            .is_some_and(|b| LIBC_LEAVES.contains(&b)) =>
        {
            0
        }
        None if f.ends_with("@plt") => {
            return Err(format!(
                "calls `{f}`, a stub of something that is not a libc leaf"
            ));
        }
        None => return Err(format!("`{f}` has no frame size in .stack_sizes")),
    };
    path.push(f.to_owned());
    let mut below = 0;
    for c in &func.calls {
        below = below.max(deepest(c, funcs, frames, path, memo)?);
    }
    path.pop();
    let d = 8 + frame + below;
    memo.insert(f.to_owned(), d);
    Ok(d)
}

/// Walks the calls from `root`: the code of every reachable function, and
/// the deepest path's frames, each with its 8-byte return address.
pub fn walk(
    funcs: &BTreeMap<String, Function>,
    sizes: &BTreeMap<u64, u64>,
    frames: &BTreeMap<u64, u64>,
    root: &str,
) -> Result<Reach, String> {
    let stack = deepest(root, funcs, frames, &mut Vec::new(), &mut BTreeMap::new())?;
    let mut seen = BTreeSet::new();
    let mut todo = vec![root.to_owned()];
    while let Some(f) = todo.pop() {
        if let Some(func) = funcs.get(&f)
            && seen.insert(f.clone())
        {
            todo.extend(func.calls.iter().cloned());
        }
    }
    let code = seen
        .iter()
        .map(|f| sizes.get(&funcs[f].addr).copied().unwrap_or(0))
        .sum();
    Ok(Reach {
        code,
        stack,
        functions: seen.len(),
    })
}
