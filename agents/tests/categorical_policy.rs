//! Discrete actions on Burn's side: the categorical closed forms against values computed
//! independently here; a categorical checkpoint round-trips and acts the same through the fast
//! path (what serving runs, `knotfly-policies`) and Burn's forward.

use burn::tensor::{Tensor, TensorData};
use knotfly_agents::distribution::{categorical_entropy, categorical_log_prob, one_hot};
use knotfly_agents::{ActorCritic, Policy, inference_device};
use knotfly_envs::EnvSpec;
use knotfly_policies::checkpoint::META_FILE;
use knotfly_policies::fast_mlp::argmax;
use knotfly_policies::{Checkpoint, CheckpointMeta, FastPolicy, NetworkConfig, RunningMeanStd};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn to_f64(t: Tensor<1>) -> Vec<f64> {
    t.into_data()
        .try_to_vec::<f32>()
        .unwrap()
        .into_iter()
        .map(f64::from)
        .collect()
}

/// log π(a) = ℓₐ − ln Σ exp ℓₖ and H = −Σ πₖ ln πₖ, in f64 from the definitions, on rows with
/// equal, spread, large and negative logits; uniform rows have the closed values −ln n and ln n.
#[test]
fn log_prob_and_entropy_match_the_definitions() {
    let rows: [[f64; 3]; 5] = [
        [0.0, 0.0, 0.0],
        [1.0, 2.0, 3.0],
        [-1.0, 5.0, 0.5],
        [40.0, 38.0, -40.0],
        [-7.0, -7.0, -6.5],
    ];
    let actions = [2.0f32, 0.0, 1.0, 2.0, 1.0];
    let device = inference_device();
    let flat: Vec<f32> = rows.iter().flatten().map(|&x| x as f32).collect();
    let logits = Tensor::<2>::from_data(TensorData::new(flat, [5, 3]), &device);
    let mask = one_hot(&actions, 3, &device);
    let log_probs = to_f64(categorical_log_prob(logits.clone(), mask));
    let entropies = to_f64(categorical_entropy(logits));
    for (i, row) in rows.iter().enumerate() {
        let z: f64 = row.iter().map(|l| l.exp()).sum();
        let p: Vec<f64> = row.iter().map(|l| l.exp() / z).collect();
        let want_log_prob = row[actions[i] as usize] - z.ln();
        let want_entropy: f64 = -p
            .iter()
            .filter(|&&q| q > 0.0)
            .map(|q| q * q.ln())
            .sum::<f64>();
        assert!(
            (log_probs[i] - want_log_prob).abs() < 1e-5,
            "row {i}: log-prob {} vs {want_log_prob}",
            log_probs[i]
        );
        assert!(
            (entropies[i] - want_entropy).abs() < 1e-5,
            "row {i}: entropy {} vs {want_entropy}",
            entropies[i]
        );
    }
    let ln3 = 3f64.ln();
    assert!((log_probs[0] + ln3).abs() < 1e-6 && (entropies[0] - ln3).abs() < 1e-6);
    // [1, 2, 3], action 0: 1 − ln(e + e² + e³) = −2.40760596…
    assert!(
        (log_probs[1] + 2.407_605_964).abs() < 1e-5,
        "{}",
        log_probs[1]
    );
}

#[test]
fn one_hot_and_argmax() {
    let device = inference_device();
    let mask = one_hot(&[1.0, 0.0, 3.0], 3, &device)
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    // An index outside 0..n gives a zero row.
    assert_eq!(mask, [0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    assert_eq!(argmax(&[0.1, 0.3, 0.3]), 1);
}

/// A categorical checkpoint for `n` choices with random weights large enough that the logits
/// differ clearly, and random normalisation statistics.
fn categorical_checkpoint(seed: u64, n: usize) -> Checkpoint {
    let mut rng = StdRng::seed_from_u64(seed);
    let obs_dim = rng.random_range(1..10);
    let network = NetworkConfig::categorical(obs_dim, n);
    let device = inference_device();
    let mut model = ActorCritic::new(&network, seed, &device).unwrap();
    // A fresh head has gain 0.01 (logits ≈ 0): scale it so the argmax is not a near tie.
    let head = model.actor.layers.last_mut().unwrap();
    head.weight = head.weight.clone().map(|w| w.mul_scalar(300.0));
    let mut stats = RunningMeanStd::new(obs_dim, 10.0);
    stats.mean = (0..obs_dim).map(|_| rng.random_range(-1.0..1.0)).collect();
    stats.var = (0..obs_dim).map(|_| rng.random_range(0.1..4.0)).collect();
    let meta = CheckpointMeta::new("cartpole", EnvSpec::discrete(obs_dim, n), network, stats);
    Checkpoint {
        meta,
        tensors: model.named_tensors(),
    }
}

fn scratch(name: &str) -> std::path::PathBuf {
    let dir =
        std::env::temp_dir().join(format!("knotfly-categorical-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Saved and loaded: the same metadata and tensors (no `log_std`), and the fast path's action is
/// the Burn path's, an index in 0..n, for every observation; more than one choice occurs.
#[test]
fn a_categorical_checkpoint_round_trips_and_both_paths_agree() {
    for (seed, n) in [(1u64, 2usize), (2, 3), (3, 7)] {
        let checkpoint = categorical_checkpoint(seed, n);
        let dir = scratch(&format!("round-trip-{seed}"));
        checkpoint.save(&dir).unwrap();
        let text = std::fs::read_to_string(dir.join(META_FILE)).unwrap();
        assert!(text.contains("\"distribution\": \"categorical\""), "{text}");
        assert!(text.contains("\"type\": \"discrete\""), "{text}");
        assert!(!text.contains("action_low"), "{text}");
        let loaded = Checkpoint::load(&dir).unwrap();
        assert_eq!(loaded, checkpoint);
        assert!(loaded.tensors.iter().all(|t| t.name != "log_std"));
        let d = loaded.meta.env.observation_dim;
        let policy = Policy::new(&loaded);
        assert!(policy.model().is_categorical());
        let mut fast = FastPolicy::new(&loaded);
        assert_eq!(fast.action_dim(), 1);
        let mut rng = StdRng::seed_from_u64(seed + 100);
        let observations: Vec<f32> = (0..500 * d).map(|_| rng.random_range(-3.0..3.0)).collect();
        let burn = policy.act_batch(&observations).unwrap();
        assert_eq!(burn.len(), 500);
        let mut seen = vec![false; n];
        for (row, &want) in observations.chunks_exact(d).zip(&burn) {
            let got = fast.act(row).unwrap();
            assert_eq!(got, [want], "seed {seed}");
            assert_eq!(policy.act(row).unwrap(), [want]);
            assert_eq!(want.fract(), 0.0);
            seen[want as usize] = true;
        }
        let chosen = seen.iter().filter(|&&s| s).count();
        assert!(chosen >= 2, "seed {seed}: only {chosen} choice(s) occur");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
