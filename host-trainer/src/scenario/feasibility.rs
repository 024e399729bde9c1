//! `sixdma scenario check`: is the sensing constraint feasible, and is it binding?
//! (NOTES §2: the link budget decides; this report makes it visible for any scenario.)

use serde::Serialize;
use sixdma_core::channel::lin_to_db;
use sixdma_core::scenario::{Scenario, UAVS};
use sixdma_core::shield::mrt_beams;
use sixdma_core::{C32, Pose, Vec3};

use crate::slot::beams;
use crate::slot::state::{Geometry, evaluate};

/// Channels of a scenario for a pose and UAV positions.
pub fn scenario_geometry(s: &Scenario, pose: &Pose, uavs_m: &[Vec3]) -> Result<Geometry, String> {
    let elements: Vec<Vec3> = s.elements_local_m.iter().map(|e| Vec3::from(*e)).collect();
    Geometry::new(s.radio, pose.center_m, pose.rotation_rad, &elements, uavs_m.to_vec(), s.targets_m.to_vec())
}

/// MRT at full power split equally, the communication-only beam (one row per UAV of `geo`).
pub fn mrt(geo: &Geometry, power_w_max: f32) -> Vec<C32> {
    let n = geo.antennas();
    let mut h = [[C32::new(0.0, 0.0); sixdma_core::scenario::ANTENNAS]; UAVS];
    for (row, src) in h.iter_mut().zip(geo.h_uav.chunks_exact(n)) {
        row.copy_from_slice(src);
    }
    // Rows beyond the geometry's UAVs (fewer than M present) are zero and get no power.
    mrt_beams(&h, power_w_max).as_flattened()[..geo.h_uav.len().min(UAVS * n)].to_vec()
}

#[derive(Debug, Serialize)]
pub struct TargetLine {
    pub position_m: [f32; 3],
    pub distance_m: f32,
    /// All power on this target alone.
    pub snr_db_best: f32,
}

#[derive(Debug, Serialize)]
pub struct FeasibilityReport {
    pub gamma_min_db: f32,
    pub targets: Vec<TargetLine>,
    /// Largest mean sensing SNR any beams reach at full power, from the rest pose.
    pub mean_snr_db_max: f32,
    pub feasible: bool,
    /// Mean sensing SNR of communication-only MRT beams at the start positions.
    pub mean_snr_db_comm_only_start: f32,
    /// Worst and best of that along the straight start→end flights.
    pub mean_snr_db_comm_only_min: f32,
    pub mean_snr_db_comm_only_max: f32,
    /// Comm-only beams miss Γ_min somewhere: the constraint binds.
    pub binding: bool,
    /// Sum rate of the optimiser's beams at the start positions, and of MRT.
    pub sum_rate_bps_hz_optimised_start: f32,
    pub sum_rate_bps_hz_mrt_start: f32,
    /// Single-user SNR bound P‖h_m‖²/σ² per UAV at its start, dB.
    pub uav_snr_db_bound_start: Vec<f32>,
}

pub fn check(s: &Scenario) -> Result<FeasibilityReport, String> {
    let gamma = s.limits.sensing_snr_min;
    let p = s.limits.tx_power_w_max;
    let pose = s.rest_pose;
    let geo = scenario_geometry(s, &pose, &s.uav_start_m)?;
    let n = geo.antennas();
    let targets = s
        .targets_m
        .iter()
        .zip(geo.h_target.chunks_exact(n))
        .map(|(t, h)| TargetLine {
            position_m: [t.x, t.y, t.z],
            distance_m: (t - pose.center_m).norm(),
            snr_db_best: lin_to_db(p * h.iter().map(|c| c.norm_sqr()).sum::<f32>() / s.radio.noise_sense_w),
        })
        .collect();
    let solution = beams::optimise(&geo, p as f64, gamma as f64)?;
    let mean_snr_db_max = lin_to_db(solution.sensing_snr_mean_max.unwrap_or(0.0) as f32);
    let mrt_start = evaluate(&geo, &mrt(&geo, p))?;
    let mut lo = f32::INFINITY;
    let mut hi = f32::NEG_INFINITY;
    for k in 0..=s.slots {
        let f = k as f32 / s.slots as f32;
        let uavs: Vec<Vec3> = s.uav_start_m.iter().zip(s.uav_end_m.iter()).map(|(a, b)| a + (b - a) * f).collect();
        let g = scenario_geometry(s, &pose, &uavs)?;
        let db = evaluate(&g, &mrt(&g, p))?.sensing_snr_mean_db.unwrap_or(f32::NEG_INFINITY);
        lo = lo.min(db);
        hi = hi.max(db);
    }
    let gamma_db = lin_to_db(gamma);
    Ok(FeasibilityReport {
        gamma_min_db: gamma_db,
        targets,
        mean_snr_db_max,
        feasible: solution.sensing_snr_mean_max.is_some_and(|m| m >= gamma as f64),
        mean_snr_db_comm_only_start: mrt_start.sensing_snr_mean_db.unwrap_or(f32::NEG_INFINITY),
        mean_snr_db_comm_only_min: lo,
        mean_snr_db_comm_only_max: hi,
        binding: lo < gamma_db,
        sum_rate_bps_hz_optimised_start: solution.report.sum_rate_bps_hz,
        sum_rate_bps_hz_mrt_start: mrt_start.sum_rate_bps_hz,
        uav_snr_db_bound_start: geo
            .h_uav
            .chunks_exact(n)
            .map(|h| lin_to_db(p * h.iter().map(|c| c.norm_sqr()).sum::<f32>() / s.radio.noise_comm_w))
            .collect(),
    })
}

/// The report as text for a terminal.
pub fn render(r: &FeasibilityReport) -> String {
    let mut out = String::new();
    out.push_str(&format!("sensing constraint: mean SNR over targets ≥ Γ_min = {:.2} dB\n", r.gamma_min_db));
    out.push_str("per target, all power on it, rest pose:\n");
    for (j, t) in r.targets.iter().enumerate() {
        out.push_str(&format!(
            "  target {j} at [{:.1}, {:.1}, {:.1}] m, {:.1} m away: best SNR {:+.2} dB\n",
            t.position_m[0], t.position_m[1], t.position_m[2], t.distance_m, t.snr_db_best
        ));
    }
    out.push_str(&format!(
        "best achievable mean SNR: {:+.2} dB → {}\n",
        r.mean_snr_db_max,
        if r.feasible { "FEASIBLE" } else { "INFEASIBLE: Γ_min cannot be met at full power" }
    ));
    out.push_str(&format!(
        "communication-only MRT beams: mean SNR {:+.2} dB at the start, {:+.2} … {:+.2} dB along straight flights → {}\n",
        r.mean_snr_db_comm_only_start,
        r.mean_snr_db_comm_only_min,
        r.mean_snr_db_comm_only_max,
        if r.binding { "BINDING (comm-only beams violate it)" } else { "not binding (comm-only beams already meet it)" }
    ));
    out.push_str(&format!(
        "sum rate at the start: optimiser {:.4} bit/s/Hz (sensing met), MRT {:.4} bit/s/Hz (sensing ignored)\n",
        r.sum_rate_bps_hz_optimised_start, r.sum_rate_bps_hz_mrt_start
    ));
    let bounds: Vec<String> = r.uav_snr_db_bound_start.iter().map(|d| format!("{d:+.1}")).collect();
    out.push_str(&format!("UAV single-user SNR bounds at the start (dB): {}\n", bounds.join(", ")));
    out
}
