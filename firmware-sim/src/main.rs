//! `firmware-sim`: runs the flashed controller under the deterministic slot scheduler.
//! `cargo xtask sim` is the usual way in; see firmware-sim/README.md.
//!
//! Exit status: 0 the run passed; 1 it ran but failed (a hard violation, a budget overrun,
//! a golden-trace difference); 2 bad command line or bad input (e.g. a corrupt weight blob).

use std::path::PathBuf;
use std::process::ExitCode;

mod hil_cmd;

use firmware_sim::campaign::{self, Campaign};
use firmware_sim::cost::Timing;
use firmware_sim::faults::{FaultKind, parse_schedule};
use firmware_sim::scheduler::{self, SimConfig};
use firmware_sim::weights::WeightSet;
use firmware_sim::{
    golden_fault_path, golden_fault_run, golden_path, golden_trace, golden_traffic_path, golden_traffic_trace, native_storage, parse_mode,
    parse_scheme, report, run_with_faults,
};
use sixdma_core::blob::Scheme;
use sixdma_core::controller::{InferenceMode, Stage, scheme_name};
use sixdma_core::mlp::Numeric;

const HELP: &str = "\
firmware-sim <command> [options]

commands:
  run            simulate and print the report (the default command)
  bless          regenerate the golden traces in firmware-sim/golden/
  check-golden   replay the golden configurations (and golden/faults/) and diff them against
                 the golden traces
  export-random  write a random weight directory (uav0.blob … beam.blob, sixdma.blob)
  campaign       a seeded random fault campaign (`cargo xtask sim --campaign N` comes here)
  hil            hardware in the loop: the plant here, the controller on the device (`cargo
                 xtask hil` comes here), its trace against the host's own run

run options:
  --weights DIR        weight blob directory (default: random weights)
  --weights-seed W     seed of the random weights (default 42)
  --scheme NAME        scheme of random weights: proposed, td3, rotation-only, circular-only, fpa
  --numeric f32|fixed  forward pass (default f32)
  --seed S             plant seed of episode 0; episode e uses S+e (default 42)
  --episodes N         episodes (default 1)
  --trace FILE         write the trace (every episode, each header … end)
  --cost-out FILE      write the cost model's instructions per stage of every slot
  --no-latency         skip the wall-clock latency table
  --traffic            UAVs join and leave (`Scenario::traffic_windows`: 1 to 4 in the system)
  --targets X,Y,Z;…    the J targets' positions in metres instead of the shipped ones (a
                       campaign episode's, to replay its instance on QEMU too)
  --pmax-mw P          P_max in mW instead of the shipped 40 (Fig. 8's points)
  --period-ms P        control period (default 10)
  --budget-percent X   share of the period for the controller (default 10)
  --cpu-mhz F          assumed core clock (default 168)
  --cpi C              assumed cycles per instruction (default 1.5)
  --fault KIND[:K]     inject a fault (repeatable): telemetry-stale:K, telemetry-dropout:K,
                       csi-nan:K, csi-inf:K, pose-stuck:K, pose-slip:K, bad-blob
                       (docs/integration.md has the controller's response to each)
  --fault-seed F       where the faults land (UAV, slots, entries, blob byte): with the plant
                       seed it fixes every injection, so a run replays bit for bit (default 1)

campaign options:
  --campaign N             episodes (1 to 100000000); each one's faults (swarm-style: kinds on
                           or off, then 1-6 faults with random K, onset, target), plant seed,
                           targets, numeric and weights follow from (S, episode index) alone
  --campaign-seed S        the campaign's seed (default 1)
  --jobs J                 threads over disjoint episode ranges (default 1; the result is the
                           same for every J)
  --weights DIR            trained weights, one of the per-episode choices (with random and
                           extreme finite weights)
  --replay-every R         run every R-th episode twice and compare its trace hash (default 100,
                           0: never)
  --presence               each episode also draws which UAVs are in the system when (half the
                           episodes: per UAV there throughout, absent, joining, leaving, or both)
  --link                   every episode runs over the wire (the device's responder in this
                           process), and half of them draw link faults: 1 to 4 lost, late or
                           duplicated slot frames, where the plant applies its safe action
  --release-on-arrival     with --presence: those episodes also release each UAV on arrival
                           with even odds (`uav.released_on_arrival`)
  --replay-campaign S:E    run episode E of campaign S alone and print its report
  --fault-schedule SPEC    with --replay-campaign: this schedule instead of the episode's own,
                           KIND[:K]@ONSET#TARGET,… (a shrunk failure prints one)
  --trace FILE             with --replay-campaign: write its trace
  prints `campaign: N episodes, F faults, R responses, V hard violations, P panics`, slots
  per second and the faults by kind; exit 1 on any V, P, early stop or replay difference,
  after shrinking the first failures to replay commands

hil options (besides the run options --weights, --numeric, --seed, --episodes, --traffic,
--targets, --pmax-mw, --fault, --fault-seed, --trace):
  --elf IMAGE              the controller-only image, run on QEMU's netduinoplus2 (STM32F405)
                           with USART1 on QEMU's stdio; --weights must be the blobs it embeds
  --loopback               the device's responder in this process instead (no QEMU)
  --fault-schedule SPEC    faults at explicit slots, KIND[:K]@ONSET#TARGET,…
  --replay-campaign S:E    campaign S's episode E (its instance, plant seed and schedule);
                           --presence as the campaign had it; the image must hold its weights
  --link-fault F@K         a link fault at slot K of every episode (repeatable): drop (the
                           slot frame is lost), late (its reply misses the slot), duplicate
                           (it arrives twice); the plant applies its safe action where the
                           controller's answer is missing, and the reference is the in-process
                           responder under the same faults
  --malformed              first send one frame of each kind the device must refuse
  --timeout-s T            wall seconds the device may take for one reply (default 60)

export-random options:
  --out DIR  --weights-seed W  --storage f32|q16  --scheme NAME
  --beam-head direct|structured  (default direct: the beam actor outputs beams; structured:
                                  2M head parameters, sixdma_core::beam_head)
  --shared-uav                   one UAV actor in every UAV slot (agent index 255, the same
                                 bytes in uav0 … uav3.blob; the firmware embeds it once)
  --uav-stations                 observation layout 4 (hover stations) with one shared UAV
                                 actor: the main job's kind of set (an image with the
                                 uav-stations feature)
";

struct Args {
    rest: Vec<String>,
}

impl Args {
    fn value(&mut self, flag: &str) -> Result<Option<String>, String> {
        match self.rest.iter().position(|a| a == flag) {
            None => Ok(None),
            Some(i) => {
                if i + 1 >= self.rest.len() {
                    return Err(format!("{flag} needs a value"));
                }
                let v = self.rest.remove(i + 1);
                self.rest.remove(i);
                Ok(Some(v))
            }
        }
    }
    fn flag(&mut self, flag: &str) -> bool {
        match self.rest.iter().position(|a| a == flag) {
            Some(i) => {
                self.rest.remove(i);
                true
            }
            None => false,
        }
    }
    fn parsed<T: std::str::FromStr>(&mut self, flag: &str, default: T) -> Result<T, String> {
        match self.value(flag)? {
            None => Ok(default),
            Some(v) => v.parse().map_err(|_| format!("{flag}: cannot parse `{v}`")),
        }
    }
    fn finish(self) -> Result<(), String> {
        match self.rest.first() {
            None => Ok(()),
            Some(a) => Err(format!("unexpected argument `{a}`")),
        }
    }
}

/// The instance options of `run` and `hil`: `--traffic`, `--pmax-mw P`, `--targets X,Y,Z;…`.
struct Instance {
    traffic: bool,
    pmax_mw: Option<f32>,
    targets: Option<[sixdma_core::Vec3; sixdma_core::scenario::TARGETS]>,
}

impl Instance {
    fn parse(args: &mut Args) -> Result<Self, Failure> {
        let traffic = args.flag("--traffic");
        let pmax_mw = match args.value("--pmax-mw").map_err(usage)? {
            Some(v) => match v.parse::<f32>() {
                Ok(p) if p.is_finite() && p > 0.0 => Some(p),
                _ => return Err(usage(format!("--pmax-mw: expected a positive number of mW, got `{v}`"))),
            },
            None => None,
        };
        let targets = match args.value("--targets").map_err(usage)? {
            Some(spec) => Some(firmware_sim::parse_targets(&spec).map_err(|e| usage(format!("--targets: {e}")))?),
            None => None,
        };
        Ok(Instance { traffic, pmax_mw, targets })
    }

    fn apply(&self, s: &mut sixdma_core::scenario::Scenario) {
        if let Some(t) = self.targets {
            s.targets_m = t;
        }
        if let Some(p) = self.pmax_mw {
            s.limits.tx_power_w_max = p * 1e-3;
        }
        if self.traffic {
            s.uav_window_slots = s.traffic_windows();
        }
    }
}

/// A failure and its exit status.
struct Failure {
    status: u8,
    message: String,
}

fn usage(message: impl Into<String>) -> Failure {
    Failure { status: 2, message: message.into() }
}

fn scheme_arg(args: &mut Args) -> Result<Scheme, Failure> {
    match args.value("--scheme").map_err(usage)? {
        None => Ok(Scheme::Proposed),
        Some(s) => parse_scheme(&s).ok_or_else(|| usage(format!("--scheme: unknown scheme `{s}`"))),
    }
}

fn cmd_run(mut args: Args) -> Result<(), Failure> {
    let weights_dir = args.value("--weights").map_err(usage)?.map(PathBuf::from);
    let weights_seed: u64 = args.parsed("--weights-seed", firmware_sim::GOLDEN_WEIGHTS_SEED).map_err(usage)?;
    let scheme = scheme_arg(&mut args)?;
    let mode = match args.value("--numeric").map_err(usage)? {
        None => InferenceMode::F32,
        Some(s) => parse_mode(&s).ok_or_else(|| usage(format!("--numeric: expected f32 or fixed, got `{s}`")))?,
    };
    let seed: u64 = args.parsed("--seed", firmware_sim::GOLDEN_SEED).map_err(usage)?;
    let episodes: u32 = args.parsed("--episodes", 1).map_err(usage)?;
    let trace_out = args.value("--trace").map_err(usage)?.map(PathBuf::from);
    let cost_out = args.value("--cost-out").map_err(usage)?.map(PathBuf::from);
    let latency = !args.flag("--no-latency");
    let defaults = Timing::default();
    let period_ms: f64 = args.parsed("--period-ms", defaults.period_us / 1e3).map_err(usage)?;
    let budget_percent: f64 = args.parsed("--budget-percent", defaults.budget_fraction * 100.0).map_err(usage)?;
    let cpu_mhz: f64 = args.parsed("--cpu-mhz", defaults.cpu_hz / 1e6).map_err(usage)?;
    let cpi: f64 = args.parsed("--cpi", defaults.cycles_per_insn).map_err(usage)?;
    let mut fault_kinds = Vec::new();
    while let Some(f) = args.value("--fault").map_err(usage)? {
        fault_kinds.push(FaultKind::parse(&f).map_err(|e| usage(format!("--fault: {e}")))?);
    }
    let fault_seed: u64 = args.parsed("--fault-seed", 1).map_err(usage)?;
    let instance = Instance::parse(&mut args)?;
    args.finish().map_err(usage)?;
    if episodes == 0 || episodes > 100_000 {
        return Err(usage("--episodes must be between 1 and 100000"));
    }
    for (name, v) in [("--period-ms", period_ms), ("--budget-percent", budget_percent), ("--cpu-mhz", cpu_mhz), ("--cpi", cpi)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(usage(format!("{name} must be a positive number")));
        }
    }
    if weights_dir.is_some() && scheme != Scheme::Proposed {
        return Err(usage("--scheme applies to random weights only (blobs carry their scheme)"));
    }

    let weights = match &weights_dir {
        Some(dir) => WeightSet::load_dir(dir).map_err(|e| Failure { status: 2, message: format!("bad weights: {e}") })?,
        None => WeightSet::random(weights_seed, native_storage(mode), scheme),
    };
    let bad_blob = fault_kinds.contains(&FaultKind::BadBlob);
    // A refused blob is bad input, except under the bad-blob fault (safe mode).
    let checked = if bad_blob {
        None
    } else {
        Some(weights.controller(mode).map_err(|e| Failure { status: 2, message: format!("bad weights: {e}") })?)
    };
    let timing =
        Timing { period_us: period_ms * 1e3, budget_fraction: budget_percent / 100.0, cpu_hz: cpu_mhz * 1e6, cycles_per_insn: cpi };
    let mut config =
        SimConfig { episodes, timing, measure_latency: latency, fault_kinds: fault_kinds.clone(), fault_seed, ..SimConfig::new(seed) };
    instance.apply(&mut config.scenario);
    let result = match &checked {
        Some(ctrl) => scheduler::run(ctrl, &config).map_err(|e| Failure { status: 1, message: e.to_string() })?,
        None => run_with_faults(&weights, mode, &config).map_err(|e| Failure { status: 1, message: e.to_string() })?,
    };

    if let (Some(path), Some(trace)) = (&trace_out, &result.trace) {
        std::fs::write(path, trace).map_err(|e| usage(format!("{}: cannot write trace: {e}", path.display())))?;
    }
    if let Some(path) = &cost_out {
        let mut text = String::new();
        let mut k = 0;
        for (i, (episode, cost)) in result.slot_costs.iter().enumerate() {
            k = if i > 0 && result.slot_costs[i - 1].0 == *episode { k + 1 } else { 0 };
            text.push_str(&format!("e={episode} k={k} ctrl={}", cost.controller_insn()));
            for st in Stage::all().iter().filter(|s| s.is_controller()) {
                text.push_str(&format!(" {}={}", st.name(), cost.insn[st.index()]));
            }
            text.push('\n');
        }
        std::fs::write(path, text).map_err(|e| usage(format!("{}: cannot write cost: {e}", path.display())))?;
    }
    let (scheme_label, aligned) = match &checked {
        Some(c) => (scheme_name(c.scheme()), c.weights_aligned().to_string()),
        None => ("-", "-".to_string()),
    };
    let mut header = format!(
        "firmware-sim: numeric={} scheme={} weights={} (all aligned: {}), plant seeds {}..{}",
        mode.name(),
        scheme_label,
        weights.description,
        aligned,
        seed,
        seed.wrapping_add(episodes as u64 - 1)
    );
    if !fault_kinds.is_empty() {
        let names: Vec<String> = fault_kinds.iter().map(FaultKind::name).collect();
        header.push_str(&format!("\nfaults: {} (fault seed {fault_seed})", names.join(", ")));
    }
    print!("{}", report::render(&result, &timing, &header));
    let s = &result.summary;
    let mut failures = Vec::new();
    if s.hard_violations() > 0 || result.env_hard_violations > 0 {
        failures.push(format!("{} hard constraint violations", s.hard_violations().max(result.env_hard_violations)));
    }
    if result.budget.overruns > 0 {
        let b = &result.budget;
        failures.push(format!("{} slots over the compute budget", b.overruns));
    }
    if failures.is_empty() {
        println!("verdict: PASS (no hard violation, every slot within its compute budget)");
        Ok(())
    } else {
        println!("verdict: FAIL ({})", failures.join(", "));
        Err(Failure { status: 1, message: failures.join(", ") })
    }
}

/// The golden episodes without faults: the default scenario, and UAVs that join and leave.
type GoldenRun = (fn(InferenceMode) -> PathBuf, fn(InferenceMode) -> Result<String, Box<dyn std::error::Error>>);
const GOLDEN_RUNS: [GoldenRun; 2] = [(golden_path, golden_trace), (golden_traffic_path, golden_traffic_trace)];

fn cmd_bless(args: Args) -> Result<(), Failure> {
    args.finish().map_err(usage)?;
    for (mode, (path_of, run)) in [InferenceMode::F32, InferenceMode::Fixed].into_iter().flat_map(|m| GOLDEN_RUNS.map(|g| (m, g))) {
        let trace = run(mode).map_err(|e| Failure { status: 1, message: e.to_string() })?;
        let path = path_of(mode);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| usage(format!("{}: {e}", dir.display())))?;
        }
        std::fs::write(&path, &trace).map_err(|e| usage(format!("{}: cannot write: {e}", path.display())))?;
        println!("wrote {} ({} lines)", path.display(), trace.lines().count());
    }
    for kind in FaultKind::GOLDEN {
        let trace = golden_fault_run(kind).map_err(|e| Failure { status: 1, message: e.to_string() })?.trace.unwrap_or_default();
        let path = golden_fault_path(kind);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| usage(format!("{}: {e}", dir.display())))?;
        }
        std::fs::write(&path, &trace).map_err(|e| usage(format!("{}: cannot write: {e}", path.display())))?;
        println!("wrote {} ({} lines)", path.display(), trace.lines().count());
    }
    Ok(())
}

fn cmd_check_golden(args: Args) -> Result<(), Failure> {
    args.finish().map_err(usage)?;
    let mut bad = Vec::new();
    for kind in FaultKind::GOLDEN {
        let path = golden_fault_path(kind);
        let expected = std::fs::read_to_string(&path).map_err(|e| usage(format!("{}: {e}", path.display())))?;
        let actual = golden_fault_run(kind).map_err(|e| Failure { status: 1, message: e.to_string() })?.trace.unwrap_or_default();
        match scheduler::first_difference(&expected, &actual) {
            None => println!("{}: identical ({} lines)", path.display(), expected.lines().count()),
            Some(d) => bad.push(format!("{}: {d}", path.display())),
        }
    }
    for (mode, (path_of, run)) in [InferenceMode::F32, InferenceMode::Fixed].into_iter().flat_map(|m| GOLDEN_RUNS.map(|g| (m, g))) {
        let path = path_of(mode);
        let expected = std::fs::read_to_string(&path).map_err(|e| usage(format!("{}: {e}", path.display())))?;
        let actual = run(mode).map_err(|e| Failure { status: 1, message: e.to_string() })?;
        match scheduler::first_difference(&expected, &actual) {
            None => println!("{}: identical ({} lines)", path.display(), expected.lines().count()),
            Some(d) => bad.push(format!("{}: {d}", path.display())),
        }
    }
    if bad.is_empty() {
        Ok(())
    } else {
        Err(Failure { status: 1, message: format!("{}\n(if the change is intended: cargo xtask sim --bless)", bad.join("\n")) })
    }
}

fn cmd_export_random(mut args: Args) -> Result<(), Failure> {
    let out = args.value("--out").map_err(usage)?.map(PathBuf::from).ok_or_else(|| usage("export-random needs --out DIR"))?;
    let seed: u64 = args.parsed("--weights-seed", firmware_sim::GOLDEN_WEIGHTS_SEED).map_err(usage)?;
    let storage = match args.value("--storage").map_err(usage)?.as_deref() {
        None | Some("f32") => Numeric::F32,
        Some("q16") => Numeric::Q16_16,
        Some(other) => return Err(usage(format!("--storage: expected f32 or q16, got `{other}`"))),
    };
    let scheme = scheme_arg(&mut args)?;
    let head = match args.value("--beam-head").map_err(usage)?.as_deref() {
        None | Some("direct") => sixdma_core::beam_head::BeamHead::Direct,
        Some("structured") => sixdma_core::beam_head::BeamHead::Structured,
        Some(other) => return Err(usage(format!("--beam-head: expected direct or structured, got `{other}`"))),
    };
    let shared = args.flag("--shared-uav");
    let stations = args.flag("--uav-stations");
    args.finish().map_err(usage)?;
    let set = if stations {
        WeightSet::random_stations(seed, storage, scheme, head)
    } else if shared {
        WeightSet::random_shared_uav(seed, storage, scheme, head)
    } else {
        WeightSet::random_with_head(seed, storage, scheme, head)
    };
    set.write_dir(&out).map_err(|e| usage(format!("{}: cannot write blobs: {e}", out.display())))?;
    println!("wrote random weights (seed {seed}) to {}", out.display());
    Ok(())
}

/// Failures a campaign shrinks and prints as replay commands (each shrink reruns the episode a
/// few dozen times).
const SHRINK_MAX: usize = 3;

fn cmd_campaign(mut args: Args) -> Result<(), Failure> {
    let replay = args.value("--replay-campaign").map_err(usage)?;
    let schedule = match args.value("--fault-schedule").map_err(usage)? {
        None => None,
        Some(s) => Some(parse_schedule(&s).map_err(|e| usage(format!("--fault-schedule: {e}")))?),
    };
    let trace_out = args.value("--trace").map_err(usage)?.map(PathBuf::from);
    let weights_dir = args.value("--weights").map_err(usage)?;
    let mut c = Campaign::new(1, 1);
    c.presence = args.flag("--presence");
    c.release_on_arrival = args.flag("--release-on-arrival");
    c.link = args.flag("--link");
    if c.release_on_arrival && !c.presence {
        return Err(usage("--release-on-arrival needs --presence"));
    }
    c.trained = match &weights_dir {
        None => None,
        Some(dir) => {
            let w = WeightSet::load_dir(std::path::Path::new(dir)).map_err(|e| usage(format!("bad weights: {e}")))?;
            // Refused blobs are bad input here: only the bad-blob fault may corrupt them.
            w.controller(InferenceMode::F32).map_err(|e| usage(format!("bad weights: {e}")))?;
            Some(w)
        }
    };
    let weights_arg = weights_dir.map(|d| format!(" --weights {d}")).unwrap_or_default()
        + if c.presence { " --presence" } else { "" }
        + if c.release_on_arrival { " --release-on-arrival" } else { "" }
        + if c.link { " --link" } else { "" };
    if let Some(spec) = replay {
        let (seed, index) = spec
            .split_once(':')
            .and_then(|(s, e)| Some((s.parse::<u64>().ok()?, e.parse::<u32>().ok()?)))
            .ok_or_else(|| usage(format!("--replay-campaign: expected SEED:EPISODE, got `{spec}`")))?;
        args.finish().map_err(usage)?;
        return replay_episode(&Campaign { seed, ..c }, index, schedule, trace_out);
    }
    if schedule.is_some() || trace_out.is_some() {
        return Err(usage("--fault-schedule and --trace need --replay-campaign"));
    }
    c.episodes = match args.value("--campaign").map_err(usage)? {
        None => return Err(usage("campaign needs --campaign N (or --replay-campaign S:E)")),
        Some(v) => v.parse().map_err(|_| usage(format!("--campaign: cannot parse `{v}` (episodes, 1 to 100000000)")))?,
    };
    c.seed = args.parsed("--campaign-seed", 1).map_err(usage)?;
    c.jobs = args.parsed("--jobs", 1).map_err(usage)?;
    c.replay_every = args.parsed("--replay-every", 100).map_err(usage)?;
    args.finish().map_err(usage)?;
    if !(1..=100_000_000).contains(&c.episodes) {
        return Err(usage("--campaign must be between 1 and 100000000 episodes"));
    }
    if !(1..=1024).contains(&c.jobs) {
        return Err(usage("--jobs must be between 1 and 1024"));
    }
    let started = std::time::Instant::now();
    let report = campaign::run(&c);
    let wall_s = started.elapsed().as_secs_f64();
    println!("{}", report.summary_line());
    println!(
        "slots: {} in {wall_s:.1} s wall = {:.0} slots/s ({} jobs: {:.0} slots/s per job)",
        report.slots,
        report.slots as f64 / wall_s,
        c.jobs,
        report.slots as f64 / wall_s / c.jobs as f64
    );
    print!("{}", report.details());
    if report.passed() {
        println!("campaign seed {}: PASS (no hard violation, no panic, every replay identical)", c.seed);
        return Ok(());
    }
    for (index, why) in report.failures.iter().take(SHRINK_MAX) {
        println!("failing episode {index}: {why}");
        if *index == u32::MAX || why.starts_with("the replay") {
            continue;
        }
        let ep = c.episode(*index);
        let small = campaign::with_loaded(&c, |loaded| campaign::shrink(loaded, &ep));
        println!("  {}", ep.describe());
        let finding = campaign::known_finding(&small).unwrap_or("a new finding");
        println!("  shrunk from {} to {} faults ({finding}):", ep.schedule.len(), small.len());
        println!("  cargo xtask sim {}{weights_arg}", campaign::replay_args(c.seed, *index, &small));
    }
    if report.failures.len() > SHRINK_MAX {
        println!("({} more failing episodes)", report.failures.len() - SHRINK_MAX);
    }
    Err(Failure { status: 1, message: format!("campaign seed {} failed: {}", c.seed, report.summary_line()) })
}

/// Runs one campaign episode alone (its schedule, or `schedule`) and prints its report.
fn replay_episode(
    c: &Campaign,
    index: u32,
    schedule: Option<Vec<firmware_sim::faults::ScheduledFault>>,
    trace_out: Option<PathBuf>,
) -> Result<(), Failure> {
    let ep = c.episode(index);
    let schedule = schedule.unwrap_or_else(|| ep.schedule.clone());
    let (outcome, result) = campaign::with_loaded(c, |loaded| {
        (campaign::run_episode(loaded, &ep, &schedule), campaign::run_instance(loaded, &ep, &schedule, true))
    });
    let header = format!("campaign seed {} {}\nfaults: {}", c.seed, ep.describe(), firmware_sim::faults::schedule_name(&schedule));
    match (&outcome.panic, result) {
        (Some(p), _) => println!("{header}\npanicked: {p}"),
        (None, Err(e)) => println!("{header}\nstopped early: {e}"),
        (None, Ok(r)) => {
            print!("{}", report::render(&r, &Timing::default(), &header));
            if let (Some(path), Some(trace)) = (&trace_out, &r.trace) {
                std::fs::write(path, trace).map_err(|e| usage(format!("{}: cannot write trace: {e}", path.display())))?;
            }
        }
    }
    if outcome.failed() {
        println!("verdict: FAIL ({})", outcome.why());
        Err(Failure { status: 1, message: outcome.why() })
    } else {
        println!("verdict: PASS (no hard violation, no panic)");
        Ok(())
    }
}

fn main() -> ExitCode {
    let mut rest: Vec<String> = std::env::args().skip(1).collect();
    let command = match rest.first().map(String::as_str) {
        Some("-h" | "--help" | "help") => {
            print!("{HELP}");
            return ExitCode::SUCCESS;
        }
        Some(c) if !c.starts_with('-') => rest.remove(0),
        _ => "run".to_string(),
    };
    let args = Args { rest };
    let result = match command.as_str() {
        "run" => cmd_run(args),
        "bless" => cmd_bless(args),
        "check-golden" => cmd_check_golden(args),
        "export-random" => cmd_export_random(args),
        "campaign" => cmd_campaign(args),
        "hil" => hil_cmd::cmd_hil(args),
        other => Err(usage(format!("unknown command `{other}`\n\n{HELP}"))),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("firmware-sim: error: {}", f.message);
            ExitCode::from(f.status)
        }
    }
}
