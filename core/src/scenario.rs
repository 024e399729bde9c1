//! The scenario: sizes (compile time), limits and geometry (run time), and the paper's
//! Section V / Table I default with every value the paper leaves open made explicit.
//!
//! Sizes are constants of the build, so every array is fixed-size and the weight blobs'
//! fingerprint pins them; change them here and rebuild to study other sizes.

use crate::channel::{ElementPattern, RadioParams, db_to_lin, dbm_to_w};
use crate::constraints::{Aabb, Limits, RodReach, RotationLimit, finite3};
use crate::geometry::{LAYOUT_2X2_M, PlacedArray, Pose, Vec3, front_margin_m, min_pairwise_distance_m};

pub use crate::sizes::{
    ACT_BEAM, ACT_SIXDMA, ACT_UAV, ANTENNAS, OBS_BEAM, OBS_NEIGHBOURS, OBS_SIXDMA, OBS_UAV, OBS_UAV_NEIGHBOURS, TARGETS, UAVS,
};

/// Fingerprint of this build's sizes, stamped into every weight blob.
pub const FINGERPRINT: u64 = crate::fingerprint(ANTENNAS, UAVS, TARGETS);
/// The fingerprint of blobs trained on the neighbours layout ([`UavLayout::Neighbours`]).
pub const FINGERPRINT_NEIGHBOURS: u64 = crate::fingerprint_of_layout(crate::OBS_LAYOUT_VERSION_NEIGHBOURS, ANTENNAS, UAVS, TARGETS);
/// Fingerprint of the blobs trained on the stations layout ([`UavLayout::Station`]).
pub const FINGERPRINT_STATION: u64 = crate::fingerprint_of_layout(crate::OBS_LAYOUT_VERSION_STATION, ANTENNAS, UAVS, TARGETS);
/// Fingerprint of the blobs trained on the correlation layout ([`UavLayout::Correlation`]).
pub const FINGERPRINT_CORRELATION: u64 = crate::fingerprint_of_layout(crate::OBS_LAYOUT_VERSION_CORRELATION, ANTENNAS, UAVS, TARGETS);

/// What a UAV agent's observation o_m carries, chosen per training run and stamped into every
/// blob of the run through its fingerprint: the controller runs each blob set with its own
/// layout and refuses a set that mixes them, or a layout its build left out (core feature
/// `uav-neighbours`, on by default, off in the firmware images).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum UavLayout {
    /// Observation layout 2: o_m = {p_m, p_BS, p_m^end, t} (the paper's).
    #[default]
    Plain,
    /// Observation layout 3: layout 2, then the other M−1 UAVs' positions relative to UAV m,
    /// in UAV order ([`crate::slot::uav_observation_with_neighbours`]).
    Neighbours,
    /// Observation layout 4: o_m = {p_m, s_m, p_m^end, t}, with s_m UAV m's hover station
    /// (the site's `hover_layout_m` assigned to the mission), and o_beam's CSI rows scaled
    /// by √(P_max / 40 mW) (`slot::write_layout_4`). Layout 2's widths; core feature `uav-stations`
    /// (on by default; the firmware's own feature of that name).
    Station,
    /// Observation layout 5: layout 2's o_m; the beam actor reads o_beam as its rows' norms
    /// and normalised correlations ([`crate::beam_head::correlation_features`]), while the
    /// structured head's closed form still works on the CSI rows. Layout 2's widths; core
    /// feature `beam-correlation` (on by default; the firmware's own feature of that name).
    Correlation,
}

impl UavLayout {
    /// The observation layout version (`OBS_LAYOUT_VERSION…`).
    pub const fn version(self) -> u32 {
        match self {
            UavLayout::Plain => crate::OBS_LAYOUT_VERSION,
            UavLayout::Neighbours => crate::OBS_LAYOUT_VERSION_NEIGHBOURS,
            UavLayout::Station => crate::OBS_LAYOUT_VERSION_STATION,
            UavLayout::Correlation => crate::OBS_LAYOUT_VERSION_CORRELATION,
        }
    }
    /// The fingerprint the blobs of this layout carry.
    pub const fn fingerprint(self) -> u64 {
        match self {
            UavLayout::Plain => FINGERPRINT,
            UavLayout::Neighbours => FINGERPRINT_NEIGHBOURS,
            UavLayout::Station => FINGERPRINT_STATION,
            UavLayout::Correlation => FINGERPRINT_CORRELATION,
        }
    }
    /// The layout a blob's fingerprint names, if it is one of this build's sizes.
    pub const fn from_fingerprint(fingerprint: u64) -> Option<Self> {
        match fingerprint {
            FINGERPRINT => Some(UavLayout::Plain),
            FINGERPRINT_NEIGHBOURS => Some(UavLayout::Neighbours),
            FINGERPRINT_STATION => Some(UavLayout::Station),
            FINGERPRINT_CORRELATION => Some(UavLayout::Correlation),
            _ => None,
        }
    }
    /// Width of o_m.
    pub const fn obs_dim(self) -> usize {
        match self {
            UavLayout::Plain | UavLayout::Station | UavLayout::Correlation => OBS_UAV,
            UavLayout::Neighbours => OBS_UAV_NEIGHBOURS,
        }
    }
    /// The UAV actor's layer shapes under this layout.
    pub const fn shapes(self) -> [crate::mlp::LayerShape; 3] {
        match self {
            UavLayout::Plain | UavLayout::Station | UavLayout::Correlation => UavActor::SHAPES,
            UavLayout::Neighbours => UavNeighboursActor::SHAPES,
        }
    }
    /// What the layout adds, in words (errors and reports).
    pub const fn describe(self) -> &'static str {
        match self {
            UavLayout::Plain => "o_m without neighbours",
            UavLayout::Neighbours => "o_m with the neighbours' relative positions",
            UavLayout::Station => "o_m with the UAV's hover station in place of p_BS",
            UavLayout::Correlation => "CSI correlations",
        }
    }
}

/// Reward and penalty weights of eq. (26).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RewardWeights {
    /// δ1: penalty when the UAV agents propose a move that breaks d_min.
    pub collision: f32,
    /// δ2: penalty when the 6DMA agent proposes a pose that blocks a UAV or target.
    pub blocking: f32,
    /// Weight of δ3 = (Γ_min − mean SNR)⁺ (linear) in r_beam; the paper uses 1, the shipped
    /// default DeepLSC's 10 (scenarios/default.toml says why).
    pub sensing_shortfall: f32,
    /// Weight of δ4 = (power − P_max)⁺ in r_beam; the paper uses 1.
    pub power_excess: f32,
    /// Weight of the + mean sensing SNR term in r_beam; the paper uses 1.
    pub sensing_bonus: f32,
    /// Weight of δ5 = cos(mean angle between normal and UAVs) / M in r_6DMA; the paper uses 1.
    pub pointing: f32,
}

/// Everything a run needs besides the policy.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Scenario {
    /// Wavelength, noise powers and element pattern.
    pub radio: RadioParams,
    /// K.
    pub slots: usize,
    /// T_r: the 6DMA agent acts when k % T_r == 0.
    pub sixdma_period_slots: usize,
    /// The bounds of (P1).
    pub limits: Limits,
    /// p_BS (ground point below the mast).
    pub bs_m: Vec3,
    /// Pose at the start of every episode (the surface's rest pose).
    pub rest_pose: Pose,
    /// p̄_n: element positions in the surface's local frame (x'y' plane).
    pub elements_local_m: [[f32; 3]; ANTENNAS],
    /// Start point of each UAV, before the per-episode jitter.
    pub uav_start_m: [Vec3; UAVS],
    /// p_m^end: the point each UAV must reach by the last slot.
    pub uav_end_m: [Vec3; UAVS],
    /// Each episode moves every start point by up to this much per axis (seeded).
    pub start_jitter_m: f32,
    /// The site's hover layout: M points near the mast where the UAVs hover, assigned to the
    /// UAVs per mission (`stations`); what observation layout 4 tells each UAV agent.
    /// `None` where the site has none (that layout's blobs are then refused).
    pub hover_layout_m: Option<[Vec3; UAVS]>,
    /// When each UAV is in the system: `[join, leave)`, slots `join ≤ k < leave`
    /// ([`crate::presence`]); `[0, K]` for every UAV of a fixed mission, `[0, 0]` for one that
    /// never comes. A UAV that leaves before K must have reached its end point by then.
    pub uav_window_slots: [[u32; 2]; UAVS],
    /// Bit m set: UAV m is released when it arrives. It leaves the system in the slot after
    /// the one that brought it within [`Scenario::arrival_tolerance_m`] of its end point, or
    /// at its window's leave slot if that comes first ([`Scenario::released_arrivals`]).
    /// 0 for every shipped mission but `scenarios/delivery.toml`.
    pub uav_released_on_arrival: u8,
    /// Positions of the J sensing targets.
    pub targets_m: [Vec3; TARGETS],
    /// Rod tilt of the circular-movement-only scheme (its circle).
    pub circle_tilt_rad: f32,
    /// A UAV closer than this to its end point at the end has arrived.
    pub arrival_tolerance_m: f32,
    /// Reward and penalty weights of eq. (26).
    pub rewards: RewardWeights,
}

/// A rejected scenario value: which key and why.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ScenarioError {
    /// The rejected key, as in the TOML file (e.g. `radio.wavelength_m`).
    pub key: &'static str,
    /// Why it was rejected.
    pub reason: &'static str,
}

/// "`key` reason", the form every host message uses.
impl core::fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "`{}` {}", self.key, self.reason)
    }
}

/// Per UAV: a window out of order or beyond K, and a window too short to fly start → end.
const WINDOW_REASONS: [[&str; 2]; UAVS] = [
    [
        "UAV 0: join must not follow leave, and leave must not exceed K",
        "UAV 0 has no time to reach its end point at v_max within its window",
    ],
    [
        "UAV 1: join must not follow leave, and leave must not exceed K",
        "UAV 1 has no time to reach its end point at v_max within its window",
    ],
    [
        "UAV 2: join must not follow leave, and leave must not exceed K",
        "UAV 2 has no time to reach its end point at v_max within its window",
    ],
    [
        "UAV 3: join must not follow leave, and leave must not exceed K",
        "UAV 3 has no time to reach its end point at v_max within its window",
    ],
];

fn bad(key: &'static str, reason: &'static str) -> Result<(), ScenarioError> {
    Err(ScenarioError { key, reason })
}

fn positive(v: f32, key: &'static str) -> Result<(), ScenarioError> {
    if v.is_finite() && v > 0.0 { Ok(()) } else { bad(key, "must be a positive finite number") }
}

fn non_negative(v: f32, key: &'static str) -> Result<(), ScenarioError> {
    if v.is_finite() && v >= 0.0 { Ok(()) } else { bad(key, "must be a non-negative finite number") }
}

impl Scenario {
    /// The paper's Section V and Table I, with documented choices where it is silent
    /// (see `scenarios/default.toml` for the reasons, value by value).
    pub fn paper_default() -> Self {
        let slots = 60;
        let slot_s = 300.0 / slots as f32;
        let rest_pose = Pose { center_m: Vec3::new(0.0, 0.0, 200.0), rotation_rad: [0.0; 3] };
        let wavelength_m = 0.125;
        Scenario {
            radio: RadioParams {
                wavelength_m,
                noise_comm_w: dbm_to_w(-50.0),
                noise_sense_w: dbm_to_w(-50.0),
                pattern: ElementPattern::Isotropic,
            },
            slots,
            sixdma_period_slots: 10,
            limits: Limits {
                slot_s,
                uav_speed_mps_max: 8.0,
                uav_spacing_m_min: 3.0,
                flight_area: Aabb { min_m: Vec3::new(-250.0, -250.0, 220.0), max_m: Vec3::new(250.0, 250.0, 300.0) },
                tx_power_w_max: 0.040,
                sensing_snr_min: db_to_lin(1.0),
                element_spacing_m_min: wavelength_m / 2.0,
                rotation: RotationLimit { step_rad_max: 10f32.to_radians(), abs_rad_max: 30f32.to_radians(), rest_rad: [0.0; 3] },
                reach: RodReach {
                    pivot_m: Vec3::new(0.0, 0.0, 198.0),
                    axis: Vec3::z(),
                    length_m_min: 2.0,
                    length_m_max: 2.0,
                    tilt_rad_max: 30f32.to_radians(),
                    step_m_max: 0.5,
                },
            },
            bs_m: Vec3::new(0.0, 0.0, 0.0),
            rest_pose,
            elements_local_m: LAYOUT_2X2_M,
            uav_start_m: [
                Vec3::new(-200.0, -150.0, 250.0),
                Vec3::new(200.0, 150.0, 250.0),
                Vec3::new(-150.0, 200.0, 270.0),
                Vec3::new(150.0, -200.0, 270.0),
            ],
            uav_end_m: [
                Vec3::new(200.0, -150.0, 250.0),
                Vec3::new(-200.0, 150.0, 250.0),
                Vec3::new(-150.0, -200.0, 270.0),
                Vec3::new(150.0, 200.0, 270.0),
            ],
            start_jitter_m: 10.0,
            // The site layout of `sixdma scenario layout --draws 40` (scenarios/default.toml).
            hover_layout_m: Some([
                Vec3::new(-0.281, 2.946, 220.000),
                Vec3::new(-2.696, -1.781, 220.000),
                Vec3::new(0.281, -4.696, 220.000),
                Vec3::new(2.696, 0.781, 220.000),
            ]),
            uav_window_slots: [[0, slots as u32]; UAVS],
            uav_released_on_arrival: 0,
            targets_m: [Vec3::new(12.0, 8.0, 215.0), Vec3::new(-10.0, 12.0, 218.0), Vec3::new(4.0, -14.0, 212.0)],
            circle_tilt_rad: 20f32.to_radians(),
            arrival_tolerance_m: 1.0,
            rewards: RewardWeights {
                collision: 20.0,
                blocking: 10.0,
                sensing_shortfall: 10.0,
                power_excess: 1.0,
                sensing_bonus: 1.0,
                pointing: 1.0,
            },
        }
    }

    /// Δt in seconds.
    pub fn slot_s(&self) -> f32 {
        self.limits.slot_s
    }

    /// The UAVs in the system in slot `slot` ([`Scenario::uav_window_slots`]).
    pub fn active_at(&self, slot: usize) -> crate::presence::ActiveUavs {
        let mut bits = 0u8;
        for (m, [join, leave]) in self.uav_window_slots.iter().enumerate() {
            if (*join as usize) <= slot && slot < *leave as usize {
                bits |= 1 << m;
            }
        }
        crate::presence::ActiveUavs::from_bits(bits).unwrap_or(crate::presence::ActiveUavs::NONE)
    }

    /// The UAVs of `active` that are released on arrival and stand within the arrival
    /// tolerance of their end points at `positions_m`: from the next slot on they are not in
    /// the system ([`Scenario::uav_released_on_arrival`]; the plant and the planner's
    /// kinematics both call this).
    pub fn released_arrivals(&self, active: crate::presence::ActiveUavs, positions_m: &[Vec3; UAVS]) -> u8 {
        let mut bits = 0;
        for m in 0..UAVS {
            let flagged = active.contains(m) && self.uav_released_on_arrival & (1 << m) != 0;
            if flagged && crate::constraints::arrived(&positions_m[m], &self.uav_end_m[m], self.arrival_tolerance_m) {
                bits |= 1 << m;
            }
        }
        bits
    }

    /// The slot before which UAV `m` must reach its end point: its leave slot (K for a UAV
    /// that stays to the end).
    pub fn uav_leave_slot(&self, m: usize) -> usize {
        self.uav_window_slots.get(m).map_or(self.slots, |w| (w[1] as usize).min(self.slots))
    }

    /// The windows of `scenarios/traffic.toml` scaled to K: one UAV from the start, the second
    /// joins at K/12, the third joins at K/6 and leaves at 5K/6, the fourth joins at K/4 and
    /// leaves at 11K/12, so 1, 2, 3 and 4 UAVs are in the system at different times.
    pub fn traffic_windows(&self) -> [[u32; 2]; UAVS] {
        let k = self.slots as u32;
        let mut w = [[0, k]; UAVS];
        let shape = [[0, 12], [1, 12], [2, 10], [3, 11]];
        for (wm, [join, leave]) in w.iter_mut().zip(shape.iter()) {
            *wm = [k * join / 12, k * leave / 12];
        }
        w
    }

    /// This scenario with only the first `k` UAVs, each in the system for the whole episode
    /// (`sixdma eval --active-uavs K`).
    pub fn with_active_uavs(&self, k: usize) -> Self {
        let mut s = *self;
        for (m, w) in s.uav_window_slots.iter_mut().enumerate() {
            *w = if m < k { [0, self.slots as u32] } else { [0, 0] };
        }
        s
    }

    /// How observations normalise positions: the flight area's centre, and its largest
    /// half-extent in metres (one observation unit).
    pub fn position_normalisation(&self) -> (Vec3, f32) {
        let a = &self.limits.flight_area;
        let centre = (a.min_m + a.max_m) * 0.5;
        let half = (a.max_m - a.min_m) * 0.5;
        (centre, half.x.max(half.y).max(half.z))
    }

    /// Checks every value; the error names the key (as in the TOML file).
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let l = &self.limits;
        positive(self.radio.wavelength_m, "radio.wavelength_m")?;
        positive(self.radio.noise_comm_w, "radio.noise_comm_dbm")?;
        positive(self.radio.noise_sense_w, "radio.noise_sense_dbm")?;
        if self.slots == 0 || self.slots > 100_000 {
            bad("time.slots", "must be between 1 and 100000")?;
        }
        positive(l.slot_s, "time.total_s")?;
        if self.sixdma_period_slots == 0 {
            bad("time.sixdma_period_slots", "must be at least 1")?;
        }
        if self.sixdma_period_slots > self.slots {
            bad("time.sixdma_period_slots", "T_r must not exceed K (time.slots)")?;
        }
        positive(l.uav_speed_mps_max, "uav.speed_mps_max")?;
        non_negative(l.uav_spacing_m_min, "uav.spacing_m_min")?;
        positive(l.tx_power_w_max, "radio.tx_power_mw_max")?;
        positive(l.sensing_snr_min, "sensing.snr_db_min")?;
        non_negative(l.element_spacing_m_min, "surface.elements_local_m")?;
        positive(l.rotation.step_rad_max, "surface.rotation_deg_step_max")?;
        positive(l.rotation.abs_rad_max, "surface.rotation_deg_abs_max")?;
        if !finite3(&l.flight_area.min_m)
            || !finite3(&l.flight_area.max_m)
            || (0..3).any(|i| l.flight_area.min_m[i] >= l.flight_area.max_m[i])
        {
            bad("area", "each minimum must be below its maximum")?;
        }
        let reach = &l.reach;
        if !finite3(&reach.pivot_m) || !((crate::geometry::norm(&reach.axis) - 1.0).abs() < 1e-4) {
            bad("surface.rod_axis", "pivot must be finite and the axis a unit vector")?;
        }
        positive(reach.length_m_min, "surface.rod_length_m_min")?;
        if !(reach.length_m_max >= reach.length_m_min) || !reach.length_m_max.is_finite() {
            bad("surface.rod_length_m_max", "must be finite and ≥ rod_length_m_min")?;
        }
        non_negative(reach.tilt_rad_max, "surface.rod_tilt_deg_max")?;
        positive(reach.step_m_max, "surface.step_m_max")?;
        if !(self.circle_tilt_rad >= 0.0 && self.circle_tilt_rad <= reach.tilt_rad_max) {
            bad("surface.circle_tilt_deg", "must lie between 0 and rod_tilt_deg_max")?;
        }
        non_negative(self.start_jitter_m, "uav.start_jitter_m")?;
        positive(self.arrival_tolerance_m, "uav.arrival_tolerance_m")?;
        for w in [
            self.rewards.collision,
            self.rewards.blocking,
            self.rewards.sensing_shortfall,
            self.rewards.power_excess,
            self.rewards.sensing_bonus,
            self.rewards.pointing,
        ] {
            non_negative(w, "rewards")?;
        }
        if !finite3(&self.bs_m) {
            bad("surface.bs_m", "must be finite")?;
        }
        // The rest pose must be a pose the positioner can hold.
        if !self.rest_pose.is_finite() || l.reach.outside_m(&self.rest_pose.center_m) > 0.0 {
            bad("surface.center_m", "the rest centre must be the rod tip: pivot + length·axis")?;
        }
        let array = PlacedArray::new(&self.rest_pose, &self.elements_local_m);
        if self.elements_local_m.iter().flatten().any(|v| !v.is_finite()) {
            bad("surface.elements_local_m", "must be finite")?;
        }
        if array.min_element_spacing_m() < l.element_spacing_m_min {
            bad("surface.elements_local_m", "elements closer than λ/2 (P1d)")?;
        }
        for p in self.uav_start_m.iter().chain(self.uav_end_m.iter()) {
            if !finite3(p) || !l.flight_area.contains(p) {
                bad("uav.start_m / uav.end_m", "every start and end point must lie inside the flight area")?;
            }
            if front_margin_m(&array.center_m, &array.normal, p) < 0.0 {
                bad("uav.start_m / uav.end_m", "a start or end point is behind the surface at its rest pose")?;
            }
        }
        if min_pairwise_distance_m(&self.uav_start_m) < l.uav_spacing_m_min + 2.0 * crate::fpu::sqrtf(3.0) * self.start_jitter_m {
            bad("uav.start_m", "start points (with their jitter) closer than d_min")?;
        }
        // Read only by observation layout 4; a build without it never looks at the layout.
        #[cfg(feature = "uav-stations")]
        if let Some(layout) = &self.hover_layout_m {
            for p in layout.iter() {
                if !finite3(p) || !l.flight_area.contains(p) {
                    bad("uav.hover_layout_m", "every station must lie inside the flight area")?;
                }
                if front_margin_m(&array.center_m, &array.normal, p) < 0.0 {
                    bad("uav.hover_layout_m", "a station is behind the surface at its rest pose")?;
                }
            }
            if min_pairwise_distance_m(layout) < l.uav_spacing_m_min {
                bad("uav.hover_layout_m", "stations closer than d_min")?;
            }
        }
        for t in self.targets_m.iter() {
            if !finite3(t) {
                bad("targets.positions_m", "must be finite")?;
            }
            if front_margin_m(&array.center_m, &array.normal, t) < 0.0 {
                bad("targets.positions_m", "a target is behind the surface at its rest pose")?;
            }
            if crate::geometry::norm(&(t - array.center_m)) < 1.0 {
                bad("targets.positions_m", "a target is within 1 m of the surface")?;
            }
        }
        // The UAVs that may be flagged, and why another is refused (one message per build).
        #[cfg(feature = "release-on-arrival")]
        const RELEASABLE: (u8, &str) = (crate::presence::ActiveUavs::ALL.bits(), "lists more UAVs than this build serves");
        #[cfg(not(feature = "release-on-arrival"))]
        const RELEASABLE: (u8, &str) = (0, "needs the core feature `release-on-arrival`");
        if self.uav_released_on_arrival & !RELEASABLE.0 != 0 {
            bad("uav.released_on_arrival", RELEASABLE.1)?;
        }
        let full = [0, self.slots as u32];
        for (m, ((s, e), w)) in self.uav_start_m.iter().zip(self.uav_end_m.iter()).zip(self.uav_window_slots.iter()).enumerate() {
            let [join, leave] = *w;
            if *w != full {
                #[cfg(not(feature = "uav-presence"))]
                bad("uav.window_slots", "UAVs that join or leave need the core feature `uav-presence`")?;
                if join > leave || leave as usize > self.slots {
                    bad("uav.window_slots", WINDOW_REASONS[m][0])?;
                }
            }
            let d = crate::geometry::norm(&(e - s)) + 2.0 * crate::fpu::sqrtf(3.0) * self.start_jitter_m;
            let steps_needed = libm::ceilf(d / (l.uav_speed_mps_max * l.slot_s)) as usize;
            if join < leave && steps_needed + 1 > (leave - join) as usize {
                if *w == full {
                    bad("uav.end_m", "an end point is unreachable in K slots at v_max")?;
                }
                bad("uav.window_slots", WINDOW_REASONS[m][1])?;
            }
        }
        Ok(())
    }
}

/// Hidden width of the beam and 6DMA actors (two hidden layers, TD3's usual shape; small
/// enough for a Cortex-M4: see `cargo bench -p sixdma-core`).
pub const ACTOR_HIDDEN: usize = 64;
/// Hidden width of the UAV actors: a flight direction and speed from 10 inputs, which runs M
/// times a slot, so its width is the slot's largest lever (docs/experiments.md, "The slot's
/// budget").
pub const UAV_ACTOR_HIDDEN: usize = 32;
/// The UAV agents' actor: o_m → 32 → 32 → a_m.
pub type UavActor<'a> = crate::mlp::Actor<'a, OBS_UAV, UAV_ACTOR_HIDDEN, UAV_ACTOR_HIDDEN, ACT_UAV>;
/// A UAV actor on the neighbours layout ([`UavLayout::Neighbours`]): o_m with neighbours → 32 → 32 → a_m.
pub type UavNeighboursActor<'a> = crate::mlp::Actor<'a, OBS_UAV_NEIGHBOURS, UAV_ACTOR_HIDDEN, UAV_ACTOR_HIDDEN, ACT_UAV>;
/// The beamforming agent's actor: o_beam → 64 → 64 → 2NM.
pub type BeamActor<'a> = crate::mlp::Actor<'a, OBS_BEAM, ACTOR_HIDDEN, ACTOR_HIDDEN, ACT_BEAM>;
/// A beam actor with the structured head ([`crate::beam_head`]): 2M parameters, not beams.
pub type HeadActor<'a> = crate::mlp::Actor<'a, OBS_BEAM, ACTOR_HIDDEN, ACTOR_HIDDEN, { crate::sizes::HEAD_PARAMS }>;
/// The 6DMA agent's actor: o_6DMA → 64 → 64 → 6.
pub type SixDmaActor<'a> = crate::mlp::Actor<'a, OBS_SIXDMA, ACTOR_HIDDEN, ACTOR_HIDDEN, ACT_SIXDMA>;
