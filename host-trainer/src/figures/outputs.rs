//! What the jobs write and the render reads: the JSON outputs under `DIR/jobs/ID/` and
//! `DIR/runs/ID/`.

use std::path::Path;

use serde::{Deserialize, Serialize};
use sixdma_core::blob::Scheme;

use super::plan::{EVAL_SEED, GridPoint, Method, job_dir};
use crate::evaluate::episodes::{EpisodeEval, EvalRow};
use crate::learn::hdrl::{TrainConfig, scheme_name};
use crate::reference::baselines::Policy;

/// `DIR/jobs/ID/done.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Done {
    pub id: String,
    pub eval_episodes: u32,
    pub wall_s: f64,
}

/// `DIR/runs/ID/trained.json`: training and export finished (the checkpoint is removed), with
/// the whole configuration it ran (the scenario included), so other settings never reuse it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trained {
    pub config: TrainConfig,
}

/// `DIR/jobs/ID/eval.json` of a training or baseline job.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalOutput {
    pub id: String,
    /// A scheme name (learned) or a baseline's name.
    pub policy: String,
    /// The scheme: learned, or whose 6DMA freedom the baseline had.
    pub scheme: String,
    /// `teacher`, `reward` (learned) or `baseline`.
    pub method: String,
    pub learned: bool,
    pub point: GridPoint,
    /// Training seed, and reward episodes or teacher rounds (zero for baselines).
    pub seed: u64,
    pub episodes: u64,
    pub eval_seed: u64,
    pub per_episode: Vec<EpisodeEval>,
}

impl EvalOutput {
    /// A learned scheme's evaluation (`episodes`: reward episodes or teacher rounds).
    pub fn learned(id: &str, scheme: Scheme, method: Method, point: GridPoint, seed: u64, per_episode: Vec<EpisodeEval>) -> Self {
        let episodes = match method {
            Method::Teacher { rounds, .. } => rounds as u64,
            Method::Reward { episodes } => episodes,
        };
        let name = scheme_name(scheme).to_string();
        Self {
            id: id.into(),
            policy: name.clone(),
            scheme: name,
            method: method.kind().into(),
            learned: true,
            point,
            seed,
            episodes,
            eval_seed: EVAL_SEED,
            per_episode,
        }
    }

    /// A baseline's evaluation under `scheme`'s freedom.
    pub fn baseline(id: &str, policy: Policy, scheme: Scheme, point: GridPoint, per_episode: Vec<EpisodeEval>) -> Self {
        Self {
            id: id.into(),
            policy: policy.name().into(),
            scheme: scheme_name(scheme).into(),
            method: "baseline".into(),
            learned: false,
            point,
            seed: 0,
            episodes: 0,
            eval_seed: EVAL_SEED,
            per_episode,
        }
    }

    /// The mean sum rate over the episodes.
    pub fn mean_sum_rate_bps_hz(&self) -> f64 {
        self.per_episode.iter().map(|e| e.sum_rate_bps_hz as f64).sum::<f64>() / self.per_episode.len().max(1) as f64
    }
}

/// One timed agent of Table III.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LatencyRow {
    pub agent: String,
    pub numeric: String,
    pub samples: usize,
    pub latency_us_avg: f64,
    /// Absent in outputs written before it was measured.
    #[serde(default)]
    pub latency_us_median: f64,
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

/// One error level of the imperfect-information sweep: the learned controller and both
/// baselines on the same noisy episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ErrorLevel {
    pub csi_error_db: Option<f32>,
    pub position_error_m: f32,
    pub rows: Vec<EvalRow>,
}

/// `DIR/jobs/errors-…/errors.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ErrorsOutput {
    pub id: String,
    pub weights: String,
    pub error_seed: u64,
    pub levels: Vec<ErrorLevel>,
}

pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{} is corrupt: {e}", path.display()))
}

/// Whether a job's outputs exist for `eval_episodes` evaluation episodes.
pub fn is_done(out: &Path, id: &str, eval_episodes: u32) -> bool {
    matches!(read_json::<Done>(&job_dir(out, id).join("done.json")), Ok(d) if d.eval_episodes == eval_episodes)
}

/// The one-controller line's evaluations: one per P_max point, the same blobs at each.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OneControllerOutput {
    pub id: String,
    /// The run whose blobs were evaluated (its job id).
    pub weights: String,
    /// Policy `proposed, one controller`, method [`ONE_CONTROLLER`], one per point.
    pub points: Vec<EvalOutput>,
}

/// The method tag of the one-controller line's rows.
pub const ONE_CONTROLLER: &str = "one controller";

/// The held-out draws' job output: whose blobs, and `sixdma eval --draws --json`'s summary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DrawsOutput {
    pub id: String,
    pub weights: String,
    pub summary: crate::evaluate::draws::DrawsSummary,
}
