//! Float helpers the other modules share: `min`/`max` with libm's results and no library
//! call on the Cortex-M4. The bottom of the module graph: it imports nothing of the crate.

/// `a.max(b)` without the `fmaxf` call a Cortex-M4 makes for `f32::max` (no VMAXNM before
/// Armv8): the result of libm's `fmaxf` (a NaN operand ignored; of two equal operands, ±0
/// included, `a`) on every target.
#[inline(always)]
pub(crate) fn max_f32(a: f32, b: f32) -> f32 {
    if a.is_nan() || a < b { b } else { a }
}

/// `a.min(b)` without the `fminf` call (see [`max_f32`]): libm's `fminf` result.
#[inline(always)]
pub(crate) fn min_f32(a: f32, b: f32) -> f32 {
    if b.is_nan() || a < b { a } else { b }
}
