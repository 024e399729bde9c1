//! `sixdma figures`: the paper's Section V (Figs. 5–10, Table III) and our additions, as a
//! list of independent, idempotent jobs plus a render step.
//!
//! - [`Plan`]: which jobs a configuration needs (`jobs`), written as `DIR/jobs.txt` (one
//!   shell command per line), `DIR/jobs.deps` (ordering for schedulers) and `DIR/plan.json`
//!   (what `render` and `check` expect);
//! - [`run_job`]: one job (train + export + evaluate, a baseline, latency, trajectory); a job
//!   whose `DIR/jobs/ID/done.json` exists is skipped, a training job resumes its checkpoint;
//! - [`render`]: CSVs, PNG/SVG figures and `RESULTS.md` from the jobs' outputs;
//! - [`render::check`]: every expected file exists and every CSV parses.
//!
//! A job id encodes everything that decides its result, so other settings never reuse a run.

pub mod plots;
pub mod render;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use serde::{Deserialize, Serialize};
use sixdma_core::blob::Scheme;
use sixdma_core::controller::{Controller, InferenceMode};
use sixdma_core::env::Env;
use sixdma_core::mlp::Numeric;
use sixdma_core::scenario::{Scenario, UAVS};

use crate::baselines::{Policy, run_episode_observed};
use crate::eval::{EpisodeEval, load_weights, play_episode};
use crate::scenario_file::{DEFAULT_TOML, ScenarioFile};
use crate::state::PatternJson;
use crate::train::hdrl::{BeamGradient, Run, TrainConfig, parse_scheme, scheme_name, write_atomic};

/// First evaluation seed (training uses `1 000 003·seed + e`, far below it).
pub const EVAL_SEED: u64 = 1_000_000;
/// The five schemes of Section V, in the paper's order.
pub const SCHEMES: [Scheme; 5] = Scheme::ALL;
fn parse_policy(s: &str) -> Option<Policy> {
    Policy::ALL.into_iter().find(|p| p.name() == s)
}

/// Element pattern of the surface's antennas.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, PartialOrd, Ord)]
pub enum Pattern {
    #[serde(rename = "iso")]
    Isotropic,
    #[serde(rename = "3gpp")]
    ThreeGpp,
}

impl Pattern {
    pub fn tag(self) -> &'static str {
        match self {
            Pattern::Isotropic => "iso",
            Pattern::ThreeGpp => "3gpp",
        }
    }
    fn parse(s: &str) -> Option<Self> {
        [Pattern::Isotropic, Pattern::ThreeGpp].into_iter().find(|p| p.tag() == s)
    }
}

/// One scenario variant: the shipped default with P_max, T_r and the element pattern set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, PartialOrd, Ord)]
pub struct GridPoint {
    pub p_max_mw: u32,
    pub t_r_slots: u32,
    pub pattern: Pattern,
}

/// The paper's default: P_max = 40 mW, T_r = 10, isotropic elements.
pub const DEFAULT_POINT: GridPoint = GridPoint { p_max_mw: 40, t_r_slots: 10, pattern: Pattern::Isotropic };

impl GridPoint {
    pub fn tag(&self) -> String {
        format!("p{}-tr{}-{}", self.p_max_mw, self.t_r_slots, self.pattern.tag())
    }

    fn parse(p: &str, tr: &str, pat: &str) -> Option<Self> {
        Some(Self {
            p_max_mw: p.strip_prefix('p')?.parse().ok()?,
            t_r_slots: tr.strip_prefix("tr")?.parse().ok()?,
            pattern: Pattern::parse(pat)?,
        })
    }

    /// The scenario file of this point (the shipped default with three keys overridden).
    pub fn scenario_file(&self) -> Result<ScenarioFile, String> {
        let mut f = ScenarioFile::parse(DEFAULT_TOML)?;
        f.radio.tx_power_mw_max = self.p_max_mw as f64;
        f.time.sixdma_period_slots = self.t_r_slots as usize;
        f.radio.element_pattern = match self.pattern {
            Pattern::Isotropic => PatternJson::Isotropic,
            Pattern::ThreeGpp => PatternJson::ThreeGpp,
        };
        f.to_scenario().map_err(|e| format!("grid point {}: {e}", self.tag()))?;
        Ok(f)
    }

    pub fn scenario_toml(&self) -> Result<String, String> {
        toml::to_string(&self.scenario_file()?).map_err(|e| format!("grid point {}: cannot write TOML: {e}", self.tag()))
    }

    pub fn scenario(&self) -> Result<Scenario, String> {
        self.scenario_file()?.to_scenario()
    }
}

/// One unit of work.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Job {
    /// Train a scheme at a grid point, export, evaluate through the core.
    Train { scheme: Scheme, point: GridPoint, seed: u64, episodes: u64 },
    /// A non-learning policy at a grid point, with the proposed scheme's 6DMA freedom.
    Baseline { policy: Policy, point: GridPoint },
    /// Table III: per-agent forward latency of the proposed default run's actors.
    Latency { episodes: u64, repeats: u32 },
    /// The proposed default run's (and the optimiser's) flight, slot by slot.
    Trajectory { episodes: u64 },
}

impl Job {
    pub fn id(&self) -> String {
        match self {
            Job::Train { scheme, point, seed, episodes } => format!("{}-{}-s{seed}-e{episodes}", scheme_name(*scheme), point.tag()),
            Job::Baseline { policy, point } => format!("{}-{}", policy.name(), point.tag()),
            Job::Latency { episodes, repeats } => format!("latency-e{episodes}-r{repeats}"),
            Job::Trajectory { episodes } => format!("trajectory-e{episodes}"),
        }
    }

    /// Parses an id written by [`Job::id`] (and only those: the round trip must match).
    pub fn parse(id: &str) -> Result<Job, String> {
        let bad = || {
            format!(
                "`{id}` is not a figures job id (e.g. proposed-p40-tr10-iso-s0-e1000, optimizer-p40-tr10-iso, latency-e1000-r20000, trajectory-e1000)"
            )
        };
        let parts: Vec<&str> = id.split('-').collect();
        let num = |s: &str, prefix: &str| s.strip_prefix(prefix).and_then(|v| v.parse::<u64>().ok());
        let job = match parts.as_slice() {
            ["latency", e, r] => Job::Latency {
                episodes: num(e, "e").ok_or_else(bad)?,
                repeats: num(r, "r").and_then(|r| u32::try_from(r).ok()).ok_or_else(bad)?,
            },
            ["trajectory", e] => Job::Trajectory { episodes: num(e, "e").ok_or_else(bad)? },
            [policy, p, tr, pat] if parse_policy(policy).is_some() => {
                Job::Baseline { policy: parse_policy(policy).ok_or_else(bad)?, point: GridPoint::parse(p, tr, pat).ok_or_else(bad)? }
            }
            [scheme @ .., p, tr, pat, s, e] if !scheme.is_empty() => Job::Train {
                scheme: parse_scheme(&scheme.join("-")).map_err(|_| bad())?,
                point: GridPoint::parse(p, tr, pat).ok_or_else(bad)?,
                seed: num(s, "s").ok_or_else(bad)?,
                episodes: num(e, "e").ok_or_else(bad)?,
            },
            _ => return Err(bad()),
        };
        if job.id() != id {
            return Err(bad());
        }
        Ok(job)
    }

    /// Jobs whose outputs this one reads.
    pub fn depends_on(&self) -> Vec<Job> {
        match self {
            Job::Latency { episodes, .. } | Job::Trajectory { episodes } => vec![proposed_default(*episodes)],
            _ => Vec::new(),
        }
    }

    /// Wall-clock measurements: a scheduler should run these alone.
    pub fn exclusive(&self) -> bool {
        matches!(self, Job::Latency { .. })
    }
}

/// The proposed scheme at the default point, training seed 0: Table III and the trajectory.
pub fn proposed_default(episodes: u64) -> Job {
    Job::Train { scheme: Scheme::Proposed, point: DEFAULT_POINT, seed: 0, episodes }
}

/// What a reproduction is configured by; saved as `DIR/plan.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanConfig {
    pub quick: bool,
    /// Training episodes of every run (the paper: 1000).
    pub episodes: u64,
    /// Training seeds of the convergence figures (the sweeps use seed 0).
    pub seeds: u64,
    /// Evaluation episodes per point (the paper: 20 executions).
    pub eval_episodes: u32,
    pub p_max_grid_mw: Vec<u32>,
    pub t_r_grid_slots: Vec<u32>,
    /// Timed forward passes per agent and numeric mode.
    pub latency_repeats: u32,
}

impl PlanConfig {
    pub fn full() -> Self {
        Self {
            quick: false,
            episodes: 1000,
            seeds: 3,
            eval_episodes: 20,
            p_max_grid_mw: vec![10, 20, 30, 40, 50],
            t_r_grid_slots: vec![5, 10, 15, 20, 30],
            latency_repeats: 20_000,
        }
    }

    /// Exercises every code path in minutes: 6 episodes (layer-2 updates start in episode 5,
    /// once the buffer holds a 256-transition batch), 2 seeds, two points per sweep.
    pub fn quick() -> Self {
        Self {
            quick: true,
            episodes: 6,
            seeds: 2,
            eval_episodes: 2,
            p_max_grid_mw: vec![10, 40],
            t_r_grid_slots: vec![5, 10],
            latency_repeats: 2_000,
        }
    }

    /// The P_max sweep's points (at the default T_r), then the T_r sweep's (at the default
    /// P_max), the shared default point once, then the 3GPP default point.
    pub fn points(&self) -> Vec<GridPoint> {
        let mut out: Vec<GridPoint> = Vec::new();
        let mut add = |p: GridPoint| {
            if !out.contains(&p) {
                out.push(p);
            }
        };
        add(DEFAULT_POINT);
        for &p in &self.p_max_grid_mw {
            add(GridPoint { p_max_mw: p, ..DEFAULT_POINT });
        }
        for &t in &self.t_r_grid_slots {
            add(GridPoint { t_r_slots: t, ..DEFAULT_POINT });
        }
        add(GridPoint { pattern: Pattern::ThreeGpp, ..DEFAULT_POINT });
        out
    }

    pub fn validate(&self) -> Result<(), String> {
        if self.episodes == 0 || self.seeds == 0 || self.eval_episodes == 0 || self.latency_repeats == 0 {
            return Err("episodes, seeds, eval episodes and latency repeats must be at least 1".into());
        }
        if !self.p_max_grid_mw.contains(&DEFAULT_POINT.p_max_mw) || !self.t_r_grid_slots.contains(&DEFAULT_POINT.t_r_slots) {
            return Err("the grids must contain the default point (P_max 40 mW, T_r 10)".into());
        }
        for p in self.points() {
            p.scenario()?;
        }
        Ok(())
    }
}

/// The jobs of a configuration, dependencies before dependants.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub config: PlanConfig,
    pub jobs: Vec<String>,
}

impl Plan {
    pub fn new(config: PlanConfig) -> Result<Self, String> {
        config.validate()?;
        let e = config.episodes;
        let mut jobs = vec![proposed_default(e)];
        let mut add = |j: Job| {
            if !jobs.contains(&j) {
                jobs.push(j);
            }
        };
        // Cheap baselines first, so a partial run already shows the references.
        for point in config.points() {
            for policy in Policy::ALL {
                add(Job::Baseline { policy, point });
            }
        }
        add(Job::Trajectory { episodes: e });
        for point in config.points() {
            let schemes: &[Scheme] = if point.pattern == Pattern::ThreeGpp { &[Scheme::RotationOnly] } else { &SCHEMES };
            for &scheme in schemes {
                add(Job::Train { scheme, point, seed: 0, episodes: e });
            }
        }
        for seed in 1..config.seeds {
            for scheme in SCHEMES {
                add(Job::Train { scheme, point: DEFAULT_POINT, seed, episodes: e });
            }
        }
        add(Job::Latency { episodes: e, repeats: config.latency_repeats });
        Ok(Self { config, jobs: jobs.iter().map(Job::id).collect() })
    }

    pub fn parsed(&self) -> Result<Vec<Job>, String> {
        self.jobs.iter().map(|id| Job::parse(id)).collect()
    }

    /// One self-contained command per line.
    pub fn job_lines(&self, out: &Path) -> String {
        let mut s = String::new();
        for id in &self.jobs {
            s.push_str(&format!("sixdma figures job {id} --out {} --eval-episodes {}\n", out.display(), self.config.eval_episodes));
        }
        s
    }

    /// `ID<TAB>exclusive|shared<TAB>DEP,DEP…` for every job (a scheduler starts a job when its
    /// dependencies are done; an exclusive one runs alone).
    pub fn deps_lines(&self) -> Result<String, String> {
        let mut s = String::new();
        for job in self.parsed()? {
            let deps: Vec<String> = job.depends_on().iter().map(Job::id).collect();
            s.push_str(&format!("{}\t{}\t{}\n", job.id(), if job.exclusive() { "exclusive" } else { "shared" }, deps.join(",")));
        }
        Ok(s)
    }

    /// Writes `jobs.txt`, `jobs.deps` and `plan.json` into `out`.
    pub fn write(&self, out: &Path) -> Result<(), String> {
        std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
        write_atomic(&out.join("jobs.txt"), self.job_lines(out).as_bytes())?;
        write_atomic(&out.join("jobs.deps"), self.deps_lines()?.as_bytes())?;
        let json = serde_json::to_string_pretty(self).map_err(|e| e.to_string())?;
        write_atomic(&out.join("plan.json"), json.as_bytes())
    }

    pub fn read(out: &Path) -> Result<Self, String> {
        let path = out.join("plan.json");
        let text = std::fs::read_to_string(&path)
            .map_err(|e| format!("cannot read {}: {e} (run `sixdma figures jobs --out {}` first)", path.display(), out.display()))?;
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
    }
}

pub fn job_dir(out: &Path, id: &str) -> PathBuf {
    out.join("jobs").join(id)
}

pub fn run_dir(out: &Path, id: &str) -> PathBuf {
    out.join("runs").join(id)
}

/// `DIR/jobs/ID/done.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Done {
    pub id: String,
    pub eval_episodes: u32,
    pub wall_s: f64,
}

/// `DIR/runs/ID/trained.json`: training and export finished (the checkpoint is removed), with
/// the settings that decide the result besides the job id.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trained {
    pub episodes: u64,
    /// Runs trained before `--beam-gradient` existed used the critic.
    #[serde(default)]
    pub beam_gradient: BeamGradient,
    /// Runs trained before `--uav-shaping` existed used none (0).
    #[serde(default)]
    pub uav_shaping: f32,
}

impl Trained {
    fn of(cfg: &TrainConfig) -> Self {
        Self { episodes: cfg.episodes, beam_gradient: cfg.beam_gradient, uav_shaping: cfg.uav_shaping }
    }
}

/// `DIR/jobs/ID/eval.json` of a training or baseline job.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalOutput {
    pub id: String,
    /// A scheme name (learned) or a baseline's name.
    pub policy: String,
    pub learned: bool,
    pub point: GridPoint,
    /// Training seed and episodes (zero for baselines).
    pub seed: u64,
    pub episodes: u64,
    pub eval_seed: u64,
    pub per_episode: Vec<EpisodeEval>,
}

/// One timed agent of Table III.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LatencyRow {
    pub agent: String,
    pub numeric: String,
    pub samples: usize,
    pub latency_us_avg: f64,
    pub latency_us_p99: f64,
    pub latency_us_max: f64,
}

/// `DIR/jobs/latency-…/latency.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LatencyOutput {
    pub id: String,
    /// `trained (<run id>)` or `random (…)`.
    pub weights: String,
    pub rows: Vec<LatencyRow>,
}

/// One slot of a recorded flight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrajectorySlot {
    pub slot: usize,
    pub uav_m: Vec<[f32; 3]>,
    pub surface_center_m: [f32; 3],
    pub surface_rotation_rad: [f32; 3],
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Flight {
    pub policy: String,
    pub slots: Vec<TrajectorySlot>,
}

/// `DIR/jobs/trajectory-…/trajectory.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryOutput {
    pub id: String,
    pub eval_seed: u64,
    pub targets_m: Vec<[f32; 3]>,
    pub uav_end_m: Vec<[f32; 3]>,
    pub flights: Vec<Flight>,
}

fn v(p: &sixdma_core::Vec3) -> [f32; 3] {
    [p.x, p.y, p.z]
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), String> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    }
    let json = serde_json::to_string_pretty(value).map_err(|e| e.to_string())?;
    write_atomic(path, json.as_bytes())
}

pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{} is corrupt: {e}", path.display()))
}

/// Whether a job's outputs exist for `eval_episodes` evaluation episodes.
pub fn is_done(out: &Path, id: &str, eval_episodes: u32) -> bool {
    matches!(read_json::<Done>(&job_dir(out, id).join("done.json")), Ok(d) if d.eval_episodes == eval_episodes)
}

/// Runs one job into `out` (idempotent: a done job is skipped; training resumes from its
/// checkpoint). `stop` interrupts training after the current episode. Returns a summary line.
pub fn run_job(id: &str, out: &Path, eval_episodes: u32, stop: Arc<AtomicBool>) -> Result<String, String> {
    let job = Job::parse(id)?;
    if eval_episodes == 0 {
        return Err("--eval-episodes must be at least 1".into());
    }
    if is_done(out, id, eval_episodes) {
        return Ok(format!("{id}: already done ({})", job_dir(out, id).join("done.json").display()));
    }
    let t0 = Instant::now();
    let what = match job {
        Job::Train { scheme, point, seed, episodes } => train_job(id, out, scheme, point, seed, episodes, eval_episodes, stop)?,
        Job::Baseline { policy, point } => baseline_job(id, out, policy, point, eval_episodes)?,
        Job::Latency { episodes, repeats } => latency_job(id, out, episodes, repeats, eval_episodes)?,
        Job::Trajectory { episodes } => trajectory_job(id, out, episodes)?,
    };
    let wall_s = t0.elapsed().as_secs_f64();
    write_json(&job_dir(out, id).join("done.json"), &Done { id: id.into(), eval_episodes, wall_s })?;
    Ok(format!("{id}: {what} in {wall_s:.1} s"))
}

#[allow(clippy::too_many_arguments)]
fn train_job(
    id: &str,
    out: &Path,
    scheme: Scheme,
    point: GridPoint,
    seed: u64,
    episodes: u64,
    eval_episodes: u32,
    stop: Arc<AtomicBool>,
) -> Result<String, String> {
    let dir = run_dir(out, id);
    let trained_path = dir.join("trained.json");
    let config = TrainConfig::paper(scheme, episodes, seed, point.scenario_toml()?);
    let trained = matches!(read_json::<Trained>(&trained_path), Ok(t) if t == Trained::of(&config));
    if !trained && trained_path.exists() {
        return Err(format!("{} was trained with other settings than job {id} now uses; remove it", dir.display()));
    }
    if !trained {
        let mut run = if dir.join("checkpoint.bin").exists() {
            let run = Run::resume(&dir)?;
            // Trained::of covers the episodes, the beam gradient and the shaping.
            if run.cfg.seed != seed || run.cfg.scheme()? != scheme || Trained::of(&run.cfg) != Trained::of(&config) {
                return Err(format!("{} holds a run of other settings than job {id}; remove it", dir.display()));
            }
            eprintln!("{id}: resuming at episode {} of {episodes}", run.episodes_done);
            run
        } else {
            eprintln!("{id}: training {episodes} episodes into {}", dir.display());
            Run::new(&dir, config.clone())?
        };
        run.train(stop.clone(), false).map_err(|e| {
            if stop.load(std::sync::atomic::Ordering::SeqCst) {
                format!("{id}: interrupted; the checkpoint is in {}; rerun the job to resume", dir.display())
            } else {
                e
            }
        })?;
        crate::train::export::export_run(&dir, scheme)?;
        // The weights and metrics.csv are all the figures need; a finished checkpoint (about
        // 100 MB, mostly replay buffer) would only fill the disk, 56 times over.
        write_json(&trained_path, &Trained::of(&config))?;
        std::fs::remove_file(dir.join("checkpoint.bin")).map_err(|e| format!("cannot remove {}/checkpoint.bin: {e}", dir.display()))?;
    }
    let per_episode =
        crate::eval::evaluate_episodes(&dir.join("weights"), point.scenario()?, eval_episodes, EVAL_SEED, InferenceMode::F32)?;
    let mean = per_episode.iter().map(|e| e.sum_rate_bps_hz as f64).sum::<f64>() / per_episode.len().max(1) as f64;
    write_json(
        &job_dir(out, id).join("eval.json"),
        &EvalOutput {
            id: id.into(),
            policy: scheme_name(scheme).into(),
            learned: true,
            point,
            seed,
            episodes,
            eval_seed: EVAL_SEED,
            per_episode,
        },
    )?;
    Ok(format!("trained and evaluated (mean sum rate {mean:.4} bit/s/Hz)"))
}

fn baseline_job(id: &str, out: &Path, policy: Policy, point: GridPoint, eval_episodes: u32) -> Result<String, String> {
    let scenario = point.scenario()?;
    let mut per_episode = Vec::new();
    for e in 0..eval_episodes as u64 {
        let s = crate::baselines::run_episode(scenario, Scheme::Proposed, policy, EVAL_SEED + e)?;
        per_episode.push(EpisodeEval::from_baseline(&s, scenario.slots as u32));
    }
    let mean = per_episode.iter().map(|e| e.sum_rate_bps_hz as f64).sum::<f64>() / per_episode.len().max(1) as f64;
    write_json(
        &job_dir(out, id).join("eval.json"),
        &EvalOutput {
            id: id.into(),
            policy: policy.name().into(),
            learned: false,
            point,
            seed: 0,
            episodes: 0,
            eval_seed: EVAL_SEED,
            per_episode,
        },
    )?;
    Ok(format!("evaluated (mean sum rate {mean:.4} bit/s/Hz)"))
}

/// The weights of the proposed default run when its job is done, else seeded random ones.
fn latency_weights(out: &Path, episodes: u64, numeric: Numeric) -> Result<(firmware_sim::weights::WeightSet, String), String> {
    let dep = proposed_default(episodes).id();
    let sub = if numeric == Numeric::F32 { "weights" } else { "weights-q16" };
    if job_dir(out, &dep).join("done.json").exists() {
        Ok((load_weights(&run_dir(out, &dep).join(sub))?, format!("trained ({dep})")))
    } else {
        Ok((
            firmware_sim::weights::WeightSet::random(firmware_sim::GOLDEN_WEIGHTS_SEED, numeric, Scheme::Proposed),
            format!("random (seed {}; {dep} not done)", firmware_sim::GOLDEN_WEIGHTS_SEED),
        ))
    }
}

/// Times `f` once per call, `repeats` calls, in nanoseconds.
fn time_calls<T>(repeats: u32, mut f: impl FnMut(usize) -> T) -> Vec<u64> {
    let mut ns = Vec::with_capacity(repeats as usize);
    for i in 0..repeats as usize {
        let t0 = Instant::now();
        std::hint::black_box(f(i));
        ns.push(t0.elapsed().as_nanos() as u64);
    }
    ns
}

fn latency_job(id: &str, out: &Path, episodes: u64, repeats: u32, eval_episodes: u32) -> Result<String, String> {
    let scenario = DEFAULT_POINT.scenario()?;
    let mut rows = Vec::new();
    let mut source = String::new();
    for (mode, numeric) in [(InferenceMode::F32, Numeric::F32), (InferenceMode::Fixed, Numeric::Q16_16)] {
        let (set, weights) = latency_weights(out, episodes, numeric)?;
        source = weights;
        let blobs = set.blobs();
        let ctrl = Controller::load(&blobs, mode).map_err(|e| e.to_string())?;
        // Real observations (the evaluation episodes' own), cycled through the timed calls.
        let (mut layer2, mut layer1) = (Vec::new(), Vec::new());
        for e in 0..eval_episodes.max(1) as u64 {
            play_episode(&ctrl, scenario, EVAL_SEED + e, |env| {
                if env.done() {
                    return;
                }
                if env.sixdma_due() {
                    layer1.push(env.observe_sixdma());
                }
                layer2.push(env.observe());
            })?;
        }
        let name = mode.name().to_string();
        let mut push = |agent: String, ns: Vec<u64>| {
            if let Some(s) = firmware_sim::report::stats(&ns) {
                rows.push(LatencyRow {
                    agent,
                    numeric: name.clone(),
                    samples: s.samples,
                    latency_us_avg: s.latency_us_avg,
                    latency_us_p99: s.latency_us_p99,
                    latency_us_max: s.latency_us_max,
                });
            }
        };
        for m in 0..UAVS {
            push(format!("UAV agent {}", m + 1), time_calls(repeats, |i| ctrl.infer_uav(m, &layer2[i % layer2.len()].uav[m])));
        }
        push("Beamforming agent".into(), time_calls(repeats, |i| ctrl.infer_beam(&layer2[i % layer2.len()].beam)));
        push("6DMA agent".into(), time_calls(repeats, |i| ctrl.infer_sixdma(&layer1[i % layer1.len()])));
    }
    write_json(&job_dir(out, id).join("latency.json"), &LatencyOutput { id: id.into(), weights: source.clone(), rows })?;
    Ok(format!("measured {repeats} forward passes per agent and mode on {source} weights"))
}

fn record(env: &Env) -> TrajectorySlot {
    TrajectorySlot {
        slot: env.slot(),
        uav_m: env.uav_positions_m().iter().map(v).collect(),
        surface_center_m: v(&env.pose().center_m),
        surface_rotation_rad: env.pose().rotation_rad,
    }
}

fn trajectory_job(id: &str, out: &Path, episodes: u64) -> Result<String, String> {
    let dep = proposed_default(episodes).id();
    if !job_dir(out, &dep).join("done.json").exists() {
        return Err(format!("job {dep} is not done; run it first (`sixdma figures job {dep} --out {}`)", out.display()));
    }
    let scenario = DEFAULT_POINT.scenario()?;
    let set = load_weights(&run_dir(out, &dep).join("weights"))?;
    let blobs = set.blobs();
    let ctrl = Controller::load(&blobs, InferenceMode::F32).map_err(|e| e.to_string())?;
    let mut learned = Vec::new();
    play_episode(&ctrl, scenario, EVAL_SEED, |env| learned.push(record(env)))?;
    // The optimiser's flight on the same seed.
    let mut optimised = Vec::new();
    run_episode_observed(scenario, Scheme::Proposed, Policy::Optimizer, EVAL_SEED, |env| optimised.push(record(env)))?;
    let output = TrajectoryOutput {
        id: id.into(),
        eval_seed: EVAL_SEED,
        targets_m: scenario.targets_m.iter().map(v).collect(),
        uav_end_m: scenario.uav_end_m.iter().map(v).collect(),
        flights: vec![
            Flight { policy: format!("learned ({dep})"), slots: learned },
            Flight { policy: "optimizer".into(), slots: optimised },
        ],
    };
    write_json(&job_dir(out, id).join("trajectory.json"), &output)?;
    Ok(format!("recorded {} slots of the learned and the optimiser's flights", scenario.slots))
}
