//! The fast inference path ([`FastPolicy`], what serving runs, with no Burn) computes the same
//! deterministic actions as Burn's forward ([`Policy`], the training side's) to 1e-6, on random networks, random normalisation statistics and random
//! observations, and on every shipped policy; it rejects bad input with a typed error.

use knotfly_agents::network::{LogStd, Mlp, linear};
use knotfly_agents::{ActorCritic, Policy, inference_device};
use knotfly_envs::EnvSpec;
use knotfly_envs::seeding::derive;
use knotfly_policies::{
    Checkpoint, CheckpointMeta, FastPolicy, NetworkConfig, PolicyError, RunningMeanStd, pretrained,
};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

/// A network with N(0, (scale/√d_in)²) weights and N(0, 0.1²) biases in every layer — larger
/// than a fresh network's head, so the comparison covers saturated and linear tanh regimes.
fn random_mlp(sizes: &[usize], scale: f64, rng: &mut StdRng) -> Mlp {
    let device = inference_device();
    let layers = sizes
        .windows(2)
        .map(|w| {
            let normal = Normal::new(0.0, scale / (w[0] as f64).sqrt()).unwrap();
            let weight = (0..w[0] * w[1])
                .map(|_| normal.sample(rng) as f32)
                .collect();
            let bias = (0..w[1]).map(|_| rng.random_range(-0.1..0.1)).collect();
            linear(weight, bias, w[0], w[1], &device)
        })
        .collect();
    Mlp { layers }
}

fn random_checkpoint(seed: u64) -> Checkpoint {
    let mut rng = StdRng::seed_from_u64(seed);
    let obs_dim = rng.random_range(1..40);
    let act_dim = rng.random_range(1..7);
    let mut network = NetworkConfig::cleanrl(obs_dim, act_dim);
    network.hidden = vec![rng.random_range(1..80), rng.random_range(1..80)];
    let mut stats = RunningMeanStd::new(obs_dim, 10.0);
    stats.mean = (0..obs_dim).map(|_| rng.random_range(-3.0..3.0)).collect();
    stats.var = (0..obs_dim).map(|_| rng.random_range(1e-4..9.0)).collect();
    // √2 is the hidden layers' orthogonal-init gain: trained networks stay near that scale.
    let scale = rng.random_range(0.5..1.5);
    let actor = random_mlp(&network.layer_sizes(false), scale, &mut rng);
    let critic = random_mlp(&network.layer_sizes(true), 1.0, &mut rng);
    let log_std = burn::tensor::Tensor::from_data(
        burn::tensor::TensorData::new(vec![0.0f32; act_dim], [act_dim]),
        &inference_device(),
    );
    let model = ActorCritic::from_parts(&network, actor, critic, LogStd::Gaussian(log_std));
    let bound: f32 = rng.random_range(0.5..3.0);
    let env = EnvSpec::continuous(obs_dim, vec![-bound; act_dim], vec![bound; act_dim]);
    let meta = CheckpointMeta::new("pendulum", env, network, stats);
    Checkpoint {
        meta,
        tensors: model.named_tensors(),
    }
}

/// Largest |fast − burn| / max(1, |burn|) over `batch` random observations within ±4 standard
/// deviations of the normalisation's mean (what a policy meets): an absolute error
/// for actions within ±1, a relative one beyond (f32 rounding scales with the magnitude).
fn largest_difference(policy: &Policy, fast: &mut FastPolicy, seed: u64, batch: usize) -> f32 {
    let mut rng = StdRng::seed_from_u64(seed);
    let d = fast.observation_dim();
    let stats = &policy.meta.observation_normalization;
    let observations: Vec<f32> = (0..batch * d)
        .map(|k| {
            let j = k % d;
            let z: f64 = rng.random_range(-4.0..4.0);
            (stats.mean[j] + z * stats.var[j].sqrt()) as f32
        })
        .collect();
    let burn = policy.act_batch(&observations).unwrap();
    let a = fast.action_dim();
    let mut action = vec![0.0; a];
    let mut worst = 0.0f32;
    for (obs, want) in observations.chunks_exact(d).zip(burn.chunks_exact(a)) {
        fast.act_into(obs, &mut action).unwrap();
        for (x, y) in action.iter().zip(want) {
            worst = worst.max((x - y).abs() / y.abs().max(1.0));
        }
    }
    worst
}

#[test]
fn fast_path_equals_burn_on_random_networks() {
    for k in 0..40 {
        let checkpoint = random_checkpoint(derive(7, k));
        let mut fast = FastPolicy::new(&checkpoint);
        let policy = Policy::new(&checkpoint);
        let worst = largest_difference(&policy, &mut fast, k, 64);
        assert!(
            worst <= 1e-6,
            "network {k}: fast and Burn differ by {worst}"
        );
    }
}

#[test]
fn fast_path_equals_burn_on_the_shipped_policies() {
    for shipped in [
        pretrained::REPLANNER_DEFAULT,
        pretrained::REPLANNER_THESIS,
        pretrained::REPLANNER_CRAZYFLIE,
        pretrained::TRACKER_DEFAULT,
        pretrained::TRACKER_STACK,
        pretrained::TRACKER_THESIS,
    ] {
        let checkpoint = shipped.checkpoint().unwrap();
        let mut fast = FastPolicy::new(&checkpoint);
        let policy = Policy::new(&checkpoint);
        let worst = largest_difference(&policy, &mut fast, 3, 256);
        assert!(worst <= 1e-6, "{}: differ by {worst}", shipped.name);
    }
}

#[test]
fn bad_input_is_a_typed_error() {
    let mut fast = FastPolicy::new(&random_checkpoint(1));
    let (d, a) = (fast.observation_dim(), fast.action_dim());
    let mut action = vec![0.0; a];
    assert_eq!(
        fast.act_into(&vec![0.0; d + 1], &mut action),
        Err(PolicyError::ObservationLength { dim: d, got: d + 1 })
    );
    assert_eq!(
        fast.act_into(&vec![0.0; d], &mut vec![0.0; a + 1]),
        Err(PolicyError::ActionLength { dim: a, got: a + 1 })
    );
    let mut obs = vec![0.0; d];
    obs[d - 1] = f32::NAN;
    assert_eq!(
        fast.act_into(&obs, &mut action),
        Err(PolicyError::NonFinite { index: d - 1 })
    );
    obs[d - 1] = f32::INFINITY;
    assert!(fast.act(&obs).is_err());
}
