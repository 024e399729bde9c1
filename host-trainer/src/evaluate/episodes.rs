//! `sixdma eval`: the exported controller, run through the core exactly as the firmware runs
//! it (`core::sim::run_slot` on the blobs), for seeded episodes, beside the heuristic
//! and optimiser baselines on the same seeds.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use serde::Serialize;
use sixdma_core::controller::{Controller, ControllerState, InferenceMode, NoHooks, SlotHooks};
use sixdma_core::env::{Env, EpisodeMetrics};
use sixdma_core::scenario::Scenario;
use sixdma_core::sim::run_slot;

use crate::reference::baselines::Policy;

/// Averages over the evaluated episodes.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct EvalRow {
    pub policy: String,
    pub episodes: u32,
    pub mean_sum_rate_bps_hz: f32,
    pub mean_sensing_snr_db: f32,
    /// Slots whose mean sensing SNR met Γ_min, as a fraction.
    pub sensing_met_fraction: f32,
    pub hard_violations: u32,
    pub destination_misses: u32,
}

/// Averages over `per_episode`.
pub(super) fn row(policy: &str, per_episode: &[EpisodeEval]) -> EvalRow {
    let n = per_episode.len().max(1) as f32;
    let slots: u32 = per_episode.iter().map(|e| e.slots).sum();
    let short: u32 = per_episode.iter().map(|e| e.sensing_shortfall_slots).sum();
    EvalRow {
        policy: policy.into(),
        episodes: per_episode.len() as u32,
        mean_sum_rate_bps_hz: per_episode.iter().map(|e| e.sum_rate_bps_hz).sum::<f32>() / n,
        mean_sensing_snr_db: per_episode.iter().map(|e| e.sensing_snr_db).sum::<f32>() / n,
        sensing_met_fraction: if slots == 0 { 0.0 } else { 1.0 - short as f32 / slots as f32 },
        hard_violations: per_episode.iter().map(|e| e.hard_violations).sum(),
        destination_misses: per_episode.iter().map(|e| e.destination_misses).sum(),
    }
}

/// One evaluated episode (the figures keep these to draw error bars).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct EpisodeEval {
    pub seed: u64,
    pub sum_rate_bps_hz: f32,
    pub sensing_snr_db: f32,
    pub hard_violations: u32,
    pub destination_misses: u32,
    pub slots: u32,
    pub sensing_shortfall_slots: u32,
}

impl EpisodeEval {
    /// A played episode's metrics.
    pub fn from_metrics(seed: u64, m: &EpisodeMetrics) -> Self {
        Self {
            seed,
            sum_rate_bps_hz: m.mean_sum_rate_bps_hz(),
            sensing_snr_db: sixdma_core::channel::lin_to_db(m.mean_sensing_snr()),
            hard_violations: m.hard_violations(),
            destination_misses: m.destination_misses,
            slots: m.slots,
            sensing_shortfall_slots: m.sensing_shortfall_slots,
        }
    }

    /// A baseline episode's summary, over `slots` slots.
    pub fn from_baseline(s: &crate::reference::baselines::EpisodeSummary, slots: u32) -> Self {
        Self {
            seed: s.seed,
            sum_rate_bps_hz: s.mean_sum_rate_bps_hz,
            sensing_snr_db: s.mean_sensing_snr_db,
            hard_violations: s.hard_violations,
            destination_misses: s.destination_misses,
            slots,
            sensing_shortfall_slots: s.sensing_shortfall_slots,
        }
    }
}

/// A weight directory, loaded as the firmware simulation loads it (the controller borrows it).
pub fn load_weights(dir: &Path) -> Result<firmware_sim::weights::WeightSet, String> {
    firmware_sim::weights::WeightSet::load_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))
}

/// Whether the controllers this process plays plan their missions' poses
/// ([`ControllerState::plan_mission`], the controller's default; `sixdma eval --no-pose-plan`
/// turns it off to measure the 6DMA actor alone).
pub(super) static POSE_PLAN: AtomicBool = AtomicBool::new(true);

/// Sets whether the controllers this process plays plan their missions' poses ([`POSE_PLAN`]).
pub fn set_pose_plan(on: bool) {
    POSE_PLAN.store(on, Ordering::Relaxed);
}

/// One seeded episode of `ctrl` through the core with `hooks`, calling `on_state` after the
/// reset and after every slot; returns the finished plant. The mission's poses are planned
/// first ([`POSE_PLAN`]), as the firmware plans them at boot.
fn play_with_hooks(
    ctrl: &Controller<'_>,
    scenario: Scenario,
    seed: u64,
    hooks: &mut impl SlotHooks,
    mut on_state: impl FnMut(&Env),
) -> Result<Env, String> {
    // A site controller plays a scenario without stations with its blobs' own.
    let scenario = ctrl.mission(&scenario).map_err(|e| e.to_string())?;
    let mut env = Env::new(scenario, ctrl.scheme()).map_err(|e| e.to_string())?;
    env.reset(seed);
    on_state(&env);
    let mut state = ControllerState::new();
    if POSE_PLAN.load(Ordering::Relaxed) {
        state.plan_mission(env.scenario(), ctrl);
    }
    while !env.done() {
        run_slot(ctrl, &mut state, &mut env, hooks).map_err(|err| format!("{err:?}"))?;
        on_state(&env);
    }
    Ok(env)
}

/// Plays one seeded episode with `ctrl` through the core (`run_slot`, as the firmware does),
/// calling `on_state` after the reset and after every slot; returns the finished plant.
pub fn play_episode(ctrl: &Controller<'_>, scenario: Scenario, seed: u64, on_state: impl FnMut(&Env)) -> Result<Env, String> {
    play_with_hooks(ctrl, scenario, seed, &mut NoHooks, on_state)
}

/// [`play_episode`] with the controller deciding on observations with `errors`
/// ([`crate::scenario::perception::NoisyObservations`]); the plant runs on the truth.
pub fn play_episode_with_errors(
    ctrl: &Controller<'_>,
    scenario: Scenario,
    seed: u64,
    errors: crate::scenario::perception::InputErrors,
) -> Result<Env, String> {
    let mut hooks = crate::scenario::perception::NoisyObservations::new(errors, seed, &scenario);
    play_with_hooks(ctrl, scenario, seed, &mut hooks, |_| {})
}

/// The controller's metrics on seeds `seed ..`, deciding with `errors`.
fn controller_episodes(
    ctrl: &Controller<'_>,
    scenario: Scenario,
    episodes: u32,
    seed: u64,
    errors: crate::scenario::perception::InputErrors,
) -> Result<Vec<EpisodeEval>, String> {
    (seed..seed + episodes as u64)
        .map(|s| play_episode_with_errors(ctrl, scenario, s, errors).map(|env| EpisodeEval::from_metrics(s, env.metrics())))
        .collect()
}

/// A baseline's metrics on seeds `seed ..` under `scheme`'s freedom, deciding with `errors`.
pub fn baseline_episodes(
    scenario: Scenario,
    scheme: sixdma_core::blob::Scheme,
    policy: Policy,
    episodes: u32,
    seed: u64,
    errors: crate::scenario::perception::InputErrors,
) -> Result<Vec<EpisodeEval>, String> {
    (seed..seed + episodes as u64)
        .map(|s| {
            crate::reference::baselines::run_episode_with_errors(scenario, scheme, policy, s, errors)
                .map(|summary| EpisodeEval::from_baseline(&summary, scenario.slots as u32))
        })
        .collect()
}

/// Runs `f` on the controller of the blobs in `weights_dir` (the blobs stay borrowed by it).
pub(super) fn with_controller<R>(
    weights_dir: &Path,
    mode: InferenceMode,
    f: impl FnOnce(&Controller<'_>) -> Result<R, String>,
) -> Result<R, String> {
    let set = load_weights(weights_dir)?;
    let blobs = set.blobs();
    let ctrl = Controller::load(&blobs, mode).map_err(|e| e.to_string())?;
    f(&ctrl)
}

/// [`evaluate`] with imperfect information for the controller and both baselines
/// (`crate::scenario::perception`).
pub fn evaluate_with_errors(
    weights_dir: &Path,
    scenario: Scenario,
    episodes: u32,
    seed: u64,
    mode: InferenceMode,
    baselines: bool,
    errors: crate::scenario::perception::InputErrors,
) -> Result<Vec<EvalRow>, String> {
    errors.validate()?;
    with_controller(weights_dir, mode, |ctrl| {
        // The baselines play the mission the controller plays (its blobs' stations, if the
        // scenario has none).
        let scenario = ctrl.mission(&scenario).map_err(|e| e.to_string())?;
        let mut rows = vec![row(&format!("learned ({})", mode.name()), &controller_episodes(ctrl, scenario, episodes, seed, errors)?)];
        if baselines {
            for policy in Policy::ALL {
                rows.push(row(policy.name(), &baseline_episodes(scenario, ctrl.scheme(), policy, episodes, seed, errors)?));
            }
        }
        Ok(rows)
    })
}

/// Runs the blobs in `weights_dir` through the core for `episodes` seeds (`seed + e`) and
/// returns every episode's metrics.
pub fn evaluate_episodes(
    weights_dir: &Path,
    scenario: Scenario,
    episodes: u32,
    seed: u64,
    mode: InferenceMode,
) -> Result<Vec<EpisodeEval>, String> {
    with_controller(weights_dir, mode, |ctrl| {
        controller_episodes(ctrl, scenario, episodes, seed, crate::scenario::perception::InputErrors::NONE)
    })
}

/// Evaluates the blobs in `weights_dir` and the two baselines for `episodes` seeds, on
/// perfect information ([`evaluate_with_errors`] with no errors, which is bit for bit the
/// plain run: `tests/imperfect_information.rs`).
pub fn evaluate(
    weights_dir: &Path,
    scenario: Scenario,
    episodes: u32,
    seed: u64,
    mode: InferenceMode,
    baselines: bool,
) -> Result<Vec<EvalRow>, String> {
    evaluate_with_errors(weights_dir, scenario, episodes, seed, mode, baselines, crate::scenario::perception::InputErrors::NONE)
}

pub fn render(rows: &[EvalRow]) -> String {
    let mut out = format!(
        "{:<16} {:>8} {:>14} {:>14} {:>12} {:>10} {:>7}\n",
        "policy", "episodes", "sum rate b/s/Hz", "mean SNR dB", "SNR met", "hard viol.", "misses"
    );
    let reference = rows.iter().find(|r| r.policy == "optimizer").map(|r| r.mean_sum_rate_bps_hz);
    for r in rows {
        out.push_str(&format!(
            "{:<16} {:>8} {:>14.4} {:>14.2} {:>11.1}% {:>10} {:>7}\n",
            r.policy,
            r.episodes,
            r.mean_sum_rate_bps_hz,
            r.mean_sensing_snr_db,
            100.0 * r.sensing_met_fraction,
            r.hard_violations,
            r.destination_misses
        ));
    }
    if let (Some(opt), Some(first)) = (reference, rows.first())
        && opt > 0.0
    {
        out.push_str(&format!("learned / optimizer sum rate: {:.3}\n", first.mean_sum_rate_bps_hz / opt));
    }
    out
}
