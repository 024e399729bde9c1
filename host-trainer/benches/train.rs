//! `cargo bench -p sixdma-host --bench train`: trainer throughput on this machine.
//! Prints layer-2 MATD3 update throughput at batch 256, the batched-ensemble speed-up over
//! separate networks and of the shared-input first layer over the batched one (one run,
//! as ratios), and end-to-end training slots per second with
//! the projected time of the paper's 1000 × 60-slot run.
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use burn::prelude::*;
use burn::tensor::TensorData;
use sixdma_core::blob::Scheme;
use sixdma_core::rng::SplitMix64;
use sixdma_host::learn::beam_reward::BeamRewardModel;
use sixdma_host::learn::hdrl::{BEAM_GROUP, L2_ACT, L2_AGENTS, L2_OBS, Run, TrainConfig, layer2_groups};
use sixdma_host::learn::nets::{Ensemble, EnsembleShape, Head};
use sixdma_host::learn::replay::{PerConfig, Replay, ReplayKind};
use sixdma_host::learn::td3::{MultiTd3, Td3Config};

fn filled_replay(n: usize, rng: &mut SplitMix64) -> Replay {
    let mut r = Replay::new(ReplayKind::Prioritized, PerConfig { alpha: 0.6, beta_start: 0.4 }, n, L2_OBS, L2_ACT, L2_AGENTS);
    for _ in 0..n {
        let o: Vec<f32> = (0..L2_OBS).map(|_| rng.symmetric_f32()).collect();
        let a: Vec<f32> = (0..L2_ACT).map(|_| rng.symmetric_f32()).collect();
        let rw: Vec<f32> = (0..L2_AGENTS).map(|_| rng.symmetric_f32()).collect();
        let o2: Vec<f32> = (0..L2_OBS).map(|_| rng.symmetric_f32()).collect();
        r.push(&o, &a, &rw, &o2, false);
    }
    r
}

fn to_host(t: &Tensor<3>) -> Vec<f32> {
    t.clone().into_data().try_to_vec::<f32>().unwrap()
}

fn main() {
    let mut rng = SplitMix64::new(1);
    let replay = filled_replay(4096, &mut rng);
    let scenario = sixdma_core::scenario::Scenario::paper_default();
    let mut update_ms = Vec::new();
    for (label, centralised, beam_reward) in [
        ("MATD3 (proposed, centralised critics), beam gradient from r_beam (default)", true, true),
        ("MATD3 (proposed, centralised critics), beam gradient from the critic", true, false),
        ("TD3 scheme (own-observation critics), beam gradient from r_beam", false, true),
    ] {
        let mut agent = MultiTd3::new(
            layer2_groups(sixdma_core::beam_head::BeamHead::Direct, sixdma_core::scenario::UavLayout::Plain),
            L2_OBS,
            L2_ACT,
            Td3Config { centralised, ..Td3Config::default() },
            3,
        );
        if beam_reward {
            agent.set_action_reward(BEAM_GROUP, Some(Box::new(BeamRewardModel::new(&scenario))));
        }
        for _ in 0..10 {
            let b = replay.sample(256, 0.5, &mut rng);
            agent.update(&b, &mut rng);
        }
        let n = 100;
        let t0 = Instant::now();
        for _ in 0..n {
            let b = replay.sample(256, 0.5, &mut rng);
            agent.update(&b, &mut rng);
        }
        let ms = t0.elapsed().as_secs_f64() * 1e3 / n as f64;
        println!("layer-2 update, {label}, batch 256, 5 agents: {ms:.2} ms/update ({:.0} updates/s)", 1e3 / ms);
        update_ms.push(ms);
    }
    println!("beam gradient from r_beam vs from the critic (same run): {:.2}x the time per update", update_ms[0] / update_ms[1]);

    // One ensemble of 10 critics against 10 separate critics: forward + backward, batch 256.
    let device = Device::flex().autodiff();
    let shape = |members| EnsembleShape { members, inputs: L2_OBS + L2_ACT, hidden1: 64, hidden2: 64, outputs: 1, head: Head::Linear };
    let big = Ensemble::init(shape(10), 5, &device);
    let singles: Vec<Ensemble> = (0..10).map(|k| Ensemble::init(shape(1), 10 + k, &device)).collect();
    let x: Vec<f32> = (0..256 * (L2_OBS + L2_ACT)).map(|_| rng.symmetric_f32()).collect();
    let xin = Tensor::<3>::from_data(TensorData::new(x, [1, 256, L2_OBS + L2_ACT]), &device);
    let reps = 50;
    let t0 = Instant::now();
    for _ in 0..reps {
        let q = big.forward(xin.clone().repeat_dim(0, 10), Head::Linear);
        let _ = q.square().mean().backward();
    }
    let batched_ms = t0.elapsed().as_secs_f64() * 1e3 / reps as f64;
    let t0 = Instant::now();
    for _ in 0..reps {
        let mut loss: Option<Tensor<1>> = None;
        for s in &singles {
            let l = s.forward(xin.clone(), Head::Linear).square().mean();
            loss = Some(match loss {
                Some(acc) => acc + l,
                None => l,
            });
        }
        let _ = loss.map(|l| l.backward());
    }
    let separate_ms = t0.elapsed().as_secs_f64() * 1e3 / reps as f64;
    println!(
        "10 critics fwd+bwd, batch 256: one batched ensemble {batched_ms:.2} ms, ten separate {separate_ms:.2} ms → {:.2}x",
        separate_ms / batched_ms
    );

    // The centralised critics' case: every member reads the same [B, in] input.
    let x2 = Tensor::<2>::from_data(TensorData::new(to_host(&xin), [256, L2_OBS + L2_ACT]), &device);
    let t0 = Instant::now();
    for _ in 0..reps {
        let _ = big.forward_shared(x2.clone(), Head::Linear).square().mean().backward();
    }
    let shared_ms = t0.elapsed().as_secs_f64() * 1e3 / reps as f64;
    println!(
        "10 critics fwd+bwd on one shared input, batch 256: first layer as one matmul {shared_ms:.2} ms, batched on a repeated input {batched_ms:.2} ms → {:.2}x",
        batched_ms / shared_ms
    );

    // End to end: a short run; episodes after the buffer holds a batch include every update.
    let dir = std::env::temp_dir().join(format!("sixdma-bench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut cfg = TrainConfig::paper(Scheme::Proposed, 10, 0, sixdma_host::scenario::file::DEFAULT_TOML.into());
    cfg.checkpoint_every = 1000;
    let mut run = Run::new(&dir, cfg).unwrap();
    run.train(Arc::new(AtomicBool::new(false)), false).unwrap();
    let learning: Vec<f32> = run.rows.iter().filter(|r| !r.critic_loss_l2.is_nan()).map(|r| r.slots_per_s).collect();
    let rate = learning.iter().skip(1).sum::<f32>() / (learning.len().saturating_sub(1)).max(1) as f32;
    println!(
        "end to end (acting, env, both layers' updates): {rate:.1} slots/s → 1000 episodes × 60 slots ≈ {:.1} min",
        60_000.0 / rate / 60.0
    );
    let _ = std::fs::remove_dir_all(&dir);
}
