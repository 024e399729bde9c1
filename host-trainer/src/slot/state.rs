//! The JSON "state" a researcher hands to `sixdma channel` (and `sixdma beams`): one
//! geometry, its beams, and what the core computes from them.

use serde::{Deserialize, Serialize};
use sixdma_core::channel::{self, C32, ElementPattern, RadioParams};
use sixdma_core::geometry::{NORMAL_LOCAL, Vec3, front_margin_m, min_pairwise_distance_m, rotation_matrix};

/// Input document. Unknown keys are rejected so a typo cannot silently fall back to a default.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateJson {
    pub wavelength_m: f64,
    pub noise_comm_dbm: f64,
    pub noise_sense_dbm: f64,
    /// `"isotropic"` (default, the paper's model) or `"3gpp"`.
    #[serde(default)]
    pub element_pattern: PatternJson,
    pub surface: SurfaceJson,
    pub uavs: Vec<[f64; 3]>,
    pub targets: Vec<[f64; 3]>,
    /// One beam per UAV, N complex values `[re, im]` each, in √W.
    #[serde(default)]
    pub beamforming: Option<Vec<Vec<[f64; 2]>>>,
    /// Used by `sixdma beams` only.
    #[serde(default)]
    pub p_max_w: Option<f64>,
    /// Used by `sixdma beams` only.
    #[serde(default)]
    pub gamma_min_db: Option<f64>,
}

#[derive(Debug, Default, Deserialize, Serialize, Clone, Copy, PartialEq, Eq)]
pub enum PatternJson {
    #[default]
    #[serde(rename = "isotropic")]
    Isotropic,
    #[serde(rename = "3gpp")]
    ThreeGpp,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurfaceJson {
    pub center: [f64; 3],
    pub rotation_deg: [f64; 3],
    pub elements_local: Vec<[f64; 3]>,
}

/// A validated geometry in the core's units (f32, radians, watts).
#[derive(Debug, Clone)]
pub struct Geometry {
    pub radio: RadioParams,
    pub center_m: Vec3,
    pub normal: Vec3,
    /// `R·p̄_n` per element.
    pub offsets_m: Vec<Vec3>,
    pub uavs_m: Vec<Vec3>,
    pub targets_m: Vec<Vec3>,
    /// Channel rows, `M × N` row-major.
    pub h_uav: Vec<C32>,
    /// Channel rows, `J × N` row-major.
    pub h_target: Vec<C32>,
}

impl Geometry {
    pub fn antennas(&self) -> usize {
        self.offsets_m.len()
    }
}

fn finite32(value: f64, what: &str) -> Result<f32, String> {
    let v = value as f32;
    if !v.is_finite() {
        return Err(format!("{what} must be a finite number representable as f32 (got {value})"));
    }
    Ok(v)
}

fn vec3(v: &[f64; 3], what: &str) -> Result<Vec3, String> {
    Ok(Vec3::new(finite32(v[0], &format!("{what}[0]"))?, finite32(v[1], &format!("{what}[1]"))?, finite32(v[2], &format!("{what}[2]"))?))
}

/// Parses the JSON text into a [`StateJson`], with serde's message (key, line, column).
pub fn parse(text: &str) -> Result<StateJson, String> {
    let de = &mut serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        if path == "." { format!("invalid state JSON: {}", e.inner()) } else { format!("invalid state JSON at `{path}`: {}", e.inner()) }
    })
}

/// Validates sizes and values and computes the channels.
pub fn geometry(state: &StateJson) -> Result<Geometry, String> {
    let wavelength_m = finite32(state.wavelength_m, "wavelength_m")?;
    if wavelength_m <= 0.0 {
        return Err(format!("wavelength_m must be positive (got {wavelength_m})"));
    }
    let noise_comm_w = channel::dbm_to_w(finite32(state.noise_comm_dbm, "noise_comm_dbm")?);
    let noise_sense_w = channel::dbm_to_w(finite32(state.noise_sense_dbm, "noise_sense_dbm")?);
    for (w, key) in [(noise_comm_w, "noise_comm_dbm"), (noise_sense_w, "noise_sense_dbm")] {
        if !(w > 0.0 && w.is_finite()) {
            return Err(format!("{key} gives a noise power of {w} W, outside f32's range"));
        }
    }
    let pattern = match state.element_pattern {
        PatternJson::Isotropic => ElementPattern::Isotropic,
        PatternJson::ThreeGpp => ElementPattern::ThreeGpp,
    };
    let radio = RadioParams { wavelength_m, noise_comm_w, noise_sense_w, pattern };

    let center_m = vec3(&state.surface.center, "surface.center")?;
    let mut rotation_rad = [0.0f32; 3];
    for (i, deg) in state.surface.rotation_deg.iter().enumerate() {
        rotation_rad[i] = finite32(*deg, &format!("surface.rotation_deg[{i}]"))?.to_radians();
    }
    if state.surface.elements_local.is_empty() {
        return Err("surface.elements_local must list at least one element".into());
    }
    let elements_local_m = state
        .surface
        .elements_local
        .iter()
        .enumerate()
        .map(|(i, p)| vec3(p, &format!("surface.elements_local[{i}]")))
        .collect::<Result<Vec<_>, _>>()?;
    if state.uavs.is_empty() {
        return Err("uavs must list at least one UAV".into());
    }
    let uavs_m = state.uavs.iter().enumerate().map(|(i, p)| vec3(p, &format!("uavs[{i}]"))).collect::<Result<Vec<_>, _>>()?;
    let targets_m = state.targets.iter().enumerate().map(|(i, p)| vec3(p, &format!("targets[{i}]"))).collect::<Result<Vec<_>, _>>()?;
    Geometry::new(radio, center_m, rotation_rad, &elements_local_m, uavs_m, targets_m)
}

impl Geometry {
    /// Places the surface and computes every channel; an error names the receiver.
    pub fn new(
        radio: RadioParams,
        center_m: Vec3,
        rotation_rad: [f32; 3],
        elements_local_m: &[Vec3],
        uavs_m: Vec<Vec3>,
        targets_m: Vec<Vec3>,
    ) -> Result<Geometry, String> {
        let rotation = rotation_matrix(rotation_rad);
        let normal = rotation * Vec3::from(NORMAL_LOCAL);
        let offsets_m: Vec<Vec3> = elements_local_m.iter().map(|e| rotation * e).collect();
        let n = offsets_m.len();
        let channels = |points: &[Vec3], key: &str| -> Result<Vec<C32>, String> {
            let mut h = vec![C32::new(0.0, 0.0); points.len() * n];
            for (i, (p, row)) in points.iter().zip(h.chunks_exact_mut(n)).enumerate() {
                channel::channel_into(&center_m, &normal, &offsets_m, &radio, p, row).map_err(|e| match e {
                    channel::ChannelError::ZeroDistance => format!(
                        "{key}[{i}] is {:.3e} m from the surface centre (at least {} m needed)",
                        (p - center_m).norm(),
                        channel::DISTANCE_M_MIN
                    ),
                    other => format!("{key}[{i}]: channel cannot be computed ({other:?})"),
                })?;
            }
            Ok(h)
        };
        let h_uav = channels(&uavs_m, "uavs")?;
        let h_target = channels(&targets_m, "targets")?;
        Ok(Geometry { radio, center_m, normal, offsets_m, uavs_m, targets_m, h_uav, h_target })
    }
}

/// Validates the `beamforming` key against the geometry: `M` beams of `N` finite values.
pub fn beams(state: &StateJson, geo: &Geometry) -> Result<Vec<C32>, String> {
    let Some(beams) = &state.beamforming else {
        return Err("missing key `beamforming` (one beam of N [re, im] values per UAV)".into());
    };
    let (m, n) = (geo.uavs_m.len(), geo.antennas());
    if beams.len() != m {
        return Err(format!("beamforming has {} beams but there are {m} UAVs", beams.len()));
    }
    let mut out = Vec::with_capacity(m * n);
    for (i, beam) in beams.iter().enumerate() {
        if beam.len() != n {
            return Err(format!("beamforming[{i}] has {} values but the surface has {n} elements", beam.len()));
        }
        for (k, c) in beam.iter().enumerate() {
            out.push(C32::new(
                finite32(c[0], &format!("beamforming[{i}][{k}].re"))?,
                finite32(c[1], &format!("beamforming[{i}][{k}].im"))?,
            ));
        }
    }
    Ok(out)
}

/// What `sixdma channel` prints.
#[derive(Debug, Serialize, Deserialize, Clone, PartialEq)]
pub struct ChannelReport {
    /// Linear SINR per UAV.
    pub sinr: Vec<f32>,
    pub rate_bps_hz: Vec<f32>,
    pub sum_rate_bps_hz: f32,
    /// Linear SNR per target.
    pub sensing_snr: Vec<f32>,
    /// 10·log10 of the linear mean over targets; null without targets or with zero SNR.
    pub sensing_snr_mean_db: Option<f32>,
    pub tx_power_w: f32,
    pub normal: [f32; 3],
    pub antenna_positions: Vec<[f32; 3]>,
    /// Every UAV and target in front of the surface (P1h).
    pub half_space_ok: bool,
    /// `n·(p − p_a)` per UAV, metres.
    pub half_space_margin_uavs_m: Vec<f32>,
    /// `n·(p − p_a)` per target, metres.
    pub half_space_margin_targets_m: Vec<f32>,
    pub min_element_spacing_m: f32,
    /// Every element pair at least λ/2 apart (P1d).
    pub element_spacing_ok: bool,
}

/// Evaluates `beams` (M·N row-major) on a geometry with the core's formulas.
pub fn evaluate(geo: &Geometry, beams: &[C32]) -> Result<ChannelReport, String> {
    let (m, n, j) = (geo.uavs_m.len(), geo.antennas(), geo.targets_m.len());
    let mut sinr = vec![0.0f32; m];
    channel::sinr_into(&geo.h_uav, beams, n, geo.radio.noise_comm_w, &mut sinr).map_err(|e| format!("{e:?}"))?;
    let mut sensing_snr = vec![0.0f32; j];
    channel::sensing_snr_into(&geo.h_target, beams, n, geo.radio.noise_sense_w, &mut sensing_snr).map_err(|e| format!("{e:?}"))?;
    let rate_bps_hz: Vec<f32> = sinr.iter().map(|s| channel::rate_bps_hz(*s)).collect();
    let mean = (j > 0).then(|| sensing_snr.iter().sum::<f32>() / j as f32);
    let sensing_snr_mean_db = mean.map(channel::lin_to_db).filter(|db| db.is_finite());
    let margins = |pts: &[Vec3]| pts.iter().map(|p| front_margin_m(&geo.center_m, &geo.normal, p)).collect::<Vec<f32>>();
    let half_space_margin_uavs_m = margins(&geo.uavs_m);
    let half_space_margin_targets_m = margins(&geo.targets_m);
    let min_element_spacing_m = min_pairwise_distance_m(&geo.offsets_m);
    Ok(ChannelReport {
        sum_rate_bps_hz: rate_bps_hz.iter().sum(),
        rate_bps_hz,
        sinr,
        sensing_snr,
        sensing_snr_mean_db,
        tx_power_w: channel::tx_power_w(beams),
        normal: [geo.normal.x, geo.normal.y, geo.normal.z],
        antenna_positions: geo
            .offsets_m
            .iter()
            .map(|o| {
                let p = o + geo.center_m;
                [p.x, p.y, p.z]
            })
            .collect(),
        half_space_ok: half_space_margin_uavs_m.iter().chain(half_space_margin_targets_m.iter()).all(|m| *m >= 0.0),
        half_space_margin_uavs_m,
        half_space_margin_targets_m,
        // A single element has no pair: spacing holds trivially (reported as null-free +inf → f32::MAX).
        min_element_spacing_m: if min_element_spacing_m.is_finite() { min_element_spacing_m } else { f32::MAX },
        element_spacing_ok: min_element_spacing_m >= geo.radio.wavelength_m / 2.0,
    })
}

/// `sixdma channel`: JSON text in, report out.
pub fn channel_command(text: &str) -> Result<ChannelReport, String> {
    let state = parse(text)?;
    let geo = geometry(&state)?;
    let beams = beams(&state, &geo)?;
    evaluate(&geo, &beams)
}
