//! TD3 (Fujimoto et al. 2018) for one or many agents: clipped double-Q targets, target policy
//! smoothing, delayed actor and target updates. With several agents and `centralised`
//! critics this is MATD3 (every critic sees all observations and actions); without, each
//! agent's critic sees only its own (the paper's "TD3" scheme).
//!
//! Agents come in groups of identically shaped actors (the M UAV agents; the beam agent; the
//! 6DMA agent), each group one [`Ensemble`]; all 2·n critics are one ensemble: members
//! `0..n` are the first twins, `n..2n` the second.

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use serde::{Deserialize, Serialize};
use sixdma_core::rng::SplitMix64;

use super::nets::{Ensemble, EnsembleShape, EnsembleWeights, Head, tensor2, to_vec};
use super::replay::Batch;

/// A group of agents with identically shaped actors whose observations and actions are
/// consecutive blocks of the joint vectors.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct GroupSpec {
    pub members: usize,
    pub obs_offset: usize,
    pub obs_dim: usize,
    pub act_offset: usize,
    pub act_dim: usize,
    /// The group's actor width when it is not the learner's (`Td3Config::actor_hidden`):
    /// the UAV actors' `sixdma_core::scenario::UAV_ACTOR_HIDDEN`.
    #[serde(default)]
    pub actor_hidden: Option<usize>,
}

/// Hyper-parameters (paper Table II and NOTES §5).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Td3Config {
    pub gamma: f32,
    pub tau: f32,
    pub lr_actor: f64,
    pub lr_critic: f64,
    /// Stated explicitly: burn's default is 1e-5, PyTorch's 1e-8 (NOTES §6).
    pub adam_epsilon: f32,
    pub policy_delay: u32,
    pub target_noise: f32,
    pub target_noise_clip: f32,
    pub actor_hidden: usize,
    pub critic_hidden: usize,
    pub centralised: bool,
}

impl Default for Td3Config {
    fn default() -> Self {
        Self {
            gamma: 0.99,
            tau: 0.01,
            lr_actor: 1e-4,
            lr_critic: 3e-4,
            adam_epsilon: 1e-8,
            policy_delay: 2,
            target_noise: 0.2,
            target_noise_clip: 0.5,
            actor_hidden: 64,
            critic_hidden: 64,
            centralised: true,
        }
    }
}

/// A known, differentiable reward of one agent's own observation and action, for agents whose
/// action does not change the next state: their `∂Q/∂a` is `∂r/∂a`, so the actor step can
/// ascend this exactly instead of a learned critic (the beam agent: `beam_reward`).
pub trait ActionReward: Send + Sync {
    /// `obs` `[B, obs_dim]`, `act` `[B, act_dim]` → `[B, 1]`.
    fn reward(&self, obs: Tensor<2>, act: Tensor<2>) -> Tensor<2>;
}

/// Standard normal by Box–Muller from the seeded generator.
pub fn gaussian(rng: &mut SplitMix64) -> f32 {
    let u1 = rng.unit_f32().max(1e-7);
    let u2 = rng.unit_f32();
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

/// What one update did.
#[derive(Clone, Debug, Default)]
pub struct UpdateStats {
    pub critic_loss: f32,
    pub actor_loss: Option<f32>,
    /// Mean |Q1 − y| over agents, per sample (new PER priorities).
    pub td_abs: Vec<f32>,
}

/// Everything needed to rebuild a learner exactly (weights, ids, optimiser state).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Td3State {
    pub groups: Vec<GroupSpec>,
    pub cfg: Td3Config,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub actors: Vec<EnsembleWeights>,
    pub actor_targets: Vec<EnsembleWeights>,
    pub critic: EnsembleWeights,
    pub critic_target: EnsembleWeights,
    pub actor_optim: Vec<u8>,
    pub critic_optim: Vec<u8>,
    pub updates: u64,
}

pub struct MultiTd3 {
    pub groups: Vec<GroupSpec>,
    pub cfg: Td3Config,
    pub obs_dim: usize,
    pub act_dim: usize,
    n_agents: usize,
    critic_in: usize,
    actor_shapes: Vec<EnsembleShape>,
    critic_shape: EnsembleShape,
    actors: Vec<Ensemble>,
    actors_valid: Vec<Ensemble>,
    actor_targets: Vec<Ensemble>,
    critic: Ensemble,
    critic_target: Ensemble,
    actor_opt: ModuleOptimizer,
    critic_opt: ModuleOptimizer,
    updates: u64,
    device: Device,
    plain: Device,
    /// Per group: the reward its actors ascend instead of their first critic (None: the critic).
    action_rewards: Vec<Option<Box<dyn ActionReward>>>,
    /// Critic-only updates (a critic warm-up before fine-tuning cloned actors); not part of
    /// the checkpoint: the run configuration decides it.
    pub actors_frozen: bool,
    /// Weight of a behaviour-cloning term toward [`MultiTd3::set_bc_anchor`]'s actors in the
    /// actor step (TD3+BC's term, Fujimoto & Gu, NeurIPS 2021, with the clone standing in for
    /// the dataset's actions); 0 = off. Set by the run per episode, not checkpointed.
    pub bc_weight: f32,
    bc_anchor: Option<Vec<Ensemble>>,
}

fn adam(eps: f32) -> ModuleOptimizer {
    AdamConfig::new().with_epsilon(eps).init()
}

impl MultiTd3 {
    pub fn new(groups: Vec<GroupSpec>, obs_dim: usize, act_dim: usize, cfg: Td3Config, seed: u64) -> Self {
        let plain = Device::flex();
        let device = plain.clone().autodiff();
        let n_agents = groups.iter().map(|g| g.members).sum();
        let n_groups = groups.len();
        let critic_in = if cfg.centralised { obs_dim + act_dim } else { groups.iter().map(|g| g.obs_dim + g.act_dim).max().unwrap_or(0) };
        let actor_shapes: Vec<EnsembleShape> = groups
            .iter()
            .map(|g| EnsembleShape {
                members: g.members,
                inputs: g.obs_dim,
                hidden1: g.actor_hidden.unwrap_or(cfg.actor_hidden),
                hidden2: g.actor_hidden.unwrap_or(cfg.actor_hidden),
                outputs: g.act_dim,
                head: Head::Tanh,
            })
            .collect();
        let critic_shape = EnsembleShape {
            members: 2 * n_agents,
            inputs: critic_in,
            hidden1: cfg.critic_hidden,
            hidden2: cfg.critic_hidden,
            outputs: 1,
            head: Head::Linear,
        };
        let actors: Vec<Ensemble> =
            actor_shapes.iter().enumerate().map(|(k, s)| Ensemble::init(*s, seed.wrapping_add(k as u64 + 1), &device)).collect();
        let critic = Ensemble::init(critic_shape, seed.wrapping_add(1000), &device);
        let actors_valid: Vec<Ensemble> = actors.iter().map(|a| a.valid()).collect();
        Self {
            actor_targets: actors_valid.clone(),
            actors_valid,
            critic_target: critic.valid(),
            groups,
            cfg,
            obs_dim,
            act_dim,
            n_agents,
            critic_in,
            actor_shapes,
            critic_shape,
            actors,
            critic,
            actor_opt: adam(cfg.adam_epsilon),
            critic_opt: adam(cfg.adam_epsilon),
            updates: 0,
            device,
            plain,
            action_rewards: (0..n_groups).map(|_| None).collect(),
            actors_frozen: false,
            bc_weight: 0.0,
            bc_anchor: None,
        }
    }

    /// Lets group `group`'s actors ascend `reward` instead of their first critic (None undoes
    /// it). Not part of the checkpoint: the run configuration decides it.
    pub fn set_action_reward(&mut self, group: usize, reward: Option<Box<dyn ActionReward>>) {
        if let Some(slot) = self.action_rewards.get_mut(group) {
            *slot = reward;
        }
    }

    pub fn n_agents(&self) -> usize {
        self.n_agents
    }
    pub fn updates(&self) -> u64 {
        self.updates
    }
    pub fn actor_shapes(&self) -> &[EnsembleShape] {
        &self.actor_shapes
    }
    /// Host copies of the online actors (for export).
    pub fn actor_weights(&self) -> Vec<EnsembleWeights> {
        self.actors.iter().zip(self.actor_shapes.iter()).map(|(a, s)| a.to_weights(*s)).collect()
    }

    /// Puts back actors saved by [`MultiTd3::actor_weights`] (same shapes and parameter ids);
    /// their targets become copies.
    pub fn set_actor_weights(&mut self, weights: &[EnsembleWeights]) {
        self.actors = weights.iter().map(|w| Ensemble::from_weights(w, &self.device)).collect();
        self.actors_valid = self.actors.iter().map(|a| a.valid()).collect();
        self.actor_targets = self.actors_valid.clone();
    }

    /// `[B, S]` joint observations → per group `[members, B, obs_dim]`.
    fn split_obs(&self, obs: Tensor<2>, batch: usize) -> Vec<Tensor<3>> {
        self.groups.iter().map(|g| Self::block(&obs, batch, g.members, g.obs_offset, g.obs_dim)).collect()
    }

    /// `[B, A]` joint actions → per group `[members, B, act_dim]`.
    fn split_act(&self, act: Tensor<2>, batch: usize) -> Vec<Tensor<3>> {
        self.groups.iter().map(|g| Self::block(&act, batch, g.members, g.act_offset, g.act_dim)).collect()
    }

    /// Columns `offset .. offset + members·dim` of `[B, ·]` as `[members, B, dim]`.
    fn block(t: &Tensor<2>, batch: usize, members: usize, offset: usize, dim: usize) -> Tensor<3> {
        t.clone().narrow(1, offset, members * dim).reshape([batch, members, dim]).swap_dims(0, 1)
    }

    /// Per-group `[members, B, act_dim]` → joint `[B, A]`.
    fn join_act(&self, parts: Vec<Tensor<3>>, batch: usize) -> Tensor<2> {
        let cols: Vec<Tensor<2>> =
            parts.into_iter().zip(self.groups.iter()).map(|(p, g)| p.swap_dims(0, 1).reshape([batch, g.members * g.act_dim])).collect();
        Tensor::cat(cols, 1)
    }

    /// Per group `[members, B, obs_dim]` → `[members, B, act_dim]`. A group whose ensemble has
    /// one member for several agents shares it: the agents' rows go through it as one batch
    /// (parameter sharing; [`MultiTd3::share_group`]).
    fn policy(actors: &[Ensemble], obs_parts: Vec<Tensor<3>>) -> Vec<Tensor<3>> {
        actors
            .iter()
            .zip(obs_parts)
            .map(|(a, o)| {
                let [agents, batch, dim] = o.dims();
                if agents > 1 && a.members() == 1 {
                    let out = a.forward(o.reshape([1, agents * batch, dim]), Head::Tanh);
                    let act = out.dims()[2];
                    out.reshape([agents, batch, act])
                } else {
                    a.forward(o, Head::Tanh)
                }
            })
            .collect()
    }

    /// Fixes the current actors as the behaviour-cloning anchor of [`MultiTd3::bc_weight`].
    pub fn set_bc_anchor(&mut self) {
        self.bc_anchor = Some(self.actors_valid.clone());
    }

    pub fn has_bc_anchor(&self) -> bool {
        self.bc_anchor.is_some()
    }

    /// Makes group `group` share one actor among its agents (Terry et al., "Revisiting
    /// parameter sharing in multi-agent deep RL", 2020): each agent's own observation tells it
    /// apart, and the actor learns from all agents' samples. Re-initialises that actor.
    pub fn share_group(&mut self, group: usize, seed: u64) {
        let Some(shape) = self.actor_shapes.get_mut(group) else { return };
        shape.members = 1;
        self.actors[group] = Ensemble::init(*shape, seed, &self.device);
        self.actors_valid = self.actors.iter().map(|a| a.valid()).collect();
        self.actor_targets = self.actors_valid.clone();
        self.actor_opt = adam(self.cfg.adam_epsilon);
    }

    /// Critic input for every agent: `[n, B, critic_in]`. `act_per_agent` is `[n, B, A]`
    /// (centralised, each agent's own view of the joint action) or the per-group actions.
    fn critic_input(&self, obs: &Tensor<2>, joint_act_per_agent: Tensor<3>, own_act: &[Tensor<3>], batch: usize) -> Tensor<3> {
        let n = self.n_agents;
        if self.cfg.centralised {
            let o = obs.clone().unsqueeze_dim::<3>(0).repeat_dim(0, n);
            Tensor::cat(vec![o, joint_act_per_agent], 2)
        } else {
            let device = obs.device();
            let parts: Vec<Tensor<3>> = self
                .split_obs(obs.clone(), batch)
                .into_iter()
                .zip(own_act.iter())
                .zip(self.groups.iter())
                .map(|((o, a), g)| {
                    let x = Tensor::cat(vec![o, a.clone()], 2);
                    let pad = self.critic_in - g.obs_dim - g.act_dim;
                    if pad > 0 { Tensor::cat(vec![x, Tensor::zeros([g.members, batch, pad], &device)], 2) } else { x }
                })
                .collect();
            Tensor::cat(parts, 0)
        }
    }

    /// Q-values of all 2·n critic members `[2n, B, 1]` for one joint action `[B, A]`. With
    /// centralised critics every member sees the same input, so it is not repeated.
    fn all_twins(&self, net: &Ensemble, obs: &Tensor<2>, act: Tensor<2>, batch: usize) -> Tensor<3> {
        if self.cfg.centralised {
            net.forward_shared(Tensor::cat(vec![obs.clone(), act], 1), Head::Linear)
        } else {
            let own = self.split_act(act.clone(), batch);
            let joint = act.unsqueeze_dim::<3>(0).repeat_dim(0, self.n_agents);
            let x = self.critic_input(obs, joint, &own, batch);
            net.forward(Tensor::cat(vec![x.clone(), x], 0), Head::Linear)
        }
    }

    /// Deterministic joint action for one joint observation (no exploration noise).
    pub fn act(&self, obs: &[f32]) -> Vec<f32> {
        let o = tensor2(obs.to_vec(), 1, self.obs_dim, &self.plain);
        let parts = Self::policy(&self.actors_valid, self.split_obs(o, 1));
        to_vec(self.join_act(parts, 1))
    }

    /// One TD3 update on a sampled batch.
    pub fn update(&mut self, b: &Batch, rng: &mut SplitMix64) -> UpdateStats {
        let bs = b.weights.len();
        let n = self.n_agents;
        let cfg = self.cfg;
        // Targets on plain tensors: no graph is recorded for them.
        let next_obs = tensor2(b.next_obs.clone(), bs, self.obs_dim, &self.plain);
        let noise: Vec<f32> = (0..bs * self.act_dim)
            .map(|_| (gaussian(rng) * cfg.target_noise).clamp(-cfg.target_noise_clip, cfg.target_noise_clip))
            .collect();
        let next_parts = Self::policy(&self.actor_targets, self.split_obs(next_obs.clone(), bs));
        let next_act = (self.join_act(next_parts, bs) + tensor2(noise, bs, self.act_dim, &self.plain)).clamp(-1.0, 1.0);
        let q_next = self.all_twins(&self.critic_target, &next_obs, next_act, bs);
        let q_next = q_next.clone().narrow(0, 0, n).min_pair(q_next.narrow(0, n, n));
        let rew = tensor2(b.rew.clone(), bs, n, &self.plain).swap_dims(0, 1).unsqueeze_dim::<3>(2);
        let not_done = tensor2(b.done.clone(), bs, 1, &self.plain).neg().add_scalar(1.0).unsqueeze_dim::<3>(0);
        let y = rew + q_next * not_done.mul_scalar(cfg.gamma);

        // Critic step.
        let obs = tensor2(b.obs.clone(), bs, self.obs_dim, &self.device);
        let act = tensor2(b.act.clone(), bs, self.act_dim, &self.device);
        let q = self.all_twins(&self.critic, &obs, act.clone(), bs);
        let y2 = Tensor::cat(vec![y.clone(), y.clone()], 0);
        let w = tensor2(b.weights.clone(), bs, 1, &self.device).unsqueeze_dim::<3>(0);
        let err = q.clone() - y2;
        let critic_loss = (err.clone().square() * w).mean().mul_scalar(2.0 * n as f32);
        let td = (q.narrow(0, 0, n).inner() - y).abs().mean_dim(0);
        let td_abs = to_vec(td);
        let critic_loss_value = to_vec(critic_loss.clone().inner())[0];
        let grads = GradientsParams::from_grads(critic_loss.backward(), &self.critic);
        let critic = std::mem::replace(&mut self.critic, Ensemble::init(self.critic_shape, 0, &self.plain));
        self.critic = self.critic_opt.step(cfg.lr_critic, critic, grads);
        self.updates += 1;

        // Delayed actor step and target updates.
        let mut actor_loss = None;
        if self.updates.is_multiple_of(cfg.policy_delay as u64) && !self.actors_frozen {
            let obs_parts = self.split_obs(obs.clone(), bs);
            let cur_parts = Self::policy(&self.actors, obs_parts.clone());
            let cur = self.join_act(cur_parts.clone(), bs);
            let cur_bc = cur.clone();
            // Agent i's view: its own action from its policy, everyone else's from the batch.
            let mut mask = vec![0.0f32; n * self.act_dim];
            let mut agent = 0;
            for g in &self.groups {
                for m in 0..g.members {
                    let start = g.act_offset + m * g.act_dim;
                    mask[agent * self.act_dim + start..agent * self.act_dim + start + g.act_dim].fill(1.0);
                    agent += 1;
                }
            }
            let mask = tensor2(mask, n, self.act_dim, &self.device).unsqueeze_dim::<3>(1);
            let inv = mask.clone().neg().add_scalar(1.0);
            let joint = act.unsqueeze_dim::<3>(0) * inv + cur.unsqueeze_dim::<3>(0) * mask;
            let x = self.critic_input(&obs, joint, &cur_parts, bs);
            let objective = self.actor_objective(x, &obs_parts, &cur_parts, bs);
            let mut loss = objective.mean().neg().mul_scalar(n as f32);
            if let (Some(anchor), true) = (&self.bc_anchor, self.bc_weight > 0.0) {
                let plain_obs = tensor2(b.obs.clone(), bs, self.obs_dim, &self.plain);
                let target = to_vec(self.join_act(Self::policy(anchor, self.split_obs(plain_obs, bs)), bs));
                let target = tensor2(target, bs, self.act_dim, &self.device);
                loss = loss + (cur_bc - target).square().mean().mul_scalar(self.bc_weight);
            }
            actor_loss = Some(to_vec(loss.clone().inner())[0]);
            let grads = GradientsParams::from_grads(loss.backward(), &self.actors);
            let actors = std::mem::take(&mut self.actors);
            self.actors = self.actor_opt.step(cfg.lr_actor, actors, grads);
            self.actors_valid = self.actors.iter().map(|a| a.valid()).collect();
            let targets = std::mem::take(&mut self.actor_targets);
            self.actor_targets = targets.into_iter().zip(self.actors.iter()).map(|(t, o)| t.soft_update(o, cfg.tau)).collect();
            let ct = std::mem::replace(&mut self.critic_target, Ensemble::init(self.critic_shape, 0, &self.plain));
            self.critic_target = ct.soft_update(&self.critic, cfg.tau);
        }
        UpdateStats { critic_loss: critic_loss_value, actor_loss, td_abs }
    }

    /// A fresh Adam for [`MultiTd3::clone_step`], so that cloning leaves the TD3 actor
    /// optimiser's moments untouched.
    pub fn clone_optimizer(&self) -> ModuleOptimizer {
        adam(self.cfg.adam_epsilon)
    }

    /// One behaviour-cloning step: every actor regresses on `target` (`[B, A]` joint actions in
    /// [-1, 1]) from `obs` (`[B, S]`), mean squared error over all action entries. Targets are
    /// reset to the online actors, so a TD3 phase that follows starts from the clone.
    pub fn clone_step(&mut self, opt: &mut ModuleOptimizer, obs: &[f32], target: &[f32], lr: f64) -> f32 {
        let bs = target.len() / self.act_dim.max(1);
        let o = tensor2(obs.to_vec(), bs, self.obs_dim, &self.device);
        let t = tensor2(target.to_vec(), bs, self.act_dim, &self.device);
        let cur = self.join_act(Self::policy(&self.actors, self.split_obs(o, bs)), bs);
        let loss = (cur - t).square().mean();
        let value = to_vec(loss.clone().inner())[0];
        self.descend_actors(opt, lr, loss);
        value
    }

    /// One optimiser step of the online actors on `loss`, their targets reset to copies (the
    /// supervised steps of the teacher phase).
    fn descend_actors(&mut self, opt: &mut ModuleOptimizer, lr: f64, loss: Tensor<1>) {
        let grads = GradientsParams::from_grads(loss.backward(), &self.actors);
        let actors = std::mem::take(&mut self.actors);
        self.actors = opt.step(lr, actors, grads);
        self.actors_valid = self.actors.iter().map(|a| a.valid()).collect();
        self.actor_targets = self.actors_valid.clone();
    }

    /// One step that ascends a known reward for group `group`'s actors (`reward` of their own
    /// observation and action, as [`ActionReward`]) while every actor stays near `target`
    /// (`[B, A]`, weight `bc_weight` on the mean squared error): a clone polished on the
    /// objective its teacher optimises. Returns the mean reward of the batch.
    #[allow(clippy::too_many_arguments)]
    pub fn reward_step(
        &mut self,
        opt: &mut ModuleOptimizer,
        obs: &[f32],
        target: &[f32],
        lr: f64,
        reward: &dyn ActionReward,
        group: usize,
        bc_weight: f32,
    ) -> f32 {
        let bs = target.len() / self.act_dim.max(1);
        let o = tensor2(obs.to_vec(), bs, self.obs_dim, &self.device);
        let t = tensor2(target.to_vec(), bs, self.act_dim, &self.device);
        let obs_parts = self.split_obs(o, bs);
        let cur_parts = Self::policy(&self.actors, obs_parts.clone());
        let g = self.groups[group];
        let ro = obs_parts[group].clone().narrow(0, 0, 1).reshape([bs, g.obs_dim]);
        let ra = cur_parts[group].clone().narrow(0, 0, 1).reshape([bs, g.act_dim]);
        let r = reward.reward(ro, ra).mean();
        let value = to_vec(r.clone().inner())[0];
        let cur = self.join_act(cur_parts, bs);
        let loss = r.neg() + (cur - t).square().mean().mul_scalar(bc_weight);
        self.descend_actors(opt, lr, loss);
        value
    }

    /// What each agent's actor ascends, `[n, B, 1]`: its first critic on `critic_x`
    /// (`[n, B, critic_in]`), or its group's [`ActionReward`] of its own observation and
    /// current action. Critics are evaluated only for the groups that ascend them.
    fn actor_objective(&self, critic_x: Tensor<3>, obs_parts: &[Tensor<3>], cur_parts: &[Tensor<3>], batch: usize) -> Tensor<3> {
        if self.action_rewards.iter().all(|r| r.is_none()) {
            return self.critic.forward_members(critic_x, Head::Linear, 0, self.n_agents);
        }
        let mut parts = Vec::new();
        let mut agent = 0;
        for (k, g) in self.groups.iter().enumerate() {
            match &self.action_rewards[k] {
                Some(model) => {
                    for m in 0..g.members {
                        let o = obs_parts[k].clone().narrow(0, m, 1).reshape([batch, g.obs_dim]);
                        let a = cur_parts[k].clone().narrow(0, m, 1).reshape([batch, g.act_dim]);
                        parts.push(model.reward(o, a).unsqueeze_dim::<3>(0));
                    }
                }
                None => {
                    let x = critic_x.clone().narrow(0, agent, g.members);
                    parts.push(self.critic.forward_members(x, Head::Linear, agent, g.members));
                }
            }
            agent += g.members;
        }
        Tensor::cat(parts, 0)
    }

    /// Snapshot for a checkpoint.
    pub fn state(&self) -> Result<Td3State, String> {
        let shapes = &self.actor_shapes;
        Ok(Td3State {
            groups: self.groups.clone(),
            cfg: self.cfg,
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
            actors: self.actors.iter().zip(shapes).map(|(a, s)| a.to_weights(*s)).collect(),
            actor_targets: self.actor_targets.iter().zip(shapes).map(|(a, s)| a.to_weights(*s)).collect(),
            critic: self.critic.to_weights(self.critic_shape),
            critic_target: self.critic_target.to_weights(self.critic_shape),
            actor_optim: self.actor_opt.into_bytes().map_err(|e| format!("actor optimiser state: {e:?}"))?.to_vec(),
            critic_optim: self.critic_opt.into_bytes().map_err(|e| format!("critic optimiser state: {e:?}"))?.to_vec(),
            updates: self.updates,
        })
    }

    /// Rebuilds a learner from a checkpoint snapshot.
    pub fn from_state(s: &Td3State) -> Result<Self, String> {
        let mut me = Self::new(s.groups.clone(), s.obs_dim, s.act_dim, s.cfg, 0);
        if s.actors.len() != me.actors.len() || s.critic.shape != me.critic_shape {
            return Err("checkpoint shapes do not match this configuration".into());
        }
        // A shared group's actor has one member: the checkpoint's shapes say so.
        me.actor_shapes = s.actors.iter().map(|w| w.shape).collect();
        me.actors = s.actors.iter().map(|w| Ensemble::from_weights(w, &me.device)).collect();
        me.actors_valid = me.actors.iter().map(|a| a.valid()).collect();
        me.actor_targets = s.actor_targets.iter().map(|w| Ensemble::from_weights(w, &me.plain)).collect();
        me.critic = Ensemble::from_weights(&s.critic, &me.device);
        me.critic_target = Ensemble::from_weights(&s.critic_target, &me.plain);
        me.actor_opt = adam(s.cfg.adam_epsilon)
            .from_bytes(burn::tensor::Bytes::from_bytes_vec(s.actor_optim.clone()))
            .map_err(|e| format!("actor optimiser state: {e:?}"))?;
        me.critic_opt = adam(s.cfg.adam_epsilon)
            .from_bytes(burn::tensor::Bytes::from_bytes_vec(s.critic_optim.clone()))
            .map_err(|e| format!("critic optimiser state: {e:?}"))?;
        me.updates = s.updates;
        Ok(me)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// r = −(a − target(o))², target(o) = 0.5·o₀: the best action depends on the observation.
    struct Quadratic;
    impl ActionReward for Quadratic {
        fn reward(&self, obs: Tensor<2>, act: Tensor<2>) -> Tensor<2> {
            (act - obs.narrow(1, 0, 1).mul_scalar(0.5)).square().neg()
        }
    }

    /// A shared group: one actor serves three agents, learns one map from all their samples,
    /// and a checkpoint keeps it shared.
    #[test]
    fn a_shared_group_clones_one_map_for_every_agent_and_survives_a_checkpoint() {
        let groups = vec![GroupSpec { members: 3, obs_offset: 0, obs_dim: 2, act_offset: 0, act_dim: 1, actor_hidden: None }];
        let mut agent = MultiTd3::new(groups, 6, 3, Td3Config::default(), 2);
        agent.share_group(0, 11);
        assert_eq!(agent.actor_shapes()[0].members, 1);
        let mut rng = SplitMix64::new(3);
        let batch = 64;
        let obs: Vec<f32> = (0..batch * 6).map(|_| rng.symmetric_f32()).collect();
        // Each agent's label is half its own first observation entry.
        let labels: Vec<f32> = obs.chunks_exact(2).map(|o| 0.5 * o[0]).collect();
        let mut opt = agent.clone_optimizer();
        let first = agent.clone_step(&mut opt, &obs, &labels, 3e-3);
        let mut last = first;
        for _ in 0..300 {
            last = agent.clone_step(&mut opt, &obs, &labels, 3e-3);
        }
        assert!(last < 0.1 * first, "loss {first} → {last}");
        // The same observation gives the same action whichever agent sees it.
        let a = agent.act(&[0.4, -0.2, 0.4, -0.2, 0.4, -0.2]);
        assert!(a[0] == a[1] && a[1] == a[2], "{a:?}");
        let back = MultiTd3::from_state(&agent.state().unwrap()).unwrap();
        assert_eq!(back.actor_shapes()[0].members, 1);
        assert_eq!(back.act(&obs[..6]), agent.act(&obs[..6]));
    }

    /// `reward_step` climbs the given reward; a heavy label anchor holds the actor at the
    /// labels instead.
    #[test]
    fn reward_step_climbs_the_reward_and_the_anchor_holds() {
        let groups = vec![GroupSpec { members: 1, obs_offset: 0, obs_dim: 2, act_offset: 0, act_dim: 1, actor_hidden: None }];
        let cfg = Td3Config::default();
        let mut rng = SplitMix64::new(5);
        let batch = 64;
        let obs: Vec<f32> = (0..batch * 2).map(|_| rng.symmetric_f32()).collect();
        let labels = vec![-0.8f32; batch];
        let error = |agent: &MultiTd3| {
            (0..batch).map(|k| (agent.act(&obs[2 * k..2 * k + 2])[0] - 0.5 * obs[2 * k]).powi(2)).sum::<f32>() / batch as f32
        };
        let mut free = MultiTd3::new(groups.clone(), 2, 1, cfg, 4);
        let mut anchored = MultiTd3::new(groups, 2, 1, cfg, 4);
        let start = error(&free);
        let (mut opt_free, mut opt_anchored) = (free.clone_optimizer(), anchored.clone_optimizer());
        for _ in 0..400 {
            free.reward_step(&mut opt_free, &obs, &labels, 3e-3, &Quadratic, 0, 0.0);
            anchored.reward_step(&mut opt_anchored, &obs, &labels, 3e-3, &Quadratic, 0, 100.0);
        }
        assert!(error(&free) < 0.1 * start, "squared error {start} → {}", error(&free));
        let off_label = (0..batch).map(|k| (anchored.act(&obs[2 * k..2 * k + 2])[0] + 0.8).abs()).fold(0.0f32, f32::max);
        assert!(off_label < 0.05, "the anchored actor left its labels by {off_label}");
    }

    /// One-step transitions from `obs` (2 entries each) with action 0, reward 0, all terminal:
    /// the critics learn Q = 0, so only an action reward or a BC term moves the actor.
    fn terminal_zero_reward_batch(obs: &[f32], batch: usize) -> Batch {
        Batch {
            indices: (0..batch).collect(),
            obs: obs.to_vec(),
            act: vec![0.0; batch],
            rew: vec![0.0; batch],
            next_obs: obs.to_vec(),
            done: vec![1.0; batch],
            weights: vec![1.0; batch],
        }
    }

    /// With an action reward attached, the actor climbs it (whatever its critic says, here one
    /// trained on zero rewards); without, the same updates leave the policy where it was.
    #[test]
    fn an_action_reward_replaces_the_critic_in_the_actor_step() {
        let groups = vec![GroupSpec { members: 1, obs_offset: 0, obs_dim: 2, act_offset: 0, act_dim: 1, actor_hidden: None }];
        let cfg = Td3Config { lr_actor: 3e-3, ..Td3Config::default() };
        let mut rng = SplitMix64::new(9);
        let batch = 64;
        let obs: Vec<f32> = (0..batch * 2).map(|_| rng.symmetric_f32()).collect();
        let b = terminal_zero_reward_batch(&obs, batch);
        let error = |agent: &MultiTd3| {
            (0..batch).map(|k| (agent.act(&obs[2 * k..2 * k + 2])[0] - 0.5 * obs[2 * k]).powi(2)).sum::<f32>() / batch as f32
        };
        let mut with = MultiTd3::new(groups.clone(), 2, 1, cfg, 4);
        with.set_action_reward(0, Some(Box::new(Quadratic)));
        let mut without = MultiTd3::new(groups, 2, 1, cfg, 4);
        let start = error(&with);
        assert_eq!(start, error(&without));
        for _ in 0..400 {
            with.update(&b, &mut rng);
            without.update(&b, &mut rng);
        }
        let (learned, critic_only) = (error(&with), error(&without));
        assert!(learned < 0.1 * start, "squared error {start} → {learned}");
        assert!(critic_only > 0.5 * start, "critic-only run moved too: {start} → {critic_only}");
    }

    /// The behaviour-cloning term holds the actor at its anchor while the reward pulls away;
    /// without it the same updates move the actor to the reward's optimum.
    #[test]
    fn a_bc_term_holds_the_actor_at_its_anchor() {
        let groups = vec![GroupSpec { members: 1, obs_offset: 0, obs_dim: 2, act_offset: 0, act_dim: 1, actor_hidden: None }];
        let cfg = Td3Config { lr_actor: 3e-3, ..Td3Config::default() };
        let mut rng = SplitMix64::new(12);
        let batch = 64;
        let obs: Vec<f32> = (0..batch * 2).map(|_| rng.symmetric_f32()).collect();
        let b = terminal_zero_reward_batch(&obs, batch);
        let moved = |agent: &MultiTd3, before: &[f32]| {
            (0..batch).map(|k| (agent.act(&obs[2 * k..2 * k + 2])[0] - before[k]).abs()).fold(0.0f32, f32::max)
        };
        let mut anchored = MultiTd3::new(groups.clone(), 2, 1, cfg, 4);
        let mut free = MultiTd3::new(groups, 2, 1, cfg, 4);
        let before: Vec<f32> = (0..batch).map(|k| free.act(&obs[2 * k..2 * k + 2])[0]).collect();
        for agent in [&mut anchored, &mut free] {
            agent.set_action_reward(0, Some(Box::new(Quadratic)));
        }
        anchored.set_bc_anchor();
        anchored.bc_weight = 100.0;
        for _ in 0..400 {
            anchored.update(&b, &mut rng);
            free.update(&b, &mut rng);
        }
        let (held, left) = (moved(&anchored, &before), moved(&free, &before));
        assert!(held < 0.2 * left, "anchored moved {held}, free {left}");
    }
}
