//! The job list of `sixdma figures`: the grid points, the training methods, the jobs and
//! their ids, and the [`Plan`] a configuration needs (`DIR/jobs.txt`, `DIR/jobs.deps`,
//! `DIR/plan.json`). A job id encodes everything that decides its result beside the base
//! scenario, which `DIR/plan.json` holds: one output folder per scenario.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sixdma_core::blob::Scheme;
use sixdma_core::scenario::Scenario;

use crate::learn::hdrl::{BeamHeadArg, TrainConfig, parse_scheme, scheme_name, write_atomic};
use crate::learn::teacher::TeacherConfig;
use crate::reference::baselines::Policy;
use crate::scenario::file::{DEFAULT_TOML, ScenarioFile};
use crate::slot::state::PatternJson;

/// First evaluation seed (training uses `1 000 003·seed + e`, far below it).
pub const EVAL_SEED: u64 = 1_000_000;
/// The five schemes of Section V, in the paper's order.
pub const SCHEMES: [Scheme; 5] = Scheme::ALL;
/// The schemes with their own optimiser ceiling: `td3` has the proposed scheme's freedom (it
/// differs only in how it learns), so its ceiling is the proposed one's.
pub const CEILING_SCHEMES: [Scheme; 4] = [Scheme::Proposed, Scheme::RotationOnly, Scheme::CircularOnly, Scheme::Fpa];
/// Error levels of the imperfect-information sweep: (CSI NMSE dB, position σ m), perfect first.
pub const ERROR_LEVELS: [(Option<f32>, f32); 5] =
    [(None, 0.0), (Some(-20.0), 0.5), (Some(-15.0), 1.0), (Some(-10.0), 2.0), (Some(-5.0), 5.0)];
/// Seed of the imperfect-information noise.
pub const ERROR_SEED: u64 = 7;
/// Held-out draws of the base scenario's distribution (issue 22's 100, from its seed), and
/// the quick plan's.
pub const DRAWS: u32 = 100;
pub const DRAWS_QUICK: u32 = 2;
pub const DRAW_SEED: u64 = 7_000_000;

fn parse_policy(s: &str) -> Option<Policy> {
    Policy::ALL.into_iter().find(|p| p.name() == s)
}

/// The scheme whose optimiser bounds `scheme` (see [`CEILING_SCHEMES`]).
pub fn ceiling_scheme(scheme: Scheme) -> Scheme {
    if scheme == Scheme::Td3 { Scheme::Proposed } else { scheme }
}

/// Element pattern of the surface's antennas.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, PartialOrd, Ord)]
pub enum Pattern {
    #[serde(rename = "iso")]
    Isotropic,
    #[serde(rename = "3gpp")]
    ThreeGpp,
}

impl Pattern {
    pub fn tag(self) -> &'static str {
        match self {
            Pattern::Isotropic => "iso",
            Pattern::ThreeGpp => "3gpp",
        }
    }
    pub(super) fn parse(s: &str) -> Option<Self> {
        [Pattern::Isotropic, Pattern::ThreeGpp].into_iter().find(|p| p.tag() == s)
    }
    /// The other pattern (the element-pattern comparison's second point).
    pub fn other(self) -> Self {
        match self {
            Pattern::Isotropic => Pattern::ThreeGpp,
            Pattern::ThreeGpp => Pattern::Isotropic,
        }
    }
}

/// One scenario variant: the plan's base scenario with P_max, T_r and the element pattern set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, PartialOrd, Ord)]
pub struct GridPoint {
    pub p_max_mw: u32,
    pub t_r_slots: u32,
    pub pattern: Pattern,
}

/// The shipped default scenario's point: P_max = 40 mW, T_r = 10, isotropic elements.
pub const DEFAULT_POINT: GridPoint = GridPoint { p_max_mw: 40, t_r_slots: 10, pattern: Pattern::Isotropic };

impl GridPoint {
    pub fn tag(&self) -> String {
        format!("p{}-tr{}-{}", self.p_max_mw, self.t_r_slots, self.pattern.tag())
    }

    fn parse(p: &str, tr: &str, pat: &str) -> Option<Self> {
        Some(Self {
            p_max_mw: p.strip_prefix('p')?.parse().ok()?,
            t_r_slots: tr.strip_prefix("tr")?.parse().ok()?,
            pattern: Pattern::parse(pat)?,
        })
    }

    /// The point a base scenario is at (P_max must be a whole number of mW).
    pub fn of(base: &ScenarioFile) -> Result<Self, String> {
        let p = base.radio.tx_power_mw_max;
        if !(p.is_finite() && p >= 1.0 && p.fract() == 0.0 && p <= u32::MAX as f64) {
            return Err(format!("figures need a whole number of mW for radio.tx_power_mw_max (got {p})"));
        }
        Ok(Self {
            p_max_mw: p as u32,
            t_r_slots: base.time.sixdma_period_slots as u32,
            pattern: match base.radio.element_pattern {
                PatternJson::Isotropic => Pattern::Isotropic,
                PatternJson::ThreeGpp => Pattern::ThreeGpp,
            },
        })
    }

    /// The scenario file of this point: `base` (TOML) with three keys overridden.
    pub fn scenario_file(&self, base: &str) -> Result<ScenarioFile, String> {
        let mut f = ScenarioFile::parse(base)?;
        // A grid point is a fixed instance: its P_max may lie outside a site's range.
        f.distribution = None;
        f.radio.tx_power_mw_max = self.p_max_mw as f64;
        f.time.sixdma_period_slots = self.t_r_slots as usize;
        f.radio.element_pattern = match self.pattern {
            Pattern::Isotropic => PatternJson::Isotropic,
            Pattern::ThreeGpp => PatternJson::ThreeGpp,
        };
        f.to_scenario().map_err(|e| format!("grid point {}: {e}", self.tag()))?;
        Ok(f)
    }

    pub fn scenario_toml(&self, base: &str) -> Result<String, String> {
        toml::to_string(&self.scenario_file(base)?).map_err(|e| format!("grid point {}: cannot write TOML: {e}", self.tag()))
    }

    pub fn scenario(&self, base: &str) -> Result<Scenario, String> {
        self.scenario_file(base)?.to_scenario()
    }
}

/// How a learned point is trained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Method {
    /// This project's default (`sixdma train`): a teacher phase of DAgger rounds from the
    /// optimiser with the structured beam head, no reward episodes. `episodes` per round and
    /// `fit_steps` (also the polish steps) are the defaults (10, 3000) unless the id says so.
    Teacher { rounds: u32, episodes: u32, fit_steps: u32 },
    /// Algorithm 1 of the paper: `episodes` episodes of learning from rewards, with this
    /// project's two reward-side departures (the beam agent ascends r_beam, the UAV rewards are
    /// shaped; docs/training.md) and the paper's direct beam head.
    Reward { episodes: u64 },
}

impl Method {
    /// A teacher phase of `rounds` rounds at the default round size.
    pub const fn teacher(rounds: u32) -> Self {
        Method::Teacher { rounds, episodes: TeacherConfig::DEFAULT.episodes_per_round, fit_steps: TeacherConfig::DEFAULT.fit_steps }
    }

    /// `t6` (default round size), `t1.2.50` (rounds.episodes.fit_steps), `e100`.
    pub fn tag(&self) -> String {
        match *self {
            Method::Teacher { rounds, .. } if *self == Method::teacher(rounds) => format!("t{rounds}"),
            Method::Teacher { rounds, episodes, fit_steps } => format!("t{rounds}.{episodes}.{fit_steps}"),
            Method::Reward { episodes } => format!("e{episodes}"),
        }
    }

    fn parse(s: &str) -> Option<Self> {
        if let Some(e) = s.strip_prefix('e') {
            return Some(Method::Reward { episodes: e.parse().ok()? });
        }
        let t = s.strip_prefix('t')?;
        let parts: Vec<&str> = t.split('.').collect();
        match parts.as_slice() {
            [r] => Some(Method::teacher(r.parse().ok()?)),
            [r, e, f] => Some(Method::Teacher { rounds: r.parse().ok()?, episodes: e.parse().ok()?, fit_steps: f.parse().ok()? }),
            _ => None,
        }
    }

    /// `teacher` or `reward` (the `method` column of the CSVs).
    pub fn kind(&self) -> &'static str {
        match self {
            Method::Teacher { .. } => "teacher",
            Method::Reward { .. } => "reward",
        }
    }

    /// The training configuration of this method.
    pub fn config(&self, scheme: Scheme, seed: u64, scenario_toml: String) -> TrainConfig {
        match *self {
            Method::Reward { episodes } => TrainConfig::paper(scheme, episodes, seed, scenario_toml),
            Method::Teacher { rounds, episodes, fit_steps } => {
                // What `sixdma train` resolves with its defaults and --teacher-rounds.
                let mut cfg = TrainConfig::paper(scheme, 0, seed, scenario_toml);
                cfg.teacher =
                    TeacherConfig { rounds, episodes_per_round: episodes, fit_steps, polish_steps: fit_steps, ..TeacherConfig::DEFAULT };
                cfg.beam_head = BeamHeadArg::Structured;
                cfg
            }
        }
    }
}

/// One unit of work.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Job {
    /// Train a scheme at a grid point, export, evaluate through the core.
    Train { scheme: Scheme, point: GridPoint, seed: u64, method: Method },
    /// A non-learning policy at a grid point under a scheme's 6DMA freedom (the heuristic
    /// always with the proposed scheme's).
    Baseline { policy: Policy, scheme: Scheme, point: GridPoint },
    /// Table III: per-agent forward latency of the proposed default run's actors.
    Latency { method: Method, repeats: u32 },
    /// The proposed default run's (and the optimiser's) flight, slot by slot.
    Trajectory { method: Method },
    /// The proposed default run, the heuristic and the optimiser on noisy CSI and positions
    /// ([`ERROR_LEVELS`]).
    Errors { method: Method },
    /// The site controller (issue 22), what `cargo xtask train` trains: the proposed scheme
    /// over the base scenario's `[distribution]` ([`site_config`]), training seed 0. Only in
    /// plans whose base scenario has one.
    Site { method: Method },
    /// Figs. 8–9's one-controller line (issue 22): one set of blobs evaluated at every P_max
    /// point beside that point's own run: the site controller's (`site`), else the proposed
    /// default run's, trained at the base point only.
    OneController { method: Method, site: bool },
    /// The site controller (`site`), else the proposed default run, on `draws` held-out draws
    /// of the base scenario's distribution, each beside its own optimiser (`sixdma eval
    /// --draws`): the histogram of the fractions. Only in plans whose base scenario has a
    /// `[distribution]`.
    Draws { method: Method, draws: u32, site: bool },
}

/// `site-` in the id of a job on the site controller's blobs.
fn site_tag(site: bool) -> &'static str {
    if site { "site-" } else { "" }
}

impl Job {
    pub fn id(&self) -> String {
        match self {
            Job::Train { scheme, point, seed, method } => format!("{}-{}-s{seed}-{}", scheme_name(*scheme), point.tag(), method.tag()),
            Job::Baseline { policy, scheme: Scheme::Proposed, point } => format!("{}-{}", policy.name(), point.tag()),
            Job::Baseline { policy, scheme, point } => format!("{}-{}-{}", policy.name(), scheme_name(*scheme), point.tag()),
            Job::Latency { method, repeats } => format!("latency-{}-r{repeats}", method.tag()),
            Job::Trajectory { method } => format!("trajectory-{}", method.tag()),
            Job::Errors { method } => format!("errors-{}", method.tag()),
            Job::Site { method } => format!("site-{}", method.tag()),
            Job::OneController { method, site } => format!("onectl-{}{}", site_tag(*site), method.tag()),
            Job::Draws { method, draws, site } => format!("draws-{}{}-n{draws}", site_tag(*site), method.tag()),
        }
    }

    /// Parses an id written by [`Job::id`] (and only those: the round trip must match).
    pub fn parse(id: &str) -> Result<Job, String> {
        let bad = || {
            format!(
                "`{id}` is not a figures job id (e.g. proposed-p40-tr10-iso-s0-t6, proposed-p40-tr10-iso-s0-e100, optimizer-p40-tr10-iso, optimizer-fpa-p40-tr10-iso, latency-t6-r20000, trajectory-t6, errors-t6, onectl-t6, site-t28.20.3000, onectl-site-t28.20.3000, draws-t6-n100, draws-site-t28.20.3000-n100)"
            )
        };
        let parts: Vec<&str> = id.split('-').collect();
        let num = |s: &str, prefix: &str| s.strip_prefix(prefix).and_then(|v| v.parse::<u64>().ok());
        let method = |s: &str| Method::parse(s).ok_or_else(bad);
        let draw_count = |n: &str| num(n, "n").and_then(|n| u32::try_from(n).ok()).filter(|n| *n > 0).ok_or_else(bad);
        let job = match parts.as_slice() {
            ["latency", m, r] => {
                Job::Latency { method: method(m)?, repeats: num(r, "r").and_then(|r| u32::try_from(r).ok()).ok_or_else(bad)? }
            }
            ["trajectory", m] => Job::Trajectory { method: method(m)? },
            ["errors", m] => Job::Errors { method: method(m)? },
            ["site", m] => Job::Site { method: method(m)? },
            ["onectl", m] => Job::OneController { method: method(m)?, site: false },
            ["onectl", "site", m] => Job::OneController { method: method(m)?, site: true },
            ["draws", m, n] => Job::Draws { method: method(m)?, draws: draw_count(n)?, site: false },
            ["draws", "site", m, n] => Job::Draws { method: method(m)?, draws: draw_count(n)?, site: true },
            [policy, scheme @ .., p, tr, pat] if parse_policy(policy).is_some() => Job::Baseline {
                policy: parse_policy(policy).ok_or_else(bad)?,
                scheme: if scheme.is_empty() { Scheme::Proposed } else { parse_scheme(&scheme.join("-")).map_err(|_| bad())? },
                point: GridPoint::parse(p, tr, pat).ok_or_else(bad)?,
            },
            [scheme @ .., p, tr, pat, s, m] if !scheme.is_empty() => Job::Train {
                scheme: parse_scheme(&scheme.join("-")).map_err(|_| bad())?,
                point: GridPoint::parse(p, tr, pat).ok_or_else(bad)?,
                seed: num(s, "s").ok_or_else(bad)?,
                method: method(m)?,
            },
            _ => return Err(bad()),
        };
        if job.id() != id {
            return Err(bad());
        }
        Ok(job)
    }

    /// Jobs whose outputs this one reads (`default`: the plan's base point).
    pub fn depends_on(&self, default: GridPoint) -> Vec<Job> {
        match self {
            Job::Latency { method, .. } | Job::Trajectory { method } | Job::Errors { method } => vec![proposed_default(default, *method)],
            Job::OneController { method, site } | Job::Draws { method, site, .. } => vec![blobs_of(default, *method, *site)],
            _ => Vec::new(),
        }
    }

    /// Wall-clock measurements: a scheduler should run these alone.
    pub fn exclusive(&self) -> bool {
        matches!(self, Job::Latency { .. })
    }
}

/// The proposed scheme at the default point, training seed 0: Table III and the trajectory.
pub fn proposed_default(point: GridPoint, method: Method) -> Job {
    Job::Train { scheme: Scheme::Proposed, point, seed: 0, method }
}

/// The training job whose blobs a one-controller or draws job evaluates.
pub(super) fn blobs_of(default: GridPoint, method: Method, site: bool) -> Job {
    if site { Job::Site { method } } else { proposed_default(default, method) }
}

/// The site controller's teacher in the full plan: the main job's (`cargo xtask train`: 28
/// rounds of 20 episodes, 3000 fit and polish steps), so the figures show the controller
/// that ships.
pub const SITE_TEACHER: Method = Method::Teacher {
    rounds: TeacherConfig::DEFAULT.rounds,
    episodes: crate::learn::hdrl::MAIN_JOB_TEACHER_EPISODES,
    fit_steps: TeacherConfig::DEFAULT.fit_steps,
};

/// The main job's training configuration (`sixdma train --main-job`,
/// [`TrainConfig::with_main_job_inputs`]) with `method`'s teacher, on `site_toml` (a scenario
/// with a `[distribution]`).
pub fn site_config(method: Method, seed: u64, site_toml: String) -> TrainConfig {
    method.config(Scheme::Proposed, seed, site_toml).with_main_job_inputs()
}

/// The scenario a plan reproduces.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BaseScenario {
    /// How the command line named it (`--scenario FILE`), for RESULTS.md.
    pub file: String,
    /// Its TOML text, so an output folder is self-contained.
    pub toml: String,
}

/// What a reproduction is configured by; saved as `DIR/plan.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanConfig {
    pub quick: bool,
    /// Episodes of every reward-learning run (the paper's line; the paper: 1000).
    pub episodes: u64,
    /// The default method's teacher: DAgger rounds, episodes per round, fit steps.
    pub teacher: Method,
    /// Training seeds at the default point (the sweeps use seed 0).
    pub seeds: u64,
    /// Evaluation episodes per point (the paper: 20 executions).
    pub eval_episodes: u32,
    pub p_max_grid_mw: Vec<u32>,
    pub t_r_grid_slots: Vec<u32>,
    /// Timed forward passes per agent and numeric mode.
    pub latency_repeats: u32,
    /// The base scenario; None = the shipped `scenarios/default.toml`.
    pub scenario: Option<BaseScenario>,
}

impl PlanConfig {
    /// The reduced reproduction: the paper's grids, a 6-round teacher (the main job runs 20),
    /// 100 reward episodes for the paper's line (the paper: 1000).
    pub fn full() -> Self {
        Self {
            quick: false,
            episodes: 100,
            teacher: Method::teacher(6),
            seeds: 3,
            eval_episodes: 20,
            p_max_grid_mw: vec![10, 20, 30, 40, 50],
            t_r_grid_slots: vec![5, 10, 15, 20, 30],
            latency_repeats: 20_000,
            scenario: None,
        }
    }

    /// Exercises every code path in minutes: 6 reward episodes (layer-2 updates start in
    /// episode 5, once the buffer holds a 256-transition batch), a one-round teacher of one
    /// episode and 50 fit steps, 2 seeds, two points per sweep.
    pub fn quick() -> Self {
        Self {
            quick: true,
            episodes: 6,
            teacher: Method::Teacher { rounds: 1, episodes: 1, fit_steps: 50 },
            seeds: 2,
            eval_episodes: 2,
            p_max_grid_mw: vec![10, 40],
            t_r_grid_slots: vec![5, 10],
            latency_repeats: 2_000,
            scenario: None,
        }
    }

    /// The site controller's teacher: the main job's ([`SITE_TEACHER`]), the quick plan's own
    /// teacher in a quick plan.
    pub fn site_teacher(&self) -> Method {
        if self.quick { self.teacher } else { SITE_TEACHER }
    }

    /// The base scenario's TOML text.
    pub fn base_toml(&self) -> &str {
        self.scenario.as_ref().map_or(DEFAULT_TOML, |s| s.toml.as_str())
    }

    /// The point the base scenario is at (the convergence runs, Table III, the trajectory).
    pub fn default_point(&self) -> Result<GridPoint, String> {
        GridPoint::of(&ScenarioFile::parse(self.base_toml())?)
    }

    /// The point with the other element pattern (the element-pattern comparison).
    pub fn pattern_point(&self) -> Result<GridPoint, String> {
        let d = self.default_point()?;
        Ok(GridPoint { pattern: d.pattern.other(), ..d })
    }

    /// The P_max sweep's points (at the base T_r).
    pub fn p_points(&self) -> Result<Vec<GridPoint>, String> {
        let d = self.default_point()?;
        Ok(self.p_max_grid_mw.iter().map(|&p| GridPoint { p_max_mw: p, ..d }).collect())
    }

    /// The T_r sweep's points (at the base P_max).
    pub fn t_points(&self) -> Result<Vec<GridPoint>, String> {
        let d = self.default_point()?;
        Ok(self.t_r_grid_slots.iter().map(|&t| GridPoint { t_r_slots: t, ..d }).collect())
    }

    /// The sweep points (the default point once), then the other-pattern point.
    pub fn points(&self) -> Result<Vec<GridPoint>, String> {
        let mut out: Vec<GridPoint> = vec![self.default_point()?];
        for p in self.p_points()?.into_iter().chain(self.t_points()?).chain([self.pattern_point()?]) {
            if !out.contains(&p) {
                out.push(p);
            }
        }
        Ok(out)
    }

    pub fn validate(&self) -> Result<(), String> {
        if self.episodes == 0 || self.seeds == 0 || self.eval_episodes == 0 || self.latency_repeats == 0 {
            return Err("episodes, seeds, eval episodes and latency repeats must be at least 1".into());
        }
        if !matches!(self.teacher, Method::Teacher { rounds, episodes, fit_steps } if rounds > 0 && episodes > 0 && fit_steps > 0) {
            return Err("the teacher needs at least one round, one episode per round and one fit step".into());
        }
        let d = self.default_point()?;
        if !self.p_max_grid_mw.contains(&d.p_max_mw) || !self.t_r_grid_slots.contains(&d.t_r_slots) {
            return Err(format!("the grids must contain the scenario's own point (P_max {} mW, T_r {})", d.p_max_mw, d.t_r_slots));
        }
        for p in self.points()? {
            p.scenario(self.base_toml())?;
        }
        Ok(())
    }
}

/// The jobs of a configuration, dependencies before dependants.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub config: PlanConfig,
    pub jobs: Vec<String>,
}

impl Plan {
    pub fn new(config: PlanConfig) -> Result<Self, String> {
        config.validate()?;
        let (teacher, reward) = (config.teacher, Method::Reward { episodes: config.episodes });
        let default = config.default_point()?;
        let mut jobs = vec![proposed_default(default, teacher)];
        let mut add = |j: Job| {
            if !jobs.contains(&j) {
                jobs.push(j);
            }
        };
        // Cheap baselines first, so a partial run already shows the references: the heuristic,
        // and the optimiser under every scheme (each scheme's ceiling).
        for point in config.points()? {
            add(Job::Baseline { policy: Policy::Heuristic, scheme: Scheme::Proposed, point });
            for scheme in CEILING_SCHEMES {
                add(Job::Baseline { policy: Policy::Optimizer, scheme, point });
            }
        }
        add(Job::Trajectory { method: teacher });
        add(Job::Errors { method: teacher });
        // Issue 22: where the base scenario is a site, Figs. 8–9's one-controller line and the
        // held-out draws are the site controller's; else the default point's run across P_max.
        if ScenarioFile::parse(config.base_toml())?.distribution.is_some() {
            let site = config.site_teacher();
            add(Job::Site { method: site });
            add(Job::OneController { method: site, site: true });
            add(Job::Draws { method: site, draws: if config.quick { DRAWS_QUICK } else { DRAWS }, site: true });
        } else {
            add(Job::OneController { method: teacher, site: false });
        }
        // The default method: every scheme at every sweep point, the rotation-only scheme at the
        // other pattern, more seeds at the default point.
        let pattern = config.pattern_point()?;
        for point in config.points()? {
            let schemes: &[Scheme] = if point == pattern { &[Scheme::RotationOnly] } else { &SCHEMES };
            for &scheme in schemes {
                add(Job::Train { scheme, point, seed: 0, method: teacher });
            }
        }
        for seed in 1..config.seeds {
            add(Job::Train { scheme: Scheme::Proposed, point: default, seed, method: teacher });
        }
        // The paper's method, the proposed scheme, beside it: the P_max sweep (Figs. 8, 9), and
        // every seed at the default point (Figs. 5–7). Not the T_r sweep, to keep the reduced
        // reproduction short (it learns little at 100 episodes); Fig. 10 keeps its default point.
        for point in config.p_points()? {
            add(Job::Train { scheme: Scheme::Proposed, point, seed: 0, method: reward });
        }
        for seed in 1..config.seeds {
            add(Job::Train { scheme: Scheme::Proposed, point: default, seed, method: reward });
        }
        add(Job::Latency { method: teacher, repeats: config.latency_repeats });
        Ok(Self { config, jobs: jobs.iter().map(Job::id).collect() })
    }

    pub fn parsed(&self) -> Result<Vec<Job>, String> {
        self.jobs.iter().map(|id| Job::parse(id)).collect()
    }

    /// One self-contained command per line.
    pub fn job_lines(&self, out: &Path) -> String {
        let mut s = String::new();
        for id in &self.jobs {
            s.push_str(&format!("sixdma figures job {id} --out {} --eval-episodes {}\n", out.display(), self.config.eval_episodes));
        }
        s
    }

    /// `ID<TAB>exclusive|shared<TAB>DEP,DEP…` for every job (a scheduler starts a job when its
    /// dependencies are done; an exclusive one runs alone).
    pub fn deps_lines(&self) -> Result<String, String> {
        let default = self.config.default_point()?;
        let mut s = String::new();
        for job in self.parsed()? {
            let deps: Vec<String> = job.depends_on(default).iter().map(Job::id).collect();
            s.push_str(&format!("{}\t{}\t{}\n", job.id(), if job.exclusive() { "exclusive" } else { "shared" }, deps.join(",")));
        }
        Ok(s)
    }

    /// Writes `jobs.txt`, `jobs.deps` and `plan.json` into `out`. A folder that holds another
    /// scenario's plan is refused: its jobs' outputs would be mixed up.
    pub fn write(&self, out: &Path) -> Result<(), String> {
        if let Ok(old) = Self::read(out)
            && old.config.base_toml() != self.config.base_toml()
        {
            return Err(format!(
                "{} holds the reproduction of another scenario ({}); use another --out",
                out.display(),
                old.config.scenario.as_ref().map_or("the shipped default", |s| s.file.as_str())
            ));
        }
        std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
        write_atomic(&out.join("jobs.txt"), self.job_lines(out).as_bytes())?;
        write_atomic(&out.join("jobs.deps"), self.deps_lines()?.as_bytes())?;
        let json = serde_json::to_string_pretty(self).map_err(|e| e.to_string())?;
        write_atomic(&out.join("plan.json"), json.as_bytes())
    }

    pub fn read(out: &Path) -> Result<Self, String> {
        let path = out.join("plan.json");
        let text = std::fs::read_to_string(&path)
            .map_err(|e| format!("cannot read {}: {e} (run `sixdma figures jobs --out {}` first)", path.display(), out.display()))?;
        serde_json::from_str(&text)
            .map_err(|e| format!("{}: {e} (written by another version? rerun `sixdma figures jobs`)", path.display()))
    }
}

pub fn job_dir(out: &Path, id: &str) -> PathBuf {
    out.join("jobs").join(id)
}

pub fn run_dir(out: &Path, id: &str) -> PathBuf {
    out.join("runs").join(id)
}
