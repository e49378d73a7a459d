//! `train tracker-direct` and `eval tracker-direct`: the direct tracker, a policy that commands
//! roll and pitch itself with no MPC in flight, distilled from the preset's shipped residual
//! tracker by DAgger ([`super::distill`]; docs/tracker.md, "The direct tracker").

use super::args::TrackerArgs;
use super::distill::{DistillRun, DistillSettings, distill};
use super::task::TrackerTask;
use crate::config::{EvaluationConfig, TrainConfig};
use crate::task::{BoxError, CommandError, NoFlags, RunOf, Task};
use crate::trainer::{Callbacks, TrainError, TrainSummary};
use knotfly_envs::tracker::TrackerPreset;
use knotfly_policies::tracker::TrainedTracker;
use knotfly_policies::{Checkpoint, FastPolicy, PolicyRole};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The direct tracker (docs/tracker.md, "The direct tracker").
#[derive(Debug, Clone, Copy, Default)]
pub struct TrackerDirectTask;

/// `train tracker-direct`'s `[env]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DirectOptions {
    /// The teacher's checkpoint directory (a residual tracker of the same preset); absent: the
    /// preset's shipped tracker.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub teacher: Option<PathBuf>,
    /// DAgger rounds (the first flies the teacher).
    pub dagger_rounds: u32,
    /// Trajectories flown per round.
    pub dagger_episodes: u64,
    /// Passes over all the labels so far, per round.
    pub imitation_epochs: usize,
    /// Labels per Adam step.
    pub imitation_minibatch: usize,
    /// The first round's learning rate; it falls geometrically to the last round's.
    pub imitation_learning_rate: f64,
    pub imitation_final_learning_rate: f64,
    /// Label on randomized plants (mass, drag, thrust, latency, motor lag, noise; docs/tracker.md,
    /// "The direct tracker"); the default, since a student that reads its last observations
    /// otherwise amplifies observation noise (measured: 14.8 cm under `noise` trained nominal,
    /// 2.8 cm randomized).
    pub randomize_plant: bool,
    /// The observations the student sees at once, newest first: 1 is the `default` observation
    /// alone; 3, the default, adds the two before, from which the vehicle's acceleration (hence
    /// its attitude), which no one observation holds, can be read (docs/tracker.md, "The direct
    /// tracker").
    pub observation_history: usize,
}

impl Default for DirectOptions {
    fn default() -> Self {
        Self {
            teacher: None,
            dagger_rounds: 16,
            dagger_episodes: 100,
            imitation_epochs: 20,
            imitation_minibatch: 512,
            imitation_learning_rate: 1e-3,
            imitation_final_learning_rate: 1e-4,
            randomize_plant: true,
            observation_history: 3,
        }
    }
}

impl DirectOptions {
    fn settings(&self) -> DistillSettings {
        DistillSettings {
            rounds: self.dagger_rounds,
            episodes_per_round: self.dagger_episodes,
            epochs: self.imitation_epochs,
            minibatch: self.imitation_minibatch,
            learning_rate: self.imitation_learning_rate,
            final_learning_rate: self.imitation_final_learning_rate,
            randomize_plant: self.randomize_plant,
            observation_history: self.observation_history,
        }
    }

    /// Checks the counts (at least one of each) and the learning rate.
    fn validate(&self) -> Result<(), crate::config::TrainConfigError> {
        use crate::config::TrainConfigError;
        let counts = [
            ("env.dagger_rounds", u64::from(self.dagger_rounds), 1000),
            ("env.dagger_episodes", self.dagger_episodes, 100_000),
            ("env.imitation_epochs", self.imitation_epochs as u64, 1000),
            (
                "env.observation_history",
                self.observation_history as u64,
                knotfly_policies::checkpoint::MAX_OBSERVATION_HISTORY as u64,
            ),
            (
                "env.imitation_minibatch",
                self.imitation_minibatch as u64,
                1 << 20,
            ),
        ];
        for (field, value, max) in counts {
            if !(1..=max).contains(&value) {
                return Err(TrainConfigError::new(
                    field,
                    format!("{value} must be in 1..={max}"),
                ));
            }
        }
        for (field, lr) in [
            ("env.imitation_learning_rate", self.imitation_learning_rate),
            (
                "env.imitation_final_learning_rate",
                self.imitation_final_learning_rate,
            ),
        ] {
            if !(lr.is_finite() && lr > 0.0 && lr <= 1.0) {
                return Err(TrainConfigError::new(
                    field,
                    format!("{lr} must be in (0, 1]"),
                ));
            }
        }
        Ok(())
    }
}

/// A refused teacher or resume.
#[derive(Debug, thiserror::Error)]
pub enum DirectError {
    #[error(
        "{0}: the teacher must be a residual tracker checkpoint (policy.json names no `residual` base)"
    )]
    TeacherNotResidual(PathBuf),
    #[error(
        "{0}: a direct tracker checkpoint is required; this one is a residual policy on `{1}` (eval tracker flies it)"
    )]
    NotDirect(PathBuf, String),
    #[error(
        "train tracker-direct neither resumes nor starts from a checkpoint (--resume, --init): a distillation is short, start it again"
    )]
    NoResume,
}

impl TrackerDirectTask {
    /// The teacher: the configured checkpoint, or the preset's shipped tracker.
    fn teacher(&self, run: &RunOf<Self>) -> Result<(Checkpoint, TrainedTracker), BoxError> {
        let checkpoint = match &run.config.env.teacher {
            Some(dir) => Checkpoint::load(dir)?,
            None => knotfly_policies::pretrained::tracker(run.preset).checkpoint()?,
        };
        if checkpoint.meta.residual.is_none() {
            let dir = run.config.env.teacher.clone().unwrap_or_default();
            return Err(DirectError::TeacherNotResidual(dir).into());
        }
        let tracker = TrainedTracker::new(FastPolicy::new(&checkpoint), &run.preset.config())?;
        Ok((checkpoint, tracker))
    }
}

impl Task for TrackerDirectTask {
    type Preset = TrackerPreset;
    type Env = DirectOptions;
    type TrainFlags = NoFlags;
    type EvalArgs = TrackerArgs;

    fn name(&self) -> &'static str {
        "tracker-direct"
    }

    fn about(&self) -> &'static str {
        "Distil the shipped residual tracker into a direct policy by DAgger: no MPC in flight (docs/tracker.md)."
    }

    fn eval_about(&self) -> &'static str {
        "eval tracker for a direct tracker checkpoint only (a residual one is refused)."
    }

    /// The tracker's PPO settings for the preset (network, normalisation, seed); the
    /// distillation's own are the `[env]` table's. The held-out score is the tracker's, on 50
    /// trajectories.
    fn defaults(&self, preset: TrackerPreset) -> TrainConfig<DirectOptions> {
        let tracker = TrackerTask.defaults(preset);
        TrainConfig {
            ppo: tracker.ppo,
            evaluation: EvaluationConfig {
                episodes: 50,
                ..tracker.evaluation
            },
            env: DirectOptions::default(),
        }
    }

    fn check(&self, run: &RunOf<Self>) -> Result<(), BoxError> {
        if run.resume.is_some() || run.init.is_some() {
            return Err(DirectError::NoResume.into());
        }
        run.config.env.validate()?;
        self.teacher(run).map(|_| ())
    }

    fn plan(&self, run: &RunOf<Self>) -> Option<String> {
        let env = &run.config.env;
        let teacher = match &env.teacher {
            Some(dir) => dir.display().to_string(),
            None => knotfly_policies::pretrained::tracker(run.preset)
                .name
                .to_string(),
        };
        Some(format!(
            "distilling {teacher} into a direct tracker observing {} steps: {} DAgger rounds of {} trajectories, {} passes each (seed {}) into {}",
            env.observation_history,
            env.dagger_rounds,
            env.dagger_episodes,
            env.imitation_epochs,
            run.config.ppo.seed,
            run.out.display()
        ))
    }

    fn train(
        &self,
        run: &RunOf<Self>,
        _callbacks: &mut (dyn Callbacks + Send),
    ) -> Result<TrainSummary, TrainError> {
        let (_, teacher) = self.teacher(run).map_err(TrainError::Task)?;
        let world = run.preset.config();
        let options = run.options();
        let distill_run = DistillRun {
            world: &world,
            teacher: &teacher,
            ppo: &run.config.ppo,
            settings: &run.config.env.settings(),
            evaluation: &run.config.evaluation,
            out: &run.out,
            config: options.config,
            preset: run.preset.name(),
        };
        distill(&distill_run, |round| {
            println!(
                "round {:>3}  {:>8} labels  loss {:.3e}  held-out RMS {:.2} / {:.2} cm, {} lost  score {:.3}",
                round.round,
                round.labels,
                round.loss,
                round.summary.rms.x_cm,
                round.summary.rms.y_cm,
                round.summary.terminated,
                round.score
            );
        })
    }

    fn eval(&self, args: TrackerArgs) -> Result<(), CommandError> {
        if let Some(dir) = &args.checkpoint {
            let checkpoint = Checkpoint::load(dir).map_err(CommandError::bad_input)?;
            if let PolicyRole::Residual(base) = checkpoint.meta.role() {
                return Err(CommandError::bad_input(DirectError::NotDirect(
                    dir.clone(),
                    base.controller,
                )));
            }
        }
        super::run(args).map_err(|e| CommandError::new(e.exit_code(), e))
    }
}
