//! The `eval` command line (docs/cli.md). Every error exits with code 2 and a message on stderr.

use clap::{Parser, Subcommand, ValueEnum};
use knotfly_envs::replanner::Preset;
use knotfly_envs::tracker::TrackerPreset;
use knotfly_policies::replanner::{Ceiling, Horizon};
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

/// `eval pendulum` and `eval cartpole` options.
#[derive(Debug, clap::Args)]
pub struct SanityArgs {
    /// A checkpoint directory written by `train pendulum` (`train cartpole`).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Number of episodes.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=crate::tasks::MAX_EPISODES))]
    pub episodes: u64,
    /// Run seed: episode i starts from the state drawn with seed (seed, i).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the summary object (docs/cli.md, "JSON summaries") to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

#[derive(Debug, clap::Args)]
pub struct ActArgs {
    /// A checkpoint directory.
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// The raw (unnormalised) observation, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        // `--obs -1,2,3`: "-1,2,3" is no number, so allow_negative_numbers alone refuses it.
        allow_hyphen_values = true,
        required = true
    )]
    pub obs: Vec<f32>,
}

/// A replanner baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ReplannerPolicy {
    /// Push the new control point away from the obstacle by the missing clearance.
    Heuristic,
    /// The same displacement at the inserted knot, shaped over the moved points for the least
    /// squared jerk (beyond the thesis; docs/replanner.md, "Baselines").
    SmoothHeuristic,
    /// Search (CEM + pattern search) for the best feasible relocation.
    Oracle,
    /// The same search for the feasible relocation with the largest constraint margin.
    MarginOracle,
    /// Optimise every control point of the sensed horizon (beyond the thesis; docs/replanner.md,
    /// "Horizon optimizer").
    Horizon,
    /// Plan the whole crossing knowing every obstacle from the start, with no sensor: the
    /// whole-forest ceiling (docs/replanner.md, "Whole-forest ceiling").
    Ceiling,
}

impl ReplannerPolicy {
    pub fn name(self) -> &'static str {
        self.agent().name()
    }

    pub fn agent(self) -> crate::replanner::eval::ReplannerAgent<'static> {
        match self {
            ReplannerPolicy::Heuristic => crate::replanner::eval::ReplannerAgent::Heuristic,
            ReplannerPolicy::SmoothHeuristic => {
                crate::replanner::eval::ReplannerAgent::SmoothHeuristic
            }
            ReplannerPolicy::Oracle => crate::replanner::eval::ReplannerAgent::Oracle,
            ReplannerPolicy::MarginOracle => crate::replanner::eval::ReplannerAgent::MarginOracle,
            ReplannerPolicy::Horizon => {
                crate::replanner::eval::ReplannerAgent::Horizon(Horizon::default())
            }
            ReplannerPolicy::Ceiling => {
                crate::replanner::eval::ReplannerAgent::Ceiling(Ceiling::default())
            }
        }
    }
}

#[derive(Debug, clap::Args)]
pub struct ReplannerArgs {
    /// Baseline to evaluate instead of a trained policy. With neither --policy nor
    /// --checkpoint, the shipped default policy of the preset (policies/pretrained/) flies.
    #[arg(long, value_enum, conflicts_with = "checkpoint")]
    pub policy: Option<ReplannerPolicy>,
    /// A checkpoint directory written by `train replanner`.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// World preset (default: the checkpoint's, else `default`; also picks the shipped policy).
    #[arg(long, value_parser = parse_preset)]
    pub preset: Option<Preset>,
    /// Obstacle density ρ, obstacles/m² (default: the preset's, 0.1).
    #[arg(long, value_parser = parse_density)]
    pub density: Option<f64>,
    /// Number of flights (one random forest each).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=crate::tasks::MAX_EPISODES))]
    pub episodes: u64,
    /// Run seed: flight i uses a forest drawn from (seed, i).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the summary object (docs/cli.md, "JSON summaries") to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write every replan as one JSON line to this file.
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// Draw one flight (the first episode, or the one given by --plot-episode) as SVG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Which episode --plot draws.
    #[arg(long, default_value_t = 0)]
    pub plot_episode: u64,
    /// Policy-guided search: a trained policy proposes its mean action and K − 1 samples of its
    /// Gaussian, and the best one that passes the exact check flies (1..=64; 1: the policy
    /// alone; default: knotfly_policies::replanner::DEFAULT_CANDIDATES).
    #[arg(long, value_name = "K")]
    pub candidates: Option<usize>,
    /// Check all K and fly the passing candidate with the highest reward (least agility cost)
    /// or the largest safety margin (default: the first that passes flies).
    #[arg(long, value_enum)]
    pub candidate_ranking: Option<CandidateRanking>,
    /// The candidates' standard deviation in units of the policy's own σ (default: 1).
    #[arg(long, value_name = "S")]
    pub candidate_spread: Option<f32>,
    /// Stop checking candidates at the first that passes with at least this safety margin (1:
    /// 10 cm from every inflated obstacle and 10 % from every limit; 0: the first that passes,
    /// the default; with --candidate-ranking and no stop margin, all K are checked).
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub candidate_stop_margin: Option<f64>,
    /// Where no candidate passes: up to N Newton steps toward the feasible set from the policy's
    /// mean, checked as one more candidate (0..=32; 0: none).
    #[arg(long, value_name = "N")]
    pub candidate_newton_steps: Option<usize>,
    /// `--policy horizon|ceiling`: L-BFGS iterations per solve (1..=10000; default: the
    /// planner's, 60 for horizon, 200 for ceiling).
    #[arg(long, value_name = "N")]
    pub plan_iterations: Option<usize>,
    /// `--policy horizon|ceiling`: solves per replan, each from one choice of sides of the
    /// conflict groups (1..=4096; default: the planner's, 6 for horizon, 48 for ceiling).
    #[arg(long, value_name = "N")]
    pub plan_solves: Option<usize>,
}

/// `--candidate-ranking`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CandidateRanking {
    Reward,
    Margin,
}

impl From<CandidateRanking> for knotfly_envs::replanner::Objective {
    fn from(r: CandidateRanking) -> Self {
        match r {
            CandidateRanking::Reward => Self::Reward,
            CandidateRanking::Margin => Self::Margin,
        }
    }
}

/// `eval tracker` options.
#[derive(Debug, clap::Args)]
pub struct TrackerArgs {
    /// Controllers to compare on the same trajectories (repeat, or a comma list; `--policy` is
    /// the name docs/cli.md gives it). Default: lqr, lqi, lqr-attitude and mpc, plus, when no
    /// --checkpoint is given, the shipped policy of the preset (policies/pretrained/tracker-default
    /// or policies/pretrained/tracker-thesis).
    #[arg(long, visible_alias = "policy", value_enum, value_delimiter = ',')]
    pub controller: Vec<crate::tracker::eval::TrackerControllerKind>,
    /// A checkpoint written by `train tracker`, flown on the same trajectories as the
    /// controllers (row `ppo` of the table).
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Tracker preset, `thesis` or `default` (default: the checkpoint's, else `default`). A
    /// checkpoint of another preset is refused.
    #[arg(long, value_parser = parse_tracker_preset)]
    pub preset: Option<TrackerPreset>,
    /// Number of random trajectories.
    #[arg(long, default_value_t = 500, value_parser = clap::value_parser!(u64).range(1..=crate::tasks::MAX_EPISODES))]
    pub episodes: u64,
    /// Run seed: trajectory i is drawn from (seed, i).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the summary (docs/cli.md, "JSON summaries"): one object for one controller, an array of them for several.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Draw one trajectory (reference vs flown, and the error over time) as SVG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Which episode --plot draws.
    #[arg(long, default_value_t = 0)]
    pub plot_episode: u64,
    /// Fraction in (0, 1] of the trajectories' acceleration envelope they use (default: the
    /// preset's, 1 on `thesis` — the drag-limited a_max(v) of (4.15) — and 0.9 on `default`).
    #[arg(long)]
    pub limit_fraction: Option<f64>,
    /// The roll and pitch command bound in degrees (default 30, both presets; on `default` the
    /// trajectories' tilt cap follows it). A what-if for the classical controllers: a trained
    /// policy keeps the bound it was trained with only when this is 30.
    #[arg(long)]
    pub action_limit_deg: Option<f64>,
}

/// `eval tracker-floor` options.
#[derive(Debug, clap::Args)]
pub struct TrackerFloorArgs {
    /// Tracker preset, `thesis` or `default`.
    #[arg(long, value_parser = parse_tracker_preset, default_value = "default")]
    pub preset: TrackerPreset,
    /// Number of trajectories: the first N that `eval tracker --seed S` flies.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=crate::tasks::MAX_EPISODES))]
    pub episodes: u64,
    /// Run seed: trajectory i is drawn from (seed, i).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Gauss-Newton rounds at most on the simulator (each measures the response once; the
    /// search stops earlier when a round finds no improvement).
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u64).range(1..))]
    pub rounds: u64,
    /// Fraction in (0, 1] of the trajectories' acceleration envelope they use (default: the
    /// preset's, 1 on `thesis` and 0.9 on `default`).
    #[arg(long)]
    pub limit_fraction: Option<f64>,
    /// Write the report (docs/cli.md, "JSON summaries") to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// `eval report` options.
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// A few episodes per evaluation (proves the command works; the numbers mean little).
    #[arg(long)]
    pub quick: bool,
    /// Episodes per evaluation (default: 500, or 4 with --quick).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=crate::tasks::MAX_EPISODES))]
    pub episodes: Option<u64>,
    /// Where the results document goes (default: docs/results.md, or
    /// target/results-quick/results.md with --quick).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The README whose results block (between `<!-- results:begin -->` and
    /// `<!-- results:end -->`) is regenerated; not touched with --quick unless given.
    #[arg(long)]
    pub readme: Option<PathBuf>,
    /// The folder of recorded tables (one Markdown file each) included as they are.
    #[arg(long, default_value = "docs/recorded")]
    pub recorded: PathBuf,
    /// Also write every evaluation's JSON summary (as `eval --json` writes it) into this folder.
    #[arg(long)]
    pub json_dir: Option<PathBuf>,
    /// Re-run recorded tables that need training, and rewrite their files: a comma list of
    /// `pendulum-training` and `cartpole-training` (about 20 s each on 2 cores).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub rerun: Vec<crate::results::Rerun>,
}

fn parse_preset(s: &str) -> Result<Preset, String> {
    s.parse::<Preset>().map_err(|e| e.to_string())
}

fn parse_device(s: &str) -> Result<knotfly_agents::ComputeDevice, String> {
    s.parse()
        .map_err(|e: knotfly_agents::DeviceError| e.to_string())
}

fn parse_tracker_preset(s: &str) -> Result<TrackerPreset, String> {
    s.parse::<TrackerPreset>().map_err(|e| e.to_string())
}

fn parse_density(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() && (0.0..=2.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("density {v} must be in [0, 2] obstacles/m²"))
    }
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
    /// TOML file overriding the task's default hyper-parameters.
    #[arg(long, conflicts_with = "resume")]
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
