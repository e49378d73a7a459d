//! `eval tracker`'s and `eval tracker-floor`'s arguments (docs/cli.md).

use crate::values::parse_tracker_preset;
use knotfly_envs::tracker::TrackerPreset;
use std::path::PathBuf;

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
    #[arg(long, default_value_t = 500, value_parser = clap::value_parser!(u64).range(1..=crate::values::MAX_EPISODES))]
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
    /// Plant mismatch cases to fly, each with its own table (repeat, or a comma list; `all` for
    /// every case): nominal, mass-0.85, mass-1.15, drag-0.5, drag-2, thrust-0.9, thrust-1.1,
    /// latency-1, latency-2, motor-lag-20ms, motor-lag-50ms, noise (docs/tracker.md, "Plant
    /// mismatch"). Default: nominal.
    #[arg(long, value_parser = crate::values::parse_mismatch, value_delimiter = ',')]
    pub mismatch: Vec<Vec<knotfly_envs::tracker::MismatchCase>>,
}

/// `eval tracker-floor` options.
#[derive(Debug, clap::Args)]
pub struct TrackerFloorArgs {
    /// Tracker preset, `thesis` or `default`.
    #[arg(long, value_parser = parse_tracker_preset, default_value = "default")]
    pub preset: TrackerPreset,
    /// Number of trajectories: the first N that `eval tracker --seed S` flies.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=crate::values::MAX_EPISODES))]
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
