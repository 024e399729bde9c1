//! A per-slot search of the structured head's parameters (`sixdma eval --decompose
//! --head-search-probes N`): what the learned beams would gain if the controller improved its
//! actor's output on its own channels every slot. An analysis on the host, not a controller
//! step: on the Cortex-M4 it does not fit yet (docs/presence.md, "The head search").
//!
//! The closed form (`sixdma_core::beam_head`) is as good as its parameters, and the actor's
//! are a fit. The parameters best for one slot are nearly best for the next (the UAVs move at
//! most v_max·Δt), so the search keeps the best parameters it has found and goes on improving
//! them a few candidates per slot:
//! - the actor's output and the kept parameters, both scored on this slot's channels; the
//!   better is kept (the actor's output, when it wins, restarts the search around it);
//! - then N probes of a coordinate pattern search: one coordinate ± the step per probe, in
//!   turn over the present UAVs' shares and λs; a full cycle without a gain halves the step,
//!   down to [`STEP_MIN`]; the search goes on at that step (the channels drift).
//!
//! A candidate scores what the controller would send: its beams through the sensing guard,
//! ranked by the sum rate on the slot's channels, every set that misses Γ_min below every set
//! that meets it. With N = 0 only the two starts are compared.

use sixdma_core::C32;
use sixdma_core::beam_head::{HEAD_PARAMS, structured_beams};
use sixdma_core::channel::slot_metrics;
use sixdma_core::scenario::{ANTENNAS, Scenario, TARGETS, UAVS};
use sixdma_core::shield::guard_sensing;

/// The search's first step (tanh units).
pub const STEP_START: f32 = 0.25;
/// Its smallest step.
pub const STEP_MIN: f32 = 1.0 / 64.0;

type Rows = [[C32; ANTENNAS]; UAVS];

/// The search's memory from slot to slot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeadSearch {
    params: [f32; HEAD_PARAMS],
    step: f32,
    /// The next probe: the (next / 4)-th present UAV; its share (next % 4 < 2) or λ; + or −.
    next: usize,
    /// Probes since the last gain.
    misses: usize,
    /// The active set (bit m: UAV m) the memory belongs to; `None`: no memory.
    active: Option<u8>,
    /// Candidates scored so far (the device's cost would follow it).
    pub evaluations: u64,
}

impl Default for HeadSearch {
    fn default() -> Self {
        Self { params: [0.0; HEAD_PARAMS], step: STEP_START, next: 0, misses: 0, active: None, evaluations: 0 }
    }
}

/// The sum rate of beams `w` after the sensing guard, or that minus 10⁶ when the guarded beams
/// still miss Γ_min.
fn score(s: &Scenario, w: &Rows, hu: &Rows, ht: &[[C32; ANTENNAS]; TARGETS]) -> f32 {
    let (g, _) = guard_sensing(w, ht, s.radio.noise_sense_w, s.limits.sensing_snr_min);
    let m = slot_metrics(hu, ht, &g, &s.radio);
    let rate = if m.sum_rate_bps_hz.is_finite() { m.sum_rate_bps_hz } else { -1e9 };
    if m.sensing_snr_mean >= s.limits.sensing_snr_min { rate } else { rate - 1e6 }
}

/// Beams of head parameters `p` on the rows `hu` at P_max, or `None` when unusable.
fn beams_of(s: &Scenario, p: &[f32; HEAD_PARAMS], hu: &Rows) -> Option<Rows> {
    let mut w = structured_beams(p, hu);
    let n: f32 = w.as_flattened().iter().map(|c| c.norm_sqr()).sum();
    if !(n > 0.0 && n.is_finite()) {
        return None;
    }
    let k = (s.limits.tx_power_w_max / n).sqrt() * (1.0 - 1e-6);
    w.as_flattened_mut().iter_mut().for_each(|c| *c *= k);
    Some(w)
}

impl HeadSearch {
    /// This slot's beams (module docs): the best of the controller's shielded beams `beams`
    /// (from the actor's parameters `actor`), the kept parameters' beams and `probes`
    /// probes. `hu` has zero rows for absent UAVs, which are not probed; a new active set
    /// clears the memory. Returns the beams before the sensing guard, as the controller's
    /// beams are before it.
    pub fn step(
        &mut self,
        s: &Scenario,
        actor: &[f32; HEAD_PARAMS],
        beams: &Rows,
        hu: &Rows,
        ht: &[[C32; ANTENNAS]; TARGETS],
        probes: usize,
    ) -> Rows {
        let active = (0..UAVS).filter(|m| hu[*m].iter().any(|c| c.norm_sqr() > 0.0)).fold(0u8, |b, m| b | (1 << m));
        let present: Vec<usize> = (0..UAVS).filter(|m| active & (1 << m) != 0).collect();
        if present.is_empty() {
            return *beams;
        }
        let mut evals = 0u64;
        let mut eval = |p: &[f32; HEAD_PARAMS]| {
            evals += 1;
            beams_of(s, p, hu).map(|w| (score(s, &w, hu, ht), w))
        };
        let (mut value, mut best) = (score(s, beams, hu, ht), *beams);
        let kept = if self.active == Some(active) { eval(&self.params) } else { None };
        match kept {
            Some((v, w)) if v >= value => (value, best) = (v, w),
            _ => *self = HeadSearch { params: *actor, active: Some(active), evaluations: self.evaluations, ..HeadSearch::default() },
        }
        let cycle = 4 * present.len();
        for _ in 0..probes {
            let i = self.next % cycle;
            self.next = (i + 1) % cycle;
            let m = present[i / 4];
            let coord = if i % 4 < 2 { m } else { UAVS + m };
            let sign = if i.is_multiple_of(2) { 1.0 } else { -1.0 };
            let mut p = self.params;
            p[coord] = (p[coord] + sign * self.step).clamp(-1.0, 1.0);
            let candidate = if p[coord] == self.params[coord] { None } else { eval(&p) };
            match candidate {
                Some((v, w)) if v > value + 1e-6 * value.abs() => {
                    (value, best) = (v, w);
                    self.params = p;
                    self.misses = 0;
                }
                _ => {
                    self.misses += 1;
                    if self.misses >= cycle {
                        self.step = (0.5 * self.step).max(STEP_MIN);
                        self.misses = 0;
                    }
                }
            }
        }
        self.evaluations += evals + 1;
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sixdma_core::blob::Scheme;
    use sixdma_core::env::{Env, Layer2Action};

    /// On every slot of a hovering episode the searched beams score at least what the start
    /// scores, stay within P_max, and meet Γ_min after the guard whenever the start does; and
    /// a few probes per slot gain over the slots.
    #[test]
    fn search_never_scores_below_its_start_and_gains() {
        let s = Scenario::paper_default();
        let mut env = Env::new(s, Scheme::Proposed).unwrap();
        env.reset(2_000_000);
        let start = [0.0f32; HEAD_PARAMS];
        let mut search = HeadSearch::default();
        let (mut start_total, mut searched_total) = (0.0f32, 0.0f32);
        while !env.done() && env.slot() < 30 {
            let (hu, ht) = env.channels();
            let beams = beams_of(&s, &start, &hu).unwrap();
            let out = search.step(&s, &start, &beams, &hu, &ht, 4);
            let (a, b) = (score(&s, &beams, &hu, &ht), score(&s, &out, &hu, &ht));
            assert!(b >= a, "slot {}: searched {b} below its start {a}", env.slot());
            let power: f32 = out.as_flattened().iter().map(|c| c.norm_sqr()).sum();
            assert!(power <= s.limits.tx_power_w_max, "slot {}: {power} W", env.slot());
            start_total += a;
            searched_total += b;
            let hover = Layer2Action { uav: [[0.0, 0.0, 0.0, -1.0]; UAVS], beam: [0.0; sixdma_core::scenario::ACT_BEAM] };
            let mut command = env.shield_layer2(&hover);
            command.beams = out;
            env.step_commanded(&command).unwrap();
        }
        assert!(searched_total > 1.01 * start_total, "searched {searched_total} vs start {start_total}");
        assert!(search.evaluations > 0);
    }
}
