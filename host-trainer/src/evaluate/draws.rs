//! `sixdma eval --draws`: the exported controller on instances drawn from a site's
//! `[distribution]`, each beside its own optimiser, and their summary and histogram.

use std::path::Path;

use serde::{Deserialize, Serialize};
use sixdma_core::controller::{Controller, InferenceMode};

use super::episodes::{EpisodeEval, play_episode, row, with_controller};
use crate::reference::baselines::Policy;

/// One draw of `sixdma eval --draws`: the learned controller and the optimiser on the same
/// drawn instance and episode seed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DrawRow {
    /// The draw seed; the episode is played with the same seed.
    pub draw_seed: u64,
    /// Draws refused before this instance ([`crate::scenario::site::draw`]).
    pub redraws: u32,
    pub tx_power_mw_max: f64,
    pub learned: EpisodeEval,
    pub optimizer: EpisodeEval,
    /// learned / optimiser sum rate.
    pub fraction_of_optimizer: f32,
}

/// The summary line of `sixdma eval --draws` (and what `sixdma figures` keeps of a draws job).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DrawsSummary {
    pub draws: u32,
    pub first_draw_seed: u64,
    pub numeric: String,
    pub mean_fraction_of_optimizer: f32,
    pub worst_fraction_of_optimizer: f32,
    /// The 10th percentile (nearest rank) of the fractions.
    pub p10_fraction_of_optimizer: f32,
    pub worst_draw_seed: u64,
    pub learned_mean_sum_rate_bps_hz: f32,
    pub optimizer_mean_sum_rate_bps_hz: f32,
    /// Slots whose mean sensing SNR met Γ_min, learned controller, as a fraction.
    pub sensing_met_fraction: f32,
    pub optimizer_sensing_met_fraction: f32,
    pub hard_violations: u32,
    pub destination_misses: u32,
    pub optimizer_hard_violations: u32,
    pub optimizer_destination_misses: u32,
    /// Refused draws over all draws (how often the distribution produced an invalid instance).
    pub redraws: u32,
}

/// The nearest-rank `q` quantile of `v` (`q` in [0, 1]).
fn quantile(v: &[f32], q: f32) -> f32 {
    let mut s = v.to_vec();
    s.sort_by(f32::total_cmp);
    if s.is_empty() {
        return 0.0;
    }
    let rank = ((q * s.len() as f32).ceil() as usize).clamp(1, s.len());
    s[rank - 1]
}

/// `sixdma eval --draws`: `draws` instances of `site` from `draw_seed` (draw i uses seed
/// `draw_seed + i` for the instance and the episode), each played by the blobs in
/// `weights_dir` and by the optimiser under their scheme. Two worker threads; the rows come
/// back in draw order, so the output does not depend on the threads.
pub fn evaluate_draws(
    weights_dir: &Path,
    site: &crate::scenario::file::ScenarioFile,
    draws: u32,
    draw_seed: u64,
    mode: InferenceMode,
) -> Result<(Vec<DrawRow>, DrawsSummary), String> {
    if draws == 0 {
        return Err("--draws must be at least 1".into());
    }
    // One draw with a loaded controller (each worker loads the blobs once).
    let one = |ctrl: &Controller<'_>, seed: u64| -> Result<DrawRow, String> {
        let d = crate::scenario::site::draw(site, seed)?;
        let scenario = ctrl.mission(&d.instance.to_scenario()?).map_err(|e| e.to_string())?;
        let learned = EpisodeEval::from_metrics(seed, play_episode(ctrl, scenario, seed, |_| {})?.metrics());
        let o = crate::reference::baselines::run_episode(scenario, ctrl.scheme(), Policy::Optimizer, seed)?;
        let optimizer = EpisodeEval::from_baseline(&o, scenario.slots as u32);
        let fraction = if optimizer.sum_rate_bps_hz > 0.0 { learned.sum_rate_bps_hz / optimizer.sum_rate_bps_hz } else { 0.0 };
        Ok(DrawRow {
            draw_seed: seed,
            redraws: d.redraws,
            tx_power_mw_max: d.instance.radio.tx_power_mw_max,
            learned,
            optimizer,
            fraction_of_optimizer: fraction,
        })
    };
    let workers = 2u64;
    let results: Vec<Result<Vec<(u64, DrawRow)>, String>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..workers)
            .map(|w| {
                let one = &one;
                scope.spawn(move || {
                    with_controller(weights_dir, mode, |ctrl| {
                        (w..draws as u64).step_by(workers as usize).map(|i| one(ctrl, draw_seed + i).map(|r| (i, r))).collect()
                    })
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap_or_else(|_| Err("an evaluation worker stopped".into()))).collect()
    });
    let mut indexed: Vec<(u64, DrawRow)> = Vec::with_capacity(draws as usize);
    for part in results {
        indexed.extend(part?);
    }
    indexed.sort_by_key(|(i, _)| *i);
    let rows: Vec<DrawRow> = indexed.into_iter().map(|(_, r)| r).collect();
    let fractions: Vec<f32> = rows.iter().map(|r| r.fraction_of_optimizer).collect();
    // The controller's and the optimiser's totals over the draws, as `sixdma eval` sums episodes.
    let learned = row("learned", &rows.iter().map(|r| r.learned).collect::<Vec<_>>());
    let optimizer = row("optimizer", &rows.iter().map(|r| r.optimizer).collect::<Vec<_>>());
    let worst = rows.iter().min_by(|a, b| a.fraction_of_optimizer.total_cmp(&b.fraction_of_optimizer));
    let summary = DrawsSummary {
        draws,
        first_draw_seed: draw_seed,
        numeric: mode.name().into(),
        mean_fraction_of_optimizer: fractions.iter().sum::<f32>() / rows.len() as f32,
        worst_fraction_of_optimizer: worst.map_or(0.0, |r| r.fraction_of_optimizer),
        p10_fraction_of_optimizer: quantile(&fractions, 0.1),
        worst_draw_seed: worst.map_or(draw_seed, |r| r.draw_seed),
        learned_mean_sum_rate_bps_hz: learned.mean_sum_rate_bps_hz,
        optimizer_mean_sum_rate_bps_hz: optimizer.mean_sum_rate_bps_hz,
        sensing_met_fraction: learned.sensing_met_fraction,
        optimizer_sensing_met_fraction: optimizer.sensing_met_fraction,
        hard_violations: learned.hard_violations,
        destination_misses: learned.destination_misses,
        optimizer_hard_violations: optimizer.hard_violations,
        optimizer_destination_misses: optimizer.destination_misses,
        redraws: rows.iter().map(|r| r.redraws).sum(),
    };
    Ok((rows, summary))
}

/// The table of `sixdma eval --draws`: one line per draw, then the summary.
pub fn render_draws(rows: &[DrawRow], s: &DrawsSummary) -> String {
    let mut out = format!(
        "{:>10} {:>8} {:>13} {:>15} {:>10} {:>9} {:>10} {:>7}\n",
        "draw seed", "P_max mW", "learned b/s/Hz", "optimizer b/s/Hz", "fraction", "SNR met", "hard viol.", "misses"
    );
    for r in rows {
        let e = &r.learned;
        out.push_str(&format!(
            "{:>10} {:>8.2} {:>13.4} {:>15.4} {:>10.3} {:>8.1}% {:>10} {:>7}\n",
            r.draw_seed,
            r.tx_power_mw_max,
            e.sum_rate_bps_hz,
            r.optimizer.sum_rate_bps_hz,
            r.fraction_of_optimizer,
            100.0 * (1.0 - e.sensing_shortfall_slots as f32 / e.slots.max(1) as f32),
            e.hard_violations,
            e.destination_misses
        ));
    }
    out.push_str(&format!(
        "{} draws from seed {} ({}): learned / optimizer mean {:.3}, worst {:.3} (draw {}), 10th percentile {:.3}; \
         Γ_min met {:.1}% of slots (optimizer {:.1}%); hard violations {} (optimizer {}), misses {} (optimizer {}); {} refused draws\n",
        s.draws,
        s.first_draw_seed,
        s.numeric,
        s.mean_fraction_of_optimizer,
        s.worst_fraction_of_optimizer,
        s.worst_draw_seed,
        s.p10_fraction_of_optimizer,
        100.0 * s.sensing_met_fraction,
        100.0 * s.optimizer_sensing_met_fraction,
        s.hard_violations,
        s.optimizer_hard_violations,
        s.destination_misses,
        s.optimizer_destination_misses,
        s.redraws
    ));
    out
}

/// `sixdma eval --draws --plot DIR`: `DIR/draws.csv` (one row per draw) and the histogram of
/// the learned / optimizer fractions (`DIR/draws_fraction.{png,svg}`), with the mean and the
/// issue's 0.92 marked. Returns the files written.
#[cfg(feature = "trainer")]
pub fn plot_draws(dir: &Path, rows: &[DrawRow], s: &DrawsSummary, run: &str) -> Result<Vec<std::path::PathBuf>, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let mut csv = String::from(
        "draw_seed,redraws,tx_power_mw_max,learned_bps_hz,optimizer_bps_hz,fraction_of_optimizer,sensing_shortfall_slots,slots,hard_violations,destination_misses\n",
    );
    for r in rows {
        let e = &r.learned;
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{}\n",
            r.draw_seed,
            r.redraws,
            r.tx_power_mw_max,
            e.sum_rate_bps_hz,
            r.optimizer.sum_rate_bps_hz,
            r.fraction_of_optimizer,
            e.sensing_shortfall_slots,
            e.slots,
            e.hard_violations,
            e.destination_misses
        ));
    }
    let csv_path = dir.join("draws.csv");
    std::fs::write(&csv_path, csv).map_err(|e| format!("cannot write {}: {e}", csv_path.display()))?;
    let values: Vec<f64> = rows.iter().map(|r| r.fraction_of_optimizer as f64).collect();
    let top = values.iter().copied().fold(1.0f64, f64::max).max(1.0);
    let plot = crate::plots::Histogram {
        title: "learned / optimizer sum rate over drawn instances".into(),
        subtitle: format!(
            "{run} ({}), {} draws from seed {}: mean {:.3}, worst {:.3}, 10th percentile {:.3}",
            s.numeric, s.draws, s.first_draw_seed, s.mean_fraction_of_optimizer, s.worst_fraction_of_optimizer, s.p10_fraction_of_optimizer
        ),
        x_label: "fraction of the draw's own optimiser".into(),
        values,
        range: (0.0, (top * 20.0).ceil() / 20.0),
        bins: ((top * 20.0).ceil() as usize).max(1),
        marks: vec![(s.mean_fraction_of_optimizer as f64, "mean".into()), (0.92, "issue 22's target mean, 0.92".into())],
    };
    let mut files = crate::plots::save_histogram(dir, "draws_fraction", &plot)?;
    files.push(csv_path);
    Ok(files)
}
