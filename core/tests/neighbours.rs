//! Observation layout 3 (`UavLayout::Neighbours`): o_m carries the other UAVs' positions
//! relative to UAV m; its blobs carry their own fingerprint, the controller runs them on their
//! own layout and refuses a set that mixes layouts, naming them.
#![cfg(feature = "uav-neighbours")]
mod common;

use common::{blob_of, blob_set, load};
use sixdma_core::blob::{AgentKind, BlobError, Scheme};
use sixdma_core::controller::{InferenceStatus, LoadErrorKind, write_blob_error};
use sixdma_core::env::Env;
use sixdma_core::scenario::*;
use sixdma_core::slot::uav_observation_with_neighbours;

#[test]
fn layouts_have_their_own_versions_widths_and_fingerprints() {
    assert_eq!((UavLayout::Plain.version(), UavLayout::Neighbours.version()), (2, 3));
    assert_eq!(UavLayout::Plain.fingerprint(), FINGERPRINT);
    assert_ne!(FINGERPRINT_NEIGHBOURS, FINGERPRINT);
    assert_eq!(UavLayout::from_fingerprint(FINGERPRINT_NEIGHBOURS), Some(UavLayout::Neighbours));
    assert_eq!(UavLayout::from_fingerprint(sixdma_core::fingerprint(4, 5, 3)), None);
    assert_eq!(OBS_UAV_NEIGHBOURS, OBS_UAV + 3 * (UAVS - 1));
    assert_eq!(UavLayout::Neighbours.shapes()[0].inputs as usize, OBS_UAV_NEIGHBOURS);
}

#[test]
fn encoded_neighbours_are_the_relative_positions() {
    let scenario = Scenario::paper_default();
    let (_, scale) = scenario.position_normalisation();
    let mut env = Env::new(scenario, Scheme::Proposed).unwrap();
    for seed in [1u64, 2, 3] {
        env.reset(seed);
        for _ in 0..7 {
            let obs = env.observe();
            let p = *env.uav_positions_m();
            for m in 0..UAVS {
                let o = uav_observation_with_neighbours(&obs, m).unwrap();
                assert_eq!(o[..OBS_UAV], obs.uav[m], "o_m first, as layout 2 has it");
                let others: Vec<usize> = (0..UAVS).filter(|k| *k != m).collect();
                for (j, k) in others.iter().enumerate() {
                    let want = (p[*k] - p[m]) / scale;
                    for i in 0..3 {
                        let got = o[OBS_UAV + 3 * j + i];
                        assert!((got - want[i]).abs() < 1e-5, "seed {seed}, UAV {m}, neighbour {k}, axis {i}: {got} vs {}", want[i]);
                    }
                }
            }
            let a = sixdma_core::env::Layer2Action { uav: [[0.3, -0.2, 0.1, 0.8]; UAVS], beam: [0.1; ACT_BEAM] };
            env.step(&a).unwrap();
        }
    }
    assert!(uav_observation_with_neighbours(&env.observe(), UAVS).is_none());
}

#[test]
fn a_neighbours_set_runs_on_its_own_layout() {
    let (uav, beam, six) = blob_set(UavLayout::Neighbours);
    let ctrl = load(&uav, &beam, &six).unwrap();
    assert_eq!(ctrl.uav_layout(), UavLayout::Neighbours);
    assert_eq!(ctrl.fingerprint(), FINGERPRINT_NEIGHBOURS);
    let mut env = Env::new(Scenario::paper_default(), Scheme::Proposed).unwrap();
    env.reset(5);
    let obs = env.observe();
    for m in 0..UAVS {
        let via_observation = ctrl.infer_uav_in(m, &obs);
        assert_eq!(via_observation.status, InferenceStatus::Ok);
        let encoded = uav_observation_with_neighbours(&obs, m).unwrap();
        assert_eq!(via_observation, ctrl.infer_uav_neighbours(m, &encoded));
        // A layout-2 o_m is not what these actors take.
        assert_eq!(ctrl.infer_uav(m, &obs.uav[m]).status, InferenceStatus::Unavailable);
    }
    // A plain set still answers the layout-2 call, and refuses the layout-3 one.
    let (uav2, beam2, six2) = blob_set(UavLayout::Plain);
    let plain = load(&uav2, &beam2, &six2).unwrap();
    assert_eq!(plain.uav_layout(), UavLayout::Plain);
    assert_eq!(plain.infer_uav_in(1, &obs), plain.infer_uav(1, &obs.uav[1]));
    assert_eq!(plain.infer_uav_neighbours(1, &uav_observation_with_neighbours(&obs, 1).unwrap()).status, InferenceStatus::Unavailable);
}

#[test]
fn a_set_that_mixes_layouts_is_refused_naming_both() {
    let (mut uav, beam, six) = blob_set(UavLayout::Neighbours);
    uav[2] = blob_of(UavLayout::Plain, AgentKind::Uav, 2, &UavLayout::Plain.shapes(), 12);
    let err = load(&uav, &beam, &six).unwrap_err();
    assert_eq!((err.agent, err.index), (AgentKind::Uav, 2));
    assert_eq!(err.kind, LoadErrorKind::LayoutMismatch { expected: UavLayout::Neighbours, found: UavLayout::Plain });
    let text = err.to_string();
    assert!(text.contains("observation layout 2") && text.contains("layout 3"), "{text}");
    // The other blobs of a run carry its layout too: a plain beam blob beside neighbours UAVs.
    let (uav, _, six) = blob_set(UavLayout::Neighbours);
    let plain_beam = blob_of(UavLayout::Plain, AgentKind::Beam, 0, &HeadActor::SHAPES, 20);
    let err = load(&uav, &plain_beam, &six).unwrap_err();
    assert_eq!(err.agent, AgentKind::Beam);
    assert_eq!(err.kind, LoadErrorKind::LayoutMismatch { expected: UavLayout::Neighbours, found: UavLayout::Plain });
    // Neighbours blobs after a plain first UAV.
    let (mut uav, beam, six) = blob_set(UavLayout::Plain);
    uav[1] = blob_of(UavLayout::Neighbours, AgentKind::Uav, 1, &UavLayout::Neighbours.shapes(), 11);
    let err = load(&uav, &beam, &six).unwrap_err();
    assert_eq!(err.kind, LoadErrorKind::LayoutMismatch { expected: UavLayout::Plain, found: UavLayout::Neighbours });
    // A build without the layout (the firmware's) names it from the fingerprint.
    let mut text = String::new();
    write_blob_error(&mut text, &BlobError::FingerprintMismatch { expected: FINGERPRINT, found: FINGERPRINT_NEIGHBOURS }).unwrap();
    assert!(text.contains("observation layout 3") && text.contains("runs layout 2"), "{text}");
}
