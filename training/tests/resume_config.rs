//! A resume continues the same run (docs/cli.md, "train"): the run state holds the whole
//! training configuration, so a replanner run with its own `[env]` and `[evaluation]`, stopped
//! and resumed with no `--config`, ends with the uninterrupted run's weights and scores; a
//! `--config` given with `--resume` may change the total steps only.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

// A constant learning rate: the first half's total is then no part of its updates, so the split
// run can end where the whole one does.
const CONFIG: &str = "\
[ppo]
anneal_lr = false
num_envs = 4
num_steps = 16
num_minibatches = 2
update_epochs = 1
[evaluation]
every_steps = 128
episodes = 3
[env.replanner_forest]
side = 14.0
min_chord = 11.0
";

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "knotfly-resume-config-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn train(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_train"))
        .arg("replanner")
        .args(args)
        .output()
        .unwrap()
}

fn ok(out: Output) -> Output {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// `evaluations.csv`'s step and score columns.
fn scores(run: &Path) -> Vec<(String, String)> {
    String::from_utf8(read(&run.join("evaluations.csv")))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            (cells[0].to_string(), cells[2].to_string())
        })
        .collect()
}

#[test]
fn a_resume_rebuilds_the_saved_env_and_evaluation() {
    let root = scratch("rebuild");
    let config = root.join("run.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let (whole, split) = (root.join("whole"), root.join("split"));
    let config = config.to_str().unwrap();
    ok(train(&[
        "--config",
        config,
        "--steps",
        "512",
        "--out",
        whole.to_str().unwrap(),
    ]));
    ok(train(&[
        "--config",
        config,
        "--steps",
        "256",
        "--out",
        split.to_str().unwrap(),
    ]));
    let last = split.join("checkpoints/last");
    ok(train(&[
        "--steps",
        "512",
        "--resume",
        last.to_str().unwrap(),
    ]));
    for file in ["last/policy.safetensors", "best/policy.safetensors"] {
        assert!(
            read(&whole.join("checkpoints").join(file))
                == read(&split.join("checkpoints").join(file)),
            "{file} differs"
        );
    }
    assert_eq!(scores(&whole), scores(&split));
    assert_eq!(scores(&whole).len(), 4);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_config_with_a_resume_may_change_the_steps_only() {
    let root = scratch("changes");
    let config = root.join("run.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let run = root.join("run");
    ok(train(&[
        "--config",
        config.to_str().unwrap(),
        "--steps",
        "128",
        "--out",
        run.to_str().unwrap(),
    ]));
    let last = run.join("checkpoints/last");
    let changed = root.join("changed.toml");
    std::fs::write(&changed, CONFIG.replace("side = 14.0", "side = 15.0")).unwrap();
    let out = train(&[
        "--config",
        changed.to_str().unwrap(),
        "--resume",
        last.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("env.replanner_forest.side"), "{stderr}");
    // The same configuration with a higher total resumes.
    let longer = root.join("longer.toml");
    std::fs::write(
        &longer,
        CONFIG.replace("[ppo]\n", "[ppo]\ntotal_steps = 256\n"),
    )
    .unwrap();
    ok(train(&[
        "--config",
        longer.to_str().unwrap(),
        "--resume",
        last.to_str().unwrap(),
    ]));
    let _ = std::fs::remove_dir_all(&root);
}

/// The target's own probe: a replanner run with its own `[env.replanner_forest]` and
/// `[evaluation]`, interrupted with Ctrl-C (SIGINT) and resumed with no `--config`, ends with
/// `best` and `last` byte-identical to the uninterrupted run's, and the same held-out scores.
#[test]
fn a_replanner_run_interrupted_with_ctrl_c_resumes_to_the_uninterrupted_run() {
    let root = scratch("sigint");
    let config = root.join("run.toml");
    // The learning rate anneals here: an interrupt does not change the total.
    std::fs::write(&config, CONFIG.replace("anneal_lr = false\n", "")).unwrap();
    let config = config.to_str().unwrap();
    let steps = "4096";
    let (whole, split) = (root.join("whole"), root.join("split"));
    ok(train(&[
        "--config",
        config,
        "--steps",
        steps,
        "--out",
        whole.to_str().unwrap(),
    ]));
    let mut child = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["replanner", "--config", config, "--steps", steps, "--out"])
        .arg(&split)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    while !split.join("evaluations.csv").exists()
        && started.elapsed() < std::time::Duration::from_secs(60)
    {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    let killed = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    assert_eq!(
        child.wait().unwrap().code(),
        Some(130),
        "the run ended before the interrupt"
    );
    let last = split.join("checkpoints/last");
    ok(train(&["--resume", last.to_str().unwrap()]));
    for file in [
        "last/policy.safetensors",
        "best/policy.safetensors",
        "best/policy.json",
    ] {
        assert!(
            read(&whole.join("checkpoints").join(file))
                == read(&split.join("checkpoints").join(file)),
            "{file} differs"
        );
    }
    assert_eq!(scores(&whole), scores(&split));
    let _ = std::fs::remove_dir_all(&root);
}
