//! The telemetry gate (`controller::telemetry_gate_m`): a fresh, finite fix farther from the
//! controller's estimate than the UAV could have flown is refused and dead-reckoned; a fix
//! within the gate, or in a slot that does not follow the last one, is used. Run in safe
//! mode (no weights needed): the telemetry rule is the same with and without actors.
use sixdma_core::Vec3;
use sixdma_core::controller::{ControllerState, NoHooks, SlotInput, TelemetryStatus, UavFix, decide_safe_mode, telemetry_gate_m};
use sixdma_core::scenario::{Scenario, UAVS};

fn slot(s: &Scenario, state: &mut ControllerState, k: usize, uav0_m: Vec3) -> ([TelemetryStatus; UAVS], Vec3) {
    let mut uav = s.uav_start_m.map(UavFix::fresh);
    uav[0] = UavFix::fresh(uav0_m);
    let input = SlotInput { slot: k, uav, pose: s.rest_pose, csi: None };
    let d = decide_safe_mode(s, state, &input, &mut NoHooks).layer2;
    (d.input.telemetry, d.positions_m[0])
}

#[test]
fn implausible_fixes_are_refused_and_plausible_ones_used() {
    let s = Scenario::paper_default();
    let gate0 = telemetry_gate_m(&s.limits, 0);
    let gate1 = telemetry_gate_m(&s.limits, 1);
    // 2·v_max·Δt + 5 m = 85 m, and wider after a blind slot.
    assert_eq!(gate0, 2.0 * s.limits.uav_speed_mps_max * s.limits.slot_s + 5.0);
    assert!(gate1 > gate0 + s.limits.uav_speed_mps_max * s.limits.slot_s);
    let mut st = ControllerState::new();
    let p0 = s.uav_start_m[0];
    let east = |m: f32| Vec3::new(m, 0.0, 0.0);

    let (t, _) = slot(&s, &mut st, 0, p0);
    assert_eq!(t[0], TelemetryStatus::Fresh);
    // Within the gate of the last position used: a flight, used as it is.
    let p1 = p0 + east(gate0 - 1.0);
    let (t, used) = slot(&s, &mut st, 1, p1);
    assert_eq!((t[0], used), (TelemetryStatus::Fresh, p1));
    // 500 m in one slot: refused, the position dead-reckoned (not the fix).
    let (t, used) = slot(&s, &mut st, 2, p1 + east(500.0));
    assert_eq!(t[0], TelemetryStatus::Rejected);
    assert!((used - p1).norm() <= s.limits.uav_speed_mps_max * s.limits.slot_s + 1e-3, "{used:?}");
    assert!(t[1..].iter().all(|x| *x == TelemetryStatus::Fresh), "the other UAVs are untouched");
    // After a blind slot the gate is wider: beyond the first gate, within the second.
    let p3 = used + east(gate0 + 20.0);
    assert!(gate0 + 20.0 < gate1);
    let (t, used) = slot(&s, &mut st, 3, p3);
    assert_eq!((t[0], used), (TelemetryStatus::Fresh, p3));
    // A slot that does not follow (slot 4 missed): no estimate to gate against, the fix is used.
    let far = p3 + east(1000.0);
    let (t, used) = slot(&s, &mut st, 5, far);
    assert_eq!((t[0], used), (TelemetryStatus::Fresh, far));
}

#[test]
fn a_glitch_longer_than_dead_reckoning_holds_the_uav() {
    let s = Scenario::paper_default();
    let mut st = ControllerState::new();
    let p0 = s.uav_start_m[0];
    slot(&s, &mut st, 0, p0);
    let wrong = p0 + Vec3::new(0.0, 2_000.0, 0.0);
    let statuses: Vec<TelemetryStatus> = (1..=6).map(|k| slot(&s, &mut st, k, wrong).0[0]).collect();
    // Four refused slots on dead reckoning, then held (hover); the gate has widened to
    // 2·5·40 + 5 = 405 m by then, still short of 2 km.
    assert_eq!(&statuses[..4], &[TelemetryStatus::Rejected; 4]);
    assert_eq!(&statuses[4..], &[TelemetryStatus::Held; 2]);
}
