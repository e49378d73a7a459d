//! A trained policy ready to act on Burn's path: the network on the plain CPU device plus the
//! frozen observation normalisation and action bounds from its checkpoint. It is the reference
//! the fast path (`knotfly_policies::FastPolicy`, what serving runs) is held to. It acts deterministically
//! (the Gaussian's mean, clipped to the bounds; for a categorical policy the argmax of the
//! logits, as an index in an `f32`) — what evaluation and deployment use.

use crate::network::ActorCritic;
use burn::tensor::{Device, Tensor, TensorData};
use knotfly_envs::ActionSpace;
use knotfly_policies::fast_mlp::argmax;
use knotfly_policies::{Checkpoint, CheckpointError, CheckpointMeta, PolicyError};
use std::path::Path;

/// A loaded policy.
#[derive(Debug, Clone)]
pub struct Policy {
    pub meta: CheckpointMeta,
    model: ActorCritic,
    device: Device,
}

/// The CPU device: Burn's `flex` backend, faster than NdArray at every PPO shape
/// (docs/recorded/flex-vs-ndarray.md).
#[cfg(not(feature = "ndarray"))]
pub fn inference_device() -> Device {
    Device::flex()
}

/// The CPU device with the `ndarray` feature: Burn's NdArray backend, on which the shipped
/// policies were trained (their training commands reproduce them bit for bit with it).
#[cfg(feature = "ndarray")]
#[allow(deprecated)]
pub fn inference_device() -> Device {
    Device::ndarray()
}

impl Policy {
    /// Builds a checkpoint's network on the inference device.
    pub fn new(checkpoint: &Checkpoint) -> Self {
        let device = inference_device();
        Self {
            model: ActorCritic::from_checkpoint(checkpoint, &device),
            meta: checkpoint.meta.clone(),
            device,
        }
    }

    /// Loads the checkpoint in `dir`, checking that it was trained for `task`.
    pub fn load(dir: &Path, task: &str) -> Result<Self, CheckpointError> {
        Ok(Self::new(&Checkpoint::load_for_task(dir, task)?))
    }

    pub fn model(&self) -> &ActorCritic {
        &self.model
    }

    /// The checkpoint this policy would save: its metadata and parameters.
    pub fn checkpoint(&self) -> Checkpoint {
        Checkpoint {
            meta: self.meta.clone(),
            tensors: self.model.named_tensors(),
        }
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
