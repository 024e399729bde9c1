//! `firmware-sim hil`: the plant here, the controller on the device (QEMU's STM32F405 running
//! the controller-only image, or the in-process loopback), checked against the host's own run.

use std::path::PathBuf;
use std::time::Duration;

use firmware_sim::campaign::Campaign;
use firmware_sim::faults::{FaultKind, parse_schedule};
use firmware_sim::hil::{self, Device, Link, Loopback, QemuLink};
use firmware_sim::part::Part;
use firmware_sim::scheduler::{self, SimConfig, first_difference};
use firmware_sim::weights::WeightSet;
use firmware_sim::{native_storage, parse_mode};
use sixdma_core::controller::{Controller, InferenceMode, Stage};

use crate::{Args, Failure, Instance, usage};

/// `--replay-campaign S:E` → the campaign's episode `E` (its instance and schedule).
fn campaign_episode(spec: &str, presence: bool) -> Result<firmware_sim::campaign::Episode, Failure> {
    let (seed, index) = spec
        .split_once(':')
        .and_then(|(s, e)| Some((s.parse::<u64>().ok()?, e.parse::<u32>().ok()?)))
        .ok_or_else(|| usage(format!("--replay-campaign: expected SEED:EPISODE, got `{spec}`")))?;
    let mut c = Campaign::new(1, seed);
    c.presence = presence;
    // The episode's own weights are the image's: only its instance and schedule matter here,
    // and those do not depend on whether a trained set was offered.
    Ok(c.episode(index))
}

fn fail(message: impl Into<String>) -> Failure {
    Failure { status: 1, message: message.into() }
}

pub fn cmd_hil(mut args: Args) -> Result<(), Failure> {
    let elf = args.value("--elf").map_err(usage)?.map(PathBuf::from);
    let loopback = args.flag("--loopback");
    let weights_dir = args.value("--weights").map_err(usage)?.map(PathBuf::from);
    let mode = match args.value("--numeric").map_err(usage)? {
        None => InferenceMode::F32,
        Some(s) => parse_mode(&s).ok_or_else(|| usage(format!("--numeric: expected f32 or fixed, got `{s}`")))?,
    };
    let seed: u64 = args.parsed("--seed", firmware_sim::GOLDEN_SEED).map_err(usage)?;
    let episodes: u32 = args.parsed("--episodes", 1).map_err(usage)?;
    let mut fault_kinds = Vec::new();
    while let Some(f) = args.value("--fault").map_err(usage)? {
        fault_kinds.push(FaultKind::parse(&f).map_err(|e| usage(format!("--fault: {e}")))?);
    }
    let fault_seed: u64 = args.parsed("--fault-seed", 1).map_err(usage)?;
    let schedule = match args.value("--fault-schedule").map_err(usage)? {
        None => None,
        Some(s) => Some(parse_schedule(&s).map_err(|e| usage(format!("--fault-schedule: {e}")))?),
    };
    let replay = args.value("--replay-campaign").map_err(usage)?;
    let presence = args.flag("--presence");
    let instance = Instance::parse(&mut args)?;
    let mut link = Vec::new();
    while let Some(f) = args.value("--link-fault").map_err(usage)? {
        link.push(hil::LinkFault::parse(&f).map_err(|e| usage(format!("--link-fault: {e}")))?);
    }
    let malformed = args.flag("--malformed");
    let trace_out = args.value("--trace").map_err(usage)?.map(PathBuf::from);
    let timeout_s: u64 = args.parsed("--timeout-s", 60).map_err(usage)?;
    args.finish().map_err(usage)?;
    if elf.is_some() == loopback {
        return Err(usage("hil needs exactly one of --elf IMAGE (QEMU) and --loopback"));
    }
    if !(1..=1000).contains(&episodes) {
        return Err(usage("--episodes must be between 1 and 1000"));
    }

    let weights = match &weights_dir {
        Some(dir) => WeightSet::load_dir(dir).map_err(|e| usage(format!("bad weights: {e}")))?,
        None if loopback => WeightSet::random(firmware_sim::GOLDEN_WEIGHTS_SEED, native_storage(mode), sixdma_core::blob::Scheme::Proposed),
        None => return Err(usage("--elf needs --weights DIR, the blobs the image embeds")),
    };
    let ctrl = weights.controller(mode).map_err(|e| usage(format!("bad weights: {e}")))?;
    let mut config = SimConfig { episodes, fault_kinds, fault_seed, measure_latency: false, ..SimConfig::new(seed) };
    instance.apply(&mut config.scenario);
    let mut what = String::new();
    if let Some(spec) = &replay {
        let ep = campaign_episode(spec, presence)?;
        config.scenario = ep.scenario(&config.scenario);
        config.seed = ep.plant_seed;
        config.episodes = 1;
        config.fault_schedule = schedule.clone().unwrap_or_else(|| ep.schedule.clone());
        what = format!(" campaign episode {spec} ({})", firmware_sim::faults::schedule_name(&config.fault_schedule));
    } else if let Some(s) = &schedule {
        config.fault_schedule = s.clone();
    }

    // The reference: the scheduler's own run, or, where link faults change what the plant
    // applies, the same faults through the in-process responder.
    let reference = if link.is_empty() {
        scheduler::run(&ctrl, &config).map_err(|e| fail(format!("host run: {e}")))?.trace.unwrap_or_default()
    } else {
        play(Loopback::new(Some(&ctrl), mode == InferenceMode::Fixed), &ctrl, &config, false, &link)?.1.trace
    };
    let result = match &elf {
        Some(elf) => {
            let qemu = QemuLink::spawn(elf, Duration::from_secs(timeout_s)).map_err(fail)?;
            play(qemu, &ctrl, &config, malformed, &link)?
        }
        None => play(Loopback::new(Some(&ctrl), mode == InferenceMode::Fixed), &ctrl, &config, malformed, &link)?,
    };
    let (stats, hil) = result;
    if let Some(path) = &trace_out {
        std::fs::write(path, &hil.trace).map_err(|e| usage(format!("{}: {e}", path.display())))?;
    }

    let part = Part::shipped();
    let per_tick = part.qemu_insn_per_tick();
    let slack = per_tick.ceil() as u64;
    let mut failures = Vec::new();
    match first_difference(&reference, &hil.trace) {
        None => {}
        Some(d) => failures.push(format!("the device's trace differs from the host's: {d}")),
    }
    let (mut worst, mut worst_at, mut model_worst) = (0u64, (0u32, 0u32), 0u64);
    // Every stage the device ran (the observations too, which the controller figure leaves
    // out): what the budget timer times.
    let mut compute_worst = 0u64;
    let mut stage_max = [0u64; sixdma_core::controller::STAGES];
    // Per stage, the tightest price: the least model / device ratio, and the slot.
    let mut tightest = [(f64::INFINITY, 0u64, 0u64); sixdma_core::controller::STAGES];
    for s in &hil.slots {
        let (episode, k, ticks, cost) = (s.episode, s.slot, &s.stage_ticks, &s.cost);
        let mut slot = 0;
        for st in Stage::all().iter().filter(|s| s.is_controller()) {
            let measured = (ticks[st.index()] as f64 * per_tick).round() as u64;
            slot += measured;
            stage_max[st.index()] = stage_max[st.index()].max(measured);
            let model = cost.insn[st.index()];
            if measured > 0 && (model as f64 / measured as f64) < tightest[st.index()].0 {
                tightest[st.index()] = (model as f64 / measured as f64, model, measured);
            }
            if elf.is_some() && model + slack < measured {
                failures.push(format!("cost model underprices {} at e={episode} k={k}: model {model}, device {measured}", st.name()));
            }
        }
        if slot > worst {
            (worst, worst_at) = (slot, (episode, k));
        }
        compute_worst = compute_worst.max((ticks.iter().map(|t| *t as u64).sum::<u64>() as f64 * per_tick).round() as u64);
        model_worst = model_worst.max(cost.controller_insn());
    }
    let slots = hil.slots.len().max(1) as u64;
    println!(
        "hil: {} ({}), {} episodes from plant seed {}{what}: {} slots, {} hard violations, {} fault injections (slots or commands), {} link faults",
        if elf.is_some() { "QEMU netduinoplus2 (STM32F405), controller-only image" } else { "loopback" },
        mode.name(),
        config.episodes,
        config.seed,
        hil.slots.len(),
        hil.summary.hard_violations(),
        {
            let i = &hil.injected;
            i.telemetry_slots + i.telemetry_jumps + i.csi_rows + i.actuator_commands + i.encoder_slots
        },
        hil.link_faults
    );
    println!(
        "hil: link {} B sent, {} B received ({:.0} B per slot); longest frame {} B to the device, {} B from it",
        stats.bytes_sent,
        stats.bytes_received,
        (stats.bytes_sent + stats.bytes_received) as f64 / slots as f64,
        stats.frame_bytes_max.0,
        stats.frame_bytes_max.1
    );
    if elf.is_some() {
        let budget = config.timing.budget_insn() as f64;
        println!(
            "hil: worst slot {worst} instructions (e={} k={}), {:.0} % of the {budget:.0}-instruction budget; cost model's worst {model_worst}; {} budget-timer overruns",
            worst_at.0,
            worst_at.1,
            100.0 * worst as f64 / budget,
            hil.overruns
        );
        println!(
            "hil: worst slot's whole compute (observations included) {compute_worst} instructions, {:.0} % of the budget",
            100.0 * compute_worst as f64 / budget
        );
        let stages: Vec<String> =
            Stage::all().iter().filter(|s| s.is_controller()).map(|s| format!("{}={}", s.name(), stage_max[s.index()])).collect();
        println!("hil: per-stage instruction max: {}", stages.join(" "));
        let tight: Vec<String> = Stage::all()
            .iter()
            .filter(|s| s.is_controller() && tightest[s.index()].0.is_finite())
            .map(|s| {
                let (r, m, d) = tightest[s.index()];
                format!("{}={r:.2} ({m}/{d})", s.name())
            })
            .collect();
        println!("hil: per-stage tightest price (model/device): {}", tight.join(" "));
        // The head search by what the allowance let it run: slots, the shield stage's most.
        let mut by_probes = [(0u32, 0u64); sixdma_core::head_search::HEAD_PROBES + 2];
        for s in &hil.slots {
            let i = if s.search.ran { 1 + s.search.probes as usize } else { 0 };
            let shield = (s.stage_ticks[Stage::Shield.index()] as f64 * per_tick).round() as u64;
            by_probes[i] = (by_probes[i].0 + 1, by_probes[i].1.max(shield));
        }
        let rows: Vec<String> = by_probes
            .iter()
            .enumerate()
            .map(|(i, (n, max))| match i {
                0 => format!("no search {n} (shield max {max})"),
                _ => format!("{} probes {n} ({max})", i - 1),
            })
            .collect();
        println!("hil: head search by allowance: {}", rows.join(", "));
        if let Some(p) = hil.plan_ticks.iter().max().filter(|p| **p > 0) {
            println!("hil: mission pose plan: at most {:.0} instructions, before the first slot", *p as f64 * per_tick);
        }
    }
    println!("@hil worst_insn={worst} compute_insn={compute_worst} overruns={} stack_bytes_peak={}", hil.overruns, stats.stack_bytes_peak);
    let hashes: Vec<String> = hil.episode_hashes.iter().map(|h| format!("{h:016x}")).collect();
    println!("hil: trace hashes {}", hashes.join(" "));
    if failures.is_empty() {
        let reference = if link.is_empty() { "the host's" } else { "the in-process responder's under the same link faults" };
        println!(
            "hil: PASS (the device's trace is {reference}, bit for bit{})",
            if elf.is_some() { "; the cost model bounds every stage" } else { "" }
        );
        Ok(())
    } else {
        for f in failures.iter().take(10) {
            println!("hil: FAIL {f}");
        }
        Err(fail(failures.swap_remove(0)))
    }
}

/// What crossed the link.
struct LinkStats {
    /// The device's stack high-water mark after the run.
    stack_bytes_peak: u32,
    bytes_sent: u64,
    bytes_received: u64,
    frame_bytes_max: (usize, usize),
}

fn play<L: Link>(
    to_device: L,
    ctrl: &Controller<'_>,
    config: &SimConfig,
    malformed: bool,
    link: &[hil::LinkFault],
) -> Result<(LinkStats, hil::HilResult), Failure> {
    let mut device = Device::connect(to_device).map_err(fail)?;
    if device.ready.fixed_point != (ctrl.mode() == InferenceMode::Fixed) {
        return Err(usage(format!(
            "the image runs {}, --numeric says {}",
            if device.ready.fixed_point { "fixed" } else { "f32" },
            ctrl.mode().name()
        )));
    }
    if malformed {
        // Inside a mission, before its first slot: the run that follows must still be exact.
        match device.request(&sixdma_core::wire::HostMessage::Mission(config.scenario)).map_err(fail)? {
            sixdma_core::wire::DeviceMessage::MissionSet(_) => {}
            other => return Err(fail(format!("device refused the mission: {other:?}"))),
        }
        let n = hil::refuse_malformed(&mut device, &config.scenario).map_err(fail)?;
        println!("hil: {n} malformed or misplaced frames, each refused with its code");
    }
    let result = hil::run_with_link_faults(&mut device, Some(ctrl), config, link).map_err(fail)?;
    let stack_bytes_peak = match device.request(&sixdma_core::wire::HostMessage::Status).map_err(fail)? {
        sixdma_core::wire::DeviceMessage::Status(s) => s.stack_bytes_peak,
        other => return Err(fail(format!("device: expected its status, got {other:?}"))),
    };
    let stats = LinkStats {
        stack_bytes_peak,
        bytes_sent: device.bytes_sent,
        bytes_received: device.bytes_received,
        frame_bytes_max: device.frame_bytes_max,
    };
    Ok((stats, result))
}
