//! The controller's UART protocol (feature `wire`): what crosses the wire between the plant
//! (the host, or a board's sensor and actuator side) and the controller-only image.
//!
//! A frame is `version (u8) · seq (u32 LE) · postcard message · CRC-32 (LE, of the bytes
//! before it, [`crate::blob::crc32`])`, COBS-encoded and ended by one `0x00`. A reply echoes
//! the sequence number of the frame it answers. docs/integration.md has the exchange.
//!
//! Every refusal ([`WireError`]) is decided before the message's contents are used: a
//! refused frame gets a [`DeviceMessage::Refused`] reply, and the plant applies the safe
//! action (every UAV hovers, the positioner holds, no beam is transmitted).
//!
//! The message types mirror the controller's with every feature-dependent field present, so
//! host and device agree on the bytes whichever features each was built with.

use serde::{Deserialize, Serialize};

use crate::controller::{
    Controller, ControllerState, Csi, ForwardPass, InferenceStatus, InputReport, Layer2Decision, PoseDecision, STAGES, SlotHooks,
    SlotInput, UavFix, decide_layer2, decide_pose,
};
use crate::geometry::Pose;
use crate::presence::ActiveUavs;
use crate::scenario::{ACT_SIXDMA, OBS_SIXDMA, Scenario, UAVS};
use crate::slot::SixDmaCommand;

/// The protocol version in every frame: a frame of another version is refused.
pub const WIRE_VERSION: u8 = 4;
/// Largest decoded frame (header, message, CRC) either side accepts.
pub const FRAME_BYTES_MAX: usize = 1536;
/// Largest encoded frame, the `0x00` delimiter included: the receive buffer's size.
pub const ENCODED_BYTES_MAX: usize = cobs::max_encoding_length(FRAME_BYTES_MAX) + 1;
const HEADER_BYTES: usize = 5;
const CRC_BYTES: usize = 4;

/// Host → controller.
// No allocator to box the large variants in: one message at a time lives on the stack.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum HostMessage {
    /// A new mission: the controller validates it, resets its state and plans the mission's
    /// poses ([`crate::controller::ControllerState::plan_mission`]), outside every slot's budget.
    Mission(Scenario),
    /// One slot's inputs: the slot's compute starts when this frame has arrived.
    Slot(SlotInputFrame),
    /// A 6DMA slot, after the positioner moved: the encoder read again, and the CSI there.
    AfterMove(AfterMove),
    /// Asks for the image's [`StatusReport`] (outside the slots).
    Status,
}

/// Controller → host.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum DeviceMessage {
    /// Sent once at boot, before any frame is read.
    Ready(Ready),
    /// The mission frame's answer.
    MissionSet(MissionSet),
    /// A 6DMA slot's pose decision: the host moves the positioner, then sends
    /// [`HostMessage::AfterMove`].
    Pose(PoseReply),
    /// The slot's layer-2 decision and the slot's stage timings: the slot is over.
    Layer2(Layer2Reply),
    /// The frame was refused; nothing in it was acted on.
    Refused(Refusal),
    /// The answer to [`HostMessage::Status`].
    Status(StatusReport),
}

/// The image's own figures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct StatusReport {
    /// Bytes of stack used since boot (the painted stack's high-water mark).
    pub stack_bytes_peak: u32,
}

/// What the image is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Ready {
    /// [`WIRE_VERSION`] of the image.
    pub wire_version: u8,
    /// The forward pass is Q16.16 (else f32).
    pub fixed_point: bool,
    /// The embedded blobs were refused at boot: safe mode (no actors).
    pub safe_mode: bool,
    /// The PLL locked and the core runs at the part's clock (false under QEMU, which does not
    /// model the RCC: board.rs).
    pub pll_locked: bool,
    /// Ticks of the slot's budget timer (the compute budget).
    pub budget_timer_ticks: u32,
}

/// The answer to a mission frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct MissionSet {
    /// Core-clock ticks (SysTick) the mission's pose plan took.
    pub plan_ticks: u32,
    /// Decisions in the plan (0 without one).
    pub plan_decisions: u16,
}

/// [`SlotInput`] with every field present.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SlotInputFrame {
    /// Index k of the slot.
    pub slot: u32,
    /// The UAVs' telemetry.
    pub uav: [UavFix; UAVS],
    /// The encoder's pose.
    pub pose: Pose,
    /// The CSI estimate, when the device has one.
    pub csi: Option<Csi>,
    /// The UAVs in the system ([`ActiveUavs::bits`]).
    pub active: u8,
    /// Whether the plant applied the controller's last answer (false: its reply came too late
    /// and the plant applied its own safe action instead; the controller then takes back that
    /// slot's decisions, as if it had not seen the slot).
    pub previous_applied: bool,
}

/// A 6DMA slot's readings after the move.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AfterMove {
    /// The encoder's pose after the move.
    pub pose: Pose,
    /// The CSI at the new pose, when the device has one.
    pub csi: Option<Csi>,
}

/// [`PoseDecision`] with every field present.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseDecisionFrame {
    /// o_6DMA as the actor read it.
    pub observation: [f32; OBS_SIXDMA],
    /// The actor's proposal.
    pub action: [f32; ACT_SIXDMA],
    /// How the action was obtained.
    pub status: InferenceStatus,
    /// The shielded command for the positioner.
    pub command: SixDmaCommand,
    /// What the controller made of its inputs.
    pub input: InputReport,
    /// The command is the mission's pose plan's.
    pub planned: bool,
    /// The command keeps the encoder's pose.
    pub kept_pose: bool,
}

/// A 6DMA slot's first reply.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseReply {
    /// The decision.
    pub decision: PoseDecisionFrame,
}

/// The end of a slot.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Layer2Reply {
    /// The layer-2 decision.
    pub decision: Layer2Decision,
    /// Core-clock ticks (SysTick) per [`crate::controller::Stage::index`], both halves of the slot.
    pub stage_ticks: [u32; STAGES],
    /// The budget timer expired before the reply: the slot overran its compute budget.
    pub overrun: bool,
}

/// A refused frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Refusal {
    /// Why.
    pub error: WireError,
    /// The refused frame's sequence number (0 where it could not be read).
    pub seq: u32,
}

/// Why a frame was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum WireError {
    /// More than [`ENCODED_BYTES_MAX`] bytes before a delimiter (the bytes up to the next
    /// delimiter are dropped).
    Oversized,
    /// Not valid COBS.
    Cobs,
    /// Shorter than a header and a CRC.
    Truncated,
    /// The CRC does not match.
    Crc,
    /// Another protocol version.
    Version,
    /// The message does not decode, or bytes follow it.
    Decode,
    /// The sequence number repeats the last accepted one.
    Duplicate,
    /// The sequence number precedes the last accepted one (a late or replayed frame).
    OutOfOrder,
    /// A slot frame before any mission.
    NoMission,
    /// The mission's scenario is out of range ([`Scenario::validate`]), or one the controller
    /// cannot serve ([`Controller::check_mission`]: a site controller without the stations).
    BadScenario,
    /// A frame the exchange does not expect now (an after-move frame with no pose decision
    /// pending, a slot index not after the last one or ≥ K).
    Unexpected,
    /// The active set names a UAV the build does not have.
    BadActive,
    /// A reply the host could not read (host side only).
    BadReply,
}

impl WireError {
    /// One byte for a log or a trace.
    pub fn code(self) -> u8 {
        self as u8
    }
}

impl core::fmt::Display for WireError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            WireError::Oversized => "frame longer than the receive buffer",
            WireError::Cobs => "frame is not valid COBS",
            WireError::Truncated => "frame shorter than its header and CRC",
            WireError::Crc => "frame CRC mismatch",
            WireError::Version => "frame of another protocol version",
            WireError::Decode => "frame message does not decode",
            WireError::Duplicate => "frame sequence number repeats the last one",
            WireError::OutOfOrder => "frame sequence number goes back",
            WireError::NoMission => "slot frame before any mission",
            WireError::BadScenario => "mission scenario out of range",
            WireError::Unexpected => "frame out of the exchange's order",
            WireError::BadActive => "active set names a UAV the build does not have",
            WireError::BadReply => "reply does not decode",
        })
    }
}

impl SlotInputFrame {
    /// The frame of `input`.
    pub fn of(input: &SlotInput) -> Self {
        #[cfg(feature = "uav-presence")]
        let active = input.active.bits();
        #[cfg(not(feature = "uav-presence"))]
        let active = ActiveUavs::ALL.bits();
        SlotInputFrame { slot: input.slot as u32, uav: input.uav, pose: input.pose, csi: input.csi, active, previous_applied: true }
    }

    /// The controller's input, or [`WireError::BadActive`] for an active set beyond M (and,
    /// in a build without `uav-presence`, for any set but all M).
    pub fn input(&self) -> Result<SlotInput, WireError> {
        let active = ActiveUavs::from_bits(self.active).map_err(|_| WireError::BadActive)?;
        #[cfg(not(feature = "uav-presence"))]
        if active != ActiveUavs::ALL {
            return Err(WireError::BadActive);
        }
        #[cfg(not(feature = "uav-presence"))]
        let _ = active;
        Ok(SlotInput {
            slot: self.slot as usize,
            uav: self.uav,
            pose: self.pose,
            csi: self.csi,
            #[cfg(feature = "uav-presence")]
            active,
        })
    }
}

impl PoseDecisionFrame {
    /// The frame of `d`.
    pub fn of(d: &PoseDecision) -> Self {
        #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
        let (planned, kept_pose) = (d.planned, d.kept_pose);
        #[cfg(not(all(feature = "uav-stations", feature = "structured-beam-head")))]
        let (planned, kept_pose) = (false, false);
        PoseDecisionFrame {
            observation: d.observation,
            action: d.action,
            status: d.status,
            command: d.command,
            input: d.input,
            planned,
            kept_pose,
        }
    }

    /// The controller's decision.
    pub fn decision(&self) -> PoseDecision {
        PoseDecision {
            observation: self.observation,
            action: self.action,
            status: self.status,
            command: self.command,
            input: self.input,
            #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
            planned: self.planned,
            #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
            kept_pose: self.kept_pose,
        }
    }
}

/// Writes one frame of `message` with sequence number `seq` into `out` (COBS and the
/// delimiter included); returns its length, or `None` if `out` or [`FRAME_BYTES_MAX`] is
/// too small for it.
pub fn encode<T: Serialize>(seq: u32, message: &T, out: &mut [u8]) -> Option<usize> {
    let mut raw = [0u8; FRAME_BYTES_MAX];
    let n = raw_frame(seq, message, &mut raw)?;
    encode_raw(&raw[..n], out)
}

/// The frame before COBS: header, message, CRC; its length, or `None` if `out` is too small.
pub fn raw_frame<T: Serialize>(seq: u32, message: &T, out: &mut [u8]) -> Option<usize> {
    if out.len() < HEADER_BYTES + CRC_BYTES {
        return None;
    }
    out[0] = WIRE_VERSION;
    out[1..HEADER_BYTES].copy_from_slice(&seq.to_le_bytes());
    let end = out.len() - CRC_BYTES;
    let body = postcard::to_slice(message, &mut out[HEADER_BYTES..end]).ok()?.len();
    let crc_at = HEADER_BYTES + body;
    let crc = crate::blob::crc32(&out[..crc_at]);
    out[crc_at..crc_at + CRC_BYTES].copy_from_slice(&crc.to_le_bytes());
    Some(crc_at + CRC_BYTES)
}

/// COBS of `raw` and the delimiter, into `out`; the length, or `None` if `out` is too small.
pub fn encode_raw(raw: &[u8], out: &mut [u8]) -> Option<usize> {
    let n = cobs::try_encode(raw, out).ok()?;
    *out.get_mut(n)? = 0;
    Some(n + 1)
}

/// Reads one frame from `encoded`, the bytes between two delimiters (COBS, without the
/// `0x00`); decodes in place. Returns the sequence number and the message.
pub fn decode<'de, T: Deserialize<'de>>(encoded: &'de mut [u8]) -> Result<(u32, T), WireError> {
    if encoded.len() > ENCODED_BYTES_MAX {
        return Err(WireError::Oversized);
    }
    let n = cobs::decode_in_place(encoded).map_err(|_| WireError::Cobs)?;
    let raw: &'de [u8] = &encoded[..n];
    if raw.len() < HEADER_BYTES + CRC_BYTES {
        return Err(WireError::Truncated);
    }
    let crc_at = raw.len() - CRC_BYTES;
    let stored = u32::from_le_bytes([raw[crc_at], raw[crc_at + 1], raw[crc_at + 2], raw[crc_at + 3]]);
    if crate::blob::crc32(&raw[..crc_at]) != stored {
        return Err(WireError::Crc);
    }
    if raw[0] != WIRE_VERSION {
        return Err(WireError::Version);
    }
    let seq = u32::from_le_bytes([raw[1], raw[2], raw[3], raw[4]]);
    let (message, rest) = postcard::take_from_bytes::<T>(&raw[HEADER_BYTES..crc_at]).map_err(|_| WireError::Decode)?;
    if !rest.is_empty() {
        return Err(WireError::Decode);
    }
    Ok((seq, message))
}

/// Collects bytes as they arrive (one at a time from a UART) into frames.
pub struct FrameReader {
    buf: [u8; ENCODED_BYTES_MAX],
    len: usize,
    overflowed: bool,
}

impl Default for FrameReader {
    fn default() -> Self {
        Self::new()
    }
}

/// What one byte completed.
#[derive(Debug, PartialEq, Eq)]
pub enum Pushed {
    /// The frame is not complete.
    More,
    /// A frame of this many bytes is in [`FrameReader::frame`].
    Frame(usize),
    /// A frame overflowed the buffer and was dropped up to its delimiter.
    Oversized,
}

impl FrameReader {
    /// An empty reader.
    pub const fn new() -> Self {
        FrameReader { buf: [0; ENCODED_BYTES_MAX], len: 0, overflowed: false }
    }

    /// Takes one byte. An empty frame (two delimiters in a row) is skipped.
    pub fn push(&mut self, byte: u8) -> Pushed {
        if byte == 0 {
            let (len, overflowed) = (self.len, self.overflowed);
            self.len = 0;
            self.overflowed = false;
            return match (overflowed, len) {
                (true, _) => Pushed::Oversized,
                (false, 0) => Pushed::More,
                (false, n) => Pushed::Frame(n),
            };
        }
        if self.len == self.buf.len() {
            self.overflowed = true;
        } else if !self.overflowed {
            self.buf[self.len] = byte;
            self.len += 1;
        }
        Pushed::More
    }

    /// The bytes of the frame [`Pushed::Frame`] announced (valid until the next push).
    pub fn frame(&mut self, len: usize) -> &mut [u8] {
        &mut self.buf[..len.min(ENCODED_BYTES_MAX)]
    }
}

/// The receiver's rule for sequence numbers: each frame's must come after the last accepted
/// one (the first frame's may be anything). A gap is a lost frame, and the frame after it is
/// taken: the controller's state survives a skipped slot as it survives any missing input.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SeqCheck {
    last: Option<u32>,
}

impl SeqCheck {
    /// Whether `seq` comes after the last accepted one (within half the number range, so
    /// the count may wrap). A repeat is refused as a duplicate, an older one as out of order.
    pub fn accept(&mut self, seq: u32) -> Result<(), WireError> {
        let ahead = self.last.map_or(1, |last| seq.wrapping_sub(last));
        if ahead == 0 {
            Err(WireError::Duplicate)
        } else if ahead > u32::MAX / 2 {
            Err(WireError::OutOfOrder)
        } else {
            self.last = Some(seq);
            Ok(())
        }
    }
}

/// What the controller-only image's hardware gives the [`Responder`]: a stage clock and the
/// slot's budget timer. A host-side responder (tests, the fuzz target) uses [`NoClock`].
pub trait DeviceClock {
    /// Hooks that time one slot's stages.
    type Probe: SlotHooks;
    /// A probe for a new slot, every stage at zero.
    fn probe(&mut self) -> Self::Probe;
    /// The probe's ticks per [`crate::controller::Stage::index`].
    fn stage_ticks(probe: &Self::Probe) -> [u32; STAGES];
    /// A reading of the stage clock (ticks, counting up, wrapping).
    fn now(&mut self) -> u32;
    /// Starts the budget timer from zero: a slot frame has arrived.
    fn start_budget(&mut self);
    /// Pauses it (the slot waits on the positioner).
    fn pause_budget(&mut self);
    /// Resumes it.
    fn resume_budget(&mut self);
    /// Whether the budget ran out since it started.
    fn budget_expired(&mut self) -> bool;
    /// Bytes of stack used since boot.
    fn stack_bytes_peak(&mut self) -> u32;
}

/// A clock that counts nothing and a budget that never runs out.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoClock;

impl DeviceClock for NoClock {
    type Probe = crate::controller::NoHooks;
    fn probe(&mut self) -> Self::Probe {
        crate::controller::NoHooks
    }
    fn stage_ticks(_: &Self::Probe) -> [u32; STAGES] {
        [0; STAGES]
    }
    fn now(&mut self) -> u32 {
        0
    }
    fn start_budget(&mut self) {}
    fn pause_budget(&mut self) {}
    fn resume_budget(&mut self) {}
    fn budget_expired(&mut self) -> bool {
        false
    }
    fn stack_bytes_peak(&mut self) -> u32 {
        0
    }
}

/// A 6DMA slot between its pose decision and the after-move frame.
#[derive(Clone)]
struct Pending<H> {
    input: SlotInput,
    probe: H,
}

/// The controller's side of the exchange: frames in, replies out. Cloning it (with its
/// clock) copies the exchange's whole state, as a test or a fuzz target starts from one. It holds the mission, the
/// controller's state and the slot in progress; a refused frame changes none of them (its
/// sequence number aside: [`SeqCheck`]).
#[derive(Clone)]
pub struct Responder<'c, P: ForwardPass, C: DeviceClock> {
    ctrl: Option<&'c Controller<'c, P>>,
    /// The hardware's clocks.
    pub clock: C,
    mission: Option<(Scenario, ControllerState)>,
    pending: Option<Pending<C::Probe>>,
    last_slot: Option<usize>,
    seqs: SeqCheck,
    /// The controller's state before the last slot's decisions, for a plant that did not
    /// apply them.
    before_last: Option<ControllerState>,
}

impl<'c, P: ForwardPass, C: DeviceClock> Responder<'c, P, C> {
    /// A responder for `ctrl` (`None`: safe mode, the blobs were refused), before any mission.
    pub fn new(ctrl: Option<&'c Controller<'c, P>>, clock: C) -> Self {
        Responder { ctrl, clock, mission: None, pending: None, last_slot: None, seqs: SeqCheck::default(), before_last: None }
    }

    /// The controller's state in the current mission (`None` before the first).
    pub fn state(&self) -> Option<&ControllerState> {
        self.mission.as_ref().map(|(_, s)| s)
    }

    /// The reply to one received frame (its COBS bytes, without the delimiter; decoded in
    /// place) and the sequence number the reply carries.
    pub fn answer(&mut self, encoded: &mut [u8]) -> (u32, DeviceMessage) {
        match decode::<HostMessage>(encoded) {
            Err(error) => (0, DeviceMessage::Refused(Refusal { error, seq: 0 })),
            Ok((seq, message)) => match self.seqs.accept(seq).and_then(|()| self.handle(message)) {
                Ok(reply) => (seq, reply),
                Err(error) => (seq, DeviceMessage::Refused(Refusal { error, seq })),
            },
        }
    }

    fn handle(&mut self, message: HostMessage) -> Result<DeviceMessage, WireError> {
        match message {
            HostMessage::Mission(scenario) => {
                scenario.validate().map_err(|_| WireError::BadScenario)?;
                // A site controller plays with its blobs' stations when the mission has none.
                let scenario = match self.ctrl {
                    Some(c) => c.mission(&scenario).map_err(|_| WireError::BadScenario)?,
                    None => scenario,
                };
                #[allow(unused_mut)]
                let mut state = ControllerState::at_rest(&scenario);
                let t0 = self.clock.now();
                #[allow(unused_mut)]
                let mut plan_decisions = 0u16;
                #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
                if let Some(c) = self.ctrl {
                    state.plan_mission(&scenario, c);
                    plan_decisions = state.pose_plan().map_or(0, |p| p.len() as u16);
                }
                let plan_ticks = self.clock.now().wrapping_sub(t0);
                self.mission = Some((scenario, state));
                self.pending = None;
                self.last_slot = None;
                self.before_last = None;
                Ok(DeviceMessage::MissionSet(MissionSet { plan_ticks, plan_decisions }))
            }
            HostMessage::Slot(frame) => {
                let Some((scenario, state)) = &mut self.mission else { return Err(WireError::NoMission) };
                let input = frame.input()?;
                let in_order = self.last_slot.is_none_or(|last| input.slot > last);
                if input.slot >= scenario.slots || !in_order {
                    return Err(WireError::Unexpected);
                }
                // A later slot abandons a 6DMA slot still waiting for its after-move frame
                // (the plant gave up on its reply): its pose command stands as given, and
                // the next encoder reading tells the controller what the positioner did.
                self.pending = None;
                // The plant did not apply the last answer (it came too late: every UAV hovered,
                // the positioner held): the controller takes that slot's decisions back, and
                // meets this slot as one after a slot it did not see (the gap's gates, the
                // pose command before).
                if !frame.previous_applied
                    && let Some(before) = self.before_last
                {
                    *state = before;
                }
                self.before_last = Some(*state);
                self.clock.start_budget();
                self.last_slot = Some(input.slot);
                let mut probe = self.clock.probe();
                match decide_pose(self.ctrl, scenario, state, &input, &mut probe) {
                    Some(decision) => {
                        self.clock.pause_budget();
                        self.pending = Some(Pending { input, probe });
                        Ok(DeviceMessage::Pose(PoseReply { decision: PoseDecisionFrame::of(&decision) }))
                    }
                    None => {
                        let decision = decide_layer2(self.ctrl, scenario, state, &input, &mut probe);
                        let overrun = self.clock.budget_expired();
                        Ok(DeviceMessage::Layer2(Layer2Reply { decision, stage_ticks: C::stage_ticks(&probe), overrun }))
                    }
                }
            }
            HostMessage::AfterMove(after) => {
                let Some((scenario, state)) = &mut self.mission else { return Err(WireError::NoMission) };
                let Some(mut pending) = self.pending.take() else { return Err(WireError::Unexpected) };
                self.clock.resume_budget();
                pending.input.pose = after.pose;
                pending.input.csi = after.csi;
                let decision = decide_layer2(self.ctrl, scenario, state, &pending.input, &mut pending.probe);
                let overrun = self.clock.budget_expired();
                Ok(DeviceMessage::Layer2(Layer2Reply { decision, stage_ticks: C::stage_ticks(&pending.probe), overrun }))
            }
            HostMessage::Status => Ok(DeviceMessage::Status(StatusReport { stack_bytes_peak: self.clock.stack_bytes_peak() })),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::InferenceMode;
    use crate::scenario::Scenario;

    type SafeResponder = Responder<'static, InferenceMode, NoClock>;

    fn frame(seq: u32, m: &HostMessage) -> [u8; ENCODED_BYTES_MAX] {
        let mut out = [0u8; ENCODED_BYTES_MAX];
        encode(seq, m, &mut out).expect("fits");
        out
    }

    /// The frame's bytes without the delimiter (what `FrameReader` hands over).
    fn body(buf: &mut [u8; ENCODED_BYTES_MAX]) -> &mut [u8] {
        let n = buf.iter().position(|b| *b == 0).unwrap();
        &mut buf[..n]
    }

    fn slot_input(s: &Scenario, slot: u32) -> SlotInputFrame {
        SlotInputFrame {
            slot,
            uav: core::array::from_fn(|m| UavFix::fresh(s.uav_start_m[m])),
            pose: s.rest_pose,
            csi: None,
            active: ActiveUavs::ALL.bits(),
            previous_applied: true,
        }
    }

    #[test]
    fn every_message_round_trips_and_the_largest_fit() {
        let s = Scenario::paper_default();
        let messages = [HostMessage::Mission(s), HostMessage::Slot(slot_input(&s, 3)), HostMessage::Status];
        for (i, m) in messages.iter().enumerate() {
            let mut buf = frame(40 + i as u32, m);
            let (seq, back) = decode::<HostMessage>(body(&mut buf)).unwrap();
            assert_eq!((seq, &back), (40 + i as u32, m));
        }
        // A layer-2 reply with every float at its longest encoding (NaN included).
        let mut r = SafeResponder::new(None, NoClock);
        let mut mission = frame(1, &HostMessage::Mission(s));
        r.answer(body(&mut mission));
        let mut slot = frame(2, &HostMessage::Slot(slot_input(&s, 0)));
        let (_, reply) = r.answer(body(&mut slot));
        let DeviceMessage::Layer2(l2) = reply else { panic!("safe mode has no pose decision: {reply:?}") };
        let mut out = [0u8; ENCODED_BYTES_MAX];
        let n = encode(2, &DeviceMessage::Layer2(Layer2Reply { stage_ticks: [u32::MAX; STAGES], ..l2 }), &mut out).expect("fits");
        assert!(n < ENCODED_BYTES_MAX);
    }

    #[test]
    fn each_malformed_frame_is_refused_by_its_own_code() {
        let mut raw = [0u8; FRAME_BYTES_MAX];
        let n = raw_frame(7, &HostMessage::Status, &mut raw).unwrap();
        let check = |bytes: &[u8], want: WireError| {
            let mut enc = [0u8; ENCODED_BYTES_MAX];
            let m = encode_raw(bytes, &mut enc).unwrap();
            assert_eq!(decode::<HostMessage>(&mut enc[..m - 1]).unwrap_err(), want, "{bytes:02x?}");
        };
        check(&raw[..n - 1], WireError::Crc);
        check(&raw[..3], WireError::Truncated);
        let mut bad = raw;
        bad[0] ^= 0x80;
        check(&bad[..n], WireError::Crc);
        let crc = crate::blob::crc32(&bad[..n - 4]).to_le_bytes();
        bad[n - 4..n].copy_from_slice(&crc);
        check(&bad[..n], WireError::Version);
        let mut trailing = [0u8; 16];
        trailing[..n - 4].copy_from_slice(&raw[..n - 4]);
        trailing[n - 4] = 0x55;
        let crc = crate::blob::crc32(&trailing[..n - 3]).to_le_bytes();
        trailing[n - 3..n + 1].copy_from_slice(&crc);
        check(&trailing[..n + 1], WireError::Decode);
        assert_eq!(decode::<HostMessage>(&mut [0x05, 0x01]).unwrap_err(), WireError::Cobs);
        assert_eq!(decode::<HostMessage>(&mut [1u8; ENCODED_BYTES_MAX + 1]).unwrap_err(), WireError::Oversized);
    }

    #[test]
    fn the_reader_splits_frames_and_drops_an_oversized_one() {
        let mut reader = FrameReader::new();
        let mut a = frame(1, &HostMessage::Status);
        let n = a.iter().position(|b| *b == 0).unwrap() + 1;
        let mut got = None;
        for &b in &a[..n] {
            if let Pushed::Frame(len) = reader.push(b) {
                got = Some(decode::<HostMessage>(reader.frame(len)).unwrap());
            }
        }
        assert_eq!(got, Some((1, HostMessage::Status)));
        assert_eq!(reader.push(0), Pushed::More, "an empty frame is skipped");
        for _ in 0..ENCODED_BYTES_MAX + 3 {
            assert_eq!(reader.push(7), Pushed::More);
        }
        assert_eq!(reader.push(0), Pushed::Oversized);
        // The reader is clean after it.
        let len = body(&mut a).len();
        for &b in &a[..len] {
            assert_eq!(reader.push(b), Pushed::More);
        }
        assert_eq!(reader.push(0), Pushed::Frame(len));
    }

    #[test]
    fn sequence_numbers_refuse_repeats_and_old_frames_and_pass_a_gap() {
        let mut s = SeqCheck::default();
        assert_eq!(s.accept(10), Ok(()));
        assert_eq!(s.accept(11), Ok(()));
        assert_eq!(s.accept(11), Err(WireError::Duplicate));
        assert_eq!(s.accept(9), Err(WireError::OutOfOrder));
        assert_eq!(s.accept(14), Ok(()), "a lost frame: the next one is taken");
        assert_eq!(s.accept(12), Err(WireError::OutOfOrder));
        assert_eq!(s.accept(15), Ok(()));
        let mut w = SeqCheck::default();
        assert_eq!(w.accept(u32::MAX), Ok(()));
        assert_eq!(w.accept(0), Ok(()), "the count wraps");
    }

    #[test]
    fn a_refused_frame_changes_no_state() {
        let s = Scenario::paper_default();
        let mut r = SafeResponder::new(None, NoClock);
        let mut slot = frame(1, &HostMessage::Slot(slot_input(&s, 0)));
        assert_eq!(r.answer(body(&mut slot)), (1, DeviceMessage::Refused(Refusal { error: WireError::NoMission, seq: 1 })));
        let mut mission = frame(2, &HostMessage::Mission(s));
        assert!(matches!(r.answer(body(&mut mission)).1, DeviceMessage::MissionSet(_)));
        let before = *r.state().unwrap();
        let mut bad = s;
        bad.slots = 0;
        for (seq, m, want) in [
            (3, HostMessage::Mission(bad), WireError::BadScenario),
            (4, HostMessage::Slot(SlotInputFrame { active: 0x80, ..slot_input(&s, 0) }), WireError::BadActive),
            (5, HostMessage::Slot(slot_input(&s, s.slots as u32)), WireError::Unexpected),
            (6, HostMessage::AfterMove(AfterMove { pose: s.rest_pose, csi: None }), WireError::Unexpected),
        ] {
            let mut f = frame(seq, &m);
            assert_eq!(r.answer(body(&mut f)).1, DeviceMessage::Refused(Refusal { error: want, seq }));
            assert_eq!(r.state(), Some(&before));
        }
        let mut ok = frame(7, &HostMessage::Slot(slot_input(&s, 0)));
        assert!(matches!(r.answer(body(&mut ok)).1, DeviceMessage::Layer2(_)));
        let mut again = frame(8, &HostMessage::Slot(slot_input(&s, 0)));
        assert_eq!(r.answer(body(&mut again)).1, DeviceMessage::Refused(Refusal { error: WireError::Unexpected, seq: 8 }), "slot 0 twice");
    }
}
