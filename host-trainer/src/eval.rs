//! `sixdma eval`: the exported controller, run through the core exactly as the firmware runs
//! it (`core::controller::run_slot` on the blobs), for seeded episodes, beside the heuristic
//! and optimiser baselines on the same seeds.

use std::path::Path;

use serde::Serialize;
use sixdma_core::controller::{run_slot, Controller, InferenceMode, NoHooks};
use sixdma_core::env::{Env, EpisodeMetrics};
use sixdma_core::scenario::Scenario;

use crate::baselines::{run_episode, Policy};

/// Averages over the evaluated episodes.
#[derive(Debug, Clone, Serialize)]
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
fn row(policy: &str, per_episode: &[EpisodeEval]) -> EvalRow {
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
    pub fn from_baseline(s: &crate::baselines::EpisodeSummary, slots: u32) -> Self {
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

/// Plays one seeded episode with `ctrl` through the core (`run_slot`, as the firmware does),
/// calling `on_state` after the reset and after every slot; returns the finished plant.
pub fn play_episode(ctrl: &Controller<'_>, scenario: Scenario, seed: u64, mut on_state: impl FnMut(&Env)) -> Result<Env, String> {
    let mut env = Env::new(scenario, ctrl.scheme()).map_err(|e| e.to_string())?;
    env.reset(seed);
    on_state(&env);
    while !env.done() {
        run_slot(ctrl, &mut env, &mut NoHooks).map_err(|err| format!("{err:?}"))?;
        on_state(&env);
    }
    Ok(env)
}

fn controller_episodes(ctrl: &Controller<'_>, scenario: Scenario, episodes: u32, seed: u64) -> Result<Vec<EpisodeEval>, String> {
    (seed..seed + episodes as u64)
        .map(|s| play_episode(ctrl, scenario, s, |_| {}).map(|env| EpisodeEval::from_metrics(s, env.metrics())))
        .collect()
}

/// Runs the blobs in `weights_dir` through the core for `episodes` seeds (`seed + e`) and
/// returns every episode's metrics.
pub fn evaluate_episodes(weights_dir: &Path, scenario: Scenario, episodes: u32, seed: u64, mode: InferenceMode) -> Result<Vec<EpisodeEval>, String> {
    let set = load_weights(weights_dir)?;
    let blobs = set.blobs();
    let ctrl = Controller::load(&blobs, mode).map_err(|e| e.to_string())?;
    controller_episodes(&ctrl, scenario, episodes, seed)
}

/// Evaluates the blobs in `weights_dir` and the two baselines for `episodes` seeds.
pub fn evaluate(weights_dir: &Path, scenario: Scenario, episodes: u32, seed: u64, mode: InferenceMode, baselines: bool) -> Result<Vec<EvalRow>, String> {
    let set = load_weights(weights_dir)?;
    let blobs = set.blobs();
    let ctrl = Controller::load(&blobs, mode).map_err(|e| e.to_string())?;
    let mut rows = vec![row(&format!("learned ({})", mode.name()), &controller_episodes(&ctrl, scenario, episodes, seed)?)];
    if baselines {
        for policy in Policy::ALL {
            let mut per = Vec::new();
            for e in 0..episodes as u64 {
                let s = run_episode(scenario, ctrl.scheme(), policy, seed + e)?;
                per.push(EpisodeEval::from_baseline(&s, scenario.slots as u32));
            }
            rows.push(row(policy.name(), &per));
        }
    }
    Ok(rows)
}

pub fn render(rows: &[EvalRow]) -> String {
    let mut out = format!("{:<16} {:>8} {:>14} {:>14} {:>12} {:>10} {:>7}\n", "policy", "episodes", "sum rate b/s/Hz", "mean SNR dB", "SNR met", "hard viol.", "misses");
    let reference = rows.iter().find(|r| r.policy == "optimizer").map(|r| r.mean_sum_rate_bps_hz);
    for r in rows {
        out.push_str(&format!(
            "{:<16} {:>8} {:>14.4} {:>14.2} {:>11.1}% {:>10} {:>7}\n",
            r.policy, r.episodes, r.mean_sum_rate_bps_hz, r.mean_sensing_snr_db, 100.0 * r.sensing_met_fraction, r.hard_violations, r.destination_misses
        ));
    }
    if let (Some(opt), Some(first)) = (reference, rows.first()) {
        if opt > 0.0 {
            out.push_str(&format!("learned / optimizer sum rate: {:.3}\n", first.mean_sum_rate_bps_hz / opt));
        }
    }
    out
}
