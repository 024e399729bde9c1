//! Hardware in the loop: the plant and the fault injector here, the controller on a device
//! (the controller-only image under QEMU, or a board), the two talking in frames
//! ([`sixdma_core::wire`]) over a byte link, as over the part's UART.
//!
//! [`run`] plays the slots exactly as [`crate::scheduler::run`] does (the same measurements,
//! taps, positioner and audit, in the same order), with each decision made by the device,
//! so the two traces must be the same bit for bit. A [`Loopback`] link runs the device's
//! [`Responder`] in this process: the protocol, tested without QEMU.

use std::collections::VecDeque;
use std::io::{Read, Write};
use std::path::Path;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::Duration;

use sixdma_core::controller::{Controller, ControllerState, ForwardPass, Layer2Decision, STAGES, SlotHooks, Tap, sixdma_due};
use sixdma_core::env::Env;
use sixdma_core::sim::{RunSummary, TraceWriter, finish_slot, measure, move_positioner};
use sixdma_core::wire::{
    self, AfterMove, DeviceMessage, ENCODED_BYTES_MAX, FrameReader, HostMessage, Layer2Reply, NoClock, Pushed, Ready, Responder,
    SlotInputFrame, WireError,
};

use crate::cost::SlotCost;
use crate::faults::{FaultKind, FaultPlan, InjectedCounts};
use crate::scheduler::SimConfig;

/// A byte link to the device.
pub trait Link {
    /// Sends `bytes`.
    fn send(&mut self, bytes: &[u8]) -> Result<(), String>;
    /// The next byte from the device.
    fn recv(&mut self) -> Result<u8, String>;
}

/// The controller-only image under QEMU's netduinoplus2 (STM32F405), its USART1 on QEMU's
/// stdio chardev. The process is killed when the link is dropped.
pub struct QemuLink {
    child: Child,
    stdin: ChildStdin,
    rx: Receiver<Vec<u8>>,
    pending: VecDeque<u8>,
    timeout: Duration,
}

impl QemuLink {
    /// Starts `qemu-system-arm -machine netduinoplus2 -icount shift=0` on `elf`; a reply that
    /// takes longer than `timeout` (wall time) fails the run.
    pub fn spawn(elf: &Path, timeout: Duration) -> Result<QemuLink, String> {
        let mut child = Command::new("qemu-system-arm")
            .args(["-machine", "netduinoplus2", "-display", "none", "-monitor", "none", "-icount", "shift=0"])
            .args(["-chardev", "stdio,id=uart1,signal=off", "-serial", "chardev:uart1"])
            .arg("-kernel")
            .arg(elf)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| format!("cannot start qemu-system-arm: {e} (Debian: apt-get install qemu-system-arm)"))?;
        let stdin = child.stdin.take().ok_or("qemu: no stdin")?;
        let mut stdout = child.stdout.take().ok_or("qemu: no stdout")?;
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while let Ok(n) = stdout.read(&mut buf) {
                if n == 0 || tx.send(buf[..n].to_vec()).is_err() {
                    break;
                }
            }
        });
        Ok(QemuLink { child, stdin, rx, pending: VecDeque::new(), timeout })
    }
}

impl Drop for QemuLink {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Link for QemuLink {
    fn send(&mut self, bytes: &[u8]) -> Result<(), String> {
        self.stdin.write_all(bytes).and_then(|()| self.stdin.flush()).map_err(|e| format!("qemu: write: {e}"))
    }
    fn recv(&mut self) -> Result<u8, String> {
        loop {
            if let Some(b) = self.pending.pop_front() {
                return Ok(b);
            }
            match self.rx.recv_timeout(self.timeout) {
                Ok(chunk) => self.pending.extend(chunk),
                Err(RecvTimeoutError::Timeout) => return Err(format!("qemu: no reply within {} s", self.timeout.as_secs())),
                Err(RecvTimeoutError::Disconnected) => return Err("qemu exited".into()),
            }
        }
    }
}

/// The device's [`Responder`] in this process, behind the same frames.
pub struct Loopback<'c, P: ForwardPass> {
    responder: Responder<'c, P, NoClock>,
    reader: FrameReader,
    out: VecDeque<u8>,
}

impl<'c, P: ForwardPass> Loopback<'c, P> {
    /// A device running `ctrl` (`None`: safe mode), which has sent its Ready frame.
    pub fn new(ctrl: Option<&'c Controller<'c, P>>, fixed_point: bool) -> Self {
        let mut link = Loopback { responder: Responder::new(ctrl, NoClock), reader: FrameReader::new(), out: VecDeque::new() };
        let ready =
            Ready { wire_version: wire::WIRE_VERSION, fixed_point, safe_mode: ctrl.is_none(), pll_locked: false, budget_timer_ticks: 0 };
        link.reply(0, &DeviceMessage::Ready(ready));
        link
    }

    fn reply(&mut self, seq: u32, message: &DeviceMessage) {
        let mut buf = [0u8; ENCODED_BYTES_MAX];
        let n = wire::encode(seq, message, &mut buf).expect("every device message fits a frame");
        self.out.extend(&buf[..n]);
    }

    /// The controller's state (what a refused frame must leave alone).
    pub fn state(&self) -> Option<&ControllerState> {
        self.responder.state()
    }
}

impl<P: ForwardPass> Link for Loopback<'_, P> {
    fn send(&mut self, bytes: &[u8]) -> Result<(), String> {
        for &b in bytes {
            let (seq, reply) = match self.reader.push(b) {
                Pushed::More => continue,
                Pushed::Oversized => (0, DeviceMessage::Refused(wire::Refusal { error: WireError::Oversized, seq: 0 })),
                Pushed::Frame(len) => self.responder.answer(self.reader.frame(len)),
            };
            self.reply(seq, &reply);
        }
        Ok(())
    }
    fn recv(&mut self) -> Result<u8, String> {
        self.out.pop_front().ok_or_else(|| "loopback: no reply".to_string())
    }
}

/// The host's end of the link: numbered requests, their replies.
pub struct Device<L: Link> {
    /// The byte link.
    pub link: L,
    /// The last sequence number sent (a lost frame takes one too).
    pub seq: u32,
    reader: FrameReader,
    /// What the device said at boot.
    pub ready: Ready,
    /// Bytes sent and received, frames included.
    pub bytes_sent: u64,
    /// See `bytes_sent`.
    pub bytes_received: u64,
    /// The longest frame each way (encoded, with its delimiter).
    pub frame_bytes_max: (usize, usize),
    last_frame: Vec<u8>,
}

impl<L: Link> Device<L> {
    /// Waits for the device's Ready frame.
    pub fn connect(link: L) -> Result<Self, String> {
        let mut d = Device {
            link,
            seq: 0,
            reader: FrameReader::new(),
            ready: Ready { wire_version: 0, fixed_point: false, safe_mode: true, pll_locked: false, budget_timer_ticks: 0 },
            bytes_sent: 0,
            bytes_received: 0,
            frame_bytes_max: (0, 0),
            last_frame: Vec::new(),
        };
        match d.receive()? {
            (_, DeviceMessage::Ready(r)) if r.wire_version == wire::WIRE_VERSION => d.ready = r,
            (_, DeviceMessage::Ready(r)) => {
                return Err(format!("device speaks wire version {}, the host {}", r.wire_version, wire::WIRE_VERSION));
            }
            (_, other) => return Err(format!("device: expected Ready at boot, got {other:?}")),
        }
        Ok(d)
    }

    fn receive(&mut self) -> Result<(u32, DeviceMessage), String> {
        let mut n = 0usize;
        loop {
            let b = self.link.recv()?;
            n += 1;
            match self.reader.push(b) {
                Pushed::More => {}
                Pushed::Oversized => return Err("device: oversized reply".into()),
                Pushed::Frame(len) => {
                    self.bytes_received += n as u64;
                    self.frame_bytes_max.1 = self.frame_bytes_max.1.max(n);
                    return wire::decode::<DeviceMessage>(self.reader.frame(len)).map_err(|e| format!("device reply: {e}"));
                }
            }
        }
    }

    /// Sends raw bytes (a test's malformed frame) and returns the reply.
    pub fn send_raw(&mut self, bytes: &[u8]) -> Result<(u32, DeviceMessage), String> {
        self.link.send(bytes)?;
        self.receive()
    }

    /// Sends the last request's frame again, as it was; the reply.
    pub fn resend(&mut self) -> Result<DeviceMessage, String> {
        let frame = self.last_frame.clone();
        self.bytes_sent += frame.len() as u64;
        self.send_raw(&frame).map(|(_, reply)| reply)
    }

    /// The next sequence number [`Device::request`] will use.
    pub fn next_seq(&self) -> u32 {
        self.seq.wrapping_add(1)
    }

    /// Sends `message` with the next sequence number; the reply, which must echo it.
    pub fn request(&mut self, message: &HostMessage) -> Result<DeviceMessage, String> {
        self.seq = self.seq.wrapping_add(1);
        let mut buf = [0u8; ENCODED_BYTES_MAX];
        let n = wire::encode(self.seq, message, &mut buf).ok_or("host: message too large for a frame")?;
        self.bytes_sent += n as u64;
        self.frame_bytes_max.0 = self.frame_bytes_max.0.max(n);
        self.link.send(&buf[..n])?;
        self.last_frame = buf[..n].to_vec();
        let (seq, reply) = self.receive()?;
        if seq != self.seq {
            return Err(format!("device replied to frame {seq}, expected {}", self.seq));
        }
        Ok(reply)
    }
}

/// The fault plan's taps, on the host's side of the link.
struct PlantHooks<'p>(&'p mut FaultPlan);

impl SlotHooks for PlantHooks<'_> {
    fn tap(&mut self, slot: usize, mut tap: Tap<'_>) {
        self.0.tap(slot, &mut tap);
    }
    fn csi_measured(&mut self, _slot: usize) -> bool {
        self.0.csi_measured()
    }
}

/// What a link fault does to one slot's frame (host → device).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinkFaultKind {
    /// The slot frame is lost: the device never sees it, the plant applies the safe action,
    /// and the device sees a gap in the sequence numbers next slot.
    Drop,
    /// The device's reply comes after the slot's deadline: the plant has applied the safe
    /// action, and the device's decision (a pose command included) never reached the
    /// actuators.
    Late,
    /// The slot frame arrives twice: the second copy is refused as a duplicate.
    Duplicate,
}

/// A link fault at slot `slot` of every episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LinkFault {
    pub kind: LinkFaultKind,
    pub slot: usize,
}

impl std::fmt::Display for LinkFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let kind = match self.kind {
            LinkFaultKind::Drop => "drop",
            LinkFaultKind::Late => "late",
            LinkFaultKind::Duplicate => "duplicate",
        };
        write!(f, "{kind}@{}", self.slot)
    }
}

impl LinkFault {
    /// `drop@K`, `late@K` or `duplicate@K`.
    pub fn parse(s: &str) -> Result<LinkFault, String> {
        let (kind, slot) = s.split_once('@').ok_or_else(|| format!("link fault `{s}`: expected drop@K, late@K or duplicate@K"))?;
        let slot = slot.parse().map_err(|_| format!("link fault `{s}`: K must be a slot index"))?;
        let kind = match kind {
            "drop" => LinkFaultKind::Drop,
            "late" => LinkFaultKind::Late,
            "duplicate" => LinkFaultKind::Duplicate,
            other => return Err(format!("link fault `{other}`: expected drop, late or duplicate")),
        };
        Ok(LinkFault { kind, slot })
    }
}

/// The plant's own safe action for a slot without the controller's answer: every UAV hovers,
/// the positioner holds (no pose command), nothing is transmitted.
pub fn plant_safe_action(input: &sixdma_core::controller::SlotInput) -> Layer2Decision {
    use sixdma_core::controller::{CsiSource, InferenceStatus, InputReport, TelemetryStatus};
    use sixdma_core::scenario::{ACT_BEAM, ACT_UAV, ANTENNAS, OBS_BEAM, OBS_UAV, UAVS};
    use sixdma_core::slot::{Layer2Action, Layer2Command, Observation};
    Layer2Decision {
        positions_m: input.uav.map(|f| f.position_m),
        observation: Observation { uav: [[0.0; OBS_UAV]; UAVS], beam: [0.0; OBS_BEAM] },
        action: Layer2Action { uav: [[f32::NAN; ACT_UAV]; UAVS], beam: [f32::NAN; ACT_BEAM] },
        status_uav: [InferenceStatus::Unavailable; UAVS],
        status_beam: InferenceStatus::Unavailable,
        command: Layer2Command {
            beams: [[sixdma_core::C32::new(0.0, 0.0); ANTENNAS]; UAVS],
            velocity_mps: [sixdma_core::Vec3::zeros(); UAVS],
            shield_beam: sixdma_core::shield::ShieldReport(0),
            shield_uav: sixdma_core::shield::ShieldReport(0),
            collision_proposed: [false; UAVS],
            spacing_rounds: 0,
        },
        input: InputReport { telemetry: [TelemetryStatus::Fresh; UAVS], csi: CsiSource::Computed, pose_mismatch: false },
        search: sixdma_core::cost::SearchRun::default(),
    }
}

/// One slot the device answered.
#[derive(Clone, Copy, Debug)]
pub struct HilSlot {
    pub episode: u32,
    /// Index k of the slot.
    pub slot: u32,
    /// The device's SysTick ticks per [`sixdma_core::controller::Stage::index`].
    pub stage_ticks: [u32; STAGES],
    /// The cost model's price of the slot's record.
    pub cost: SlotCost,
    /// What the head search ran (the allowance's verdict).
    pub search: sixdma_core::cost::SearchRun,
}

/// What a HIL run produced.
#[derive(Clone, Debug, Default)]
pub struct HilResult {
    /// Every episode's trace (header … end), as the scheduler writes it.
    pub trace: String,
    /// Each episode's trace hash.
    pub episode_hashes: Vec<u64>,
    pub summary: RunSummary,
    /// Every slot the device answered.
    pub slots: Vec<HilSlot>,
    /// Slots whose budget timer ran out on the device.
    pub overruns: u32,
    /// The mission plans' ticks, per episode with a plan.
    pub plan_ticks: Vec<u32>,
    /// Slots whose frame a link fault hit.
    pub link_faults: u32,
    /// The plant's own counters, summed over episodes (the audit's cross-check).
    pub env_hard_violations: u32,
    pub env_destination_misses: u32,
    pub injected: InjectedCounts,
}

fn expect_layer2(reply: DeviceMessage) -> Result<Layer2Reply, String> {
    match reply {
        DeviceMessage::Layer2(l) => Ok(l),
        other => Err(format!("device: expected a layer-2 reply, got {other:?}")),
    }
}

/// Plays `config` with the device deciding every slot; `host` is the same controller on the
/// host (the trace's header and the cost model read it), `None` where the device is in safe
/// mode. A `bad-blob` fault cannot be injected over the link (the blobs are in the image).
pub fn run<L: Link, P: ForwardPass>(
    device: &mut Device<L>,
    host: Option<&Controller<'_, P>>,
    config: &SimConfig,
) -> Result<HilResult, String> {
    run_with_link_faults(device, host, config, &[])
}

/// [`run`] with `link` faults on the slot frames ([`LinkFault`]): a slot whose frame is lost
/// or whose reply is late gets the plant's safe action ([`plant_safe_action`]).
pub fn run_with_link_faults<L: Link, P: ForwardPass>(
    device: &mut Device<L>,
    host: Option<&Controller<'_, P>>,
    config: &SimConfig,
    link: &[LinkFault],
) -> Result<HilResult, String> {
    if config.fault_kinds.contains(&FaultKind::BadBlob) || config.fault_schedule.iter().any(|f| f.kind == FaultKind::BadBlob) {
        return Err("a bad-blob fault is the image's own blobs: build the image with a corrupt blob instead".into());
    }
    if !config.faults.is_empty() {
        return Err("NaN taps inside the controller cannot cross the link".into());
    }
    if device.ready.safe_mode != host.is_none() {
        return Err(format!(
            "the device is {}in safe mode, the host {}",
            if device.ready.safe_mode { "" } else { "not " },
            if host.is_none() { "is" } else { "is not" }
        ));
    }
    let scheme = host.map(|c| c.scheme()).unwrap_or(sixdma_core::blob::Scheme::Fpa);
    let mut env = Env::new(config.scenario, scheme).map_err(|e| format!("invalid scenario: {}: {}", e.key, e.reason))?;
    let mut result = HilResult::default();
    for episode in 0..config.episodes {
        let seed = config.seed.wrapping_add(episode as u64);
        env.reset(seed);
        let mut writer = TraceWriter::new(String::new());
        let _ = match host {
            Some(c) => writer.header(c, seed),
            None => writer.header_safe_mode(seed),
        };
        match device.request(&HostMessage::Mission(config.scenario))? {
            DeviceMessage::MissionSet(m) if m.plan_decisions > 0 => result.plan_ticks.push(m.plan_ticks),
            DeviceMessage::MissionSet(_) => {}
            other => return Err(format!("device refused the mission: {other:?}")),
        }
        let mut summary = RunSummary::default();
        let mut plan = FaultPlan::new(&config.fault_kinds, config.fault_seed, seed, &config.scenario);
        plan.extend(&config.fault_schedule, &config.scenario);
        // Whether the plant applied the device's last answer (a late one it did not).
        let mut previous_applied = true;
        while !env.done() {
            let mut hooks = PlantHooks(&mut plan);
            let slot = env.slot();
            let previous = *env.pose();
            let due = host.is_some() && sixdma_due(env.scenario(), slot);
            let mut input = measure(&env, !due && hooks.csi_measured(slot));
            hooks.tap(slot, Tap::Input(&mut input));
            let frame = HostMessage::Slot(SlotInputFrame { previous_applied, ..SlotInputFrame::of(&input) });
            let fault = link.iter().find(|f| f.slot == slot).map(|f| f.kind);
            let reply = match fault {
                Some(LinkFaultKind::Drop) => {
                    device.seq = device.seq.wrapping_add(1);
                    None
                }
                Some(LinkFaultKind::Late) => {
                    // Answered, but after the slot: the plant applied its safe action, and
                    // tells the device with the next frame.
                    let _ = device.request(&frame)?;
                    previous_applied = false;
                    None
                }
                Some(LinkFaultKind::Duplicate) => {
                    let reply = device.request(&frame)?;
                    match device.resend()? {
                        DeviceMessage::Refused(r) if r.error == WireError::Duplicate => Some(reply),
                        other => return Err(format!("slot {slot}: a duplicated frame got {other:?}")),
                    }
                }
                None => Some(device.request(&frame)?),
            };
            if reply.is_some() {
                previous_applied = true;
            }
            result.link_faults += fault.is_some() as u32;
            let Some(reply) = reply else {
                let safe = plant_safe_action(&input);
                let rec = finish_slot(&mut env, &previous, None, &safe, true, &mut hooks)
                    .map_err(|e| format!("plant refused the slot: {e:?}"))?;
                plan.end_slot();
                summary.record(&rec);
                let _ = writer.slot(&rec);
                continue;
            };
            let (sixdma, layer2) = match reply {
                DeviceMessage::Pose(p) => {
                    let decision = p.decision.decision();
                    move_positioner(&mut env, &decision, &mut hooks).map_err(|e| format!("plant refused the move: {e:?}"))?;
                    let after = measure(&env, hooks.csi_measured(slot));
                    input.pose = after.pose;
                    input.csi = after.csi;
                    hooks.tap(slot, Tap::Input(&mut input));
                    let l2 = expect_layer2(device.request(&HostMessage::AfterMove(AfterMove { pose: input.pose, csi: input.csi }))?)?;
                    (Some(decision), l2)
                }
                other => (None, expect_layer2(other)?),
            };
            let rec = finish_slot(&mut env, &previous, sixdma, &layer2.decision, host.is_none(), &mut hooks)
                .map_err(|e| format!("plant refused the slot: {e:?}"))?;
            plan.end_slot();
            summary.record(&rec);
            let _ = writer.slot(&rec);
            let cost = match host {
                Some(c) => sixdma_core::sim::price_slot(&config.cost, &rec, c.mode(), &c.storage(), c.beam_head(), c.uav_layout()),
                None => sixdma_core::sim::price_safe_mode(&config.cost, &rec),
            };
            result.overruns += layer2.overrun as u32;
            result.slots.push(HilSlot { episode, slot: rec.slot, stage_ticks: layer2.stage_ticks, cost, search: rec.search });
        }
        result.injected.add(&plan.injected);
        summary.finish_episode(&env);
        result.env_hard_violations += env.metrics().hard_violations();
        result.env_destination_misses += env.metrics().destination_misses;
        result.episode_hashes.push(writer.hash());
        let _ = writer.end(&summary);
        result.trace.push_str(&writer.into_inner());
        result.summary.add(&summary);
    }
    Ok(result)
}

/// [`run_with_link_faults`] through the in-process [`Loopback`], as a scheduler result (the
/// campaigns' form; no budget report: the device's clock is not modelled here).
pub fn run_loopback(ctrl: &Controller<'_>, config: &SimConfig, link: &[LinkFault]) -> Result<crate::scheduler::RunResult, String> {
    let ctrl = &ctrl.with_slot_budget_insn(config.timing.budget_insn());
    let mut device = Device::connect(Loopback::new(Some(ctrl), ctrl.mode() == sixdma_core::controller::InferenceMode::Fixed))?;
    let r = run_with_link_faults(&mut device, Some(ctrl), config, link)?;
    // The cost model's verdict on the slots the device answered, as the scheduler keeps it.
    let mut budget = crate::scheduler::BudgetReport { budget_us: config.timing.budget_us(), ..Default::default() };
    for s in &r.slots {
        budget.record(&config.timing, s.episode, s.slot, s.cost.controller_insn());
    }
    Ok(crate::scheduler::RunResult {
        summary: r.summary,
        env_hard_violations: r.env_hard_violations,
        env_destination_misses: r.env_destination_misses,
        released_uav_slots: 0,
        budget,
        slot_costs: r.slots.iter().map(|s| (s.episode, s.cost)).collect(),
        trace: config.keep_trace.then_some(r.trace),
        episode_hashes: r.episode_hashes,
        wall: None,
        injected: r.injected,
        safe_mode: None,
    })
}

/// Sends one malformed or misplaced frame of each kind the device must refuse and checks
/// each refusal's code; the device must be in a mission with no slot in progress. Returns the
/// number of frames refused as they should be. A run after it that stays bit-exact shows
/// that none was acted on.
pub fn refuse_malformed<L: Link>(device: &mut Device<L>, scenario: &sixdma_core::scenario::Scenario) -> Result<usize, String> {
    let mut raw = [0u8; wire::FRAME_BYTES_MAX];
    let mut encoded = vec![0u8; ENCODED_BYTES_MAX + 64];
    let status = HostMessage::Status;
    let mut cases: Vec<(&str, Vec<u8>, WireError)> = Vec::new();
    let mut cobs_of = |bytes: &[u8]| -> Vec<u8> {
        let n = wire::encode_raw(bytes, &mut encoded).expect("test frames fit");
        encoded[..n].to_vec()
    };
    let seq = device.next_seq();
    let n = wire::raw_frame(seq, &status, &mut raw).ok_or("status frame")?;
    cases.push(("truncated", cobs_of(&raw[..n - 5]), WireError::Truncated));
    let mut flipped = raw[..n].to_vec();
    flipped[5] ^= 0x40;
    cases.push(("crc", cobs_of(&flipped), WireError::Crc));
    let mut version = raw[..n].to_vec();
    version[0] = wire::WIRE_VERSION.wrapping_add(1);
    let crc = sixdma_core::blob::crc32(&version[..n - 4]).to_le_bytes();
    version[n - 4..].copy_from_slice(&crc);
    cases.push(("version", cobs_of(&version), WireError::Version));
    let mut garbage = raw[..5].to_vec();
    garbage.extend([0xFF; 9]);
    let crc = sixdma_core::blob::crc32(&garbage).to_le_bytes();
    garbage.extend(crc);
    cases.push(("undecodable", cobs_of(&garbage), WireError::Decode));
    let mut oversized = vec![0x55u8; ENCODED_BYTES_MAX + 16];
    oversized.push(0);
    cases.push(("oversized", oversized, WireError::Oversized));
    cases.push(("not cobs", vec![0x05, 0x11, 0x00], WireError::Cobs));
    for (name, bytes, want) in &cases {
        match device.send_raw(bytes)? {
            (_, DeviceMessage::Refused(r)) if r.error == *want => {}
            other => return Err(format!("{name} frame: expected a {want:?} refusal, got {other:?}")),
        }
    }
    // Frames that decode but break the exchange's rules (each takes a sequence number).
    let bad_active = {
        let mut f = SlotInputFrame::of(&measure(&Env::new(*scenario, sixdma_core::blob::Scheme::Fpa).map_err(|e| e.reason)?, false));
        f.active = 0xF0;
        HostMessage::Slot(f)
    };
    let late_slot = {
        let mut f = SlotInputFrame::of(&measure(&Env::new(*scenario, sixdma_core::blob::Scheme::Fpa).map_err(|e| e.reason)?, false));
        f.slot = scenario.slots as u32;
        HostMessage::Slot(f)
    };
    let no_pose = HostMessage::AfterMove(AfterMove { pose: scenario.rest_pose, csi: None });
    let mut bad_scenario = *scenario;
    bad_scenario.limits.tx_power_w_max = f32::NAN;
    for (name, message, want) in [
        ("active set beyond M", bad_active, WireError::BadActive),
        ("slot index K", late_slot, WireError::Unexpected),
        ("after-move with no pose decision", no_pose, WireError::Unexpected),
        ("scenario out of range (P_max NaN)", HostMessage::Mission(bad_scenario), WireError::BadScenario),
    ] {
        match device.request(&message)? {
            DeviceMessage::Refused(r) if r.error == want => {}
            other => return Err(format!("{name}: expected a {want:?} refusal, got {other:?}")),
        }
    }
    // A repeated sequence number, then an older one.
    let last = device.seq;
    for (name, seq, want) in [("duplicate", last, WireError::Duplicate), ("older", last.wrapping_sub(2), WireError::OutOfOrder)] {
        let n = wire::encode(seq, &status, &mut encoded).ok_or("status frame")?;
        let frame = encoded[..n].to_vec();
        match device.send_raw(&frame)? {
            (_, DeviceMessage::Refused(r)) if r.error == want => {}
            other => return Err(format!("{name} frame: expected a {want:?} refusal, got {other:?}")),
        }
    }
    Ok(cases.len() + 6)
}
