//! Deterministic per-slot compute cost: what the slot executed (MACs of the actors that ran,
//! neurons, transcendental calls, shield work read off the shield's report), priced in
//! Cortex-M4F instructions, then turned into time with an assumed clock and CPI.
//!
//! The instruction prices are upper bounds calibrated on the firmware under QEMU
//! (`cargo xtask qemu` measures every controller stage of every slot and fails if this model
//! ever prices one below what QEMU executed, or more than 2x above it).
//! No wall time enters: the same record always costs the same.

use sixdma_core::beam_head::BeamHead;
use sixdma_core::controller::{InferenceMode, InferenceStatus, STAGES, Stage};
use sixdma_core::mlp::{LayerShape, Numeric};
use sixdma_core::scenario::{SixDmaActor, UAVS, UavActor, UavLayout};
use sixdma_core::shield::ShieldReport;
use sixdma_core::sim::SlotRecord;

/// Instruction prices (Cortex-M4F, thumbv7em-none-eabihf, the firmware's release profile).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CostModel {
    /// Per 1 000 multiply-accumulates (milli-instructions per MAC), by (forward pass, weight
    /// storage): `[[f32 on f32, f32 on Q16.16], [fixed on f32, fixed on Q16.16]]`. A storage
    /// that is not the pass's own is converted word by word in the shared runtime-size loop,
    /// which costs far more than the MAC.
    /// For the f32 pass on f32 words this prices the MACs the M4 kernel computes (whole
    /// 4-row blocks over whole 4-input chunks, `core::dense_m4`); the rest are
    /// [`Self::milli_insn_per_mac_f32_rest`].
    pub milli_insn_per_mac: [[u32; 2]; 2],
    /// f32 pass on f32 words: per MAC outside the kernel (the `NI mod 4` tail products, the
    /// rows after the last whole block), computed by the safe per-row loop.
    pub milli_insn_per_mac_f32_rest: u32,
    /// Per output neuron (bias, activation, row set-up), by pass `[f32, fixed]`.
    pub insn_per_neuron: [u32; 2],
    /// Per `trig::tanhf` (output layer of the f32 pass; the fixed pass uses a table).
    pub insn_per_tanhf: u32,
    /// Per observation entry, by pass `[f32, fixed]`: finiteness check (and the fixed pass's
    /// Q16.16 conversion).
    pub insn_per_input: [u32; 2],
    /// Per actor call: fixed overhead.
    pub insn_per_actor: u32,
    /// The structured beam head's closed form (`core::beam_head`): the N×N matrix, its
    /// Cholesky factor, M solves and 2M `expf`; added to the beam agent's stage.
    pub insn_structured_head: u32,
    /// Layer-2 shield on the common path: action decoding, beam and UAV shields, verification.
    pub insn_shield_layer2: u32,
    /// Worst case of the spacing repair rounds (when `SPACING_LIMITED` is reported).
    pub insn_spacing_repair: u32,
    /// MRT fallback of the beam shield (when its `FALLBACK` is reported).
    pub insn_mrt_fallback: u32,
    /// The UAV shield's planes beyond the first (when `ENCODER_UNCONFIRMED` is reported on
    /// it): the state test, the shortening and both verifications for every pose hypothesis.
    /// Measured over the wire on QEMU (`cargo xtask hil` with encoder-offset and pose-stuck
    /// faults): up to 8 100 instructions above the rest of the layer-2 shield's price, priced
    /// with a margin.
    pub insn_second_plane: u32,
    /// The sensing guard's Gram-matrix squarings and bisection (when `SENSING_GUARDED` is reported).
    /// A 6DMA slot's layer-2 shield with it measured 18 960 on QEMU (f32, the main job's
    /// blobs, P_max 40 mW) once the guard could take the head search's direction.
    pub insn_sensing_guard: u32,
    /// The guard's serving step when even full sensing misses Γ_min (`SENSING_GUARDED` and the
    /// slot short of Γ_min: every watt to the strongest UAV, `shield::guard_sensing_serving`).
    /// Not measured on QEMU (its episodes meet Γ_min): 380 B of code, M rows of 2N complex
    /// multiply-adds and one of N scalings, ≈ 500 instructions, priced at twice that.
    pub insn_sensing_serve: u32,
    /// A structured head's search (`core::head_search`, in a slot without a 6DMA decision
    /// whenever its actor's output was usable, the beams are not the fallback and a UAV is
    /// present): the slot's sensing direction, two candidates scored through the guard, and
    /// the kept parameters' closed form. Measured when the winner was guarded a second time
    /// (since gone: the candidates carry their guarded beams), so it now prices up to 3 000
    /// instructions high.
    pub insn_head_search: u32,
    /// Each of the search's [`sixdma_core::head_search::HEAD_PROBES`] probes: one closed form
    /// and one scoring.
    pub insn_head_probe: u32,
    /// 6DMA shield: proposal, blocking test, clamps, the rod projection and its step
    /// bisection, the two admissibility tests (each the normal alone: 3 f32 `sincosf`), and
    /// the chosen move's half-way pose (one more projection, normal and point test; F4).
    /// Measured 4 560 on QEMU with the half-way test.
    pub insn_shield_pose: u32,
    /// A 6DMA decision that keeps the mission plan's pose (QEMU: 3 760 to 10 720 instructions).
    pub insn_planned_keep: u32,
    /// The bisection of the centre's move to the per-update step
    /// ([`sixdma_core::shield::STEP_BISECTIONS`] steps, when
    /// `STEP_LIMITED` is reported).
    pub insn_step_bisection: u32,
    /// The bisection along the pose path (when `POSE_LIMITED` is reported):
    /// [`sixdma_core::shield::POSE_BISECTIONS`] more admissibility tests.
    pub insn_pose_bisection: u32,
    /// The encoder hedge (when `ENCODER_UNCONFIRMED` is reported): the shielded pose tested
    /// from every pose hypothesis (a normal, admissibility and half-way tests each). Measured
    /// over the wire on QEMU (`cargo xtask hil` with encoder-offset and pose-stuck faults, the
    /// structured head's site image): up to 2 900 instructions above the rest of the pose
    /// shield's price, priced with a margin.
    pub insn_encoder_hedge: u32,
    /// The hedge's replacement (when `ENCODER_HEDGED` is reported): two more candidates, each
    /// one normal, two tests and one half-way test (the other is of a move of nothing).
    pub insn_encoder_replace: u32,
    /// The pose sensing guard of a site controller (layout 4, `core::slot::guard_pose_sensing`),
    /// in every 6DMA slot of such a controller: the commanded pose's sensing capability (the
    /// targets' channels, their Gram matrix and its largest eigenvalue).
    pub insn_pose_sensing: u32,
    /// ... and when that pose fell short (`SENSING_GUARDED` on the pose's report): the current
    /// pose's capability (priced as if the state did not know it, as after a reading that is
    /// not the last command) and its clearance test.
    pub insn_pose_sensing_hold: u32,
}

impl CostModel {
    /// Prices calibrated under QEMU (mps2-an386, `-icount shift=0`, both passes, both
    /// storages, both beam heads): each is an upper bound of what was measured, within 10 %
    /// for the actors (firmware-sim/README.md, "Cost model"). f32: 1.47 per kernel MAC (the
    /// assembly kernel's 39 instructions per 32 MACs plus its per-block reduction), 6.5 per
    /// MAC outside it (short loops with their set-up). Fixed: 3.8 per MAC (SMLAL rows two at a
    /// time, word pairs, the per-row epilogue included). The converting storages 50 and 113.5.
    pub const CORTEX_M4F: CostModel = CostModel {
        milli_insn_per_mac: [[1_470, 50_000], [113_500, 3_800]],
        milli_insn_per_mac_f32_rest: 6_500,
        insn_per_neuron: [8, 12],
        insn_per_tanhf: 25,
        insn_per_input: [6, 30],
        insn_per_actor: 600,
        insn_structured_head: 3_000,
        insn_shield_layer2: 9_500,
        insn_spacing_repair: 20_000,
        insn_mrt_fallback: 3_000,
        insn_second_plane: 9_000,
        insn_sensing_guard: 9_600,
        insn_sensing_serve: 1_000,
        insn_head_search: 25_000,
        insn_head_probe: 10_500,
        insn_shield_pose: 5_000,
        insn_planned_keep: 11_000,
        insn_step_bisection: 5_800,
        insn_pose_bisection: 9_000,
        insn_encoder_hedge: 5_500,
        insn_encoder_replace: 3_000,
        insn_pose_sensing: 8_000,
        insn_pose_sensing_hold: 10_000,
    };

    fn actor(&self, shapes: [LayerShape; 3], mode: InferenceMode, storage: Numeric) -> u64 {
        let m = match mode {
            InferenceMode::F32 => 0,
            InferenceMode::Fixed => 1,
        };
        let st = match storage {
            Numeric::F32 => 0,
            Numeric::Q16_16 => 1,
        };
        let macs: u64 = shapes.iter().map(|l| l.inputs as u64 * l.outputs as u64).sum();
        let mac_milli = if (m, st) == (0, 0) {
            // The M4 kernel's share: whole 4-row blocks × whole 4-input chunks.
            let kernel: u64 = shapes.iter().map(|l| (l.outputs as u64 / 4 * 4) * (l.inputs as u64 / 4 * 4)).sum();
            kernel * self.milli_insn_per_mac[0][0] as u64 + (macs - kernel) * self.milli_insn_per_mac_f32_rest as u64
        } else {
            macs * self.milli_insn_per_mac[m][st] as u64
        };
        let outputs = shapes[2].outputs as u64;
        let neurons: u64 = shapes.iter().map(|l| l.outputs as u64).sum();
        let tanh = if mode == InferenceMode::F32 { outputs * self.insn_per_tanhf as u64 } else { 0 };
        mac_milli.div_ceil(1000)
            + neurons * self.insn_per_neuron[m] as u64
            + shapes[0].inputs as u64 * self.insn_per_input[m] as u64
            + tanh
            + self.insn_per_actor as u64
    }

    /// The layer-2 shield stage: action decoding, beam and UAV shields, verification, and the
    /// repairs the record reports.
    fn shield_layer2(&self, rec: &SlotRecord) -> u64 {
        let c = &rec.command;
        let mut shield = self.insn_shield_layer2 as u64;
        if c.shield_uav.has(ShieldReport::SPACING_LIMITED) {
            shield += self.insn_spacing_repair as u64;
        }
        if c.shield_beam.has(ShieldReport::FALLBACK) {
            shield += self.insn_mrt_fallback as u64;
        }
        if c.shield_beam.has(ShieldReport::SENSING_GUARDED) {
            shield += self.insn_sensing_guard as u64;
            if rec.violations[sixdma_core::constraints::ConstraintKind::SensingSnr as usize].is_some() {
                shield += self.insn_sensing_serve as u64;
            }
        }
        if c.shield_uav.has(ShieldReport::ENCODER_UNCONFIRMED) {
            shield += self.insn_second_plane as u64;
        }
        shield
    }

    /// A safe-mode slot (refused blobs): no actors and no pose decisions, only the layer-2
    /// shield on the safe actions (MRT beams through the guard, hover).
    pub fn slot_safe_mode(&self, rec: &SlotRecord) -> SlotCost {
        let mut insn = [0u64; STAGES];
        insn[Stage::Shield.index()] = self.shield_layer2(rec);
        SlotCost { insn }
    }

    /// Instructions of every stage the record executed (indexed by [`Stage::index`]); plant
    /// and audit stages are not priced (they are not flight code).
    /// `layout` is the controller's observation layout: a site controller's (layout 4) 6DMA
    /// slots run the pose sensing guard.
    pub fn slot(
        &self,
        rec: &SlotRecord,
        mode: InferenceMode,
        storage: &[Numeric; UAVS + 2],
        head: BeamHead,
        layout: UavLayout,
    ) -> SlotCost {
        let mut insn = [0u64; STAGES];
        for m in 0..UAVS {
            // An absent UAV's actor does not run (issue 23).
            if rec.status_uav[m] != InferenceStatus::Absent {
                insn[Stage::UavAgent(m as u8).index()] = self.actor(UavActor::SHAPES, mode, storage[m]);
            }
        }
        let beam = head.shapes();
        let closed_form = if head == BeamHead::Structured { self.insn_structured_head as u64 } else { 0 };
        insn[Stage::BeamAgent.index()] = self.actor(beam, mode, storage[UAVS]) + closed_form;
        insn[Stage::Shield.index()] = self.shield_layer2(rec);
        let present = rec.status_uav.iter().any(|s| *s != InferenceStatus::Absent);
        if head == BeamHead::Structured
            && rec.status_beam == InferenceStatus::Ok
            && !rec.command.shield_beam.has(ShieldReport::FALLBACK)
            && present
            && rec.sixdma.is_none()
        {
            let probes = sixdma_core::head_search::HEAD_PROBES as u64;
            insn[Stage::Shield.index()] += self.insn_head_search as u64 + probes * self.insn_head_probe as u64;
        }
        if let Some(six) = &rec.sixdma {
            insn[Stage::SixDmaAgent.index()] = self.actor(SixDmaActor::SHAPES, mode, storage[UAVS + 1]);
            let r = six.command.shield;
            // The plan's pose kept: the shield passes a move of nothing and the pose sensing
            // guard has nothing to compare (the actor's keep is a FALLBACK or a guard's hold).
            let kept_plan = six.planned && six.kept_pose && !r.has(ShieldReport::FALLBACK);
            let mut pose = if kept_plan { self.insn_planned_keep as u64 } else { self.insn_shield_pose as u64 };
            if r.has(ShieldReport::STEP_LIMITED) {
                pose += self.insn_step_bisection as u64;
            }
            if r.has(ShieldReport::POSE_LIMITED) {
                pose += self.insn_pose_bisection as u64;
            }
            if r.has(ShieldReport::ENCODER_UNCONFIRMED) {
                pose += self.insn_encoder_hedge as u64;
            }
            if r.has(ShieldReport::ENCODER_HEDGED) {
                pose += self.insn_encoder_replace as u64;
            }
            if layout == UavLayout::Station && !kept_plan {
                pose += self.insn_pose_sensing as u64;
                if r.has(ShieldReport::SENSING_GUARDED) {
                    pose += self.insn_pose_sensing_hold as u64;
                }
            }
            insn[Stage::SixDmaShield.index()] = pose;
        }
        SlotCost { insn }
    }
}

/// A slot's priced instructions per stage.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SlotCost {
    pub insn: [u64; STAGES],
}

impl SlotCost {
    /// Agents' inference plus the shields: what must fit the compute budget.
    pub fn controller_insn(&self) -> u64 {
        Stage::all().iter().filter(|s| s.is_controller()).map(|s| self.insn[s.index()]).sum()
    }
}

/// How instructions become time, and the per-slot budget.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timing {
    /// Control period (the paper's 100 Hz loop: 10 ms).
    pub period_us: f64,
    /// Share of the period the controller may use (the paper's argument: 10 %).
    pub budget_fraction: f64,
    /// Assumed core clock of the positioner's MCU.
    pub cpu_hz: f64,
    /// Assumed cycles per instruction (flash wait states, FPU and load latencies).
    pub cycles_per_insn: f64,
}

impl Default for Timing {
    fn default() -> Self {
        // The part's clock and CPI (firmware/part.toml); the paper's 100 Hz loop, 10 % of it.
        let part = crate::part::Part::shipped();
        Timing { period_us: 10_000.0, budget_fraction: 0.10, cpu_hz: part.core_clock_hz, cycles_per_insn: part.cycles_per_insn }
    }
}

impl Timing {
    pub fn budget_us(&self) -> f64 {
        self.period_us * self.budget_fraction
    }
    pub fn insn_to_us(&self, insn: u64) -> f64 {
        insn as f64 * self.cycles_per_insn / self.cpu_hz * 1e6
    }
    /// Whole microseconds of a priced slot, rounded up: the virtual clock's unit.
    pub fn insn_to_us_ceil(&self, insn: u64) -> u64 {
        self.insn_to_us(insn).ceil() as u64
    }
}
