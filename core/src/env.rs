//! The environment: the paper's MDP (Section IV-C), deterministic, allocation-free. The host
//! trainer learns on it and the firmware simulation uses it as the plant.
//!
//! One slot, as in Algorithm 1:
//! 1. if `k % T_r == 0`: [`Env::observe_sixdma`] → [`Env::act_sixdma`] (pose through the
//!    shield; its reward window of the next T_r slots opens);
//! 2. [`Env::observe`] → [`Env::step`]: beams (full power, shielded) and metrics at the
//!    current positions, then the UAV moves (destination rule, shielded).
//!
//! Rewards follow eq. (26); penalties are computed on what the agents *proposed* (before
//! the shield), because after the shield no hard constraint is ever broken.

use crate::blob::Scheme;
use crate::channel::{C32, SlotMetrics, slot_metrics};
use crate::constraints::{
    ConstraintKind, advance_m, check_flight_area, check_half_space, check_pose, check_tx_power, check_uav_spacing, check_uav_speed,
};
use crate::geometry::{PlacedArray, Pose, Vec3};
use crate::hash::{FNV1A64_OFFSET, Fnv1a64};
use crate::rng::SplitMix64;
use crate::scenario::*;
use crate::shield::ShieldReport;
pub use crate::slot::{CSI_REFERENCE_DISTANCE_M, Layer2Action, Layer2Command, Observation, SixDmaCommand, csi_scale, phase_reference};

/// What one slot produced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlotOutcome {
    /// The slot just played.
    pub slot: usize,
    /// Channel metrics of the slot, at the positions before the UAVs moved.
    pub metrics: SlotMetrics<UAVS, TARGETS>,
    /// r_m of eq. (26a).
    pub reward_uav: [f32; UAVS],
    /// r_beam of eq. (26b).
    pub reward_beam: f32,
    /// r_6DMA of eq. (26c), when this slot closed a 6DMA window.
    pub reward_sixdma: Option<f32>,
    /// UAV agents whose proposal would have broken d_min (ε1 = 1).
    pub collision_proposed: [bool; UAVS],
    /// What the shield did to the UAV velocities.
    pub shield_uav: ShieldReport,
    /// What the shield did to the beams.
    pub shield_beam: ShieldReport,
    /// Hard constraints broken by what was *commanded* (after the shield): always zero.
    pub hard_violations: u32,
    /// The episode ended with this slot.
    pub done: bool,
}

/// Result of a 6DMA decision.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SixDmaOutcome {
    /// The pose the surface moved to.
    pub pose: Pose,
    /// ε2: the proposal would have blocked a UAV or target.
    pub blocking_proposed: bool,
    /// What the shield did to the proposed pose.
    pub shield: ShieldReport,
}

/// Per-episode totals.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct EpisodeMetrics {
    /// Slots played.
    pub slots: u32,
    /// Σ over slots of R_total (bit/s/Hz); divide by `slots` for the mean.
    pub sum_rate_total: f32,
    /// Σ over slots of the linear mean sensing SNR.
    pub sensing_snr_mean_total: f32,
    /// Smallest per-slot mean sensing SNR (linear).
    pub sensing_snr_mean_min: f32,
    /// Slots whose mean sensing SNR fell below Γ_min.
    pub sensing_shortfall_slots: u32,
    /// Commanded violations by [`ConstraintKind`] (hard ones must stay zero).
    pub violations: [u32; ConstraintKind::COUNT],
    /// Slots in which the shield changed a layer-2 proposal, plus 6DMA decisions it changed.
    pub shield_interventions: u32,
    /// Slots in which some UAV proposal would have broken d_min.
    pub collision_proposals: u32,
    /// 6DMA decisions whose proposal would have blocked a UAV or target.
    pub blocking_proposals: u32,
    /// UAVs farther than the arrival tolerance from their end point when the episode ended.
    pub destination_misses: u32,
}

impl EpisodeMetrics {
    /// Mean R_total per slot in bit/s/Hz (0 before the first slot).
    pub fn mean_sum_rate_bps_hz(&self) -> f32 {
        crate::constraints::per_slot_mean(self.sum_rate_total, self.slots)
    }
    /// Mean over slots of the linear mean sensing SNR (0 before the first slot).
    pub fn mean_sensing_snr(&self) -> f32 {
        crate::constraints::per_slot_mean(self.sensing_snr_mean_total, self.slots)
    }
    /// Commanded violations of hard constraints (must stay zero).
    pub fn hard_violations(&self) -> u32 {
        ConstraintKind::hard_total(&self.violations)
    }
}

/// Why a call was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EnvError {
    /// The episode has ended; call `reset`.
    Done,
    /// `act_sixdma` outside a 6DMA slot (`k % T_r != 0`) or twice in one.
    NotSixDmaSlot,
}

/// The plant: UAVs, the surface, targets, and the slot clock.
#[derive(Clone, Debug)]
pub struct Env {
    scenario: Scenario,
    scheme: Scheme,
    slot: usize,
    uav_m: [Vec3; UAVS],
    start_m: [Vec3; UAVS],
    pose: Pose,
    array: PlacedArray<ANTENNAS>,
    sixdma_done_for_slot: Option<usize>,
    window_rate_total: f32,
    window_open: bool,
    window_blocking: bool,
    window_pointing: f32,
    /// UAVs released on arrival that have arrived: out of the system from then on.
    #[cfg(feature = "release-on-arrival")]
    released: u8,
    metrics: EpisodeMetrics,
    trace_hash: Fnv1a64,
}

impl Env {
    /// A new environment at slot 0 with un-jittered start points; call [`Env::reset`].
    pub fn new(scenario: Scenario, scheme: Scheme) -> Result<Self, ScenarioError> {
        scenario.validate()?;
        let pose = scenario.rest_pose;
        let mut env = Env {
            scenario,
            scheme,
            slot: 0,
            uav_m: scenario.uav_start_m,
            start_m: scenario.uav_start_m,
            pose,
            array: PlacedArray::new(&pose, &scenario.elements_local_m),
            sixdma_done_for_slot: None,
            window_rate_total: 0.0,
            window_open: false,
            window_blocking: false,
            window_pointing: 0.0,
            #[cfg(feature = "release-on-arrival")]
            released: 0,
            metrics: EpisodeMetrics::default(),
            trace_hash: Fnv1a64::new(),
        };
        env.reset(0);
        Ok(env)
    }

    /// Starts an episode: rest pose, start points moved by the seeded jitter.
    pub fn reset(&mut self, seed: u64) {
        let s = &self.scenario;
        let mut rng = SplitMix64::new(seed);
        let mut start = s.uav_start_m;
        for (m, p) in start.iter_mut().enumerate() {
            let j = Vec3::new(rng.symmetric_f32(), rng.symmetric_f32(), rng.symmetric_f32()) * s.start_jitter_m;
            // A UAV that joins later appears at its nominal start, which the others keep clear
            // (crate::slot::waiting_starts) and the pose keeps in front.
            if s.uav_window_slots[m][0] == 0 {
                *p = s.limits.flight_area.clamp(&(*p + j));
            }
        }
        // Validation reserved room for the jitter, so these hold; keep the plain starts if not.
        let array = PlacedArray::new(&s.rest_pose, &s.elements_local_m);
        if check_uav_spacing(&start, s.limits.uav_spacing_m_min).is_some()
            || check_half_space(&array.center_m, &array.normal, &start).is_some()
        {
            start = s.uav_start_m;
        }
        self.slot = 0;
        self.uav_m = start;
        self.start_m = start;
        self.pose = s.rest_pose;
        self.array = array;
        self.sixdma_done_for_slot = None;
        self.window_rate_total = 0.0;
        self.window_open = false;
        self.window_blocking = false;
        self.window_pointing = 0.0;
        #[cfg(feature = "release-on-arrival")]
        {
            self.released = 0;
        }
        self.metrics = EpisodeMetrics { sensing_snr_mean_min: f32::INFINITY, ..EpisodeMetrics::default() };
        self.trace_hash = Fnv1a64::with_state(FNV1A64_OFFSET ^ seed);
    }

    /// The scenario this plant runs.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }
    /// The scheme, which restricts the 6DMA action ([`Env::sixdma_proposal`]).
    pub fn scheme(&self) -> Scheme {
        self.scheme
    }
    /// Index k of the next slot to play.
    pub fn slot(&self) -> usize {
        self.slot
    }
    /// Whether all K slots have been played.
    pub fn done(&self) -> bool {
        self.slot >= self.scenario.slots
    }
    /// Current UAV positions.
    pub fn uav_positions_m(&self) -> &[Vec3; UAVS] {
        &self.uav_m
    }
    /// Current surface pose.
    pub fn pose(&self) -> &Pose {
        &self.pose
    }
    /// The surface at its current pose, precomputed.
    pub fn array(&self) -> &PlacedArray<ANTENNAS> {
        &self.array
    }
    /// Totals of the episode so far.
    pub fn metrics(&self) -> &EpisodeMetrics {
        &self.metrics
    }
    /// FNV-1a over every slot's positions, pose, beams' power and metrics: two runs are the
    /// same trajectory exactly when their hashes agree.
    pub fn trace_hash(&self) -> u64 {
        self.trace_hash.finish()
    }
    /// Whether the 6DMA agent acts at this slot (`k % T_r == 0`).
    pub fn sixdma_due(&self) -> bool {
        !self.done() && self.slot.is_multiple_of(self.scenario.sixdma_period_slots) && self.sixdma_done_for_slot != Some(self.slot)
    }

    /// A position in O(1) units: centred on the flight area, divided by its largest half-extent.
    pub fn normalise_position(&self, p: &Vec3) -> [f32; 3] {
        crate::slot::normalise_position(&self.scenario, p)
    }

    /// o_6DMA = {p_BS, p_1 … p_M}, normalised.
    pub fn observe_sixdma(&self) -> [f32; OBS_SIXDMA] {
        #[allow(unused_mut)]
        let mut o = crate::slot::encode_sixdma_observation(&self.scenario, &self.uav_m);
        #[cfg(feature = "uav-presence")]
        crate::slot::mask_absent_sixdma(&mut o, self.active());
        o
    }

    /// The UAVs in the system in the slot to play ([`Scenario::active_at`], less those
    /// released on arrival that have arrived); once the episode is over, those of its last slot
    /// (the final observation shows who was there at the end).
    pub fn active(&self) -> crate::presence::ActiveUavs {
        let scheduled = self.scenario.active_at(self.slot.min(self.scenario.slots.saturating_sub(1)));
        #[cfg(feature = "release-on-arrival")]
        let scheduled = scheduled.without(self.released);
        scheduled
    }

    /// Channels to the UAVs and targets at the current pose. Errors (a receiver at the
    /// surface centre) cannot occur in a validated scenario under the shield; they yield zeros.
    /// A UAV not in the system has a zero row: nobody is there to receive.
    pub fn channels(&self) -> ([[C32; ANTENNAS]; UAVS], [[C32; ANTENNAS]; TARGETS]) {
        #[allow(unused_mut)]
        let (mut hu, ht) = crate::slot::model_channels(&self.scenario, &self.array, &self.uav_m);
        #[cfg(feature = "uav-presence")]
        {
            let active = self.active();
            for (m, h) in hu.iter_mut().enumerate() {
                if !active.contains(m) {
                    *h = [C32::new(0.0, 0.0); ANTENNAS];
                }
            }
        }
        (hu, ht)
    }

    /// Layer-2 observations: o_m = {p_m, p_BS, p_m^end, t} and o_beam = {H_c, H_s}, each CSI
    /// row scaled by [`csi_scale`] and turned by [`phase_reference`] of its first entry.
    pub fn observe(&self) -> Observation {
        let (hu, ht) = self.channels();
        self.observe_with_channels(&hu, &ht)
    }

    /// [`Env::observe`] from channels already at hand (those of [`Env::channels`]): the
    /// controller computes the CSI once per slot for the beam agent and the beam shield.
    pub fn observe_with_channels(&self, hu: &[[C32; ANTENNAS]; UAVS], ht: &[[C32; ANTENNAS]; TARGETS]) -> Observation {
        #[allow(unused_mut)]
        let mut o = crate::slot::encode_observation(&self.scenario, self.slot, &self.uav_m, hu, ht);
        #[cfg(feature = "uav-presence")]
        crate::slot::mask_absent(&mut o, self.active());
        o
    }

    /// The pose a 6DMA action asks for, restricted by the scheme (before the shield).
    pub fn sixdma_proposal(&self, action: &[f32; ACT_SIXDMA]) -> Pose {
        crate::slot::sixdma_proposal(&self.scenario, self.scheme, &self.pose, action)
    }

    /// The 6DMA agent's decision at a slot with `k % T_r == 0`: [`Env::shield_sixdma`], then
    /// [`Env::act_sixdma_commanded`].
    pub fn act_sixdma(&mut self, action: &[f32; ACT_SIXDMA]) -> Result<SixDmaOutcome, EnvError> {
        if self.done() {
            return Err(EnvError::Done);
        }
        if !self.sixdma_due() {
            return Err(EnvError::NotSixDmaSlot);
        }
        let command = self.shield_sixdma(action);
        self.act_sixdma_commanded(&command)
    }

    /// Points the surface must keep in front: UAVs, targets, and the UAVs' end points (the
    /// half-space is convex, so the straight flight of the destination rule can then never be
    /// blocked by the surface).
    fn guarded_points(&self) -> [Vec3; 2 * UAVS + TARGETS] {
        crate::slot::guarded_points(&self.scenario, &self.present_positions_m())
    }

    /// The UAV positions the pose must keep in front ([`crate::slot::positions_with_absent`]).
    pub fn present_positions_m(&self) -> [Vec3; UAVS] {
        #[cfg(feature = "uav-presence")]
        {
            let active = self.active();
            if !active.is_all() {
                return crate::slot::positions_with_absent(&self.scenario, self.slot, active, &self.uav_m);
            }
        }
        self.uav_m
    }

    /// The controller's half of a 6DMA decision: the proposal through the shield, without
    /// changing the plant (what the positioner's microcontroller computes).
    pub fn shield_sixdma(&self, action: &[f32; ACT_SIXDMA]) -> SixDmaCommand {
        crate::slot::shield_sixdma(&self.scenario, self.scheme, &self.pose, &self.present_positions_m(), action)
    }

    /// The plant's half of a 6DMA decision: moves the surface to an already-shielded pose,
    /// still checking it (a pose that breaks rotation, reach or half-space is counted under
    /// that constraint's [`ConstraintKind`]).
    pub fn act_sixdma_commanded(&mut self, command: &SixDmaCommand) -> Result<SixDmaOutcome, EnvError> {
        if self.done() {
            return Err(EnvError::Done);
        }
        if !self.sixdma_due() {
            return Err(EnvError::NotSixDmaSlot);
        }
        let s = self.scenario;
        let SixDmaCommand { pose, blocking_proposed, shield: report, hold } = *command;
        // A hold: the positioner stays wherever it is.
        let pose = if hold { self.pose } else { pose };
        let guarded = self.guarded_points();
        let array = PlacedArray::new(&pose, &s.elements_local_m);
        if let Some(v) = check_pose(&self.pose, &pose, &array.normal, &guarded, &s.limits) {
            self.metrics.violations[v.kind as usize] += 1;
        }
        if report.intervened() {
            self.metrics.shield_interventions += 1;
        }
        if blocking_proposed {
            self.metrics.blocking_proposals += 1;
        }
        self.pose = pose;
        self.array = array;
        self.sixdma_done_for_slot = Some(self.slot);
        self.window_open = true;
        self.window_rate_total = 0.0;
        self.window_blocking = blocking_proposed;
        // δ5: cosine of the mean angle between the normal and the UAVs, over M.
        let mut angle_sum_rad = 0.0;
        for p in self.uav_m.iter() {
            let d = p - array.center_m;
            let n = crate::geometry::norm(&d);
            let c = if n > 0.0 { (d.dot(&array.normal) / n).clamp(-1.0, 1.0) } else { 1.0 };
            angle_sum_rad += libm::acosf(c);
        }
        self.window_pointing = libm::cosf(angle_sum_rad / UAVS as f32) / UAVS as f32;
        Ok(SixDmaOutcome { pose, blocking_proposed, shield: report })
    }

    /// Beams from a beam action: `W = √(P_max / ‖A‖²_F) · A` (NOTES §4: full power loses
    /// nothing). A zero or non-finite `A` gives NaN, which the shield turns into MRT.
    pub fn beams_from_action(&self, action: &[f32; ACT_BEAM]) -> [[C32; ANTENNAS]; UAVS] {
        crate::slot::beams_from_action(&self.scenario, action)
    }

    /// Velocity from a UAV action: direction `a[0..3]` (normalised), speed `(a[3]+1)/2·v_max`;
    /// then the destination rule: once `⌈‖p − p_end‖ / (v_max Δt)⌉ ≥ K − k − 1`, fly straight
    /// to the end point (DeepLSC's rule, NOTES §4).
    pub fn uav_velocity_from_action(&self, m: usize, action: &[f32; ACT_UAV]) -> Vec3 {
        crate::slot::uav_velocity_from_action(&self.scenario, self.slot, m, &self.uav_m[m], action)
    }

    /// Plays one slot with the layer-2 actions: [`Env::shield_layer2`], then
    /// [`Env::step_commanded`].
    pub fn step(&mut self, action: &Layer2Action) -> Result<SlotOutcome, EnvError> {
        if self.done() {
            return Err(EnvError::Done);
        }
        let command = self.shield_layer2(action);
        self.step_commanded(&command)
    }

    /// The controller's half of a slot: layer-2 actions → beams and UAV velocities through
    /// the shield, without changing the plant (what the microcontroller computes).
    pub fn shield_layer2(&self, action: &Layer2Action) -> Layer2Command {
        // Only the UAV channels: the beam shield's MRT fallback needs them.
        let hu = self.array.channels(&self.scenario.radio, &self.uav_m).unwrap_or([[C32::new(0.0, 0.0); ANTENNAS]; UAVS]);
        self.shield_layer2_with_channels(action, &hu)
    }

    /// [`Env::shield_layer2`] with the UAV channels of [`Env::channels`] already at hand
    /// (on a Cortex-M4F each channel costs four `sincosf`, ~3k instructions apiece).
    pub fn shield_layer2_with_channels(&self, action: &Layer2Action, hu: &[[C32; ANTENNAS]; UAVS]) -> Layer2Command {
        // UAVs that will join appear at their starts: the present ones keep d_min from them.
        let (waiting, n_waiting) = crate::slot::waiting_starts(&self.scenario, self.slot);
        #[allow(unused_mut)]
        let mut command = crate::slot::decode_and_shield_around(
            &self.scenario,
            self.slot,
            &[crate::shield::FrontPlane::of(&self.array)],
            &self.uav_m,
            action,
            hu,
            &[false; UAVS],
            &waiting[..n_waiting],
            self.active(),
            usize::MAX,
        );
        // No UAV to serve: the beams serve sensing alone.
        #[cfg(feature = "uav-presence")]
        if self.active().count() == 0 {
            let (_, ht) = self.channels();
            command.beams = crate::shield::sensing_only_beams(&ht, self.scenario.limits.tx_power_w_max);
        }
        command
    }

    /// The plant's half of a slot: applies already-shielded commands, checks every hard
    /// constraint on them (counted in [`EpisodeMetrics::violations`] and
    /// [`SlotOutcome::hard_violations`], whatever produced them), advances the clock.
    pub fn step_commanded(&mut self, command: &Layer2Command) -> Result<SlotOutcome, EnvError> {
        if self.done() {
            return Err(EnvError::Done);
        }
        let s = self.scenario;
        let l = &s.limits;
        // A skipped 6DMA decision keeps the pose and opens an empty window.
        if self.sixdma_due() {
            self.sixdma_done_for_slot = Some(self.slot);
            self.window_open = true;
            self.window_rate_total = 0.0;
            self.window_blocking = false;
            self.window_pointing = 0.0;
        }
        let mut hard = 0u32;
        let mut count = |kind: Option<crate::constraints::Violation>, metrics: &mut EpisodeMetrics| {
            if let Some(v) = kind {
                metrics.violations[v.kind as usize] += 1;
                if v.kind.is_hard() {
                    hard += 1;
                }
            }
        };

        // Beams and metrics at the current positions and pose.
        let Layer2Command { beams, velocity_mps: velocity, shield_beam, shield_uav, collision_proposed, .. } = *command;
        let (hu, ht) = self.channels();
        count(check_tx_power(beams.as_flattened(), l.tx_power_w_max), &mut self.metrics);
        let metrics = slot_metrics(&hu, &ht, &beams, &s.radio);

        // UAV moves; a UAV not in the system stays parked (at its start before it joins, where
        // it left after) and is in no check.
        let active = self.active();
        let mut next = self.uav_m;
        for m in 0..UAVS {
            if active.contains(m) {
                next[m] = advance_m(&self.uav_m[m], &velocity[m], l.slot_s);
            }
        }
        let (next_present, n) = active.pack(&next);
        let (velocity_present, _) = active.pack(&velocity);
        count(check_uav_speed(&velocity_present[..n], l.uav_speed_mps_max), &mut self.metrics);
        count(check_uav_spacing(&next_present[..n], l.uav_spacing_m_min), &mut self.metrics);
        count(check_flight_area(&next_present[..n], &l.flight_area), &mut self.metrics);
        count(check_half_space(&self.array.center_m, &self.array.normal, &next_present[..n]), &mut self.metrics);
        count(crate::constraints::check_sensing_snr(metrics.sensing_snr_mean, l.sensing_snr_min), &mut self.metrics);

        // Rewards, eq. (26).
        let w = &s.rewards;
        let rate = metrics.sum_rate_bps_hz;
        let mut reward_uav = [0.0; UAVS];
        for (m, (r, c)) in reward_uav.iter_mut().zip(collision_proposed.iter()).enumerate() {
            *r = if !active.contains(m) {
                0.0
            } else if *c {
                -w.collision
            } else {
                rate
            };
        }
        let shortfall = (l.sensing_snr_min - metrics.sensing_snr_mean).max(0.0);
        let excess_w = (metrics.tx_power_w - l.tx_power_w_max).max(0.0);
        let reward_beam = rate - w.sensing_shortfall * shortfall - w.power_excess * excess_w + w.sensing_bonus * metrics.sensing_snr_mean;

        // Episode bookkeeping.
        let e = &mut self.metrics;
        e.slots += 1;
        e.sum_rate_total += rate;
        e.sensing_snr_mean_total += metrics.sensing_snr_mean;
        e.sensing_snr_mean_min = e.sensing_snr_mean_min.min(metrics.sensing_snr_mean);
        if metrics.sensing_snr_mean < l.sensing_snr_min {
            e.sensing_shortfall_slots += 1;
        }
        if shield_uav.intervened() || shield_beam.intervened() {
            e.shield_interventions += 1;
        }
        if collision_proposed.iter().any(|c| *c) {
            e.collision_proposals += 1;
        }
        let h = &mut self.trace_hash;
        for p in self.uav_m.iter().chain(next.iter()) {
            p.iter().for_each(|x| h.write_u32(x.to_bits()));
        }
        self.pose.center_m.iter().chain(self.pose.rotation_rad.iter()).for_each(|x| h.write_u32(x.to_bits()));
        beams.as_flattened().iter().for_each(|c| {
            h.write_u32(c.re.to_bits());
            h.write_u32(c.im.to_bits());
        });
        h.write_u32(rate.to_bits());
        h.write_u32(metrics.sensing_snr_mean.to_bits());

        let played = self.slot;
        self.uav_m = next;
        #[cfg(feature = "release-on-arrival")]
        {
            self.released |= s.released_arrivals(active, &next);
        }
        self.slot += 1;
        let done = self.done();
        if self.window_open {
            self.window_rate_total += rate;
        }
        let reward_sixdma = if self.window_open && (self.slot.is_multiple_of(s.sixdma_period_slots) || done) {
            self.window_open = false;
            let eps = if self.window_blocking { 1.0 } else { 0.0 };
            Some((1.0 - eps) * self.window_rate_total - eps * w.blocking + w.pointing * self.window_pointing)
        } else {
            None
        };
        // A UAV must have arrived when it leaves: at the end of its window (K if it stays).
        for (m, (p, end)) in self.uav_m.iter().zip(s.uav_end_m.iter()).enumerate() {
            let [join, _] = s.uav_window_slots[m];
            let leaves_now = (join as usize) < s.uav_leave_slot(m) && s.uav_leave_slot(m) == played + 1;
            if leaves_now && !crate::constraints::arrived(p, end, s.arrival_tolerance_m) {
                self.metrics.destination_misses += 1;
            }
        }
        Ok(SlotOutcome {
            slot: played,
            metrics,
            reward_uav,
            reward_beam,
            reward_sixdma,
            collision_proposed,
            shield_uav,
            shield_beam,
            hard_violations: hard,
            done,
        })
    }

    /// A copy of this plant whose UAVs stand at `uav_m`: what a decision maker with position
    /// errors perceives (evaluation of imperfect information). Decide on it, never step it.
    pub fn perceived_with_positions(&self, uav_m: &[Vec3; UAVS]) -> Env {
        let mut seen = self.clone();
        seen.uav_m = *uav_m;
        seen
    }

    /// The UAVs' start points of this episode (after the jitter).
    pub fn start_positions_m(&self) -> &[Vec3; UAVS] {
        &self.start_m
    }
}
