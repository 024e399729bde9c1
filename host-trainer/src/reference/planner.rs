//! The optimiser as a planner (issue 21): the ceiling every learned number is judged against,
//! and the teacher the default method learns from.
//!
//! - **Fly-hover-fly with searched hover points.** The M hover points are searched jointly
//!   (position and altitude, under the spacing limit plus a margin): multistart rings around
//!   the mast top (radius × phase × two assignments of UAVs to ring places, the previous
//!   script's 5 m ring among them), then a pattern search on every coordinate with halving
//!   steps. A layout is scored by the per-slot beam optimiser's sum rate at the rest pose,
//!   times the share of the episode left for hovering once the nominal flights in and out
//!   are paid. The response is rugged (grating lobes of the 4λ-spaced array, correlated
//!   channels of UAVs close in angle), which is why it is a search and not a constant. The
//!   layout depends on the scenario alone, so it is searched once per scenario and cached:
//!   every episode and every labelled state of a scenario uses the same stations, which is
//!   what a student can learn. Each UAV flies at v_max to its station and hovers; the
//!   destination rule sends it home (Zeng and Zhang's hover-fly shape, NOTES §9).
//! - **Routes for missions too long to hover.** Where the nominal flights in and out leave
//!   less than half the episode to hover ([`ROUTE_HOVER_SHARE_MAX`]), the hover score says
//!   little (it is 0 for every layout near the mast). Such a scenario also gets a second set
//!   of stations, searched by the mean sum rate along the whole route (start → station → end
//!   by the destination rule, sampled at [`ROUTE_SAMPLES`] slots) at the pose that points
//!   the surface at the missions, from starts on each mission's line towards the mast. Its
//!   plans are compared beside the hover plans (`optimizer-route`), never instead of them.
//! - **A pose plan that looks ahead.** At a 6DMA slot every candidate of the scheme (the
//!   step grid of rotations × rod positions through the pose shield, and keeping the pose) is
//!   scored by the beam optimiser at the positions the UAVs will have over the coming T_r
//!   slots (first, middle and last slot of the window, from the plan's own kinematics), plus
//!   what it gives later (the next window's middle, and the middle of the rest), as if kept.
//!   The myopic variant (this window alone) is a plan of its own.
//! - **Monotone in freedom.** An episode under a scheme plays the plan of that scheme and
//!   the plans of every scheme with less freedom (fpa ⊂ rotation-only, fpa ⊂ circular-only,
//!   all ⊂ proposed), each commanding its poses exactly, and keeps the best mean sum rate.
//!   A plan commanded in another scheme's plant plays the same bits (the plant's scheme only
//!   restricts *actions*, and plans command shielded poses), so on the same seed the result
//!   is never below that of a scheme with less freedom. The plans of each scheme are three:
//!   the look-ahead one, the myopic one, and the previous script (`--policy detour`), so the
//!   result is never below the previous optimiser either.
//! - **A teacher for any state.** [`Planner::pose`] and the stations answer for any state: the
//!   UAVs fly towards their stations from wherever they are, the pose is re-planned from the
//!   state's pose and positions.
//!
//! Every optimiser call is memoised per planner on the bits of the pose and the positions
//! (hovering UAVs and repeated candidates make most calls repeats).

use std::collections::HashMap;
use std::sync::Mutex;

use sixdma_core::blob::Scheme;
use sixdma_core::constraints::{advance_m, any_perpendicular};
use sixdma_core::env::Env;
use sixdma_core::geometry::{PlacedArray, Pose};
use sixdma_core::presence::ActiveUavs;
use sixdma_core::scenario::{ACT_SIXDMA, ACT_UAV, Scenario, UAVS};
use sixdma_core::shield::shield_pose;
use sixdma_core::slot::{SixDmaCommand, guarded_points, positions_with_absent, sixdma_proposal, uav_velocity_from_action};
use sixdma_core::{C32, Vec3};

use crate::reference::presence;
use crate::scenario::feasibility::scenario_geometry;
use crate::slot::beams;

/// Hover points keep this much more than d_min between them, so the spacing shield never
/// has to act on a hovering formation.
pub const HOVER_SPACING_MARGIN_M: f32 = 0.5;
/// Hover points stay this far in front of the rest surface.
const HOVER_FRONT_MARGIN_M: f32 = 1.0;
/// Ring radii (m) and phases (fractions of the ring spacing) of the hover search's starts.
const RING_RADII_M: [f32; 10] = [3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0, 12.0, 14.0, 16.0];
const RING_PHASES: [f32; 4] = [0.0, 0.125, 0.25, 0.375];
/// Starts refined by the pattern search.
const REFINED_STARTS: usize = 3;
/// Step sizes of the pattern search, metres.
const PATTERN_STEPS_M: [f32; 4] = [2.0, 1.0, 0.5, 0.25];
/// Passes per step size at most.
const PATTERN_PASSES: usize = 8;
/// The memo is emptied when it holds this many calls (about 50 MB).
const MEMO_ENTRIES_MAX: usize = 200_000;
/// Score of a layout or pose whose beams cannot meet Γ_min: below every feasible one.
const INFEASIBLE_PENALTY: f64 = 1e3;
/// A scenario whose best hover layout leaves less than this share of the episode to hover
/// also gets route stations.
pub const ROUTE_HOVER_SHARE_MAX: f64 = 0.5;
/// Slots of a route scored (evenly spaced, at their middles).
pub const ROUTE_SAMPLES: usize = 6;
/// Shares of each UAV's affordable excursion towards the mast that the route search starts from.
const EXCURSION_SHARES: [f32; 5] = [0.25, 0.5, 0.75, 0.9, 1.0];
/// Step sizes of the route search's pattern search, metres (routes span hundreds of metres).
const ROUTE_STEPS_M: [f32; 4] = [16.0, 8.0, 4.0, 2.0];

/// The schemes whose plans a scheme's episode compares: itself first, then every scheme with
/// less 6DMA freedom.
pub fn plan_family(scheme: Scheme) -> &'static [Scheme] {
    match scheme {
        Scheme::Proposed => &[Scheme::Proposed, Scheme::RotationOnly, Scheme::CircularOnly, Scheme::Fpa],
        Scheme::Td3 => &[Scheme::Td3, Scheme::RotationOnly, Scheme::CircularOnly, Scheme::Fpa],
        Scheme::RotationOnly => &[Scheme::RotationOnly, Scheme::Fpa],
        Scheme::CircularOnly => &[Scheme::CircularOnly, Scheme::Fpa],
        Scheme::Fpa => &[Scheme::Fpa],
    }
}

/// The searched hover layout of a scenario and the score the search reached.
#[derive(Clone, Copy, Debug)]
pub struct HoverPlan {
    pub stations_m: [Vec3; UAVS],
    /// What the search maximised: the sum rate at the rest pose (bit/s/Hz) times the hover
    /// share for a hover layout, the mean sum rate along the route for a route layout.
    pub score: f64,
    /// Share of the episode left for hovering once the nominal flights in and out are paid.
    pub hover_share: f64,
    /// Optimiser calls the search made.
    pub evaluations: u32,
}

/// Which stations a plan flies to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stations {
    /// The hover layout ([`hover_plan`]).
    Hover,
    /// The route layout ([`route_plan`]); the hover layout where a scenario has none.
    Route,
    /// The site's hover layout (`uav.hover_layout_m`) assigned to the mission by the
    /// controller's own rule ([`sixdma_core::slot::mission_stations`]): the stations a
    /// station-layout controller tells its UAV agents, so the teacher
    /// ([`crate::reference::baselines::BaselinePolicy::teacher`]) flying them teaches what the students
    /// see. Where the site has no layout, as [`Stations::Route`].
    Site,
}

/// A search's results per scenario and aimed Γ_min (bits).
type PlanCache<T> = Mutex<Vec<(Scenario, u64, T)>>;

/// The hover search's and the route search's results.
static HOVER_CACHE: PlanCache<HoverPlan> = Mutex::new(Vec::new());
static ROUTE_CACHE: PlanCache<Option<HoverPlan>> = Mutex::new(Vec::new());

/// `search(s, gamma_aim)`, run once per process, scenario and aim.
fn cached<T: Copy>(cache: &PlanCache<T>, s: &Scenario, gamma_aim: f64, search: impl FnOnce() -> Result<T, String>) -> Result<T, String> {
    if let Ok(c) = cache.lock()
        && let Some((_, _, plan)) = c.iter().find(|(sc, g, _)| sc == s && *g == gamma_aim.to_bits())
    {
        return Ok(*plan);
    }
    let plan = search()?;
    if let Ok(mut c) = cache.lock() {
        c.push((*s, gamma_aim.to_bits(), plan));
    }
    Ok(plan)
}

/// The hover layout of `s` for beams aiming at `gamma_aim` (linear), searched once per
/// process and scenario.
pub fn hover_plan(s: &Scenario, gamma_aim: f64) -> Result<HoverPlan, String> {
    cached(&HOVER_CACHE, s, gamma_aim, || search_hover(s, gamma_aim))
}

/// The route layout of `s` (its `score` is the mean sum rate along the sampled route), or
/// None where the hover layout leaves at least [`ROUTE_HOVER_SHARE_MAX`] of the episode to
/// hover. Searched once per process and scenario.
pub fn route_plan(s: &Scenario, gamma_aim: f64) -> Result<Option<HoverPlan>, String> {
    if hover_plan(s, gamma_aim)?.hover_share >= ROUTE_HOVER_SHARE_MAX {
        return Ok(None);
    }
    cached(&ROUTE_CACHE, s, gamma_aim, || search_route(s, gamma_aim).map(Some))
}

/// The site layout search of `sixdma scenario layout --draws N`: which candidate layout,
/// assigned per mission by the controller's rule, scores best on average over a site's draws.
#[derive(Clone, Debug)]
pub struct SiteLayout {
    pub layout_m: [Vec3; UAVS],
    /// Which candidate it is: 0 the nominal instance's hover layout, i ≥ 1 draw i − 1's.
    pub best: usize,
    /// For each candidate, in that order, the mean over the scored instances (the nominal
    /// one, then the draws) of [`HoverPlan::score`] with the layout assigned.
    pub candidate_scores: Vec<f64>,
}

/// The site layout of `site` from `nominal` and `draws` (instances of the site): the
/// candidates are every instance's own hover layout; each is assigned to every instance's
/// missions by [`sixdma_core::stations::assign_stations`] and scored as the hover search
/// scores a layout. A layout inadmissible for an instance (too close, behind the surface)
/// scores that instance as infeasible.
pub fn site_layout(nominal: &Scenario, draws: &[Scenario]) -> Result<SiteLayout, String> {
    let instances: Vec<&Scenario> = std::iter::once(nominal).chain(draws.iter()).collect();
    let mut candidates = Vec::new();
    for s in &instances {
        candidates.push(hover_plan(s, s.limits.sensing_snr_min as f64)?.stations_m);
    }
    let mut candidate_scores = Vec::new();
    for layout in &candidates {
        let mut total = 0.0;
        for s in &instances {
            let h = sixdma_core::stations::assign_stations(layout, &s.uav_start_m, &s.uav_end_m);
            total += if admissible_layout(s, &h) { layout_score(s, &h, s.limits.sensing_snr_min as f64)? } else { -INFEASIBLE_PENALTY };
        }
        candidate_scores.push(total / instances.len() as f64);
    }
    // The first best candidate: the nominal layout wins ties.
    let best = (0..candidates.len()).fold(0, |b, i| if candidate_scores[i] > candidate_scores[b] { i } else { b });
    Ok(SiteLayout { layout_m: candidates[best], best, candidate_scores })
}

/// Whether a layout may be hovered: inside the flight area, d_min plus the margin apart, in
/// front of the rest surface.
fn admissible_layout(s: &Scenario, h: &[Vec3; UAVS]) -> bool {
    let rest = PlacedArray::new(&s.rest_pose, &s.elements_local_m);
    let spacing = s.limits.uav_spacing_m_min + HOVER_SPACING_MARGIN_M;
    h.iter().all(|p| s.limits.flight_area.contains(p) && rest.normal.dot(&(p - rest.center_m)) >= HOVER_FRONT_MARGIN_M)
        && (0..UAVS).all(|i| (i + 1..UAVS).all(|j| (h[i] - h[j]).norm() >= spacing))
}

/// Slots of the nominal flight start → station → end at v_max (the longest over the UAVs).
fn travel_slots(s: &Scenario, h: &[Vec3; UAVS]) -> f64 {
    let step_m = (s.limits.uav_speed_mps_max * s.slot_s()) as f64;
    (0..UAVS).map(|m| ((s.uav_start_m[m] - h[m]).norm() + (h[m] - s.uav_end_m[m]).norm()) as f64 / step_m).fold(0.0, f64::max)
}

fn hover_share(s: &Scenario, h: &[Vec3; UAVS]) -> f64 {
    ((s.slots as f64 - travel_slots(s, h)) / s.slots as f64).max(0.0)
}

/// Sum rate of the optimal beams at `pose` with the UAVs at `uav_m`, below every feasible one
/// when Γ_min is missed.
fn slot_score(s: &Scenario, pose: &Pose, uav_m: &[Vec3; UAVS], gamma_aim: f64) -> Result<f64, String> {
    let geo = scenario_geometry(s, pose, uav_m)?;
    let sol = beams::optimise(&geo, s.limits.tx_power_w_max as f64, gamma_aim)?;
    Ok(sol.report.sum_rate_bps_hz as f64 - if sol.feasible { 0.0 } else { INFEASIBLE_PENALTY })
}

fn layout_score(s: &Scenario, h: &[Vec3; UAVS], gamma_aim: f64) -> Result<f64, String> {
    let geo = scenario_geometry(s, &s.rest_pose, h)?;
    let sol = beams::optimise(&geo, s.limits.tx_power_w_max as f64, gamma_aim)?;
    let rate = sol.report.sum_rate_bps_hz as f64 * hover_share(s, h);
    Ok(if sol.feasible { rate } else { rate - INFEASIBLE_PENALTY })
}

/// Ring starts: radius × phase × (UAV m at place m, or UAVs placed in the order of their
/// missions' azimuth around the mast).
fn ring_starts(s: &Scenario) -> Vec<[Vec3; UAVS]> {
    let rest = s.rest_pose.center_m;
    let centre = s.limits.flight_area.clamp(&rest);
    let azimuth = |m: usize| {
        let mid = (s.uav_start_m[m] + s.uav_end_m[m]) * 0.5 - rest;
        mid.y.atan2(mid.x)
    };
    let mut by_azimuth: Vec<usize> = (0..UAVS).collect();
    by_azimuth.sort_by(|a, b| azimuth(*a).total_cmp(&azimuth(*b)));
    let mut starts = Vec::new();
    for r in RING_RADII_M {
        for phase in RING_PHASES {
            for order in [(0..UAVS).collect::<Vec<_>>(), by_azimuth.clone()] {
                let mut h = [centre; UAVS];
                for (place, &m) in order.iter().enumerate() {
                    let phi = std::f32::consts::TAU * (place as f32 + phase) / UAVS as f32;
                    h[m] = Vec3::new(centre.x + r * phi.cos(), centre.y + r * phi.sin(), centre.z);
                }
                if admissible_layout(s, &h) {
                    starts.push(h);
                }
            }
        }
    }
    starts
}

fn search_hover(s: &Scenario, gamma_aim: f64) -> Result<HoverPlan, String> {
    let mut evaluations = 0u32;
    let best = pattern_search(s, ring_starts(s), &PATTERN_STEPS_M, |h| {
        evaluations += 1;
        layout_score(s, h, gamma_aim)
    })?;
    Ok(HoverPlan { stations_m: best.1, score: best.0, hover_share: hover_share(s, &best.1), evaluations })
}

/// The best layout of a multistart pattern search: the starts scored, the best
/// [`REFINED_STARTS`] refined on every coordinate with the steps `steps_m`, each at most
/// [`PATTERN_PASSES`] passes, admissible layouts only.
fn pattern_search(
    s: &Scenario,
    starts: Vec<[Vec3; UAVS]>,
    steps_m: &[f32],
    mut score: impl FnMut(&[Vec3; UAVS]) -> Result<f64, String>,
) -> Result<(f64, [Vec3; UAVS]), String> {
    let mut scored: Vec<(f64, [Vec3; UAVS])> = Vec::new();
    for h in starts {
        scored.push((score(&h)?, h));
    }
    if scored.is_empty() {
        return Err("planner: no hover layout fits the flight area with the spacing limit".into());
    }
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut best = scored[0];
    for &(mut value, mut h) in scored.iter().take(REFINED_STARTS) {
        for &step_m in steps_m {
            for _ in 0..PATTERN_PASSES {
                let mut improved = false;
                for m in 0..UAVS {
                    for axis in 0..3 {
                        for sign in [1.0f32, -1.0] {
                            let mut trial = h;
                            trial[m][axis] += sign * step_m;
                            if !admissible_layout(s, &trial) {
                                continue;
                            }
                            let v = score(&trial)?;
                            if v > value + 1e-9 {
                                (value, h, improved) = (v, trial, true);
                            }
                        }
                    }
                }
                if !improved {
                    break;
                }
            }
        }
        if value > best.0 {
            best = (value, h);
        }
    }
    Ok(best)
}

/// Positions at the start of every slot from `slot` to the end when the UAVs, at `from_m`
/// at the start of `slot`, fly towards their stations `h` at v_max and the destination rule
/// sends them home (the plan's kinematics, without the shield).
fn flown_positions(s: &Scenario, slot: usize, from_m: &[Vec3; UAVS], h: &[Vec3; UAVS]) -> Vec<[Vec3; UAVS]> {
    let mut p = *from_m;
    let mut out = Vec::with_capacity(s.slots.saturating_sub(slot));
    for k in slot..s.slots {
        out.push(p);
        // A UAV not in the system stays where the plant parks it.
        for m in (0..UAVS).filter(|&m| s.active_at(k).contains(m)) {
            let a = uav_action_towards(s, &p[m], &h[m], s.limits.uav_speed_mps_max);
            let v = uav_velocity_from_action(s, k, m, &p[m], &a);
            p[m] = advance_m(&p[m], &v, s.slot_s());
        }
    }
    out
}

/// Who is in the system at each of `planned`'s slots (from `env`'s on): the schedule, less
/// the UAVs released on arrival once the plan brings them home, as the plant releases them.
fn planned_active(s: &Scenario, env: &Env, planned: &[[Vec3; UAVS]]) -> Vec<ActiveUavs> {
    let mut active = env.active();
    let mut released = s.active_at(env.slot()).bits() & !active.bits();
    let mut out = Vec::with_capacity(planned.len());
    for i in 0..planned.len() {
        if i > 0 {
            active = s.active_at(env.slot() + i).without(released);
        }
        out.push(active);
        // Arrived by the end of this slot: gone from the next.
        if let Some(next) = planned.get(i + 1) {
            released |= s.released_arrivals(active, next);
        }
    }
    out
}

/// The whole route to the stations `h` from the nominal starts (no jitter).
fn route_positions(s: &Scenario, h: &[Vec3; UAVS]) -> Vec<[Vec3; UAVS]> {
    flown_positions(s, 0, &s.uav_start_m, h)
}

/// The pose whose normal points nearest to the missions' centroid (their midpoints'), within
/// the joint's range about the rest rotation, at the rest centre: where a surface that can
/// rotate spends a route. A scheme that cannot rotate still flies these stations; the plans
/// then compare them at its own poses.
fn pointing_pose(s: &Scenario) -> Pose {
    let centroid = (0..UAVS).map(|m| (s.uav_start_m[m] + s.uav_end_m[m]) * 0.5).fold(Vec3::zeros(), |a, p| a + p) / UAVS as f32;
    let aim = crate::reference::steer::rotation_towards(&(centroid - s.rest_pose.center_m));
    let (rest, range) = (s.limits.rotation.rest_rad, s.limits.rotation.abs_rad_max);
    let mut pose = s.rest_pose;
    for axis in 0..3 {
        pose.rotation_rad[axis] = rest[axis] + (aim[axis] - rest[axis]).clamp(-range, range);
    }
    pose
}

/// Mean score of the beams at the pointing pose along the route to `h`, sampled at the
/// middles of [`ROUTE_SAMPLES`] equal parts of the episode.
fn route_score(s: &Scenario, h: &[Vec3; UAVS], pose: &Pose, gamma_aim: f64) -> Result<f64, String> {
    let route = route_positions(s, h);
    let mut total = 0.0;
    for i in 0..ROUTE_SAMPLES {
        total += slot_score(s, pose, &route[(2 * i + 1) * route.len() / (2 * ROUTE_SAMPLES)], gamma_aim)?;
    }
    Ok(total / ROUTE_SAMPLES as f64)
}

/// Excursion starts: every UAV's station on the line from its mission's midpoint towards the
/// mast top, at each share of [`EXCURSION_SHARES`] of the furthest point on that line it
/// can fly to and still reach its end in K − 1 slots.
fn excursion_starts(s: &Scenario) -> Vec<[Vec3; UAVS]> {
    let top = s.limits.flight_area.clamp(&s.rest_pose.center_m);
    let budget_m = s.limits.uav_speed_mps_max * s.slot_s() * s.slots.saturating_sub(1) as f32;
    let mut starts = Vec::new();
    for share in EXCURSION_SHARES {
        let mut h = s.uav_start_m;
        for (m, station) in h.iter_mut().enumerate() {
            let (a, b) = (s.uav_start_m[m], s.uav_end_m[m]);
            let mid = (a + b) * 0.5;
            let reach_m = (top - mid).norm();
            let u = if reach_m > 1e-3 { (top - mid) / reach_m } else { Vec3::zeros() };
            let cost_m = |t: f32| {
                let q = mid + u * t;
                (a - q).norm() + (q - b).norm()
            };
            // The furthest affordable point by bisection (the cost grows along the line).
            let (mut lo, mut hi) = (0.0f32, reach_m);
            if cost_m(hi) <= budget_m {
                lo = hi;
            } else {
                for _ in 0..40 {
                    let t = 0.5 * (lo + hi);
                    if cost_m(t) <= budget_m { lo = t } else { hi = t }
                }
            }
            *station = s.limits.flight_area.clamp(&(mid + u * (lo * share)));
        }
        if admissible_layout(s, &h) {
            starts.push(h);
        }
    }
    starts
}

/// The route search: excursion and ring starts, scored along the route at the pointing pose.
fn search_route(s: &Scenario, gamma_aim: f64) -> Result<HoverPlan, String> {
    let pose = pointing_pose(s);
    let mut evaluations = 0u32;
    // The hover layout among the starts: the route layout is never worse along the route.
    let mut starts = vec![hover_plan(s, gamma_aim)?.stations_m];
    starts.extend(excursion_starts(s));
    starts.extend(ring_starts(s));
    let best = pattern_search(s, starts, &ROUTE_STEPS_M, |h| {
        evaluations += 1;
        route_score(s, h, &pose, gamma_aim)
    })?;
    Ok(HoverPlan { stations_m: best.1, score: best.0, hover_share: hover_share(s, &best.1), evaluations })
}

/// The 6DMA actions a pose search tries from a pose (the planner's, the previous script's and
/// the controller's mission plan, `sixdma_core::pose_plan`): rotation steps −1, 0, +1 about x
/// and about y × the rod grid (upright, and fully tilted at four azimuths), in this fixed order.
pub fn pose_grid_actions() -> impl Iterator<Item = [f32; ACT_SIXDMA]> {
    (0..sixdma_core::pose_plan::GRID_ACTIONS).map(sixdma_core::pose_plan::grid_action)
}

pub use crate::reference::steer::uav_action_towards;

/// The 6DMA action whose proposal is `pose` from `current` (rotation steps, rod azimuth,
/// tilt and length): the label a student learns for a planned pose. The planner itself
/// commands poses, so this inverse need not be exact.
pub fn action_for_pose(s: &Scenario, current: &Pose, pose: &Pose) -> [f32; ACT_SIXDMA] {
    let mut a = [0.0f32; ACT_SIXDMA];
    let step = s.limits.rotation.step_rad_max;
    for (a_axis, (to, from)) in a.iter_mut().zip(pose.rotation_rad.iter().zip(current.rotation_rad.iter())) {
        *a_axis = if step > 0.0 { ((to - from) / step).clamp(-1.0, 1.0) } else { 0.0 };
    }
    let reach = &s.limits.reach;
    let d = pose.center_m - reach.pivot_m;
    let length_m = d.norm();
    let e1 = any_perpendicular(&reach.axis);
    let e2 = reach.axis.cross(&e1);
    let tilt_rad = if length_m > 0.0 { (d.dot(&reach.axis) / length_m).clamp(-1.0, 1.0).acos() } else { 0.0 };
    a[3] = (d.dot(&e2).atan2(d.dot(&e1)) / std::f32::consts::PI).clamp(-1.0, 1.0);
    a[4] = if reach.tilt_rad_max > 0.0 { (2.0 * tilt_rad / reach.tilt_rad_max - 1.0).clamp(-1.0, 1.0) } else { -1.0 };
    let span = reach.length_m_max - reach.length_m_min;
    a[5] = if span > 0.0 { (2.0 * (length_m - reach.length_m_min) / span - 1.0).clamp(-1.0, 1.0) } else { -1.0 };
    a
}

/// The pose command for `pose` in `env`'s state: through the pose shield with the plant's
/// guarded points (a planned pose is admissible, so the shield returns it unchanged).
pub fn command_for_pose(env: &Env, pose: &Pose) -> SixDmaCommand {
    let s = env.scenario();
    let (shielded, shield) = shield_pose(&s.limits, env.pose(), pose, &s.elements_local_m, &guarded_points(s, env.uav_positions_m()));
    SixDmaCommand { pose: shielded, blocking_proposed: false, shield, hold: false }
}

/// Key of a memoised optimiser call: the bits of the pose and the UAV positions.
fn geometry_key(pose: &Pose, uav_m: &[Vec3; UAVS]) -> Vec<u32> {
    pose.center_m.iter().chain(pose.rotation_rad.iter()).chain(uav_m.iter().flat_map(|p| p.iter())).map(|x| x.to_bits()).collect()
}

/// The planner's state: the aimed Γ_min and the memo of optimiser calls. The stations are
/// searched for the scenario's own Γ_min whatever the aim, so that a teacher with a margin
/// flies its students to the ceiling's stations.
pub struct Planner {
    gamma_aim: f64,
    memo: HashMap<Vec<u32>, (f64, Vec<C32>)>,
    /// Which stations the plan flies to (the hover layout unless set).
    pub station_kind: Stations,
}

impl Planner {
    pub fn new(gamma_aim: f64) -> Self {
        Self { gamma_aim, memo: HashMap::new(), station_kind: Stations::Hover }
    }

    /// The stations of `s` of the planner's `station_kind`.
    pub fn stations(&self, s: &Scenario) -> Result<[Vec3; UAVS], String> {
        let gamma_min = s.limits.sensing_snr_min as f64;
        if self.station_kind == Stations::Site
            && let Some(stations) = sixdma_core::slot::mission_stations(s)
        {
            return Ok(stations);
        }
        if self.station_kind != Stations::Hover
            && let Some(route) = route_plan(s, gamma_min)?
        {
            return Ok(route.stations_m);
        }
        Ok(hover_plan(s, gamma_min)?.stations_m)
    }

    /// Score (sum rate, below every feasible one when Γ_min is missed) and beams (M × N rows)
    /// of one slot, serving the UAVs of `active` (issue 23: the others get zero rows; with
    /// none, the sensing beam).
    pub fn solve(&mut self, s: &Scenario, pose: &Pose, uav_m: &[Vec3; UAVS], active: ActiveUavs) -> Result<(f64, Vec<C32>), String> {
        let mut key = geometry_key(pose, uav_m);
        key.push(active.bits() as u32);
        if let Some(hit) = self.memo.get(&key) {
            return Ok(hit.clone());
        }
        if self.memo.len() >= MEMO_ENTRIES_MAX {
            self.memo.clear();
        }
        let gamma_min = s.limits.sensing_snr_min as f64;
        let (score, beams) = if active.count() == 0 {
            let (beams, feasible) = presence::sensing_only(s, &scenario_geometry(s, pose, uav_m)?, gamma_min);
            (if feasible { 0.0 } else { -INFEASIBLE_PENALTY }, beams)
        } else {
            let geo = presence::present_geometry(s, pose, uav_m, active)?;
            let mut sol = beams::optimise(&geo, s.limits.tx_power_w_max as f64, self.gamma_aim)?;
            // A margin out of reach falls back to Γ_min itself (beams that only sense are
            // worth nothing to a student).
            if !sol.feasible && self.gamma_aim > gamma_min {
                sol = beams::optimise(&geo, s.limits.tx_power_w_max as f64, gamma_min)?;
            }
            let score = sol.report.sum_rate_bps_hz as f64 - if sol.feasible { 0.0 } else { INFEASIBLE_PENALTY };
            (score, presence::scatter_beams(&sol.beams, active))
        };
        self.memo.insert(key, (score, beams.clone()));
        Ok((score, beams))
    }

    /// The UAV actions of the plan in `env`'s state: towards the stations at v_max.
    pub fn uav_actions(&self, env: &Env) -> Result<[[f32; ACT_UAV]; UAVS], String> {
        let s = env.scenario();
        let stations = self.stations(s)?;
        let p = env.uav_positions_m();
        Ok(std::array::from_fn(|m| uav_action_towards(s, &p[m], &stations[m], s.limits.uav_speed_mps_max)))
    }

    /// Where the plan puts the UAVs from `env`'s slot to the end: the positions at the start
    /// of every slot, by the plan's kinematics with the destination rule (without the shield).
    fn planned_positions(&self, env: &Env) -> Result<Vec<[Vec3; UAVS]>, String> {
        let s = env.scenario();
        Ok(flown_positions(s, env.slot(), env.uav_positions_m(), &self.stations(s)?))
    }

    /// The pose the plan of `scheme` commands at `env`'s 6DMA slot: keeping the pose, or the
    /// best of the scheme's step grid through the pose shield, scored at the window's
    /// positions. Ties keep the pose.
    pub fn pose(&mut self, env: &Env, scheme: Scheme) -> Result<Pose, String> {
        self.pose_with_horizon(env, scheme, true)
    }

    /// [`Planner::pose`], scoring this window alone when `later_windows` is false (the myopic
    /// plan, one more of the plans an episode compares).
    pub fn pose_with_horizon(&mut self, env: &Env, scheme: Scheme, later_windows: bool) -> Result<Pose, String> {
        let s = *env.scenario();
        let current = *env.pose();
        // Sampled planned positions, each weighted by the slots it stands for: the first,
        // middle and last slot of this window (a third of it each), then later slots, as if
        // the pose were kept. Without the later windows a pose chosen
        // for the far flight in can leave the surface steps away from the hover pose.
        let planned = self.planned_positions(env)?;
        let period = s.sixdma_period_slots.max(1);
        let first_len = period.min(planned.len());
        let active = planned_active(&s, env, &planned);
        let at = |i: usize| (planned[i], active[i]);
        let mut samples: Vec<(([Vec3; UAVS], ActiveUavs), f64)> =
            [0, (first_len - 1) / 2, first_len - 1].iter().map(|&i| (at(i), first_len as f64 / 3.0)).collect();
        // Later: the next window's middle, then the middle of all that follows it (two
        // solves per candidate at most: the teacher pays this at every labelled 6DMA state).
        let next_end = (first_len + period).min(planned.len());
        if later_windows && next_end > first_len {
            samples.push((at(first_len + (next_end - first_len - 1) / 2), (next_end - first_len) as f64));
            if planned.len() > next_end {
                samples.push((at(next_end + (planned.len() - next_end - 1) / 2), (planned.len() - next_end) as f64));
            }
        }
        // Absent UAVs: where they will join or where they left, as the plant's shield keeps them.
        let guarded = guarded_points(&s, &positions_with_absent(&s, env.slot(), env.active(), env.uav_positions_m()));
        let mut candidates = vec![current];
        for a in pose_grid_actions() {
            let proposal = sixdma_proposal(&s, scheme, &current, &a);
            let (pose, _) = shield_pose(&s.limits, &current, &proposal, &s.elements_local_m, &guarded);
            if !candidates.contains(&pose) {
                candidates.push(pose);
            }
        }
        let mut best = (f64::NEG_INFINITY, current);
        for pose in candidates {
            let mut score = 0.0;
            for ((uav_m, active), weight) in &samples {
                score += self.solve(&s, &pose, uav_m, *active)?.0 * weight;
            }
            if score > best.0 {
                best = (score, pose);
            }
        }
        Ok(best.1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario(name: &str) -> Scenario {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(name);
        crate::scenario::file::load(Some(&path)).unwrap().1
    }

    /// The default scenario hovers most of its episode and gets no route stations (its plans
    /// are those of before); sectors' missions leave no time to hover, and its route layout
    /// is admissible and at least as good along the route as the hover layout.
    #[test]
    fn route_stations_only_where_missions_leave_little_hover() {
        let default = scenario("default.toml");
        let g = default.limits.sensing_snr_min as f64;
        assert!(hover_plan(&default, g).unwrap().hover_share >= ROUTE_HOVER_SHARE_MAX);
        assert!(route_plan(&default, g).unwrap().is_none());
        // Nor do the draws of its site (missions of at most 450 m in 60 slots of 40 m).
        let site = crate::scenario::file::ScenarioFile::default_file();
        for seed in 7_000_000..7_000_004u64 {
            let instance = crate::scenario::site::draw(&site, seed).unwrap().instance.to_scenario().unwrap();
            assert!(route_plan(&instance, instance.limits.sensing_snr_min as f64).unwrap().is_none(), "draw {seed}");
        }
        let sectors = scenario("sectors.toml");
        let g = sectors.limits.sensing_snr_min as f64;
        let hover = hover_plan(&sectors, g).unwrap();
        assert!(hover.hover_share < ROUTE_HOVER_SHARE_MAX, "{hover:?}");
        let route = route_plan(&sectors, g).unwrap().expect("sectors has route stations");
        assert!(admissible_layout(&sectors, &route.stations_m));
        let pose = pointing_pose(&sectors);
        let hover_along_route = route_score(&sectors, &hover.stations_m, &pose, g).unwrap();
        assert!(route.score >= hover_along_route, "route {} < hover {hover_along_route}", route.score);
        assert!(route.score > 0.0 && route.score.is_finite());
        // Every UAV of the route still reaches its end (the destination rule flies it home).
        let end = route_positions(&sectors, &route.stations_m);
        let last = end.last().unwrap();
        for (m, p) in last.iter().enumerate() {
            let a = uav_action_towards(&sectors, p, &route.stations_m[m], sectors.limits.uav_speed_mps_max);
            let v = uav_velocity_from_action(&sectors, sectors.slots - 1, m, p, &a);
            let arrived = advance_m(p, &v, sectors.slot_s());
            assert!((arrived - sectors.uav_end_m[m]).norm() <= sectors.arrival_tolerance_m, "UAV {m}");
        }
    }

    /// The pointing pose stays within the joint's range and turns the normal towards the
    /// missions (sectors' missions lie off +x of a surface that faces up at rest).
    #[test]
    fn pointing_pose_is_within_the_joints_range() {
        let s = scenario("sectors.toml");
        let pose = pointing_pose(&s);
        for axis in 0..3 {
            let off = pose.rotation_rad[axis] - s.limits.rotation.rest_rad[axis];
            assert!(off.abs() <= s.limits.rotation.abs_rad_max + 1e-6, "axis {axis}: {off}");
        }
        let normal = PlacedArray::new(&pose, &s.elements_local_m).normal;
        let rest = PlacedArray::new(&s.rest_pose, &s.elements_local_m).normal;
        assert!(normal.x > rest.x + 0.3, "{normal:?} vs rest {rest:?}");
    }
}
