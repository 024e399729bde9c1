//! The simulated controller: zero hard violations over many seeds in both numerics, NaN
//! inputs and outputs going to the shield's safe actions, the controller's split path equal to
//! `Env::step`, determinism, the cost model and the latency table.
use firmware_sim::cost::{CostModel, Timing};
use firmware_sim::scheduler::{self, Faults, SimConfig};
use firmware_sim::weights::{AlignedBlob, WeightSet, encode_blob};
use firmware_sim::{native_storage, report};
use sixdma_core::blob::{AgentKind, Scheme};
use sixdma_core::controller::{Controller, ControllerState, InferenceMode, InferenceStatus, NoHooks, Stage, WeightBlobs};
use sixdma_core::env::Env;
use sixdma_core::mlp::Numeric;
use sixdma_core::scenario::{BeamActor, Scenario, UAVS};
use sixdma_core::shield::ShieldReport;
use sixdma_core::sim::run_slot;

const MODES: [InferenceMode; 2] = [InferenceMode::F32, InferenceMode::Fixed];

fn weights(seed: u64, mode: InferenceMode) -> WeightSet {
    WeightSet::random(seed, native_storage(mode), Scheme::Proposed)
}

#[test]
fn random_weights_never_break_a_hard_constraint_over_many_seeds() {
    let mut misses = 0;
    for mode in MODES {
        for seed in 0..24u64 {
            let w = weights(1000 + seed, mode);
            let ctrl = w.controller(mode).unwrap();
            assert!(ctrl.weights_aligned());
            let config = SimConfig { keep_trace: false, ..SimConfig::new(seed) };
            let r = scheduler::run(&ctrl, &config).unwrap();
            let s = &r.summary;
            assert_eq!(s.slots, 60);
            assert_eq!(s.hard_violations(), 0, "{mode:?} seed {seed}: {s:?}");
            assert_eq!(r.env_hard_violations, 0, "{mode:?} seed {seed}: plant's count");
            // The audit and the plant agree on arrivals.
            assert_eq!(s.destination_misses, r.env_destination_misses, "{mode:?} seed {seed}");
            misses += s.destination_misses;
            assert_eq!(s.inference_fallbacks, 0);
            assert!(s.mean_sum_rate_bps_hz().is_finite() && s.mean_sum_rate_bps_hz() > 0.0);
        }
    }
    // The destination rule brings every UAV home. (Before the pose shield kept a 1 cm
    // clearance, (f32, seed 18) left UAV 0 on the surface plane and it hovered to the end.)
    assert_eq!(misses, 0, "{misses} destination misses in 48 episodes");
}

#[test]
fn every_scheme_runs_clean() {
    for scheme in Scheme::ALL {
        let w = WeightSet::random(7, Numeric::F32, scheme);
        let ctrl = w.controller(InferenceMode::F32).unwrap();
        assert_eq!(ctrl.scheme(), scheme);
        let r = scheduler::run(&ctrl, &SimConfig { episodes: 3, keep_trace: false, ..SimConfig::new(5) }).unwrap();
        assert_eq!(r.summary.hard_violations() + r.env_hard_violations, 0, "{scheme:?}");
    }
}

fn all_slots() -> Vec<usize> {
    (0..60).collect()
}

#[test]
fn nan_observations_and_outputs_get_the_shields_safe_actions() {
    for mode in MODES {
        let w = weights(42, mode);
        let ctrl = w.controller(mode).unwrap();
        for (name, faults) in [
            ("observation", Faults { nan_observation_slots: all_slots(), nan_sixdma_observation_slots: all_slots(), ..Faults::default() }),
            ("output", Faults { nan_action_slots: all_slots(), nan_sixdma_action_slots: all_slots(), ..Faults::default() }),
        ] {
            let mut env = Env::new(Scenario::paper_default(), ctrl.scheme()).unwrap();
            env.reset(42);
            let rest = *env.pose();
            let mut hooks = FaultHooks(&faults);
            let mut hovered = 0;
            let mut state = ControllerState::new();
            while !env.done() {
                let positions = *env.uav_positions_m();
                let rec = run_slot(&ctrl, &mut state, &mut env, &mut hooks).unwrap();
                let expected = if name == "observation" { InferenceStatus::NonFiniteInput } else { InferenceStatus::NonFiniteOutput };
                // An agent a slot with a pose decision sheds reuses the refused (NaN) last action.
                let refused = |s: &InferenceStatus| *s == expected || *s == InferenceStatus::OverBudget;
                assert!(rec.status_uav.iter().all(refused) && refused(&rec.status_beam), "{name} {rec:?}");
                // Beams: MRT fallback at P_max/M each.
                let sb = rec.command.shield_beam;
                assert!(sb.has(ShieldReport::NON_FINITE_INPUT) && sb.has(ShieldReport::FALLBACK), "{name} slot {}", rec.slot);
                assert!(rec.outcome.metrics.tx_power_w <= env.scenario().limits.tx_power_w_max);
                assert!(rec.outcome.metrics.tx_power_w > 0.9 * env.scenario().limits.tx_power_w_max, "MRT uses the power");
                // 6DMA: keep the pose (the rest pose, every time).
                if let Some(six) = &rec.sixdma {
                    assert_eq!(six.status, expected);
                    assert!(six.command.shield.has(ShieldReport::FALLBACK));
                    assert_eq!(six.command.pose, rest);
                }
                // UAVs: hover, unless the destination rule (not the agent) flies them home.
                if rec.command.shield_uav.has(ShieldReport::NON_FINITE_INPUT) {
                    hovered += 1;
                    let moved = rec.next_positions_m.iter().zip(positions.iter()).filter(|(a, b)| a != b).count();
                    assert!(moved < UAVS, "someone hovered in slot {}", rec.slot);
                }
                assert_eq!(rec.hard_violations(), 0, "{name} slot {}", rec.slot);
            }
            assert!(hovered > 30, "{name}: UAVs hovered in only {hovered} slots");
            assert_eq!(env.metrics().hard_violations(), 0);
        }
    }
}

struct FaultHooks<'f>(&'f Faults);
impl sixdma_core::controller::SlotHooks for FaultHooks<'_> {
    fn tap(&mut self, slot: usize, tap: sixdma_core::controller::Tap<'_>) {
        use sixdma_core::controller::Tap;
        let f = self.0;
        let nan = |xs: &mut [f32]| xs.iter_mut().for_each(|x| *x = f32::NAN);
        match tap {
            Tap::SixDmaObservation(o) if f.nan_sixdma_observation_slots.contains(&slot) => nan(o),
            Tap::SixDmaAction(a) if f.nan_sixdma_action_slots.contains(&slot) => nan(a),
            Tap::Observation(o) if f.nan_observation_slots.contains(&slot) => {
                nan(o.uav.as_flattened_mut());
                nan(&mut o.beam);
            }
            Tap::Layer2Action(a) if f.nan_action_slots.contains(&slot) => {
                nan(a.uav.as_flattened_mut());
                nan(&mut a.beam);
            }
            _ => {}
        }
    }
}

#[test]
fn scheduler_fault_injection_keeps_the_run_clean() {
    let w = weights(3, InferenceMode::Fixed);
    let ctrl = w.controller(InferenceMode::Fixed).unwrap();
    // Slots without a pose decision (T_r = 10), where every agent runs.
    let faults = Faults { nan_observation_slots: vec![1, 5, 17], nan_action_slots: vec![3, 11, 59], ..Faults::default() };
    let r = scheduler::run(&ctrl, &SimConfig { faults, ..SimConfig::new(9) }).unwrap();
    assert_eq!(r.summary.hard_violations() + r.env_hard_violations, 0);
    // Five actors refused in each of the six faulted slots (the 6DMA agent's taps are clean).
    assert_eq!(r.summary.inference_fallbacks, 6 * 5);
    let trace = r.trace.unwrap();
    assert!(trace.lines().nth(2).unwrap().contains(" iu=iiii ib=i"), "slot 1 refused its inputs");
    assert!(trace.lines().nth(4).unwrap().contains(" iu=oooo ib=o"), "slot 3 refused its outputs");
}

/// Weights that overflow inside the network: layer 1 saturates to f32::MAX·64 = inf, the
/// alternating output layer then sums +inf and −inf to NaN. The actor's own NaN must reach
/// the shield as a refused output.
#[test]
fn a_network_that_outputs_nan_gets_the_safe_beams() {
    let mut w = weights(42, InferenceMode::F32);
    let shapes = BeamActor::SHAPES;
    let mut words: Vec<f32> = Vec::new();
    for (l, s) in shapes.iter().enumerate() {
        let (i, o) = (s.inputs as usize, s.outputs as usize);
        for r in 0..o {
            for c in 0..i {
                words.push(match l {
                    0 => 0.0,
                    1 => 3e38,
                    _ => {
                        if (c + r) % 2 == 0 {
                            3e38
                        } else {
                            -3e38
                        }
                    }
                });
            }
        }
        words.extend(std::iter::repeat_n(if l == 0 { 3e38 } else { 0.0 }, o));
    }
    let bytes: Vec<u8> = words.iter().flat_map(|x| x.to_le_bytes()).collect();
    w.blobs[UAVS] = AlignedBlob::from_bytes(&encode_blob(AgentKind::Beam, 0, Scheme::Proposed, Numeric::F32, &shapes, &bytes));
    let ctrl = w.controller(InferenceMode::F32).unwrap();
    let mut env = Env::new(Scenario::paper_default(), Scheme::Proposed).unwrap();
    env.reset(1);
    // Slot 1, whose agents all run (slot 0 has a pose decision and may shed the beam agent).
    let mut state = ControllerState::new();
    run_slot(&ctrl, &mut state, &mut env, &mut NoHooks).unwrap();
    let rec = run_slot(&ctrl, &mut state, &mut env, &mut NoHooks).unwrap();
    assert_eq!(rec.slot, 1);
    assert_eq!(rec.status_beam, InferenceStatus::NonFiniteOutput);
    assert!(rec.action.beam.iter().all(|x| x.is_nan()));
    assert!(rec.command.shield_beam.has(ShieldReport::FALLBACK));
    assert_eq!(rec.hard_violations(), 0);
    assert_eq!(rec.status_uav, [InferenceStatus::Ok; UAVS]);
}

/// The controller's split path (shield and sensing guard on the controller, `step_commanded` on
/// the plant) plays exactly the trajectory of `Env`'s own shield plus the controller's sensing
/// guard with the same actor outputs; with random weights the guard does fire.
#[test]
fn split_controller_path_equals_env_step() {
    use sixdma_core::controller::guard_command_sensing;
    for mode in MODES {
        let mut guarded = 0;
        let w = weights(11, mode);
        let ctrl = w.controller(mode).unwrap();
        let mut a = Env::new(Scenario::paper_default(), ctrl.scheme()).unwrap();
        let mut b = a.clone();
        a.reset(77);
        b.reset(77);
        let mut state = ControllerState::new();
        while !a.done() {
            let rec = run_slot(&ctrl, &mut state, &mut a, &mut NoHooks).unwrap();
            if let Some(six) = &rec.sixdma {
                let out = b.act_sixdma(&six.action).unwrap();
                assert_eq!(out.pose, six.command.pose);
            }
            let mut command = b.shield_layer2(&rec.action);
            let (hu, ht) = b.channels();
            guard_command_sensing(b.scenario(), &mut command, &hu, &ht, None);
            guarded += command.shield_beam.has(ShieldReport::SENSING_GUARDED) as u32;
            let out = b.step_commanded(&command).unwrap();
            assert_eq!(out, rec.outcome, "{mode:?} slot {}", rec.slot);
        }
        assert!(guarded > 0, "{mode:?}: the sensing guard never fired");
        assert_eq!(a.trace_hash(), b.trace_hash());
        assert_eq!(a.metrics(), b.metrics());
    }
}

#[test]
fn runs_are_deterministic_and_seeds_matter() {
    let w = weights(5, InferenceMode::F32);
    let ctrl = w.controller(InferenceMode::F32).unwrap();
    let run = |seed| scheduler::run(&ctrl, &SimConfig { episodes: 2, ..SimConfig::new(seed) }).unwrap();
    let (x, y, z) = (run(1), run(1), run(2));
    assert_eq!(x.trace, y.trace);
    assert_eq!(x.episode_hashes, y.episode_hashes);
    assert_eq!(x.budget, y.budget, "the cost model sees the same slots");
    assert_ne!(x.episode_hashes[0], z.episode_hashes[0]);
    assert_eq!(x.episode_hashes[1], z.episode_hashes[0], "episode e uses seed + e");
    // f32 and fixed take different paths through the same weights' values.
    let wq = weights(5, InferenceMode::Fixed);
    let q = scheduler::run(&wq.controller(InferenceMode::Fixed).unwrap(), &SimConfig::new(1)).unwrap();
    assert_ne!(q.episode_hashes[0], x.episode_hashes[0]);
}

#[test]
fn cost_model_prices_what_ran_and_the_budget_decides() {
    let w = weights(42, InferenceMode::F32);
    let ctrl = w.controller(InferenceMode::F32).unwrap();
    let r = scheduler::run(&ctrl, &SimConfig::new(42)).unwrap();
    let costs: Vec<_> = r.slot_costs.iter().map(|(_, c)| *c).collect();
    assert_eq!(costs.len(), 60);
    let m = CostModel::CORTEX_M4F;
    // 10 → h → h → 4: the M4 kernel covers h·8 + h·h + 4·h MACs, the 2-input tails of the
    // first layer (h·2) are the rest.
    let h = sixdma_core::scenario::UAV_ACTOR_HIDDEN as u64;
    let kernel_macs = h * 8 + h * h + 4 * h;
    let uav = (kernel_macs * m.milli_insn_per_mac[0][0] as u64 + h * 2 * m.milli_insn_per_mac_f32_rest as u64).div_ceil(1000)
        + (2 * h + 4) * m.insn_per_neuron[0] as u64
        + 10 * m.insn_per_input[0] as u64
        + 4 * m.insn_per_tanhf as u64
        + m.insn_per_actor[0] as u64;
    for (k, c) in costs.iter().enumerate() {
        assert_eq!(c.insn[Stage::UavAgent(0).index()], uav);
        // The 6DMA agent is priced exactly in its slots (T_r = 10).
        assert_eq!(c.insn[Stage::SixDmaAgent.index()] > 0, k % 10 == 0, "slot {k}");
        assert_eq!(c.insn[Stage::Plant.index()], 0, "the plant is not flight code");
    }
    assert_eq!(r.budget.controller_insn_max, costs.iter().map(|c| c.controller_insn()).max().unwrap());
    // A 168 MHz M4F at CPI 1.5 (the default) fits 10 % of 10 ms in every slot (the allowance:
    // a slot with a pose decision sheds agents); at half the clock it does not; a 480 MHz part
    // at CPI 1 fits with room.
    assert_eq!(r.budget.overruns, 0, "max {} insn", r.budget.controller_insn_max);
    let budget = Timing::default().budget_insn();
    assert!(costs.iter().all(|c| c.controller_insn() <= budget));
    let slow = Timing { cpu_hz: 84e6, ..Timing::default() };
    let r_slow = scheduler::run(&ctrl, &SimConfig { timing: slow, ..SimConfig::new(42) }).unwrap();
    assert!(r_slow.budget.overruns > 0);
    let fast = Timing { cpu_hz: 480e6, cycles_per_insn: 1.0, ..Timing::default() };
    let r_fast = scheduler::run(&ctrl, &SimConfig { timing: fast, ..SimConfig::new(42) }).unwrap();
    assert_eq!(r_fast.budget.overruns, 0, "max {} insn", r_fast.budget.controller_insn_max);
    // Converted storage (Q16.16 words in the f32 pass) costs more.
    let wq = weights(42, InferenceMode::Fixed);
    let r_conv = scheduler::run(&wq.controller(InferenceMode::F32).unwrap(), &SimConfig::new(42)).unwrap();
    assert!(r_conv.budget.controller_insn_max > 4 * r.budget.controller_insn_max / 2);
}

#[test]
fn latency_table_has_every_agent() {
    let w = weights(42, InferenceMode::F32);
    let ctrl = w.controller(InferenceMode::F32).unwrap();
    let r = scheduler::run(&ctrl, &SimConfig { episodes: 2, measure_latency: true, ..SimConfig::new(42) }).unwrap();
    let wall = r.wall.as_ref().unwrap();
    let rows = report::latency_rows(wall);
    let names: Vec<&str> = rows.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(&names[..6], ["UAV agent 1", "UAV agent 2", "UAV agent 3", "UAV agent 4", "Beamforming agent", "6DMA agent"]);
    // Each agent's samples: the slots it ran in (the trace's `b`: shed by the slot's budget).
    let trace = r.trace.as_ref().unwrap();
    let ran = |agent: usize| {
        trace
            .lines()
            .filter_map(|l| {
                l.split(' ').find_map(|f| f.strip_prefix("iu=")).map(|iu| format!("{iu}{}", l.split(" ib=").nth(1).map_or("", |b| &b[..1])))
            })
            .filter(|codes| codes.as_bytes()[agent] != b'b')
            .count()
    };
    for (i, (name, s)) in rows.iter().enumerate() {
        let expected = if name.contains("6DMA") {
            12
        } else if i <= UAVS {
            ran(i)
        } else {
            120
        };
        assert_eq!(s.samples, expected, "{name}");
        assert!(s.latency_us_avg > 0.0 && s.latency_us_avg <= s.latency_us_max && s.latency_us_p99 <= s.latency_us_max, "{name}: {s:?}");
    }
    assert_eq!(wall.controller_ns_per_slot.len(), 120);
    let text = report::render(&r, &SimConfig::new(42).timing, "header");
    assert!(text.contains("latency_us_p99") && text.contains("Beamforming agent") && text.contains("hard violations total: 0"));
}

#[test]
fn nearest_rank_p99() {
    let ns: Vec<u64> = (1..=200).map(|i| i * 1000).collect();
    let s = report::stats(&ns).unwrap();
    assert_eq!(s.latency_us_p99, 198.0);
    assert_eq!(s.latency_us_max, 200.0);
    assert_eq!(s.latency_us_avg, 100.5);
    assert!(report::stats(&[]).is_none());
}

#[test]
fn controller_refuses_blobs_in_the_wrong_slot() {
    let w = weights(1, InferenceMode::F32);
    let b = w.blobs();
    let swapped = WeightBlobs { uav: [b.uav[1], b.uav[0], b.uav[2], b.uav[3]], ..b };
    let e = Controller::load(&swapped, InferenceMode::F32).unwrap_err();
    assert_eq!((e.agent, e.index), (AgentKind::Uav, 0));
    assert!(e.to_string().contains("another agent"), "{e}");
    let misplaced = WeightBlobs { beam: b.sixdma, ..b };
    assert_eq!(Controller::load(&misplaced, InferenceMode::F32).unwrap_err().agent, AgentKind::Beam);
}

/// A shared UAV actor: one blob (agent index 255) in every UAV slot, byte-identical files, the
/// same slice borrowed M times (as the firmware embeds it); each UAV's action is the shared
/// actor's on its own observation. A shared blob is still refused in the beam or 6DMA slot.
#[test]
fn a_shared_uav_blob_drives_every_uav_slot() {
    use sixdma_core::beam_head::BeamHead;
    use sixdma_core::blob::SHARED_UAV_INDEX;
    use sixdma_core::mlp::Numeric;
    let w = firmware_sim::weights::WeightSet::random_shared_uav(3, Numeric::F32, Scheme::Proposed, BeamHead::Structured);
    let b = w.blobs();
    assert!(b.uav.iter().all(|u| *u == b.uav[0]));
    assert_eq!(sixdma_core::blob::decode(b.uav[0]).unwrap().agent_index, SHARED_UAV_INDEX);
    let one = WeightBlobs { uav: [b.uav[0]; UAVS], ..b };
    let ctrl = Controller::load(&one, InferenceMode::F32).unwrap();
    let mut env = Env::new(Scenario::paper_default(), ctrl.scheme()).unwrap();
    env.reset(9);
    let obs = env.observe();
    let own = ctrl.infer_uav_in(0, &obs).action;
    for m in 1..UAVS {
        let mut swapped = obs;
        swapped.uav.swap(0, m);
        assert_eq!(ctrl.infer_uav_in(m, &swapped).action, own, "UAV {m} runs the same actor");
    }
    let mut state = ControllerState::new();
    while !env.done() {
        assert_eq!(run_slot(&ctrl, &mut state, &mut env, &mut NoHooks).unwrap().hard_violations(), 0);
    }
    let wrong = WeightBlobs { beam: b.uav[0], ..one };
    assert_eq!(Controller::load(&wrong, InferenceMode::F32).unwrap_err().agent, AgentKind::Beam);
}

/// Random weights of the main job's kind (`export-random --uav-stations`): layout 4 on every
/// blob, one shared UAV actor; the controller runs them on the stations layout, and a set whose
/// 6DMA blob is layout 2's is refused.
#[test]
fn random_station_weights_are_the_main_jobs_kind_of_set() {
    use sixdma_core::beam_head::BeamHead;
    use sixdma_core::blob::SHARED_UAV_INDEX;
    use sixdma_core::mlp::Numeric;
    use sixdma_core::scenario::UavLayout;
    let w = firmware_sim::weights::WeightSet::random_stations(3, Numeric::F32, Scheme::Proposed, BeamHead::Structured);
    let b = w.blobs();
    for blob in b.uav.iter().chain([&b.beam, &b.sixdma]) {
        assert_eq!(sixdma_core::blob::decode(blob).unwrap().fingerprint, UavLayout::Station.fingerprint());
    }
    assert_eq!(sixdma_core::blob::decode(b.uav[0]).unwrap().agent_index, SHARED_UAV_INDEX);
    let ctrl = w.controller(InferenceMode::F32).unwrap();
    assert_eq!(ctrl.uav_layout(), UavLayout::Station);
    let r = scheduler::run(&ctrl, &SimConfig { keep_trace: false, ..SimConfig::new(4) }).unwrap();
    assert_eq!(r.summary.hard_violations() + r.env_hard_violations, 0);
    let plain = firmware_sim::weights::WeightSet::random_shared_uav(3, Numeric::F32, Scheme::Proposed, BeamHead::Structured);
    let mixed = WeightBlobs { sixdma: plain.blobs().sixdma, ..b };
    assert_eq!(Controller::load(&mixed, InferenceMode::F32).unwrap_err().agent, AgentKind::SixDma);
}

/// The structured beam head in the simulated controller: loaded from its own blob shapes, run
/// clean in both passes, NaN parameters sent to the shield's fallback, and priced with its
/// closed form on top of a smaller actor.
#[test]
fn structured_beam_head_runs_clean_in_both_passes() {
    use sixdma_core::beam_head::{BeamHead, HEAD_PARAMS};
    use sixdma_core::scenario::OBS_BEAM;
    for mode in MODES {
        for seed in 0..6u64 {
            let w = WeightSet::random_with_head(500 + seed, native_storage(mode), Scheme::Proposed, BeamHead::Structured);
            let ctrl = w.controller(mode).unwrap();
            assert_eq!(ctrl.beam_head(), BeamHead::Structured);
            let r = scheduler::run(&ctrl, &SimConfig { keep_trace: false, ..SimConfig::new(seed) }).unwrap();
            let s = &r.summary;
            assert_eq!(s.hard_violations() + r.env_hard_violations, 0, "{mode:?} seed {seed}: {s:?}");
            assert_eq!(s.inference_fallbacks, 0, "{mode:?} seed {seed}");
            assert!(s.mean_sum_rate_bps_hz() > 0.0);
            // Bit for bit again.
            let again = scheduler::run(&ctrl, &SimConfig { keep_trace: false, ..SimConfig::new(seed) }).unwrap();
            assert_eq!(r.episode_hashes, again.episode_hashes);
        }
    }
    // A refused observation: NaN beams, which the shield replaces by MRT.
    let w = WeightSet::random_with_head(3, Numeric::F32, Scheme::Proposed, BeamHead::Structured);
    let ctrl = w.controller(InferenceMode::F32).unwrap();
    let bad = ctrl.infer_beam(&[f32::NAN; OBS_BEAM]);
    assert_eq!(bad.status, InferenceStatus::NonFiniteInput);
    assert!(bad.action.iter().all(|x| x.is_nan()));
    // The cost model prices the head: fewer MACs than the direct actor, plus the closed form.
    let model = CostModel::CORTEX_M4F;
    let direct = WeightSet::random(3, Numeric::F32, Scheme::Proposed);
    let ctrl_d = direct.controller(InferenceMode::F32).unwrap();
    let config = SimConfig { keep_trace: false, ..SimConfig::new(1) };
    let (rs, rd) = (scheduler::run(&ctrl, &config).unwrap(), scheduler::run(&ctrl_d, &config).unwrap());
    let beam = |r: &scheduler::RunResult| r.slot_costs[0].1.insn[Stage::BeamAgent.index()];
    let macs_saved =
        ((BeamActor::SHAPES[2].outputs as u64 - HEAD_PARAMS as u64) * 64 * model.milli_insn_per_mac[0][0] as u64).div_ceil(1000);
    assert!(beam(&rs) + macs_saved > beam(&rd), "the closed form is priced");
    assert!(beam(&rs) >= model.insn_structured_head as u64);
}

#[test]
fn the_head_search_takes_what_the_slot_has_left() {
    use firmware_sim::faults::FaultKind;
    use sixdma_core::beam_head::BeamHead;
    // A site controller (structured head, stations) while UAVs come and go, with and without
    // faults that load the shield (a second plane, disputed fixes).
    let w = WeightSet::random_stations(7, Numeric::F32, Scheme::Proposed, BeamHead::Structured);
    let ctrl = w.controller(InferenceMode::F32).unwrap();
    let mut scenario = Scenario::paper_default();
    scenario.uav_window_slots = scenario.traffic_windows();
    let config = |cpu_hz: f64, faults: Vec<FaultKind>| SimConfig {
        scenario,
        timing: Timing { cpu_hz, ..Timing::default() },
        fault_kinds: faults,
        fault_seed: 3,
        keep_trace: false,
        episodes: 2,
        ..SimConfig::new(42)
    };
    let layer2_shield = |r: &scheduler::RunResult| -> u64 {
        r.slot_costs.iter().filter(|(_, c)| c.insn[Stage::SixDmaAgent.index()] == 0).map(|(_, c)| c.insn[Stage::Shield.index()]).sum()
    };
    let faults = vec![FaultKind::TelemetryJump(3), FaultKind::EncoderOffset(12), FaultKind::PoseStuck(2)];
    let full = scheduler::run(&ctrl, &config(168e6, vec![])).unwrap();
    let tight = scheduler::run(&ctrl, &config(135e6, vec![])).unwrap();
    let faulty = scheduler::run(&ctrl, &config(168e6, faults)).unwrap();
    for r in [&full, &tight, &faulty] {
        // By construction: no slot is priced over its budget.
        assert_eq!(r.budget.overruns, 0, "worst {} at {:?}", r.budget.controller_insn_max, r.budget.worst_slot);
        assert_eq!(r.summary.hard_violations(), 0);
    }
    // A tighter budget leaves the search less, and its decisions differ.
    assert!(layer2_shield(&tight) < layer2_shield(&full), "{} vs {}", layer2_shield(&tight), layer2_shield(&full));
    assert_ne!(full.episode_hashes, tight.episode_hashes);
    // Every slot of the tight run still fits its own budget.
    let tight_budget = Timing { cpu_hz: 135e6, ..Timing::default() }.budget_insn();
    assert!(
        tight.slot_costs.iter().filter(|(_, c)| c.insn[Stage::SixDmaAgent.index()] == 0).all(|(_, c)| c.controller_insn() <= tight_budget)
    );
}
