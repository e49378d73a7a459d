//! `eval stack`: the replanner and the tracker fly the simulated Crazyflie through the
//! `crazyflie` preset's room together, collisions judged on the flown path (thesis §3.6–3.7;
//! SPEC §11; docs/stack.md).

pub mod args;
pub mod flight;
pub mod plot;
pub mod references;
pub mod report;

use crate::output::{OutputError, print_report, write_file};
use crate::replanner::eval::{ReplannerAgent, episode_forest, with_replanning};
use crate::replanner::report::{ReplannerSummary, replan_lines};
use crate::replanner::{Relocation, ReplannerEvalError, fly_forests};
use crate::tracker::eval::{Factory, TrackerControllerKind, TrackerEvalError};
use crate::tracker::{controllers, serve_shipped};
use args::{StackArgs, StackController};
use flight::{StackError, StackFlight, StackWorld, fly_stack};
use knotfly_envs::replanner::{ReplannerPreset, Replanning};
use knotfly_envs::tracker::{TrackerConfig, TrackerPreset};
use knotfly_policies::pretrained;
use knotfly_policies::{FastPolicy, SearchSettings};
use rayon::prelude::*;
use report::StackSummary;

/// The error budget `eval stack` adds to d_safe by default, metres: the largest position error
/// of the shipped stack tracker (`tracker-stack`) on the calibration flights (`eval stack
/// --error-budget 0 --episodes 100 --seed 1`: 2.047 cm, rounded up to 0.1 mm; docs/stack.md,
/// "The error budget").
pub const DEFAULT_ERROR_BUDGET_M: f64 = 0.0205;

/// The error budget the stack tracker's training crossings are planned with
/// (`train tracker --references stack`), metres. The stack tracker cannot be calibrated before
/// it is trained, so its references take the budget of the tracker flown before it: the largest
/// position error of `tracker-default` on the same calibration flights (2.252 cm, rounded up). Fixed, so the
/// training references do not move with the tracker they train.
pub const REFERENCE_ERROR_BUDGET_M: f64 = 0.0226;

/// What can go wrong in `eval stack`.
#[derive(Debug, thiserror::Error)]
pub enum StackEvalError {
    #[error(transparent)]
    Replanner(#[from] ReplannerEvalError),
    #[error(transparent)]
    Tracker(#[from] TrackerEvalError),
    #[error("simulation failed: {0}")]
    Simulation(#[from] StackError),
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error("--error-budget {0}: must be finite and at least 0 (metres added to d_safe)")]
    Budget(f64),
    #[error(
        "{path}: the replanner checkpoint was trained on preset `{trained}`; the stack flies `crazyflie`"
    )]
    ReplannerPreset { path: String, trained: String },
    #[error(
        "{path}: the tracker checkpoint was trained on tracker preset `{trained}`; the stack flies `default`'s"
    )]
    TrackerPreset { path: String, trained: String },
    #[error("--tracker-checkpoint is flown as --controller ppo, not --controller {0}")]
    CheckpointNeedsPpo(&'static str),
    #[error("--plot-episode {episode} is not among the {episodes} episodes flown (0..{episodes})")]
    PlotEpisode { episode: u64, episodes: u64 },
    #[error("plot {path}: {message}")]
    Plot { path: String, message: String },
}

impl StackEvalError {
    /// 2 for bad input (docs/cli.md), 1 for a failure during the simulation.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Replanner(e) => e.exit_code(),
            Self::Tracker(e) => e.exit_code(),
            Self::Simulation(_) | Self::Plot { .. } => 1,
            _ => 2,
        }
    }
}

/// The stack's world at density `density` (the preset's when `None`) with `error_budget_m`.
pub fn world(density: Option<f64>, error_budget_m: f64) -> Result<StackWorld, StackEvalError> {
    if !(error_budget_m.is_finite() && error_budget_m >= 0.0) {
        return Err(StackEvalError::Budget(error_budget_m));
    }
    let replanner = crate::replanner::world(ReplannerPreset::Crazyflie, density)
        .map_err(ReplannerEvalError::from)?;
    let tracker = crate::tracker::world(TrackerPreset::Default, None, None)?;
    let world = StackWorld {
        replanner,
        error_budget_m,
        tracker,
    };
    world
        .planning()
        .validate()
        .map_err(ReplannerEvalError::from)?;
    Ok(world)
}

/// The controller `kind` flying `cfg`, or the tracker checkpoint in `checkpoint`, with the name
/// tables give it.
pub fn controller<'a>(
    cfg: &'a TrackerConfig,
    kind: StackController,
    checkpoint: Option<&std::path::Path>,
) -> Result<(String, Factory<'a>), StackEvalError> {
    let policy = match (kind, checkpoint) {
        (StackController::Ppo, Some(dir)) => {
            let policy = FastPolicy::load(dir, "tracker")
                .map_err(|e| TrackerEvalError::Checkpoint(e.to_string()))?;
            let preset = TrackerPreset::of_checkpoint(policy.meta().preset.as_deref());
            if preset != Ok(TrackerPreset::Default) {
                return Err(StackEvalError::TrackerPreset {
                    path: dir.join("policy.json").display().to_string(),
                    trained: policy.meta().preset.clone().unwrap_or_default(),
                });
            }
            Some((policy, "ppo (checkpoint)".to_string()))
        }
        (StackController::Ppo, None) => Some(serve_shipped(pretrained::TRACKER_STACK)?),
        (other, Some(_)) => return Err(StackEvalError::CheckpointNeedsPpo(other.name())),
        (_, None) => None,
    };
    let kinds: &[TrackerControllerKind] = match kind {
        StackController::Ppo => &[],
        StackController::Mpc => &[TrackerControllerKind::Mpc],
        StackController::LqrAttitude => &[TrackerControllerKind::LqrAttitude],
        StackController::Direct => &[TrackerControllerKind::Direct],
        StackController::CascadePv => &[TrackerControllerKind::CascadePv],
        StackController::CascadePva => &[TrackerControllerKind::CascadePva],
    };
    let mut built = controllers(cfg, kinds, policy)?;
    Ok(built.remove(0))
}

/// The replanner `eval stack` flies: the baseline `policy`, the checkpoint in `checkpoint`, or
/// the shipped `crazyflie` policy.
pub fn relocation(
    policy: Option<crate::replanner::args::ReplannerPolicy>,
    checkpoint: Option<&std::path::Path>,
) -> Result<Relocation, StackEvalError> {
    Ok(match (policy, checkpoint) {
        (Some(baseline), _) => Relocation::Baseline(baseline),
        (None, Some(dir)) => {
            let policy = FastPolicy::load(dir, "replanner").map_err(ReplannerEvalError::from)?;
            let trained = policy.meta().preset.clone().unwrap_or_default();
            if trained != ReplannerPreset::Crazyflie.name() {
                return Err(StackEvalError::ReplannerPreset {
                    path: dir.join("policy.json").display().to_string(),
                    trained,
                });
            }
            Relocation::trained(policy, SearchSettings::default(), "checkpoint")?
        }
        (None, None) => Relocation::shipped(ReplannerPreset::Crazyflie, SearchSettings::default())?,
    })
}

/// Flies `episodes` forests of run `seed` (the forests `eval replanner` draws), in parallel,
/// each with a fresh controller from `make`.
pub fn evaluate_stack(
    world: &StackWorld,
    agent: ReplannerAgent<'_>,
    make: &Factory<'_>,
    episodes: u64,
    seed: u64,
) -> Result<Vec<StackFlight>, StackError> {
    (0..episodes)
        .into_par_iter()
        .map(|episode| {
            let forest = episode_forest(&world.replanner, seed, episode);
            let mut controller = make()?;
            with_replanning(agent, seed, episode, |replanning: Replanning<'_>| {
                fly_stack(world, &forest, replanning, controller.as_mut())
            })
        })
        .collect()
}

/// The stack's flights and summary: flown, and the same forests flown as `eval replanner`
/// flies them with the same d_safe.
pub fn fly_and_summarise(
    world: &StackWorld,
    relocation: &Relocation,
    controller: &(String, Factory<'_>),
    episodes: u64,
    seed: u64,
) -> Result<(Vec<StackFlight>, StackSummary, ReplannerSummary), StackEvalError> {
    let planning = world.planning();
    let (_, planned) = fly_forests(&planning, relocation, episodes, seed)?;
    let (agent, name) = relocation.agent(&planning)?;
    let flights = evaluate_stack(world, agent, &controller.1, episodes, seed)?;
    let summary = StackSummary::new(world, (&name, &controller.0), seed, &flights, &planned);
    Ok((flights, summary, planned))
}

/// `eval stack`.
pub fn run(args: StackArgs) -> Result<(), StackEvalError> {
    let world = world(
        args.density,
        args.error_budget.unwrap_or(DEFAULT_ERROR_BUDGET_M),
    )?;
    if args.plot.is_some() && args.plot_episode >= args.episodes {
        return Err(StackEvalError::PlotEpisode {
            episode: args.plot_episode,
            episodes: args.episodes,
        });
    }
    let relocation = relocation(args.policy, args.replanner_checkpoint.as_deref())?;
    let controller = controller(
        &world.tracker,
        args.controller,
        args.tracker_checkpoint.as_deref(),
    )?;
    let started = std::time::Instant::now();
    let (flights, summary, _) =
        fly_and_summarise(&world, &relocation, &controller, args.episodes, args.seed)?;
    print_report(&summary.table(), started, args.json.as_deref(), &summary)?;
    if let Some(path) = &args.trace {
        let replans = flights
            .iter()
            .zip(0..)
            .map(|(f, episode)| (episode, f.replans.as_slice()));
        let mut text = replan_lines(&world.planning(), replans).join("\n");
        text.push('\n');
        write_file(path, &text)?;
    }
    if let Some(path) = &args.plot {
        let forest = episode_forest(&world.replanner, args.seed, args.plot_episode);
        let flight = &flights[args.plot_episode as usize];
        plot::plot_stack_flight(&world, &forest, flight, path).map_err(|e| {
            StackEvalError::Plot {
                path: path.display().to_string(),
                message: e.to_string(),
            }
        })?;
    }
    Ok(())
}
