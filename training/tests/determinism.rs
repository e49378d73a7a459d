//! Determinism across thread counts (docs/training.md, "Environments"): the same seed and configuration
//! give bit-identical checkpoints whether `train` runs with `RAYON_NUM_THREADS=1` or `=2`, for
//! every task (CartPole checks the categorical sampling). Each run is a separate `train`
//! process, as a user would start it.
//!
//! Compared byte for byte: `policy.safetensors` and `policy.json` of `checkpoints/last` and
//! `checkpoints/best` (policy.json has no wall-clock field), and `trainer.json` except
//! `run.rollout_seconds`, `run.update_seconds` (and `checksums`, which cover them and
//! `optimizer.bpk`) — the only fields that are wall-clock time by
//! nature. `evaluations.csv` is compared without its wall-clock columns (`seconds`,
//! `training_seconds`) — the held-out scores must agree too. `optimizer.bpk` is not compared
//! byte for byte: Burn writes its parameter states in hash-map order, which differs between
//! processes; `resume.rs` shows that the restored optimizer state is exact. `MATMUL_NUM_THREADS` is set alike; matrixmultiply is
//! built without its `threading` feature here, so matrix products are single-threaded anyway.

use std::path::{Path, PathBuf};
use std::process::Command;

fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("knotfly-determinism-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Trains `task` in a fresh process with `threads` rayon threads; returns the run directory.
fn run(root: &Path, task: &str, config: &str, steps: u64, seed: u64, threads: usize) -> PathBuf {
    let out = root.join(format!("{task}-seed{seed}-threads{threads}"));
    let config_file = root.join(format!("{task}.toml"));
    std::fs::write(&config_file, config).unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_train"))
        .arg(task)
        .args(["--steps", &steps.to_string(), "--seed", &seed.to_string()])
        .arg("--config")
        .arg(&config_file)
        .arg("--out")
        .arg(&out)
        .env("RAYON_NUM_THREADS", threads.to_string())
        .env("MATMUL_NUM_THREADS", threads.to_string())
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{task} with {threads} threads: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    out
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// `trainer.json` without its wall-clock fields.
fn trainer_state(dir: &Path) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_slice(&read(&dir.join("trainer.json"))).unwrap();
    // Its checksums cover the wall-clock fields and `optimizer.bpk` (see above).
    v.as_object_mut().unwrap().remove("checksums");
    for field in ["rollout_seconds", "update_seconds"] {
        let run = v["run"].as_object_mut().unwrap();
        assert!(
            run.remove(field).is_some(),
            "trainer.json has no run.{field}"
        );
    }
    v
}

/// `evaluations.csv` without its wall-clock columns: (steps, score) rows.
fn curve(out: &Path) -> Vec<(String, String)> {
    let text = String::from_utf8(read(&out.join("evaluations.csv"))).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("steps,seconds,score,training_seconds"));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 4, "{l}");
            (f[0].to_string(), f[2].to_string())
        })
        .collect()
}

fn assert_identical(a: &Path, b: &Path, what: &str) {
    for which in ["last", "best"] {
        let (x, y) = (
            a.join("checkpoints").join(which),
            b.join("checkpoints").join(which),
        );
        for file in ["policy.safetensors", "policy.json"] {
            assert!(
                read(&x.join(file)) == read(&y.join(file)),
                "{what}: checkpoints/{which}/{file} differs between 1 and 2 threads"
            );
        }
        assert_eq!(
            trainer_state(&x),
            trainer_state(&y),
            "{what}: checkpoints/{which}/trainer.json differs"
        );
    }
    let curve = curve(a);
    assert!(curve.len() >= 2, "{what}: too few evaluations");
    assert_eq!(curve, self::curve(b), "{what}: held-out scores differ");
}

/// `label` names the scratch directory: tests of one task run side by side.
fn check(label: &str, task: &str, config: &str, steps: u64) {
    let root = scratch(label);
    let one = run(&root, task, config, steps, 3, 1);
    let two = run(&root, task, config, steps, 3, 2);
    assert_identical(&one, &two, task);
    let _ = std::fs::remove_dir_all(&root);
}

const PENDULUM: &str = "\
[ppo]
num_envs = 8
num_steps = 64
num_minibatches = 4
update_epochs = 2
[evaluation]
every_steps = 1024
episodes = 4
";

#[test]
fn pendulum_is_bit_identical_with_1_and_2_threads() {
    check("pendulum", "pendulum", PENDULUM, 4096);
}

#[test]
fn another_seed_gives_other_weights() {
    // The comparison above is not vacuous: the files do depend on the seed.
    let root = scratch("seeds");
    let a = run(&root, "pendulum", PENDULUM, 1024, 3, 2);
    let b = run(&root, "pendulum", PENDULUM, 1024, 4, 2);
    let weights = |d: &Path| read(&d.join("checkpoints/last/policy.safetensors"));
    assert!(weights(&a) != weights(&b));
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn replanner_is_bit_identical_with_1_and_2_threads() {
    let config = "\
[ppo]
num_envs = 8
num_steps = 16
num_minibatches = 2
update_epochs = 2
[evaluation]
every_steps = 256
episodes = 4
";
    check("replanner", "replanner", config, 1024);
}

#[test]
fn horizon_decision_is_bit_identical_with_1_and_2_threads() {
    let config = "\
[ppo]
num_envs = 8
num_steps = 16
num_minibatches = 2
update_epochs = 2
[evaluation]
every_steps = 256
episodes = 4
[env]
replanner_decision = \"horizon\"
";
    check("horizon-decision", "replanner", config, 1024);
}

#[test]
fn tracker_is_bit_identical_with_1_and_2_threads() {
    let config = "\
[ppo]
num_envs = 8
num_steps = 64
num_minibatches = 4
update_epochs = 2
[evaluation]
every_steps = 1024
episodes = 4
";
    check("tracker", "tracker", config, 4096);
}

#[test]
fn cartpole_is_bit_identical_with_1_and_2_threads() {
    let config = "\
[ppo]
num_envs = 8
num_steps = 32
num_minibatches = 2
update_epochs = 4
[evaluation]
every_steps = 512
episodes = 4
";
    check("cartpole", "cartpole", config, 2048);
}
