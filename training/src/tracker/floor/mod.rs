//! `eval tracker-floor` (docs/cli.md; docs/tracker.md, "What limits tracking"): how well the
//! tracker's trajectories could be tracked with the commands within their bound if the whole
//! future reference were known in advance.
//!
//! * The **simulator floor** ([`simulator`]): Gauss–Newton on the whole command sequence of the
//!   simulator itself, from the attitude-model LQR's flight. It is flown, so it is achievable;
//!   it is a local optimum, so it is not a bound.
//! * The **attitude-model bound** ([`model`]): a certified lower bound on the whole-future
//!   optimum of the attitude-loop model, a convex QP. The model is not a relaxation of the
//!   simulator, so this is an estimate of the simulator's floor, not a bound on it.
//!
//! Both are taken on the trajectories `eval tracker --seed S` flies (episode i from
//! `derive(S, i)`), in parallel over trajectories and collected in order, so the numbers do not
//! depend on the thread count. The QP both rest on is in [`qp`].

pub mod model;
pub mod qp;
pub mod simulator;

use super::eval::{EpisodeResult, TrackerEvalError};
use super::report::{Column, TrackerSummary, cells, layout};
use crate::output::{OutputError, print_report};
use crate::tracker::args::TrackerFloorArgs;
use knotfly_envs::bspline::SplineError;
use knotfly_envs::env::EnvError;
use knotfly_envs::tracker::{TrackerConfig, TrackerConfigError, TrackerPreset};
use knotfly_policies::checkpoint::ATTITUDE_LQR_BASE;
use knotfly_policies::riccati::RiccatiError;
use knotfly_policies::tracker::ControllerError;
use model::{ModelBound, ModelSettings, VehicleModel, model_bound};
use rayon::prelude::*;
use serde::Serialize;
use simulator::{FloorFlight, SimulatorSettings, simulator_floor};

/// FISTA iterations of each Gauss–Newton round's QP (as in docs/recorded/tracker-whole-future.md,
/// whose `simulator` rows the `thesis` preset reproduces).
pub const SIMULATOR_QP_ITERATIONS: usize = 2000;
/// FISTA iterations of the attitude-model QP.
pub const MODEL_QP_ITERATIONS: usize = 20000;
/// The floor's name in tables and JSON.
pub const FLOOR_NAME: &str = "floor";

/// What can go wrong in `eval tracker-floor`.
#[derive(Debug, thiserror::Error)]
pub enum FloorError {
    #[error("--episodes must be at least 1")]
    NoEpisodes,
    #[error("--rounds must be at least 1")]
    NoRounds,
    #[error("invalid tracker configuration: {0}")]
    Config(#[from] TrackerConfigError),
    #[error(transparent)]
    Eval(#[from] TrackerEvalError),
    #[error("controller: {0}")]
    Controller(#[from] ControllerError),
    #[error("environment: {0}")]
    Env(#[from] EnvError),
    #[error("reference: {0}")]
    Reference(#[from] SplineError),
    #[error("attitude-loop model: {0}")]
    Model(#[from] RiccatiError),
    #[error("the QP's {what} has {found} entries, expected {expected}")]
    QpLength {
        what: &'static str,
        found: usize,
        expected: usize,
    },
    #[error("the QP's box at entry {index} is empty or not finite: [{lo}, {hi}]")]
    QpBox { index: usize, lo: f64, hi: f64 },
    #[error("trajectory {episode}: the replayed commands did not fly the flight searched")]
    Replay { episode: u64 },
    #[error(transparent)]
    Output(#[from] OutputError),
}

impl FloorError {
    /// 2 for bad input (docs/cli.md), 1 for a failure during the simulation or the search.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::NoEpisodes | Self::NoRounds | Self::Config(_) | Self::Output(_) => 2,
            Self::Eval(e) => e.exit_code(),
            _ => 1,
        }
    }
}

/// The `eval tracker-floor --json` object (docs/cli.md, "JSON summaries"): one row per flight
/// or bound, on the same trajectories.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FloorReport {
    pub task: &'static str,
    /// The tracker preset (`thesis`, `default`).
    pub preset: &'static str,
    pub seed: u64,
    pub episodes: u64,
    /// Gauss–Newton rounds at most.
    pub rounds: usize,
    /// The trajectories' fraction κ of their acceleration envelope.
    pub limit_fraction: f64,
    /// The roll and pitch command bound, degrees.
    pub action_limit_deg: f64,
    /// The attitude-model LQR's flight, where the search starts (`eval tracker --controller
    /// lqr-attitude`'s numbers).
    pub lqr_attitude: TrackerSummary,
    /// The simulator floor, flown; a trajectory the LQR loses stays the LQR's flight and counts
    /// in `terminated`.
    pub simulator_floor: TrackerSummary,
    /// Rounds that improved, summed over the trajectories.
    pub rounds_improved: u64,
    /// The attitude-model bound: an estimate on a model, not a bound on the simulator.
    pub attitude_bound: ModelBound,
}

/// The simulator floor of each of the first `episodes` trajectories of run `seed`, in episode
/// order.
pub fn simulator_flights(
    cfg: &TrackerConfig,
    seed: u64,
    episodes: u64,
    settings: &SimulatorSettings,
) -> Result<Vec<FloorFlight>, FloorError> {
    (0..episodes)
        .into_par_iter()
        .map(|episode| simulator_floor(cfg, seed, episode, settings))
        .collect()
}

/// `eval tracker`'s summaries of the LQR's flights (`lqr-attitude`) and of the floor's
/// (`floor`), in that order.
pub fn summaries(preset: TrackerPreset, seed: u64, flights: &[FloorFlight]) -> [TrackerSummary; 2] {
    let summary = |name: &str, pick: fn(&FloorFlight) -> &EpisodeResult| {
        let results: Vec<EpisodeResult> = flights.iter().map(|f| pick(f).clone()).collect();
        TrackerSummary::new(name, preset, seed, &results)
    };
    [
        summary(ATTITUDE_LQR_BASE, |f| &f.lqr),
        summary(FLOOR_NAME, |f| &f.floor),
    ]
}

/// The floor report on the first `episodes` trajectories of run `seed` of world `cfg`: the
/// simulator floor after at most `rounds` Gauss–Newton rounds, the LQR's flight it started from,
/// and the attitude-model bound at the command bound with the reference's drag in its need.
pub fn floor_report(
    cfg: &TrackerConfig,
    seed: u64,
    episodes: u64,
    rounds: usize,
) -> Result<FloorReport, FloorError> {
    if episodes == 0 {
        return Err(FloorError::NoEpisodes);
    }
    if rounds == 0 {
        return Err(FloorError::NoRounds);
    }
    cfg.validate()?;
    let settings = SimulatorSettings {
        rounds,
        iterations: SIMULATOR_QP_ITERATIONS,
    };
    let flights = simulator_flights(cfg, seed, episodes, &settings)?;
    let [lqr_attitude, simulator_floor] = summaries(cfg.preset, seed, &flights);
    let bound = model_bound(
        cfg,
        seed,
        episodes,
        &ModelSettings {
            vehicle: VehicleModel::Attitude,
            tilt_limit: cfg.action_limit,
            drag: true,
            iterations: MODEL_QP_ITERATIONS,
        },
    )?;
    Ok(FloorReport {
        task: "tracker-floor",
        preset: cfg.preset.name(),
        seed,
        episodes,
        rounds,
        limit_fraction: cfg.trajectory.limit_fraction,
        // Degrees to 1e-9, so that 30° reads 30, not 29.999999999999996.
        action_limit_deg: (cfg.action_limit.to_degrees() * 1e9).round() / 1e9,
        lqr_attitude,
        simulator_floor,
        rounds_improved: flights.iter().map(|f| f.rounds_improved as u64).sum(),
        attitude_bound: bound,
    })
}

/// The report as a table in `eval tracker`'s layout, the bound in its own column, with what
/// each column is.
pub fn floor_table(report: &FloorReport) -> String {
    let bound = &report.attitude_bound;
    let dash = || "-".to_string();
    let columns: Vec<Column> = vec![
        (
            report.lqr_attitude.controller.clone(),
            cells(&report.lqr_attitude),
        ),
        (
            report.simulator_floor.controller.clone(),
            cells(&report.simulator_floor),
        ),
        (
            "model bound".to_string(),
            [
                format!("{:.2}", bound.x_cm),
                format!("{:.2}", bound.y_cm),
                dash(),
                dash(),
                dash(),
            ],
        ),
    ];
    let title = format!(
        "tracker floor: RMS errors over {} random trajectories (seed {}), preset {}, kappa {}, commands within +-{:.1} deg",
        report.episodes, report.seed, report.preset, report.limit_fraction, report.action_limit_deg
    );
    let mut out = layout(Some(&title), &columns);
    out.push_str(&format!(
        "  {FLOOR_NAME}: the best command sequence found with the whole future known, by Gauss-Newton on the simulator from {ATTITUDE_LQR_BASE}'s flight (rounds at most: {}; rounds that improved, over all trajectories: {}); flown, so achievable, but a local optimum\n",
        report.rounds, report.rounds_improved
    ));
    out.push_str(&format!(
        "  model bound: a certified lower bound on the attitude-loop model's whole-future optimum (the model's QP reaches {:.2} / {:.2} cm); an estimate on a model, not a bound on the simulator\n",
        bound.reached_x_cm, bound.reached_y_cm
    ));
    out
}

/// `eval tracker-floor`: the floor report on the preset's world, printed and written to
/// `--json`.
pub fn run(args: TrackerFloorArgs) -> Result<(), FloorError> {
    let started = std::time::Instant::now();
    let cfg = super::world(args.preset, args.limit_fraction, None)?;
    // The run is long: a report that could not be written is refused before it.
    if let Some(parent) = args.json.as_deref().and_then(std::path::Path::parent)
        && !parent.as_os_str().is_empty()
        && !parent.is_dir()
    {
        return Err(FloorError::Output(OutputError::Write {
            path: args.json.as_deref().unwrap_or(parent).display().to_string(),
            source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such directory"),
        }));
    }
    let rounds = usize::try_from(args.rounds).unwrap_or(usize::MAX);
    let report = floor_report(&cfg, args.seed, args.episodes, rounds)?;
    print_report(
        &floor_table(&report),
        started,
        args.json.as_deref(),
        &report,
    )?;
    Ok(())
}
