//! Firmware simulation (issue 5): the flashed controller (`sixdma_core::controller`, on weight
//! blobs exactly as flashed) under a deterministic slot scheduler with a virtual clock, against
//! the plant (`sixdma_core::env::Env`). Every slot is audited against (P1), priced by a cost
//! model against the compute budget, and written to a bit-exact text trace.
//!
//! - [`weights`]: the weight directory layout and a seeded random generator;
//! - [`scheduler`]: the virtual-clock scheduler, fault injection, wall-clock probes;
//! - [`cost`]: the instruction cost model and the budget;
//! - [`faults`]: faults injected by seed (telemetry, CSI, actuator, a bad blob);
//! - [`report`]: the end-of-run report and the latency table;
//! - [`campaign`]: seeded random fault campaigns, their replay and shrinking;
//! - [`hil`]: hardware in the loop, the plant here and the controller on a device, over frames;
//! - [`part`]: the part's figures (firmware/part.toml).

pub mod campaign;
pub mod cost;
pub mod faults;
pub mod hil;
pub mod part;
pub mod report;
pub mod scheduler;
pub mod weights;

use std::path::PathBuf;

use sixdma_core::blob::Scheme;
use sixdma_core::controller::InferenceMode;
use sixdma_core::mlp::Numeric;
use sixdma_core::scenario::TARGETS;

/// Plant seed of the golden traces.
pub const GOLDEN_SEED: u64 = 42;
/// Seed of the golden traces' random weights.
pub const GOLDEN_WEIGHTS_SEED: u64 = 42;

/// The weights' storage a numeric mode runs natively: f32 words for f32, Q16.16 for fixed.
pub fn native_storage(mode: InferenceMode) -> Numeric {
    match mode {
        InferenceMode::F32 => Numeric::F32,
        InferenceMode::Fixed => Numeric::Q16_16,
    }
}

/// `firmware-sim/golden/seed42_random_<f32|fixed>.trace`.
pub fn golden_path(mode: InferenceMode) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("golden").join(format!("seed{GOLDEN_SEED}_random_{}.trace", mode.name()))
}

/// The golden configuration's weights: random, seeded, in the mode's native storage,
/// scheme Proposed.
pub fn golden_weights(mode: InferenceMode) -> weights::WeightSet {
    weights::WeightSet::random(GOLDEN_WEIGHTS_SEED, native_storage(mode), Scheme::Proposed)
}

/// The golden configuration's trace (one episode, plant seed [`GOLDEN_SEED`]).
pub fn golden_trace(mode: InferenceMode) -> Result<String, Box<dyn std::error::Error>> {
    let w = golden_weights(mode);
    let ctrl = w.controller(mode)?;
    let result = scheduler::run(&ctrl, &scheduler::SimConfig::new(GOLDEN_SEED))?;
    result.trace.ok_or_else(|| "no trace kept".into())
}

/// `firmware-sim/golden/seed42_traffic_random_<f32|fixed>.trace`: the golden configuration
/// with UAVs that join and leave (issue 23).
pub fn golden_traffic_path(mode: InferenceMode) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("golden").join(format!("seed{GOLDEN_SEED}_traffic_random_{}.trace", mode.name()))
}

/// The golden configuration's trace on [`sixdma_core::scenario::Scenario::traffic_windows`]:
/// one UAV, then two, three, four, and three again as they join and leave.
pub fn golden_traffic_trace(mode: InferenceMode) -> Result<String, Box<dyn std::error::Error>> {
    let w = golden_weights(mode);
    let ctrl = w.controller(mode)?;
    let mut config = scheduler::SimConfig::new(GOLDEN_SEED);
    config.scenario.uav_window_slots = config.scenario.traffic_windows();
    let result = scheduler::run(&ctrl, &config)?;
    result.trace.ok_or_else(|| "no trace kept".into())
}

/// The J targets of `X,Y,Z;X,Y,Z;…` (metres, finite): exactly [`TARGETS`] points.
pub fn parse_targets(spec: &str) -> Result<[sixdma_core::Vec3; TARGETS], String> {
    let points: Vec<&str> = spec.split(';').collect();
    if points.len() != TARGETS {
        return Err(format!("expected {TARGETS} points `x,y,z` separated by `;`, got {}", points.len()));
    }
    let mut out = [sixdma_core::Vec3::zeros(); TARGETS];
    for (t, p) in out.iter_mut().zip(points) {
        let xyz: Vec<f32> =
            p.split(',').map(|c| c.trim().parse::<f32>()).collect::<Result<_, _>>().map_err(|_| format!("`{p}` is not x,y,z"))?;
        match xyz[..] {
            [x, y, z] if xyz.iter().all(|c| c.is_finite()) => *t = sixdma_core::Vec3::new(x, y, z),
            _ => return Err(format!("`{p}` is not three finite numbers x,y,z")),
        }
    }
    Ok(out)
}

/// Parses `f32` / `fixed`.
pub fn parse_mode(s: &str) -> Option<InferenceMode> {
    match s {
        "f32" => Some(InferenceMode::F32),
        "fixed" => Some(InferenceMode::Fixed),
        _ => None,
    }
}

/// Parses a scheme name as the trace writes it.
pub fn parse_scheme(s: &str) -> Option<Scheme> {
    Scheme::parse(s)
}

/// Flips one bit of one blob of `weights`, both drawn from `seed` (the `bad-blob` fault).
pub fn flip_blob_bit(weights: &mut weights::WeightSet, seed: u64) {
    let mut rng = sixdma_core::rng::SplitMix64::new(seed);
    let which = ((rng.unit_f32() * weights.blobs.len() as f32) as usize).min(weights.blobs.len() - 1);
    let mut bytes = weights.blobs[which].bytes().to_vec();
    let at = ((rng.unit_f32() * bytes.len() as f32) as usize).min(bytes.len() - 1);
    bytes[at] ^= 1 << ((rng.unit_f32() * 8.0) as u32).min(7);
    weights.blobs[which] = weights::AlignedBlob::from_bytes(&bytes);
}

/// Runs `config` on `weights` in `mode`, with its faults: a `bad-blob` fault flips one seeded
/// bit of one seeded blob first, and the refused load puts the run in safe mode.
pub fn run_with_faults(
    weights: &weights::WeightSet,
    mode: InferenceMode,
    config: &scheduler::SimConfig,
) -> Result<scheduler::RunResult, Box<dyn std::error::Error>> {
    let mut flips: Vec<u64> = config.fault_schedule.iter().filter(|f| f.kind == faults::FaultKind::BadBlob).map(|f| f.target).collect();
    if config.fault_kinds.contains(&faults::FaultKind::BadBlob) {
        flips.insert(0, config.fault_seed ^ config.seed ^ 0xB10B);
    }
    if !flips.is_empty() {
        let mut bad = weights.clone();
        for seed in flips {
            flip_blob_bit(&mut bad, seed);
        }
        return match bad.controller(mode) {
            Ok(ctrl) => Ok(scheduler::run(&ctrl, config)?),
            Err(e) => Ok(scheduler::run_safe_mode(config, &e.to_string())?),
        };
    }
    let ctrl = weights.controller(mode)?;
    Ok(scheduler::run(&ctrl, config)?)
}

/// Fault seed of the golden fault traces.
pub const GOLDEN_FAULT_SEED: u64 = 7;

/// `firmware-sim/golden/faults/<fault>.trace` (`:` written `_`).
pub fn golden_fault_path(kind: faults::FaultKind) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("golden").join("faults").join(format!("{}.trace", kind.name().replace(':', "_")))
}

/// The golden fault configuration: the golden f32 one with `kind` injected, fault seed
/// [`GOLDEN_FAULT_SEED`].
pub fn golden_fault_config(kind: faults::FaultKind) -> scheduler::SimConfig {
    scheduler::SimConfig { fault_kinds: vec![kind], fault_seed: GOLDEN_FAULT_SEED, ..scheduler::SimConfig::new(GOLDEN_SEED) }
}

/// The golden fault run of `kind` (its trace in `trace`).
pub fn golden_fault_run(kind: faults::FaultKind) -> Result<scheduler::RunResult, Box<dyn std::error::Error>> {
    let mode = InferenceMode::F32;
    run_with_faults(&golden_weights(mode), mode, &golden_fault_config(kind))
}
