//! The `train` and `eval` command lines (docs/cli.md), built from a [`Registry`]: one
//! subcommand per task, and `eval`'s tools that are no task. Every error exits with code 2 and a
//! message on stderr, a failure during a simulation or a training with 1. The binaries are
//! [`train_main`] and [`eval_main`] on [`Registry::builtin`]; a program of the user's own can run
//! them on its own registry.

use crate::act::ActArgs;
use crate::registry::Registry;
use crate::results::args::ReportArgs;
use crate::task::CommandError;
use crate::tracker::args::TrackerFloorArgs;
use crate::train_flow::Launch;
use crate::trainer::{Callbacks, TrainSummary};
use clap::{ArgMatches, Command, FromArgMatches, Subcommand};
use std::ffi::OsString;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// `eval`'s commands that are no task.
#[derive(Debug, Subcommand)]
pub enum EvalTool {
    /// The tracker's whole-future floor: the best commands found on the simulator with the
    /// whole reference known, beside the attitude-loop model's bound (docs/tracker.md, "What
    /// limits tracking").
    #[command(allow_negative_numbers = true)]
    TrackerFloor(TrackerFloorArgs),
    /// Print a checkpoint's deterministic action for one observation (for a discrete policy:
    /// the action's index).
    Act(ActArgs),
    /// Re-evaluate the shipped policies and every baseline and write docs/results.md.
    Report(ReportArgs),
    /// The replanner and the tracker fly the simulated Crazyflie through the `crazyflie` room
    /// together, collisions judged on the flown path (docs/stack.md).
    #[command(allow_negative_numbers = true)]
    Stack(crate::stack::args::StackArgs),
}

/// `train`'s command line: one subcommand per task of `registry`.
pub fn train_command(registry: &Registry) -> Command {
    let command = Command::new("train")
        .version(env!("CARGO_PKG_VERSION"))
        .about("Train a PPO agent (docs/cli.md).")
        .subcommand_required(true)
        .subcommand_value_name("TASK");
    registry
        .tasks()
        .fold(command, |c, task| c.subcommand(task.train_command()))
}

/// `eval`'s command line: one subcommand per task of `registry`, then the tools.
pub fn eval_command(registry: &Registry) -> Command {
    let command = Command::new("eval").subcommand_required(true);
    let command = registry
        .tasks()
        .fold(command, |c, task| c.subcommand(task.eval_command()));
    // The tools' doc comment would otherwise be the command's description.
    EvalTool::augment_subcommands(command)
        .version(env!("CARGO_PKG_VERSION"))
        .about("Evaluate knotfly policies and baselines.")
}

/// Runs `train` on a parsed command line.
pub fn train_matches(
    registry: &Registry,
    matches: &ArgMatches,
    launch: &Launch,
    callbacks: &mut (dyn Callbacks + Send),
) -> Result<TrainSummary, CommandError> {
    let (name, task_matches) = matches
        .subcommand()
        .ok_or_else(|| CommandError::bad_input("no task given"))?;
    let task = registry
        .find(name)
        .ok_or_else(|| CommandError::bad_input(format!("unknown task `{name}`")))?;
    task.train(task_matches, launch, callbacks)
}

/// Runs `train` on `args` (the first is the program's name), with no Ctrl-C handler and no
/// callbacks.
pub fn train<I, T>(registry: &Registry, args: I) -> Result<TrainSummary, CommandError>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    train_launched(registry, args, &Launch::default(), &mut ())
}

/// Runs `train` on `args` (the first is the program's name) as a program launches it: with
/// `launch`'s interrupt flag and configuration text, and `callbacks` (`knotfly.train` in
/// Python).
pub fn train_launched<I, T>(
    registry: &Registry,
    args: I,
    launch: &Launch,
    callbacks: &mut (dyn Callbacks + Send),
) -> Result<TrainSummary, CommandError>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let matches = train_command(registry)
        .try_get_matches_from(args)
        .map_err(CommandError::bad_input)?;
    train_matches(registry, &matches, launch, callbacks)
}

/// Runs `eval` on a parsed command line.
pub fn eval_matches(registry: &Registry, matches: &ArgMatches) -> Result<(), CommandError> {
    if let Some((name, task_matches)) = matches.subcommand()
        && let Some(task) = registry.find(name)
    {
        return task.eval(task_matches);
    }
    match EvalTool::from_arg_matches(matches).map_err(CommandError::bad_input)? {
        EvalTool::TrackerFloor(args) => {
            crate::tracker::floor::run(args).map_err(|e| CommandError::new(e.exit_code(), e))
        }
        EvalTool::Act(args) => crate::act::run(args).map_err(CommandError::bad_input),
        EvalTool::Report(args) => {
            crate::results::run(args, registry).map_err(|e| CommandError::new(e.exit_code(), e))
        }
        EvalTool::Stack(args) => {
            crate::stack::run(args).map_err(|e| CommandError::new(e.exit_code(), e))
        }
    }
}

/// Runs `eval` on `args` (the first is the program's name).
pub fn eval<I, T>(registry: &Registry, args: I) -> Result<(), CommandError>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let matches = eval_command(registry)
        .try_get_matches_from(args)
        .map_err(CommandError::bad_input)?;
    eval_matches(registry, &matches)
}

/// The `train` binary on `registry`: Ctrl-C finishes the current update, writes
/// `checkpoints/last`, flushes TensorBoard and exits with 130.
pub fn train_main(registry: &Registry) -> ExitCode {
    let matches = train_command(registry).get_matches();
    let interrupt = Arc::new(AtomicBool::new(false));
    let flag = interrupt.clone();
    if let Err(e) = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)) {
        eprintln!("train: error: cannot install the Ctrl-C handler: {e}");
        return ExitCode::from(1);
    }
    let launch = Launch {
        interrupt: Some(interrupt),
        config: None,
    };
    match train_matches(registry, &matches, &launch, &mut ()) {
        Ok(summary) if summary.interrupted => ExitCode::from(130),
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("train: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

/// The `eval` binary on `registry`.
pub fn eval_main(registry: &Registry) -> ExitCode {
    let matches = eval_command(registry).get_matches();
    match eval_matches(registry, &matches) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("eval: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
