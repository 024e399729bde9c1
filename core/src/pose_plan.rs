//! The mission's pose plan (issues 22 and 23): the surface's poses for a mission, searched
//! when the mission is set (not in a slot), which the 6DMA decisions command while it holds.
//!
//! Why: the learned pose is where the main job's controller loses most (docs/site.md, "Where
//! the learned pose loses"): with the optimiser's pose the learned flight and beams reach
//! 0.99 of the optimiser, with the learned pose 0.68–0.79. What the host planner has and the
//! 6DMA actor has not is a comparison of candidate poses at the flight they will serve. A site
//! controller knows that flight: its UAVs hover at their stations
//! ([`crate::slot::mission_stations`]) for most of the episode, and the stations are fixed for
//! the mission. So the plan is the host planner's greedy pose search
//! (host-trainer `Planner::pose`) with the stations for the flight and the controller's own
//! beams for the optimiser:
//! - decision d (slot d·T_r) starts from the pose of decision d − 1 (the rest pose at d = 0)
//!   and serves the UAVs the schedule has in the system then ([`Scenario::active_at`]);
//! - its candidates are that pose kept and the planner's grid of [`GRID_ACTIONS`] 6DMA
//!   actions through the pose shield (the stations standing for the UAVs);
//! - a candidate's score is the structured head's closed form at neutral parameters (equal
//!   shares, λ = 1/ρ²) through the sensing guard, on the channels from the pose to the
//!   stations and the targets, scored as the head search scores ([`HeadScorer`]): Π(1 +
//!   SINR_k). A pose whose guarded beams miss Γ_min in fewer of the window's sets wins, as the
//!   optimiser's score puts every pose that misses below every one that meets; among poses
//!   that meet, the higher product; among poses that miss (Γ_min out of every candidate's
//!   reach, as at 10 and 20 mW for the shipped missions), the higher sum rate of the beams
//!   the controller's guard then sends, every watt along the sensing direction to the UAV
//!   that gains most (`shield::guard_sensing_serving`), which is the optimiser's convention
//!   there too. Ties keep the earlier (the kept pose first).
//!
//! At a decision the controller commands the plan's pose where the plan has a move for it
//! ([`PosePlan::command`]): the encoder is trusted, the active set is the one planned, and the
//! command is the pose shield's move towards the planned pose from where the surface is, with
//! the UAVs where they are (the pose itself, as far towards it as the shield allows, or the
//! shield's fallback, the pose kept: one shield per decision, as the slot budget allows).
//! Elsewhere (a UAV released early, a decision past the plan) the 6DMA actor decides, as
//! before, and the plan goes on at the next decision from wherever the surface is. An untrusted encoder reading (a hedged decision, a fault) ends the
//! plan for the episode: the hedge decides from then on.
//!
//! Cost: up to 1 + [`GRID_ACTIONS`] candidates per decision, each a pose shield, the channels
//! to the stations and targets, one closed form, one sensing direction and one guard: 7.5
//! million instructions for the shipped default's six decisions on the Cortex-M4F (`cargo
//! xtask qemu --beam-head structured --uav-stations` prints it), 45 ms at 168 MHz, once per
//! mission and outside every slot. State: [`PLAN_DECISIONS`] poses and active sets, about
//! 400 bytes of RAM.

use crate::beam_head::{HEAD_PARAMS, structured_beams};
use crate::blob::Scheme;
use crate::channel::C32;
use crate::geometry::{PlacedArray, Pose, Vec3};
use crate::head_search::HeadScorer;
use crate::presence::ActiveUavs;
use crate::scenario::*;
use crate::shield::ShieldReport;
use crate::slot::{self, SixDmaCommand};

/// Decisions a plan covers (K / T_r is 6 in the shipped files; 16 covers T_r = 5 at K = 60
/// with room). Later decisions are the 6DMA actor's.
pub const PLAN_DECISIONS: usize = 16;
/// Rod positions of the grid as (azimuth, tilt) actions: upright, and fully tilted at four
/// azimuths (the host planner's grid).
const ROD_GRID: [(f32, f32); 5] = [(0.0, -1.0), (-1.0, 1.0), (-0.5, 1.0), (0.0, 1.0), (0.5, 1.0)];
/// The grid's 6DMA actions: rotation steps −1, 0, +1 about x and about y × the rod grid.
pub const GRID_ACTIONS: usize = 9 * ROD_GRID.len();

/// Grid action `i` (< [`GRID_ACTIONS`]): rotation steps about x (outermost) and y, then the
/// rod, in the host planner's order; the rod's length and the rotation about z at rest.
pub fn grid_action(i: usize) -> [f32; ACT_SIXDMA] {
    let (az, tilt) = ROD_GRID[i % ROD_GRID.len()];
    let steps = i / ROD_GRID.len();
    [(steps / 3) as f32 - 1.0, (steps % 3) as f32 - 1.0, 0.0, az, tilt, -1.0]
}

/// The plan of a mission ([`PosePlan::for_mission`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PosePlan {
    /// The pose of each planned decision.
    poses: [Pose; PLAN_DECISIONS],
    /// The active set each assumed (bit m: UAV m).
    active: [u8; PLAN_DECISIONS],
    /// Decisions planned.
    n: u8,
}

/// A pose's score for one active set: `Ok(Π(1 + SINR_k))` of the neutral closed-form beams
/// at `pose` through the sensing guard where they meet Γ_min; else `Err(rate)`, the sum rate
/// (bit/s/Hz) of the beams the controller's guard then sends (every watt along the sensing
/// direction to the UAV that gains most, `shield::guard_sensing_serving`).
fn score(s: &Scenario, pose: &Pose, uav_m: &[Vec3; UAVS], active: ActiveUavs) -> Result<f32, f32> {
    let array = PlacedArray::new(pose, &s.elements_local_m);
    let (mut h_uav, h_target) = slot::model_channels(s, &array, uav_m);
    for (m, h) in h_uav.iter_mut().enumerate() {
        if !active.contains(m) {
            *h = [C32::new(0.0, 0.0); ANTENNAS];
        }
    }
    let r = &s.radio;
    let scorer = HeadScorer::new(&h_uav, &h_target, r.noise_comm_w, r.noise_sense_w, s.limits.sensing_snr_min);
    let mut beams = structured_beams(&[0.0; HEAD_PARAMS], &h_uav);
    // At P_max: an absent UAV's zero row leaves its share unspent.
    let power: f32 = beams.as_flattened().iter().map(|c| c.norm_sqr()).sum();
    let scale = crate::fpu::sqrtf(s.limits.tx_power_w_max / power);
    beams.as_flattened_mut().iter_mut().for_each(|c| *c *= scale);
    // Met Γ_min: at least 1 (the product of 1 + SINR); missed: negative.
    let product = scorer.score(&beams);
    if product >= 1.0 {
        return Ok(product);
    }
    crate::shield::guard_sensing_serving(&mut beams, &h_uav, &h_target, scorer.direction(), r.noise_sense_w, s.limits.sensing_snr_min);
    let rate = crate::channel::slot_metrics(&h_uav, &h_target, &beams, r).sum_rate_bps_hz;
    Err(if rate.is_finite() { rate } else { 0.0 })
}

/// A window's score ([`window_score`]): the sets that miss Γ_min, and then the product of
/// Π(1 + SINR) over the sets (none missed) or the sum of the sets' sum rates (some missed).
#[derive(Clone, Copy, PartialEq)]
struct WindowScore {
    missed: u8,
    value: f32,
}

impl WindowScore {
    /// Fewer sets that miss Γ_min, then the higher value: the optimiser's order (its score
    /// puts a pose that misses below every one that meets).
    fn beats(&self, other: &Self) -> bool {
        self.missed < other.missed || (self.missed == other.missed && self.value > other.value)
    }
}

/// The distinct active sets of the window from `first` (its first, middle and last slot, as
/// the schedule has them): UAVs that join or leave within it count too. Sets with no UAV are
/// left out.
fn window_sets(s: &Scenario, first: usize, period: usize) -> ([ActiveUavs; 3], usize) {
    let last_slot = s.slots.saturating_sub(1);
    let (mut sets, mut n) = ([ActiveUavs::NONE; 3], 0);
    for k in [first, first + period / 2, first + period - 1] {
        let set = s.active_at(k.min(last_slot));
        if set.count() > 0 && !sets[..n].contains(&set) {
            sets[n] = set;
            n += 1;
        }
    }
    (sets, n)
}

/// [`score`] over `sets`: how many miss Γ_min, and the product of Π(1 + SINR) (none missed:
/// the sum of their sum rates' order) or the sum of the sets' sum rates in bit/s/Hz (some
/// missed); a product of 1 with no set (no UAV to serve: every pose ties, and keeping wins).
fn window_score(s: &Scenario, pose: &Pose, uav_m: &[Vec3; UAVS], sets: &[ActiveUavs]) -> WindowScore {
    let (mut product, mut rate_sum, mut missed) = (1.0f32, 0.0f32, 0u8);
    for set in sets {
        match score(s, pose, uav_m, *set) {
            Ok(p) => {
                product *= p;
                rate_sum += libm::log2f(p);
            }
            Err(rate) => {
                missed += 1;
                rate_sum += rate;
            }
        }
    }
    WindowScore { missed, value: if missed == 0 { product } else { rate_sum } }
}

impl PosePlan {
    /// The plan of the mission in `s` for a controller of `scheme` (module docs); `None`
    /// without hover stations (a scenario with no hover layout).
    pub fn for_mission(s: &Scenario, scheme: Scheme) -> Option<Self> {
        let stations = slot::mission_stations(s)?;
        let period = s.sixdma_period_slots.max(1);
        let decisions = s.slots.div_ceil(period).min(PLAN_DECISIONS);
        let mut plan = PosePlan { poses: [s.rest_pose; PLAN_DECISIONS], active: [0; PLAN_DECISIONS], n: 0 };
        let mut pose = s.rest_pose;
        for d in 0..decisions {
            let active = s.active_at(d * period);
            let (sets, n_sets) = window_sets(s, d * period, period);
            let sets = &sets[..n_sets];
            let mut best = (window_score(s, &pose, &stations, sets), pose);
            if !sets.is_empty() {
                for i in 0..GRID_ACTIONS {
                    let c = slot::shield_sixdma_guarding(s, scheme, &pose, &stations, &[], &grid_action(i));
                    if c.shield.has(ShieldReport::FALLBACK) || c.pose == pose {
                        continue;
                    }
                    let sc = window_score(s, &c.pose, &stations, sets);
                    if sc.beats(&best.0) {
                        best = (sc, c.pose);
                    }
                }
            }
            let next = best.1;
            plan.poses[d] = next;
            plan.active[d] = active.bits();
            plan.n = d as u8 + 1;
            pose = next;
        }
        (plan.n > 0).then_some(plan)
    }

    /// Decisions planned.
    pub fn len(&self) -> usize {
        self.n as usize
    }

    /// Whether no decision is planned (never, for a plan [`PosePlan::for_mission`] returned).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The planned pose of decision `d`, if planned.
    pub fn pose(&self, d: usize) -> Option<&Pose> {
        self.poses[..self.len()].get(d)
    }

    /// The plan's command at the 6DMA decision of `slot`, if it has one (module docs): the
    /// active set is the planned one; the command is the pose shield's move from the
    /// surface's `current` pose (a trusted reading) towards the planned pose, with the UAVs at
    /// `uav_m` and the points `extra_m` also kept in front (the planned pose itself, as far
    /// towards it as the shield allows, or the shield's fallback: the pose kept).
    pub fn command(
        &self,
        s: &Scenario,
        slot: usize,
        current: &Pose,
        active: ActiveUavs,
        uav_m: &[Vec3; UAVS],
        extra_m: &[Vec3],
    ) -> Option<SixDmaCommand> {
        let d = slot / s.sixdma_period_slots.max(1);
        if d >= self.len() || self.active[d] != active.bits() {
            return None;
        }
        // The shield's own fallback (the pose kept) included: a second shield for the actor
        // would not fit the slot (CI's site traffic image: 117 920 > 112 000 instructions).
        Some(slot::shield_proposal_guarding(s, current, &self.poses[d], uav_m, extra_m))
    }
}
