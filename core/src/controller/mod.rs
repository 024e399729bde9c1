//! The controller as flashed: weight blobs → actors → one slot of Algorithm 1 → shield →
//! commands. It reads only what a device measures ([`SlotInput`]: the slot index, UAV
//! positions with their age, the encoder's pose, CSI when the device has it) and returns what
//! the actuators receive ([`SlotCommand`]); it never sees the plant. The simulated plant and
//! the slot trace live in `sim` and `env` (feature `sim`); docs/integration.md is the
//! integrator's guide, the firmware's main loop (firmware/src/main.rs) its example.
//!
//! One slot:
//! 1. if `k % T_r == 0`: [`Controller::decide_pose`]: o_6DMA → 6DMA actor →
//!    [`slot::shield_sixdma`] → a pose command;
//! 2. [`Controller::decide_layer2`], at the pose in force (the encoder read after the move):
//!    CSI (measured, or computed from the positions) → observations → the M UAV actors and
//!    the beam actor → [`slot::decode_and_shield`] → the sensing guard ([`guard_command_sensing`]).
//!
//! [`Controller::decide`] does both in one call, planning layer 2 at the commanded pose.
//! A refused observation (NaN or infinite) gives an all-NaN action, and so does an actor
//! whose output is not finite: the decoders map NaN to the shield's documented safe action
//! (hover, MRT at P_max/M, keep the pose). Missing or bad inputs have their own documented
//! responses ([`InputReport`]). Nothing here panics or allocates.

//! The files, bottom up (each imports only those above it):
//! - `actors`: [`Controller`]: blobs → checked actors, one forward pass per actor and pass;
//! - `input`: [`SlotInput`], [`InputReport`] and the measurement gates;
//! - `hooks`: [`Stage`], [`Tap`], [`SlotHooks`]: probes and fault taps;
//! - `state`: [`ControllerState`], carried from slot to slot;
//! - `telemetry`: each UAV's position for the slot (the telemetry gate, lost frames);
//! - `hypotheses`: [`pose_hypotheses`] when the encoder is unexplained;
//! - `pose`: [`decide_pose`], the 6DMA half;
//! - `layer2`: [`decide_layer2`], the layer-2 half, with the head search and the sensing guard;
//! - this file: [`decide`], both halves, and safe mode.

mod actors;
mod hooks;
mod hypotheses;
mod input;
mod layer2;
mod pose;
mod state;
mod telemetry;

pub use actors::*;
pub use hooks::*;
pub use hypotheses::*;
pub use input::*;
pub use layer2::*;
pub use pose::*;
pub use state::*;

use crate::scenario::Scenario;

pub use crate::mlp::InferenceMode;

/// Everything the actuators receive for one slot ([`Controller::decide`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlotCommand {
    /// The 6DMA decision, in slots with `k % T_r == 0`: `pose.command.pose` goes to the positioner.
    pub pose: Option<PoseDecision>,
    /// Beams (to the radio) and velocities (to the UAVs).
    pub layer2: Layer2Decision,
}

/// Both halves of a slot in one call ([`Controller::decide`]); layer 2 is planned at the
/// commanded pose, and a CSI estimate is dropped when the pose moves (it was measured at the
/// old pose).
pub fn decide<P: ForwardPass, H: SlotHooks>(
    ctrl: Option<&Controller<'_, P>>,
    s: &Scenario,
    state: &mut ControllerState,
    input: &SlotInput,
    hooks: &mut H,
) -> SlotCommand {
    let pose = decide_pose(ctrl, s, state, input, hooks);
    let layer2 = match &pose {
        Some(d) => {
            let moved = SlotInput { pose: d.command.pose, csi: None, ..*input };
            let mut layer2 = decide_layer2(ctrl, s, state, &moved, hooks);
            layer2.input.pose_mismatch |= d.input.pose_mismatch;
            layer2
        }
        None => decide_layer2(ctrl, s, state, input, hooks),
    };
    SlotCommand { pose, layer2 }
}

impl<P: ForwardPass> Controller<'_, P> {
    /// One slot: the 6DMA decision when due, then layer 2 planned at the commanded pose.
    /// For a positioner that may not reach its command within the slot, call
    /// [`Controller::decide_pose`], move, read the encoder, then [`Controller::decide_layer2`].
    pub fn decide<H: SlotHooks>(&self, scenario: &Scenario, state: &mut ControllerState, input: &SlotInput, hooks: &mut H) -> SlotCommand {
        decide(Some(self), scenario, state, input, hooks)
    }
    /// The 6DMA decision, in slots with `k % T_r == 0` (else `None`): o_6DMA from the
    /// positions, the 6DMA actor, the pose shield from the encoder's pose.
    pub fn decide_pose<H: SlotHooks>(
        &self,
        scenario: &Scenario,
        state: &mut ControllerState,
        input: &SlotInput,
        hooks: &mut H,
    ) -> Option<PoseDecision> {
        decide_pose(Some(self), scenario, state, input, hooks)
    }
    /// Beams and UAV velocities at the pose in force (`input.pose`: the encoder, read after
    /// any move): CSI, observations, the UAV and beam actors, the shield, the sensing guard.
    pub fn decide_layer2<H: SlotHooks>(
        &self,
        scenario: &Scenario,
        state: &mut ControllerState,
        input: &SlotInput,
        hooks: &mut H,
    ) -> Layer2Decision {
        decide_layer2(Some(self), scenario, state, input, hooks)
    }
}

/// Safe mode, for a device whose blobs were refused at boot: [`decide`] with no actors (no
/// pose commands; hover unless the destination rule flies a UAV home; MRT beams through the
/// sensing guard). Never panics; every hard constraint still holds.
pub fn decide_safe_mode<H: SlotHooks>(scenario: &Scenario, state: &mut ControllerState, input: &SlotInput, hooks: &mut H) -> SlotCommand {
    decide(None::<&Controller<'_, InferenceMode>>, scenario, state, input, hooks)
}
