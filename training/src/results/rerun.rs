//! The recorded tables `eval report --rerun` can produce itself: it trains, evaluates, and
//! rewrites the table's file in docs/recorded/ with the commit and the date.

use super::tables::markdown;
use super::{Provenance, ResultsError};
use crate::output::write_file;
use crate::registry::Registry;
use crate::sanity::{SanitySummary, SanityTask};
use crate::train_flow::Launch;
use knotfly_agents::Policy;
use std::path::{Path, PathBuf};

/// A recorded table that `--rerun` re-runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Rerun {
    /// `train pendulum` on its defaults (seed 1), then 100 held-out episodes of its best
    /// checkpoint: the return, the wall time and the learning curve.
    PendulumTraining,
    /// The same for `train cartpole`.
    CartpoleTraining,
    /// Policy-guided search on the four `default` worlds, K = 1 … 32, with both oracles, one
    /// thread: success and latency (docs/recorded/replanner-candidates.md and its plot).
    ReplannerCandidates,
    /// The knot decision's relocators, `horizon` and `ceiling` on the four `default` worlds and
    /// `thesis` at ρ 0.1, one thread: success, failures and latency
    /// (docs/recorded/replanner-planners.md and its picture).
    ReplannerPlanners,
    /// CL-RRT*, first feasible and rewired to 1,000 samples, on the four `default` worlds and
    /// `thesis` at ρ 0.1, one thread: success, failures, latency and the samples and time to
    /// the first feasible trajectory (docs/recorded/replanner-cl-rrt.md and its picture).
    ReplannerClRrt,
    /// The MPC and the shipped `default` tracker under every plant mismatch case, the first
    /// trajectories of seed 1 (docs/recorded/tracker-mismatch.md).
    TrackerMismatch,
}

impl Rerun {
    /// The table's name (`--rerun` value).
    pub fn name(self) -> &'static str {
        match self {
            Self::PendulumTraining => "pendulum-training",
            Self::CartpoleTraining => "cartpole-training",
            Self::ReplannerCandidates => "replanner-candidates",
            Self::ReplannerPlanners => "replanner-planners",
            Self::ReplannerClRrt => "replanner-cl-rrt",
            Self::TrackerMismatch => "tracker-mismatch",
        }
    }

    /// The file it rewrites in the recorded folder.
    pub fn file_name(self) -> &'static str {
        match self {
            Self::PendulumTraining => "pendulum-training.md",
            Self::CartpoleTraining => "cartpole-training.md",
            Self::ReplannerCandidates => "replanner-candidates.md",
            Self::ReplannerPlanners => "replanner-planners.md",
            Self::ReplannerClRrt => "replanner-cl-rrt.md",
            Self::TrackerMismatch => "tracker-mismatch.md",
        }
    }

    /// Re-runs the table (its evaluations `episodes` long where it has any) and rewrites its
    /// file in `recorded`.
    pub fn run(
        self,
        registry: &Registry,
        provenance: &Provenance,
        recorded: &Path,
        episodes: u64,
    ) -> Result<(), ResultsError> {
        match self {
            Self::PendulumTraining | Self::CartpoleTraining => {
                let task = match self {
                    Self::PendulumTraining => SanityTask::Pendulum,
                    _ => SanityTask::CartPole,
                };
                let text = sanity_training(self, task, registry, provenance)?;
                write_file(&recorded.join(self.file_name()), &text)?;
                Ok(())
            }
            Self::ReplannerCandidates => super::candidates::record(provenance, recorded, episodes),
            Self::ReplannerPlanners => super::planners::record(provenance, recorded, episodes),
            Self::ReplannerClRrt => super::cl_rrt::record(provenance, recorded, episodes),
            // The first trajectories: at most 100 of them.
            Self::TrackerMismatch => {
                super::mismatch::record(provenance, recorded, episodes.min(100))
            }
        }
    }
}

/// `train <task> --seed 1` on its defaults, through `registry`, then 100 episodes (seed 1) of
/// the best checkpoint.
fn sanity_training(
    rerun: Rerun,
    sanity: SanityTask,
    registry: &Registry,
    provenance: &Provenance,
) -> Result<String, ResultsError> {
    let rerun_error = |message: String| ResultsError::Rerun {
        table: rerun.name(),
        message,
    };
    let task = registry
        .find(sanity.name())
        .ok_or_else(|| rerun_error(format!("no task `{}` is registered", sanity.name())))?;
    let out = PathBuf::from("target/results-rerun").join(sanity.name());
    if out.exists() {
        std::fs::remove_dir_all(&out).map_err(|e| rerun_error(e.to_string()))?;
    }
    let args = [sanity.name(), "--seed", "1", "--out"].map(std::ffi::OsString::from);
    let matches = task
        .train_command()
        .try_get_matches_from(args.into_iter().chain([out.clone().into_os_string()]))
        .map_err(|e| rerun_error(e.to_string()))?;
    let summary = task
        .train(&matches, &Launch::default(), &mut ())
        .map_err(|e| rerun_error(e.to_string()))?;
    let policy = Policy::load(&summary.checkpoints.join("best"), sanity.name())
        .map_err(|e| rerun_error(e.to_string()))?;
    let returns = sanity
        .evaluate(&policy, 100, 1)
        .map_err(|e| rerun_error(e.to_string()))?;
    let eval = SanitySummary::new(sanity, "checkpoint", 1, &returns);
    let curve_path = out.join("evaluations.csv");
    let curve = std::fs::read_to_string(&curve_path).map_err(|e| rerun_error(e.to_string()))?;
    let points: Vec<String> = curve
        .lines()
        .filter_map(|line| {
            let mut fields = line.split(',');
            let steps = fields.next()?.parse::<u64>().ok()?;
            let score = fields.nth(1)?.parse::<f64>().ok()?;
            Some(format!("{steps} → {score:.0}"))
        })
        .collect();
    let table = markdown(
        &["what", "measured"],
        &[
            vec![
                "mean return of the best checkpoint, 100 episodes (seed 1)".into(),
                format!("{:.1} ± {:.1}", eval.mean_return, eval.std_return),
            ],
            vec!["steps trained".into(), summary.steps.to_string()],
            vec![
                "wall time".into(),
                format!(
                    "{:.1} s ({:.0} steps/s; rollout {:.1} s, PPO update {:.1} s)",
                    summary.seconds,
                    summary.steps_per_second(),
                    summary.rollout_seconds,
                    summary.update_seconds
                ),
            ],
        ],
    );
    let (name, kind) = (
        sanity.name(),
        match sanity {
            SanityTask::Pendulum => "PPO's sanity task",
            SanityTask::CartPole => "PPO's sanity task for discrete actions (a categorical policy)",
        },
    );
    Ok(format!(
        "## {}: training on the shipped defaults\n\n\
         Recorded at commit `{}` ({}), {}-core machine: `cargo run --release --bin eval -- report --rerun {}` \
         (the same as `cargo run --release --bin train -- {name} --seed 1`, then `eval {name} --checkpoint <run>/checkpoints/best --episodes 100`)\n\n\
         {kind}; the target is a mean return of at least {}.\n\n\
         {table}\n\
         Learning curve (steps → mean return on 100 held-out episodes): {}.\n",
        sanity.gymnasium_id(),
        provenance.commit,
        provenance.date,
        provenance.cores,
        rerun.name(),
        return_text(sanity.target_return()),
        points.join(" · ")
    ))
}

/// A return as the recorded tables write it (a true minus sign).
fn return_text(value: f64) -> String {
    format!("{value}").replace('-', "−")
}
