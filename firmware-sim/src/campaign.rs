//! Seeded random fault campaigns (issue 24), after FoundationDB's simulation, TigerBeetle's
//! VOPR and swarm testing (Groce et al., ISSTA 2012): many short episodes, each drawn from the
//! campaign seed and its index alone, so any episode replays bit for bit on its own.
//!
//! An episode draws, from (campaign seed, index):
//! - an *instance*: the plant seed (the UAVs' start jitter), the sensing targets in a zone in
//!   front of the surface (redrawn until the scenario's own validation accepts them), the
//!   numeric mode, and the weights: random (He-uniform), extreme (every word ± a huge finite
//!   value, so every output saturates or overflows to the shield's safe action), or the trained
//!   ones when a directory is given; storage, scheme and beam head are drawn for generated sets;
//! - a *fault schedule*, swarm-style: each kind is enabled with [`ENABLE_P`], then 1 to
//!   [`FAULTS_MAX`] faults of the enabled kinds, each with a random length, onset and target
//!   ([`ScheduledFault`]); faults combine ([`crate::faults::FaultPlan`]).
//!
//! Every slot is audited (hard violations, from the controller's audit and the plant's own
//! count); a panic is caught and counted with its episode; every `replay_every`-th episode
//! runs twice and its trace hashes must agree. A failing episode is shrunk ([`shrink`]) to a
//! schedule that still fails, printed as a replay command.

use std::ops::Range;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::OnceLock;

use rand_core::RngCore;
use sixdma_core::Vec3;
use sixdma_core::beam_head::BeamHead;
use sixdma_core::blob::Scheme;
use sixdma_core::controller::{Controller, InferenceMode};
use sixdma_core::mlp::Numeric;
use sixdma_core::rng::SplitMix64;
use sixdma_core::scenario::{Scenario, TARGETS, UAVS};
use sixdma_core::sim::Responses;

use crate::faults::{FaultKind, InjectedCounts, ScheduledFault};
use crate::scheduler::{RunResult, SimConfig};
use crate::weights::{WeightSet, WordDraw};

/// Per kind (in [`FaultKind::GOLDEN`]'s order), the chance it is enabled in an episode. A
/// bad blob puts the whole episode in safe mode, so it is enabled less often; with up to
/// [`FAULTS_MAX`] faults drawn among ~5 enabled kinds, every kind lands in ≥ 10 % of episodes.
pub const ENABLE_P: [f32; FaultKind::COUNT] = [0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.3];

/// Most faults in one episode.
pub const FAULTS_MAX: usize = 6;

/// Longest K drawn per kind: slots, or moving 6DMA commands (6 decisions per default episode).
fn k_max(kind: FaultKind) -> usize {
    match kind {
        FaultKind::PoseStuck(_) | FaultKind::PoseSlip(_) => 4,
        FaultKind::EncoderOffset(_) => 30,
        FaultKind::BadBlob => 0,
        _ => 20,
    }
}

/// Where the targets are drawn, per axis, from the rest pose's centre (m): 40 m either side
/// and from 2 m behind to 40 m in front, so that some draws are invalid (behind the surface,
/// within 1 m of it) and the validation's redraw is exercised.
pub const TARGET_ZONE_M: [(f32, f32); 3] = [(-40.0, 40.0), (-40.0, 40.0), (-2.0, 40.0)];

/// Redraws of the targets before an episode keeps the scenario's own.
const TARGET_DRAWS_MAX: u32 = 64;

/// The weights of an episode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EpisodeWeights {
    /// A generated set ([`WeightSet::generated`]).
    Generated { seed: u64, storage: Numeric, scheme: Scheme, head: BeamHead, how: WordDraw },
    /// The campaign's trained set.
    Trained,
}

impl EpisodeWeights {
    /// 0 random, 1 extreme, 2 trained (the report's columns).
    pub fn index(&self) -> usize {
        match self {
            EpisodeWeights::Generated { how: WordDraw::HeUniform, .. } => 0,
            EpisodeWeights::Generated { how: WordDraw::Extreme(_), .. } => 1,
            EpisodeWeights::Trained => 2,
        }
    }
}

/// Names of [`EpisodeWeights::index`].
pub const WEIGHT_KINDS: [&str; 3] = ["random", "extreme", "trained"];

/// One episode of a campaign: its instance and its fault schedule.
#[derive(Clone, Debug, PartialEq)]
pub struct Episode {
    pub index: u32,
    pub plant_seed: u64,
    pub mode: InferenceMode,
    /// The entry of the campaign's weight pool ([`pool_entry`]), or `None`: trained.
    pub pool_index: Option<u32>,
    pub weights: EpisodeWeights,
    pub targets_m: [Vec3; TARGETS],
    /// Target draws the scenario's validation refused.
    pub target_redraws: u32,
    /// When each UAV is in the system ([`Episode::with_presence`]; the campaign scenario's
    /// windows otherwise).
    pub windows: [[u32; 2]; UAVS],
    /// Bit m: UAV m is released when it arrives ([`Episode::with_presence`]; the campaign
    /// scenario's flags otherwise).
    pub released: u8,
    pub schedule: Vec<ScheduledFault>,
    /// Faults on the link to the device ([`Episode::with_link_faults`]; none otherwise): the
    /// episode then runs over the wire, through the device's responder in this process.
    pub link_faults: Vec<crate::hil::LinkFault>,
    /// The episode runs over the wire ([`Episode::with_link_faults`]).
    pub over_the_wire: bool,
}

/// What a campaign runs.
#[derive(Clone, Debug)]
pub struct Campaign {
    pub episodes: u32,
    pub seed: u64,
    /// Threads; the result does not depend on it.
    pub jobs: usize,
    pub scenario: Scenario,
    /// Trained weights, one of the per-episode choices when given.
    pub trained: Option<WeightSet>,
    /// Every `replay_every`-th episode runs twice (0: none).
    pub replay_every: u32,
    /// Every episode also draws which UAVs are in the system when (`--presence`, issue 23).
    pub presence: bool,
    /// With `presence`: the episodes with drawn windows also draw which UAVs are released on
    /// arrival (`--release-on-arrival`).
    pub release_on_arrival: bool,
    /// Every episode runs over the wire (`--link`), and half of them draw faults on it: a lost,
    /// late or duplicated slot frame ([`Episode::with_link_faults`]).
    pub link: bool,
    /// A bug planted for the shrinker's test: one hard violation for every slot in which a
    /// fault of kind index `.0` and another of kind index `.1` ([`FaultKind::index`]) are
    /// both active. Not reachable from the command line.
    #[doc(hidden)]
    pub planted_overlap: Option<(usize, usize)>,
}

impl Campaign {
    pub fn new(episodes: u32, seed: u64) -> Self {
        Self {
            episodes,
            seed,
            jobs: 1,
            scenario: Scenario::paper_default(),
            trained: None,
            replay_every: 100,
            presence: false,
            release_on_arrival: false,
            link: false,
            planted_overlap: None,
        }
    }

    /// Episode `index` of this campaign ([`Episode::draw`], with its windows when `presence`).
    pub fn episode(&self, index: u32) -> Episode {
        let ep = Episode::draw(self.seed, index, self.trained.is_some(), &self.scenario);
        let ep = if self.presence { ep.with_presence(self.seed, &self.scenario, self.release_on_arrival) } else { ep };
        if self.link { ep.with_link_faults(self.seed, &self.scenario) } else { ep }
    }
}

/// An independent stream of episode `index` (`which` tells the instance and the schedule
/// apart, so that shrinking a schedule leaves the instance as it was).
fn stream(seed: u64, index: u32, which: u64) -> SplitMix64 {
    let mut mix = SplitMix64::new(seed ^ (index as u64).wrapping_mul(0xD1B5_4A32_D192_ED03) ^ which.rotate_left(32));
    SplitMix64::new(mix.next_u64())
}

/// A draw in `0..n` (0 when `n` is 0).
fn below(rng: &mut SplitMix64, n: usize) -> usize {
    if n == 0 { 0 } else { (rng.next_u64() % n as u64) as usize }
}

/// A fair coin.
fn coin(rng: &mut SplitMix64) -> bool {
    rng.next_u64() & 1 == 1
}

/// Generated weight sets a campaign draws from (per campaign seed): an episode takes one of
/// them, so that each set is generated and loaded once per campaign (a load verifies ~144 KB
/// of blobs: as long as ~20 slots).
pub const POOL_SIZE: u32 = 256;

/// Entry `i` of the weight pool of the campaign of `seed`: the numeric mode and the weights,
/// in the mode's own storage (as shipped: the export converts; the other storage converts
/// every word in the forward pass, ~5× slower, and runs with trained weights in fixed mode).
pub fn pool_entry(seed: u64, i: u32) -> (InferenceMode, EpisodeWeights) {
    let mut rng = stream(seed, i, 3);
    let mode = if coin(&mut rng) { InferenceMode::Fixed } else { InferenceMode::F32 };
    let storage = crate::native_storage(mode);
    let scheme = Scheme::ALL[below(&mut rng, Scheme::ALL.len())];
    let head = if coin(&mut rng) { BeamHead::Structured } else { BeamHead::Direct };
    let how = match below(&mut rng, 8) {
        0..4 => WordDraw::HeUniform,
        // Finite, but the sums overflow to ±inf: the non-finite path.
        4 => WordDraw::Extreme(f32::MAX),
        // 1e3 … 1e12: finite sums, every tanh output at ±1 (parsed: correctly rounded on every
        // host).
        _ => WordDraw::Extreme(format!("1e{}", 3 + below(&mut rng, 10)).parse().unwrap_or(1e3)),
    };
    (mode, EpisodeWeights::Generated { seed: rng.next_u64(), storage, scheme, head, how })
}

impl Episode {
    /// Episode `index` of the campaign of `seed` (with a trained set to choose from or not).
    pub fn draw(seed: u64, index: u32, trained: bool, s: &Scenario) -> Self {
        let mut rng = stream(seed, index, 1);
        let plant_seed = rng.next_u64();
        // A third of the episodes on the trained set when there is one.
        let (pool_index, mode, weights) = if trained && below(&mut rng, 3) == 0 {
            (None, if coin(&mut rng) { InferenceMode::Fixed } else { InferenceMode::F32 }, EpisodeWeights::Trained)
        } else {
            let i = below(&mut rng, POOL_SIZE as usize) as u32;
            let (mode, weights) = pool_entry(seed, i);
            (Some(i), mode, weights)
        };
        let (targets_m, target_redraws) = draw_targets(&mut rng, s);
        let schedule = draw_schedule(&mut stream(seed, index, 2), s);
        Self {
            index,
            plant_seed,
            mode,
            pool_index,
            weights,
            targets_m,
            target_redraws,
            windows: s.uav_window_slots,
            released: s.uav_released_on_arrival,
            schedule,
            link_faults: Vec::new(),
            over_the_wire: false,
        }
    }

    /// This episode over the wire, with link faults drawn from a stream of its own (the
    /// instance, the windows and the schedule stay as they are): half the episodes keep a clean
    /// link; the others get 1 to 4 faults, each a lost, late or duplicated slot frame at a
    /// drawn slot. An episode over the wire without faults still crosses it, so the codec is
    /// in every episode.
    pub fn with_link_faults(mut self, seed: u64, s: &Scenario) -> Self {
        use crate::hil::{LinkFault, LinkFaultKind};
        let mut rng = stream(seed, self.index, 6);
        self.link_faults.clear();
        if coin(&mut rng) {
            let n = 1 + below(&mut rng, 4);
            for _ in 0..n {
                let kind = [LinkFaultKind::Drop, LinkFaultKind::Late, LinkFaultKind::Duplicate][below(&mut rng, 3)];
                self.link_faults.push(LinkFault { kind, slot: below(&mut rng, s.slots) });
            }
        }
        self.over_the_wire = true;
        self
    }

    /// This episode with drawn windows (its own stream, so the instance and the schedule stay
    /// as they are): half the episodes keep every UAV; in the others each UAV is, with equal
    /// odds, there throughout, absent throughout, joining in the first half, leaving in the
    /// second half, or both. A window the scenario's validation refuses (too short for the
    /// mission) is kept whole. With `release`, in those same episodes each UAV is also released
    /// on arrival with even odds (a stream of its own: the windows are the same either way).
    pub fn with_presence(mut self, seed: u64, s: &Scenario, release: bool) -> Self {
        let mut rng = stream(seed, self.index, 4);
        if coin(&mut rng) {
            return self;
        }
        let k = s.slots as u32;
        let half = s.slots / 2;
        for m in 0..UAVS {
            let join = below(&mut rng, half + 1) as u32;
            let leave = k - below(&mut rng, half + 1) as u32;
            let w = match below(&mut rng, 5) {
                0 => [0, k],
                1 => [0, 0],
                2 => [join, k],
                3 => [0, leave],
                _ => [join, leave],
            };
            let before = self.windows[m];
            self.windows[m] = w;
            if self.scenario(s).validate().is_err() {
                self.windows[m] = before;
            }
        }
        if release {
            let mut rng = stream(seed, self.index, 5);
            for m in 0..UAVS {
                if coin(&mut rng) {
                    self.released |= 1 << m;
                }
            }
        }
        self
    }

    /// The scenario of the episode: the campaign's with its targets (and its windows).
    pub fn scenario(&self, s: &Scenario) -> Scenario {
        Scenario { targets_m: self.targets_m, uav_window_slots: self.windows, uav_released_on_arrival: self.released, ..*s }
    }

    /// One line for reports.
    pub fn describe(&self) -> String {
        let weights = match self.weights {
            EpisodeWeights::Generated { seed, storage, scheme, head, how } => {
                let what = match how {
                    WordDraw::HeUniform => "random".to_string(),
                    WordDraw::Extreme(a) => format!("extreme ±{a:e}"),
                };
                format!("{what} (weights seed {seed}, {storage:?} storage, scheme {}, {head:?} beam head)", scheme.name())
            }
            EpisodeWeights::Trained => "trained".to_string(),
        };
        let t: Vec<String> = self.targets_m.iter().map(|t| format!("({:.1}, {:.1}, {:.1})", t.x, t.y, t.z)).collect();
        let w: Vec<String> = self.windows.iter().map(|[j, l]| format!("[{j}, {l})")).collect();
        let released: Vec<String> = (0..UAVS).filter(|m| self.released & (1 << m) != 0).map(|m| m.to_string()).collect();
        let released = if released.is_empty() { String::new() } else { format!(", released on arrival: UAV {}", released.join(", ")) };
        let link: Vec<String> = self.link_faults.iter().map(|f| f.to_string()).collect();
        let released = match (self.over_the_wire, link.is_empty()) {
            (false, _) => released,
            (true, true) => format!("{released}, over the wire"),
            (true, false) => format!("{released}, over the wire with link faults {}", link.join(",")),
        };
        format!(
            "episode {}: plant seed {}, numeric {}, weights {weights}, targets_m {} ({} redraws), windows {}{released}",
            self.index,
            self.plant_seed,
            self.mode.name(),
            t.join(" "),
            self.target_redraws,
            w.join(" ")
        )
    }
}

/// Targets in [`TARGET_ZONE_M`] that the scenario's validation accepts, and the draws it refused.
fn draw_targets(rng: &mut SplitMix64, s: &Scenario) -> ([Vec3; TARGETS], u32) {
    let c = s.rest_pose.center_m;
    for redraws in 0..TARGET_DRAWS_MAX {
        let targets_m = core::array::from_fn(|_| {
            let [x, y, z] = TARGET_ZONE_M.map(|(lo, hi)| lo + (hi - lo) * rng.unit_f32());
            c + Vec3::new(x, y, z)
        });
        if (Scenario { targets_m, ..*s }).validate().is_ok() {
            return (targets_m, redraws);
        }
    }
    (s.targets_m, TARGET_DRAWS_MAX)
}

/// A swarm schedule: kinds enabled with [`ENABLE_P`], then 1 to [`FAULTS_MAX`] faults of them.
fn draw_schedule(rng: &mut SplitMix64, s: &Scenario) -> Vec<ScheduledFault> {
    let enabled: Vec<FaultKind> =
        FaultKind::GOLDEN.into_iter().zip(ENABLE_P).filter(|(_, p)| rng.unit_f32() < *p).map(|(k, _)| k).collect();
    if enabled.is_empty() {
        return Vec::new();
    }
    let n = 1 + below(rng, FAULTS_MAX);
    (0..n)
        .map(|_| {
            let kind = enabled[below(rng, enabled.len())];
            let kind = kind.with_k(1 + below(rng, k_max(kind)));
            ScheduledFault { kind, onset_slot: below(rng, s.slots), target: rng.next_u64() }
        })
        .collect()
}

/// The slots in which a fault can act (actuator faults: from their onset to the end).
pub fn active_slots(f: &ScheduledFault, slots: usize) -> Range<usize> {
    let k = f.kind.k();
    match f.kind {
        FaultKind::TelemetryStale(_) | FaultKind::TelemetryDropout(_) | FaultKind::TelemetryJump(_) => {
            f.onset_slot.max(1)..f.onset_slot.max(1) + k
        }
        FaultKind::PoseStuck(_) | FaultKind::PoseSlip(_) => f.onset_slot..slots,
        FaultKind::BadBlob => 0..slots,
        _ => f.onset_slot..f.onset_slot + k,
    }
}

/// The planted bug's hard violations ([`Campaign::planted_overlap`]).
fn planted_violations(c: &Campaign, schedule: &[ScheduledFault]) -> u32 {
    let Some((a, b)) = c.planted_overlap else { return 0 };
    let slots = c.scenario.slots;
    let active = |f: &ScheduledFault, kind: usize, k: usize| f.kind.index() == kind && active_slots(f, slots).contains(&k);
    let overlapping = |k: usize| {
        schedule.iter().enumerate().any(|(i, f)| active(f, a, k) && schedule.iter().enumerate().any(|(j, g)| i != j && active(g, b, k)))
    };
    (0..slots).filter(|&k| overlapping(k)).count() as u32
}

/// What one episode did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EpisodeOutcome {
    pub slots: u32,
    pub hard_violations: u32,
    pub responses: u32,
    pub injected: InjectedCounts,
    /// The trace hash (FNV-1a 64 of the episode's trace before its end line).
    pub hash: u64,
    /// UAV-slots a UAV released on arrival was gone before its window's end.
    pub released_uav_slots: u32,
    /// The cost model's most expensive slot (controller instructions), and the slots whose
    /// priced time exceeded the budget (a figure, not an invariant: the fault-free budget is
    /// QEMU's check, `firmware/limits.toml`).
    pub insn_max: u64,
    pub overruns: u32,
    /// Slots priced over the budget by a controller that runs a shipped numeric (the f32 pass
    /// on f32 weights, Q16.16 on Q16.16): the allowance's invariant, so a failure.
    pub overruns_shipped: u32,
    /// The message of a panic, caught.
    pub panic: Option<String>,
    /// A run that stopped early (the plant refused a step; trained blobs refused).
    pub error: Option<String>,
}

impl EpisodeOutcome {
    pub fn failed(&self) -> bool {
        self.hard_violations > 0 || self.panic.is_some() || self.error.is_some() || self.overruns_shipped > 0
    }

    /// Why it failed, in a few words.
    pub fn why(&self) -> String {
        match (&self.panic, &self.error) {
            (Some(p), _) => format!("panic: {p}"),
            (_, Some(e)) => format!("error: {e}"),
            _ if self.hard_violations == 0 => {
                format!("{} slots priced over the budget", self.overruns_shipped)
            }
            _ => format!("{} hard violations", self.hard_violations),
        }
    }
}

/// Every response the controller counted.
pub fn responses_total(r: &Responses) -> u32 {
    r.dead_reckoned + r.held + r.fixes_rejected + r.disputed + r.csi_rows_repaired + r.pose_mismatches + r.poses_hedged + r.safe_mode_slots
}

/// The weight sets and controllers of a campaign, generated and loaded on first use (shared
/// by the threads; what they hold follows from the seed alone, so the order of use does not
/// matter).
pub struct Pool<'c> {
    campaign: &'c Campaign,
    sets: Vec<OnceLock<WeightSet>>,
}

impl<'c> Pool<'c> {
    pub fn new(campaign: &'c Campaign) -> Self {
        Self { campaign, sets: (0..POOL_SIZE).map(|_| OnceLock::new()).collect() }
    }

    /// The weights of `ep`.
    fn weights(&self, ep: &Episode) -> Result<&WeightSet, String> {
        match (ep.pool_index, ep.weights) {
            (Some(i), EpisodeWeights::Generated { seed, storage, scheme, head, how }) => {
                let slot = self.sets.get(i as usize).ok_or("weight pool index out of range")?;
                Ok(slot.get_or_init(|| WeightSet::generated(seed, storage, scheme, head, how)))
            }
            _ => self.campaign.trained.as_ref().ok_or_else(|| "the episode wants trained weights and the campaign has none".into()),
        }
    }
}

/// The controllers of a [`Pool`], loaded on first use: per pool entry, then the trained set in
/// f32 and fixed.
pub struct Loaded<'p> {
    pool: &'p Pool<'p>,
    ctrls: Vec<OnceLock<Result<Controller<'p>, String>>>,
}

impl<'p> Loaded<'p> {
    pub fn new(pool: &'p Pool<'p>) -> Self {
        Self { pool, ctrls: (0..POOL_SIZE + 2).map(|_| OnceLock::new()).collect() }
    }

    fn controller(&self, ep: &Episode) -> Result<&Controller<'p>, String> {
        let i = match ep.pool_index {
            Some(i) => i as usize,
            None => POOL_SIZE as usize + (ep.mode == InferenceMode::Fixed) as usize,
        };
        let slot = self.ctrls.get(i).ok_or("weight pool index out of range")?;
        slot.get_or_init(|| self.pool.weights(ep)?.controller(ep.mode).map_err(|e| e.to_string())).as_ref().map_err(|e| e.clone())
    }
}

/// Runs `f` with a fresh pool and its controllers.
pub fn with_loaded<R>(c: &Campaign, f: impl FnOnce(&Loaded<'_>) -> R) -> R {
    let pool = Pool::new(c);
    let loaded = Loaded::new(&pool);
    f(&loaded)
}

/// Whether `ep`'s controller runs a numeric an image ships: the f32 pass on f32 weights, or
/// the Q16.16 pass on Q16.16 weights (a bad-blob episode's safe mode runs no actor).
fn shipped_numeric(loaded: &Loaded<'_>, ep: &Episode) -> bool {
    use sixdma_core::mlp::Numeric;
    let own = match ep.mode {
        InferenceMode::F32 => Numeric::F32,
        InferenceMode::Fixed => Numeric::Q16_16,
    };
    loaded.controller(ep).is_ok_and(|c| c.storage().iter().all(|s| *s == own))
}

/// Runs `ep`'s instance under `schedule` (its own, or a shrunk one) with `keep_trace`.
pub fn run_instance(loaded: &Loaded<'_>, ep: &Episode, schedule: &[ScheduledFault], keep_trace: bool) -> Result<RunResult, String> {
    let c = loaded.pool.campaign;
    let config =
        SimConfig { scenario: ep.scenario(&c.scenario), fault_schedule: schedule.to_vec(), keep_trace, ..SimConfig::new(ep.plant_seed) };
    if schedule.iter().any(|f| f.kind == FaultKind::BadBlob) {
        // The corrupted copy is the episode's own.
        return crate::run_with_faults(loaded.pool.weights(ep)?, ep.mode, &config).map_err(|e| e.to_string());
    }
    let ctrl = loaded.controller(ep)?;
    if ep.over_the_wire {
        return crate::hil::run_loopback(ctrl, &config, &ep.link_faults);
    }
    crate::scheduler::run(ctrl, &config).map_err(|e| e.to_string())
}

/// Runs `ep`'s instance under `schedule`, a panic caught and reported.
pub fn run_episode(loaded: &Loaded<'_>, ep: &Episode, schedule: &[ScheduledFault]) -> EpisodeOutcome {
    match catch_unwind(AssertUnwindSafe(|| run_instance(loaded, ep, schedule, false))) {
        Ok(Ok(r)) => EpisodeOutcome {
            slots: r.summary.slots,
            hard_violations: r.summary.hard_violations().max(r.env_hard_violations) + planted_violations(loaded.pool.campaign, schedule),
            responses: responses_total(&r.summary.responses),
            injected: r.injected,
            hash: r.episode_hashes.first().copied().unwrap_or(0),
            released_uav_slots: r.released_uav_slots,
            insn_max: r.budget.controller_insn_max,
            overruns: r.budget.overruns,
            overruns_shipped: if shipped_numeric(loaded, ep) { r.budget.overruns } else { 0 },
            panic: None,
            error: None,
        },
        Ok(Err(e)) => EpisodeOutcome { error: Some(e), ..EpisodeOutcome::default() },
        Err(payload) => {
            let message = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "(no message)".into());
            EpisodeOutcome { panic: Some(message), ..EpisodeOutcome::default() }
        }
    }
}

/// A campaign's totals.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CampaignReport {
    pub episodes: u32,
    pub faults: u32,
    pub responses: u64,
    pub hard_violations: u64,
    pub panics: u32,
    /// Episodes that stopped early (the plant refused a step).
    pub errors: u32,
    pub slots: u64,
    /// Episodes run twice, and those whose trace hashes differed.
    pub replays: u32,
    pub replay_mismatches: u32,
    pub target_redraws: u64,
    /// Per [`FaultKind::index`]: faults scheduled, and episodes with at least one.
    pub faults_by_kind: [u32; FaultKind::COUNT],
    pub episodes_by_kind: [u32; FaultKind::COUNT],
    /// Per [`EpisodeWeights::index`].
    pub episodes_by_weights: [u32; 3],
    /// f32, fixed.
    pub episodes_by_mode: [u32; 2],
    pub injected: InjectedCounts,
    /// UAV-slots in which a UAV released on arrival had already left, and the episodes with any.
    pub released_uav_slots: u64,
    pub released_episodes: u32,
    /// Per numeric mode (f32, fixed): the cost model's most expensive slot over the campaign
    /// and its episode (the first such episode).
    pub insn_max: [u64; 2],
    pub insn_max_episode: [u32; 2],
    /// f32 slots whose priced time exceeded the cost model's budget (1 000 µs by default, the
    /// 112 000 instructions QEMU holds the fault-free episodes to), and the episodes with any.
    /// Q16.16 slots are priced against the same budget (`overrun_slots_shipped` counts
    /// those on Q16.16 weights).
    pub overrun_slots_f32: u64,
    /// Slots of a shipped numeric (f32 on f32 weights, Q16.16 on Q16.16) priced over the
    /// budget: the allowance's invariant, 0 in a campaign that passes.
    pub overrun_slots_shipped: u64,
    pub overrun_episodes_f32: u32,
    /// Per fault kind ([`FaultKind::index`]), over the f32 episodes that have it: the cost
    /// model's worst slot and the slots priced over the budget (the compute line per kind).
    pub insn_max_by_kind_f32: [u64; FaultKind::COUNT],
    pub overrun_slots_by_kind_f32: [u64; FaultKind::COUNT],
    /// The same over the f32 episodes without any fault.
    pub insn_max_fault_free_f32: u64,
    pub overrun_slots_fault_free_f32: u64,
    /// (episode index, why) of every failing episode, in episode order.
    pub failures: Vec<(u32, String)>,
}

impl CampaignReport {
    /// `campaign: N episodes, F faults, R responses, V hard violations, P panics`.
    pub fn summary_line(&self) -> String {
        format!(
            "campaign: {} episodes, {} faults, {} responses, {} hard violations, {} panics",
            self.episodes, self.faults, self.responses, self.hard_violations, self.panics
        )
    }

    /// No hard violation, no panic, no early stop, every replay identical.
    pub fn passed(&self) -> bool {
        self.hard_violations == 0 && self.panics == 0 && self.errors == 0 && self.replay_mismatches == 0 && self.overrun_slots_shipped == 0
    }

    /// The lines after the summary (nothing that depends on wall time or the thread count).
    pub fn details(&self) -> String {
        let n = self.episodes.max(1) as f64;
        let mut o = String::from("faults by kind:            faults  episodes (share)    f32: worst slot  slots over budget\n");
        for kind in FaultKind::GOLDEN {
            let i = kind.index();
            let share = 100.0 * self.episodes_by_kind[i] as f64 / n;
            o.push_str(&format!(
                "  {:<20} {:>10} {:>9} ({share:>4.1} %) {:>17} {:>18}\n",
                kind.label(),
                self.faults_by_kind[i],
                self.episodes_by_kind[i],
                self.insn_max_by_kind_f32[i],
                self.overrun_slots_by_kind_f32[i]
            ));
        }
        o.push_str(&format!(
            "  {:<20} {:>10} {:>9} {:>8} {:>17} {:>18}\n",
            "(no fault)", "", "", "", self.insn_max_fault_free_f32, self.overrun_slots_fault_free_f32
        ));
        let w = &self.episodes_by_weights;
        o.push_str(&format!(
            "weights: random {}, extreme {}, trained {}; numeric: f32 {}, fixed {}; target draws refused: {}\n",
            w[0], w[1], w[2], self.episodes_by_mode[0], self.episodes_by_mode[1], self.target_redraws
        ));
        let i = &self.injected;
        o.push_str(&format!(
            "injected: telemetry stale or missing {} UAV-slots, jumps {} UAV-slots, CSI rows {}, actuator commands {}, encoder slots {}, bad blobs {}\n",
            i.telemetry_slots, i.telemetry_jumps, i.csi_rows, i.actuator_commands, i.encoder_slots, i.bad_blobs
        ));
        if self.released_episodes > 0 {
            o.push_str(&format!(
                "released on arrival before their leave slot: {} UAV-slots in {} episodes\n",
                self.released_uav_slots, self.released_episodes
            ));
        }
        o.push_str(&format!(
            "cost model, worst slot: f32 {} instructions (episode {}), Q16.16 {} (episode {}); f32 slots over the budget: {} in {} episodes; slots of a shipped numeric (f32 on f32 weights, Q16.16 on Q16.16) over it: {}\n",
            self.insn_max[0],
            self.insn_max_episode[0],
            self.insn_max[1],
            self.insn_max_episode[1],
            self.overrun_slots_f32,
            self.overrun_episodes_f32,
            self.overrun_slots_shipped
        ));
        o.push_str(&format!(
            "replayed from the seed: {} episodes, {} differed; stopped early: {}\n",
            self.replays, self.replay_mismatches, self.errors
        ));
        o
    }

    fn add_episode(&mut self, ep: &Episode, out: &EpisodeOutcome) {
        self.episodes += 1;
        self.faults += ep.schedule.len() as u32;
        self.responses += out.responses as u64;
        self.hard_violations += out.hard_violations as u64;
        self.panics += out.panic.is_some() as u32;
        self.errors += out.error.is_some() as u32;
        self.slots += out.slots as u64;
        self.target_redraws += ep.target_redraws as u64;
        let mut present = [false; FaultKind::COUNT];
        for f in &ep.schedule {
            self.faults_by_kind[f.kind.index()] += 1;
            present[f.kind.index()] = true;
        }
        for (n, p) in self.episodes_by_kind.iter_mut().zip(present) {
            *n += p as u32;
        }
        self.episodes_by_weights[ep.weights.index()] += 1;
        self.episodes_by_mode[(ep.mode == InferenceMode::Fixed) as usize] += 1;
        self.injected.add(&out.injected);
        self.released_uav_slots += out.released_uav_slots as u64;
        self.released_episodes += (out.released_uav_slots > 0) as u32;
        let mode = (ep.mode == InferenceMode::Fixed) as usize;
        self.note_worst_slot(mode, out.insn_max, ep.index);
        self.overrun_slots_shipped += out.overruns_shipped as u64;
        if mode == 0 {
            self.overrun_slots_f32 += out.overruns as u64;
            self.overrun_episodes_f32 += (out.overruns > 0) as u32;
            for i in (0..FaultKind::COUNT).filter(|i| present[*i]) {
                self.insn_max_by_kind_f32[i] = self.insn_max_by_kind_f32[i].max(out.insn_max);
                self.overrun_slots_by_kind_f32[i] += out.overruns as u64;
            }
            if ep.schedule.is_empty() {
                self.insn_max_fault_free_f32 = self.insn_max_fault_free_f32.max(out.insn_max);
                self.overrun_slots_fault_free_f32 += out.overruns as u64;
            }
        }
        if out.failed() {
            self.failures.push((ep.index, out.why()));
        }
    }

    fn add(&mut self, o: &CampaignReport) {
        self.episodes += o.episodes;
        self.faults += o.faults;
        self.responses += o.responses;
        self.hard_violations += o.hard_violations;
        self.panics += o.panics;
        self.errors += o.errors;
        self.slots += o.slots;
        self.replays += o.replays;
        self.replay_mismatches += o.replay_mismatches;
        self.target_redraws += o.target_redraws;
        for i in 0..FaultKind::COUNT {
            self.faults_by_kind[i] += o.faults_by_kind[i];
            self.episodes_by_kind[i] += o.episodes_by_kind[i];
            self.insn_max_by_kind_f32[i] = self.insn_max_by_kind_f32[i].max(o.insn_max_by_kind_f32[i]);
            self.overrun_slots_by_kind_f32[i] += o.overrun_slots_by_kind_f32[i];
        }
        self.insn_max_fault_free_f32 = self.insn_max_fault_free_f32.max(o.insn_max_fault_free_f32);
        self.overrun_slots_fault_free_f32 += o.overrun_slots_fault_free_f32;
        for i in 0..3 {
            self.episodes_by_weights[i] += o.episodes_by_weights[i];
        }
        for i in 0..2 {
            self.episodes_by_mode[i] += o.episodes_by_mode[i];
        }
        self.injected.add(&o.injected);
        self.released_uav_slots += o.released_uav_slots;
        self.released_episodes += o.released_episodes;
        for mode in 0..2 {
            self.note_worst_slot(mode, o.insn_max[mode], o.insn_max_episode[mode]);
        }
        self.overrun_slots_f32 += o.overrun_slots_f32;
        self.overrun_slots_shipped += o.overrun_slots_shipped;
        self.overrun_episodes_f32 += o.overrun_episodes_f32;
        self.failures.extend(o.failures.iter().cloned());
    }

    /// Keeps the most expensive slot, the lowest episode index among equals (the same for
    /// every job count).
    fn note_worst_slot(&mut self, mode: usize, insn: u64, episode: u32) {
        let (max, at) = (&mut self.insn_max[mode], &mut self.insn_max_episode[mode]);
        if insn > *max || (insn == *max && insn > 0 && episode < *at) {
            (*max, *at) = (insn, episode);
        }
    }
}

fn run_range(loaded: &Loaded<'_>, range: Range<u32>) -> CampaignReport {
    let c = loaded.pool.campaign;
    let mut report = CampaignReport::default();
    for index in range {
        let ep = c.episode(index);
        let out = run_episode(loaded, &ep, &ep.schedule);
        if c.replay_every > 0 && index % c.replay_every == 0 {
            report.replays += 1;
            // On a fresh pool: the replay loads its weights again, as a replay command does.
            if with_loaded(c, |fresh| run_episode(fresh, &ep, &ep.schedule)) != out {
                report.replay_mismatches += 1;
                report.failures.push((index, "the replay from its seed differed".into()));
            }
        }
        report.add_episode(&ep, &out);
    }
    report
}

/// Runs the campaign on `c.jobs` threads, each over a contiguous range of episodes; the
/// totals are added in episode order, so they do not depend on the thread count.
pub fn run(c: &Campaign) -> CampaignReport {
    let jobs = c.jobs.clamp(1, c.episodes.max(1) as usize) as u32;
    let chunk = c.episodes.div_ceil(jobs);
    let pool = Pool::new(c);
    let loaded = Loaded::new(&pool);
    let loaded = &loaded;
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..jobs)
            .map(|j| {
                let range = (j * chunk).min(c.episodes)..((j + 1) * chunk).min(c.episodes);
                scope.spawn(move || run_range(loaded, range))
            })
            .collect();
        let mut total = CampaignReport::default();
        for h in handles {
            match h.join() {
                Ok(r) => total.add(&r),
                // Episodes catch their panics; this is the campaign's own code.
                Err(_) => {
                    total.panics += 1;
                    total.failures.push((u32::MAX, "a campaign thread panicked outside an episode".into()));
                }
            }
        }
        total
    })
}

/// The smallest schedule found that still fails `ep`'s instance: faults dropped one at a time
/// while it fails, then each length and onset lowered (to 1 / 0, to half, by one) while it
/// fails, until nothing changes. Returns `ep`'s schedule if that does not fail.
pub fn shrink(loaded: &Loaded<'_>, ep: &Episode) -> Vec<ScheduledFault> {
    let fails = |s: &[ScheduledFault]| run_episode(loaded, ep, s).failed();
    let mut s = ep.schedule.clone();
    if !fails(&s) {
        return s;
    }
    loop {
        let mut changed = false;
        let mut i = 0;
        while i < s.len() {
            let mut t = s.clone();
            t.remove(i);
            if fails(&t) {
                s = t;
                changed = true;
            } else {
                i += 1;
            }
        }
        for i in 0..s.len() {
            let f = s[i];
            let k = f.kind.k();
            let ks = [1, k / 2, k.saturating_sub(1)].into_iter().filter(|&x| x >= 1 && x < k);
            let shorter = ks.map(|k| ScheduledFault { kind: f.kind.with_k(k), ..f });
            let o = f.onset_slot;
            let earlier = [0, o / 2, o.saturating_sub(1)].into_iter().filter(|&x| x < o).map(|o| ScheduledFault { onset_slot: o, ..f });
            for g in shorter.chain(earlier) {
                let mut t = s.clone();
                t[i] = g;
                if fails(&t) {
                    s = t;
                    changed = true;
                    break;
                }
            }
        }
        if !changed {
            return s;
        }
    }
}

/// The open findings of the campaigns (docs/campaigns.md), as the shrunk schedules show
/// them; a failure that shrinks to none of them is new.
pub const FINDINGS: [&str; 1] = [
    "F7: encoder offsets while the positioner disobeys three or more commands (F7: two or more offsets; F10: one, after slipped commands) outgrow the pose hypotheses",
];

/// Findings that are fixed (docs/campaigns.md): [`known_finding`] does not name them, so a
/// schedule of theirs that fails again fails CI as new.
pub const FIXED_FINDINGS: [&str; 9] = [
    "F1: a displaced fix passes the widened telemetry gate (fixed: the fix is disputed, the UAV hovers and the reckoned position stays a hypothesis, TelemetryStatus::Disputed)",
    "F2: an encoder offset from slot 0 (fixed: the state starts from the positioner's setpoint, ControllerState::with_pose_command)",
    "F3: an encoder offset while the positioner disobeys (fixed: every pose the surface may be at is a hypothesis, controller::pose_hypotheses)",
    "F4: a slipping positioner stops at a pose the pose shield never checked (fixed: the half-way pose is checked, ShieldReport::PATH_LIMITED)",
    "F5: after repeated slips the hedge's last resort was checked from neither pose (fixed: a reading the stuck or slipped pose explains is trusted, controller::pose_hypotheses)",
    "F6: two opposite jumps of one UAV in one slot cancelled to a fix off by float rounding (closed: the injector displaces a fix once)",
    "F8: a UAV's first fix after it joins was trusted alone, so a glitch there was taken as its position (fixed: a UAV that joins is gated against its nominal start)",
    "F9: an absent UAV's parked position, behind the surface, ruled out the true pose hypothesis under an encoder offset (fixed: an absent UAV stands at its join or leave point for the controller)",
    "F11: with no pose admissible from every hypothesis, the hedge's last resort moved the surface to a guess, behind which a UAV was (fixed: the last resort is a hold, SixDmaCommand::hold)",
];

/// Which of [`FINDINGS`] a shrunk failing schedule shows, if any.
pub fn known_finding(schedule: &[ScheduledFault]) -> Option<&'static str> {
    let offsets = schedule.iter().filter(|f| matches!(f.kind, FaultKind::EncoderOffset(_))).count();
    let disobeyed: usize =
        schedule.iter().filter(|f| matches!(f.kind, FaultKind::PoseStuck(_) | FaultKind::PoseSlip(_))).map(|f| f.kind.k()).sum();
    // F7 and F10 as found: one or more offsets while the positioner disobeys three or more
    // commands. The hypotheses track fewer (the fixed F3 schedules), more outgrow their caps.
    (offsets >= 1 && disobeyed >= 3).then_some(FINDINGS[0])
}

/// The arguments that replay episode `index` of the campaign of `seed` under `schedule`
/// (`cargo xtask sim` + these, plus `--weights DIR` if the campaign had trained weights).
pub fn replay_args(seed: u64, index: u32, schedule: &[ScheduledFault]) -> String {
    format!("--replay-campaign {seed}:{index} --fault-schedule '{}'", crate::faults::schedule_name(schedule))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_episode_follows_from_the_seed_and_its_index_alone() {
        let s = Scenario::paper_default();
        assert_eq!(Episode::draw(5, 17, false, &s), Episode::draw(5, 17, false, &s));
        assert_ne!(Episode::draw(5, 17, false, &s), Episode::draw(5, 18, false, &s));
        assert_ne!(Episode::draw(5, 17, false, &s), Episode::draw(6, 17, false, &s));
        for i in 0..200 {
            let ep = Episode::draw(1, i, true, &s);
            assert!(ep.scenario(&s).validate().is_ok());
            assert!(ep.schedule.len() <= FAULTS_MAX);
            let text = crate::faults::schedule_name(&ep.schedule);
            assert_eq!(crate::faults::parse_schedule(&text), Ok(ep.schedule.clone()), "{text}");
        }
    }
}
