mod common;
use common::*;
use proptest::prelude::*;
use sixdma_core::channel::{self, C32, ElementPattern, RadioParams, slot_metrics};
use sixdma_core::geometry::{LAYOUT_2X2_M, PlacedArray};
use sixdma_core::{Pose, Vec3};

const LAMBDA: f32 = 0.125;

fn radio(pattern: ElementPattern) -> RadioParams {
    RadioParams { wavelength_m: LAMBDA, noise_comm_w: 1e-8, noise_sense_w: 1e-8, pattern }
}

#[test]
fn single_antenna_free_space_by_hand() {
    // One element at the centre, UAV 100 m away: |h| = λ/(4π·100) = 9.947e-5,
    // phase = −2π·100/0.125 = −1600π ≡ 0. Beam √P with P = 40 mW:
    // SNR = P|h|²/σ² = 0.04 · 9.895e-9 / 1e-8 = 0.03958.
    let pose = Pose { center_m: Vec3::new(0.0, 0.0, 200.0), rotation_rad: [0.0; 3] };
    let array = PlacedArray::new(&pose, &[[0.0, 0.0, 0.0]]);
    let h = array.channel(&radio(ElementPattern::Isotropic), &Vec3::new(0.0, 60.0, 280.0)).unwrap();
    assert!((h[0].norm_sqr().sqrt() - 9.9472e-5).abs() < 1e-8, "{}", h[0].norm_sqr().sqrt());
    assert!(h[0].im.abs() < 1e-3 * h[0].norm_sqr().sqrt());
    let w = [[C32::new(0.2, 0.0)]];
    let m = slot_metrics(&[h], &[h], &w, &radio(ElementPattern::Isotropic));
    assert!((m.sinr[0] - 0.039580).abs() < 1e-5, "{}", m.sinr[0]);
    assert!((m.rate_bps_hz[0] - 1.039_58_f32.log2()).abs() < 1e-5);
    assert!((m.tx_power_w - 0.04).abs() < 1e-8);
    assert!((m.sensing_snr[0] - 0.039580).abs() < 1e-5);
}

#[test]
fn three_gpp_pattern_values() {
    let p = ElementPattern::ThreeGpp;
    // Boresight 8 dBi, 65° off: 8 − 12 = −4 dBi, far off: floor 8 − 30 = −22 dBi (field gains).
    assert!((p.field_gain(1.0) - 10f32.powf(0.4)).abs() < 1e-5);
    assert!((p.field_gain(65f32.to_radians().cos()) - 10f32.powf(-0.2)).abs() < 1e-4);
    assert!((p.field_gain(-1.0) - 10f32.powf(-1.1)).abs() < 1e-5);
    assert_eq!(ElementPattern::Isotropic.field_gain(-1.0), 1.0);
}

#[test]
fn zero_distance_and_nan_are_errors() {
    let pose = Pose { center_m: Vec3::new(0.0, 0.0, 200.0), rotation_rad: [0.0; 3] };
    let array = PlacedArray::new(&pose, &LAYOUT_2X2_M);
    let r = radio(ElementPattern::Isotropic);
    assert_eq!(array.channel(&r, &Vec3::new(0.0, 0.0, 200.0)), Err(channel::ChannelError::ZeroDistance));
    assert_eq!(array.channel(&r, &Vec3::new(f32::NAN, 0.0, 200.0)), Err(channel::ChannelError::NonFinite));
    assert_eq!(array.channel(&r, &Vec3::new(f32::INFINITY, 0.0, 200.0)), Err(channel::ChannelError::NonFinite));
}

fn arb_point() -> impl Strategy<Value = [f32; 3]> {
    (-250f32..250.0, -250f32..250.0, 210f32..300.0).prop_map(|(x, y, z)| [x, y, z])
}
fn arb_beam() -> impl Strategy<Value = [[f32; 2]; 4]> {
    prop::array::uniform4((-0.1f32..0.1, -0.1f32..0.1).prop_map(|(a, b)| [a, b]))
}

proptest! {
    /// The core's SINR and sensing SNR agree with an independent f64 computation that uses the
    /// paper's global phase convention and the 3-matrix product.
    #[test]
    fn metrics_match_reference(rot in prop::array::uniform3(-10f32..10.0),
                               uavs in prop::array::uniform4(arb_point()),
                               targets in prop::array::uniform3(arb_point()),
                               beams in prop::array::uniform4(arb_beam())) {
        let center = [0.0f32, 0.0, 200.0];
        let pose = Pose { center_m: Vec3::from(center), rotation_rad: rot.map(|d| d.to_radians()) };
        let array = PlacedArray::new(&pose, &LAYOUT_2X2_M);
        let r = radio(ElementPattern::Isotropic);
        let h_u = array.channels(&r, &uavs.map(Vec3::from)).unwrap();
        let h_t = array.channels(&r, &targets.map(Vec3::from)).unwrap();
        let w: [[C32; 4]; 4] = beams.map(|b| b.map(|c| C32::new(c[0], c[1])));
        let m = slot_metrics(&h_u, &h_t, &w, &r);

        let elems: Vec<[f64; 3]> = LAYOUT_2X2_M.iter().map(|e| e.map(|x| x as f64)).collect();
        let c64 = center.map(|x| x as f64);
        let rot64 = rot.map(|x| x as f64);
        let wf: Vec<Vec<Cf>> = beams.iter().map(|b| b.iter().map(|c| (c[0] as f64, c[1] as f64)).collect()).collect();
        for (k, u) in uavs.iter().enumerate() {
            let h = channel_ref(c64, rot64, &elems, LAMBDA as f64, u.map(|x| x as f64));
            let powers: Vec<f64> = wf.iter().map(|w| norm_sq(amp_ref(&h, w))).collect();
            let interference: f64 = powers.iter().enumerate().filter(|(i, _)| *i != k).map(|(_, p)| p).sum();
            let sinr = powers[k] / (interference + 1e-8);
            prop_assert!((m.sinr[k] as f64 - sinr).abs() <= 2e-3 * sinr + 1e-9, "uav {k}: {} vs {sinr}", m.sinr[k]);
            // SINR never exceeds the single-user bound P·‖h‖²/σ² (Cauchy–Schwarz).
            let bound = m.tx_power_w as f64 * h.iter().map(|c| norm_sq(*c)).sum::<f64>() / 1e-8;
            prop_assert!(m.sinr[k] as f64 <= bound * (1.0 + 1e-4));
        }
        for (j, t) in targets.iter().enumerate() {
            let h = channel_ref(c64, rot64, &elems, LAMBDA as f64, t.map(|x| x as f64));
            let snr: f64 = wf.iter().map(|w| norm_sq(amp_ref(&h, w))).sum::<f64>() / 1e-8;
            prop_assert!((m.sensing_snr[j] as f64 - snr).abs() <= 2e-3 * snr + 1e-9);
        }
        let mean = m.sensing_snr.iter().sum::<f32>() / 3.0;
        prop_assert!((m.sensing_snr_mean - mean).abs() <= 1e-6 * mean.max(1.0));
        prop_assert!((m.sum_rate_bps_hz - m.rate_bps_hz.iter().sum::<f32>()).abs() < 1e-6);
    }
}

/// Low-SINR rates against an f64 reference: `log2f(1 + x)` rounded `1 + x` to f32 first and
/// was off by up to ~0.4 % at a rate of 2e-5 bit/s/Hz (x ≈ 1.39e-5) and by ~100 % below 1e-7;
/// `log1pf(x)·log2(e)` stays within a few f32 ulps everywhere.
#[test]
fn rate_keeps_relative_precision_at_low_sinr() {
    let reference = |x: f32| (x as f64).ln_1p() / core::f64::consts::LN_2;
    let rel = |x: f32| ((channel::rate_bps_hz(x) as f64 - reference(x)) / reference(x)).abs();
    // The issue's example: the SINR whose rate is 2.0e-5 bit/s/Hz.
    let x_issue = (2.0e-5f64 * core::f64::consts::LN_2).exp_m1() as f32;
    assert!(rel(x_issue) < 1e-6, "rate at SINR {x_issue:e}: relative error {:e}", rel(x_issue));
    let old = ((libm::log2f(1.0 + x_issue) as f64 - reference(x_issue)) / reference(x_issue)).abs();
    assert!(old > 1e-3, "the old formula's error at this SINR ({old:e}) is what the test guards against");
    let mut x = 1e-12f32;
    while x < 1e6 {
        assert!(rel(x) < 1e-6, "rate at SINR {x:e}: relative error {:e}", rel(x));
        x *= 1.37;
    }
    assert_eq!(channel::rate_bps_hz(0.0), 0.0);
    assert!(channel::rate_bps_hz(f32::NAN).is_nan());
}
