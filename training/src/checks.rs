//! The check every `eval` makes before flying a checkpoint: that it acts in this world.

use knotfly_envs::Env;
use knotfly_policies::Policy;

/// A checkpoint whose observation or action size is not its world's.
#[derive(Debug, thiserror::Error)]
#[error(
    "the checkpoint observes {checkpoint_observation} and acts in {checkpoint_action} dimensions, this world has {world_observation} and {world_action}"
)]
pub struct DimensionMismatch {
    pub checkpoint_observation: usize,
    pub checkpoint_action: usize,
    pub world_observation: usize,
    pub world_action: usize,
}

/// Checks that `policy` acts in an environment with `env`'s observation and action sizes.
pub fn check_dims(policy: &Policy, env: &impl Env) -> Result<(), DimensionMismatch> {
    let (spec, meta) = (env.spec(), &policy.meta.env);
    if spec.observation_dim != meta.observation_dim || spec.action_dim != meta.action_dim {
        return Err(DimensionMismatch {
            checkpoint_observation: meta.observation_dim,
            checkpoint_action: meta.action_dim,
            world_observation: spec.observation_dim,
            world_action: spec.action_dim,
        });
    }
    Ok(())
}
