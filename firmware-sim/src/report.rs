//! The end-of-run report: violations by kind, sensing shortfalls, destination misses, mean
//! sum rate, the compute budget from the cost model, and the host latency table (Table III).

use std::fmt::Write;

use sixdma_core::constraints::ConstraintKind;
use sixdma_core::controller::Stage;
use sixdma_core::scenario::UAVS;

use crate::cost::Timing;
use crate::scheduler::{RunResult, WallSamples};

/// Latency statistics of one stage, in microseconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LatencyStats {
    pub samples: usize,
    pub latency_us_avg: f64,
    /// Nearest-rank median: unlike the mean, not moved by a rare preemption of the host.
    pub latency_us_median: f64,
    pub latency_us_p99: f64,
    pub latency_us_max: f64,
}

/// Nearest-rank P99 (the smallest sample ≥ 99 % of all samples).
pub fn stats(ns: &[u64]) -> Option<LatencyStats> {
    if ns.is_empty() {
        return None;
    }
    let mut sorted = ns.to_vec();
    sorted.sort_unstable();
    let rank = (sorted.len() * 99).div_ceil(100).max(1);
    let us = |x: u64| x as f64 / 1e3;
    Some(LatencyStats {
        samples: sorted.len(),
        latency_us_avg: us(sorted.iter().sum::<u64>()) / sorted.len() as f64,
        latency_us_median: us(sorted[sorted.len().div_ceil(2) - 1]),
        latency_us_p99: us(sorted[rank - 1]),
        latency_us_max: us(sorted[sorted.len() - 1]),
    })
}

/// Rows of Table III: UAV agents 1–M, the beamforming agent, the 6DMA agent, then the shields.
pub fn latency_rows(wall: &WallSamples) -> Vec<(String, LatencyStats)> {
    let mut rows = Vec::new();
    let mut push = |name: String, stage: Stage| {
        if let Some(s) = wall.ns.get(stage.index()).and_then(|v| stats(v)) {
            rows.push((name, s));
        }
    };
    for m in 0..UAVS {
        push(format!("UAV agent {}", m + 1), Stage::UavAgent(m as u8));
    }
    push("Beamforming agent".into(), Stage::BeamAgent);
    push("6DMA agent".into(), Stage::SixDmaAgent);
    push("shield (beams, UAVs)".into(), Stage::Shield);
    push("shield (6DMA pose)".into(), Stage::SixDmaShield);
    rows
}

/// The report as text; `header` names the configuration.
pub fn render(result: &RunResult, timing: &Timing, header: &str) -> String {
    let s = &result.summary;
    let mut o = String::new();
    let _ = writeln!(o, "{header}");
    let _ = writeln!(o, "episodes {}, slots {}", s.episodes, s.slots);
    let _ = writeln!(o, "\nconstraint checks on what was commanded (violations by kind):");
    for k in ConstraintKind::ALL {
        let class = if k.is_hard() { "hard" } else { "soft" };
        let _ = writeln!(o, "  {:<16} {:>6}  ({class})", k.name(), s.violations[k as usize]);
    }
    let _ = writeln!(o, "  hard violations total: {} (plant's own count: {})", s.hard_violations(), result.env_hard_violations);
    let _ = writeln!(o, "sensing-SNR shortfall slots: {} of {} (mean SNR below Γ_min; soft)", s.sensing_shortfall_slots(), s.slots);
    let _ = writeln!(
        o,
        "destination misses: {} of {} UAV arrivals (plant's own count: {})",
        s.destination_misses,
        s.episodes as usize * UAVS,
        result.env_destination_misses
    );
    let _ = writeln!(o, "inference fallbacks (safe action): {}, shield interventions: {}", s.inference_fallbacks, s.shield_interventions);
    let _ = writeln!(o, "mean sum rate: {:.6} bit/s/Hz", s.mean_sum_rate_bps_hz());
    let (i, r) = (&result.injected, &s.responses);
    if *i != crate::faults::InjectedCounts::default() || !r.is_empty() {
        let _ = writeln!(o, "\nfaults injected → the controller's responses (docs/integration.md):");
        let _ = writeln!(
            o,
            "  telemetry stale or missing: {} UAV-slots → dead-reckoned {}, held (hover) {}",
            i.telemetry_slots, r.dead_reckoned, r.held
        );
        let _ = writeln!(
            o,
            "  telemetry jumps (finite):   {} UAV-slots → fixes refused by the gate {}, disputed (hover) {}",
            i.telemetry_jumps, r.fixes_rejected, r.disputed
        );
        let _ = writeln!(o, "  CSI rows NaN/inf or scaled: {} → rows computed from the positions {}", i.csi_rows, r.csi_rows_repaired);
        let _ = writeln!(
            o,
            "  actuator off its command:   {} 6DMA commands, encoder off the pose: {} slots → encoder mismatches reported {}, pose commands hedged {}",
            i.actuator_commands, i.encoder_slots, r.pose_mismatches, r.poses_hedged
        );
        let _ = writeln!(o, "  bad blob at boot:           {} → safe-mode slots {}", i.bad_blobs, r.safe_mode_slots);
        if let Some(why) = &result.safe_mode {
            let _ = writeln!(o, "  safe mode because: {why}");
        }
    }

    let b = &result.budget;
    let insn_mean = b.controller_insn_mean();
    let _ = writeln!(
        o,
        "\ncompute budget (cost model, deterministic): {:.0} us per slot = {:.0} % of {:.1} ms, at {:.0} MHz and {:.2} cycles/instruction",
        b.budget_us,
        timing.budget_fraction * 100.0,
        timing.period_us / 1e3,
        timing.cpu_hz / 1e6,
        timing.cycles_per_insn
    );
    let us_max = timing.insn_to_us(b.controller_insn_max);
    let _ = writeln!(
        o,
        "  controller (observations, agents and shields) per slot: insn_max {} (episode {} slot {}), insn_mean {:.0}",
        b.controller_insn_max, b.worst_slot.0, b.worst_slot.1, insn_mean
    );
    let _ = writeln!(
        o,
        "  compute_us_max {:.1}, compute_us_mean {:.1}, budget used max {:.1} %, overruns {}",
        us_max,
        timing.insn_to_us(insn_mean.round() as u64),
        us_max / b.budget_us * 100.0,
        b.overruns
    );
    // The first slot of the highest price: the one the verdict is decided by.
    let worst = result.slot_costs.iter().rev().max_by_key(|(_, c)| c.controller_insn());
    if let Some((_, cost)) = worst {
        let _ = write!(o, "  priced stages of that slot (insn):");
        for st in Stage::all() {
            if cost.insn[st.index()] > 0 {
                let _ = write!(o, " {}={}", st.name(), cost.insn[st.index()]);
            }
        }
        let _ = writeln!(o);
    }

    if let Some(wall) = &result.wall {
        let _ = writeln!(o, "\nhost latency per agent (wall time on this machine, like the paper's Table III):");
        let _ =
            writeln!(o, "  {:<22} {:>14} {:>14} {:>14} {:>8}", "agent", "latency_us_avg", "latency_us_p99", "latency_us_max", "samples");
        for (name, st) in latency_rows(wall) {
            let _ = writeln!(
                o,
                "  {:<22} {:>14.2} {:>14.2} {:>14.2} {:>8}",
                name, st.latency_us_avg, st.latency_us_p99, st.latency_us_max, st.samples
            );
        }
        if let Some(st) = stats(&wall.controller_ns_per_slot) {
            let _ = writeln!(
                o,
                "  {:<22} {:>14.2} {:>14.2} {:>14.2} {:>8}",
                "controller per slot", st.latency_us_avg, st.latency_us_p99, st.latency_us_max, st.samples
            );
        }
    }
    if let Some(h) = result.episode_hashes.first() {
        let _ = writeln!(o, "\ntrace hash (episode 0): {h:016x}");
    }
    o
}
