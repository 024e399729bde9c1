//! Probes and fault taps around a slot: the stages a probe can time ([`Stage`]) and where a
//! test may change what flows between the plant and the agents ([`Tap`]). Decides nothing.

use crate::C32;
use crate::geometry::Pose;
use crate::scenario::*;
use crate::slot::{Layer2Action, Observation};

use super::actors::InferenceStatus;
use super::input::SlotInput;

/// The parts of a slot that a probe can time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// o_6DMA from the measured positions.
    SixDmaObserve,
    /// The 6DMA actor's forward pass.
    SixDmaAgent,
    /// The 6DMA proposal through [`slot::shield_sixdma`].
    SixDmaShield,
    /// The positioner moves: plant side (the simulation's `Env::act_sixdma_commanded`).
    SixDmaApply,
    /// Layer-2 observations: positions, the CSI (measured or computed), [`slot::encode_observation`].
    Observe,
    /// UAV agent `m`'s forward pass.
    UavAgent(u8),
    /// The beam actor's forward pass (and a structured head's beams).
    BeamAgent,
    /// Beams and velocities through the shield ([`slot::decode_and_shield`], the sensing guard).
    Shield,
    /// The simulation's own audit of the commands (`sim::check_commanded`), not flight code.
    Check,
    /// The plant applies the commands (the simulation's `Env::step_commanded`).
    Plant,
}

/// Number of distinct [`Stage::index`] values.
pub const STAGES: usize = 9 + UAVS;

impl Stage {
    /// Dense index in `0..STAGES`, for per-stage tables.
    pub const fn index(self) -> usize {
        match self {
            Stage::SixDmaObserve => 0,
            Stage::SixDmaAgent => 1,
            Stage::SixDmaShield => 2,
            Stage::SixDmaApply => 3,
            Stage::Observe => 4,
            Stage::UavAgent(m) => 5 + if (m as usize) < UAVS { m as usize } else { UAVS - 1 },
            Stage::BeamAgent => 5 + UAVS,
            Stage::Shield => 6 + UAVS,
            Stage::Check => 7 + UAVS,
            Stage::Plant => 8 + UAVS,
        }
    }

    /// Every stage, in [`Stage::index`] order.
    pub const fn all() -> [Stage; STAGES] {
        let mut all = [Stage::Plant; STAGES];
        let mut i = 0;
        while i < STAGES {
            all[i] = match i {
                0 => Stage::SixDmaObserve,
                1 => Stage::SixDmaAgent,
                2 => Stage::SixDmaShield,
                3 => Stage::SixDmaApply,
                4 => Stage::Observe,
                i if i < 5 + UAVS => Stage::UavAgent((i - 5) as u8),
                i if i == 5 + UAVS => Stage::BeamAgent,
                i if i == 6 + UAVS => Stage::Shield,
                i if i == 7 + UAVS => Stage::Check,
                _ => Stage::Plant,
            };
            i += 1;
        }
        all
    }

    /// Whether the stage runs on the controller (observations, agents and shields), not the
    /// plant or audit: what the slot budget covers.
    pub fn is_controller(self) -> bool {
        matches!(
            self,
            Stage::SixDmaObserve
                | Stage::SixDmaAgent
                | Stage::SixDmaShield
                | Stage::Observe
                | Stage::UavAgent(_)
                | Stage::BeamAgent
                | Stage::Shield
        )
    }

    /// Snake-case name, as the cost reports write it.
    pub fn name(self) -> &'static str {
        match self {
            Stage::SixDmaObserve => "sixdma_observe",
            Stage::SixDmaAgent => "sixdma_agent",
            Stage::SixDmaShield => "sixdma_shield",
            Stage::SixDmaApply => "sixdma_apply",
            Stage::Observe => "observe",
            Stage::UavAgent(0) => "uav0_agent",
            Stage::UavAgent(1) => "uav1_agent",
            Stage::UavAgent(2) => "uav2_agent",
            Stage::UavAgent(3) => "uav3_agent",
            Stage::UavAgent(_) => "uav_agent",
            Stage::BeamAgent => "beam_agent",
            Stage::Shield => "shield",
            Stage::Check => "check",
            Stage::Plant => "plant",
        }
    }
}

// The per-stage tables are tied to the sizes: `Stage::all` lists each index of `0..STAGES`
// once, in order (so `[_; STAGES]` tables indexed by `Stage::index` have no hole and no
// collision), and `Stage::name` has a name of its own for each UAV agent only up to four.
const _: () = {
    let all = Stage::all();
    let mut i = 0;
    while i < STAGES {
        assert!(all[i].index() == i, "Stage::all must be in Stage::index order");
        i += 1;
    }
    assert!(Stage::Plant.index() + 1 == STAGES, "STAGES must count every Stage::index");
    assert!(UAVS >= 1 && UAVS <= 4, "Stage::name names uav0_agent … uav3_agent: extend it for more UAVs");
};

/// Where a test may change what flows between the plant and the agents (fault injection).
pub enum Tap<'r> {
    /// What the device measured for the slot, before the controller reads it (the simulation
    /// assembles it from the plant): where telemetry, encoder and CSI faults enter. A 6DMA slot
    /// has two: before the 6DMA decision, and after the move (the encoder read again, the CSI).
    Input(&'r mut SlotInput),
    /// The pose the positioner actually reaches for a 6DMA command (plant side): where a stuck
    /// or slipping actuator enters.
    Actuator(&'r mut Pose),
    /// The slot's CSI as the controller obtains it (UAVs, targets), before the observation,
    /// the beam shield and the sensing guard use it: where channel-estimation errors enter.
    Channels(&'r mut [[C32; ANTENNAS]; UAVS], &'r mut [[C32; ANTENNAS]; TARGETS]),
    /// o_6DMA, before the 6DMA actor reads it.
    SixDmaObservation(&'r mut [f32; OBS_SIXDMA]),
    /// The 6DMA actor's output, before the shield.
    SixDmaAction(&'r mut [f32; ACT_SIXDMA]),
    /// The layer-2 observations, before the actors read them.
    Observation(&'r mut Observation),
    /// The layer-2 actors' outputs, before the shield.
    Layer2Action(&'r mut Layer2Action),
}

/// Probes and fault injection around a slot; every method defaults to nothing. Timing
/// probes only observe: no decision of the slot depends on them.
pub trait SlotHooks {
    /// Called as `stage` starts.
    fn enter(&mut self, _stage: Stage) {}
    /// Called as `stage` ends.
    fn exit(&mut self, _stage: Stage) {}
    /// May change what flows at `tap` in slot `slot`.
    fn tap(&mut self, _slot: usize, _tap: Tap<'_>) {}
    /// Whether the simulated device has a CSI estimate in slot `slot` (default: no, the
    /// controller computes the CSI from the positions).
    fn csi_measured(&mut self, _slot: usize) -> bool {
        false
    }
}

/// No probes, no faults.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoHooks;
impl SlotHooks for NoHooks {}

/// A tap may have replaced a finite output with NaN: say so.
pub(super) fn status_after_tap(status: InferenceStatus, action: &[f32]) -> InferenceStatus {
    if status == InferenceStatus::Ok && !action.iter().all(|x| x.is_finite()) { InferenceStatus::NonFiniteOutput } else { status }
}
