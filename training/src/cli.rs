//! The `eval` command line (docs/cli.md). Every error exits with code 2 and a message on stderr.

use crate::act::ActArgs;
use crate::replanner::args::ReplannerArgs;
use crate::results::args::ReportArgs;
use crate::sanity::SanityArgs;
use crate::tracker::args::{TrackerArgs, TrackerFloorArgs};
use crate::values::{parse_decision, parse_device, parse_preset};
use clap::{Parser, Subcommand};
use knotfly_envs::replanner::Preset;
use std::path::PathBuf;

/// Evaluate knotfly policies and baselines.
#[derive(Debug, Parser)]
#[command(name = "eval", version, about)]
pub struct EvalCli {
    #[command(subcommand)]
    pub task: EvalTask,
}

#[derive(Debug, Subcommand)]
pub enum EvalTask {
    /// Closed-loop forest flights with a replanning policy (thesis §3.5).
    #[command(allow_negative_numbers = true)]
    Replanner(ReplannerArgs),
    /// Monte-Carlo trajectory tracking by LQR/LQI baselines (thesis §4.5, Table 4.3).
    #[command(allow_negative_numbers = true)]
    Tracker(TrackerArgs),
    /// The tracker's whole-future floor: the best commands found on the simulator with the
    /// whole reference known, beside the attitude-loop model's bound (docs/tracker.md, "What
    /// limits tracking").
    #[command(allow_negative_numbers = true)]
    TrackerFloor(TrackerFloorArgs),
    /// Pendulum-v1 episodes under a trained policy's deterministic actions.
    #[command(allow_negative_numbers = true)]
    Pendulum(SanityArgs),
    /// CartPole-v1 episodes under a trained policy's deterministic actions.
    #[command(allow_negative_numbers = true)]
    Cartpole(SanityArgs),
    /// Print a checkpoint's deterministic action for one observation (for a discrete policy:
    /// the action's index).
    Act(ActArgs),
    /// Re-evaluate the shipped policies and every baseline and write docs/results.md.
    Report(ReportArgs),
}

/// Train a PPO agent (docs/cli.md).
#[derive(Debug, Parser)]
// Negative numbers reach the value parsers (and get "invalid value '-5' for '--steps'"), not
// clap's "unexpected argument '-5'" with a tip that does not help.
#[command(name = "train", version, about, allow_negative_numbers = true)]
pub struct TrainCli {
    /// What to train.
    #[arg(value_enum)]
    pub task: crate::tasks::Task,
    /// World preset, `thesis` or `default` (replanner and tracker; default `default`, or the
    /// resumed checkpoint's).
    #[arg(long, value_parser = parse_preset)]
    pub preset: Option<Preset>,
    /// The replanner's decision, `knot` or `horizon` (default: the preset's, or the resumed
    /// checkpoint's; docs/replanner.md, "The horizon decision").
    #[arg(long, value_parser = parse_decision)]
    pub decision: Option<knotfly_envs::replanner::DecisionKind>,
    /// Environment steps to train for (overrides the config).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=knotfly_agents::config::MAX_TOTAL_STEPS))]
    pub steps: Option<u64>,
    /// Parallel environments (overrides the config).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=knotfly_agents::config::MAX_ENVS as u64))]
    pub envs: Option<u64>,
    /// Run seed (overrides the config).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run directory (default: `runs/<task>-<unix time>`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// TOML file overriding the task's default hyper-parameters. With --resume it must give the
    /// saved run's configuration, and may change only the total steps.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Train into an --out that already holds a run: that run is moved aside to
    /// `<out>.previous-<n>` first (without it, such an --out is refused).
    #[arg(long, conflicts_with = "resume")]
    pub overwrite: bool,
    /// Continue the run saved in this checkpoint directory (e.g. runs/X/checkpoints/last), with
    /// its saved configuration; --steps may raise the total (the learning-rate schedule then
    /// follows the new total).
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// Where Burn trains: `cpu`, `wgpu` or `cuda` (the GPU ones need the binary built with the
    /// `wgpu` or `cuda` feature; docs/training.md, "Devices").
    #[arg(long, value_parser = parse_device, default_value = "cpu")]
    pub device: knotfly_agents::ComputeDevice,
}
