//! Host side of the 6DMA-ISAC controller: the `sixdma` command's subcommands as a library,
//! so integration tests can call them without a process.
//!
//! Architecture invariant: this crate owns files, JSON and the command line; the maths is
//! `sixdma-core`'s, called exactly as the firmware calls it.
//!
//! Feature `trainer` (default): burn, [`train`] and [`figures`]. Without it the crate is the
//! calculators, scenario files, baselines and evaluation only (what python/ links).

// `!(x > 0.0)` is deliberate: it is true for NaN, so a NaN setting is refused.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod baselines;
pub mod beams;
pub mod bound;
pub mod eval;
pub mod feasibility;
#[cfg(feature = "trainer")]
pub mod figures;
pub mod perception;
pub mod planner;
pub mod presence;
pub mod scenario_file;
pub mod site;
pub mod state;
pub mod steer;
#[cfg(feature = "trainer")]
pub mod train;
pub mod value;
