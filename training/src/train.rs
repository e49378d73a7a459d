//! The training run behind `train` (docs/cli.md): PPO updates, logging, periodic held-out
//! evaluation, and the `checkpoints/last` and `checkpoints/best` directories.

use crate::logging::RunLog;
use crate::replanner::eval::{ReplannerAgent, evaluate_replanner};
use crate::sanity::SanityTask;
use crate::tasks::{EnvOptions, Task, TrainConfig};
use crate::tracker::eval::evaluate_tracker;
use crate::tracker::report::TrackerSummary;
use knotfly_agents::resume::TrainerState;
use knotfly_agents::{ComputeDevice, Policy};
use knotfly_agents::{Ppo, PpoError};
use knotfly_envs::replanner::{EpisodeKind, Outcome, Preset, ReplannerConfig, ReplannerEnv};
use knotfly_envs::tracker::{TrackerConfig, TrackerEnv, TrackerPreset};
use knotfly_envs::{CartPole, Pendulum};
use knotfly_envs::{Env, EnvError};
use knotfly_policies::tracker::residual::base_controller;
use knotfly_policies::tracker::{ResidualTrackerEnv, TrainedTracker};
use knotfly_policies::{Checkpoint, CheckpointError, FastPolicy, ResidualBase};
use knotfly_policies::{ControllerError, TrackerController};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// What to train.
#[derive(Debug, Clone)]
pub struct TrainRun {
    pub task: Task,
    pub preset: Preset,
    pub config: TrainConfig,
    /// The run directory (TensorBoard files, `evaluations.csv`, `checkpoints/`).
    pub out: PathBuf,
    /// Continue the run saved in this checkpoint directory instead of starting afresh.
    pub resume: Option<PathBuf>,
    /// Where Burn trains (CPU unless a GPU feature is built and asked for).
    pub device: ComputeDevice,
    /// Stop (after writing `checkpoints/last`) once this many steps are trained, as if the run
    /// had been interrupted there; a later `resume` continues it.
    pub stop_after: Option<u64>,
    /// Set from outside (the binary's Ctrl-C handler) to stop after the current update, writing
    /// `checkpoints/last` first.
    pub interrupt: Option<Arc<AtomicBool>>,
}

/// The training loop's own state, saved in every checkpoint for `--resume`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
struct LoopState {
    best: Option<f64>,
    next_eval: u64,
    rollout_seconds: f64,
    update_seconds: f64,
}

/// What a finished run reports.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainSummary {
    /// The run's global step at the end (a resumed run counts the steps before it too).
    pub steps: u64,
    /// The steps this process trained (after `--resume`: those after the resumed checkpoint).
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
    #[error("invalid world configuration: {0}")]
    World(#[from] knotfly_envs::replanner::ConfigError),
    #[error("invalid tracker configuration: {0}")]
    TrackerWorld(#[from] knotfly_envs::tracker::TrackerConfigError),
    #[error("checkpoint: {0}")]
    Checkpoint(#[from] CheckpointError),
    #[error("{0}")]
    Config(#[from] crate::tasks::TrainConfigError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("evaluation failed: {0}")]
    Evaluation(String),
    #[error("residual base controller: {0}")]
    BaseController(#[from] ControllerError),
    #[error("{0}")]
    Device(#[from] knotfly_agents::DeviceError),
}

/// The preset's replanner world with the run's `[env.replanner_forest]` lengths.
fn replanner_world(preset: Preset, env: &EnvOptions) -> Result<ReplannerConfig, TrainError> {
    let mut cfg = preset.config();
    env.replanner_forest.apply(&mut cfg.forest);
    cfg.validate()?;
    Ok(cfg)
}

/// The tracker preset a run's `--preset` names (the two tasks' presets share their names).
pub fn tracker_preset(preset: Preset) -> TrackerPreset {
    match preset {
        Preset::Thesis => TrackerPreset::Thesis,
        Preset::Default => TrackerPreset::Default,
    }
}

/// Trains `run.task` to completion.
pub fn train(run: &TrainRun) -> Result<TrainSummary, TrainError> {
    run.config.validate()?;
    match run.task {
        Task::Pendulum => train_sanity(run, SanityTask::Pendulum, || Ok(Pendulum::new(0))),
        Task::Cartpole => train_sanity(run, SanityTask::CartPole, || Ok(CartPole::new(0))),
        Task::Replanner => {
            let world = replanner_world(run.preset, &run.config.env)?;
            let evaluate = |checkpoint: &Checkpoint, episodes: u64, seed: u64| {
                let policy = FastPolicy::new(checkpoint);
                let flights =
                    evaluate_replanner(&world, ReplannerAgent::Trained(&policy), episodes, seed)
                        .map_err(|e| TrainError::Evaluation(e.to_string()))?;
                let successes = flights
                    .iter()
                    .filter(|f| f.report.outcome == Outcome::Success)
                    .count();
                Ok(successes as f64 / flights.len().max(1) as f64)
            };
            let episodes = run.config.env.replanner_episodes;
            let make_env = || Ok(ReplannerEnv::with_episodes(world.clone(), episodes, 0));
            let role = Role {
                residual: None,
                repair: episodes == EpisodeKind::Repair,
            };
            train_on(run, make_env, role, "success_rate", &evaluate)
        }
        Task::Tracker => {
            let world = tracker_preset(run.preset).config();
            let evaluate = |checkpoint: &Checkpoint, episodes: u64, seed: u64| {
                let tracker = TrainedTracker::new(FastPolicy::new(checkpoint), &world)
                    .map_err(|e| TrainError::Evaluation(e.to_string()))?;
                let make = || -> Result<Box<dyn TrackerController>, ControllerError> {
                    Ok(Box::new(tracker.clone()))
                };
                let results = evaluate_tracker(&world, make, episodes, seed, None)
                    .map_err(|e| TrainError::Evaluation(e.to_string()))?;
                let summary = TrackerSummary::new("ppo", world.preset, seed, &results);
                Ok(tracker_score(&summary))
            };
            // The termination penalty is configurable (`[env] tracker_termination_reward`, the
            // thesis's −100 by default); the held-out evaluation measures RMS errors and
            // terminations, which do not depend on it.
            let training_world = TrackerConfig {
                termination_reward: run.config.env.tracker_termination_reward,
                ..world.clone()
            };
            let make_env = || TrackerEnv::new(training_world.clone(), 0).map_err(TrainError::from);
            // A resumed run keeps the base its checkpoint was trained on, whatever the config says.
            let residual = match &run.resume {
                Some(dir) => Checkpoint::load(dir).map_err(PpoError::from)?.meta.residual,
                None => {
                    let bound = run.config.env.tracker_residual_bound;
                    (bound > 0.0).then(|| ResidualBase {
                        controller: run.config.env.tracker_residual_base.clone(),
                        bound,
                    })
                }
            };
            if let Some(base) = residual {
                let make_residual = || {
                    let controller = base_controller(&base, &world)?;
                    Ok(ResidualTrackerEnv::new(make_env()?, controller, base.bound))
                };
                let role = Role {
                    residual: Some(base.clone()),
                    repair: false,
                };
                train_on(run, make_residual, role, "tracker_score", &evaluate)
            } else {
                train_on(run, make_env, Role::default(), "tracker_score", &evaluate)
            }
        }
    }
}

/// Trains a sanity task, scored by the mean return of its held-out episodes.
fn train_sanity<E: Env>(
    run: &TrainRun,
    task: SanityTask,
    make_env: impl Fn() -> Result<E, TrainError>,
) -> Result<TrainSummary, TrainError> {
    let evaluate = |checkpoint: &Checkpoint, episodes: u64, seed: u64| {
        let returns = task
            .evaluate(&Policy::new(checkpoint), episodes, seed)
            .map_err(|e: EnvError| TrainError::Evaluation(e.to_string()))?;
        Ok(returns.iter().sum::<f64>() / returns.len().max(1) as f64)
    };
    train_on(run, make_env, Role::default(), "mean_return", &evaluate)
}

/// Points a held-out episode that left the box costs in [`tracker_score`]: more than any RMS a
/// flown episode can have, so fewer crashes always rank first.
pub const TRACKER_CRASH_COST: f64 = 1000.0;

/// The tracker's held-out score (higher is better): −([`TRACKER_CRASH_COST`] × episodes that left
/// the box + the RMS position error in cm, x and y averaged, capped below the crash cost).
/// Crashes come first because the RMS alone is over the steps flown, so a policy that crashes
/// early (and flies few, poorly tracked steps) could score as well as one that flies every
/// trajectory to its end.
pub fn tracker_score(summary: &TrackerSummary) -> f64 {
    let rms_cm = (summary.rms.x_cm + summary.rms.y_cm) / 2.0;
    let rms_cm = if rms_cm.is_finite() {
        rms_cm.min(TRACKER_CRASH_COST - 1.0)
    } else {
        TRACKER_CRASH_COST - 1.0
    };
    -(TRACKER_CRASH_COST * summary.terminated as f64 + rms_cm)
}

/// Scores a checkpoint on `episodes` held-out episodes of run `seed`.
type Evaluator<'a> = dyn Fn(&Checkpoint, u64, u64) -> Result<f64, TrainError> + 'a;

/// What the checkpoints say of how the policy's action is used.
#[derive(Debug, Clone, Default)]
struct Role {
    /// The base controller a residual policy corrects.
    residual: Option<ResidualBase>,
    /// A replanner repair policy.
    repair: bool,
}

/// The training loop for any task; `role` is stamped into its checkpoints.
fn train_on<E: Env>(
    run: &TrainRun,
    make_env: impl Fn() -> Result<E, TrainError>,
    role: Role,
    score_name: &str,
    evaluate: &Evaluator<'_>,
) -> Result<TrainSummary, TrainError> {
    let task = run.task.name();
    let fresh_envs = |n: usize| (0..n).map(|_| make_env()).collect::<Result<Vec<E>, _>>();
    let device = run.device.training_device()?;
    let (mut ppo, mut state) = match &run.resume {
        None => {
            let envs = fresh_envs(run.config.ppo.num_envs)?;
            let ppo = Ppo::new_on(device, run.config.ppo.clone(), envs)?
                .with_residual(role.residual)
                .with_repair(role.repair);
            let state = LoopState {
                best: None,
                next_eval: run.config.evaluation.every_steps,
                rollout_seconds: 0.0,
                update_seconds: 0.0,
            };
            (ppo, state)
        }
        Some(dir) => {
            let saved = TrainerState::load(dir).map_err(PpoError::from)?;
            let envs = fresh_envs(saved.config.num_envs)?;
            let (mut ppo, run_state) = Ppo::resume_on(device, envs, dir, task)?;
            ppo.set_total_steps(run.config.ppo.total_steps);
            let state = serde_json::from_value(run_state).map_err(|e| TrainError::Io {
                path: dir.join(knotfly_agents::resume::TRAINER_FILE),
                source: std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    format!("field `run`: {e}"),
                ),
            })?;
            (ppo, state)
        }
    };
    let cfg = ppo.config().clone();
    let checkpoints = run.out.join("checkpoints");
    // A run killed mid-save left temporaries; `best` may never be written again by this run.
    for name in ["last", "best"] {
        knotfly_policies::checkpoint::remove_leftovers(&checkpoints, name);
    }
    let total = cfg.num_updates() * cfg.batch_size() as u64;
    let mut log =
        RunLog::open(&run.out, total, ppo.global_step()).map_err(|source| TrainError::Io {
            path: run.out.clone(),
            source,
        })?;
    let preset = run.task.has_presets().then(|| run.preset.name());
    let started = Instant::now();
    let started_at = (
        ppo.global_step(),
        state.rollout_seconds,
        state.update_seconds,
    );
    let mut last_score = f64::NEG_INFINITY;
    while !ppo.finished() {
        let report = ppo.update()?;
        state.rollout_seconds += report.rollout_seconds;
        state.update_seconds += report.update_seconds;
        let sps =
            report.global_step as f64 / (state.rollout_seconds + state.update_seconds).max(1e-9);
        log.update(&report, sps);
        let interrupted = run
            .interrupt
            .as_ref()
            .is_some_and(|f| f.load(Ordering::SeqCst));
        let stopping = interrupted || run.stop_after.is_some_and(|s| report.global_step >= s);
        if report.global_step >= state.next_eval || ppo.finished() || stopping {
            state.next_eval += run.config.evaluation.every_steps;
            let checkpoint = ppo.checkpoint(task, preset);
            let eval = &run.config.evaluation;
            last_score = evaluate(&checkpoint, eval.episodes, eval.seed)?;
            let improved = state.best.is_none_or(|b| last_score >= b);
            if improved {
                state.best = Some(last_score);
            }
            let saved = serde_json::to_value(state).unwrap_or_default();
            // `best` before `last`: the loop state in `last` must never claim a best score whose
            // checkpoint was not written (a kill between the two saves). Killed after `best`,
            // the resumed run repeats this update exactly, scores the same, and writes both.
            if improved {
                ppo.save(&checkpoints.join("best"), task, preset, saved.clone())?;
            }
            ppo.save(&checkpoints.join("last"), task, preset, saved)?;
            let best = state.best.unwrap_or(last_score);
            log.evaluation(
                report.global_step,
                started.elapsed().as_secs_f64(),
                last_score,
                best,
                score_name,
            )
            .map_err(|source| TrainError::Io {
                path: log.curve_path().to_path_buf(),
                source,
            })?;
        }
        if stopping {
            break;
        }
    }
    log.finish();
    let interrupted = run
        .interrupt
        .as_ref()
        .is_some_and(|f| f.load(Ordering::SeqCst));
    Ok(TrainSummary {
        steps: ppo.global_step(),
        steps_this_run: ppo.global_step() - started_at.0,
        seconds: started.elapsed().as_secs_f64(),
        best_score: state.best.unwrap_or(last_score),
        last_score,
        rollout_seconds: state.rollout_seconds - started_at.1,
        update_seconds: state.update_seconds - started_at.2,
        checkpoints,
        interrupted,
    })
}

/// The default run directory: `runs/<task>-<unix seconds>`.
pub fn default_out_dir(task: Task) -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    Path::new("runs").join(format!("{}-{secs}", task.name()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tracker::report::Rms;

    fn summary(rms_cm: f64, terminated: u64) -> TrackerSummary {
        TrackerSummary {
            task: "tracker",
            controller: "ppo".into(),
            preset: "default",
            episodes: 50,
            seed: 1,
            rms: Rms {
                x_cm: rms_cm,
                y_cm: rms_cm,
                vx_mps: 0.0,
                vy_mps: 0.0,
            },
            terminated,
        }
    }

    #[test]
    fn tracker_score_ranks_fewer_crashes_first_then_rms() {
        // A poor tracker that flies every trajectory beats a good one that crashes once.
        assert!(tracker_score(&summary(900.0, 0)) > tracker_score(&summary(1.0, 1)));
        // Equal crashes: the smaller RMS wins.
        assert!(tracker_score(&summary(10.0, 3)) > tracker_score(&summary(20.0, 3)));
        // A diverged RMS is the worst RMS, never better than a finite one.
        assert!(tracker_score(&summary(5e3, 2)) > tracker_score(&summary(1.0, 3)));
        assert!(tracker_score(&summary(f64::NAN, 0)) < tracker_score(&summary(50.0, 0)));
        assert!(tracker_score(&summary(f64::NAN, 0)) > tracker_score(&summary(1.0, 1)));
    }
}
