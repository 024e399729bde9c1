//! The tables `sixdma figures render` writes: the CSV row types (`DIR/*.csv`, which `check`
//! parses), every job's outputs read back (`Inputs`) and the rows computed from them.

use std::collections::BTreeMap;
use std::path::Path;

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use sixdma_core::blob::Scheme;

use super::outputs::{
    DrawsOutput, ErrorsOutput, EvalOutput, LatencyOutput, ONE_CONTROLLER, OneControllerOutput, TrajectoryOutput, is_done, read_json,
};
use super::plan::{CEILING_SCHEMES, GridPoint, Job, Method, Plan, ceiling_scheme, job_dir, run_dir};
use crate::learn::hdrl::{EpisodeRow, parse_scheme, scheme_name, write_atomic};
use crate::reference::baselines::Policy;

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

/// Every job's outputs, read back.
pub(super) struct Inputs {
    pub(super) plan: Plan,
    pub(super) evals: BTreeMap<String, EvalOutput>,
    /// Reward-learning runs' episodes.
    pub(super) metrics: BTreeMap<String, Vec<EpisodeRow>>,
    /// Teacher runs' rounds.
    pub(super) rounds: BTreeMap<String, Vec<crate::learn::teacher::RoundRow>>,
    pub(super) latency: LatencyOutput,
    pub(super) trajectory: TrajectoryOutput,
    pub(super) errors: ErrorsOutput,
    /// Figs. 8–9's one-controller line.
    pub(super) one_controller: OneControllerOutput,
    /// The held-out draws (a base scenario with a distribution only), and their job's folder.
    pub(super) draws: Option<(DrawsOutput, std::path::PathBuf)>,
}

fn read_rows<T: DeserializeOwned>(path: &Path) -> Result<Vec<T>, String> {
    let mut rdr = csv::Reader::from_path(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    rdr.deserialize::<T>().map(|r| r.map_err(|e| format!("{} is corrupt: {e}", path.display()))).collect()
}

pub(super) fn load(out: &Path) -> Result<Inputs, String> {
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

pub(super) fn mean_std(v: &[f64]) -> (f64, f64) {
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

pub(super) fn sweep_row(e: &EvalOutput) -> SweepRow {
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
pub(super) fn rows_at(inp: &Inputs, points: &[GridPoint], schemes: &[Scheme]) -> Result<Vec<SweepRow>, String> {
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

pub(super) fn write_csv<T: Serialize>(path: &Path, rows: &[T]) -> Result<(), String> {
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

fn is_optimizer(r: &SweepRow) -> bool {
    r.method == "baseline" && r.policy.starts_with("optimizer")
}

/// The optimiser's row under `scheme`'s freedom at `r`'s point.
pub(super) fn ceiling_of<'a>(rows: &'a [SweepRow], r: &SweepRow, scheme: &str) -> Option<&'a SweepRow> {
    let scheme = parse_scheme(scheme).map(ceiling_scheme).map(scheme_name).unwrap_or("proposed");
    rows.iter()
        .find(|o| is_optimizer(o) && o.scheme == scheme && o.p_max_mw == r.p_max_mw && o.t_r_slots == r.t_r_slots && o.pattern == r.pattern)
}

fn ratio(a: f64, b: f64) -> f64 {
    if b > 0.0 { a / b } else { f64::NAN }
}

pub(super) fn fractions(sweep: &str, rows: &[SweepRow]) -> Vec<FractionRow> {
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
pub(super) fn values(sweep: &str, rows: &[SweepRow]) -> Vec<ValueRow> {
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

pub(super) fn trajectory_rows(t: &TrajectoryOutput) -> Vec<TrajectoryRow> {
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

/// The imperfect-information job's rows, one per level and policy.
pub(super) fn error_rows(e: &ErrorsOutput) -> Vec<ErrorCsvRow> {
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
pub(super) fn error_label(csi_error_db: Option<f32>, position_error_m: f32) -> String {
    match csi_error_db {
        None if position_error_m == 0.0 => "perfect".into(),
        None => format!("{position_error_m} m"),
        Some(db) => format!("{db} dB, {position_error_m} m"),
    }
}
