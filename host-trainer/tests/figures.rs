//! `sixdma figures`: job ids, the plan's coverage, render + check on synthetic job outputs,
//! and the jobs themselves on tiny settings.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use sixdma_core::blob::Scheme;
use sixdma_host::evaluate::episodes::EpisodeEval;
use sixdma_host::figures::jobs::*;
use sixdma_host::figures::manifest::{CSV_FILES, DRAWS_FILES, FIGURES, expected_files};
use sixdma_host::figures::outputs::*;
use sixdma_host::figures::plan::*;
use sixdma_host::figures::tables::{FractionRow, ValueRow};
use sixdma_host::figures::{check, render};
use sixdma_host::learn::hdrl::EpisodeRow;
use sixdma_host::reference::baselines::Policy;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sixdma-figures-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn job_ids_are_unique_and_parse_back() {
    for cfg in [PlanConfig::full(), PlanConfig::quick()] {
        let plan = Plan::new(cfg).unwrap();
        let unique: BTreeSet<&String> = plan.jobs.iter().collect();
        assert_eq!(unique.len(), plan.jobs.len(), "duplicate job ids");
        for id in &plan.jobs {
            assert_eq!(&Job::parse(id).unwrap().id(), id);
        }
    }
    let j = Job::parse("rotation-only-p40-tr10-3gpp-s2-e1000").unwrap();
    assert_eq!(
        j,
        Job::Train {
            scheme: Scheme::RotationOnly,
            point: GridPoint { p_max_mw: 40, t_r_slots: 10, pattern: Pattern::ThreeGpp },
            seed: 2,
            method: Method::Reward { episodes: 1000 }
        }
    );
    assert_eq!(
        Job::parse("td3-p40-tr10-iso-s0-t6").unwrap(),
        Job::Train { scheme: Scheme::Td3, point: DEFAULT_POINT, seed: 0, method: Method::teacher(6) }
    );
    assert_eq!(
        Job::parse("fpa-p40-tr10-iso-s0-t1.2.50").unwrap(),
        Job::Train {
            scheme: Scheme::Fpa,
            point: DEFAULT_POINT,
            seed: 0,
            method: Method::Teacher { rounds: 1, episodes: 2, fit_steps: 50 }
        }
    );
    assert_eq!(
        Job::parse("optimizer-p10-tr10-iso").unwrap(),
        Job::Baseline { policy: Policy::Optimizer, scheme: Scheme::Proposed, point: GridPoint { p_max_mw: 10, ..DEFAULT_POINT } }
    );
    assert_eq!(
        Job::parse("optimizer-rotation-only-p10-tr10-iso").unwrap(),
        Job::Baseline { policy: Policy::Optimizer, scheme: Scheme::RotationOnly, point: GridPoint { p_max_mw: 10, ..DEFAULT_POINT } }
    );
    assert_eq!(Job::parse("errors-t6").unwrap(), Job::Errors { method: Method::teacher(6) });
    assert_eq!(Job::parse("onectl-t6").unwrap(), Job::OneController { method: Method::teacher(6), site: false });
    assert_eq!(Job::parse("draws-t6-n100").unwrap(), Job::Draws { method: Method::teacher(6), draws: 100, site: false });
    assert_eq!(Job::parse("site-t28.20.3000").unwrap(), Job::Site { method: SITE_TEACHER });
    assert_eq!(Job::parse("onectl-site-t28.20.3000").unwrap(), Job::OneController { method: SITE_TEACHER, site: true });
    assert_eq!(Job::parse("draws-site-t28.20.3000-n100").unwrap(), Job::Draws { method: SITE_TEACHER, draws: 100, site: true });
    for bad in [
        "",
        "proposed",
        "proposed-p040-tr10-iso-s0-e6",
        "nope-p40-tr10-iso-s0-e6",
        "proposed-p40-tr10-omni-s0-e6",
        "latency-e6",
        "optimizer-p40-tr10",
        "trajectory-e6-x",
        "proposed-p40-tr10-iso-s0-t6.10.3000",
        "proposed-p40-tr10-iso-s0-x6",
        "optimizer-proposed-p40-tr10-iso",
        "optimizer-nope-p40-tr10-iso",
        "draws-t6-n0",
        "draws-t6",
        "onectl",
        "site",
        "site-x6",
        "onectl-site",
        "draws-site-t6",
        "onectl-fleet-t6",
    ] {
        assert!(Job::parse(bad).is_err(), "`{bad}` parsed");
    }
}

#[test]
fn the_full_plan_has_the_issue_grid() {
    let plan = Plan::new(PlanConfig::full()).unwrap();
    let jobs = plan.parsed().unwrap();
    let taught = jobs.iter().filter(|j| matches!(j, Job::Train { method: Method::Teacher { .. }, .. })).count();
    // 5 schemes × 9 points (P_max and T_r sweeps share (40, 10)) + 2 more proposed seeds + 3GPP.
    assert_eq!(taught, 5 * 9 + 2 + 1);
    // The paper's method: the proposed scheme at the 5 P_max points + 2 more seeds.
    let rewarded =
        jobs.iter().filter(|j| matches!(j, Job::Train { scheme: Scheme::Proposed, method: Method::Reward { episodes: 100 }, .. })).count();
    assert_eq!(rewarded, 5 + 2);
    assert_eq!(jobs.iter().filter(|j| matches!(j, Job::Train { .. })).count(), taught + rewarded);
    // Each scheme's ceiling at every point (td3 shares the proposed one), and the heuristic.
    assert_eq!(jobs.iter().filter(|j| matches!(j, Job::Baseline { .. })).count(), 10 * 5);
    assert!(plan.jobs.contains(&"proposed-p40-tr10-iso-s0-t6".to_string()));
    assert!(plan.jobs.contains(&"optimizer-fpa-p10-tr10-iso".to_string()));
    assert_eq!(plan.config.eval_episodes, 20);
    // The shipped default is a site: Figs. 8–9's one controller and the held-out draws are the
    // site controller's, trained as the main job trains it.
    for id in ["site-t28.20.3000", "onectl-site-t28.20.3000", "draws-site-t28.20.3000-n100"] {
        assert!(plan.jobs.contains(&id.to_string()), "{id}");
    }
    assert!(!plan.jobs.iter().any(|j| j == "onectl-t6" || j == "draws-t6-n100"), "{:?}", plan.jobs);
    let cfg = site_config(SITE_TEACHER, 0, sixdma_host::scenario::file::DEFAULT_TOML.to_string());
    assert!(cfg.site_draws && cfg.presence && cfg.shared_uav_actor && cfg.uav_stations && cfg.site_nominal_share == 0.25);
    assert_eq!((cfg.teacher.rounds, cfg.teacher.episodes_per_round, cfg.teacher.fit_steps, cfg.teacher.polish_steps), (28, 20, 3000, 3000));
}

#[test]
fn the_quick_plan_covers_every_figure_and_orders_dependencies() {
    let cfg = PlanConfig::quick();
    let plan = Plan::new(cfg.clone()).unwrap();
    let jobs = plan.parsed().unwrap();
    let has = |j: &Job| jobs.contains(j);
    let (teacher, reward) = (cfg.teacher, Method::Reward { episodes: cfg.episodes });
    for seed in 0..cfg.seeds {
        for method in [teacher, reward] {
            let j = Job::Train { scheme: Scheme::Proposed, point: DEFAULT_POINT, seed, method };
            assert!(has(&j), "convergence input {}", j.id());
        }
    }
    let sweep: Vec<GridPoint> = cfg
        .p_max_grid_mw
        .iter()
        .map(|&p| GridPoint { p_max_mw: p, ..DEFAULT_POINT })
        .chain(cfg.t_r_grid_slots.iter().map(|&t| GridPoint { t_r_slots: t, ..DEFAULT_POINT }))
        .collect();
    let three_gpp = GridPoint { pattern: Pattern::ThreeGpp, ..DEFAULT_POINT };
    for point in sweep.iter().chain([&three_gpp]) {
        assert!(has(&Job::Baseline { policy: Policy::Heuristic, scheme: Scheme::Proposed, point: *point }));
        for scheme in CEILING_SCHEMES {
            assert!(has(&Job::Baseline { policy: Policy::Optimizer, scheme, point: *point }));
        }
    }
    for point in &sweep {
        for scheme in SCHEMES {
            assert!(has(&Job::Train { scheme, point: *point, seed: 0, method: teacher }));
        }
        let paper_line = has(&Job::Train { scheme: Scheme::Proposed, point: *point, seed: 0, method: reward });
        assert_eq!(paper_line, point.t_r_slots == DEFAULT_POINT.t_r_slots, "{point:?}");
    }
    assert!(has(&Job::Train { scheme: Scheme::RotationOnly, point: three_gpp, seed: 0, method: teacher }));
    assert!(has(&Job::Errors { method: teacher }));
    // Issue 22: one controller across P_max, and held-out draws of the default's distribution.
    assert!(has(&Job::Site { method: teacher }));
    assert!(has(&Job::OneController { method: teacher, site: true }));
    assert!(has(&Job::Draws { method: teacher, draws: DRAWS_QUICK, site: true }));
    for (i, j) in jobs.iter().enumerate() {
        for dep in j.depends_on(DEFAULT_POINT) {
            let at = jobs.iter().position(|k| *k == dep).unwrap_or_else(|| panic!("{} depends on missing {}", j.id(), dep.id()));
            assert!(at < i, "{} listed before its dependency {}", j.id(), dep.id());
        }
    }
    assert!(jobs.iter().any(|j| matches!(j, Job::Latency { .. })) && jobs.iter().any(|j| matches!(j, Job::Trajectory { .. })));
    // The job list is one command per job, naming the folder and evaluation episodes.
    let lines = plan.job_lines(Path::new("results"));
    assert_eq!(lines.lines().count(), jobs.len());
    assert!(lines.lines().all(|l| l.starts_with("sixdma figures job ") && l.ends_with("--out results --eval-episodes 2")));
}

#[test]
fn grid_points_override_the_base_scenario() {
    let default = sixdma_host::scenario::file::DEFAULT_TOML;
    let s = GridPoint { p_max_mw: 10, t_r_slots: 5, pattern: Pattern::ThreeGpp }.scenario(default).unwrap();
    assert!((s.limits.tx_power_w_max - 0.010).abs() < 1e-9);
    assert_eq!(s.sixdma_period_slots, 5);
    assert_eq!(s.radio.pattern, sixdma_core::channel::ElementPattern::ThreeGpp);
    let d = DEFAULT_POINT.scenario(default).unwrap();
    assert_eq!(d, sixdma_host::scenario::file::ScenarioFile::default_file().to_scenario().unwrap());
    assert_eq!(PlanConfig::full().default_point().unwrap(), DEFAULT_POINT);

    // Another base scenario: its own point is the default point, the pattern point flips.
    let sectors = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/sectors.toml")).unwrap();
    let cfg =
        PlanConfig { scenario: Some(BaseScenario { file: "scenarios/sectors.toml".into(), toml: sectors.clone() }), ..PlanConfig::quick() };
    let own = cfg.default_point().unwrap();
    assert_eq!(own.pattern, Pattern::ThreeGpp);
    assert_eq!(cfg.pattern_point().unwrap().pattern, Pattern::Isotropic);
    let base = sixdma_host::scenario::file::ScenarioFile::parse(&sectors).unwrap().to_scenario().unwrap();
    assert_eq!(own.scenario(&sectors).unwrap(), base);
    let plan = Plan::new(cfg.clone()).unwrap();
    assert!(plan.jobs.contains(&"rotation-only-p40-tr10-iso-s0-t1.1.50".to_string()), "{:?}", plan.jobs);
    // No distribution in that file: no held-out draws to plot.
    assert!(!plan.parsed().unwrap().iter().any(|j| matches!(j, Job::Draws { .. } | Job::Site { .. })), "{:?}", plan.jobs);
    assert!(plan.jobs.contains(&"onectl-t1.1.50".to_string()), "{:?}", plan.jobs);
    // A grid without the scenario's own point is refused, naming it.
    let err = Plan::new(PlanConfig { p_max_grid_mw: vec![10, 20], ..cfg.clone() }).unwrap_err();
    assert!(err.contains("P_max 40 mW"), "{err}");
    // A folder holding one scenario's plan refuses another's.
    let out = tmp("two-scenarios");
    plan.write(&out).unwrap();
    let err = Plan::new(PlanConfig::quick()).unwrap().write(&out).unwrap_err();
    assert!(err.contains("another scenario") && err.contains("sectors"), "{err}");
    let _ = std::fs::remove_dir_all(&out);
}

fn write<T: serde::Serialize>(path: &Path, value: &T) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, serde_json::to_string(value).unwrap()).unwrap();
}

fn episode(seed: u64, rate: f32) -> EpisodeEval {
    EpisodeEval {
        seed,
        sum_rate_bps_hz: rate,
        sensing_snr_db: 0.5,
        hard_violations: 0,
        destination_misses: 0,
        slots: 60,
        sensing_shortfall_slots: 3,
    }
}

/// Every job's output files, made up, as the jobs would write them.
fn synthesize(out: &Path, plan: &Plan) {
    let k = plan.config.eval_episodes;
    for job in plan.parsed().unwrap() {
        let id = job.id();
        let dir = job_dir(out, &id);
        match job {
            Job::Train { scheme, point, seed, method } => {
                let episodes = match method {
                    Method::Reward { episodes } => episodes,
                    Method::Teacher { rounds, .. } => rounds as u64,
                };
                let per_episode =
                    (0..k as u64).map(|e| episode(EVAL_SEED + e, 0.01 + 0.001 * e as f32 + point.p_max_mw as f32 * 1e-4)).collect();
                write(&dir.join("eval.json"), &EvalOutput::learned(&id, scheme, method, point, seed, per_episode));
                let run = run_dir(out, &id);
                std::fs::create_dir_all(&run).unwrap();
                if let Method::Teacher { rounds, .. } = method {
                    let mut w = csv::Writer::from_path(run.join("teacher.csv")).unwrap();
                    for round in 0..=rounds {
                        w.serialize(sixdma_host::learn::teacher::RoundRow {
                            round,
                            rollout: if round == 0 { "teacher".into() } else { "polish".into() },
                            sum_rate_bps_hz_mean: 1.0,
                            sensing_snr_db_mean: 1.0,
                            hard_violations: 0,
                            destination_misses: 0,
                            layer2_samples: 10,
                            layer1_samples: 1,
                            fit_loss_l2: 0.1,
                            fit_loss_l1: 0.1,
                            validation_sum_rate_bps_hz: 1.0 + round as f32 * 0.5,
                            validation_gamma_met: 1.0,
                            validation_fraction: 0.5 + 0.4 * round as f32,
                            kept: true,
                            seconds: 2.0,
                            label_ms_per_state: 1.0,
                        })
                        .unwrap();
                    }
                    w.flush().unwrap();
                }
                let mut w = csv::Writer::from_path(run.join("metrics.csv")).unwrap();
                for ep in 0..episodes {
                    w.serialize(EpisodeRow {
                        episode: ep,
                        noise_std: 0.5,
                        reward_uav_mean: 1.0,
                        reward_beam: 30.0 + ep as f32,
                        reward_sixdma: 1.0 + seed as f32,
                        sum_rate_bps_hz_mean: 0.01 * (ep + 1) as f32,
                        sensing_snr_db_mean: -1.0,
                        sensing_snr_db_min: -2.0,
                        sensing_shortfall_slots: 10,
                        hard_violations: 0,
                        collision_proposals: 0,
                        blocking_proposals: 0,
                        shield_interventions: 1,
                        destination_misses: 0,
                        critic_loss_l2: 0.1,
                        actor_loss_l2: -0.1,
                        critic_loss_l1: 0.1,
                        actor_loss_l1: -0.1,
                        slots_per_s: 80.0,
                    })
                    .unwrap();
                }
                w.flush().unwrap();
            }
            Job::Baseline { policy, scheme, point } => {
                let rate = match (policy, scheme) {
                    (Policy::Heuristic, _) => 0.03,
                    (_, Scheme::Fpa) => 1.5,
                    _ => 1.8,
                };
                let per_episode = (0..k as u64).map(|e| episode(EVAL_SEED + e, rate)).collect();
                write(&dir.join("eval.json"), &EvalOutput::baseline(&id, policy, scheme, point, per_episode));
            }
            Job::Latency { .. } => {
                let rows = ["UAV agent 1", "UAV agent 2", "UAV agent 3", "UAV agent 4", "Beamforming agent", "6DMA agent"]
                    .iter()
                    .flat_map(|a| {
                        ["f32", "fixed"].map(|n| LatencyRow {
                            agent: a.to_string(),
                            numeric: n.into(),
                            samples: 100,
                            latency_us_avg: 4.0,
                            latency_us_median: 3.0,
                            latency_us_p99: 9.0,
                            latency_us_max: 50.0,
                        })
                    })
                    .collect();
                write(&dir.join("latency.json"), &LatencyOutput { id: id.clone(), weights: "random (test)".into(), rows });
            }
            Job::Trajectory { .. } => {
                let flight = |policy: &str, dx: f32| Flight {
                    policy: policy.into(),
                    slots: (0..=60)
                        .map(|t| TrajectorySlot {
                            slot: t,
                            uav_m: (0..4).map(|m| [-200.0 + 6.0 * t as f32 + dx, -150.0 + 40.0 * m as f32, 250.0 - t as f32]).collect(),
                            surface_center_m: [0.0, 0.0, 200.0],
                            surface_rotation_rad: [0.0; 3],
                        })
                        .collect(),
                };
                write(
                    &dir.join("trajectory.json"),
                    &TrajectoryOutput {
                        id: id.clone(),
                        eval_seed: EVAL_SEED,
                        targets_m: vec![[12.0, 8.0, 215.0], [-10.0, 12.0, 218.0], [4.0, -14.0, 212.0]],
                        uav_end_m: (0..4).map(|m| [160.0, -150.0 + 40.0 * m as f32, 190.0]).collect(),
                        flights: vec![flight("learned (x)", 0.0), flight("optimizer", 5.0)],
                    },
                );
            }
            Job::Site { .. } => {}
            Job::OneController { method, .. } => {
                // The default run's blobs at every P_max point: below each point's own run.
                let points = plan
                    .config
                    .p_points()
                    .unwrap()
                    .into_iter()
                    .map(|point| {
                        let per_episode = (0..k as u64).map(|e| episode(EVAL_SEED + e, 0.005 + point.p_max_mw as f32 * 1e-4)).collect();
                        let mut e = EvalOutput::learned(&id, Scheme::Proposed, method, point, 0, per_episode);
                        e.method = ONE_CONTROLLER.into();
                        e
                    })
                    .collect();
                let weights = Job::Site { method }.id();
                write(&dir.join("one_controller.json"), &OneControllerOutput { id: id.clone(), weights, points });
            }
            Job::Draws { draws, .. } => {
                write(
                    &dir.join("draws.json"),
                    &DrawsOutput {
                        id: id.clone(),
                        weights: "x".into(),
                        summary: sixdma_host::evaluate::draws::DrawsSummary {
                            draws,
                            first_draw_seed: DRAW_SEED,
                            numeric: "f32".into(),
                            mean_fraction_of_optimizer: 0.8,
                            worst_fraction_of_optimizer: 0.5,
                            p10_fraction_of_optimizer: 0.6,
                            worst_draw_seed: DRAW_SEED + 1,
                            learned_mean_sum_rate_bps_hz: 1.6,
                            optimizer_mean_sum_rate_bps_hz: 2.0,
                            sensing_met_fraction: 0.99,
                            optimizer_sensing_met_fraction: 1.0,
                            hard_violations: 0,
                            destination_misses: 0,
                            optimizer_hard_violations: 0,
                            optimizer_destination_misses: 0,
                            redraws: 0,
                        },
                    },
                );
                for f in DRAWS_FILES {
                    std::fs::write(dir.join(f), format!("synthetic {f}")).unwrap();
                }
            }
            Job::Errors { .. } => {
                let levels = ERROR_LEVELS
                    .iter()
                    .enumerate()
                    .map(|(i, &(csi_error_db, position_error_m))| ErrorLevel {
                        csi_error_db,
                        position_error_m,
                        rows: ["learned (f32)", "heuristic", "optimizer"]
                            .iter()
                            .map(|p| sixdma_host::evaluate::episodes::EvalRow {
                                policy: p.to_string(),
                                episodes: k,
                                mean_sum_rate_bps_hz: 1.0 - 0.1 * i as f32,
                                mean_sensing_snr_db: 1.0,
                                sensing_met_fraction: 1.0 - 0.05 * i as f32,
                                hard_violations: 0,
                                destination_misses: 0,
                            })
                            .collect(),
                    })
                    .collect();
                write(&dir.join("errors.json"), &ErrorsOutput { id: id.clone(), weights: "x".into(), error_seed: ERROR_SEED, levels });
            }
        }
        write(&dir.join("done.json"), &Done { id, eval_episodes: k, wall_s: 0.0 });
    }
}

#[test]
fn render_on_synthetic_outputs_writes_every_file_and_check_catches_damage() {
    let out = tmp("render");
    let plan = Plan::new(PlanConfig::quick()).unwrap();
    plan.write(&out).unwrap();

    // Nothing run yet: render names the missing jobs.
    let err = render::render(&out).unwrap_err();
    assert!(err.contains(&plan.jobs[0]) && err.contains(&plan.jobs[plan.jobs.len() - 1]), "{err}");
    assert!(check::check(&out).is_err());

    synthesize(&out, &plan);
    render::render(&out).unwrap();
    for f in expected_files() {
        assert!(out.join(&f).metadata().map(|m| m.len() > 0).unwrap_or(false), "{f} not written");
    }
    let summary = check::check(&out).unwrap();
    assert!(summary.contains("10 CSVs parse"), "{summary}");
    let md = std::fs::read_to_string(out.join("RESULTS.md")).unwrap();
    for f in FIGURES {
        assert!(md.contains(&format!("({f}.png)")), "RESULTS.md does not embed {f}");
    }
    assert!(md.contains("0.185") && md.contains("wins and loses") && md.contains("--quick"));
    assert!(md.contains("## The ceilings against the upper bound") && md.contains("ceiling / bound: proposed"), "{md}");
    let pmax = std::fs::read_to_string(out.join("pmax_sweep.csv")).unwrap();
    // 2 points × (5 schemes + the paper's method + the heuristic + 4 ceilings + the one
    // controller) rows.
    assert_eq!(pmax.lines().count(), 1 + 2 * 12);
    assert!(md.contains("**One controller across P_max.**") && md.contains("| proposed, one controller |"), "{md}");
    assert!(md.contains("(site-t1.1.50, the site controller"), "{md}");
    assert!(md.contains("## Held-out draws") && md.contains("mean 0.800, worst 0.500"), "{md}");
    for f in DRAWS_FILES {
        assert!(out.join(f).exists(), "{f} not copied");
    }
    // The fractions: of the proposed ceiling (1.8) and of the own one (fpa's: 1.5).
    let frac: Vec<FractionRow> =
        csv::Reader::from_path(out.join("fraction_of_optimizer.csv")).unwrap().deserialize().collect::<Result<_, _>>().unwrap();
    let fpa = frac.iter().find(|f| f.policy == "fpa" && f.sweep == "p_max").unwrap();
    assert!((fpa.fraction_of_optimizer - fpa.sum_rate_bps_hz_mean / 1.8).abs() < 1e-6);
    assert!((fpa.fraction_of_own_ceiling - fpa.sum_rate_bps_hz_mean / 1.5).abs() < 1e-6);
    let td3 = frac.iter().find(|f| f.policy == "td3").unwrap();
    assert_eq!(td3.fraction_of_own_ceiling, td3.fraction_of_optimizer);
    let value: Vec<ValueRow> =
        csv::Reader::from_path(out.join("sixdma_value.csv")).unwrap().deserialize().collect::<Result<_, _>>().unwrap();
    assert!(value.iter().all(|v| (v.proposed_over_fpa - 1.2).abs() < 1e-6), "{value:?}");
    assert!(md.contains("| proposed, Algorithm 1 |") && md.contains("fraction of its ceiling"));

    // A missing figure, a truncated header, an empty CSV: each is named.
    std::fs::remove_file(out.join("fig8_sum_rate_vs_pmax.svg")).unwrap();
    let text = std::fs::read_to_string(out.join("latency.csv")).unwrap();
    std::fs::write(out.join("latency.csv"), text.replacen("agent,numeric", "agent,numerics", 1)).unwrap();
    std::fs::write(out.join("tr_sweep.csv"), pmax.lines().next().unwrap()).unwrap();
    // An fpa ceiling above the proposed one: the ceilings must be ordered in freedom.
    let damaged: Vec<String> =
        pmax.lines().map(|l| if l.starts_with("\"optimizer, fpa\"") { l.replacen(",1.5,", ",9.5,", 1) } else { l.to_string() }).collect();
    assert_ne!(damaged.join("\n"), pmax.trim_end());
    std::fs::write(out.join("pmax_sweep.csv"), damaged.join("\n")).unwrap();
    let err = check::check(&out).unwrap_err();
    assert!(err.contains("ceilings out of order") && err.contains("< fpa 9.5"), "{err}");
    assert!(err.contains("fig8_sum_rate_vs_pmax.svg: missing"), "{err}");
    assert!(err.contains("latency.csv"), "{err}");
    assert!(err.contains("tr_sweep.csv: no data rows"), "{err}");
    std::fs::remove_file(out.join("draws_fraction.png")).unwrap();
    assert!(check::check(&out).unwrap_err().contains("draws_fraction.png: missing"));
    assert_eq!(CSV_FILES.len(), 10);

    // A corrupt job output is an error, not a panic.
    std::fs::write(job_dir(&out, &plan.jobs[1]).join("eval.json"), "{ not json").unwrap();
    let err = render::render(&out).unwrap_err();
    assert!(err.contains("corrupt"), "{err}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn jobs_run_skip_when_done_and_latency_falls_back_to_random_weights() {
    let out = tmp("jobs");
    let stop = Arc::new(AtomicBool::new(false));
    // Jobs read the base scenario from the folder's plan.
    let err = run_job("heuristic-p20-tr10-iso", &out, 2, stop.clone()).unwrap_err();
    assert!(err.contains("plan.json"), "{err}");
    Plan::new(PlanConfig::quick()).unwrap().write(&out).unwrap();
    // Trajectory needs the proposed default run.
    let err = run_job("trajectory-t1.1.50", &out, 1, stop.clone()).unwrap_err();
    assert!(err.contains("proposed-p40-tr10-iso-s0-t1.1.50"), "{err}");

    let first = run_job("heuristic-p20-tr10-iso", &out, 2, stop.clone()).unwrap();
    assert!(first.contains("evaluated"), "{first}");
    let eval: EvalOutput = read_json(&job_dir(&out, "heuristic-p20-tr10-iso").join("eval.json")).unwrap();
    assert_eq!(eval.per_episode.len(), 2);
    assert_eq!(eval.per_episode[1].seed, EVAL_SEED + 1);
    assert!(run_job("heuristic-p20-tr10-iso", &out, 2, stop.clone()).unwrap().contains("already done"));
    // Other evaluation settings rerun it.
    assert!(run_job("heuristic-p20-tr10-iso", &out, 1, stop.clone()).unwrap().contains("evaluated"));
    // A scheme's ceiling is the optimiser under that scheme.
    run_job("optimizer-fpa-p40-tr10-iso", &out, 1, stop.clone()).unwrap();
    let fpa: EvalOutput = read_json(&job_dir(&out, "optimizer-fpa-p40-tr10-iso").join("eval.json")).unwrap();
    let direct = sixdma_host::reference::baselines::run_episode(
        DEFAULT_POINT.scenario(sixdma_host::scenario::file::DEFAULT_TOML).unwrap(),
        Scheme::Fpa,
        Policy::Optimizer,
        EVAL_SEED,
    )
    .unwrap();
    assert_eq!(fpa.per_episode[0].sum_rate_bps_hz, direct.mean_sum_rate_bps_hz);
    assert_eq!((fpa.scheme.as_str(), fpa.method.as_str()), ("fpa", "baseline"));

    let lat = run_job("latency-t1.1.50-r50", &out, 1, stop.clone()).unwrap();
    assert!(lat.contains("random"), "{lat}");
    let l: LatencyOutput = read_json(&job_dir(&out, "latency-t1.1.50-r50").join("latency.json")).unwrap();
    assert_eq!(l.rows.len(), 12);
    assert!(l.rows.iter().all(|r| r.samples == 50 && r.latency_us_avg > 0.0 && r.latency_us_p99 <= r.latency_us_max));

    // A two-episode reward-learning job: trains, exports, evaluates through the core.
    let id = "proposed-p40-tr10-iso-s0-e2";
    run_job(id, &out, 1, stop.clone()).unwrap();
    assert!(run_dir(&out, id).join("weights/sixdma.blob").exists());
    // Finished: the checkpoint is gone, and a re-evaluation does not retrain.
    assert!(!run_dir(&out, id).join("checkpoint.bin").exists() && run_dir(&out, id).join("trained.json").exists());
    let metrics_before = std::fs::read(run_dir(&out, id).join("metrics.csv")).unwrap();
    run_job(id, &out, 2, stop.clone()).unwrap();
    assert_eq!(std::fs::read(run_dir(&out, id).join("metrics.csv")).unwrap(), metrics_before);
    let eval: EvalOutput = read_json(&job_dir(&out, id).join("eval.json")).unwrap();
    assert_eq!((eval.per_episode.len(), eval.method.as_str()), (2, "reward"));

    // The default method: a one-round teacher with the structured head, then what reads it.
    let taught = "proposed-p40-tr10-iso-s0-t1.1.50";
    run_job(taught, &out, 1, stop.clone()).unwrap();
    let cfg: sixdma_host::figures::outputs::Trained = read_json(&run_dir(&out, taught).join("trained.json")).unwrap();
    assert_eq!((cfg.config.episodes, cfg.config.teacher.rounds), (0, 1));
    assert_eq!(cfg.config.beam_head, sixdma_host::learn::hdrl::BeamHeadArg::Structured);
    assert!(std::fs::read_to_string(run_dir(&out, taught).join("teacher.csv")).unwrap().lines().count() >= 2);
    let t = run_job("trajectory-t1.1.50", &out, 1, stop.clone()).unwrap();
    assert!(t.contains("recorded"), "{t}");
    let traj: TrajectoryOutput = read_json(&job_dir(&out, "trajectory-t1.1.50").join("trajectory.json")).unwrap();
    assert_eq!(traj.flights.len(), 2);
    assert!(traj.flights.iter().all(|f| f.slots.len() == 61 && f.slots[0].uav_m.len() == 4));
    run_job("errors-t1.1.50", &out, 1, stop.clone()).unwrap();
    // The site controller: trained over the distribution on layout 4, then the one-controller
    // line evaluates its blobs at every P_max point.
    let err = run_job("onectl-site-t1.1.50", &out, 1, stop.clone()).unwrap_err();
    assert!(err.contains("site-t1.1.50"), "{err}");
    run_job("site-t1.1.50", &out, 1, stop.clone()).unwrap();
    let site: sixdma_host::figures::outputs::Trained = read_json(&run_dir(&out, "site-t1.1.50").join("trained.json")).unwrap();
    assert!(site.config.site_draws && site.config.uav_stations && site.config.presence);
    run_job("onectl-site-t1.1.50", &out, 1, stop).unwrap();
    let one: OneControllerOutput = read_json(&job_dir(&out, "onectl-site-t1.1.50").join("one_controller.json")).unwrap();
    assert_eq!(one.weights, "site-t1.1.50");
    assert_eq!(one.points.len(), PlanConfig::quick().p_max_grid_mw.len());
    assert!(one.points.iter().all(|e| e.per_episode.len() == 1 && e.method == ONE_CONTROLLER));
    let errors: ErrorsOutput = read_json(&job_dir(&out, "errors-t1.1.50").join("errors.json")).unwrap();
    assert_eq!(errors.levels.len(), ERROR_LEVELS.len());
    assert!(errors.levels.iter().all(|l| l.rows.len() == 3 && l.rows.iter().all(|r| r.hard_violations == 0)));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_histogram_counts_every_finite_value_once_clamped_to_its_range() {
    let h = sixdma_host::plots::Histogram {
        title: String::new(),
        subtitle: String::new(),
        x_label: String::new(),
        values: vec![-0.5, 0.0, 0.24, 0.25, 0.99, 1.0, 3.0, f64::NAN],
        range: (0.0, 1.0),
        bins: 4,
        marks: vec![],
    };
    assert_eq!(h.counts(), vec![3, 1, 0, 3]);
}
