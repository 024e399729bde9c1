//! # sixdma-core
//!
//! The controller library that is flashed onto the 6DMA positioner's microcontroller:
//! `#![no_std]`, no allocator, every size fixed at compile time, no panics on any input.
//!
//! Data flows scenario → environment → agents ([`mlp`]) → [`shield`] → actuators; this crate
//! owns the maths of every stage that runs on the device:
//! - [`geometry`]: rotation, element positions, normal, half-space (paper eqs. 3–9);
//! - [`channel`]: LoS channel, SINR, rates, sensing SNR, power (eqs. 10–20);
//! - [`constraints`]: each constraint of (P1) as a check with its excess;
//! - [`shield`]: any proposed action → one that satisfies the hard constraints;
//! - [`mlp`]: fixed-size actor forward pass, f32 and Q16.16, weights read from flash;
//! - [`blob`]: the weight blob container (postcard body, own header, CRC-32);
//! - [`scenario`]: sizes, limits, the paper's default; [`rng`];
//! - [`slot`]: the plant-free maths of a slot (observations, action decoders with the shield);
//! - [`controller`]: the flashed controller: blobs → actors → shield, one slot from what the
//!   device measures ([`controller::SlotInput`]) to what the actuators receive
//!   ([`controller::SlotCommand`]).
//!
//! With feature `sim` (default): `env`, the MDP (the simulated plant, for the trainer and the
//! simulations), and `sim`, one slot of the controller against it, its audit and its trace.
//! The controller's modules never import them (`cargo xtask ci` checks).
//!
//! With feature `wire`: [`wire`], the UART frames between the plant and the controller-only
//! image (serde for the scenario and the slot's inputs and decisions, feature `serde`).
#![no_std]
#![deny(unsafe_code)]
#![warn(missing_docs)]
// `!(x >= limit)` is deliberate throughout: it is true for NaN, so a NaN input takes the safe
// branch. Rewriting it with partial_cmp would hide that.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::nonminimal_bool)]
// Index loops in the small dense kernels (Cholesky, Gram matrices) read like the maths.
#![allow(clippy::needless_range_loop)]

pub mod beam_head;
pub mod blob;
pub mod channel;
pub mod constraints;
pub mod controller;
pub mod cost;
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
mod dense_m4;
#[cfg(feature = "sim")]
pub mod env;
mod float;
pub mod fpu;
pub mod geometry;
pub mod hash;
#[cfg(feature = "structured-beam-head")]
pub mod head_search;
pub mod mlp;
#[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
pub mod pose_plan;
pub mod presence;
pub mod rng;
pub mod scenario;
#[cfg(feature = "serde")]
mod serde_array;
pub mod shield;
#[cfg(feature = "sim")]
pub mod sim;
mod sizes;
pub mod slot;
#[cfg(feature = "uav-stations")]
pub mod stations;
pub mod trig;
#[cfg(feature = "wire")]
pub mod wire;

pub use channel::{C32, ElementPattern, RadioParams};
pub use geometry::{Mat3, Pose, Vec3};

/// Version of the observation/action layout; part of the fingerprint so that a change of
/// layout invalidates old blobs. 2: each CSI row of o_beam is turned to a real first entry
/// (`slot::encode_observation`).
pub const OBS_LAYOUT_VERSION: u32 = 2;
/// The opt-in layout a run chooses with `sixdma train --uav-neighbours`: layout 2, and each
/// o_m also carries the other M−1 UAVs' positions relative to UAV m
/// ([`slot::uav_observation_with_neighbours`], [`scenario::UavLayout::Neighbours`]). Its blobs
/// carry their own fingerprint ([`scenario::FINGERPRINT_NEIGHBOURS`]).
pub const OBS_LAYOUT_VERSION_NEIGHBOURS: u32 = 3;
/// The opt-in layout a run chooses with `sixdma train --uav-stations`: layout 2 with p_BS in
/// each o_m replaced by UAV m's hover station ([`stations`]) and o_beam scaled by P_max
/// (`slot::write_layout_4`, core feature `uav-stations`, [`scenario::UavLayout::Station`]). Same widths as layout 2, own
/// fingerprint ([`scenario::FINGERPRINT_STATION`]).
pub const OBS_LAYOUT_VERSION_STATION: u32 = 4;
/// The opt-in layout a run chooses with `sixdma train --beam-correlation`: layout 2, and the
/// beam actor reads o_beam's CSI as row norms and normalised correlations
/// ([`beam_head::correlation_features`], [`scenario::UavLayout::Correlation`]; core feature
/// `beam-correlation`). Same widths as layout 2, own fingerprint
/// ([`scenario::FINGERPRINT_CORRELATION`]).
pub const OBS_LAYOUT_VERSION_CORRELATION: u32 = 5;

/// FNV-1a 64 over the controller's sizes: weights trained for one (N, M, J) cannot be loaded
/// into a controller built for another.
pub const fn fingerprint(antennas: usize, uavs: usize, targets: usize) -> u64 {
    fingerprint_of_layout(OBS_LAYOUT_VERSION, antennas, uavs, targets)
}

/// [`fingerprint`] for observation layout `layout` (a blob names the layout it was trained on).
pub const fn fingerprint_of_layout(layout: u32, antennas: usize, uavs: usize, targets: usize) -> u64 {
    let words = [layout, antennas as u32, uavs as u32, targets as u32];
    let mut h = hash::Fnv1a64::new();
    let mut i = 0;
    while i < words.len() {
        h.write_u32(words[i]);
        i += 1;
    }
    h.finish()
}
