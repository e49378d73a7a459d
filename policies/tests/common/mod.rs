//! What several policy tests build: a small checkpoint with patterned weights.

use knotfly_envs::EnvSpec;
use knotfly_policies::network::{Mlp, linear};
use knotfly_policies::policy::inference_device;
use knotfly_policies::{ActorCritic, Checkpoint, CheckpointMeta, NetworkConfig, RunningMeanStd};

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
    let device = inference_device();
    let mlp = |sizes: Vec<usize>, last: f32| Mlp {
        layers: sizes
            .windows(2)
            .enumerate()
            .map(|(i, s)| {
                let value = if i + 2 == sizes.len() { last } else { w };
                let weight = (0..s[0] * s[1])
                    .map(|k| if k % 3 == 0 { -value } else { value })
                    .collect();
                linear(weight, vec![0.0; s[1]], s[0], s[1], &device)
            })
            .collect(),
    };
    let log_std = burn::tensor::Tensor::from_data(
        burn::tensor::TensorData::new(vec![0.0f32; action_dim], [action_dim]),
        &device,
    );
    let model = ActorCritic::from_parts(
        &network,
        mlp(network.layer_sizes(false), out),
        mlp(network.layer_sizes(true), 0.1),
        log_std,
    );
    let env = EnvSpec::continuous(
        observation_dim,
        vec![-1.0; action_dim],
        vec![1.0; action_dim],
    );
    let stats = RunningMeanStd::new(observation_dim, 10.0);
    let meta = CheckpointMeta::new(task, env, network, stats);
    Checkpoint { meta, model }
}
