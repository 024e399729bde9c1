//! The mission's pose plan (`core::pose_plan`, issues 22 and 23): planned when the mission is
//! set, commanded by a site controller's 6DMA decisions while it holds, and never a way round
//! the pose shield.
#![cfg(all(feature = "uav-stations", feature = "structured-beam-head", feature = "uav-presence"))]
mod common;

use common::{blob_set, load};
use sixdma_core::blob::Scheme;
use sixdma_core::constraints::{check_reach, check_rotation};
use sixdma_core::controller::{ControllerState, NoHooks, SlotInput, UavFix};
use sixdma_core::env::Env;
use sixdma_core::pose_plan::{GRID_ACTIONS, PosePlan, grid_action};
use sixdma_core::presence::ActiveUavs;
use sixdma_core::scenario::*;
use sixdma_core::sim::run_slot;
use sixdma_core::slot::pose_sensing_capability;

#[test]
fn the_grid_is_the_planners_rotation_steps_times_the_rod_positions() {
    let actions: Vec<_> = (0..GRID_ACTIONS).map(grid_action).collect();
    assert_eq!(actions.len(), 45);
    for (i, a) in actions.iter().enumerate() {
        assert!(a.iter().all(|x| (-1.0..=1.0).contains(x)), "action {i}: {a:?}");
        assert!(!actions[..i].contains(a), "action {i} repeated");
    }
    // Rotation steps about x outermost, the rod innermost: the host planner's order.
    assert_eq!(actions[0], [-1.0, -1.0, 0.0, 0.0, -1.0, -1.0]);
    assert_eq!(actions[44], [1.0, 1.0, 0.0, 0.5, 1.0, -1.0]);
}

#[test]
fn a_site_mission_is_planned_within_the_pose_limits_and_within_reach_of_gamma() {
    let s = Scenario::paper_default();
    let plan = PosePlan::for_mission(&s, Scheme::Proposed).expect("the default site mission has a plan");
    assert_eq!(plan, PosePlan::for_mission(&s, Scheme::Proposed).unwrap(), "planning is deterministic");
    assert_eq!(plan.len(), s.slots.div_ceil(s.sixdma_period_slots));
    let mut previous = s.rest_pose;
    let mut moved = 0;
    for d in 0..plan.len() {
        let pose = plan.pose(d).unwrap();
        assert_eq!(check_rotation(&previous.rotation_rad, &pose.rotation_rad, &s.limits.rotation), None, "decision {d}");
        assert_eq!(check_reach(&previous.center_m, &pose.center_m, &s.limits.reach), None, "decision {d}");
        // The plan keeps only poses whose beams meet Γ_min, so the pose can reach it.
        assert!(pose_sensing_capability(&s, pose) >= s.limits.sensing_snr_min, "decision {d}");
        moved += (*pose != previous) as usize;
        previous = *pose;
    }
    assert!(moved > 0, "the plan leaves the rest pose");
    assert!(plan.pose(plan.len()).is_none());
    // Without hover stations there is nothing to plan for.
    assert!(PosePlan::for_mission(&Scenario { hover_layout_m: None, ..s }, Scheme::Proposed).is_none());
}

/// The sum rate at the stations of what the controller sends from the neutral closed form
/// at `pose` when Γ_min is out of reach: every watt along the sensing direction to the UAV
/// that gains most (the sensing guard's last resort).
fn out_of_reach_rate_at_stations(s: &Scenario, pose: &sixdma_core::geometry::Pose) -> f32 {
    let stations = sixdma_core::slot::mission_stations(s).unwrap();
    let array = sixdma_core::geometry::PlacedArray::new(pose, &s.elements_local_m);
    let (h_uav, h_target) = sixdma_core::slot::model_channels(s, &array, &stations);
    let mut beams = sixdma_core::beam_head::structured_beams(&[0.0; sixdma_core::beam_head::HEAD_PARAMS], &h_uav);
    let power: f32 = beams.as_flattened().iter().map(|c| c.norm_sqr()).sum();
    let scale = (s.limits.tx_power_w_max / power).sqrt();
    beams.as_flattened_mut().iter_mut().for_each(|c| *c *= scale);
    let (noise, gamma) = (s.radio.noise_sense_w, s.limits.sensing_snr_min);
    sixdma_core::shield::guard_sensing_serving(&mut beams, &h_uav, &h_target, None, noise, gamma);
    let m = sixdma_core::channel::slot_metrics(&h_uav, &h_target, &beams, &s.radio);
    assert!(m.sensing_snr_mean < gamma, "Γ_min is in reach");
    m.sum_rate_bps_hz
}

/// Where no pose reaches Γ_min (the nominal missions at 10 mW; the optimiser misses it too),
/// the plan still covers every decision, within the limits, and chooses as the optimiser
/// does there: the rate of what the guard sends, which no decision lowers.
#[test]
fn out_of_reach_of_gamma_the_plan_serves_what_the_guard_sends() {
    let s = Scenario::paper_default();
    let low = Scenario { limits: sixdma_core::constraints::Limits { tx_power_w_max: 0.010, ..s.limits }, ..s };
    let plan = PosePlan::for_mission(&low, Scheme::Proposed).expect("a plan out of Γ_min's reach too");
    assert_eq!(plan.len(), s.slots.div_ceil(s.sixdma_period_slots));
    let mut previous = low.rest_pose;
    let rest_rate = out_of_reach_rate_at_stations(&low, &previous);
    for d in 0..plan.len() {
        let pose = plan.pose(d).unwrap();
        assert_eq!(check_rotation(&previous.rotation_rad, &pose.rotation_rad, &s.limits.rotation), None, "decision {d}");
        assert_eq!(check_reach(&previous.center_m, &pose.center_m, &s.limits.reach), None, "decision {d}");
        let (before, after) = (out_of_reach_rate_at_stations(&low, &previous), out_of_reach_rate_at_stations(&low, pose));
        assert!(after >= before, "decision {d} lowers the rate: {before} → {after}");
        previous = *pose;
    }
    assert!(out_of_reach_rate_at_stations(&low, &previous) > rest_rate, "the plan gains nothing on the rest pose");
}

#[test]
fn the_plan_commands_only_for_the_active_set_it_planned() {
    let s = Scenario::paper_default();
    let plan = PosePlan::for_mission(&s, Scheme::Proposed).unwrap();
    let uav_m = s.uav_start_m;
    let c = plan.command(&s, 0, &s.rest_pose, ActiveUavs::ALL, &uav_m, &[]).expect("decision 0 holds from rest");
    assert!(!c.hold);
    assert_eq!(plan.command(&s, 0, &s.rest_pose, ActiveUavs::first(3), &uav_m, &[]), None);
    assert_eq!(
        plan.command(&s, plan.len() * s.sixdma_period_slots, plan.pose(plan.len() - 1).unwrap(), ActiveUavs::ALL, &uav_m, &[]),
        None
    );
}

#[test]
fn a_site_controller_follows_its_plan_in_a_fault_free_episode_and_leaves_it_when_the_encoder_disagrees() {
    let s = Scenario::paper_default();
    let (uav, beam, six) = blob_set(UavLayout::Station);
    let ctrl = load(&uav, &beam, &six).unwrap();
    let plan = PosePlan::for_mission(&s, ctrl.scheme()).unwrap();
    let mut env = Env::new(s, ctrl.scheme()).unwrap();
    env.reset(3);
    let mut state = ControllerState::at_rest(&s);
    state.plan_mission(&s, &ctrl);
    assert_eq!(state.pose_plan(), Some(&plan));
    let mut on_plan = 0;
    while !env.done() {
        let (pose_before, uav_before, active_before) = (*env.pose(), *env.uav_positions_m(), env.active());
        let rec = run_slot(&ctrl, &mut state, &mut env, &mut NoHooks).unwrap();
        assert_eq!(rec.hard_violations(), 0, "slot {}", rec.slot);
        if let Some(d) = &rec.sixdma {
            // Where the plan has an admissible move, it is the command (or the pose kept, by
            // the pose sensing guard); elsewhere the actor decides.
            if let Some(planned) = plan.command(&s, rec.slot as usize, &pose_before, active_before, &uav_before, &[]) {
                assert!(d.command.pose == planned.pose || d.command.pose == pose_before, "slot {}", rec.slot);
                on_plan += 1;
            }
        }
    }
    assert!(state.pose_plan().is_some(), "a fault-free episode keeps the plan");
    assert!(on_plan > 0, "the plan commands at least the first decision");

    // An encoder that disagrees with the last command: the decision is hedged, the plan ends.
    let mut state = ControllerState::at_rest(&s);
    state.plan_mission(&s, &ctrl);
    let mut off = s.rest_pose;
    off.rotation_rad[0] += 0.05;
    let input = SlotInput { slot: 0, uav: s.uav_start_m.map(UavFix::fresh), pose: off, csi: None, active: ActiveUavs::ALL };
    let d = ctrl.decide(&s, &mut state, &input, &mut NoHooks);
    assert!(d.pose.is_some());
    assert_eq!(state.pose_plan(), None);
    // A controller that is not a site controller plans nothing.
    let (uav, beam, six) = blob_set(UavLayout::Plain);
    let plain = load(&uav, &beam, &six).unwrap();
    let mut state = ControllerState::at_rest(&s);
    state.plan_mission(&s, &plain);
    assert_eq!(state.pose_plan(), None);
}
