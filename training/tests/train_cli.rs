//! The `train` command line: bad input exits with code 2; Ctrl-C (SIGINT) finishes the current
//! update, writes a loadable `checkpoints/last`, and exits with 130; `--resume` continues it.

use std::process::Command;
use std::time::{Duration, Instant};

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("knotfly-train-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn bad_input_exits_with_2() {
    let bad_toml = scratch("bad.toml");
    std::fs::write(&bad_toml, "[ppo]\nlearning_rate = 0.1\nnot_a_field = 1\n").unwrap();
    let bad_toml = bad_toml.to_string_lossy().into_owned();
    let dropping = scratch("dropping.toml");
    std::fs::write(&dropping, "[ppo]\nnum_minibatches = 7\n").unwrap();
    let dropping = dropping.to_string_lossy().into_owned();
    let a_file = scratch("a-file");
    std::fs::write(&a_file, "not a directory").unwrap();
    let a_file = a_file.to_string_lossy().into_owned();
    for args in [
        vec!["flyer"],
        vec!["pendulum", "--steps", "0"],
        vec!["pendulum", "--envs", "0"],
        vec!["replanner", "--preset", "fast"],
        vec!["pendulum", "--config", "/nonexistent/config.toml"],
        vec!["pendulum", "--config", bad_toml.as_str()],
        vec!["pendulum", "--resume", "/nonexistent/checkpoint"],
        vec!["pendulum", "--config", dropping.as_str()],
        vec!["pendulum", "--out", a_file.as_str()],
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_train"))
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let out = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["pendulum", "--config", bad_toml.as_str()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("line 3") && stderr.contains("not_a_field"),
        "{stderr}"
    );
    for (args, says) in [
        (
            vec!["pendulum", "--config", dropping.as_str()],
            "7 does not divide the batch size 2048",
        ),
        (
            vec!["pendulum", "--out", a_file.as_str()],
            "it exists and is not a directory",
        ),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_train"))
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(says), "{args:?}: {stderr}");
    }
}

/// `--steps` below one update trains one whole update, and says so.
#[test]
fn the_steps_trained_are_the_steps_announced() {
    let out = scratch("one-step");
    let run = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["pendulum", "--steps", "1", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(run.status.success());
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        stdout.contains("for 2048 steps (1 asked, in whole updates of 2048)"),
        "{stdout}"
    );
    let last = knotfly_policies::Checkpoint::load(&out.join("checkpoints/last")).unwrap();
    assert_eq!(last.meta.steps, 2048);
    let _ = std::fs::remove_dir_all(&out);
}

/// `--device` takes `cpu`, `wgpu` or `cuda`; another name, or a GPU device whose cargo feature
/// this build lacks, exits with 2 before anything is written, the latter naming the feature.
#[test]
fn bad_devices_exit_with_2() {
    let out_dir = scratch("device");
    let mut cases = vec![("tpu", "unknown device `tpu`".to_string())];
    for (device, compiled) in [
        ("wgpu", cfg!(feature = "wgpu")),
        ("cuda", cfg!(feature = "cuda")),
    ] {
        if !compiled {
            cases.push((device, format!("needs the `{device}` feature")));
        }
    }
    for (device, message) in cases {
        let out = Command::new(env!("CARGO_BIN_EXE_train"))
            .args(["pendulum", "--steps", "1024", "--device", device, "--out"])
            .arg(&out_dir)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{device}: {stderr}");
        assert!(stderr.contains(&message), "{device}: {stderr}");
        assert!(!out_dir.exists(), "{device}: the run directory was created");
    }
}

#[test]
fn sigint_writes_a_checkpoint_and_exits_130() {
    let out = scratch("sigint");
    let mut child = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["pendulum", "--steps", "100000000", "--out"])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait until training is under way (the run directory exists), then interrupt.
    let started = Instant::now();
    while !out.join("evaluations.csv").exists() && started.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(500));
    let killed = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    let last = out.join("checkpoints/last");
    let checkpoint = knotfly_policies::Checkpoint::load(&last).unwrap();
    assert!(checkpoint.meta.steps > 0);
    // The interrupted run resumes (here: to a total just past where it stopped).
    let steps = (checkpoint.meta.steps + 2048).to_string();
    let resumed = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["pendulum", "--steps", steps.as_str(), "--resume"])
        .arg(&last)
        .output()
        .unwrap();
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    let after = knotfly_policies::Checkpoint::load(&last).unwrap();
    assert!(after.meta.steps > checkpoint.meta.steps);
    // A total the checkpoint has reached leaves nothing to train: refused, nothing written.
    let reached = after.meta.steps.to_string();
    let again = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["pendulum", "--steps", reached.as_str(), "--resume"])
        .arg(&last)
        .output()
        .unwrap();
    assert_eq!(again.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(
        stderr.contains(&format!("the run has trained {reached} steps already")),
        "{stderr}"
    );
    assert_eq!(knotfly_policies::Checkpoint::load(&last).unwrap(), after);
    let _ = std::fs::remove_dir_all(&out);
}

/// One run owns its `--out`: a second run there is refused while the first trains (naming its
/// process), and the first finishes untouched; a finished run's directory is refused to a new
/// run, and `--overwrite` moves it aside instead of losing it.
#[test]
fn one_run_owns_its_directory() {
    let out = scratch("owned");
    let mut first = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["pendulum", "--steps", "40960", "--out"])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let lock = out.join("run.lock");
    let pid = first.id().to_string();
    let started = Instant::now();
    while std::fs::read_to_string(&lock).unwrap_or_default() != pid {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "no lock written"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let second = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["pendulum", "--steps", "2048", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(second.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(
        stderr.contains(&format!("in use by another run (process {pid})")),
        "{stderr}"
    );
    assert!(first.wait().unwrap().success());
    let last = knotfly_policies::Checkpoint::load(&out.join("checkpoints/last")).unwrap();
    assert_eq!(last.meta.steps, 40960);
    let log = std::fs::read_to_string(out.join("evaluations.csv")).unwrap();
    let headers = log.lines().filter(|l| l.starts_with("steps")).count();
    assert_eq!(headers, 1, "one run's log: {log}");
    // Finished: the lock is free and empty, and a new run there is refused.
    assert_eq!(std::fs::read_to_string(&lock).unwrap(), "");
    let again = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["pendulum", "--steps", "2048", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("already holds a run"));
    let overwritten = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["pendulum", "--steps", "2048", "--overwrite", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(overwritten.status.success());
    let aside = out.with_file_name(format!(
        "{}.previous-1",
        out.file_name().unwrap().to_string_lossy()
    ));
    let kept = knotfly_policies::Checkpoint::load(&aside.join("checkpoints/last")).unwrap();
    assert_eq!(kept, last, "the overwritten run is moved aside whole");
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&aside);
}
