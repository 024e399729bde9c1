//! The trainer: TD3 learns Pendulum, checkpoints resume exactly and refuse corruption, and
//! exported blobs drive the core exactly like burn's networks.
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use sixdma_core::blob::{self, AgentKind, Scheme};
use sixdma_core::scenario::{ACTOR_HIDDEN, BeamActor, FINGERPRINT, OBS_BEAM, OBS_UAV, UAV_ACTOR_HIDDEN, UavActor, UavLayout};
use sixdma_host::learn::hdrl::{Run, TrainConfig};
use sixdma_host::learn::nets::{Ensemble, Head};

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("sixdma-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn small_cfg(episodes: u64) -> TrainConfig {
    let mut cfg = TrainConfig::paper(Scheme::Proposed, episodes, 7, sixdma_host::scenario::file::DEFAULT_TOML.into());
    cfg.batch = 32;
    cfg.checkpoint_every = 1;
    cfg
}

#[test]
fn td3_learns_pendulum() {
    let returns = sixdma_host::learn::pendulum::train(20_000, 0);
    let last: Vec<f32> = returns.iter().rev().take(10).cloned().collect();
    let mean = last.iter().sum::<f32>() / last.len() as f32;
    eprintln!("Pendulum: mean return of the last 10 episodes {mean:.1}; first {:.1}", returns[0]);
    assert!(mean > -300.0, "mean return {mean}");
}

#[test]
fn resume_replays_bit_for_bit_and_corruption_is_refused() {
    let stop = Arc::new(AtomicBool::new(false));
    // Straight through: 3 episodes.
    let a = tmp("straight");
    let mut run = Run::new(&a, small_cfg(3)).unwrap();
    run.train(stop.clone(), false).unwrap();
    let straight = run.rows.clone();
    // Interrupted (as by Ctrl-C) after its first episode, then resumed for the other two.
    let b = tmp("resumed");
    let mut run = Run::new(&b, small_cfg(3)).unwrap();
    let err = run.train(Arc::new(AtomicBool::new(true)), false).unwrap_err();
    assert!(err.contains("interrupted"), "{err}");
    let mut run = Run::resume(&b).unwrap();
    assert_eq!(run.episodes_done, 1);
    run.train(stop, false).unwrap();
    assert_eq!(run.rows.len(), 3);
    for (x, y) in straight.iter().zip(run.rows.iter()) {
        assert_eq!(x.sum_rate_bps_hz_mean, y.sum_rate_bps_hz_mean, "episode {}", x.episode);
        assert_eq!(x.critic_loss_l2.to_bits(), y.critic_loss_l2.to_bits(), "episode {}", x.episode);
    }
    assert_eq!(straight[2].hard_violations, 0);
    // A flipped byte in the checkpoint is reported, never used.
    let path = b.join("checkpoint.bin");
    let mut bytes = std::fs::read(&path).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x40;
    std::fs::write(&path, &bytes).unwrap();
    let err = Run::resume(&b).err().expect("corrupt checkpoint must be refused");
    assert!(err.contains("corrupt"), "{err}");
    // And the exported blobs load into the core (from run `a`).
    let files = sixdma_host::learn::export::export_run(&a, Scheme::Proposed, UavLayout::Plain, None).unwrap();
    assert_eq!(files.len(), 12);
    for f in &files {
        let bytes = std::fs::read(f).unwrap();
        let meta = blob::decode(&bytes).unwrap();
        assert_eq!(meta.fingerprint, FINGERPRINT);
    }
    // The exported controller runs through the core (as the firmware does) without breaking
    // a hard constraint, in both numerics, and a baseline row comes beside it.
    for mode in [sixdma_core::controller::InferenceMode::F32, sixdma_core::controller::InferenceMode::Fixed] {
        let scenario = sixdma_core::scenario::Scenario::paper_default();
        let rows = sixdma_host::evaluate::episodes::evaluate(
            &a.join("weights"),
            scenario,
            2,
            5,
            mode,
            mode == sixdma_core::controller::InferenceMode::F32,
        )
        .unwrap();
        assert_eq!(rows[0].episodes, 2);
        assert!(rows.iter().all(|r| r.hard_violations == 0), "{rows:?}");
    }
    // `eval --draws`: drawn instances, each beside its own optimiser, replayed by seed.
    let site = sixdma_host::scenario::file::ScenarioFile::default_file();
    let f32_mode = sixdma_core::controller::InferenceMode::F32;
    let (rows, summary) = sixdma_host::evaluate::draws::evaluate_draws(&a.join("weights"), &site, 2, 7, f32_mode).unwrap();
    assert_eq!(rows.iter().map(|r| r.draw_seed).collect::<Vec<_>>(), [7, 8]);
    assert!(rows.iter().all(|r| r.optimizer.sum_rate_bps_hz > 0.0 && r.learned.hard_violations == 0), "{rows:?}");
    let mean = rows.iter().map(|r| r.fraction_of_optimizer).sum::<f32>() / 2.0;
    assert_eq!(summary.mean_fraction_of_optimizer, mean);
    assert!(summary.worst_fraction_of_optimizer <= mean && summary.p10_fraction_of_optimizer == summary.worst_fraction_of_optimizer);
    assert_ne!(rows[0].tx_power_mw_max, rows[1].tx_power_mw_max, "two draws, two instances");
    let (again, _) = sixdma_host::evaluate::draws::evaluate_draws(&a.join("weights"), &site, 2, 7, f32_mode).unwrap();
    assert_eq!(again, rows);
    // --plot: one CSV row per draw and the histogram in both formats.
    let files = sixdma_host::evaluate::draws::plot_draws(&a.join("draws"), &rows, &summary, "test").unwrap();
    assert_eq!(files.len(), 3);
    assert!(files.iter().all(|f| std::fs::metadata(f).unwrap().len() > 100), "{files:?}");
    let csv = std::fs::read_to_string(a.join("draws/draws.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3);
    assert!(csv.lines().nth(1).unwrap().starts_with("7,"));
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

/// Deterministic pseudo-random inputs.
fn inputs(n: usize, seed: u64) -> Vec<f32> {
    let mut r = sixdma_core::rng::SplitMix64::new(seed);
    (0..n).map(|_| r.symmetric_f32() * 2.0).collect()
}

#[test]
fn exported_blobs_match_burn_forward() {
    use burn::prelude::*;
    use burn::tensor::TensorData;
    use sixdma_host::learn::export::{encode_blob, member_words};
    use sixdma_host::learn::nets::EnsembleShape;
    let device = Device::flex();
    let uav_shape =
        EnsembleShape { members: 4, inputs: OBS_UAV, hidden1: UAV_ACTOR_HIDDEN, hidden2: UAV_ACTOR_HIDDEN, outputs: 4, head: Head::Tanh };
    let beam_shape =
        EnsembleShape { members: 1, inputs: OBS_BEAM, hidden1: ACTOR_HIDDEN, hidden2: ACTOR_HIDDEN, outputs: 32, head: Head::Tanh };
    // Trained-looking weights: larger than the initial ones so tanh saturates sometimes.
    let mut uav = Ensemble::init(uav_shape, 3, &device).to_weights(uav_shape);
    uav.values.iter_mut().for_each(|v| v.iter_mut().for_each(|x| *x *= 3.0));
    let uav_net = Ensemble::from_weights(&uav, &device);
    let beam = Ensemble::init(beam_shape, 4, &device).to_weights(beam_shape);
    let beam_net = Ensemble::from_weights(&beam, &device);
    let mut worst_f32 = 0.0f32;
    let mut worst_fixed = 0.0f32;
    for trial in 0..20u64 {
        let x = inputs(4 * OBS_UAV, trial);
        let y = burn_out(&uav_net, x.clone(), [4, 1, OBS_UAV], &device);
        for m in 0..4 {
            for numeric in [sixdma_core::mlp::Numeric::F32, sixdma_core::mlp::Numeric::Q16_16] {
                let blob_bytes =
                    encode_blob(AgentKind::Uav, m as u8, Scheme::Proposed, numeric, &UavActor::SHAPES, &member_words(&uav, m)).unwrap();
                let meta = blob::decode(&blob_bytes).unwrap();
                meta.expect(AgentKind::Uav, m as u8, FINGERPRINT, &UavActor::SHAPES).unwrap();
                let actor = UavActor::from_weights(meta.numeric, meta.weights).unwrap();
                let obs: [f32; OBS_UAV] = x[m * OBS_UAV..(m + 1) * OBS_UAV].try_into().unwrap();
                let core_f32 = actor.forward_f32(&obs).unwrap();
                let core_fixed = actor.forward_fixed_f32(&obs).unwrap();
                for k in 0..4 {
                    let reference = y[m * 4 + k];
                    if numeric == sixdma_core::mlp::Numeric::F32 {
                        worst_f32 = worst_f32.max((core_f32[k] - reference).abs());
                    }
                    worst_fixed = worst_fixed.max((core_fixed[k] - reference).abs());
                }
            }
        }
        let xb = inputs(OBS_BEAM, 100 + trial);
        let yb = burn_out(&beam_net, xb.clone(), [1, 1, OBS_BEAM], &device);
        let blob_bytes =
            encode_blob(AgentKind::Beam, 0, Scheme::Proposed, sixdma_core::mlp::Numeric::F32, &BeamActor::SHAPES, &member_words(&beam, 0))
                .unwrap();
        let meta = blob::decode(&blob_bytes).unwrap();
        let actor = BeamActor::from_weights(meta.numeric, meta.weights).unwrap();
        let out = actor.forward_f32(&xb.clone().try_into().unwrap()).unwrap();
        for k in 0..32 {
            worst_f32 = worst_f32.max((out[k] - yb[k]).abs());
        }
    }
    eprintln!("core vs burn: f32 {worst_f32:.2e}, Q16.16 {worst_fixed:.2e}");
    assert!(worst_f32 < 1e-5, "f32 forward differs by {worst_f32}");
    // The bound docs/weight-blob.md states for the fixed-point path.
    assert!(worst_fixed < 2e-3, "fixed-point forward differs by {worst_fixed}");

    fn burn_out(net: &Ensemble, x: Vec<f32>, shape: [usize; 3], device: &Device) -> Vec<f32> {
        let t = Tensor::<3>::from_data(TensorData::new(x, shape), device);
        net.forward(t, Head::Tanh).into_data().try_to_vec::<f32>().unwrap()
    }
}

/// A short HDRL run on the default scenario learns: the beamforming agent's reward (sum rate
/// plus sensing terms) and the mean sensing SNR rise over 40 episodes, with no hard violation
/// and no missed destination (training episodes, with exploration noise; the evaluated
/// controller is checked by `short_proposed_run_raises_sum_rate_and_meets_gamma_min`).
#[test]
fn short_hdrl_run_learns_without_violations() {
    let dir = tmp("hdrl");
    let cfg = TrainConfig::paper(Scheme::Proposed, 40, 0, sixdma_host::scenario::file::DEFAULT_TOML.into());
    let mut run = Run::new(&dir, cfg).unwrap();
    run.train(Arc::new(AtomicBool::new(false)), false).unwrap();
    let rows = &run.rows;
    let mean = |xs: &[f32]| xs.iter().sum::<f32>() / xs.len() as f32;
    let beam: Vec<f32> = rows.iter().map(|r| r.reward_beam).collect();
    let snr: Vec<f32> = rows.iter().map(|r| r.sensing_snr_db_mean).collect();
    let (first, last) = (mean(&beam[..10]), mean(&beam[30..]));
    eprintln!("beam reward: first 10 episodes {first:.1}, last 10 {last:.1}; SNR {:.2} → {:.2} dB", mean(&snr[..10]), mean(&snr[30..]));
    // The shortfall penalty makes early beam rewards negative: compare the gain to |first|.
    assert!(last - first > 0.2 * first.abs(), "beam reward {first} → {last}");
    assert!(mean(&snr[30..]) > mean(&snr[..10]) + 0.3);
    assert!(rows.iter().all(|r| r.hard_violations == 0 && r.destination_misses == 0));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The criterion on the proposed scheme (the 6DMA agent moves the surface): after a
/// short seeded run the exported controller, run through the core on 10 held-out seeds, has a
/// higher sum rate than the untrained one while its mean sensing SNR stays above Γ_min.
/// Measured with observation layout 2 and the controller's sensing guard: 0.0092 → 0.0497
/// bit/s/Hz, +1.00 → +3.49 dB (Γ_min 1 dB; the guard holds the untrained controller at Γ_min).
/// Before them (layout 1, no guard): 0.0107 → 0.0243 bit/s/Hz, −2.16 → +1.27 dB, and seeds 0–3
/// also passed (docs/training.md).
#[test]
fn short_proposed_run_raises_sum_rate_and_meets_gamma_min() {
    use sixdma_core::controller::InferenceMode;
    let dir = tmp("proposed");
    let cfg = TrainConfig::paper(Scheme::Proposed, 80, 7, sixdma_host::scenario::file::DEFAULT_TOML.into());
    let mut run = Run::new(&dir, cfg).unwrap();
    let scenario = run.scenario;
    let gamma_min_db = 10.0 * scenario.limits.sensing_snr_min.log10();
    let score = |run: &Run| {
        run.write_config().unwrap();
        run.checkpoint().unwrap();
        sixdma_host::learn::export::export_run(&dir, Scheme::Proposed, UavLayout::Plain, None).unwrap();
        let rows =
            sixdma_host::evaluate::episodes::evaluate(&dir.join("weights"), scenario, 10, 1_000_000, InferenceMode::F32, false).unwrap();
        (rows[0].mean_sum_rate_bps_hz, rows[0].mean_sensing_snr_db, rows[0].hard_violations)
    };
    let (rate0, snr0, _) = score(&run);
    run.train(Arc::new(AtomicBool::new(false)), false).unwrap();
    let (rate1, snr1, hard) = score(&run);
    eprintln!(
        "untrained: {rate0:.4} bit/s/Hz, {snr0:+.2} dB; after 80 episodes: {rate1:.4} bit/s/Hz, {snr1:+.2} dB (Γ_min {gamma_min_db:+.2} dB)"
    );
    assert!(rate1 > 1.5 * rate0, "sum rate {rate0} → {rate1}: less than 1.5×");
    assert!(snr1 >= gamma_min_db, "mean sensing SNR {snr1} dB below Γ_min {gamma_min_db} dB");
    assert_eq!(hard, 0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_shaping_weight_is_an_error_not_a_poisoned_run() {
    for kappa in [f32::NAN, -1.0, f32::INFINITY] {
        let mut cfg = small_cfg(1);
        cfg.uav_shaping = kappa;
        let err = Run::new(&tmp("bad-shaping"), cfg).err().expect("accepted a bad κ");
        assert!(err.contains("uav_shaping"), "{err}");
    }
}

/// The teacher phase (DAgger from the optimiser baseline) gives a controller that, run through
/// the core on held-out seeds, reaches at least half the optimiser's sum rate under the same
/// scheme, with no hard violation and no missed destination. A short seeded run (the default
/// has more rounds: docs/training.md).
#[test]
fn short_teacher_run_reaches_half_the_optimizer_through_the_core() {
    use sixdma_core::controller::InferenceMode;
    use sixdma_host::learn::teacher::TeacherConfig;
    let dir = tmp("teacher");
    let mut cfg = TrainConfig::paper(Scheme::Proposed, 0, 7, sixdma_host::scenario::file::DEFAULT_TOML.into());
    cfg.teacher = TeacherConfig { rounds: 6, episodes_per_round: 6, fit_steps: 1500, ..TeacherConfig::DEFAULT };
    // The trainer's default method: the structured beam head.
    cfg.beam_head = sixdma_host::learn::hdrl::BeamHeadArg::Structured;
    let mut run = Run::new(&dir, cfg).unwrap();
    let scenario = run.scenario;
    run.train(Arc::new(AtomicBool::new(false)), false).unwrap();
    // Six rounds, then the polish (kept or dropped by validation).
    assert_eq!(run.teacher_rows.len(), 7);
    assert_eq!(run.teacher_rows[6].rollout, "polish");
    assert!(run.teacher_rows.iter().any(|r| r.kept));
    assert!(dir.join("teacher.csv").exists());
    sixdma_host::learn::export::export_run(&dir, Scheme::Proposed, UavLayout::Plain, None).unwrap();
    let rows = sixdma_host::evaluate::episodes::evaluate(&dir.join("weights"), scenario, 5, 1_000_000, InferenceMode::F32, true).unwrap();
    let (learned, optimizer) = (&rows[0], rows.iter().find(|r| r.policy == "optimizer").unwrap());
    let fraction = learned.mean_sum_rate_bps_hz / optimizer.mean_sum_rate_bps_hz;
    eprintln!(
        "teacher run: {:.4} bit/s/Hz ({fraction:.3} of the optimiser's {:.4}), Γ_min met in {:.1} % of slots",
        learned.mean_sum_rate_bps_hz,
        optimizer.mean_sum_rate_bps_hz,
        100.0 * learned.sensing_met_fraction
    );
    assert!(fraction >= 0.5, "{fraction:.3} of the optimiser");
    assert_eq!(learned.hard_violations, 0);
    assert_eq!(learned.destination_misses, 0);
    // The decomposition's pure rows are the controller and the baseline themselves.
    {
        use sixdma_host::evaluate::decompose::{Decider, mixed_episode};
        use sixdma_host::evaluate::episodes::play_episode;
        let set = sixdma_host::evaluate::episodes::load_weights(&dir.join("weights")).unwrap();
        let blobs = set.blobs();
        // The decomposition does not model the slot's shedding (a slot with a pose decision that
        // does not fit the budget): compare it with the controller on an unbounded budget.
        let ctrl = sixdma_core::controller::Controller::load(&blobs, InferenceMode::F32).unwrap().with_slot_budget_insn(u64::MAX);
        let seed = 1_000_003;
        let core = play_episode(&ctrl, scenario, seed, |_| {}).unwrap();
        let mixed = mixed_episode(&ctrl, scenario, seed, (Decider::Learned, Decider::Learned), Decider::Learned, None).unwrap();
        assert_eq!(core.trace_hash(), mixed.trace_hash());
        assert_eq!(core.metrics(), mixed.metrics());
        let teacher = mixed_episode(&ctrl, scenario, seed, (Decider::Optimizer, Decider::Optimizer), Decider::Optimizer, None).unwrap();
        let baseline = sixdma_host::reference::baselines::run_episode(
            scenario,
            Scheme::Proposed,
            sixdma_host::reference::baselines::Policy::Optimizer,
            seed,
        )
        .unwrap();
        // The decomposition's optimiser is the teacher's plan (the look-ahead plan of the
        // proposed scheme to the site's stations); the baseline keeps the best of its plans:
        // the same episode when that plan won, never below it otherwise.
        if baseline.plan.as_deref() == Some("optimizer-site:proposed") {
            assert_eq!(format!("{:016x}", teacher.trace_hash()), baseline.trace_hash);
        }
        assert!(baseline.mean_sum_rate_bps_hz >= teacher.metrics().mean_sum_rate_bps_hz(), "{baseline:?}");
    }
    {
        let set = sixdma_host::evaluate::episodes::load_weights(&dir.join("weights")).unwrap();
        let blobs = set.blobs();
        let ctrl = sixdma_core::controller::Controller::load(&blobs, InferenceMode::F32).unwrap();
        assert_eq!(ctrl.beam_head(), sixdma_core::beam_head::BeamHead::Structured);
    }
    // A resumed run does not repeat the teacher phase.
    let again = Run::resume(&dir).unwrap();
    assert_eq!(again.teacher_rows.len(), 7);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The direct head's teacher path with its polish, in miniature (one round, few steps): the
/// polish row is written and the exported beam actor outputs beams.
#[test]
fn direct_head_teacher_run_polishes_and_exports_beams() {
    use sixdma_core::controller::InferenceMode;
    use sixdma_host::learn::teacher::TeacherConfig;
    let dir = tmp("teacher-direct");
    let mut cfg = TrainConfig::paper(Scheme::Proposed, 0, 3, sixdma_host::scenario::file::DEFAULT_TOML.into());
    cfg.teacher = TeacherConfig { rounds: 1, episodes_per_round: 1, fit_steps: 50, polish_steps: 20, ..TeacherConfig::DEFAULT };
    assert_eq!(cfg.beam_head, sixdma_host::learn::hdrl::BeamHeadArg::Direct);
    let mut run = Run::new(&dir, cfg).unwrap();
    run.train(Arc::new(AtomicBool::new(false)), false).unwrap();
    assert_eq!(run.teacher_rows.len(), 2);
    assert_eq!(run.teacher_rows[1].rollout, "polish");
    sixdma_host::learn::export::export_run(&dir, Scheme::Proposed, UavLayout::Plain, None).unwrap();
    let set = sixdma_host::evaluate::episodes::load_weights(&dir.join("weights")).unwrap();
    let blobs = set.blobs();
    let ctrl = sixdma_core::controller::Controller::load(&blobs, InferenceMode::F32).unwrap();
    assert_eq!(ctrl.beam_head(), sixdma_core::beam_head::BeamHead::Direct);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--uav-neighbours` in miniature (one teacher round, one reward-learning episode): the same
/// seed replays bit for bit, config.json records the layout, the blobs carry layout 3's
/// fingerprint and run in the core on the same observation the trainer built.
#[test]
fn neighbours_run_replays_bit_for_bit_and_exports_layout_3() {
    use sixdma_core::controller::{Controller, InferenceMode};
    use sixdma_core::scenario::{ACT_UAV, FINGERPRINT_NEIGHBOURS, UAVS};
    use sixdma_host::learn::teacher::TeacherConfig;
    let cfg = || {
        let mut cfg = small_cfg(1);
        cfg.teacher = TeacherConfig { rounds: 1, episodes_per_round: 1, fit_steps: 60, polish_steps: 0, ..TeacherConfig::DEFAULT };
        cfg.beam_head = sixdma_host::learn::hdrl::BeamHeadArg::Structured;
        cfg.uav_neighbours = true;
        cfg
    };
    let assert_default_config_unchanged = serde_json::to_string(&small_cfg(1)).unwrap();
    assert!(!assert_default_config_unchanged.contains("uav_neighbours"), "a default config.json has no new key");
    let mut runs = Vec::new();
    for name in ["neighbours-a", "neighbours-b"] {
        let dir = tmp(name);
        let mut run = Run::new(&dir, cfg()).unwrap();
        assert_eq!(run.layer2.obs_dim, sixdma_host::learn::hdrl::l2_obs(UavLayout::Neighbours));
        run.train(Arc::new(AtomicBool::new(false)), false).unwrap();
        let config = std::fs::read_to_string(dir.join("config.json")).unwrap();
        assert!(config.contains("\"uav_neighbours\": true") || config.contains("\"uav_neighbours\":true"), "{config}");
        sixdma_host::learn::export::export_run(&dir, Scheme::Proposed, UavLayout::Neighbours, None).unwrap();
        runs.push((dir, run));
    }
    let (a, b) = (&runs[0], &runs[1]);
    assert_eq!(a.1.teacher_rows.len(), b.1.teacher_rows.len());
    for (x, y) in a.1.teacher_rows.iter().zip(b.1.teacher_rows.iter()) {
        assert_eq!(x.fit_loss_l2.to_bits(), y.fit_loss_l2.to_bits());
        assert_eq!(x.validation_sum_rate_bps_hz.to_bits(), y.validation_sum_rate_bps_hz.to_bits());
    }
    assert_eq!(a.1.rows.len(), 1);
    assert_eq!(a.1.rows[0].critic_loss_l2.to_bits(), b.1.rows[0].critic_loss_l2.to_bits());
    for m in 0..UAVS {
        let name = format!("weights/uav{m}.blob");
        assert_eq!(std::fs::read(a.0.join(&name)).unwrap(), std::fs::read(b.0.join(&name)).unwrap(), "{name}");
    }
    // Resumed, the run keeps its layout.
    let again = Run::resume(&a.0).unwrap();
    assert_eq!(again.cfg.uav_layout(), UavLayout::Neighbours);
    // Every blob names layout 3; the core runs them on it, as the trainer's actors do.
    let set = sixdma_host::evaluate::episodes::load_weights(&a.0.join("weights")).unwrap();
    let blobs = set.blobs();
    for bytes in blobs.uav.iter().chain([&blobs.beam, &blobs.sixdma]) {
        assert_eq!(blob::decode(bytes).unwrap().fingerprint, FINGERPRINT_NEIGHBOURS);
    }
    let ctrl = Controller::load(&blobs, InferenceMode::F32).unwrap();
    assert_eq!(ctrl.uav_layout(), UavLayout::Neighbours);
    let mut env = sixdma_core::env::Env::new(a.1.scenario, Scheme::Proposed).unwrap();
    env.reset(1_000_000);
    let joint = a.1.layer2.act(&sixdma_host::learn::hdrl::joint_obs(&env, UavLayout::Neighbours));
    let obs = env.observe();
    for m in 0..UAVS {
        let core = ctrl.infer_uav_in(m, &obs).action;
        for (c, t) in core.iter().zip(joint[m * ACT_UAV..(m + 1) * ACT_UAV].iter()) {
            assert!((c - t).abs() < 1e-4, "UAV {m}: core {c} vs trainer {t}");
        }
    }
    for (dir, _) in runs {
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// A one-round structured teacher run on `layout` (set by `on`), trained into `tmp(name)`:
/// config.json records the flag `key`, every exported blob carries the layout's fingerprint,
/// and the core loads them on that layout. Returns the folder, the run, its configuration and
/// the exported blob set.
fn layout_run(
    name: &str,
    layout: UavLayout,
    key: &str,
    on: impl FnOnce(&mut TrainConfig),
) -> (std::path::PathBuf, Run, TrainConfig, firmware_sim::weights::WeightSet) {
    use sixdma_core::controller::{Controller, InferenceMode};
    use sixdma_host::learn::teacher::TeacherConfig;
    let mut cfg = small_cfg(1);
    cfg.episodes = 0;
    cfg.teacher = TeacherConfig { rounds: 1, episodes_per_round: 1, fit_steps: 60, polish_steps: 0, ..TeacherConfig::DEFAULT };
    cfg.beam_head = sixdma_host::learn::hdrl::BeamHeadArg::Structured;
    on(&mut cfg);
    assert_eq!(cfg.uav_layout(), layout);
    let dir = tmp(name);
    let mut run = Run::new(&dir, cfg.clone()).unwrap();
    run.train(Arc::new(AtomicBool::new(false)), false).unwrap();
    let config = std::fs::read_to_string(dir.join("config.json")).unwrap();
    assert!(config.contains(&format!("\"{key}\": true")) || config.contains(&format!("\"{key}\":true")), "{config}");
    sixdma_host::learn::export::export_run(&dir, Scheme::Proposed, layout, None).unwrap();
    let set = sixdma_host::evaluate::episodes::load_weights(&dir.join("weights")).unwrap();
    let blobs = set.blobs();
    for bytes in blobs.uav.iter().chain([&blobs.beam, &blobs.sixdma]) {
        assert_eq!(blob::decode(bytes).unwrap().fingerprint, layout.fingerprint());
    }
    assert_eq!(Controller::load(&blobs, InferenceMode::F32).unwrap().uav_layout(), layout);
    (dir, run, cfg, set)
}

/// `--uav-stations` in miniature (one teacher round): config.json records it, the blobs carry
/// layout 4's fingerprint, and the core, writing the stations itself, runs them on the same
/// observation the trainer built. A scenario without a layout is refused, naming the key.
#[test]
fn stations_run_exports_layout_4_and_the_core_sees_what_the_trainer_saw() {
    use sixdma_core::controller::{Controller, InferenceMode};
    use sixdma_core::scenario::{ACT_UAV, UAVS};
    let (dir, run, mut cfg, set) = layout_run("stations", UavLayout::Station, "uav_stations", |c| c.uav_stations = true);
    let blobs = set.blobs();
    // An unbounded budget: the decomposition below does not model the slot's shedding.
    let ctrl = Controller::load(&blobs, InferenceMode::F32).unwrap().with_slot_budget_insn(u64::MAX);
    // At another P_max than the reference, so that o_beam's scale is not 1.
    let scenario = sixdma_core::scenario::Scenario {
        limits: sixdma_core::constraints::Limits { tx_power_w_max: 0.020, ..run.scenario.limits },
        ..run.scenario
    };
    let mut env = sixdma_core::env::Env::new(scenario, Scheme::Proposed).unwrap();
    env.reset(1_000_000);
    let joint_obs = sixdma_host::learn::hdrl::joint_obs(&env, UavLayout::Station);
    let joint = run.layer2.act(&joint_obs);
    let mut obs = env.observe();
    sixdma_core::slot::write_layout_4(&scenario, &mut obs);
    for m in 0..UAVS {
        let core = ctrl.infer_uav_in(m, &obs).action;
        for (c, t) in core.iter().zip(joint[m * ACT_UAV..(m + 1) * ACT_UAV].iter()) {
            assert!((c - t).abs() < 1e-4, "UAV {m}: core {c} vs trainer {t}");
        }
    }
    // The beam actor too, on o_beam at P_max: the beams of the trainer's head parameters.
    let trainer_beam = sixdma_host::learn::hdrl::layer2_action(&joint, &joint_obs).beam;
    for (c, t) in ctrl.infer_beam(&obs.beam).action.iter().zip(trainer_beam.iter()) {
        assert!((c - t).abs() < 1e-4, "beams: core {c} vs trainer {t}");
    }
    // The decomposition's learned row is the controller, its pose sensing guard included: on
    // a scenario whose floor is the median reach of the poses the controller takes when the
    // guard is idle, so that it holds some.
    {
        use sixdma_core::scenario::Scenario;
        use sixdma_host::evaluate::decompose::{Decider, mixed_episode};
        use sixdma_host::evaluate::episodes::play_episode;
        let seed = 1_000_001;
        // (records' 6DMA poses and whether each was a hold) of one episode on `s`.
        // With `plan`, the mission's pose plan, as play_episode's controller has it.
        let poses = |s: Scenario, plan: bool| {
            let mut env = sixdma_core::env::Env::new(s, Scheme::Proposed).unwrap();
            env.reset(seed);
            let mut state = sixdma_core::controller::ControllerState::new();
            if plan {
                state.plan_mission(&s, &ctrl);
            }
            let (mut out, mut last) = (Vec::new(), s.rest_pose);
            while !env.done() {
                let rec = sixdma_core::sim::run_slot(&ctrl, &mut state, &mut env, &mut sixdma_core::controller::NoHooks).unwrap();
                if let Some(d) = rec.sixdma {
                    let flagged = d.command.shield.has(sixdma_core::shield::ShieldReport::SENSING_GUARDED);
                    out.push((d.command.pose, flagged && d.command.pose == last));
                    last = d.command.pose;
                }
            }
            (out, env.trace_hash())
        };
        // The targets mirrored through the mast in x, y or both, until the poses the actor
        // takes lose reach somewhere (the first such is deterministic; without the plan,
        // whose poses keep Γ_min in reach by construction).
        let margin = 10f32.powf(0.1 * sixdma_core::slot::POSE_SENSING_MARGIN_DB);
        let base: Scenario = run.scenario;
        let mut hard = None;
        for (sx, sy) in [(1.0f32, 1.0f32), (-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0)] {
            let mut idle: Scenario = base;
            idle.limits.sensing_snr_min = 1e-9;
            for t in idle.targets_m.iter_mut() {
                t[0] *= sx;
                t[1] *= sy;
            }
            let mut reach: Vec<f32> =
                poses(idle, false).0.iter().map(|(p, _)| sixdma_core::slot::pose_sensing_capability(&idle, p)).collect();
            reach.sort_by(f32::total_cmp);
            let mut candidate = idle;
            candidate.limits.sensing_snr_min = reach[reach.len() / 2] / margin;
            if poses(candidate, false).0.iter().any(|(_, held)| *held) {
                hard = Some(candidate);
                break;
            }
        }
        let hard = hard.expect("the guard must hold a pose in one of the mirrored scenarios for this to test it");
        let (_, hash) = poses(hard, true);
        let core = play_episode(&ctrl, hard, seed, |_| {}).unwrap();
        let mixed = mixed_episode(&ctrl, hard, seed, (Decider::Learned, Decider::Learned), Decider::Learned, None).unwrap();
        assert_eq!(core.trace_hash(), hash);
        assert_eq!(core.trace_hash(), mixed.trace_hash());
    }
    let _ = std::fs::remove_dir_all(&dir);
    // Without `uav.hover_layout_m` there are no stations to learn.
    let line = cfg.scenario_toml.lines().find(|l| l.starts_with("hover_layout_m = ")).unwrap().to_string();
    cfg.scenario_toml = cfg.scenario_toml.replacen(&line, "", 1);
    let err = Run::new(&tmp("stations-bare"), cfg).err().expect("refused");
    assert!(err.contains("uav.hover_layout_m"), "{err}");
    let _ = std::fs::remove_dir_all(tmp("stations-bare"));
}

/// `--beam-correlation` in miniature (one teacher round): config.json records it, the blobs
/// carry layout 5's fingerprint, and the core's beam actor, computing the correlation
/// features itself, gives the beams the trainer's head gives on the same slot. A direct head
/// is refused for it, naming the flag.
#[test]
fn correlation_run_exports_layout_5_and_the_core_beams_match_the_trainer() {
    use sixdma_core::controller::{Controller, InferenceMode};
    let (dir, run, mut cfg, set) = layout_run("correlation", UavLayout::Correlation, "beam_correlation", |c| c.beam_correlation = true);
    let blobs = set.blobs();
    let ctrl = Controller::load(&blobs, InferenceMode::F32).unwrap();
    let mut env = sixdma_core::env::Env::new(run.scenario, Scheme::Proposed).unwrap();
    env.reset(1_000_000);
    let joint_obs = sixdma_host::learn::hdrl::joint_obs(&env, UavLayout::Correlation);
    assert_eq!(joint_obs.len(), sixdma_host::learn::hdrl::l2_obs(UavLayout::Correlation));
    let joint = run.layer2.act(&joint_obs);
    let trainer_beam = sixdma_host::learn::hdrl::layer2_action(&joint, &joint_obs).beam;
    let obs = env.observe();
    let core_beam = ctrl.infer_beam(&obs.beam).action;
    for (c, t) in core_beam.iter().zip(trainer_beam.iter()) {
        assert!((c - t).abs() < 1e-4, "beams: core {c} vs trainer {t}");
    }
    let _ = std::fs::remove_dir_all(&dir);
    cfg.beam_head = sixdma_host::learn::hdrl::BeamHeadArg::Direct;
    let err = Run::new(&tmp("correlation-direct"), cfg).err().expect("refused");
    assert!(err.contains("--beam-correlation"), "{err}");
    let _ = std::fs::remove_dir_all(tmp("correlation-direct"));
}
