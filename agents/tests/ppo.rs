//! The PPO engine (docs/training.md, "PPO"): the probability ratio is exactly 1 on each update's first minibatch,
//! the Gaussian log-probability and entropy match their closed forms, the global gradient-norm
//! clip matches its definition, training is bit-for-bit deterministic for 1 and 2 threads, a
//! short run on Pendulum learns, and the config rejects bad values by name.
//!
//! All Burn work runs inside a rayon pool's `install`, as the training binary does it.

use burn::module::Param;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};
use knotfly_agents::distribution::{gaussian_entropy, gaussian_log_prob};
use knotfly_agents::grad_clip::{clip_global_norm, global_norm};
use knotfly_agents::ppo::training_device;
use knotfly_agents::{ActorCritic, Policy};
use knotfly_agents::{Ppo, PpoConfig, UpdateReport};
use knotfly_envs::Env;
use knotfly_envs::pendulum::{MAX_EPISODE_STEPS, Pendulum};
use knotfly_envs::seeding::derive;
use knotfly_policies::{NetworkConfig, RunningMeanStd};
use std::time::Instant;

mod common;
use common::pool;

fn cpu() -> Device {
    knotfly_agents::inference_device()
}

fn pendulums(n: usize) -> Vec<Pendulum> {
    (0..n).map(|_| Pendulum::new(0)).collect()
}

/// A small, quick configuration: 2 envs × 64 steps, 4 minibatches of 32, 2 epochs.
fn small_config(seed: u64, updates: u64) -> PpoConfig {
    PpoConfig {
        num_envs: 2,
        num_steps: 64,
        num_minibatches: 4,
        update_epochs: 2,
        total_steps: 2 * 64 * updates,
        seed,
        ..PpoConfig::default()
    }
}

fn to_f64<const D: usize>(t: Tensor<D>) -> Vec<f64> {
    t.into_data()
        .try_to_vec::<f32>()
        .expect("f32 tensor")
        .into_iter()
        .map(f64::from)
        .collect()
}

// ---------------------------------------------------------------------------------------------
// The probability ratio.

#[test]
fn ratio_is_exactly_one_on_the_first_minibatch_of_every_update() {
    pool(2).install(|| {
        let mut ppo = Ppo::new(small_config(3, 5), pendulums(2)).unwrap();
        let mut moved = false;
        for _ in 0..5 {
            let report = ppo.update().unwrap();
            assert_eq!(
                report.initial_ratio_error, 0.0,
                "update {}: rollout and update log-probabilities differ",
                report.update
            );
            // The policy does move during the update, so later minibatches have ρ ≠ 1: the
            // first-minibatch figure is not trivially zero.
            moved |= report.approx_kl > 0.0;
        }
        assert!(moved, "no update moved the policy");
    });
}

// ---------------------------------------------------------------------------------------------
// Closed forms.

#[test]
fn gaussian_log_prob_and_entropy_match_the_closed_form() {
    use std::f64::consts::PI;
    let dev = cpu();
    // 4 samples of a 3-dimensional action.
    let actions: [[f64; 3]; 4] = [
        [0.0, 0.0, 0.0],
        [1.5, -2.0, 0.25],
        [-3.0, 0.7, 10.0],
        [0.1, 0.1, -0.1],
    ];
    let means: [[f64; 3]; 4] = [
        [0.0, 0.0, 0.0],
        [1.0, 1.0, -1.0],
        [0.5, 0.7, 2.0],
        [-0.4, 0.3, 0.0],
    ];
    let log_stds = [-0.5, 0.0, 1.2];
    let flat =
        |rows: &[[f64; 3]; 4]| -> Vec<f32> { rows.iter().flatten().map(|&x| x as f32).collect() };
    let a = Tensor::<2>::from_data(TensorData::new(flat(&actions), [4, 3]), &dev);
    let m = Tensor::<2>::from_data(TensorData::new(flat(&means), [4, 3]), &dev);
    let s = Tensor::<1>::from_data(
        TensorData::new(log_stds.iter().map(|&x| x as f32).collect(), [3]),
        &dev,
    );
    let got = to_f64(gaussian_log_prob(a, m, s.clone()));
    assert_eq!(got.len(), 4);
    for (k, &g) in got.iter().enumerate() {
        // log N(a; μ, σ²) = Σᵢ −(aᵢ − μᵢ)²/(2σᵢ²) − ln σᵢ − ½ ln(2π), in f64.
        let want: f64 = (0..3)
            .map(|i| {
                let sigma = f64::exp(log_stds[i]);
                let z = (actions[k][i] - means[k][i]) / sigma;
                -0.5 * z * z - log_stds[i] - 0.5 * (2.0 * PI).ln()
            })
            .sum();
        assert!((g - want).abs() < 1e-5, "sample {k}: {g} vs {want}");
    }
    // The first sample sits at the mean: Σ −ln σᵢ − (3/2) ln 2π.
    let at_mean = -(-0.5 + 0.0 + 1.2) - 1.5 * (2.0 * PI).ln();
    assert!((got[0] - at_mean).abs() < 1e-5);

    // H = Σᵢ ln σᵢ + ½(1 + ln 2π) per component.
    let entropy = to_f64(gaussian_entropy(s));
    assert_eq!(entropy.len(), 1);
    let want: f64 = log_stds
        .iter()
        .map(|l| l + 0.5 * (1.0 + (2.0 * PI).ln()))
        .sum();
    assert!((entropy[0] - want).abs() < 1e-5, "{} vs {want}", entropy[0]);
    // Unit Gaussian in 1-D: ½ ln(2πe) = 1.4189385...
    let unit = to_f64(gaussian_entropy(Tensor::<1>::from_data(
        TensorData::new(vec![0.0f32], [1]),
        &dev,
    )));
    assert!((unit[0] - 0.5 * (2.0 * PI * std::f64::consts::E).ln()).abs() < 1e-6);
}

// ---------------------------------------------------------------------------------------------
// Global gradient-norm clipping.

/// Every parameter gradient of the actor-critic, flattened, in a fixed order.
fn all_gradients(model: &ActorCritic, grads: &GradientsParams) -> Vec<Vec<f32>> {
    fn get<const D: usize>(grads: &GradientsParams, p: &Param<Tensor<D>>) -> Vec<f32> {
        grads
            .get::<D>(p.id)
            .expect("every parameter has a gradient")
            .into_data()
            .try_to_vec::<f32>()
            .unwrap()
    }
    let mut out = Vec::new();
    for mlp in [&model.actor, &model.critic] {
        for layer in &mlp.layers {
            out.push(get(grads, &layer.weight));
            out.push(get(grads, layer.bias.as_ref().unwrap()));
        }
    }
    out.push(get(grads, model.log_std.as_ref().unwrap()));
    out
}

/// √(Σ over every gradient tensor of Σ g²), computed here independently.
fn norm_by_hand(gradients: &[Vec<f32>]) -> f64 {
    gradients
        .iter()
        .flatten()
        .map(|&g| f64::from(g) * f64::from(g))
        .sum::<f64>()
        .sqrt()
}

/// A model and the gradients of a loss touching every parameter (actor, critic, log σ).
fn model_and_grads(scale: f32) -> (ActorCritic, GradientsParams) {
    let dev = training_device();
    let cfg = NetworkConfig::cleanrl(3, 2);
    let model = ActorCritic::new(&cfg, 5, &dev).unwrap();
    let obs: Vec<f32> = (0..15).map(|k| ((k * 7 % 11) as f32 - 5.0) / 3.0).collect();
    let act: Vec<f32> = (0..10).map(|k| ((k * 3 % 7) as f32 - 3.0) / 2.0).collect();
    let obs = Tensor::<2>::from_data(TensorData::new(obs, [5, 3]), &dev);
    let act = Tensor::<2>::from_data(TensorData::new(act, [5, 2]), &dev);
    let log_prob = gaussian_log_prob(
        act,
        model.mean(obs.clone()),
        model.clamped_log_std().unwrap(),
    );
    let value = model.value(obs);
    let loss = (log_prob.mean().neg() + (value - 3.0).square().mean()).mul_scalar(scale);
    let grads = GradientsParams::from_grads(loss.backward(), &model);
    (model, grads)
}

#[test]
fn global_clip_scales_all_gradients_to_max_norm_when_above_it() {
    pool(2).install(|| {
        let (model, mut grads) = model_and_grads(10.0);
        let before = all_gradients(&model, &grads);
        assert_eq!(before.len(), 13, "6 + 6 linear tensors and log σ");
        let norm = norm_by_hand(&before);
        let max_norm = 0.5;
        assert!(norm > 4.0 * max_norm, "test needs a large norm, got {norm}");
        // The biggest single tensor is below the global norm: a per-tensor clip would differ.
        let per_tensor_max = before
            .iter()
            .map(|g| norm_by_hand(std::slice::from_ref(g)))
            .fold(0.0, f64::max);
        assert!(per_tensor_max < norm * 0.999);

        assert!((global_norm(&model, &grads) - norm).abs() <= 1e-9 * norm);
        let returned = clip_global_norm(&model, &mut grads, max_norm);
        assert!(
            (returned - norm).abs() <= 1e-9 * norm,
            "{returned} vs {norm}"
        );

        let after = all_gradients(&model, &grads);
        let new_norm = norm_by_hand(&after);
        assert!(
            (new_norm - max_norm).abs() <= 1e-4 * max_norm,
            "norm after clipping {new_norm}, expected {max_norm}"
        );
        // One common factor for every tensor (the direction is kept).
        let factor = max_norm / (norm + 1e-6);
        for (b, a) in before.iter().zip(&after) {
            for (&x, &y) in b.iter().zip(a) {
                let want = f64::from(x) * factor;
                assert!((f64::from(y) - want).abs() <= 1e-6 * want.abs() + 1e-12);
            }
        }
    });
}

#[test]
fn global_clip_leaves_gradients_unchanged_below_max_norm() {
    pool(2).install(|| {
        let (model, mut grads) = model_and_grads(1.0);
        let before = all_gradients(&model, &grads);
        let norm = norm_by_hand(&before);
        let returned = clip_global_norm(&model, &mut grads, 2.0 * norm);
        assert!((returned - norm).abs() <= 1e-9 * norm);
        let after = all_gradients(&model, &grads);
        let bits =
            |g: &[Vec<f32>]| -> Vec<u32> { g.iter().flatten().map(|x| x.to_bits()).collect() };
        assert_eq!(bits(&before), bits(&after), "gradients changed");
    });
}

// ---------------------------------------------------------------------------------------------
// Determinism.

/// Every parameter's bits, the observation statistics' bits and the reports' losses after
/// `updates` updates.
fn short_run(seed: u64, updates: u64) -> (Vec<u32>, Vec<u64>, Vec<u64>) {
    let mut ppo = Ppo::new(small_config(seed, updates), pendulums(2)).unwrap();
    let mut losses = Vec::new();
    for _ in 0..updates {
        let r: UpdateReport = ppo.update().unwrap();
        losses.extend(
            [r.policy_loss, r.value_loss, r.approx_kl, r.grad_norm, r.std].map(f64::to_bits),
        );
    }
    let params = ppo
        .checkpoint("pendulum", None)
        .tensors
        .into_iter()
        .flat_map(|t| t.values)
        .map(f32::to_bits)
        .collect();
    let s: &RunningMeanStd = ppo.observation_stats();
    let stats = s.mean.iter().chain(&s.var).map(|x| x.to_bits()).collect();
    (params, stats, losses)
}

#[test]
fn same_seed_same_parameters_for_one_and_two_threads() {
    let one = pool(1).install(|| short_run(7, 3));
    let two = pool(2).install(|| short_run(7, 3));
    let again = pool(2).install(|| short_run(7, 3));
    assert!(one.0 == two.0, "parameters differ between 1 and 2 threads");
    assert_eq!(one.1, two.1, "observation statistics differ");
    assert_eq!(one.2, two.2, "update reports differ");
    assert!(two == again, "two 2-thread runs differ");
    let other = pool(2).install(|| short_run(8, 3));
    assert!(
        other.0 != one.0,
        "a different seed gave the same parameters"
    );
    // The network did train (it is not the initial one).
    let initial: Vec<u32> = pool(2).install(|| {
        let ppo = Ppo::new(small_config(7, 3), pendulums(2)).unwrap();
        ppo.checkpoint("pendulum", None)
            .tensors
            .into_iter()
            .flat_map(|t| t.values)
            .map(f32::to_bits)
            .collect()
    });
    assert!(initial != one.0);
}

// ---------------------------------------------------------------------------------------------
// Learning.

/// Mean return of the deterministic policy over `episodes` held-out Pendulum episodes (seeds
/// disjoint from training's, which come from the run seed), all stepped as one batch.
fn evaluate(policy: &Policy, episodes: usize) -> f64 {
    let mut envs: Vec<Pendulum> = (0..episodes).map(|_| Pendulum::new(0)).collect();
    let mut obs = vec![0.0f32; 3 * episodes];
    for (k, (env, o)) in envs.iter_mut().zip(obs.chunks_mut(3)).enumerate() {
        env.reset(Some(derive(0xE7A1, k as u64)), o).unwrap();
    }
    let mut total = 0.0;
    for _ in 0..MAX_EPISODE_STEPS {
        let actions = policy.act_batch(&obs).unwrap();
        for ((env, o), a) in envs.iter_mut().zip(obs.chunks_mut(3)).zip(&actions) {
            total += env.step(&[*a], o).unwrap().reward;
        }
    }
    total / episodes as f64
}

#[test]
fn a_short_run_on_pendulum_improves_the_return() {
    let started = Instant::now();
    let (before, after, steps) = pool(2).install(|| {
        let config = PpoConfig {
            num_envs: 8,
            num_steps: 256,
            num_minibatches: 8,
            update_epochs: 10,
            learning_rate: 1e-3,
            gamma: 0.95,
            gae_lambda: 0.95,
            total_steps: 8 * 256 * 30,
            seed: 1,
            ..PpoConfig::default()
        };
        let mut ppo = Ppo::new(config, pendulums(8)).unwrap();
        let before = evaluate(&Policy::new(&ppo.checkpoint("pendulum", None)), 20);
        while !ppo.finished() {
            ppo.update().unwrap();
        }
        let after = evaluate(&Policy::new(&ppo.checkpoint("pendulum", None)), 20);
        (before, after, ppo.global_step())
    });
    eprintln!(
        "pendulum learning test: {steps} steps, mean return {before:.1} -> {after:.1} in {:.1} s",
        started.elapsed().as_secs_f64()
    );
    assert_eq!(steps, 61_440);
    assert!(
        after >= before + 300.0,
        "mean return {before:.1} -> {after:.1}: improved by less than 300"
    );
}

// ---------------------------------------------------------------------------------------------
// Configuration.

#[test]
fn validate_rejects_bad_fields_by_name() {
    assert_eq!(PpoConfig::default().validate(), Ok(()));
    type Edit = fn(&mut PpoConfig);
    let cases: Vec<(&str, Edit)> = vec![
        ("total_steps", |c| c.total_steps = 0),
        ("num_envs", |c| c.num_envs = 0),
        ("num_steps", |c| c.num_steps = 0),
        ("num_minibatches", |c| c.num_minibatches = 0),
        ("num_minibatches", |c| {
            c.num_minibatches = c.batch_size() + 1
        }),
        // 2048 samples in 7 minibatches would drop 4 of every update.
        ("num_minibatches", |c| {
            (c.num_envs, c.num_steps, c.num_minibatches) = (1, 2048, 7)
        }),
        ("update_epochs", |c| c.update_epochs = 0),
        ("learning_rate", |c| c.learning_rate = 0.0),
        ("learning_rate", |c| c.learning_rate = -1e-3),
        ("learning_rate", |c| c.learning_rate = f64::NAN),
        ("learning_rate", |c| c.learning_rate = f64::INFINITY),
        ("gamma", |c| c.gamma = -0.1),
        ("gamma", |c| c.gamma = 1.5),
        ("gamma", |c| c.gamma = f64::NAN),
        ("gae_lambda", |c| c.gae_lambda = -0.5),
        ("gae_lambda", |c| c.gae_lambda = f64::NAN),
        ("clip_coef", |c| c.clip_coef = 0.0),
        ("clip_coef", |c| c.clip_coef = -0.2),
        ("clip_coef", |c| c.clip_coef = f64::NAN),
        ("ent_coef", |c| c.ent_coef = -0.01),
        ("ent_coef", |c| c.ent_coef = f64::INFINITY),
        ("vf_coef", |c| c.vf_coef = -0.5),
        ("vf_coef", |c| c.vf_coef = f64::NAN),
        ("max_grad_norm", |c| c.max_grad_norm = 0.0),
        ("max_grad_norm", |c| c.max_grad_norm = -1.0),
        ("max_grad_norm", |c| c.max_grad_norm = f64::INFINITY),
        ("max_grad_norm", |c| c.max_grad_norm = f64::NAN),
        ("observation_clip", |c| c.observation_clip = 0.0),
        ("observation_clip", |c| {
            c.observation_clip = f64::NEG_INFINITY
        }),
        ("reward_clip", |c| c.reward_clip = -10.0),
        ("reward_clip", |c| c.reward_clip = f64::NAN),
        ("adam_eps", |c| c.adam_eps = 0.0),
        ("adam_eps", |c| c.adam_eps = -1e-5),
        ("adam_eps", |c| c.adam_eps = f64::NAN),
        ("target_kl", |c| c.target_kl = Some(0.0)),
        ("target_kl", |c| c.target_kl = Some(-0.01)),
        ("target_kl", |c| c.target_kl = Some(f64::NAN)),
        ("target_kl", |c| c.target_kl = Some(f64::INFINITY)),
        ("hidden", |c| c.hidden = vec![]),
        ("hidden", |c| c.hidden = vec![64, 0]),
        ("log_std_init", |c| c.log_std_init = f32::NAN),
        ("log_std_init", |c| c.log_std_init = f32::INFINITY),
    ];
    for (field, edit) in cases {
        let mut c = PpoConfig::default();
        edit(&mut c);
        let e = c
            .validate()
            .expect_err(&format!("{field}: bad value accepted: {c:?}"));
        assert_eq!(e.field, field, "{e}");
        assert!(e.to_string().contains(field), "{e}");
    }
    // Ppo::new validates too, and checks the number of environments.
    let err = |r: Result<Ppo<Pendulum>, knotfly_agents::PpoError>| match r {
        Ok(_) => panic!("accepted"),
        Err(e) => e.to_string(),
    };
    let bad = PpoConfig {
        gamma: f64::NAN,
        ..small_config(1, 1)
    };
    assert!(err(Ppo::new(bad, pendulums(2))).contains("gamma"));
    assert!(err(Ppo::new(small_config(1, 1), pendulums(3))).contains("num_envs"));
}
