//! Every size is bounded (docs/cli.md, "Bad input"): values past the documented maxima, up to
//! 1e15, through a config file or a flag, are refused naming the field, before any work. 10,000
//! cases in process, and 200 as whole `train` and `eval` processes under a memory limit, each of
//! which must exit with 2 (a process still running after 20 s counts as hung).

use knotfly_agents::config::{
    MAX_ENVS, MAX_HIDDEN_LAYERS, MAX_HIDDEN_WIDTH, MAX_ROLLOUT_STEPS, MAX_TOTAL_STEPS,
    MAX_UPDATE_EPOCHS,
};
use knotfly_envs::forest::MAX_SIDE_M;
use knotfly_envs::seeding::mix;
use knotfly_training::config::{MAX_EPISODES, TrainConfig};
use knotfly_training::replanner::ReplannerTask;
use knotfly_training::sanity::SanityTask;
use knotfly_training::task::{Task, TrainRun, WorldPreset};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A value in (max, 1e15], log-uniform, from the stream `h`.
fn beyond(max: f64, h: &mut u64) -> f64 {
    *h = mix(*h);
    let t = (*h >> 11) as f64 / (1u64 << 53) as f64;
    let (lo, hi) = ((max + 1.0).ln(), 1e15f64.ln());
    (lo + t * (hi - lo)).exp().max(max + 1.0).floor()
}

/// One bad case: the TOML text, the field the error must name and the task it trains.
fn case(h: &mut u64) -> (String, &'static str, &'static str) {
    *h = mix(*h);
    let pick = *h % 9;
    let big = |max: u64, h: &mut u64| beyond(max as f64, h) as u64;
    match pick {
        0 => (
            format!("[ppo]\nnum_envs = {}\n", big(MAX_ENVS as u64, h)),
            "num_envs",
            "pendulum",
        ),
        1 => (
            format!("[ppo]\nnum_steps = {}\n", big(MAX_ROLLOUT_STEPS as u64, h)),
            "num_steps",
            "pendulum",
        ),
        2 => (
            format!(
                "[ppo]\nupdate_epochs = {}\n",
                big(MAX_UPDATE_EPOCHS as u64, h)
            ),
            "update_epochs",
            "cartpole",
        ),
        3 => (
            format!("[ppo]\ntotal_steps = {}\n", big(MAX_TOTAL_STEPS, h)),
            "total_steps",
            "pendulum",
        ),
        4 => (
            format!(
                "[ppo]\nhidden = [{}, 64]\n",
                big(MAX_HIDDEN_WIDTH as u64, h)
            ),
            "hidden",
            "cartpole",
        ),
        5 => {
            let layers = MAX_HIDDEN_LAYERS + 1 + (*h as usize >> 20) % 64;
            let widths = vec!["8"; layers].join(", ");
            (
                format!("[ppo]\nhidden = [{widths}]\n"),
                "hidden",
                "pendulum",
            )
        }
        6 => (
            format!("[evaluation]\nepisodes = {}\n", big(MAX_EPISODES, h)),
            "evaluation.episodes",
            "pendulum",
        ),
        7 => (
            format!("[evaluation]\nevery_steps = {}\n", big(MAX_TOTAL_STEPS, h)),
            "evaluation.every_steps",
            "cartpole",
        ),
        _ => (
            format!(
                "[env.replanner_forest]\nside = {:e}\n",
                beyond(MAX_SIDE_M, h)
            ),
            "forest.side",
            "replanner",
        ),
    }
}

/// The in-process checks a `train` run of `task` makes before any work, on `text`: the error, if
/// any.
fn refusal<T: Task>(task: &T, text: &str) -> Option<String> {
    let preset = T::Preset::all()[0];
    let defaults = task.defaults(preset);
    let config = match TrainConfig::from_toml(&defaults, text) {
        Ok(config) => config,
        Err(e) => return Some(e),
    };
    if let Err(e) = knotfly_training::train_flow::validate(&config) {
        return Some(e.to_string());
    }
    let run = TrainRun {
        preset,
        config,
        out: "never-written".into(),
        resume: None,
        init: None,
        device: knotfly_agents::ComputeDevice::Cpu,
        interrupt: None,
    };
    task.check(&run).err().map(|e| e.to_string())
}

/// [`refusal`] for the task named `name`.
fn refusal_of(name: &str, text: &str) -> Option<String> {
    match name {
        "pendulum" => refusal(&SanityTask::Pendulum, text),
        "cartpole" => refusal(&SanityTask::CartPole, text),
        "replanner" => refusal(&ReplannerTask, text),
        other => panic!("no case trains {other}"),
    }
}

#[test]
fn ten_thousand_oversized_configs_are_refused_by_name() {
    let mut h = 11;
    for i in 0..10_000 {
        let (text, field, task) = case(&mut h);
        let Some(error) = refusal_of(task, &text) else {
            panic!("case {i} accepted: {text}");
        };
        assert!(error.contains(field), "case {i}: {text}: {error}");
    }
}

/// Runs `bin args` under a 4 GiB address-space limit; its exit code, or `None` if it was still
/// running after 20 s (then killed).
fn exit_code(bin: &str, args: &[String]) -> Option<i32> {
    let mut child = Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 4194304; exec \"$0\" \"$@\"")
        .arg(bin)
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let started = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status.code();
        }
        if started.elapsed() > Duration::from_secs(20) {
            let _ = child.kill();
            let _ = child.wait();
            return None;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn two_hundred_oversized_runs_exit_with_2() {
    let dir = std::env::temp_dir().join(format!("knotfly-bounds-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut h = 23;
    for i in 0..200 {
        let (args, bin) = if i % 4 == 3 {
            // An eval flag: --episodes past its maximum.
            h = mix(h);
            let task = ["replanner", "tracker", "pendulum", "cartpole"][(h % 4) as usize];
            let mut args = vec![task.to_string()];
            if matches!(task, "pendulum" | "cartpole") {
                args.extend(["--checkpoint".into(), "/nonexistent".into()]);
            }
            let episodes = beyond(MAX_EPISODES as f64, &mut h) as u64;
            args.extend(["--episodes".into(), episodes.to_string()]);
            (args, env!("CARGO_BIN_EXE_eval"))
        } else {
            let (text, _, task) = case(&mut h);
            let config = dir.join(format!("case-{i}.toml"));
            std::fs::write(&config, &text).unwrap();
            let args = vec![
                task.to_string(),
                "--config".into(),
                config.to_string_lossy().into_owned(),
                "--out".into(),
                dir.join(format!("run-{i}")).to_string_lossy().into_owned(),
            ];
            (args, env!("CARGO_BIN_EXE_train"))
        };
        assert_eq!(exit_code(bin, &args), Some(2), "{bin} {args:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
