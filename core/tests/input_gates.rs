//! The plausibility gates on finite inputs. Telemetry (`controller::telemetry_gate_m`): a
//! fresh fix farther from the controller's estimate than the UAV could have flown is refused
//! and dead-reckoned; a fix within the gate is used; after slots the controller did not see
//! the gate widens by them and a fix beyond it is disputed (run in safe mode, no weights
//! needed: the rule is the same with actors). CSI
//! (`controller::csi_row_plausible`): a row whose power is more than 20 dB off the computed
//! row's is refused.
use sixdma_core::controller::{
    ControllerState, CsiSource, NoHooks, SlotInput, TelemetryStatus, UavFix, csi_row_plausible, decide_safe_mode, telemetry_gate_m,
};
use sixdma_core::presence::ActiveUavs;
use sixdma_core::scenario::{Scenario, UAVS};
use sixdma_core::{C32, Vec3};

fn slot(s: &Scenario, state: &mut ControllerState, k: usize, uav0_m: Vec3) -> ([TelemetryStatus; UAVS], Vec3) {
    let mut uav = s.uav_start_m.map(UavFix::fresh);
    uav[0] = UavFix::fresh(uav0_m);
    let input = SlotInput { slot: k, uav, pose: s.rest_pose, csi: None, active: ActiveUavs::ALL };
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
    // After a blind slot the gate is wider: beyond the first gate, within the second. The fix
    // is used, but disputed: the reckoned position stays a hypothesis and the UAV hovers.
    let reckoned = used;
    let p3 = used + east(gate0 + 20.0);
    assert!(gate0 + 20.0 < gate1);
    let (t, used) = slot(&s, &mut st, 3, p3);
    assert_eq!((t[0], used), (TelemetryStatus::Disputed, p3));
    assert_eq!(st.disputed_position_m(0), Some(reckoned));
    // A slot that does not follow (slot 4 lost on the link): the estimate is a slot older and
    // the gate widens by it, but a fix 1 000 m away is no flight: disputed, and the dispute
    // of slot 3 goes on (the UAV hovers, the others keep clear of both positions).
    let far = p3 + east(1000.0);
    let (t, used) = slot(&s, &mut st, 5, far);
    assert_eq!((t[0], used), (TelemetryStatus::Disputed, far));
    assert!(st.disputed_position_m(0).is_some());
}

#[test]
fn after_a_lost_slot_the_gate_widens_by_it_and_a_fix_beyond_is_disputed() {
    let s = Scenario::paper_default();
    let mut st = ControllerState::new();
    let p0 = s.uav_start_m[0];
    let east = |m: f32| Vec3::new(m, 0.0, 0.0);
    slot(&s, &mut st, 0, p0);
    // Slot 1 missed: the UAV may have flown two slots; a fix within that gate is taken.
    let gap_gate = telemetry_gate_m(&s.limits, 1);
    let p2 = p0 + east(gap_gate - 1.0);
    assert!(gap_gate - 1.0 > telemetry_gate_m(&s.limits, 0), "beyond the gate of a slot that follows");
    let (t, used) = slot(&s, &mut st, 2, p2);
    assert_eq!((t[0], used), (TelemetryStatus::Fresh, p2));
    // Slot 3 missed, and the fix is beyond the widened gate: disputed, the estimate kept.
    let far = p2 + east(gap_gate + 50.0);
    let (t, used) = slot(&s, &mut st, 4, far);
    assert_eq!((t[0], used), (TelemetryStatus::Disputed, far));
    let estimate = st.disputed_position_m(0).expect("the estimate is the other hypothesis");
    assert!((estimate - p2).norm() <= s.limits.uav_speed_mps_max * s.limits.slot_s + 1e-3, "{estimate:?}");
    // A fix back at the estimate ends the dispute.
    let (t, used) = slot(&s, &mut st, 5, estimate);
    assert_eq!((t[0], used), (TelemetryStatus::Fresh, estimate));
    assert_eq!(st.disputed_position_m(0), None);
}

/// F12 (docs/campaigns.md): the first slot a state sees may not be slot 0 (its first frames
/// lost on the link, or a restart). A fix farther from the nominal start than the UAV could
/// have flown since the mission began is no first estimate: the UAV is held at its start, and
/// the next fix near it is used. A fix the slots since the start allow is taken as it is.
#[test]
fn a_first_fix_farther_from_the_start_than_the_mission_allows_is_held() {
    let s = Scenario::paper_default();
    let p0 = s.uav_start_m[0];
    let east = |m: f32| Vec3::new(m, 0.0, 0.0);
    let mut st = ControllerState::new();
    let (t, used) = slot(&s, &mut st, 1, p0 + east(500.0));
    assert_eq!((t[0], used), (TelemetryStatus::Held, p0));
    assert!(t[1..].iter().all(|x| *x == TelemetryStatus::Fresh), "the other UAVs are untouched");
    let near = p0 + east(10.0);
    let (t, used) = slot(&s, &mut st, 2, near);
    assert_eq!((t[0], used), (TelemetryStatus::Fresh, near));
    // Thirty slots into the mission the UAV may be far along its route: the fix is taken.
    let mut late = ControllerState::new();
    let along = p0 + east(telemetry_gate_m(&s.limits, 30) - 1.0);
    let (t, used) = slot(&s, &mut late, 30, along);
    assert_eq!((t[0], used), (TelemetryStatus::Fresh, along));
}

#[test]
fn a_disputed_fix_hovers_until_a_fix_agrees_with_the_position_it_displaced() {
    // F1 (docs/campaigns.md): a fix 500 m off, held for 8 slots. Refused while the gate is
    // narrow, accepted once blind slots have widened it, but then disputed: the UAV hovers and
    // the reckoned position is kept, until the true fix returns and ends the dispute.
    let s = Scenario::paper_default();
    let mut st = ControllerState::new();
    let p0 = s.uav_start_m[0];
    slot(&s, &mut st, 0, p0);
    let wrong = p0 + Vec3::new(0.0, 500.0, 0.0);
    let mut seen = Vec::new();
    for k in 1..=10 {
        let input = SlotInput {
            slot: k,
            uav: {
                let mut uav = s.uav_start_m.map(UavFix::fresh);
                uav[0] = UavFix::fresh(if k <= 8 { wrong } else { p0 });
                uav
            },
            pose: s.rest_pose,
            csi: None,
            active: ActiveUavs::ALL,
        };
        let d = decide_safe_mode(&s, &mut st, &input, &mut NoHooks).layer2;
        seen.push((d.input.telemetry[0], d.command.velocity_mps[0]));
    }
    let statuses: Vec<_> = seen.iter().map(|x| x.0).collect();
    use TelemetryStatus::*;
    assert_eq!(statuses, [Rejected, Rejected, Rejected, Rejected, Held, Held, Disputed, Disputed, Fresh, Fresh]);
    // Held or disputed, the UAV is commanded to hover: it never flies on the displaced fix.
    for (t, v) in &seen[4..8] {
        assert_eq!(*v, Vec3::zeros(), "{t:?}");
    }
    assert_eq!(st.disputed_position_m(0), None);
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

#[test]
fn csi_rows_far_from_the_computed_power_are_refused() {
    let computed = [C32::new(1e-4, -2e-4), C32::new(3e-4, 0.0), C32::new(0.0, 1e-4), C32::new(-1e-4, 1e-4)];
    let scaled = |k: f32| computed.map(|z| z * k);
    // Power ratio k²: 20 dB is k = 10 (accepted at the edge), beyond it refused, either way.
    assert!(csi_row_plausible(&scaled(1.0), &computed));
    assert!(csi_row_plausible(&scaled(9.9), &computed) && csi_row_plausible(&scaled(0.101), &computed));
    assert!(!csi_row_plausible(&scaled(10.1), &computed) && !csi_row_plausible(&scaled(0.099), &computed));
    // Another phase at the same power is a channel, not a glitch.
    assert!(csi_row_plausible(&computed.map(|z| z * C32::new(0.0, 1.0)), &computed));
    let mut nan = computed;
    nan[2].im = f32::NAN;
    assert!(!csi_row_plausible(&nan, &computed));
    // Nothing to judge against: a computed row of zero power accepts any finite row.
    assert!(csi_row_plausible(&scaled(1e6), &[C32::new(0.0, 0.0); 4]));
}

#[test]
fn a_scaled_csi_row_is_repaired_in_the_decision() {
    let s = Scenario::paper_default();
    let mut st = ControllerState::new();
    let uav = s.uav_start_m.map(UavFix::fresh);
    let mut input = SlotInput { slot: 0, uav, pose: s.rest_pose, csi: None, active: ActiveUavs::ALL };
    let computed = decide_safe_mode(&s, &mut ControllerState::new(), &input, &mut NoHooks).layer2;
    assert_eq!(computed.input.csi, CsiSource::Computed);
    // The device's estimate: the computed channels, one UAV row 100× in amplitude.
    let (h_uav, h_target) =
        sixdma_core::slot::model_channels(&s, &sixdma_core::geometry::PlacedArray::new(&s.rest_pose, &s.elements_local_m), &s.uav_start_m);
    let mut csi = sixdma_core::controller::Csi { uav: h_uav, target: h_target };
    csi.uav[2] = csi.uav[2].map(|z| z * 100.0);
    input.csi = Some(csi);
    let d = decide_safe_mode(&s, &mut st, &input, &mut NoHooks).layer2;
    assert_eq!(d.input.csi, CsiSource::Repaired { rows: 1 });
    // The repaired decision is the computed one: the same beams to the bit.
    assert_eq!(d.command.beams, computed.command.beams);
}
