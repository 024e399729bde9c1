//! `sixdma figures job`: one job (train + export + evaluate, a baseline, latency, trajectory,
//! the imperfect-information sweep, one controller across P_max, the held-out draws); a job
//! whose `DIR/jobs/ID/done.json` exists is skipped, a training job resumes its checkpoint.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use serde::Serialize;
use sixdma_core::blob::Scheme;
use sixdma_core::controller::{Controller, InferenceMode};
use sixdma_core::env::Env;
use sixdma_core::mlp::Numeric;
use sixdma_core::scenario::{Scenario, UAVS};

use super::outputs::{
    Done, DrawsOutput, ErrorLevel, ErrorsOutput, EvalOutput, Flight, LatencyOutput, LatencyRow, ONE_CONTROLLER, OneControllerOutput,
    Trained, TrajectoryOutput, TrajectorySlot, is_done, read_json,
};
use super::plan::{
    DRAW_SEED, ERROR_LEVELS, ERROR_SEED, EVAL_SEED, GridPoint, Job, Method, Plan, PlanConfig, blobs_of, job_dir, proposed_default, run_dir,
    site_config,
};
use crate::evaluate::episodes::{load_weights, play_episode};
use crate::learn::hdrl::{Run, TrainConfig, write_atomic};
use crate::reference::baselines::{Policy, run_episode_observed};
use crate::scenario::file::ScenarioFile;
use crate::scenario::perception::InputErrors;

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

/// Runs one job into `out`, whose `plan.json` names the base scenario (idempotent: a done job
/// is skipped; training resumes from its checkpoint). `stop` interrupts training after the
/// current episode. Returns a summary line.
pub fn run_job(id: &str, out: &Path, eval_episodes: u32, stop: Arc<AtomicBool>) -> Result<String, String> {
    let job = Job::parse(id)?;
    if eval_episodes == 0 {
        return Err("--eval-episodes must be at least 1".into());
    }
    if is_done(out, id, eval_episodes) {
        return Ok(format!("{id}: already done ({})", job_dir(out, id).join("done.json").display()));
    }
    let plan = Plan::read(out)?;
    let base = plan.config.base_toml();
    let default = plan.config.default_point()?;
    let t0 = Instant::now();
    let what = match job {
        Job::Train { scheme, point, seed, method } => train_job(id, out, base, scheme, point, seed, method, eval_episodes, stop)?,
        Job::Baseline { policy, scheme, point } => baseline_job(id, out, &point.scenario(base)?, policy, scheme, point, eval_episodes)?,
        Job::Latency { method, repeats } => {
            latency_job(id, out, default.scenario(base)?, proposed_default(default, method), repeats, eval_episodes)?
        }
        Job::Trajectory { method } => trajectory_job(id, out, default.scenario(base)?, proposed_default(default, method))?,
        Job::Errors { method } => errors_job(id, out, default.scenario(base)?, proposed_default(default, method), eval_episodes)?,
        Job::Site { method } => site_job(id, out, base, method, stop)?,
        Job::OneController { method, site } => one_controller_job(id, out, &plan.config, blobs_of(default, method, site), eval_episodes)?,
        Job::Draws { method, draws, site } => draws_job(id, out, base, blobs_of(default, method, site), draws)?,
    };
    let wall_s = t0.elapsed().as_secs_f64();
    write_json(&job_dir(out, id).join("done.json"), &Done { id: id.into(), eval_episodes, wall_s })?;
    Ok(format!("{id}: {what} in {wall_s:.1} s"))
}

#[allow(clippy::too_many_arguments)]
fn train_job(
    id: &str,
    out: &Path,
    base: &str,
    scheme: Scheme,
    point: GridPoint,
    seed: u64,
    method: Method,
    eval_episodes: u32,
    stop: Arc<AtomicBool>,
) -> Result<String, String> {
    let dir = run_dir(out, id);
    train_into(id, &dir, scheme, method, method.config(scheme, seed, point.scenario_toml(base)?), stop)?;
    let per_episode = crate::evaluate::episodes::evaluate_episodes(
        &dir.join("weights"),
        point.scenario(base)?,
        eval_episodes,
        EVAL_SEED,
        InferenceMode::F32,
    )?;
    let eval = EvalOutput::learned(id, scheme, method, point, seed, per_episode);
    write_json(&job_dir(out, id).join("eval.json"), &eval)?;
    Ok(format!("trained and evaluated (mean sum rate {:.4} bit/s/Hz)", eval.mean_sum_rate_bps_hz()))
}

/// The site controller: trained and exported; the one-controller and draws jobs evaluate it.
fn site_job(id: &str, out: &Path, base: &str, method: Method, stop: Arc<AtomicBool>) -> Result<String, String> {
    if ScenarioFile::parse(base)?.distribution.is_none() {
        return Err(format!("{id}: the plan's base scenario has no [distribution] to train a site controller over"));
    }
    train_into(id, &run_dir(out, id), Scheme::Proposed, method, site_config(method, 0, base.to_string()), stop)?;
    Ok("trained the site controller".into())
}

/// Trains `config` into `dir` (resuming its checkpoint) and exports its blobs, unless `dir`
/// already holds that training (`trained.json`).
fn train_into(id: &str, dir: &Path, scheme: Scheme, method: Method, config: TrainConfig, stop: Arc<AtomicBool>) -> Result<(), String> {
    let trained_path = dir.join("trained.json");
    let trained = matches!(read_json::<Trained>(&trained_path), Ok(t) if t.config == config);
    if !trained && trained_path.exists() {
        return Err(format!("{} was trained with other settings than job {id} now uses; remove it", dir.display()));
    }
    if !trained {
        let mut run = if dir.join("checkpoint.bin").exists() {
            let run = Run::resume(dir)?;
            if run.cfg != config {
                return Err(format!("{} holds a run of other settings than job {id}; remove it", dir.display()));
            }
            eprintln!("{id}: resuming at episode {} of {}", run.episodes_done, config.episodes);
            run
        } else {
            eprintln!("{id}: training ({}) into {}", method.tag(), dir.display());
            Run::new(dir, config.clone())?
        };
        run.train(stop.clone(), false).map_err(|e| {
            if stop.load(std::sync::atomic::Ordering::SeqCst) {
                format!("{id}: interrupted; the checkpoint is in {}; rerun the job to resume", dir.display())
            } else {
                e
            }
        })?;
        crate::learn::export::export_run(dir, scheme, config.uav_layout(), config.stations_m()?)?;
        // The weights, metrics.csv and teacher.csv are all the figures need; a finished
        // checkpoint (about 100 MB, mostly replay buffer) would only fill the disk.
        write_json(&trained_path, &Trained { config: config.clone() })?;
        let ckpt = dir.join("checkpoint.bin");
        if ckpt.exists() {
            std::fs::remove_file(&ckpt).map_err(|e| format!("cannot remove {}: {e}", ckpt.display()))?;
        }
    }
    Ok(())
}

fn baseline_job(
    id: &str,
    out: &Path,
    scenario: &Scenario,
    policy: Policy,
    scheme: Scheme,
    point: GridPoint,
    eval_episodes: u32,
) -> Result<String, String> {
    let per_episode = crate::evaluate::episodes::baseline_episodes(*scenario, scheme, policy, eval_episodes, EVAL_SEED, InputErrors::NONE)?;
    let eval = EvalOutput::baseline(id, policy, scheme, point, per_episode);
    write_json(&job_dir(out, id).join("eval.json"), &eval)?;
    Ok(format!("evaluated (mean sum rate {:.4} bit/s/Hz)", eval.mean_sum_rate_bps_hz()))
}

/// The weights of the proposed default run when its job is done, else seeded random ones.
fn latency_weights(out: &Path, dep: Job, numeric: Numeric) -> Result<(firmware_sim::weights::WeightSet, String), String> {
    let dep = dep.id();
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

fn latency_job(id: &str, out: &Path, scenario: Scenario, dep: Job, repeats: u32, eval_episodes: u32) -> Result<String, String> {
    let mut rows = Vec::new();
    let mut source = String::new();
    for (mode, numeric) in [(InferenceMode::F32, Numeric::F32), (InferenceMode::Fixed, Numeric::Q16_16)] {
        let (set, weights) = latency_weights(out, dep, numeric)?;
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
                    latency_us_median: s.latency_us_median,
                    latency_us_p99: s.latency_us_p99,
                    latency_us_max: s.latency_us_max,
                });
            }
        };
        for m in 0..UAVS {
            push(format!("UAV agent {}", m + 1), time_calls(repeats, |i| ctrl.infer_uav_in(m, &layer2[i % layer2.len()])));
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

/// The weights folder of a done training job, or an error naming the job to run first.
fn trained_weights(out: &Path, dep: Job) -> Result<PathBuf, String> {
    let dep = dep.id();
    if !job_dir(out, &dep).join("done.json").exists() {
        return Err(format!("job {dep} is not done; run it first (`sixdma figures job {dep} --out {}`)", out.display()));
    }
    Ok(run_dir(out, &dep).join("weights"))
}

fn trajectory_job(id: &str, out: &Path, scenario: Scenario, dep: Job) -> Result<String, String> {
    let set = load_weights(&trained_weights(out, dep)?)?;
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
            Flight { policy: format!("learned ({})", dep.id()), slots: learned },
            Flight { policy: "optimizer".into(), slots: optimised },
        ],
    };
    write_json(&job_dir(out, id).join("trajectory.json"), &output)?;
    Ok(format!("recorded {} slots of the learned and the optimiser's flights", scenario.slots))
}

fn one_controller_job(id: &str, out: &Path, config: &PlanConfig, dep: Job, eval_episodes: u32) -> Result<String, String> {
    let weights = trained_weights(out, dep)?;
    let (scheme, seed, method) = match dep {
        Job::Train { scheme, seed, method, .. } => (scheme, seed, method),
        Job::Site { method } => (Scheme::Proposed, 0, method),
        _ => return Err(format!("{id}: depends on a training job")),
    };
    let mut points = Vec::new();
    for point in config.p_points()? {
        let per_episode = crate::evaluate::episodes::evaluate_episodes(
            &weights,
            point.scenario(config.base_toml())?,
            eval_episodes,
            EVAL_SEED,
            InferenceMode::F32,
        )?;
        let mut e = EvalOutput::learned(id, scheme, method, point, seed, per_episode);
        e.method = ONE_CONTROLLER.into();
        points.push(e);
    }
    let n = points.len();
    write_json(&job_dir(out, id).join("one_controller.json"), &OneControllerOutput { id: id.into(), weights: dep.id(), points })?;
    Ok(format!("evaluated the blobs of {} at {n} P_max points", dep.id()))
}

fn draws_job(id: &str, out: &Path, base: &str, dep: Job, draws: u32) -> Result<String, String> {
    let weights = trained_weights(out, dep)?;
    let site = ScenarioFile::parse(base)?;
    let dir = job_dir(out, id);
    std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let (rows, summary) = crate::evaluate::draws::evaluate_draws(&weights, &site, draws, DRAW_SEED, InferenceMode::F32)?;
    crate::evaluate::draws::plot_draws(&dir, &rows, &summary, &dep.id())?;
    let line =
        format!("{draws} draws: mean fraction {:.3}, worst {:.3}", summary.mean_fraction_of_optimizer, summary.worst_fraction_of_optimizer);
    write_json(&dir.join("draws.json"), &DrawsOutput { id: id.into(), weights: dep.id(), summary })?;
    Ok(line)
}

fn errors_job(id: &str, out: &Path, scenario: Scenario, dep: Job, eval_episodes: u32) -> Result<String, String> {
    let weights = trained_weights(out, dep)?;
    let mut levels = Vec::new();
    for (csi_error_db, position_error_m) in ERROR_LEVELS {
        let errors = InputErrors { csi_error_db, position_error_m, seed: ERROR_SEED };
        let rows = crate::evaluate::episodes::evaluate_with_errors(
            &weights,
            scenario,
            eval_episodes,
            EVAL_SEED,
            InferenceMode::F32,
            true,
            errors,
        )?;
        levels.push(ErrorLevel { csi_error_db, position_error_m, rows });
    }
    write_json(
        &job_dir(out, id).join("errors.json"),
        &ErrorsOutput { id: id.into(), weights: format!("trained ({})", dep.id()), error_seed: ERROR_SEED, levels },
    )?;
    Ok(format!("evaluated {} error levels", ERROR_LEVELS.len()))
}
