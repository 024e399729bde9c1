//! UAVs that join and leave (issue 23): the active set at the API, the windows of the scenario,
//! and the plant and the controller on a partial set. An absent UAV gets no beam and no
//! velocity, counts in no rate or reward, stays parked, and is in no check.
mod common;
use common::{blob_set, load};
use sixdma_core::blob::Scheme;
use sixdma_core::controller::{ControllerState, NoHooks};
use sixdma_core::env::{Env, Layer2Action};
use sixdma_core::presence::{ActiveError, ActiveUavs};
use sixdma_core::rng::SplitMix64;
use sixdma_core::scenario::*;
use sixdma_core::sim::{run_slot, run_slot_safe_mode};

#[test]
fn the_active_set_refuses_duplicates_and_indices_beyond_m() {
    assert_eq!(ActiveUavs::from_indices(&[0, 2, 0]), Err(ActiveError::Duplicate(0)));
    assert_eq!(ActiveUavs::from_indices(&[1, UAVS]), Err(ActiveError::OutOfRange(UAVS)));
    assert_eq!(ActiveUavs::from_bits(1 << UAVS), Err(ActiveError::OutOfRange(UAVS)));
    let set = ActiveUavs::from_indices(&[3, 1]).unwrap();
    assert_eq!((set.count(), set.contains(1), set.contains(0), set.contains(3)), (2, true, false, true));
    assert_eq!(ActiveUavs::from_indices(&[0, 1, 2, 3]).unwrap(), ActiveUavs::ALL);
    assert_eq!(ActiveUavs::first(2), ActiveUavs::from_indices(&[0, 1]).unwrap());
    assert_eq!(ActiveUavs::first(9), ActiveUavs::ALL);
    let msg = ActiveError::Duplicate(2).to_string();
    assert!(msg.contains("UAV 2") && msg.contains("twice"), "{msg}");
    // pack/unpack: the members at the front, back in their places.
    let values = [10, 11, 12, 13];
    let (packed, n) = set.pack(&values);
    assert_eq!((&packed[..n], n), (&[11, 13][..], 2));
    let mut back = [0; UAVS];
    set.unpack(&packed, &mut back);
    assert_eq!(back, [0, 11, 0, 13]);
}

#[test]
fn windows_are_validated_naming_the_uav() {
    let s = Scenario::paper_default();
    let k = s.slots as u32;
    let mut bad = s;
    bad.uav_window_slots[1] = [20, 10];
    let e = bad.validate().unwrap_err();
    assert_eq!(e.key, "uav.window_slots");
    assert!(e.reason.contains("UAV 1"), "{e}");
    bad.uav_window_slots[1] = [0, k + 1];
    assert!(bad.validate().unwrap_err().reason.contains("UAV 1"));
    // UAV 2 flies 400 m at 8 m/s in 5 s slots: 10 slots are not enough.
    let mut short = s;
    short.uav_window_slots[2] = [0, 10];
    let e = short.validate().unwrap_err();
    assert!(e.reason.contains("UAV 2") && e.reason.contains("no time"), "{e}");
    // Never present, or present long enough: valid.
    let mut ok = s;
    ok.uav_window_slots[2] = [0, 0];
    ok.uav_window_slots[3] = [5, 5 + 30];
    ok.validate().unwrap();
    assert_eq!(ok.active_at(0), ActiveUavs::from_indices(&[0, 1]).unwrap());
    assert_eq!(ok.active_at(5), ActiveUavs::from_indices(&[0, 1, 3]).unwrap());
    assert_eq!(ok.active_at(35), ActiveUavs::from_indices(&[0, 1]).unwrap());
    assert_eq!(s.with_active_uavs(1).active_at(30), ActiveUavs::first(1));
}

/// The traffic shape of `scenarios/traffic.toml` on the paper's default: 1, 2, 3 and 4 UAVs
/// at different times.
fn traffic() -> Scenario {
    let mut s = Scenario::paper_default();
    s.uav_window_slots = [[0, 60], [5, 60], [10, 50], [15, 55]];
    s.validate().unwrap();
    s
}

fn random_action(rng: &mut SplitMix64) -> Layer2Action {
    let mut a = Layer2Action { uav: [[0.0; ACT_UAV]; UAVS], beam: [0.0; ACT_BEAM] };
    a.uav.as_flattened_mut().iter_mut().for_each(|x| *x = rng.symmetric_f32() * 1.5);
    a.beam.iter_mut().for_each(|x| *x = rng.symmetric_f32());
    a
}

#[test]
fn the_plant_parks_absent_uavs_and_counts_only_present_ones() {
    let mut cases: Vec<(Scenario, u64)> = (0..8).map(|seed| (traffic(), seed)).collect();
    cases.extend([(Scenario::paper_default().with_active_uavs(2), 4), (Scenario::paper_default().with_active_uavs(0), 5)]);
    for (s, seed) in cases {
        let mut env = Env::new(s, Scheme::Proposed).unwrap();
        env.reset(seed);
        let starts = *env.start_positions_m();
        let mut rng = SplitMix64::new(seed + 100);
        let mut seen_counts = [false; UAVS + 1];
        while !env.done() {
            if env.sixdma_due() {
                let a: [f32; ACT_SIXDMA] = core::array::from_fn(|_| rng.symmetric_f32() * 1.5);
                env.act_sixdma(&a).unwrap();
            }
            let active = env.active();
            seen_counts[active.count()] = true;
            let before = *env.uav_positions_m();
            let obs = env.observe();
            let out = env.step(&random_action(&mut rng)).unwrap();
            assert_eq!(out.hard_violations, 0, "slot {}", out.slot);
            for m in (0..UAVS).filter(|&m| !active.contains(m)) {
                assert_eq!(out.metrics.rate_bps_hz[m], 0.0, "absent UAV {m} has a rate in slot {}", out.slot);
                assert_eq!(out.reward_uav[m], 0.0);
                assert_eq!(env.uav_positions_m()[m], before[m], "absent UAV {m} moved");
                assert!(obs.uav[m].iter().all(|x| *x == 0.0), "absent UAV {m} is in the observation");
                if (out.slot as u32) < s.uav_window_slots[m][0] {
                    assert_eq!(before[m], starts[m], "UAV {m} waits at its start");
                }
            }
            let sum: f32 = out.metrics.rate_bps_hz.iter().sum();
            assert_eq!(out.metrics.sum_rate_bps_hz, sum);
        }
        let m = env.metrics();
        assert_eq!((m.hard_violations(), m.destination_misses), (0, 0), "{m:?}");
        if s == traffic() {
            assert_eq!(seen_counts[1..], [true; UAVS], "1, 2, 3 and 4 UAVs at different times");
        }
    }
}

#[test]
fn the_controller_serves_the_active_set_only_in_safe_mode_and_with_actors() {
    let (uav, beam, six) = blob_set(UavLayout::Plain);
    let ctrl = load(&uav, &beam, &six).unwrap();
    for s in [traffic(), Scenario::paper_default().with_active_uavs(1), Scenario::paper_default().with_active_uavs(0)] {
        for (with_actors, seed) in [false, true].into_iter().flat_map(|a| (11..15).map(move |seed| (a, seed))) {
            let mut env = Env::new(s, Scheme::Proposed).unwrap();
            env.reset(seed);
            let mut state = ControllerState::new();
            while !env.done() {
                let active = env.active();
                let rec = if with_actors {
                    run_slot(&ctrl, &mut state, &mut env, &mut NoHooks).unwrap()
                } else {
                    run_slot_safe_mode(&mut state, &mut env, &mut NoHooks).unwrap()
                };
                assert_eq!(rec.hard_violations(), 0, "slot {}", rec.slot);
                for m in (0..UAVS).filter(|&m| !active.contains(m)) {
                    let power_w: f32 =
                        if active.count() == 0 && m == 0 { 0.0 } else { rec.command.beams[m].iter().map(|c| c.norm_sqr()).sum() };
                    assert_eq!(power_w, 0.0, "absent UAV {m} got beam power in slot {}", rec.slot);
                    assert_eq!(rec.command.velocity_mps[m], sixdma_core::Vec3::zeros());
                }
                // Full power on the present UAVs (or the sensing beam when none is).
                let total_w: f32 = rec.command.beams.as_flattened().iter().map(|c| c.norm_sqr()).sum();
                assert!(total_w > 0.5 * s.limits.tx_power_w_max, "slot {}: {total_w} W", rec.slot);
            }
            let m = env.metrics();
            assert_eq!((m.hard_violations(), m.destination_misses), (0, 0), "actors {with_actors}: {m:?}");
            assert_eq!(m.sensing_shortfall_slots, 0, "the guard keeps Γ_min with any set: {m:?}");
        }
    }
}

#[test]
fn a_joining_uav_is_gated_against_its_start() {
    use sixdma_core::controller::{SlotInput, TelemetryStatus, UavFix, decide_safe_mode};
    let s = traffic();
    // UAV 1 joins at slot 5, at its nominal start; its first fix is gated against that point.
    let start = s.uav_start_m[1];
    for (offset_m, expected, used) in [(20.0, TelemetryStatus::Fresh, true), (500.0, TelemetryStatus::Rejected, false)] {
        let fix_m = start + sixdma_core::Vec3::new(offset_m, 0.0, 0.0);
        let mut state = ControllerState::new();
        for k in 0..6 {
            let mut uav = s.uav_start_m.map(UavFix::fresh);
            if k >= 5 {
                uav[1] = UavFix::fresh(fix_m);
            }
            let input = SlotInput { slot: k, uav, pose: s.rest_pose, csi: None, active: s.active_at(k) };
            let d = decide_safe_mode(&s, &mut state, &input, &mut NoHooks).layer2;
            if k == 5 {
                assert_eq!(d.input.telemetry[1], expected, "a fix {offset_m} m from the start");
                assert_eq!(d.positions_m[1], if used { fix_m } else { start });
            }
        }
    }
}

/// Actions that fly UAV `m` straight to its end point (at v_max, the last step exactly onto
/// it) and hold the others where they are.
fn home_action(s: &Scenario, env: &Env, m: usize) -> Layer2Action {
    let mut a = Layer2Action { uav: [[0.0, 0.0, 0.0, -1.0]; UAVS], beam: [0.0; ACT_BEAM] };
    let to_end = s.uav_end_m[m] - env.uav_positions_m()[m];
    let speed_share = (to_end.norm() / (s.limits.uav_speed_mps_max * s.slot_s())).min(1.0);
    // The direction's entries are clipped to [-1, 1]: give a unit vector.
    let d = to_end / to_end.norm().max(1e-6);
    a.uav[m] = [d.x, d.y, d.z, 2.0 * speed_share - 1.0];
    a
}

#[test]
fn a_uav_released_on_arrival_leaves_the_slot_after_it_arrives() {
    // UAV 0 flies home early (400 m at 40 m per slot); the others hover until the destination
    // rule flies them home.
    let mut released = Scenario::paper_default();
    released.uav_released_on_arrival = 0b0001;
    released.validate().unwrap();
    for (s, flagged) in [(released, true), (Scenario::paper_default(), false)] {
        let mut env = Env::new(s, Scheme::Proposed).unwrap();
        env.reset(3);
        let (mut arrived_at, mut left_at) = (None, None);
        while !env.done() {
            let active = env.active();
            if !active.contains(0) && left_at.is_none() {
                left_at = Some(env.slot());
            }
            let before = env.uav_positions_m()[0];
            let out = env.step(&home_action(&s, &env, 0)).unwrap();
            assert_eq!(out.hard_violations, 0, "slot {}", out.slot);
            if !active.contains(0) {
                assert_eq!(out.metrics.rate_bps_hz[0], 0.0, "a released UAV has a rate in slot {}", out.slot);
                assert_eq!(env.uav_positions_m()[0], before, "a released UAV stays where it arrived");
            }
            if arrived_at.is_none() && sixdma_core::constraints::arrived(&env.uav_positions_m()[0], &s.uav_end_m[0], s.arrival_tolerance_m)
            {
                arrived_at = Some(out.slot);
            }
            // The others are untouched by UAV 0's release.
            assert!((1..UAVS).all(|m| active.contains(m)));
        }
        let arrived_at = arrived_at.expect("UAV 0 reaches its end");
        // About 400 m at 40 m a slot.
        assert!(arrived_at <= 11, "UAV 0 flies home early: slot {arrived_at}");
        let expected = if flagged { Some(arrived_at + 1) } else { None };
        assert_eq!(left_at, expected, "released from the slot after it arrived, and only with the flag");
        let m = env.metrics();
        assert_eq!((m.hard_violations(), m.destination_misses), (0, 0), "{m:?}");
    }
    // The flag needs a UAV of the build.
    let mut bad = Scenario::paper_default();
    bad.uav_released_on_arrival = 1 << UAVS;
    assert_eq!(bad.validate().unwrap_err().key, "uav.released_on_arrival");
}
