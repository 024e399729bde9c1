//! Observation layout 4 (`UavLayout::Station`): o_m carries UAV m's hover station (the site's
//! `hover_layout_m` assigned to the mission) in place of p_BS, and o_beam the CSI at P_max. Its blobs carry their own
//! fingerprint; the controller writes the stations itself, so a station set needs no caller
//! change, and a scenario without a layout leaves the UAV actors a NaN input (their safe action).
#![cfg(feature = "uav-stations")]
mod common;

use common::{blob_of, blob_set, load};
use sixdma_core::blob::{AgentKind, Scheme};
use sixdma_core::controller::{ControllerState, InferenceStatus, LoadErrorKind, MissionError, NoHooks};
use sixdma_core::env::Env;
use sixdma_core::scenario::*;
use sixdma_core::sim::run_slot;
use sixdma_core::slot::write_layout_4;
use sixdma_core::stations::assign_stations;

#[test]
fn the_stations_layout_has_its_own_version_and_fingerprint_and_layout_2_width() {
    assert_eq!(UavLayout::Station.version(), 4);
    assert_eq!(UavLayout::Station.fingerprint(), FINGERPRINT_STATION);
    assert_ne!(FINGERPRINT_STATION, FINGERPRINT);
    assert_ne!(FINGERPRINT_STATION, FINGERPRINT_NEIGHBOURS);
    assert_eq!(UavLayout::from_fingerprint(FINGERPRINT_STATION), Some(UavLayout::Station));
    assert_eq!(UavLayout::Station.obs_dim(), OBS_UAV);
    assert_eq!(UavLayout::Station.shapes(), UavLayout::Plain.shapes());
}

#[test]
fn written_stations_are_the_assigned_layout_normalised() {
    let s = Scenario::paper_default();
    let layout = s.hover_layout_m.expect("the shipped site has a layout");
    let stations = assign_stations(&layout, &s.uav_start_m, &s.uav_end_m);
    let (centre, scale) = s.position_normalisation();
    let mut env = Env::new(s, Scheme::Proposed).unwrap();
    env.reset(3);
    let plain = env.observe();
    let mut obs = plain;
    write_layout_4(&s, &mut obs);
    for (m, station) in stations.iter().enumerate() {
        let want = (station - centre) / scale;
        for i in 0..3 {
            assert!((obs.uav[m][3 + i] - want[i]).abs() < 1e-6, "UAV {m} axis {i}");
        }
        // Everything else is layout 2's.
        assert_eq!(obs.uav[m][..3], plain.uav[m][..3]);
        assert_eq!(obs.uav[m][6..], plain.uav[m][6..]);
    }
    // At the reference P_max the CSI rows are layout 2's; at another they scale by √(P/P_ref).
    assert_eq!(obs.beam, plain.beam);
    let half = Scenario { limits: sixdma_core::constraints::Limits { tx_power_w_max: 0.020, ..s.limits }, ..s };
    let mut scaled = plain;
    write_layout_4(&half, &mut scaled);
    for (x, y) in scaled.beam.iter().zip(plain.beam.iter()) {
        assert!((x - y * 0.5f32.sqrt()).abs() <= 1e-6 * y.abs().max(1.0), "{x} vs {y}");
    }
    // Every UAV gets a station of its own.
    for a in 0..UAVS {
        for b in a + 1..UAVS {
            assert_ne!(stations[a], stations[b]);
        }
    }
    // Without a layout the station is NaN.
    let bare = Scenario { hover_layout_m: None, ..s };
    let mut obs = plain;
    write_layout_4(&bare, &mut obs);
    assert!(obs.uav.iter().all(|o| o[3..6].iter().all(|x| x.is_nan())));
}

#[test]
fn a_station_set_reads_its_stations_and_refuses_to_fly_without_them() {
    let (uav, beam, six) = blob_set(UavLayout::Station);
    let ctrl = load(&uav, &beam, &six).unwrap();
    assert_eq!(ctrl.uav_layout(), UavLayout::Station);
    let s = Scenario::paper_default();
    let mut env = Env::new(s, Scheme::Proposed).unwrap();
    env.reset(4);
    let mut state = ControllerState::with_pose_command(s.rest_pose);
    let record = run_slot(&ctrl, &mut state, &mut env, &mut NoHooks).unwrap();
    let mut expected = env_at_start(s, 4).observe();
    write_layout_4(&s, &mut expected);
    assert_eq!(record.observation.uav, expected.uav, "the controller writes the stations itself");
    // Slot 0 has a pose decision: the UAV agents that do not fit its budget hold (crate::cost).
    assert!(record.status_uav.iter().all(|st| matches!(st, InferenceStatus::Ok | InferenceStatus::OverBudget)));
    assert!(record.status_uav.contains(&InferenceStatus::Ok));
    // A scenario without a layout: the UAV actors are refused their NaN input, and the shield
    // commands every UAV safely (no hard violation).
    let bare = Scenario { hover_layout_m: None, ..s };
    let mut env = Env::new(bare, Scheme::Proposed).unwrap();
    env.reset(4);
    let mut state = ControllerState::with_pose_command(bare.rest_pose);
    let record = run_slot(&ctrl, &mut state, &mut env, &mut NoHooks).unwrap();
    let refused = |st: &InferenceStatus| matches!(st, InferenceStatus::NonFiniteInput | InferenceStatus::OverBudget);
    assert!(record.status_uav.iter().all(refused), "{:?}", record.status_uav);
    assert!(record.status_uav.contains(&InferenceStatus::NonFiniteInput), "{:?}", record.status_uav);
    assert_eq!(env.metrics().hard_violations(), 0);
}

fn env_at_start(s: Scenario, seed: u64) -> Env {
    let mut env = Env::new(s, Scheme::Proposed).unwrap();
    env.reset(seed);
    env
}

#[test]
fn a_set_that_mixes_the_stations_layout_is_refused() {
    let (mut uav, beam, six) = blob_set(UavLayout::Station);
    uav[3] = blob_of(UavLayout::Plain, AgentKind::Uav, 3, &UavLayout::Plain.shapes(), 13);
    let err = load(&uav, &beam, &six).unwrap_err();
    assert_eq!((err.agent, err.index), (AgentKind::Uav, 3));
    assert_eq!(err.kind, LoadErrorKind::LayoutMismatch { expected: UavLayout::Station, found: UavLayout::Plain });
    let text = err.to_string();
    assert!(text.contains("layout 4") && text.contains("layout 2"), "{text}");
}

/// A site controller's UAV blobs carry the stations it was trained with (blob format 2): a
/// scenario without a hover layout plays with them, one with the same layout plays as it is,
/// one with another layout is refused naming both, and UAV blobs that disagree are refused.
#[test]
fn the_stations_travel_with_the_blobs() {
    let s = Scenario::paper_default();
    let site = s.hover_layout_m.unwrap();
    let arrays = site.map(|p| [p.x, p.y, p.z]);
    let (uav, beam, six) = blob_set(UavLayout::Station);
    let uav: Vec<Vec<u8>> = uav.iter().map(|b| common::with_stations(b, Some(arrays))).collect();
    let ctrl = load(&uav, &beam, &six).unwrap();
    assert_eq!(ctrl.stations_m(), Some(&site));
    // Without the line: the blobs' stations, the same mission as the site's own file.
    let bare = Scenario { hover_layout_m: None, ..s };
    assert_eq!(ctrl.mission(&bare).unwrap(), s);
    assert_eq!(ctrl.mission(&s).unwrap(), s);
    let mut env = Env::new(ctrl.mission(&bare).unwrap(), Scheme::Proposed).unwrap();
    env.reset(4);
    let mut state = ControllerState::with_pose_command(s.rest_pose);
    run_slot(&ctrl, &mut state, &mut env, &mut NoHooks).unwrap();
    let record = run_slot(&ctrl, &mut state, &mut env, &mut NoHooks).unwrap();
    assert!(record.status_uav.iter().all(|st| *st == InferenceStatus::Ok), "{:?}", record.status_uav);
    // Another site's layout: refused, naming both.
    let mut other = site;
    other[0].x += 1.0;
    let moved = Scenario { hover_layout_m: Some(other), ..s };
    let e = ctrl.mission(&moved).unwrap_err();
    assert!(matches!(e, MissionError::StationsDiffer { blobs_m, scenario_m } if blobs_m == site && scenario_m == other));
    let text = e.to_string();
    assert!(text.contains(&format!("{:.3}", other[0].x)) && text.contains(&format!("{:.3}", site[0].x)), "{text}");
    assert!(ctrl.check_mission(&moved).is_err());
    // UAV blobs that carry different stations.
    let mut mixed = uav.clone();
    let mut shifted = arrays;
    shifted[1][2] += 2.0;
    mixed[2] = common::with_stations(&mixed[2], Some(shifted));
    let err = load(&mixed, &beam, &six).unwrap_err();
    assert_eq!((err.index, err.kind), (2, LoadErrorKind::StationsMismatch));
    // Blobs without stations (format 1, or a random set) still need the scenario's line.
    let (plain_uav, ..) = blob_set(UavLayout::Station);
    let without = load(&plain_uav, &beam, &six).unwrap();
    assert_eq!(without.stations_m(), None);
    assert!(matches!(without.mission(&bare), Err(MissionError::Scenario(e)) if e.key == "uav.hover_layout_m"));
    assert_eq!(without.mission(&s).unwrap(), s);
}
