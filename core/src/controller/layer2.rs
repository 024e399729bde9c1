//! The layer-2 half of a slot ([`decide_layer2`]): observations → UAV and beam actors →
//! shield → head search → sensing guard, within the slot's allowance.

use crate::C32;
use crate::geometry::{PlacedArray, Vec3};
use crate::scenario::*;
use crate::shield::{FrontPlane, ShieldReport};
use crate::slot::{self, Layer2Action, Layer2Command, Observation};

use super::actors::*;
use super::hooks::*;
use super::hypotheses::*;
use super::input::*;
use super::state::*;
use super::telemetry::*;

/// The layer-2 decision of a slot: what the agents read and proposed, and the commands.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Layer2Decision {
    /// The UAV positions the controller decided on (fixes or estimates).
    pub positions_m: [Vec3; UAVS],
    /// Layer-2 observations as the actors read them (after any tap).
    pub observation: Observation,
    /// Actor outputs (after any tap), before the shield.
    pub action: Layer2Action,
    /// How each UAV action was obtained (after any tap).
    pub status_uav: [InferenceStatus; UAVS],
    /// How the beam action was obtained (after any tap).
    pub status_beam: InferenceStatus,
    /// The shielded commands, after the sensing guard: beams and UAV velocities.
    pub command: Layer2Command,
    /// What the controller made of the slot's inputs.
    pub input: InputReport,
    /// What the head search ran within the slot's allowance ([`crate::cost`]).
    pub search: crate::cost::SearchRun,
}

/// The layer-2 half of a slot ([`Controller::decide_layer2`]); `None` is safe mode: every
/// agent's action is the safe action (hover unless the destination rule flies the UAV home,
/// MRT beams through the sensing guard).
pub fn decide_layer2<P: ForwardPass, H: SlotHooks>(
    ctrl: Option<&Controller<'_, P>>,
    s: &Scenario,
    state: &mut ControllerState,
    input: &SlotInput,
    hooks: &mut H,
) -> Layer2Decision {
    let slot = input.slot;
    let pose_mismatch = pose_disagrees(state, &input.pose);
    // This slot's pose half, priced (zero in a slot without one).
    let pose_half_insn = state.pose_half_insn.take().filter(|(k, _)| *k == slot).map_or(0, |(_, insn)| insn);
    hooks.enter(Stage::Observe);
    let telemetry = resolve_telemetry(s, state, input);
    let positions_m = telemetry.position_m;
    let array = PlacedArray::new(&input.pose, &s.elements_local_m);
    // The CSI once per slot: for the beam agent's observation and the beam shield's MRT.
    let (mut h_uav, mut h_target) = slot::model_channels(s, &array, &positions_m);
    let mut csi = CsiSource::Computed;
    if let Some(measured) = &input.csi {
        // Row by row: a row with a NaN or infinite entry, or whose power is implausible next
        // to the computed row's ([`csi_row_plausible`]), keeps the computed channel.
        let mut rows = 0u8;
        let uav = h_uav.iter_mut().zip(measured.uav.iter());
        for (h, m) in uav.chain(h_target.iter_mut().zip(measured.target.iter())) {
            if csi_row_plausible(m, h) {
                *h = *m;
            } else {
                rows += 1;
            }
        }
        csi = if rows == 0 { CsiSource::Measured } else { CsiSource::Repaired { rows } };
    }
    hooks.tap(slot, Tap::Channels(&mut h_uav, &mut h_target));
    #[cfg(feature = "uav-presence")]
    let active = input.active;
    #[cfg(not(feature = "uav-presence"))]
    let active = crate::presence::ActiveUavs::ALL;
    // An absent UAV's channel is not known: a zero row, which no beam serves.
    #[cfg(feature = "uav-presence")]
    for (m, h) in h_uav.iter_mut().enumerate() {
        if !active.contains(m) {
            *h = [C32::new(0.0, 0.0); ANTENNAS];
        }
    }
    let mut observation = slot::encode_observation(s, slot, &positions_m, &h_uav, &h_target);
    #[cfg(feature = "uav-stations")]
    if ctrl.is_some_and(|c| c.uav_layout() == UavLayout::Station) {
        slot::write_layout_4_with(s, state.mission_stations(s), &mut observation);
    }
    #[cfg(feature = "uav-presence")]
    slot::mask_absent(&mut observation, active);
    hooks.exit(Stage::Observe);
    hooks.tap(slot, Tap::Observation(&mut observation));
    let mut action = Layer2Action { uav: [[f32::NAN; ACT_UAV]; UAVS], beam: [f32::NAN; ACT_BEAM] };
    let mut status_uav = [InferenceStatus::Unavailable; UAVS];
    let mut beam_status = InferenceStatus::Unavailable;
    let mut head_params: Option<HeadParams> = None;
    let absent: [bool; UAVS] = core::array::from_fn(|m| !active.contains(m));
    let shed = match ctrl {
        Some(c) if pose_half_insn > 0 => shed_agents(c, state, &absent, may_hedge(state, &input.pose), pose_half_insn),
        _ => Shed { uav: [false; UAVS], beam: false },
    };
    if let Some(ctrl) = ctrl {
        for (m, (a, st)) in action.uav.iter_mut().zip(status_uav.iter_mut()).enumerate() {
            if absent[m] {
                *st = InferenceStatus::Absent;
                continue;
            }
            if shed.uav[m] {
                *a = state.uav_action_last[m].map(f32::from_bits);
                *st = InferenceStatus::OverBudget;
                continue;
            }
            hooks.enter(Stage::UavAgent(m as u8));
            let inference = ctrl.infer_uav_in(m, &observation);
            hooks.exit(Stage::UavAgent(m as u8));
            *a = inference.action;
            *st = inference.status;
        }
        if shed.beam {
            beam_status = InferenceStatus::OverBudget;
        } else {
            hooks.enter(Stage::BeamAgent);
            let (beam, params) = ctrl.infer_beam_and_head(&observation.beam);
            head_params = params;
            hooks.exit(Stage::BeamAgent);
            action.beam = beam.action;
            beam_status = beam.status;
        }
    }
    // Only the structured head's search reads them.
    #[cfg(not(feature = "structured-beam-head"))]
    let _ = head_params;
    hooks.tap(slot, Tap::Layer2Action(&mut action));
    for (st, a) in status_uav.iter_mut().zip(action.uav.iter()) {
        *st = status_after_tap(*st, a);
    }
    let status_beam = status_after_tap(beam_status, &action.beam);

    hooks.enter(Stage::Shield);
    // A disputed UAV hovers: the one command safe at both of its positions.
    let hold = telemetry.status.map(|t| matches!(t, TelemetryStatus::Held | TelemetryStatus::Disputed));
    let (others, n_others) = telemetry.others();
    // UAVs that will join appear at their starts: the present ones keep d_min from them.
    #[cfg(feature = "uav-presence")]
    let (others, n_others) = {
        let mut all = [Vec3::zeros(); 2 * UAVS];
        all[..n_others].copy_from_slice(&others[..n_others]);
        let (waiting, n_waiting) = slot::waiting_starts(s, slot);
        all[n_others..n_others + n_waiting].copy_from_slice(&waiting[..n_waiting]);
        (all, n_others + n_waiting)
    };
    let others = &others[..n_others];
    // While the encoder is unexplained, UAV moves stay in front of every pose it may hide.
    let hypotheses = hypotheses_for(s, state, &input.pose, &telemetry);
    let poses = hypotheses.poses();
    let mut planes = [FrontPlane::of(&array); POSE_HYPOTHESES];
    for (i, (plane, pose)) in planes.iter_mut().zip(poses.iter()).enumerate() {
        if i > 0 || !hypotheses.first_is_reading {
            *plane = FrontPlane::of_pose(pose);
        }
    }
    // The slot's allowance (crate::cost): the stages whose work the input decides take what
    // the rest leaves of the budget; a pass or a slot whose rest does not fit at its worst (the
    // pose half, the observations, the agents, the shield with the beams' fallback and every
    // plane, the sensing guard) runs every stage in full.
    let idle: [bool; UAVS] = core::array::from_fn(|m| absent[m] || shed.uav[m]);
    let second_plane = poses.len() > 1 || !hypotheses.first_is_reading;
    let allowance = ctrl.map(|c| c.allowance_running(&idle, !shed.beam, second_plane, pose_half_insn));
    let max_spacing_rounds = allowance.map_or(usize::MAX, |a| a.max_spacing_rounds);
    let mut command = slot::decode_and_shield_around(
        s,
        slot,
        &planes[..poses.len()],
        &positions_m,
        &action,
        &h_uav,
        &hold,
        others,
        active,
        max_spacing_rounds,
    );
    if poses.len() > 1 || !hypotheses.first_is_reading {
        command.shield_uav.set(ShieldReport::ENCODER_UNCONFIRMED);
    }
    // No UAV to serve: the beams serve sensing alone.
    #[cfg(feature = "uav-presence")]
    if active.count() == 0 {
        command.beams = crate::shield::sensing_only_beams(&h_target, s.limits.tx_power_w_max);
    }
    // The search's sensing direction, reused by the guard (the winner misses Γ_min when even
    // full sensing cannot meet it, and the guard then blends it again).
    let mut direction = None;
    let mut search = crate::cost::SearchRun::default();
    #[cfg(feature = "structured-beam-head")]
    if let (Some(params), true) = (&head_params, active.count() > 0) {
        // The search takes what the slot has left, the guard after it kept in reserve: its
        // starts and as many probes as fit, or nothing (the shield's beams stay).
        let model = crate::cost::CostModel::CORTEX_M4F;
        let allowance = allowance.and_then(|a| a.search(&model, &command, crate::head_search::HEAD_PROBES));
        if let Some(allowed) = allowance {
            let probes = allowed.probes as usize;
            let searched =
                search_command_beams(s, slot, &mut command, params, &observation.beam, &h_uav, &h_target, &mut state.head_search, probes);
            if let Some(searched) = searched {
                direction = searched.direction;
                search = allowed;
            }
        }
    }
    #[cfg(not(feature = "structured-beam-head"))]
    let _ = &mut direction;
    let changed = guard_command_sensing(s, &mut command, &h_uav, &h_target, direction.as_ref());
    search.guarded_after = search.ran && changed;
    hooks.exit(Stage::Shield);

    state.last_slot = Some(slot);
    state.position_m = positions_m;
    state.velocity_mps = command.velocity_mps;
    for (m, last) in state.uav_action_last.iter_mut().enumerate() {
        *last = if absent[m] { [f32::NAN.to_bits(); ACT_UAV] } else { action.uav[m].map(f32::to_bits) };
    }
    state.blind_slots = telemetry.blind;
    state.other_m = telemetry.other_m;
    state.pose_expected = Some(input.pose);
    #[cfg(feature = "uav-presence")]
    {
        state.active = active;
    }
    let input = InputReport { telemetry: telemetry.status, csi, pose_mismatch };
    Layer2Decision { positions_m, observation, action, status_uav, status_beam, command, input, search }
}

/// The agents a slot leaves out to fit its budget.
struct Shed {
    /// UAV agents that hold their last action.
    uav: [bool; UAVS],
    /// The beam agent yields to the shield's MRT.
    beam: bool,
}

/// The agents a slot with a pose decision leaves out so that its worst case fits the budget
/// ([`Controller::allowance_running`]): none when it fits; else, one at a time until it fits,
/// the UAV agents that have a last action to hold (from the last present one down), then the
/// beam agent (the shield's MRT), then the UAV agents with none (they hover: a mission's first
/// slot, a UAV that has just joined). When even all of them are not enough the slot runs as
/// far over as the rest needs. The pose half has run: its decision is the one this slot
/// cannot put off.
fn shed_agents<P: ForwardPass>(
    ctrl: &Controller<'_, P>,
    state: &ControllerState,
    absent: &[bool; UAVS],
    second_plane: bool,
    pose_half_insn: u64,
) -> Shed {
    let mut shed = Shed { uav: [false; UAVS], beam: false };
    let mut idle = *absent;
    let fits = |idle: &[bool; UAVS], beam: bool| ctrl.allowance_running(idle, beam, second_plane, pose_half_insn).bounded;
    if fits(&idle, true) {
        return shed;
    }
    let has_last = |m: usize| state.uav_action_last[m].iter().all(|b| f32::from_bits(*b).is_finite());
    for m in (0..UAVS).rev().filter(|m| !absent[*m] && has_last(*m)) {
        idle[m] = true;
        shed.uav[m] = true;
        if fits(&idle, true) {
            return shed;
        }
    }
    shed.beam = true;
    if fits(&idle, false) {
        return shed;
    }
    for m in (0..UAVS).rev().filter(|m| !absent[*m] && !has_last(*m)) {
        idle[m] = true;
        shed.uav[m] = true;
        if fits(&idle, false) {
            return shed;
        }
    }
    shed
}

/// A structured head's beams searched on the controller's own channels from the head's
/// parameters `params` on the beam observation `obs_beam` ([`crate::head_search`], `probes`
/// probes; the controller runs [`crate::head_search::HEAD_PROBES`]), before the sensing guard.
/// `h_uav` has zero rows for absent UAVs, and at least one is present. Nothing changes in a
/// 6DMA slot (`slot`: the worst slot of the budget already holds the pose's agent and shield,
/// and a pose that moves makes the kept parameters stale) or for fallback beams: then `None`.
/// When it searched, the slot's sensing direction if it exists, for
/// [`guard_command_sensing`].
#[cfg(feature = "structured-beam-head")]
#[allow(clippy::too_many_arguments)]
pub fn search_command_beams(
    s: &Scenario,
    slot: usize,
    command: &mut Layer2Command,
    params: &HeadParams,
    obs_beam: &[f32; OBS_BEAM],
    h_uav: &[[C32; ANTENNAS]; UAVS],
    h_target: &[[C32; ANTENNAS]; TARGETS],
    search: &mut crate::head_search::HeadSearch,
    probes: usize,
) -> Option<Searched> {
    if slot.is_multiple_of(s.sixdma_period_slots) || command.shield_beam.has(ShieldReport::FALLBACK) {
        return None;
    }
    let r = &s.radio;
    let scorer = crate::head_search::HeadScorer::new(h_uav, h_target, r.noise_comm_w, r.noise_sense_w, s.limits.sensing_snr_min);
    let p_max = s.limits.tx_power_w_max;
    let mut best = search.starts(s, params, obs_beam, &command.beams, &scorer);
    if probes > 0 {
        best = search.probe(s, obs_beam, &scorer, best, probes);
    }
    // Verified like any beams (finite, within P_max): the winner goes out as the scorer
    // guarded it (the controller's guard after this then finds Γ_min met). Else the shield's
    // beams stay, and that guard guards them.
    if crate::constraints::check_tx_power(best.beams.as_flattened(), p_max).is_none() {
        command.beams = best.guarded;
        if best.guard_changed {
            command.shield_beam.set(ShieldReport::SENSING_GUARDED);
        }
    }
    Some(Searched { direction: scorer.direction().copied() })
}

/// A head search that ran ([`search_command_beams`]).
#[cfg(feature = "structured-beam-head")]
#[derive(Clone, Copy, Debug)]
pub struct Searched {
    /// The slot's sensing direction (`None`: the targets' Gram matrix is degenerate).
    pub direction: Option<[C32; ANTENNAS]>,
}

/// The controller's sensing guard on shielded layer-2 commands
/// ([`crate::shield::guard_sensing_serving`] with the scenario's Γ_min and sensing noise, on the
/// controller's channels: absent UAVs' rows zero): blended beams are flagged
/// [`ShieldReport::SENSING_GUARDED`] in `command.shield_beam`. `direction`: the slot's sensing
/// direction when at hand ([`search_command_beams`] returns it), else computed when needed.
/// Returns whether the guard changed the beams.
pub fn guard_command_sensing(
    scenario: &crate::scenario::Scenario,
    command: &mut Layer2Command,
    h_uav: &[[C32; ANTENNAS]; UAVS],
    h_target: &[[C32; ANTENNAS]; TARGETS],
    direction: Option<&[C32; ANTENNAS]>,
) -> bool {
    let changed = crate::shield::guard_sensing_serving(
        &mut command.beams,
        h_uav,
        h_target,
        direction,
        scenario.radio.noise_sense_w,
        scenario.limits.sensing_snr_min,
    );
    if changed {
        command.shield_beam.set(ShieldReport::SENSING_GUARDED);
    }
    changed
}
