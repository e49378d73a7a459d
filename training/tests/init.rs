//! `train --init`: a run that starts from another run's policy scores that policy before its
//! first update (the same held-out score the other run recorded for it) and then trains; a
//! checkpoint of another task or of another network is refused with exit 2.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("knotfly-init-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn train(args: &[&str], out: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_train"))
        .args(args)
        .arg("--out")
        .arg(out)
        .env("RAYON_NUM_THREADS", "2")
        .output()
        .unwrap()
}

/// `evaluations.csv`'s (step, score) rows.
fn curve(run: &Path) -> Vec<(u64, f64)> {
    std::fs::read_to_string(run.join("evaluations.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|line| {
            let fields: Vec<&str> = line.split(',').collect();
            (fields[0].parse().unwrap(), fields[2].parse().unwrap())
        })
        .collect()
}

#[test]
fn a_run_started_from_a_policy_scores_it_first_then_trains() {
    let root = scratch("runs");
    let source = root.join("source");
    let output = train(&["pendulum", "--steps", "4096"], &source);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let best = curve(&source)
        .into_iter()
        .map(|(_, score)| score)
        .fold(f64::NEG_INFINITY, f64::max);

    let init = source.join("checkpoints/best");
    let tuned = root.join("tuned");
    let args = ["pendulum", "--steps", "4096", "--seed", "5", "--init"];
    let output = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(args)
        .arg(&init)
        .arg("--out")
        .arg(&tuned)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let rows = curve(&tuned);
    assert_eq!(rows[0], (0, best), "the policy started from, scored first");
    assert!(rows.len() >= 2 && rows[1].0 > 0, "then it trains: {rows:?}");

    // Another task's checkpoint, another network: exit 2.
    for (args, says) in [
        (vec!["cartpole", "--steps", "2048"], "task `pendulum`"),
        (
            vec!["pendulum", "--steps", "2048", "--config"],
            "does not fit this learner",
        ),
        (vec!["tracker-direct"], "not `tracker-direct`"),
    ] {
        let config = root.join("narrow.toml");
        std::fs::write(&config, "[ppo]\nhidden = [16]\n").unwrap();
        let mut command = Command::new(env!("CARGO_BIN_EXE_train"));
        command.args(&args);
        if args.last() == Some(&"--config") {
            command.arg(&config);
        }
        let output = command
            .arg("--init")
            .arg(&init)
            .arg("--out")
            .arg(root.join("refused"))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(says), "{args:?}: {stderr}");
    }
    let _ = std::fs::remove_dir_all(&root);
}
