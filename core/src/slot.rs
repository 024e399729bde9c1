//! The plant-free maths of one slot: what the agents observe, and how their actions become
//! shielded commands. Every function here is pure: it reads the scenario and what the device
//! measured (UAV positions, the surface pose, the CSI), never a plant. The controller
//! ([`crate::controller`]) runs it on the device; the simulated plant (`env`, feature `sim`)
//! calls the same functions, so both compute the same bits.
//!
//! - observations: [`encode_sixdma_observation`] (o_6DMA), [`encode_observation`] (o_m, o_beam);
//! - actions → commands: [`shield_sixdma`] (6DMA proposal → shielded pose),
//!   [`decode_and_shield`] (beam and UAV actions → shielded beams and velocities).

use crate::blob::Scheme;
use crate::channel::C32;
use crate::constraints::{advance_m, any_perpendicular, check_half_space, check_pose_tilted};
use crate::geometry::{PlacedArray, Pose, Vec3, normal_of};
use crate::presence::ActiveUavs;
use crate::scenario::*;
use crate::shield::{FrontPlane, ShieldReport, half_way_clear, shield_beams, shield_pose};

/// Distance at which the normalised CSI has unit magnitude: `h · 4π d_ref / λ`.
pub const CSI_REFERENCE_DISTANCE_M: f32 = 100.0;

/// The factor `4π·d_ref/λ` that turns a channel into the beam agent's observed CSI.
pub fn csi_scale(wavelength_m: f32) -> f32 {
    4.0 * core::f32::consts::PI * CSI_REFERENCE_DISTANCE_M / wavelength_m
}

/// Layer-2 observations.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Observation {
    /// o_m per UAV agent: positions normalised ([`normalise_position`]), t = k/K.
    pub uav: [[f32; OBS_UAV]; UAVS],
    /// o_beam: the scaled, phase-turned CSI rows (UAVs, then targets) as real and imaginary parts.
    #[cfg_attr(feature = "serde", serde(with = "crate::serde_array"))]
    pub beam: [f32; OBS_BEAM],
}

/// Layer-2 actions, each entry in [-1, 1] (values outside are clipped; NaN goes to the
/// shield's safe action).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Layer2Action {
    /// a_m per UAV agent: direction (3) and speed.
    pub uav: [[f32; ACT_UAV]; UAVS],
    /// The beam action: 2NM reals, scaled to full power by [`beams_from_action`].
    pub beam: [f32; ACT_BEAM],
}

/// Layer-2 commands after the shield: what the actuators receive for one slot.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Layer2Command {
    /// Transmit beams in √W, one row per UAV.
    pub beams: [[C32; ANTENNAS]; UAVS],
    /// UAV velocities for the slot.
    pub velocity_mps: [Vec3; UAVS],
    /// What the shield did to the beams.
    pub shield_beam: ShieldReport,
    /// What the shield did to the UAV velocities.
    pub shield_uav: ShieldReport,
    /// UAV agents whose proposal would have broken d_min (for the reward r_m).
    pub collision_proposed: [bool; UAVS],
    /// Rounds of the shield's spacing repair that found a pair too close (priced by
    /// [`crate::cost`]; not part of the trace).
    pub spacing_rounds: u8,
}

/// A 6DMA command after the shield.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SixDmaCommand {
    /// The shielded pose.
    pub pose: Pose,
    /// ε2: the proposal would have blocked a UAV or target.
    pub blocking_proposed: bool,
    /// What the shield did to the proposed pose.
    pub shield: ShieldReport,
    /// Stop where you are: the positioner holds whatever pose it is at, and `pose` (the last
    /// command) is only what the controller expects there. The encoder hedge's last resort
    /// ([`hedge_pose_among`]) when no pose is admissible from every pose the surface may be at:
    /// the UAV shield keeps each UAV in front of all of them, so a surface that stays blocks
    /// nobody, where moving to a guess could (docs/campaigns.md, F11; docs/integration.md).
    pub hold: bool,
}

/// `conj(z)/|z|`, the unit factor that turns `z` real and positive (1 for zero or non-finite `z`).
pub fn phase_reference(z: &C32) -> C32 {
    let mag = crate::fpu::sqrtf(z.norm_sqr());
    if mag > 0.0 && mag.is_finite() { C32::new(z.re / mag, -z.im / mag) } else { C32::new(1.0, 0.0) }
}

fn clip(x: f32) -> f32 {
    // NaN stays NaN so the shield can recognise it.
    if x.is_nan() { x } else { x.clamp(-1.0, 1.0) }
}

/// A position in O(1) units: centred on the flight area, divided by its largest half-extent
/// ([`Scenario::position_normalisation`]).
pub fn normalise_position(s: &Scenario, p: &Vec3) -> [f32; 3] {
    let (centre, scale) = s.position_normalisation();
    let q = (p - centre) / scale;
    [q.x, q.y, q.z]
}

/// o_6DMA = {p_BS, p_1 … p_M}, normalised.
pub fn encode_sixdma_observation(s: &Scenario, uav_m: &[Vec3; UAVS]) -> [f32; OBS_SIXDMA] {
    let mut o = [0.0; OBS_SIXDMA];
    o[..3].copy_from_slice(&normalise_position(s, &s.bs_m));
    for (m, p) in uav_m.iter().enumerate() {
        o[3 + 3 * m..6 + 3 * m].copy_from_slice(&normalise_position(s, p));
    }
    o
}

/// The channels a surface at `array` has to the UAVs at `uav_m` and to the scenario's targets
/// (the CSI computed from positions, when the device has no estimate). A receiver at the
/// surface centre cannot occur under the shield; such a set yields zeros.
pub fn model_channels(
    s: &Scenario,
    array: &PlacedArray<ANTENNAS>,
    uav_m: &[Vec3; UAVS],
) -> ([[C32; ANTENNAS]; UAVS], [[C32; ANTENNAS]; TARGETS]) {
    let r = &s.radio;
    let hu = array.channels(r, uav_m).unwrap_or([[C32::new(0.0, 0.0); ANTENNAS]; UAVS]);
    let ht = array.channels(r, &s.targets_m).unwrap_or([[C32::new(0.0, 0.0); ANTENNAS]; TARGETS]);
    (hu, ht)
}

/// Layer-2 observations at slot `slot`: o_m = {p_m, p_BS, p_m^end, t} and o_beam = {H_c, H_s},
/// each CSI row scaled by [`csi_scale`] and turned by [`phase_reference`] of its first entry.
pub fn encode_observation(
    s: &Scenario,
    slot: usize,
    uav_m: &[Vec3; UAVS],
    hu: &[[C32; ANTENNAS]; UAVS],
    ht: &[[C32; ANTENNAS]; TARGETS],
) -> Observation {
    let mut uav = [[0.0; OBS_UAV]; UAVS];
    let bs = normalise_position(s, &s.bs_m);
    for (m, o) in uav.iter_mut().enumerate() {
        o[0..3].copy_from_slice(&normalise_position(s, &uav_m[m]));
        o[3..6].copy_from_slice(&bs);
        o[6..9].copy_from_slice(&normalise_position(s, &s.uav_end_m[m]));
        o[9] = slot as f32 / s.slots as f32;
    }
    let scale = csi_scale(s.radio.wavelength_m);
    let mut beam = [0.0; OBS_BEAM];
    for (row, h) in hu.iter().chain(ht.iter()).enumerate() {
        // A row's common phase carries no information (rates and sensing SNRs depend on
        // |h·w| only), so it is removed: the beam agent sees one CSI per geometry.
        let turn = phase_reference(&h[0]) * scale;
        for (n, x) in h.iter().enumerate() {
            let z = *x * turn;
            beam[2 * (row * ANTENNAS + n)] = z.re;
            beam[2 * (row * ANTENNAS + n) + 1] = z.im;
        }
    }
    Observation { uav, beam }
}

/// P_max at which observation layout 4 leaves the CSI rows as layout 2 scales them (the
/// shipped default's 40 mW).
pub const CSI_POWER_REFERENCE_W: f32 = 0.040;

/// The mission's hover stations: the site's `hover_layout_m` assigned to the mission's nominal
/// start and end points ([`crate::stations::assign_stations`], about 2 000 instructions on the
/// Cortex-M4F); `None` without a layout. The same for every slot of a mission: the
/// controller's state keeps them ([`mission_stations_key`]).
#[cfg(feature = "uav-stations")]
pub fn mission_stations(s: &Scenario) -> Option<[Vec3; UAVS]> {
    s.hover_layout_m.map(|layout| crate::stations::assign_stations(&layout, &s.uav_start_m, &s.uav_end_m))
}

/// FNV-1a 64 over the bits of what [`mission_stations`] reads (the layout, the start and end
/// points): kept stations are used only for the fields they were assigned from.
#[cfg(feature = "uav-stations")]
pub fn mission_stations_key(s: &Scenario) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    let mut eat = |p: &Vec3| {
        for x in [p.x, p.y, p.z] {
            h = (h ^ x.to_bits() as u64).wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    match &s.hover_layout_m {
        Some(layout) => layout.iter().for_each(&mut eat),
        None => eat(&Vec3::new(f32::NAN, f32::NAN, f32::NAN)),
    }
    s.uav_start_m.iter().chain(s.uav_end_m.iter()).for_each(eat);
    h
}

/// What observation layout 4 ([`UavLayout::Station`]) adds to layout 2, written over a
/// layout-2 observation:
/// - each UAV's hover station ([`mission_stations`]), normalised like the other positions,
///   over p_BS in its o_m. A scenario without a layout gets NaN there, which the UAV actors
///   refuse (their safe action);
/// - P_max, as a factor `sqrt(P_max / CSI_POWER_REFERENCE_W)` on every CSI row of o_beam, so
///   the beam agent sees the channels at the SNR they will be served at (1 at 40 mW). The
///   structured head's beams do not change with a common row scale (λ is relative to the rows'
///   mean norm), so only what the actor reads does.
#[cfg(feature = "uav-stations")]
pub fn write_layout_4(s: &Scenario, observation: &mut Observation) {
    write_layout_4_with(s, mission_stations(s), observation);
}

/// [`write_layout_4`] with the mission's stations already at hand.
#[cfg(feature = "uav-stations")]
#[inline(never)]
pub fn write_layout_4_with(s: &Scenario, stations: Option<[Vec3; UAVS]>, observation: &mut Observation) {
    for (m, o) in observation.uav.iter_mut().enumerate() {
        let station = stations.map_or([f32::NAN; 3], |st| normalise_position(s, &st[m]));
        o[3..6].copy_from_slice(&station);
    }
    let power_scale = crate::fpu::sqrtf(s.limits.tx_power_w_max / CSI_POWER_REFERENCE_W);
    for x in observation.beam.iter_mut() {
        *x *= power_scale;
    }
}

/// UAV m's observation on the neighbours layout ([`UavLayout::Neighbours`], observation layout
/// 3): its layout-2 o_m, then for every other UAV k in UAV order the position relative to
/// UAV m, `p̂_k − p̂_m`, the difference of the normalised positions o_k[0..3] − o_m[0..3]
/// (so normalised like the other positions: relative metres over the same half-extent, with
/// no centre offset). Built from `observation` alone, it sees what the taps put there
/// (perception errors, faults) exactly as o_m does. `None` for `m ≥ M`.
pub fn uav_observation_with_neighbours(observation: &Observation, m: usize) -> Option<[f32; OBS_UAV_NEIGHBOURS]> {
    let own = observation.uav.get(m)?;
    let mut o = [0.0; OBS_UAV_NEIGHBOURS];
    o[..OBS_UAV].copy_from_slice(own);
    let others = observation.uav.iter().enumerate().filter(|(k, _)| *k != m);
    for (slot, (_, other)) in o[OBS_UAV..].chunks_exact_mut(3).zip(others) {
        for (d, (a, b)) in slot.iter_mut().zip(other[..3].iter().zip(own[..3].iter())) {
            *d = a - b;
        }
    }
    Some(o)
}

/// The pose a 6DMA action asks for from the pose `current`, restricted by the scheme (before
/// the shield).
pub fn sixdma_proposal(s: &Scenario, scheme: Scheme, current: &Pose, action: &[f32; ACT_SIXDMA]) -> Pose {
    let reach = &s.limits.reach;
    let a = action.map(clip);
    let mut rotation_rad = current.rotation_rad;
    for (axis, r) in rotation_rad.iter_mut().enumerate() {
        *r += a[axis] * s.limits.rotation.step_rad_max;
    }
    let rod_point = |azimuth_rad: f32, tilt_rad: f32, length_m: f32| {
        let e1 = any_perpendicular(&reach.axis);
        let e2 = reach.axis.cross(&e1);
        let (sa, ca) = crate::trig::sincosf(azimuth_rad);
        let (st, ct) = crate::trig::sincosf(tilt_rad);
        reach.pivot_m + (reach.axis * ct + (e1 * ca + e2 * sa) * st) * length_m
    };
    let azimuth_rad = a[3] * core::f32::consts::PI;
    let tilt_rad = (a[4] + 1.0) * 0.5 * reach.tilt_rad_max;
    let length_m = reach.length_m_min + (a[5] + 1.0) * 0.5 * (reach.length_m_max - reach.length_m_min);
    let rest = s.rest_pose;
    match scheme {
        Scheme::Proposed | Scheme::Td3 => Pose { center_m: rod_point(azimuth_rad, tilt_rad, length_m), rotation_rad },
        Scheme::RotationOnly => Pose { center_m: rest.center_m, rotation_rad },
        Scheme::CircularOnly => {
            Pose { center_m: rod_point(azimuth_rad, s.circle_tilt_rad, reach.length_m_min), rotation_rad: rest.rotation_rad }
        }
        Scheme::Fpa => rest,
    }
}

/// The UAVs and the targets: the points a pose must not block.
pub fn points_in_front(s: &Scenario, uav_m: &[Vec3; UAVS]) -> [Vec3; UAVS + TARGETS] {
    let mut pts = [Vec3::zeros(); UAVS + TARGETS];
    pts[..UAVS].copy_from_slice(uav_m);
    pts[UAVS..].copy_from_slice(&s.targets_m);
    pts
}

/// Points the surface must keep in front: UAVs, targets, and the UAVs' end points (the
/// half-space is convex, so the straight flight of the destination rule can then never be
/// blocked by the surface).
pub fn guarded_points(s: &Scenario, uav_m: &[Vec3; UAVS]) -> [Vec3; 2 * UAVS + TARGETS] {
    let mut guarded = [Vec3::zeros(); 2 * UAVS + TARGETS];
    guarded[..UAVS + TARGETS].copy_from_slice(&points_in_front(s, uav_m));
    guarded[UAVS + TARGETS..].copy_from_slice(&s.uav_end_m);
    guarded
}

/// A 6DMA decision's command: the proposal from `current` ([`sixdma_proposal`]) through the
/// pose shield, with the UAVs at `uav_m`.
pub fn shield_sixdma(s: &Scenario, scheme: Scheme, current: &Pose, uav_m: &[Vec3; UAVS], action: &[f32; ACT_SIXDMA]) -> SixDmaCommand {
    shield_sixdma_guarding(s, scheme, current, uav_m, &[], action)
}

/// Most points a pose keeps in front: [`guarded_points`] and one other hypothesis per UAV.
const GUARDED_MAX: usize = 3 * UAVS + TARGETS;

/// [`guarded_points`] followed by `extra_m` (at most [`UAVS`] points; more are dropped, so a
/// caller passes one per UAV at most), and how many of the array are used.
fn guarded_points_and(s: &Scenario, uav_m: &[Vec3; UAVS], extra_m: &[Vec3]) -> ([Vec3; GUARDED_MAX], usize) {
    let mut points = [Vec3::zeros(); GUARDED_MAX];
    let base = 2 * UAVS + TARGETS;
    points[..base].copy_from_slice(&guarded_points(s, uav_m));
    let extra = extra_m.len().min(UAVS);
    points[base..base + extra].copy_from_slice(&extra_m[..extra]);
    (points, base + extra)
}

/// [`shield_sixdma`] that also keeps `extra_m` in front of the new pose: where UAVs whose fixes
/// are disputed may be instead ([`crate::controller::TelemetryStatus::Disputed`]). With no
/// extra points it is [`shield_sixdma`], bit for bit.
pub fn shield_sixdma_guarding(
    s: &Scenario,
    scheme: Scheme,
    current: &Pose,
    uav_m: &[Vec3; UAVS],
    extra_m: &[Vec3],
    action: &[f32; ACT_SIXDMA],
) -> SixDmaCommand {
    shield_proposal_guarding(s, current, &sixdma_proposal(s, scheme, current, action), uav_m, extra_m)
}

/// [`shield_sixdma_guarding`] of a proposed pose rather than an action (the mission's pose
/// plan proposes its poses, [`crate::pose_plan`]).
pub fn shield_proposal_guarding(s: &Scenario, current: &Pose, proposal: &Pose, uav_m: &[Vec3; UAVS], extra_m: &[Vec3]) -> SixDmaCommand {
    let points = points_in_front(s, uav_m);
    let proposed_array = PlacedArray::new(proposal, &s.elements_local_m);
    let blocking_proposed = !proposal.is_finite() || check_half_space(&proposed_array.center_m, &proposed_array.normal, &points).is_some();
    // Without extra points the plain array (no copy: the 6DMA shield's budget).
    let (pose, shield) = if extra_m.is_empty() {
        shield_pose(&s.limits, current, proposal, &s.elements_local_m, &guarded_points(s, uav_m))
    } else {
        let (guarded, n) = guarded_points_and(s, uav_m, extra_m);
        shield_pose(&s.limits, current, proposal, &s.elements_local_m, &guarded[..n])
    };
    SixDmaCommand { pose, blocking_proposed, shield, hold: false }
}

/// The margin over Γ_min, in dB, that the pose sensing guard ([`guard_pose_sensing`]) keeps:
/// a pose that only just reaches Γ_min leaves the beams almost nothing but sensing. 3 dB: Γ_min
/// with half of P_max. Chosen on 100 validation draws (seeds 2 000 000 …) with `runs/site-st2`:
/// mean fraction of the optimiser 0.919 / 0.922 / 0.921 / 0.921 at 1 / 3 / 6 / 30 dB (0.900
/// without the guard; docs/site.md).
pub const POSE_SENSING_MARGIN_DB: f32 = 3.0;

/// The sensing capability of `pose` ([`crate::shield::sensing_capability`] at P_max on the
/// scenario's targets), linear. With `uav-stations` only (like its one caller, the guard):
/// compiled into an image without it, it changed how LLVM inlined the channels there (+628 B).
#[cfg(feature = "uav-stations")]
pub fn pose_sensing_capability(s: &Scenario, pose: &Pose) -> f32 {
    let array = PlacedArray::new(pose, &s.elements_local_m);
    match array.channels(&s.radio, &s.targets_m) {
        Ok(ht) => crate::shield::sensing_capability::<ANTENNAS, TARGETS>(&ht, s.limits.tx_power_w_max, s.radio.noise_sense_w),
        Err(_) => 0.0,
    }
}

/// The pose sensing guard (issue 22: the worst site draws are the low-P_max ones, where a
/// learned pose can leave Γ_min out of every beam's reach). A shielded 6DMA command whose pose
/// cannot reach Γ_min plus [`POSE_SENSING_MARGIN_DB`] at P_max ([`pose_sensing_capability`])
/// holds the `current` pose instead when the current one reaches more and meets Γ_min itself
/// (where no pose near meets it, the guard's hold would trade rate for no slot). Either way the pose's
/// report is flagged [`ShieldReport::SENSING_GUARDED`] (the command's pose fell short; whether
/// it was held shows in the pose). Holding is a move of nothing, the pose shield's own
/// fallback, and the current pose is held only if every point (UAVs at `uav_m`, and `extra_m`,
/// as [`shield_sixdma_guarding`] shielded the command) is clear in front of it.
///
/// `current_capability` is the current pose's capability when known (the guard's result at the
/// decision that chose it, [`crate::controller::ControllerState::at_rest`] at boot): with it
/// a decision computes one capability, without it two when the command falls short. The
/// decision is the same either way. Returns the command and its pose's capability.
#[cfg(feature = "uav-stations")]
pub fn guard_pose_sensing(
    s: &Scenario,
    current: &Pose,
    current_capability: Option<f32>,
    uav_m: &[Vec3; UAVS],
    extra_m: &[Vec3],
    mut command: SixDmaCommand,
) -> (SixDmaCommand, Option<f32>) {
    if command.pose == *current || !current.is_finite() {
        return (command, current_capability);
    }
    let commanded = pose_sensing_capability(s, &command.pose);
    let floor = s.limits.sensing_snr_min * libm::expf(POSE_SENSING_MARGIN_DB * (core::f32::consts::LN_10 / 10.0));
    if commanded >= floor {
        return (command, Some(commanded));
    }
    command.shield.set(ShieldReport::SENSING_GUARDED);
    let held = current_capability.unwrap_or_else(|| pose_sensing_capability(s, current));
    // Holding a pose that cannot meet Γ_min either buys no slot of sensing, only rate lost.
    if held <= commanded || !(held >= s.limits.sensing_snr_min) {
        return (command, Some(commanded));
    }
    let (points, n) = guarded_points_and(s, uav_m, extra_m);
    if !crate::shield::clear_of_points(current, &points[..n]) {
        return (command, Some(commanded));
    }
    command.pose = *current;
    (command, Some(held))
}

/// The 6DMA command when the encoder disagrees with the last pose command. The controller
/// cannot tell a stuck or slipping actuator (the encoder is right) from a wrong encoder (the
/// last command is right), so the pose it commands must be admissible from both: rotation
/// step and bounds, reach and step, every point in front, at the pose and half-way to it (where
/// a slipping positioner stops, [`crate::shield::half_way_pose`]). `command` is [`shield_sixdma`]'s
/// from the encoder's pose, so unless it is a `FALLBACK` it is admissible from the encoder's
/// pose already and is tested from the last command only. It is kept if it passes; else the
/// last command, else the encoder's pose, the first admissible from both (flagged
/// [`ShieldReport::ENCODER_HEDGED`]); else a hold ([`SixDmaCommand::hold`], the pose field the
/// last command; also [`ShieldReport::FALLBACK`]). Always flags [`ShieldReport::ENCODER_UNCONFIRMED`].
pub fn hedge_pose(s: &Scenario, encoder: &Pose, expected: &Pose, uav_m: &[Vec3; UAVS], command: SixDmaCommand) -> SixDmaCommand {
    hedge_pose_among(s, &[*encoder, *expected], true, Some(1), uav_m, &[], command)
}

/// [`hedge_pose`] over any set of poses the surface may be at ([`crate::controller::pose_hypotheses`]).
/// `command` was shielded from `hypotheses[0]`, which is the encoder's pose when
/// `first_is_reading`; `hypotheses[command_index]` is the last command (the positioner's
/// setpoint, the last resort; without it the first hypothesis is). The command must be
/// admissible from every hypothesis, with its half-way pose; the candidates are the shielded
/// pose, then the last resort, then the hypotheses in order. `extra_m` are points kept
/// in front besides [`guarded_points`] (as in [`shield_sixdma_guarding`]). With the encoder
/// and the last command alone and no extra points it is [`hedge_pose`] bit for bit.
#[inline(never)]
pub fn hedge_pose_among(
    s: &Scenario,
    hypotheses: &[Pose],
    first_is_reading: bool,
    command_index: Option<usize>,
    uav_m: &[Vec3; UAVS],
    extra_m: &[Vec3],
    mut command: SixDmaCommand,
) -> SixDmaCommand {
    command.shield.set(ShieldReport::ENCODER_UNCONFIRMED);
    let Some(first) = hypotheses.first() else {
        return command;
    };
    let last_resort = command_index.and_then(|i| hypotheses.get(i)).unwrap_or(first);
    let (guarded, n) = guarded_points_and(s, uav_m, extra_m);
    let points = &guarded[..n];
    let reach = s.limits.reach.tilted();
    // Admissible from `start`, and so is the pose half-way there (a slip stops there).
    let from = |start: &Pose, p: &Pose, normal: &Vec3| {
        check_pose_tilted(start, p, normal, points, &s.limits, &reach).is_none() && half_way_clear(start, p, points, &reach)
    };
    let shielded_from_first = first_is_reading && !command.shield.has(ShieldReport::FALLBACK);
    let normal = normal_of(command.pose.rotation_rad);
    let kept = hypotheses.iter().enumerate().all(|(i, h)| (i == 0 && shielded_from_first) || from(h, &command.pose, &normal));
    if kept {
        return command;
    }
    command.shield.set(ShieldReport::ENCODER_HEDGED);
    let from_all = |p: &Pose| {
        let normal = normal_of(p.rotation_rad);
        hypotheses.iter().all(|h| from(h, p, &normal))
    };
    let order = core::iter::once(last_resort).chain(hypotheses.iter());
    command.pose = match order.into_iter().find(|p| from_all(p)) {
        Some(p) => *p,
        None => {
            command.shield.set(ShieldReport::FALLBACK);
            command.hold = true;
            *last_resort
        }
    };
    command
}

/// Beams from a beam action: `W = √(P_max / ‖A‖²_F) · A` (NOTES §4: full power loses
/// nothing). A zero or non-finite `A` gives NaN, which the shield turns into MRT.
pub fn beams_from_action(s: &Scenario, action: &[f32; ACT_BEAM]) -> [[C32; ANTENNAS]; UAVS] {
    let mut w = [[C32::new(0.0, 0.0); ANTENNAS]; UAVS];
    for (i, c) in w.as_flattened_mut().iter_mut().enumerate() {
        *c = C32::new(clip(action[2 * i]), clip(action[2 * i + 1]));
    }
    let norm_sq: f32 = w.as_flattened().iter().map(|c| c.norm_sqr()).sum();
    let scale =
        if norm_sq > 0.0 && norm_sq.is_finite() { crate::fpu::sqrtf(s.limits.tx_power_w_max / norm_sq) * (1.0 - 1e-6) } else { f32::NAN };
    for c in w.as_flattened_mut() {
        *c *= scale;
    }
    w
}

/// Velocity of UAV `m` at `p` in slot `slot` from its action: direction `a[0..3]`
/// (normalised), speed `(a[3]+1)/2·v_max`; then the destination rule: once
/// `⌈‖p − p_end‖ / (v_max Δt)⌉ ≥ K − k − 1`, fly straight to the end point (DeepLSC's rule,
/// NOTES §4).
pub fn uav_velocity_from_action(s: &Scenario, slot: usize, m: usize, p: &Vec3, action: &[f32; ACT_UAV]) -> Vec3 {
    let v_max = s.limits.uav_speed_mps_max;
    let to_end = s.uav_end_m[m] - p;
    let dist_m = crate::geometry::norm(&to_end);
    let step_m = v_max * s.slot_s();
    // K for a UAV that stays to the end; its leave slot for one that leaves earlier.
    let remaining = s.uav_leave_slot(m).saturating_sub(slot + 1);
    if libm::ceilf(dist_m / step_m) as usize >= remaining {
        if dist_m <= 0.0 {
            return Vec3::zeros();
        }
        let speed = (dist_m / s.slot_s()).min(v_max * (1.0 - 1e-6));
        return to_end / dist_m * speed;
    }
    let a = action.map(clip);
    let dir = Vec3::new(a[0], a[1], a[2]);
    if !dir.iter().all(|x| x.is_finite()) || !a[3].is_finite() {
        return Vec3::new(f32::NAN, f32::NAN, f32::NAN);
    }
    let n = crate::geometry::norm(&dir);
    if n < 1e-6 {
        return Vec3::zeros();
    }
    dir / n * ((a[3] + 1.0) * 0.5 * v_max)
}

/// Layer-2 actions → beams and UAV velocities through the shield, in slot `slot` with the
/// UAVs at `uav_m` kept in front of every plane of `planes` (the surface's, and the last
/// commanded pose's while the encoder disagrees with it), and their channels `hu` (the beam
/// shield's MRT fallback needs them). A UAV with `hold[m]` set is commanded to hover whatever
/// its action (the controller's response to lost telemetry); the shield then keeps the others
/// clear of it.
pub fn decode_and_shield(
    s: &Scenario,
    slot: usize,
    planes: &[FrontPlane],
    uav_m: &[Vec3; UAVS],
    action: &Layer2Action,
    hu: &[[C32; ANTENNAS]; UAVS],
    hold: &[bool; UAVS],
) -> Layer2Command {
    decode_and_shield_around(s, slot, planes, uav_m, action, hu, hold, &[], ActiveUavs::ALL, usize::MAX)
}

/// [`decode_and_shield`] with every UAV kept d_min from `obstacles_m`: where UAVs whose fixes
/// are disputed may be instead ([`crate::shield::shield_uav_velocities_around`]). Only the UAVs
/// of `active` are served and shielded; the others get a zero beam and a zero velocity and are
/// in no check ([`crate::presence`]; feature `uav-presence`, without which all are served).
/// At most `max_spacing_rounds` rounds of the spacing repair (the slot's allowance; more, and
/// every UAV hovers: [`crate::shield::shield_uav_velocities_first`]; `usize::MAX`: no limit).
#[allow(clippy::too_many_arguments)]
pub fn decode_and_shield_around(
    s: &Scenario,
    slot: usize,
    planes: &[FrontPlane],
    uav_m: &[Vec3; UAVS],
    action: &Layer2Action,
    hu: &[[C32; ANTENNAS]; UAVS],
    hold: &[bool; UAVS],
    obstacles_m: &[Vec3],
    active: ActiveUavs,
    max_spacing_rounds: usize,
) -> Layer2Command {
    #[cfg(feature = "uav-presence")]
    if !active.is_all() {
        return decode_and_shield_present(s, slot, planes, uav_m, action, hu, hold, obstacles_m, active, max_spacing_rounds);
    }
    let l = &s.limits;
    let proposed_beams = beams_from_action(s, &action.beam);
    let (beams, shield_beam) = shield_beams(l, &proposed_beams, hu);
    let mut proposed_v = [Vec3::zeros(); UAVS];
    for (m, v) in proposed_v.iter_mut().enumerate() {
        if !hold[m] {
            *v = uav_velocity_from_action(s, slot, m, &uav_m[m], &action.uav[m]);
        }
    }
    let collision_proposed = proposed_collisions(s, uav_m, &proposed_v, active);
    let (velocity_mps, shield_uav, spacing_rounds) =
        crate::shield::shield_uav_velocities_first(l, planes, uav_m, &proposed_v, obstacles_m, UAVS, max_spacing_rounds);
    Layer2Command { beams, velocity_mps, shield_beam, shield_uav, collision_proposed, spacing_rounds }
}

/// Per UAV of `active`, whether its proposed move ends closer than d_min to another's.
fn proposed_collisions(s: &Scenario, uav_m: &[Vec3; UAVS], proposed_v: &[Vec3; UAVS], active: ActiveUavs) -> [bool; UAVS] {
    let l = &s.limits;
    let mut proposed_next = [Vec3::zeros(); UAVS];
    for m in 0..UAVS {
        proposed_next[m] = advance_m(&uav_m[m], &proposed_v[m], l.slot_s);
    }
    let mut collision_proposed = [false; UAVS];
    for i in 0..UAVS {
        for j in (i + 1)..UAVS {
            let d = crate::geometry::norm(&(proposed_next[i] - proposed_next[j]));
            if !(d >= l.uav_spacing_m_min) && active.contains(i) && active.contains(j) {
                collision_proposed[i] = true;
                collision_proposed[j] = true;
            }
        }
    }
    collision_proposed
}

/// [`decode_and_shield_around`] for a partial active set: the absent UAVs' beam entries are
/// zeroed before the power scaling (the present ones share P_max), the velocity shield runs on
/// the present UAVs packed at the front, and absent UAVs hover and get zero beams. With none
/// present the beams are zero; the caller adds the sensing beam ([`crate::shield::sensing_only_beams`]).
#[cfg(feature = "uav-presence")]
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn decode_and_shield_present(
    s: &Scenario,
    slot: usize,
    planes: &[FrontPlane],
    uav_m: &[Vec3; UAVS],
    action: &Layer2Action,
    hu: &[[C32; ANTENNAS]; UAVS],
    hold: &[bool; UAVS],
    obstacles_m: &[Vec3],
    active: ActiveUavs,
    max_spacing_rounds: usize,
) -> Layer2Command {
    let l = &s.limits;
    let zero = [C32::new(0.0, 0.0); ANTENNAS];
    let mut beam_action = action.beam;
    let mut rows = *hu;
    for m in 0..UAVS {
        if !active.contains(m) {
            beam_action[2 * ANTENNAS * m..2 * ANTENNAS * (m + 1)].fill(0.0);
            rows[m] = zero;
        }
    }
    let (mut beams, shield_beam) = if active.count() == 0 {
        ([zero; UAVS], crate::shield::ShieldReport::default())
    } else {
        shield_beams(l, &beams_from_action(s, &beam_action), &rows)
    };
    let mut proposed_v = [Vec3::zeros(); UAVS];
    for m in 0..UAVS {
        if !active.contains(m) {
            beams[m] = zero;
        } else if !hold[m] {
            proposed_v[m] = uav_velocity_from_action(s, slot, m, &uav_m[m], &action.uav[m]);
        }
    }
    let collision_proposed = proposed_collisions(s, uav_m, &proposed_v, active);
    let (packed_m, n) = active.pack(uav_m);
    let (packed_v, _) = active.pack(&proposed_v);
    let (shielded_v, shield_uav, spacing_rounds) =
        crate::shield::shield_uav_velocities_first(l, planes, &packed_m, &packed_v, obstacles_m, n, max_spacing_rounds);
    let mut velocity_mps = [Vec3::zeros(); UAVS];
    active.unpack(&shielded_v, &mut velocity_mps);
    Layer2Command { beams, velocity_mps, shield_beam, shield_uav, collision_proposed, spacing_rounds }
}

/// The UAV positions the pose must keep in front in slot `slot`: a UAV not in the system
/// stands where it will join (its nominal start, where the plant holds a UAV that joins after
/// slot 0) or where it left (its end point). The positions of absent UAVs are not known to the
/// controller; these points are mission facts.
pub fn positions_with_absent(s: &Scenario, slot: usize, active: ActiveUavs, uav_m: &[Vec3; UAVS]) -> [Vec3; UAVS] {
    core::array::from_fn(|m| if active.contains(m) { uav_m[m] } else { absent_point(s, slot, m) })
}

/// Where absent UAV `m` stands for the controller in slot `slot`: its nominal start before it
/// joins, its end point after it leaves (a UAV that never comes: its end point). Both are kept
/// in front of every pose, so they may also rule out pose hypotheses.
pub fn absent_point(s: &Scenario, slot: usize, m: usize) -> Vec3 {
    if slot < s.uav_window_slots[m][0] as usize { s.uav_start_m[m] } else { s.uav_end_m[m] }
}

/// Where UAVs that have yet to join will appear (their nominal starts), packed at the front,
/// and how many: the present UAVs keep d_min from them, so a UAV that joins finds room.
pub fn waiting_starts(s: &Scenario, slot: usize) -> ([Vec3; UAVS], usize) {
    let mut out = [Vec3::zeros(); UAVS];
    let mut n = 0;
    for (m, w) in s.uav_window_slots.iter().enumerate() {
        if slot < w[0] as usize && w[0] < w[1] {
            out[n] = s.uav_start_m[m];
            n += 1;
        }
    }
    (out, n)
}

/// Zeroes the observations of the UAVs not in `active`: their o_m and their CSI rows of o_beam
/// (a zero row is never a real channel, so it is the mask the beam agent sees).
pub fn mask_absent(observation: &mut Observation, active: ActiveUavs) {
    for m in 0..UAVS {
        if !active.contains(m) {
            observation.uav[m] = [0.0; OBS_UAV];
            observation.beam[2 * ANTENNAS * m..2 * ANTENNAS * (m + 1)].fill(0.0);
        }
    }
}

/// Zeroes the absent UAVs' positions in o_6DMA ([`encode_sixdma_observation`]).
pub fn mask_absent_sixdma(observation: &mut [f32; OBS_SIXDMA], active: ActiveUavs) {
    for m in 0..UAVS {
        if !active.contains(m) {
            observation[3 + 3 * m..6 + 3 * m].fill(0.0);
        }
    }
}
