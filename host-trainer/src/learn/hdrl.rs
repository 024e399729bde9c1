//! The hierarchical DRL loop of Algorithm 1: a TD3 6DMA agent every T_r slots over a MATD3 of
//! M UAV agents and one beamforming agent every slot, on the core's environment.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use serde::{Deserialize, Serialize};
use sixdma_core::beam_head::BeamHead;
use sixdma_core::blob::Scheme;
use sixdma_core::env::Env;
use sixdma_core::geometry::Vec3;
use sixdma_core::rng::SplitMix64;
use sixdma_core::scenario::*;

pub use super::layout::{
    BEAM_GROUP, L2_ACT, L2_AGENTS, L2_OBS, beam_observation, head_of, joint_obs, l2_act, l2_obs, layer1_groups, layer2_action,
    layer2_groups,
};
use super::replay::{PerConfig, Replay, ReplayKind};
use super::td3::{MultiTd3, Td3Config, Td3State, gaussian};

/// The beam actor's head (`sixdma_core::beam_head`), saved in `config.json`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum BeamHeadArg {
    /// The actor outputs the beams (the paper's design, and what runs saved before this option
    /// existed used).
    #[default]
    Direct,
    /// The actor outputs a power share and a λ per UAV; the core computes the beams in closed
    /// form. Its gradient in reward learning is the critic's.
    Structured,
}

impl BeamHeadArg {
    pub fn core(self) -> BeamHead {
        match self {
            BeamHeadArg::Direct => BeamHead::Direct,
            BeamHeadArg::Structured => BeamHead::Structured,
        }
    }
}

/// Where the beam agent's actor step takes `∂Q/∂a_beam` from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum BeamGradient {
    /// Its first centralised critic, the paper's MATD3 as written (and what runs saved before
    /// this option existed used).
    #[default]
    Critic,
    /// The known reward r_beam (exact: beams do not change the next state; `beam_reward`).
    Reward,
}

/// Everything a training run is configured by; saved as `config.json` in the run folder.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct TrainConfig {
    pub scheme: String,
    pub episodes: u64,
    pub seed: u64,
    pub replay: ReplayKind,
    pub per: PerConfig,
    /// Capacity of the layer-2 buffer (transitions); the 6DMA buffer holds a tenth.
    pub buffer_capacity: usize,
    pub batch: usize,
    /// Gaussian exploration std on [-1, 1] actions while `episode < explore_episodes`.
    pub noise_std: f32,
    /// Then linearly down to this by the last episode.
    pub noise_std_final: f32,
    pub explore_episodes: u64,
    /// Layer-2 gradient updates per slot once the buffer holds a batch.
    pub updates_per_slot: u32,
    pub checkpoint_every: u64,
    pub layer1: Td3Config,
    pub layer2: Td3Config,
    #[serde(default)]
    pub beam_gradient: BeamGradient,
    /// κ of the potential-based shaping of the UAV rewards (Ng, Harada, Russell, ICML 1999):
    /// `r_m + γ·Φ(p'_m) − Φ(p_m)` with `Φ(p) = −κ·‖p − q_rest‖ / 100 m`. It leaves the optimal
    /// policies unchanged; 0 turns it off.
    #[serde(default)]
    pub uav_shaping: f32,
    /// The teacher phase before the episodes (DAgger from the optimiser baseline,
    /// `teacher.rs`); absent in runs saved before it existed, which means off.
    #[serde(default)]
    pub teacher: super::teacher::TeacherConfig,
    /// Episodes at the start of the reward-learning phase in which only the critics learn (the
    /// actors stay as cloned): a remedy for the collapse of fine-tuned clones.
    #[serde(default)]
    pub critic_warmup_episodes: u64,
    #[serde(default)]
    pub beam_head: BeamHeadArg,
    /// One actor shared by the M UAV agents (parameter sharing), exported as M equal blobs.
    #[serde(default)]
    pub shared_uav_actor: bool,
    /// o_m also carries the other UAVs' positions relative to UAV m (observation layout 3,
    /// `UavLayout::Neighbours`). Written only when on, so a default run's config.json is as before.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub uav_neighbours: bool,
    /// o_m carries UAV m's hover station in place of p_BS (observation layout 4,
    /// `UavLayout::Station`), and the teacher flies those stations. Written only when on.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub uav_stations: bool,
    /// The beam actor reads the CSI rows' norms and correlations (observation layout 5,
    /// `UavLayout::Correlation`). Written only when on.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub beam_correlation: bool,
    /// Initial weight of a behaviour-cloning term toward the actors as the reward-learning
    /// phase finds them (the clone, after a teacher phase), decaying linearly to 0 by the last
    /// episode: TD3+BC's remedy for the collapse of fine-tuned clones. 0 = off.
    #[serde(default)]
    pub bc_weight: f32,
    /// Every episode (teacher rollouts, validation, reward-learning episodes) plays the instance
    /// drawn from the scenario's `[distribution]` with the episode's seed (issue 22), instead of
    /// the nominal instance. Written only when on, so a fixed-mission run's config.json is as before.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub site_draws: bool,
    /// With `site_draws`: the share of episodes (rollouts and validation, chosen by episode
    /// seed) that play the nominal instance instead of a draw, so that the site controller
    /// also serves the site's own missions. Written only when on.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub site_nominal_share: f32,
    /// With `site_nominal_share`: those nominal episodes draw P_max from the site's range,
    /// Γ_min reachable or not (`Missions::with_nominal_pmax`). Written only when on.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub site_nominal_pmax: bool,
    /// Every episode also draws which UAVs are in the system when (issue 23,
    /// `crate::reference::presence::draw_windows`). Written only when on.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub presence: bool,
    /// The scenario as resolved (TOML text), so a run folder is self-contained.
    pub scenario_toml: String,
}

/// Teacher episodes per DAgger round of the main job (`sixdma train --main-job`).
pub const MAIN_JOB_TEACHER_EPISODES: u32 = 20;
/// Share of the main job's episodes that play the site's nominal instance.
pub const MAIN_JOB_NOMINAL_SHARE: f32 = 0.25;

impl TrainConfig {
    /// The main job's inputs and plant on top of `self` (`cargo xtask train`, `sixdma train
    /// --main-job`, the figures' site job): every episode draws its instance from the site
    /// ([`MAIN_JOB_NOMINAL_SHARE`] of them the nominal one) and who is in the system, with one
    /// shared UAV actor told its hover station (observation layout 4). Chosen on validation
    /// (docs/site.md, "The main job trains the site controller"). The teacher is the caller's:
    /// the main job's runs [`MAIN_JOB_TEACHER_EPISODES`] episodes per round.
    pub fn with_main_job_inputs(mut self) -> Self {
        self.site_draws = true;
        self.site_nominal_share = MAIN_JOB_NOMINAL_SHARE;
        self.presence = true;
        self.shared_uav_actor = true;
        self.uav_stations = true;
        self
    }

    /// Paper Table II defaults for `episodes` episodes (exploration scaled to 60 %).
    pub fn paper(scheme: Scheme, episodes: u64, seed: u64, scenario_toml: String) -> Self {
        let layer2 = Td3Config { centralised: scheme != Scheme::Td3, ..Td3Config::default() };
        Self {
            scheme: scheme_name(scheme).into(),
            episodes,
            seed,
            replay: ReplayKind::Prioritized,
            per: PerConfig { alpha: 0.6, beta_start: 0.4 },
            buffer_capacity: 100_000,
            batch: 256,
            noise_std: 0.5,
            noise_std_final: 0.05,
            explore_episodes: episodes * 3 / 5,
            updates_per_slot: 1,
            checkpoint_every: 50,
            layer1: Td3Config::default(),
            layer2,
            // The project's default (docs/training.md): with the critic's gradient the beam agent
            // does not learn the sensing constraint once the surface moves.
            beam_gradient: BeamGradient::Reward,
            // Policy-invariant; without it the UAVs do not find the mast (docs/training.md).
            uav_shaping: 1.0,
            // The paper learns from rewards alone.
            teacher: super::teacher::TeacherConfig::OFF,
            critic_warmup_episodes: 0,
            beam_head: BeamHeadArg::Direct,
            shared_uav_actor: false,
            uav_neighbours: false,
            uav_stations: false,
            beam_correlation: false,
            bc_weight: 0.0,
            site_draws: false,
            site_nominal_share: 0.0,
            site_nominal_pmax: false,
            presence: false,
            scenario_toml,
        }
    }

    pub fn scheme(&self) -> Result<Scheme, String> {
        parse_scheme(&self.scheme)
    }

    /// The UAV observation layout of the run.
    pub fn uav_layout(&self) -> UavLayout {
        match (self.uav_neighbours, self.uav_stations, self.beam_correlation) {
            (true, _, _) => UavLayout::Neighbours,
            (false, true, _) => UavLayout::Station,
            (false, false, true) => UavLayout::Correlation,
            (false, false, false) => UavLayout::Plain,
        }
    }

    /// The hover stations a run on observation layout 4 was trained with (its scenario's
    /// `uav.hover_layout_m`), which its UAV blobs carry; `None` on every other layout.
    pub fn stations_m(&self) -> Result<Option<[[f32; 3]; sixdma_core::scenario::UAVS]>, String> {
        if self.uav_layout() != UavLayout::Station {
            return Ok(None);
        }
        let scenario = crate::scenario::file::ScenarioFile::parse(&self.scenario_toml)?.to_scenario()?;
        Ok(scenario.hover_layout_m.map(|s| s.map(|p| [p.x, p.y, p.z])))
    }

    /// Nonsense values are errors that name the key (a zero batch used to panic inside burn,
    /// a NaN noise to train on NaN actions).
    pub fn validate_numbers(&self) -> Result<(), String> {
        let finite_nonneg = |key: &str, v: f32| -> Result<(), String> {
            if v.is_finite() && v >= 0.0 { Ok(()) } else { Err(format!("{key} must be a finite number ≥ 0 (got {v})")) }
        };
        if self.batch == 0 {
            return Err("batch must be ≥ 1".into());
        }
        if self.buffer_capacity < self.batch {
            return Err(format!("buffer_capacity ({}) must be ≥ batch ({})", self.buffer_capacity, self.batch));
        }
        if self.checkpoint_every == 0 {
            return Err("checkpoint_every must be ≥ 1 (episodes between checkpoints)".into());
        }
        finite_nonneg("uav_shaping", self.uav_shaping)?;
        finite_nonneg("bc_weight", self.bc_weight)?;
        finite_nonneg("noise_std", self.noise_std)?;
        finite_nonneg("noise_std_final", self.noise_std_final)?;
        for (name, l) in [("layer1", &self.layer1), ("layer2", &self.layer2)] {
            if l.actor_hidden == 0 || l.critic_hidden == 0 {
                return Err(format!("{name}: hidden widths must be ≥ 1"));
            }
            if !(l.lr_actor.is_finite() && l.lr_actor > 0.0 && l.lr_critic.is_finite() && l.lr_critic > 0.0) {
                return Err(format!("{name}: learning rates must be finite and > 0"));
            }
        }
        Ok(())
    }

    /// Exploration std for an episode: constant, then a linear decay (documented in --help).
    pub fn noise_for(&self, episode: u64) -> f32 {
        if episode < self.explore_episodes || self.episodes <= self.explore_episodes {
            self.noise_std
        } else {
            let f = (episode - self.explore_episodes) as f32 / (self.episodes - self.explore_episodes) as f32;
            self.noise_std + (self.noise_std_final - self.noise_std) * f.min(1.0)
        }
    }
}

pub fn scheme_name(s: Scheme) -> &'static str {
    s.name()
}

pub fn parse_scheme(s: &str) -> Result<Scheme, String> {
    Scheme::parse(s).ok_or_else(|| format!("unknown scheme `{s}`"))
}

fn attach_beam_reward(layer2: &mut MultiTd3, cfg: &TrainConfig, scenario: &Scenario) {
    let model: Option<Box<dyn super::td3::ActionReward>> = match (cfg.beam_gradient, cfg.beam_head) {
        (BeamGradient::Reward, BeamHeadArg::Direct) => Some(Box::new(super::beam_reward::BeamRewardModel::new(scenario))),
        _ => None,
    };
    layer2.set_action_reward(BEAM_GROUP, model);
}

/// The potential-based shaping term `γ·Φ(after) − Φ(before)` of one UAV's reward, with
/// `Φ(p) = −κ·‖p − centre‖ / 100 m` and `Φ = 0` after the last slot (so over an episode the
/// terms telescope to `−Φ(start)` plus discounting, whatever the path: the optimal policies do
/// not change; Ng, Harada, Russell, ICML 1999; for several agents Devlin, Kudenko, AAMAS 2011).
pub fn uav_shaping_term(kappa: f32, gamma: f32, centre_m: &Vec3, before_m: &Vec3, after_m: &Vec3, done: bool) -> f32 {
    let phi = |p: &Vec3| -kappa * (p - centre_m).norm() / 100.0;
    let next = if done { 0.0 } else { gamma * phi(after_m) };
    next - phi(before_m)
}

/// Running sums of one layer's losses over an episode.
#[derive(Default)]
struct LossTally {
    critic: f32,
    actor: f32,
    critic_updates: u32,
    actor_updates: u32,
}

impl LossTally {
    fn critic_mean(&self) -> f32 {
        if self.critic_updates == 0 { f32::NAN } else { self.critic / self.critic_updates as f32 }
    }
    fn actor_mean(&self) -> f32 {
        if self.actor_updates == 0 { f32::NAN } else { self.actor / self.actor_updates as f32 }
    }
}

/// One update of `agent` from `replay`: sample, learn, re-prioritise, tally.
fn learn(replay: &mut Replay, agent: &mut MultiTd3, batch: usize, beta: f32, rng: &mut SplitMix64, tally: &mut LossTally) {
    let b = replay.sample(batch, beta, rng);
    let st = agent.update(&b, rng);
    replay.update_priorities(&b.indices, &st.td_abs);
    tally.critic += st.critic_loss;
    tally.critic_updates += 1;
    if let Some(l) = st.actor_loss {
        tally.actor += l;
        tally.actor_updates += 1;
    }
}

/// One row of `metrics.csv`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct EpisodeRow {
    pub episode: u64,
    pub noise_std: f32,
    pub reward_uav_mean: f32,
    pub reward_beam: f32,
    pub reward_sixdma: f32,
    pub sum_rate_bps_hz_mean: f32,
    pub sensing_snr_db_mean: f32,
    pub sensing_snr_db_min: f32,
    pub sensing_shortfall_slots: u32,
    pub hard_violations: u32,
    pub collision_proposals: u32,
    pub blocking_proposals: u32,
    pub shield_interventions: u32,
    pub destination_misses: u32,
    pub critic_loss_l2: f32,
    pub actor_loss_l2: f32,
    pub critic_loss_l1: f32,
    pub actor_loss_l1: f32,
    pub slots_per_s: f32,
}

/// Learners, buffers and generator: the whole resumable state.
#[derive(Serialize, Deserialize)]
pub struct Checkpoint {
    pub episodes_done: u64,
    pub rng: SplitMix64,
    pub layer1: Td3State,
    pub layer2: Td3State,
    pub replay1: Replay,
    pub replay2: Replay,
}

const CHECKPOINT_MAGIC: &[u8; 8] = b"6DMACKP1";

/// Writes `bytes` to `path` atomically (temporary file, then rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), String> {
    let tmp = path.with_extension("tmp");
    let mut f = std::fs::File::create(&tmp).map_err(|e| format!("cannot create {}: {e}", tmp.display()))?;
    f.write_all(bytes).and_then(|_| f.sync_all()).map_err(|e| format!("cannot write {}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("cannot rename {} → {}: {e}", tmp.display(), path.display()))
}

impl Checkpoint {
    /// magic (8) · CRC-32 of the body (4, LE) · postcard body.
    pub fn to_bytes(&self) -> Result<Vec<u8>, String> {
        let body = postcard::to_stdvec(self).map_err(|e| format!("cannot encode checkpoint: {e}"))?;
        let mut out = Vec::with_capacity(body.len() + 12);
        out.extend_from_slice(CHECKPOINT_MAGIC);
        out.extend_from_slice(&sixdma_core::blob::crc32(&body).to_le_bytes());
        out.extend_from_slice(&body);
        Ok(out)
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<Self, String> {
        if bytes.len() < 12 || &bytes[..8] != CHECKPOINT_MAGIC {
            return Err("not a sixdma checkpoint (bad magic or truncated)".into());
        }
        let stored = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
        let body = &bytes[12..];
        if sixdma_core::blob::crc32(body) != stored {
            return Err("checkpoint is corrupt (CRC mismatch); refusing to use it".into());
        }
        postcard::from_bytes(body).map_err(|e| format!("checkpoint is corrupt (cannot decode: {e})"))
    }
}

/// A training run in a folder: `config.json`, `metrics.csv`, `checkpoint.bin`.
pub struct Run {
    pub dir: PathBuf,
    pub cfg: TrainConfig,
    /// The nominal instance.
    pub scenario: Scenario,
    /// What the episodes play: the nominal instance, or the site's draws.
    pub missions: super::teacher::Missions,
    pub layer1: MultiTd3,
    pub layer2: MultiTd3,
    pub replay1: Replay,
    pub replay2: Replay,
    pub rng: SplitMix64,
    pub episodes_done: u64,
    pub rows: Vec<EpisodeRow>,
    /// The teacher phase's rounds (`teacher.csv`), once it has run.
    pub teacher_rows: Vec<super::teacher::RoundRow>,
}

impl Run {
    pub fn new(dir: &Path, cfg: TrainConfig) -> Result<Self, String> {
        let file = crate::scenario::file::ScenarioFile::parse(&cfg.scenario_toml)?;
        let scenario = file.to_scenario()?;
        if cfg.site_nominal_share != 0.0 && !cfg.site_draws {
            return Err("site_nominal_share needs site draws (`--site`)".into());
        }
        let missions = if cfg.site_draws {
            super::teacher::Missions::site(file, cfg.site_nominal_share)?
        } else {
            super::teacher::Missions::fixed(scenario)
        };
        // Refused without a site and a nominal share, naming the key.
        let missions = if cfg.site_nominal_pmax { missions.with_nominal_pmax()? } else { missions };
        let missions = if cfg.presence { missions.with_presence()? } else { missions };
        cfg.scheme()?;
        if cfg.beam_correlation && (cfg.uav_neighbours || cfg.uav_stations || cfg.beam_head != BeamHeadArg::Structured) {
            return Err("`--beam-correlation` is a layout of its own for a structured beam head: drop --uav-neighbours / --uav-stations, keep --beam-head structured".into());
        }
        if cfg.uav_stations && scenario.hover_layout_m.is_none() {
            return Err(
                "`--uav-stations` needs the scenario's `uav.hover_layout_m` (`sixdma scenario layout --draws 40` prints one)".into()
            );
        }
        cfg.validate_numbers()?;
        cfg.teacher.validate()?;
        let layer1 = MultiTd3::new(layer1_groups(), OBS_SIXDMA, ACT_SIXDMA, cfg.layer1, cfg.seed.wrapping_mul(31).wrapping_add(1));
        let head = cfg.beam_head.core();
        let layout = cfg.uav_layout();
        let mut layer2 =
            MultiTd3::new(layer2_groups(head, layout), l2_obs(layout), l2_act(head), cfg.layer2, cfg.seed.wrapping_mul(31).wrapping_add(2));
        if cfg.shared_uav_actor {
            layer2.share_group(0, cfg.seed.wrapping_mul(31).wrapping_add(3));
        }
        attach_beam_reward(&mut layer2, &cfg, &scenario);
        let replay2 = Replay::new(cfg.replay, cfg.per, cfg.buffer_capacity, l2_obs(layout), l2_act(head), L2_AGENTS);
        let replay1 = Replay::new(cfg.replay, cfg.per, (cfg.buffer_capacity / 10).max(1), OBS_SIXDMA, ACT_SIXDMA, 1);
        Ok(Self {
            dir: dir.to_path_buf(),
            rng: SplitMix64::new(cfg.seed ^ 0x6d6a_7472_6169_6e00),
            cfg,
            scenario,
            missions,
            layer1,
            layer2,
            replay1,
            replay2,
            episodes_done: 0,
            rows: Vec::new(),
            teacher_rows: Vec::new(),
        })
    }

    /// Reopens a run folder at its last checkpoint.
    pub fn resume(dir: &Path) -> Result<Self, String> {
        let cfg_text =
            std::fs::read_to_string(dir.join("config.json")).map_err(|e| format!("cannot read {}/config.json: {e}", dir.display()))?;
        let cfg: TrainConfig = serde_json::from_str(&cfg_text).map_err(|e| format!("config.json: {e}"))?;
        let mut run = Run::new(dir, cfg)?;
        let bytes = std::fs::read(dir.join("checkpoint.bin")).map_err(|e| format!("cannot read {}/checkpoint.bin: {e}", dir.display()))?;
        let ck = Checkpoint::from_bytes(&bytes)?;
        run.layer1 = MultiTd3::from_state(&ck.layer1)?;
        run.layer2 = MultiTd3::from_state(&ck.layer2)?;
        attach_beam_reward(&mut run.layer2, &run.cfg, &run.scenario);
        run.replay1 = ck.replay1;
        run.replay2 = ck.replay2;
        run.rng = ck.rng;
        run.episodes_done = ck.episodes_done;
        let mut rows = Vec::new();
        if let Ok(mut rdr) = csv::Reader::from_path(dir.join("metrics.csv")) {
            for r in rdr.deserialize::<EpisodeRow>() {
                let r = r.map_err(|e| format!("metrics.csv: {e}"))?;
                if r.episode < run.episodes_done {
                    rows.push(r);
                }
            }
        }
        run.rows = rows;
        // The checkpoint holds the cloned actors once teacher.csv exists.
        if let Ok(mut rdr) = csv::Reader::from_path(dir.join("teacher.csv")) {
            for r in rdr.deserialize::<super::teacher::RoundRow>() {
                run.teacher_rows.push(r.map_err(|e| format!("teacher.csv: {e}"))?);
            }
        }
        Ok(run)
    }

    pub fn checkpoint(&self) -> Result<(), String> {
        let ck = Checkpoint {
            episodes_done: self.episodes_done,
            rng: self.rng,
            layer1: self.layer1.state()?,
            layer2: self.layer2.state()?,
            replay1: self.replay1.clone(),
            replay2: self.replay2.clone(),
        };
        write_atomic(&self.dir.join("checkpoint.bin"), &ck.to_bytes()?)?;
        self.write_metrics()
    }

    pub fn write_config(&self) -> Result<(), String> {
        std::fs::create_dir_all(&self.dir).map_err(|e| format!("cannot create {}: {e}", self.dir.display()))?;
        let json = serde_json::to_string_pretty(&self.cfg).map_err(|e| e.to_string())?;
        write_atomic(&self.dir.join("config.json"), json.as_bytes())
    }

    pub fn write_metrics(&self) -> Result<(), String> {
        let mut w = csv::Writer::from_writer(Vec::new());
        for r in &self.rows {
            w.serialize(r).map_err(|e| e.to_string())?;
        }
        let bytes = w.into_inner().map_err(|e| e.to_string())?;
        write_atomic(&self.dir.join("metrics.csv"), &bytes)
    }

    /// The teacher phase (when configured and not yet run): DAgger on both layers' actors,
    /// then `teacher.csv` and a checkpoint, so a resumed run never repeats it.
    pub fn teach(&mut self) -> Result<(), String> {
        let t = self.cfg.teacher;
        if t.rounds == 0 || !self.teacher_rows.is_empty() || self.episodes_done > 0 {
            return Ok(());
        }
        let scheme = self.cfg.scheme()?;
        let rows = super::teacher::dagger(
            &t,
            &self.missions,
            scheme,
            self.cfg.seed,
            (&mut self.layer1, &mut self.layer2, self.cfg.uav_layout()),
            |r| {
                // A line per round in logs too (--quiet hides only the progress bar).
                if r.rollout == "polish" {
                    eprintln!(
                        "teacher polish of the beam actor: objective {:.4}; validation {:.4} bit/s/Hz ({:.3} of the optimiser), Γ_min met {:.1} %, {}; {:.0} s",
                        -r.fit_loss_l2,
                        r.validation_sum_rate_bps_hz,
                        r.validation_fraction,
                        100.0 * r.validation_gamma_met,
                        if r.kept { "kept" } else { "not better: dropped" },
                        r.seconds
                    );
                } else {
                    eprintln!(
                        "teacher round {}/{} ({} rollouts): sum rate {:.4} bit/s/Hz, SNR {:+.2} dB; fit on {} states, loss {:.4}; validation {:.4} bit/s/Hz ({:.3} of the optimiser), Γ_min met {:.1} %{}; {:.0} s ({:.2} ms per labelled state)",
                        r.round + 1,
                        t.rounds,
                        r.rollout,
                        r.sum_rate_bps_hz_mean,
                        r.sensing_snr_db_mean,
                        r.layer2_samples,
                        r.fit_loss_l2,
                        r.validation_sum_rate_bps_hz,
                        r.validation_fraction,
                        100.0 * r.validation_gamma_met,
                        if r.kept { " (best so far)" } else { "" },
                        r.seconds,
                        r.label_ms_per_state
                    );
                }
            },
        )?;
        self.teacher_rows = rows;
        let mut w = csv::Writer::from_writer(Vec::new());
        for r in &self.teacher_rows {
            w.serialize(r).map_err(|e| e.to_string())?;
        }
        let bytes = w.into_inner().map_err(|e| e.to_string())?;
        write_atomic(&self.dir.join("teacher.csv"), &bytes)?;
        self.checkpoint()
    }

    fn beta(&self) -> f32 {
        let f = self.episodes_done as f32 / self.cfg.episodes.max(1) as f32;
        self.cfg.per.beta_start + (1.0 - self.cfg.per.beta_start) * f.min(1.0)
    }

    /// Plays and learns one episode.
    pub fn episode(&mut self) -> Result<EpisodeRow, String> {
        let scheme = self.cfg.scheme()?;
        let e = self.episodes_done;
        let sigma = self.cfg.noise_for(e);
        let episode_seed = self.cfg.seed.wrapping_mul(1_000_003).wrapping_add(e);
        let mut env = Env::new(self.missions.instance(episode_seed)?, scheme).map_err(|e| e.to_string())?;
        env.reset(episode_seed);
        let t0 = Instant::now();
        let (mut r_uav, mut r_beam, mut r_six) = (0.0f32, 0.0f32, 0.0f32);
        let (mut l1, mut l2) = (LossTally::default(), LossTally::default());
        let mut pending: Option<([f32; OBS_SIXDMA], [f32; ACT_SIXDMA])> = None;
        let mut carried: Option<Vec<f32>> = None;
        let layout = self.cfg.uav_layout();
        let train_sixdma = scheme != Scheme::Fpa;
        let beta = self.beta();
        let frozen = e < self.cfg.critic_warmup_episodes;
        self.layer1.actors_frozen = frozen;
        self.layer2.actors_frozen = frozen;
        let bc = self.cfg.bc_weight * (1.0 - e as f32 / self.cfg.episodes.max(1) as f32);
        for layer in [&mut self.layer1, &mut self.layer2] {
            // The anchor: the actors as this process finds them (a resumed run anchors to the
            // actors it resumes with).
            if self.cfg.bc_weight > 0.0 && !layer.has_bc_anchor() {
                layer.set_bc_anchor();
            }
            layer.bc_weight = bc;
        }
        while !env.done() {
            if env.sixdma_due() {
                let o6 = env.observe_sixdma();
                let mut a6 = [0.0f32; ACT_SIXDMA];
                let mean = self.layer1.act(&o6);
                for (a, m) in a6.iter_mut().zip(mean.iter()) {
                    *a = (m + sigma * gaussian(&mut self.rng)).clamp(-1.0, 1.0);
                }
                env.act_sixdma(&a6).map_err(|err| format!("{err:?}"))?;
                pending = Some((o6, a6));
                carried = None;
            }
            // The previous slot's next observation, unless a 6DMA decision moved the surface.
            let s = carried.take().unwrap_or_else(|| joint_obs(&env, layout));
            let mean = self.layer2.act(&s);
            let a: Vec<f32> = mean.iter().map(|m| (m + sigma * gaussian(&mut self.rng)).clamp(-1.0, 1.0)).collect();
            let action = layer2_action(&a, &s);
            let before_m = *env.uav_positions_m();
            let out = env.step(&action).map_err(|err| format!("{err:?}"))?;
            let s2 = joint_obs(&env, layout);
            carried = Some(s2.clone());
            let mut r = [0.0f32; L2_AGENTS];
            r[..UAVS].copy_from_slice(&out.reward_uav);
            if self.cfg.uav_shaping != 0.0 {
                let centre_m = self.scenario.rest_pose.center_m;
                for (m, after) in env.uav_positions_m().iter().enumerate() {
                    r[m] += uav_shaping_term(self.cfg.uav_shaping, self.cfg.layer2.gamma, &centre_m, &before_m[m], after, out.done);
                }
            }
            r[UAVS] = out.reward_beam;
            r_uav += out.reward_uav.iter().sum::<f32>() / UAVS as f32;
            r_beam += out.reward_beam;
            self.replay2.push(&s, &a, &r, &s2, out.done);
            if let (Some(r6), Some((o6, a6))) = (out.reward_sixdma, pending) {
                r_six += r6;
                if train_sixdma {
                    self.replay1.push(&o6, &a6, &[r6], &env.observe_sixdma(), out.done);
                    if self.replay1.len() >= 32 {
                        let bs = self.cfg.batch.min(self.replay1.len());
                        learn(&mut self.replay1, &mut self.layer1, bs, beta, &mut self.rng, &mut l1);
                    }
                }
                pending = None;
            }
            if self.replay2.len() >= self.cfg.batch {
                for _ in 0..self.cfg.updates_per_slot {
                    learn(&mut self.replay2, &mut self.layer2, self.cfg.batch, beta, &mut self.rng, &mut l2);
                }
            }
        }
        let m = env.metrics();
        let row = EpisodeRow {
            episode: e,
            noise_std: sigma,
            reward_uav_mean: r_uav,
            reward_beam: r_beam,
            reward_sixdma: r_six,
            sum_rate_bps_hz_mean: m.mean_sum_rate_bps_hz(),
            sensing_snr_db_mean: sixdma_core::channel::lin_to_db(m.mean_sensing_snr()),
            sensing_snr_db_min: sixdma_core::channel::lin_to_db(m.sensing_snr_mean_min),
            sensing_shortfall_slots: m.sensing_shortfall_slots,
            hard_violations: m.hard_violations(),
            collision_proposals: m.collision_proposals,
            blocking_proposals: m.blocking_proposals,
            shield_interventions: m.shield_interventions,
            destination_misses: m.destination_misses,
            critic_loss_l2: l2.critic_mean(),
            actor_loss_l2: l2.actor_mean(),
            critic_loss_l1: l1.critic_mean(),
            actor_loss_l1: l1.actor_mean(),
            slots_per_s: m.slots as f32 / t0.elapsed().as_secs_f32().max(1e-9),
        };
        self.rows.push(row.clone());
        self.episodes_done += 1;
        Ok(row)
    }

    /// Trains until `cfg.episodes`, checkpointing every `checkpoint_every` episodes and when
    /// `stop` is raised (Ctrl-C: the current episode finishes first).
    pub fn train(&mut self, stop: Arc<AtomicBool>, progress: bool) -> Result<(), String> {
        self.write_config()?;
        self.teach()?;
        let bar = if progress {
            let b = indicatif::ProgressBar::new(self.cfg.episodes);
            b.set_style(
                indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} episodes  eta {eta}  {msg}").map_err(|e| e.to_string())?,
            );
            b.set_position(self.episodes_done);
            b
        } else {
            indicatif::ProgressBar::hidden()
        };
        while self.episodes_done < self.cfg.episodes {
            let row = self.episode()?;
            bar.set_position(self.episodes_done);
            bar.set_message(format!(
                "sum rate {:.3} bit/s/Hz  SNR {:+.2} dB  violations {}  misses {}",
                row.sum_rate_bps_hz_mean, row.sensing_snr_db_mean, row.hard_violations, row.destination_misses
            ));
            let interrupted = stop.load(Ordering::SeqCst);
            if self.episodes_done.is_multiple_of(self.cfg.checkpoint_every) || self.episodes_done == self.cfg.episodes || interrupted {
                self.checkpoint()?;
            }
            if interrupted {
                bar.abandon_with_message(format!("interrupted: checkpoint at episode {}", self.episodes_done));
                return Err(format!("interrupted; resume with `sixdma train --resume {}`", self.dir.display()));
            }
        }
        bar.finish();
        Ok(())
    }
}

/// serde's `skip_serializing_if` for a share that is off.
fn is_zero(x: &f32) -> bool {
    *x == 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shaping_rewards_approach_and_telescopes_over_an_episode() {
        let c = Vec3::new(0.0, 0.0, 200.0);
        let far = Vec3::new(250.0, 0.0, 250.0);
        let near = Vec3::new(210.0, 0.0, 250.0);
        assert!(uav_shaping_term(1.0, 0.99, &c, &far, &near, false) > 0.0);
        assert!(uav_shaping_term(1.0, 0.99, &c, &near, &far, false) < 0.0);
        assert_eq!(uav_shaping_term(0.0, 0.99, &c, &far, &near, false), 0.0);
        // γ = 1: the terms of any path sum to −Φ(start), so two paths with the same start
        // collect the same total.
        let path_a = [far, near, Vec3::new(50.0, 10.0, 230.0), Vec3::new(0.0, 0.0, 220.0)];
        let path_b = [far, Vec3::new(250.0, 40.0, 250.0), Vec3::new(290.0, 40.0, 260.0), Vec3::new(0.0, 5.0, 230.0)];
        let total = |p: &[Vec3; 4]| (0..3).map(|k| uav_shaping_term(2.0, 1.0, &c, &p[k], &p[k + 1], k == 2)).sum::<f32>();
        let start_phi = -2.0 * (far - c).norm() / 100.0;
        assert!((total(&path_a) + start_phi).abs() < 1e-5);
        assert!((total(&path_a) - total(&path_b)).abs() < 1e-5);
    }
}
