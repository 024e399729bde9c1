//! Faults injected by seed (issue 14): each golden fault trace replays bit for bit, every
//! fault ends with 0 hard violations and the response docs/integration.md documents, counted;
//! a fault seed replays a run exactly and another seed moves the faults.
use firmware_sim::faults::FaultKind;
use firmware_sim::scheduler::{SimConfig, first_difference};
use firmware_sim::{GOLDEN_SEED, golden_fault_config, golden_fault_path, golden_fault_run, golden_trace, golden_weights, run_with_faults};
use sixdma_core::controller::InferenceMode;

#[test]
fn golden_fault_traces_replay_bit_for_bit() {
    for kind in FaultKind::GOLDEN {
        let path = golden_fault_path(kind);
        let expected = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e} (cargo xtask sim --bless)", path.display()));
        let actual = golden_fault_run(kind).unwrap().trace.unwrap();
        if let Some(d) = first_difference(&expected, &actual) {
            panic!("{}: {d}\n(if intended: cargo xtask sim --bless)", path.display());
        }
    }
}

#[test]
fn every_fault_has_zero_hard_violations_and_its_counted_response() {
    for kind in FaultKind::GOLDEN {
        let r = golden_fault_run(kind).unwrap();
        let (s, i) = (&r.summary, &r.injected);
        let name = kind.name();
        assert_eq!(s.hard_violations(), 0, "{name}");
        assert_eq!(r.env_hard_violations, 0, "{name}");
        let resp = &s.responses;
        match kind {
            FaultKind::TelemetryStale(k) => {
                assert_eq!((i.telemetry_slots, resp.dead_reckoned, resp.held), (k as u32, k as u32, 0), "{name}")
            }
            // 4 slots of dead reckoning, then held (hover) for the rest of the dropout.
            FaultKind::TelemetryDropout(k) => assert_eq!((i.telemetry_slots, resp.dead_reckoned, resp.held), (k as u32, 4, k as u32 - 4)),
            // Each displaced fix is refused and the UAV dead-reckoned: nothing else.
            FaultKind::TelemetryJump(k) => {
                assert_eq!((i.telemetry_jumps, resp.fixes_rejected, resp.dead_reckoned, resp.held), (k as u32, k as u32, 0, 0), "{name}")
            }
            FaultKind::CsiNan(k) | FaultKind::CsiInf(k) | FaultKind::CsiScale(k) => {
                assert_eq!((i.csi_rows, resp.csi_rows_repaired), (k as u32, k as u32), "{name}")
            }
            FaultKind::PoseStuck(k) | FaultKind::PoseSlip(k) => {
                assert_eq!((i.actuator_commands, resp.pose_mismatches), (k as u32, k as u32), "{name}")
            }
            // The onset and the recovery are reported, and a decision in the window had to
            // replace its pose to suit both the encoder and the last command (without that,
            // commanding the wrong reading broke the rotation and half-space limits).
            FaultKind::EncoderOffset(k) => {
                assert_eq!(i.encoder_slots, k as u32, "{name}");
                assert!(resp.pose_mismatches >= 2 && resp.poses_hedged >= 1, "{name}: {resp:?}");
            }
            FaultKind::BadBlob => {
                assert_eq!((i.bad_blobs, resp.safe_mode_slots), (1, 60));
                assert!(r.safe_mode.as_deref().unwrap().contains("CRC mismatch"), "{:?}", r.safe_mode);
                let t = r.trace.as_ref().unwrap();
                assert!(t.starts_with("# sixdma-trace v1 numeric=none scheme=none") && t.contains("iu=ssss ib=s"));
            }
        }
    }
}

/// Dead reckoning on the controller's own commands is exact in the simulation (so a refused
/// jump costs nothing), and a repaired CSI row is the channel the device would have computed: these faults leave every command and
/// outcome of the clean golden run unchanged; only the `in=` field and the counts differ.
#[test]
fn exact_responses_leave_the_clean_run_unchanged() {
    let clean = golden_trace(InferenceMode::F32).unwrap();
    let strip = |t: &str| -> Vec<String> {
        t.lines().filter(|l| l.starts_with("k=")).map(|l| l.split(" in=").next().unwrap().to_string()).collect()
    };
    for kind in
        [FaultKind::TelemetryStale(3), FaultKind::TelemetryJump(3), FaultKind::CsiNan(5), FaultKind::CsiInf(5), FaultKind::CsiScale(5)]
    {
        let faulted = golden_fault_run(kind).unwrap().trace.unwrap();
        assert_ne!(faulted, clean, "{}", kind.name());
        assert_eq!(strip(&faulted), strip(&clean), "{}", kind.name());
    }
    // Longer than the dead-reckoning limit: the UAV hovers, the run differs.
    let held = golden_fault_run(FaultKind::TelemetryDropout(8)).unwrap().trace.unwrap();
    assert_ne!(strip(&held), strip(&clean));
}

#[test]
fn a_fault_seed_replays_and_another_moves_the_faults() {
    let mode = InferenceMode::F32;
    let w = golden_weights(mode);
    let kinds = vec![FaultKind::TelemetryDropout(6), FaultKind::CsiNan(4), FaultKind::PoseSlip(2)];
    let run = |fault_seed| {
        let config = SimConfig { fault_kinds: kinds.clone(), fault_seed, episodes: 3, ..SimConfig::new(GOLDEN_SEED) };
        run_with_faults(&w, mode, &config).unwrap()
    };
    let (a, b, c) = (run(3), run(3), run(4));
    assert_eq!(a.trace, b.trace);
    assert_ne!(a.trace, c.trace);
    for r in [&a, &c] {
        assert_eq!(r.summary.hard_violations(), 0);
        assert!(r.summary.responses.held > 0 && r.summary.responses.csi_rows_repaired > 0 && r.summary.responses.pose_mismatches > 0);
    }
    // The golden configuration itself is the one the files were blessed with.
    assert_eq!(golden_fault_config(FaultKind::BadBlob).fault_seed, firmware_sim::GOLDEN_FAULT_SEED);
}

#[test]
fn fault_specs_parse_and_bad_ones_are_refused() {
    for kind in FaultKind::GOLDEN {
        assert_eq!(FaultKind::parse(&kind.name()), Ok(kind));
    }
    for bad in ["telemetry-stale", "telemetry-stale:0", "csi-nan:x", "gremlins:3"] {
        assert!(FaultKind::parse(bad).is_err(), "{bad}");
    }
}
