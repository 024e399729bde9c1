//! Host side of the 6DMA-ISAC controller: the `sixdma` command's subcommands as a library,
//! so integration tests can call them without a process.
//!
//! Architecture invariant: this crate owns files, JSON and the command line; the maths is
//! `sixdma-core`'s, called exactly as the firmware calls it.
//!
//! The parts, bottom up: [`slot`] (one slot's channel and beams), [`scenario`] (the file, the
//! site distribution, feasibility, input errors), [`reference`](mod@reference) (the baselines, the planner,
//! the bound), [`evaluate`] (the exported controller through the core), [`learn`] (TD3/MATD3,
//! the teacher, export), [`plots`] (PNG/SVG drawing, a leaf) and [`figures`] (the paper's
//! Section V as jobs and a render).
//!
//! Feature `trainer` (default): burn, [`learn`], [`plots`] and [`figures`]. Without it the crate
//! is the calculators, scenario files, baselines and evaluation only (what python/ links).

// `!(x > 0.0)` is deliberate: it is true for NaN, so a NaN setting is refused.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

// Layers, bottom up: slot < scenario < reference < (plots) < evaluate, learn < figures;
// standing runs the `sixdma` binary and imports none of them. A
// module imports only layers below its own (`cargo xtask modules` checks the file graph).
pub mod evaluate;
#[cfg(feature = "trainer")]
pub mod figures;
#[cfg(feature = "trainer")]
pub mod learn;
#[cfg(feature = "trainer")]
pub mod plots;
pub mod reference;
pub mod scenario;
pub mod slot;
pub mod standing;
