//! `sixdma figures render` and `check`: the jobs' outputs → CSVs, figures, RESULTS.md.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::chart::SeriesLabelPosition;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use sixdma_core::blob::Scheme;

use super::plots::{self, MarkerShape, Pt, Spread, XyPlot, color_of};
use super::*;
use crate::train::hdrl::EpisodeRow;

/// `convergence.csv`: every training episode of the default-point runs (long format).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConvergenceRow {
    pub scheme: String,
    pub seed: u64,
    pub episode: u64,
    pub reward_beam: f32,
    pub reward_sixdma: f32,
    pub reward_uav_mean: f32,
    pub sum_rate_bps_hz: f32,
    pub sensing_snr_db: f32,
    pub hard_violations: u32,
}

/// `pmax_sweep.csv`, `tr_sweep.csv`, `patterns.csv`: one policy at one point, over the
/// evaluation episodes (std: sample standard deviation over those episodes).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepRow {
    pub policy: String,
    pub learned: bool,
    pub p_max_mw: u32,
    pub t_r_slots: u32,
    pub pattern: String,
    pub training_seed: u64,
    pub training_episodes: u64,
    pub eval_episodes: u32,
    pub sum_rate_bps_hz_mean: f64,
    pub sum_rate_bps_hz_std: f64,
    pub sensing_snr_db_mean: f64,
    pub sensing_snr_db_std: f64,
    /// Slots whose mean sensing SNR met Γ_min, as a fraction.
    pub sensing_met_fraction: f64,
    pub hard_violations: u32,
    pub destination_misses: u32,
}

/// `latency.csv`: Table III, ours beside the paper's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LatencyCsvRow {
    pub agent: String,
    pub numeric: String,
    pub samples: usize,
    pub latency_us_avg: f64,
    pub latency_us_p99: f64,
    pub latency_us_max: f64,
    pub paper_latency_ms_avg: f64,
    pub paper_latency_ms_p99: f64,
    pub paper_latency_ms_max: f64,
    pub weights: String,
}

/// `trajectory.csv`: positions per slot; `body` is uav1…uavM, surface, or target1…J.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryRow {
    pub policy: String,
    pub slot: usize,
    pub body: String,
    pub x_m: f32,
    pub y_m: f32,
    pub z_m: f32,
}

/// `fraction_of_optimizer.csv`: a policy's mean sum rate over the optimiser's at one point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FractionRow {
    pub sweep: String,
    pub p_max_mw: u32,
    pub t_r_slots: u32,
    pub pattern: String,
    pub policy: String,
    pub sum_rate_bps_hz_mean: f64,
    pub optimizer_sum_rate_bps_hz_mean: f64,
    pub fraction_of_optimizer: f64,
}

/// The paper's Table III (RTX 5060 Ti desktop), ms: agent, avg, P99, max.
pub const PAPER_TABLE_III_MS: [(&str, f64, f64, f64); 6] = [
    ("UAV agent 1", 0.27, 0.514, 0.771),
    ("UAV agent 2", 0.207, 0.443, 0.744),
    ("UAV agent 3", 0.188, 0.365, 0.613),
    ("UAV agent 4", 0.185, 0.387, 0.701),
    ("Beamforming agent", 0.185, 0.396, 0.741),
    ("6DMA agent", 0.288, 0.535, 0.629),
];

/// The CSVs `render` writes, each checked by parsing it as its row type.
pub const CSV_FILES: [&str; 7] =
    ["convergence.csv", "pmax_sweep.csv", "tr_sweep.csv", "patterns.csv", "latency.csv", "trajectory.csv", "fraction_of_optimizer.csv"];

/// The figures `render` writes, each as PNG and SVG.
pub const FIGURES: [&str; 9] = [
    "fig5_reward_beam",
    "fig6_reward_sixdma",
    "fig7_sum_rate_convergence",
    "fig7_trajectory_uav1",
    "trajectory_all_uavs",
    "fig8_sum_rate_vs_pmax",
    "fig9_sensing_snr_vs_pmax",
    "fig10_sum_rate_vs_tr",
    "patterns_rotation_only",
];

/// Every file `render` writes into the output folder.
pub fn expected_files() -> Vec<String> {
    let mut files: Vec<String> = CSV_FILES.iter().map(|s| s.to_string()).collect();
    for f in FIGURES {
        files.push(format!("{f}.png"));
        files.push(format!("{f}.svg"));
    }
    files.push("RESULTS.md".into());
    files
}

/// Every job's outputs, read back.
struct Inputs {
    plan: Plan,
    evals: BTreeMap<String, EvalOutput>,
    metrics: BTreeMap<String, Vec<EpisodeRow>>,
    latency: LatencyOutput,
    trajectory: TrajectoryOutput,
}

fn read_metrics(path: &Path) -> Result<Vec<EpisodeRow>, String> {
    let mut rdr = csv::Reader::from_path(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    rdr.deserialize::<EpisodeRow>().map(|r| r.map_err(|e| format!("{} is corrupt: {e}", path.display()))).collect()
}

fn load(out: &Path) -> Result<Inputs, String> {
    let plan = Plan::read(out)?;
    let k = plan.config.eval_episodes;
    let missing: Vec<&String> = plan.jobs.iter().filter(|id| !is_done(out, id, k)).collect();
    if !missing.is_empty() {
        let list: Vec<String> = missing.iter().map(|id| format!("  {id}")).collect();
        return Err(format!(
            "{} of {} jobs have no output for {k} evaluation episodes in {} (run them, e.g. `cargo xtask figures`, or `sixdma figures job ID --out {} --eval-episodes {k}`):\n{}",
            missing.len(),
            plan.jobs.len(),
            out.display(),
            out.display(),
            list.join("\n")
        ));
    }
    let (mut evals, mut metrics) = (BTreeMap::new(), BTreeMap::new());
    let (mut latency, mut trajectory) = (None, None);
    for job in plan.parsed()? {
        let id = job.id();
        let dir = job_dir(out, &id);
        match job {
            Job::Train { .. } => {
                evals.insert(id.clone(), read_json::<EvalOutput>(&dir.join("eval.json"))?);
                metrics.insert(id.clone(), read_metrics(&run_dir(out, &id).join("metrics.csv"))?);
            }
            Job::Baseline { .. } => {
                evals.insert(id.clone(), read_json::<EvalOutput>(&dir.join("eval.json"))?);
            }
            Job::Latency { .. } => latency = Some(read_json::<LatencyOutput>(&dir.join("latency.json"))?),
            Job::Trajectory { .. } => trajectory = Some(read_json::<TrajectoryOutput>(&dir.join("trajectory.json"))?),
        }
    }
    Ok(Inputs {
        plan,
        evals,
        metrics,
        latency: latency.ok_or("the plan has no latency job")?,
        trajectory: trajectory.ok_or("the plan has no trajectory job")?,
    })
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    if v.len() < 2 {
        return (mean, 0.0);
    }
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

fn sweep_row(e: &EvalOutput) -> SweepRow {
    let rates: Vec<f64> = e.per_episode.iter().map(|x| x.sum_rate_bps_hz as f64).collect();
    let snrs: Vec<f64> = e.per_episode.iter().map(|x| x.sensing_snr_db as f64).collect();
    let (rm, rs) = mean_std(&rates);
    let (sm, ss) = mean_std(&snrs);
    let slots: u32 = e.per_episode.iter().map(|x| x.slots).sum();
    let short: u32 = e.per_episode.iter().map(|x| x.sensing_shortfall_slots).sum();
    SweepRow {
        policy: e.policy.clone(),
        learned: e.learned,
        p_max_mw: e.point.p_max_mw,
        t_r_slots: e.point.t_r_slots,
        pattern: e.point.pattern.tag().into(),
        training_seed: e.seed,
        training_episodes: e.episodes,
        eval_episodes: e.per_episode.len() as u32,
        sum_rate_bps_hz_mean: rm,
        sum_rate_bps_hz_std: rs,
        sensing_snr_db_mean: sm,
        sensing_snr_db_std: ss,
        sensing_met_fraction: if slots == 0 { 0.0 } else { 1.0 - short as f64 / slots as f64 },
        hard_violations: e.per_episode.iter().map(|x| x.hard_violations).sum(),
        destination_misses: e.per_episode.iter().map(|x| x.destination_misses).sum(),
    }
}

/// The learned schemes (training seed 0) and the baselines at each point, in order.
fn rows_at(inp: &Inputs, points: &[GridPoint], schemes: &[Scheme]) -> Result<Vec<SweepRow>, String> {
    let e = inp.plan.config.episodes;
    let mut rows = Vec::new();
    for &point in points {
        let mut ids: Vec<String> = schemes.iter().map(|&scheme| Job::Train { scheme, point, seed: 0, episodes: e }.id()).collect();
        ids.extend(Policy::ALL.iter().map(|&policy| Job::Baseline { policy, point }.id()));
        for id in ids {
            let eval = inp.evals.get(&id).ok_or_else(|| format!("no evaluation of job {id}"))?;
            rows.push(sweep_row(eval));
        }
    }
    Ok(rows)
}

fn write_csv<T: Serialize>(path: &Path, rows: &[T]) -> Result<(), String> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    let bytes = w.into_inner().map_err(|e| e.to_string())?;
    write_atomic(path, &bytes)
}

/// Trailing moving average over `w` values.
pub fn smooth(v: &[f64], w: usize) -> Vec<f64> {
    let w = w.max(1);
    let mut out = Vec::with_capacity(v.len());
    let mut sum = 0.0;
    for i in 0..v.len() {
        sum += v[i];
        if i >= w {
            sum -= v[i - w];
        }
        out.push(sum / (i + 1).min(w) as f64);
    }
    out
}

/// The smoothing window of the convergence figures: 20 episodes for the paper's 1000.
pub fn smoothing_window(episodes: u64) -> usize {
    ((episodes / 50) as usize).max(1)
}

fn convergence_series(rows: &[ConvergenceRow], seeds: u64, w: usize, metric: fn(&ConvergenceRow) -> f32) -> Vec<plots::Series> {
    let mut out = Vec::new();
    for scheme in SCHEMES {
        let name = scheme_name(scheme);
        let per_seed: Vec<Vec<f64>> = (0..seeds)
            .map(|s| smooth(&rows.iter().filter(|r| r.scheme == name && r.seed == s).map(|r| metric(r) as f64).collect::<Vec<_>>(), w))
            .filter(|v| !v.is_empty())
            .collect();
        let n = per_seed.iter().map(Vec::len).min().unwrap_or(0);
        let points = (0..n)
            .map(|i| {
                let vals: Vec<f64> = per_seed.iter().map(|v| v[i]).collect();
                let mean = vals.iter().sum::<f64>() / vals.len() as f64;
                let lo = vals.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                Pt { x: (i + 1) as f64, y: mean, lo, hi }
            })
            .collect();
        out.push(plots::Series { name: name.into(), color: color_of(name), points, spread: Spread::Band, dashed: false });
    }
    out
}

fn sweep_series(rows: &[SweepRow], x: fn(&SweepRow) -> f64, y: fn(&SweepRow) -> (f64, f64)) -> Vec<plots::Series> {
    let mut names: Vec<String> = Vec::new();
    for r in rows {
        if !names.contains(&r.policy) {
            names.push(r.policy.clone());
        }
    }
    names
        .iter()
        .map(|name| {
            let points = rows
                .iter()
                .filter(|r| &r.policy == name)
                .map(|r| {
                    let (m, s) = y(r);
                    Pt { x: x(r), y: m, lo: m - s, hi: m + s }
                })
                .collect();
            let learned = rows.iter().any(|r| &r.policy == name && r.learned);
            plots::Series {
                name: if learned { name.clone() } else { format!("{name} (baseline)") },
                color: color_of(name),
                points,
                spread: Spread::ErrorBars,
                dashed: !learned,
            }
        })
        .collect()
}

/// Log scale when the values span more than a factor 30 (the optimiser beats the learned
/// schemes by orders of magnitude).
fn wants_log(rows: &[SweepRow]) -> bool {
    let pos: Vec<f64> = rows.iter().map(|r| r.sum_rate_bps_hz_mean).filter(|v| *v > 0.0).collect();
    let lo = pos.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = pos.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    pos.len() >= 2 && hi / lo > 30.0
}

fn fractions(sweep: &str, rows: &[SweepRow]) -> Vec<FractionRow> {
    let mut out = Vec::new();
    for r in rows.iter().filter(|r| r.policy != "optimizer") {
        let opt = rows
            .iter()
            .find(|o| o.policy == "optimizer" && o.p_max_mw == r.p_max_mw && o.t_r_slots == r.t_r_slots && o.pattern == r.pattern);
        if let Some(o) = opt {
            out.push(FractionRow {
                sweep: sweep.into(),
                p_max_mw: r.p_max_mw,
                t_r_slots: r.t_r_slots,
                pattern: r.pattern.clone(),
                policy: r.policy.clone(),
                sum_rate_bps_hz_mean: r.sum_rate_bps_hz_mean,
                optimizer_sum_rate_bps_hz_mean: o.sum_rate_bps_hz_mean,
                fraction_of_optimizer: if o.sum_rate_bps_hz_mean > 0.0 {
                    r.sum_rate_bps_hz_mean / o.sum_rate_bps_hz_mean
                } else {
                    f64::NAN
                },
            });
        }
    }
    out
}

fn trajectory_rows(t: &TrajectoryOutput) -> Vec<TrajectoryRow> {
    let mut rows = Vec::new();
    for f in &t.flights {
        for s in &f.slots {
            for (m, p) in s.uav_m.iter().enumerate() {
                rows.push(TrajectoryRow {
                    policy: f.policy.clone(),
                    slot: s.slot,
                    body: format!("uav{}", m + 1),
                    x_m: p[0],
                    y_m: p[1],
                    z_m: p[2],
                });
            }
            let c = s.surface_center_m;
            rows.push(TrajectoryRow { policy: f.policy.clone(), slot: s.slot, body: "surface".into(), x_m: c[0], y_m: c[1], z_m: c[2] });
        }
    }
    for (j, p) in t.targets_m.iter().enumerate() {
        rows.push(TrajectoryRow { policy: "scenario".into(), slot: 0, body: format!("target{}", j + 1), x_m: p[0], y_m: p[1], z_m: p[2] });
    }
    rows
}

fn d3(p: &[f32; 3]) -> [f64; 3] {
    [p[0] as f64, p[1] as f64, p[2] as f64]
}

const UAV_COLORS: [plotters::style::RGBColor; 4] = [
    plotters::style::RGBColor(214, 39, 40),
    plotters::style::RGBColor(31, 119, 180),
    plotters::style::RGBColor(44, 160, 44),
    plotters::style::RGBColor(148, 103, 189),
];

/// The trajectory figure: UAVs `uavs` of the learned flight (solid) and the optimiser's
/// (dashed), with start, destination, the surface and the targets marked.
fn trajectory_plot(t: &TrajectoryOutput, uavs: &[usize], title: &str) -> plots::TrajectoryPlot {
    let mut paths = Vec::new();
    let mut markers = Vec::new();
    for (k, f) in t.flights.iter().enumerate() {
        for &m in uavs {
            let color = UAV_COLORS[m % UAV_COLORS.len()];
            let points: Vec<[f64; 3]> = f.slots.iter().filter_map(|s| s.uav_m.get(m)).map(d3).collect();
            if k == 0 {
                if let Some(p) = points.first() {
                    markers.push(plots::Marker3 { label: format!("start {}", m + 1), color, at: *p, shape: MarkerShape::Circle });
                }
                if let Some(p) = points.last() {
                    markers.push(plots::Marker3 { label: format!("end {}", m + 1), color, at: *p, shape: MarkerShape::Circle });
                }
                if let Some(p) = t.uav_end_m.get(m) {
                    markers.push(plots::Marker3 {
                        label: format!("destination {}", m + 1),
                        color,
                        at: d3(p),
                        shape: MarkerShape::Triangle,
                    });
                }
            }
            let color = if k == 0 { color } else { plotters::style::RGBColor(color.0 / 2, color.1 / 2, color.2 / 2) };
            let policy = f.policy.split(' ').next().unwrap_or_default();
            paths.push(plots::Path3 { name: format!("UAV {} {policy}", m + 1), color, points, dashed: k > 0 });
        }
    }
    if let Some(s) = t.flights.first().and_then(|f| f.slots.first()) {
        markers.push(plots::Marker3 {
            label: "6DMA surface".into(),
            color: plotters::style::RGBColor(0, 0, 0),
            at: d3(&s.surface_center_m),
            shape: MarkerShape::Square,
        });
    }
    for (j, p) in t.targets_m.iter().enumerate() {
        markers.push(plots::Marker3 {
            label: format!("target {}", j + 1),
            color: plotters::style::RGBColor(255, 127, 14),
            at: d3(p),
            shape: MarkerShape::Cross,
        });
    }
    plots::TrajectoryPlot {
        title: title.into(),
        subtitle: format!(
            "evaluation seed {}; solid: learned (proposed, training seed 0), dashed: optimiser baseline; metres",
            t.eval_seed
        ),
        paths,
        markers,
    }
}

fn pm(m: f64, s: f64) -> String {
    format!("{} ± {}", plots::fmt_num(m), plots::fmt_num(s))
}

/// A markdown table of one metric: rows = points, columns = policies.
fn table(rows: &[SweepRow], key: fn(&SweepRow) -> String, key_name: &str, val: fn(&SweepRow) -> (f64, Option<f64>)) -> String {
    let mut policies: Vec<String> = Vec::new();
    let mut keys: Vec<String> = Vec::new();
    for r in rows {
        if !policies.contains(&r.policy) {
            policies.push(r.policy.clone());
        }
        if !keys.contains(&key(r)) {
            keys.push(key(r));
        }
    }
    let mut s = format!("| {key_name} | {} |\n|---|{}\n", policies.join(" | "), "---|".repeat(policies.len()));
    for k in &keys {
        let cells: Vec<String> = policies
            .iter()
            .map(|p| {
                rows.iter()
                    .find(|r| &r.policy == p && &key(r) == k)
                    .map(|r| match val(r) {
                        (m, Some(sd)) => pm(m, sd),
                        (m, None) => plots::fmt_num(m),
                    })
                    .unwrap_or_default()
            })
            .collect();
        let _ = writeln!(s, "| {k} | {} |", cells.join(" | "));
    }
    s
}

/// "Proposed ≥ X at a of n points": measured, with losses and statistical ties named.
fn wins_and_losses(sweep: &str, rows: &[SweepRow], key: fn(&SweepRow) -> String) -> String {
    let mut s = String::new();
    let proposed: Vec<&SweepRow> = rows.iter().filter(|r| r.policy == "proposed").collect();
    let mut others: Vec<String> = Vec::new();
    for r in rows {
        if r.policy != "proposed" && !others.contains(&r.policy) {
            others.push(r.policy.clone());
        }
    }
    for other in &others {
        let (mut wins, mut losses, mut ties) = (Vec::new(), Vec::new(), Vec::new());
        for p in &proposed {
            let Some(o) = rows.iter().find(|r| &r.policy == other && key(r) == key(p)) else { continue };
            // Two standard errors of the difference of the means: below that, a tie.
            let se = ((p.sum_rate_bps_hz_std.powi(2) / p.eval_episodes.max(1) as f64)
                + (o.sum_rate_bps_hz_std.powi(2) / o.eval_episodes.max(1) as f64))
                .sqrt();
            let d = p.sum_rate_bps_hz_mean - o.sum_rate_bps_hz_mean;
            if d.abs() <= 2.0 * se {
                ties.push(key(p));
            } else if d > 0.0 {
                wins.push(key(p));
            } else {
                losses.push(key(p));
            }
        }
        let n = wins.len() + losses.len() + ties.len();
        let list = |v: &[String]| if v.is_empty() { "none".to_string() } else { v.join(", ") };
        let _ = writeln!(
            s,
            "- {sweep}: proposed vs **{other}**: higher sum rate at {} of {n} points ({}), lower at {} ({}), within 2 standard errors at {} ({}).",
            wins.len(),
            list(&wins),
            losses.len(),
            list(&losses),
            ties.len(),
            list(&ties)
        );
    }
    // The paper's claimed order: proposed > TD3 > rotation-only, circular-only > FPA.
    let mut holds = Vec::new();
    let mut fails = Vec::new();
    for p in &proposed {
        let at = |name: &str| rows.iter().find(|r| r.policy == name && key(r) == key(p)).map(|r| r.sum_rate_bps_hz_mean);
        if let (Some(a), Some(b), Some(c1), Some(c2), Some(d)) =
            (at("proposed"), at("td3"), at("rotation-only"), at("circular-only"), at("fpa"))
        {
            if a > b && b > c1.max(c2) && c1.min(c2) > d {
                holds.push(key(p));
            } else {
                fails.push(key(p));
            }
        }
    }
    let _ = writeln!(
        s,
        "- {sweep}: the paper's order proposed > TD3 > rotation-only, circular-only > FPA (on the means) holds at {} of {} points{}.",
        holds.len(),
        holds.len() + fails.len(),
        if fails.is_empty() { String::new() } else { format!("; not at {}", fails.join(", ")) }
    );
    s
}

fn img(name: &str) -> String {
    format!("![{name}]({name}.png)\n")
}

/// Reads every job's outputs in `out` and writes the CSVs, the figures and RESULTS.md there.
/// Returns the files written.
pub fn render(out: &Path) -> Result<Vec<PathBuf>, String> {
    let inp = load(out)?;
    let cfg = inp.plan.config.clone();
    let e = cfg.episodes;
    let mut written = Vec::new();

    // Convergence (Figs. 5–7): every seed of every scheme at the default point.
    let mut conv = Vec::new();
    for seed in 0..cfg.seeds {
        for scheme in SCHEMES {
            let id = Job::Train { scheme, point: DEFAULT_POINT, seed, episodes: e }.id();
            let rows = inp.metrics.get(&id).ok_or_else(|| format!("no metrics of job {id}"))?;
            for r in rows {
                conv.push(ConvergenceRow {
                    scheme: scheme_name(scheme).into(),
                    seed,
                    episode: r.episode,
                    reward_beam: r.reward_beam,
                    reward_sixdma: r.reward_sixdma,
                    reward_uav_mean: r.reward_uav_mean,
                    sum_rate_bps_hz: r.sum_rate_bps_hz_mean,
                    sensing_snr_db: r.sensing_snr_db_mean,
                    hard_violations: r.hard_violations,
                });
            }
        }
    }
    let csv_path = |name: &str| out.join(name);
    write_csv(&csv_path("convergence.csv"), &conv)?;
    let w = smoothing_window(e);
    let band = format!("{w}-episode moving average; line: mean over {} seeds, band: min–max", cfg.seeds);
    for (name, title, y_label, metric) in [
        (
            "fig5_reward_beam",
            "Fig. 5: beamforming agent reward",
            "episode reward (beamforming agent)",
            (|r: &ConvergenceRow| r.reward_beam) as fn(&ConvergenceRow) -> f32,
        ),
        ("fig6_reward_sixdma", "Fig. 6: 6DMA agent reward", "episode reward (6DMA agent)", |r: &ConvergenceRow| r.reward_sixdma),
        ("fig7_sum_rate_convergence", "Fig. 7: sum rate during training", "mean sum rate (bit/s/Hz)", |r: &ConvergenceRow| {
            r.sum_rate_bps_hz
        }),
    ] {
        let plot = XyPlot {
            title: title.into(),
            subtitle: format!("default point (P_max 40 mW, T_r 10); {band}"),
            legend: SeriesLabelPosition::LowerRight,
            x_label: "training episode".into(),
            y_label: y_label.into(),
            series: convergence_series(&conv, cfg.seeds, w, metric),
            hline: None,
            log_y: false,
            x_categories: None,
        };
        written.extend(plots::save_xy(out, name, &plot)?);
    }

    // Trajectory (Fig. 7's flight figure).
    let traj = &inp.trajectory;
    write_csv(&csv_path("trajectory.csv"), &trajectory_rows(traj))?;
    written.extend(plots::save_trajectory(
        out,
        "fig7_trajectory_uav1",
        &trajectory_plot(traj, &[0], "Fig. 7 (trajectory): the first UAV"),
    )?);
    written.extend(plots::save_trajectory(
        out,
        "trajectory_all_uavs",
        &trajectory_plot(traj, &(0..UAVS).collect::<Vec<_>>(), "Trajectories of all UAVs"),
    )?);

    // P_max sweep (Figs. 8, 9) and T_r sweep (Fig. 10), baselines included.
    let p_points: Vec<GridPoint> = cfg.p_max_grid_mw.iter().map(|&p| GridPoint { p_max_mw: p, ..DEFAULT_POINT }).collect();
    let t_points: Vec<GridPoint> = cfg.t_r_grid_slots.iter().map(|&t| GridPoint { t_r_slots: t, ..DEFAULT_POINT }).collect();
    let p_rows = rows_at(&inp, &p_points, &SCHEMES)?;
    let t_rows = rows_at(&inp, &t_points, &SCHEMES)?;
    write_csv(&csv_path("pmax_sweep.csv"), &p_rows)?;
    write_csv(&csv_path("tr_sweep.csv"), &t_rows)?;
    let gamma_min_db = ScenarioFile::parse(DEFAULT_TOML)?.sensing.snr_db_min;
    let err = format!("error bars: ±1 std over {} evaluation episodes", cfg.eval_episodes);
    let rate = |r: &SweepRow| (r.sum_rate_bps_hz_mean, r.sum_rate_bps_hz_std);
    let snr = |r: &SweepRow| (r.sensing_snr_db_mean, r.sensing_snr_db_std);
    let log_note = |rows: &[SweepRow]| if wants_log(rows) { " (log scale)" } else { "" };
    written.extend(plots::save_xy(
        out,
        "fig8_sum_rate_vs_pmax",
        &XyPlot {
            title: "Fig. 8: sum rate versus P_max (T_r = 10)".into(),
            subtitle: format!("{err}; dashed: baselines"),
            legend: SeriesLabelPosition::MiddleRight,
            x_label: "P_max (mW)".into(),
            y_label: format!("mean sum rate (bit/s/Hz){}", log_note(&p_rows)),
            series: sweep_series(&p_rows, |r| r.p_max_mw as f64, rate),
            hline: None,
            log_y: wants_log(&p_rows),
            x_categories: None,
        },
    )?);
    written.extend(plots::save_xy(
        out,
        "fig9_sensing_snr_vs_pmax",
        &XyPlot {
            title: "Fig. 9: mean sensing SNR versus P_max (T_r = 10)".into(),
            subtitle: format!("{err}; dashed: baselines"),
            legend: SeriesLabelPosition::LowerRight,
            x_label: "P_max (mW)".into(),
            y_label: "mean sensing SNR (dB)".into(),
            series: sweep_series(&p_rows, |r| r.p_max_mw as f64, snr),
            hline: Some((gamma_min_db, format!("Γ_min = {gamma_min_db} dB"))),
            log_y: false,
            x_categories: None,
        },
    )?);
    written.extend(plots::save_xy(
        out,
        "fig10_sum_rate_vs_tr",
        &XyPlot {
            title: "Fig. 10: sum rate versus T_r (P_max = 40 mW)".into(),
            subtitle: format!("{err}; dashed: baselines"),
            legend: SeriesLabelPosition::MiddleRight,
            x_label: "6DMA update period T_r (slots)".into(),
            y_label: format!("mean sum rate (bit/s/Hz){}", log_note(&t_rows)),
            series: sweep_series(&t_rows, |r| r.t_r_slots as f64, rate),
            hline: None,
            log_y: wants_log(&t_rows),
            x_categories: None,
        },
    )?);

    // Element patterns for the rotation-only scheme (and the baselines) at the default point.
    let pattern_points = [DEFAULT_POINT, GridPoint { pattern: Pattern::ThreeGpp, ..DEFAULT_POINT }];
    let pat_rows = rows_at(&inp, &pattern_points, &[Scheme::RotationOnly])?;
    write_csv(&csv_path("patterns.csv"), &pat_rows)?;
    let categories: Vec<String> = ["rotation-only", "heuristic", "optimizer"].iter().map(|s| s.to_string()).collect();
    let pattern_series = pattern_points
        .iter()
        .enumerate()
        .map(|(k, point)| {
            let tag = point.pattern.tag();
            let points = categories
                .iter()
                .enumerate()
                .filter_map(|(i, c)| pat_rows.iter().find(|r| &r.policy == c && r.pattern == tag).map(|r| (i, r)))
                .map(|(i, r)| Pt {
                    x: i as f64 + if k == 0 { -0.08 } else { 0.08 },
                    y: r.sum_rate_bps_hz_mean,
                    lo: r.sum_rate_bps_hz_mean - r.sum_rate_bps_hz_std,
                    hi: r.sum_rate_bps_hz_mean + r.sum_rate_bps_hz_std,
                })
                .collect();
            plots::Series {
                name: if tag == "iso" { "isotropic elements".into() } else { "3GPP elements (8 dBi)".into() },
                color: color_of(tag),
                points,
                spread: Spread::ErrorBars,
                dashed: false,
            }
        })
        .collect();
    written.extend(plots::save_xy(
        out,
        "patterns_rotation_only",
        &XyPlot {
            title: "Element patterns: isotropic versus 3GPP".into(),
            subtitle: format!("rotation-only scheme (learned) and the baselines at P_max 40 mW, T_r 10; {err}"),
            legend: SeriesLabelPosition::UpperLeft,
            x_label: "policy".into(),
            y_label: format!("mean sum rate (bit/s/Hz){}", log_note(&pat_rows)),
            series: pattern_series,
            hline: None,
            log_y: wants_log(&pat_rows),
            x_categories: Some(categories),
        },
    )?);

    // Fraction of the optimiser's sum rate.
    let mut frac = fractions("p_max", &p_rows);
    frac.extend(fractions("t_r", &t_rows));
    frac.extend(fractions("pattern", &pat_rows));
    write_csv(&csv_path("fraction_of_optimizer.csv"), &frac)?;

    // Table III.
    let lat: Vec<LatencyCsvRow> = inp
        .latency
        .rows
        .iter()
        .map(|r| {
            let paper = PAPER_TABLE_III_MS.iter().find(|p| p.0 == r.agent).copied().unwrap_or(("", f64::NAN, f64::NAN, f64::NAN));
            LatencyCsvRow {
                agent: r.agent.clone(),
                numeric: r.numeric.clone(),
                samples: r.samples,
                latency_us_avg: r.latency_us_avg,
                latency_us_p99: r.latency_us_p99,
                latency_us_max: r.latency_us_max,
                paper_latency_ms_avg: paper.1,
                paper_latency_ms_p99: paper.2,
                paper_latency_ms_max: paper.3,
                weights: inp.latency.weights.clone(),
            }
        })
        .collect();
    write_csv(&csv_path("latency.csv"), &lat)?;
    for name in CSV_FILES {
        written.push(out.join(name));
    }

    let md = results_md(out, &inp, &conv, &p_rows, &t_rows, &pat_rows, &frac, &lat)?;
    write_atomic(&out.join("RESULTS.md"), md.as_bytes())?;
    written.push(out.join("RESULTS.md"));
    Ok(written)
}

#[allow(clippy::too_many_arguments)]
fn results_md(
    out: &Path,
    inp: &Inputs,
    conv: &[ConvergenceRow],
    p_rows: &[SweepRow],
    t_rows: &[SweepRow],
    pat_rows: &[SweepRow],
    frac: &[FractionRow],
    lat: &[LatencyCsvRow],
) -> Result<String, String> {
    let cfg = &inp.plan.config;
    let e = cfg.episodes;
    let w = smoothing_window(e);
    let mut s = String::new();
    let mut command = String::from("cargo xtask figures");
    let default = if cfg.quick { PlanConfig::quick() } else { PlanConfig::full() };
    if cfg.quick {
        command.push_str(" --quick");
    }
    if cfg.episodes != default.episodes {
        let _ = write!(command, " --episodes {}", cfg.episodes);
    }
    if cfg.seeds != default.seeds {
        let _ = write!(command, " --seeds {}", cfg.seeds);
    }
    if out != Path::new("results") {
        let _ = write!(command, " --out {}", out.display());
    }
    let _ = writeln!(s, "# Section V reproduction{}\n", if cfg.quick { " (QUICK MODE: a pipeline check, not results)" } else { "" });
    let _ = writeln!(s, "Generated by `sixdma figures render` from the job outputs; regenerate with `{command}`. Do not edit by hand.\n");
    let _ = writeln!(s, "| setting | value |\n|---|---|");
    let _ = writeln!(s, "| training episodes per run | {e} (the paper: 1000) |");
    let _ = writeln!(s, "| training seeds (convergence figures) | {} (sweeps use seed 0) |", cfg.seeds);
    let _ = writeln!(
        s,
        "| evaluation episodes per point | {} (seeds {EVAL_SEED}…{}; the paper: 20 executions) |",
        cfg.eval_episodes,
        EVAL_SEED + cfg.eval_episodes as u64 - 1
    );
    let _ = writeln!(s, "| P_max grid (T_r = 10) | {} mW |", cfg.p_max_grid_mw.iter().map(u32::to_string).collect::<Vec<_>>().join(", "));
    let _ = writeln!(
        s,
        "| T_r grid (P_max = 40 mW) | {} slots |",
        cfg.t_r_grid_slots.iter().map(u32::to_string).collect::<Vec<_>>().join(", ")
    );
    let _ = writeln!(s, "| jobs | {} (list: `jobs.txt`) |", inp.plan.jobs.len());
    let _ = writeln!(s, "| latency repeats | {} timed forward passes per agent and numeric mode |\n", cfg.latency_repeats);
    let _ = writeln!(
        s,
        "Every learned point is one trained run (training seed 0) evaluated through the core's controller (`run_slot` on the exported f32 blobs, as the firmware runs it); \
         baselines (`heuristic`, `optimizer`) act with the proposed scheme's full 6DMA freedom. \
         Error bars: ±1 sample standard deviation over the {} evaluation episodes (spread of the episodes, not of training). \
         Sum-rate axes switch to log scale when values span more than 30×.\n",
        cfg.eval_episodes
    );

    let _ = writeln!(s, "## Figs. 5–7: convergence at the default point (P_max 40 mW, T_r 10)\n");
    let _ = writeln!(
        s,
        "Smoothed with a {w}-episode trailing moving average; line: mean over the {} training seeds, band: their min–max. Data: `convergence.csv`.\n",
        cfg.seeds
    );
    s.push_str(&img("fig5_reward_beam"));
    s.push_str(&img("fig6_reward_sixdma"));
    s.push_str(&img("fig7_sum_rate_convergence"));
    let _ = writeln!(s, "\nLast {w} training episodes, mean over seeds, and the evaluation (through the core) of every seed's run:\n");
    let _ = writeln!(
        s,
        "| scheme | training sum rate (last {w}) | beam reward | 6DMA reward | evaluated sum rate per seed (bit/s/Hz) |\n|---|---|---|---|---|"
    );
    for scheme in SCHEMES {
        let name = scheme_name(scheme);
        let tail = |f: fn(&ConvergenceRow) -> f32| {
            let v: Vec<f64> = (0..cfg.seeds)
                .flat_map(|seed| {
                    let rows: Vec<&ConvergenceRow> = conv.iter().filter(|r| r.scheme == name && r.seed == seed).collect();
                    let skip = rows.len().saturating_sub(w);
                    rows.into_iter().skip(skip).map(f).map(f64::from).collect::<Vec<_>>()
                })
                .collect();
            plots::fmt_num(mean_std(&v).0)
        };
        let evals: Vec<String> = (0..cfg.seeds)
            .filter_map(|seed| inp.evals.get(&Job::Train { scheme, point: DEFAULT_POINT, seed, episodes: e }.id()))
            .map(|ev| {
                let r = sweep_row(ev);
                pm(r.sum_rate_bps_hz_mean, r.sum_rate_bps_hz_std)
            })
            .collect();
        let _ = writeln!(
            s,
            "| {name} | {} | {} | {} | {} |",
            tail(|r| r.sum_rate_bps_hz),
            tail(|r| r.reward_beam),
            tail(|r| r.reward_sixdma),
            evals.join("; ")
        );
    }

    let _ = writeln!(s, "\n## Fig. 7 (trajectory): the first UAV, and all UAVs\n");
    let _ = writeln!(
        s,
        "The proposed scheme's run (seed 0) through the core on evaluation seed {EVAL_SEED}, solid; the optimiser baseline on the same seed, dashed. Circles: start and end, triangles: destinations, the large dot: the 6DMA surface, crosses: the targets. Data: `trajectory.csv`.\n"
    );
    s.push_str(&img("fig7_trajectory_uav1"));
    s.push_str(&img("trajectory_all_uavs"));

    let _ = writeln!(s, "\n## Figs. 8, 9: sum rate and mean sensing SNR versus P_max (T_r = 10)\n");
    let mut feasibility = String::from(
        "| P_max (mW) | best mean sensing SNR at full power, rest pose | Γ_min feasible | comm-only MRT SNR at start |\n|---|---|---|---|\n",
    );
    let (mut feasible, mut infeasible) = (Vec::new(), Vec::new());
    for &p in &cfg.p_max_grid_mw {
        let point = GridPoint { p_max_mw: p, ..DEFAULT_POINT };
        let r = crate::feasibility::check(&point.scenario()?)?;
        if r.feasible {
            feasible.push(p.to_string())
        } else {
            infeasible.push(p.to_string())
        }
        let _ = writeln!(
            feasibility,
            "| {p} | {:+.2} dB | {} | {:+.2} dB |",
            r.mean_snr_db_max,
            if r.feasible { "yes" } else { "no" },
            r.mean_snr_db_comm_only_start
        );
    }
    let or_none = |v: &[String]| if v.is_empty() { "none".to_string() } else { format!("{} mW", v.join(", ")) };
    let _ = writeln!(
        s,
        "Why {} mW: the grid contains the paper's default 40 mW and crosses the edge of the sensing constraint's feasibility, \
         so the figures show both regimes. With the shipped targets, Γ_min = {} dB can be met from the rest pose at {} and cannot at {} \
         (`sixdma scenario check` per point; a moving surface or closer UAVs can do better):\n",
        cfg.p_max_grid_mw.iter().map(u32::to_string).collect::<Vec<_>>().join(", "),
        ScenarioFile::parse(DEFAULT_TOML)?.sensing.snr_db_min,
        or_none(&feasible),
        or_none(&infeasible)
    );
    s.push_str(&feasibility);
    s.push('\n');
    s.push_str(&img("fig8_sum_rate_vs_pmax"));
    s.push_str(&img("fig9_sensing_snr_vs_pmax"));
    let _ = writeln!(s, "\nSum rate (bit/s/Hz, mean ± std over evaluation episodes; data: `pmax_sweep.csv`):\n");
    s.push_str(&table(p_rows, |r| r.p_max_mw.to_string(), "P_max (mW)", |r| (r.sum_rate_bps_hz_mean, Some(r.sum_rate_bps_hz_std))));
    let _ = writeln!(s, "\nMean sensing SNR (dB):\n");
    s.push_str(&table(p_rows, |r| r.p_max_mw.to_string(), "P_max (mW)", |r| (r.sensing_snr_db_mean, Some(r.sensing_snr_db_std))));
    let _ = writeln!(s, "\nSlots meeting Γ_min (fraction):\n");
    s.push_str(&table(p_rows, |r| r.p_max_mw.to_string(), "P_max (mW)", |r| (r.sensing_met_fraction, None)));

    let _ = writeln!(s, "\n## Fig. 10: sum rate versus T_r (P_max = 40 mW)\n");
    s.push_str(&img("fig10_sum_rate_vs_tr"));
    let _ = writeln!(s, "\nSum rate (bit/s/Hz; data: `tr_sweep.csv`):\n");
    s.push_str(&table(t_rows, |r| r.t_r_slots.to_string(), "T_r (slots)", |r| (r.sum_rate_bps_hz_mean, Some(r.sum_rate_bps_hz_std))));

    let _ = writeln!(s, "\n## Table III: inference latency per agent\n");
    let _ = writeln!(
        s,
        "Ours: wall time of one actor forward pass of the core (`Controller::infer_*`, f32 and Q16.16 fixed point) on this CPU, timed call by call with `std::time::Instant` over {} calls on real observations; weights: {}. \
         Paper: RTX 5060 Ti desktop (PyTorch), avg 0.185–0.288 ms, P99 0.365–0.535 ms, max < 0.78 ms. Data: `latency.csv`. \
         Under `cargo xtask figures` the latency job runs alone, after every other job.\n",
        cfg.latency_repeats, inp.latency.weights
    );
    let _ = writeln!(
        s,
        "| agent | ours f32 avg / P99 / max (ms) | ours fixed avg / P99 / max (ms) | paper avg / P99 / max (ms) |\n|---|---|---|---|"
    );
    for (agent, pa, pp, px) in PAPER_TABLE_III_MS {
        let ours = |numeric: &str| {
            lat.iter()
                .find(|r| r.agent == agent && r.numeric == numeric)
                .map(|r| format!("{:.4} / {:.4} / {:.4}", r.latency_us_avg / 1e3, r.latency_us_p99 / 1e3, r.latency_us_max / 1e3))
                .unwrap_or_else(|| "—".into())
        };
        let _ = writeln!(s, "| {agent} | {} | {} | {pa} / {pp} / {px} |", ours("f32"), ours("fixed"));
    }

    let _ = writeln!(s, "\n## Beyond the paper\n");
    let _ = writeln!(
        s,
        "The heuristic and optimiser baselines are on Figs. 8–10 (dashed). The learned schemes' sum rate as a fraction of the optimiser's at the same point (data: `fraction_of_optimizer.csv`):\n"
    );
    let mut policies: Vec<String> = Vec::new();
    for f in frac {
        if !policies.contains(&f.policy) {
            policies.push(f.policy.clone());
        }
    }
    let _ = writeln!(s, "| sweep | point | {} |\n|---|---|{}", policies.join(" | "), "---|".repeat(policies.len()));
    let mut seen: Vec<(String, u32, u32, String)> = Vec::new();
    for f in frac {
        let key = (f.sweep.clone(), f.p_max_mw, f.t_r_slots, f.pattern.clone());
        if seen.contains(&key) {
            continue;
        }
        seen.push(key.clone());
        let cells: Vec<String> = policies
            .iter()
            .map(|p| {
                frac.iter()
                    .find(|g| (g.sweep.clone(), g.p_max_mw, g.t_r_slots, g.pattern.clone()) == key && &g.policy == p)
                    .map(|g| format!("{:.3}", g.fraction_of_optimizer))
                    .unwrap_or_default()
            })
            .collect();
        let _ = writeln!(s, "| {} | {} mW, T_r {}, {} | {} |", f.sweep, f.p_max_mw, f.t_r_slots, f.pattern, cells.join(" | "));
    }
    let _ = writeln!(
        s,
        "\nElement patterns, rotation-only scheme (learned) and the baselines, isotropic versus 3GPP (8 dBi, 65°, 30 dB) elements at the default point (data: `patterns.csv`):\n"
    );
    s.push_str(&img("patterns_rotation_only"));
    s.push('\n');
    s.push_str(&table(pat_rows, |r| r.pattern.clone(), "pattern", |r| (r.sum_rate_bps_hz_mean, Some(r.sum_rate_bps_hz_std))));

    let _ = writeln!(s, "\n## Where the proposed scheme wins and loses (measured, sum rate)\n");
    let _ = writeln!(
        s,
        "Computed from the tables above: \"higher\"/\"lower\" needs the difference of the means to exceed two standard errors of that difference (std/√{} per side).\n",
        cfg.eval_episodes
    );
    s.push_str(&wins_and_losses("P_max sweep", p_rows, |r| format!("{} mW", r.p_max_mw)));
    s.push_str(&wins_and_losses("T_r sweep", t_rows, |r| format!("T_r {}", r.t_r_slots)));
    let violations: u32 = p_rows.iter().chain(t_rows).chain(pat_rows).map(|r| r.hard_violations).sum();
    let _ = writeln!(s, "- Hard-constraint violations over all evaluated episodes of all sweeps: {violations}.");
    Ok(s)
}

fn check_csv<T: DeserializeOwned + Serialize>(path: &Path) -> Result<usize, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let header = text.lines().next().unwrap_or_default().to_string();
    let mut rdr = csv::Reader::from_reader(text.as_bytes());
    let rows: Vec<T> = rdr.deserialize::<T>().collect::<Result<_, _>>().map_err(|e| format!("{}: does not parse: {e}", path.display()))?;
    let first = rows.first().ok_or_else(|| format!("{}: no data rows", path.display()))?;
    // The header must be exactly the row type's (names and order).
    let mut w = csv::Writer::from_writer(Vec::new());
    w.serialize(first).map_err(|e| e.to_string())?;
    let bytes = w.into_inner().map_err(|e| e.to_string())?;
    let expected = String::from_utf8_lossy(&bytes).lines().next().unwrap_or_default().to_string();
    if header != expected {
        return Err(format!("{}: header `{header}` is not the expected `{expected}`", path.display()));
    }
    Ok(rows.len())
}

/// Every expected file exists (images non-empty), every CSV parses with its header and has
/// a row. Returns a summary, or every problem found.
pub fn check(out: &Path) -> Result<String, String> {
    let mut problems = Vec::new();
    let mut rows_total = 0;
    for name in expected_files() {
        let path = out.join(&name);
        match std::fs::metadata(&path) {
            Err(_) => problems.push(format!("{}: missing", path.display())),
            Ok(m) if m.len() == 0 => problems.push(format!("{}: empty", path.display())),
            Ok(_) => {}
        }
    }
    for name in CSV_FILES {
        let path = out.join(name);
        if !path.exists() {
            continue;
        }
        let n = match name {
            "convergence.csv" => check_csv::<ConvergenceRow>(&path),
            "pmax_sweep.csv" | "tr_sweep.csv" | "patterns.csv" => check_csv::<SweepRow>(&path),
            "latency.csv" => check_csv::<LatencyCsvRow>(&path),
            "trajectory.csv" => check_csv::<TrajectoryRow>(&path),
            _ => check_csv::<FractionRow>(&path),
        };
        match n {
            Ok(n) => rows_total += n,
            Err(e) => problems.push(e),
        }
    }
    for f in FIGURES {
        let png = out.join(format!("{f}.png"));
        if let Ok(bytes) = std::fs::read(&png)
            && !bytes.starts_with(b"\x89PNG")
        {
            problems.push(format!("{}: not a PNG", png.display()));
        }
    }
    if problems.is_empty() {
        Ok(format!(
            "figures check: {} files present in {}, {} CSVs parse ({rows_total} rows)",
            expected_files().len(),
            out.display(),
            CSV_FILES.len()
        ))
    } else {
        Err(format!("figures check failed in {}:\n  {}", out.display(), problems.join("\n  ")))
    }
}
