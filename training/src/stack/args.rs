//! `eval stack`'s arguments (docs/cli.md, "eval stack").

use crate::replanner::args::ReplannerPolicy;
use crate::values::parse_density;
use clap::ValueEnum;
use std::path::PathBuf;

/// What flies the plan in the stack.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum StackController {
    /// The shipped stack tracker, `tracker-stack` (a residual on the MPC trained on the stack's
    /// crossings; docs/stack.md, "The stack tracker"), or the checkpoint of --tracker-checkpoint.
    Ppo,
    /// The box-constrained MPC on the attitude-loop model.
    Mpc,
    /// The LQR on the attitude-loop model.
    LqrAttitude,
    /// The shipped direct tracker (no MPC in flight).
    Direct,
    /// The thesis's cascaded "pos+vel" loops (ArduPilot's position and velocity controller).
    CascadePv,
    /// The same with the reference acceleration as feed-forward ("pos+vel+acc").
    CascadePva,
}

impl StackController {
    pub fn name(self) -> &'static str {
        match self {
            StackController::Ppo => "ppo",
            StackController::Mpc => "mpc",
            StackController::LqrAttitude => "lqr-attitude",
            StackController::Direct => "direct",
            StackController::CascadePv => "cascade-pv",
            StackController::CascadePva => "cascade-pva",
        }
    }
}

#[derive(Debug, clap::Args)]
pub struct StackArgs {
    /// The replanner: a baseline instead of a trained policy. With neither --policy nor
    /// --replanner-checkpoint, the shipped `crazyflie` policy flies.
    #[arg(long, value_enum, conflicts_with = "replanner_checkpoint")]
    pub policy: Option<ReplannerPolicy>,
    /// A checkpoint directory written by `train replanner --preset crazyflie`.
    #[arg(long)]
    pub replanner_checkpoint: Option<PathBuf>,
    /// What flies the plan (default: ppo, the shipped stack tracker).
    #[arg(long, value_enum, default_value_t = StackController::Ppo)]
    pub controller: StackController,
    /// A checkpoint directory written by `train tracker` on the `default` preset, flown as
    /// `--controller ppo`.
    #[arg(long)]
    pub tracker_checkpoint: Option<PathBuf>,
    /// Metres added to d_safe for the replanner (default: the calibrated budget,
    /// `knotfly_training::stack::DEFAULT_ERROR_BUDGET_M`).
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub error_budget: Option<f64>,
    /// Obstacle density ρ, obstacles/m² (default: the `crazyflie` preset's, 1.2).
    #[arg(long, value_parser = parse_density)]
    pub density: Option<f64>,
    /// Number of flights (one random forest each).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=crate::values::MAX_EPISODES))]
    pub episodes: u64,
    /// Run seed: flight i uses the forest `eval replanner` draws from (seed, i).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the summary object (docs/cli.md, "JSON summaries") to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write every replan as one JSON line to this file (docs/cli.md, "Traces").
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// Draw one flight (the first, or the one given by --plot-episode) as SVG: the obstacles,
    /// the planned and the flown path, and each replan.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Which episode --plot draws.
    #[arg(long, default_value_t = 0)]
    pub plot_episode: u64,
}
