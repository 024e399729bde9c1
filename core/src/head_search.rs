//! The structured head's parameter search: the controller's beam step between the beam
//! shield and the sensing guard, for a structured head ([`crate::beam_head`]).
//!
//! The closed form is as good as its parameters, and the actor's are a fit. On the traffic
//! file the main job's learned beams reach 0.90 of the optimiser's beams on the optimiser's own
//! states, while the best parameters near the actor's output reach 0.96 (docs/presence.md, "The
//! head search"). The parameters best for one slot are nearly best for the next (the UAVs move
//! at most v_max·Δt), so the controller keeps the best parameters it has found and goes on
//! improving them, a few candidates per slot:
//! - the actor's beams and the kept parameters' beams are scored on this slot's channels; the
//!   better one wins (the actor's, when it wins, restarts the search around its parameters).
//!   When a UAV joins or leaves, the UAVs that stay keep their parameters and the others take
//!   the actor's;
//! - then [`HEAD_PROBES`] probes of a coordinate pattern search: one share or λ of a present
//!   UAV ± the step per probe, in turn; a full cycle without a gain halves the step, down to
//!   [`STEP_MIN`], where the search goes on (the channels drift).
//!
//! A candidate's score is what the controller would send: its beams after the sensing guard
//! ([`crate::shield::guard_sensing`]), Π(1 + SINR_k) on the controller's own channels (the sum
//! rate's order without a logarithm), and every set that misses Γ_min below every set that
//! meets it. The guard's blend is a quadratic form in amplitudes that are computed once per
//! candidate, and the sensing direction once per slot, so a candidate costs one closed form
//! and about a hundred complex products. The step never sends beams that its own model scores
//! below the actor's; the beams it sends are the closed form's at P_max, verified like any.
//! Runs in f32 in both inference modes (the Cortex-M4F has an FPU), like the shields; the
//! number of candidates is fixed, and so is the worst case.

use crate::beam_head::{HEAD_PARAMS, structured_beam_action};
use crate::channel::C32;
use crate::scenario::{ANTENNAS, OBS_BEAM, Scenario, TARGETS, UAVS};

/// The most coordinate probes per slot after the two starts (each one closed form, the guard
/// and one scoring, about 9 500 instructions on the Cortex-M4F). The controller runs it when
/// the slot's allowance has room ([`crate::cost::CostModel::search_allowance`]): with the main
/// job's blobs on the f32 pass, in every slot without a pose decision. One, not two, so that a
/// fault-free slot stays within 75 % of the budget (docs/experiments.md, "The slot's budget").
pub const HEAD_PROBES: usize = 1;
/// The search's first step (tanh units of the head's parameters).
pub const STEP_START: f32 = 0.25;
/// Its smallest step.
pub const STEP_MIN: f32 = 1.0 / 64.0;

/// `h·w`, inlined into the scorer's loops (the part's flash has room for the unrolled copies).
#[inline(always)]
fn amplitude(h: &[C32; ANTENNAS], w: &[C32; ANTENNAS]) -> C32 {
    crate::channel::amplitude(h, w)
}

/// Beams or channels of every UAV, `[M × N]`.
pub type Rows = [[C32; ANTENNAS]; UAVS];

/// The search's memory from slot to slot (part of the controller's state, so a seed replays
/// it bit for bit).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeadSearch {
    params: [f32; HEAD_PARAMS],
    step: f32,
    /// The next probe: the (next / 4)-th present UAV; its share (next % 4 < 2) or λ; + or −.
    next: u8,
    /// Probes since the last gain.
    misses: u8,
    /// The active set (bit m: UAV m) the memory belongs to; `None`: no memory.
    active: Option<u8>,
}

impl HeadSearch {
    /// No memory: the next slot starts from the actor's output.
    pub const fn new() -> Self {
        Self { params: [0.0; HEAD_PARAMS], step: STEP_START, next: 0, misses: 0, active: None }
    }
}

impl Default for HeadSearch {
    fn default() -> Self {
        Self::new()
    }
}

/// One slot's channels, and what every candidate's score shares.
pub struct HeadScorer<'a> {
    h_uav: &'a Rows,
    h_target: &'a [[C32; ANTENNAS]; TARGETS],
    /// The slot's sensing direction (`shield::sensing_direction`), once for every candidate.
    u: Option<[C32; ANTENNAS]>,
    noise_comm_w: f32,
    noise_sense_w: f32,
    gamma_min: f32,
}

impl<'a> HeadScorer<'a> {
    /// A scorer on the controller's channels (absent UAVs' rows zero), the radio's noise
    /// powers and Γ_min (linear).
    pub fn new(h_uav: &'a Rows, h_target: &'a [[C32; ANTENNAS]; TARGETS], noise_comm_w: f32, noise_sense_w: f32, gamma_min: f32) -> Self {
        let u = crate::shield::sensing_direction(h_target);
        Self { h_uav, h_target, u, noise_comm_w, noise_sense_w, gamma_min }
    }

    /// The slot's sensing direction, for the controller's guard after the search (`None`
    /// when the targets' Gram matrix is degenerate).
    pub fn direction(&self) -> Option<&[C32; ANTENNAS]> {
        self.u.as_ref()
    }

    /// The score of beams `w` as the controller would send them ([`HeadScorer::candidate`]).
    pub fn score(&self, w: &Rows) -> f32 {
        self.candidate(w).score
    }

    /// Beams `w` as a candidate: their beams after the sensing guard (what the controller sends
    /// if they win, so the guard runs once per candidate) and their score (module docs):
    /// Π(1 + SINR_k) when the mean sensing SNR meets Γ_min, else that SNR over Γ_min minus 1
    /// (negative). Beams that are not finite score −1.
    #[inline(never)]
    pub fn candidate(&self, w: &Rows) -> Best {
        let (guarded, guard_changed) = match &self.u {
            Some(u) => crate::shield::guard_sensing_along(w, self.h_target, u, self.noise_sense_w, self.gamma_min),
            None => (*w, false),
        };
        Best { score: self.score_guarded(&guarded), beams: *w, guarded, guard_changed }
    }

    /// The score of beams already through the guard.
    fn score_guarded(&self, g: &Rows) -> f32 {
        let (m_n, j_n) = (UAVS, TARGETS);
        if TARGETS > 0 {
            let mut received = 0.0f32;
            for h in &self.h_target[..j_n] {
                for b in &g[..m_n] {
                    received += amplitude(h, b).norm_sqr();
                }
            }
            let snr = received / (self.noise_sense_w * TARGETS as f32);
            if !(snr >= self.gamma_min) {
                return if snr.is_finite() { snr / self.gamma_min - 1.0 } else { -1.0 };
            }
        }
        let mut prod = 1.0f32;
        for (k, h) in self.h_uav[..m_n].iter().enumerate() {
            let (mut signal, mut interference) = (0.0f32, self.noise_comm_w);
            for (j, b) in g[..m_n].iter().enumerate() {
                let p = amplitude(h, b).norm_sqr();
                if j == k {
                    signal = p;
                } else {
                    interference += p;
                }
            }
            prod *= 1.0 + signal / interference;
        }
        if prod.is_finite() { prod } else { -1.0 }
    }
}

/// Beams of head parameters `p` as the controller makes the actor's: the closed form on the
/// observation's CSI rows, scaled to P_max (the same code, so no second copy in flash). Not
/// finite beams score −1 and are refused when sent ([`crate::controller::search_command_beams`]).
fn head_beams(scenario: &Scenario, p: &[f32; HEAD_PARAMS], obs_beam: &[f32; OBS_BEAM]) -> Rows {
    crate::slot::beams_from_action(scenario, &structured_beam_action(p, obs_beam))
}

/// A candidate beam set of a slot ([`HeadScorer::candidate`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Best {
    /// Its score ([`HeadScorer::candidate`]).
    pub score: f32,
    /// The beams, before the sensing guard.
    pub beams: Rows,
    /// The same beams after the guard.
    pub guarded: Rows,
    /// Whether the guard changed them.
    pub guard_changed: bool,
}

/// The active set of the rows (bit m: UAV m has a non-zero row) and the present UAVs in order.
/// Out of line on an opaque row length: rolled loops (flash).
#[inline(never)]
fn present(h_uav: &Rows) -> (u8, [u8; UAVS], usize) {
    let (mut active, mut order, mut count) = (0u8, [0u8; UAVS], 0);
    let n = core::hint::black_box(ANTENNAS).clamp(1, ANTENNAS);
    for (m, h) in h_uav.as_flattened().chunks_exact(n).take(UAVS).enumerate() {
        if h.iter().any(|c| c.norm_sqr() > 0.0) {
            active |= 1 << m;
            order[count] = m as u8;
            count += 1;
        }
    }
    (active, order, count)
}

impl HeadSearch {
    /// The slot's two starts (module docs): `beams` (the controller's shielded beams from the
    /// actor's parameters `actor` on the beam observation `obs_beam`) against the kept
    /// parameters' beams, by `scorer`. Under a new active set (rows of `scorer` that are zero
    /// are absent UAVs) the kept start is the staying UAVs' kept parameters with the actor's
    /// for the others. The actor's output, when it wins, restarts the search around it.
    /// Returns the better candidate.
    #[inline(never)]
    pub fn starts(
        &mut self,
        scenario: &Scenario,
        actor: &[f32; HEAD_PARAMS],
        obs_beam: &[f32; OBS_BEAM],
        beams: &Rows,
        scorer: &HeadScorer<'_>,
    ) -> Best {
        let (active, _, _) = present(scorer.h_uav);
        let from_actor = scorer.candidate(beams);
        if let Some(kept_set) = self.active {
            // A new set: the UAVs that stay keep their parameters, the others take the actor's.
            let mut p = *actor;
            for m in 0..UAVS {
                if kept_set & active & (1 << m) != 0 {
                    p[m] = self.params[m];
                    p[UAVS + m] = self.params[UAVS + m];
                }
            }
            let kept = scorer.candidate(&head_beams(scenario, &p, obs_beam));
            if kept.score >= from_actor.score {
                if kept_set != active {
                    *self = HeadSearch { params: p, active: Some(active), ..HeadSearch::new() };
                }
                return kept;
            }
        }
        *self = HeadSearch { params: *actor, active: Some(active), ..HeadSearch::new() };
        from_actor
    }

    /// `probes` probes of the pattern search from the kept parameters (module docs), each
    /// kept when it scores above `best`; returns the best candidate.
    #[inline(never)]
    pub fn probe(&mut self, scenario: &Scenario, obs_beam: &[f32; OBS_BEAM], scorer: &HeadScorer<'_>, best: Best, probes: usize) -> Best {
        let (_, order, count) = present(scorer.h_uav);
        let cycle = 4 * count;
        let mut best = best;
        if cycle == 0 {
            return best;
        }
        for _ in 0..probes {
            // Probe i of the cycle: the (i / 4)-th present UAV, its share (i % 4 < 2) or λ, ±.
            let i = self.next as usize % cycle;
            self.next = ((i + 1) % cycle) as u8;
            let m = order[i / 4] as usize;
            let coord = if i % 4 < 2 { m } else { UAVS + m };
            let sign = if i.is_multiple_of(2) { 1.0 } else { -1.0 };
            let mut p = self.params;
            p[coord] = (p[coord] + sign * self.step).clamp(-1.0, 1.0);
            let gain = p[coord] != self.params[coord] && {
                let c = scorer.candidate(&head_beams(scenario, &p, obs_beam));
                let better = c.score > best.score + 1e-6 * best.score.abs();
                if better {
                    best = c;
                }
                better
            };
            if gain {
                self.params = p;
                self.misses = 0;
            } else {
                self.misses = self.misses.saturating_add(1);
                if self.misses as usize >= cycle {
                    self.step = crate::float::max_f32(0.5 * self.step, STEP_MIN);
                    self.misses = 0;
                }
            }
        }
        best
    }
}
