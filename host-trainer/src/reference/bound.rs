//! `sixdma bound`: a certified upper bound on an episode's mean sum rate (issue 21). The
//! derivation, with the argument for each relaxation, is docs/bound.md.
//!
//! Per slot k and UAV m:
//! - interference is dropped and the beam of UAV m gets all its power onto h_m:
//!   `SINR_m ≤ |h_m·w_m|²/σ² ≤ ‖h_m‖² ‖w_m‖²/σ²` (Cauchy–Schwarz);
//! - the sensing constraint and d_min are dropped;
//! - `‖h_m‖² = N g² (λ/4πd)²` (every element has the gain of the centre's distance d, eq. 13),
//!   with g² the pattern's peak power gain and d the smallest distance between any point the
//!   UAV can be at in slot k (within `k·v_max·Δt` of its start, within `(K−k)·v_max·Δt` plus
//!   the arrival tolerance of its end, inside the flight area) and any centre the scheme can
//!   reach (the rod's sphere, or the rest centre);
//! - the power `Σ‖w_m‖² ≤ P_max` is split by water-filling over those gains.
//!
//! The slot bounds' mean is the episode's bound; it is raised by [`F32_SLACK`] for the f32
//! arithmetic of the plant's own evaluation.

use serde::Serialize;
use sixdma_core::Vec3;
use sixdma_core::blob::Scheme;
use sixdma_core::channel::DISTANCE_M_MIN;
use sixdma_core::env::Env;
use sixdma_core::scenario::{ANTENNAS, Scenario, UAVS};

/// Relative slack for the plant's f32 rounding of the rates it sums (≈1e-7 relative each).
pub const F32_SLACK: f64 = 1e-4;
/// Tolerance of the reachable set of the surface centre (the shield's is 1 mm).
const CENTRE_TOLERANCE_M: f64 = 0.01;

/// One episode's bound.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeBound {
    pub scheme: String,
    pub seed: u64,
    /// Certified upper bound on the episode's mean sum rate, bit/s/Hz.
    pub upper_bound_sum_rate_bps_hz: f32,
    /// The largest slot bound (all UAVs at their closest), bit/s/Hz.
    pub slot_bound_max_bps_hz: f32,
    /// The optimiser on the same episode, when asked for (`--optimizer`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub optimizer_sum_rate_bps_hz: Option<f32>,
    /// Optimiser / bound, when the optimiser ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub optimizer_over_bound: Option<f32>,
}

/// Where the surface centre can be under `scheme`: a ball (centre, radius in m).
fn centre_ball(s: &Scenario, scheme: Scheme) -> (Vec3, f64) {
    match scheme {
        Scheme::Proposed | Scheme::Td3 | Scheme::CircularOnly => {
            (s.limits.reach.pivot_m, s.limits.reach.length_m_max as f64 + CENTRE_TOLERANCE_M)
        }
        Scheme::RotationOnly | Scheme::Fpa => (s.rest_pose.center_m, CENTRE_TOLERANCE_M),
    }
}

/// Distance from `c` to the box (0 inside).
fn distance_to_box_m(c: &Vec3, s: &Scenario) -> f64 {
    let area = &s.limits.flight_area;
    (0..3).map(|i| (area.min_m[i] as f64 - c[i] as f64).max(c[i] as f64 - area.max_m[i] as f64).max(0.0)).map(|d| d * d).sum::<f64>().sqrt()
}

/// `max Σ log2(1 + p_m a_m)` subject to `Σ p_m ≤ p_w`, `p_m ≥ 0`: water-filling.
pub fn water_filling_bps_hz(gains_per_w: &[f64], p_w: f64) -> f64 {
    let mut a: Vec<f64> = gains_per_w.iter().copied().filter(|g| *g > 0.0).collect();
    a.sort_by(|x, y| y.total_cmp(x));
    // With the k strongest active: μ = (P + Σ 1/a_i)/k; the largest k whose weakest gets p > 0.
    let mut best = 0.0;
    for k in 1..=a.len() {
        let mu = (p_w + a[..k].iter().map(|g| 1.0 / g).sum::<f64>()) / k as f64;
        if mu - 1.0 / a[k - 1] <= 0.0 {
            break;
        }
        best = a[..k].iter().map(|g| (mu * g).log2()).sum();
    }
    best
}

/// The slot bound (bit/s/Hz) with the UAVs at the smallest distances `d_m` (m) from any
/// centre the scheme reaches.
pub fn slot_bound_bps_hz(s: &Scenario, distances_m: &[f64]) -> f64 {
    let lambda = s.radio.wavelength_m as f64;
    let g2 = (s.radio.pattern.field_gain(1.0) as f64).powi(2);
    let gains: Vec<f64> = distances_m
        .iter()
        .map(|d| {
            let amplitude = lambda / (4.0 * std::f64::consts::PI * d.max(DISTANCE_M_MIN as f64));
            ANTENNAS as f64 * g2 * amplitude * amplitude / s.radio.noise_comm_w as f64
        })
        .collect();
    water_filling_bps_hz(&gains, s.limits.tx_power_w_max as f64)
}

/// Lower bound on the distance (m) between UAV `m` in slot `k` and any centre in the ball.
fn distance_lower_bound_m(s: &Scenario, start_m: &Vec3, m: usize, k: usize, ball: &(Vec3, f64)) -> f64 {
    let step_m = (s.limits.uav_speed_mps_max * s.slot_s()) as f64;
    let (c, radius_m) = ball;
    // In the system from its join slot (where it starts) to its leave slot (where it must
    // have arrived): K for a UAV that stays.
    let [join, _] = s.uav_window_slots[m];
    let from_start = (c - start_m).norm() as f64 - k.saturating_sub(join as usize) as f64 * step_m;
    let from_end =
        (c - s.uav_end_m[m]).norm() as f64 - s.uav_leave_slot(m).saturating_sub(k) as f64 * step_m - s.arrival_tolerance_m as f64;
    from_start.max(from_end).max(distance_to_box_m(c, s)).max(0.0) - radius_m
}

/// The bound on the episode of `seed` (its start points after the seeded jitter).
pub fn episode_bound(s: &Scenario, scheme: Scheme, seed: u64) -> Result<EpisodeBound, String> {
    let mut env = Env::new(*s, scheme).map_err(|e| e.to_string())?;
    env.reset(seed);
    let starts: [Vec3; UAVS] = *env.start_positions_m();
    let ball = centre_ball(s, scheme);
    let (mut total, mut peak) = (0.0f64, 0.0f64);
    for k in 0..s.slots {
        // Only the UAVs in the system in slot k are users (issue 23). A UAV released on
        // arrival counts to its window's end: a user more never lowers the water-filled rate,
        // so the bound stays a bound for whatever slot it really leaves.
        let d: Vec<f64> =
            (0..UAVS).filter(|&m| s.active_at(k).contains(m)).map(|m| distance_lower_bound_m(s, &starts[m], m, k, &ball)).collect();
        let b = slot_bound_bps_hz(s, &d);
        total += b;
        peak = peak.max(b);
    }
    let mean = total / s.slots.max(1) as f64 * (1.0 + F32_SLACK);
    Ok(EpisodeBound {
        scheme: format!("{scheme:?}"),
        seed,
        upper_bound_sum_rate_bps_hz: mean as f32,
        slot_bound_max_bps_hz: peak as f32,
        optimizer_sum_rate_bps_hz: None,
        optimizer_over_bound: None,
    })
}

/// Bounds of `episodes` episodes from `first_seed`, with the optimiser beside them when
/// `with_optimizer`.
pub fn bounds(s: &Scenario, scheme: Scheme, episodes: u64, first_seed: u64, with_optimizer: bool) -> Result<Vec<EpisodeBound>, String> {
    (first_seed..first_seed + episodes)
        .map(|seed| {
            let mut b = episode_bound(s, scheme, seed)?;
            if with_optimizer {
                let r = crate::reference::baselines::run_episode(*s, scheme, crate::reference::baselines::Policy::Optimizer, seed)?
                    .mean_sum_rate_bps_hz;
                b.optimizer_sum_rate_bps_hz = Some(r);
                b.optimizer_over_bound = Some(r / b.upper_bound_sum_rate_bps_hz);
            }
            Ok(b)
        })
        .collect()
}

/// The table `sixdma bound` prints without `--json`.
pub fn render(rows: &[EpisodeBound]) -> String {
    let mut out = String::from("scheme          seed      bound (bit/s/Hz)  optimiser  optimiser/bound\n");
    for r in rows {
        let opt = r.optimizer_sum_rate_bps_hz.map(|x| format!("{x:9.4}")).unwrap_or_else(|| "        -".into());
        let ratio = r.optimizer_over_bound.map(|x| format!("{x:.3}")).unwrap_or_else(|| "-".into());
        out.push_str(&format!("{:<15} {:<9} {:>16.4}  {opt}  {ratio}\n", r.scheme, r.seed, r.upper_bound_sum_rate_bps_hz));
    }
    let n = rows.len().max(1) as f32;
    let mean_bound = rows.iter().map(|r| r.upper_bound_sum_rate_bps_hz).sum::<f32>() / n;
    out.push_str(&format!("mean bound {mean_bound:.4} bit/s/Hz over {} episodes", rows.len()));
    if rows.iter().all(|r| r.optimizer_sum_rate_bps_hz.is_some()) && !rows.is_empty() {
        let mean_opt = rows.iter().filter_map(|r| r.optimizer_sum_rate_bps_hz).sum::<f32>() / n;
        out.push_str(&format!("; optimiser {mean_opt:.4}, optimiser/bound {:.3}", mean_opt / mean_bound));
    }
    out
}
