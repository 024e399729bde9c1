//! The shield's output satisfies every hard constraint, whatever it is given.
mod common;
use common::*;
use proptest::prelude::*;
use sixdma_core::constraints::*;
use sixdma_core::geometry::{LAYOUT_2X2_M, PlacedArray};
use sixdma_core::shield::{
    FrontPlane, STEP_BISECTIONS, ShieldReport, mrt_beams, shield_beams, shield_pose, shield_uav_velocities, shield_uav_velocities_planes,
};
use sixdma_core::{C32, Pose, Vec3};

const M: usize = 4;

fn rest_pose() -> Pose {
    Pose { center_m: Vec3::new(0.0, 0.0, 200.0), rotation_rad: [0.0; 3] }
}

/// Floats including the nasty ones.
fn wild() -> impl Strategy<Value = f32> {
    prop_oneof![
        6 => -50f32..50.0,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
        1 => prop_oneof![Just(1e30f32), Just(-1e30f32), Just(f32::MAX), Just(f32::MIN_POSITIVE)],
    ]
}
fn wild3() -> impl Strategy<Value = Vec3> {
    (wild(), wild(), wild()).prop_map(|(a, b, c)| Vec3::new(a, b, c))
}

/// Four admissible UAV positions, some close to each other, to walls and to the plane.
fn admissible_positions() -> impl Strategy<Value = [Vec3; M]> {
    prop::array::uniform4((-250f32..250.0, -250f32..250.0, 200.5f32..300.0))
        .prop_map(|ps| ps.map(|p| Vec3::new(p.0, p.1, p.2)))
        .prop_filter("admissible start", |ps| check_uav_spacing(ps, 3.0).is_none())
}

fn assert_uav_command_admissible(limits: &Limits, array: &PlacedArray<4>, pos: &[Vec3; M], v: &[Vec3; M]) -> Result<(), TestCaseError> {
    let next = pos.map(|_| Vec3::zeros());
    let mut next = next;
    for m in 0..M {
        next[m] = advance_m(&pos[m], &v[m], limits.slot_s);
    }
    prop_assert_eq!(check_uav_speed(v, limits.uav_speed_mps_max), None);
    prop_assert_eq!(check_flight_area(&next, &limits.flight_area), None);
    prop_assert_eq!(check_uav_spacing(&next, limits.uav_spacing_m_min), None);
    prop_assert_eq!(check_half_space(&array.center_m, &array.normal, &next), None);
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn uav_shield_output_is_admissible(pos in admissible_positions(), proposed in prop::array::uniform4(wild3())) {
        let limits = limits();
        let array = PlacedArray::new(&rest_pose(), &LAYOUT_2X2_M);
        let (v, _report) = shield_uav_velocities(&limits, &array, &pos, &proposed);
        assert_uav_command_admissible(&limits, &array, &pos, &v)?;
    }

    /// Two planes (the surface as the encoder reads it and as last commanded, tilted apart):
    /// from a state in front of both, the command keeps every UAV in front of both.
    #[test]
    fn uav_shield_keeps_every_plane(pos in admissible_positions(), proposed in prop::array::uniform4(wild3()),
                                    tilt in prop::array::uniform3(-0.5f32..0.5)) {
        let limits = limits();
        let read = PlacedArray::new(&rest_pose(), &LAYOUT_2X2_M);
        let commanded = Pose { rotation_rad: tilt, ..rest_pose() };
        let planes = [FrontPlane::of(&read), FrontPlane::of_pose(&commanded)];
        let (v, report) = shield_uav_velocities_planes(&limits, &planes, &pos, &proposed);
        let other = PlacedArray::new(&commanded, &LAYOUT_2X2_M);
        prop_assert_eq!(FrontPlane::of(&other), planes[1]);
        if check_half_space(&other.center_m, &other.normal, &pos).is_none() {
            assert_uav_command_admissible(&limits, &read, &pos, &v)?;
            assert_uav_command_admissible(&limits, &other, &pos, &v)?;
        } else {
            // Behind the second plane already: every UAV hovers (the fallback).
            prop_assert!(report.has(ShieldReport::STATE_INADMISSIBLE));
            prop_assert!(v.iter().all(|v| *v == Vec3::zeros()));
        }
        // One plane gives exactly the single-surface shield.
        prop_assert_eq!(shield_uav_velocities_planes(&limits, &planes[..1], &pos, &proposed), shield_uav_velocities(&limits, &read, &pos, &proposed));
    }

    /// UAVs packed together and flying at each other: spacing is kept by shortening moves.
    #[test]
    fn uav_shield_keeps_spacing_in_a_crowd(dx in prop::array::uniform4(-8f32..8.0), dy in prop::array::uniform4(-8f32..8.0)) {
        let limits = limits();
        let array = PlacedArray::new(&rest_pose(), &LAYOUT_2X2_M);
        let pos = [Vec3::new(0.0, 0.0, 250.0), Vec3::new(3.1, 0.0, 250.0), Vec3::new(0.0, 3.1, 250.0), Vec3::new(3.1, 3.1, 250.0)];
        let proposed = [0, 1, 2, 3].map(|i| Vec3::new(dx[i], dy[i], 0.0));
        let (v, _) = shield_uav_velocities(&limits, &array, &pos, &proposed);
        assert_uav_command_admissible(&limits, &array, &pos, &v)?;
    }

    #[test]
    fn pose_shield_output_is_admissible(center in wild3(), rot in prop::array::uniform3(wild()),
                                        pos in admissible_positions()) {
        let limits = limits();
        let current = rest_pose();
        let targets = [Vec3::new(10.0, 15.0, 215.0), Vec3::new(-15.0, 10.0, 220.0), Vec3::new(5.0, -20.0, 210.0)];
        let mut points = [Vec3::zeros(); 7];
        points[..4].copy_from_slice(&pos);
        points[4..].copy_from_slice(&targets);
        let proposed = Pose { center_m: current.center_m + center * 0.05, rotation_rad: rot.map(|r| r * 0.02) };
        let (pose, _) = shield_pose(&limits, &current, &proposed, &LAYOUT_2X2_M, &points);
        let placed = PlacedArray::new(&pose, &LAYOUT_2X2_M);
        prop_assert_eq!(check_pose(&current, &pose, &placed.normal, &points, &limits), None);
        prop_assert_eq!(check_element_spacing(&placed.element_positions_m(), limits.element_spacing_m_min), None);
    }

    /// The step bisection's halvings are few (budget), but the step it keeps is within
    /// 2^-STEP_BISECTIONS of the move of the longest: a long move towards any reachable centre
    /// loses under a millimetre of the 0.5 m step.
    #[test]
    fn step_bisection_keeps_nearly_the_whole_step(azimuth_rad in -3.2f32..3.2, tilt_deg in 10f32..30.0) {
        let limits = limits();
        let current = rest_pose();
        let reach = &limits.reach;
        let tilt_rad = tilt_deg.to_radians();
        let (s, c) = tilt_rad.sin_cos();
        let goal = reach.pivot_m + Vec3::new(s * azimuth_rad.cos(), s * azimuth_rad.sin(), c) * reach.length_m_max;
        let move_m = (goal - current.center_m).norm();
        prop_assume!(move_m > reach.step_m_max + 0.05);
        // Points far from the surface: only the step limits this move.
        let points = [Vec3::new(0.0, 0.0, 260.0)];
        let proposed = Pose { center_m: goal, rotation_rad: current.rotation_rad };
        let (pose, report) = shield_pose(&limits, &current, &proposed, &LAYOUT_2X2_M, &points);
        prop_assert!(report.has(ShieldReport::STEP_LIMITED) && !report.has(ShieldReport::FALLBACK), "{report:?}");
        let step_m = (pose.center_m - current.center_m).norm();
        let lost_m_max = 1.1 * move_m / (1u32 << STEP_BISECTIONS) as f32 + 1e-5;
        prop_assert!(step_m <= reach.step_m_max + 1e-6, "{step_m}");
        prop_assert!(step_m >= reach.step_m_max - lost_m_max, "{step_m} lost more than {lost_m_max}");
        prop_assert!(lost_m_max < 1e-3);
    }

    #[test]
    fn beam_shield_output_is_within_power(beams in prop::collection::vec(wild(), 32), h in prop::collection::vec(wild(), 32)) {
        let limits = limits();
        let to_matrix = |v: &[f32], scale: f32| -> [[C32; 4]; 4] {
            core::array::from_fn(|m| core::array::from_fn(|n| C32::new(v[8 * m + 2 * n] * scale, v[8 * m + 2 * n + 1] * scale)))
        };
        let beams = to_matrix(&beams, 1.0);
        let h = to_matrix(&h, 1e-4);
        let (w, _) = shield_beams(&limits, &beams, &h);
        prop_assert_eq!(check_tx_power(w.as_flattened(), limits.tx_power_w_max), None);
    }
}

#[test]
fn non_finite_proposals_get_the_documented_safe_actions() {
    let limits = limits();
    let array = PlacedArray::new(&rest_pose(), &LAYOUT_2X2_M);
    let pos = [Vec3::new(50.0, 0.0, 250.0), Vec3::new(-50.0, 0.0, 250.0), Vec3::new(0.0, 50.0, 250.0), Vec3::new(0.0, -50.0, 250.0)];
    let nan = Vec3::new(f32::NAN, 0.0, 0.0);
    let (v, report) = shield_uav_velocities(&limits, &array, &pos, &[nan, Vec3::new(1.0, 0.0, 0.0), nan, nan]);
    assert!(report.has(ShieldReport::NON_FINITE_INPUT));
    assert_eq!(v[0], Vec3::zeros(), "NaN → hover");
    assert_eq!(v[1], Vec3::new(1.0, 0.0, 0.0), "a valid command passes unchanged");

    let current = rest_pose();
    let bad = Pose { center_m: Vec3::new(f32::NAN, 0.0, 200.0), rotation_rad: [0.0; 3] };
    let (pose, report) = shield_pose(&limits, &current, &bad, &LAYOUT_2X2_M, &pos);
    assert_eq!(pose, current, "NaN → keep pose");
    assert!(report.has(ShieldReport::FALLBACK));

    let h = array
        .channels(
            &sixdma_core::RadioParams { wavelength_m: 0.125, noise_comm_w: 1e-8, noise_sense_w: 1e-8, pattern: Default::default() },
            &pos,
        )
        .unwrap();
    let nan_beams = [[C32::new(f32::NAN, 0.0); 4]; 4];
    let (w, report) = shield_beams(&limits, &nan_beams, &h);
    assert!(report.has(ShieldReport::FALLBACK));
    assert_eq!(w, mrt_beams(&h, limits.tx_power_w_max), "NaN → MRT fallback");
    let p = sixdma_core::channel::tx_power_w(w.as_flattened());
    assert!(p <= 0.04 && p > 0.0399, "MRT uses the full budget: {p}");
}

#[test]
fn shield_clamps_speed_area_rotation_and_reach() {
    let limits = limits();
    let array = PlacedArray::new(&rest_pose(), &LAYOUT_2X2_M);
    let pos = [Vec3::new(245.0, 0.0, 250.0), Vec3::new(-50.0, 0.0, 250.0), Vec3::new(0.0, 50.0, 250.0), Vec3::new(0.0, -50.0, 250.0)];
    let proposed = [Vec3::new(8.0, 0.0, 0.0), Vec3::new(0.0, 100.0, 0.0), Vec3::zeros(), Vec3::new(0.0, 0.0, -20.0)];
    let (v, report) = shield_uav_velocities(&limits, &array, &pos, &proposed);
    assert!(report.has(ShieldReport::SPEED_CLAMPED) && report.has(ShieldReport::AREA_CLAMPED));
    assert!((advance_m(&pos[0], &v[0], 5.0).x - 250.0).abs() < 1e-3, "slides to the wall");
    assert!((v[1].norm() - 8.0).abs() < 1e-3, "speed clamped to v_max, direction kept");
    assert!(v[1].x.abs() < 1e-6);

    let current = rest_pose();
    let proposed = Pose { center_m: Vec3::new(0.0, 5.0, 200.0), rotation_rad: [0.5, 0.0, 0.0] };
    let (pose, report) = shield_pose(&limits, &current, &proposed, &LAYOUT_2X2_M, &pos);
    assert!(report.has(ShieldReport::ROTATION_CLAMPED) && report.has(ShieldReport::REACH_CLAMPED));
    assert!((pose.rotation_rad[0] - 10f32.to_radians()).abs() < 1e-6);
    assert!(check_reach(&current.center_m, &pose.center_m, &limits.reach).is_none());
    let step_m = (pose.center_m - current.center_m).norm();
    assert!(step_m > 0.45 && step_m <= 0.5, "moves most of the allowed step towards +y: {step_m}");
    assert!(pose.center_m.y > 0.4);
}

#[test]
fn checks_report_kind_and_excess() {
    let v = check_uav_speed(&[Vec3::new(10.0, 0.0, 0.0)], 8.0).unwrap();
    assert_eq!((v.kind, v.excess), (ConstraintKind::UavSpeed, 2.0));
    let v = check_uav_spacing(&[Vec3::zeros(), Vec3::new(1.0, 0.0, 0.0), Vec3::new(10.0, 0.0, 0.0)], 3.0).unwrap();
    assert_eq!((v.kind, v.index, v.other, v.excess), (ConstraintKind::UavSpacing, 0, 1, 2.0));
    let v = check_half_space(&Vec3::zeros(), &Vec3::z(), &[Vec3::new(0.0, 0.0, 1.0), Vec3::new(0.0, 0.0, -4.0)]).unwrap();
    assert_eq!((v.kind, v.index, v.excess), (ConstraintKind::HalfSpace, 1, 4.0));
    let lim = limits();
    let v = check_rotation(&[0.0; 3], &[0.0, 0.5, 0.0], &lim.rotation).unwrap();
    assert_eq!((v.kind, v.index), (ConstraintKind::Rotation, 1));
    assert!((v.excess - (0.5 - 10f32.to_radians())).abs() < 1e-6);
    let v = check_tx_power(&[C32::new(0.3, 0.0)], 0.04).unwrap();
    assert_eq!(v.kind, ConstraintKind::TxPower);
    assert!((v.excess - 0.05).abs() < 1e-6);
    assert_eq!(check_sensing_snr(0.5, 1.0).unwrap().kind, ConstraintKind::SensingSnr);
    assert_eq!(check_element_spacing(&[Vec3::zeros(), Vec3::new(0.05, 0.0, 0.0)], 0.0625).unwrap().kind, ConstraintKind::ElementSpacing);
    assert_eq!(check_flight_area(&[Vec3::new(260.0, 0.0, 200.0)], &lim.flight_area).unwrap().excess, 10.0);
    assert_eq!(check_reach(&Vec3::new(0.0, 0.0, 200.0), &Vec3::new(0.0, 0.0, 201.0), &lim.reach).unwrap().kind, ConstraintKind::Reach);
    assert_eq!(check_uav_speed(&[Vec3::new(f32::NAN, 0.0, 0.0)], 8.0).unwrap().kind, ConstraintKind::NonFinite);
    // Valid inputs pass.
    assert_eq!(check_uav_speed(&[Vec3::new(8.0, 0.0, 0.0)], 8.0), None);
    assert_eq!(check_half_space(&Vec3::zeros(), &Vec3::z(), &[Vec3::new(5.0, 0.0, 0.0)]), None);
}

/// Mean sensing SNR as `slot_metrics` computes it.
fn mean_snr(beams: &[[C32; 4]; M], h_target: &[[C32; 4]; 3], noise_w: f32) -> f32 {
    let mut snr = [0.0f32; 3];
    sixdma_core::channel::sensing_snr_into(h_target.as_flattened(), beams.as_flattened(), 4, noise_w, &mut snr).unwrap();
    snr.iter().sum::<f32>() / 3.0
}

proptest! {
    /// The sensing guard meets Γ_min whenever full sensing can, never raises the power, passes
    /// beams that already meet it bit for bit, and leaves non-finite beams to the hard shield.
    #[test]
    fn sensing_guard_meets_gamma_min_at_the_same_power(
        h in prop::array::uniform12((-1f32..1.0, -1f32..1.0)),
        w in prop::array::uniform16((-1f32..1.0, -1f32..1.0)),
        gamma in 0.1f32..40.0,
        nan_at in prop::option::of(0usize..16),
    ) {
        use sixdma_core::shield::guard_sensing;
        let mut h_target = [[C32::new(0.0, 0.0); 4]; 3];
        for (c, (re, im)) in h_target.as_flattened_mut().iter_mut().zip(h.iter()) {
            *c = C32::new(*re, *im);
        }
        let mut beams = [[C32::new(0.0, 0.0); 4]; M];
        for (c, (re, im)) in beams.as_flattened_mut().iter_mut().zip(w.iter()) {
            *c = C32::new(*re, *im) * 0.05;
        }
        if let Some(i) = nan_at {
            beams.as_flattened_mut()[i] = C32::new(f32::NAN, 0.0);
            let (out, changed) = guard_sensing(&beams, &h_target, 1e-3, gamma);
            prop_assert!(!changed);
            prop_assert!(out.as_flattened()[i].re.is_nan());
            return Ok(());
        }
        let noise_w = 1e-3;
        let power_w = sixdma_core::channel::tx_power_w(beams.as_flattened());
        let before = mean_snr(&beams, &h_target, noise_w);
        let (out, changed) = guard_sensing(&beams, &h_target, noise_w, gamma);
        let after = mean_snr(&out, &h_target, noise_w);
        prop_assert!(sixdma_core::channel::tx_power_w(out.as_flattened()) <= power_w);
        if before >= gamma {
            prop_assert!(!changed);
            prop_assert_eq!(out, beams);
        } else {
            prop_assert!(changed);
            prop_assert!(after >= before * 0.999, "the guard lowered the SNR: {} → {}", before, after);
            // An unreachable Γ gives ρ = 1, all on the sensing direction: the most this power
            // can sense. Where that clears Γ_min, the guard must meet it.
            let full = sixdma_core::shield::guard_sensing(&beams, &h_target, noise_w, f32::MAX).0;
            let best = mean_snr(&full, &h_target, noise_w);
            if best >= gamma * 1.01 {
                prop_assert!(after >= gamma, "feasible (best {}) but guarded to {} < Γ {}", best, after, gamma);
            }
        }
    }
}

/// Sum rate (bit/s/Hz) of `beams` on the UAV channels `h_uav` (row k serves UAV k).
fn sum_rate(beams: &[[C32; 4]; M], h_uav: &[[C32; 4]; M], noise_w: f32) -> f32 {
    let mut rate = 0.0f32;
    for (k, h) in h_uav.iter().enumerate() {
        let (mut signal, mut interference) = (0.0f32, noise_w);
        for (j, b) in beams.iter().enumerate() {
            let g = sixdma_core::channel::amplitude(h, b).norm_sqr();
            if j == k { signal = g } else { interference += g }
        }
        rate += libm::log2f(1.0 + signal / interference);
    }
    rate
}

proptest! {
    /// Where even full sensing misses Γ_min, the serving guard sends the same sensing SNR as the
    /// guard's full blend, at a sum rate no lower, within the same power, and never to a UAV
    /// whose row is zero (absent); elsewhere it is the guard bit for bit.
    #[test]
    fn serving_guard_keeps_the_sensing_and_gains_rate_when_gamma_is_out_of_reach(
        h in prop::array::uniform12((-1f32..1.0, -1f32..1.0)),
        hu in prop::array::uniform16((-1f32..1.0, -1f32..1.0)),
        w in prop::array::uniform16((-1f32..1.0, -1f32..1.0)),
        gamma in 0.1f32..40.0,
        absent in 0usize..M + 1,
    ) {
        use sixdma_core::shield::{guard_sensing, guard_sensing_serving};
        let mut h_target = [[C32::new(0.0, 0.0); 4]; 3];
        for (c, (re, im)) in h_target.as_flattened_mut().iter_mut().zip(h.iter()) {
            *c = C32::new(*re, *im);
        }
        let mut h_uav = [[C32::new(0.0, 0.0); 4]; M];
        for (c, (re, im)) in h_uav.as_flattened_mut().iter_mut().zip(hu.iter()) {
            *c = C32::new(*re, *im);
        }
        if absent < M {
            h_uav[absent] = [C32::new(0.0, 0.0); 4];
        }
        let mut beams = [[C32::new(0.0, 0.0); 4]; M];
        for (c, (re, im)) in beams.as_flattened_mut().iter_mut().zip(w.iter()) {
            *c = C32::new(*re, *im) * 0.05;
        }
        let noise_w = 1e-3;
        let power_w = sixdma_core::channel::tx_power_w(beams.as_flattened());
        let (blend, blend_changed) = guard_sensing(&beams, &h_target, noise_w, gamma);
        let mut out = beams;
        let changed = guard_sensing_serving(&mut out, &h_uav, &h_target, None, noise_w, gamma);
        prop_assert_eq!(changed, blend_changed);
        // The slot's direction handed in (as the head search hands it) changes no bit.
        if let Some(u) = sixdma_core::shield::sensing_direction(&h_target) {
            let mut along = beams;
            let changed_along = guard_sensing_serving(&mut along, &h_uav, &h_target, Some(&u), noise_w, gamma);
            prop_assert_eq!(changed_along, changed);
            prop_assert_eq!(along, out);
        }
        prop_assert!(sixdma_core::channel::tx_power_w(out.as_flattened()) <= power_w);
        let (snr_blend, snr_out) = (mean_snr(&blend, &h_target, noise_w), mean_snr(&out, &h_target, noise_w));
        if !changed || snr_blend >= gamma {
            prop_assert_eq!(out, blend);
        } else {
            prop_assert!((snr_out - snr_blend).abs() <= 1e-3 * snr_blend, "sensing {} → {}", snr_blend, snr_out);
            prop_assert!(sum_rate(&out, &h_uav, noise_w) >= sum_rate(&blend, &h_uav, noise_w) - 1e-4);
            let served = out.iter().filter(|b| b.iter().any(|c| c.norm_sqr() > 0.0)).count();
            prop_assert_eq!(served, 1);
            if absent < M {
                prop_assert!(out[absent].iter().all(|c| c.norm_sqr() == 0.0), "an absent UAV was served");
            }
        }
    }
}

/// A limit that may be anything: NaN, ±inf, signed zeros, extremes, or an ordinary number.
fn any_limit() -> impl Strategy<Value = f32> {
    prop_oneof![
        2 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
        1 => prop_oneof![Just(0.0f32), Just(-0.0f32)],
        1 => prop_oneof![Just(f32::MAX), Just(-f32::MAX), Just(f32::MIN_POSITIVE), Just(1e-30f32)],
        3 => -300f32..300.0,
    ]
}

/// The default limits with about a third of their 27 numbers replaced by [`any_limit`], so
/// NaN bounds, empty intervals (min > max) and infinite or negative steps occur alone and
/// together, next to limits that still let the shield reach its clamps.
fn broken_limits() -> impl Strategy<Value = Limits> {
    prop::collection::vec(prop_oneof![2 => Just(None), 1 => any_limit().prop_map(Some)], 27).prop_map(|values| {
        let mut l = limits();
        let mut values = values.into_iter();
        let mut set = |x: &mut f32| {
            if let Some(Some(v)) = values.next() {
                *x = v;
            }
        };
        set(&mut l.slot_s);
        set(&mut l.uav_speed_mps_max);
        set(&mut l.uav_spacing_m_min);
        l.flight_area.min_m.iter_mut().chain(l.flight_area.max_m.iter_mut()).for_each(&mut set);
        set(&mut l.tx_power_w_max);
        set(&mut l.sensing_snr_min);
        set(&mut l.element_spacing_m_min);
        set(&mut l.rotation.step_rad_max);
        set(&mut l.rotation.abs_rad_max);
        l.rotation.rest_rad.iter_mut().for_each(&mut set);
        l.reach.pivot_m.iter_mut().chain(l.reach.axis.iter_mut()).for_each(&mut set);
        set(&mut l.reach.length_m_min);
        set(&mut l.reach.length_m_max);
        set(&mut l.reach.tilt_rad_max);
        set(&mut l.reach.step_m_max);
        l
    })
}

fn finite_beams(w: &[[C32; 4]; 4]) -> bool {
    w.as_flattened().iter().all(|c| c.re.is_finite() && c.im.is_finite())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2048, ..ProptestConfig::default() })]

    /// `Limits` is plain public data: the shield and the constraint functions must not panic
    /// on any of it (f32::clamp panics on NaN or min > max bounds), and the shields' outputs
    /// stay finite: the safe action, or a command that passed the checks.
    #[test]
    fn shield_is_total_over_any_limits(
        limits in broken_limits(),
        pos in prop::array::uniform4(wild3()),
        proposed_v in prop::array::uniform4(wild3()),
        center in wild3(),
        rot in prop::array::uniform3(wild()),
        near in any::<bool>(),
        beams in prop::collection::vec(wild(), 32),
        h in prop::collection::vec(wild(), 32),
    ) {
        let current = rest_pose();
        let array = PlacedArray::new(&current, &LAYOUT_2X2_M);
        // Admissible UAV positions too, so that the per-UAV clamps run and not only the guards.
        let admissible = [Vec3::new(50.0, 0.0, 250.0), Vec3::new(-50.0, 0.0, 250.0), Vec3::new(0.0, 50.0, 250.0), Vec3::new(0.0, -50.0, 250.0)];
        for positions in [&pos, &admissible] {
            let (v, _) = shield_uav_velocities(&limits, &array, positions, &proposed_v);
            prop_assert!(v.iter().all(|x| x.iter().all(|c| c.is_finite())), "{:?}", v);
        }

        // Near proposals reach the rotation clamp and the rod projection; wild ones the guards.
        let proposed = if near {
            Pose { center_m: current.center_m + center * 0.05, rotation_rad: rot.map(|r| r * 0.02) }
        } else {
            Pose { center_m: center, rotation_rad: rot }
        };
        for points in [&pos[..], &admissible[..]] {
            let (pose, _) = shield_pose(&limits, &current, &proposed, &LAYOUT_2X2_M, points);
            prop_assert!(pose.is_finite(), "{:?}", pose);
            let placed = PlacedArray::new(&pose, &LAYOUT_2X2_M);
            prop_assert!(pose == current || check_pose(&current, &pose, &placed.normal, points, &limits).is_none());
        }

        let to_matrix = |v: &[f32], scale: f32| -> [[C32; 4]; 4] {
            core::array::from_fn(|m| core::array::from_fn(|n| C32::new(v[8 * m + 2 * n] * scale, v[8 * m + 2 * n + 1] * scale)))
        };
        let (beams, h) = (to_matrix(&beams, 1.0), to_matrix(&h, 1e-4));
        let (w, _) = shield_beams(&limits, &beams, &h);
        prop_assert!(finite_beams(&w), "{:?}", w);
        // Not always finite (P_max near f32::MAX over a tiny channel overflows), but no panic;
        // shield_beams verifies it before use.
        let _ = mrt_beams(&h, limits.tx_power_w_max);
        let h_target: [[C32; 4]; 3] = [h[0], h[1], h[2]];
        let (g, _) = sixdma_core::shield::guard_sensing(&w, &h_target, limits.slot_s, limits.sensing_snr_min);
        prop_assert!(finite_beams(&g));

        // The constraint functions on their own.
        let _ = limits.reach.project(&center);
        let _ = limits.reach.outside_m(&center);
        let _ = limits.flight_area.outside_m(&center);
        let clamped = limits.flight_area.clamp(&center);
        let area = &limits.flight_area;
        if center.iter().chain(area.min_m.iter()).chain(area.max_m.iter()).all(|x| x.is_finite()) {
            prop_assert!(clamped.iter().all(|c| c.is_finite()), "{:?}", clamped);
        }
        let _ = check_uav_speed(&proposed_v, limits.uav_speed_mps_max);
        let _ = check_uav_spacing(&pos, limits.uav_spacing_m_min);
        let _ = check_flight_area(&pos, &limits.flight_area);
        let _ = check_element_spacing(&array.element_positions_m(), limits.element_spacing_m_min);
        let _ = check_rotation(&current.rotation_rad, &proposed.rotation_rad, &limits.rotation);
        let _ = check_reach(&current.center_m, &proposed.center_m, &limits.reach);
        let _ = check_tx_power(beams.as_flattened(), limits.tx_power_w_max);
        let _ = check_sensing_snr(center.x, limits.sensing_snr_min);
        let _ = check_pose(&current, &proposed, &array.normal, &pos, &limits);
    }
}

/// The reported panic, `shield_pose` → `RodReach::project` → `f32::clamp`: NaN or empty rod
/// length intervals, and NaN rotation limits. No bound known means no move: the centre (or
/// the angle) stays where it is.
#[test]
fn nan_and_empty_limits_hold_the_current_pose() {
    let current = rest_pose();
    let proposed = Pose { center_m: Vec3::new(0.0, 0.3, 199.98), rotation_rad: [0.1, 0.0, 0.0] };
    let points = [Vec3::new(50.0, 0.0, 250.0)];
    let nan = f32::NAN;
    for (lo, hi) in [(nan, 2.0), (2.0, nan), (nan, nan), (2.0, 2.0 - 1e-4), (3.0, 2.0)] {
        let mut l = limits();
        l.reach.length_m_min = lo;
        l.reach.length_m_max = hi;
        let (pose, _) = shield_pose(&l, &current, &proposed, &LAYOUT_2X2_M, &points);
        assert_eq!(pose.center_m, current.center_m, "length limits {lo}..{hi}");
        assert!(l.reach.project(&proposed.center_m).iter().all(|c| c.is_nan()), "no reachable point");
    }
    let mut l = limits();
    l.rotation.step_rad_max = nan;
    l.rotation.abs_rad_max = nan;
    let (pose, report) = shield_pose(&l, &current, &proposed, &LAYOUT_2X2_M, &points);
    assert_eq!(pose.rotation_rad, current.rotation_rad, "NaN rotation limits: the angles stay");
    assert!(report.has(ShieldReport::ROTATION_CLAMPED));

    let mut area = l.flight_area;
    area.min_m.x = 300.0; // above max: empty
    area.max_m.y = nan;
    let p = Vec3::new(10.0, 20.0, 400.0);
    assert_eq!(area.clamp(&p), Vec3::new(10.0, 20.0, 300.0), "empty or NaN axes keep the coordinate");
    assert!(!area.contains(&area.clamp(&p)));
}
