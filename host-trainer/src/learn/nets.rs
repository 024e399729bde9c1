//! Ensembles of identically shaped MLPs evaluated with one batched matmul per layer
//! (`[A, B, in] × [A, in, out]`): the M UAV actors are one ensemble, the 2·(M+1) centralised
//! critics of layer 2 another, so an update runs a handful of large ops instead of many small
//! ones.

use burn::module::{Module, Param, ParamId};
use burn::prelude::*;
use burn::tensor::TensorData;
use serde::{Deserialize, Serialize};
use sixdma_core::rng::SplitMix64;

/// Output non-linearity of an ensemble.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Head {
    /// Actors: actions in [-1, 1].
    Tanh,
    /// Critics: unbounded Q-values.
    Linear,
}

/// `A` MLPs `in → h1 (ReLU) → h2 (ReLU) → out (head)`.
#[derive(Module, Debug)]
pub struct Ensemble {
    pub w1: Param<Tensor<3>>,
    pub b1: Param<Tensor<3>>,
    pub w2: Param<Tensor<3>>,
    pub b2: Param<Tensor<3>>,
    pub w3: Param<Tensor<3>>,
    pub b3: Param<Tensor<3>>,
}

/// Shape of an ensemble.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct EnsembleShape {
    pub members: usize,
    pub inputs: usize,
    pub hidden1: usize,
    pub hidden2: usize,
    pub outputs: usize,
    pub head: Head,
}

impl EnsembleShape {
    /// `[A, rows, cols]` of each parameter, in field order.
    pub fn param_shapes(&self) -> [[usize; 3]; 6] {
        let a = self.members;
        [
            [a, self.inputs, self.hidden1],
            [a, 1, self.hidden1],
            [a, self.hidden1, self.hidden2],
            [a, 1, self.hidden2],
            [a, self.hidden2, self.outputs],
            [a, 1, self.outputs],
        ]
    }
}

/// Host copy of an ensemble: values and parameter ids (the optimiser state is keyed by id).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnsembleWeights {
    pub shape: EnsembleShape,
    pub ids: [u64; 6],
    pub values: [Vec<f32>; 6],
}

fn tensor3(values: Vec<f32>, shape: [usize; 3], device: &Device) -> Tensor<3> {
    Tensor::from_data(TensorData::new(values, shape), device)
}

/// Host values of a tensor.
pub fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap_or_default()
}

impl Ensemble {
    /// PyTorch's default `Linear` initialisation, U(±1/√fan_in) for weights and biases, drawn
    /// from a seeded SplitMix64 so that a seed fixes the initial networks on any machine.
    pub fn init(shape: EnsembleShape, seed: u64, device: &Device) -> Self {
        let mut rng = SplitMix64::new(seed);
        let fan_in = [shape.inputs, shape.inputs, shape.hidden1, shape.hidden1, shape.hidden2, shape.hidden2];
        let mut values: [Vec<f32>; 6] = Default::default();
        for (k, dims) in shape.param_shapes().iter().enumerate() {
            let bound = 1.0 / (fan_in[k] as f32).sqrt();
            values[k] = (0..dims.iter().product::<usize>()).map(|_| rng.symmetric_f32() * bound).collect();
        }
        let ids = [0; 6].map(|_| ParamId::new().val());
        Self::from_weights(&EnsembleWeights { shape, ids, values }, device)
    }

    /// Rebuilds an ensemble from host weights, keeping the parameter ids.
    pub fn from_weights(w: &EnsembleWeights, device: &Device) -> Self {
        let shapes = w.shape.param_shapes();
        let p = |k: usize| {
            let mut param = Param::from_tensor(tensor3(w.values[k].clone(), shapes[k], device));
            param.id = ParamId::from(w.ids[k]);
            param
        };
        Self { w1: p(0), b1: p(1), w2: p(2), b2: p(3), w3: p(4), b3: p(5) }
    }

    pub fn to_weights(&self, shape: EnsembleShape) -> EnsembleWeights {
        let params = [&self.w1, &self.b1, &self.w2, &self.b2, &self.w3, &self.b3];
        EnsembleWeights { shape, ids: params.map(|p| p.id.val()), values: params.map(|p| to_vec(p.val().inner())) }
    }

    /// Members A of the ensemble.
    pub fn members(&self) -> usize {
        self.w1.val().dims()[0]
    }

    /// `x`: `[A, B, in]` (or `[1, B, in]`, broadcast to every member) → `[A, B, out]`.
    pub fn forward(&self, x: Tensor<3>, head: Head) -> Tensor<3> {
        let h = burn::tensor::activation::relu(x.matmul(self.w1.val()) + self.b1.val());
        let h = burn::tensor::activation::relu(h.matmul(self.w2.val()) + self.b2.val());
        let y = h.matmul(self.w3.val()) + self.b3.val();
        match head {
            Head::Tanh => y.tanh(),
            Head::Linear => y,
        }
    }

    /// [`forward`](Self::forward) for an input `[B, in]` that every member shares: the first
    /// layer becomes one `[B, in] × [in, A·h1]` matmul, which flex runs faster than `A`
    /// batched ones (and the input is not repeated `A` times).
    pub fn forward_shared(&self, x: Tensor<2>, head: Head) -> Tensor<3> {
        let [members, inputs, hidden1] = self.w1.val().dims();
        let batch = x.dims()[0];
        let w1 = self.w1.val().swap_dims(0, 1).reshape([inputs, members * hidden1]);
        let h = x.matmul(w1).reshape([batch, members, hidden1]).swap_dims(0, 1);
        let h = burn::tensor::activation::relu(h + self.b1.val());
        let h = burn::tensor::activation::relu(h.matmul(self.w2.val()) + self.b2.val());
        let y = h.matmul(self.w3.val()) + self.b3.val();
        match head {
            Head::Tanh => y.tanh(),
            Head::Linear => y,
        }
    }

    /// Like [`forward`](Self::forward) with only members `start..start + count` (their
    /// parameters sliced, so gradients still reach them): the actor step needs only the first
    /// twins of the critics.
    pub fn forward_members(&self, x: Tensor<3>, head: Head, start: usize, count: usize) -> Tensor<3> {
        let p = |t: &Param<Tensor<3>>| t.val().narrow(0, start, count);
        let h = burn::tensor::activation::relu(x.matmul(p(&self.w1)) + p(&self.b1));
        let h = burn::tensor::activation::relu(h.matmul(p(&self.w2)) + p(&self.b2));
        let y = h.matmul(p(&self.w3)) + p(&self.b3);
        match head {
            Head::Tanh => y.tanh(),
            Head::Linear => y,
        }
    }

    /// Polyak averaging `self ← τ·online + (1 − τ)·self` on plain (non-autodiff) tensors:
    /// blending autodiff tensors would leak gradients into the online network (NOTES §6).
    pub fn soft_update(self, online: &Ensemble, tau: f32) -> Self {
        let blend = |target: Param<Tensor<3>>, src: &Param<Tensor<3>>| {
            let s = src.val().inner();
            target.map(|t| t.inner().mul_scalar(1.0 - tau) + s.mul_scalar(tau))
        };
        Self {
            w1: blend(self.w1, &online.w1),
            b1: blend(self.b1, &online.b1),
            w2: blend(self.w2, &online.w2),
            b2: blend(self.b2, &online.b2),
            w3: blend(self.w3, &online.w3),
            b3: blend(self.b3, &online.b3),
        }
    }
}

/// `[rows, cols]` host data → tensor.
pub fn tensor2(values: Vec<f32>, rows: usize, cols: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(values, [rows, cols]), device)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shared-input path computes what the batched path computes on a repeated input.
    #[test]
    fn forward_shared_matches_forward_on_a_repeated_input() {
        let device = Device::flex();
        let shape = EnsembleShape { members: 6, inputs: 20, hidden1: 16, hidden2: 8, outputs: 3, head: Head::Linear };
        let net = Ensemble::init(shape, 11, &device);
        let mut rng = SplitMix64::new(5);
        let x: Vec<f32> = (0..32 * 20).map(|_| rng.symmetric_f32() * 3.0).collect();
        let shared = to_vec(net.forward_shared(tensor2(x.clone(), 32, 20, &device), Head::Tanh));
        let repeated = to_vec(net.forward(tensor3(x, [1, 32, 20], &device).repeat_dim(0, 6), Head::Tanh));
        assert_eq!(shared.len(), 6 * 32 * 3);
        let worst = shared.iter().zip(&repeated).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "paths differ by {worst}");
        assert!(shared.iter().any(|v| v.abs() > 1e-3), "degenerate outputs");
    }
}
