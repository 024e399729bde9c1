//! What the deciders face: the scenario file (TOML ↔ the core's `Scenario`, [`file`](mod@file)), a
//! site's distribution of instances ([`site`]), the feasibility of the sensing constraint
//! ([`feasibility`], `sixdma scenario check`) and the imperfect information a decider sees
//! ([`perception`]).
//!
//! Imports only [`crate::slot`]; never the reference solvers, evaluation, learning or figures.

pub mod feasibility;
pub mod file;
pub mod perception;
pub mod site;
