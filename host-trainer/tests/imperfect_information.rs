//! `sixdma eval --csi-error-db X --position-error-m Y`: errors off is today's evaluation bit
//! for bit, a seed replays a noisy run bit for bit, and the errors do reach the decisions.
use sixdma_core::blob::Scheme;
use sixdma_core::controller::{Controller, InferenceMode};
use sixdma_core::mlp::Numeric;
use sixdma_core::scenario::Scenario;
use sixdma_host::evaluate::episodes::{play_episode, play_episode_with_errors};
use sixdma_host::reference::baselines::{Policy, run_episode, run_episode_with_errors};
use sixdma_host::scenario::perception::InputErrors;

fn noisy(seed: u64) -> InputErrors {
    InputErrors { csi_error_db: Some(-10.0), position_error_m: 5.0, seed }
}

#[test]
fn no_errors_is_todays_evaluation_and_a_seed_replays_a_noisy_run() {
    let s = Scenario::paper_default();
    let set =
        firmware_sim::weights::WeightSet::random_with_head(4, Numeric::F32, Scheme::Proposed, sixdma_core::beam_head::BeamHead::Structured);
    let blobs = set.blobs();
    let ctrl = Controller::load(&blobs, InferenceMode::F32).unwrap();
    let seed = 1_000_000;
    let plain = play_episode(&ctrl, s, seed, |_| {}).unwrap();
    let off = play_episode_with_errors(&ctrl, s, seed, InputErrors::NONE).unwrap();
    assert_eq!(plain.trace_hash(), off.trace_hash());
    let (a, b) = (play_episode_with_errors(&ctrl, s, seed, noisy(1)).unwrap(), play_episode_with_errors(&ctrl, s, seed, noisy(1)).unwrap());
    assert_eq!(a.trace_hash(), b.trace_hash());
    let other = play_episode_with_errors(&ctrl, s, seed, noisy(2)).unwrap();
    assert_ne!(a.trace_hash(), plain.trace_hash());
    assert_ne!(a.trace_hash(), other.trace_hash());
    // Still safe: the shield works on the truth.
    assert_eq!(a.metrics().hard_violations(), 0);

    for policy in [Policy::Heuristic, Policy::Optimizer] {
        let plain = run_episode(s, Scheme::Proposed, policy, seed).unwrap();
        let off = run_episode_with_errors(s, Scheme::Proposed, policy, seed, InputErrors::NONE).unwrap();
        assert_eq!(plain.trace_hash, off.trace_hash, "{policy:?}");
        let a = run_episode_with_errors(s, Scheme::Proposed, policy, seed, noisy(1)).unwrap();
        let b = run_episode_with_errors(s, Scheme::Proposed, policy, seed, noisy(1)).unwrap();
        assert_eq!(a.trace_hash, b.trace_hash, "{policy:?}");
        assert_ne!(a.trace_hash, plain.trace_hash, "{policy:?}: the errors reach its decisions");
        assert_eq!(a.hard_violations, 0);
    }
}

#[test]
fn bad_error_levels_name_the_flag() {
    let e = InputErrors { csi_error_db: Some(f32::NAN), ..InputErrors::NONE };
    assert!(e.validate().unwrap_err().contains("--csi-error-db"));
    let e = InputErrors { position_error_m: -1.0, ..InputErrors::NONE };
    assert!(e.validate().unwrap_err().contains("--position-error-m"));
    assert!(noisy(0).validate().is_ok());
}
