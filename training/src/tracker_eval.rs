//! `eval tracker` (SPEC §10, thesis §4.5.3): Monte-Carlo tracking of random feasible
//! trajectories by one or more controllers, and the Table 4.3 summary.
//!
//! Episode i of run seed S flies the trajectory drawn by `TrackerEnv::reset(Some(derive(S, i)))`,
//! so every controller meets the same trajectories, and the episodes run in parallel (rayon)
//! with results collected in episode order: the numbers do not depend on the thread count.
//! RMS values are over all agent steps (after each step) of all episodes, terminated ones
//! included up to their last step.

use crate::report::{plot_error, write_file};
use crate::tracker_plot;
use clap::ValueEnum;
use knotfly_envs::env::{Env, EnvError};
use knotfly_envs::seeding::derive;
use knotfly_envs::tracker::{OBSERVATION_DIM, TrackerConfig, TrackerConfigError, TrackerEnv};
use knotfly_policies::FastPolicy;
use knotfly_policies::checkpoint::ATTITUDE_LQR_BASE;
use knotfly_policies::tracker::{
    AttitudeLqr, ControllerError, ControllerInput, FlatnessConfig, FlatnessController,
    TrackerController, TrainedTracker,
};
use rayon::prelude::*;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;

/// A tracker controller `eval tracker` can build by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TrackerControllerKind {
    /// Flatness-based LQR, tuned (the shipped baseline).
    Lqr,
    /// Flatness-based LQI, tuned (the shipped baseline).
    Lqi,
    /// The thesis's LQR: Bryson's rule, acceleration feed-forward only.
    LqrBryson,
    /// The thesis's LQI: Bryson's rule, acceleration feed-forward only.
    LqiBryson,
    /// The LQR on the attitude-loop model with its inverting feed-forward, tuned (beyond the
    /// thesis; the residual policy's base).
    LqrAttitude,
}

impl TrackerControllerKind {
    pub fn name(self) -> &'static str {
        match self {
            Self::Lqr => "lqr",
            Self::Lqi => "lqi",
            Self::LqrBryson => "lqr-bryson",
            Self::LqiBryson => "lqi-bryson",
            Self::LqrAttitude => ATTITUDE_LQR_BASE,
        }
    }

    /// A fresh controller for task `cfg`.
    pub fn build(self, cfg: &TrackerConfig) -> Result<Box<dyn TrackerController>, ControllerError> {
        let flatness = match self {
            Self::Lqr => FlatnessConfig::lqr_tuned(),
            Self::Lqi => FlatnessConfig::lqi_tuned(),
            Self::LqrBryson => FlatnessConfig::lqr_bryson(),
            Self::LqiBryson => FlatnessConfig::lqi_bryson(),
            Self::LqrAttitude => return Ok(Box::new(AttitudeLqr::tuned(cfg)?)),
        };
        Ok(Box::new(FlatnessController::new(
            self.name(),
            flatness,
            cfg,
        )?))
    }
}

/// `eval tracker` options.
#[derive(Debug, clap::Args)]
pub struct TrackerArgs {
    /// Controllers to compare on the same trajectories (repeat, or a comma list; `--policy` is
    /// SPEC §10's name for it). Default: lqr, lqi and lqr-attitude, plus the shipped default policy
    /// (policies/pretrained/tracker) when no --checkpoint is given.
    #[arg(long, visible_alias = "policy", value_enum, value_delimiter = ',')]
    pub controller: Vec<TrackerControllerKind>,
    /// A checkpoint written by `train tracker`, flown on the same trajectories as the
    /// controllers (row `ppo` of the table).
    #[arg(long)]
    pub checkpoint: Option<std::path::PathBuf>,
    /// Number of random trajectories.
    #[arg(long, default_value_t = 500, value_parser = clap::value_parser!(u64).range(1..))]
    pub episodes: u64,
    /// Run seed: trajectory i is drawn from (seed, i).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the SPEC §10 summary: one object for one controller, an array of them for several.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Draw one trajectory (reference vs flown, and the error over time) as SVG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Which episode --plot draws.
    #[arg(long, default_value_t = 0)]
    pub plot_episode: u64,
    /// Fraction in (0, 1] of the drag-limited acceleration a_max(v) (4.15) the trajectories use
    /// (1 = the thesis's limit).
    #[arg(long, default_value_t = 1.0)]
    pub limit_fraction: f64,
    /// The roll and pitch command bound in degrees (30 = the thesis's). A what-if for the
    /// classical controllers: a trained policy keeps the bound it was trained with only when
    /// this is 30.
    #[arg(long, default_value_t = 30.0)]
    pub action_limit_deg: f64,
}

/// What can go wrong in `eval tracker`.
#[derive(Debug, thiserror::Error)]
pub enum TrackerEvalError {
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    #[error("invalid tracker configuration: {0}")]
    Config(#[from] TrackerConfigError),
    #[error("controller: {0}")]
    Controller(#[from] ControllerError),
    #[error("environment: {0}")]
    Env(#[from] EnvError),
    #[error(transparent)]
    Output(#[from] crate::report::OutputError),
}

impl TrackerEvalError {
    /// 2 for bad input (SPEC §10), 1 for a failure during the simulation.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Controller(_) | Self::Env(_) => 1,
            _ => 2,
        }
    }
}

/// One sample of a recorded episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TracePoint {
    pub time: f64,
    pub reference: [f64; 2],
    pub position: [f64; 2],
    /// (Pₓ−x, P_y−y, Ṗₓ−ẋ, Ṗ_y−ẏ).
    pub errors: [f64; 4],
}

/// One flown trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeResult {
    pub episode: u64,
    /// Σ over steps of each squared error (Pₓ−x, P_y−y, Ṗₓ−ẋ, Ṗ_y−ẏ).
    pub sum_squares: [f64; 4],
    pub steps: u64,
    pub terminated: bool,
    pub total_reward: f64,
    /// Every step, when recorded.
    pub trace: Option<Vec<TracePoint>>,
}

/// Flies episode `episode` of run `seed` with `controller`.
pub fn run_episode(
    cfg: &TrackerConfig,
    controller: &mut dyn TrackerController,
    seed: u64,
    episode: u64,
    record: bool,
) -> Result<EpisodeResult, TrackerEvalError> {
    let mut env = TrackerEnv::new(cfg.clone(), 0)?;
    let mut obs = [0f32; OBSERVATION_DIM];
    env.reset(Some(derive(seed, episode)), &mut obs)?;
    controller.reset();
    let trajectory = env.trajectory().cloned().ok_or(EnvError::NotReset)?;
    let mut result = EpisodeResult {
        episode,
        sum_squares: [0.0; 4],
        steps: 0,
        terminated: false,
        total_reward: 0.0,
        trace: record.then(Vec::new),
    };
    loop {
        let state = env.snapshot().ok_or(EnvError::NotReset)?;
        let input = ControllerInput {
            observation: &obs,
            state: &state,
            trajectory: &trajectory,
        };
        let [roll, pitch] = controller.command(&input)?;
        let step = env.step(&[roll as f32, pitch as f32], &mut obs)?;
        let after = env.snapshot().ok_or(EnvError::NotReset)?;
        let errors = after.errors();
        for (s, e) in result.sum_squares.iter_mut().zip(errors) {
            *s += e * e;
        }
        result.steps += 1;
        result.total_reward += step.reward;
        if let Some(trace) = result.trace.as_mut() {
            trace.push(TracePoint {
                time: after.time,
                reference: [after.reference.position.x, after.reference.position.y],
                position: [after.body.position.x, after.body.position.y],
                errors,
            });
        }
        if step.terminated || step.truncated {
            result.terminated = step.terminated;
            return Ok(result);
        }
    }
}

/// Flies `episodes` trajectories in parallel, each with a fresh controller from `make`;
/// records the trace of `record_episode`.
pub fn evaluate_tracker<F>(
    cfg: &TrackerConfig,
    make: F,
    episodes: u64,
    seed: u64,
    record_episode: Option<u64>,
) -> Result<Vec<EpisodeResult>, TrackerEvalError>
where
    F: Fn() -> Result<Box<dyn TrackerController>, ControllerError> + Sync,
{
    cfg.validate()?;
    (0..episodes)
        .into_par_iter()
        .map(|episode| {
            let mut controller = make()?;
            run_episode(
                cfg,
                controller.as_mut(),
                seed,
                episode,
                record_episode == Some(episode),
            )
        })
        .collect()
}

/// RMS errors of Table 4.3.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Rms {
    pub x_cm: f64,
    pub y_cm: f64,
    pub vx_mps: f64,
    pub vy_mps: f64,
}

/// The SPEC §10 tracker summary object.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrackerSummary {
    pub task: &'static str,
    pub controller: String,
    pub episodes: u64,
    pub seed: u64,
    pub rms: Rms,
    /// Episodes that left the box (or lost attitude).
    pub terminated: u64,
}

impl TrackerSummary {
    pub fn new(controller: &str, seed: u64, results: &[EpisodeResult]) -> Self {
        let mut sums = [0.0; 4];
        let mut steps = 0u64;
        for r in results {
            for (s, v) in sums.iter_mut().zip(r.sum_squares) {
                *s += v;
            }
            steps += r.steps;
        }
        let rms = sums.map(|s| (s / steps.max(1) as f64).sqrt());
        Self {
            task: "tracker",
            controller: controller.to_string(),
            episodes: results.len() as u64,
            seed,
            rms: Rms {
                x_cm: rms[0] * 100.0,
                y_cm: rms[1] * 100.0,
                vx_mps: rms[2],
                vy_mps: rms[3],
            },
            terminated: results.iter().filter(|r| r.terminated).count() as u64,
        }
    }

    /// One number to minimise when tuning: the RMS position error √(x² + y²) in cm.
    pub fn position_cm(&self) -> f64 {
        self.rms.x_cm.hypot(self.rms.y_cm)
    }
}

/// Formats one cell of the table.
type Cell = fn(&TrackerSummary) -> String;

/// Thesis Table 4.3's layout: one row per error, one column per controller.
pub fn table(summaries: &[TrackerSummary]) -> String {
    let mut out = String::new();
    if let Some(first) = summaries.first() {
        let _ = writeln!(
            out,
            "tracker: RMS errors over {} random trajectories (seed {})",
            first.episodes, first.seed
        );
    }
    let _ = write!(out, "  {:<18}", "RMS value");
    for s in summaries {
        let _ = write!(out, " {:>12}", s.controller);
    }
    out.push('\n');
    let rows: [(&str, Cell); 5] = [
        ("|Px - x| [cm]", |s| format!("{:.2}", s.rms.x_cm)),
        ("|Py - y| [cm]", |s| format!("{:.2}", s.rms.y_cm)),
        ("|dPx - vx| [m/s]", |s| format!("{:.3}", s.rms.vx_mps)),
        ("|dPy - vy| [m/s]", |s| format!("{:.3}", s.rms.vy_mps)),
        ("terminated", |s| s.terminated.to_string()),
    ];
    for (label, cell) in rows {
        let _ = write!(out, "  {label:<18}");
        for s in summaries {
            let _ = write!(out, " {:>12}", cell(s));
        }
        out.push('\n');
    }
    out
}

/// Builds a fresh controller for one episode.
pub type Factory<'a> =
    Box<dyn Fn() -> Result<Box<dyn TrackerController>, ControllerError> + Sync + 'a>;

/// `eval tracker`: evaluates every requested controller on the same trajectories, prints the
/// table, writes `--json` and `--plot`.
pub fn run(args: TrackerArgs) -> Result<(), TrackerEvalError> {
    let mut cfg = TrackerConfig::thesis();
    cfg.trajectory.limit_fraction = args.limit_fraction;
    cfg.action_limit = args.action_limit_deg.to_radians();
    cfg.validate()?;
    let started = std::time::Instant::now();
    let record = args.plot.as_ref().map(|_| args.plot_episode);
    let mut summaries = Vec::new();
    let mut traces = Vec::new();
    let checkpoint_error =
        |e: knotfly_policies::CheckpointError| TrackerEvalError::Checkpoint(e.to_string());
    let kinds = if args.controller.is_empty() {
        vec![
            TrackerControllerKind::Lqr,
            TrackerControllerKind::Lqi,
            TrackerControllerKind::LqrAttitude,
        ]
    } else {
        args.controller.clone()
    };
    let policy = match &args.checkpoint {
        Some(dir) => Some((
            FastPolicy::load(dir, "tracker").map_err(checkpoint_error)?,
            "ppo".to_string(),
        )),
        None if args.controller.is_empty() => {
            let shipped = knotfly_policies::pretrained::TRACKER;
            let policy = FastPolicy::new(&shipped.checkpoint().map_err(checkpoint_error)?);
            Some((policy, format!("ppo ({})", shipped.name)))
        }
        None => None,
    };
    let mut controllers: Vec<(String, Factory<'_>)> = Vec::new();
    for kind in &kinds {
        if !controllers.iter().any(|(name, _)| name == kind.name()) {
            let kind = *kind;
            let cfg = &cfg;
            controllers.push((kind.name().to_string(), Box::new(move || kind.build(cfg))));
        }
    }
    if let Some((policy, name)) = policy {
        let tracker = TrainedTracker::new(policy, &cfg)?;
        let make: Factory<'_> =
            Box::new(move || Ok(Box::new(tracker.clone()) as Box<dyn TrackerController>));
        controllers.push((name, make));
    }
    for (name, make) in &controllers {
        let results = evaluate_tracker(&cfg, make, args.episodes, args.seed, record)?;
        summaries.push(TrackerSummary::new(name, args.seed, &results));
        if let Some(r) = results.into_iter().find(|r| r.trace.is_some()) {
            traces.push((name.clone(), r));
        }
    }
    print!("{}", table(&summaries));
    println!(
        "  {:<18} {:.1} s",
        "wall time",
        started.elapsed().as_secs_f64()
    );
    if let Some(path) = &args.json {
        let text = if let [one] = summaries.as_slice() {
            serde_json::to_string_pretty(one)
        } else {
            serde_json::to_string_pretty(&summaries)
        }
        .unwrap_or_default();
        write_file(path, &(text + "\n"))?;
    }
    if let Some(path) = &args.plot {
        tracker_plot::plot_tracking(&traces, path).map_err(|e| plot_error(path, e))?;
    }
    Ok(())
}
