//! The build's sizes: every array of the controller is fixed-size, and the weight blobs'
//! fingerprint pins them (change them here and rebuild to study other sizes). The bottom of
//! the module graph: it imports nothing of the crate. [`crate::scenario`] re-exports them.

/// N: antennas on the surface.
pub const ANTENNAS: usize = 4;
/// M: UAVs served.
pub const UAVS: usize = 4;
/// J: sensing targets.
pub const TARGETS: usize = 3;

/// o_m = {p_m, p_BS, p_m^end, t}.
pub const OBS_UAV: usize = 10;
/// Entries the neighbours add to o_m ([`crate::scenario::UavLayout::Neighbours`]): the other M−1 UAVs'
/// positions relative to UAV m.
pub const OBS_NEIGHBOURS: usize = 3 * (UAVS - 1);
/// o_m with its neighbours: {p_m, p_BS, p_m^end, t, p_k − p_m for k ≠ m}.
pub const OBS_UAV_NEIGHBOURS: usize = OBS_UAV + OBS_NEIGHBOURS;
/// o_beam = {H_c, H_s} as real and imaginary parts.
pub const OBS_BEAM: usize = 2 * ANTENNAS * (UAVS + TARGETS);
/// o_6DMA = {p_BS, p_1 … p_M}.
pub const OBS_SIXDMA: usize = 3 + 3 * UAVS;
/// UAV action: direction (3, normalised by the environment) and speed.
pub const ACT_UAV: usize = 4;
/// Beam action: 2NM reals → W at full power.
pub const ACT_BEAM: usize = 2 * ANTENNAS * UAVS;
/// 6DMA action: rotation change (3), rod azimuth, rod tilt, rod length.
pub const ACT_SIXDMA: usize = 6;
// The layouts the constants above count (`Env::observe_with_channels`, the action decoders).
const _: () = assert!(OBS_UAV == 3 + 3 + 3 + 1, "o_m: p_m, p_BS, p_m^end, t");
const _: () = assert!(ACT_UAV == 3 + 1, "direction, speed");
const _: () = assert!(ACT_SIXDMA == 3 + 3, "rotation change, azimuth, tilt, length");

/// Outputs of a structured beam actor: a power share and a λ per UAV.
pub const HEAD_PARAMS: usize = 2 * UAVS;
