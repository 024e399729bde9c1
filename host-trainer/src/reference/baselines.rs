//! Non-learning policies: the references the learned controller is scored against.
//!
//! - `heuristic`: UAVs fly straight start → end at the constant speed that arrives on time;
//!   beams are MRT with just enough power blended towards the sensing-optimal direction to
//!   meet Γ_min (bisection on the blend); the 6DMA normal is pointed at the UAVs' centroid
//!   within the step limits, the rod stays upright.
//! - `optimizer`: the planner of [`crate::reference::planner`]: fly-hover-fly to searched stations, a
//!   pose plan that looks ahead over the coming T_r slots, the per-slot beam optimiser of
//!   `sixdma beams` every slot, and the best of the plans of every scheme with less freedom
//!   (monotone in freedom by construction). It commands shielded poses directly.
//! - `detour`: the optimiser before issue 21, kept so that earlier numbers replay: the same
//!   beam optimiser; every T_r slots a search over the reachable set (rotation steps × rod
//!   positions, each scored at the current positions); UAVs detour to stations 5 m around
//!   the mast top, at the lowest altitude, until the destination rule sends them home.
//!
//! All act through the environment's shields.

use std::time::Instant;

use serde::Serialize;
use sixdma_core::blob::Scheme;
use sixdma_core::env::{Env, EpisodeMetrics, Layer2Action};
use sixdma_core::presence::ActiveUavs;
use sixdma_core::scenario::{ACT_BEAM, ACT_SIXDMA, ACT_UAV, UAVS};
use sixdma_core::shield::shield_pose;
use sixdma_core::{C32, Vec3};

use crate::reference::planner::{self, Planner, Stations, plan_family};
use crate::scenario::feasibility::{mrt, scenario_geometry};
use crate::slot::beams;
use crate::slot::state::{Geometry, evaluate};
use sixdma_core::slot::SixDmaCommand;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Policy {
    Heuristic,
    Optimizer,
    Detour,
}

impl Policy {
    /// The baselines that evaluations report beside a learned controller.
    pub const ALL: [Policy; 2] = [Policy::Heuristic, Policy::Optimizer];

    /// The name on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Policy::Heuristic => "heuristic",
            Policy::Optimizer => "optimizer",
            Policy::Detour => "detour",
        }
    }
}

/// Beams (√W, `M × N`) as a beam action: the environment rescales to full power, so only
/// the direction matters; entries are scaled into [-1, 1].
pub fn beam_action(beams: &[C32]) -> [f32; ACT_BEAM] {
    let peak = beams.iter().map(|c| c.re.abs().max(c.im.abs())).fold(0.0f32, f32::max);
    let scale = if peak > 0.0 { 1.0 / peak } else { 0.0 };
    let mut a = [0.0; ACT_BEAM];
    for (i, c) in beams.iter().enumerate().take(ACT_BEAM / 2) {
        a[2 * i] = c.re * scale;
        a[2 * i + 1] = c.im * scale;
    }
    a
}

/// MRT blended towards the sensing-optimal direction with the smallest weight that meets
/// Γ_min; when nothing does, all power along that direction to the one UAV that gains most on
/// it (the full blend's sensing at its best rate: `shield::serve_strongest`, as the
/// controller's guard).
pub fn heuristic_beams(geo: &Geometry, power_w_max: f32, gamma_min: f32) -> Result<Vec<C32>, String> {
    let comm = mrt(geo, power_w_max);
    if geo.targets_m.is_empty() {
        return Ok(comm);
    }
    let sense = beams::sensing_direction(geo);
    let n = geo.antennas();
    let mix = |rho: f32| -> Vec<C32> {
        let mut w: Vec<C32> = comm.clone();
        for beam in w.chunks_exact_mut(n) {
            let norm: f32 = beam.iter().map(|c| c.norm_sqr()).sum::<f32>().sqrt();
            for (x, s) in beam.iter_mut().zip(sense.iter()) {
                let s = C32::new(s.re as f32, s.im as f32) * norm;
                *x = *x * (1.0 - rho).sqrt() + s * rho.sqrt();
            }
        }
        // Back to full power.
        let p: f32 = w.iter().map(|c| c.norm_sqr()).sum();
        let k = if p > 0.0 { (power_w_max / p).sqrt() * (1.0 - 1e-5) } else { 0.0 };
        w.iter_mut().for_each(|c| *c *= k);
        w
    };
    let meets = |w: &[C32]| -> Result<bool, String> {
        let r = evaluate(geo, w)?;
        Ok(r.sensing_snr.iter().sum::<f32>() / r.sensing_snr.len() as f32 >= gamma_min)
    };
    if meets(&comm)? {
        return Ok(comm);
    }
    let mut full = mix(1.0);
    if !meets(&full)? {
        sixdma_core::shield::serve_strongest(&mut full, &geo.h_uav, n);
        return Ok(full);
    }
    let (mut lo, mut hi) = (0.0f32, 1.0f32);
    for _ in 0..30 {
        let mid = 0.5 * (lo + hi);
        if meets(&mix(mid))? { hi = mid } else { lo = mid }
    }
    Ok(mix(hi))
}

pub use crate::reference::steer::rotation_towards;

fn uav_action_towards(env: &Env, m: usize, goal: &Vec3, speed_mps: f32) -> [f32; ACT_UAV] {
    crate::reference::steer::uav_action_towards(env.scenario(), &env.uav_positions_m()[m], goal, speed_mps)
}

/// One policy's decisions for an environment.
pub struct BaselinePolicy {
    pub policy: Policy,
    /// Wall time spent deciding, per slot, milliseconds.
    pub decide_ms: Vec<f64>,
    /// The optimiser's beams aim at Γ_min plus this margin (dB); 0 for the baseline itself.
    /// The teacher uses a margin so that its students' small errors still meet Γ_min.
    pub gamma_margin_db: f32,
    /// CSI errors of the beam optimiser's geometry (and the episode seed they are drawn for);
    /// None = perfect CSI (`crate::scenario::perception`).
    pub csi_errors: Option<(crate::scenario::perception::InputErrors, u64)>,
    /// Where the UAVs truly are when the policy decides on a perceived plant: the per-slot
    /// beams use channels measured there (plus `csi_errors`), not predicted from the
    /// perceived positions.
    pub measured_at_m: Option<[Vec3; UAVS]>,
    /// The optimiser's planner (created at its first decision) and the scheme whose pose plan
    /// it follows (None: the plant's own scheme).
    planner: Option<Planner>,
    pub plan_scheme: Option<Scheme>,
    /// The optimiser's pose plan scores the coming window alone (see [`Planner::pose_with_horizon`]).
    pub myopic: bool,
    /// The stations the optimiser's plan flies to.
    pub stations: Stations,
}

impl BaselinePolicy {
    pub fn new(policy: Policy) -> Self {
        Self {
            policy,
            decide_ms: Vec::new(),
            gamma_margin_db: 0.0,
            csi_errors: None,
            measured_at_m: None,
            planner: None,
            plan_scheme: None,
            myopic: false,
            stations: Stations::Hover,
        }
    }

    /// The trainer's teacher: the optimiser's look-ahead plan with beams aiming `margin_db`
    /// above Γ_min, flying to the site's stations where the scenario ships a hover layout (on
    /// the nominal instance of scenarios/default.toml the site plan is the optimiser's best in
    /// all 10 validation episodes from seed 2 000 000), else to the route stations where a
    /// scenario has them (missions too long to hover; on the validation seeds of sectors.toml
    /// their look-ahead plan scores 0.582 against the hover plan's 0.470, 10 episodes, margin
    /// 0.1 dB), else to the hover ones. A station-layout student is told the same stations.
    pub fn teacher(margin_db: f32) -> Self {
        Self { gamma_margin_db: margin_db, stations: Stations::Site, ..Self::new(Policy::Optimizer) }
    }

    /// Γ_min (linear) the optimiser's beams aim at: the scenario's, raised by the margin.
    fn gamma_min_aimed(&self, s: &sixdma_core::scenario::Scenario) -> f64 {
        s.limits.sensing_snr_min as f64 * 10f64.powf(self.gamma_margin_db as f64 / 10.0)
    }

    /// The planner, made at the first call for this policy's aimed Γ_min.
    fn planner(&mut self, s: &sixdma_core::scenario::Scenario) -> &mut Planner {
        let gamma_aim = self.gamma_min_aimed(s);
        let planner = self.planner.get_or_insert_with(|| Planner::new(gamma_aim));
        planner.station_kind = self.stations;
        planner
    }

    /// The pose command at a due slot: the planner's pose for the optimiser (commanded
    /// exactly), the shielded action otherwise.
    pub fn sixdma_command(&mut self, env: &Env) -> Result<SixDmaCommand, String> {
        self.sixdma_command_seen(env, env)
    }

    /// [`Self::sixdma_command`] deciding on `seen` (a perceived copy of the plant) and
    /// commanding the plant `env`.
    fn sixdma_command_seen(&mut self, env: &Env, seen: &Env) -> Result<SixDmaCommand, String> {
        if self.policy == Policy::Optimizer {
            let scheme = self.plan_scheme.unwrap_or(env.scheme());
            let later_windows = !self.myopic;
            let pose = self.planner(seen.scenario()).pose_with_horizon(seen, scheme, later_windows)?;
            return Ok(planner::command_for_pose(env, &pose));
        }
        let a = self.sixdma_action(seen)?;
        let scheme = self.plan_scheme.unwrap_or(env.scheme());
        Ok(sixdma_core::slot::shield_sixdma(env.scenario(), scheme, env.pose(), env.uav_positions_m(), &a))
    }

    /// The beams `solve` finds on the present UAVs' geometry, as M rows (zeros for the absent;
    /// the sensing beam when nobody is present: `crate::reference::presence`).
    fn present_beams(&self, env: &Env, solve: impl FnOnce(&Geometry) -> Result<Vec<C32>, String>) -> Result<Vec<C32>, String> {
        let s = env.scenario();
        let active = env.active();
        if active.count() == 0 {
            return Ok(
                crate::reference::presence::sensing_only(s, &self.geometry(env, ActiveUavs::ALL)?, s.limits.sensing_snr_min as f64).0
            );
        }
        Ok(crate::reference::presence::scatter_beams(&solve(&self.geometry(env, active)?)?, active))
    }

    fn geometry(&self, env: &Env, active: ActiveUavs) -> Result<Geometry, String> {
        let at = self.measured_at_m.as_ref().unwrap_or(env.uav_positions_m());
        let mut geo = scenario_geometry(env.scenario(), env.pose(), &crate::reference::presence::present_positions(at, active))?;
        if let Some((errors, episode_seed)) = &self.csi_errors {
            let n = geo.antennas();
            errors.perturb_csi(&mut geo.h_uav, n, *episode_seed, env.slot(), crate::scenario::perception::CSI_OBSERVED);
            errors.perturb_csi(&mut geo.h_target, n, *episode_seed, env.slot(), crate::scenario::perception::CSI_TARGETS);
        }
        Ok(geo)
    }

    /// The 6DMA action at a due slot.
    pub fn sixdma_action(&mut self, env: &Env) -> Result<[f32; ACT_SIXDMA], String> {
        let s = env.scenario();
        let step = s.limits.rotation.step_rad_max;
        let current = env.pose().rotation_rad;
        match self.policy {
            Policy::Heuristic => {
                let centroid = env.uav_positions_m().iter().fold(Vec3::zeros(), |a, p| a + p) / UAVS as f32;
                let target = rotation_towards(&(centroid - env.pose().center_m));
                let mut a = [0.0, 0.0, 0.0, 0.0, -1.0, -1.0];
                for axis in 0..3 {
                    a[axis] = ((target[axis] - current[axis]) / step).clamp(-1.0, 1.0);
                }
                Ok(a)
            }
            Policy::Optimizer => {
                let scheme = self.plan_scheme.unwrap_or(env.scheme());
                let pose = self.planner(s).pose(env, scheme)?;
                Ok(planner::action_for_pose(s, env.pose(), &pose))
            }
            Policy::Detour => {
                let scheme = self.plan_scheme.unwrap_or(env.scheme());
                let mut best = ([0.0, 0.0, 0.0, 0.0, -1.0, -1.0], f32::NEG_INFINITY);
                let points = sixdma_core::slot::guarded_points(s, env.uav_positions_m());
                let mut seen: Vec<sixdma_core::Pose> = Vec::new();
                for a in planner::pose_grid_actions() {
                    let proposal = sixdma_core::slot::sixdma_proposal(s, scheme, env.pose(), &a);
                    let (pose, _) = shield_pose(&s.limits, env.pose(), &proposal, &s.elements_local_m, &points);
                    if seen.contains(&pose) {
                        continue;
                    }
                    seen.push(pose);
                    let geo = scenario_geometry(s, &pose, env.uav_positions_m())?;
                    let sol = beams::optimise(&geo, s.limits.tx_power_w_max as f64, self.gamma_min_aimed(s))?;
                    // Feasible poses first, then sum rate.
                    let score = sol.report.sum_rate_bps_hz + if sol.feasible { 1e3 } else { 0.0 };
                    if score > best.1 {
                        best = (a, score);
                    }
                }
                Ok(best.0)
            }
        }
    }

    /// The layer-2 actions of one slot.
    pub fn layer2_action(&mut self, env: &Env) -> Result<Layer2Action, String> {
        let s = env.scenario();
        if self.policy == Policy::Optimizer {
            let uav = self.planner(s).uav_actions(env)?;
            // Perfect CSI at the perceived positions is the planner's memo; measured or
            // perturbed CSI is solved afresh.
            let beams = if self.csi_errors.is_none() && self.measured_at_m.is_none() {
                self.planner(s).solve(s, env.pose(), env.uav_positions_m(), env.active())?.1
            } else {
                self.present_beams(env, |geo| Ok(beams::optimise(geo, s.limits.tx_power_w_max as f64, self.gamma_min_aimed(s))?.beams))?
            };
            return Ok(Layer2Action { uav, beam: beam_action(&beams) });
        }
        let beams = self.present_beams(env, |geo| match self.policy {
            Policy::Heuristic => heuristic_beams(geo, s.limits.tx_power_w_max, s.limits.sensing_snr_min),
            _ => Ok(beams::optimise(geo, s.limits.tx_power_w_max as f64, self.gamma_min_aimed(s))?.beams),
        })?;
        let mut uav = [[0.0; ACT_UAV]; UAVS];
        let remaining_s = (s.slots - env.slot()) as f32 * s.slot_s();
        for (m, a) in uav.iter_mut().enumerate() {
            *a = match self.policy {
                Policy::Heuristic => {
                    let end = s.uav_end_m[m];
                    let dist = (end - env.uav_positions_m()[m]).norm();
                    uav_action_towards(env, m, &end, dist / remaining_s.max(s.slot_s()))
                }
                _ => {
                    let top = s.rest_pose.center_m;
                    let phi = std::f32::consts::TAU * m as f32 / UAVS as f32;
                    let station = Vec3::new(top.x + 5.0 * phi.cos(), top.y + 5.0 * phi.sin(), s.limits.flight_area.min_m.z);
                    uav_action_towards(env, m, &station, s.limits.uav_speed_mps_max)
                }
            };
        }
        Ok(Layer2Action { uav, beam: beam_action(&beams) })
    }
}

/// What one baseline episode achieved.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeSummary {
    pub policy: Policy,
    pub scheme: String,
    pub seed: u64,
    pub mean_sum_rate_bps_hz: f32,
    pub mean_sensing_snr_db: f32,
    pub min_sensing_snr_db: f32,
    pub sensing_shortfall_slots: u32,
    pub hard_violations: u32,
    pub destination_misses: u32,
    pub shield_interventions: u32,
    /// Median decision time per slot, milliseconds.
    pub decide_ms_median: f64,
    /// Wall time of the whole episode's decisions over K, milliseconds (the optimiser: every
    /// plan it compared, and the hover search when this episode ran it).
    pub plan_ms_per_slot: f64,
    /// The optimiser: the plan it kept, `kind:scheme` (kind `optimizer`, `optimizer-myopic`,
    /// `optimizer-route`, `optimizer-route-myopic` or `detour`; the scheme whose freedom the
    /// plan used); None otherwise.
    pub plan: Option<String>,
    pub trace_hash: String,
}

pub fn summarise(env: &Env, policy: Policy, seed: u64, decide_ms: &mut [f64]) -> EpisodeSummary {
    let m: &EpisodeMetrics = env.metrics();
    decide_ms.sort_by(f64::total_cmp);
    EpisodeSummary {
        policy,
        scheme: format!("{:?}", env.scheme()),
        seed,
        mean_sum_rate_bps_hz: m.mean_sum_rate_bps_hz(),
        mean_sensing_snr_db: sixdma_core::channel::lin_to_db(m.mean_sensing_snr()),
        min_sensing_snr_db: sixdma_core::channel::lin_to_db(m.sensing_snr_mean_min),
        sensing_shortfall_slots: m.sensing_shortfall_slots,
        hard_violations: m.hard_violations(),
        destination_misses: m.destination_misses,
        shield_interventions: m.shield_interventions,
        decide_ms_median: decide_ms.get(decide_ms.len() / 2).copied().unwrap_or(0.0),
        plan_ms_per_slot: 0.0,
        plan: None,
        trace_hash: format!("{:016x}", env.trace_hash()),
    }
}

/// Plays one seeded episode with a baseline policy.
pub fn run_episode(scenario: sixdma_core::scenario::Scenario, scheme: Scheme, policy: Policy, seed: u64) -> Result<EpisodeSummary, String> {
    run_episode_observed(scenario, scheme, policy, seed, |_| {})
}

/// [`run_episode`], calling `on_state` after the reset and after every slot (outside the
/// timed decisions).
pub fn run_episode_observed(
    scenario: sixdma_core::scenario::Scenario,
    scheme: Scheme,
    policy: Policy,
    seed: u64,
    on_state: impl FnMut(&Env),
) -> Result<EpisodeSummary, String> {
    play_baseline(scenario, scheme, policy, seed, crate::scenario::perception::InputErrors::NONE, on_state)
}

/// [`run_episode`] with imperfect information (`crate::scenario::perception`): flight and pose on the
/// perceived positions, beams on the measured CSI with its error; the plant steps on the
/// truth. With [`crate::scenario::perception::InputErrors::NONE`] it is [`run_episode`], bit for bit.
pub fn run_episode_with_errors(
    scenario: sixdma_core::scenario::Scenario,
    scheme: Scheme,
    policy: Policy,
    seed: u64,
    errors: crate::scenario::perception::InputErrors,
) -> Result<EpisodeSummary, String> {
    play_baseline(scenario, scheme, policy, seed, errors, |_| {})
}

/// One baseline episode deciding with `errors` (the perceived plant is a copy only when
/// positions are noisy), calling `on_state` after the reset and after every slot.
///
/// The optimiser on perfect information plays three plans (look-ahead, myopic, the previous
/// script) of every scheme of [`plan_family`] in this scheme's plant and keeps the best mean
/// sum rate (the first on a tie), then replays that plan for `on_state` (from its memo). Its `decide_ms` are the
/// per-slot planning times of all the plans, and `plan_ms_per_slot` their total over K.
fn play_baseline(
    scenario: sixdma_core::scenario::Scenario,
    scheme: Scheme,
    policy: Policy,
    seed: u64,
    errors: crate::scenario::perception::InputErrors,
    mut on_state: impl FnMut(&Env),
) -> Result<EpisodeSummary, String> {
    let mut p = BaselinePolicy::new(policy);
    if errors.csi_error_db.is_some() {
        p.csi_errors = Some((errors, seed));
    }
    let t0 = Instant::now();
    let family: &[Scheme] = if policy == Policy::Optimizer && errors.is_none() { plan_family(scheme) } else { &[] };
    let mut chosen = None;
    if !family.is_empty() {
        // The plans: look-ahead, myopic, and the previous script, each for every scheme of
        // the family; then look-ahead and myopic to the route stations where the scenario
        // has them (`planner::route_plan`), and to the site's hover layout where the scenario
        // ships one (`uav.hover_layout_m`, assigned to the missions as the controller does).
        let mut kinds = vec![
            Plan { policy: Policy::Optimizer, myopic: false, stations: Stations::Hover, scheme },
            Plan { policy: Policy::Optimizer, myopic: true, stations: Stations::Hover, scheme },
            Plan { policy: Policy::Detour, myopic: false, stations: Stations::Hover, scheme },
        ];
        if planner::route_plan(&scenario, scenario.limits.sensing_snr_min as f64)?.is_some() {
            for myopic in [false, true] {
                kinds.push(Plan { policy: Policy::Optimizer, myopic, stations: Stations::Route, scheme });
            }
        }
        if scenario.hover_layout_m.is_some() {
            for myopic in [false, true] {
                kinds.push(Plan { policy: Policy::Optimizer, myopic, stations: Stations::Site, scheme });
            }
        }
        let mut best = (f32::NEG_INFINITY, kinds[0]);
        for kind in kinds {
            for &plan_scheme in family {
                let plan = Plan { scheme: plan_scheme, ..kind };
                plan.set(&mut p);
                let rate = play_once(scenario, scheme, seed, errors, &mut p, |_| {})?.metrics().mean_sum_rate_bps_hz();
                if rate > best.0 {
                    best = (rate, plan);
                }
            }
        }
        chosen = Some(best.1);
    }
    let mut ms = std::mem::take(&mut p.decide_ms);
    if let Some(plan) = chosen {
        plan.set(&mut p);
    }
    let env = play_once(scenario, scheme, seed, errors, &mut p, &mut on_state)?;
    if chosen.is_none() {
        ms = std::mem::take(&mut p.decide_ms);
    }
    let total_ms = t0.elapsed().as_secs_f64() * 1e3;
    let mut summary = summarise(&env, policy, seed, &mut ms);
    summary.plan = chosen.map(|plan| plan.name());
    summary.plan_ms_per_slot = total_ms / scenario.slots.max(1) as f64;
    Ok(summary)
}

/// One of the optimiser's plans: whose decisions, to which stations, with whose freedom.
#[derive(Clone, Copy, Debug)]
struct Plan {
    policy: Policy,
    myopic: bool,
    stations: Stations,
    scheme: Scheme,
}

impl Plan {
    fn set(&self, p: &mut BaselinePolicy) {
        (p.policy, p.myopic, p.stations, p.plan_scheme) = (self.policy, self.myopic, self.stations, Some(self.scheme));
    }

    /// `kind:scheme`, the kind `optimizer`, `optimizer-myopic`, `optimizer-route`,
    /// `optimizer-route-myopic`, `optimizer-site`, `optimizer-site-myopic` or `detour`.
    fn name(&self) -> String {
        let route = match self.stations {
            Stations::Hover => "",
            Stations::Route => "-route",
            Stations::Site => "-site",
        };
        let myopic = if self.myopic { "-myopic" } else { "" };
        format!("{}{route}{myopic}:{}", self.policy.name(), Scheme::name(self.scheme))
    }
}

/// One episode with `p`'s decisions (its pose plan: `p.plan_scheme`).
fn play_once(
    scenario: sixdma_core::scenario::Scenario,
    scheme: Scheme,
    seed: u64,
    errors: crate::scenario::perception::InputErrors,
    p: &mut BaselinePolicy,
    mut on_state: impl FnMut(&Env),
) -> Result<Env, String> {
    let mut env = Env::new(scenario, scheme).map_err(|e| e.to_string())?;
    env.reset(seed);
    on_state(&env);
    let noisy_positions = errors.position_error_m != 0.0;
    while !env.done() {
        let t0 = Instant::now();
        if env.sixdma_due() {
            let command =
                if noisy_positions { p.sixdma_command_seen(&env, &errors.perceived(&env, seed))? } else { p.sixdma_command(&env)? };
            env.act_sixdma_commanded(&command).map_err(|e| format!("{e:?}"))?;
        }
        let a = if noisy_positions {
            p.measured_at_m = Some(*env.uav_positions_m());
            p.layer2_action(&errors.perceived(&env, seed))?
        } else {
            p.layer2_action(&env)?
        };
        p.decide_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        env.step(&a).map_err(|e| format!("{e:?}"))?;
        on_state(&env);
    }
    Ok(env)
}

/// Mean sum rate of `policy` over `episodes` episodes from seed `first_seed` (at least one).
pub fn mean_sum_rate_bps_hz(
    scenario: sixdma_core::scenario::Scenario,
    scheme: Scheme,
    policy: Policy,
    first_seed: u64,
    episodes: u32,
) -> Result<f32, String> {
    let mut total = 0.0f32;
    for e in 0..episodes.max(1) as u64 {
        total += run_episode(scenario, scheme, policy, first_seed + e)?.mean_sum_rate_bps_hz;
    }
    Ok(total / episodes.max(1) as f32)
}

/// The schemes of Section V on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SchemeArg {
    Proposed,
    Td3,
    RotationOnly,
    CircularOnly,
    Fpa,
}

impl From<SchemeArg> for Scheme {
    fn from(s: SchemeArg) -> Scheme {
        match s {
            SchemeArg::Proposed => Scheme::Proposed,
            SchemeArg::Td3 => Scheme::Td3,
            SchemeArg::RotationOnly => Scheme::RotationOnly,
            SchemeArg::CircularOnly => Scheme::CircularOnly,
            SchemeArg::Fpa => Scheme::Fpa,
        }
    }
}
