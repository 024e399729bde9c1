//! Single-precision sine and cosine for the controller's hot paths.
//!
//! `libm::sincosf` (a port of musl) evaluates its kernels in double precision, which a
//! Cortex-M4F emulates in software: ~2,900 instructions a call under QEMU. This one stays in
//! f32: Cody–Waite reduction by π/2 with a three-part constant, then Taylor polynomials on
//! [−π/4, π/4] (truncation error < 2e-9 there, so the result is within a few f32 ulps).
//! Pure f32 arithmetic without fused operations, so host and device compute the same bits.

/// π/2 = PIO2_1 + PIO2_2 + PIO2_3 with few significant bits in the first two, so `k·PIO2_1`
/// and `k·PIO2_2` are exact for |k| < 2^13 (Cephes' split of π/4, doubled).
const PIO2_1: f32 = 1.570_312_5;
const PIO2_2: f32 = 4.837_513e-4;
const PIO2_3: f32 = 7.549_79e-8;
/// Beyond this the three-part reduction loses accuracy: hand over to libm.
const REDUCTION_LIMIT: f32 = 8192.0;

/// `(sin x, cos x)`.
pub fn sincosf(x: f32) -> (f32, f32) {
    if !(x.abs() <= REDUCTION_LIMIT) {
        // Large or non-finite: libm's exact reduction (NaN in, NaN out).
        return libm::sincosf(x);
    }
    let k = libm::rintf(x * core::f32::consts::FRAC_2_PI);
    let r = ((x - k * PIO2_1) - k * PIO2_2) - k * PIO2_3;
    let r2 = r * r;
    let s = r * (1.0 - r2 / 6.0 * (1.0 - r2 / 20.0 * (1.0 - r2 / 42.0 * (1.0 - r2 / 72.0))));
    let c = 1.0 - r2 / 2.0 * (1.0 - r2 / 12.0 * (1.0 - r2 / 30.0 * (1.0 - r2 / 56.0 * (1.0 - r2 / 90.0))));
    match (k as i32) & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}
