//! The Cortex-M4F's square root: `VSQRT.F32`, the core's second `unsafe` item.
//!
//! Why: `libm::sqrtf` has no ARM path (libm 0.2.16 uses hardware only on x86 SSE, aarch64
//! and wasm), so on `thumbv7em-none-eabihf` it is the generic bit-by-bit routine, about 40
//! instructions a call, and a slot takes about 130 roots, the QEMU image's plant included (norms,
//! distances, power rescales). The FPU computes the same correctly rounded IEEE 754 result in
//! one instruction (14 cycles). The host keeps `libm::sqrtf` (SSE `sqrtss` there, also
//! correctly rounded), so every finite or infinite input gives the host's bits; `cargo xtask
//! qemu` checks the traces line by line. A NaN result may differ in its sign bit (ARM's
//! default NaN is positive, x86's negative); no NaN reaches a trace or a command (every
//! caller tests finiteness first).
//!
//! Audit notes (the whole contract of the `unsafe` block): it reads and writes one core
//! register (the operand) and s0, which it saves and restores around the instruction
//! (`VPUSH`/`VPOP`, 4 bytes of stack), because this toolchain's `asm!` has no s-register
//! class on `thumbv7em-none-eabihf` (rust-lang/rust#159976). No memory other than that stack
//! word; APSR is untouched, FPSCR's cumulative exception bits may be set (as by any f32
//! arithmetic).

/// `√x`, correctly rounded (the same bits as `libm::sqrtf` for every non-NaN input).
/// Out of line: one copy in flash, called like `libm::sqrtf` was (inlined, the save and
/// restore of s0 at every call site cost 2 KB).
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
#[inline(never)]
#[allow(unsafe_code)]
pub fn sqrtf(x: f32) -> f32 {
    let mut bits = x.to_bits();
    // SAFETY: see the module's audit notes; s0 is restored before the block ends.
    unsafe {
        core::arch::asm!(
            "vpush {{s0}}",
            "vmov s0, {b}",
            "vsqrt.f32 s0, s0",
            "vmov {b}, s0",
            "vpop {{s0}}",
            b = inout(reg) bits,
            options(pure, nomem, preserves_flags),
        );
    }
    f32::from_bits(bits)
}

/// `√x`, correctly rounded: `libm::sqrtf` (hardware on the host).
#[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
#[inline(always)]
pub fn sqrtf(x: f32) -> f32 {
    libm::sqrtf(x)
}
