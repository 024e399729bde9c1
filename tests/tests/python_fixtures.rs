//! The Rust side of the Python package's tests: fixtures in `python/tests/data/` that pytest
//! compares with the package bit for bit.
//!
//! 1. The determinism check (python/tests/test_determinism.py):
//!    episodes of the core's `Env` driven by a documented action sequence, their trace hashes
//!    and reward sums pinned in `python/tests/data/rust_trace_hashes.json`, which the Python test
//!    replays through `sixdma.parallel_env` and compares bit for bit.
//!
//! Action sequence of case (scheme, seed, action_seed): `SplitMix64::new(action_seed)`; each
//! slot k draws 54 `symmetric_f32` values in the flat order uav_0 … uav_3 (4 each), beam (32),
//! sixdma (6); then NaN goes in at uav_1[0] when k % 7 == 3, in all of beam when k % 11 == 5,
//! in all of sixdma when k % 30 == 20. If the 6DMA agent is due, `act_sixdma(sixdma)`; then
//! `step(uav, beam)`. Rewards are summed per agent in f64, slot by slot (r_6DMA counts 0 on
//! slots that pay none).
//!
//! 2. The calculators (python/tests/test_calculators.py): `sixdma channel` / `sixdma beams`
//!    on examples/ (the CLI's own functions, whose JSON it prints), in
//!    `channel-state.json` and `beams-beams-state.json` (`solve_ms`, a wall time, pinned as 0).
//!
//! `SIXDMA_BLESS=1 cargo test -p sixdma-tests --test python_fixtures` rewrites the files
//! after an intended change of the core.

use serde_json::{Value, json};
use sixdma_core::blob::Scheme;
use sixdma_core::env::{Env, Layer2Action};
use sixdma_core::rng::SplitMix64;
use sixdma_core::scenario::{ACT_BEAM, ACT_SIXDMA, ACT_UAV, UAVS};

const CASES: &[(&str, Scheme, u64, u64)] = &[
    ("proposed", Scheme::Proposed, 0, 1),
    ("proposed", Scheme::Proposed, 1_000_000, 7),
    ("circular-only", Scheme::CircularOnly, 3, 11),
    ("fpa", Scheme::Fpa, 5, 13),
];

fn run(scheme: Scheme, seed: u64, action_seed: u64) -> (u64, Vec<f64>, u32) {
    let (_, scenario) = sixdma_host::scenario::file::load(None).expect("shipped scenario");
    let mut env = Env::new(scenario, scheme).expect("valid scenario");
    env.reset(seed);
    let mut rng = SplitMix64::new(action_seed);
    let mut sums = vec![0.0f64; UAVS + 2];
    while !env.done() {
        let k = env.slot();
        let mut a = [0.0f32; UAVS * ACT_UAV + ACT_BEAM + ACT_SIXDMA];
        a.iter_mut().for_each(|x| *x = rng.symmetric_f32());
        if k % 7 == 3 {
            a[ACT_UAV] = f32::NAN;
        }
        if k % 11 == 5 {
            a[UAVS * ACT_UAV..UAVS * ACT_UAV + ACT_BEAM].fill(f32::NAN);
        }
        if k % 30 == 20 {
            a[UAVS * ACT_UAV + ACT_BEAM..].fill(f32::NAN);
        }
        if env.sixdma_due() {
            let six: [f32; ACT_SIXDMA] = core::array::from_fn(|i| a[UAVS * ACT_UAV + ACT_BEAM + i]);
            env.act_sixdma(&six).expect("due");
        }
        let action = Layer2Action {
            uav: core::array::from_fn(|m| core::array::from_fn(|i| a[m * ACT_UAV + i])),
            beam: core::array::from_fn(|i| a[UAVS * ACT_UAV + i]),
        };
        let out = env.step(&action).expect("running");
        for (sum, r) in sums.iter_mut().zip(out.reward_uav.iter()) {
            *sum += *r as f64;
        }
        sums[UAVS] += out.reward_beam as f64;
        sums[UAVS + 1] += out.reward_sixdma.unwrap_or(0.0) as f64;
    }
    (env.trace_hash(), sums, env.metrics().shield_interventions)
}

#[test]
fn python_trace_hashes_match_the_core() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../python/tests/data/rust_trace_hashes.json");
    let cases: Vec<Value> = CASES
        .iter()
        .map(|(name, scheme, seed, action_seed)| {
            let (hash, sums, shield) = run(*scheme, *seed, *action_seed);
            json!({
                "scheme": name,
                "seed": seed,
                "action_seed": action_seed,
                // A string: JSON numbers lose u64 precision in some readers.
                "trace_hash": hash.to_string(),
                // f64 bits: JSON decimals do not round-trip bit for bit through every parser.
                "reward_sums_f64_bits": sums.iter().map(|x| format!("{:#018x}", x.to_bits())).collect::<Vec<_>>(),
                "shield_interventions": shield,
            })
        })
        .collect();
    let doc = json!({
        "about": "tests/tests/python_fixtures.rs: trace hashes of the core's Env on the default scenario under a documented action sequence; python/tests/test_determinism.py replays them",
        "cases": cases,
    });
    if std::env::var_os("SIXDMA_BLESS").is_some() {
        std::fs::write(path, serde_json::to_string_pretty(&doc).unwrap() + "\n").unwrap();
        return;
    }
    let pinned: Value = serde_json::from_str(&std::fs::read_to_string(path).expect("fixture present")).unwrap();
    assert_eq!(pinned["cases"], doc["cases"], "the core's trajectories changed: rerun with SIXDMA_BLESS=1 if intended");
}

fn data(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../python/tests/data").join(name)
}

/// `text` is the CLI's output (f32 printed shortest): the fixture holds it verbatim.
fn check_or_bless(name: &str, text: &str) {
    let path = data(name);
    if std::env::var_os("SIXDMA_BLESS").is_some() {
        std::fs::write(&path, format!("{text}\n")).unwrap();
        return;
    }
    let pinned: Value = serde_json::from_str(&std::fs::read_to_string(&path).expect("fixture present")).unwrap();
    let now: Value = serde_json::from_str(text).unwrap();
    assert_eq!(pinned, now, "{name}: the calculator's output changed: rerun with SIXDMA_BLESS=1 if intended");
}

#[test]
fn python_calculator_fixtures_match_the_cli() {
    let example =
        |name: &str| std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples").join(name)).unwrap();
    let channel = sixdma_host::slot::state::channel_command(&example("state.json")).unwrap();
    // Printed as `sixdma channel` prints it (main.rs: serde_json::to_string_pretty).
    check_or_bless("channel-state.json", &serde_json::to_string_pretty(&channel).unwrap());
    let beams = sixdma_host::slot::beams::beams_command(&example("beams-state.json")).unwrap();
    // solve_ms is a wall time: pinned as 0.
    let beams = sixdma_host::slot::beams::BeamsReport { solve_ms: 0.0, ..beams };
    check_or_bless("beams-beams-state.json", &serde_json::to_string_pretty(&beams).unwrap());
}
