//! `eval tracker` (docs/cli.md, thesis §4.5.3): Monte-Carlo tracking of random feasible
//! trajectories by one or more controllers ([`eval`]), the Table 4.3 summary ([`report`]) and
//! the picture of one trajectory ([`plot`]).

pub mod eval;
pub mod plot;
pub mod report;

use crate::cli::TrackerArgs;
use crate::output::{plot_error, write_file};
use eval::{EpisodeResult, Factory, TrackerControllerKind, TrackerEvalError, evaluate_tracker};
use knotfly_envs::tracker::TrackerConfig;
use knotfly_policies::FastPolicy;
use knotfly_policies::tracker::{TrackerController, TrainedTracker};
use report::{TrackerSummary, table};

/// The controllers `eval tracker` compares when none is named.
pub const DEFAULT_CONTROLLERS: [TrackerControllerKind; 3] = [
    TrackerControllerKind::Lqr,
    TrackerControllerKind::Lqi,
    TrackerControllerKind::LqrAttitude,
];

/// The thesis's tracker world with the trajectory limit fraction and the command bound given.
pub fn world(
    limit_fraction: f64,
    action_limit_deg: f64,
) -> Result<TrackerConfig, TrackerEvalError> {
    let mut cfg = TrackerConfig::thesis();
    cfg.trajectory.limit_fraction = limit_fraction;
    cfg.action_limit = action_limit_deg.to_radians();
    cfg.validate()?;
    Ok(cfg)
}

/// The shipped tracker policy (policies/pretrained/tracker) and the name tables give it.
pub fn shipped_policy() -> Result<(FastPolicy, String), TrackerEvalError> {
    let shipped = knotfly_policies::pretrained::TRACKER;
    let checkpoint = shipped
        .checkpoint()
        .map_err(|e| TrackerEvalError::Checkpoint(e.to_string()))?;
    Ok((
        FastPolicy::new(&checkpoint),
        format!("ppo ({})", shipped.name),
    ))
}

/// One factory per distinct controller of `kinds`, in order, then one for `policy` if given.
pub fn controllers<'a>(
    cfg: &'a TrackerConfig,
    kinds: &[TrackerControllerKind],
    policy: Option<(FastPolicy, String)>,
) -> Result<Vec<(String, Factory<'a>)>, TrackerEvalError> {
    let mut controllers: Vec<(String, Factory<'a>)> = Vec::new();
    for &kind in kinds {
        if !controllers.iter().any(|(name, _)| name == kind.name()) {
            controllers.push((kind.name().to_string(), Box::new(move || kind.build(cfg))));
        }
    }
    if let Some((policy, name)) = policy {
        let tracker = TrainedTracker::new(policy, cfg)?;
        let make: Factory<'a> =
            Box::new(move || Ok(Box::new(tracker.clone()) as Box<dyn TrackerController>));
        controllers.push((name, make));
    }
    Ok(controllers)
}

/// Each controller's summary, in order, and its recorded episode (controller name, result).
pub struct Comparison {
    pub summaries: Vec<TrackerSummary>,
    pub traces: Vec<(String, EpisodeResult)>,
}

/// Each controller's summary on the same `episodes` trajectories of run `seed`, and the recorded
/// episode `record` of each.
pub fn compare(
    cfg: &TrackerConfig,
    controllers: &[(String, Factory<'_>)],
    episodes: u64,
    seed: u64,
    record: Option<u64>,
) -> Result<Comparison, TrackerEvalError> {
    let mut summaries = Vec::new();
    let mut traces = Vec::new();
    for (name, make) in controllers {
        let results = evaluate_tracker(cfg, make, episodes, seed, record)?;
        summaries.push(TrackerSummary::new(name, seed, &results));
        if let Some(r) = results.into_iter().find(|r| r.trace.is_some()) {
            traces.push((name.clone(), r));
        }
    }
    Ok(Comparison { summaries, traces })
}

/// `eval tracker`: evaluates every requested controller on the same trajectories, prints the
/// table, writes `--json` and `--plot`.
pub fn run(args: TrackerArgs) -> Result<(), TrackerEvalError> {
    let cfg = world(args.limit_fraction, args.action_limit_deg)?;
    let started = std::time::Instant::now();
    let record = args.plot.as_ref().map(|_| args.plot_episode);
    let kinds = if args.controller.is_empty() {
        DEFAULT_CONTROLLERS.to_vec()
    } else {
        args.controller.clone()
    };
    let policy = match &args.checkpoint {
        Some(dir) => Some((
            FastPolicy::load(dir, "tracker")
                .map_err(|e| TrackerEvalError::Checkpoint(e.to_string()))?,
            "ppo".to_string(),
        )),
        None if args.controller.is_empty() => Some(shipped_policy()?),
        None => None,
    };
    let controllers = controllers(&cfg, &kinds, policy)?;
    let Comparison { summaries, traces } =
        compare(&cfg, &controllers, args.episodes, args.seed, record)?;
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
        plot::plot_tracking(&traces, path).map_err(|e| plot_error(path, e))?;
    }
    Ok(())
}
