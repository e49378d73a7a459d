//! Exact resume: "train 2N steps" and "train N, stop, resume to 2N" give bit-identical
//! checkpoints (weights, statistics and trainer state), also when N falls in the middle of the
//! environments' episodes. `optimizer.bpk` is not compared byte for byte — Burn writes its
//! parameter states in hash-map order — but the weights after N further Adam steps can only be
//! bit-identical if the restored moments and step counts are; likewise for a categorical policy
//! (CartPole). A resumed residual tracker keeps the
//! base controller its checkpoint names, whatever the resuming config says.

use knotfly_training::config::EvaluationConfig;
use knotfly_training::replanner::ReplannerTask;
use knotfly_training::sanity::SanityTask;
use knotfly_training::task::{RunOf, Task, TrainRun, WorldPreset};
use knotfly_training::tracker::TrackerTask;
use knotfly_training::trainer::{Callbacks, Flow};
use std::path::{Path, PathBuf};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("knotfly-resume-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// A short run of `task`: `num_envs` environments × 64 steps, `num_envs` minibatches, `epochs`
/// epochs, evaluated every `every` steps and ending at the second evaluation.
fn short_run<T: Task>(
    task: &T,
    out: PathBuf,
    num_envs: usize,
    epochs: usize,
    every: u64,
) -> RunOf<T> {
    let preset = T::Preset::all()[0];
    let mut config = task.defaults(preset);
    config.ppo.num_envs = num_envs;
    config.ppo.num_steps = 64;
    config.ppo.num_minibatches = num_envs;
    config.ppo.update_epochs = epochs;
    config.ppo.total_steps = 2 * every;
    config.evaluation = EvaluationConfig {
        every_steps: every,
        episodes: num_envs as u64,
        seed: 7,
    };
    TrainRun {
        preset,
        config,
        out,
        resume: None,
        init: None,
        device: knotfly_agents::ComputeDevice::Cpu,
        interrupt: None,
    }
}

const PENDULUM: SanityTask = SanityTask::Pendulum;

fn small_run(out: PathBuf) -> RunOf<SanityTask> {
    short_run(&PENDULUM, out, 4, 2, 1280)
}

/// Stops a run once it has trained `.0` steps, as an interrupt there would.
struct StopAt(u64);

impl Callbacks for StopAt {
    fn after_update(&mut self, update: &knotfly_agents::UpdateReport) -> Flow {
        if update.global_step >= self.0 {
            Flow::Stop
        } else {
            Flow::Continue
        }
    }
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    ["policy.safetensors", "policy.json", "trainer.json"]
        .iter()
        .map(|f| (f.to_string(), std::fs::read(dir.join(f)).unwrap()))
        .collect()
}

/// "Train 2N steps" and "train N, stop, resume to 2N" (`make` builds the 2N-step run) write
/// the same `checkpoints/last`.
fn assert_resume_is_exact<T: Task>(
    task: &T,
    name: &str,
    make: impl Fn(PathBuf) -> RunOf<T> + Send + Sync,
    n: u64,
) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    pool.install(|| {
        let straight = scratch(&format!("{name}-straight"));
        task.train(&make(straight.clone()), &mut ()).unwrap();

        let split = scratch(&format!("{name}-split"));
        let summary = task.train(&make(split.clone()), &mut StopAt(n)).unwrap();
        assert_eq!(summary.steps, n);
        assert!(summary.stopped && !summary.interrupted);
        let mut second = make(split.clone());
        second.resume = Some(split.join("checkpoints/last"));
        let summary = task.train(&second, &mut ()).unwrap();
        assert_eq!(summary.steps, 2 * n);
        // The summary's rate is this process's: the resumed part's steps over its own seconds.
        assert_eq!(summary.steps_this_run, n);
        assert!(summary.rollout_seconds + summary.update_seconds <= summary.seconds);
        assert_eq!(
            summary.steps_per_second(),
            n as f64 / summary.seconds.max(1e-9)
        );

        let a = files(&straight.join("checkpoints/last"));
        let b = files(&split.join("checkpoints/last"));
        for ((name, x), (_, y)) in a.iter().zip(&b) {
            if name == "trainer.json" {
                // The loop's wall-clock timings differ; everything else must not.
                let strip = |bytes: &[u8]| {
                    let mut v: serde_json::Value = serde_json::from_slice(bytes).unwrap();
                    v["run"]["rollout_seconds"] = 0.into();
                    v["run"]["update_seconds"] = 0.into();
                    // They cover the timings and `optimizer.bpk`.
                    v["checksums"] = serde_json::Value::Null;
                    v
                };
                assert_eq!(strip(x), strip(y), "{name} differs");
            } else {
                assert!(x == y, "{name} differs after resume");
            }
        }
        let _ = std::fs::remove_dir_all(&straight);
        let _ = std::fs::remove_dir_all(&split);
    });
}

/// Stopped between two evaluations (at 1024 of 2560 steps, evaluated every 1280) and resumed,
/// a run evaluates on the same steps as the uninterrupted one: the same `best` and `last`, and
/// the same rows of `evaluations.csv` but for the timing columns.
#[test]
fn a_run_stopped_between_evaluations_keeps_their_schedule() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    pool.install(|| {
        let straight = scratch("schedule-straight");
        PENDULUM
            .train(&small_run(straight.clone()), &mut ())
            .unwrap();
        let split = scratch("schedule-split");
        let summary = PENDULUM
            .train(&small_run(split.clone()), &mut StopAt(1024))
            .unwrap();
        assert_eq!(summary.steps, 1024);
        let mut second = small_run(split.clone());
        second.resume = Some(split.join("checkpoints/last"));
        PENDULUM.train(&second, &mut ()).unwrap();
        for dir in ["checkpoints/last", "checkpoints/best"] {
            let (a, b) = (files(&straight.join(dir)), files(&split.join(dir)));
            for ((name, x), (_, y)) in a.iter().zip(&b) {
                if name != "trainer.json" {
                    assert!(x == y, "{dir}/{name} differs after resume");
                }
            }
        }
        // steps, seconds, score, training_seconds: the steps and the score.
        let rows = |dir: &Path| -> Vec<String> {
            std::fs::read_to_string(dir.join("evaluations.csv"))
                .unwrap()
                .lines()
                .map(|l| {
                    let f: Vec<&str> = l.split(',').collect();
                    format!("{},{}", f[0], f[2])
                })
                .collect()
        };
        assert_eq!(rows(&straight), rows(&split));
        let _ = std::fs::remove_dir_all(&straight);
        let _ = std::fs::remove_dir_all(&split);
    });
}

#[test]
fn stop_and_resume_equals_one_run() {
    assert_resume_is_exact(&PENDULUM, "pendulum", small_run, 1280);
}

/// The same for a categorical policy (CartPole's episodes end and restart within each half).
#[test]
fn a_categorical_run_resumes_exactly() {
    let cartpole = SanityTask::CartPole;
    let make = |out| short_run(&cartpole, out, 4, 2, 1280);
    assert_resume_is_exact(&cartpole, "cartpole", make, 1280);
}

/// A short residual tracker run on base controller `base`.
fn small_tracker_run(out: PathBuf, base: &str) -> RunOf<TrackerTask> {
    let mut run = short_run(&TrackerTask, out, 2, 1, 128);
    run.config.env.tracker_residual_base = base.into();
    run
}

#[test]
fn a_resumed_tracker_keeps_its_residual_base() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    pool.install(|| {
        let straight = scratch("tracker-straight");
        TrackerTask
            .train(&small_tracker_run(straight.clone(), "lqr"), &mut ())
            .unwrap();
        let split = scratch("tracker-split");
        let first = small_tracker_run(split.clone(), "lqr");
        TrackerTask.train(&first, &mut StopAt(128)).unwrap();
        // Resumed with the default base in its config (lqr-attitude): the checkpoint's wins.
        let mut second = small_tracker_run(split.clone(), "lqr-attitude");
        second.resume = Some(split.join("checkpoints/last"));
        TrackerTask.train(&second, &mut ()).unwrap();
        let weights = |dir: &Path| std::fs::read(dir.join("checkpoints/last/policy.safetensors"));
        assert!(weights(&straight).unwrap() == weights(&split).unwrap());
        let _ = std::fs::remove_dir_all(&straight);
        let _ = std::fs::remove_dir_all(&split);
    });
}

#[test]
fn resuming_a_checkpoint_of_another_task_is_a_typed_error() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    pool.install(|| {
        let out = scratch("wrong-task");
        let mut run = small_run(out.clone());
        run.config.ppo.total_steps = 256;
        PENDULUM.train(&run, &mut ()).unwrap();
        let mut resumed = short_run(&ReplannerTask, out.clone(), 4, 2, 1280);
        resumed.resume = Some(out.join("checkpoints/last"));
        let err = ReplannerTask
            .train(&resumed, &mut ())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("pendulum") && err.contains("policy.json"),
            "{err}"
        );
        let _ = std::fs::remove_dir_all(&out);
    });
}
