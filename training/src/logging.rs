//! What a training run shows and records: TensorBoard event files (tensorboard-rs) under the
//! run directory with the metric names SB3 and CleanRL use, an indicatif progress bar (steps,
//! SPS, mean return), and `evaluations.csv` (the learning curve: steps, wall seconds, score,
//! and the seconds spent training, rollouts and updates, without the evaluations).

use indicatif::{ProgressBar, ProgressStyle};
use knotfly_agents::UpdateReport;
use std::io::Write;
use std::path::{Path, PathBuf};
use tensorboard_rs::summary_writer::SummaryWriter;

/// One held-out evaluation: what the run records, and what
/// [`crate::trainer::Callbacks::after_evaluation`] sees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluation {
    /// The run's global step.
    pub step: u64,
    /// This process's wall seconds so far, evaluations included.
    pub seconds: f64,
    /// The run's seconds in rollouts and PPO updates so far, evaluations excluded (a resumed
    /// run counts those before the resume too).
    pub training_seconds: f64,
    pub score: f64,
    /// The best score of the run so far (this one included).
    pub best: f64,
    /// Whether this score is the new best (`checkpoints/best` was just written).
    pub improved: bool,
}

/// The run's loggers.
pub struct RunLog {
    tensorboard: SummaryWriter,
    progress: ProgressBar,
    curve: std::fs::File,
    curve_path: PathBuf,
    recent_returns: Vec<f64>,
}

impl RunLog {
    /// Opens the loggers in `dir` (created if needed) for a run of `total_steps` steps.
    pub fn open(dir: &Path, total_steps: u64, start_step: u64) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        let curve_path = dir.join("evaluations.csv");
        let fresh = !curve_path.exists();
        let mut curve = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&curve_path)?;
        if fresh {
            writeln!(curve, "steps,seconds,score,training_seconds")?;
        }
        let progress = ProgressBar::new(total_steps);
        progress.set_style(
            ProgressStyle::with_template(
                "{bar:30} {pos}/{len} steps  {msg}  [{elapsed_precise}, eta {eta}]",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        progress.set_position(start_step);
        Ok(Self {
            tensorboard: SummaryWriter::new(dir),
            progress,
            curve,
            curve_path,
            recent_returns: Vec::new(),
        })
    }

    /// Records one PPO update.
    pub fn update(&mut self, report: &UpdateReport, sps: f64) {
        let step = report.global_step as usize;
        let tb = &mut self.tensorboard;
        for e in &report.episodes {
            tb.add_scalar("charts/episodic_return", e.episode_return as f32, step);
            tb.add_scalar("charts/episodic_length", e.length as f32, step);
        }
        let scalars = [
            ("charts/learning_rate", report.learning_rate),
            ("charts/SPS", sps),
            ("losses/value_loss", report.value_loss),
            ("losses/policy_loss", report.policy_loss),
            ("losses/entropy", report.entropy),
            ("losses/old_approx_kl", report.old_approx_kl),
            ("losses/approx_kl", report.approx_kl),
            ("losses/clipfrac", report.clip_fraction),
            ("losses/explained_variance", report.explained_variance),
            ("losses/grad_norm", report.grad_norm),
            ("train/std", report.std),
            ("time/rollout_seconds", report.rollout_seconds),
            ("time/update_seconds", report.update_seconds),
        ];
        for (tag, value) in scalars {
            // A categorical policy has no σ (its `std` is NaN): nothing to chart.
            if tag == "train/std" && value.is_nan() {
                continue;
            }
            tb.add_scalar(tag, value as f32, step);
        }
        self.recent_returns
            .extend(report.episodes.iter().map(|e| e.episode_return));
        let keep = self.recent_returns.len().saturating_sub(100);
        self.recent_returns.drain(..keep);
        let mean =
            self.recent_returns.iter().sum::<f64>() / self.recent_returns.len().max(1) as f64;
        self.progress.set_position(report.global_step);
        self.progress
            .set_message(format!("SPS {sps:.0}  mean return {mean:.2}"));
    }

    /// Mean return of the last 100 training episodes.
    fn mean_recent_return(&self) -> f64 {
        self.recent_returns.iter().sum::<f64>() / self.recent_returns.len().max(1) as f64
    }

    /// Records a held-out evaluation.
    pub fn evaluation(&mut self, evaluation: &Evaluation, label: &str) -> std::io::Result<()> {
        let Evaluation {
            step,
            seconds,
            score,
            best,
            training_seconds,
            ..
        } = *evaluation;
        self.tensorboard
            .add_scalar(&format!("eval/{label}"), score as f32, step as usize);
        writeln!(
            self.curve,
            "{step},{seconds:.2},{score},{training_seconds:.3}"
        )?;
        let line = format!(
            "step {step:>9}  {seconds:>7.1} s  train return {:.3}  eval {label} {score:.4}  (best {best:.4})",
            self.mean_recent_return()
        );
        if self.progress.is_hidden() {
            println!("{line}");
        } else {
            self.progress.println(line);
        }
        Ok(())
    }

    /// Where the learning curve is written.
    pub fn curve_path(&self) -> &Path {
        &self.curve_path
    }

    /// Flushes the event file and closes the progress bar.
    pub fn finish(&mut self) {
        self.tensorboard.flush();
        self.progress.finish();
    }
}
