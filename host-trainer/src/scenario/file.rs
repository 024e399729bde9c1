//! Scenario files (TOML) ↔ the core's `Scenario`. Human units in the file (dBm, mW, degrees);
//! SI in the core. Unknown keys and bad values are errors that name the key.

use serde::{Deserialize, Serialize};
use sixdma_core::channel::{ElementPattern, db_to_lin, dbm_to_w};
use sixdma_core::constraints::{Aabb, Limits, RodReach, RotationLimit};
use sixdma_core::scenario::{ANTENNAS, RewardWeights, Scenario, TARGETS, UAVS};
use sixdma_core::{Pose, Vec3};

/// The shipped default scenario (`scenarios/default.toml`), compiled in.
pub const DEFAULT_TOML: &str = include_str!("../../../scenarios/default.toml");

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    pub time: TimeSection,
    pub radio: RadioSection,
    pub sensing: SensingSection,
    pub targets: TargetsSection,
    pub area: AreaSection,
    pub uav: UavSection,
    pub surface: SurfaceSection,
    pub rewards: RewardWeightsFile,
    /// What varies per episode at this site (issue 22); absent in a fixed instance.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distribution: Option<DistributionSection>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TimeSection {
    pub total_s: f64,
    pub slots: usize,
    pub sixdma_period_slots: usize,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RadioSection {
    pub wavelength_m: f64,
    pub noise_comm_dbm: f64,
    pub noise_sense_dbm: f64,
    pub tx_power_mw_max: f64,
    pub element_pattern: crate::slot::state::PatternJson,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SensingSection {
    pub snr_db_min: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TargetsSection {
    pub positions_m: Vec<[f64; 3]>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AreaSection {
    pub x_m: [f64; 2],
    pub y_m: [f64; 2],
    pub altitude_m: [f64; 2],
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct UavSection {
    pub speed_mps_max: f64,
    pub spacing_m_min: f64,
    pub start_m: Vec<[f64; 3]>,
    pub end_m: Vec<[f64; 3]>,
    pub start_jitter_m: f64,
    pub arrival_tolerance_m: f64,
    /// The site's hover layout (`sixdma scenario layout` prints the planner's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hover_layout_m: Option<Vec<[f64; 3]>>,
    /// When each UAV is in the system, `[join, leave)` in slots (issue 23); absent: `[0, K]`
    /// for every UAV.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window_slots: Option<Vec<[u32; 2]>>,
    /// Per UAV: whether it leaves the system once it arrives at its end point (issue 23);
    /// absent: none does.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub released_on_arrival: Option<Vec<bool>>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SurfaceSection {
    pub elements_local_m: Vec<[f64; 3]>,
    pub bs_m: [f64; 3],
    pub rod_pivot_m: [f64; 3],
    pub rod_axis: [f64; 3],
    pub rod_length_m_min: f64,
    pub rod_length_m_max: f64,
    pub rod_tilt_deg_max: f64,
    pub step_m_max: f64,
    pub rest_rotation_deg: [f64; 3],
    pub rotation_deg_step_max: f64,
    pub rotation_deg_abs_max: f64,
    pub circle_tilt_deg: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RewardWeightsFile {
    pub collision: f64,
    pub blocking: f64,
    pub sensing_shortfall: f64,
    pub power_excess: f64,
    pub sensing_bonus: f64,
    pub pointing: f64,
}

fn v3(p: &[f64; 3]) -> Vec3 {
    Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32)
}

fn points<const K: usize>(list: &[[f64; 3]], key: &str) -> Result<[Vec3; K], String> {
    if list.len() != K {
        return Err(format!("`{key}` lists {} points but this build is compiled for {K} (core/src/scenario.rs)", list.len()));
    }
    Ok(core::array::from_fn(|i| v3(&list[i])))
}

impl ScenarioFile {
    /// Parses TOML text; errors name the key (serde's path) and line.
    /// A `[distribution]` is validated against the file's site here (after the nominal
    /// instance itself, so an error names the key that is wrong), so a malformed one is
    /// refused at load.
    pub fn parse(text: &str) -> Result<Self, String> {
        let file: Self = toml::from_str(text).map_err(|e| format!("invalid scenario: {e}"))?;
        file.validated()
    }

    /// The file, once its `[distribution]` (if any) is valid for its site: the check every
    /// reader of a scenario file makes ([`Self::parse`], the Python package's JSON tables).
    pub fn validated(self) -> Result<Self, String> {
        if let Some(d) = &self.distribution {
            self.to_scenario()?;
            d.validate(&self)?;
        }
        Ok(self)
    }

    pub fn default_file() -> Self {
        Self::parse(DEFAULT_TOML).unwrap_or_else(|e| panic!("the shipped scenarios/default.toml is invalid: {e}"))
    }

    /// Converts to the core's scenario and validates it.
    pub fn to_scenario(&self) -> Result<Scenario, String> {
        let t = &self.time;
        let s = &self.surface;
        if t.slots == 0 {
            return Err("`time.slots` must be at least 1".into());
        }
        let axis = v3(&s.rod_axis);
        let axis_norm = axis.norm();
        if !(axis_norm > 0.0) || !axis_norm.is_finite() {
            return Err("`surface.rod_axis` must be a non-zero finite vector".into());
        }
        let axis = axis / axis_norm;
        let pivot = v3(&s.rod_pivot_m);
        let rest_rad = s.rest_rotation_deg.map(|d| (d as f32).to_radians());
        let elements: [Vec3; ANTENNAS] = points(&s.elements_local_m, "surface.elements_local_m")?;
        let pattern = match self.radio.element_pattern {
            crate::slot::state::PatternJson::Isotropic => ElementPattern::Isotropic,
            crate::slot::state::PatternJson::ThreeGpp => ElementPattern::ThreeGpp,
        };
        let wavelength_m = self.radio.wavelength_m as f32;
        let scenario = Scenario {
            radio: sixdma_core::RadioParams {
                wavelength_m,
                noise_comm_w: dbm_to_w(self.radio.noise_comm_dbm as f32),
                noise_sense_w: dbm_to_w(self.radio.noise_sense_dbm as f32),
                pattern,
            },
            slots: t.slots,
            sixdma_period_slots: t.sixdma_period_slots,
            limits: Limits {
                slot_s: (t.total_s / t.slots as f64) as f32,
                uav_speed_mps_max: self.uav.speed_mps_max as f32,
                uav_spacing_m_min: self.uav.spacing_m_min as f32,
                flight_area: Aabb {
                    min_m: Vec3::new(self.area.x_m[0] as f32, self.area.y_m[0] as f32, self.area.altitude_m[0] as f32),
                    max_m: Vec3::new(self.area.x_m[1] as f32, self.area.y_m[1] as f32, self.area.altitude_m[1] as f32),
                },
                tx_power_w_max: (self.radio.tx_power_mw_max * 1e-3) as f32,
                sensing_snr_min: db_to_lin(self.sensing.snr_db_min as f32),
                element_spacing_m_min: wavelength_m / 2.0,
                rotation: RotationLimit {
                    step_rad_max: (s.rotation_deg_step_max as f32).to_radians(),
                    abs_rad_max: (s.rotation_deg_abs_max as f32).to_radians(),
                    rest_rad,
                },
                reach: RodReach {
                    pivot_m: pivot,
                    axis,
                    length_m_min: s.rod_length_m_min as f32,
                    length_m_max: s.rod_length_m_max as f32,
                    tilt_rad_max: (s.rod_tilt_deg_max as f32).to_radians(),
                    step_m_max: s.step_m_max as f32,
                },
            },
            bs_m: v3(&s.bs_m),
            // The rest centre is the rod tip at rest.
            rest_pose: Pose { center_m: pivot + axis * s.rod_length_m_min as f32, rotation_rad: rest_rad },
            elements_local_m: elements.map(|e| [e.x, e.y, e.z]),
            uav_start_m: points::<UAVS>(&self.uav.start_m, "uav.start_m")?,
            uav_end_m: points::<UAVS>(&self.uav.end_m, "uav.end_m")?,
            start_jitter_m: self.uav.start_jitter_m as f32,
            hover_layout_m: self.uav.hover_layout_m.as_ref().map(|l| points::<UAVS>(l, "uav.hover_layout_m")).transpose()?,
            uav_window_slots: match &self.uav.window_slots {
                None => [[0, t.slots as u32]; UAVS],
                Some(w) if w.len() == UAVS => core::array::from_fn(|m| w[m]),
                Some(w) => {
                    return Err(format!("`uav.window_slots` lists {} windows but this build is compiled for {UAVS} UAVs", w.len()));
                }
            },
            uav_released_on_arrival: match &self.uav.released_on_arrival {
                None => 0,
                Some(r) if r.len() == UAVS => r.iter().enumerate().fold(0, |bits, (m, on)| bits | (u8::from(*on) << m)),
                Some(r) => {
                    return Err(format!("`uav.released_on_arrival` lists {} UAVs but this build is compiled for {UAVS} UAVs", r.len()));
                }
            },
            targets_m: points::<TARGETS>(&self.targets.positions_m, "targets.positions_m")?,
            circle_tilt_rad: (s.circle_tilt_deg as f32).to_radians(),
            arrival_tolerance_m: self.uav.arrival_tolerance_m as f32,
            rewards: RewardWeights {
                collision: self.rewards.collision as f32,
                blocking: self.rewards.blocking as f32,
                sensing_shortfall: self.rewards.sensing_shortfall as f32,
                power_excess: self.rewards.power_excess as f32,
                sensing_bonus: self.rewards.sensing_bonus as f32,
                pointing: self.rewards.pointing as f32,
            },
        };
        scenario.validate().map_err(|e| format!("invalid scenario: {e}"))?;
        Ok(scenario)
    }
}

/// Reads a scenario file, or the shipped default when `path` is `None`.
pub fn load(path: Option<&std::path::Path>) -> Result<(ScenarioFile, Scenario), String> {
    let file = match path {
        None => ScenarioFile::default_file(),
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| format!("cannot read {}: {e}", p.display()))?;
            ScenarioFile::parse(&text)?
        }
    };
    let scenario = file.to_scenario()?;
    Ok((file, scenario))
}

/// `[distribution]`: what a draw varies. Ranges are `[min, max]`, inclusive.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DistributionSection {
    pub missions: MissionsDistribution,
    pub targets: TargetZone,
    /// P_max, mW, drawn uniformly.
    pub tx_power_mw_max: [f64; 2],
    /// The per-episode start jitter bound (±, per axis), drawn uniformly.
    pub start_jitter_m: [f64; 2],
}

/// `[distribution.missions]`: every UAV's start and end point, drawn in one box.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MissionsDistribution {
    pub x_m: [f64; 2],
    pub y_m: [f64; 2],
    /// The altitude band of the start and end points.
    pub altitude_m: [f64; 2],
    /// The straight-line distance from a UAV's start to its end.
    pub length_m: [f64; 2],
    /// Starts keep this far apart, and so do ends.
    pub spacing_m_min: f64,
}

/// `[distribution.targets]`: the box the J targets are drawn in (J fixed by the build).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TargetZone {
    pub x_m: [f64; 2],
    pub y_m: [f64; 2],
    pub altitude_m: [f64; 2],
}
