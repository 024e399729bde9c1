//! What the controller carries from one slot to the next ([`ControllerState`]).

use crate::geometry::{Pose, Vec3};
use crate::scenario::*;

#[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
use super::actors::{Controller, ForwardPass};

/// What the controller carries from one slot to the next (a few hundred bytes; the caller
/// owns it, one per controller, [`ControllerState::new`] at the start of an episode).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerState {
    pub(super) last_slot: Option<usize>,
    pub(super) position_m: [Vec3; UAVS],
    pub(super) velocity_mps: [Vec3; UAVS],
    /// Each UAV agent's last action as f32 bits (all NaN before its first, and while it is
    /// absent): what a slot that sheds the agent reuses ([`InferenceStatus::OverBudget`]).
    /// Bits, so that the state equals itself whatever the actor's output.
    pub(super) uav_action_last: [[u32; ACT_UAV]; UAVS],
    pub(super) blind_slots: [u32; UAVS],
    /// Per UAV, the other hypothesis of a disputed fix ([`TelemetryStatus::Disputed`]).
    pub(super) other_m: [Option<Vec3>; UAVS],
    pub(super) pose_expected: Option<Pose>,
    /// The last pose command (kept across slots, unlike `pose_expected`): what the encoder
    /// must read for the next pose decision to trust it alone.
    pub(super) pose_commanded: Option<Pose>,
    /// Where the surface may have been when the last command was given ([`pose_hypotheses`]):
    /// the first `pose_starts_n` entries. One: the encoder's pose, trusted. More: the
    /// hypotheses of a hedged decision (the truth was among them). None: no history.
    pub(super) pose_starts: [Pose; POSE_STARTS],
    pub(super) pose_starts_n: u8,
    /// The last command is, within the tolerance, one of its decision's hypotheses other than
    /// the command before (the hedge kept, or barely moved from, a pose an unexplained reading
    /// showed): an encoder that agrees with it proves nothing ([`pose_hypotheses`]).
    pub(super) pose_command_kept_hypothesis: bool,
    /// The last slot's active set: a UAV that was not in it has no history.
    #[cfg(feature = "uav-presence")]
    pub(super) active: crate::presence::ActiveUavs,
    /// The structured head's search from slot to slot ([`crate::head_search`]).
    #[cfg(feature = "structured-beam-head")]
    pub(super) head_search: crate::head_search::HeadSearch,
    /// A site controller's last pose decision: the pose and its sensing capability, when the
    /// pose sensing guard knows it ([`crate::slot::guard_pose_sensing`]).
    #[cfg(feature = "uav-stations")]
    pub(super) pose_capability: Option<(Pose, f32)>,
    /// The mission's pose plan ([`ControllerState::plan_mission`]), while it holds.
    #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
    pub(super) pose_plan: Option<crate::pose_plan::PosePlan>,
    /// The mission's hover stations ([`crate::slot::mission_stations`]) with the fingerprint
    /// of the scenario fields they come from ([`crate::slot::mission_stations_key`]), set with
    /// the mission ([`ControllerState::at_rest`], [`ControllerState::plan_mission`]): a slot
    /// reads them instead of assigning them again (about 2 000 instructions), and assigns them
    /// when the key does not match.
    #[cfg(feature = "uav-stations")]
    pub(super) stations: Option<(u64, Option<[Vec3; UAVS]>)>,
    /// The last pose half's slot and its price ([`crate::cost::CostModel::pose_half`]): the
    /// same slot's layer-2 allowance starts from it.
    pub(super) pose_half_insn: Option<(usize, u64)>,
}

impl Default for ControllerState {
    fn default() -> Self {
        Self::new()
    }
}

impl ControllerState {
    /// No history: the first slot's telemetry must be fresh for the UAVs to fly.
    pub fn new() -> Self {
        Self {
            last_slot: None,
            position_m: [Vec3::zeros(); UAVS],
            velocity_mps: [Vec3::zeros(); UAVS],
            uav_action_last: [[f32::NAN.to_bits(); ACT_UAV]; UAVS],
            blind_slots: [0; UAVS],
            other_m: [None; UAVS],
            pose_expected: None,
            pose_commanded: None,
            pose_starts: [Pose { center_m: Vec3::zeros(), rotation_rad: [0.0; 3] }; POSE_STARTS],
            pose_starts_n: 0,
            pose_command_kept_hypothesis: false,
            #[cfg(feature = "uav-presence")]
            active: crate::presence::ActiveUavs::ALL,
            #[cfg(feature = "structured-beam-head")]
            head_search: crate::head_search::HeadSearch::new(),
            #[cfg(feature = "uav-stations")]
            pose_capability: None,
            #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
            pose_plan: None,
            #[cfg(feature = "uav-stations")]
            stations: None,
            pose_half_insn: None,
        }
    }
    /// No history but the positioner's setpoint: `pose` is its last command (the scenario's
    /// rest pose at boot, or a setpoint kept across a restart). The first pose decision then
    /// holds the encoder to it as every later one holds it to the last command, so an encoder
    /// that is off from slot 0 is hedged against instead of trusted alone (F2,
    /// docs/campaigns.md). [`ControllerState::new`] trusts the first reading.
    pub fn with_pose_command(pose: Pose) -> Self {
        Self { pose_expected: Some(pose), pose_commanded: Some(pose), pose_starts: [pose; POSE_STARTS], pose_starts_n: 1, ..Self::new() }
    }
    /// [`ControllerState::with_pose_command`] at the scenario's rest pose, the state at boot,
    /// which also knows the rest pose's sensing capability (a site controller's pose sensing
    /// guard, [`crate::slot::guard_pose_sensing`], then computes one capability at its first decision
    /// instead of two; the decisions are the same).
    pub fn at_rest(s: &Scenario) -> Self {
        #[cfg(feature = "uav-stations")]
        {
            let capability = crate::slot::pose_sensing_capability(s, &s.rest_pose);
            Self { pose_capability: Some((s.rest_pose, capability)), stations: keyed_stations(s), ..Self::with_pose_command(s.rest_pose) }
        }
        #[cfg(not(feature = "uav-stations"))]
        Self::with_pose_command(s.rest_pose)
    }
    /// Plans the mission's poses ([`crate::pose_plan`]) for `ctrl`: when the mission is set,
    /// before its first slot (a few million instructions, outside every slot). A site
    /// controller's only (observation layout 4 and the structured head, whose closed form
    /// the plan scores with); without hover stations there is no plan either, and the 6DMA
    /// actor decides every pose.
    #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
    pub fn plan_mission<P: ForwardPass>(&mut self, s: &Scenario, ctrl: &Controller<'_, P>) {
        self.pose_plan = ctrl.plan_mission(s);
        self.stations = keyed_stations(s);
    }
    /// The mission's hover stations for `s`: the ones set with the mission when they were set
    /// for these fields of `s`, else assigned now (the same values either way).
    #[cfg(feature = "uav-stations")]
    pub(super) fn mission_stations(&self, s: &Scenario) -> Option<[Vec3; UAVS]> {
        match self.stations {
            Some((key, stations)) if key == crate::slot::mission_stations_key(s) => stations,
            _ => crate::slot::mission_stations(s),
        }
    }
    /// The mission's pose plan, while it holds (`None` once a decision left it).
    #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
    pub fn pose_plan(&self) -> Option<&crate::pose_plan::PosePlan> {
        self.pose_plan.as_ref()
    }
    /// The pose the controller expects the encoder to read: its last command, or the last
    /// pose it planned at.
    pub fn pose_expected(&self) -> Option<&Pose> {
        self.pose_expected.as_ref()
    }
    /// Where UAV `m` is if its disputed fix is a glitch ([`TelemetryStatus::Disputed`]).
    pub fn disputed_position_m(&self, m: usize) -> Option<Vec3> {
        self.other_m.get(m).copied().flatten()
    }
}

/// The mission's stations for `s` with the key of the fields they come from
/// (`ControllerState::stations`).
#[cfg(feature = "uav-stations")]
fn keyed_stations(s: &Scenario) -> Option<(u64, Option<[Vec3; UAVS]>)> {
    Some((crate::slot::mission_stations_key(s), crate::slot::mission_stations(s)))
}

/// Most poses the surface may be at when the encoder is unexplained ([`pose_hypotheses`]).
pub const POSE_HYPOTHESES: usize = 8;
/// Most poses kept from a hedged decision as where the next command was given from.
pub const POSE_STARTS: usize = 4;
