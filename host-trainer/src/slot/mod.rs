//! One slot, no episode: a geometry and its beams in, the core's numbers out. Owns the JSON
//! state of `sixdma channel` ([`state`]) and the per-slot beam optimiser of `sixdma beams`
//! ([`beams`]), the calculators python/ links.
//!
//! The bottom layer: imports nothing of this crate (only `sixdma-core`).

pub mod beams;
pub mod state;
