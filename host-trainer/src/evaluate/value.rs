//! What the 6DMA freedom is worth at the optimiser (issue 13): each scheme's ceiling over the
//! fixed array's on a scenario, and over a grid of the rest tilt and the targets' spread.

use serde::Serialize;
use sixdma_core::scenario::Scenario;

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
    use crate::reference::baselines::{Policy, mean_sum_rate_bps_hz};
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
    file: &crate::scenario::file::ScenarioFile,
    tilts_deg: &[f64],
    spreads: &[f64],
    episodes: u32,
    first_seed: u64,
) -> Result<Vec<ValuePoint>, String> {
    use crate::reference::baselines::{Policy, mean_sum_rate_bps_hz};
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
