mod common;
use common::*;
use proptest::prelude::*;
use sixdma_core::geometry::{LAYOUT_2X2_M, PlacedArray, rotation_matrix};
use sixdma_core::{Pose, Vec3};

fn close(a: f32, b: f64, tol: f64) -> bool {
    (a as f64 - b).abs() <= tol
}

#[test]
fn elementary_rotations_are_counter_clockwise() {
    let q = std::f32::consts::FRAC_PI_2;
    // Rz(90°): x → y; Ry(90°): z → x; Rx(90°): y → z (active, right-handed).
    let cases = [([0.0, 0.0, q], Vec3::x(), Vec3::y()), ([0.0, q, 0.0], Vec3::z(), Vec3::x()), ([q, 0.0, 0.0], Vec3::y(), Vec3::z())];
    for (angles, from, to) in cases {
        let got = rotation_matrix(angles) * from;
        assert!((got - to).norm() < 1e-6, "{angles:?}: {got:?} != {to:?}");
    }
}

#[test]
fn default_layout_is_2x2_on_one_metre() {
    let array = PlacedArray::new(&Pose { center_m: Vec3::new(0.0, 0.0, 200.0), rotation_rad: [0.0; 3] }, &LAYOUT_2X2_M);
    assert_eq!(array.min_element_spacing_m(), 0.5);
    assert_eq!(array.normal, Vec3::z());
    for p in array.element_positions_m() {
        assert_eq!(p.z, 200.0);
        assert_eq!(p.x.abs(), 0.25);
        assert_eq!(p.y.abs(), 0.25);
    }
}

proptest! {
    #[test]
    fn rotation_matches_reference_and_is_orthonormal(tx in -3.2f32..3.2, ty in -3.2f32..3.2, tz in -3.2f32..3.2) {
        let r = rotation_matrix([tx, ty, tz]);
        let reference = matmul(&matmul(&rot_z(tz as f64), &rot_y(ty as f64)), &rot_x(tx as f64));
        for i in 0..3 { for j in 0..3 {
            prop_assert!(close(r[(i, j)], reference[i][j], 1e-5));
        }}
        let rtr = r.transpose() * r;
        for i in 0..3 { for j in 0..3 {
            let want = if i == j { 1.0 } else { 0.0 };
            prop_assert!(close(rtr[(i, j)], want, 1e-5));
        }}
        prop_assert!(close(r.determinant(), 1.0, 1e-5));
    }

    #[test]
    fn spacing_and_normal_survive_rotation(tx in -3.2f32..3.2, ty in -3.2f32..3.2, tz in -3.2f32..3.2,
                                           cx in -100f32..100.0, cy in -100f32..100.0, cz in 0f32..300.0) {
        let array = PlacedArray::new(&Pose { center_m: Vec3::new(cx, cy, cz), rotation_rad: [tx, ty, tz] }, &LAYOUT_2X2_M);
        prop_assert!((array.min_element_spacing_m() - 0.5).abs() < 1e-5);
        prop_assert!((array.normal.norm() - 1.0).abs() < 1e-5);
        // The normal is perpendicular to the surface: every element lies in the plane.
        for p in array.element_positions_m() {
            prop_assert!(array.front_margin_m(&p).abs() < 1e-4);
        }
        // Half-space: a point along the normal is in front, along its negative behind.
        let ahead = array.center_m + array.normal * 10.0;
        let behind = array.center_m - array.normal * 10.0;
        prop_assert!(array.front_margin_m(&ahead) > 9.99);
        prop_assert!(array.front_margin_m(&behind) < -9.99);
    }
}

#[test]
fn single_precision_sincos_matches_f64() {
    let mut worst = 0.0f64;
    for k in -200_000..=200_000 {
        let x = k as f32 * 1e-4 * 3.7; // −74 … 74 rad
        let (s, c) = sixdma_core::trig::sincosf(x);
        let (es, ec) = (x as f64).sin_cos();
        worst = worst.max((s as f64 - es).abs()).max((c as f64 - ec).abs());
    }
    assert!(worst < 5e-7, "worst error {worst}");
    let (s, c) = sixdma_core::trig::sincosf(f32::NAN);
    assert!(s.is_nan() && c.is_nan());
    let (s, _) = sixdma_core::trig::sincosf(1e6);
    assert!((s as f64 - 1e6f64.sin()).abs() < 1e-6);
}
