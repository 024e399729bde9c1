//! Deterministic per-slot compute cost: what the slot executed (MACs of the actors that ran,
//! neurons, transcendental calls, shield work read off the shield's report), priced in
//! Cortex-M4F instructions, then turned into time with an assumed clock and CPI.
//!
//! The instruction prices are upper bounds calibrated on the firmware under QEMU
//! (`cargo xtask qemu` measures every stage of every slot and fails if this model ever
//! prices a controller stage below what QEMU executed, or more than 2x above it).
//! No wall time enters: the same record always costs the same.

use sixdma_core::controller::{InferenceMode, SlotRecord, Stage, STAGES};
use sixdma_core::mlp::Numeric;
use sixdma_core::scenario::{BeamActor, SixDmaActor, UavActor, ACTOR_HIDDEN, UAVS};
use sixdma_core::shield::ShieldReport;

/// Instruction prices (Cortex-M4F, thumbv7em-none-eabihf, firmware's release profile).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CostModel {
    /// Per multiply-accumulate, f32 forward on f32 words.
    pub insn_per_mac_f32: u32,
    /// Per multiply-accumulate, fixed forward on Q16.16 words.
    pub insn_per_mac_fixed: u32,
    /// Extra per MAC when the storage is not the forward pass's own (converted on the fly).
    pub insn_per_mac_converted: u32,
    /// Per output neuron: bias, activation, row set-up.
    pub insn_per_neuron: u32,
    /// Per `libm::tanhf` (f32 output layer).
    pub insn_per_tanhf: u32,
    /// Per observation entry: finiteness check, Q16.16 conversion.
    pub insn_per_input: u32,
    /// Per actor call: fixed overhead.
    pub insn_per_actor: u32,
    /// Layer-2 shield: action decoding, UAV channels for the MRT fallback, beam and UAV
    /// shields on the common path.
    pub insn_shield_layer2: u32,
    /// Worst case of the spacing repair rounds (when `SPACING_LIMITED` is reported).
    pub insn_spacing_repair: u32,
    /// MRT fallback of the beam shield (when `FALLBACK` is reported).
    pub insn_mrt_fallback: u32,
    /// 6DMA shield: proposal, blocking test, clamps and the two admissibility tests.
    pub insn_shield_pose: u32,
    /// The 16-step bisection along the pose path (when `POSE_LIMITED` is reported).
    pub insn_pose_bisection: u32,
    /// The 20-step bisection of the centre's move (when `REACH_CLAMPED` is reported).
    pub insn_reach_bisection: u32,
}

impl CostModel {
    /// Prices calibrated under QEMU (mps2-an386, `-icount shift=0`); see firmware-sim/README.md.
    pub const CORTEX_M4F: CostModel = CostModel {
        insn_per_mac_f32: 4,
        insn_per_mac_fixed: 9,
        insn_per_mac_converted: 24,
        insn_per_neuron: 40,
        insn_per_tanhf: 160,
        insn_per_input: 40,
        insn_per_actor: 600,
        insn_shield_layer2: 9_000,
        insn_spacing_repair: 20_000,
        insn_mrt_fallback: 2_500,
        insn_shield_pose: 9_000,
        insn_pose_bisection: 40_000,
        insn_reach_bisection: 12_000,
    };

    fn actor(&self, inputs: usize, outputs: usize, macs: usize, mode: InferenceMode, storage: Numeric) -> u64 {
        let native = matches!((mode, storage), (InferenceMode::F32, Numeric::F32) | (InferenceMode::Fixed, Numeric::Q16_16));
        let per_mac = match mode {
            InferenceMode::F32 => self.insn_per_mac_f32,
            InferenceMode::Fixed => self.insn_per_mac_fixed,
        } + if native { 0 } else { self.insn_per_mac_converted };
        let neurons = 2 * ACTOR_HIDDEN + outputs;
        let tanh = if mode == InferenceMode::F32 { outputs as u64 * self.insn_per_tanhf as u64 } else { 0 };
        macs as u64 * per_mac as u64
            + neurons as u64 * self.insn_per_neuron as u64
            + inputs as u64 * self.insn_per_input as u64
            + tanh
            + self.insn_per_actor as u64
    }

    /// Instructions of every stage the record executed (indexed by [`Stage::index`]); plant
    /// and audit stages are not priced (they are not flight code).
    pub fn slot(&self, rec: &SlotRecord, mode: InferenceMode, storage: &[Numeric; UAVS + 2]) -> SlotCost {
        let mut insn = [0u64; STAGES];
        for m in 0..UAVS {
            insn[Stage::UavAgent(m as u8).index()] = self.actor(
                UavActor::SHAPES[0].inputs as usize,
                UavActor::SHAPES[2].outputs as usize,
                UavActor::MACS,
                mode,
                storage[m],
            );
        }
        insn[Stage::BeamAgent.index()] =
            self.actor(BeamActor::SHAPES[0].inputs as usize, BeamActor::SHAPES[2].outputs as usize, BeamActor::MACS, mode, storage[UAVS]);
        let c = &rec.command;
        let mut shield = self.insn_shield_layer2 as u64;
        if c.shield_uav.has(ShieldReport::SPACING_LIMITED) {
            shield += self.insn_spacing_repair as u64;
        }
        if c.shield_beam.has(ShieldReport::FALLBACK) {
            shield += self.insn_mrt_fallback as u64;
        }
        insn[Stage::Shield.index()] = shield;
        if let Some(six) = &rec.sixdma {
            insn[Stage::SixDmaAgent.index()] = self.actor(
                SixDmaActor::SHAPES[0].inputs as usize,
                SixDmaActor::SHAPES[2].outputs as usize,
                SixDmaActor::MACS,
                mode,
                storage[UAVS + 1],
            );
            let r = six.command.shield;
            let mut pose = self.insn_shield_pose as u64;
            if r.has(ShieldReport::POSE_LIMITED) {
                pose += self.insn_pose_bisection as u64;
            }
            if r.has(ShieldReport::REACH_CLAMPED) {
                pose += self.insn_reach_bisection as u64;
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
        // A 168 MHz Cortex-M4F (STM32F4 class), CPI 1.5: a pessimistic figure for code that
        // streams weights out of flash through a 5-wait-state bus with a prefetch buffer.
        Timing { period_us: 10_000.0, budget_fraction: 0.10, cpu_hz: 168e6, cycles_per_insn: 1.5 }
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
