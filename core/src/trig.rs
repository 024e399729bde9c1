//! Single-precision sine, cosine and tanh for the controller's hot paths.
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

/// tanh of the actors' output layer, in f32: `x·P(x²)/Q(x²)` with `P`, `Q` of degree 4 and
/// `P(0) = Q(0) = 1` (a relative-error minimax fit on [0, 9], computed for this crate), ±1
/// from |x| ≥ 9 on (where tanh rounds to ±1 in f32), clamped to [−1, 1]. Error against the
/// exact tanh < 3.6e-7 absolute (6 ulp near 1), a few ulp relative near 0; odd; NaN in, NaN
/// out, ±inf → ±1. About 20 instructions on the M4 against ~90 for `libm::tanhf` (whose
/// `expm1f` is the cost). Pure f32 without fused operations: the same bits on every target.
pub fn tanhf(x: f32) -> f32 {
    const P: [f32; 4] = [0.133_839_67, 0.003_498_979_4, 2.066_099_1e-5, 1.341_945_6e-8];
    const Q: [f32; 4] = [0.467_172_9, 0.025_890_142, 3.291_011e-4, 7.804_577e-7];
    const LIMIT: f32 = 9.0;
    if !(x.abs() < LIMIT) {
        return if x.is_nan() {
            x
        } else if x > 0.0 {
            1.0
        } else {
            -1.0
        };
    }
    let t = x * x;
    let p = 1.0 + t * (P[0] + t * (P[1] + t * (P[2] + t * P[3])));
    let q = 1.0 + t * (Q[0] + t * (Q[1] + t * (Q[2] + t * Q[3])));
    (x * p / q).clamp(-1.0, 1.0)
}

#[cfg(test)]
mod tests {
    /// [`super::tanhf`] against f64 tanh on a dense grid and the special values.
    #[test]
    fn tanhf_is_within_its_documented_error() {
        let mut worst = 0.0f64;
        for i in 0..=400_000 {
            let x = -10.0 + i as f32 * 5e-5;
            let y = super::tanhf(x);
            assert!((-1.0..=1.0).contains(&y));
            assert_eq!(y.to_bits(), (-super::tanhf(-x)).to_bits(), "odd at {x}");
            worst = worst.max((y as f64 - (x as f64).tanh()).abs());
        }
        assert!(worst < 3.6e-7, "worst {worst:e}");
        for x in [1e-30f32, 1e-8, 1e-4, 0.01] {
            let rel = (super::tanhf(x) as f64 - (x as f64).tanh()).abs() / (x as f64).tanh();
            assert!(rel < 4.0 * f32::EPSILON as f64, "x {x} rel {rel:e}");
        }
        assert_eq!(super::tanhf(0.0).to_bits(), 0.0f32.to_bits());
        assert_eq!(super::tanhf(-0.0).to_bits(), (-0.0f32).to_bits());
        assert_eq!(super::tanhf(f32::INFINITY), 1.0);
        assert_eq!(super::tanhf(f32::NEG_INFINITY), -1.0);
        assert!(super::tanhf(f32::NAN).is_nan());
    }
}
