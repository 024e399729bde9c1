//! The structured head's search (`core::head_search`): never worse than the actor's beams by
//! its own score, within P_max, nothing for an absent UAV, deterministic, and a gain over an
//! episode; with the controller, the search runs and its beams still keep every constraint.

mod common;

use sixdma_core::beam_head::{HEAD_PARAMS, structured_beam_action};
use sixdma_core::blob::Scheme;
use sixdma_core::env::{Env, Layer2Action};
use sixdma_core::head_search::{HeadScorer, HeadSearch, Rows};
use sixdma_core::rng::SplitMix64;
use sixdma_core::scenario::*;
use sixdma_core::shield::shield_beams;
use sixdma_core::slot::beams_from_action;

/// One hovering episode of the traffic windows with drifting "actor" parameters: per slot the
/// searched score, the actor's score, the beams sent, and the active set's bits.
fn episode(probes: usize) -> (Vec<(f32, f32)>, Vec<Rows>, Vec<u8>) {
    let s = Scenario { uav_window_slots: Scenario::paper_default().traffic_windows(), ..Scenario::paper_default() };
    let mut env = Env::new(s, Scheme::Proposed).unwrap();
    env.reset(2_000_000);
    let mut rng = SplitMix64::new(7);
    let mut search = HeadSearch::new();
    let (mut scores, mut sent, mut sets) = (Vec::new(), Vec::new(), Vec::new());
    while !env.done() {
        sets.push(env.active().bits());
        let (hu, ht) = env.channels();
        let obs = env.observe();
        let actor: [f32; HEAD_PARAMS] = core::array::from_fn(|_| 0.6 * rng.symmetric_f32());
        let (beams, _) = shield_beams(&s.limits, &beams_from_action(&s, &structured_beam_action(&actor, &obs.beam)), &hu);
        let scorer = HeadScorer::new(&hu, &ht, s.radio.noise_comm_w, s.radio.noise_sense_w, s.limits.sensing_snr_min);
        let mut best = search.starts(&s, &actor, &obs.beam, &beams, &scorer);
        if probes > 0 {
            best = search.probe(&s, &obs.beam, &scorer, best, probes);
        }
        let actor_score = scorer.score(&beams);
        scores.push((best.score, actor_score));
        assert_eq!(best.score, scorer.score(&best.beams), "slot {}: the score returned is the beams'", env.slot());
        let power_w: f32 = best.beams.as_flattened().iter().map(|c| c.norm_sqr()).sum();
        assert!(power_w <= s.limits.tx_power_w_max, "slot {}: {power_w} W", env.slot());
        for m in 0..UAVS {
            if !env.active().contains(m) {
                assert!(best.beams[m].iter().all(|c| c.norm_sqr() == 0.0), "slot {}: absent UAV {m} has a beam", env.slot());
            }
        }
        sent.push(best.beams);
        let hover = Layer2Action { uav: [[0.0, 0.0, 0.0, -1.0]; UAVS], beam: [0.0; ACT_BEAM] };
        let mut command = env.shield_layer2(&hover);
        command.beams = best.beams;
        env.step_commanded(&command).unwrap();
    }
    (scores, sent, sets)
}

#[test]
fn the_search_never_scores_below_the_actor_and_gains_over_the_episode() {
    for probes in [0, 1, 4] {
        let (scores, _, sets) = episode(probes);
        for (k, (searched, actor)) in scores.iter().enumerate() {
            assert!(searched >= actor, "probes {probes}, slot {k}: {searched} below the actor's {actor}");
        }
        // Where a UAV joins or leaves, the UAVs that stay keep what was found for them: the
        // search can beat the actor in those slots too (a cleared memory could only match it).
        let changes: Vec<usize> = (1..sets.len()).filter(|&k| sets[k] != sets[k - 1]).collect();
        assert_eq!(changes.len(), 5, "{sets:?}");
        assert!(changes.iter().any(|&k| scores[k].0 > scores[k].1), "probes {probes}: no gain where the set changed");
        let (searched, actor): (f32, f32) = scores.iter().fold((0.0, 0.0), |(a, b), (x, y)| (a + x.max(0.0).ln(), b + y.max(0.0).ln()));
        assert!(searched > actor, "probes {probes}: no gain ({searched} vs {actor})");
    }
    // More probes find at least as much over the episode.
    let total = |p| episode(p).0.iter().map(|(x, _)| x.max(1.0).ln()).sum::<f32>();
    assert!(total(4) >= total(0), "four probes below none");
}

#[test]
fn the_search_is_deterministic() {
    let (a, wa, _) = episode(1);
    let (b, wb, _) = episode(1);
    assert_eq!(a, b);
    assert_eq!(wa, wb);
}
