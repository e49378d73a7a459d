//! Discrete actions on the serving side: the categorical closed forms against values computed
//! independently here; a categorical checkpoint round-trips and acts the same through the fast
//! path and Burn's forward; a bad `env.action_space` or a network that does not fit it is a typed
//! error naming the field; the shipped (format 1) checkpoints read and write byte for byte as
//! before.

use burn::tensor::{Tensor, TensorData};
use knotfly_envs::EnvSpec;
use knotfly_policies::checkpoint::{META_FILE, parse_meta};
use knotfly_policies::distribution::{argmax, categorical_entropy, categorical_log_prob, one_hot};
use knotfly_policies::policy::inference_device;
use knotfly_policies::{
    ActionDistribution, ActorCritic, Checkpoint, CheckpointError, CheckpointMeta, FastPolicy,
    NetworkConfig, Policy, RunningMeanStd, pretrained,
};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::path::Path;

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
    Checkpoint { meta, model }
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
        let loaded = Checkpoint::load(&dir, &inference_device()).unwrap();
        assert_eq!(loaded.meta, checkpoint.meta);
        assert!(loaded.model.is_categorical());
        let names = |c: &Checkpoint| knotfly_policies::checkpoint::named_tensors(&c.model);
        assert_eq!(names(&loaded), names(&checkpoint));
        assert!(names(&loaded).iter().all(|t| t.name != "log_std"));
        let d = loaded.meta.env.observation_dim;
        let policy = Policy::new(loaded);
        let mut fast = FastPolicy::from(&policy);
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

/// One edit of a `policy.json` value.
type Edit = Box<dyn Fn(&mut serde_json::Value)>;

/// The `policy.json` of a categorical checkpoint with one edit.
fn edited(edit: impl Fn(&mut serde_json::Value)) -> String {
    let checkpoint = categorical_checkpoint(4, 2);
    let mut value = serde_json::to_value(&checkpoint.meta).unwrap();
    edit(&mut value);
    serde_json::to_string(&value).unwrap()
}

fn invalid_field(text: &str) -> (String, String) {
    match parse_meta(Path::new("ckpt/policy.json"), text) {
        Err(CheckpointError::Invalid { field, message, .. }) => (field, message),
        other => panic!("expected an invalid field, got {other:?}"),
    }
}

#[test]
fn bad_action_spaces_name_the_field() {
    let cases: [(&str, Edit); 6] = [
        (
            "env.action_space.n",
            Box::new(|v| v["env"]["action_space"]["n"] = 0.into()),
        ),
        (
            "env.action_dim",
            Box::new(|v| v["env"]["action_dim"] = 2.into()),
        ),
        (
            "env.action_low",
            Box::new(|v| v["env"]["action_low"] = serde_json::json!([0.0])),
        ),
        (
            "network.action_dim",
            Box::new(|v| {
                v["network"]["action_dim"] = 3.into();
            }),
        ),
        (
            "network.distribution",
            Box::new(|v| {
                v["network"].as_object_mut().unwrap().remove("distribution");
            }),
        ),
        (
            "env.action_low",
            Box::new(|v| {
                v["env"].as_object_mut().unwrap().remove("action_space");
            }),
        ),
    ];
    for (field, edit) in cases {
        let (got, message) = invalid_field(&edited(edit));
        assert_eq!(got, field, "{message}");
        let err = parse_meta(Path::new("ckpt/policy.json"), &edited(|_| {}));
        assert!(err.is_ok(), "{err:?}");
    }
    // An unknown space or distribution is a JSON error that names it.
    for (edit, needle) in [
        (
            Box::new(|v: &mut serde_json::Value| {
                v["env"]["action_space"]["type"] = "multi_discrete".into()
            }) as Edit,
            "multi_discrete",
        ),
        (
            Box::new(|v: &mut serde_json::Value| v["network"]["distribution"] = "beta".into()),
            "beta",
        ),
        (
            Box::new(|v: &mut serde_json::Value| v["env"]["action_space"]["m"] = 2.into()),
            "unknown field `m`",
        ),
    ] {
        match parse_meta(Path::new("ckpt/policy.json"), &edited(edit)) {
            Err(CheckpointError::Json { message, .. }) => {
                assert!(message.contains(needle), "{message}")
            }
            other => panic!("expected a JSON error naming `{needle}`, got {other:?}"),
        }
    }
    // A Gaussian checkpoint's network cannot claim a discrete space either.
    let gaussian = NetworkConfig::cleanrl(4, 2);
    assert_eq!(gaussian.distribution, ActionDistribution::Gaussian);
    let meta = CheckpointMeta::new(
        "cartpole",
        EnvSpec::discrete(4, 2),
        gaussian,
        RunningMeanStd::new(4, 10.0),
    );
    let text = serde_json::to_string(&meta).unwrap();
    assert_eq!(invalid_field(&text).0, "network.distribution");
}

/// Every shipped checkpoint (format 1, written before discrete spaces existed) parses, and its
/// metadata written again is its `policy.json` byte for byte: no new field appears in a
/// continuous checkpoint.
#[test]
fn format_1_checkpoints_read_and_write_unchanged() {
    for shipped in [
        pretrained::REPLANNER_DEFAULT,
        pretrained::REPLANNER_THESIS,
        pretrained::TRACKER_DEFAULT,
        pretrained::TRACKER_THESIS,
    ] {
        let path = shipped.dir().join(META_FILE);
        let text = std::fs::read_to_string(&path).unwrap();
        let meta = parse_meta(&path, &text).unwrap();
        assert!(!meta.network.is_categorical());
        let again = serde_json::to_string_pretty(&meta).unwrap();
        assert_eq!(again.trim_end(), text.trim_end(), "{}", shipped.name);
        assert!(shipped.checkpoint().unwrap().model.log_std.is_some());
    }
}
