//! `sixdma eval --decompose`: where the learned controller loses against the optimiser. The
//! same seeded episodes with learned or optimiser flight-and-pose and beams in every mix, and
//! the learned beams' regret on the learned states.

use std::path::Path;
use std::sync::atomic::Ordering;

use serde::Serialize;
use sixdma_core::controller::{Controller, InferenceMode};
use sixdma_core::env::Env;
use sixdma_core::scenario::Scenario;

use super::episodes::{EpisodeEval, EvalRow, POSE_PLAN, row, with_controller};
use crate::reference::baselines::Policy;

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
/// beams. With both `Learned` this is exactly [`play_episode`](super::episodes::play_episode) (the same environment calls as
/// `run_slot`, the slot's channels computed once) for a controller whose slot a pose decision
/// never overfills: the agents a slot sheds to fit its budget (`core::controller`, a slot with
/// a pose decision) are not modelled here, so a decomposition's learned row is the controller
/// on an unbounded budget (`Controller::with_slot_budget_insn(u64::MAX)`), which the trainer
/// tests compare it with. `regret`, when given and the beams are the
/// learned ones, is charged on every slot's state with the optimiser's beams beside them.
pub fn mixed_episode(
    ctrl: &Controller<'_>,
    scenario: Scenario,
    seed: u64,
    (flight, pose): (Decider, Decider),
    beams: Decider,
    mut regret: Option<&mut BeamRegret>,
) -> Result<Env, String> {
    use crate::reference::baselines::BaselinePolicy;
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
