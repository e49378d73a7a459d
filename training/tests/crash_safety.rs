//! Crash safety of `train` (docs/training.md, "A training run"): a run killed with SIGKILL at any moment
//! leaves its last completed checkpoint loadable, and `train --resume` continues from it.
//!
//! The runs are tiny (2 pendulum environments × 32 steps per update, one epoch) and evaluate —
//! and so write `checkpoints/last` — after every update (`evaluation.every_steps` = the batch
//! of 64 steps), so most of a run's time is spent writing checkpoints and the kills land in
//! every phase: start-up, the first write, later writes, rollouts and updates. After each kill,
//! `checkpoints/last` (once it has ever existed) must load as a policy and as a trainer state,
//! and a resumed run must finish, writing over whatever temporaries the killed one left.
//! `std::process::Child::kill` sends SIGKILL on Unix.

use knotfly_agents::Policy;
use knotfly_agents::resume::TrainerState;
use knotfly_policies::Checkpoint;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const CONFIG: &str = "\
[ppo]
num_envs = 2
num_steps = 32
num_minibatches = 2
update_epochs = 1
[evaluation]
every_steps = 64
episodes = 1
";
const BATCH: u64 = 64;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("knotfly-crash-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn train(args: &[&str], out: &Path) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_train"));
    cmd.args(args)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    cmd
}

/// When to kill a run.
#[derive(Debug, Clone, Copy)]
enum Moment {
    /// This long after starting the process.
    AfterStart(u64),
    /// This long after `checkpoints/last` first exists.
    AfterFirstCheckpoint(u64),
}

fn wait_for(path: &Path, child: &mut Child) {
    let started = Instant::now();
    while !path.exists() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "train exited before writing {}",
            path.display()
        );
        assert!(started.elapsed() < Duration::from_secs(60), "no checkpoint");
        std::thread::sleep(Duration::from_micros(500));
    }
}

fn kill_at(mut child: Child, moment: Moment, last: &Path) {
    match moment {
        Moment::AfterStart(ms) => std::thread::sleep(Duration::from_millis(ms)),
        Moment::AfterFirstCheckpoint(ms) => {
            wait_for(last, &mut child);
            std::thread::sleep(Duration::from_millis(ms));
        }
    }
    if let Some(status) = child.try_wait().unwrap() {
        let mut stderr = String::new();
        if let Some(mut pipe) = child.stderr.take() {
            let _ = std::io::Read::read_to_string(&mut pipe, &mut stderr);
        }
        panic!("train ended ({status}) before the kill: {stderr}");
    }
    child.kill().unwrap(); // SIGKILL
    let status = child.wait().unwrap();
    assert_eq!(status.code(), None, "killed by a signal, not exited");
}

/// The temporaries in `checkpoints/` (anything but `last` and `best`).
fn leftovers(checkpoints: &Path) -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(checkpoints) else {
        return Vec::new();
    };
    let mut names: Vec<String> = entries
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != "last" && n != "best")
        .collect();
    names.sort();
    names
}

/// Loads `dir` every way `train` and `eval` do; returns its step count.
fn check_loadable(dir: &Path, context: &str) -> u64 {
    let checkpoint = Checkpoint::load(dir)
        .unwrap_or_else(|e| panic!("{context}: {} does not load: {e}", dir.display()));
    Policy::load(dir, "pendulum").unwrap_or_else(|e| panic!("{context}: policy: {e}"));
    let state = TrainerState::load(dir).unwrap_or_else(|e| panic!("{context}: trainer: {e}"));
    assert_eq!(state.global_step, checkpoint.meta.steps, "{context}");
    assert!(checkpoint.meta.steps > 0, "{context}");
    assert_eq!(checkpoint.meta.steps % BATCH, 0, "{context}");
    checkpoint.meta.steps
}

#[test]
fn sigkill_at_any_moment_leaves_a_resumable_checkpoint() {
    let root = scratch("runs");
    let config = root.join("tiny.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let config = config.to_string_lossy().into_owned();
    let moments = [
        Moment::AfterStart(0),
        Moment::AfterStart(40),
        Moment::AfterFirstCheckpoint(0),
        Moment::AfterFirstCheckpoint(1),
        Moment::AfterFirstCheckpoint(3),
        Moment::AfterFirstCheckpoint(7),
        Moment::AfterFirstCheckpoint(13),
        Moment::AfterFirstCheckpoint(29),
        Moment::AfterFirstCheckpoint(61),
        Moment::AfterFirstCheckpoint(150),
    ];
    let (mut with_leftovers, mut resumed) = (0, 0);
    for (i, &moment) in moments.iter().enumerate() {
        let context = format!("kill {i} ({moment:?})");
        let out = root.join(format!("run-{i}"));
        let checkpoints = out.join("checkpoints");
        let last = checkpoints.join("last");
        let child = train(
            &["pendulum", "--steps", "100000000", "--config", &config],
            &out,
        )
        .spawn()
        .unwrap();
        kill_at(child, moment, &last);
        if !last.exists() {
            assert!(
                matches!(moment, Moment::AfterStart(_)),
                "{context}: checkpoints/last existed and is gone"
            );
            continue;
        }
        let steps = check_loadable(&last, &context);
        if !leftovers(&checkpoints).is_empty() {
            with_leftovers += 1;
        }
        // The killed run continues: a resumed run killed in turn, then one run to the end.
        let last_arg = last.to_str().unwrap();
        let child = train(
            &["pendulum", "--steps", "100000000", "--resume", last_arg],
            &out,
        )
        .spawn()
        .unwrap();
        kill_at(child, Moment::AfterStart(50 + 20 * i as u64), &last);
        let steps = check_loadable(&last, &format!("{context}, resumed and killed")).max(steps);
        let target = steps + 2 * BATCH;
        let done = train(
            &[
                "pendulum",
                "--steps",
                &target.to_string(),
                "--resume",
                last_arg,
            ],
            &out,
        )
        .output()
        .unwrap();
        assert!(
            done.status.success(),
            "{context}: resume failed: {}",
            String::from_utf8_lossy(&done.stderr)
        );
        // The killed run's lock ended with it; the resumed run takes it over and says so.
        assert!(
            String::from_utf8_lossy(&done.stderr).contains("took over the lock"),
            "{context}: {}",
            String::from_utf8_lossy(&done.stderr)
        );
        assert_eq!(check_loadable(&last, &context), target, "{context}");
        assert_eq!(leftovers(&checkpoints), Vec::<String>::new(), "{context}");
        check_loadable(&checkpoints.join("best"), &context);
        resumed += 1;
    }
    assert!(
        resumed >= moments.len() - 2,
        "too few runs had a checkpoint"
    );
    eprintln!(
        "{resumed} killed runs resumed; {with_leftovers} kills left temporaries in checkpoints/"
    );
    let _ = std::fs::remove_dir_all(&root);
}
