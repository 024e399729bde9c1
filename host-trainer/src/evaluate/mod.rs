//! Scoring: the exported controller run through the core exactly as the firmware runs it,
//! beside the baselines on the same seeds ([`episodes`], `sixdma eval`), on drawn instances
//! ([`draws`]), decomposed into where it loses ([`decompose`]), and what the 6DMA freedom is
//! worth at the optimiser ([`value`]). The input errors it applies are [`crate::scenario::perception`].
//!
//! Imports [`crate::slot`], [`crate::scenario`], [`crate::reference`] and the leaf
//! [`crate::plots`]; never [`crate::learn`] (it reads blobs, not networks) or the figures.

pub mod decompose;
pub mod draws;
pub mod episodes;
pub mod value;
