//! The tasks the `train` and `eval` binaries know, listed once ([`Registry::builtin`]), and the
//! form a registry holds them in ([`AnyTask`]: any [`Task`], its types erased). A program of
//! the user's own registers its tasks beside the built-in ones and runs the same command lines
//! ([`crate::cli`]).

use crate::sanity::SanityTask;
use crate::task::{CommandError, Task};
use crate::train_flow::Launch;
use crate::trainer::{Callbacks, TrainSummary};
use clap::{ArgMatches, Args, Command, FromArgMatches};

/// Names a task cannot take: `eval`'s commands that are no task.
pub const RESERVED_NAMES: [&str; 4] = ["act", "report", "tracker-floor", "help"];

/// A [`Task`] as a registry holds it. Every `Task` is one; nothing else need implement it.
pub trait AnyTask: Sync {
    /// The task's name (`train <name>`, `eval <name>`).
    fn name(&self) -> &'static str;
    /// `train <name>`'s command line.
    fn train_command(&self) -> Command;
    /// `eval <name>`'s command line.
    fn eval_command(&self) -> Command;
    /// Runs `train <name>` on its parsed command line (docs/cli.md).
    fn train(
        &self,
        matches: &ArgMatches,
        launch: &Launch,
        callbacks: &mut (dyn Callbacks + Send),
    ) -> Result<TrainSummary, CommandError>;
    /// Runs `eval <name>` on its parsed command line.
    fn eval(&self, matches: &ArgMatches) -> Result<(), CommandError>;
}

impl<T: Task> AnyTask for T {
    fn name(&self) -> &'static str {
        Task::name(self)
    }

    fn train_command(&self) -> Command {
        crate::train_flow::command(self)
    }

    fn eval_command(&self) -> Command {
        let command = Command::new(Task::name(self)).allow_negative_numbers(true);
        T::EvalArgs::augment_args(command).about(self.eval_about())
    }

    fn train(
        &self,
        matches: &ArgMatches,
        launch: &Launch,
        callbacks: &mut (dyn Callbacks + Send),
    ) -> Result<TrainSummary, CommandError> {
        crate::train_flow::train(self, matches, launch, callbacks)
    }

    fn eval(&self, matches: &ArgMatches) -> Result<(), CommandError> {
        let args = T::EvalArgs::from_arg_matches(matches).map_err(CommandError::bad_input)?;
        Task::eval(self, args)
    }
}

/// A task that cannot be registered.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegistryError {
    #[error("a task named `{0}` is registered already")]
    Duplicate(&'static str),
    #[error("`{0}` is one of eval's own commands, not a task name")]
    Reserved(&'static str),
    #[error("`{0}` is no command name: use lower-case letters, digits and `-`")]
    BadName(&'static str),
}

/// The tasks `train` and `eval` know, in the order their help lists them.
#[derive(Default)]
pub struct Registry {
    tasks: Vec<Box<dyn AnyTask>>,
}

impl Registry {
    /// No task.
    pub fn new() -> Self {
        Self::default()
    }

    /// The built-in tasks. One line each: this is where a new task is added.
    pub fn builtin() -> Self {
        let mut registry = Self::new();
        registry.tasks.push(Box::new(SanityTask::Pendulum));
        registry.tasks.push(Box::new(SanityTask::CartPole));
        registry
            .tasks
            .push(Box::new(crate::replanner::ReplannerTask));
        registry.tasks.push(Box::new(crate::tracker::TrackerTask));
        registry
            .tasks
            .push(Box::new(crate::tracker::direct::TrackerDirectTask));
        registry
    }

    /// Adds `task`; its name must be new, and no `eval` command of its own.
    pub fn register(&mut self, task: impl Task + 'static) -> Result<&mut Self, RegistryError> {
        let name = Task::name(&task);
        let plain = !name.is_empty()
            && name
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-');
        if !plain {
            return Err(RegistryError::BadName(name));
        }
        if RESERVED_NAMES.contains(&name) {
            return Err(RegistryError::Reserved(name));
        }
        if self.find(name).is_some() {
            return Err(RegistryError::Duplicate(name));
        }
        self.tasks.push(Box::new(task));
        Ok(self)
    }

    /// [`Registry::register`], by value.
    pub fn with(mut self, task: impl Task + 'static) -> Result<Self, RegistryError> {
        self.register(task)?;
        Ok(self)
    }

    /// The task named `name`.
    pub fn find(&self, name: &str) -> Option<&dyn AnyTask> {
        self.tasks
            .iter()
            .find(|t| t.name() == name)
            .map(|t| t.as_ref())
    }

    /// Every task, in registration order.
    pub fn tasks(&self) -> impl Iterator<Item = &dyn AnyTask> {
        self.tasks.iter().map(|t| t.as_ref())
    }
}
