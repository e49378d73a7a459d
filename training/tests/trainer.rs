//! The generic loop on a task of the caller's own (Pendulum under another name, scored by the
//! fast path): callbacks see every update and evaluation and can stop the run where a resume
//! picks it up, and the loop gives the same checkpoint from outside any rayon pool (it installs
//! its own) as inside a one-thread pool.

use knotfly_agents::{PpoConfig, UpdateReport};
use knotfly_envs::{Env, Pendulum};
use knotfly_policies::{Checkpoint, FastPolicy, PolicyRole};
use knotfly_training::config::EvaluationConfig;
use knotfly_training::trainer::{
    Callbacks, Evaluation, Flow, RunOptions, TrainError, TrainTask, train_task,
};
use std::path::{Path, PathBuf};

/// A task the workspace does not define: Pendulum as `swing-up`, scored by the mean return of
/// fast-path episodes.
struct SwingUp;

impl TrainTask for SwingUp {
    type Env = Pendulum;

    fn name(&self) -> &str {
        "swing-up"
    }

    fn make_env(&self) -> Result<Pendulum, TrainError> {
        Ok(Pendulum::new(0))
    }

    fn score(&self, checkpoint: &Checkpoint, episodes: u64, seed: u64) -> Result<f64, TrainError> {
        let mut policy = FastPolicy::new(checkpoint);
        let mut total = 0.0;
        for i in 0..episodes {
            let mut env = Pendulum::new(0);
            let mut obs = [0.0f32; 3];
            let mut action = [0.0f32; 1];
            env.reset(Some(seed + i), &mut obs)?;
            loop {
                policy
                    .act_into(&obs, &mut action)
                    .map_err(|e| TrainError::Evaluation(e.to_string()))?;
                let step = env.step(&action, &mut obs)?;
                total += step.reward;
                if step.truncated || step.terminated {
                    break;
                }
            }
        }
        Ok(total / episodes as f64)
    }
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("knotfly-trainer-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// 4 environments × 64 steps per update, evaluated every 512 steps on 2 episodes, 2048 in all.
fn options(out: PathBuf) -> RunOptions {
    let ppo = PpoConfig {
        total_steps: 2048,
        num_envs: 4,
        num_steps: 64,
        num_minibatches: 4,
        update_epochs: 2,
        ..PpoConfig::default()
    };
    RunOptions {
        evaluation: EvaluationConfig {
            every_steps: 512,
            episodes: 2,
            seed: 7,
        },
        ..RunOptions::new(ppo, out)
    }
}

/// Records what it is called with; stops at the `stop_at`-th evaluation.
#[derive(Default)]
struct Recorder {
    updates: Vec<u64>,
    evaluations: Vec<Evaluation>,
    stop_at: Option<usize>,
}

impl Callbacks for Recorder {
    fn after_update(&mut self, update: &UpdateReport) -> Flow {
        self.updates.push(update.global_step);
        Flow::Continue
    }

    fn after_evaluation(&mut self, evaluation: &Evaluation) -> Flow {
        self.evaluations.push(*evaluation);
        match self.stop_at {
            Some(n) if self.evaluations.len() >= n => Flow::Stop,
            _ => Flow::Continue,
        }
    }
}

fn weights(dir: &Path) -> Vec<u8> {
    std::fs::read(dir.join("policy.safetensors")).unwrap()
}

#[test]
fn callbacks_see_every_update_and_evaluation_and_a_stop_is_resumable() {
    let out = scratch("callbacks");
    let mut recorder = Recorder {
        stop_at: Some(2),
        ..Recorder::default()
    };
    let summary = train_task(&SwingUp, &options(out.clone()), &mut recorder).unwrap();
    assert!(summary.stopped && !summary.interrupted);
    assert_eq!(summary.steps, 1024);
    assert_eq!(recorder.updates, [256, 512, 768, 1024]);
    let steps: Vec<u64> = recorder.evaluations.iter().map(|e| e.step).collect();
    assert_eq!(steps, [512, 1024]);
    let best = recorder
        .evaluations
        .iter()
        .map(|e| e.score)
        .fold(f64::MIN, f64::max);
    assert_eq!(recorder.evaluations[1].best, best);
    assert_eq!(summary.best_score, best);
    assert!(recorder.evaluations[0].improved);

    // The checkpoint is the caller's task, with the default role, and the stop is resumable.
    let last = out.join("checkpoints/last");
    let checkpoint = Checkpoint::load_for_task(&last, "swing-up").unwrap();
    assert_eq!(
        (checkpoint.meta.steps, checkpoint.meta.role()),
        (1024, PolicyRole::Direct)
    );
    let curve = std::fs::read_to_string(out.join("evaluations.csv")).unwrap();
    assert_eq!(curve.lines().count(), 3, "{curve}");
    let resumed = RunOptions {
        resume: Some(last),
        ..options(out.clone())
    };
    let mut rest = Recorder::default();
    let summary = train_task(&SwingUp, &resumed, &mut rest).unwrap();
    assert_eq!((summary.steps, summary.stopped), (2048, false));
    assert_eq!(rest.updates, [1280, 1536, 1792, 2048]);

    // The same run without a stop ends with the same weights.
    let straight = scratch("straight");
    train_task(&SwingUp, &options(straight.clone()), &mut ()).unwrap();
    assert!(weights(&straight.join("checkpoints/last")) == weights(&out.join("checkpoints/last")));
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&straight);
}

#[test]
fn outside_a_pool_the_loop_installs_one_and_gives_the_same_run() {
    let outside = scratch("outside");
    assert!(rayon::current_thread_index().is_none());
    train_task(&SwingUp, &options(outside.clone()), &mut ()).unwrap();
    let inside = scratch("inside");
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    pool.install(|| train_task(&SwingUp, &options(inside.clone()), &mut ()))
        .unwrap();
    for dir in ["best", "last"] {
        let (a, b) = (
            outside.join("checkpoints").join(dir),
            inside.join("checkpoints").join(dir),
        );
        assert!(weights(&a) == weights(&b), "checkpoints/{dir} differ");
    }
    let _ = std::fs::remove_dir_all(&outside);
    let _ = std::fs::remove_dir_all(&inside);
}
