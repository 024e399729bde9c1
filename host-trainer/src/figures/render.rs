//! `sixdma figures render` and `check`: the jobs' outputs → CSVs, figures, RESULTS.md.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::chart::SeriesLabelPosition;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use sixdma_core::blob::Scheme;

use super::*;
use crate::learn::hdrl::EpisodeRow;
use crate::plots::{self, MarkerShape, Pt, Spread, XyPlot, color_of};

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
    /// The series: a scheme (the default method), `proposed, Algorithm 1` (the paper's
    /// method), `heuristic`, or `optimizer` / `optimizer, SCHEME` (a scheme's ceiling).
    pub policy: String,
    /// The learned scheme, or whose 6DMA freedom the baseline had.
    pub scheme: String,
    /// `teacher`, `reward` or `baseline`.
    pub method: String,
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
    #[serde(default)]
    pub latency_us_median: f64,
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

/// `fraction_of_optimizer.csv`: a policy's mean sum rate over the optimiser's at one point,
/// with the proposed scheme's freedom and with its own scheme's (its own ceiling).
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
    /// The optimiser under this policy's own scheme (td3: the proposed scheme's freedom).
    pub ceiling_sum_rate_bps_hz_mean: f64,
    pub fraction_of_own_ceiling: f64,
}

/// `sixdma_value.csv`: the 6DMA value at the optimiser, each scheme's ceiling over fpa's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValueRow {
    pub sweep: String,
    pub p_max_mw: u32,
    pub t_r_slots: u32,
    pub pattern: String,
    pub fpa_sum_rate_bps_hz_mean: f64,
    pub proposed_over_fpa: f64,
    pub rotation_only_over_fpa: f64,
    pub circular_only_over_fpa: f64,
}

/// `teacher_rounds.csv`: the default method's DAgger rounds at the scenario's own point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeacherRoundRow {
    pub scheme: String,
    pub seed: u64,
    pub round: u32,
    /// `teacher` (round 0), `student` (DAgger) or `polish`.
    pub rollout: String,
    pub validation_sum_rate_bps_hz: f32,
    /// Over the optimiser on the validation episodes (seeds 2 000 000 …, not evaluation's).
    pub validation_fraction: f32,
    pub kept: bool,
    pub seconds: f32,
}

/// `imperfect_information.csv`: one policy at one error level (the scenario's own point).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErrorCsvRow {
    pub level: usize,
    /// NMSE of the CSI the deciders see, dB (empty: perfect).
    pub csi_error_db: Option<f32>,
    pub position_error_m: f32,
    pub policy: String,
    pub episodes: u32,
    pub sum_rate_bps_hz_mean: f32,
    pub sensing_met_fraction: f32,
    pub hard_violations: u32,
    pub destination_misses: u32,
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
pub const CSV_FILES: [&str; 10] = [
    "convergence.csv",
    "pmax_sweep.csv",
    "tr_sweep.csv",
    "patterns.csv",
    "latency.csv",
    "trajectory.csv",
    "fraction_of_optimizer.csv",
    "sixdma_value.csv",
    "teacher_rounds.csv",
    "imperfect_information.csv",
];

/// The figures `render` writes, each as PNG and SVG.
pub const FIGURES: [&str; 13] = [
    "fig5_reward_beam",
    "fig6_reward_sixdma",
    "fig7_sum_rate_convergence",
    "teacher_rounds",
    "fig7_trajectory_uav1",
    "trajectory_all_uavs",
    "fig8_sum_rate_vs_pmax",
    "fig9_sensing_snr_vs_pmax",
    "fig10_sum_rate_vs_tr",
    "patterns_rotation_only",
    "sixdma_value_pmax",
    "imperfect_information_sum_rate",
    "imperfect_information_gamma_met",
];

/// What `render` copies from the held-out draws' job (a base scenario with a distribution).
pub const DRAWS_FILES: [&str; 3] = ["draws.csv", "draws_fraction.png", "draws_fraction.svg"];

/// Every file `render` writes into the output folder (and [`DRAWS_FILES`] where the plan has
/// a draws job).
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
    /// Reward-learning runs' episodes.
    metrics: BTreeMap<String, Vec<EpisodeRow>>,
    /// Teacher runs' rounds.
    rounds: BTreeMap<String, Vec<crate::learn::teacher::RoundRow>>,
    latency: LatencyOutput,
    trajectory: TrajectoryOutput,
    errors: ErrorsOutput,
    /// Figs. 8–9's one-controller line.
    one_controller: OneControllerOutput,
    /// The held-out draws (a base scenario with a distribution only), and their job's folder.
    draws: Option<(DrawsOutput, std::path::PathBuf)>,
}

fn read_rows<T: DeserializeOwned>(path: &Path) -> Result<Vec<T>, String> {
    let mut rdr = csv::Reader::from_path(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    rdr.deserialize::<T>().map(|r| r.map_err(|e| format!("{} is corrupt: {e}", path.display()))).collect()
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
    let (mut evals, mut metrics, mut rounds) = (BTreeMap::new(), BTreeMap::new(), BTreeMap::new());
    let (mut latency, mut trajectory, mut errors, mut one_controller, mut draws) = (None, None, None, None, None);
    for job in plan.parsed()? {
        let id = job.id();
        let dir = job_dir(out, &id);
        match job {
            Job::Train { method, .. } => {
                evals.insert(id.clone(), read_json::<EvalOutput>(&dir.join("eval.json"))?);
                match method {
                    Method::Reward { .. } => {
                        metrics.insert(id.clone(), read_rows(&run_dir(out, &id).join("metrics.csv"))?);
                    }
                    Method::Teacher { .. } => {
                        rounds.insert(id.clone(), read_rows(&run_dir(out, &id).join("teacher.csv"))?);
                    }
                }
            }
            Job::Baseline { .. } => {
                evals.insert(id.clone(), read_json::<EvalOutput>(&dir.join("eval.json"))?);
            }
            Job::Latency { .. } => latency = Some(read_json::<LatencyOutput>(&dir.join("latency.json"))?),
            Job::Trajectory { .. } => trajectory = Some(read_json::<TrajectoryOutput>(&dir.join("trajectory.json"))?),
            Job::Errors { .. } => errors = Some(read_json::<ErrorsOutput>(&dir.join("errors.json"))?),
            // Its blobs are read by the one-controller and draws jobs.
            Job::Site { .. } => {}
            Job::OneController { .. } => one_controller = Some(read_json::<OneControllerOutput>(&dir.join("one_controller.json"))?),
            Job::Draws { .. } => draws = Some((read_json::<DrawsOutput>(&dir.join("draws.json"))?, dir.clone())),
        }
    }
    Ok(Inputs {
        plan,
        evals,
        metrics,
        rounds,
        latency: latency.ok_or("the plan has no latency job")?,
        trajectory: trajectory.ok_or("the plan has no trajectory job")?,
        errors: errors.ok_or("the plan has no imperfect-information job")?,
        one_controller: one_controller.ok_or("the plan has no one-controller job")?,
        draws,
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

/// The series a job's evaluation belongs to (see [`SweepRow::policy`]).
pub fn series_name(e: &EvalOutput) -> String {
    match e.method.as_str() {
        "reward" => format!("{}, Algorithm 1", e.scheme),
        "baseline" if e.policy == "optimizer" && e.scheme != "proposed" => format!("optimizer, {}", e.scheme),
        "baseline" => e.policy.clone(),
        ONE_CONTROLLER => format!("{}, one controller", e.scheme),
        _ => e.scheme.clone(),
    }
}

/// A series' colour: each scheme's own (its ceiling too), the baselines' and the paper's line's.
fn series_color(r: &SweepRow) -> plotters::style::RGBColor {
    match r.method.as_str() {
        "reward" => color_of("algorithm-1"),
        "baseline" if r.policy == "optimizer" || r.policy.starts_with("optimizer,") => color_of(&r.scheme),
        "baseline" => color_of(&r.policy),
        ONE_CONTROLLER => color_of("one-controller"),
        _ => color_of(&r.scheme),
    }
}

fn sweep_row(e: &EvalOutput) -> SweepRow {
    let rates: Vec<f64> = e.per_episode.iter().map(|x| x.sum_rate_bps_hz as f64).collect();
    let snrs: Vec<f64> = e.per_episode.iter().map(|x| x.sensing_snr_db as f64).collect();
    let (rm, rs) = mean_std(&rates);
    let (sm, ss) = mean_std(&snrs);
    let slots: u32 = e.per_episode.iter().map(|x| x.slots).sum();
    let short: u32 = e.per_episode.iter().map(|x| x.sensing_shortfall_slots).sum();
    SweepRow {
        policy: series_name(e),
        scheme: e.scheme.clone(),
        method: e.method.clone(),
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

/// At each point, in order: the learned `schemes` (default method, training seed 0), the
/// paper's method (proposed scheme) where the plan has it, the heuristic, and the optimiser
/// under each scheme of [`CEILING_SCHEMES`].
fn rows_at(inp: &Inputs, points: &[GridPoint], schemes: &[Scheme]) -> Result<Vec<SweepRow>, String> {
    let cfg = &inp.plan.config;
    let mut rows = Vec::new();
    for &point in points {
        let mut ids: Vec<String> = schemes.iter().map(|&scheme| Job::Train { scheme, point, seed: 0, method: cfg.teacher }.id()).collect();
        let paper = Job::Train { scheme: Scheme::Proposed, point, seed: 0, method: Method::Reward { episodes: cfg.episodes } }.id();
        if inp.evals.contains_key(&paper) {
            ids.push(paper);
        }
        ids.push(Job::Baseline { policy: Policy::Heuristic, scheme: Scheme::Proposed, point }.id());
        ids.extend(CEILING_SCHEMES.iter().map(|&scheme| Job::Baseline { policy: Policy::Optimizer, scheme, point }.id()));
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
        if n == 0 {
            continue;
        }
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
            let first = rows.iter().find(|r| &r.policy == name).expect("a name comes from a row");
            let legend = if first.learned {
                name.clone()
            } else if first.policy.starts_with("optimizer") {
                format!("{} ceiling (optimizer)", first.scheme)
            } else {
                format!("{name} (baseline)")
            };
            plots::Series { name: legend, color: series_color(first), points, spread: Spread::ErrorBars, dashed: !first.learned }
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

fn is_optimizer(r: &SweepRow) -> bool {
    r.method == "baseline" && r.policy.starts_with("optimizer")
}

/// The optimiser's row under `scheme`'s freedom at `r`'s point.
fn ceiling_of<'a>(rows: &'a [SweepRow], r: &SweepRow, scheme: &str) -> Option<&'a SweepRow> {
    let scheme = parse_scheme(scheme).map(ceiling_scheme).map(scheme_name).unwrap_or("proposed");
    rows.iter()
        .find(|o| is_optimizer(o) && o.scheme == scheme && o.p_max_mw == r.p_max_mw && o.t_r_slots == r.t_r_slots && o.pattern == r.pattern)
}

fn ratio(a: f64, b: f64) -> f64 {
    if b > 0.0 { a / b } else { f64::NAN }
}

fn fractions(sweep: &str, rows: &[SweepRow]) -> Vec<FractionRow> {
    let mut out = Vec::new();
    for r in rows.iter().filter(|r| !is_optimizer(r)) {
        if let (Some(o), Some(c)) = (ceiling_of(rows, r, "proposed"), ceiling_of(rows, r, &r.scheme)) {
            out.push(FractionRow {
                sweep: sweep.into(),
                p_max_mw: r.p_max_mw,
                t_r_slots: r.t_r_slots,
                pattern: r.pattern.clone(),
                policy: r.policy.clone(),
                sum_rate_bps_hz_mean: r.sum_rate_bps_hz_mean,
                optimizer_sum_rate_bps_hz_mean: o.sum_rate_bps_hz_mean,
                fraction_of_optimizer: ratio(r.sum_rate_bps_hz_mean, o.sum_rate_bps_hz_mean),
                ceiling_sum_rate_bps_hz_mean: c.sum_rate_bps_hz_mean,
                fraction_of_own_ceiling: ratio(r.sum_rate_bps_hz_mean, c.sum_rate_bps_hz_mean),
            });
        }
    }
    out
}

/// The 6DMA value at each point of a sweep: every scheme's ceiling over fpa's.
fn values(sweep: &str, rows: &[SweepRow]) -> Vec<ValueRow> {
    let mut out: Vec<ValueRow> = Vec::new();
    for r in rows.iter().filter(|r| is_optimizer(r) && r.scheme == "fpa") {
        let at = |scheme: &str| ceiling_of(rows, r, scheme).map_or(f64::NAN, |c| ratio(c.sum_rate_bps_hz_mean, r.sum_rate_bps_hz_mean));
        out.push(ValueRow {
            sweep: sweep.into(),
            p_max_mw: r.p_max_mw,
            t_r_slots: r.t_r_slots,
            pattern: r.pattern.clone(),
            fpa_sum_rate_bps_hz_mean: r.sum_rate_bps_hz_mean,
            proposed_over_fpa: at("proposed"),
            rotation_only_over_fpa: at("rotation-only"),
            circular_only_over_fpa: at("circular-only"),
        });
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
        if r.learned && r.policy != "proposed" && !others.contains(&r.policy) {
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
    let learned_order = proposed.iter().map(|p| {
        let at = |name: &str| rows.iter().find(|r| r.policy == name && key(r) == key(p)).map(|r| r.sum_rate_bps_hz_mean);
        let holds = match (at("proposed"), at("td3"), at("rotation-only"), at("circular-only"), at("fpa")) {
            (Some(a), Some(b), Some(c1), Some(c2), Some(d)) => Some(a > b && b > c1.max(c2) && c1.min(c2) > d),
            _ => None,
        };
        (key(p), holds)
    });
    s.push_str(&order_line(sweep, "the paper's order proposed > TD3 > rotation-only, circular-only > FPA (on the means)", learned_order));
    // The same order at the ceilings (td3 shares the proposed ceiling, so it drops out).
    let ceiling_order = proposed.iter().map(|p| {
        let at = |scheme: &str| ceiling_of(rows, p, scheme).map(|r| r.sum_rate_bps_hz_mean);
        let holds = match (at("proposed"), at("rotation-only"), at("circular-only"), at("fpa")) {
            (Some(a), Some(c1), Some(c2), Some(f)) => Some(a > c1.max(c2) && c1.min(c2) > f),
            _ => None,
        };
        (key(p), holds)
    });
    s.push_str(&order_line(sweep, "at the ceilings (the optimiser), proposed > rotation-only, circular-only > FPA", ceiling_order));
    s
}

/// "- SWEEP: CLAIM holds at h of n points; not at …" over (point, holds) pairs; a point
/// missing a value (None) is not counted.
fn order_line(sweep: &str, claim: &str, points: impl Iterator<Item = (String, Option<bool>)>) -> String {
    let (mut holds, mut fails) = (Vec::new(), Vec::new());
    for (point, h) in points {
        match h {
            Some(true) => holds.push(point),
            Some(false) => fails.push(point),
            None => {}
        }
    }
    format!(
        "- {sweep}: {claim} holds at {} of {} points{}.\n",
        holds.len(),
        holds.len() + fails.len(),
        if fails.is_empty() { String::new() } else { format!("; not at {}", fails.join(", ")) }
    )
}

fn img(name: &str) -> String {
    format!("![{name}]({name}.png)\n")
}

/// The imperfect-information job's rows, one per level and policy.
fn error_rows(e: &ErrorsOutput) -> Vec<ErrorCsvRow> {
    let mut out = Vec::new();
    for (level, l) in e.levels.iter().enumerate() {
        for r in &l.rows {
            out.push(ErrorCsvRow {
                level,
                csi_error_db: l.csi_error_db,
                position_error_m: l.position_error_m,
                policy: r.policy.clone(),
                episodes: r.episodes,
                sum_rate_bps_hz_mean: r.mean_sum_rate_bps_hz,
                sensing_met_fraction: r.sensing_met_fraction,
                hard_violations: r.hard_violations,
                destination_misses: r.destination_misses,
            });
        }
    }
    out
}

/// `perfect`, or `−10 dB, 2 m`.
fn error_label(csi_error_db: Option<f32>, position_error_m: f32) -> String {
    match csi_error_db {
        None if position_error_m == 0.0 => "perfect".into(),
        None => format!("{position_error_m} m"),
        Some(db) => format!("{db} dB, {position_error_m} m"),
    }
}

/// Reads every job's outputs in `out` and writes the CSVs, the figures and RESULTS.md there.
/// Returns the files written.
pub fn render(out: &Path) -> Result<Vec<PathBuf>, String> {
    let inp = load(out)?;
    let cfg = inp.plan.config.clone();
    let e = cfg.episodes;
    let d = cfg.default_point()?;
    let at_d = format!("P_max {} mW, T_r {}, {}", d.p_max_mw, d.t_r_slots, d.pattern.tag());
    let mut written = Vec::new();

    // Convergence (Figs. 5–7): the paper's method (the proposed scheme) at the scenario's own
    // point, every seed.
    let mut conv = Vec::new();
    for seed in 0..cfg.seeds {
        let scheme = Scheme::Proposed;
        let id = Job::Train { scheme, point: d, seed, method: Method::Reward { episodes: e } }.id();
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
    let csv_path = |name: &str| out.join(name);
    write_csv(&csv_path("convergence.csv"), &conv)?;
    let w = smoothing_window(e);
    let band = format!("{w}-episode moving average; line: mean over {} seeds, band: min–max", cfg.seeds);
    for (name, title, y_label, metric) in [
        (
            "fig5_reward_beam",
            "Fig. 5: beamforming agent reward (Algorithm 1)",
            "episode reward (beamforming agent)",
            (|r: &ConvergenceRow| r.reward_beam) as fn(&ConvergenceRow) -> f32,
        ),
        ("fig6_reward_sixdma", "Fig. 6: 6DMA agent reward (Algorithm 1)", "episode reward (6DMA agent)", |r: &ConvergenceRow| {
            r.reward_sixdma
        }),
        (
            "fig7_sum_rate_convergence",
            "Fig. 7: sum rate during training (Algorithm 1)",
            "mean sum rate (bit/s/Hz)",
            |r: &ConvergenceRow| r.sum_rate_bps_hz,
        ),
    ] {
        let plot = XyPlot {
            title: title.into(),
            subtitle: format!("proposed scheme, learning from rewards, at {at_d}; {band}"),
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

    // The default method's convergence: validation fraction per DAgger round.
    let mut rounds = Vec::new();
    let mut round_series = Vec::new();
    let runs: Vec<(Scheme, u64)> = SCHEMES.iter().map(|&s| (s, 0)).chain((1..cfg.seeds).map(|seed| (Scheme::Proposed, seed))).collect();
    for (scheme, seed) in runs {
        let id = Job::Train { scheme, point: d, seed, method: cfg.teacher }.id();
        let rows = inp.rounds.get(&id).ok_or_else(|| format!("no teacher rounds of job {id}"))?;
        let mut points = Vec::new();
        for r in rows {
            rounds.push(TeacherRoundRow {
                scheme: scheme_name(scheme).into(),
                seed,
                round: r.round,
                rollout: r.rollout.clone(),
                validation_sum_rate_bps_hz: r.validation_sum_rate_bps_hz,
                validation_fraction: r.validation_fraction,
                kept: r.kept,
                seconds: r.seconds,
            });
            let y = r.validation_fraction as f64;
            points.push(Pt { x: r.round as f64, y, lo: y, hi: y });
        }
        let name = scheme_name(scheme);
        round_series.push(plots::Series {
            name: if seed == 0 { name.into() } else { format!("{name}, seed {seed}") },
            color: color_of(name),
            points,
            spread: Spread::ErrorBars,
            dashed: seed > 0,
        });
    }
    write_csv(&csv_path("teacher_rounds.csv"), &rounds)?;
    written.extend(plots::save_xy(
        out,
        "teacher_rounds",
        &XyPlot {
            title: "The default method's convergence: DAgger rounds from the optimiser".into(),
            subtitle: format!(
                "validation episodes (seeds 2000000…), fraction of the optimiser under the same scheme; at {at_d}; the last round is the polish"
            ),
            legend: SeriesLabelPosition::LowerRight,
            x_label: "teacher round".into(),
            y_label: "validation sum rate / optimiser's".into(),
            series: round_series,
            hline: Some((0.9, "0.9 (issue 12's target)".into())),
            log_y: false,
            x_categories: None,
        },
    )?);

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

    // P_max sweep (Figs. 8, 9) and T_r sweep (Fig. 10), the paper's line and ceilings included.
    let mut p_rows = rows_at(&inp, &cfg.p_points()?, &SCHEMES)?;
    // Figs. 8–9's one-controller line: the default point's blobs at every P_max.
    p_rows.extend(inp.one_controller.points.iter().map(sweep_row));
    let t_rows = rows_at(&inp, &cfg.t_points()?, &SCHEMES)?;
    write_csv(&csv_path("pmax_sweep.csv"), &p_rows)?;
    write_csv(&csv_path("tr_sweep.csv"), &t_rows)?;
    let gamma_min_db = ScenarioFile::parse(cfg.base_toml())?.sensing.snr_db_min;
    let err = format!("error bars: ±1 std over {} evaluation episodes", cfg.eval_episodes);
    let dashed = "solid: learned (teacher), dashed: each scheme's ceiling (the optimiser under it) and the heuristic";
    let rate = |r: &SweepRow| (r.sum_rate_bps_hz_mean, r.sum_rate_bps_hz_std);
    let snr = |r: &SweepRow| (r.sensing_snr_db_mean, r.sensing_snr_db_std);
    let log_note = |rows: &[SweepRow]| if wants_log(rows) { " (log scale)" } else { "" };
    let sweep_plot = |title: String, legend, x_label: &str, rows: &[SweepRow], x: fn(&SweepRow) -> f64, sum_rate: bool| XyPlot {
        title,
        subtitle: format!("{err}; {dashed}"),
        legend,
        x_label: x_label.into(),
        y_label: if sum_rate { format!("mean sum rate (bit/s/Hz){}", log_note(rows)) } else { "mean sensing SNR (dB)".into() },
        series: sweep_series(rows, x, if sum_rate { rate } else { snr }),
        hline: if sum_rate { None } else { Some((gamma_min_db, format!("Γ_min = {gamma_min_db} dB"))) },
        log_y: sum_rate && wants_log(rows),
        x_categories: None,
    };
    let p_mw = |r: &SweepRow| r.p_max_mw as f64;
    for (name, title, legend, rows, x_label, x, sum_rate) in [
        (
            "fig8_sum_rate_vs_pmax",
            format!("Fig. 8: sum rate versus P_max (T_r = {})", d.t_r_slots),
            SeriesLabelPosition::MiddleRight,
            &p_rows,
            "P_max (mW)",
            p_mw as fn(&SweepRow) -> f64,
            true,
        ),
        (
            "fig9_sensing_snr_vs_pmax",
            format!("Fig. 9: mean sensing SNR versus P_max (T_r = {})", d.t_r_slots),
            SeriesLabelPosition::LowerRight,
            &p_rows,
            "P_max (mW)",
            p_mw,
            false,
        ),
        (
            "fig10_sum_rate_vs_tr",
            format!("Fig. 10: sum rate versus T_r (P_max = {} mW)", d.p_max_mw),
            SeriesLabelPosition::MiddleRight,
            &t_rows,
            "6DMA update period T_r (slots)",
            |r: &SweepRow| r.t_r_slots as f64,
            true,
        ),
    ] {
        written.extend(plots::save_xy(out, name, &sweep_plot(title, legend, x_label, rows, x, sum_rate))?);
    }

    // The 6DMA value at the optimiser over the P_max sweep.
    let mut value = values("p_max", &p_rows);
    value.extend(values("t_r", &t_rows));
    write_csv(&csv_path("sixdma_value.csv"), &value)?;
    let value_series = [
        ("proposed", (|v: &ValueRow| v.proposed_over_fpa) as fn(&ValueRow) -> f64),
        ("rotation-only", |v: &ValueRow| v.rotation_only_over_fpa),
        ("circular-only", |v: &ValueRow| v.circular_only_over_fpa),
    ]
    .into_iter()
    .map(|(name, f)| plots::Series {
        name: format!("{name} / fpa"),
        color: color_of(name),
        points: value.iter().filter(|v| v.sweep == "p_max").map(|v| Pt { x: v.p_max_mw as f64, y: f(v), lo: f(v), hi: f(v) }).collect(),
        spread: Spread::ErrorBars,
        dashed: true,
    })
    .collect();
    written.extend(plots::save_xy(
        out,
        "sixdma_value_pmax",
        &XyPlot {
            title: "The 6DMA value: each scheme's ceiling over the fixed array's".into(),
            subtitle: format!("the optimiser's mean sum rate under each scheme over fpa's, T_r = {}", d.t_r_slots),
            legend: SeriesLabelPosition::UpperRight,
            x_label: "P_max (mW)".into(),
            y_label: "sum rate ratio to fpa (optimiser)".into(),
            series: value_series,
            hline: Some((1.0, "no gain".into())),
            log_y: false,
            x_categories: None,
        },
    )?);

    // Element patterns for the rotation-only scheme (and the baselines) at the default point.
    let pattern_points = [d, cfg.pattern_point()?];
    let pat_rows = rows_at(&inp, &pattern_points, &[Scheme::RotationOnly])?;
    write_csv(&csv_path("patterns.csv"), &pat_rows)?;
    let categories: Vec<String> =
        ["rotation-only", "optimizer, rotation-only", "heuristic", "optimizer"].iter().map(|s| s.to_string()).collect();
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
            subtitle: format!(
                "rotation-only scheme (learned, and its ceiling) and the baselines at P_max {} mW, T_r {}; {err}",
                d.p_max_mw, d.t_r_slots
            ),
            legend: SeriesLabelPosition::UpperLeft,
            x_label: "policy".into(),
            y_label: format!("mean sum rate (bit/s/Hz){}", log_note(&pat_rows)),
            series: pattern_series,
            hline: None,
            log_y: wants_log(&pat_rows),
            x_categories: Some(categories),
        },
    )?);

    // Imperfect information at the default point.
    let err_rows = error_rows(&inp.errors);
    write_csv(&csv_path("imperfect_information.csv"), &err_rows)?;
    let labels: Vec<String> = ERROR_LEVELS.iter().map(|&(c, p)| error_label(c, p)).collect();
    for (name, title, y_label, f) in [
        (
            "imperfect_information_sum_rate",
            "Imperfect information: sum rate",
            "mean sum rate (bit/s/Hz)",
            (|r: &ErrorCsvRow| r.sum_rate_bps_hz_mean as f64) as fn(&ErrorCsvRow) -> f64,
        ),
        (
            "imperfect_information_gamma_met",
            "Imperfect information: slots meeting Γ_min",
            "fraction of slots meeting Γ_min",
            |r: &ErrorCsvRow| r.sensing_met_fraction as f64,
        ),
    ] {
        let mut names: Vec<String> = Vec::new();
        for r in &err_rows {
            if !names.contains(&r.policy) {
                names.push(r.policy.clone());
            }
        }
        let series = names
            .iter()
            .map(|n| plots::Series {
                name: n.clone(),
                color: color_of(if n.starts_with("learned") { "proposed" } else { n }),
                points: err_rows.iter().filter(|r| &r.policy == n).map(|r| Pt { x: r.level as f64, y: f(r), lo: f(r), hi: f(r) }).collect(),
                spread: Spread::ErrorBars,
                dashed: !n.starts_with("learned"),
            })
            .collect();
        written.extend(plots::save_xy(
            out,
            name,
            &XyPlot {
                title: title.into(),
                subtitle: format!(
                    "the deciders see noisy CSI (NMSE) and positions (σ per axis), the plant the truth; {at_d}; {} episodes, noise seed {}",
                    cfg.eval_episodes, inp.errors.error_seed
                ),
                legend: SeriesLabelPosition::LowerLeft,
                x_label: "CSI NMSE, position error".into(),
                y_label: y_label.into(),
                series,
                hline: None,
                log_y: false,
                x_categories: Some(labels.clone()),
            },
        )?);
    }

    // Fraction of the optimiser's sum rate, and of each scheme's own ceiling.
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
                latency_us_median: r.latency_us_median,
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

    // The held-out draws' histogram and rows, from their job's folder.
    if let Some((_, dir)) = &inp.draws {
        for name in DRAWS_FILES {
            let (from, to) = (dir.join(name), out.join(name));
            std::fs::copy(&from, &to).map_err(|e| format!("cannot copy {} to {}: {e}", from.display(), to.display()))?;
            written.push(to);
        }
    }

    let md = results_md(out, &inp, &conv, &rounds, &p_rows, &t_rows, &pat_rows, &frac, &value, &err_rows, &lat)?;
    write_atomic(&out.join("RESULTS.md"), md.as_bytes())?;
    written.push(out.join("RESULTS.md"));
    Ok(written)
}

/// One controller across P_max (issue 22): the default point's blobs at every point, each
/// against that point's proposed ceiling, beside the point's own run.
fn one_controller_section(inp: &Inputs, frac: &[FractionRow], trained_at_mw: u32) -> String {
    let mut s = String::new();
    let weights = &inp.one_controller.weights;
    let trained = if Job::parse(weights).is_ok_and(|j| matches!(j, Job::Site { .. })) {
        "the site controller, what `cargo xtask train` trains: over the scenario's distribution of missions, targets and P_max, \
         on every number of UAVs"
            .to_string()
    } else {
        format!("trained at {trained_at_mw} mW only")
    };
    let _ = writeln!(
        s,
        "\n**One controller across P_max.** `proposed, one controller` is one set of blobs ({weights}, {trained}) \
         evaluated at every P_max on the scenario's own missions, beside each point's own run (`proposed`); fraction of each \
         point's proposed ceiling:\n"
    );
    let _ = writeln!(s, "| P_max (mW) | one controller | per-point run |\n|---|---|---|");
    let at = |policy: &str, p: u32| {
        frac.iter()
            .find(|f| f.sweep == "p_max" && f.policy == policy && f.p_max_mw == p)
            .map_or("—".to_string(), |f| format!("{:.3}", f.fraction_of_optimizer))
    };
    for e in &inp.one_controller.points {
        let p = e.point.p_max_mw;
        let _ = writeln!(s, "| {p} | {} | {} |", at(&format!("{}, one controller", e.scheme), p), at(&e.scheme, p));
    }
    s
}

/// The held-out draws of the base scenario's distribution (issue 22's histogram).
fn draws_section(out: &DrawsOutput) -> String {
    let d = &out.summary;
    let mut s = String::new();
    let _ = writeln!(s, "\n## Held-out draws of the scenario's distribution\n");
    let _ = writeln!(
        s,
        "{} ({}) on {} draws from seed {}, each against its own optimiser (`sixdma eval RUN --draws {} --draw-seed {}`): \
         mean {:.3}, worst {:.3} (draw {}), 10th percentile {:.3}; Γ_min met in {:.1} % of slots; {} hard violations, {} destination misses. \
         Data: `draws.csv`.\n",
        out.weights,
        d.numeric,
        d.draws,
        d.first_draw_seed,
        d.draws,
        d.first_draw_seed,
        d.mean_fraction_of_optimizer,
        d.worst_fraction_of_optimizer,
        d.worst_draw_seed,
        d.p10_fraction_of_optimizer,
        100.0 * d.sensing_met_fraction,
        d.hard_violations,
        d.destination_misses
    );
    s.push_str(&img("draws_fraction"));
    s
}

#[allow(clippy::too_many_arguments)]
fn results_md(
    out: &Path,
    inp: &Inputs,
    conv: &[ConvergenceRow],
    rounds: &[TeacherRoundRow],
    p_rows: &[SweepRow],
    t_rows: &[SweepRow],
    pat_rows: &[SweepRow],
    frac: &[FractionRow],
    value: &[ValueRow],
    err_rows: &[ErrorCsvRow],
    lat: &[LatencyCsvRow],
) -> Result<String, String> {
    let cfg = &inp.plan.config;
    let e = cfg.episodes;
    let w = smoothing_window(e);
    let d = cfg.default_point()?;
    let base = ScenarioFile::parse(cfg.base_toml())?;
    let scenario_name = cfg.scenario.as_ref().map_or("scenarios/default.toml (the shipped default)".to_string(), |s| s.file.clone());
    let mut s = String::new();
    let mut command = String::from("cargo xtask figures");
    let default = if cfg.quick { PlanConfig::quick() } else { PlanConfig::full() };
    if cfg.quick {
        command.push_str(" --quick");
    }
    if let Some(b) = &cfg.scenario {
        let _ = write!(command, " --scenario {}", b.file);
    }
    if cfg.episodes != default.episodes {
        let _ = write!(command, " --episodes {}", cfg.episodes);
    }
    if let (Method::Teacher { rounds: a, .. }, Method::Teacher { rounds: b, .. }) = (cfg.teacher, default.teacher)
        && a != b
    {
        let _ = write!(command, " --teacher-rounds {a}");
    }
    if cfg.seeds != default.seeds {
        let _ = write!(command, " --seeds {}", cfg.seeds);
    }
    let join = |v: &[u32]| v.iter().map(u32::to_string).collect::<Vec<_>>().join(",");
    if cfg.p_max_grid_mw != default.p_max_grid_mw {
        let _ = write!(command, " --p-max-grid-mw {}", join(&cfg.p_max_grid_mw));
    }
    if cfg.t_r_grid_slots != default.t_r_grid_slots {
        let _ = write!(command, " --t-r-grid-slots {}", join(&cfg.t_r_grid_slots));
    }
    if out != Path::new("results") {
        let _ = write!(command, " --out {}", out.display());
    }
    let (rounds_n, per_round, steps) = match cfg.teacher {
        Method::Teacher { rounds, episodes, fit_steps } => (rounds, episodes, fit_steps),
        Method::Reward { .. } => (0, 0, 0),
    };
    let _ = writeln!(
        s,
        "# Section V reproduction: {scenario_name}{}\n",
        if cfg.quick { " (QUICK MODE: a pipeline check, not results)" } else { "" }
    );
    let _ = writeln!(s, "Generated by `sixdma figures render` from the job outputs; regenerate with `{command}`. Do not edit by hand.\n");
    let _ = writeln!(s, "| setting | value |\n|---|---|");
    let _ =
        writeln!(s, "| scenario | {scenario_name}; its own point: {} mW, T_r {}, {} elements |", d.p_max_mw, d.t_r_slots, d.pattern.tag());
    let _ = writeln!(
        s,
        "| learned schemes (solid lines) | this project's default method: a teacher phase of {rounds_n} DAgger rounds from the optimiser ({per_round} episodes each, {steps} fit steps), structured beam head, no reward episodes (`cargo xtask train` runs 28 rounds) |"
    );
    let _ = writeln!(
        s,
        "| the paper's method (`proposed, Algorithm 1`) | {e} episodes of learning from rewards (the paper: 1000), with this project's reward beam gradient and UAV shaping, at every P_max point and at the T_r sweep's own point |"
    );
    let _ = writeln!(s, "| training seeds at the scenario's own point | {} (sweeps use seed 0) |", cfg.seeds);
    let _ = writeln!(
        s,
        "| evaluation episodes per point | {} (seeds {EVAL_SEED}…{}; the paper: 20 executions) |",
        cfg.eval_episodes,
        EVAL_SEED + cfg.eval_episodes as u64 - 1
    );
    let _ = writeln!(s, "| P_max grid (T_r = {}) | {} mW |", d.t_r_slots, join(&cfg.p_max_grid_mw).replace(',', ", "));
    let _ = writeln!(s, "| T_r grid (P_max = {} mW) | {} slots |", d.p_max_mw, join(&cfg.t_r_grid_slots).replace(',', ", "));
    let _ = writeln!(s, "| jobs | {} (list: `jobs.txt`) |", inp.plan.jobs.len());
    let _ = writeln!(s, "| latency repeats | {} timed forward passes per agent and numeric mode |\n", cfg.latency_repeats);
    let _ = writeln!(
        s,
        "Every learned point is one trained run (training seed 0) evaluated through the core's controller (`run_slot` on the exported f32 blobs, as the firmware runs it). \
         Each scheme's **ceiling** is the optimiser baseline under that scheme's 6DMA freedom (td3 has the proposed scheme's freedom, so the proposed ceiling); \
         the heuristic acts with the proposed scheme's freedom. \
         Error bars: ±1 sample standard deviation over the {} evaluation episodes (spread of the episodes, not of training). \
         Sum-rate axes switch to log scale when values span more than 30×. The teacher chose its method on validation episodes (seeds 2 000 000 …), never on these.\n",
        cfg.eval_episodes
    );

    // The headline: each learned scheme against its own ceiling at the scenario's own point.
    let _ = writeln!(s, "## Each learned scheme against its own ceiling ({} mW, T_r {}, {})\n", d.p_max_mw, d.t_r_slots, d.pattern.tag());
    let _ = writeln!(
        s,
        "| scheme | learned sum rate (bit/s/Hz) | its ceiling | fraction of its ceiling | fraction of the proposed ceiling | slots meeting Γ_min | hard violations | misses |\n|---|---|---|---|---|---|---|---|"
    );
    for r in p_rows.iter().filter(|r| r.learned && r.p_max_mw == d.p_max_mw) {
        if let Some(f) = frac.iter().find(|f| f.sweep == "p_max" && f.p_max_mw == d.p_max_mw && f.policy == r.policy) {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {:.3} | {:.3} | {:.1} % | {} | {} |",
                r.policy,
                pm(r.sum_rate_bps_hz_mean, r.sum_rate_bps_hz_std),
                plots::fmt_num(f.ceiling_sum_rate_bps_hz_mean),
                f.fraction_of_own_ceiling,
                f.fraction_of_optimizer,
                100.0 * r.sensing_met_fraction,
                r.hard_violations,
                r.destination_misses
            );
        }
    }
    let seeds: Vec<String> = (0..cfg.seeds)
        .filter_map(|seed| inp.evals.get(&Job::Train { scheme: Scheme::Proposed, point: d, seed, method: cfg.teacher }.id()))
        .map(|ev| plots::fmt_num(sweep_row(ev).sum_rate_bps_hz_mean))
        .collect();
    let _ = writeln!(s, "\nThe proposed scheme over its {} training seeds: {} bit/s/Hz.\n", cfg.seeds, seeds.join(", "));

    s.push_str(&bound_section(cfg.base_toml(), cfg.eval_episodes, p_rows.iter().chain(t_rows).chain(pat_rows))?);

    let _ = writeln!(s, "## The 6DMA value at the optimiser\n");
    let _ = writeln!(
        s,
        "What the freedom is worth physically, independent of learning: each scheme's ceiling over the fixed array's, at every point (data: `sixdma_value.csv`).\n"
    );
    s.push_str(&img("sixdma_value_pmax"));
    let _ = writeln!(
        s,
        "\n| sweep | point | fpa ceiling (bit/s/Hz) | proposed / fpa | rotation-only / fpa | circular-only / fpa |\n|---|---|---|---|---|---|"
    );
    for v in value {
        let _ = writeln!(
            s,
            "| {} | {} mW, T_r {}, {} | {} | {:.3} | {:.3} | {:.3} |",
            v.sweep,
            v.p_max_mw,
            v.t_r_slots,
            v.pattern,
            plots::fmt_num(v.fpa_sum_rate_bps_hz_mean),
            v.proposed_over_fpa,
            v.rotation_only_over_fpa,
            v.circular_only_over_fpa
        );
    }

    let _ = writeln!(s, "\n## Figs. 5–7: convergence of the paper's method ({} mW, T_r {})\n", d.p_max_mw, d.t_r_slots);
    let _ = writeln!(
        s,
        "The proposed scheme learning from rewards (Algorithm 1). Smoothed with a {w}-episode trailing moving average; line: mean over the {} training seeds, band: their min–max. Data: `convergence.csv`.\n",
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
    let name = scheme_name(Scheme::Proposed);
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
        .filter_map(|seed| {
            inp.evals.get(&Job::Train { scheme: Scheme::Proposed, point: d, seed, method: Method::Reward { episodes: e } }.id())
        })
        .map(|ev| {
            let r = sweep_row(ev);
            pm(r.sum_rate_bps_hz_mean, r.sum_rate_bps_hz_std)
        })
        .collect();
    let _ = writeln!(
        s,
        "| {name}, Algorithm 1 | {} | {} | {} | {} |",
        tail(|r| r.sum_rate_bps_hz),
        tail(|r| r.reward_beam),
        tail(|r| r.reward_sixdma),
        evals.join("; ")
    );

    let _ = writeln!(s, "\n## The default method's convergence: teacher rounds\n");
    let _ = writeln!(
        s,
        "Validation sum rate over the optimiser's (validation seeds, not evaluation seeds) after each DAgger round; a round's fit is kept only when it improves validation, the last row is the polish. Data: `teacher_rounds.csv`.\n"
    );
    s.push_str(&img("teacher_rounds"));
    let _ = writeln!(s, "\n| run | best validation fraction | reached 0.9 at round | teacher phase (s) |\n|---|---|---|---|");
    let mut runs: Vec<(String, u64)> = Vec::new();
    for r in rounds {
        if !runs.contains(&(r.scheme.clone(), r.seed)) {
            runs.push((r.scheme.clone(), r.seed));
        }
    }
    for (scheme, seed) in &runs {
        let rs: Vec<&TeacherRoundRow> = rounds.iter().filter(|r| &r.scheme == scheme && r.seed == *seed).collect();
        let best = rs.iter().filter(|r| r.kept).map(|r| r.validation_fraction).fold(f32::NEG_INFINITY, f32::max);
        let reached = rs.iter().find(|r| r.validation_fraction >= 0.9).map_or("not reached".to_string(), |r| r.round.to_string());
        let secs: f32 = rs.iter().map(|r| r.seconds).sum();
        let _ = writeln!(s, "| {scheme}, seed {seed} | {best:.3} | {reached} | {secs:.0} |");
    }

    let _ = writeln!(s, "\n## Fig. 7 (trajectory): the first UAV, and all UAVs\n");
    let _ = writeln!(
        s,
        "The proposed scheme's default-method run (seed 0) through the core on evaluation seed {EVAL_SEED}, solid; the optimiser baseline on the same seed, dashed. Circles: start and end, triangles: destinations, the large dot: the 6DMA surface, crosses: the targets. Data: `trajectory.csv`.\n"
    );
    s.push_str(&img("fig7_trajectory_uav1"));
    s.push_str(&img("trajectory_all_uavs"));

    let _ = writeln!(s, "\n## Figs. 8, 9: sum rate and mean sensing SNR versus P_max (T_r = {})\n", d.t_r_slots);
    let mut feasibility = String::from(
        "| P_max (mW) | best mean sensing SNR at full power, rest pose | Γ_min feasible | comm-only MRT SNR at start |\n|---|---|---|---|\n",
    );
    let (mut feasible, mut infeasible) = (Vec::new(), Vec::new());
    for point in cfg.p_points()? {
        let p = point.p_max_mw;
        let r = crate::scenario::feasibility::check(&point.scenario(cfg.base_toml())?)?;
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
        "With this scenario's targets, Γ_min = {} dB can be met from the rest pose at {} and cannot at {} \
         (`sixdma scenario check` per point; a moving surface or closer UAVs can do better):\n",
        base.sensing.snr_db_min,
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
    s.push_str(&one_controller_section(inp, frac, d.p_max_mw));
    if let Some((draws, _)) = &inp.draws {
        s.push_str(&draws_section(draws));
    }

    let _ = writeln!(s, "\n## Fig. 10: sum rate versus T_r (P_max = {} mW)\n", d.p_max_mw);
    s.push_str(&img("fig10_sum_rate_vs_tr"));
    let _ = writeln!(s, "\nSum rate (bit/s/Hz; data: `tr_sweep.csv`):\n");
    s.push_str(&table(t_rows, |r| r.t_r_slots.to_string(), "T_r (slots)", |r| (r.sum_rate_bps_hz_mean, Some(r.sum_rate_bps_hz_std))));

    let _ = writeln!(s, "\n## Table III: inference latency per agent\n");
    let _ = writeln!(
        s,
        "Ours: wall time of one actor forward pass of the core (`Controller::infer_*`, f32 and Q16.16 fixed point) on this CPU, timed call by call with `std::time::Instant` over {} calls on real observations; weights: {}. \
         Paper: RTX 5060 Ti desktop (PyTorch), avg 0.185–0.288 ms, P99 0.365–0.535 ms, max < 0.78 ms. Data: `latency.csv`. \
         Under `cargo xtask figures` the latency job runs alone, after every other job. \
         No sample is dropped: a call that the shared host preempts (milliseconds) stays in the mean and the max, \
         so the mean can exceed the P99; the median is the typical call.\n",
        cfg.latency_repeats, inp.latency.weights
    );
    let _ = writeln!(
        s,
        "| agent | ours f32 avg / median / P99 / max (ms) | ours fixed avg / median / P99 / max (ms) | paper avg / P99 / max (ms) |\n|---|---|---|---|"
    );
    for (agent, pa, pp, px) in PAPER_TABLE_III_MS {
        let ours = |numeric: &str| {
            lat.iter()
                .find(|r| r.agent == agent && r.numeric == numeric)
                .map(|r| {
                    let ms = |us: f64| us / 1e3;
                    format!(
                        "{:.4} / {:.4} / {:.4} / {:.4}",
                        ms(r.latency_us_avg),
                        ms(r.latency_us_median),
                        ms(r.latency_us_p99),
                        ms(r.latency_us_max)
                    )
                })
                .unwrap_or_else(|| "—".into())
        };
        let _ = writeln!(s, "| {agent} | {} | {} | {pa} / {pp} / {px} |", ours("f32"), ours("fixed"));
    }

    let _ = writeln!(s, "\n## Beyond the paper\n");
    let _ = writeln!(
        s,
        "Each learned scheme's sum rate as a fraction of **its own ceiling** (the optimiser under its scheme) at the same point; in brackets, of the proposed ceiling (data: `fraction_of_optimizer.csv`):\n"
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
                    .map(|g| format!("{:.3} ({:.3})", g.fraction_of_own_ceiling, g.fraction_of_optimizer))
                    .unwrap_or_default()
            })
            .collect();
        let _ = writeln!(s, "| {} | {} mW, T_r {}, {} | {} |", f.sweep, f.p_max_mw, f.t_r_slots, f.pattern, cells.join(" | "));
    }
    let _ = writeln!(
        s,
        "\nElement patterns, rotation-only scheme (learned, and its ceiling) and the baselines, isotropic versus 3GPP (8 dBi, 65°, 30 dB) elements (data: `patterns.csv`):\n"
    );
    s.push_str(&img("patterns_rotation_only"));
    s.push('\n');
    s.push_str(&table(pat_rows, |r| r.pattern.clone(), "pattern", |r| (r.sum_rate_bps_hz_mean, Some(r.sum_rate_bps_hz_std))));

    let _ = writeln!(s, "\n## Imperfect information\n");
    let _ = writeln!(
        s,
        "The proposed scheme's default-method run, the heuristic and the optimiser decide on noisy CSI (complex Gaussian error of the given NMSE per channel row) and noisy UAV positions (the given σ per axis); the plant runs on the truth (`sixdma eval --csi-error-db X --position-error-m Y --error-seed {}`). Data: `imperfect_information.csv`.\n",
        inp.errors.error_seed
    );
    s.push_str(&img("imperfect_information_sum_rate"));
    s.push_str(&img("imperfect_information_gamma_met"));
    let _ = writeln!(
        s,
        "\n| error level | policy | sum rate (bit/s/Hz) | slots meeting Γ_min | hard violations | misses |\n|---|---|---|---|---|---|"
    );
    for r in err_rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.1} % | {} | {} |",
            error_label(r.csi_error_db, r.position_error_m),
            r.policy,
            plots::fmt_num(r.sum_rate_bps_hz_mean as f64),
            100.0 * r.sensing_met_fraction,
            r.hard_violations,
            r.destination_misses
        );
    }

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

/// RESULTS.md's section on the ceilings against the certified upper bound (`sixdma bound`,
/// docs/bound.md), computed here on the evaluation seeds of every ceiling point (the bound
/// costs milliseconds an episode, so no job stores it).
fn bound_section<'a>(base_toml: &str, eval_episodes: u32, rows: impl Iterator<Item = &'a SweepRow>) -> Result<String, String> {
    let mut points: BTreeMap<(u32, u32, String), Vec<(String, f64)>> = BTreeMap::new();
    for r in rows.filter(|r| r.method == "baseline" && r.policy.starts_with("optimizer")) {
        let schemes = points.entry((r.p_max_mw, r.t_r_slots, r.pattern.clone())).or_default();
        if !schemes.iter().any(|(scheme, _)| *scheme == r.scheme) {
            schemes.push((r.scheme.clone(), r.sum_rate_bps_hz_mean));
        }
    }
    let mut s = String::from("## The ceilings against the upper bound\n\n");
    let _ = writeln!(
        s,
        "Each ceiling over the certified upper bound on the same {eval_episodes} evaluation episodes (`sixdma bound --scheme S --episodes {eval_episodes} --seed {EVAL_SEED}` at the point; the derivation and why it is loose: docs/bound.md). The bound relaxes interference, the sensing constraint and the pointing, so a ratio well below 1 is the bound's slack as much as the optimiser's.\n"
    );
    let order = ["proposed", "rotation-only", "circular-only", "fpa"];
    let _ = writeln!(
        s,
        "| point | proposed ceiling (bit/s/Hz) | its upper bound | ceiling / bound: {} |\n|---|---|---|---|---|---|---|",
        order.join(" | ")
    );
    for ((p_max_mw, t_r_slots, tag), schemes) in &points {
        let pattern = Pattern::parse(tag).ok_or_else(|| format!("sweep row with unknown pattern `{tag}`"))?;
        let scenario = GridPoint { p_max_mw: *p_max_mw, t_r_slots: *t_r_slots, pattern }.scenario(base_toml)?;
        let mut cells = Vec::new();
        let mut proposed = None;
        for name in order {
            let Some((_, ceiling)) = schemes.iter().find(|(scheme, _)| scheme == name) else {
                cells.push("–".to_string());
                continue;
            };
            let scheme = Scheme::parse(name).ok_or_else(|| format!("unknown scheme `{name}`"))?;
            let mut total = 0.0f64;
            for e in 0..eval_episodes.max(1) as u64 {
                total += crate::reference::bound::episode_bound(&scenario, scheme, EVAL_SEED + e)?.upper_bound_sum_rate_bps_hz as f64;
            }
            let bound = total / eval_episodes.max(1) as f64;
            if name == "proposed" {
                proposed = Some((*ceiling, bound));
            }
            cells.push(format!("{:.3}", ceiling / bound));
        }
        let (c, b) = proposed.map_or(("–".to_string(), "–".to_string()), |(c, b)| (plots::fmt_num(c), plots::fmt_num(b)));
        let _ = writeln!(s, "| {p_max_mw} mW, T_r {t_r_slots}, {tag} | {c} | {b} | {} |", cells.join(" | "));
    }
    s.push('\n');
    Ok(s)
}

/// The ceilings' order in freedom at every point of the sweeps: proposed ≥ rotation-only,
/// proposed ≥ circular-only, each of those ≥ fpa, exactly (the optimiser compares the plans
/// of every scheme with less freedom on the same seeds, so every episode, and hence every
/// mean, is ordered). One line per pair out of order.
fn ceiling_order_problems(out: &Path) -> Vec<String> {
    let mut ceilings: BTreeMap<(u32, u32, String), BTreeMap<String, f64>> = BTreeMap::new();
    for name in ["pmax_sweep.csv", "tr_sweep.csv", "patterns.csv"] {
        let Ok(mut rdr) = csv::Reader::from_path(out.join(name)) else { continue };
        for row in rdr.deserialize::<SweepRow>().flatten() {
            if row.method == "baseline" && row.policy.starts_with("optimizer") {
                ceilings
                    .entry((row.p_max_mw, row.t_r_slots, row.pattern.clone()))
                    .or_default()
                    .insert(row.scheme, row.sum_rate_bps_hz_mean);
            }
        }
    }
    let pairs = [("proposed", "rotation-only"), ("proposed", "circular-only"), ("rotation-only", "fpa"), ("circular-only", "fpa")];
    let mut problems = Vec::new();
    for ((p_max_mw, t_r_slots, pattern), by_scheme) in &ceilings {
        for (more, less) in pairs {
            if let (Some(a), Some(b)) = (by_scheme.get(more), by_scheme.get(less))
                && a < b
            {
                problems.push(format!("ceilings out of order at {p_max_mw} mW, T_r {t_r_slots}, {pattern}: {more} {a} < {less} {b}"));
            }
        }
    }
    problems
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
    let mut expected = expected_files();
    // A plan with held-out draws also renders their histogram and rows.
    if Plan::read(out).is_ok_and(|p| p.parsed().is_ok_and(|jobs| jobs.iter().any(|j| matches!(j, Job::Draws { .. })))) {
        expected.extend(DRAWS_FILES.iter().map(|f| f.to_string()));
    }
    for name in expected {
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
            "sixdma_value.csv" => check_csv::<ValueRow>(&path),
            "teacher_rounds.csv" => check_csv::<TeacherRoundRow>(&path),
            "imperfect_information.csv" => check_csv::<ErrorCsvRow>(&path),
            _ => check_csv::<FractionRow>(&path),
        };
        match n {
            Ok(n) => rows_total += n,
            Err(e) => problems.push(e),
        }
    }
    problems.extend(ceiling_order_problems(out));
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
