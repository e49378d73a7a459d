//! The tracker's Monte-Carlo evaluation (thesis §4.5.3): random feasible trajectories flown by
//! one or more controllers.
//!
//! Episode i of run seed S flies the trajectory drawn by `TrackerEnv::reset(Some(derive(S, i)))`,
//! so every controller meets the same trajectories, and the episodes run in parallel (rayon)
//! with results collected in episode order: the numbers do not depend on the thread count.

use clap::ValueEnum;
use knotfly_envs::env::{Env, EnvError};
use knotfly_envs::seeding::derive;
use knotfly_envs::tracker::{TrackerConfig, TrackerConfigError, TrackerEnv, TrackerTrajectory};
use knotfly_policies::FastPolicy;
use knotfly_policies::checkpoint::{ATTITUDE_LQR_BASE, MPC_BASE};
use knotfly_policies::tracker::{
    AttitudeLqr, Cascade, ControllerError, ControllerInput, FlatnessConfig, FlatnessController,
    Mpc, TrackerController, TrainedTracker,
};
use rayon::prelude::*;
use serde::Serialize;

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
    /// The thesis's LQR as it built it (acceleration feed-forward only), its weights chosen for
    /// the lowest error without terminations.
    LqrThesis,
    /// The thesis's LQI as it built it, its weights chosen as for `lqr-thesis`.
    LqiThesis,
    /// The box-constrained MPC on the attitude-loop model, horizon 0.3 s (beyond the thesis).
    Mpc,
    /// The thesis's cascaded "pos+vel" controller (§3.7, ArduPilot's position and velocity
    /// loops), tuned on `default` references.
    CascadePv,
    /// The same with the reference acceleration as feed-forward ("pos+vel+acc"), tuned alike.
    CascadePva,
    /// The shipped direct tracker (policies/pretrained/tracker-direct, `default` only): the
    /// network alone, no MPC in flight.
    Direct,
}

impl TrackerControllerKind {
    pub fn name(self) -> &'static str {
        match self {
            Self::Lqr => "lqr",
            Self::Lqi => "lqi",
            Self::LqrBryson => "lqr-bryson",
            Self::LqiBryson => "lqi-bryson",
            Self::LqrAttitude => ATTITUDE_LQR_BASE,
            Self::LqrThesis => "lqr-thesis",
            Self::LqiThesis => "lqi-thesis",
            Self::Mpc => MPC_BASE,
            Self::CascadePv => "cascade-pv",
            Self::CascadePva => "cascade-pva",
            Self::Direct => "direct",
        }
    }

    /// A fresh controller for task `cfg`.
    pub fn build(self, cfg: &TrackerConfig) -> Result<Box<dyn TrackerController>, ControllerError> {
        let flatness = match self {
            Self::Lqr => FlatnessConfig::lqr_tuned(),
            Self::Lqi => FlatnessConfig::lqi_tuned(),
            Self::LqrBryson => FlatnessConfig::lqr_bryson(),
            Self::LqiBryson => FlatnessConfig::lqi_bryson(),
            Self::LqrThesis => FlatnessConfig::lqr_thesis(),
            Self::LqiThesis => FlatnessConfig::lqi_thesis(),
            Self::LqrAttitude => return Ok(Box::new(AttitudeLqr::tuned(cfg)?)),
            Self::Mpc => return Ok(Box::new(Mpc::tuned(cfg)?)),
            Self::CascadePv => return Ok(Box::new(Cascade::pv(cfg)?)),
            Self::CascadePva => return Ok(Box::new(Cascade::pva(cfg)?)),
            Self::Direct => return Ok(Box::new(direct_tracker(cfg)?)),
        };
        Ok(Box::new(FlatnessController::new(
            self.name(),
            flatness,
            cfg,
        )?))
    }
}

/// The shipped direct tracker of `cfg`'s preset.
pub fn direct_tracker(cfg: &TrackerConfig) -> Result<TrainedTracker, ControllerError> {
    let shipped = knotfly_policies::pretrained::tracker_direct(cfg.preset).ok_or_else(|| {
        ControllerError::Policy(format!(
            "the `{}` preset has no shipped direct tracker",
            cfg.preset
        ))
    })?;
    let checkpoint = shipped
        .checkpoint()
        .map_err(|e| ControllerError::Policy(e.to_string()))?;
    TrainedTracker::new(FastPolicy::new(&checkpoint), cfg)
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
    #[error("--plot-episode {episode} is not among the {episodes} episodes flown (0..{episodes})")]
    PlotEpisode { episode: u64, episodes: u64 },
    #[error("the checkpoint was trained on tracker preset `{trained}`, not `{asked}`")]
    PresetMismatch {
        trained: &'static str,
        asked: &'static str,
    },
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
}

impl TrackerEvalError {
    /// 2 for bad input (docs/cli.md), 1 for a failure during the simulation.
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

/// A fresh environment of `cfg` reset with `episode_seed`: the environment, its first
/// observation and the trajectory it flies.
pub fn start_episode(
    cfg: &TrackerConfig,
    episode_seed: u64,
) -> Result<(TrackerEnv, Vec<f32>, TrackerTrajectory), TrackerEvalError> {
    let mut env = TrackerEnv::new(cfg.clone(), 0)?;
    let mut obs = vec![0f32; cfg.observation_dim()];
    env.reset(Some(episode_seed), &mut obs)?;
    let trajectory = env.trajectory().cloned().ok_or(EnvError::NotReset)?;
    Ok((env, obs, trajectory))
}

/// Flies episode `episode` of run `seed` with `controller`.
pub fn run_episode(
    cfg: &TrackerConfig,
    controller: &mut dyn TrackerController,
    seed: u64,
    episode: u64,
    record: bool,
) -> Result<EpisodeResult, TrackerEvalError> {
    let (mut env, mut obs, trajectory) = start_episode(cfg, derive(seed, episode))?;
    controller.reset();
    let mut result = EpisodeResult {
        episode,
        sum_squares: [0.0; 4],
        steps: 0,
        terminated: false,
        total_reward: 0.0,
        trace: record.then(Vec::new),
    };
    loop {
        let state = env.measured_snapshot().ok_or(EnvError::NotReset)?;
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

/// Builds a fresh controller for one episode.
pub type Factory<'a> =
    Box<dyn Fn() -> Result<Box<dyn TrackerController>, ControllerError> + Sync + 'a>;
