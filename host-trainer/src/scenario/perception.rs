//! Imperfect information for evaluation (issue 13): the controller and the baselines decide on
//! noisy UAV positions and noisy CSI, while the plant runs on the truth.
//!
//! - Position error: every axis of every UAV position a decision maker sees gets an independent
//!   N(0, σ²) offset, σ = `position_error_m`.
//! - CSI error: every channel entry it sees gets complex Gaussian error whose power is
//!   `10^(csi_error_db/10)` times its row's mean |h|² (the estimate's NMSE, e.g. −10 dB).
//!
//! The noise of slot k of the episode with seed e comes from its own SplitMix64 stream,
//! derived from (`seed`, e, k): a seed replays a noisy run bit for bit, whatever order the
//! decisions read it in. What each decider sees:
//! - the learned controller: through `run_slot`'s taps, the slot's CSI (which its beam
//!   observation, its beam shield's MRT fallback and its sensing guard all use) and the
//!   positions in o_m and o_6DMA;
//! - the baselines: the same CSI estimate (true channels plus the same error) for their
//!   per-slot beams, and a copy of the plant with the noisy positions
//!   (`Env::perceived_with_positions`) for flight and for the pose search, which predicts the
//!   channels of poses not yet taken from the positions.
//!
//! So both measure CSI and both navigate on noisy positions.

use sixdma_core::C32;
use sixdma_core::controller::{SlotHooks, Tap};
use sixdma_core::env::Env;
use sixdma_core::geometry::Vec3;
use sixdma_core::rng::SplitMix64;
use sixdma_core::scenario::{ANTENNAS, Scenario, UAVS};

/// The error levels of `sixdma eval --csi-error-db X --position-error-m Y --error-seed S`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct InputErrors {
    /// NMSE of the CSI estimate, dB; None = perfect CSI.
    pub csi_error_db: Option<f32>,
    /// Standard deviation of each position coordinate, metres; 0 = perfect positions.
    pub position_error_m: f32,
    pub seed: u64,
}

/// Streams within a slot.
const POSITIONS: u64 = 1;
/// Stream of the UAV channels' errors (the learned controller's, or a baseline's geometry).
pub const CSI_OBSERVED: u64 = 2;
/// Stream of the target channels' errors.
pub const CSI_TARGETS: u64 = 3;

impl InputErrors {
    pub const NONE: InputErrors = InputErrors { csi_error_db: None, position_error_m: 0.0, seed: 0 };

    pub fn is_none(&self) -> bool {
        self.csi_error_db.is_none() && self.position_error_m == 0.0
    }

    /// Values that are not finite, or a negative σ, are errors naming the flag.
    pub fn validate(&self) -> Result<(), String> {
        if let Some(db) = self.csi_error_db
            && !db.is_finite()
        {
            return Err(format!("--csi-error-db must be a finite number of dB (got {db})"));
        }
        if !(self.position_error_m.is_finite() && self.position_error_m >= 0.0) {
            return Err(format!("--position-error-m must be a finite number ≥ 0 (got {})", self.position_error_m));
        }
        Ok(())
    }

    fn rng(&self, episode_seed: u64, slot: usize, stream: u64) -> SplitMix64 {
        let mut h = sixdma_core::hash::Fnv1a64::new();
        for w in [self.seed, episode_seed, slot as u64, stream] {
            h.write(&w.to_le_bytes());
        }
        SplitMix64::new(h.finish())
    }

    /// The position errors of every UAV in slot `slot` of episode `episode_seed`.
    pub fn position_offsets_m(&self, episode_seed: u64, slot: usize) -> [Vec3; UAVS] {
        if self.position_error_m == 0.0 {
            return [Vec3::zeros(); UAVS];
        }
        let mut rng = self.rng(episode_seed, slot, POSITIONS);
        let sigma = self.position_error_m;
        core::array::from_fn(|_| Vec3::new(gaussian(&mut rng) * sigma, gaussian(&mut rng) * sigma, gaussian(&mut rng) * sigma))
    }

    /// Adds the CSI error to `rows` (rows of `n` entries), row by row.
    pub fn perturb_csi(&self, rows: &mut [C32], n: usize, episode_seed: u64, slot: usize, stream: u64) {
        let Some(db) = self.csi_error_db else { return };
        let nmse = 10f32.powf(db / 10.0);
        let mut rng = self.rng(episode_seed, slot, stream);
        for row in rows.chunks_exact_mut(n) {
            let power = row.iter().map(|c| c.norm_sqr()).sum::<f32>() / n as f32;
            let sigma = (nmse * power / 2.0).sqrt();
            for c in row.iter_mut() {
                *c += C32::new(gaussian(&mut rng) * sigma, gaussian(&mut rng) * sigma);
            }
        }
    }

    /// The plant as a baseline perceives it in its current slot.
    pub fn perceived(&self, env: &Env, episode_seed: u64) -> Env {
        let offsets = self.position_offsets_m(episode_seed, env.slot());
        let seen: [Vec3; UAVS] = core::array::from_fn(|m| env.uav_positions_m()[m] + offsets[m]);
        env.perceived_with_positions(&seen)
    }
}

/// A standard normal draw (Box–Muller on SplitMix64).
fn gaussian(rng: &mut SplitMix64) -> f32 {
    let u1 = rng.unit_f32().max(1e-12);
    let u2 = rng.unit_f32();
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

/// `run_slot` hooks that put the errors into the learned controller's observations.
pub struct NoisyObservations {
    pub errors: InputErrors,
    pub episode_seed: u64,
    /// `Scenario::position_normalisation`'s scale (metres per unit).
    scale_m: f32,
}

impl NoisyObservations {
    pub fn new(errors: InputErrors, episode_seed: u64, scenario: &Scenario) -> Self {
        Self { errors, episode_seed, scale_m: scenario.position_normalisation().1 }
    }
}

impl SlotHooks for NoisyObservations {
    fn tap(&mut self, slot: usize, tap: Tap<'_>) {
        if self.errors.is_none() {
            return;
        }
        let offsets = self.errors.position_offsets_m(self.episode_seed, slot);
        match tap {
            Tap::Channels(uav, target) => {
                // The estimate the controller works with: its observation, its beam shield's
                // fallback and its sensing guard all use it.
                self.errors.perturb_csi(uav.as_flattened_mut(), ANTENNAS, self.episode_seed, slot, CSI_OBSERVED);
                self.errors.perturb_csi(target.as_flattened_mut(), ANTENNAS, self.episode_seed, slot, CSI_TARGETS);
            }
            Tap::Observation(obs) => {
                for (o, d) in obs.uav.iter_mut().zip(offsets.iter()) {
                    for (x, e) in o[0..3].iter_mut().zip([d.x, d.y, d.z]) {
                        *x += e / self.scale_m;
                    }
                }
            }
            Tap::SixDmaObservation(o) => {
                for (m, d) in offsets.iter().enumerate() {
                    for (x, e) in o[3 + 3 * m..6 + 3 * m].iter_mut().zip([d.x, d.y, d.z]) {
                        *x += e / self.scale_m;
                    }
                }
            }
            _ => {}
        }
    }
}
