//! Faults injected by seed (issue 14): where each one lands (UAV, slots, CSI entries, 6DMA
//! decisions, blob byte) follows from the fault seed and the episode's plant seed alone, so a
//! faulted run replays bit for bit. The controller's responses are its own
//! (docs/integration.md); the simulation only corrupts what the device measures, or what the
//! positioner does. Faults combine (each corrupts what the others left), and a
//! [`ScheduledFault`] places one explicitly (the campaigns', `crate::campaign`).
//!
//! | fault | what the plant side does | the controller's response |
//! |---|---|---|
//! | `telemetry-stale:K` | one UAV's fix repeats, ageing, for K slots | dead reckoning, held (hover) after 4 slots |
//! | `telemetry-dropout:K` | one UAV's fix is NaN for K slots | the same |
//! | `telemetry-jump:K` | one UAV's fix is 500 m off (finite, fresh) for K slots | refused by the telemetry gate, dead reckoning |
//! | `csi-nan:K`, `csi-inf:K` | the device has CSI; for K slots one row has a NaN / inf entry | the row computed from the positions |
//! | `csi-scale:K` | the device has CSI; for K slots one row is 100× in amplitude (+40 dB) | refused by the CSI gate, computed |
//! | `pose-stuck:K` | the positioner ignores K 6DMA commands (that move the surface) | mismatch reported; poses admissible from, and UAV moves in front of, both the encoder's and the commanded pose |
//! | `pose-slip:K` | the positioner moves half-way for K 6DMA commands (that move it) | the same |
//! | `encoder-offset:K` | the positioner moves, its encoder reads 0.1 rad off on one axis for K slots (from a 6DMA slot) | mismatch reported; pose commands admissible from both the encoder and the last command |
//! | `bad-blob` | one byte of one blob flipped | the load refuses it: safe mode |

use sixdma_core::C32;
use sixdma_core::controller::{SlotInput, Tap};
use sixdma_core::geometry::Pose;
use sixdma_core::rng::SplitMix64;
use sixdma_core::scenario::{ANTENNAS, Scenario, TARGETS, UAVS};

/// One kind of fault and its length.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultKind {
    /// One UAV's telemetry repeats its last fix (age growing) for `k` slots.
    TelemetryStale(usize),
    /// One UAV's telemetry is NaN (no fix) for `k` slots.
    TelemetryDropout(usize),
    /// One UAV's fix is fresh and finite but [`JUMP_M`] off, in a seeded horizontal
    /// direction, for `k` slots (a GNSS glitch, a frame error).
    TelemetryJump(usize),
    /// The device has CSI every slot; for `k` slots one entry of one row is NaN.
    CsiNan(usize),
    /// As [`FaultKind::CsiNan`] with +inf.
    CsiInf(usize),
    /// The device has CSI every slot; for `k` slots one row is [`CSI_SCALE`] times its
    /// amplitude (finite, but a gain glitch).
    CsiScale(usize),
    /// The positioner does not move for `k` 6DMA commands.
    PoseStuck(usize),
    /// The positioner reaches only half of the move for `k` 6DMA commands.
    PoseSlip(usize),
    /// The positioner follows its commands, but for `k` slots from a seeded 6DMA slot on its
    /// encoder reads [`ENCODER_OFFSET_RAD`] off on a seeded rotation axis.
    EncoderOffset(usize),
    /// One byte of one weight blob is flipped before the load.
    BadBlob,
}

impl FaultKind {
    /// Every kind, as the golden fault traces cover them.
    pub const GOLDEN: [FaultKind; 10] = [
        FaultKind::TelemetryStale(3),
        FaultKind::TelemetryDropout(8),
        FaultKind::TelemetryJump(3),
        FaultKind::CsiNan(5),
        FaultKind::CsiInf(5),
        FaultKind::CsiScale(5),
        FaultKind::PoseStuck(2),
        FaultKind::PoseSlip(2),
        FaultKind::EncoderOffset(12),
        FaultKind::BadBlob,
    ];

    /// How many kinds there are ([`FaultKind::index`] is below it).
    pub const COUNT: usize = 10;

    /// Parses `telemetry-stale:K`, `telemetry-dropout:K`, `telemetry-jump:K`, `csi-nan:K`, `csi-inf:K`,
    /// `pose-stuck:K`, `pose-slip:K` (K ≥ 1) or `bad-blob`.
    pub fn parse(s: &str) -> Result<Self, String> {
        if s == "bad-blob" {
            return Ok(FaultKind::BadBlob);
        }
        let (name, k) = s.split_once(':').ok_or_else(|| format!("fault `{s}`: expected KIND:K or bad-blob"))?;
        let k: usize = k.parse().map_err(|_| format!("fault `{s}`: K must be a whole number"))?;
        if k == 0 || k > 1000 {
            return Err(format!("fault `{s}`: K must be between 1 and 1000"));
        }
        match Self::GOLDEN.iter().find(|g| g.label() == name && **g != FaultKind::BadBlob) {
            Some(g) => Ok(g.with_k(k)),
            None => {
                let names: Vec<&str> = Self::GOLDEN.iter().map(FaultKind::label).collect();
                Err(format!("unknown fault `{name}` ({})", names.join(", ")))
            }
        }
    }

    /// The kind's name without its length (`telemetry-stale`, …, `bad-blob`).
    pub fn label(&self) -> &'static str {
        match self {
            FaultKind::TelemetryStale(_) => "telemetry-stale",
            FaultKind::TelemetryDropout(_) => "telemetry-dropout",
            FaultKind::TelemetryJump(_) => "telemetry-jump",
            FaultKind::CsiNan(_) => "csi-nan",
            FaultKind::CsiInf(_) => "csi-inf",
            FaultKind::CsiScale(_) => "csi-scale",
            FaultKind::PoseStuck(_) => "pose-stuck",
            FaultKind::PoseSlip(_) => "pose-slip",
            FaultKind::EncoderOffset(_) => "encoder-offset",
            FaultKind::BadBlob => "bad-blob",
        }
    }

    /// Position of the kind in [`FaultKind::GOLDEN`].
    pub fn index(&self) -> usize {
        Self::GOLDEN.iter().position(|g| g.label() == self.label()).unwrap_or(0)
    }

    /// K: slots, or 6DMA commands for the actuator faults; 0 for `bad-blob`.
    pub fn k(&self) -> usize {
        match *self {
            FaultKind::TelemetryStale(k)
            | FaultKind::TelemetryDropout(k)
            | FaultKind::TelemetryJump(k)
            | FaultKind::CsiNan(k)
            | FaultKind::CsiInf(k)
            | FaultKind::CsiScale(k)
            | FaultKind::PoseStuck(k)
            | FaultKind::PoseSlip(k)
            | FaultKind::EncoderOffset(k) => k,
            FaultKind::BadBlob => 0,
        }
    }

    /// The same kind with length `k` (`bad-blob` has none).
    pub fn with_k(self, k: usize) -> Self {
        match self {
            FaultKind::TelemetryStale(_) => FaultKind::TelemetryStale(k),
            FaultKind::TelemetryDropout(_) => FaultKind::TelemetryDropout(k),
            FaultKind::TelemetryJump(_) => FaultKind::TelemetryJump(k),
            FaultKind::CsiNan(_) => FaultKind::CsiNan(k),
            FaultKind::CsiInf(_) => FaultKind::CsiInf(k),
            FaultKind::CsiScale(_) => FaultKind::CsiScale(k),
            FaultKind::PoseStuck(_) => FaultKind::PoseStuck(k),
            FaultKind::PoseSlip(_) => FaultKind::PoseSlip(k),
            FaultKind::EncoderOffset(_) => FaultKind::EncoderOffset(k),
            FaultKind::BadBlob => FaultKind::BadBlob,
        }
    }

    /// The name as [`FaultKind::parse`] reads it.
    pub fn name(&self) -> String {
        match self {
            FaultKind::BadBlob => self.label().into(),
            _ => format!("{}:{}", self.label(), self.k()),
        }
    }
}

/// One fault of an explicit schedule (the campaigns', `crate::campaign`): its kind and
/// length, where it starts and what it hits. Written `KIND[:K]@ONSET#TARGET`
/// ([`ScheduledFault::parse`]), so a shrunk schedule can be replayed from the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ScheduledFault {
    pub kind: FaultKind,
    /// The first slot it acts in; actuator faults disobey the next K moving 6DMA commands
    /// from this slot on; `bad-blob` ignores it.
    pub onset_slot: usize,
    /// What it hits. Telemetry: UAV `target % M`, and a jump's direction `(target / M) % 16`
    /// sixteenths of a turn; CSI: the seed of the rows and entries; encoder: axis
    /// `target % 3`, `+` offset when `(target / 3)` is even; bad blob: the seed of the flipped
    /// bit; actuator faults: unused.
    pub target: u64,
}

impl ScheduledFault {
    /// Parses `KIND[:K]@ONSET#TARGET` (`#TARGET` may be left out: 0).
    pub fn parse(s: &str) -> Result<Self, String> {
        let (rest, target) = match s.split_once('#') {
            Some((r, t)) => (r, t.parse().map_err(|_| format!("fault `{s}`: TARGET must be a whole number"))?),
            None => (s, 0),
        };
        let (kind, onset) = rest.split_once('@').ok_or_else(|| format!("fault `{s}`: expected KIND[:K]@ONSET#TARGET"))?;
        let onset_slot = onset.parse().map_err(|_| format!("fault `{s}`: ONSET must be a slot number"))?;
        Ok(Self { kind: FaultKind::parse(kind)?, onset_slot, target })
    }

    /// The text [`ScheduledFault::parse`] reads.
    pub fn name(&self) -> String {
        format!("{}@{}#{}", self.kind.name(), self.onset_slot, self.target)
    }
}

/// Parses a comma-separated schedule (`--fault-schedule`); the empty string is no fault.
pub fn parse_schedule(s: &str) -> Result<Vec<ScheduledFault>, String> {
    s.split(',').filter(|f| !f.trim().is_empty()).map(|f| ScheduledFault::parse(f.trim())).collect()
}

/// A schedule as [`parse_schedule`] reads it.
pub fn schedule_name(faults: &[ScheduledFault]) -> String {
    faults.iter().map(ScheduledFault::name).collect::<Vec<_>>().join(",")
}

/// Faults actually injected (the report's left column).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct InjectedCounts {
    /// UAV-slots whose telemetry was stale or missing.
    pub telemetry_slots: u32,
    /// UAV-slots whose fix was displaced (fresh and finite, but wrong).
    pub telemetry_jumps: u32,
    /// CSI rows corrupted.
    pub csi_rows: u32,
    /// 6DMA commands the positioner did not (fully) follow.
    pub actuator_commands: u32,
    /// Slots whose encoder read off the positioner's pose.
    pub encoder_slots: u32,
    /// Blobs corrupted before the load.
    pub bad_blobs: u32,
}

impl InjectedCounts {
    /// Adds another count.
    pub fn add(&mut self, o: &InjectedCounts) {
        self.telemetry_slots += o.telemetry_slots;
        self.telemetry_jumps += o.telemetry_jumps;
        self.csi_rows += o.csi_rows;
        self.actuator_commands += o.actuator_commands;
        self.encoder_slots += o.encoder_slots;
        self.bad_blobs += o.bad_blobs;
    }
}

/// How far a telemetry jump displaces the fix (m): well beyond the telemetry gate
/// (`sixdma_core::controller::telemetry_gate_m`, 85 m after a fresh fix in the default scenario).
pub const JUMP_M: f32 = 500.0;

/// A CSI scale fault's amplitude factor: +40 dB, beyond the controller's CSI gate (20 dB).
pub const CSI_SCALE: f32 = 100.0;

/// How far an encoder offset is off (rad, ≈ 5.7°): over half the default rotation step
/// (10°), so a step planned from the wrong reading can break the limit from the true pose.
pub const ENCODER_OFFSET_RAD: f32 = 0.1;

/// How a UAV's telemetry is corrupted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum TelemetryFault {
    Stale,
    Dropout,
    Jump,
}

/// Whether this is the first read of `slot` (a 6DMA slot reads its inputs twice, and a fault
/// that corrupts both reads counts once); remembers `slot` in `last`.
fn first_read(last: &mut Option<usize>, slot: usize) -> bool {
    let first = *last != Some(slot);
    *last = Some(slot);
    first
}

/// A draw in `0..n` (0 when `n` is 0).
fn draw(rng: &mut SplitMix64, n: usize) -> usize {
    ((rng.unit_f32() * n as f32) as usize).min(n.saturating_sub(1))
}

/// One fault as the taps apply it: where it lands, resolved.
#[derive(Clone, Debug)]
enum Injection {
    /// (how, UAV, slots, the unit direction of a jump).
    Telemetry(TelemetryFault, usize, std::ops::Range<usize>, (f32, f32)),
    /// (the entry written, or `None` for a row scaled by [`CSI_SCALE`]; slots; draw seed;
    /// the last slot a scale was counted in: a 6DMA slot reads the CSI twice).
    Csi(Option<f32>, std::ops::Range<usize>, u64, Option<usize>),
    /// (stuck, first slot, commands still to disobey): only commands that move count.
    Actuator(bool, usize, usize),
    /// (slots, axis, signed offset in rad) of an encoder offset.
    Encoder(std::ops::Range<usize>, usize, f32),
}

/// The telemetry window of a fault of length `k` from `start`: never slot 0 (the controller
/// needs one fresh fix to reckon from), at most K − 2 slots.
fn telemetry(kind: FaultKind, uav: usize, start: usize, k: usize, angle_rad: f32) -> Injection {
    let how = match kind {
        FaultKind::TelemetryStale(_) => TelemetryFault::Stale,
        FaultKind::TelemetryDropout(_) => TelemetryFault::Dropout,
        _ => TelemetryFault::Jump,
    };
    // The core's f32 sin/cos: the same bits on every host.
    let (sin, cos) = sixdma_core::trig::sincosf(angle_rad);
    Injection::Telemetry(how, uav, start.max(1)..start.max(1) + k, (cos, sin))
}

fn csi(kind: FaultKind, slots: std::ops::Range<usize>, seed: u64) -> Injection {
    let bad = match kind {
        FaultKind::CsiNan(_) => Some(f32::NAN),
        FaultKind::CsiInf(_) => Some(f32::INFINITY),
        _ => None,
    };
    Injection::Csi(bad, slots, seed, None)
}

/// Where the faults of one episode land: from `fault_seed` and the episode's plant seed, or
/// from an explicit schedule. Faults combine: each one corrupts what the others left.
#[derive(Clone, Debug)]
pub struct FaultPlan {
    injections: Vec<Injection>,
    /// Per UAV, the last slot a jump was counted in (a 6DMA slot reads the telemetry twice).
    jump_counted: [Option<usize>; UAVS],
    /// The last slot an encoder offset was counted in (a 6DMA slot reads the encoder twice).
    encoder_counted: Option<usize>,
    /// Last fix delivered per UAV (slot, input), for stale telemetry.
    last_fix: [Option<sixdma_core::controller::UavFix>; UAVS],
    last_fix_slot: [usize; UAVS],
    pose_before: Option<Pose>,
    reach: sixdma_core::constraints::RodReach,
    /// What was injected so far.
    pub injected: InjectedCounts,
}

impl FaultPlan {
    /// The plan of `kinds` for the episode with plant seed `episode_seed`.
    pub fn new(kinds: &[FaultKind], fault_seed: u64, episode_seed: u64, s: &Scenario) -> Self {
        let mut rng = SplitMix64::new(fault_seed ^ episode_seed.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let mut plan = Self::empty(s);
        let k_max = s.slots;
        for kind in kinds {
            match *kind {
                FaultKind::TelemetryStale(k) | FaultKind::TelemetryDropout(k) | FaultKind::TelemetryJump(k) => {
                    let k = k.min(k_max.saturating_sub(2));
                    let uav = draw(&mut rng, UAVS);
                    let start = 1 + draw(&mut rng, k_max.saturating_sub(k + 1));
                    let angle_rad = rng.unit_f32() * core::f32::consts::TAU;
                    plan.injections.push(telemetry(*kind, uav, start, k, angle_rad));
                }
                FaultKind::CsiNan(k) | FaultKind::CsiInf(k) | FaultKind::CsiScale(k) => {
                    let k = k.min(k_max);
                    let start = draw(&mut rng, k_max - k + 1);
                    plan.injections.push(csi(*kind, start..start + k, fault_seed ^ episode_seed.rotate_left(17) ^ 0xC5A1));
                }
                FaultKind::PoseStuck(k) | FaultKind::PoseSlip(k) => {
                    let decisions = s.slots.div_ceil(s.sixdma_period_slots);
                    // Never the first decision; from a seeded one on, the next k that move.
                    let first = 1 + draw(&mut rng, decisions.saturating_sub(1) / 2);
                    plan.injections.push(Injection::Actuator(matches!(kind, FaultKind::PoseStuck(_)), first * s.sixdma_period_slots, k));
                }
                FaultKind::EncoderOffset(k) => {
                    let decisions = s.slots.div_ceil(s.sixdma_period_slots);
                    // From a seeded 6DMA slot (never the first), so a decision reads it.
                    let start = (1 + draw(&mut rng, decisions.saturating_sub(1) / 2)) * s.sixdma_period_slots;
                    let axis = draw(&mut rng, 3);
                    let sign = if rng.unit_f32() < 0.5 { -1.0 } else { 1.0 };
                    plan.injections.push(Injection::Encoder(start..start + k, axis, sign * ENCODER_OFFSET_RAD));
                }
                FaultKind::BadBlob => {}
            }
        }
        plan
    }

    /// The plan of an explicit schedule (`bad-blob` is applied at the load, not here).
    pub fn from_schedule(faults: &[ScheduledFault], s: &Scenario) -> Self {
        let mut plan = Self::empty(s);
        plan.extend(faults, s);
        plan
    }

    /// Adds the faults of an explicit schedule to the plan.
    pub fn extend(&mut self, faults: &[ScheduledFault], s: &Scenario) {
        for f in faults {
            let (k, at, t) = (f.kind.k(), f.onset_slot, f.target);
            let injection = match f.kind {
                FaultKind::TelemetryStale(_) | FaultKind::TelemetryDropout(_) | FaultKind::TelemetryJump(_) => {
                    let sixteenths = ((t / UAVS as u64) % 16) as f32;
                    telemetry(f.kind, (t % UAVS as u64) as usize, at, k.min(s.slots), sixteenths / 16.0 * core::f32::consts::TAU)
                }
                FaultKind::CsiNan(_) | FaultKind::CsiInf(_) | FaultKind::CsiScale(_) => csi(f.kind, at..at + k, t),
                FaultKind::PoseStuck(_) | FaultKind::PoseSlip(_) => Injection::Actuator(matches!(f.kind, FaultKind::PoseStuck(_)), at, k),
                FaultKind::EncoderOffset(_) => {
                    let sign = if (t / 3) % 2 == 0 { 1.0 } else { -1.0 };
                    Injection::Encoder(at..at + k, (t % 3) as usize, sign * ENCODER_OFFSET_RAD)
                }
                FaultKind::BadBlob => continue,
            };
            self.injections.push(injection);
        }
    }

    fn empty(s: &Scenario) -> Self {
        FaultPlan {
            injections: Vec::new(),
            jump_counted: [None; UAVS],
            encoder_counted: None,
            last_fix: [None; UAVS],
            last_fix_slot: [0; UAVS],
            pose_before: None,
            reach: s.limits.reach,
            injected: InjectedCounts::default(),
        }
    }

    /// Whether the device has a CSI estimate in `slot` (it does under a CSI fault).
    pub fn csi_measured(&self) -> bool {
        self.injections.iter().any(|i| matches!(i, Injection::Csi(..)))
    }

    /// Corrupts `tap` in `slot` as planned (idempotent within a slot).
    pub fn tap(&mut self, slot: usize, tap: &mut Tap<'_>) {
        match tap {
            Tap::Input(input) => {
                self.pose_before.get_or_insert(input.pose);
                if input.slot != slot {
                    return;
                }
                self.telemetry_tap(input);
                self.csi_tap(input);
                self.encoder_tap(input);
            }
            Tap::Actuator(pose) => {
                let before = self.pose_before.take();
                let Some(from) = before else { return };
                if from == **pose {
                    return;
                }
                // The first fault still due disobeys this command (a stuck positioner cannot
                // also slip).
                let due = self.injections.iter_mut().find_map(|i| match i {
                    Injection::Actuator(stuck, first, left) if slot >= *first && *left > 0 => Some((stuck, left)),
                    _ => None,
                });
                let Some((stuck, left)) = due else { return };
                *left -= 1;
                self.injected.actuator_commands += 1;
                if *stuck {
                    **pose = from;
                } else {
                    let mut half = from;
                    for i in 0..3 {
                        half.center_m[i] = from.center_m[i] + 0.5 * (pose.center_m[i] - from.center_m[i]);
                        half.rotation_rad[i] = from.rotation_rad[i] + 0.5 * (pose.rotation_rad[i] - from.rotation_rad[i]);
                    }
                    // A rod can only be where it reaches: the half-way centre projected.
                    half.center_m = self.reach.project(&half.center_m);
                    **pose = half;
                }
            }
            _ => {}
        }
    }

    /// Clears the per-slot memory (call after each slot).
    pub fn end_slot(&mut self) {
        self.pose_before = None;
    }

    fn encoder_tap(&mut self, input: &mut SlotInput) {
        let mut off = false;
        for i in &self.injections {
            if let Injection::Encoder(slots, axis, offset_rad) = i
                && slots.contains(&input.slot)
            {
                // Each read of the slot is off; the slot is counted once.
                input.pose.rotation_rad[*axis] += *offset_rad;
                off = true;
            }
        }
        if off && first_read(&mut self.encoder_counted, input.slot) {
            self.injected.encoder_slots += 1;
        }
    }

    fn telemetry_tap(&mut self, input: &mut SlotInput) {
        let slot = input.slot;
        for m in 0..UAVS {
            let mut faulted = false;
            for i in &self.injections {
                let Injection::Telemetry(how, uav, slots, jump_dir) = i else { continue };
                if *uav != m || !slots.contains(&slot) {
                    continue;
                }
                faulted = true;
                let fix = &mut input.uav[m];
                if *how == TelemetryFault::Jump {
                    // A fix is displaced once, by JUMP_M: by the first jump of the UAV active in
                    // the slot, and not again on the second read of a 6DMA slot. Overlapping
                    // jumps do not add up: two opposite ones would cancel to a fix that is off
                    // by float rounding alone, which is not a glitch but the exact-fix contract
                    // (docs/campaigns.md, F6). The UAV-slot is counted once.
                    if first_read(&mut self.jump_counted[m], slot) {
                        fix.position_m.x += JUMP_M * jump_dir.0;
                        fix.position_m.y += JUMP_M * jump_dir.1;
                        self.injected.telemetry_jumps += 1;
                    }
                    continue;
                }
                let stale = *how == TelemetryFault::Stale;
                // Idempotent: the second input of a 6DMA slot gets the same corruption.
                let already = if stale { fix.age_slots > 0 } else { fix.position_m.x.is_nan() };
                if already {
                    continue;
                }
                self.injected.telemetry_slots += 1;
                if stale {
                    if let Some(last) = self.last_fix[m] {
                        fix.position_m = last.position_m;
                        fix.age_slots = (slot - self.last_fix_slot[m]) as u32;
                    }
                } else {
                    fix.position_m = sixdma_core::Vec3::new(f32::NAN, f32::NAN, f32::NAN);
                    fix.age_slots = 0;
                }
            }
            if !faulted && input.uav[m].age_slots == 0 {
                self.last_fix[m] = Some(input.uav[m]);
                self.last_fix_slot[m] = slot;
            }
        }
    }

    fn csi_tap(&mut self, input: &mut SlotInput) {
        let slot = input.slot;
        let Some(csi) = &mut input.csi else { return };
        for i in self.injections.iter_mut() {
            let Injection::Csi(bad, slots, base, counted) = i else { continue };
            if !slots.contains(&slot) {
                continue;
            }
            let rows = UAVS + TARGETS;
            // One entry of one row per slot; drawn from the slot so that both inputs of a 6DMA
            // slot are corrupted alike.
            let mut pick = SplitMix64::new(*base ^ (slot as u64).wrapping_mul(0x2545_F491_4F6C_DD1D));
            let row = draw(&mut pick, rows);
            let entry = draw(&mut pick, ANTENNAS);
            let line: &mut [C32; ANTENNAS] = if row < UAVS { &mut csi.uav[row] } else { &mut csi.target[row - UAVS] };
            let Some(bad) = bad else {
                // Each read of the slot is scaled; the slot is counted once.
                for z in line.iter_mut() {
                    *z *= CSI_SCALE;
                }
                if first_read(counted, slot) {
                    self.injected.csi_rows += 1;
                }
                continue;
            };
            let z = &mut line[entry];
            let fresh = z.re.is_finite();
            z.re = *bad;
            if fresh {
                self.injected.csi_rows += 1;
            }
        }
    }
}
