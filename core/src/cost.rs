//! The controller's per-slot compute, priced: what a slot executed (the MACs of the actors
//! that ran, the observations, the shields' work read off their reports, the head search's
//! probes), in Cortex-M4F instructions. The prices are upper bounds calibrated on the firmware
//! under QEMU (`cargo xtask qemu` and `cargo xtask hil` measure every stage of every slot and
//! fail if a price is ever below what QEMU executed).
//!
//! The controller reads the same prices to keep every slot within its budget
//! ([`SLOT_BUDGET_INSN`]): the stages whose work depends on the input take what the slot has
//! left ([`CostModel::search_allowance`]), so the bound holds by construction.
//! No wall time enters: the same record always costs the same.

use crate::beam_head::BeamHead;
use crate::mlp::{InferenceMode, LayerShape, Numeric};
use crate::scenario::{SixDmaActor, UAVS, UavActor, UavLayout};
use crate::shield::ShieldReport;
use crate::slot::Layer2Command;

/// The slot's compute budget in instructions: 1 ms (10 % of the 10 ms slot) at the part's
/// 168 MHz and 1.5 cycles per instruction (firmware/part.toml, the figures' owner; firmware-sim
/// checks this constant against it).
pub const SLOT_BUDGET_INSN: u64 = 112_000;

/// What the structured head's search ran in a slot (the controller's allowance decides).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SearchRun {
    /// The search's two starts ran (the scorer, the actor's and the kept parameters' beams).
    pub ran: bool,
    /// Coordinate probes after them (at most [`crate::head_search::HEAD_PROBES`]).
    pub probes: u8,
    /// The sensing guard after the search changed the beams (the winner still missed Γ_min,
    /// or the shield's beams went out): its blend along the search's direction ran.
    pub guarded_after: bool,
}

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
    /// Per actor call: fixed overhead, by pass `[f32, fixed]`.
    pub insn_per_actor: [u32; 2],
    /// The 6DMA agent's stage when the mission's plan decides the pose and the actor does not
    /// run (its all-NaN action; QEMU: 24 to 30).
    pub insn_actor_skipped: u32,
    /// The layer-2 observations (`Stage::Observe`): the fixes' resolution, the array's placed
    /// elements, the channels of every UAV and target, the CSI's plausibility test and the
    /// encoding; in every slot, safe mode included.
    pub insn_observe: u32,
    /// ... and a site controller's (layout 4) hover-station assignment and its encoding.
    pub insn_observe_stations: u32,
    /// o_6DMA from the positions (`Stage::SixDmaObserve`), in a 6DMA slot.
    pub insn_sixdma_observe: u32,
    /// The structured beam head's closed form (`core::beam_head`): the N×N matrix, its
    /// Cholesky factor, M solves and 2M `expf`; added to the beam agent's stage.
    pub insn_structured_head: u32,
    /// Layer-2 shield on the common path: action decoding, beam and UAV shields, verification,
    /// the sensing guard's test, and the allowance's own arithmetic.
    pub insn_shield_layer2: u32,
    /// Each round of the spacing repair that found a pair too close
    /// (`Layer2Command::spacing_rounds`): the moves advanced, the pairwise test and the
    /// obstacles' (about 350 instructions on the Cortex-M4F for four UAVs), priced at twice
    /// that. The round that finds none is in [`Self::insn_shield_layer2`].
    pub insn_spacing_round: u32,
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
    /// The sensing guard after a head search (which hands it the slot's sensing direction):
    /// its test, and when the search's winner still misses Γ_min, the blend along that
    /// direction (no Gram-matrix squarings).
    pub insn_sensing_guard_along: u32,
    /// The guard's serving step when even full sensing misses Γ_min (`SENSING_GUARDED` and the
    /// slot short of Γ_min: every watt to the strongest UAV, `shield::guard_sensing_serving`).
    /// Not measured on QEMU (its episodes meet Γ_min): 380 B of code, M rows of 2N complex
    /// multiply-adds and one of N scalings, ≈ 500 instructions, priced at twice that.
    pub insn_sensing_serve: u32,
    /// A structured head's search, its starts ([`SearchRun::ran`]): the slot's sensing
    /// direction, the actor's and the kept parameters' candidates (each a closed form, the
    /// guard and a scoring). QEMU, the main job's blobs: a shield stage with the starts alone
    /// measures up to 30 100, the common path about 8 500 of it.
    pub insn_head_search: u32,
    /// Each probe the search ran ([`SearchRun::probes`]): one closed form, the guard and one
    /// scoring (QEMU: 8 400 to 9 500).
    pub insn_head_probe: u32,
    /// 6DMA shield: proposal, blocking test, clamps, the rod projection and its step
    /// bisection, the two admissibility tests (each the normal alone: 3 f32 `sincosf`), and
    /// the chosen move's half-way pose (one more projection, normal and point test; F4).
    /// Measured up to 5 411 on QEMU (`cargo xtask hil --replay-campaign 24:3 --presence`, Q16.16).
    pub insn_shield_pose: u32,
    /// A 6DMA decision that keeps the mission plan's pose (QEMU: 3 760 to 10 720 instructions).
    pub insn_planned_keep: u32,
    /// The bisection of the centre's move to the per-update step
    /// ([`crate::shield::STEP_BISECTIONS`] steps, when
    /// `STEP_LIMITED` is reported).
    pub insn_step_bisection: u32,
    /// The bisection along the pose path (when `POSE_LIMITED` is reported):
    /// [`crate::shield::POSE_BISECTIONS`] more admissibility tests.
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
    /// ... and when that pose fell short (`SENSING_GUARDED` on the pose's report): the
    /// clearance test, and the current pose's capability when the state does not know it
    /// (about 1 500 and 4 000 instructions; the pose sensing price has room for the rest).
    pub insn_pose_sensing_hold: u32,
}

impl CostModel {
    /// Prices calibrated under QEMU (netduinoplus2, `-icount shift=0`, both passes, both
    /// storages, both beam heads): each is an upper bound of what was measured, within 10 %
    /// for the actors (firmware-sim/README.md, "Cost model"). f32: 1.47 per kernel MAC (the
    /// assembly kernel's 39 instructions per 32 MACs plus its per-block reduction), 6.5 per
    /// MAC outside it (short loops with their set-up), 400 per actor (the 32-32 UAV actor
    /// measures 3 464). Fixed: 2.2 per MAC (the M4's `SMLAL` kernel, 6 instructions per 4
    /// MACs, with its per-row set-up and the row's rounding, saturation and activation) and
    /// 2 900 per actor (its layers' bound checks and set-up: the UAV actor measures 6 667, the
    /// structured beam agent 24 958, a random 6DMA actor 16 607). The converting storages 50 and 113.5.
    pub const CORTEX_M4F: CostModel = CostModel {
        milli_insn_per_mac: [[1_470, 50_000], [113_500, 2_200]],
        milli_insn_per_mac_f32_rest: 6_500,
        insn_per_neuron: [8, 12],
        insn_per_tanhf: 25,
        insn_per_input: [6, 30],
        insn_per_actor: [400, 2_900],
        insn_actor_skipped: 100,
        insn_observe: 13_000,
        insn_observe_stations: 3_500,
        insn_sixdma_observe: 1_600,
        insn_structured_head: 3_000,
        insn_shield_layer2: 10_300,
        insn_spacing_round: 700,
        insn_mrt_fallback: 3_000,
        insn_second_plane: 9_000,
        insn_sensing_guard: 9_600,
        insn_sensing_guard_along: 4_000,
        insn_sensing_serve: 1_000,
        insn_head_search: 23_500,
        insn_head_probe: 9_800,
        insn_shield_pose: 6_000,
        insn_planned_keep: 11_000,
        insn_step_bisection: 5_800,
        insn_pose_bisection: 9_000,
        insn_encoder_hedge: 5_500,
        insn_encoder_replace: 3_000,
        insn_pose_sensing: 8_000,
        insn_pose_sensing_hold: 5_000,
    };

    /// One actor's forward pass of `shapes` in `mode` on weights stored as `storage`.
    pub fn actor(&self, shapes: [LayerShape; 3], mode: InferenceMode, storage: Numeric) -> u64 {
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
            + self.insn_per_actor[m] as u64
    }

    /// The layer-2 shield stage: action decoding, beam and UAV shields, verification, the
    /// repairs `c` reports, and the sensing guard (`sensing_short`: the slot still missed
    /// Γ_min, so the guard's serving step ran). After a head search (`search`) the guard has
    /// the search's sensing direction; the search's own price is [`CostModel::search`].
    pub fn shield_layer2(&self, c: &Layer2Command, sensing_short: bool, search: SearchRun) -> u64 {
        let mut shield = self.shield_layer2_hard(c);
        // After a search the candidates carry their guarded beams: the guard blends again only
        // when it changed the winner.
        let blended = if search.ran { search.guarded_after } else { c.shield_beam.has(ShieldReport::SENSING_GUARDED) };
        if blended {
            shield += if search.ran { self.insn_sensing_guard_along } else { self.insn_sensing_guard } as u64;
            if sensing_short {
                shield += self.insn_sensing_serve as u64;
            }
        }
        shield + self.search(search)
    }

    /// The layer-2 shield's hard-constraint part: everything but the sensing guard and the
    /// head search, with the repairs `c` reports.
    pub fn shield_layer2_hard(&self, c: &Layer2Command) -> u64 {
        let mut shield = self.insn_shield_layer2 as u64;
        shield += c.spacing_rounds as u64 * self.insn_spacing_round as u64;
        if c.shield_beam.has(ShieldReport::FALLBACK) {
            shield += self.insn_mrt_fallback as u64;
        }
        if c.shield_uav.has(ShieldReport::ENCODER_UNCONFIRMED) {
            shield += self.insn_second_plane as u64;
        }
        shield
    }

    /// The beam agent's stage: its actor and a structured head's closed form.
    pub fn beam_agent(&self, mode: InferenceMode, storage: Numeric, head: BeamHead) -> u64 {
        let closed_form = if head == BeamHead::Structured { self.insn_structured_head as u64 } else { 0 };
        self.actor(head.shapes(), mode, storage) + closed_form
    }

    /// The layer-2 agents of a slot: the actors of the UAVs that are not `absent` and the beam
    /// agent.
    pub fn layer2_agents(&self, absent: &[bool; UAVS], mode: InferenceMode, storage: &[Numeric; UAVS + 2], head: BeamHead) -> u64 {
        self.layer2_agents_running(absent, true, mode, storage, head)
    }

    /// [`Self::layer2_agents`] for the UAV agents not in `idle` (absent, or holding their last
    /// action) and the beam agent when `beam` runs.
    pub fn layer2_agents_running(
        &self,
        idle: &[bool; UAVS],
        beam: bool,
        mode: InferenceMode,
        storage: &[Numeric; UAVS + 2],
        head: BeamHead,
    ) -> u64 {
        let uavs: u64 = (0..UAVS).filter(|m| !idle[*m]).map(|m| self.actor(UavActor::SHAPES, mode, storage[m])).sum();
        uavs + if beam { self.beam_agent(mode, storage[UAVS], head) } else { 0 }
    }

    /// A head search's price: its starts, and each probe.
    pub fn search(&self, search: SearchRun) -> u64 {
        if search.ran { self.insn_head_search as u64 + search.probes as u64 * self.insn_head_probe as u64 } else { 0 }
    }

    /// The pose half of a 6DMA slot, by stage: o_6DMA, the 6DMA actor (`storage`: its
    /// weights'), and the pose shield with the work its report `r` shows, for a controller on
    /// observation layout `layout`. `kept_plan`: the decision kept the mission plan's pose
    /// (the shield passed a move of nothing, and the pose sensing guard had nothing to compare).
    /// `actor`: the 6DMA actor ran (not when the plan decided the pose).
    pub fn pose_half(
        &self,
        r: ShieldReport,
        kept_plan: bool,
        actor: bool,
        mode: InferenceMode,
        storage: Numeric,
        layout: UavLayout,
    ) -> [u64; 3] {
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
        let agent = if actor { self.actor(SixDmaActor::SHAPES, mode, storage) } else { self.insn_actor_skipped as u64 };
        [self.insn_sixdma_observe as u64, agent, pose]
    }

    /// The worst of a layer-2 shield and its guard but for the spacing repair's rounds and the
    /// head search (which take what the slot leaves): the common path, the beams' fallback,
    /// with `second_plane` the UAV moves against every pose hypothesis, and the guard.
    pub fn layer2_worst_but_rounds(&self, second_plane: bool) -> u64 {
        (self.insn_shield_layer2 + self.insn_mrt_fallback) as u64
            + if second_plane { self.insn_second_plane as u64 } else { 0 }
            + self.sensing_guard_worst(false)
    }

    /// The sensing guard's worst price: its blend (`along`: with a head search's sensing
    /// direction at hand) and its serving step.
    pub fn sensing_guard_worst(&self, along: bool) -> u64 {
        (if along { self.insn_sensing_guard_along } else { self.insn_sensing_guard } + self.insn_sensing_serve) as u64
    }

    /// The layer-2 observation stage of a controller on observation layout `layout`.
    pub fn observe(&self, stations: bool) -> u64 {
        self.insn_observe as u64 + if stations { self.insn_observe_stations as u64 } else { 0 }
    }

    /// The head search a slot can afford (the allowance, module docs): `spent_insn` priced so
    /// far in the slot (and what must follow the search, kept in reserve), of `budget_insn`.
    /// `None`: not even the starts fit (the shield's beams go to the guard as they are); else
    /// the search with as many of `probes_max` probes as fit.
    pub fn search_allowance(&self, budget_insn: u64, spent_insn: u64, probes_max: usize) -> Option<SearchRun> {
        let left = budget_insn.checked_sub(spent_insn)?;
        let after_starts = left.checked_sub(self.insn_head_search as u64)?;
        let probes = (after_starts / self.insn_head_probe as u64).min(probes_max as u64);
        Some(SearchRun { ran: true, probes: probes as u8, guarded_after: false })
    }
}

/// A layer-2 half's allowance ([`CostModel::search_allowance`] and the spacing repair's
/// rounds), from what the slot has spent before the shield (`before_insn`: the pose half, the
/// observations, the agents) and the worst of the rest but the rounds and the search.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Allowance {
    before_insn: u64,
    budget_insn: u64,
    /// The rest fits at its worst: the rounds and the search take what it leaves. Else every
    /// stage runs in full (a pass or a slot the allowance cannot bring within the budget).
    pub bounded: bool,
    /// Rounds of the spacing repair the slot can afford (all of them when not bounded).
    pub max_spacing_rounds: usize,
}

impl Allowance {
    /// The allowance of a slot with `budget_insn`: `before_insn` spent before the shield,
    /// `second_plane` when the UAV moves must suit more than one pose plane.
    pub fn new(model: &CostModel, budget_insn: u64, before_insn: u64, second_plane: bool) -> Self {
        let fixed = before_insn + model.layer2_worst_but_rounds(second_plane);
        let bounded = fixed <= budget_insn;
        let max_spacing_rounds = if bounded { ((budget_insn - fixed) / model.insn_spacing_round as u64) as usize } else { usize::MAX };
        Allowance { before_insn, budget_insn, bounded, max_spacing_rounds }
    }

    /// The head search the slot can afford after the shield's `command`, with the guard after
    /// it in reserve (all `probes_max` probes when not bounded).
    pub fn search(&self, model: &CostModel, command: &Layer2Command, probes_max: usize) -> Option<SearchRun> {
        if !self.bounded {
            return Some(SearchRun { ran: true, probes: probes_max as u8, guarded_after: false });
        }
        let spent = self.before_insn + model.shield_layer2_hard(command) + model.sensing_guard_worst(true);
        model.search_allowance(self.budget_insn, spent, probes_max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_search_takes_what_is_left() {
        let m = CostModel::CORTEX_M4F;
        let (starts, probe) = (m.insn_head_search as u64, m.insn_head_probe as u64);
        // Nothing left for the starts: no search.
        assert_eq!(m.search_allowance(100_000, 100_000 - starts + 1, 2), None);
        assert_eq!(m.search_allowance(100_000, 100_001, 2), None);
        // The starts and every probe that fits, up to the most asked for.
        let run = |spent| m.search_allowance(100_000, spent, 2).map(|r| r.probes);
        assert_eq!(run(100_000 - starts), Some(0));
        assert_eq!(run(100_000 - starts - probe), Some(1));
        assert_eq!(run(100_000 - starts - 2 * probe), Some(2));
        assert_eq!(run(0), Some(2));
        // What it allows is what it prices, within what was left.
        for spent in [0, 40_000, 60_000, 70_000, 80_000] {
            if let Some(r) = m.search_allowance(100_000, spent, 2) {
                assert!(spent + m.search(r) <= 100_000);
            }
        }
    }

    #[test]
    fn the_guard_after_a_search_is_priced_only_when_it_blended() {
        let m = CostModel::CORTEX_M4F;
        let mut c = crate::slot::Layer2Command {
            beams: [[crate::C32::new(0.0, 0.0); crate::scenario::ANTENNAS]; UAVS],
            velocity_mps: [crate::Vec3::zeros(); UAVS],
            shield_beam: ShieldReport(ShieldReport::SENSING_GUARDED),
            shield_uav: ShieldReport(0),
            collision_proposed: [false; UAVS],
            spacing_rounds: 0,
        };
        let searched = SearchRun { ran: true, probes: 0, guarded_after: false };
        let base = m.shield_layer2_hard(&c);
        assert_eq!(m.shield_layer2(&c, false, searched), base + m.search(searched));
        let blended = SearchRun { guarded_after: true, ..searched };
        assert_eq!(m.shield_layer2(&c, false, blended), base + m.search(searched) + m.insn_sensing_guard_along as u64);
        // Without a search the guard computes its own direction.
        assert_eq!(m.shield_layer2(&c, true, SearchRun::default()), base + m.sensing_guard_worst(false));
        // Each spacing round is priced.
        c.spacing_rounds = 3;
        assert_eq!(m.shield_layer2_hard(&c), base + 3 * m.insn_spacing_round as u64);
    }

    /// The deadline by construction, for the shipped numeric (f32 on f32 weights): the worst
    /// pose half (every bisection, both encoder hedges, the pose sensing guard and its hold)
    /// followed by a layer-2 half that has shed every agent still fits the budget with the
    /// worst of the rest (the second plane, the fallback, the guard). So shedding (the
    /// controller's `shed_agents`) can always bound a slot, whatever its input or fault.
    #[test]
    fn a_slot_that_sheds_every_agent_fits_after_the_worst_pose_half() {
        let m = CostModel::CORTEX_M4F;
        let every = ShieldReport(
            ShieldReport::STEP_LIMITED
                | ShieldReport::POSE_LIMITED
                | ShieldReport::ENCODER_UNCONFIRMED
                | ShieldReport::ENCODER_HEDGED
                | ShieldReport::SENSING_GUARDED,
        );
        let pose: u64 = m.pose_half(every, false, true, InferenceMode::F32, Numeric::F32, UavLayout::Station).iter().sum();
        let storage = [Numeric::F32; UAVS + 2];
        let shed = m.layer2_agents_running(&[true; UAVS], false, InferenceMode::F32, &storage, BeamHead::Structured);
        assert_eq!(shed, 0);
        let before = pose + m.observe(true) + shed;
        let a = Allowance::new(&m, SLOT_BUDGET_INSN, before, true);
        assert!(a.bounded, "worst pose half {pose}, then {} of layer 2", m.layer2_worst_but_rounds(true));
        // And with every agent it does not: shedding is what bounds it.
        let all = m.layer2_agents(&[false; UAVS], InferenceMode::F32, &storage, BeamHead::Structured);
        assert!(!Allowance::new(&m, SLOT_BUDGET_INSN, pose + m.observe(true) + all, true).bounded);
    }
}
