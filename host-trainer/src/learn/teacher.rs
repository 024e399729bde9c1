//! Learning from a teacher: the optimiser baseline (`baselines::Policy::Optimizer`) labels
//! states and every actor is behaviour-cloned from those labels with DAgger (Ross, Gordon,
//! Bagnell, AISTATS 2011).
//!
//! Round 0 rolls out the teacher itself; every later round rolls out the current student
//! (the actors being trained, without exploration noise) and labels the states it visits
//! with the teacher's actions. All labelled states are kept (the aggregate) and the actors
//! are refitted on them after each round. Plain cloning is round 0 alone; its error compounds
//! off the teacher's states (O(εT²)), DAgger's grows as O(εT).
//!
//! After each refit the student plays the validation episodes ([`VALIDATION_SEED`] …) with
//! the controller's sensing guard; the phase ends with the round that scored best there
//! (DAgger's guarantee is for the best policy of the sequence, not the last). A polish of the
//! beam actor on the teacher's own objective follows ([`TeacherConfig::polish_steps`]); its
//! best validated checkpoint replaces the clone only if it scores better.
//!
//! Labels are made regressable first:
//! - a beam times `e^{jφ}` is the same beam, so each UAV's beam is turned until `h_m·w_m` is
//!   real and positive, with `h_m` as the beam agent sees it (its row of o_beam, whose own
//!   common phase the environment has removed), then the whole beam matrix is scaled to a
//!   peak of [`BEAM_LABEL_PEAK`] (the environment rescales to full power, so only the
//!   direction matters);
//! - the teacher's hover (`[0, 0, 0, 0]`: no direction, half speed) becomes "speed 0", and
//!   every entry is clipped to ±[`LABEL_CLIP`], inside the actors' tanh range;
//! - a structured beam head (`--beam-head structured`) is labelled with the head parameters
//!   that do best on the slot ([`super::head_label`]), not with beams; its polish is a
//!   further slow fit of the layer-2 actors on the aggregate, validated the same way.

use serde::{Deserialize, Serialize};
use sixdma_core::C32;
use sixdma_core::blob::Scheme;
use sixdma_core::env::Env;
use sixdma_core::rng::SplitMix64;
use sixdma_core::scenario::*;

use super::layout::{beam_observation, head_of, joint_obs, l2_act, l2_obs, layer2_action};
use super::td3::MultiTd3;
use crate::reference::baselines::{BaselinePolicy, Policy};
use sixdma_core::beam_head::BeamHead;
use sixdma_core::pose_plan::PosePlan;
use sixdma_core::scenario::UavLayout;

/// Peak magnitude of a beam label's entries.
pub const BEAM_LABEL_PEAK: f32 = 0.9;
/// Largest magnitude of any other label entry (tanh reaches ±1 only in the limit).
pub const LABEL_CLIP: f32 = 0.99;

/// How the teacher phase runs; saved in `config.json`. `rounds = 0` turns it off (the
/// paper's algorithm, learning from rewards alone).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TeacherConfig {
    /// DAgger rounds (0: no teacher; 1: plain behaviour cloning on teacher rollouts).
    pub rounds: u32,
    /// Episodes rolled out (and labelled) per round.
    pub episodes_per_round: u32,
    /// Gradient steps of the fit after each round.
    pub fit_steps: u32,
    /// Adam learning rate of the fit.
    pub lr: f64,
    /// The teacher's beams aim at Γ_min plus this margin (dB), so that a clone's small
    /// errors still meet Γ_min itself.
    pub margin_db: f32,
    /// Steps that polish the beam actor on the teacher's own objective after the last round
    /// (sum rate with a shortfall penalty below Γ_min + margin, from the clone, anchored to the
    /// labels); kept only if the validation score improves. 0 = off.
    #[serde(default)]
    pub polish_steps: u32,
    /// Student rollouts and validation episodes of a site controller (observation layout 4,
    /// structured head) command the mission's pose plan where it has a move
    /// (`core::pose_plan`), as the controller does, so the students learn the states the
    /// plan makes. False in runs saved before it existed.
    #[serde(default)]
    pub pose_plan: bool,
}

impl TeacherConfig {
    /// No teacher: the paper's method.
    pub const OFF: TeacherConfig =
        TeacherConfig { rounds: 0, episodes_per_round: 0, fit_steps: 0, lr: 0.0, margin_db: 0.0, polish_steps: 0, pose_plan: false };

    /// This project's default (docs/training.md has the measurements behind it).
    pub const DEFAULT: TeacherConfig = TeacherConfig {
        rounds: 28,
        episodes_per_round: 10,
        fit_steps: 3000,
        lr: 1e-3,
        margin_db: 0.1,
        polish_steps: 3000,
        pose_plan: false,
    };

    /// Errors name the key, as config.json and the command line spell it.
    pub fn validate(&self) -> Result<(), String> {
        if self.rounds == 0 {
            return Ok(());
        }
        if self.episodes_per_round == 0 {
            return Err("teacher.episodes_per_round must be ≥ 1 when teacher.rounds > 0".into());
        }
        if self.fit_steps == 0 {
            return Err("teacher.fit_steps must be ≥ 1 when teacher.rounds > 0".into());
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(format!("teacher.lr must be a finite number > 0 (got {})", self.lr));
        }
        if !(self.margin_db.is_finite() && (0.0..=10.0).contains(&self.margin_db)) {
            return Err(format!("teacher.margin_db must be a finite number in [0, 10] dB (got {})", self.margin_db));
        }
        Ok(())
    }
}

impl Default for TeacherConfig {
    /// What a `config.json` without the key means: no teacher (runs saved before it existed).
    fn default() -> Self {
        Self::OFF
    }
}

/// Labelled states of both layers.
#[derive(Clone, Debug)]
pub struct Dataset {
    /// Which beam head the layer-2 labels are for (their width).
    pub head: BeamHead,
    /// The UAV observation layout of the layer-2 observations (their width).
    pub layout: sixdma_core::scenario::UavLayout,
    pub l2_obs: Vec<f32>,
    pub l2_act: Vec<f32>,
    pub l1_obs: Vec<f32>,
    pub l1_act: Vec<f32>,
}

impl Dataset {
    pub fn new(head: BeamHead, layout: sixdma_core::scenario::UavLayout) -> Self {
        Self { head, layout, l2_obs: Vec::new(), l2_act: Vec::new(), l1_obs: Vec::new(), l1_act: Vec::new() }
    }
    /// Appends another dataset's samples (same head and layout).
    pub fn append(&mut self, other: Dataset) {
        self.l2_obs.extend(other.l2_obs);
        self.l2_act.extend(other.l2_act);
        self.l1_obs.extend(other.l1_obs);
        self.l1_act.extend(other.l1_act);
    }
    pub fn l2_len(&self) -> usize {
        self.l2_act.len() / l2_act(self.head)
    }
    pub fn l1_len(&self) -> usize {
        self.l1_act.len() / ACT_SIXDMA
    }
}

/// One DAgger round, as `teacher.csv` records it.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct RoundRow {
    pub round: u32,
    /// Who acted: `teacher` (round 0) or `student`.
    pub rollout: String,
    /// Mean sum rate of the round's rollouts (bit/s/Hz), before the refit.
    pub sum_rate_bps_hz_mean: f32,
    /// Mean sensing SNR of those rollouts, dB.
    pub sensing_snr_db_mean: f32,
    pub hard_violations: u32,
    pub destination_misses: u32,
    /// Aggregate size after the round.
    pub layer2_samples: usize,
    pub layer1_samples: usize,
    /// Mean squared error of the last 100 fit steps.
    pub fit_loss_l2: f32,
    pub fit_loss_l1: f32,
    /// After the refit: the student's mean sum rate on the validation episodes (seeds
    /// [`VALIDATION_SEED`] …), with the controller's sensing guard, as the core plays it.
    pub validation_sum_rate_bps_hz: f32,
    /// Share of validation slots meeting Γ_min.
    pub validation_gamma_met: f32,
    /// The validation sum rate over the teacher's (the optimiser with no margin, same scheme,
    /// same validation seeds): where the student stands against its ceiling after this round.
    #[serde(default)]
    pub validation_fraction: f32,
    /// Whether this round's actors are the best so far on validation (the phase keeps those).
    pub kept: bool,
    pub seconds: f32,
    /// Wall time of the round's rollouts over the layer-2 states they labelled, ms: the
    /// teacher's cost per labelled state (its planning dominates).
    #[serde(default)]
    pub label_ms_per_state: f32,
}

/// The UAV beams `[re, im]` of a beam action turned so that each `h_m·w_m` is real ≥ 0, then
/// scaled to a peak of [`BEAM_LABEL_PEAK`].
pub fn canonical_beam_label(action: &[f32; ACT_BEAM], h_uav: &[[C32; ANTENNAS]; UAVS]) -> [f32; ACT_BEAM] {
    let mut out = *action;
    for (m, h) in h_uav.iter().enumerate() {
        let row = &mut out[2 * ANTENNAS * m..2 * ANTENNAS * (m + 1)];
        let w: [C32; ANTENNAS] = core::array::from_fn(|n| C32::new(row[2 * n], row[2 * n + 1]));
        let g = sixdma_core::channel::amplitude(h, &w);
        if !(g.norm_sqr() > 0.0 && g.norm_sqr().is_finite()) {
            continue;
        }
        let turn = sixdma_core::env::phase_reference(&g);
        for n in 0..ANTENNAS {
            let w = C32::new(row[2 * n], row[2 * n + 1]) * turn;
            row[2 * n] = w.re;
            row[2 * n + 1] = w.im;
        }
    }
    let peak = out.iter().fold(0.0f32, |p, x| p.max(x.abs()));
    if peak > 0.0 && peak.is_finite() {
        out.iter_mut().for_each(|x| *x *= BEAM_LABEL_PEAK / peak);
    }
    out
}

/// A UAV label: the teacher's hover (zero direction) as "speed 0", entries clipped.
pub fn uav_label(action: &[f32; ACT_UAV]) -> [f32; ACT_UAV] {
    let mut a = *action;
    if a[..3].iter().all(|x| *x == 0.0) {
        a[3] = -1.0;
    }
    a.map(|x| x.clamp(-LABEL_CLIP, LABEL_CLIP))
}

/// The teacher's joint layer-2 label for the environment's current state, whose joint
/// observation is `obs`, for a beam actor with `head`.
/// `student_beam` is the student's own beam output on this state, when a student acts: a
/// structured head's search also starts from it (see [`super::head_label::head_label`]).
fn layer2_label(
    teacher: &mut BaselinePolicy,
    env: &Env,
    obs: &[f32],
    head: BeamHead,
    student_beam: Option<&[f32]>,
) -> Result<Vec<f32>, String> {
    let a = teacher.layer2_action(env)?;
    let mut label = Vec::with_capacity(l2_act(head));
    for m in 0..UAVS {
        label.extend_from_slice(&uav_label(&a.uav[m]));
    }
    match head {
        BeamHead::Direct => {
            label.extend_from_slice(&canonical_beam_label(&a.beam, &sixdma_core::beam_head::uav_rows(&beam_observation(obs))))
        }
        BeamHead::Structured => {
            let obs_beam = beam_observation(obs);
            let start = student_beam.and_then(|b| <[f32; sixdma_core::beam_head::HEAD_PARAMS]>::try_from(b).ok());
            label.extend_from_slice(&super::head_label::head_label(env, &obs_beam, &a.beam, start.as_ref()));
        }
    }
    Ok(label)
}

/// First validation seed: the teacher phase keeps the round whose actors score best on
/// [`VALIDATION_EPISODES`] episodes from here, apart from the evaluation seeds (1 000 000 …)
/// that `sixdma eval` reports.
pub const VALIDATION_SEED: u64 = 2_000_000;
/// Validation episodes after each round.
pub const VALIDATION_EPISODES: u64 = 5;
/// Validation episodes after each round when the episodes are a site's draws: one instance
/// each, so more of them, to tell rounds apart on the distribution rather than on five draws.
pub const SITE_VALIDATION_EPISODES: u64 = 20;

/// Where the teacher phase's episodes come from: one fixed scenario, or a site whose every
/// episode (rollout or validation) is the instance drawn with the episode's own seed
/// ([`crate::scenario::site::draw`]). Training rollouts (`teacher_episode_seed`, from 2^40) and
/// validation (2 000 000 …) draw with seeds that `sixdma eval --draws` (7 000 000 … by
/// default) does not use.
#[derive(Clone, Debug)]
pub struct Missions {
    nominal: Scenario,
    site: Option<crate::scenario::file::ScenarioFile>,
    /// Share of a site's episodes that play the nominal instance instead of a draw, chosen
    /// per episode seed ([`nominal_episode`]); 0 without a site.
    nominal_share: f32,
    /// The P_max range (mW) the nominal episodes draw theirs from ([`Missions::with_nominal_pmax`]),
    /// reachable Γ_min or not; `None`: they play the nominal P_max.
    nominal_pmax_mw: Option<[f64; 2]>,
    /// Every episode also draws which UAVs are in the system when ([`crate::reference::presence::draw_windows`]).
    presence: bool,
    /// The validation episodes' seeds and instances, drawn once: every round plays them.
    validation: Vec<(u64, Scenario)>,
}

impl Missions {
    /// Every episode plays `scenario`.
    pub fn fixed(scenario: Scenario) -> Self {
        let validation = (VALIDATION_SEED..VALIDATION_SEED + VALIDATION_EPISODES).map(|s| (s, scenario)).collect();
        Self { nominal: scenario, site: None, nominal_share: 0.0, nominal_pmax_mw: None, presence: false, validation }
    }
    /// These missions with every episode's windows drawn too (issue 23); the validation
    /// episodes become [`SITE_VALIDATION_EPISODES`] draws, so that they cover the counts.
    pub fn with_presence(mut self) -> Result<Self, String> {
        self.presence = true;
        self.validation = self.site_validation()?;
        Ok(self)
    }
    /// Every episode plays its seed's draw of `site` (which must have a `[distribution]`).
    /// A share `nominal_share` of them (chosen by seed) plays the nominal instance instead.
    pub fn site(site: crate::scenario::file::ScenarioFile, nominal_share: f32) -> Result<Self, String> {
        if site.distribution.is_none() {
            return Err("site_draws needs a scenario with a `[distribution]` table (`sixdma train --site` takes a site file)".into());
        }
        if !(0.0..=1.0).contains(&nominal_share) {
            return Err(format!("site_nominal_share must be in [0, 1] (got {nominal_share})"));
        }
        let mut m = Self {
            nominal: site.to_scenario()?,
            site: Some(site),
            nominal_share,
            nominal_pmax_mw: None,
            presence: false,
            validation: Vec::new(),
        };
        m.validation = m.site_validation()?;
        Ok(m)
    }
    /// These site missions with each nominal episode at a P_max drawn (by its seed) from the
    /// site's `[distribution]` range, whether Γ_min is reachable there or not: the site's
    /// draws never are where it is not (they are redrawn), and Fig. 8's lowest points are such
    /// instances. Needs a site and a nominal share above 0.
    pub fn with_nominal_pmax(mut self) -> Result<Self, String> {
        let range = self.site.as_ref().and_then(|f| f.distribution.as_ref()).map(|d| d.tx_power_mw_max);
        match range {
            Some(r) if self.nominal_share > 0.0 => self.nominal_pmax_mw = Some(r),
            _ => return Err("site_nominal_pmax needs site draws (`--site`) and a nominal share above 0".into()),
        }
        self.validation = self.site_validation()?;
        Ok(self)
    }
    /// The [`SITE_VALIDATION_EPISODES`] validation episodes as these missions draw them.
    fn site_validation(&self) -> Result<Vec<(u64, Scenario)>, String> {
        (VALIDATION_SEED..VALIDATION_SEED + SITE_VALIDATION_EPISODES).map(|s| self.instance(s).map(|scenario| (s, scenario))).collect()
    }
    /// The scenario of the episode with environment seed `seed`.
    pub fn instance(&self, seed: u64) -> Result<Scenario, String> {
        let s = match &self.site {
            None => self.nominal,
            Some(_) if nominal_episode(seed, self.nominal_share) => match self.nominal_pmax_mw {
                // Rounded to the µW, as a draw's.
                Some([lo, hi]) => {
                    let u = sixdma_core::rng::SplitMix64::new(seed ^ NOMINAL_PMAX_SALT).unit_f32() as f64;
                    let p_mw = ((lo + (hi - lo) * u) * 1000.0).round() / 1000.0;
                    Scenario {
                        limits: sixdma_core::constraints::Limits { tx_power_w_max: (p_mw * 1e-3) as f32, ..self.nominal.limits },
                        ..self.nominal
                    }
                }
                None => self.nominal,
            },
            Some(site) => crate::scenario::site::draw(site, seed)?.instance.to_scenario()?,
        };
        Ok(if self.presence { crate::reference::presence::draw_windows(&s, seed) } else { s })
    }
    /// The validation episodes: (environment seed, instance).
    pub fn validation(&self) -> &[(u64, Scenario)] {
        &self.validation
    }
    /// The nominal scenario (a site's fixed values).
    pub fn nominal(&self) -> Scenario {
        self.nominal
    }
}

/// Whether the site episode with environment seed `seed` plays the nominal instance, for a
/// nominal share `share`: a hash of the seed below the share, so that the choice is the
/// seed's (a replay plays the same) and independent of the draw it replaces.
pub fn nominal_episode(seed: u64, share: f32) -> bool {
    share > 0.0 && sixdma_core::rng::SplitMix64::new(seed ^ NOMINAL_SALT).unit_f32() < share
}

/// Salt of [`nominal_episode`]'s stream, apart from the draws' and the windows'.
const NOMINAL_SALT: u64 = 0x6e6f_6d69_6e61_6c00;
/// Salt of a nominal episode's P_max ([`Missions::with_nominal_pmax`]).
const NOMINAL_PMAX_SALT: u64 = 0x6e6f_6d70_6d61_7800;

/// The student (deterministic actors) on the validation episodes, with the controller's
/// sensing guard: (mean sum rate, share of slots meeting Γ_min).
fn validate(
    missions: &Missions,
    scheme: Scheme,
    layer1: &MultiTd3,
    layer2: &MultiTd3,
    layout: UavLayout,
    pose_plan: bool,
) -> Result<(f32, f32), String> {
    let (mut rate, mut met, mut slots) = (0.0f32, 0u32, 0u32);
    let head = head_of(layer2);
    for &(seed, scenario) in missions.validation() {
        let mut env = Env::new(scenario, scheme).map_err(|e| e.to_string())?;
        env.reset(seed);
        let plan = rollout_plan(pose_plan, &scenario, scheme, layout, head);
        while !env.done() {
            if env.sixdma_due() {
                let mut a = [0.0f32; ACT_SIXDMA];
                a.copy_from_slice(&layer1.act(&env.observe_sixdma()));
                act_pose(&mut env, plan.as_ref(), &a)?;
            }
            let obs = joint_obs(&env, layout);
            let joint = layer2.act(&obs);
            let mut command = env.shield_layer2(&layer2_action(&joint, &obs));
            let (hu, ht) = env.channels();
            sixdma_core::controller::guard_command_sensing(&scenario, &mut command, &hu, &ht, None);
            let out = env.step_commanded(&command).map_err(|e| format!("{e:?}"))?;
            rate += out.metrics.sum_rate_bps_hz;
            met += (out.metrics.sensing_snr_mean >= scenario.limits.sensing_snr_min) as u32;
            slots += 1;
        }
    }
    let n = slots.max(1) as f32;
    Ok((rate / n, met as f32 / n))
}

/// The optimiser's mean sum rate on the validation episodes (the ceiling the rounds report
/// against: for a fixed scenario `sixdma baseline --policy optimizer --seed 2000000 --episodes 5`).
fn validation_ceiling(missions: &Missions, scheme: Scheme) -> Result<f32, String> {
    let mut total = 0.0f32;
    for &(seed, scenario) in missions.validation() {
        total += crate::reference::baselines::mean_sum_rate_bps_hz(scenario, scheme, Policy::Optimizer, seed, 1)?;
    }
    Ok(total / missions.validation().len().max(1) as f32)
}

/// Seed of teacher episode `k` of training seed `seed`: a range of its own, apart from the
/// training episodes (`seed·1 000 003 + e`), validation (2 000 000 …) and evaluation
/// (1 000 000 …) seeds.
pub fn teacher_episode_seed(seed: u64, k: u64) -> u64 {
    (1u64 << 40).wrapping_add(seed.wrapping_mul(1_000_003)).wrapping_add(k)
}

/// The mission's pose plan for a rollout of `scenario` when `pose_plan` is set and the
/// controller is a site controller (layout 4, structured head), as
/// `Controller::plan_mission` decides.
fn rollout_plan(pose_plan: bool, scenario: &Scenario, scheme: Scheme, layout: UavLayout, head: BeamHead) -> Option<PosePlan> {
    let site = layout == UavLayout::Station && head == BeamHead::Structured;
    if pose_plan && site { PosePlan::for_mission(scenario, scheme) } else { None }
}

/// The 6DMA decision of a rollout: the plan's move where it has one (with the pose sensing
/// guard, as `controller::decide_pose` sends it), else the actor's action `a`.
fn act_pose(env: &mut Env, plan: Option<&PosePlan>, a: &[f32; ACT_SIXDMA]) -> Result<(), String> {
    let s = *env.scenario();
    let uav_m = env.present_positions_m();
    match plan.and_then(|p| p.command(&s, env.slot(), env.pose(), env.active(), &uav_m, &[])) {
        Some(c) => {
            let command = sixdma_core::slot::guard_pose_sensing(&s, env.pose(), None, &uav_m, &[], c).0;
            env.act_sixdma_commanded(&command).map(|_| ()).map_err(|e| format!("{e:?}"))
        }
        None => env.act_sixdma(a).map(|_| ()).map_err(|e| format!("{e:?}")),
    }
}

/// Plays one labelled episode: the teacher acts when `student` is None, else the student
/// (deterministic actors); the teacher labels every state either way. Returns the finished
/// environment.
fn labelled_episode(
    missions: &Missions,
    scheme: Scheme,
    seed: u64,
    teacher: &mut BaselinePolicy,
    student: Option<(&MultiTd3, &MultiTd3)>,
    data: &mut Dataset,
    pose_plan: bool,
) -> Result<Env, String> {
    let scenario = missions.instance(seed)?;
    let mut env = Env::new(scenario, scheme).map_err(|e| e.to_string())?;
    env.reset(seed);
    let learns_pose = scheme != Scheme::Fpa;
    // The teacher's own rollouts (round 0) follow the teacher.
    let plan = student.and_then(|_| rollout_plan(pose_plan, &scenario, scheme, data.layout, data.head));
    while !env.done() {
        if env.sixdma_due() {
            let o6 = env.observe_sixdma();
            let label = if learns_pose { teacher.sixdma_action(&env)? } else { [0.0; ACT_SIXDMA] };
            let act = match student {
                Some((l1, _)) => {
                    let v = l1.act(&o6);
                    let mut a = [0.0f32; ACT_SIXDMA];
                    a.copy_from_slice(&v);
                    a
                }
                None => label,
            };
            if learns_pose {
                data.l1_obs.extend_from_slice(&o6);
                data.l1_act.extend(label.iter().map(|x| x.clamp(-LABEL_CLIP, LABEL_CLIP)));
            }
            act_pose(&mut env, plan.as_ref(), &act)?;
        }
        let s = joint_obs(&env, data.layout);
        let student_joint = student.map(|(_, l2)| l2.act(&s));
        let own = student_joint.as_deref().map(|j| &j[UAVS * ACT_UAV..]);
        let label = layer2_label(teacher, &env, &s, data.head, own)?;
        data.l2_obs.extend_from_slice(&s);
        data.l2_act.extend_from_slice(&label);
        let joint: Vec<f32> = student_joint.unwrap_or_else(|| label.clone());
        env.step(&layer2_action(&joint, &s)).map_err(|e| format!("{e:?}"))?;
    }
    Ok(env)
}

/// One labelled episode: the finished plant and its labels.
type Labelled = Result<(Env, Dataset), String>;

/// Threads that label a round's episodes (each with its own teacher and planner memo).
const LABEL_THREADS: usize = 2;

/// [`labelled_episode`] for every seed, on [`LABEL_THREADS`] threads (episode i on thread
/// i mod threads); the results come back in seed order, each with its own labels, so the
/// aggregate is the same bits as labelling them one after the other.
fn labelled_episodes(
    missions: &Missions,
    scheme: Scheme,
    seeds: &[u64],
    teachers: &mut [BaselinePolicy],
    student: Option<(&MultiTd3, &MultiTd3)>,
    like: &Dataset,
    pose_plan: bool,
) -> Result<Vec<(Env, Dataset)>, String> {
    let threads = teachers.len().max(1);
    let mut per_thread: Vec<Vec<(usize, Labelled)>> = std::thread::scope(|scope| {
        let handles: Vec<_> = teachers
            .iter_mut()
            .enumerate()
            .map(|(t, teacher)| {
                scope.spawn(move || {
                    (t..seeds.len())
                        .step_by(threads)
                        .map(|i| {
                            let mut part = Dataset::new(like.head, like.layout);
                            (i, labelled_episode(missions, scheme, seeds[i], teacher, student, &mut part, pose_plan).map(|env| (env, part)))
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap_or_default()).collect()
    });
    let mut all: Vec<(usize, Labelled)> = per_thread.drain(..).flatten().collect();
    if all.len() != seeds.len() {
        return Err("a labelling thread panicked".into());
    }
    all.sort_by_key(|(i, _)| *i);
    all.into_iter().map(|(_, r)| r).collect()
}

/// `bs` samples drawn uniformly with replacement from `(obs, act)` (rows of `dims`) into
/// `o`, `a`.
fn sample(obs: &[f32], act: &[f32], dims: (usize, usize), bs: usize, rng: &mut SplitMix64, o: &mut Vec<f32>, a: &mut Vec<f32>) {
    let (s_dim, a_dim) = dims;
    let n = act.len() / a_dim;
    o.clear();
    a.clear();
    for _ in 0..bs {
        let i = ((rng.unit_f32() * n as f32) as usize).min(n - 1);
        o.extend_from_slice(&obs[i * s_dim..(i + 1) * s_dim]);
        a.extend_from_slice(&act[i * a_dim..(i + 1) * a_dim]);
    }
}

/// `steps` minibatch steps of `step` (given the agent, its optimiser, a batch, the step's
/// learning rate and its index) on `(obs, act)`, with the learning rate decaying linearly from `lr` to `lr/10`
/// (the last steps settle instead of rattling at Adam's noise floor); returns the mean value of
/// the last 100 steps.
fn minibatch_steps(
    agent: &mut MultiTd3,
    (obs, act): (&[f32], &[f32]),
    steps: u32,
    lr: f64,
    rng: &mut SplitMix64,
    mut step: impl FnMut(&mut MultiTd3, &mut burn::optim::ModuleOptimizer, &[f32], &[f32], f64, u32) -> f32,
) -> f32 {
    let (s_dim, a_dim) = (agent.obs_dim, agent.act_dim);
    let n = act.len() / a_dim;
    if n == 0 {
        return f32::NAN;
    }
    let mut opt = agent.clone_optimizer();
    let bs = FIT_BATCH.min(n);
    let (mut o, mut a) = (Vec::with_capacity(bs * s_dim), Vec::with_capacity(bs * a_dim));
    let (mut tail, mut tail_n) = (0.0f32, 0u32);
    for k in 0..steps {
        sample(obs, act, (s_dim, a_dim), bs, rng, &mut o, &mut a);
        let lr_k = lr * (1.0 - 0.9 * k as f64 / steps as f64);
        let value = step(agent, &mut opt, &o, &a, lr_k, k);
        if k + 100 >= steps {
            tail += value;
            tail_n += 1;
        }
    }
    tail / tail_n.max(1) as f32
}

/// `steps` steps of behaviour cloning on `(obs, act)`; returns the last 100 steps' mean loss.
fn fit(agent: &mut MultiTd3, obs: &[f32], act: &[f32], steps: u32, lr: f64, rng: &mut SplitMix64) -> f32 {
    minibatch_steps(agent, (obs, act), steps, lr, rng, |agent, opt, o, a, lr, _| agent.clone_step(opt, o, a, lr))
}

/// Weight of the label anchor while polishing (the rewards are O(1) bit/s/Hz).
const POLISH_BC_WEIGHT: f32 = 1.0;

/// Polish steps between validations: the polish keeps the best of its checkpoints.
const POLISH_CHECK_EVERY: u32 = 500;

/// What the polish ended with: the objective, and the validation score of what it kept.
struct Polish {
    objective: f32,
    validation: (f32, f32),
    improved: bool,
}

/// [`TeacherConfig::polish_steps`] steps of [`MultiTd3::reward_step`] for the beam actor on the
/// aggregate's states, from lr·0.1: the objective is the sum rate minus the scenario's shortfall
/// weight times the shortfall below Γ_min + margin, without the paper's sensing bonus (which
/// rewards SNR beyond Γ_min, not what the teacher optimises). Every [`POLISH_CHECK_EVERY`]
/// steps the student plays the validation episodes; the best checkpoint that beats `start` (the
/// clone's validation score) is kept, else the clone.
#[allow(clippy::too_many_arguments)]
fn polish_beams(
    cfg: &TeacherConfig,
    missions: &Missions,
    scheme: Scheme,
    layer1: &MultiTd3,
    layer2: &mut MultiTd3,
    data: &Dataset,
    start: (f32, f32),
    rng: &mut SplitMix64,
) -> Polish {
    // A direct head's polish grades beams at the nominal instance's radio and P_max.
    let scenario = missions.nominal();
    let base = super::beam_reward::BeamRewardModel::new(&scenario);
    let model = super::beam_reward::BeamRewardModel {
        sensing_snr_min: scenario.limits.sensing_snr_min * 10f32.powf(cfg.margin_db / 10.0),
        w_bonus: 0.0,
        ..base
    };
    let mut best = (start, layer2.actor_weights(), false);
    let head = data.head;
    let objective =
        minibatch_steps(layer2, (&data.l2_obs, &data.l2_act), cfg.polish_steps, cfg.lr * 0.1, rng, |agent, opt, o, a, lr, k| {
            // A structured head's parameters are no beams that r_beam could grade: its polish is a
            // longer, slower fit on the aggregate (the value is then minus the loss).
            let value = match head {
                BeamHead::Direct => agent.reward_step(opt, o, a, lr, &model, super::layout::BEAM_GROUP, POLISH_BC_WEIGHT),
                BeamHead::Structured => -agent.clone_step(opt, o, a, lr),
            };
            if ((k + 1) % POLISH_CHECK_EVERY == 0 || k + 1 == cfg.polish_steps)
                && let Ok((rate, met)) = validate(missions, scheme, layer1, agent, data.layout, cfg.pose_plan)
            {
                let ((best_rate, best_met), _, _) = best;
                if met >= best_met - 0.005 && rate > best_rate {
                    best = ((rate, met), agent.actor_weights(), true);
                }
            }
            value
        });
    let (validation, weights, improved) = best;
    layer2.set_actor_weights(&weights);
    Polish { objective, validation, improved }
}

/// Minibatch of the fit.
const FIT_BATCH: usize = 256;

/// Runs the teacher phase on both layers' actors (`layers`: the 6DMA layer, then layer 2 with
/// the UAV observation layout it reads); returns one row per round.
pub fn dagger(
    cfg: &TeacherConfig,
    missions: &Missions,
    scheme: Scheme,
    seed: u64,
    layers: (&mut MultiTd3, &mut MultiTd3, UavLayout),
    mut on_round: impl FnMut(&RoundRow),
) -> Result<Vec<RoundRow>, String> {
    let (layer1, layer2, layout) = layers;
    cfg.validate()?;
    debug_assert_eq!(layer2.obs_dim, l2_obs(layout));
    let ceiling = validation_ceiling(missions, scheme)?;
    let mut teachers: Vec<BaselinePolicy> = (0..LABEL_THREADS).map(|_| BaselinePolicy::teacher(cfg.margin_db)).collect();
    let mut rng = SplitMix64::new(seed ^ 0x7465_6163_6865_7200);
    let mut data = Dataset::new(head_of(layer2), layout);
    let mut rows = Vec::new();
    let mut k = 0u64;
    type Actors = (Vec<super::nets::EnsembleWeights>, Vec<super::nets::EnsembleWeights>);
    let mut best: Option<(f32, f32, Actors)> = None;
    for round in 0..cfg.rounds {
        let t0 = std::time::Instant::now();
        let (mut rate, mut snr_db, mut hard, mut misses) = (0.0f32, 0.0f32, 0u32, 0u32);
        let labelled_before = data.l2_len();
        let student = if round == 0 { None } else { Some((&*layer1, &*layer2)) };
        let seeds: Vec<u64> = (k..k + cfg.episodes_per_round as u64).map(|e| teacher_episode_seed(seed, e)).collect();
        k += cfg.episodes_per_round as u64;
        for (env, part) in labelled_episodes(missions, scheme, &seeds, &mut teachers, student, &data, cfg.pose_plan)? {
            data.append(part);
            let m = env.metrics();
            rate += m.mean_sum_rate_bps_hz();
            snr_db += sixdma_core::channel::lin_to_db(m.mean_sensing_snr());
            hard += m.hard_violations();
            misses += m.destination_misses;
        }
        let e = cfg.episodes_per_round as f32;
        let label_ms_per_state = t0.elapsed().as_secs_f32() * 1e3 / (data.l2_len() - labelled_before).max(1) as f32;
        // The two layers' fits are independent: one thread each, each with its own stream
        // drawn from the phase's generator (so a seed still replays bit for bit).
        let (mut rng2, mut rng1) =
            (SplitMix64::new(rand_core::RngCore::next_u64(&mut rng)), SplitMix64::new(rand_core::RngCore::next_u64(&mut rng)));
        let (loss2, loss1) = std::thread::scope(|scope| {
            let l1 = &mut *layer1;
            let (o1, a1) = (&data.l1_obs, &data.l1_act);
            let fit1 =
                scope.spawn(move || if scheme == Scheme::Fpa { f32::NAN } else { fit(l1, o1, a1, cfg.fit_steps, cfg.lr, &mut rng1) });
            let loss2 = fit(layer2, &data.l2_obs, &data.l2_act, cfg.fit_steps, cfg.lr, &mut rng2);
            (loss2, fit1.join().unwrap_or(f32::NAN))
        });
        let (val_rate, val_met) = validate(missions, scheme, layer1, layer2, layout, cfg.pose_plan)?;
        // Best validation sum rate among rounds that meet Γ_min as well as the best so far.
        let kept = match best {
            None => true,
            Some((r, m, _)) => val_met > m + 0.005 || (val_met >= m - 0.005 && val_rate > r),
        };
        if kept {
            best = Some((val_rate, val_met, (layer1.actor_weights(), layer2.actor_weights())));
        }
        let row = RoundRow {
            round,
            rollout: if round == 0 { "teacher".into() } else { "student".into() },
            sum_rate_bps_hz_mean: rate / e,
            sensing_snr_db_mean: snr_db / e,
            hard_violations: hard,
            destination_misses: misses,
            layer2_samples: data.l2_len(),
            layer1_samples: data.l1_len(),
            fit_loss_l2: loss2,
            fit_loss_l1: loss1,
            validation_sum_rate_bps_hz: val_rate,
            validation_gamma_met: val_met,
            validation_fraction: val_rate / ceiling,
            kept,
            seconds: t0.elapsed().as_secs_f32(),
            label_ms_per_state,
        };
        on_round(&row);
        rows.push(row);
    }
    if let Some((rate, met, (w1, w2))) = best {
        layer1.set_actor_weights(&w1);
        layer2.set_actor_weights(&w2);
        if cfg.polish_steps > 0 {
            let t0 = std::time::Instant::now();
            let p = polish_beams(cfg, missions, scheme, layer1, layer2, &data, (rate, met), &mut rng);
            let ((val_rate, val_met), kept, value) = (p.validation, p.improved, p.objective);
            let last = rows.last().cloned().ok_or("no teacher round ran")?;
            let row = RoundRow {
                round: cfg.rounds,
                rollout: "polish".into(),
                sum_rate_bps_hz_mean: f32::NAN,
                sensing_snr_db_mean: f32::NAN,
                fit_loss_l2: -value,
                fit_loss_l1: f32::NAN,
                validation_sum_rate_bps_hz: val_rate,
                validation_gamma_met: val_met,
                validation_fraction: val_rate / ceiling,
                kept,
                seconds: t0.elapsed().as_secs_f32(),
                ..last
            };
            on_round(&row);
            rows.push(row);
        }
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A beam label does not depend on the phase the teacher's solver happened to return.
    #[test]
    fn beam_labels_are_phase_canonical() {
        let mut rng = SplitMix64::new(3);
        let mut h = [[C32::new(0.0, 0.0); ANTENNAS]; UAVS];
        h.as_flattened_mut().iter_mut().for_each(|c| *c = C32::new(rng.symmetric_f32(), rng.symmetric_f32()));
        let mut a = [0.0f32; ACT_BEAM];
        a.iter_mut().for_each(|x| *x = rng.symmetric_f32());
        // The same beams, each UAV's row turned by its own phase.
        let mut turned = a;
        for m in 0..UAVS {
            let phi = C32::new((0.7 + m as f32).cos(), (0.7 + m as f32).sin());
            for n in 0..ANTENNAS {
                let i = 2 * (ANTENNAS * m + n);
                let w = C32::new(turned[i], turned[i + 1]) * phi;
                turned[i] = w.re;
                turned[i + 1] = w.im;
            }
        }
        let (x, y) = (canonical_beam_label(&a, &h), canonical_beam_label(&turned, &h));
        let worst = x.iter().zip(y.iter()).map(|(p, q)| (p - q).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "labels differ by {worst}");
        let peak = x.iter().fold(0.0f32, |p, v| p.max(v.abs()));
        assert!((peak - BEAM_LABEL_PEAK).abs() < 1e-6);
        // h_m·w_m is real and positive.
        for m in 0..UAVS {
            let mut g = C32::new(0.0, 0.0);
            for n in 0..ANTENNAS {
                g += h[m][n] * C32::new(x[2 * (ANTENNAS * m + n)], x[2 * (ANTENNAS * m + n) + 1]);
            }
            assert!(g.re > 0.0 && g.im.abs() < 1e-5 * g.re.max(1.0), "{g:?}");
        }
    }

    #[test]
    fn a_hover_label_means_speed_zero() {
        assert_eq!(uav_label(&[0.0; ACT_UAV]), [0.0, 0.0, 0.0, -LABEL_CLIP]);
        assert_eq!(uav_label(&[1.0, 0.0, 0.0, 1.0]), [LABEL_CLIP, 0.0, 0.0, LABEL_CLIP]);
    }

    /// With the flag, a site controller's rollout commands the plan's moves at its decisions
    /// (the surface ends nearer the planned pose than an actor that keeps it); without the
    /// flag, or for a controller that is not a site controller, there is no plan.
    #[test]
    fn a_site_rollout_follows_the_pose_plan() {
        let s = crate::scenario::file::ScenarioFile::default_file().to_scenario().unwrap();
        let scheme = Scheme::Proposed;
        assert!(rollout_plan(false, &s, scheme, UavLayout::Station, BeamHead::Structured).is_none());
        assert!(rollout_plan(true, &s, scheme, UavLayout::Plain, BeamHead::Structured).is_none());
        assert!(rollout_plan(true, &s, scheme, UavLayout::Station, BeamHead::Direct).is_none());
        let plan = rollout_plan(true, &s, scheme, UavLayout::Station, BeamHead::Structured).expect("the shipped default has a plan");
        let (mut with, mut without) = (Env::new(s, scheme).unwrap(), Env::new(s, scheme).unwrap());
        with.reset(5);
        without.reset(5);
        // An actor that never moves the surface (no rotation step, the rod upright).
        let keep = [0.0, 0.0, 0.0, 0.0, -1.0, -1.0];
        let off_m = |env: &Env, planned: &sixdma_core::geometry::Pose| (env.pose().center_m - planned.center_m).norm();
        let mut nearer = 0;
        while !with.done() {
            if with.sixdma_due() {
                let d = with.slot() / s.sixdma_period_slots;
                act_pose(&mut with, Some(&plan), &keep).unwrap();
                act_pose(&mut without, None, &keep).unwrap();
                if let Some(planned) = plan.pose(d) {
                    nearer += (off_m(&with, planned) + 1e-3 < off_m(&without, planned)) as u32;
                }
            }
            for env in [&mut with, &mut without] {
                let hover = [[0.0; ACT_UAV]; UAVS];
                env.step(&sixdma_core::env::Layer2Action { uav: hover, beam: [0.1; ACT_BEAM] }).unwrap();
            }
        }
        assert!(nearer as usize == plan.len(), "nearer the planned pose at {nearer} of {} decisions", plan.len());
        assert_eq!(with.metrics().hard_violations(), 0);
    }

    #[test]
    fn bad_teacher_settings_name_their_key() {
        let bad = [
            TeacherConfig { episodes_per_round: 0, ..TeacherConfig::DEFAULT },
            TeacherConfig { fit_steps: 0, ..TeacherConfig::DEFAULT },
            TeacherConfig { lr: f64::NAN, ..TeacherConfig::DEFAULT },
            TeacherConfig { margin_db: -1.0, ..TeacherConfig::DEFAULT },
        ];
        for (cfg, key) in bad.iter().zip(["episodes_per_round", "fit_steps", "lr", "margin_db"]) {
            let err = cfg.validate().unwrap_err();
            assert!(err.contains(key), "{err}");
        }
        assert!(TeacherConfig::OFF.validate().is_ok());
        assert!(TeacherConfig::DEFAULT.validate().is_ok());
    }
}
