//! The environments `train` trains on, built by task name: what the Python package steps and
//! what its throughput is measured against (python/README.md).

use crate::checkpoint::{ATTITUDE_LQR_BASE, MPC_BASE, ResidualBase};
use crate::tracker::ResidualTrackerEnv;
use crate::tracker::residual::base_controller;
use knotfly_envs::cartpole::CartPole;
use knotfly_envs::env::Env;
use knotfly_envs::pendulum::Pendulum;
use knotfly_envs::replanner::{EpisodeKind, ReplannerEnv, ReplannerPreset};
use knotfly_envs::tracker::{TrackerEnv, TrackerPreset};

/// The bound of `train tracker`'s residual on its base controller, radians (both presets).
pub const TRACKER_RESIDUAL_BOUND: f64 = 0.1;

/// The environment `train <task>` trains on with its defaults: `replanner` (the knot decision's
/// repair episodes of the preset's crossing, at `density` obstacles/m² if given: what `train
/// replanner --decision knot` trains on; `default`'s own decision, the horizon decision, has no
/// environment here yet), `tracker` (the residual on the preset's base
/// controller: the MPC on `default`, the attitude-model LQR on `thesis`), `pendulum`,
/// `cartpole`. `preset` and `density` are refused where the task has none.
pub fn training_env(
    task: &str,
    preset: Option<&str>,
    density: Option<f64>,
    seed: u64,
) -> Result<Box<dyn Env>, String> {
    let no_options = |task: &str| match (preset, density) {
        (None, None) => Ok(()),
        _ => Err(format!("task `{task}` takes no preset and no density")),
    };
    Ok(match task {
        "replanner" => {
            let preset: ReplannerPreset = preset
                .unwrap_or("default")
                .parse()
                .map_err(|e| format!("{e}"))?;
            let mut cfg = preset.config();
            if let Some(rho) = density {
                cfg.forest.density = rho;
            }
            cfg.validate().map_err(|e| e.to_string())?;
            Box::new(ReplannerEnv::with_episodes(cfg, EpisodeKind::Repair, seed))
        }
        "tracker" => {
            if density.is_some() {
                return Err("task `tracker` takes no density".into());
            }
            let preset: TrackerPreset = preset
                .unwrap_or("default")
                .parse()
                .map_err(|e| format!("{e}"))?;
            let cfg = preset.config();
            let base = match preset {
                TrackerPreset::Default => MPC_BASE,
                TrackerPreset::Thesis => ATTITUDE_LQR_BASE,
            };
            let base = ResidualBase {
                controller: base.into(),
                bound: TRACKER_RESIDUAL_BOUND,
            };
            let controller = base_controller(&base, &cfg).map_err(|e| e.to_string())?;
            let env = TrackerEnv::new(cfg, seed).map_err(|e| e.to_string())?;
            Box::new(ResidualTrackerEnv::new(
                env,
                controller,
                TRACKER_RESIDUAL_BOUND,
            ))
        }
        "pendulum" => {
            no_options(task)?;
            Box::new(Pendulum::new(seed))
        }
        "cartpole" => {
            no_options(task)?;
            Box::new(CartPole::new(seed))
        }
        other => {
            return Err(format!(
                "unknown task `{other}`: expected replanner, tracker, pendulum or cartpole"
            ));
        }
    })
}
