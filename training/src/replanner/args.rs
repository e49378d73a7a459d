//! `eval replanner`'s arguments (docs/cli.md): the baselines and planners `--policy` names, and
//! the options of the flights, the policy-guided search and the planners.

use crate::values::{parse_decision, parse_density, parse_preset};
use clap::ValueEnum;
use knotfly_envs::replanner::{DecisionKind, ReplannerPreset};
use knotfly_policies::replanner::{Ceiling, ClRrt, Horizon};
use std::path::PathBuf;
use std::sync::LazyLock;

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
    /// Closed-loop RRT* over the sensed obstacles, its first feasible trajectory flown (the
    /// thesis's comparison, §3.5.2; docs/replanner.md, "CL-RRT*").
    ClRrt,
}

/// `--policy cl-rrt` on its defaults.
static DEFAULT_CL_RRT: LazyLock<ClRrt> = LazyLock::new(ClRrt::default);

impl ReplannerPolicy {
    pub fn name(self) -> &'static str {
        self.agent().name()
    }

    /// Whether it plans the whole remaining flight (`horizon`, `ceiling`, `cl-rrt`) rather
    /// than relocating the knot decision's points.
    pub fn plans_whole_horizon(self) -> bool {
        matches!(
            self,
            ReplannerPolicy::Horizon | ReplannerPolicy::Ceiling | ReplannerPolicy::ClRrt
        )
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
            ReplannerPolicy::ClRrt => {
                crate::replanner::eval::ReplannerAgent::ClRrt(&DEFAULT_CL_RRT)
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
    pub preset: Option<ReplannerPreset>,
    /// The decision the policy flies, `knot` or `horizon` (default: the checkpoint's; with no
    /// checkpoint, the shipped policy of that decision; docs/replanner.md, "The horizon
    /// decision"). A checkpoint trained for the other decision is refused.
    #[arg(long, value_parser = parse_decision)]
    pub decision: Option<DecisionKind>,
    /// Obstacle density ρ, obstacles/m² (default: the preset's, 0.1).
    #[arg(long, value_parser = parse_density)]
    pub density: Option<f64>,
    /// Number of flights (one random forest each).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=crate::values::MAX_EPISODES))]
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
    /// `--policy cl-rrt`: samples one replan may draw before it gives up (1..=100000; default
    /// 2000).
    #[arg(long, value_name = "N")]
    pub plan_samples: Option<usize>,
    /// `--policy cl-rrt`: after the first feasible trajectory, go on growing and rewiring the
    /// tree to N samples in all and fly the cheapest (1..=100000; default: the first feasible
    /// flies).
    #[arg(long, value_name = "N")]
    pub rewire_samples: Option<usize>,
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
