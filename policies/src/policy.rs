//! A trained policy ready to act: the network on the plain NdArray device plus the frozen
//! observation normalisation and action bounds from its checkpoint. It acts deterministically
//! (the Gaussian's mean, clipped to the bounds; for a categorical policy the argmax of the
//! logits, as an index in an `f32`) — what evaluation and deployment use.

use crate::checkpoint::{Checkpoint, CheckpointError, CheckpointMeta};
use crate::distribution::argmax;
use crate::network::ActorCritic;
use burn::tensor::{Device, Tensor, TensorData};
use knotfly_envs::ActionSpace;
use std::path::Path;

/// A wrong-sized or non-finite observation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolicyError {
    #[error("observation batch has {got} numbers, expected a multiple of {dim}")]
    ObservationLength { dim: usize, got: usize },
    #[error("action buffer has {got} numbers, the policy acts in {dim}")]
    ActionLength { dim: usize, got: usize },
    #[error("observation element {index} is not finite")]
    NonFinite { index: usize },
}

/// A loaded policy.
#[derive(Debug, Clone)]
pub struct Policy {
    pub meta: CheckpointMeta,
    model: ActorCritic,
    device: Device,
}

/// The CPU inference device: Burn's NdArray backend (with the `flex` feature, its `flex` backend:
/// the measurement in docs/performance.md, "flex against NdArray").
#[cfg(not(feature = "flex"))]
#[allow(deprecated)]
pub fn inference_device() -> Device {
    Device::ndarray()
}

/// The CPU inference device: Burn's `flex` backend (the `flex` feature).
#[cfg(feature = "flex")]
pub fn inference_device() -> Device {
    Device::flex()
}

impl Policy {
    /// Wraps a checkpoint, moving its network to the inference device.
    pub fn new(checkpoint: Checkpoint) -> Self {
        let device = inference_device();
        Self {
            meta: checkpoint.meta,
            model: checkpoint.model,
            device,
        }
    }

    /// Loads the checkpoint in `dir`, checking that it was trained for `task`.
    pub fn load(dir: &Path, task: &str) -> Result<Self, CheckpointError> {
        let device = inference_device();
        Ok(Self::new(Checkpoint::load_for_task(dir, task, &device)?))
    }

    pub fn model(&self) -> &ActorCritic {
        &self.model
    }

    /// Deterministic actions (clipped means, or one index per row for a categorical policy) for a
    /// row-major batch of raw observations.
    pub fn act_batch(&self, observations: &[f32]) -> Result<Vec<f32>, PolicyError> {
        let d = self.meta.env.observation_dim;
        if observations.is_empty() || !observations.len().is_multiple_of(d) {
            return Err(PolicyError::ObservationLength {
                dim: d,
                got: observations.len(),
            });
        }
        if let Some(index) = observations.iter().position(|x| !x.is_finite()) {
            return Err(PolicyError::NonFinite { index });
        }
        let n = observations.len() / d;
        let mut x = observations.to_vec();
        self.meta.observation_normalization.normalize_batch(&mut x);
        let input = Tensor::<2>::from_data(TensorData::new(x, [n, d]), &self.device);
        let mut actions = self
            .model
            .mean(input)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap_or_default();
        let (low, high) = match &self.meta.env.action_space {
            ActionSpace::Box { low, high } => (low, high),
            ActionSpace::Discrete { n } => {
                let indices = actions.chunks_exact((*n).max(1));
                return Ok(indices.map(|row| argmax(row) as f32).collect());
            }
        };
        for row in actions.chunks_exact_mut(low.len().max(1)) {
            for ((a, lo), hi) in row.iter_mut().zip(low).zip(high) {
                *a = a.clamp(*lo, *hi);
            }
        }
        Ok(actions)
    }

    /// The deterministic action for one raw observation.
    pub fn act(&self, observation: &[f32]) -> Result<Vec<f32>, PolicyError> {
        self.act_batch(observation)
    }
}
