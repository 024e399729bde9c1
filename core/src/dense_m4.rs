//! The dense kernels of the Cortex-M4F, f32 ([`block_dots`]) and Q16.16 ([`row_sums_q16`]):
//! one of the core's two `unsafe` modules (the other is `fpu`, one instruction).
//!
//! Why assembly: the compiler loads each weight with its own `VLDR` (about 2.4 instructions
//! per multiply-accumulate), and safe Rust cannot ask for the multi-register `VLDM`. This
//! kernel loads 8 weights or 8 inputs per instruction: 39 instructions per 32 MACs.
//!
//! What it computes: for every whole block of 4 rows, each row's dot product over the
//! layer's whole chunks of [`LANES`](super::mlp) inputs in [`super::mlp`]'s summation order:
//! 4 partial sums from +0, partial sum `j` adding `w[c]·x[c]` for `c ≡ j (mod 4)` in
//! increasing `c` with `VMLA.F32` (the product rounded, then the sum: not fused), then
//! `(s0 + s1) + (s2 + s3)`. The caller adds the `NI mod 4` tail, the bias and the activation
//! in safe Rust, so a row has the host's bits; `cargo xtask qemu` checks that trace line by
//! trace line.
//!
//! Audit notes (the whole contract of the `unsafe` block):
//! - reads: the first `4·blocks` rows, only their first `4·(NI / 4)` words, and as many
//!   words of the input; writes: the first `4·blocks` entries of `out`. `blocks` comes from
//!   the slice lengths below.
//! - alignment: `VLDM`/`VSTM` need 4-byte-aligned addresses; every pointer here comes from a
//!   `u32` or `f32` slice, so it is.
//! - registers: the asm uses s0–s31 without declaring them (this toolchain's `asm!` has no
//!   s-register class on `thumbv7em-none-eabihf`, rust-lang/rust#159976), so it saves all 32
//!   on entry and restores them on exit (`VPUSH`/`VPOP`, 128 bytes of stack). Core registers
//!   are declared operands.
//! - flags: `SUBS` changes APSR (no `preserves_flags`); FPSCR's cumulative exception bits
//!   may be set, as by any f32 arithmetic.
#![allow(unsafe_code)]

use core::arch::asm;

/// Rows per block: 4 rows × 4 partial sums fill s0–s15.
pub(crate) const BLOCK_ROWS: usize = 4;
/// Inputs per partial-sum chunk (the summation order's `LANES`).
const CHUNK_INPUTS: usize = 4;
/// Inputs per kernel step: two chunks (s16–s23); a row's 8 weights go to s24–s31.
const STEP_INPUTS: usize = 2 * CHUNK_INPUTS;

/// Zeros the accumulators are loaded from (one `VLDM`; `VMOV` cannot encode +0.0).
static ZEROS: [f32; 16] = [0.0; 16];

/// Dot products of the first `min(rows.len(), out.len()) / 4 · 4` rows of a layer over its
/// first `NI / 4 · 4` inputs, in [`super::mlp`]'s order (module doc). Does nothing when
/// `NI < 4`.
#[inline(never)]
pub(crate) fn block_dots<const NI: usize>(rows: &[[u32; NI]], x: &[f32; NI], out: &mut [f32]) {
    let blocks = rows.len().min(out.len()) / BLOCK_ROWS;
    if NI < 4 || blocks == 0 {
        return;
    }
    let base = rows.as_ptr() as *const u32;
    // SAFETY: the four row cursors start at rows 4b..4b+3 of block b < blocks ≤ rows.len()/4
    // and read the first 4·(NI/4) ≤ NI words of each; after a block each moves on by
    // 4·NI − 4·(NI/4) words to the same row of the next block, so every read is inside `rows`.
    // The input cursor reads 4·(NI/4) ≤ NI words of `x` and is rewound per block. `out` gets
    // `blocks` stores of 4 words, 4·blocks ≤ out.len(). s0–s31 are saved and restored.
    unsafe {
        asm!(
            "vpush {{s0-s31}}",
            "1:",
            "vldmia {zeros}, {{s0-s15}}",
            // Whole steps of 8 inputs: x in s16–s23, a row's 8 weights in s24–s31.
            ".if {steps}",
            "mov {n}, #{steps}",
            "2:",
            "vldmia {x}!, {{s16-s23}}",
            "vldmia {w0}!, {{s24-s31}}",
            "vmla.f32 s0, s24, s16",
            "vmla.f32 s1, s25, s17",
            "vmla.f32 s2, s26, s18",
            "vmla.f32 s3, s27, s19",
            "vmla.f32 s0, s28, s20",
            "vmla.f32 s1, s29, s21",
            "vmla.f32 s2, s30, s22",
            "vmla.f32 s3, s31, s23",
            "vldmia {w1}!, {{s24-s31}}",
            "vmla.f32 s4, s24, s16",
            "vmla.f32 s5, s25, s17",
            "vmla.f32 s6, s26, s18",
            "vmla.f32 s7, s27, s19",
            "vmla.f32 s4, s28, s20",
            "vmla.f32 s5, s29, s21",
            "vmla.f32 s6, s30, s22",
            "vmla.f32 s7, s31, s23",
            "vldmia {w2}!, {{s24-s31}}",
            "vmla.f32 s8, s24, s16",
            "vmla.f32 s9, s25, s17",
            "vmla.f32 s10, s26, s18",
            "vmla.f32 s11, s27, s19",
            "vmla.f32 s8, s28, s20",
            "vmla.f32 s9, s29, s21",
            "vmla.f32 s10, s30, s22",
            "vmla.f32 s11, s31, s23",
            "vldmia {w3}!, {{s24-s31}}",
            "vmla.f32 s12, s24, s16",
            "vmla.f32 s13, s25, s17",
            "vmla.f32 s14, s26, s18",
            "vmla.f32 s15, s27, s19",
            "vmla.f32 s12, s28, s20",
            "vmla.f32 s13, s29, s21",
            "vmla.f32 s14, s30, s22",
            "vmla.f32 s15, s31, s23",
            "subs {n}, {n}, #1",
            "bne 2b",
            ".endif",
            // An odd chunk of 4 inputs left after the steps.
            ".if {odd}",
            "vldmia {x}!, {{s16-s19}}",
            "vldmia {w0}!, {{s24-s27}}",
            "vmla.f32 s0, s24, s16",
            "vmla.f32 s1, s25, s17",
            "vmla.f32 s2, s26, s18",
            "vmla.f32 s3, s27, s19",
            "vldmia {w1}!, {{s24-s27}}",
            "vmla.f32 s4, s24, s16",
            "vmla.f32 s5, s25, s17",
            "vmla.f32 s6, s26, s18",
            "vmla.f32 s7, s27, s19",
            "vldmia {w2}!, {{s24-s27}}",
            "vmla.f32 s8, s24, s16",
            "vmla.f32 s9, s25, s17",
            "vmla.f32 s10, s26, s18",
            "vmla.f32 s11, s27, s19",
            "vldmia {w3}!, {{s24-s27}}",
            "vmla.f32 s12, s24, s16",
            "vmla.f32 s13, s25, s17",
            "vmla.f32 s14, s26, s18",
            "vmla.f32 s15, s27, s19",
            ".endif",
            // (s0 + s1) + (s2 + s3) per row, into s16–s19.
            "vadd.f32 s0, s0, s1",
            "vadd.f32 s2, s2, s3",
            "vadd.f32 s16, s0, s2",
            "vadd.f32 s4, s4, s5",
            "vadd.f32 s6, s6, s7",
            "vadd.f32 s17, s4, s6",
            "vadd.f32 s8, s8, s9",
            "vadd.f32 s10, s10, s11",
            "vadd.f32 s18, s8, s10",
            "vadd.f32 s12, s12, s13",
            "vadd.f32 s14, s14, s15",
            "vadd.f32 s19, s12, s14",
            "vstmia {out}!, {{s16-s19}}",
            "sub {x}, {x}, #{chunk_bytes}",
            "add {w0}, {w0}, #{skip_bytes}",
            "add {w1}, {w1}, #{skip_bytes}",
            "add {w2}, {w2}, #{skip_bytes}",
            "add {w3}, {w3}, #{skip_bytes}",
            "subs {blocks}, {blocks}, #1",
            "bne 1b",
            "vpop {{s0-s31}}",
            zeros = in(reg) ZEROS.as_ptr(),
            n = out(reg) _,
            x = inout(reg) x.as_ptr() => _,
            w0 = inout(reg) base => _,
            w1 = inout(reg) base.wrapping_add(NI) => _,
            w2 = inout(reg) base.wrapping_add(2 * NI) => _,
            w3 = inout(reg) base.wrapping_add(3 * NI) => _,
            out = inout(reg) out.as_mut_ptr() => _,
            blocks = inout(reg) blocks => _,
            steps = const NI / STEP_INPUTS,
            odd = const (NI / CHUNK_INPUTS) % 2,
            chunk_bytes = const 4 * CHUNK_INPUTS * (NI / CHUNK_INPUTS),
            skip_bytes = const 4 * (BLOCK_ROWS * NI - CHUNK_INPUTS * (NI / CHUNK_INPUTS)),
        );
    }
}

/// Q16.16 inputs per kernel step of [`row_sums_q16`]: one `LDM` of 4 words each for the
/// inputs and the row.
const Q16_STEP_INPUTS: usize = 4;

/// Exact Q32.32 dot products of the first `min(rows.len(), out.len())` rows with `x`, each
/// `Σ_c (w_c as i64)·(x_c as i64)` accumulated by `SMLAL` (wrapping i64, so equal to any other
/// order of the same sum; the caller adds the bias and rounds, as off the M4). 6 instructions
/// per 4 MACs (`LDM` of 4 inputs, `LDM` of 4 weights, 4 `SMLAL`), the input cursor rewound per
/// row, the `NI mod 4` tail one `LDR` pair and `SMLAL` each.
///
/// Audit notes (the whole contract of the `unsafe` block):
/// - reads: the first `n` rows, each in full (`NI` words), and `NI` words of `x` per row;
///   writes: `out[..n]`. `n` comes from the slice lengths below.
/// - `x`: `I16F16` is `#[repr(transparent)]` over `i32` (the `fixed` crate's documented layout),
///   so its array is read as words.
/// - registers: explicit (an `LDM` list must be in ascending order, and it pairs input `c`
///   with weight `c` by register number): inputs r0–r3, weights r4, r5, r8, r9, the sum
///   r10:r11, cursors r12 (inputs) and lr (weights); r0 and r1 carry the output cursor and the
///   row count in, and they live in 8 bytes of stack while the row runs.
/// - flags: `SUBS` changes APSR (no `preserves_flags`).
#[inline(never)]
pub(crate) fn row_sums_q16<const NI: usize>(rows: &[[u32; NI]], x: &[fixed::types::I16F16; NI], out: &mut [i64]) {
    let n = rows.len().min(out.len());
    if n == 0 {
        return;
    }
    // SAFETY: the weight cursor starts at row 0 and reads NI words per row for n ≤ rows.len()
    // rows, contiguous in `rows`. The input cursor reads the NI words of `x` per row and is
    // rewound by NI words after each. The output cursor stores n i64 (8-byte aligned, from an
    // `i64` slice) into out[..n], n ≤ out.len(). The stack is restored before the block ends.
    unsafe {
        asm!(
            "sub sp, sp, #8",
            "str r0, [sp]",
            "str r1, [sp, #4]",
            "1:",
            "movs r10, #0",
            "movs r11, #0",
            ".rept {steps}",
            "ldm r12!, {{r0-r3}}",
            "ldm lr!, {{r4, r5, r8, r9}}",
            "smlal r10, r11, r4, r0",
            "smlal r10, r11, r5, r1",
            "smlal r10, r11, r8, r2",
            "smlal r10, r11, r9, r3",
            ".endr",
            ".rept {tail}",
            "ldr r0, [r12], #4",
            "ldr r4, [lr], #4",
            "smlal r10, r11, r4, r0",
            ".endr",
            "ldr r0, [sp]",
            "strd r10, r11, [r0], #8",
            "str r0, [sp]",
            "sub r12, r12, #{row_bytes}",
            "ldr r1, [sp, #4]",
            "subs r1, r1, #1",
            "str r1, [sp, #4]",
            "bne 1b",
            "add sp, sp, #8",
            inout("r0") out.as_mut_ptr() => _,
            inout("r1") n => _,
            out("r2") _,
            out("r3") _,
            out("r4") _,
            out("r5") _,
            out("r8") _,
            out("r9") _,
            out("r10") _,
            out("r11") _,
            inout("r12") x.as_ptr() as *const i32 => _,
            inout("lr") rows.as_ptr() as *const u32 => _,
            steps = const NI / Q16_STEP_INPUTS,
            tail = const NI % Q16_STEP_INPUTS,
            row_bytes = const 4 * NI,
        );
    }
}
