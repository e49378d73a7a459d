//! The check every `eval` makes before flying a checkpoint: that it acts in this world.

use knotfly_envs::{ActionSpace, Env};
use knotfly_policies::CheckpointMeta;

/// A checkpoint whose observation size or action space is not its world's.
#[derive(Debug, thiserror::Error)]
#[error(
    "the checkpoint observes {checkpoint_observation} numbers and acts in {checkpoint_action}, this world observes {world_observation} and acts in {world_action}"
)]
pub struct DimensionMismatch {
    pub checkpoint_observation: usize,
    /// The checkpoint's action space, in words (`a 2-dimensional box`, `a discrete space of 2
    /// choices`).
    pub checkpoint_action: String,
    pub world_observation: usize,
    pub world_action: String,
}

/// An action space in words.
pub fn describe(space: &ActionSpace) -> String {
    match space {
        ActionSpace::Box { low, .. } => format!("a {}-dimensional box", low.len()),
        ActionSpace::Discrete { n } => format!("a discrete space of {n} choices"),
    }
}

/// Checks that the checkpoint `meta` describes acts in an environment with `env`'s observation
/// size and the same kind and size of action space.
pub fn check_dims(meta: &CheckpointMeta, env: &impl Env) -> Result<(), DimensionMismatch> {
    let (spec, meta) = (env.spec(), &meta.env);
    let same_space = match (&spec.action_space, &meta.action_space) {
        (ActionSpace::Box { low: a, .. }, ActionSpace::Box { low: b, .. }) => a.len() == b.len(),
        (ActionSpace::Discrete { n: a }, ActionSpace::Discrete { n: b }) => a == b,
        _ => false,
    };
    if spec.observation_dim != meta.observation_dim || !same_space {
        return Err(DimensionMismatch {
            checkpoint_observation: meta.observation_dim,
            checkpoint_action: describe(&meta.action_space),
            world_observation: spec.observation_dim,
            world_action: describe(&spec.action_space),
        });
    }
    Ok(())
}
