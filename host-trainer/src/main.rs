//! `sixdma`: the host command of the 6DMA-ISAC controller.

use std::io::Read;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use sixdma_host::evaluate;

#[derive(Parser)]
#[command(name = "sixdma", version, about = "6DMA-enabled ISAC controller: evaluate, train, export")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Evaluate one configuration: SINR, rates, sensing SNR, power, geometry (JSON out).
    ///
    /// The input format is documented in docs/channel-json.md.
    Channel {
        /// State JSON file, or `-` for standard input.
        #[arg(long, short)]
        input: PathBuf,
    },
    /// Optimise one slot's beams: maximum sum rate with total power ≤ p_max_w and mean
    /// sensing SNR ≥ gamma_min_db (JSON out: the `channel` report, the beams, `feasible`).
    ///
    /// Reads the `channel` input plus the keys `p_max_w` (W) and `gamma_min_db`; any
    /// `beamforming` key is ignored. Infeasible targets give the beams closest to Γ_min.
    Beams {
        /// State JSON file, or `-` for standard input.
        #[arg(long, short)]
        input: PathBuf,
    },
    /// Run a non-learning baseline for seeded episodes and print its metrics (JSON lines).
    Baseline {
        /// Which baseline.
        #[arg(long, value_enum)]
        policy: sixdma_host::reference::baselines::Policy,
        /// Which 6DMA restriction (Section V schemes).
        #[arg(long, value_enum, default_value = "proposed")]
        scheme: sixdma_host::reference::baselines::SchemeArg,
        /// Scenario TOML [default: the shipped scenarios/default.toml].
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Episodes to play; episode i uses seed `seed + i`.
        #[arg(long, default_value_t = 1)]
        episodes: u64,
        /// First environment seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// A certified upper bound on each episode's mean sum rate (JSON lines with --json):
    /// interference and the sensing constraint relaxed, every UAV at its closest reachable
    /// point, the power water-filled (docs/bound.md).
    Bound {
        /// Scenario TOML [default: the shipped scenarios/default.toml].
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Which 6DMA restriction (Section V schemes).
        #[arg(long, value_enum, default_value = "proposed")]
        scheme: sixdma_host::reference::baselines::SchemeArg,
        /// Episodes; episode i uses seed `seed + i` (at least 1).
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
        episodes: u64,
        /// First environment seed.
        #[arg(long)]
        seed: u64,
        /// Also run the optimiser on each episode and print optimiser / bound.
        #[arg(long)]
        optimizer: bool,
        /// Print JSON lines (one per episode) instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Train the hierarchical controller (6DMA agent over UAV and beam agents): by default a
    /// teacher phase (DAgger from the optimiser baseline), optionally followed by episodes of
    /// Algorithm 1 (TD3 6DMA agent over a MATD3 of the UAV and beam agents).
    ///
    /// Writes RUN/config.json (the resolved configuration), RUN/teacher.csv (one row per teacher
    /// round), RUN/metrics.csv (one row per episode) and RUN/checkpoint.bin (after the teacher
    /// phase, every --checkpoint-every episodes and on Ctrl-C, after the current episode;
    /// written atomically). Exploration: Gaussian noise of std
    /// --noise-std on the [-1, 1] actions for the first --explore-episodes episodes, then a
    /// linear decay to --noise-std-final at the last episode.
    Train(TrainArgs),
    /// Write flash-ready weight blobs for a run's actors: RUN/weights (f32), RUN/weights-q16.
    Export {
        /// Run folder.
        run: PathBuf,
    },
    /// Run a run's exported controller through the core (as the firmware does) for seeded
    /// episodes, beside the heuristic and optimiser baselines on the same seeds.
    Eval {
        /// Run folder (its weights/ are evaluated; run `sixdma export` first).
        run: PathBuf,
        /// Episodes; episode i uses seed `seed + i`.
        #[arg(long, default_value_t = 20)]
        episodes: u32,
        /// First environment seed (training used others: 1 000 003·seed + e).
        #[arg(long, default_value_t = 1_000_000)]
        seed: u64,
        /// Forward pass of the controller.
        #[arg(long, value_parser = ["f32", "fixed"], default_value = "f32")]
        numeric: String,
        /// Skip the baselines.
        #[arg(long)]
        no_baselines: bool,
        /// Print JSON rows instead of a table.
        #[arg(long)]
        json: bool,
        /// Where the loss is: the same episodes with learned or optimiser flight-and-pose and
        /// beams in all four mixes, the optimiser's flight with the heuristic's beams, and the
        /// learned beams' regret on the learned states.
        #[arg(long)]
        decompose: bool,
        /// With --decompose: two more rows, the learned beams with the controller's head
        /// search run with this many probes per slot instead of its own one (0: only the
        /// actor's output against the parameters kept from the last slot).
        #[arg(long, requires = "decompose")]
        head_search_probes: Option<u8>,
        /// Leave the mission's pose plan out (core::pose_plan): every pose is the 6DMA actor's,
        /// as before the plan, to measure what the plan adds.
        #[arg(long)]
        no_pose_plan: bool,
        /// Evaluate in this scenario instead of the one the run trained on (other missions,
        /// targets, P_max, jitter; the sizes N, M, J must be this build's, and an error names
        /// the key that differs).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Imperfect CSI: the controller and the baselines see channel estimates with this
        /// NMSE in dB (e.g. -10), the plant the true channels.
        #[arg(long, allow_hyphen_values = true)]
        csi_error_db: Option<f32>,
        /// Imperfect positions: every coordinate of every UAV position they see is off by
        /// N(0, σ²), σ in metres.
        #[arg(long, default_value_t = 0.0)]
        position_error_m: f32,
        /// Seed of those errors (a seed replays a noisy run bit for bit).
        #[arg(long, default_value_t = 0)]
        error_seed: u64,
        /// Evaluate on this many instances drawn from the site's `[distribution]` (the run's
        /// scenario, or --scenario's), each beside its own optimiser: one line per draw, then
        /// the mean, worst and 10th percentile of learned / optimizer.
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..),
              conflicts_with_all = ["episodes", "seed", "decompose", "no_baselines", "csi_error_db", "position_error_m"])]
        draws: Option<u32>,
        /// First draw seed (draw i uses seed draw_seed + i for its instance and its episode).
        #[arg(long, default_value_t = 7_000_000, requires = "draws")]
        draw_seed: u64,
        /// With --draws: also write DIR/draws.csv (one row per draw) and the histogram of the
        /// learned / optimizer fractions, DIR/draws_fraction.{png,svg}.
        #[arg(long, requires = "draws")]
        plot: Option<PathBuf>,
        /// Only the first K UAVs, each in the system for the whole episode (issue 23); the
        /// learned controller, the baselines and the bound all serve those K.
        #[arg(long, value_parser = clap::value_parser!(u8).range(0..=sixdma_core::scenario::UAVS as i64), conflicts_with = "draws")]
        active_uavs: Option<u8>,
    },
    /// The paper's Section V (Figs. 5–10, Table III) and our additions: a job list, its
    /// jobs, and the render into CSVs, PNG/SVG figures and RESULTS.md.
    ///
    /// `cargo xtask figures` runs all of it in parallel; README "Reproduce the paper's
    /// figures" shows how to run the job list by hand or on a cluster.
    Figures {
        #[command(subcommand)]
        action: FiguresCommand,
    },
    /// Scenario files: feasibility of the sensing constraint.
    Scenario {
        #[command(subcommand)]
        action: ScenarioCommand,
    },
    /// Where a run stands, as the README publishes it: every row of its table is one `sixdma
    /// eval RUN … --json`; writes OUT/standing.json and OUT/STANDING.md and the README's table
    /// between its markers (about 10 minutes on 2 cores for the main job).
    Standing {
        /// The run [default: runs/default].
        #[arg(default_value = "runs/default")]
        run: String,
        /// Where standing.json, STANDING.md and the nominal-at-P scenarios go.
        #[arg(long, default_value = "results/standing")]
        out: PathBuf,
        /// The README whose block is rewritten (nothing else in it changes).
        #[arg(long, default_value = "README.md")]
        readme: PathBuf,
    },
}

#[derive(clap::Args)]
struct TrainArgs {
    /// Scenario TOML [default: the shipped scenarios/default.toml].
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Which scheme of Section V.
    #[arg(long, value_enum, default_value = "proposed")]
    scheme: sixdma_host::reference::baselines::SchemeArg,
    /// Episodes of learning from rewards (Algorithm 1; the paper: 1000) [default: 0 after a
    /// teacher phase, whose clone fine-tuning makes worse (docs/training.md); 1000 with
    /// --teacher-rounds 0 or --paper].
    #[arg(long)]
    episodes: Option<u64>,
    /// Seed of networks, exploration and episodes: a seed replays a run bit for bit.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Run folder [default: runs/<scheme>-seed<seed>].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue the run in this folder from its last checkpoint (other flags are ignored).
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Replay sampling: prioritized (PER, α = 0.6, β 0.4 → 1) or uniform.
    #[arg(long, value_enum, default_value = "prioritized")]
    replay: sixdma_host::learn::replay::ReplayKind,
    /// Minibatch size of every update.
    #[arg(long, default_value_t = 256)]
    batch: usize,
    /// Layer-2 gradient updates per slot.
    #[arg(long, default_value_t = 1)]
    updates_per_slot: u32,
    /// Exploration noise std while exploring.
    #[arg(long, default_value_t = 0.5)]
    noise_std: f32,
    /// Exploration noise std at the last episode.
    #[arg(long, default_value_t = 0.05)]
    noise_std_final: f32,
    /// Episodes at full exploration noise [default: 60 % of --episodes, the paper's 600/1000].
    #[arg(long)]
    explore_episodes: Option<u64>,
    /// Hidden width of both hidden layers of the beam and 6DMA actors (the core is built for
    /// 64); the UAV actors' width is the core's `UAV_ACTOR_HIDDEN` (32).
    #[arg(long, default_value_t = 64)]
    actor_hidden: usize,
    /// Hidden width of both hidden layers of every critic.
    #[arg(long, default_value_t = 64)]
    critic_hidden: usize,
    /// Where the beam actor's gradient comes from: `reward` (the known r_beam; exact, since
    /// beams do not change the next state) or `critic` (its first centralised critic, the
    /// paper's MATD3 as written, which does not learn Γ_min once the surface moves).
    #[arg(long, value_enum, default_value = "reward")]
    beam_gradient: sixdma_host::learn::hdrl::BeamGradient,
    /// κ of a potential-based shaping of the UAV rewards, Φ(p) = −κ·(distance to the surface's
    /// rest centre)/100 m; policy-invariant (Ng et al. 1999). 0 = off, the paper's rewards.
    #[arg(long, default_value_t = 1.0)]
    uav_shaping: f32,
    /// DAgger rounds of the teacher phase before the episodes: the optimiser baseline labels
    /// the states the actors visit and every actor is behaviour-cloned on them
    /// (docs/training.md). 0 = learn from rewards alone, as the paper does.
    #[arg(long, default_value_t = sixdma_host::learn::teacher::TeacherConfig::DEFAULT.rounds)]
    teacher_rounds: u32,
    /// Episodes rolled out and labelled per teacher round [default: 10; with --main-job 20].
    #[arg(long)]
    teacher_episodes: Option<u32>,
    /// Gradient steps of the cloning fit after each teacher round.
    #[arg(long, default_value_t = sixdma_host::learn::teacher::TeacherConfig::DEFAULT.fit_steps)]
    teacher_fit_steps: u32,
    /// The teacher's beams aim at Γ_min plus this margin, in dB.
    #[arg(long, default_value_t = sixdma_host::learn::teacher::TeacherConfig::DEFAULT.margin_db)]
    teacher_margin_db: f32,
    /// Steps that polish the beam actor on the teacher's objective after the teacher rounds
    /// (kept only if validation improves; 0 = off).
    #[arg(long, default_value_t = sixdma_host::learn::teacher::TeacherConfig::DEFAULT.polish_steps)]
    teacher_polish_steps: u32,
    /// Adam learning rate of the cloning fit.
    #[arg(long, default_value_t = sixdma_host::learn::teacher::TeacherConfig::DEFAULT.lr)]
    teacher_lr: f64,
    /// A site controller's student rollouts and validation episodes follow the mission's pose
    /// plan where it has a move, as the controller does (core::pose_plan) [default: true with
    /// --main-job, else false].
    #[arg(long)]
    teacher_pose_plan: Option<bool>,
    /// The beam actor's output: `structured` (a power share and a λ per UAV; the core makes
    /// the beams in closed form, docs/training.md) or `direct` (the beams themselves, the
    /// paper's design) [default: structured after a teacher phase, else direct].
    #[arg(long, value_enum)]
    beam_head: Option<sixdma_host::learn::hdrl::BeamHeadArg>,
    /// One actor shared by the M UAV agents (parameter sharing; each agent's observation holds
    /// its own position and end point), exported as M equal blobs.
    #[arg(long)]
    shared_uav_actor: bool,
    /// Each UAV's observation also carries the other UAVs' positions relative to it
    /// (observation layout 3; its blobs carry their own fingerprint, and the firmware images,
    /// built without core feature uav-neighbours, refuse them).
    #[arg(long)]
    uav_neighbours: bool,
    /// Each UAV's observation carries its hover station in place of p_BS: the scenario's
    /// `uav.hover_layout_m` assigned to the mission (observation layout 4; its blobs carry
    /// their own fingerprint), and the teacher flies those stations.
    #[arg(long, conflicts_with = "uav_neighbours")]
    uav_stations: bool,
    /// The beam actor reads the CSI rows' norms and normalised correlations instead of the
    /// rows (observation layout 5; its blobs carry their own fingerprint). Structured head only.
    #[arg(long, conflicts_with_all = ["uav_neighbours", "uav_stations"])]
    beam_correlation: bool,
    /// Initial weight of a behaviour-cloning term toward the actors the reward-learning phase
    /// starts from (the clone), decaying linearly to 0 by the last episode (TD3+BC's term).
    #[arg(long, default_value_t = 0.0)]
    bc_weight: f32,
    /// Episodes at the start of the reward-learning phase in which only the critics learn.
    #[arg(long, default_value_t = 0)]
    critic_warmup_episodes: u64,
    /// The paper's algorithm as written: no teacher, the beam actor ascends its critic, no
    /// UAV shaping (overrides --teacher-rounds, --beam-gradient and --uav-shaping). The
    /// shipped scenario's sensing-shortfall weight (10, not the paper's 1) is a scenario value.
    #[arg(long)]
    paper: bool,
    /// Checkpoint every this many episodes (≥ 1).
    #[arg(long, default_value_t = 50)]
    checkpoint_every: u64,
    /// Train over the scenario's `[distribution]`: every episode (teacher rollout, validation,
    /// reward-learning episode) plays its own drawn instance. Without it a run trains on the
    /// nominal instance (the main job, until a site controller beats it there: docs/site.md).
    #[arg(long)]
    site: bool,
    /// With --site: the share of episodes (chosen by episode seed, validation included) that
    /// play the site's nominal instance instead of a draw, so that the site controller also
    /// serves the site's own missions (docs/site.md) [default: 0; with --main-job 0.25].
    #[arg(long)]
    site_nominal_share: Option<f32>,
    /// With --site-nominal-share: those nominal episodes play the nominal missions at a P_max
    /// drawn from the site's range, Γ_min reachable or not (Fig. 8's points; docs/site.md).
    #[arg(long)]
    site_nominal_pmax: bool,
    /// Train over which UAVs are in the system (issue 23): every episode draws a count and
    /// a subset, or join and leave slots (docs/presence.md).
    #[arg(long)]
    presence: bool,
    /// The main job's settings (what `cargo xtask train` runs): --site --presence
    /// --shared-uav-actor --uav-stations --site-nominal-share 0.25 --teacher-episodes 20
    /// --teacher-pose-plan true. An explicit --site-nominal-share, --teacher-episodes or
    /// --teacher-pose-plan wins.
    #[arg(long, conflicts_with_all = ["uav_neighbours", "beam_correlation", "paper", "resume"])]
    main_job: bool,
    /// No progress bar (for logs).
    #[arg(long)]
    quiet: bool,
}

fn train(args: &TrainArgs) -> Result<String, String> {
    use sixdma_host::learn::hdrl::{Run, TrainConfig, scheme_name};
    use std::sync::atomic::{AtomicBool, Ordering};
    let stop = std::sync::Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)).map_err(|e| format!("cannot install Ctrl-C handler: {e}"))?;
    let mut run = if let Some(dir) = &args.resume {
        Run::resume(dir)?
    } else {
        let scheme: sixdma_core::blob::Scheme = args.scheme.into();
        let toml = match &args.scenario {
            Some(p) => std::fs::read_to_string(p).map_err(|e| format!("cannot read {}: {e}", p.display()))?,
            None => sixdma_host::scenario::file::DEFAULT_TOML.to_string(),
        };
        let taught = args.teacher_rounds > 0 && !args.paper;
        let episodes = args.episodes.unwrap_or(if taught { 0 } else { 1000 });
        let mut cfg = TrainConfig::paper(scheme, episodes, args.seed, toml);
        cfg.site_draws = args.site;
        cfg.site_nominal_share = args.site_nominal_share.unwrap_or(0.0);
        cfg.site_nominal_pmax = args.site_nominal_pmax;
        cfg.presence = args.presence;
        cfg.replay = args.replay;
        cfg.batch = args.batch;
        cfg.updates_per_slot = args.updates_per_slot;
        cfg.noise_std = args.noise_std;
        cfg.noise_std_final = args.noise_std_final;
        cfg.explore_episodes = args.explore_episodes.unwrap_or(episodes * 3 / 5);
        cfg.checkpoint_every = args.checkpoint_every;
        cfg.beam_gradient = args.beam_gradient;
        cfg.uav_shaping = args.uav_shaping;
        cfg.teacher = sixdma_host::learn::teacher::TeacherConfig {
            rounds: args.teacher_rounds,
            episodes_per_round: args.teacher_episodes.unwrap_or(sixdma_host::learn::teacher::TeacherConfig::DEFAULT.episodes_per_round),
            fit_steps: args.teacher_fit_steps,
            margin_db: args.teacher_margin_db,
            lr: args.teacher_lr,
            polish_steps: args.teacher_polish_steps,
            pose_plan: args.teacher_pose_plan.unwrap_or(false),
        };
        cfg.critic_warmup_episodes = args.critic_warmup_episodes;
        use sixdma_host::learn::hdrl::BeamHeadArg;
        cfg.shared_uav_actor = args.shared_uav_actor;
        cfg.uav_neighbours = args.uav_neighbours;
        cfg.uav_stations = args.uav_stations;
        cfg.beam_correlation = args.beam_correlation;
        cfg.bc_weight = args.bc_weight;
        cfg.beam_head = args.beam_head.unwrap_or(if taught { BeamHeadArg::Structured } else { BeamHeadArg::Direct });
        if args.paper {
            cfg.beam_head = BeamHeadArg::Direct;
            cfg.teacher = sixdma_host::learn::teacher::TeacherConfig::OFF;
            cfg.beam_gradient = sixdma_host::learn::hdrl::BeamGradient::Critic;
            cfg.uav_shaping = 0.0;
        }
        if args.main_job {
            cfg = cfg.with_main_job_inputs();
            cfg.site_nominal_share = args.site_nominal_share.unwrap_or(cfg.site_nominal_share);
            cfg.teacher.episodes_per_round = args.teacher_episodes.unwrap_or(sixdma_host::learn::hdrl::MAIN_JOB_TEACHER_EPISODES);
            cfg.teacher.pose_plan = args.teacher_pose_plan.unwrap_or(true);
        }
        for l in [&mut cfg.layer1, &mut cfg.layer2] {
            l.actor_hidden = args.actor_hidden;
            l.critic_hidden = args.critic_hidden;
        }
        if args.actor_hidden != sixdma_core::scenario::ACTOR_HIDDEN {
            eprintln!(
                "warning: beam and 6DMA actors of width {} cannot be exported to this core build ({})",
                args.actor_hidden,
                sixdma_core::scenario::ACTOR_HIDDEN
            );
        }
        let dir = args.out.clone().unwrap_or_else(|| PathBuf::from(format!("runs/{}-seed{}", scheme_name(scheme), args.seed)));
        if dir.join("checkpoint.bin").exists() {
            return Err(format!("{} already holds a run; use --resume {} or another --out", dir.display(), dir.display()));
        }
        Run::new(&dir, cfg)?
    };
    run.train(stop, !args.quiet)?;
    let last = run.rows.last().cloned();
    Ok(match last {
        Some(r) => format!(
            "trained {} episodes into {}: last episode sum rate {:.4} bit/s/Hz, mean sensing SNR {:+.2} dB, {} hard violations, {} misses",
            run.episodes_done,
            run.dir.display(),
            r.sum_rate_bps_hz_mean,
            r.sensing_snr_db_mean,
            r.hard_violations,
            r.destination_misses
        ),
        None => match run.teacher_rows.iter().rev().find(|t| t.rollout != "polish") {
            Some(t) => format!(
                "teacher phase done into {} ({} rounds, {} labelled states): the last student rollouts reached {:.4} bit/s/Hz, mean sensing SNR {:+.2} dB, {} hard violations, {} misses",
                run.dir.display(),
                run.teacher_rows.len(),
                t.layer2_samples,
                t.sum_rate_bps_hz_mean,
                t.sensing_snr_db_mean,
                t.hard_violations,
                t.destination_misses
            ),
            None => format!("nothing to train in {}", run.dir.display()),
        },
    })
}

#[derive(Subcommand)]
enum FiguresCommand {
    /// Write DIR/jobs.txt (one shell command per line), DIR/jobs.deps and DIR/plan.json,
    /// and print the job list.
    Jobs {
        /// The CI configuration: 6 episodes, 2 seeds, two points per sweep, 2 evaluation
        /// episodes.
        #[arg(long)]
        quick: bool,
        /// Reward-learning episodes of the paper's line [default: 100, quick: 6].
        #[arg(long)]
        episodes: Option<u64>,
        /// DAgger rounds of the default method's teacher [default: 6, quick: 1].
        #[arg(long)]
        teacher_rounds: Option<u32>,
        /// Training seeds at the scenario's own point [default: 3, quick: 2].
        #[arg(long)]
        seeds: Option<u64>,
        /// The base scenario (TOML); every grid point overrides its P_max, T_r or pattern
        /// [default: the shipped scenarios/default.toml].
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// P_max grid in mW, comma-separated; must contain the scenario's P_max
        /// [default: 10,20,30,40,50; quick: 10,40].
        #[arg(long, value_delimiter = ',')]
        p_max_grid_mw: Option<Vec<u32>>,
        /// T_r grid in slots, comma-separated; must contain the scenario's T_r
        /// [default: 5,10,15,20,30; quick: 5,10].
        #[arg(long, value_delimiter = ',')]
        t_r_grid_slots: Option<Vec<u32>>,
        /// Output folder (one per scenario).
        #[arg(long, default_value = "results")]
        out: PathBuf,
    },
    /// Run one job (idempotent: a done job is skipped, training resumes its checkpoint).
    Job {
        /// Job id, e.g. proposed-p40-tr10-iso-s0-t6 (see DIR/jobs.txt).
        id: String,
        /// Output folder.
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// Evaluation episodes (seeds 1 000 000 …).
        #[arg(long, default_value_t = 20)]
        eval_episodes: u32,
    },
    /// Read every job's output and write the CSVs, figures (PNG, SVG) and RESULTS.md.
    Render {
        #[arg(long, default_value = "results")]
        out: PathBuf,
    },
    /// Check that every expected file exists and every CSV parses (nonzero exit if not).
    Check {
        #[arg(long, default_value = "results")]
        out: PathBuf,
    },
}

fn figures(action: &FiguresCommand) -> Result<String, String> {
    use sixdma_host::figures::plan::{BaseScenario, Method, Plan, PlanConfig};
    use sixdma_host::figures::{check, jobs, render};
    match action {
        FiguresCommand::Jobs { quick, episodes, teacher_rounds, seeds, scenario, p_max_grid_mw, t_r_grid_slots, out } => {
            let mut cfg = if *quick { PlanConfig::quick() } else { PlanConfig::full() };
            cfg.episodes = episodes.unwrap_or(cfg.episodes);
            cfg.seeds = seeds.unwrap_or(cfg.seeds);
            if let (Some(r), Method::Teacher { rounds, .. }) = (teacher_rounds, &mut cfg.teacher) {
                *rounds = *r;
            }
            if let Some(g) = p_max_grid_mw {
                cfg.p_max_grid_mw = g.clone();
            }
            if let Some(g) = t_r_grid_slots {
                cfg.t_r_grid_slots = g.clone();
            }
            if let Some(path) = scenario {
                let toml = std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
                cfg.scenario = Some(BaseScenario { file: path.display().to_string(), toml });
            }
            let plan = Plan::new(cfg)?;
            plan.write(out)?;
            Ok(plan.job_lines(out).trim_end().to_string())
        }
        FiguresCommand::Job { id, out, eval_episodes } => {
            use std::sync::atomic::{AtomicBool, Ordering};
            let stop = std::sync::Arc::new(AtomicBool::new(false));
            let flag = stop.clone();
            ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)).map_err(|e| format!("cannot install Ctrl-C handler: {e}"))?;
            jobs::run_job(id, out, *eval_episodes, stop)
        }
        FiguresCommand::Render { out } => {
            let files = render::render(out)?;
            Ok(format!("wrote {} files into {} (see {})", files.len(), out.display(), out.join("RESULTS.md").display()))
        }
        FiguresCommand::Check { out } => check::check(out),
    }
}

#[derive(Subcommand)]
enum ScenarioCommand {
    /// Feasibility report: per target the best sensing SNR at full power from the rest pose,
    /// whether Γ_min can be met, and whether communication-only beams would violate it.
    Check {
        /// Scenario TOML [default: the shipped scenarios/default.toml].
        file: Option<PathBuf>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
        /// Episodes of the optimiser under each scheme for the 6DMA value (0: skip it).
        #[arg(long, default_value_t = 4)]
        value_episodes: u32,
        /// First seed of those episodes.
        #[arg(long, default_value_t = 1_000_000)]
        value_seed: u64,
    },
    /// Print the shipped default scenario (TOML, with the reason for every value).
    Default,
    /// Draw one instance from a site's `[distribution]` and print it as a scenario file (TOML)
    /// that every other command takes; the same seed gives the same instance.
    Draw {
        /// Site TOML [default: the shipped scenarios/default.toml].
        file: Option<PathBuf>,
        /// Draw seed.
        #[arg(long)]
        seed: u64,
    },
    /// The planner's hover layout of a scenario's nominal instance, as the `uav.hover_layout_m`
    /// line a site file ships (the stations of observation layout 4, `train --uav-stations`).
    Layout {
        /// Scenario TOML [default: the shipped scenarios/default.toml].
        file: Option<PathBuf>,
        /// Also search over this many draws of the site's `[distribution]`: the layout, of
        /// the nominal instance's and each draw's own, that scores best on average once each
        /// instance's missions are assigned to it (0: the nominal instance's layout).
        #[arg(long, default_value_t = 0)]
        draws: u32,
        /// Seed of the first draw (draw i uses S + i); keep it apart from the evaluation
        /// draws (7 000 000 …) and the validation draws (2 000 000 …).
        #[arg(long, default_value_t = 3_000_000)]
        draw_seed: u64,
    },
    /// Map of the 6DMA value (the optimiser's proposed / fpa) over the rest normal's tilt
    /// towards +x and the targets' angular spread: DIR/sixdma_value_map.{png,svg,csv}.
    ValueMap {
        /// Scenario TOML [default: the shipped default scenario].
        file: Option<PathBuf>,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Episodes of the optimiser per scheme and point.
        #[arg(long, default_value_t = 2)]
        episodes: u32,
        /// Rest tilts, degrees.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true, default_values_t = vec![-20.0, -10.0, 0.0, 10.0, 20.0])]
        tilts_deg: Vec<f64>,
        /// Factors on the targets' horizontal offsets from the mast.
        #[arg(long, value_delimiter = ',', default_values_t = vec![0.5, 1.0, 2.0, 4.0])]
        spreads: Vec<f64>,
    },
}

/// Exit status for malformed input.
const EXIT_BAD_INPUT: u8 = 2;

/// `sixdma standing`: measure, write OUT/standing.json and OUT/STANDING.md, rewrite the
/// README's block.
fn standing(run: &str, out: &std::path::Path, readme: &std::path::Path) -> Result<String, String> {
    use sixdma_host::standing;
    let exe = std::env::current_exe().map_err(|e| format!("cannot find this binary: {e}"))?;
    let readme_text = std::fs::read_to_string(readme).map_err(|e| format!("{}: {e}", readme.display()))?;
    // Fail before ten minutes of evaluation, not after.
    standing::readme_block_of(&readme_text)?;
    let st = standing::measure(&exe, run, &out.join("scenarios"), std::path::Path::new("scenarios/default.toml"))?;
    let json = serde_json::to_string_pretty(&st).map_err(|e| e.to_string())?;
    std::fs::write(out.join("standing.json"), json + "\n").map_err(|e| format!("{}: {e}", out.display()))?;
    std::fs::write(out.join("STANDING.md"), st.markdown()).map_err(|e| format!("{}: {e}", out.display()))?;
    std::fs::write(readme, standing::with_readme_block(&readme_text, &st)?).map_err(|e| format!("{}: {e}", readme.display()))?;
    Ok(format!("wrote {0}/standing.json, {0}/STANDING.md and the table in {1}", out.display(), readme.display()))
}

/// A run's resolved configuration (RUN/config.json).
fn run_config(run: &std::path::Path) -> Result<sixdma_host::learn::hdrl::TrainConfig, String> {
    let text = std::fs::read_to_string(run.join("config.json")).map_err(|e| format!("cannot read {}/config.json: {e}", run.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("config.json: {e}"))
}

fn read_input(path: &PathBuf) -> Result<String, String> {
    if path.as_os_str() == "-" {
        let mut text = String::new();
        std::io::stdin().read_to_string(&mut text).map_err(|e| format!("cannot read standard input: {e}"))?;
        Ok(text)
    } else {
        std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))
    }
}

/// `sixdma scenario layout`: the `uav.hover_layout_m` line, and how it was chosen.
fn layout_command(
    site: &sixdma_host::scenario::file::ScenarioFile,
    scenario: &sixdma_core::scenario::Scenario,
    draws: u32,
    draw_seed: u64,
) -> Result<String, String> {
    let line = |layout: &[sixdma_core::Vec3]| {
        let points: Vec<String> = layout.iter().map(|p| format!("[{:.3}, {:.3}, {:.3}]", p.x, p.y, p.z)).collect();
        format!("hover_layout_m = [{}]", points.join(", "))
    };
    if draws == 0 {
        let plan = sixdma_host::reference::planner::hover_plan(scenario, scenario.limits.sensing_snr_min as f64)?;
        return Ok(format!(
            "# the planner's hover layout of the nominal instance (score {:.4}: bit/s/Hz × hover share {:.3}; {} optimiser calls)\n{}",
            plan.score,
            plan.hover_share,
            plan.evaluations,
            line(&plan.stations_m)
        ));
    }
    if site.distribution.is_none() {
        return Err("`--draws` needs a scenario with a `[distribution]` table".into());
    }
    let mut instances = Vec::new();
    for i in 0..draws as u64 {
        instances.push(sixdma_host::scenario::site::draw(site, draw_seed + i)?.instance.to_scenario()?);
    }
    let found = sixdma_host::reference::planner::site_layout(scenario, &instances)?;
    let best = found.best;
    let which = if best == 0 { "the nominal instance's".to_string() } else { format!("draw {}'s", draw_seed + best as u64 - 1) };
    Ok(format!(
        "# the site layout: {which} hover layout, mean score {:.4} over the nominal instance and {draws} draws from seed {draw_seed}\n# (the nominal instance's own layout: {:.4}; the {} candidates: {:.4} … {:.4})\n{}",
        found.candidate_scores[best],
        found.candidate_scores[0],
        found.candidate_scores.len(),
        found.candidate_scores.iter().cloned().fold(f64::INFINITY, f64::min),
        found.candidate_scores.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
        line(&found.layout_m)
    ))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Channel { input } => read_input(input)
            .and_then(|text| sixdma_host::slot::state::channel_command(&text))
            .and_then(|report| serde_json::to_string_pretty(&report).map_err(|e| e.to_string())),
        Command::Beams { input } => read_input(input)
            .and_then(|text| sixdma_host::slot::beams::beams_command(&text))
            .and_then(|report| serde_json::to_string_pretty(&report).map_err(|e| e.to_string())),
        Command::Scenario { action: ScenarioCommand::Check { file, json, value_episodes, value_seed } } => {
            sixdma_host::scenario::file::load(file.as_deref()).and_then(|(_, scenario)| {
                let report = sixdma_host::scenario::feasibility::check(&scenario)?;
                let value =
                    if *value_episodes > 0 { Some(evaluate::value::sixdma_value(&scenario, *value_episodes, *value_seed)?) } else { None };
                if *json {
                    let mut v = serde_json::to_value(&report).map_err(|e| e.to_string())?;
                    v["sixdma_value"] = serde_json::to_value(&value).map_err(|e| e.to_string())?;
                    serde_json::to_string_pretty(&v).map_err(|e| e.to_string())
                } else {
                    let mut text = sixdma_host::scenario::feasibility::render(&report);
                    if let Some(v) = &value {
                        text.push_str(&evaluate::value::render_value(v));
                    }
                    Ok(text.trim_end().to_string())
                }
            })
        }
        Command::Baseline { policy, scheme, scenario, episodes, seed } => {
            sixdma_host::scenario::file::load(scenario.as_deref()).and_then(|(_, s)| {
                let mut lines = Vec::new();
                for i in 0..*episodes {
                    let summary = sixdma_host::reference::baselines::run_episode(s, (*scheme).into(), *policy, seed + i)?;
                    lines.push(serde_json::to_string(&summary).map_err(|e| e.to_string())?);
                }
                Ok(lines.join("\n"))
            })
        }
        Command::Bound { scenario, scheme, episodes, seed, optimizer, json } => sixdma_host::scenario::file::load(scenario.as_deref())
            .and_then(|(_, s)| {
                let rows = sixdma_host::reference::bound::bounds(&s, (*scheme).into(), *episodes, *seed, *optimizer)?;
                if *json {
                    rows.iter()
                        .map(|r| serde_json::to_string(r).map_err(|e| e.to_string()))
                        .collect::<Result<Vec<_>, _>>()
                        .map(|l| l.join("\n"))
                } else {
                    Ok(sixdma_host::reference::bound::render(&rows))
                }
            }),
        Command::Train(args) => train(args),
        Command::Figures { action } => figures(action),
        Command::Standing { run, out, readme } => standing(run, out, readme),
        Command::Export { run } => (|| {
            let cfg = run_config(run)?;
            let files = sixdma_host::learn::export::export_run(run, cfg.scheme()?, cfg.uav_layout(), cfg.stations_m()?)?;
            Ok(files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join("\n"))
        })(),
        Command::Eval {
            run,
            episodes,
            seed,
            numeric,
            no_baselines,
            json,
            decompose,
            head_search_probes,
            no_pose_plan,
            scenario,
            csi_error_db,
            position_error_m,
            error_seed,
            draws,
            draw_seed,
            plot,
            active_uavs,
        } => (|| {
            evaluate::episodes::set_pose_plan(!*no_pose_plan);
            let errors = sixdma_host::scenario::perception::InputErrors {
                csi_error_db: *csi_error_db,
                position_error_m: *position_error_m,
                seed: *error_seed,
            };
            errors.validate()?;
            // Read once: the run's scenario unless --scenario is given, and its scheme for the bound.
            let scenario_arg_given = scenario.is_some();
            let mut cfg = None;
            let scenario_toml = match scenario {
                Some(p) => std::fs::read_to_string(p).map_err(|e| format!("cannot read {}: {e}", p.display()))?,
                None => cfg.insert(run_config(run)?).scenario_toml.clone(),
            };
            let site = sixdma_host::scenario::file::ScenarioFile::parse(&scenario_toml)?;
            let mut scenario = site.to_scenario()?;
            if let Some(k) = active_uavs {
                scenario = scenario.with_active_uavs(*k as usize);
                scenario.validate().map_err(|e| format!("--active-uavs {k}: {e}"))?;
            }
            let mode = if numeric == "fixed" {
                sixdma_core::controller::InferenceMode::Fixed
            } else {
                sixdma_core::controller::InferenceMode::F32
            };
            if let Some(n) = draws {
                if site.distribution.is_none() {
                    let whose = if scenario_arg_given { "--scenario's file" } else { "the run's scenario" };
                    return Err(format!(
                        "--draws needs a site with a `[distribution]` table, and {whose} has none: pass --scenario SITE.toml"
                    ));
                }
                let (rows, summary) = evaluate::draws::evaluate_draws(&run.join("weights"), &site, *n, *draw_seed, mode)?;
                if let Some(dir) = plot {
                    let files = evaluate::draws::plot_draws(dir, &rows, &summary, &run.display().to_string())?;
                    eprintln!("wrote {}", files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "));
                }
                return if *json {
                    let mut lines = rows.iter().map(serde_json::to_string).collect::<Result<Vec<_>, _>>().map_err(|e| e.to_string())?;
                    lines.push(serde_json::to_string(&summary).map_err(|e| e.to_string())?);
                    Ok(lines.join("\n"))
                } else {
                    Ok(evaluate::draws::render_draws(&rows, &summary).trim_end().to_string())
                };
            }
            if *decompose && !errors.is_none() {
                return Err("--decompose runs on perfect information: drop --csi-error-db / --position-error-m".into());
            }
            if *decompose {
                let d = evaluate::decompose::decompose(&run.join("weights"), scenario, *episodes, *seed, mode, *head_search_probes)?;
                return if *json {
                    serde_json::to_string_pretty(&d).map_err(|e| e.to_string())
                } else {
                    Ok(evaluate::decompose::render_decomposition(&d).trim_end().to_string())
                };
            }
            let rows =
                evaluate::episodes::evaluate_with_errors(&run.join("weights"), scenario, *episodes, *seed, mode, !*no_baselines, errors)?;
            // The ceiling beside its bound on the same episodes (the bound needs no decisions).
            let bound = if *no_baselines {
                None
            } else {
                let scheme = match cfg {
                    Some(c) => c.scheme()?,
                    None => run_config(run)?.scheme()?,
                };
                let b = sixdma_host::reference::bound::bounds(&scenario, scheme, *episodes as u64, *seed, false)?;
                Some(b.iter().map(|r| r.upper_bound_sum_rate_bps_hz).sum::<f32>() / b.len().max(1) as f32)
            };
            let optimizer = rows.iter().find(|r| r.policy == "optimizer").map(|r| r.mean_sum_rate_bps_hz);
            if *json {
                let mut lines: Vec<String> = rows.iter().map(|r| serde_json::to_string(r).unwrap_or_default()).collect();
                if let (Some(b), Some(o)) = (bound, optimizer) {
                    lines.push(
                        serde_json::json!({"policy": "upper bound", "upper_bound_sum_rate_bps_hz": b, "optimizer_over_bound": o / b})
                            .to_string(),
                    );
                }
                Ok(lines.join("\n"))
            } else {
                let mut text = evaluate::episodes::render(&rows).trim_end().to_string();
                if let (Some(b), Some(o)) = (bound, optimizer) {
                    text.push_str(&format!("\nupper bound (sixdma bound) {b:.4} b/s/Hz; optimizer / bound: {:.3}", o / b));
                }
                Ok(text)
            }
        })(),
        Command::Scenario { action: ScenarioCommand::ValueMap { file, out, episodes, tilts_deg, spreads } } => (|| {
            let text = match file {
                Some(p) => std::fs::read_to_string(p).map_err(|e| format!("cannot read {}: {e}", p.display()))?,
                None => sixdma_host::scenario::file::DEFAULT_TOML.to_string(),
            };
            let f = sixdma_host::scenario::file::ScenarioFile::parse(&text)?;
            let points = evaluate::value::value_map(&f, tilts_deg, spreads, *episodes, 1_000_000)?;
            std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
            let mut csv = String::from("rest_tilt_deg,target_spread,fpa_bps_hz,proposed_bps_hz,proposed_over_fpa\n");
            for p in &points {
                csv.push_str(&format!("{},{},{},{},{}\n", p.rest_tilt_deg, p.target_spread, p.fpa_bps_hz, p.proposed_bps_hz, p.value));
            }
            std::fs::write(out.join("sixdma_value_map.csv"), csv).map_err(|e| e.to_string())?;
            let source = file.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| "the default scenario".into());
            let values = spreads
                .iter()
                .flat_map(|s| tilts_deg.iter().map(move |t| (*s, *t)))
                .map(|(s, t)| {
                    points.iter().find(|p| p.rest_tilt_deg == t && p.target_spread == s).map(|p| p.value as f64).unwrap_or(f64::NAN)
                })
                .collect();
            let plot = sixdma_host::plots::HeatPlot {
                title: "6DMA value at the optimiser: proposed / fpa sum rate".into(),
                subtitle: format!("{source}; {episodes} episodes per scheme and point from seed 1000000"),
                x_label: "rest tilt of the surface normal towards +x (deg)".into(),
                y_label: "targets' angular spread (× their horizontal offsets)".into(),
                xs: tilts_deg.clone(),
                ys: spreads.clone(),
                values,
            };
            let files = sixdma_host::plots::save_heat(out, "sixdma_value_map", &plot)?;
            let names: Vec<String> = files.iter().map(|p| p.display().to_string()).collect();
            Ok(format!("wrote {} and sixdma_value_map.csv ({} points)", names.join(", "), points.len()))
        })(),
        Command::Scenario { action: ScenarioCommand::Draw { file, seed } } => {
            sixdma_host::scenario::file::load(file.as_deref()).and_then(|(site, _)| {
                if site.distribution.is_none() {
                    return Err("this scenario has no `[distribution]` table: it is a fixed instance already".into());
                }
                let d = sixdma_host::scenario::site::draw(&site, *seed)?;
                let source = file.as_ref().map_or("the shipped default site".to_string(), |p| p.display().to_string());
                sixdma_host::scenario::site::render_instance(&d, &source)
            })
        }
        Command::Scenario { action: ScenarioCommand::Layout { file, draws, draw_seed } } => {
            sixdma_host::scenario::file::load(file.as_deref())
                .and_then(|(site, scenario)| layout_command(&site, &scenario, *draws, *draw_seed))
        }
        Command::Scenario { action: ScenarioCommand::Default } => Ok(sixdma_host::scenario::file::DEFAULT_TOML.trim_end().to_string()),
    };
    match result {
        Ok(json) => {
            println!("{json}");
            ExitCode::SUCCESS
        }
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::from(EXIT_BAD_INPUT)
        }
    }
}
