//! The recorded tables `eval report --rerun` can produce itself: it trains, evaluates, and
//! rewrites the table's file in docs/recorded/ with the commit and the date.

use super::tables::markdown;
use super::{Provenance, ResultsError};
use crate::output::write_file;
use crate::pendulum::{PendulumSummary, evaluate_episodes};
use crate::tasks::Task;
use crate::train::{TrainRun, train};
use knotfly_envs::pendulum::{MAX_EPISODE_STEPS, Pendulum};
use knotfly_envs::replanner::Preset;
use knotfly_policies::Policy;
use std::path::{Path, PathBuf};

/// A recorded table that `--rerun` re-runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Rerun {
    /// `train pendulum` on its defaults (seed 1), then 100 held-out episodes of its best
    /// checkpoint: the return, the wall time and the learning curve.
    PendulumTraining,
}

impl Rerun {
    /// The file it rewrites in the recorded folder.
    pub fn file_name(self) -> &'static str {
        match self {
            Self::PendulumTraining => "pendulum-training.md",
        }
    }

    /// Re-runs the table and rewrites its file in `recorded`.
    pub fn run(self, provenance: &Provenance, recorded: &Path) -> Result<(), ResultsError> {
        let text = match self {
            Self::PendulumTraining => pendulum_training(provenance)?,
        };
        write_file(&recorded.join(self.file_name()), &text)?;
        Ok(())
    }
}

fn rerun_error(message: impl std::fmt::Display) -> ResultsError {
    ResultsError::Rerun {
        table: "pendulum-training",
        message: message.to_string(),
    }
}

fn pendulum_training(provenance: &Provenance) -> Result<String, ResultsError> {
    let out = PathBuf::from("target/results-rerun/pendulum");
    if out.exists() {
        std::fs::remove_dir_all(&out).map_err(rerun_error)?;
    }
    let run = TrainRun {
        task: Task::Pendulum,
        preset: Preset::Default,
        config: Task::Pendulum.default_config(Preset::Default),
        out: out.clone(),
        resume: None,
        stop_after: None,
        interrupt: None,
    };
    // All Burn work runs inside one rayon pool, as `train` runs it.
    let pool = rayon::ThreadPoolBuilder::new()
        .build()
        .map_err(rerun_error)?;
    let summary = pool.install(|| train(&run)).map_err(rerun_error)?;
    let policy =
        Policy::load(&summary.checkpoints.join("best"), "pendulum").map_err(rerun_error)?;
    let returns = evaluate_episodes(
        || Pendulum::new(0),
        &policy,
        100,
        1,
        u64::from(MAX_EPISODE_STEPS),
    )
    .map_err(rerun_error)?;
    let eval = PendulumSummary::new("checkpoint", 1, &returns);
    let curve_path = out.join("evaluations.csv");
    let curve = std::fs::read_to_string(&curve_path).map_err(rerun_error)?;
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
    Ok(format!(
        "## Pendulum-v1: training on the shipped defaults\n\n\
         Recorded at commit `{}` ({}), {}-core machine: `cargo run --release --bin eval -- report --rerun pendulum-training` \
         (the same as `cargo run --release --bin train -- pendulum --seed 1`, then `eval pendulum --checkpoint <run>/checkpoints/best --episodes 100`)\n\n\
         PPO's sanity task; the bar is a mean return of at least −200.\n\n\
         {table}\n\
         Learning curve (steps → mean return on 100 held-out episodes): {}.\n",
        provenance.commit,
        provenance.date,
        provenance.cores,
        points.join(" · ")
    ))
}
