//! PPO on any [`Env`]: the training loop every task runs, the built-in ones (each task's
//! [`crate::task::Task::train`]) and the user's own (docs/training.md, "Train PPO on your
//! environment"). It knows no task.
//!
//! A task says three things ([`TrainTask`]): how to make one environment, how to score a
//! checkpoint on held-out episodes, and how its policy's action is used ([`PolicyRole`]). The
//! loop gives it everything `train` gives the built-in tasks: a held-out evaluation every
//! `evaluation.every_steps`, `checkpoints/best` (the best score so far) and `checkpoints/last`,
//! exact resume from either, TensorBoard and `evaluations.csv`, the progress bar, Ctrl-C (an
//! interrupt flag), and the NaN guards of [`Ppo::update`]. [`Callbacks`] run after each update
//! and after each evaluation, and may stop the run.
//!
//! Every Burn operation is handed to rayon, and from outside a rayon pool each small op blocks
//! its caller (about 8× slower); [`train_task`] therefore runs inside the current pool, or
//! installs one of the default size when called from outside any. Results do not depend on the
//! pool's size.

use crate::config::EvaluationConfig;
use crate::logging::RunLog;
use knotfly_agents::resume::{TRAINER_FILE, TrainerState};
use knotfly_agents::{ComputeDevice, Ppo, PpoConfig, PpoError, UpdateReport};
use knotfly_envs::Env;
use knotfly_policies::{Checkpoint, CheckpointError, PolicyRole};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// What the training loop needs to know of a task.
pub trait TrainTask {
    /// The environment PPO collects experience in.
    type Env: Env;

    /// The task's name, written into every checkpoint (`policy.json`'s `task`). A resumed run
    /// must name the same task.
    fn name(&self) -> &str;

    /// The world preset, written into every checkpoint, where the task has presets.
    fn preset(&self) -> Option<&str> {
        None
    }

    /// One fresh environment; the loop makes `num_envs` of them and resets each with its own
    /// seed drawn from the run's seed, so the environment's own seed here does not matter.
    fn make_env(&self) -> Result<Self::Env, TrainError>;

    /// Scores `checkpoint` on `episodes` held-out episodes drawn from `seed`: higher is better.
    /// `checkpoints/best` keeps the checkpoint that scored highest.
    fn score(&self, checkpoint: &Checkpoint, episodes: u64, seed: u64) -> Result<f64, TrainError>;

    /// The score's name in the progress line and in TensorBoard (`eval/<name>`).
    fn score_name(&self) -> &str {
        "score"
    }

    /// How the policy's action is used, written into every checkpoint. A resumed run keeps the
    /// role of the checkpoint it resumes.
    fn role(&self) -> PolicyRole {
        PolicyRole::Direct
    }

    /// The replanner decision the policy acts in, written into every checkpoint (`None`: the
    /// task has no decisions, or the knot decision).
    fn decision(&self) -> Option<&str> {
        None
    }
}

/// How and where a run trains: everything but the task.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub ppo: PpoConfig,
    pub evaluation: EvaluationConfig,
    /// The run directory (TensorBoard files, `evaluations.csv`, `checkpoints/`).
    pub out: PathBuf,
    /// Continue the run saved in this checkpoint directory instead of starting afresh; `ppo`
    /// then only gives the total steps (the rest is the saved configuration).
    pub resume: Option<PathBuf>,
    /// Where Burn trains (CPU unless a GPU feature is built and asked for).
    pub device: ComputeDevice,
    /// Start a fresh run from this policy's actor and observation statistics (a fresh critic,
    /// log σ and Adam: [`Ppo::warm_start`]); the policy is scored before the first update, so
    /// `checkpoints/best` is never worse than it. Ignored by a resume.
    pub warm_start: Option<Checkpoint>,
    /// Set from outside (a Ctrl-C handler) to stop after the current update, writing
    /// `checkpoints/last` first.
    pub interrupt: Option<Arc<AtomicBool>>,
    /// The whole training configuration as the caller resolved it (for `train`: PPO,
    /// evaluation and env options), saved in every checkpoint's run state (`trainer.json` →
    /// `run.config`) so that a resume rebuilds it; `Null` when the caller has none.
    pub config: serde_json::Value,
}

impl RunOptions {
    /// A fresh CPU run of `ppo` into `out`, evaluated as [`EvaluationConfig::default`] says.
    pub fn new(ppo: PpoConfig, out: impl Into<PathBuf>) -> Self {
        Self {
            ppo,
            evaluation: EvaluationConfig::default(),
            out: out.into(),
            resume: None,
            device: ComputeDevice::Cpu,
            warm_start: None,
            interrupt: None,
            config: serde_json::Value::Null,
        }
    }
}

/// Whether a run goes on after a callback.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Continue,
    /// Stop: after an update, the run first evaluates and writes `checkpoints/last` there (a
    /// later resume continues it); after an evaluation, its checkpoints are already written.
    Stop,
}

pub use crate::logging::Evaluation;

/// What a run calls back. Both default to [`Flow::Continue`]; `()` is the run without
/// callbacks.
pub trait Callbacks {
    /// After each PPO update: its losses, episode returns and timings.
    fn after_update(&mut self, _update: &UpdateReport) -> Flow {
        Flow::Continue
    }

    /// After each held-out evaluation, once `checkpoints/last` (and `best`) are written.
    fn after_evaluation(&mut self, _evaluation: &Evaluation) -> Flow {
        Flow::Continue
    }
}

impl Callbacks for () {}

/// What a finished run reports.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainSummary {
    /// The run's global step at the end (a resumed run counts the steps before it too).
    pub steps: u64,
    /// The steps this process trained (after a resume: those after the resumed checkpoint).
    pub steps_this_run: u64,
    /// This process's wall time, evaluations included.
    pub seconds: f64,
    pub best_score: f64,
    pub last_score: f64,
    /// Seconds this process spent collecting rollouts and in PPO updates.
    pub rollout_seconds: f64,
    pub update_seconds: f64,
    pub checkpoints: PathBuf,
    /// The run stopped early on an interrupt (its `last` checkpoint is where it stopped).
    pub interrupted: bool,
    /// A callback stopped the run early (its `last` checkpoint is where it stopped).
    pub stopped: bool,
}

impl TrainSummary {
    /// This process's steps per wall second (a resumed run's earlier steps took other seconds).
    pub fn steps_per_second(&self) -> f64 {
        self.steps_this_run as f64 / self.seconds.max(1e-9)
    }
}

/// Why a run stopped.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Ppo(#[from] PpoError),
    #[error("checkpoint: {0}")]
    Checkpoint(#[from] CheckpointError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("evaluation failed: {0}")]
    Evaluation(String),
    #[error("{0}")]
    Device(#[from] knotfly_agents::DeviceError),
    #[error("environment: {0}")]
    Env(#[from] knotfly_envs::EnvError),
    /// The task's own error (its world, its base controller, …), as its source.
    #[error("{0}")]
    Task(#[source] Box<dyn std::error::Error + Send + Sync>),
    #[error("cannot start the thread pool: {0}")]
    Pool(#[from] rayon::ThreadPoolBuildError),
    #[error(
        "{}: the run has trained {trained} steps already; give --steps above {trained} to train more",
        checkpoint.display()
    )]
    NothingToTrain { checkpoint: PathBuf, trained: u64 },
}

/// The training loop's own state, saved in every checkpoint for a resume.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
struct LoopState {
    best: Option<f64>,
    next_eval: u64,
    rollout_seconds: f64,
    update_seconds: f64,
}

/// The run state a checkpoint saves: the loop's state and the training configuration.
fn run_state(state: &LoopState, config: &serde_json::Value) -> serde_json::Value {
    let mut saved = serde_json::to_value(state).unwrap_or_default();
    if let Some(fields) = saved.as_object_mut() {
        fields.insert("config".into(), config.clone());
    }
    saved
}

/// The held-out evaluation of a run: scores the learner's policy and writes `checkpoints/best`
/// (when the score is the best so far) and `checkpoints/last`.
struct HeldOut<'a, T: TrainTask> {
    task: &'a T,
    options: &'a RunOptions,
    role: PolicyRole,
    checkpoints: PathBuf,
    started: Instant,
}

impl<T: TrainTask> HeldOut<'_, T> {
    /// The learner's policy as a checkpoint of the task, with its role and decision.
    fn checkpoint(&self, ppo: &Ppo<T::Env>) -> Checkpoint {
        let checkpoint = ppo.checkpoint(self.task.name(), self.task.preset());
        let mut meta = checkpoint.meta.with_role(self.role.clone());
        meta.decision = self.task.decision().map(str::to_string);
        Checkpoint { meta, ..checkpoint }
    }

    fn evaluate(
        &self,
        ppo: &Ppo<T::Env>,
        state: &mut LoopState,
        log: &mut RunLog,
    ) -> Result<Evaluation, TrainError> {
        let checkpoint = self.checkpoint(ppo);
        let eval = &self.options.evaluation;
        let score = self.task.score(&checkpoint, eval.episodes, eval.seed)?;
        let improved = state.best.is_none_or(|b| score >= b);
        if improved {
            state.best = Some(score);
        }
        let saved = run_state(state, &self.options.config);
        // `best` before `last`: the loop state in `last` must never claim a best score whose
        // checkpoint was not written (a kill between the two saves). Killed after `best`,
        // the resumed run repeats this update exactly, scores the same, and writes both.
        if improved {
            ppo.save(&self.checkpoints.join("best"), &checkpoint, saved.clone())?;
        }
        ppo.save(&self.checkpoints.join("last"), &checkpoint, saved)?;
        let evaluation = Evaluation {
            step: ppo.global_step(),
            seconds: self.started.elapsed().as_secs_f64(),
            training_seconds: state.rollout_seconds + state.update_seconds,
            score,
            best: state.best.unwrap_or(score),
            improved,
        };
        log.evaluation(&evaluation, self.task.score_name())
            .map_err(|source| TrainError::Io {
                path: log.curve_path().to_path_buf(),
                source,
            })?;
        Ok(evaluation)
    }
}

/// Trains `task` as `options` say, calling `callbacks` after each update and evaluation.
///
/// Runs inside the current rayon pool, or in a new one of the default size (`RAYON_NUM_THREADS`,
/// else one thread per core) when called from outside any.
pub fn train_task<T, C>(
    task: &T,
    options: &RunOptions,
    callbacks: &mut C,
) -> Result<TrainSummary, TrainError>
where
    T: TrainTask + Sync,
    C: Callbacks + Send + ?Sized,
{
    if rayon::current_thread_index().is_some() {
        return train_in_pool(task, options, callbacks);
    }
    let pool = rayon::ThreadPoolBuilder::new().build()?;
    pool.install(|| train_in_pool(task, options, callbacks))
}

/// [`train_task`]'s loop, on the calling rayon pool.
fn train_in_pool<T: TrainTask, C: Callbacks + ?Sized>(
    task: &T,
    options: &RunOptions,
    callbacks: &mut C,
) -> Result<TrainSummary, TrainError> {
    let name = task.name();
    let fresh_envs = |n: usize| {
        (0..n)
            .map(|_| task.make_env())
            .collect::<Result<Vec<_>, _>>()
    };
    let device = options.device.training_device()?;
    let (mut ppo, mut state, role) = match &options.resume {
        None => {
            let envs = fresh_envs(options.ppo.num_envs)?;
            let mut ppo = Ppo::new_on(device, options.ppo.clone(), envs)?;
            if let Some(policy) = &options.warm_start {
                ppo.warm_start(policy).map_err(PpoError::from)?;
            }
            let state = LoopState {
                best: None,
                next_eval: options.evaluation.every_steps,
                rollout_seconds: 0.0,
                update_seconds: 0.0,
            };
            (ppo, state, task.role())
        }
        Some(dir) => {
            let saved = TrainerState::load(dir).map_err(PpoError::from)?;
            let envs = fresh_envs(saved.config.num_envs)?;
            let (mut ppo, run_state) = Ppo::resume_on(device, envs, dir, name)?;
            // A total the checkpoint has reached leaves nothing to train.
            if options.ppo.total_steps <= ppo.global_step() {
                return Err(TrainError::NothingToTrain {
                    checkpoint: dir.clone(),
                    trained: ppo.global_step(),
                });
            }
            ppo.set_total_steps(options.ppo.total_steps);
            let state = serde_json::from_value(run_state).map_err(|e| TrainError::Io {
                path: dir.join(TRAINER_FILE),
                source: std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    format!("field `run`: {e}"),
                ),
            })?;
            let role = Checkpoint::load(dir).map_err(PpoError::from)?.meta.role();
            (ppo, state, role)
        }
    };
    let cfg = ppo.config().clone();
    let checkpoints = options.out.join("checkpoints");
    // A run killed mid-save left temporaries; `best` may never be written again by this run.
    for dir in ["last", "best"] {
        knotfly_policies::checkpoint::remove_leftovers(&checkpoints, dir);
    }
    let total = cfg.num_updates() * cfg.batch_size() as u64;
    let mut log =
        RunLog::open(&options.out, total, ppo.global_step()).map_err(|source| TrainError::Io {
            path: options.out.clone(),
            source,
        })?;
    let held_out = HeldOut {
        task,
        options,
        role,
        checkpoints: checkpoints.clone(),
        started: Instant::now(),
    };
    let started = held_out.started;
    let started_at = (
        ppo.global_step(),
        state.rollout_seconds,
        state.update_seconds,
    );
    let interrupted = || {
        options
            .interrupt
            .as_ref()
            .is_some_and(|f| f.load(Ordering::SeqCst))
    };
    let mut last_score = f64::NEG_INFINITY;
    let mut stopped = false;
    if options.warm_start.is_some() && options.resume.is_none() {
        // The policy started from is scored too, so `best` is never worse than it.
        let evaluation = held_out.evaluate(&ppo, &mut state, &mut log)?;
        last_score = evaluation.score;
        stopped |= callbacks.after_evaluation(&evaluation) == Flow::Stop;
    }
    while !stopped && !ppo.finished() {
        let report = ppo.update()?;
        state.rollout_seconds += report.rollout_seconds;
        state.update_seconds += report.update_seconds;
        let sps =
            report.global_step as f64 / (state.rollout_seconds + state.update_seconds).max(1e-9);
        log.update(&report, sps);
        stopped |= callbacks.after_update(&report) == Flow::Stop;
        let stopping = stopped || interrupted();
        let scheduled = report.global_step >= state.next_eval || ppo.finished();
        if stopping && !scheduled {
            // Stopped between evaluations: `last` is written with the loop state as it is, and
            // no evaluation is made, so that a resumed run evaluates on the steps the
            // uninterrupted run does and ends with the same `best`.
            let checkpoint = held_out.checkpoint(&ppo);
            let saved = run_state(&state, &options.config);
            ppo.save(&checkpoints.join("last"), &checkpoint, saved)?;
        }
        if scheduled {
            state.next_eval += options.evaluation.every_steps;
            let evaluation = held_out.evaluate(&ppo, &mut state, &mut log)?;
            last_score = evaluation.score;
            stopped |= callbacks.after_evaluation(&evaluation) == Flow::Stop;
        }
        if stopping || stopped {
            break;
        }
    }
    log.finish();
    Ok(TrainSummary {
        steps: ppo.global_step(),
        steps_this_run: ppo.global_step() - started_at.0,
        seconds: started.elapsed().as_secs_f64(),
        best_score: state.best.unwrap_or(last_score),
        last_score,
        rollout_seconds: state.rollout_seconds - started_at.1,
        update_seconds: state.update_seconds - started_at.2,
        checkpoints,
        interrupted: interrupted(),
        stopped,
    })
}
