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

fn row(policy: &str, per_episode: &[(f32, f32, u32, u32, u32, u32)]) -> EvalRow {
    let n = per_episode.len().max(1) as f32;
    let slots: u32 = per_episode.iter().map(|e| e.4).sum();
    let short: u32 = per_episode.iter().map(|e| e.5).sum();
    EvalRow {
        policy: policy.into(),
        episodes: per_episode.len() as u32,
        mean_sum_rate_bps_hz: per_episode.iter().map(|e| e.0).sum::<f32>() / n,
        mean_sensing_snr_db: per_episode.iter().map(|e| e.1).sum::<f32>() / n,
        sensing_met_fraction: if slots == 0 { 0.0 } else { 1.0 - short as f32 / slots as f32 },
        hard_violations: per_episode.iter().map(|e| e.2).sum(),
        destination_misses: per_episode.iter().map(|e| e.3).sum(),
    }
}

fn summary(m: &EpisodeMetrics) -> (f32, f32, u32, u32, u32, u32) {
    (
        m.mean_sum_rate_bps_hz(),
        sixdma_core::channel::lin_to_db(m.mean_sensing_snr()),
        m.hard_violations(),
        m.destination_misses,
        m.slots,
        m.sensing_shortfall_slots,
    )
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
    fn tuple(&self) -> (f32, f32, u32, u32, u32, u32) {
        (self.sum_rate_bps_hz, self.sensing_snr_db, self.hard_violations, self.destination_misses, self.slots, self.sensing_shortfall_slots)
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

/// Runs the blobs in `weights_dir` through the core for `episodes` seeds (`seed + e`) and
/// returns every episode's metrics.
pub fn evaluate_episodes(weights_dir: &Path, scenario: Scenario, episodes: u32, seed: u64, mode: InferenceMode) -> Result<Vec<EpisodeEval>, String> {
    let set = firmware_sim::weights::WeightSet::load_dir(weights_dir).map_err(|e| format!("{}: {e}", weights_dir.display()))?;
    let blobs = set.blobs();
    let ctrl = Controller::load(&blobs, mode).map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    for e in 0..episodes as u64 {
        let mut env = Env::new(scenario, ctrl.scheme()).map_err(|err| format!("`{}` {}", err.key, err.reason))?;
        env.reset(seed + e);
        while !env.done() {
            run_slot(&ctrl, &mut env, &mut NoHooks).map_err(|err| format!("{err:?}"))?;
        }
        let (sum_rate_bps_hz, sensing_snr_db, hard_violations, destination_misses, slots, sensing_shortfall_slots) = summary(env.metrics());
        out.push(EpisodeEval { seed: seed + e, sum_rate_bps_hz, sensing_snr_db, hard_violations, destination_misses, slots, sensing_shortfall_slots });
    }
    Ok(out)
}

/// Evaluates the blobs in `weights_dir` and the two baselines for `episodes` seeds.
pub fn evaluate(weights_dir: &Path, scenario: Scenario, episodes: u32, seed: u64, mode: InferenceMode, baselines: bool) -> Result<Vec<EvalRow>, String> {
    let set = firmware_sim::weights::WeightSet::load_dir(weights_dir).map_err(|e| e.to_string())?;
    let scheme = Controller::load(&set.blobs(), mode).map_err(|e| e.to_string())?.scheme();
    let learned: Vec<_> = evaluate_episodes(weights_dir, scenario, episodes, seed, mode)?.iter().map(EpisodeEval::tuple).collect();
    let mut rows = vec![row(&format!("learned ({})", mode.name()), &learned)];
    if baselines {
        for policy in [Policy::Heuristic, Policy::Optimizer] {
            let mut per = Vec::new();
            for e in 0..episodes as u64 {
                let s = run_episode(scenario, scheme, policy, seed + e)?;
                per.push((s.mean_sum_rate_bps_hz, s.mean_sensing_snr_db, s.hard_violations, s.destination_misses, scenario.slots as u32, s.sensing_shortfall_slots));
            }
            rows.push(row(&format!("{policy:?}").to_lowercase(), &per));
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
