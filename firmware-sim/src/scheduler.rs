//! The deterministic slot scheduler: a virtual clock releases one control slot per period;
//! each slot runs [`sixdma_core::sim::run_slot`] on the plant, is audited, priced by
//! the cost model against its deadline, and traced. Wall time is only *measured* (probes for
//! the latency table); nothing the controller decides depends on it, on threads, or on
//! hash-map order.

use std::time::Instant;

use sixdma_core::controller::{Controller, ControllerState, STAGES, SlotHooks, Stage, Tap};
use sixdma_core::env::{Env, EnvError};
use sixdma_core::scenario::Scenario;
use sixdma_core::sim::{RunSummary, SlotRecord, TraceWriter, run_slot, run_slot_safe_mode};

use crate::cost::{CostModel, SlotCost, Timing};
use crate::faults::{FaultKind, FaultPlan, InjectedCounts, ScheduledFault};

/// Slots (0-based, within every episode) where a test replaces values with NaN.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Faults {
    pub nan_observation_slots: Vec<usize>,
    pub nan_action_slots: Vec<usize>,
    pub nan_sixdma_observation_slots: Vec<usize>,
    pub nan_sixdma_action_slots: Vec<usize>,
}

impl Faults {
    pub fn is_empty(&self) -> bool {
        self.nan_observation_slots.is_empty()
            && self.nan_action_slots.is_empty()
            && self.nan_sixdma_observation_slots.is_empty()
            && self.nan_sixdma_action_slots.is_empty()
    }
}

/// Time-ordered per-stage wall-clock samples (nanoseconds).
#[derive(Clone, Debug, Default)]
pub struct WallSamples {
    /// Per [`Stage::index`], one sample per time the stage ran.
    pub ns: Vec<Vec<u64>>,
    /// Per slot, the controller stages (agents and shields) together.
    pub controller_ns_per_slot: Vec<u64>,
}

/// The host's hooks: fault injection and, optionally, wall-clock probes.
struct HostHooks<'f> {
    faults: &'f Faults,
    plan: &'f mut FaultPlan,
    probe: Option<(Vec<Option<Instant>>, &'f mut WallSamples)>,
}

fn poison(xs: &mut [f32]) {
    xs.iter_mut().for_each(|x| *x = f32::NAN);
}

impl SlotHooks for HostHooks<'_> {
    fn enter(&mut self, stage: Stage) {
        if let Some((started, _)) = &mut self.probe {
            started[stage.index()] = Some(Instant::now());
        }
    }
    fn exit(&mut self, stage: Stage) {
        if let Some((started, samples)) = &mut self.probe
            && let Some(t0) = started[stage.index()].take()
        {
            samples.ns[stage.index()].push(t0.elapsed().as_nanos() as u64);
        }
    }
    fn csi_measured(&mut self, _slot: usize) -> bool {
        self.plan.csi_measured()
    }
    fn tap(&mut self, slot: usize, mut tap: Tap<'_>) {
        self.plan.tap(slot, &mut tap);
        let f = self.faults;
        match tap {
            Tap::SixDmaObservation(o) if f.nan_sixdma_observation_slots.contains(&slot) => poison(o),
            Tap::SixDmaAction(a) if f.nan_sixdma_action_slots.contains(&slot) => poison(a),
            Tap::Observation(o) if f.nan_observation_slots.contains(&slot) => {
                poison(o.uav.as_flattened_mut());
                poison(&mut o.beam);
            }
            Tap::Layer2Action(a) if f.nan_action_slots.contains(&slot) => {
                poison(a.uav.as_flattened_mut());
                poison(&mut a.beam);
            }
            _ => {}
        }
    }
}

/// What a run is.
#[derive(Clone, Debug)]
pub struct SimConfig {
    pub scenario: Scenario,
    /// Episode `e` resets the plant with seed `seed + e`.
    pub seed: u64,
    pub episodes: u32,
    pub timing: Timing,
    pub cost: CostModel,
    pub faults: Faults,
    /// Faults injected by seed ([`crate::faults`]); `BadBlob` is applied at the load
    /// ([`crate::run_with_faults`]).
    pub fault_kinds: Vec<FaultKind>,
    /// Where the faults land: with each episode's plant seed, it fixes every injection.
    pub fault_seed: u64,
    /// Faults at explicit slots, in every episode, besides `fault_kinds` (the campaigns'
    /// schedules, `crate::campaign`); a `bad-blob` one is applied at the load.
    pub fault_schedule: Vec<ScheduledFault>,
    /// Probe wall time per stage (the latency table); off for bit-exact-only runs.
    pub measure_latency: bool,
    /// Keep the text trace of every episode.
    pub keep_trace: bool,
}

impl SimConfig {
    pub fn new(seed: u64) -> Self {
        Self {
            scenario: Scenario::paper_default(),
            seed,
            episodes: 1,
            timing: Timing::default(),
            cost: CostModel::CORTEX_M4F,
            faults: Faults::default(),
            fault_kinds: Vec::new(),
            fault_seed: 0,
            fault_schedule: Vec::new(),
            measure_latency: false,
            keep_trace: true,
        }
    }
}

/// The budget check of every slot against the virtual clock.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BudgetReport {
    pub budget_us: f64,
    pub slots: u32,
    /// Slots whose priced controller time exceeded the budget: none for the f32 pass on f32
    /// weights, whose allowance keeps every slot within it by construction (a campaign asserts
    /// it).
    pub overruns: u32,
    pub controller_insn_max: u64,
    pub controller_insn_total: u64,
    /// (episode, slot) of the most expensive slot.
    pub worst_slot: (u32, u32),
    /// Virtual time at which the last slot's controller work completed.
    pub clock_us_end: u64,
}

impl BudgetReport {
    /// Counts slot `slot` of `episode`, priced at `insn` controller instructions.
    pub fn record(&mut self, timing: &Timing, episode: u32, slot: u32, insn: u64) {
        self.slots += 1;
        self.controller_insn_total += insn;
        if insn > self.controller_insn_max {
            self.controller_insn_max = insn;
            self.worst_slot = (episode, slot);
        }
        if timing.insn_to_us(insn) > self.budget_us {
            self.overruns += 1;
        }
    }

    pub fn controller_insn_mean(&self) -> f64 {
        if self.slots == 0 { 0.0 } else { self.controller_insn_total as f64 / self.slots as f64 }
    }
}

/// Why a run stopped early.
#[derive(Debug)]
pub enum SimError {
    Scenario(sixdma_core::scenario::ScenarioError),
    /// The controller cannot play the scenario's mission (`Controller::mission`).
    Mission(sixdma_core::controller::MissionError),
    Env(EnvError),
}

impl std::fmt::Display for SimError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SimError::Scenario(e) => write!(f, "invalid scenario: {}: {}", e.key, e.reason),
            SimError::Mission(e) => write!(f, "the controller cannot play this scenario: {e}"),
            SimError::Env(e) => write!(f, "plant refused a step: {e:?}"),
        }
    }
}

impl std::error::Error for SimError {}

/// Everything a run produced.
#[derive(Clone, Debug)]
pub struct RunResult {
    pub summary: RunSummary,
    /// The environment's own counters, summed over episodes (cross-check of the audit).
    pub env_hard_violations: u32,
    pub env_destination_misses: u32,
    /// UAV-slots in which a UAV released on arrival had left before its window's end.
    pub released_uav_slots: u32,
    pub budget: BudgetReport,
    /// Priced instructions of every slot: (episode, cost).
    pub slot_costs: Vec<(u32, SlotCost)>,
    /// Text trace of every episode (each header … end), when kept.
    pub trace: Option<String>,
    /// FNV-1a 64 of each episode's trace text before its end line (the hash the end line carries).
    pub episode_hashes: Vec<u64>,
    pub wall: Option<WallSamples>,
    /// Faults injected over the run.
    pub injected: InjectedCounts,
    /// The run was in safe mode: why the blobs were refused.
    pub safe_mode: Option<String>,
}

/// Runs `config.episodes` episodes of the controller on the plant.
pub fn run(ctrl: &Controller<'_>, config: &SimConfig) -> Result<RunResult, SimError> {
    run_with(Some(ctrl), config)
}

/// [`run`] in safe mode: the blobs were refused (`why`), no actors; the compute budget is
/// not priced (no agent runs).
pub fn run_safe_mode(config: &SimConfig, why: &str) -> Result<RunResult, SimError> {
    let mut r = run_with(None, config)?;
    r.safe_mode = Some(why.to_string());
    r.injected.bad_blobs = 1;
    Ok(r)
}

fn run_with(ctrl: Option<&Controller<'_>>, config: &SimConfig) -> Result<RunResult, SimError> {
    // The controller's allowance is the budget this run prices against.
    let budgeted = ctrl.map(|c| c.with_slot_budget_insn(config.timing.budget_insn()));
    let ctrl = budgeted.as_ref();
    // Safe mode keeps the rest pose whatever the scheme: FPA names that.
    let scheme = ctrl.map(|c| c.scheme()).unwrap_or(sixdma_core::blob::Scheme::Fpa);
    // A site controller plays a scenario without stations with its blobs' own.
    let scenario = match ctrl {
        Some(c) => c.mission(&config.scenario).map_err(SimError::Mission)?,
        None => config.scenario,
    };
    let mut env = Env::new(scenario, scheme).map_err(SimError::Scenario)?;
    let mut injected = InjectedCounts::default();
    let mut total = RunSummary::default();
    let mut budget = BudgetReport { budget_us: config.timing.budget_us(), ..BudgetReport::default() };
    let mut wall = WallSamples { ns: vec![Vec::new(); STAGES], controller_ns_per_slot: Vec::new() };
    let mut slot_costs = Vec::new();
    let mut trace = config.keep_trace.then(String::new);
    let mut episode_hashes = Vec::new();
    let (mut env_hard, mut env_misses, mut released_uav_slots) = (0, 0, 0u32);
    // The virtual clock: slot n of the run is released at n · period.
    let period_us = config.timing.period_us.round() as u64;
    let mut release_us = 0u64;
    for episode in 0..config.episodes {
        let seed = config.seed.wrapping_add(episode as u64);
        env.reset(seed);
        let mut writer = TraceWriter::new(String::new());
        // Writing to a String cannot fail.
        let _ = match ctrl {
            Some(c) => writer.header(c, seed),
            None => writer.header_safe_mode(seed),
        };
        let mut summary = RunSummary::default();
        let mut state = ControllerState::at_rest(&scenario);
        // The mission's pose plan, as the firmware makes it at boot.
        if let Some(c) = ctrl {
            state.plan_mission(&scenario, c);
        }
        let mut plan = FaultPlan::new(&config.fault_kinds, config.fault_seed, seed, &scenario);
        plan.extend(&config.fault_schedule, &scenario);
        while !env.done() {
            released_uav_slots += (env.scenario().active_at(env.slot()).bits() & !env.active().bits()).count_ones();
            let before: Vec<usize> = wall.ns.iter().map(Vec::len).collect();
            let mut hooks = HostHooks {
                faults: &config.faults,
                plan: &mut plan,
                probe: config.measure_latency.then(|| (vec![None; STAGES], &mut wall)),
            };
            let rec: SlotRecord = match ctrl {
                Some(c) => run_slot(c, &mut state, &mut env, &mut hooks),
                None => run_slot_safe_mode(&mut state, &mut env, &mut hooks),
            }
            .map_err(SimError::Env)?;
            plan.end_slot();
            if config.measure_latency {
                // A stage entered twice in the slot (the pose shield, before and after the
                // 6DMA actor) is one sample, as the firmware's stage ticks add up.
                for (ns, b) in wall.ns.iter_mut().zip(&before) {
                    if ns.len() > b + 1 {
                        let sum = ns.drain(*b..).sum();
                        ns.push(sum);
                    }
                }
                let slot_ns = Stage::all()
                    .iter()
                    .filter(|s| s.is_controller())
                    .map(|s| wall.ns[s.index()][before[s.index()]..].iter().sum::<u64>())
                    .sum();
                wall.controller_ns_per_slot.push(slot_ns);
            }
            summary.record(&rec);
            let _ = writer.slot(&rec);
            let cost = match ctrl {
                Some(c) => sixdma_core::sim::price_slot(&config.cost, &rec, c.mode(), &c.storage(), c.beam_head(), c.uav_layout()),
                None => sixdma_core::sim::price_safe_mode(&config.cost, &rec),
            };
            let insn = cost.controller_insn();
            budget.record(&config.timing, episode, rec.slot, insn);
            budget.clock_us_end = release_us + config.timing.insn_to_us_ceil(insn);
            release_us += period_us;
            slot_costs.push((episode, cost));
        }
        injected.add(&plan.injected);
        summary.finish_episode(&env);
        // The hash the end line carries: of everything before it.
        episode_hashes.push(writer.hash());
        let _ = writer.end(&summary);
        env_hard += env.metrics().hard_violations();
        env_misses += env.metrics().destination_misses;
        if let Some(t) = &mut trace {
            t.push_str(&writer.into_inner());
        }
        total.add(&summary);
    }
    Ok(RunResult {
        summary: total,
        env_hard_violations: env_hard,
        env_destination_misses: env_misses,
        released_uav_slots,
        budget,
        slot_costs,
        trace,
        episode_hashes,
        wall: config.measure_latency.then_some(wall),
        injected,
        safe_mode: None,
    })
}

/// The first difference between two traces: line number, field and both values.
pub fn first_difference(expected: &str, actual: &str) -> Option<String> {
    let mut e_lines = expected.lines();
    let mut a_lines = actual.lines();
    for line_no in 1.. {
        match (e_lines.next(), a_lines.next()) {
            (None, None) => return None,
            (Some(e), None) => return Some(format!("line {line_no}: missing (expected `{}`…)", prefix(e))),
            (None, Some(a)) => return Some(format!("line {line_no}: extra line `{}`…", prefix(a))),
            (Some(e), Some(a)) if e == a => {}
            (Some(e), Some(a)) => {
                let slot = e.split(' ').next().unwrap_or("");
                for (fe, fa) in e.split(' ').zip(a.split(' ')) {
                    if fe != fa {
                        let key = fe.split('=').next().unwrap_or(fe);
                        return Some(format!("line {line_no} ({slot}), field `{key}`: expected `{fe}`, got `{fa}`"));
                    }
                }
                return Some(format!("line {line_no} ({slot}): different number of fields"));
            }
        }
    }
    None
}

fn prefix(s: &str) -> &str {
    s.get(..s.len().min(60)).unwrap_or(s)
}
