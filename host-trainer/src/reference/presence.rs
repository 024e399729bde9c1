//! The optimisers on the active set (issue 23): a UAV not in the system is not a user. The
//! beam optimisers see only the present UAVs' rows, and their beams come back as M rows with
//! zeros for the absent; with nobody present, the one stream carries the core's sensing beam
//! (`shield::sensing_only_beams`, what the controller sends).

use sixdma_core::geometry::Pose;
use sixdma_core::presence::ActiveUavs;
use sixdma_core::scenario::{ANTENNAS, Scenario, TARGETS, UAVS};
use sixdma_core::{C32, Vec3};

use crate::scenario::feasibility::scenario_geometry;
use crate::slot::state::Geometry;

/// The present UAVs' positions, in index order.
pub fn present_positions(uav_m: &[Vec3; UAVS], active: ActiveUavs) -> Vec<Vec3> {
    (0..UAVS).filter(|&m| active.contains(m)).map(|m| uav_m[m]).collect()
}

/// The geometry of the present UAVs only (rows in index order).
pub fn present_geometry(s: &Scenario, pose: &Pose, uav_m: &[Vec3; UAVS], active: ActiveUavs) -> Result<Geometry, String> {
    scenario_geometry(s, pose, &present_positions(uav_m, active))
}

/// `K × N` beams of the present UAVs (index order) as `M × N` rows, zeros for the absent.
pub fn scatter_beams(present: &[C32], active: ActiveUavs) -> Vec<C32> {
    let zero = C32::new(0.0, 0.0);
    let mut out = vec![zero; UAVS * ANTENNAS];
    let mut rows = present.chunks_exact(ANTENNAS);
    for m in (0..UAVS).filter(|&m| active.contains(m)) {
        if let Some(row) = rows.next() {
            out[m * ANTENNAS..(m + 1) * ANTENNAS].copy_from_slice(row);
        }
    }
    out
}

/// With nobody to serve: the core's sensing beam on stream 0 (M × N rows), and whether it
/// meets `gamma_min` (linear mean over the targets).
pub fn sensing_only(s: &Scenario, geo: &Geometry, gamma_min: f64) -> (Vec<C32>, bool) {
    let mut h_target = [[C32::new(0.0, 0.0); ANTENNAS]; TARGETS];
    for (row, src) in h_target.iter_mut().zip(geo.h_target.chunks_exact(ANTENNAS)) {
        row.copy_from_slice(src);
    }
    let beams: [[C32; ANTENNAS]; UAVS] = sixdma_core::shield::sensing_only_beams(&h_target, s.limits.tx_power_w_max);
    let mut snr = [0.0f32; TARGETS];
    let flat = beams.as_flattened();
    let _ = sixdma_core::channel::sensing_snr_into(&geo.h_target, flat, ANTENNAS, s.radio.noise_sense_w, &mut snr);
    let mean = snr.iter().sum::<f32>() as f64 / TARGETS.max(1) as f64;
    (flat.to_vec(), TARGETS == 0 || mean >= gamma_min)
}

/// Salt of the presence draws, so they are independent of the mission draws of the same seed.
const PRESENCE_SALT: u64 = 0x5052_4553_454e_4345;

/// The windows an episode with environment seed `seed` trains on (`sixdma train --presence`,
/// issue 23). Half the episodes: K uniform in 1..=M UAVs, a uniform subset of that size, each
/// there for the whole episode (the shapes of `eval --active-uavs`, with every agent absent
/// in some). The other half: every UAV joins in the first quarter of the episode and leaves in
/// the last quarter (the shapes of `scenarios/traffic.toml`); a window too short for its
/// mission, or a scenario that already has windows, is kept as the scenario has it. Seeded:
/// the same seed, the same windows.
pub fn draw_windows(s: &Scenario, seed: u64) -> Scenario {
    let full = [0, s.slots as u32];
    if s.uav_window_slots.iter().any(|w| *w != full) {
        return *s;
    }
    let mut rng = sixdma_core::rng::SplitMix64::new(seed ^ PRESENCE_SALT);
    let mut below = |n: u64| if n == 0 { 0 } else { ((rng.unit_f32() as f64 * n as f64) as u64).min(n - 1) };
    let mut out = *s;
    if below(2) == 0 {
        let k = 1 + below(UAVS as u64) as usize;
        let mut order: [usize; UAVS] = core::array::from_fn(|m| m);
        for i in (1..UAVS).rev() {
            order.swap(i, below(i as u64 + 1) as usize);
        }
        for (rank, m) in order.iter().enumerate() {
            out.uav_window_slots[*m] = if rank < k { full } else { [0, 0] };
        }
    } else {
        let quarter = (s.slots / 4) as u64;
        for m in 0..UAVS {
            let join = below(quarter + 1) as u32;
            let leave = s.slots as u32 - below(quarter + 1) as u32;
            let before = out.uav_window_slots[m];
            out.uav_window_slots[m] = [join, leave];
            if out.validate().is_err() {
                out.uav_window_slots[m] = before;
            }
        }
    }
    out
}
