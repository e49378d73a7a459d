//! What a task of `train` and `eval` is ([`Task`]): its name, its world presets, its defaults
//! and `[env]` table, how it trains (one or more [`TrainTask`]s on the generic loop), and its
//! `eval` arguments and run. Each built-in task is one module that implements it (the sanity
//! tasks in [`crate::sanity`], [`crate::replanner`], [`crate::tracker`]); the registry
//! ([`crate::registry`]) lists them for the binaries (docs/training.md, "Add a task").
//!
//! [`TrainTask`]: crate::trainer::TrainTask

use crate::config::{EnvTable, TrainConfig};
use crate::trainer::{Callbacks, RunOptions, TrainError, TrainSummary};
use knotfly_agents::ComputeDevice;
use knotfly_policies::checkpoint::CheckpointMeta;
use serde::Serialize;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// Any error, boxed: what a task's own checks and runs return.
pub type BoxError = Box<dyn std::error::Error + Send + Sync>;

/// A world preset of a task: `train <task> --preset <name>`, and the `preset` of its
/// checkpoints.
pub trait WorldPreset: Copy + std::fmt::Debug + Send + Sync + 'static {
    /// Every preset, the default first. A task with one preset offers no `--preset`.
    fn all() -> &'static [Self];
    /// Its name on the command line and in checkpoints.
    fn name(self) -> &'static str;
}

/// The one preset of a task without world presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NoPreset;

impl WorldPreset for NoPreset {
    fn all() -> &'static [Self] {
        &[NoPreset]
    }

    fn name(self) -> &'static str {
        "none"
    }
}

/// The flags of a task that adds none to `train`'s own.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct NoFlags {}

/// A task's training run, as `train` resolved it: the preset, the whole configuration, and
/// where and how it trains.
#[derive(Debug, Clone)]
pub struct TrainRun<P, E> {
    pub preset: P,
    pub config: TrainConfig<E>,
    /// The run directory (TensorBoard files, `evaluations.csv`, `checkpoints/`).
    pub out: PathBuf,
    /// Continue the run saved in this checkpoint directory instead of starting afresh.
    pub resume: Option<PathBuf>,
    /// Start afresh from this checkpoint's policy (`train --init`: fine-tuning; the trainer's
    /// [`RunOptions::warm_start`]).
    pub init: Option<knotfly_policies::Checkpoint>,
    /// Where Burn trains (CPU unless a GPU feature is built and asked for).
    pub device: ComputeDevice,
    /// Set from outside (the binary's Ctrl-C handler) to stop after the current update, writing
    /// `checkpoints/last` first.
    pub interrupt: Option<Arc<AtomicBool>>,
}

/// The run of task `T`.
pub type RunOf<T> = TrainRun<<T as Task>::Preset, <T as Task>::Env>;

impl<P, E: Serialize> TrainRun<P, E> {
    /// The generic loop's options for this run.
    pub fn options(&self) -> RunOptions {
        RunOptions {
            ppo: self.config.ppo.clone(),
            evaluation: self.config.evaluation.clone(),
            out: self.out.clone(),
            resume: self.resume.clone(),
            device: self.device,
            warm_start: self.init.clone(),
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

/// A task `train` and `eval` know. One module implements it; registering it
/// ([`crate::registry::Registry::register`]) is the one line that adds it to both binaries.
pub trait Task: Sync {
    /// Its world presets ([`NoPreset`]: none).
    type Preset: WorldPreset;
    /// Its `[env]` table ([`crate::config::NoEnvOptions`]: none).
    type Env: EnvTable;
    /// The flags `train <name>` takes beyond the common ones ([`NoFlags`]: none).
    type TrainFlags: clap::Args;
    /// `eval <name>`'s arguments.
    type EvalArgs: clap::Args;

    /// `train <name>`, `eval <name>`, and the `task` of its checkpoints.
    fn name(&self) -> &'static str;

    /// One line for `train --help`.
    fn about(&self) -> &'static str;

    /// One line for `eval --help`.
    fn eval_about(&self) -> &'static str;

    /// The shipped training defaults on `preset` (docs/training.md, "Task defaults").
    fn defaults(&self, preset: Self::Preset) -> TrainConfig<Self::Env>;

    /// Applies the task's own `train` flags to `config`, after the file and the common flags.
    fn apply_flags(&self, _flags: &Self::TrainFlags, _config: &mut TrainConfig<Self::Env>) {}

    /// The preset a checkpoint of this task was trained on (a resume keeps it).
    fn checkpoint_preset(&self, meta: &CheckpointMeta) -> Option<Self::Preset> {
        let name = meta.preset.as_deref()?;
        Self::Preset::all()
            .iter()
            .copied()
            .find(|p| p.name() == name)
    }

    /// Refuses a run the task cannot train (its `[env]` values, its world), before anything is
    /// written: `train` then exits with 2.
    fn check(&self, _run: &RunOf<Self>) -> Result<(), BoxError> {
        Ok(())
    }

    /// The line `train` prints before training (`None`: the PPO run's steps, environments, seed
    /// and directory).
    fn plan(&self, _run: &RunOf<Self>) -> Option<String> {
        None
    }

    /// Trains the run on the generic loop ([`crate::trainer::train_task`]).
    fn train(
        &self,
        run: &RunOf<Self>,
        callbacks: &mut (dyn Callbacks + Send),
    ) -> Result<TrainSummary, TrainError>;

    /// Runs `eval <name>`.
    fn eval(&self, args: Self::EvalArgs) -> Result<(), CommandError>;
}

/// A command that failed: the exit code it ends with (2 for bad input, 1 for a failure while it
/// ran) and why.
#[derive(Debug, thiserror::Error)]
#[error("{error}")]
pub struct CommandError {
    exit_code: u8,
    error: BoxError,
}

impl CommandError {
    pub fn new(exit_code: u8, error: impl Into<BoxError>) -> Self {
        Self {
            exit_code,
            error: error.into(),
        }
    }

    /// Bad input: exit code 2.
    pub fn bad_input(error: impl Into<BoxError>) -> Self {
        Self::new(2, error)
    }

    /// A failure while the command ran: exit code 1.
    pub fn failed(error: impl Into<BoxError>) -> Self {
        Self::new(1, error)
    }

    pub fn exit_code(&self) -> u8 {
        self.exit_code
    }

    /// The error itself.
    pub fn error(&self) -> &(dyn std::error::Error + Send + Sync + 'static) {
        self.error.as_ref()
    }
}
