//! The fast inference path: the actor's deterministic action as a hand-written f32 forward
//! pass over a checkpoint's weights — no Burn, no tensor, no allocation per call. It is what the
//! embedding API ([`crate::Replanner`], [`crate::Tracker`]) runs in a flight loop; Burn's forward
//! ([`crate::Policy`]) stays the training and reference path, and a test holds the two to 1e-6.
//!
//! Per call, exactly as [`crate::Policy::act`]:
//! 1. normalise the observation with the checkpoint's frozen statistics, in f64 as
//!    [`crate::RunningMeanStd::normalize`] does: clip((x − mean)/√(var + ε), ±clip);
//! 2. each hidden layer y = tanh(x·W + b), with tanh(x) = 1 − 2/(exp(2x) + 1) in f32 as
//!    [`crate::network::tanh`] computes it;
//! 3. the linear head gives the Gaussian's mean μ(s) (thesis §3.4), clipped to the action bounds.
//!
//! Weights are kept in the checkpoint's `[d_in, d_out]` row-major layout, so x·W is computed as
//! Σᵢ xᵢ·Wᵢ: a sum of rows scaled by one input each, whose inner loop over the outputs has no
//! reduction and vectorises.

use crate::checkpoint::{Checkpoint, CheckpointError, CheckpointMeta, named_tensors};
use crate::network::ActorCritic;
use crate::policy::{Policy, PolicyError, inference_device};
use std::path::Path;

/// One dense layer, `y = x·W + b`, W row-major `[d_in, d_out]`.
#[derive(Debug, Clone)]
struct Dense {
    d_in: usize,
    d_out: usize,
    weight: Vec<f32>,
    bias: Vec<f32>,
}

impl Dense {
    /// `out = x·W + b` (`x.len() == d_in`, `out.len() == d_out`).
    fn forward(&self, x: &[f32], out: &mut [f32]) {
        out.iter_mut().zip(&self.bias).for_each(|(o, b)| *o = *b);
        // A zero-width layer only comes from a hand-built, unvalidated checkpoint: no output.
        for (xi, row) in x.iter().zip(self.weight.chunks_exact(self.d_out.max(1))) {
            for (o, w) in out.iter_mut().zip(row) {
                *o += xi * w;
            }
        }
    }
}

/// tanh(x) = 1 − 2/(exp(2x) + 1), the network's own formula ([`crate::network::tanh`]).
fn tanh(x: f32) -> f32 {
    1.0 - 2.0 / ((2.0 * x).exp() + 1.0)
}

/// A checkpoint's actor, ready for allocation-free deterministic inference.
#[derive(Debug, Clone)]
pub struct FastPolicy {
    meta: CheckpointMeta,
    layers: Vec<Dense>,
    /// Normalisation: mean and √(var + ε) per observation component, and the clip.
    mean: Vec<f64>,
    std: Vec<f64>,
    clip: f64,
    action_low: Vec<f32>,
    action_high: Vec<f32>,
    /// Two scratch vectors as wide as the widest layer.
    scratch: [Vec<f32>; 2],
}

impl FastPolicy {
    /// Copies the actor's weights, the normalisation and the bounds out of a checkpoint.
    pub fn new(checkpoint: &Checkpoint) -> Self {
        Self::from_parts(&checkpoint.meta, &checkpoint.model)
    }

    /// As [`FastPolicy::new`], from a checkpoint's metadata and network.
    pub fn from_parts(meta: &CheckpointMeta, model: &ActorCritic) -> Self {
        let tensors = named_tensors(model);
        let sizes = meta.network.layer_sizes(false);
        let layers: Vec<Dense> = sizes
            .windows(2)
            .enumerate()
            .map(|(i, w)| {
                let take = |suffix: &str| {
                    let name = format!("actor.{i}.{suffix}");
                    tensors
                        .iter()
                        .find(|t| t.name == name)
                        .map(|t| t.values.clone())
                        .unwrap_or_default()
                };
                Dense {
                    d_in: w[0],
                    d_out: w[1],
                    weight: take("weight"),
                    bias: take("bias"),
                }
            })
            .collect();
        let width = sizes.iter().copied().max().unwrap_or(0);
        let norm = &meta.observation_normalization;
        Self {
            mean: norm.mean.clone(),
            std: norm.var.iter().map(|v| (v + norm.epsilon).sqrt()).collect(),
            clip: norm.clip,
            action_low: meta.env.action_low.clone(),
            action_high: meta.env.action_high.clone(),
            scratch: [vec![0.0; width], vec![0.0; width]],
            meta: meta.clone(),
            layers,
        }
    }

    /// Loads the checkpoint in `dir` (validated, [`Checkpoint::load_for_task`]) for `task`.
    pub fn load(dir: &Path, task: &str) -> Result<Self, CheckpointError> {
        Ok(Self::new(&Checkpoint::load_for_task(
            dir,
            task,
            &inference_device(),
        )?))
    }

    pub fn meta(&self) -> &CheckpointMeta {
        &self.meta
    }

    pub fn observation_dim(&self) -> usize {
        self.mean.len()
    }

    pub fn action_dim(&self) -> usize {
        self.action_low.len()
    }

    /// Writes the deterministic action for one raw observation into `action`.
    pub fn act_into(&mut self, observation: &[f32], action: &mut [f32]) -> Result<(), PolicyError> {
        let dim = self.observation_dim();
        if observation.len() != dim {
            return Err(PolicyError::ObservationLength {
                dim,
                got: observation.len(),
            });
        }
        if action.len() != self.action_dim() {
            return Err(PolicyError::ActionLength {
                dim: self.action_dim(),
                got: action.len(),
            });
        }
        if let Some(index) = observation.iter().position(|x| !x.is_finite()) {
            return Err(PolicyError::NonFinite { index });
        }
        let [a, b] = &mut self.scratch;
        let (mut x, mut y) = (a, b);
        for (((xi, &o), &m), &s) in x.iter_mut().zip(observation).zip(&self.mean).zip(&self.std) {
            *xi = ((f64::from(o) - m) / s).clamp(-self.clip, self.clip) as f32;
        }
        let last = self.layers.len().saturating_sub(1);
        for (i, layer) in self.layers.iter().enumerate() {
            let out = &mut y[..layer.d_out];
            layer.forward(&x[..layer.d_in], out);
            if i < last {
                out.iter_mut().for_each(|v| *v = tanh(*v));
            }
            std::mem::swap(&mut x, &mut y);
        }
        for (((a, &m), &lo), &hi) in action
            .iter_mut()
            .zip(x.iter())
            .zip(&self.action_low)
            .zip(&self.action_high)
        {
            *a = m.clamp(lo, hi);
        }
        Ok(())
    }

    /// The deterministic action for one raw observation (allocates the result).
    pub fn act(&mut self, observation: &[f32]) -> Result<Vec<f32>, PolicyError> {
        let mut action = vec![0.0; self.action_dim()];
        self.act_into(observation, &mut action)?;
        Ok(action)
    }
}

impl From<&Policy> for FastPolicy {
    fn from(policy: &Policy) -> Self {
        Self::from_parts(&policy.meta, policy.model())
    }
}
