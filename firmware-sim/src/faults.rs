//! Faults injected by seed (issue 14): where each one lands (UAV, slots, CSI entries, 6DMA
//! decisions, blob byte) follows from the fault seed and the episode's plant seed alone, so a
//! faulted run replays bit for bit. The controller's responses are its own
//! (docs/integration.md); the simulation only corrupts what the device measures, or what the
//! positioner does.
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
        Ok(match name {
            "telemetry-stale" => FaultKind::TelemetryStale(k),
            "telemetry-dropout" => FaultKind::TelemetryDropout(k),
            "telemetry-jump" => FaultKind::TelemetryJump(k),
            "csi-nan" => FaultKind::CsiNan(k),
            "csi-inf" => FaultKind::CsiInf(k),
            "csi-scale" => FaultKind::CsiScale(k),
            "pose-stuck" => FaultKind::PoseStuck(k),
            "pose-slip" => FaultKind::PoseSlip(k),
            "encoder-offset" => FaultKind::EncoderOffset(k),
            other => {
                return Err(format!(
                    "unknown fault `{other}` (telemetry-stale, telemetry-dropout, telemetry-jump, csi-nan, csi-inf, csi-scale, pose-stuck, pose-slip, encoder-offset, bad-blob)"
                ));
            }
        })
    }

    /// The name as [`FaultKind::parse`] reads it.
    pub fn name(&self) -> String {
        match *self {
            FaultKind::TelemetryStale(k) => format!("telemetry-stale:{k}"),
            FaultKind::TelemetryDropout(k) => format!("telemetry-dropout:{k}"),
            FaultKind::TelemetryJump(k) => format!("telemetry-jump:{k}"),
            FaultKind::CsiNan(k) => format!("csi-nan:{k}"),
            FaultKind::CsiInf(k) => format!("csi-inf:{k}"),
            FaultKind::CsiScale(k) => format!("csi-scale:{k}"),
            FaultKind::PoseStuck(k) => format!("pose-stuck:{k}"),
            FaultKind::PoseSlip(k) => format!("pose-slip:{k}"),
            FaultKind::EncoderOffset(k) => format!("encoder-offset:{k}"),
            FaultKind::BadBlob => "bad-blob".into(),
        }
    }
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

/// Where the faults of one episode land: from `fault_seed` and the episode's plant seed.
#[derive(Clone, Debug)]
pub struct FaultPlan {
    telemetry: Option<(TelemetryFault, usize, std::ops::Range<usize>)>,
    /// The seeded unit direction of a telemetry jump.
    jump_dir: (f32, f32),
    /// The last slot a jump was counted in (a 6DMA slot reads the telemetry twice).
    jump_counted: Option<usize>,
    /// (the entry written, or `None` for a row scaled by [`CSI_SCALE`]; slots; draw seed).
    csi: Option<(Option<f32>, std::ops::Range<usize>, u64)>,
    /// The last slot a CSI scale was counted in (a 6DMA slot reads the CSI twice).
    csi_counted: Option<usize>,
    /// (stuck, first decision, commands still to disobey): only commands that move count.
    actuator: Option<(bool, usize, usize)>,
    /// (slots, axis, signed offset in rad) of an encoder offset.
    encoder: Option<(std::ops::Range<usize>, usize, f32)>,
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
        let mut plan = FaultPlan {
            telemetry: None,
            jump_dir: (1.0, 0.0),
            jump_counted: None,
            csi: None,
            csi_counted: None,
            actuator: None,
            encoder: None,
            encoder_counted: None,
            last_fix: [None; UAVS],
            last_fix_slot: [0; UAVS],
            pose_before: None,
            reach: s.limits.reach,
            injected: InjectedCounts::default(),
        };
        let k_max = s.slots;
        for kind in kinds {
            match *kind {
                FaultKind::TelemetryStale(k) | FaultKind::TelemetryDropout(k) | FaultKind::TelemetryJump(k) => {
                    let k = k.min(k_max.saturating_sub(2));
                    let uav = draw(&mut rng, UAVS);
                    // Never slot 0: the controller needs one fresh fix to reckon from.
                    let start = 1 + draw(&mut rng, k_max.saturating_sub(k + 1));
                    let how = match kind {
                        FaultKind::TelemetryStale(_) => TelemetryFault::Stale,
                        FaultKind::TelemetryDropout(_) => TelemetryFault::Dropout,
                        _ => TelemetryFault::Jump,
                    };
                    let angle_rad = rng.unit_f32() * core::f32::consts::TAU;
                    // The core's f32 sin/cos: the same bits on every host.
                    let (sin, cos) = sixdma_core::trig::sincosf(angle_rad);
                    plan.jump_dir = (cos, sin);
                    plan.telemetry = Some((how, uav, start..start + k));
                }
                FaultKind::CsiNan(k) | FaultKind::CsiInf(k) | FaultKind::CsiScale(k) => {
                    let k = k.min(k_max);
                    let start = draw(&mut rng, k_max - k + 1);
                    let bad = match kind {
                        FaultKind::CsiNan(_) => Some(f32::NAN),
                        FaultKind::CsiInf(_) => Some(f32::INFINITY),
                        _ => None,
                    };
                    plan.csi = Some((bad, start..start + k, fault_seed ^ episode_seed.rotate_left(17) ^ 0xC5A1));
                }
                FaultKind::PoseStuck(k) | FaultKind::PoseSlip(k) => {
                    let decisions = s.slots.div_ceil(s.sixdma_period_slots);
                    // Never the first decision; from a seeded one on, the next k that move.
                    let first = 1 + draw(&mut rng, decisions.saturating_sub(1) / 2);
                    plan.actuator = Some((matches!(kind, FaultKind::PoseStuck(_)), first, k));
                }
                FaultKind::EncoderOffset(k) => {
                    let decisions = s.slots.div_ceil(s.sixdma_period_slots);
                    // From a seeded 6DMA slot (never the first), so a decision reads it.
                    let start = (1 + draw(&mut rng, decisions.saturating_sub(1) / 2)) * s.sixdma_period_slots;
                    let axis = draw(&mut rng, 3);
                    let sign = if rng.unit_f32() < 0.5 { -1.0 } else { 1.0 };
                    plan.encoder = Some((start..start + k, axis, sign * ENCODER_OFFSET_RAD));
                }
                FaultKind::BadBlob => {}
            }
        }
        plan
    }

    /// Whether the device has a CSI estimate in `slot` (it does under a CSI fault).
    pub fn csi_measured(&self) -> bool {
        self.csi.is_some()
    }

    /// Corrupts `tap` in `slot` as planned (idempotent within a slot).
    pub fn tap(&mut self, slot: usize, tap: &mut Tap<'_>, period_slots: usize) {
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
                let Some((stuck, first, left)) = &mut self.actuator else { return };
                let Some(from) = before else { return };
                if slot / period_slots < *first || *left == 0 || from == **pose {
                    return;
                }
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
        let Some((slots, axis, offset_rad)) = &self.encoder else { return };
        if !slots.contains(&input.slot) {
            return;
        }
        // Each read of the slot is off; the slot is counted once.
        input.pose.rotation_rad[*axis] += *offset_rad;
        if first_read(&mut self.encoder_counted, input.slot) {
            self.injected.encoder_slots += 1;
        }
    }

    fn telemetry_tap(&mut self, input: &mut SlotInput) {
        let slot = input.slot;
        let window = self.telemetry.clone();
        for m in 0..UAVS {
            let faulted = matches!(&window, Some((_, uav, slots)) if *uav == m && slots.contains(&slot));
            if !faulted {
                if input.uav[m].age_slots == 0 {
                    self.last_fix[m] = Some(input.uav[m]);
                    self.last_fix_slot[m] = slot;
                }
                continue;
            }
            let Some((how, _, _)) = &window else { continue };
            let fix = &mut input.uav[m];
            if *how == TelemetryFault::Jump {
                // Each read of the slot is displaced; the slot is counted once.
                fix.position_m.x += JUMP_M * self.jump_dir.0;
                fix.position_m.y += JUMP_M * self.jump_dir.1;
                if first_read(&mut self.jump_counted, slot) {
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
    }

    fn csi_tap(&mut self, input: &mut SlotInput) {
        let slot = input.slot;
        let Some((bad, slots, base)) = &self.csi else { return };
        let Some(csi) = &mut input.csi else { return };
        if !slots.contains(&slot) {
            return;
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
            if first_read(&mut self.csi_counted, slot) {
                self.injected.csi_rows += 1;
            }
            return;
        };
        let z = &mut line[entry];
        let fresh = z.re.is_finite();
        z.re = *bad;
        if fresh {
            self.injected.csi_rows += 1;
        }
    }
}
