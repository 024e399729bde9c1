//! `sixdma eval`: the exported controller, run through the core exactly as the firmware runs
//! it (`core::sim::run_slot` on the blobs), for seeded episodes, beside the heuristic
//! and optimiser baselines on the same seeds.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use serde::{Deserialize, Serialize};
use sixdma_core::controller::{Controller, ControllerState, InferenceMode, NoHooks, SlotHooks};
use sixdma_core::env::{Env, EpisodeMetrics};
use sixdma_core::scenario::Scenario;
use sixdma_core::sim::run_slot;

use crate::baselines::Policy;

/// Averages over the evaluated episodes.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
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

/// Averages over `per_episode`.
fn row(policy: &str, per_episode: &[EpisodeEval]) -> EvalRow {
    let n = per_episode.len().max(1) as f32;
    let slots: u32 = per_episode.iter().map(|e| e.slots).sum();
    let short: u32 = per_episode.iter().map(|e| e.sensing_shortfall_slots).sum();
    EvalRow {
        policy: policy.into(),
        episodes: per_episode.len() as u32,
        mean_sum_rate_bps_hz: per_episode.iter().map(|e| e.sum_rate_bps_hz).sum::<f32>() / n,
        mean_sensing_snr_db: per_episode.iter().map(|e| e.sensing_snr_db).sum::<f32>() / n,
        sensing_met_fraction: if slots == 0 { 0.0 } else { 1.0 - short as f32 / slots as f32 },
        hard_violations: per_episode.iter().map(|e| e.hard_violations).sum(),
        destination_misses: per_episode.iter().map(|e| e.destination_misses).sum(),
    }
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
    /// A played episode's metrics.
    pub fn from_metrics(seed: u64, m: &EpisodeMetrics) -> Self {
        Self {
            seed,
            sum_rate_bps_hz: m.mean_sum_rate_bps_hz(),
            sensing_snr_db: sixdma_core::channel::lin_to_db(m.mean_sensing_snr()),
            hard_violations: m.hard_violations(),
            destination_misses: m.destination_misses,
            slots: m.slots,
            sensing_shortfall_slots: m.sensing_shortfall_slots,
        }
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

/// A weight directory, loaded as the firmware simulation loads it (the controller borrows it).
pub fn load_weights(dir: &Path) -> Result<firmware_sim::weights::WeightSet, String> {
    firmware_sim::weights::WeightSet::load_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))
}

/// Whether the controllers this process plays plan their missions' poses
/// ([`ControllerState::plan_mission`], the controller's default; `sixdma eval --no-pose-plan`
/// turns it off to measure the 6DMA actor alone).
static POSE_PLAN: AtomicBool = AtomicBool::new(true);

/// Sets whether the controllers this process plays plan their missions' poses ([`POSE_PLAN`]).
pub fn set_pose_plan(on: bool) {
    POSE_PLAN.store(on, Ordering::Relaxed);
}

/// One seeded episode of `ctrl` through the core with `hooks`, calling `on_state` after the
/// reset and after every slot; returns the finished plant. The mission's poses are planned
/// first ([`POSE_PLAN`]), as the firmware plans them at boot.
fn play_with_hooks(
    ctrl: &Controller<'_>,
    scenario: Scenario,
    seed: u64,
    hooks: &mut impl SlotHooks,
    mut on_state: impl FnMut(&Env),
) -> Result<Env, String> {
    ctrl.check_mission(&scenario).map_err(|e| e.to_string())?;
    let mut env = Env::new(scenario, ctrl.scheme()).map_err(|e| e.to_string())?;
    env.reset(seed);
    on_state(&env);
    let mut state = ControllerState::new();
    if POSE_PLAN.load(Ordering::Relaxed) {
        state.plan_mission(env.scenario(), ctrl);
    }
    while !env.done() {
        run_slot(ctrl, &mut state, &mut env, hooks).map_err(|err| format!("{err:?}"))?;
        on_state(&env);
    }
    Ok(env)
}

/// Plays one seeded episode with `ctrl` through the core (`run_slot`, as the firmware does),
/// calling `on_state` after the reset and after every slot; returns the finished plant.
pub fn play_episode(ctrl: &Controller<'_>, scenario: Scenario, seed: u64, on_state: impl FnMut(&Env)) -> Result<Env, String> {
    play_with_hooks(ctrl, scenario, seed, &mut NoHooks, on_state)
}

/// [`play_episode`] with the controller deciding on observations with `errors`
/// ([`crate::perception::NoisyObservations`]); the plant runs on the truth.
pub fn play_episode_with_errors(
    ctrl: &Controller<'_>,
    scenario: Scenario,
    seed: u64,
    errors: crate::perception::InputErrors,
) -> Result<Env, String> {
    let mut hooks = crate::perception::NoisyObservations::new(errors, seed, &scenario);
    play_with_hooks(ctrl, scenario, seed, &mut hooks, |_| {})
}

/// The controller's metrics on seeds `seed ..`, deciding with `errors`.
fn controller_episodes(
    ctrl: &Controller<'_>,
    scenario: Scenario,
    episodes: u32,
    seed: u64,
    errors: crate::perception::InputErrors,
) -> Result<Vec<EpisodeEval>, String> {
    (seed..seed + episodes as u64)
        .map(|s| play_episode_with_errors(ctrl, scenario, s, errors).map(|env| EpisodeEval::from_metrics(s, env.metrics())))
        .collect()
}

/// A baseline's metrics on seeds `seed ..` under `scheme`'s freedom, deciding with `errors`.
pub fn baseline_episodes(
    scenario: Scenario,
    scheme: sixdma_core::blob::Scheme,
    policy: Policy,
    episodes: u32,
    seed: u64,
    errors: crate::perception::InputErrors,
) -> Result<Vec<EpisodeEval>, String> {
    (seed..seed + episodes as u64)
        .map(|s| {
            crate::baselines::run_episode_with_errors(scenario, scheme, policy, s, errors)
                .map(|summary| EpisodeEval::from_baseline(&summary, scenario.slots as u32))
        })
        .collect()
}

/// Runs `f` on the controller of the blobs in `weights_dir` (the blobs stay borrowed by it).
fn with_controller<R>(weights_dir: &Path, mode: InferenceMode, f: impl FnOnce(&Controller<'_>) -> Result<R, String>) -> Result<R, String> {
    let set = load_weights(weights_dir)?;
    let blobs = set.blobs();
    let ctrl = Controller::load(&blobs, mode).map_err(|e| e.to_string())?;
    f(&ctrl)
}

/// [`evaluate`] with imperfect information for the controller and both baselines
/// (`crate::perception`).
pub fn evaluate_with_errors(
    weights_dir: &Path,
    scenario: Scenario,
    episodes: u32,
    seed: u64,
    mode: InferenceMode,
    baselines: bool,
    errors: crate::perception::InputErrors,
) -> Result<Vec<EvalRow>, String> {
    errors.validate()?;
    with_controller(weights_dir, mode, |ctrl| {
        let mut rows = vec![row(&format!("learned ({})", mode.name()), &controller_episodes(ctrl, scenario, episodes, seed, errors)?)];
        if baselines {
            for policy in Policy::ALL {
                rows.push(row(policy.name(), &baseline_episodes(scenario, ctrl.scheme(), policy, episodes, seed, errors)?));
            }
        }
        Ok(rows)
    })
}

/// Runs the blobs in `weights_dir` through the core for `episodes` seeds (`seed + e`) and
/// returns every episode's metrics.
pub fn evaluate_episodes(
    weights_dir: &Path,
    scenario: Scenario,
    episodes: u32,
    seed: u64,
    mode: InferenceMode,
) -> Result<Vec<EpisodeEval>, String> {
    with_controller(weights_dir, mode, |ctrl| controller_episodes(ctrl, scenario, episodes, seed, crate::perception::InputErrors::NONE))
}

/// Evaluates the blobs in `weights_dir` and the two baselines for `episodes` seeds, on
/// perfect information ([`evaluate_with_errors`] with no errors, which is bit for bit the
/// plain run: `tests/imperfect_information.rs`).
pub fn evaluate(
    weights_dir: &Path,
    scenario: Scenario,
    episodes: u32,
    seed: u64,
    mode: InferenceMode,
    baselines: bool,
) -> Result<Vec<EvalRow>, String> {
    evaluate_with_errors(weights_dir, scenario, episodes, seed, mode, baselines, crate::perception::InputErrors::NONE)
}

pub fn render(rows: &[EvalRow]) -> String {
    let mut out = format!(
        "{:<16} {:>8} {:>14} {:>14} {:>12} {:>10} {:>7}\n",
        "policy", "episodes", "sum rate b/s/Hz", "mean SNR dB", "SNR met", "hard viol.", "misses"
    );
    let reference = rows.iter().find(|r| r.policy == "optimizer").map(|r| r.mean_sum_rate_bps_hz);
    for r in rows {
        out.push_str(&format!(
            "{:<16} {:>8} {:>14.4} {:>14.2} {:>11.1}% {:>10} {:>7}\n",
            r.policy,
            r.episodes,
            r.mean_sum_rate_bps_hz,
            r.mean_sensing_snr_db,
            100.0 * r.sensing_met_fraction,
            r.hard_violations,
            r.destination_misses
        ));
    }
    if let (Some(opt), Some(first)) = (reference, rows.first())
        && opt > 0.0
    {
        out.push_str(&format!("learned / optimizer sum rate: {:.3}\n", first.mean_sum_rate_bps_hz / opt));
    }
    out
}

/// Who decides a part of each slot in a decomposition episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Decider {
    /// The controller's actors, through the core's forward pass.
    Learned,
    /// The optimiser baseline (`baselines::Policy::Optimizer`).
    Optimizer,
    /// The heuristic baseline's beams (MRT blended towards sensing just enough for Γ_min): a
    /// closed-form reference for the beams only.
    Heuristic,
    /// Regularised zero-forcing at equal power, λ = P_max / (M σ²) (the MMSE regularisation),
    /// through the controller's sensing guard: a closed-form reference for the beams only.
    Rzf,
    /// The learned beams with the controller's head search ([`sixdma_core::head_search`])
    /// run with this many probes per slot instead of its own
    /// [`sixdma_core::head_search::HEAD_PROBES`]: what a larger budget would add. A direct
    /// head's beams pass unchanged.
    Searched(u8),
}

impl Decider {
    /// The name in tables.
    pub fn name(self) -> &'static str {
        match self {
            Decider::Learned => "learned",
            Decider::Optimizer => "optimizer",
            Decider::Heuristic => "heuristic",
            Decider::Rzf => "rzf",
            Decider::Searched(_) => "searched",
        }
    }
}

/// Sums over the slots of episodes played by the learned flight and pose: the learned beams
/// against the optimiser's beams on the same CSI (same positions, same pose).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct BeamRegret {
    pub slots: u32,
    /// Σ sum rate of the learned beams (after the shield), bit/s/Hz.
    pub learned_rate_total: f32,
    /// Σ sum rate of the optimiser's beams on the same states.
    pub optimizer_rate_total: f32,
    pub learned_meets_gamma_slots: u32,
    pub optimizer_meets_gamma_slots: u32,
}

/// One row of `sixdma eval --decompose`.
#[derive(Clone, Debug, Serialize)]
pub struct DecomposeRow {
    /// Who flies the UAVs.
    pub flight: Decider,
    /// Who sets the surface's pose.
    pub pose: Decider,
    pub beams: Decider,
    pub eval: EvalRow,
    /// This row's sum rate over the optimiser row's.
    pub fraction_of_optimizer: f32,
}

/// The decomposition: every mix of learned and optimiser flight-and-pose and beams, plus the
/// optimiser's flight with the heuristic's closed-form beams, on the same seeded episodes,
/// and the beam regret on the learned states. The last row is the optimiser.
#[derive(Clone, Debug, Serialize)]
pub struct Decomposition {
    pub rows: Vec<DecomposeRow>,
    pub beam_regret: BeamRegret,
}

/// Plays one seeded episode where `flight` decides the UAV moves and the pose and `beams` the
/// beams. With both `Learned` this is exactly [`play_episode`] (the same environment calls as
/// `run_slot`, the slot's channels computed once). `regret`, when given and the beams are the
/// learned ones, is charged on every slot's state with the optimiser's beams beside them.
pub fn mixed_episode(
    ctrl: &Controller<'_>,
    scenario: Scenario,
    seed: u64,
    (flight, pose): (Decider, Decider),
    beams: Decider,
    mut regret: Option<&mut BeamRegret>,
) -> Result<Env, String> {
    use crate::baselines::BaselinePolicy;
    use sixdma_core::channel::slot_metrics;
    use sixdma_core::controller::guard_command_sensing;
    use sixdma_core::env::Layer2Action;
    use sixdma_core::scenario::{ACT_UAV, UAVS};
    let mut env = Env::new(scenario, ctrl.scheme()).map_err(|e| e.to_string())?;
    env.reset(seed);
    let mut teacher = BaselinePolicy::teacher(0.0);
    let mut heuristic = BaselinePolicy::new(Policy::Heuristic);
    let gamma = scenario.limits.sensing_snr_min;
    let charge = beams == Decider::Learned;
    let mut search = sixdma_core::head_search::HeadSearch::new();
    // The mission's pose plan, as play_episode's controller has it (it ends where that one's
    // would: never, without faults).
    let plan = if POSE_PLAN.load(Ordering::Relaxed) { ctrl.plan_mission(&scenario) } else { None };
    while !env.done() {
        if env.sixdma_due() {
            // The optimiser commands its planned pose exactly, as its own episodes do.
            let command = match pose {
                Decider::Learned => {
                    let uav_m = env.present_positions_m();
                    let planned = plan.as_ref().and_then(|p| p.command(&scenario, env.slot(), env.pose(), env.active(), &uav_m, &[]));
                    let command = match planned {
                        Some(c) => c,
                        None => env.shield_sixdma(&ctrl.infer_sixdma(&env.observe_sixdma()).action),
                    };
                    // As decide_pose: a site controller's pose sensing guard.
                    if ctrl.uav_layout() == sixdma_core::scenario::UavLayout::Station {
                        sixdma_core::slot::guard_pose_sensing(&scenario, env.pose(), None, &uav_m, &[], command).0
                    } else {
                        command
                    }
                }
                Decider::Optimizer => teacher.sixdma_command(&env)?,
                Decider::Heuristic | Decider::Rzf | Decider::Searched(_) => env.shield_sixdma(&heuristic.sixdma_action(&env)?),
            };
            env.act_sixdma_commanded(&command).map_err(|e| format!("{e:?}"))?;
        }
        let (hu, ht) = env.channels();
        let mut obs = env.observe_with_channels(&hu, &ht);
        if ctrl.uav_layout() == sixdma_core::scenario::UavLayout::Station {
            sixdma_core::slot::write_layout_4(&scenario, &mut obs);
        }
        let (beam, head_params) = ctrl.infer_beam_and_head(&obs.beam);
        let mut action = Layer2Action { uav: [[0.0; ACT_UAV]; UAVS], beam: beam.action };
        for (m, a) in action.uav.iter_mut().enumerate() {
            *a = ctrl.infer_uav_in(m, &obs).action;
        }
        let wants = |who: Decider| flight == who || beams == who || pose == who;
        let taught = if wants(Decider::Optimizer) || (charge && regret.is_some()) { Some(teacher.layer2_action(&env)?) } else { None };
        let guided = if wants(Decider::Heuristic) { Some(heuristic.layer2_action(&env)?) } else { None };
        let rzf =
            if wants(Decider::Rzf) { Some(Layer2Action { uav: action.uav, beam: rzf_beam_action(&scenario, &obs.beam) }) } else { None };
        let pick = |who: Decider| match who {
            Decider::Learned | Decider::Searched(_) => None,
            Decider::Optimizer => taught,
            Decider::Heuristic => guided,
            Decider::Rzf => rzf,
        };
        if let Some(a) = pick(flight) {
            action.uav = a.uav;
        }
        if let Some(a) = pick(beams) {
            action.beam = a.beam;
        }
        // As run_slot: the shield, and for the controller's beams its sensing guard.
        let mut command = env.shield_layer2_with_channels(&action, &hu);
        // As decide_layer2: the head search on the learned beams (absent UAVs' rows are zeros
        // in Env::channels); the analysis rows with their own number of probes.
        let probes = match beams {
            // The controller's allowance decides how much of the search runs (core::cost).
            Decider::Learned => {
                let absent = std::array::from_fn(|m| !env.active().contains(m));
                let model = sixdma_core::cost::CostModel::CORTEX_M4F;
                let allowance = ctrl.allowance(&absent, false, 0);
                allowance.search(&model, &command, sixdma_core::head_search::HEAD_PROBES).map(|r| r.probes as usize)
            }
            Decider::Searched(n) => Some(n as usize),
            _ => None,
        };
        let searched = matches!(beams, Decider::Searched(_));
        let mut direction = None;
        if let (Some(n), Some(p), true) = (probes, &head_params, env.active().count() > 0) {
            direction =
                sixdma_core::controller::search_command_beams(&scenario, env.slot(), &mut command, p, &obs.beam, &hu, &ht, &mut search, n)
                    .and_then(|s| s.direction);
        }
        if charge || searched || beams == Decider::Rzf {
            guard_command_sensing(&scenario, &mut command, &hu, &ht, direction.as_ref());
        }
        if let (Some(r), Some(t), true) = (regret.as_deref_mut(), taught, charge) {
            let learned = slot_metrics(&hu, &ht, &command.beams, &scenario.radio);
            let best_beams = env.shield_layer2_with_channels(&Layer2Action { beam: t.beam, ..action }, &hu).beams;
            let best = slot_metrics(&hu, &ht, &best_beams, &scenario.radio);
            r.slots += 1;
            r.learned_rate_total += learned.sum_rate_bps_hz;
            r.optimizer_rate_total += best.sum_rate_bps_hz;
            r.learned_meets_gamma_slots += (learned.sensing_snr_mean >= gamma) as u32;
            r.optimizer_meets_gamma_slots += (best.sensing_snr_mean >= gamma) as u32;
        }
        env.step_commanded(&command).map_err(|e| format!("{e:?}"))?;
    }
    Ok(env)
}

/// The beam action of regularised zero-forcing at equal power on a beam observation.
fn rzf_beam_action(scenario: &Scenario, obs_beam: &[f32; sixdma_core::scenario::OBS_BEAM]) -> [f32; sixdma_core::scenario::ACT_BEAM] {
    use sixdma_core::beam_head::{HEAD_PARAMS, structured_beams_around, uav_rows};
    use sixdma_core::scenario::UAVS;
    let c = sixdma_core::env::csi_scale(scenario.radio.wavelength_m);
    // λ = P_max / (M σ² c²) in the observation's scale (rows are c·h).
    let scale_sq = UAVS as f32 * scenario.radio.noise_comm_w * c * c / scenario.limits.tx_power_w_max;
    let w = structured_beams_around(&[0.0; HEAD_PARAMS], &uav_rows(obs_beam), scale_sq);
    let mut a = [0.0f32; sixdma_core::scenario::ACT_BEAM];
    for (i, x) in w.as_flattened().iter().enumerate() {
        a[2 * i] = x.re;
        a[2 * i + 1] = x.im;
    }
    a
}

/// `sixdma eval --decompose`: where the learned controller loses against the optimiser.
/// With `head_search_probes`, two more rows: the searched beams ([`Decider::Searched`]) on
/// the learned and on the optimiser's flight and pose.
pub fn decompose(
    weights_dir: &Path,
    scenario: Scenario,
    episodes: u32,
    seed: u64,
    mode: InferenceMode,
    head_search_probes: Option<u8>,
) -> Result<Decomposition, String> {
    with_controller(weights_dir, mode, |ctrl| decompose_with(ctrl, scenario, episodes, seed, head_search_probes))
}

fn decompose_with(
    ctrl: &Controller<'_>,
    scenario: Scenario,
    episodes: u32,
    seed: u64,
    probes: Option<u8>,
) -> Result<Decomposition, String> {
    let mut regret = BeamRegret::default();
    use Decider::{Heuristic, Learned, Optimizer, Rzf};
    let mut mixes = vec![
        (Learned, Learned, Learned),
        (Learned, Learned, Optimizer),
        (Learned, Optimizer, Optimizer),
        (Optimizer, Learned, Optimizer),
        (Optimizer, Optimizer, Learned),
        (Optimizer, Optimizer, Heuristic),
        (Optimizer, Optimizer, Rzf),
        (Optimizer, Optimizer, Optimizer),
    ];
    if let Some(n) = probes {
        // Before the optimiser's row, which stays last.
        mixes.insert(mixes.len() - 1, (Learned, Learned, Decider::Searched(n)));
        mixes.insert(mixes.len() - 1, (Optimizer, Optimizer, Decider::Searched(n)));
    }
    let mut rows = Vec::new();
    for (flight, pose, beams) in mixes {
        let mut per = Vec::new();
        for s in seed..seed + episodes as u64 {
            let charge = (flight, pose, beams) == (Learned, Learned, Learned);
            let env = mixed_episode(ctrl, scenario, s, (flight, pose), beams, charge.then_some(&mut regret))?;
            per.push(EpisodeEval::from_metrics(s, env.metrics()));
        }
        let name = format!("{} flight, {} pose, {} beams", flight.name(), pose.name(), beams.name());
        rows.push(DecomposeRow { flight, pose, beams, eval: row(&name, &per), fraction_of_optimizer: 0.0 });
    }
    let optimum = rows.last().map(|r| r.eval.mean_sum_rate_bps_hz).unwrap_or(0.0);
    for r in rows.iter_mut() {
        r.fraction_of_optimizer = if optimum > 0.0 { r.eval.mean_sum_rate_bps_hz / optimum } else { 0.0 };
    }
    Ok(Decomposition { rows, beam_regret: regret })
}

pub fn render_decomposition(d: &Decomposition) -> String {
    let mut out = format!(
        "{:<10} {:<10} {:<10} {:>15} {:>12} {:>9} {:>10} {:>7} {:>10}\n",
        "flight", "pose", "beams", "sum rate b/s/Hz", "mean SNR dB", "SNR met", "hard viol.", "misses", "/ optimum"
    );
    for r in &d.rows {
        out.push_str(&format!(
            "{:<10} {:<10} {:<10} {:>15.4} {:>12.2} {:>8.1}% {:>10} {:>7} {:>10.3}\n",
            r.flight.name(),
            r.pose.name(),
            r.beams.name(),
            r.eval.mean_sum_rate_bps_hz,
            r.eval.mean_sensing_snr_db,
            100.0 * r.eval.sensing_met_fraction,
            r.eval.hard_violations,
            r.eval.destination_misses,
            r.fraction_of_optimizer
        ));
    }
    let g = &d.beam_regret;
    let n = g.slots.max(1) as f32;
    out.push_str(&format!(
        "beam regret on the learned states ({} slots): learned beams {:.4} vs optimiser beams {:.4} bit/s/Hz per slot (ratio {:.3}); Γ_min met {:.1}% vs {:.1}%\n",
        g.slots,
        g.learned_rate_total / n,
        g.optimizer_rate_total / n,
        if g.optimizer_rate_total > 0.0 { g.learned_rate_total / g.optimizer_rate_total } else { 0.0 },
        100.0 * g.learned_meets_gamma_slots as f32 / n,
        100.0 * g.optimizer_meets_gamma_slots as f32 / n
    ));
    out
}

/// One draw of `sixdma eval --draws`: the learned controller and the optimiser on the same
/// drawn instance and episode seed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DrawRow {
    /// The draw seed; the episode is played with the same seed.
    pub draw_seed: u64,
    /// Draws refused before this instance ([`crate::site::draw`]).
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
    site: &crate::scenario_file::ScenarioFile,
    draws: u32,
    draw_seed: u64,
    mode: InferenceMode,
) -> Result<(Vec<DrawRow>, DrawsSummary), String> {
    if draws == 0 {
        return Err("--draws must be at least 1".into());
    }
    // One draw with a loaded controller (each worker loads the blobs once).
    let one = |ctrl: &Controller<'_>, seed: u64| -> Result<DrawRow, String> {
        let d = crate::site::draw(site, seed)?;
        let scenario = d.instance.to_scenario()?;
        let learned = EpisodeEval::from_metrics(seed, play_episode(ctrl, scenario, seed, |_| {})?.metrics());
        let o = crate::baselines::run_episode(scenario, ctrl.scheme(), Policy::Optimizer, seed)?;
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
    let plot = crate::figures::plots::Histogram {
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
    let mut files = crate::figures::plots::save_histogram(dir, "draws_fraction", &plot)?;
    files.push(csv_path);
    Ok(files)
}
