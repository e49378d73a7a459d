//! The reference the Python package's tests compare against (python/tests/fixtures/
//! reference.json): one seeded episode of each task's training environment, as Rust steps it,
//! and `eval act`'s action for every shipped policy and two fresh checkpoints. This test rebuilds the reference and
//! checks it against the committed file; `KNOTFLY_WRITE_PYTHON_REFERENCE=1` rewrites the file.

use knotfly_envs::env::{ActionSpace, Env};
use knotfly_policies::task_envs::training_env;
use serde_json::{Value, json};
use std::path::PathBuf;
use std::process::Command;

const EVAL: &str = env!("CARGO_BIN_EXE_eval");
const SEED: u64 = 7;
const STEPS: usize = 40;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The `k`-th action of the reference episodes: spread over the box, or cycling the choices.
fn action(space: &ActionSpace, k: usize) -> Vec<f32> {
    match space {
        ActionSpace::Discrete { n } => vec![(k % n) as f32],
        ActionSpace::Box { low, high } => (low.iter().zip(high))
            .enumerate()
            .map(|(i, (l, h))| {
                let fraction = ((k + 1) as f32 * 0.618_034 + i as f32 * 0.377).fract();
                l + (h - l) * fraction
            })
            .collect(),
    }
}

/// One episode of `env` from `reset(Some(SEED))`, at most `STEPS` steps.
fn episode(task: &str, preset: Option<&str>, mut env: impl Env) -> Value {
    let spec = env.spec();
    let mut observation = vec![0f32; spec.observation_dim];
    env.reset(Some(SEED), &mut observation).unwrap();
    let first = observation.clone();
    let mut steps = Vec::new();
    for k in 0..STEPS {
        let a = action(&spec.action_space, k);
        let step = env.step(&a, &mut observation).unwrap();
        steps.push(json!({
            "action": a,
            "observation": observation,
            "reward": step.reward,
            "terminated": step.terminated,
            "truncated": step.truncated,
        }));
        if step.terminated || step.truncated {
            break;
        }
    }
    json!({"task": task, "preset": preset, "seed": SEED, "reset": first, "steps": steps})
}

/// `eval act`'s action for `observation` with the checkpoint in `dir`.
fn eval_act(dir: &std::path::Path, observation: &[f32]) -> Vec<f32> {
    let obs: Vec<String> = observation.iter().map(|x| x.to_string()).collect();
    let out = Command::new(EVAL)
        .args(["act", "--checkpoint"])
        .arg(dir)
        .arg("--obs")
        .arg(obs.join(","))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .trim()
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect()
}

fn reference() -> Value {
    let env = |task, preset| training_env(task, preset, None, 0).unwrap();
    let episodes = vec![
        episode(
            "replanner",
            Some("default"),
            env("replanner", Some("default")),
        ),
        episode("tracker", Some("default"), env("tracker", Some("default"))),
        episode("pendulum", None, env("pendulum", None)),
        episode("cartpole", None, env("cartpole", None)),
    ];
    // Every shipped policy, and two fresh checkpoints of `train` (`train pendulum|cartpole
    // --steps 8192 --seed 1`, checkpoints/last) kept beside the reference.
    let shipped = knotfly_policies::pretrained::ALL
        .iter()
        .map(|s| (format!("policies/pretrained/{}", s.name), s.task));
    let fresh = ["pendulum", "cartpole"]
        .into_iter()
        .map(|task| (format!("python/tests/fixtures/checkpoints/{task}"), task));
    let policies: Vec<Value> = shipped
        .chain(fresh)
        .map(|(dir, task)| {
            let checkpoint = knotfly_policies::Checkpoint::load(&root().join(&dir)).unwrap();
            let dim = checkpoint.meta.env.observation_dim;
            let observation: Vec<f32> = (0..dim)
                .map(|i| ((i as f32 * 0.731).sin() * 0.8).clamp(-1.0, 1.0))
                .collect();
            json!({
                "path": dir,
                "task": task,
                "observation": observation,
                "action": eval_act(&root().join(&dir), &observation),
            })
        })
        .collect();
    json!({"episodes": episodes, "policies": policies})
}

#[test]
fn the_python_reference_is_what_rust_computes() {
    let path = root().join("python/tests/fixtures/reference.json");
    let fresh = reference();
    if std::env::var_os("KNOTFLY_WRITE_PYTHON_REFERENCE").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        let text = serde_json::to_string_pretty(&fresh).unwrap();
        std::fs::write(&path, text + "\n").unwrap();
    }
    let committed: Value = serde_json::from_str(
        &std::fs::read_to_string(&path).expect("python/tests/fixtures/reference.json"),
    )
    .unwrap();
    assert_eq!(
        committed, fresh,
        "rewrite it with KNOTFLY_WRITE_PYTHON_REFERENCE=1"
    );
}
