//! gSDE (`use_sde`): the formulas against Stable-Baselines3's on fixed inputs
//! (`fixtures/gsde_sb3.json`, written by `fixtures/gsde_sb3.py`: its noise, σ(s),
//! log-probability, entropy and their gradient in log σ); a PPO run with it is deterministic for
//! a seed at 1 and 2 threads, its first minibatch's ratio is exactly 1, its checkpoint serves the
//! deterministic action through the fast path, and bad settings are refused by name.
//!
//! All Burn work runs inside a rayon pool's `install`, as the training binary does it.

use burn::tensor::{Tensor, TensorData};
use knotfly_agents::distribution::{gaussian_entropy_per_row, gaussian_log_prob_per_row, sde_std};
use knotfly_agents::sampling::sde_actions;
use knotfly_agents::{Policy, Ppo, PpoConfig, inference_device};
use knotfly_envs::{CartPole, Env, Pendulum};
use knotfly_policies::FastPolicy;
use knotfly_policies::network::ActionDistribution;
use serde_json::Value;

mod common;
use common::pool;

fn fixture() -> Value {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/gsde_sb3.json"
    ))
    .expect("the SB3 fixture");
    serde_json::from_str(&text).expect("fixture JSON")
}

/// A fixture entry's numbers, flattened row-major, and its shape.
fn numbers(v: &Value) -> (Vec<f32>, Vec<usize>) {
    fn walk(v: &Value, out: &mut Vec<f32>, shape: &mut Vec<usize>, depth: usize) {
        match v {
            Value::Array(items) => {
                if shape.len() == depth {
                    shape.push(items.len());
                }
                for item in items {
                    walk(item, out, shape, depth + 1);
                }
            }
            other => out.push(other.as_f64().expect("a number") as f32),
        }
    }
    let (mut out, mut shape) = (Vec::new(), Vec::new());
    walk(v, &mut out, &mut shape, 0);
    (out, shape)
}

fn tensor2(v: &Value, device: &burn::tensor::Device) -> Tensor<2> {
    let (values, shape) = numbers(v);
    Tensor::from_data(TensorData::new(values, [shape[0], shape[1]]), device)
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().expect("f32")
}

fn assert_close(ours: &[f32], theirs: &[f32], tolerance: f32, what: &str) {
    assert_eq!(ours.len(), theirs.len(), "{what}: lengths");
    for (i, (a, b)) in ours.iter().zip(theirs).enumerate() {
        let scale = 1.0f32.max(b.abs());
        assert!(
            (a - b).abs() <= tolerance * scale,
            "{what}[{i}]: ours {a}, SB3's {b}"
        );
    }
}

#[test]
fn the_noise_sigma_log_probability_entropy_and_gradient_match_stable_baselines3() {
    let f = fixture();
    pool(2).install(|| {
        let device = inference_device().autodiff();
        let latent = tensor2(&f["latent"], &device);
        let mean = tensor2(&f["mean"], &device);
        let log_std = tensor2(&f["log_std"], &device).require_grad();
        let (matrices, _) = numbers(&f["exploration_matrices"]);
        let (means, shape) = numbers(&f["mean"]);
        let width = shape[1];
        let features = numbers(&f["latent"]).0;

        // The action SB3 sampled: μ + z·Eᵢ with each environment's own matrix.
        let actions = sde_actions(&means, &features, &matrices, width);
        assert_close(&actions, &numbers(&f["actions"]).0, 1e-6, "actions");

        let std = sde_std(latent, log_std.clone());
        assert_close(&values(std.clone()), &numbers(&f["std"]).0, 1e-6, "σ(s)");
        let actions = tensor2(&f["actions"], &device);
        let log_prob = gaussian_log_prob_per_row(actions, mean, std.clone());
        let entropy = gaussian_entropy_per_row(std);
        assert_close(
            &values(log_prob.clone()),
            &numbers(&f["log_prob"]).0,
            1e-5,
            "log π",
        );
        assert_close(
            &values(entropy.clone()),
            &numbers(&f["entropy"]).0,
            1e-5,
            "entropy",
        );

        let grads = (log_prob.sum() + entropy.sum()).backward();
        let grad = log_std.grad(&grads).expect("a gradient in log σ");
        assert_close(
            &values(grad),
            &numbers(&f["grad_log_std"]).0,
            1e-4,
            "∂/∂ log σ",
        );
    });
}

/// 2 pendulums × 64 steps, 4 minibatches, 2 epochs, gSDE redrawn every 4 steps.
fn sde_config(seed: u64, updates: u64) -> PpoConfig {
    PpoConfig {
        num_envs: 2,
        num_steps: 64,
        num_minibatches: 4,
        update_epochs: 2,
        total_steps: 2 * 64 * updates,
        use_sde: true,
        sde_sample_freq: 4,
        seed,
        ..PpoConfig::default()
    }
}

fn pendulums(n: usize) -> Vec<Pendulum> {
    (0..n).map(|_| Pendulum::new(0)).collect()
}

fn parameter_bits(ppo: &Ppo<Pendulum>) -> Vec<u32> {
    let tensors = ppo.checkpoint("pendulum", None).tensors;
    tensors
        .into_iter()
        .flat_map(|t| t.values)
        .map(f32::to_bits)
        .collect()
}

fn short_run(seed: u64, updates: u64) -> (Vec<u32>, Vec<u64>) {
    let mut ppo = Ppo::new(sde_config(seed, updates), pendulums(2)).expect("a gSDE learner");
    let mut reports = Vec::new();
    for _ in 0..updates {
        let r = ppo.update().expect("an update");
        // The first minibatch scores the rollout's own distribution again: ρ = 1 exactly.
        assert_eq!(r.initial_ratio_error, 0.0);
        reports.extend([r.policy_loss, r.value_loss, r.std].map(f64::to_bits));
    }
    (parameter_bits(&ppo), reports)
}

#[test]
fn a_gsde_run_is_deterministic_for_a_seed_at_any_thread_count() {
    let one = pool(1).install(|| short_run(5, 3));
    let two = pool(2).install(|| short_run(5, 3));
    assert!(one == two, "1 and 2 threads differ");
    let initial = pool(2)
        .install(|| parameter_bits(&Ppo::new(sde_config(5, 3), pendulums(2)).expect("a learner")));
    assert!(initial != one.0, "the network did not train");
    let plain = pool(2).install(|| {
        let config = PpoConfig {
            use_sde: false,
            ..sde_config(5, 3)
        };
        let mut ppo = Ppo::new(config, pendulums(2)).expect("a learner");
        for _ in 0..3 {
            ppo.update().expect("an update");
        }
        parameter_bits(&ppo)
    });
    assert!(plain != one.0, "use_sde changed nothing");
}

#[test]
fn a_gsde_checkpoint_serves_the_deterministic_action_through_the_fast_path() {
    pool(2).install(|| {
        let mut ppo = Ppo::new(sde_config(3, 2), pendulums(2)).expect("a learner");
        ppo.update().expect("an update");
        let checkpoint = ppo.checkpoint("pendulum", None);
        assert_eq!(
            checkpoint.meta.network.distribution,
            ActionDistribution::StateDependent
        );
        let log_std = checkpoint.tensor("log_std").expect("gSDE's log σ");
        assert_eq!(log_std.shape, vec![64, 1], "[latent_dim, action_dim]");
        // Through the file format: saved, validated and loaded again.
        let dir = std::env::temp_dir().join(format!("knotfly-gsde-{}", std::process::id()));
        checkpoint.save(&dir).expect("saved");
        let loaded = knotfly_policies::Checkpoint::load(&dir).expect("a valid gSDE checkpoint");
        let mut fast = FastPolicy::new(&loaded);
        let burn = Policy::new(&loaded);
        let mut env = Pendulum::new(0);
        let mut observation = vec![0.0; 3];
        env.reset(Some(11), &mut observation).expect("a reset");
        for _ in 0..20 {
            let served = fast.act(&observation).expect("an action");
            let mean = burn.act(&observation).expect("Burn's action");
            assert_close(&served, &mean, 1e-6, "the fast path's action is μ(s)");
            env.step(&served, &mut observation).expect("a step");
        }
        let _ = std::fs::remove_dir_all(&dir);
    });
}

#[test]
fn bad_gsde_settings_are_refused_by_name() {
    let zero = PpoConfig {
        sde_sample_freq: 0,
        ..sde_config(1, 1)
    };
    let error = zero.validate().expect_err("a resampling interval of 0");
    assert_eq!(error.field, "sde_sample_freq");
    let discrete = PpoConfig {
        use_sde: true,
        ..PpoConfig::default()
    };
    let error = pool(1)
        .install(|| {
            Ppo::new(
                PpoConfig {
                    num_envs: 2,
                    ..discrete
                },
                vec![CartPole::new(0), CartPole::new(0)],
            )
        })
        .err()
        .expect("gSDE on discrete actions");
    assert!(error.to_string().contains("use_sde"), "{error}");
}
