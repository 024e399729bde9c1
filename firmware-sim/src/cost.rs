//! Deterministic per-slot compute cost: the core's priced instructions
//! ([`sixdma_core::cost`]) turned into time with the part's clock and CPI.
//! No wall time enters: the same record always costs the same.

// The prices and the slot pricing live in the core (the controller reads them for its
// allowance); this crate turns instructions into time.
pub use sixdma_core::cost::{CostModel, SLOT_BUDGET_INSN};
pub use sixdma_core::sim::SlotCost;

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
    /// The budget in instructions (the controller's allowance: `Controller::with_slot_budget_insn`).
    pub fn budget_insn(&self) -> u64 {
        (self.budget_us() * 1e-6 * self.cpu_hz / self.cycles_per_insn).round() as u64
    }
    pub fn insn_to_us(&self, insn: u64) -> f64 {
        insn as f64 * self.cycles_per_insn / self.cpu_hz * 1e6
    }
    /// Whole microseconds of a priced slot, rounded up: the virtual clock's unit.
    pub fn insn_to_us_ceil(&self, insn: u64) -> u64 {
        self.insn_to_us(insn).ceil() as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cores_slot_budget_is_the_parts() {
        // The controller's allowance (core::cost) is 1 ms of the shipped part.
        assert_eq!(Timing::default().budget_insn(), SLOT_BUDGET_INSN);
    }
}
