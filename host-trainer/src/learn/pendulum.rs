//! Pendulum-v1 (Gymnasium's dynamics: dt 0.05, max torque 2, g = 10, 200 steps, reward
//! −(θ² + 0.1 θ̇² + 0.001 u²)): the sanity benchmark that our TD3 learns a standard task
//! (NOTES §5: SB3 RL-Zoo TD3 reaches −196 ± 119).

use sixdma_core::rng::SplitMix64;

use super::replay::{PerConfig, Replay, ReplayKind};
use super::td3::{GroupSpec, MultiTd3, Td3Config, gaussian};

pub const MAX_TORQUE: f32 = 2.0;
pub const STEPS_PER_EPISODE: usize = 200;

pub struct Pendulum {
    theta_rad: f32,
    omega_radps: f32,
    steps: usize,
}

fn angle_normalize(x: f32) -> f32 {
    (x + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI
}

impl Pendulum {
    pub fn reset(rng: &mut SplitMix64) -> Self {
        Self { theta_rad: rng.symmetric_f32() * std::f32::consts::PI, omega_radps: rng.symmetric_f32(), steps: 0 }
    }
    pub fn obs(&self) -> [f32; 3] {
        [self.theta_rad.cos(), self.theta_rad.sin(), self.omega_radps]
    }
    /// One step with torque `u` (N·m); returns (reward, episode over).
    pub fn step(&mut self, u: f32) -> (f32, bool) {
        let (g, m, l, dt) = (10.0f32, 1.0f32, 1.0f32, 0.05f32);
        let u = u.clamp(-MAX_TORQUE, MAX_TORQUE);
        let th = self.theta_rad;
        let cost = angle_normalize(th).powi(2) + 0.1 * self.omega_radps.powi(2) + 0.001 * u * u;
        let omega = (self.omega_radps + (3.0 * g / (2.0 * l) * th.sin() + 3.0 / (m * l * l) * u) * dt).clamp(-8.0, 8.0);
        self.theta_rad = th + omega * dt;
        self.omega_radps = omega;
        self.steps += 1;
        (-cost, self.steps >= STEPS_PER_EPISODE)
    }
}

/// Trains TD3 on Pendulum for `steps` environment steps; returns every episode's return.
/// Settings follow RL-Zoo's TD3 Pendulum entry where they matter (γ 0.98, lr 1e-3, Gaussian
/// exploration 0.1), with 64-unit networks and 1000 random warm-up steps to fit CI.
pub fn train(steps: usize, seed: u64) -> Vec<f32> {
    let cfg =
        Td3Config { gamma: 0.98, tau: 0.005, lr_actor: 1e-3, lr_critic: 1e-3, actor_hidden: 64, critic_hidden: 64, ..Td3Config::default() };
    let group = GroupSpec { members: 1, obs_offset: 0, obs_dim: 3, act_offset: 0, act_dim: 1, actor_hidden: None };
    let mut agent = MultiTd3::new(vec![group], 3, 1, cfg, seed);
    let mut replay = Replay::new(ReplayKind::Uniform, PerConfig { alpha: 0.6, beta_start: 0.4 }, steps, 3, 1, 1);
    let mut rng = SplitMix64::new(seed ^ 0x5eed);
    let mut env = Pendulum::reset(&mut rng);
    let (mut ret, mut returns) = (0.0f32, Vec::new());
    let warmup = 1000;
    for t in 0..steps {
        let obs = env.obs();
        let a = if t < warmup { rng.symmetric_f32() } else { (agent.act(&obs)[0] + 0.1 * gaussian(&mut rng)).clamp(-1.0, 1.0) };
        let (r, done) = env.step(a * MAX_TORQUE);
        ret += r;
        // Time-limit ends are not terminal states: bootstrap through them.
        replay.push(&obs, &[a], &[r], &env.obs(), false);
        if done {
            returns.push(ret);
            ret = 0.0;
            env = Pendulum::reset(&mut rng);
        }
        if t >= warmup {
            let batch = replay.sample(256, 1.0, &mut rng);
            agent.update(&batch, &mut rng);
        }
    }
    returns
}
