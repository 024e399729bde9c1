//! Experience replay: a fixed-capacity ring of flat transitions, uniform or prioritised
//! (Schaul et al. 2016: proportional variant with a sum-tree, priorities `(|δ| + ε)^α`,
//! importance weights `(N·P(i))^{−β} / max`, β annealed to 1).

use serde::{Deserialize, Serialize};
use sixdma_core::rng::SplitMix64;

/// Smallest priority, so no transition is never sampled again.
const PRIORITY_EPS: f32 = 1e-3;

/// Binary sum-tree over `capacity` leaves (capacity rounded up to a power of two).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SumTree {
    leaves: usize,
    nodes: Vec<f64>,
}

impl SumTree {
    pub fn new(capacity: usize) -> Self {
        let leaves = capacity.next_power_of_two().max(1);
        Self { leaves, nodes: vec![0.0; 2 * leaves] }
    }
    pub fn total(&self) -> f64 {
        self.nodes[1]
    }
    pub fn get(&self, i: usize) -> f64 {
        self.nodes[self.leaves + i]
    }
    pub fn set(&mut self, i: usize, value: f64) {
        let mut k = self.leaves + i;
        self.nodes[k] = value;
        while k > 1 {
            k /= 2;
            self.nodes[k] = self.nodes[2 * k] + self.nodes[2 * k + 1];
        }
    }
    /// Leaf whose cumulative range contains `mass` (0 ≤ mass < total).
    pub fn find(&self, mut mass: f64) -> usize {
        let mut k = 1;
        while k < self.leaves {
            let left = self.nodes[2 * k];
            if mass < left {
                k *= 2;
            } else {
                mass -= left;
                k = 2 * k + 1;
            }
        }
        k - self.leaves
    }
}

/// Uniform or prioritised sampling.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, clap::ValueEnum)]
pub enum ReplayKind {
    Prioritized,
    Uniform,
}

/// PER hyper-parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PerConfig {
    pub alpha: f32,
    pub beta_start: f32,
}

/// Transitions as fixed-width rows: obs, action, reward(s), next obs, done.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Replay {
    pub kind: ReplayKind,
    pub per: PerConfig,
    pub capacity: usize,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub rew_dim: usize,
    len: usize,
    next: usize,
    obs: Vec<f32>,
    act: Vec<f32>,
    rew: Vec<f32>,
    next_obs: Vec<f32>,
    done: Vec<f32>,
    tree: SumTree,
    max_priority: f32,
}

/// A sampled batch, row-major.
#[derive(Clone, Debug)]
pub struct Batch {
    pub indices: Vec<usize>,
    pub obs: Vec<f32>,
    pub act: Vec<f32>,
    pub rew: Vec<f32>,
    pub next_obs: Vec<f32>,
    pub done: Vec<f32>,
    /// Importance-sampling weights (all 1 for uniform replay).
    pub weights: Vec<f32>,
}

impl Replay {
    pub fn new(kind: ReplayKind, per: PerConfig, capacity: usize, obs_dim: usize, act_dim: usize, rew_dim: usize) -> Self {
        Self {
            kind,
            per,
            capacity,
            obs_dim,
            act_dim,
            rew_dim,
            len: 0,
            next: 0,
            obs: vec![0.0; capacity * obs_dim],
            act: vec![0.0; capacity * act_dim],
            rew: vec![0.0; capacity * rew_dim],
            next_obs: vec![0.0; capacity * obs_dim],
            done: vec![0.0; capacity],
            tree: SumTree::new(capacity),
            max_priority: 1.0,
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Adds a transition with the largest priority seen, so it is replayed at least once soon.
    pub fn push(&mut self, obs: &[f32], act: &[f32], rew: &[f32], next_obs: &[f32], done: bool) {
        let i = self.next;
        self.obs[i * self.obs_dim..(i + 1) * self.obs_dim].copy_from_slice(obs);
        self.act[i * self.act_dim..(i + 1) * self.act_dim].copy_from_slice(act);
        self.rew[i * self.rew_dim..(i + 1) * self.rew_dim].copy_from_slice(rew);
        self.next_obs[i * self.obs_dim..(i + 1) * self.obs_dim].copy_from_slice(next_obs);
        self.done[i] = if done { 1.0 } else { 0.0 };
        let p = match self.kind {
            ReplayKind::Prioritized => (self.max_priority as f64).powf(self.per.alpha as f64),
            ReplayKind::Uniform => 1.0,
        };
        self.tree.set(i, p);
        self.next = (self.next + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Samples `batch` transitions; `beta` is the current importance-sampling exponent.
    pub fn sample(&self, batch: usize, beta: f32, rng: &mut SplitMix64) -> Batch {
        let mut indices = Vec::with_capacity(batch);
        let total = self.tree.total();
        match self.kind {
            ReplayKind::Uniform => {
                for _ in 0..batch {
                    indices.push((rng.unit_f32() as f64 * self.len as f64) as usize % self.len.max(1));
                }
            }
            ReplayKind::Prioritized => {
                // Stratified: one draw per equal-mass segment.
                let seg = total / batch as f64;
                for b in 0..batch {
                    let mass = (b as f64 + rng.unit_f32() as f64) * seg;
                    indices.push(self.tree.find(mass.min(total * (1.0 - 1e-12))).min(self.len.saturating_sub(1)));
                }
            }
        }
        let mut weights = vec![1.0f32; batch];
        if self.kind == ReplayKind::Prioritized && total > 0.0 {
            let n = self.len as f64;
            let w: Vec<f64> = indices.iter().map(|&i| (n * self.tree.get(i) / total).powf(-beta as f64)).collect();
            let max = w.iter().cloned().fold(f64::MIN_POSITIVE, f64::max);
            for (o, x) in weights.iter_mut().zip(w.iter()) {
                *o = (x / max) as f32;
            }
        }
        let gather = |src: &[f32], dim: usize| -> Vec<f32> {
            let mut out = Vec::with_capacity(batch * dim);
            for &i in &indices {
                out.extend_from_slice(&src[i * dim..(i + 1) * dim]);
            }
            out
        };
        Batch {
            obs: gather(&self.obs, self.obs_dim),
            act: gather(&self.act, self.act_dim),
            rew: gather(&self.rew, self.rew_dim),
            next_obs: gather(&self.next_obs, self.obs_dim),
            done: gather(&self.done, 1),
            weights,
            indices,
        }
    }

    /// New priorities from the TD errors of a sampled batch.
    pub fn update_priorities(&mut self, indices: &[usize], td_abs: &[f32]) {
        if self.kind != ReplayKind::Prioritized {
            return;
        }
        for (&i, &td) in indices.iter().zip(td_abs.iter()) {
            let p = if td.is_finite() { td + PRIORITY_EPS } else { self.max_priority };
            self.max_priority = self.max_priority.max(p);
            self.tree.set(i, (p as f64).powf(self.per.alpha as f64));
        }
    }
}
