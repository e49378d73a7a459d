//! The built-in tasks' training behind `train` (docs/cli.md): each task registers with the
//! generic loop ([`crate::trainer`]) as one [`TrainTask`]: its environments, its held-out score
//! and its policy's role.

use crate::replanner::eval::{ReplannerAgent, evaluate_replanner};
use crate::sanity::SanityTask;
use crate::tasks::{EnvOptions, Task, TrainConfig};
use crate::tracker::eval::evaluate_tracker;
use crate::tracker::report::TrackerSummary;
pub use crate::trainer::{Callbacks, TrainError, TrainSummary};
use crate::trainer::{RunOptions, TrainTask, train_task};
use knotfly_agents::{ComputeDevice, Policy, PpoError};
use knotfly_envs::replanner::horizon::HorizonEnv;
use knotfly_envs::replanner::{
    DecisionKind, EpisodeKind, Outcome, Preset, ReplannerConfig, ReplannerEnv,
};
use knotfly_envs::tracker::{TrackerConfig, TrackerEnv, TrackerPreset};
use knotfly_envs::{CartPole, Env, Pendulum};
use knotfly_policies::tracker::residual::base_controller;
use knotfly_policies::tracker::{ResidualTrackerEnv, TrainedTracker};
use knotfly_policies::{
    Checkpoint, FastPolicy, HorizonPolicy, PolicyRole, PolicySearch, ResidualBase, SearchSettings,
};
use knotfly_policies::{ControllerError, TrackerController};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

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
    /// Set from outside (the binary's Ctrl-C handler) to stop after the current update, writing
    /// `checkpoints/last` first.
    pub interrupt: Option<Arc<AtomicBool>>,
}

impl TrainRun {
    /// The generic loop's options for this run.
    fn options(&self) -> RunOptions {
        RunOptions {
            ppo: self.config.ppo.clone(),
            evaluation: self.config.evaluation.clone(),
            out: self.out.clone(),
            resume: self.resume.clone(),
            device: self.device,
            interrupt: self.interrupt.clone(),
            // The PPO configuration is saved beside it (`trainer.json` → `config`, with the
            // current total), so the run state holds the rest.
            config: serde_json::json!({
                "evaluation": self.config.evaluation,
                "env": self.config.env,
            }),
        }
    }
}

/// The preset's replanner world with the run's `[env.replanner_forest]` lengths.
fn replanner_world(preset: Preset, env: &EnvOptions) -> Result<ReplannerConfig, TrainError> {
    let mut cfg = preset.config();
    env.replanner_forest.apply(&mut cfg.forest);
    if let Some(decision) = env.replanner_decision {
        cfg.decision = decision;
    }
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

/// Trains `run.task` to completion (or until a callback, an interrupt or an error stops it).
pub fn train<C: Callbacks + Send + ?Sized>(
    run: &TrainRun,
    callbacks: &mut C,
) -> Result<TrainSummary, TrainError> {
    run.config.validate()?;
    let options = run.options();
    match run.task {
        Task::Pendulum => {
            let task = SanityTraining::new(SanityTask::Pendulum, || Pendulum::new(0));
            train_task(&task, &options, callbacks)
        }
        Task::Cartpole => {
            let task = SanityTraining::new(SanityTask::CartPole, || CartPole::new(0));
            train_task(&task, &options, callbacks)
        }
        Task::Replanner => {
            let world = replanner_world(run.preset, &run.config.env)?;
            let episodes = run.config.env.replanner_episodes;
            match world.decision {
                DecisionKind::Knot => {
                    train_task(&ReplannerTraining { world, episodes }, &options, callbacks)
                }
                DecisionKind::Horizon => {
                    train_task(&HorizonTraining { world, episodes }, &options, callbacks)
                }
            }
        }
        Task::Tracker => {
            let world = tracker_preset(run.preset).config();
            // The termination penalty is configurable (`[env] tracker_termination_reward`, the
            // thesis's −100 by default); the held-out evaluation measures RMS errors and
            // terminations, which do not depend on it.
            let training_world = TrackerConfig {
                termination_reward: run.config.env.tracker_termination_reward,
                ..world.clone()
            };
            let direct = TrackerTraining {
                world,
                training_world,
            };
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
            match residual {
                Some(base) => {
                    let task = ResidualTrackerTraining {
                        tracker: direct,
                        base,
                    };
                    train_task(&task, &options, callbacks)
                }
                None => train_task(&direct, &options, callbacks),
            }
        }
    }
}

/// `train pendulum` and `train cartpole`: scored by the mean return of the held-out episodes.
struct SanityTraining<E> {
    task: SanityTask,
    make: fn() -> E,
}

impl<E> SanityTraining<E> {
    fn new(task: SanityTask, make: fn() -> E) -> Self {
        Self { task, make }
    }
}

impl<E: Env> TrainTask for SanityTraining<E> {
    type Env = E;

    fn name(&self) -> &str {
        self.task.name()
    }

    fn make_env(&self) -> Result<E, TrainError> {
        Ok((self.make)())
    }

    fn score(&self, checkpoint: &Checkpoint, episodes: u64, seed: u64) -> Result<f64, TrainError> {
        let returns = self
            .task
            .evaluate(&Policy::new(checkpoint), episodes, seed)
            .map_err(|e| TrainError::Evaluation(e.to_string()))?;
        Ok(returns.iter().sum::<f64>() / returns.len().max(1) as f64)
    }

    fn score_name(&self) -> &str {
        "mean_return"
    }
}

/// The share of `episodes` held-out crossings of run `seed` that `agent` flies to the goal: the
/// replanner's training score, for either decision.
fn success_rate(
    world: &ReplannerConfig,
    agent: ReplannerAgent<'_>,
    episodes: u64,
    seed: u64,
) -> Result<f64, TrainError> {
    let flights = evaluate_replanner(world, agent, episodes, seed)
        .map_err(|e| TrainError::Evaluation(e.to_string()))?;
    let successes = flights
        .iter()
        .filter(|f| f.report.outcome == Outcome::Success)
        .count();
    Ok(successes as f64 / flights.len().max(1) as f64)
}

/// Repair episodes train a repair policy, asked only where the action origin fails.
fn replanner_role(episodes: EpisodeKind) -> PolicyRole {
    match episodes {
        EpisodeKind::Repair => PolicyRole::Repair,
        _ => PolicyRole::Direct,
    }
}

/// `train replanner`: scored by the share of held-out forest crossings flown to the goal.
struct ReplannerTraining {
    world: ReplannerConfig,
    episodes: EpisodeKind,
}

impl TrainTask for ReplannerTraining {
    type Env = ReplannerEnv;

    fn name(&self) -> &str {
        Task::Replanner.name()
    }

    fn preset(&self) -> Option<&str> {
        Some(self.world.preset.name())
    }

    fn make_env(&self) -> Result<ReplannerEnv, TrainError> {
        Ok(ReplannerEnv::with_episodes(
            self.world.clone(),
            self.episodes,
            0,
        ))
    }

    fn score(&self, checkpoint: &Checkpoint, episodes: u64, seed: u64) -> Result<f64, TrainError> {
        // The policy alone (one candidate): what training improves.
        let policy = FastPolicy::new(checkpoint);
        let search = PolicySearch::new(policy, SearchSettings::default().with_candidates(1))
            .map_err(|e| TrainError::Evaluation(e.to_string()))?;
        success_rate(
            &self.world,
            ReplannerAgent::Trained(&search),
            episodes,
            seed,
        )
    }

    fn score_name(&self) -> &str {
        "success_rate"
    }

    fn role(&self) -> PolicyRole {
        replanner_role(self.episodes)
    }
}

/// `train replanner --decision horizon`: the horizon decision, scored as the knot decision is.
struct HorizonTraining {
    world: ReplannerConfig,
    episodes: EpisodeKind,
}

impl TrainTask for HorizonTraining {
    type Env = HorizonEnv;

    fn name(&self) -> &str {
        Task::Replanner.name()
    }

    fn preset(&self) -> Option<&str> {
        Some(self.world.preset.name())
    }

    fn make_env(&self) -> Result<HorizonEnv, TrainError> {
        Ok(HorizonEnv::new(self.world.clone(), self.episodes, 0))
    }

    fn score(&self, checkpoint: &Checkpoint, episodes: u64, seed: u64) -> Result<f64, TrainError> {
        // The loop scores checkpoints labelled with the role and decision they are saved with.
        let planner = HorizonPolicy::new(FastPolicy::new(checkpoint))
            .map_err(|e| TrainError::Evaluation(e.to_string()))?;
        success_rate(
            &self.world,
            ReplannerAgent::Learned(&planner),
            episodes,
            seed,
        )
    }

    fn score_name(&self) -> &str {
        "success_rate"
    }

    fn role(&self) -> PolicyRole {
        replanner_role(self.episodes)
    }

    fn decision(&self) -> Option<&str> {
        Some(DecisionKind::Horizon.name())
    }
}

/// `train tracker` with `[env] tracker_residual_bound = 0`: the thesis's policy, commanding roll
/// and pitch itself; scored by [`tracker_score`].
struct TrackerTraining {
    /// The evaluated world (the preset's).
    world: TrackerConfig,
    /// The world trained in: the preset's with the configured termination reward.
    training_world: TrackerConfig,
}

impl TrainTask for TrackerTraining {
    type Env = TrackerEnv;

    fn name(&self) -> &str {
        Task::Tracker.name()
    }

    fn preset(&self) -> Option<&str> {
        Some(self.world.preset.name())
    }

    fn make_env(&self) -> Result<TrackerEnv, TrainError> {
        Ok(TrackerEnv::new(self.training_world.clone(), 0)?)
    }

    fn score(&self, checkpoint: &Checkpoint, episodes: u64, seed: u64) -> Result<f64, TrainError> {
        let world = &self.world;
        let tracker = TrainedTracker::new(FastPolicy::new(checkpoint), world)
            .map_err(|e| TrainError::Evaluation(e.to_string()))?;
        let make = || -> Result<Box<dyn TrackerController>, ControllerError> {
            Ok(Box::new(tracker.clone()))
        };
        let results = evaluate_tracker(world, make, episodes, seed, None)
            .map_err(|e| TrainError::Evaluation(e.to_string()))?;
        let summary = TrackerSummary::new("ppo", world.preset, seed, &results);
        Ok(tracker_score(&summary))
    }

    fn score_name(&self) -> &str {
        "tracker_score"
    }
}

/// `train tracker` (its default): a residual policy correcting `base`, scored as the direct one.
struct ResidualTrackerTraining {
    tracker: TrackerTraining,
    base: ResidualBase,
}

impl TrainTask for ResidualTrackerTraining {
    type Env = ResidualTrackerEnv;

    fn name(&self) -> &str {
        self.tracker.name()
    }

    fn preset(&self) -> Option<&str> {
        self.tracker.preset()
    }

    fn make_env(&self) -> Result<ResidualTrackerEnv, TrainError> {
        let controller = base_controller(&self.base, &self.tracker.world)?;
        let env = self.tracker.make_env()?;
        Ok(ResidualTrackerEnv::new(env, controller, self.base.bound))
    }

    fn score(&self, checkpoint: &Checkpoint, episodes: u64, seed: u64) -> Result<f64, TrainError> {
        self.tracker.score(checkpoint, episodes, seed)
    }

    fn score_name(&self) -> &str {
        self.tracker.score_name()
    }

    fn role(&self) -> PolicyRole {
        PolicyRole::Residual(self.base.clone())
    }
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
