//! The 6DMA half of a slot ([`decide_pose`]): o_6DMA → 6DMA actor → pose shield, hedged over
//! the pose hypotheses.

use crate::scenario::*;
use crate::shield::ShieldReport;
use crate::slot::{self, SixDmaCommand};

use super::actors::*;
use super::hooks::*;
use super::hypotheses::*;
use super::input::*;
use super::state::*;
use super::telemetry::*;

/// A 6DMA decision: what the 6DMA actor read and proposed, and the shielded pose command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseDecision {
    /// o_6DMA as the actor read it (after any tap).
    pub observation: [f32; OBS_SIXDMA],
    /// What the actor proposed (after any tap), before the shield.
    pub action: [f32; ACT_SIXDMA],
    /// How the action was obtained (after any tap).
    pub status: InferenceStatus,
    /// The shielded command for the positioner.
    pub command: SixDmaCommand,
    /// Where the UAV positions came from; whether the encoder disagreed with the last command.
    pub input: InputReport,
    /// Whether the command is the mission's pose plan's ([`crate::pose_plan`]) rather than
    /// the actor's.
    #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
    pub planned: bool,
    /// Whether the command keeps the pose the decision started from (the encoder's reading).
    #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
    pub kept_pose: bool,
}

impl PoseDecision {
    /// Whether the decision kept the mission plan's pose: the shield passed a move of nothing
    /// (the actor's keep is a FALLBACK or a guard's hold).
    pub fn kept_plan(&self) -> bool {
        #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
        return self.planned && self.kept_pose && !self.command.shield.has(ShieldReport::FALLBACK);
        #[cfg(not(all(feature = "uav-stations", feature = "structured-beam-head")))]
        false
    }
}

/// Whether slot `slot` has a 6DMA decision: `k < K` and `k % T_r == 0`.
pub fn sixdma_due(s: &Scenario, slot: usize) -> bool {
    slot < s.slots && slot.is_multiple_of(s.sixdma_period_slots)
}

/// The 6DMA half of a slot ([`Controller::decide_pose`]); `None` is safe mode: no pose commands.
pub fn decide_pose<P: ForwardPass, H: SlotHooks>(
    ctrl: Option<&Controller<'_, P>>,
    s: &Scenario,
    state: &mut ControllerState,
    input: &SlotInput,
    hooks: &mut H,
) -> Option<PoseDecision> {
    let ctrl = ctrl?;
    if !sixdma_due(s, input.slot) {
        return None;
    }
    let slot = input.slot;
    let pose_mismatch = pose_disagrees(state, &input.pose);
    hooks.enter(Stage::SixDmaObserve);
    let telemetry = resolve_telemetry(s, state, input);
    let mut observation = slot::encode_sixdma_observation(s, &telemetry.position_m);
    // Absent UAVs: zeros in o_6DMA (the pose shield sees where they will join or where they
    // left: resolve_telemetry).
    #[cfg(feature = "uav-presence")]
    slot::mask_absent_sixdma(&mut observation, input.active);
    hooks.exit(Stage::SixDmaObserve);
    hooks.tap(slot, Tap::SixDmaObservation(&mut observation));
    hooks.enter(Stage::SixDmaShield);
    // Where UAVs with disputed fixes may be instead: kept in front too.
    let (others, n_others) = telemetry.others();
    let others = &others[..n_others];
    // The encoder off the last command and not explained by a stuck or slipping positioner:
    // a wrong encoder, perhaps with a disobeying positioner; the command must suit them all.
    let hypotheses = hypotheses_for(s, state, &input.pose, &telemetry);
    let poses = hypotheses.poses();
    // Planned from the reading, or from the one pose left when the reading is ruled out.
    let only_other = poses.len() == 1 && !hypotheses.first_is_reading;
    let from = if only_other { &poses[0] } else { &input.pose };
    // The mission's plan, from a trusted reading only (module pose_plan): a decision past it
    // or under another active set is the actor's; an untrusted reading ends it (the hedge
    // decides from then on).
    #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
    let planned = match &state.pose_plan {
        Some(plan) if poses.len() == 1 && hypotheses.first_is_reading => {
            #[cfg(feature = "uav-presence")]
            let active = input.active;
            #[cfg(not(feature = "uav-presence"))]
            let active = crate::presence::ActiveUavs::ALL;
            plan.command(s, slot, &input.pose, active, &telemetry.position_m, others)
        }
        Some(_) => {
            state.pose_plan = None;
            None
        }
        None => None,
    };
    #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
    let is_planned = planned.is_some();
    #[cfg(not(all(feature = "uav-stations", feature = "structured-beam-head")))]
    let is_planned = false;
    hooks.exit(Stage::SixDmaShield);
    // The actor runs only where its action is used: a pose the plan decides does not read it.
    hooks.enter(Stage::SixDmaAgent);
    let inference = if is_planned {
        Inference { action: [f32::NAN; ACT_SIXDMA], status: InferenceStatus::Planned }
    } else {
        ctrl.infer_sixdma(&observation)
    };
    hooks.exit(Stage::SixDmaAgent);
    let mut action = inference.action;
    hooks.tap(slot, Tap::SixDmaAction(&mut action));
    hooks.enter(Stage::SixDmaShield);
    // The actor's command (the plan's, where it has one, skips its shield).
    let actor_command = || {
        let mut command = slot::shield_sixdma_guarding(s, ctrl.scheme(), from, &telemetry.position_m, others, &action);
        if only_other {
            command.shield.set(ShieldReport::ENCODER_UNCONFIRMED);
        } else if poses.len() > 1 {
            command = slot::hedge_pose_among(
                s,
                poses,
                hypotheses.first_is_reading,
                hypotheses.command_index,
                &telemetry.position_m,
                others,
                command,
            );
        }
        command
    };
    #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
    let mut command = planned.unwrap_or_else(actor_command);
    #[cfg(not(all(feature = "uav-stations", feature = "structured-beam-head")))]
    #[cfg_attr(not(feature = "uav-stations"), allow(unused_mut))]
    let mut command = actor_command();
    // A site controller (layout 4) keeps a pose that reaches Γ_min; only from a trusted
    // reading, where holding it is the shield's own fallback.
    #[cfg(feature = "uav-stations")]
    if ctrl.uav_layout() == UavLayout::Station && poses.len() == 1 && hypotheses.first_is_reading {
        let known = state.pose_capability.filter(|(p, _)| *p == input.pose).map(|(_, c)| c);
        let (guarded, capability) = slot::guard_pose_sensing(s, &input.pose, known, &telemetry.position_m, others, command);
        command = guarded;
        state.pose_capability = capability.map(|c| (command.pose, c));
    }
    hooks.exit(Stage::SixDmaShield);
    #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
    let kept_pose = command.pose == input.pose;
    let resent = state.pose_commanded == Some(command.pose);
    state.pose_expected = Some(command.pose);
    // A hold gives the positioner no new setpoint: the surface stays at one of this
    // decision's hypotheses, which the next decision starts from.
    if !command.hold {
        state.pose_commanded = Some(command.pose);
    }
    // Where the surface was when this command was given: the reading if it was trusted, else
    // the hypotheses it was hedged against (the first ones, if there are more).
    let n_starts = poses.len().min(POSE_STARTS);
    state.pose_starts[..n_starts].copy_from_slice(&poses[..n_starts]);
    state.pose_starts_n = n_starts as u8;
    // A command from a trusted reading is what it is; one that re-sends the last command keeps
    // what was known of that; any other is a kept hypothesis when it equals one that is not the
    // last command.
    state.pose_command_kept_hypothesis = if command.hold {
        // After a hold an encoder that agrees with the last command proves nothing.
        true
    } else if poses.len() == 1 {
        false
    } else if resent {
        state.pose_command_kept_hypothesis
    } else {
        // Within the tolerance: a small move from a wrong reading ends where that reading was.
        poses.iter().enumerate().any(|(i, p)| Some(i) != hypotheses.command_index && !poses_differ(p, &command.pose))
    };
    let input = InputReport { telemetry: telemetry.status, csi: CsiSource::Computed, pose_mismatch };
    let decision = PoseDecision {
        observation,
        action,
        status: status_after_tap(inference.status, &action),
        command,
        input,
        #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
        planned: is_planned,
        #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
        kept_pose,
    };
    let priced = crate::cost::CostModel::CORTEX_M4F.pose_half(
        decision.command.shield,
        decision.kept_plan(),
        decision.status != InferenceStatus::Planned,
        ctrl.mode(),
        ctrl.storage()[UAVS + 1],
        ctrl.uav_layout(),
    );
    state.pose_half_insn = Some((slot, priced.iter().sum()));
    Some(decision)
}
