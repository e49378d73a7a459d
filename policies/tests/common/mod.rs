//! What several policy tests build: a small checkpoint with patterned weights.

use knotfly_envs::EnvSpec;
use knotfly_policies::checkpoint::{NamedTensor, expected_tensors};
use knotfly_policies::{Checkpoint, CheckpointMeta, NetworkConfig, RunningMeanStd};

/// A `task` checkpoint observing `observation_dim` numbers and acting in `action_dim` components
/// in [−1, 1]: 8-8 tanh actor and critic with weights ±`w` (alternating signs, so the features
/// differ), the actor's output weights ±`out` (0 makes the action exactly 0), no biases, log σ 0,
/// fresh normalisation statistics.
pub fn patterned_checkpoint(
    task: &str,
    observation_dim: usize,
    action_dim: usize,
    w: f32,
    out: f32,
) -> Checkpoint {
    let network = NetworkConfig {
        hidden: vec![8, 8],
        ..NetworkConfig::cleanrl(observation_dim, action_dim)
    };
    let (actor_head, critic_head) = (
        format!("actor.{}.weight", network.hidden.len()),
        format!("critic.{}.weight", network.hidden.len()),
    );
    let tensors = expected_tensors(&network)
        .into_iter()
        .map(|(name, shape)| {
            let value = if name == actor_head {
                out
            } else if name == critic_head {
                0.1
            } else {
                w
            };
            let values = if name.ends_with(".weight") {
                (0..shape[0] * shape[1])
                    .map(|k| if k % 3 == 0 { -value } else { value })
                    .collect()
            } else {
                vec![0.0; shape[0]]
            };
            NamedTensor {
                name,
                shape,
                values,
            }
        })
        .collect();
    let env = EnvSpec::continuous(
        observation_dim,
        vec![-1.0; action_dim],
        vec![1.0; action_dim],
    );
    let stats = RunningMeanStd::new(observation_dim, 10.0);
    let meta = CheckpointMeta::new(task, env, network, stats);
    Checkpoint { meta, tensors }
}
