//! `cargo xtask qemu --profile N`: where the firmware's instructions go, per function.
//!
//! QEMU logs every translated block (`-d in_asm`: its instructions) and every block it executes
//! (`-d exec,nochain`: its start address and the symbol there). Summing each executed block's
//! instruction count per symbol gives an exact instruction profile of the run under
//! `-icount shift=0`, the clock the budgets are measured in. Blocks of the compiler's helpers
//! (`memcpy`, soft-float and libm routines) are charged to the function that called them, so a
//! copy of a beam set shows up in the code that made it. Functions inlined into others are
//! counted in the function they were inlined into (most of the controller is inlined into the
//! firmware's `main`). The whole run is profiled: boot (the blobs' load, the `@sqrt` check), the
//! plant, the trace output and every slot; the table divides by the number of slots.

use std::collections::HashMap;
use std::io::BufRead;

/// A function's share of a run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Entry {
    /// Instructions executed in its own blocks (and, for a caller row, in the helpers it called).
    pub insn: u64,
    /// Times its first block ran from its start address (its calls; 0 for helper rows).
    pub calls: u64,
}

/// Function start addresses (Thumb bit cleared) and names from a 32-bit little-endian ELF's
/// `.symtab`: every `STT_FUNC` symbol.
pub fn functions(elf: &[u8]) -> Result<HashMap<u64, String>, String> {
    let table = crate::elf::SectionTable::of(elf)?;
    let bad = || "truncated ELF".to_string();
    const SHT_SYMTAB: usize = 2;
    const STT_FUNC: u8 = 2;
    let mut out = HashMap::new();
    for i in 0..table.count {
        if table.field(i, 4)? != SHT_SYMTAB {
            continue;
        }
        let (off, size, link) = (table.field(i, 0x10)?, table.field(i, 0x14)?, table.field(i, 0x18)?);
        let strtab = table.field(link, 0x10)?;
        for s in (off..off + size).step_by(16) {
            let (name, value) = (table.u32_at(s).ok_or_else(bad)?, table.u32_at(s + 4).ok_or_else(bad)?);
            let info = *elf.get(s + 12).ok_or_else(bad)?;
            if info & 0xF != STT_FUNC {
                continue;
            }
            let start = strtab + name;
            let end = elf.get(start..).and_then(|t| t.iter().position(|b| *b == 0)).map(|n| start + n).ok_or_else(bad)?;
            out.insert((value & !1) as u64, String::from_utf8_lossy(&elf[start..end]).into_owned());
        }
    }
    Ok(out)
}

/// Whether a symbol is a compiler helper whose instructions belong to its caller.
fn is_helper(name: &str) -> bool {
    ["memcpy", "memclr", "memset", "memmove", "__aeabi_", "compiler_builtins", "libm"].iter().any(|h| name.contains(h))
}

/// The profile of a QEMU `-d in_asm,exec,nochain` log: per symbol, and per `caller <- helpers`.
/// `starts` are the function start addresses ([`functions`]), for the call counts.
/// With `from`, counting starts at the first block of a symbol that contains it (for example
/// the first actor's, to leave the boot and the mission's plan out).
pub fn profile(log: impl BufRead, starts: &HashMap<u64, String>, from: Option<&str>) -> Result<HashMap<String, Entry>, String> {
    let mut counting = from.is_none();
    let mut block_insn: HashMap<u64, u64> = HashMap::new();
    let (mut block, mut block_len) = (None::<u64>, 0u64);
    let mut rows: HashMap<String, Entry> = HashMap::new();
    let mut caller: Option<String> = None;
    for line in log.lines() {
        let line = line.map_err(|e| format!("QEMU log: {e}"))?;
        if let Some(rest) = line.strip_prefix("Trace ") {
            if let Some(pc) = block.take() {
                block_insn.insert(pc, block_len);
            }
            // `Trace 0: 0x7f… [00800408/0000bd60/00000110/ff020200] symbol`
            let Some((fields, sym)) = rest.split_once('[').and_then(|(_, r)| r.split_once(']')) else { continue };
            let Some(pc) = fields.split('/').nth(1).and_then(|p| u64::from_str_radix(p, 16).ok()) else { continue };
            let sym = sym.trim();
            counting = counting || from.is_some_and(|f| sym.contains(f));
            if !counting {
                continue;
            }
            let n = block_insn.get(&pc).copied().unwrap_or(0);
            let called = starts.contains_key(&pc);
            match (&caller, is_helper(sym)) {
                (Some(c), true) => rows.entry(format!("{c} <- helpers")).or_default().insn += n,
                _ => {
                    let e = rows.entry(sym.to_string()).or_default();
                    e.insn += n;
                    caller = Some(sym.to_string());
                }
            }
            if called {
                rows.entry(sym.to_string()).or_default().calls += 1;
            }
        } else if line.starts_with("IN:") || line.starts_with("----") {
            if let Some(pc) = block.take() {
                block_insn.insert(pc, block_len);
            }
            block_len = 0;
        } else if let Some(addr) = line.strip_prefix("0x").and_then(|l| l.split_once(':')).map(|(a, _)| a) {
            if block.is_none() {
                block = u64::from_str_radix(addr, 16).ok();
            }
            block_len += 1;
        }
    }
    Ok(rows)
}

/// A Rust symbol, readable: legacy mangling (`_ZN…E`) decoded and its hash dropped; others as
/// they are.
pub fn demangle(sym: &str) -> String {
    let Some(body) = sym.strip_prefix("_ZN").and_then(|s| s.strip_suffix('E')) else { return sym.to_string() };
    let mut parts = Vec::new();
    let mut rest = body;
    while let Some(digits) = rest.find(|c: char| !c.is_ascii_digit()).filter(|&d| d > 0) {
        let Ok(len) = rest[..digits].parse::<usize>() else { break };
        let Some(part) = rest.get(digits..digits + len) else { break };
        // A component that starts with an escape is written with a leading `_`.
        parts.push(part.strip_prefix('_').filter(|p| p.starts_with('$')).unwrap_or(part));
        rest = &rest[digits + len..];
    }
    if parts.last().is_some_and(|p| p.len() == 17 && p.starts_with('h') && p[1..].chars().all(|c| c.is_ascii_hexdigit())) {
        parts.pop();
    }
    let joined = parts.join("::");
    [("$LT$", "<"), ("$GT$", ">"), ("$u20$", " "), ("$RF$", "&"), ("$C$", ","), ("$u7b$", "{"), ("$u7d$", "}"), ("..", "::")]
        .iter()
        .fold(joined, |s, (from, to)| s.replace(from, to))
}

/// The `top` rows by instructions, per slot of `slots`, as printed lines.
pub fn table(rows: &HashMap<String, Entry>, slots: u64, top: usize) -> Vec<String> {
    let total: u64 = rows.values().map(|e| e.insn).sum();
    let mut sorted: Vec<(&String, &Entry)> = rows.iter().collect();
    sorted.sort_by(|a, b| b.1.insn.cmp(&a.1.insn).then(a.0.cmp(b.0)));
    let slots = slots.max(1) as f64;
    let mut out = vec![format!(
        "{:>12} {:>7} {:>10} {:>9}  function ({} instructions in all, {} slots)",
        "insn/slot", "share", "calls/slot", "insn/call", total, slots
    )];
    for (name, e) in sorted.into_iter().take(top) {
        let (caller, helpers) = match name.split_once(" <- ") {
            Some((c, h)) => (c, format!(" <- {h}")),
            None => (name.as_str(), String::new()),
        };
        let per_call = if e.calls > 0 { format!("{:.0}", e.insn as f64 / e.calls as f64) } else { "-".into() };
        out.push(format!(
            "{:>12.0} {:>6.2}% {:>10.1} {:>9}  {}{helpers}",
            e.insn as f64 / slots,
            100.0 * e.insn as f64 / total.max(1) as f64,
            e.calls as f64 / slots,
            per_call,
            demangle(caller)
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const LOG: &str = "\
----------------
IN: main
0x00000100:  b580       push     {r7, lr}
0x00000102:  f000 f801  bl       #0x200

Trace 0: 0x7f00 [00800408/00000100/00000110/ff020200] main
----------------
IN: _ZN4core6shield5guard17h0123456789abcdefE
0x00000200:  4770       mov      r0, r1
0x00000202:  4770       adds     r0, #1
0x00000204:  f000 f801  bl       #0x300

Trace 0: 0x7f10 [00800408/00000200/00000110/ff020200] _ZN4core6shield5guard17h0123456789abcdefE
----------------
IN: __aeabi_memcpy4
0x00000300:  4770       bx       lr

Trace 0: 0x7f20 [00800408/00000300/00000110/ff020200] __aeabi_memcpy4
Trace 0: 0x7f10 [00800408/00000200/00000110/ff020200] _ZN4core6shield5guard17h0123456789abcdefE
Trace 0: 0x7f20 [00800408/00000300/00000110/ff020200] __aeabi_memcpy4
";

    #[test]
    fn blocks_are_counted_and_helpers_charged_to_their_caller() {
        let starts: HashMap<u64, String> = [(0x100, "main".into()), (0x200, "guard".into()), (0x300, "memcpy".into())].into();
        let rows = profile(LOG.as_bytes(), &starts, None).unwrap();
        assert_eq!(rows["main"], Entry { insn: 2, calls: 1 });
        let guard = "_ZN4core6shield5guard17h0123456789abcdefE";
        assert_eq!(rows[guard], Entry { insn: 6, calls: 2 }, "two runs of a 3-instruction block");
        assert_eq!(rows[&format!("{guard} <- helpers")].insn, 2, "memcpy's block, twice, on its caller");
        let lines = table(&rows, 2, 10);
        assert_eq!(lines[1].split_whitespace().collect::<Vec<_>>(), ["3", "60.00%", "1.0", "3", "core::shield::guard"], "{lines:?}");
        assert_eq!(lines.len(), 1 + rows.len());
    }

    #[test]
    fn legacy_symbols_demangle_without_their_hash() {
        assert_eq!(demangle("_ZN11sixdma_core6shield13blend_towards17he458a13eaa5953b1E"), "sixdma_core::shield::blend_towards");
        assert_eq!(
            demangle("_ZN61_$LT$sixdma_firmware..LineOut$u20$as$u20$core..fmt..Write$GT$9write_str17he420154727709d09E"),
            "<sixdma_firmware::LineOut as core::fmt::Write>::write_str"
        );
        assert_eq!(demangle("__aeabi_memcpy4"), "__aeabi_memcpy4");
    }

    #[test]
    fn a_non_elf_is_refused() {
        assert!(functions(b"not an elf at all").is_err());
    }
}
