//! What the controller reads each slot ([`SlotInput`]), what it made of it ([`InputReport`]),
//! and the gates that judge a measurement (CSI, telemetry, encoder tolerances).

use crate::C32;
use crate::geometry::{Pose, Vec3};
use crate::scenario::*;

/// One UAV's position as the device knows it (telemetry).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct UavFix {
    /// Position in metres, in the scenario's frame; NaN when the device has none.
    pub position_m: Vec3,
    /// Slots since the fix was taken: 0 when it was taken for this slot.
    pub age_slots: u32,
}

impl UavFix {
    /// A fix taken for this slot.
    pub fn fresh(position_m: Vec3) -> Self {
        Self { position_m, age_slots: 0 }
    }
}

/// Channel estimates in √W-normalised amplitude (the units of [`crate::channel`]), one row
/// per receiver: the UAVs, then the targets.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Csi {
    /// h_m, one row per UAV.
    pub uav: [[C32; ANTENNAS]; UAVS],
    /// h_j, one row per sensing target.
    pub target: [[C32; ANTENNAS]; TARGETS],
}

/// Everything the controller reads for one slot (docs/integration.md: units and rates).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlotInput {
    /// Index k of the slot, `0 ≤ k < K`.
    pub slot: usize,
    /// The UAVs' telemetry.
    pub uav: [UavFix; UAVS],
    /// The surface pose as the positioner's encoders read it.
    pub pose: Pose,
    /// The CSI, when the device has an estimate (else it is computed from the positions).
    pub csi: Option<Csi>,
    /// The UAVs in the system this slot ([`crate::presence`]): only they are served, shielded
    /// and observed; the others' fixes are ignored. A UAV that joins has no history: its
    /// first fix is taken as it is. Build the set with [`crate::presence::ActiveUavs::from_indices`], which
    /// refuses an index listed twice or `≥ M`.
    #[cfg(feature = "uav-presence")]
    pub active: crate::presence::ActiveUavs,
}

/// Where a UAV's position came from this slot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum TelemetryStatus {
    /// A finite fix of age 0.
    Fresh,
    /// No fresh fix: the last position the controller used, moved by the velocity it
    /// commanded (at most [`MAX_DEAD_RECKONING_SLOTS`] slots in a row).
    DeadReckoned,
    /// No fresh fix for longer, or no estimate of the controller's own: the UAV is commanded
    /// to hover, at its dead-reckoned position (or its fix, or its start point, in that order).
    Held,
    /// A fresh, finite fix farther from the controller's own estimate than the UAV could have
    /// flown since ([`telemetry_gate_m`]): refused, and the position dead-reckoned as for a
    /// missing fix (a blind slot; held after [`MAX_DEAD_RECKONING_SLOTS`]).
    Rejected,
    /// A fix accepted only because blind slots had widened the gate: beyond
    /// [`telemetry_gate_m`]`(0)` of the dead-reckoned estimate. Either the fix is a glitch
    /// (the UAV is where it was reckoned) or the UAV drifted while blind (the fix is right),
    /// and nothing tells them apart. The controller plans on the fix, keeps the reckoned
    /// position as the other hypothesis, and commands the UAV to hover, which is safe wherever
    /// it is; the other UAVs keep d_min from both positions and the surface keeps both in
    /// front. It ends when a fix lands within the fresh gate of the other hypothesis (the
    /// glitch is over: that fix is used) or in a slot that does not follow (F1,
    /// docs/campaigns.md).
    Disputed,
}

impl TelemetryStatus {
    /// One character in the trace: `.` fresh, `d` dead-reckoned, `h` held, `x` rejected,
    /// `?` disputed.
    pub fn code(self) -> char {
        match self {
            TelemetryStatus::Fresh => '.',
            TelemetryStatus::DeadReckoned => 'd',
            TelemetryStatus::Held => 'h',
            TelemetryStatus::Rejected => 'x',
            TelemetryStatus::Disputed => '?',
        }
    }
}

/// Where the slot's CSI came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum CsiSource {
    /// Computed from the positions and the pose (the device had no estimate).
    Computed,
    /// The device's estimate, every entry finite.
    Measured,
    /// The device's estimate with `rows` rows refused (a NaN or infinite entry, or a power
    /// beyond [`CSI_GATE_DB`] of the computed row's): those rows computed from the positions
    /// instead.
    Repaired {
        /// Rows replaced (UAVs and targets together).
        rows: u8,
    },
}

/// What the controller made of its inputs: telemetry per UAV, the CSI, the encoder.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct InputReport {
    /// Per UAV, where its position came from.
    pub telemetry: [TelemetryStatus; UAVS],
    /// Where the CSI came from.
    pub csi: CsiSource,
    /// The encoder's pose disagreed with the last pose command (by more than
    /// [`POSE_TOLERANCE_M`] or [`POSE_TOLERANCE_RAD`]): the controller plans at the encoder's
    /// pose, and a pose command must be admissible from both ([`slot::hedge_pose`]).
    pub pose_mismatch: bool,
}

impl InputReport {
    /// Fresh telemetry, computed CSI, the encoder as commanded: what the golden traces have.
    pub fn is_plain(&self) -> bool {
        self.telemetry.iter().all(|t| *t == TelemetryStatus::Fresh) && self.csi == CsiSource::Computed && !self.pose_mismatch
    }
}

/// How far a measured CSI row's power may lie from the row the controller computes from the
/// positions and the pose (dB, either way): a factor of 100, room for fading and model error,
/// while a scale or gain glitch (an AGC error, a wrong unit) is caught.
pub const CSI_GATE_DB: f32 = 20.0;

/// Whether a measured CSI row may replace the computed one: every entry finite, and its power
/// within [`CSI_GATE_DB`] of the computed row's (compared as a ratio of squared norms, no log).
pub fn csi_row_plausible(measured: &[C32; ANTENNAS], computed: &[C32; ANTENNAS]) -> bool {
    if !measured.iter().all(|z| z.re.is_finite() && z.im.is_finite()) {
        return false;
    }
    let power = |row: &[C32; ANTENNAS]| row.iter().map(|z| z.norm_sqr()).sum::<f32>();
    let (pm, pc) = (power(measured), power(computed));
    // 10^(20/10) = 100. A computed row of power 0 (or not finite) cannot judge: accepted.
    const RATIO: f32 = 100.0;
    const _: () = assert!(CSI_GATE_DB == 20.0, "RATIO is 10^(CSI_GATE_DB / 10)");
    !(pc > 0.0 && pc.is_finite()) || (pm <= RATIO * pc && pc <= RATIO * pm)
}

/// Slots in a row a UAV may fly on dead reckoning before it is held (commanded to hover).
pub const MAX_DEAD_RECKONING_SLOTS: u32 = 4;
/// Fix noise the telemetry gate allows on top of the flight distance (m): GNSS-class error.
pub const TELEMETRY_GATE_MARGIN_M: f32 = 5.0;

/// The telemetry gate (m): how far a fresh fix may lie from the controller's estimate of the
/// UAV, `2·(1 + blind_slots)·v_max·Δt + TELEMETRY_GATE_MARGIN_M`. After `b` blind slots the
/// last fix is `b + 1` slots old, and both the UAV and the estimate are within
/// `(b + 1)·v_max·Δt` of it, so a fix of a UAV within its speed limit is never refused; one
/// beyond the gate is a glitch (a jump, a frame error), not a flight.
pub fn telemetry_gate_m(limits: &crate::constraints::Limits, blind_slots: u32) -> f32 {
    2.0 * (1 + blind_slots) as f32 * limits.uav_speed_mps_max * limits.slot_s + TELEMETRY_GATE_MARGIN_M
}
/// Largest disagreement of the encoder's centre with the last pose command, per axis (m).
pub const POSE_TOLERANCE_M: f32 = 1e-3;
/// Largest disagreement of the encoder's rotation with the last pose command, per axis (rad).
pub const POSE_TOLERANCE_RAD: f32 = 1e-3;
