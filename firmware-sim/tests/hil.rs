//! Hardware in the loop through the in-process loopback (the device's responder behind the
//! same frames; `cargo xtask hil` runs the image itself on QEMU): every decision crosses the
//! wire, and the trace must be the scheduler's own, bit for bit.
use firmware_sim::campaign::Campaign;
use firmware_sim::faults::FaultKind;
use firmware_sim::hil::{self, Device, Loopback};
use firmware_sim::scheduler::{self, SimConfig};
use firmware_sim::weights::WeightSet;
use sixdma_core::beam_head::BeamHead;
use sixdma_core::blob::Scheme;
use sixdma_core::controller::InferenceMode;
use sixdma_core::mlp::Numeric;

fn same_over_the_wire(weights: &WeightSet, mode: InferenceMode, config: &SimConfig, malformed: bool) {
    let ctrl = weights.controller(mode).unwrap();
    let host = scheduler::run(&ctrl, config).unwrap();
    let mut device = Device::connect(Loopback::new(Some(&ctrl), mode == InferenceMode::Fixed)).unwrap();
    if malformed {
        let set = device.request(&sixdma_core::wire::HostMessage::Mission(config.scenario)).unwrap();
        assert!(matches!(set, sixdma_core::wire::DeviceMessage::MissionSet(_)), "{set:?}");
        assert_eq!(hil::refuse_malformed(&mut device, &config.scenario).unwrap(), 12);
    }
    let wired = hil::run(&mut device, Some(&ctrl), config).unwrap();
    let host_trace = host.trace.unwrap();
    assert_eq!(scheduler::first_difference(&host_trace, &wired.trace), None);
    assert_eq!(host.episode_hashes, wired.episode_hashes);
    assert_eq!(wired.slots.len(), host.slot_costs.len());
    assert!(wired.slots.iter().zip(&host.slot_costs).all(|(w, h)| w.cost == h.1), "the cost model reads the same records");
}

#[test]
fn random_weights_play_the_same_over_the_wire_in_both_numerics() {
    for (mode, storage) in [(InferenceMode::F32, Numeric::F32), (InferenceMode::Fixed, Numeric::Q16_16)] {
        let w = WeightSet::random(42, storage, Scheme::Proposed);
        same_over_the_wire(&w, mode, &SimConfig { episodes: 2, ..SimConfig::new(42) }, mode == InferenceMode::F32);
    }
}

#[test]
fn faults_and_traffic_play_the_same_over_the_wire() {
    let w = WeightSet::random_stations(7, Numeric::F32, Scheme::Proposed, BeamHead::Structured);
    let mut config = SimConfig {
        fault_kinds: vec![FaultKind::TelemetryJump(3), FaultKind::CsiNan(5), FaultKind::PoseSlip(2), FaultKind::EncoderOffset(12)],
        fault_seed: 3,
        ..SimConfig::new(5)
    };
    config.scenario.uav_window_slots = config.scenario.traffic_windows();
    same_over_the_wire(&w, InferenceMode::F32, &config, false);
}

#[test]
fn campaign_episodes_play_the_same_over_the_wire() {
    // Each episode's instance (plant seed, targets, who is in the system when) and its drawn
    // schedule, on one weight set: the wire must not change what the controller does.
    let w = WeightSet::random_with_head(11, Numeric::F32, Scheme::Proposed, BeamHead::Structured);
    let mut c = Campaign::new(1, 24);
    c.presence = true;
    for index in 0..6 {
        let ep = c.episode(index);
        let config = SimConfig { scenario: ep.scenario(&c.scenario), fault_schedule: ep.schedule.clone(), ..SimConfig::new(ep.plant_seed) };
        if ep.schedule.iter().any(|f| f.kind == FaultKind::BadBlob) {
            continue;
        }
        same_over_the_wire(&w, InferenceMode::F32, &config, false);
    }
}

#[test]
fn a_device_in_safe_mode_is_refused_by_a_host_that_is_not() {
    let w = WeightSet::random(42, Numeric::F32, Scheme::Proposed);
    let ctrl = w.controller(InferenceMode::F32).unwrap();
    let mut device = Device::connect(Loopback::<InferenceMode>::new(None, false)).unwrap();
    let e = hil::run(&mut device, Some(&ctrl), &SimConfig::new(1)).unwrap_err();
    assert!(e.contains("safe mode"), "{e}");
    let mut config = SimConfig::new(1);
    config.fault_kinds = vec![FaultKind::BadBlob];
    let mut device = Device::connect(Loopback::new(Some(&ctrl), false)).unwrap();
    assert!(hil::run(&mut device, Some(&ctrl), &config).unwrap_err().contains("bad-blob"));
}

#[test]
fn lost_late_and_duplicated_frames_break_no_hard_constraint() {
    use firmware_sim::hil::{LinkFault, LinkFaultKind};
    use rand_core::RngCore;
    use sixdma_core::rng::SplitMix64;
    // Campaign episodes' instances and sensor faults (the open encoder-offset family left
    // out: docs/campaigns.md), each with 1 to 4 link faults drawn from its index.
    let w = WeightSet::random_with_head(3, Numeric::F32, Scheme::Proposed, BeamHead::Structured);
    let ctrl = w.controller(InferenceMode::F32).unwrap();
    let mut c = Campaign::new(1, 77);
    c.presence = true;
    let (mut slots_hit, mut hard) = (0, 0);
    for index in 0..60 {
        let ep = c.episode(index);
        let schedule: Vec<_> =
            ep.schedule.iter().filter(|f| !matches!(f.kind, FaultKind::EncoderOffset(_) | FaultKind::BadBlob)).copied().collect();
        let config = SimConfig { scenario: ep.scenario(&c.scenario), fault_schedule: schedule, ..SimConfig::new(ep.plant_seed) };
        let mut rng = SplitMix64::new(0x11AC ^ index as u64);
        let link: Vec<LinkFault> = (0..1 + rng.next_u64() % 4)
            .map(|_| LinkFault {
                kind: [LinkFaultKind::Drop, LinkFaultKind::Late, LinkFaultKind::Duplicate][(rng.next_u64() % 3) as usize],
                slot: (rng.next_u64() % config.scenario.slots as u64) as usize,
            })
            .collect();
        let mut device = Device::connect(Loopback::new(Some(&ctrl), false)).unwrap();
        let r = hil::run_with_link_faults(&mut device, Some(&ctrl), &config, &link).unwrap();
        slots_hit += r.link_faults;
        hard += r.summary.hard_violations();
        // The same faults replay bit for bit.
        let mut again = Device::connect(Loopback::new(Some(&ctrl), false)).unwrap();
        assert_eq!(hil::run_with_link_faults(&mut again, Some(&ctrl), &config, &link).unwrap().episode_hashes, r.episode_hashes);
    }
    assert!(slots_hit >= 60, "{slots_hit}");
    assert_eq!(hard, 0);
}

#[test]
fn a_site_controller_refuses_a_mission_without_its_stations() {
    let w = WeightSet::random_stations(5, Numeric::F32, Scheme::Proposed, BeamHead::Structured);
    let ctrl = w.controller(InferenceMode::F32).unwrap();
    let mut config = SimConfig::new(1);
    config.scenario.hover_layout_m = None;
    let e = scheduler::run(&ctrl, &config).unwrap_err().to_string();
    assert!(e.contains("uav.hover_layout_m"), "{e}");
    // Over the wire: the mission frame is refused, and nothing else changes.
    let mut device = Device::connect(Loopback::new(Some(&ctrl), false)).unwrap();
    let reply = device.request(&sixdma_core::wire::HostMessage::Mission(config.scenario)).unwrap();
    assert!(
        matches!(reply, sixdma_core::wire::DeviceMessage::Refused(r) if r.error == sixdma_core::wire::WireError::BadScenario),
        "{reply:?}"
    );
    // With the stations, the same controller plays.
    assert!(scheduler::run(&ctrl, &SimConfig::new(1)).is_ok());
}
