//! The beamforming agent's reward r_beam (eq. 26b) as a differentiable burn function of its
//! observation (the scaled CSI) and its action (the raw beams).
//!
//! Why: beams do not change the next state (UAV moves come from the UAV agents, the pose from
//! the 6DMA agent), and o_beam carries all the CSI that r_beam depends on. So for the beam
//! agent `Q(s, a) = r_beam(o_beam, a_beam) + γ·E[V(s')]` with `s'` independent of `a_beam`,
//! and `∂Q/∂a_beam = ∂r_beam/∂a_beam` exactly. Taking that gradient from this function instead
//! of from a learned 144-input critic is the `--beam-gradient reward` option
//! (docs/training.md explains when it matters).
//!
//! It must agree with the core: `beams_from_action` (full-power normalisation), `slot_metrics`
//! (SINR, rate, sensing SNR with `h·w`, no conjugate) and the reward of `Env::step_commanded`.
//! A test checks that against the environment on random states and actions.

use burn::prelude::*;
use burn::tensor::TensorData;
use sixdma_core::env::csi_scale;
use sixdma_core::scenario::{ANTENNAS, Scenario, TARGETS, UAVS};

/// Everything of a scenario that r_beam depends on besides the CSI and the beams.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BeamRewardModel {
    pub tx_power_w_max: f32,
    /// `(4π·d_ref/λ)²·σ²`: noise powers in the units of the scaled CSI.
    pub noise_comm_scaled: f32,
    pub noise_sense_scaled: f32,
    pub sensing_snr_min: f32,
    pub w_shortfall: f32,
    pub w_bonus: f32,
}

impl BeamRewardModel {
    pub fn new(s: &Scenario) -> Self {
        let scale = csi_scale(s.radio.wavelength_m);
        // Computed in f64: scale² ≈ 1e8 and σ² ≈ 1e-8 sit at the ends of f32's comfortable range.
        let scale2 = (scale as f64) * (scale as f64);
        Self {
            tx_power_w_max: s.limits.tx_power_w_max,
            noise_comm_scaled: (scale2 * s.radio.noise_comm_w as f64) as f32,
            noise_sense_scaled: (scale2 * s.radio.noise_sense_w as f64) as f32,
            sensing_snr_min: s.limits.sensing_snr_min,
            w_shortfall: s.rewards.sensing_shortfall,
            w_bonus: s.rewards.sensing_bonus,
        }
    }

    /// r_beam per sample: `obs` `[B, OBS_BEAM]` (scaled CSI, UAV rows then target rows, each
    /// entry `re, im`), `act` `[B, ACT_BEAM]` in [-1, 1] (UAV beams, `re, im` per antenna)
    /// → `[B, 1]`. The power-excess term is left out: the normalisation keeps it at zero.
    pub fn reward(&self, obs: Tensor<2>, act: Tensor<2>) -> Tensor<2> {
        let [batch, _] = obs.dims();
        let rows = UAVS + TARGETS;
        let h = obs.reshape([batch, rows, ANTENNAS, 2]);
        let hr = h.clone().narrow(3, 0, 1).reshape([batch, rows, ANTENNAS]);
        let hi = h.narrow(3, 1, 1).reshape([batch, rows, ANTENNAS]);
        // W = √(P_max/‖A‖²)·A, as Env::beams_from_action (the tiny floor only guards 0/0).
        let norm_sq = act.clone().square().sum_dim(1).clamp_min(1e-12);
        let gain = norm_sq.recip().mul_scalar(self.tx_power_w_max * (1.0 - 1e-6) * (1.0 - 1e-6)).sqrt();
        let w = (act * gain).reshape([batch, UAVS, ANTENNAS, 2]);
        let wr = w.clone().narrow(3, 0, 1).reshape([batch, UAVS, ANTENNAS]).swap_dims(1, 2);
        let wi = w.narrow(3, 1, 1).reshape([batch, UAVS, ANTENNAS]).swap_dims(1, 2);
        // g[b, k, i] = h_k · w_i: `[B, rows, UAVS]`.
        let g_re = hr.clone().matmul(wr.clone()) - hi.clone().matmul(wi.clone());
        let g_im = hr.matmul(wi) + hi.matmul(wr);
        let p = g_re.square() + g_im.square();
        let p_uav = p.clone().narrow(1, 0, UAVS);
        let p_target = p.narrow(1, UAVS, TARGETS);
        let eye = Tensor::<2>::from_data(TensorData::new(identity(), [UAVS, UAVS]), &p_uav.device()).unsqueeze_dim::<3>(0);
        let signal = (p_uav.clone() * eye).sum_dim(2);
        let interference = p_uav.sum_dim(2) - signal.clone();
        let sinr = signal / interference.add_scalar(self.noise_comm_scaled);
        let rate = sinr.log1p().mul_scalar(core::f32::consts::LOG2_E).sum_dim(1).reshape([batch, 1]);
        let snr_mean = p_target.sum_dim(2).mean_dim(1).reshape([batch, 1]).div_scalar(self.noise_sense_scaled);
        let shortfall = snr_mean.clone().neg().add_scalar(self.sensing_snr_min).clamp_min(0.0);
        rate - shortfall.mul_scalar(self.w_shortfall) + snr_mean.mul_scalar(self.w_bonus)
    }
}

impl super::td3::ActionReward for BeamRewardModel {
    fn reward(&self, obs: Tensor<2>, act: Tensor<2>) -> Tensor<2> {
        BeamRewardModel::reward(self, obs, act)
    }
}

fn identity() -> Vec<f32> {
    (0..UAVS * UAVS).map(|k| if k / UAVS == k % UAVS { 1.0 } else { 0.0 }).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::nets::{tensor2, to_vec};
    use sixdma_core::blob::Scheme;
    use sixdma_core::env::{Env, Layer2Action};
    use sixdma_core::rng::SplitMix64;
    use sixdma_core::scenario::{ACT_BEAM, ACT_SIXDMA, ACT_UAV, OBS_BEAM};

    /// The burn reward equals the environment's r_beam on states the proposed scheme visits.
    #[test]
    fn matches_the_environment_reward() {
        let scenario = Scenario::paper_default();
        let model = BeamRewardModel::new(&scenario);
        let mut env = Env::new(scenario, Scheme::Proposed).unwrap();
        let mut rng = SplitMix64::new(3);
        let (mut obs, mut act, mut want) = (Vec::new(), Vec::new(), Vec::new());
        for episode in 0..4 {
            env.reset(episode);
            while !env.done() {
                if env.sixdma_due() {
                    let a6 = [0.0; ACT_SIXDMA].map(|_: f32| rng.symmetric_f32());
                    env.act_sixdma(&a6).unwrap();
                }
                let o = env.observe();
                let mut a = Layer2Action { uav: [[0.0; ACT_UAV]; UAVS], beam: [0.0; ACT_BEAM] };
                a.uav.as_flattened_mut().iter_mut().for_each(|x| *x = rng.symmetric_f32());
                a.beam.iter_mut().for_each(|x| *x = rng.symmetric_f32());
                let out = env.step(&a).unwrap();
                obs.extend_from_slice(&o.beam);
                act.extend_from_slice(&a.beam);
                want.push(out.reward_beam);
            }
        }
        let device = Device::flex();
        let n = want.len();
        let got = to_vec(model.reward(tensor2(obs, n, OBS_BEAM, &device), tensor2(act, n, ACT_BEAM, &device)));
        assert_eq!(got.len(), n);
        let spread = want.iter().cloned().fold(f32::NEG_INFINITY, f32::max) - want.iter().cloned().fold(f32::INFINITY, f32::min);
        assert!(spread > 0.1, "degenerate rewards (spread {spread})");
        for (k, (g, w)) in got.iter().zip(&want).enumerate() {
            assert!((g - w).abs() <= 1e-4 * w.abs().max(1.0), "sample {k}: model {g}, environment {w}");
        }
    }
}
