//! Training: TD3 / MATD3 on burn (flex CPU backend), replay, the HDRL loop ([`hdrl`]), the
//! teacher phase that clones the optimiser ([`teacher`], [`head_label`]), the learners'
//! observation and action layout ([`layout`]) and the export to the core's blobs ([`export`]).
//!
//! Imports [`crate::scenario`] and [`crate::reference`] (the teacher); never evaluation or figures.

pub mod beam_reward;
pub mod export;
pub mod hdrl;
pub mod head_label;
pub mod layout;
pub mod nets;
pub mod pendulum;
pub mod replay;
pub mod td3;
pub mod teacher;
