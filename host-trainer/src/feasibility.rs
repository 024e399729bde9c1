//! `sixdma scenario check`: is the sensing constraint feasible, and is it binding?
//! (NOTES §2: the link budget decides; this report makes it visible for any scenario.)

use serde::Serialize;
use sixdma_core::channel::lin_to_db;
use sixdma_core::scenario::{Scenario, UAVS};
use sixdma_core::shield::mrt_beams;
use sixdma_core::{C32, Pose, Vec3};

use crate::beams;
use crate::state::{Geometry, evaluate};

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

/// What the 6DMA freedom is worth at the optimiser on a scenario: the optimiser baseline
/// under each scheme over the same seeded episodes (issue 13).
#[derive(Debug, Serialize)]
pub struct SixDmaValue {
    pub episodes: u32,
    pub first_seed: u64,
    /// (scheme, mean sum rate in bit/s/Hz), fpa first.
    pub sum_rate_bps_hz: Vec<(String, f32)>,
    /// Each scheme's sum rate over fpa's.
    pub ratio_to_fpa: Vec<(String, f32)>,
    /// Which single freedom earns more: "rotation" (rotation-only/fpa) or "position"
    /// (circular-only/fpa), or "neither" when both gain under 1 %.
    pub gain_from: String,
}

/// [`SixDmaValue`] over `episodes` episodes from seed `first_seed` (`sixdma baseline --policy
/// optimizer --scheme S --episodes N --seed first_seed`, each scheme).
pub fn sixdma_value(s: &Scenario, episodes: u32, first_seed: u64) -> Result<SixDmaValue, String> {
    use crate::baselines::{Policy, mean_sum_rate_bps_hz};
    use sixdma_core::blob::Scheme;
    let schemes = [Scheme::Fpa, Scheme::RotationOnly, Scheme::CircularOnly, Scheme::Proposed];
    let mut rates = Vec::new();
    for scheme in schemes {
        rates.push((scheme.name().to_string(), mean_sum_rate_bps_hz(*s, scheme, Policy::Optimizer, first_seed, episodes)?));
    }
    let fpa = rates[0].1;
    let ratio: Vec<(String, f32)> = rates.iter().map(|(n, r)| (n.clone(), if fpa > 0.0 { r / fpa } else { f32::NAN })).collect();
    let (rot, circ) = (ratio[1].1, ratio[2].1);
    let gain_from = if rot.max(circ) < 1.01 {
        "neither"
    } else if rot >= circ {
        "rotation"
    } else {
        "position"
    };
    Ok(SixDmaValue { episodes: episodes.max(1), first_seed, sum_rate_bps_hz: rates, ratio_to_fpa: ratio, gain_from: gain_from.into() })
}

/// One point of [`value_map`].
#[derive(Debug, Clone, Serialize)]
pub struct ValuePoint {
    /// Rest rotation about y (the normal tilted towards +x), degrees.
    pub rest_tilt_deg: f64,
    /// Factor on the targets' horizontal offsets from the mast (1 = the file's targets).
    pub target_spread: f64,
    pub fpa_bps_hz: f32,
    pub proposed_bps_hz: f32,
    /// proposed / fpa at the optimiser.
    pub value: f32,
}

/// The 6DMA value (the optimiser's proposed / fpa over `episodes` seeded episodes) over a grid
/// of the rest normal's tilt and the targets' angular spread, from scenario file `file`;
/// points that are no valid scenario are NaN.
pub fn value_map(
    file: &crate::scenario_file::ScenarioFile,
    tilts_deg: &[f64],
    spreads: &[f64],
    episodes: u32,
    first_seed: u64,
) -> Result<Vec<ValuePoint>, String> {
    use crate::baselines::{Policy, mean_sum_rate_bps_hz};
    use sixdma_core::blob::Scheme;
    let mast = file.surface.rod_pivot_m;
    let mut out = Vec::new();
    for &tilt in tilts_deg {
        for &spread in spreads {
            let mut f = file.clone();
            f.surface.rest_rotation_deg = [0.0, tilt, 0.0];
            for t in f.targets.positions_m.iter_mut() {
                t[0] = mast[0] + (t[0] - mast[0]) * spread;
                t[1] = mast[1] + (t[1] - mast[1]) * spread;
            }
            // A point whose rest pose puts a mission or a target behind the surface is not a
            // valid scenario: it stays empty (NaN) on the map.
            let Ok(s) = f.to_scenario() else {
                out.push(ValuePoint {
                    rest_tilt_deg: tilt,
                    target_spread: spread,
                    fpa_bps_hz: f32::NAN,
                    proposed_bps_hz: f32::NAN,
                    value: f32::NAN,
                });
                continue;
            };
            let mean = |scheme| mean_sum_rate_bps_hz(s, scheme, Policy::Optimizer, first_seed, episodes);
            let (fpa, proposed) = (mean(Scheme::Fpa)?, mean(Scheme::Proposed)?);
            out.push(ValuePoint {
                rest_tilt_deg: tilt,
                target_spread: spread,
                fpa_bps_hz: fpa,
                proposed_bps_hz: proposed,
                value: proposed / fpa,
            });
        }
    }
    Ok(out)
}

/// [`SixDmaValue`] as text.
pub fn render_value(v: &SixDmaValue) -> String {
    let mut out = format!(
        "6DMA value at the optimiser ({} episodes from seed {}):
",
        v.episodes, v.first_seed
    );
    for ((name, rate), (_, ratio)) in v.sum_rate_bps_hz.iter().zip(v.ratio_to_fpa.iter()) {
        out.push_str(&format!("  {name:<14} {rate:.4} bit/s/Hz  {ratio:.3} × fpa\n"));
    }
    out.push_str(&format!("the larger single freedom: {}\n", v.gain_from));
    out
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
