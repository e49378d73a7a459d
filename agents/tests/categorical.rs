//! Categorical PPO on a discrete action space (CartPole-v1): the drawn indices follow
//! softmax(ℓ); the probability ratio is exactly 1 on each update's first minibatch; training is
//! bit-for-bit deterministic for 1 and 2 threads; a short run learns; the checkpoint is a
//! categorical one.
//!
//! All Burn work runs inside a rayon pool's `install`, as the training binary does it.

use knotfly_agents::sampling::inverse_cdf;
use knotfly_agents::{Ppo, PpoConfig};
use knotfly_envs::{ActionSpace, CartPole};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

mod common;
use common::pool;

fn cartpoles(n: usize) -> Vec<CartPole> {
    (0..n).map(|_| CartPole::new(0)).collect()
}

/// RL Zoo's CartPole shape, shortened: 4 envs × 32 steps, 2 minibatches, 4 epochs.
fn small_config(seed: u64, updates: u64) -> PpoConfig {
    PpoConfig {
        num_envs: 4,
        num_steps: 32,
        num_minibatches: 2,
        update_epochs: 4,
        total_steps: 4 * 32 * updates,
        learning_rate: 1e-3,
        gamma: 0.98,
        gae_lambda: 0.8,
        normalize_observations: false,
        normalize_rewards: false,
        seed,
        ..PpoConfig::default()
    }
}

/// Inverting the CDF at evenly spaced u gives each index in proportion to its probability, and
/// the ends of [0, 1) give the first and the last possible index.
#[test]
fn inverse_cdf_draws_softmax_probabilities() {
    let logits = [0.5f32, -1.0, 2.0, 0.0];
    let z: f64 = logits.iter().map(|&l| f64::from(l).exp()).sum();
    let n = 100_000;
    let mut counts = [0usize; 4];
    for k in 0..n {
        counts[inverse_cdf(&logits, (k as f64 + 0.5) / n as f64)] += 1;
    }
    for (i, &c) in counts.iter().enumerate() {
        let p = f64::from(logits[i]).exp() / z;
        assert!(
            (c as f64 / n as f64 - p).abs() < 1e-4,
            "index {i}: {c} of {n}, p = {p}"
        );
    }
    assert_eq!(inverse_cdf(&logits, 0.0), 0);
    assert_eq!(inverse_cdf(&logits, 1.0 - f64::EPSILON / 2.0), 3);
    // A choice with probability 0 (e^{−200} underflows) is never drawn, even at u → 1.
    assert_eq!(inverse_cdf(&[0.0, -800.0], 1.0 - f64::EPSILON / 2.0), 0);
    let mut rng = StdRng::seed_from_u64(3);
    for _ in 0..1000 {
        assert_ne!(inverse_cdf(&[0.0, -800.0, 0.0], rng.random()), 1);
    }
}

#[test]
fn the_network_is_categorical_with_one_logit_per_choice() {
    pool(2).install(|| {
        let ppo = Ppo::new(small_config(1, 1), cartpoles(4)).unwrap();
        assert_eq!(
            ppo.envs().spec().action_space,
            ActionSpace::Discrete { n: 2 }
        );
        let checkpoint = ppo.checkpoint("cartpole", None);
        assert!(checkpoint.meta.network.is_categorical());
        assert_eq!(checkpoint.meta.network.action_dim, 2);
        let names: Vec<String> = checkpoint.tensors.into_iter().map(|t| t.name).collect();
        assert!(!names.contains(&"log_std".to_string()), "{names:?}");
    });
}

#[test]
fn ratio_is_exactly_one_on_the_first_minibatch_of_every_update() {
    pool(2).install(|| {
        let mut ppo = Ppo::new(small_config(3, 4), cartpoles(4)).unwrap();
        let mut moved = false;
        for _ in 0..4 {
            let report = ppo.update().unwrap();
            assert_eq!(report.initial_ratio_error, 0.0, "update {}", report.update);
            // ln 2 is the entropy of a fair coin: a fresh policy is near it, never above.
            assert!(report.entropy > 0.0 && report.entropy <= 2f64.ln() + 1e-6);
            assert!(report.std.is_nan(), "a categorical policy has no σ");
            moved |= report.approx_kl > 0.0;
        }
        assert!(moved, "no update moved the policy");
    });
}

/// Parameter bits and the indices' effect (episode lengths) after a few updates.
fn short_run(seed: u64, updates: u64) -> (Vec<u32>, Vec<u64>) {
    let mut ppo = Ppo::new(small_config(seed, updates), cartpoles(4)).unwrap();
    let mut lengths = Vec::new();
    for _ in 0..updates {
        let report = ppo.update().unwrap();
        lengths.extend(report.episodes.iter().map(|e| e.length));
    }
    let params = ppo
        .checkpoint("cartpole", None)
        .tensors
        .into_iter()
        .flat_map(|t| t.values)
        .map(f32::to_bits)
        .collect();
    (params, lengths)
}

#[test]
fn same_seed_same_parameters_for_one_and_two_threads() {
    let one = pool(1).install(|| short_run(7, 3));
    let two = pool(2).install(|| short_run(7, 3));
    assert!(one == two, "1 and 2 threads differ");
    assert!(!one.1.is_empty(), "episodes finished");
    let other = pool(2).install(|| short_run(8, 3));
    assert!(
        other.0 != one.0,
        "a different seed gave the same parameters"
    );
}

/// RL Zoo's configuration for 40 updates (10,240 steps, ≈ 2 s): the episodes get longer.
#[test]
fn a_short_run_on_cartpole_learns() {
    let lengths = pool(2).install(|| {
        let config = PpoConfig {
            num_envs: 8,
            num_minibatches: 1,
            update_epochs: 20,
            total_steps: 8 * 32 * 40,
            clip_vloss: false,
            ..small_config(1, 40)
        };
        let mut ppo = Ppo::new(config, cartpoles(8)).unwrap();
        let mut lengths = Vec::new();
        while !ppo.finished() {
            let report = ppo.update().unwrap();
            lengths.extend(report.episodes.iter().map(|e| e.length as f64));
        }
        lengths
    });
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (first, last) = (mean(&lengths[..20]), mean(&lengths[lengths.len() - 20..]));
    // A random policy balances ≈ 22 steps.
    assert!(first < 40.0, "first episodes {first}");
    assert!(last > 3.0 * first, "first {first}, last {last}");
}
