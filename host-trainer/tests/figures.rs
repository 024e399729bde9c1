//! `sixdma figures`: job ids, the plan's coverage, render + check on synthetic job outputs,
//! and the jobs themselves on tiny settings.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use sixdma_core::blob::Scheme;
use sixdma_host::baselines::Policy;
use sixdma_host::eval::EpisodeEval;
use sixdma_host::figures::render::{self, CSV_FILES, expected_files};
use sixdma_host::figures::*;
use sixdma_host::train::hdrl::EpisodeRow;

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
            episodes: 1000
        }
    );
    assert_eq!(
        Job::parse("optimizer-p10-tr10-iso").unwrap(),
        Job::Baseline { policy: Policy::Optimizer, point: GridPoint { p_max_mw: 10, ..DEFAULT_POINT } }
    );
    for bad in [
        "",
        "proposed",
        "proposed-p040-tr10-iso-s0-e6",
        "nope-p40-tr10-iso-s0-e6",
        "proposed-p40-tr10-omni-s0-e6",
        "latency-e6",
        "optimizer-p40-tr10",
        "trajectory-e6-x",
    ] {
        assert!(Job::parse(bad).is_err(), "`{bad}` parsed");
    }
}

#[test]
fn the_full_plan_has_the_issue_grid() {
    let plan = Plan::new(PlanConfig::full()).unwrap();
    let jobs = plan.parsed().unwrap();
    let trains = jobs.iter().filter(|j| matches!(j, Job::Train { .. })).count();
    // 5 schemes × 9 points (P_max and T_r sweeps share (40, 10)) + 2 more seeds × 5 + 3GPP.
    assert_eq!(trains, 5 * 9 + 2 * 5 + 1);
    assert!(jobs.iter().all(|j| !matches!(j, Job::Train { episodes, .. } if *episodes != 1000)));
    assert!(plan.jobs.contains(&"proposed-p40-tr10-iso-s0-e1000".to_string()));
    assert_eq!(plan.config.eval_episodes, 20);
}

#[test]
fn the_quick_plan_covers_every_figure_and_orders_dependencies() {
    let cfg = PlanConfig::quick();
    let plan = Plan::new(cfg.clone()).unwrap();
    let jobs = plan.parsed().unwrap();
    let has = |j: &Job| jobs.contains(j);
    let e = cfg.episodes;
    for seed in 0..cfg.seeds {
        for scheme in SCHEMES {
            assert!(has(&Job::Train { scheme, point: DEFAULT_POINT, seed, episodes: e }), "convergence input {scheme:?} seed {seed}");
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
        for policy in Policy::ALL {
            assert!(has(&Job::Baseline { policy, point: *point }));
        }
    }
    for point in &sweep {
        for scheme in SCHEMES {
            assert!(has(&Job::Train { scheme, point: *point, seed: 0, episodes: e }));
        }
    }
    assert!(has(&Job::Train { scheme: Scheme::RotationOnly, point: three_gpp, seed: 0, episodes: e }));
    for (i, j) in jobs.iter().enumerate() {
        for dep in j.depends_on() {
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
fn grid_points_override_the_shipped_scenario() {
    let s = GridPoint { p_max_mw: 10, t_r_slots: 5, pattern: Pattern::ThreeGpp }.scenario().unwrap();
    assert!((s.limits.tx_power_w_max - 0.010).abs() < 1e-9);
    assert_eq!(s.sixdma_period_slots, 5);
    assert_eq!(s.radio.pattern, sixdma_core::channel::ElementPattern::ThreeGpp);
    let d = DEFAULT_POINT.scenario().unwrap();
    assert_eq!(d, sixdma_host::scenario_file::ScenarioFile::default_file().to_scenario().unwrap());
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
            Job::Train { scheme, point, seed, episodes } => {
                let per_episode =
                    (0..k as u64).map(|e| episode(EVAL_SEED + e, 0.01 + 0.001 * e as f32 + point.p_max_mw as f32 * 1e-4)).collect();
                write(
                    &dir.join("eval.json"),
                    &EvalOutput {
                        id: id.clone(),
                        policy: sixdma_host::train::hdrl::scheme_name(scheme).into(),
                        learned: true,
                        point,
                        seed,
                        episodes,
                        eval_seed: EVAL_SEED,
                        per_episode,
                    },
                );
                let run = run_dir(out, &id);
                std::fs::create_dir_all(&run).unwrap();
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
            Job::Baseline { policy, point } => {
                let rate = if policy == Policy::Optimizer { 1.8 } else { 0.03 };
                let per_episode = (0..k as u64).map(|e| episode(EVAL_SEED + e, rate)).collect();
                write(
                    &dir.join("eval.json"),
                    &EvalOutput {
                        id: id.clone(),
                        policy: policy.name().into(),
                        learned: false,
                        point,
                        seed: 0,
                        episodes: 0,
                        eval_seed: EVAL_SEED,
                        per_episode,
                    },
                );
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
    assert!(render::check(&out).is_err());

    synthesize(&out, &plan);
    render::render(&out).unwrap();
    for f in expected_files() {
        assert!(out.join(&f).metadata().map(|m| m.len() > 0).unwrap_or(false), "{f} not written");
    }
    let summary = render::check(&out).unwrap();
    assert!(summary.contains("7 CSVs parse"), "{summary}");
    let md = std::fs::read_to_string(out.join("RESULTS.md")).unwrap();
    for f in render::FIGURES {
        assert!(md.contains(&format!("({f}.png)")), "RESULTS.md does not embed {f}");
    }
    assert!(md.contains("0.185") && md.contains("wins and loses") && md.contains("--quick"));
    let pmax = std::fs::read_to_string(out.join("pmax_sweep.csv")).unwrap();
    // 2 points × (5 schemes + 2 baselines) rows.
    assert_eq!(pmax.lines().count(), 1 + 2 * 7);

    // A missing figure, a truncated header, an empty CSV: each is named.
    std::fs::remove_file(out.join("fig8_sum_rate_vs_pmax.svg")).unwrap();
    let text = std::fs::read_to_string(out.join("latency.csv")).unwrap();
    std::fs::write(out.join("latency.csv"), text.replacen("agent,numeric", "agent,numerics", 1)).unwrap();
    std::fs::write(out.join("tr_sweep.csv"), pmax.lines().next().unwrap()).unwrap();
    let err = render::check(&out).unwrap_err();
    assert!(err.contains("fig8_sum_rate_vs_pmax.svg: missing"), "{err}");
    assert!(err.contains("latency.csv"), "{err}");
    assert!(err.contains("tr_sweep.csv: no data rows"), "{err}");
    assert_eq!(CSV_FILES.len(), 7);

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
    // Trajectory needs the proposed default run.
    let err = run_job("trajectory-e2", &out, 1, stop.clone()).unwrap_err();
    assert!(err.contains("proposed-p40-tr10-iso-s0-e2"), "{err}");

    let first = run_job("heuristic-p20-tr10-iso", &out, 2, stop.clone()).unwrap();
    assert!(first.contains("evaluated"), "{first}");
    let eval: EvalOutput = read_json(&job_dir(&out, "heuristic-p20-tr10-iso").join("eval.json")).unwrap();
    assert_eq!(eval.per_episode.len(), 2);
    assert_eq!(eval.per_episode[1].seed, EVAL_SEED + 1);
    assert!(run_job("heuristic-p20-tr10-iso", &out, 2, stop.clone()).unwrap().contains("already done"));
    // Other evaluation settings rerun it.
    assert!(run_job("heuristic-p20-tr10-iso", &out, 1, stop.clone()).unwrap().contains("evaluated"));

    let lat = run_job("latency-e2-r50", &out, 1, stop.clone()).unwrap();
    assert!(lat.contains("random"), "{lat}");
    let l: LatencyOutput = read_json(&job_dir(&out, "latency-e2-r50").join("latency.json")).unwrap();
    assert_eq!(l.rows.len(), 12);
    assert!(l.rows.iter().all(|r| r.samples == 50 && r.latency_us_avg > 0.0 && r.latency_us_p99 <= r.latency_us_max));

    // A two-episode training job: trains, exports, evaluates through the core.
    let id = "proposed-p40-tr10-iso-s0-e2";
    run_job(id, &out, 1, stop.clone()).unwrap();
    assert!(run_dir(&out, id).join("weights/sixdma.blob").exists());
    // Finished: the checkpoint is gone, and a re-evaluation does not retrain.
    assert!(!run_dir(&out, id).join("checkpoint.bin").exists() && run_dir(&out, id).join("trained.json").exists());
    let metrics_before = std::fs::read(run_dir(&out, id).join("metrics.csv")).unwrap();
    run_job(id, &out, 2, stop.clone()).unwrap();
    assert_eq!(std::fs::read(run_dir(&out, id).join("metrics.csv")).unwrap(), metrics_before);
    let eval: EvalOutput = read_json(&job_dir(&out, id).join("eval.json")).unwrap();
    assert_eq!(eval.per_episode.len(), 2);
    let t = run_job("trajectory-e2", &out, 1, stop).unwrap();
    assert!(t.contains("recorded"), "{t}");
    let traj: TrajectoryOutput = read_json(&job_dir(&out, "trajectory-e2").join("trajectory.json")).unwrap();
    assert_eq!(traj.flights.len(), 2);
    assert!(traj.flights.iter().all(|f| f.slots.len() == 61 && f.slots[0].uav_m.len() == 4));
    let _ = std::fs::remove_dir_all(&out);
}
