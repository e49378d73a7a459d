//! The tracker task (thesis ch. 4): `train tracker` ([`TrackerTask`]: its defaults, its `[env]`
//! table, the direct or residual training) and `eval tracker` (docs/cli.md, thesis §4.5.3):
//! Monte-Carlo tracking of random feasible trajectories by one or more controllers ([`eval`]),
//! the Table 4.3 summary ([`report`]) and the picture of one trajectory ([`plot`]); `eval
//! tracker-floor`, the whole-future floor ([`floor`]).

pub mod args;
pub mod direct;
pub mod distill;
pub mod eval;
pub mod floor;
pub mod plot;
pub mod report;
mod task;

pub use task::{
    THESIS_TERMINATION_REWARD, TRACKER_CRASH_COST, TrackerEnvOptions, TrackerReferences,
    TrackerTask, crash_ranked_score, tracker_residual_base, tracker_score,
};

use crate::output::{plot_error, write_file};
use args::TrackerArgs;
use eval::{EpisodeResult, Factory, TrackerControllerKind, TrackerEvalError, evaluate_tracker};
use knotfly_envs::tracker::{MismatchCase, TrackerConfig, TrackerPreset};
use knotfly_policies::FastPolicy;
use knotfly_policies::tracker::{TrackerController, TrainedTracker};
use report::{TrackerSummary, table};

/// The controllers `eval tracker` compares when none is named.
pub const DEFAULT_CONTROLLERS: [TrackerControllerKind; 6] = [
    TrackerControllerKind::Lqr,
    TrackerControllerKind::Lqi,
    TrackerControllerKind::LqrAttitude,
    TrackerControllerKind::Mpc,
    TrackerControllerKind::CascadePv,
    TrackerControllerKind::CascadePva,
];

/// The preset's tracker world with the trajectory limit fraction and the command bound given
/// (`None`: the preset's). A preset whose trajectories are capped at the command bound (`default`)
/// keeps the cap at the new bound.
pub fn world(
    preset: TrackerPreset,
    limit_fraction: Option<f64>,
    action_limit_deg: Option<f64>,
) -> Result<TrackerConfig, TrackerEvalError> {
    let mut cfg = preset.config();
    if let Some(fraction) = limit_fraction {
        cfg.trajectory.limit_fraction = fraction;
    }
    if let Some(degrees) = action_limit_deg {
        cfg.action_limit = degrees.to_radians();
        if cfg.trajectory.tilt_limit.is_some() {
            cfg.trajectory.tilt_limit = Some(cfg.action_limit);
        }
    }
    cfg.validate()?;
    Ok(cfg)
}

/// The preset `eval tracker` flies: `--preset`, else the checkpoint's, else `default`; a
/// checkpoint of another preset than the one asked for is refused.
pub fn choose_preset(
    asked: Option<TrackerPreset>,
    trained: Option<TrackerPreset>,
) -> Result<TrackerPreset, TrackerEvalError> {
    match (asked, trained) {
        (Some(asked), Some(trained)) if asked != trained => Err(TrackerEvalError::PresetMismatch {
            trained: trained.name(),
            asked: asked.name(),
        }),
        (Some(asked), _) => Ok(asked),
        (None, Some(trained)) => Ok(trained),
        (None, None) => Ok(TrackerPreset::Default),
    }
}

/// The shipped tracker policy of `preset` (policies/pretrained/tracker-<preset>) and the name
/// tables give it.
pub fn shipped_policy(preset: TrackerPreset) -> Result<(FastPolicy, String), TrackerEvalError> {
    serve_shipped(knotfly_policies::pretrained::tracker(preset))
}

/// The compiled-in tracker `shipped`, named `ppo (<its name>)`.
pub fn serve_shipped(
    shipped: knotfly_policies::pretrained::Shipped,
) -> Result<(FastPolicy, String), TrackerEvalError> {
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
    let no_direct = knotfly_policies::pretrained::tracker_direct(cfg.preset).is_none();
    if no_direct && kinds.contains(&TrackerControllerKind::Direct) {
        return Err(TrackerEvalError::Checkpoint(format!(
            "--controller direct: the `{}` preset has no shipped direct tracker",
            cfg.preset
        )));
    }
    for &kind in kinds {
        if !controllers.iter().any(|(name, _)| name == kind.name()) {
            controllers.push((kind.name().to_string(), Box::new(move || kind.build(cfg))));
        }
    }
    if let Some((policy, name)) = policy {
        let tracker = TrainedTracker::new(policy, cfg)?;
        let (found, expected) = (
            tracker.policy().observation_dim(),
            tracker.expected_observation_dim(),
        );
        if found != expected {
            return Err(TrackerEvalError::Checkpoint(format!(
                "`{name}` observes {found} numbers, the `{}` tracker {expected}",
                cfg.preset
            )));
        }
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
        summaries.push(TrackerSummary::new(name, cfg.preset, seed, &results));
        if let Some(r) = results.into_iter().find(|r| r.trace.is_some()) {
            traces.push((name.clone(), r));
        }
    }
    Ok(Comparison { summaries, traces })
}

/// `eval tracker`: evaluates every requested controller on the same trajectories, prints the
/// table, writes `--json` and `--plot`.
pub fn run(args: TrackerArgs) -> Result<(), TrackerEvalError> {
    let checkpoint = match &args.checkpoint {
        Some(dir) => {
            let policy = FastPolicy::load(dir, "tracker")
                .map_err(|e| TrackerEvalError::Checkpoint(e.to_string()))?;
            let preset =
                TrackerPreset::of_checkpoint(policy.meta().preset.as_deref()).map_err(|e| {
                    TrackerEvalError::Checkpoint(format!(
                        "{}: field `preset`: {e}",
                        dir.join("policy.json").display()
                    ))
                })?;
            Some((policy, preset))
        }
        None => None,
    };
    let preset = choose_preset(args.preset, checkpoint.as_ref().map(|(_, p)| *p))?;
    let cfg = world(preset, args.limit_fraction, args.action_limit_deg)?;
    let started = std::time::Instant::now();
    if args.plot.is_some() && args.plot_episode >= args.episodes {
        return Err(TrackerEvalError::PlotEpisode {
            episode: args.plot_episode,
            episodes: args.episodes,
        });
    }
    let record = args.plot.as_ref().map(|_| args.plot_episode);
    let kinds = if args.controller.is_empty() {
        DEFAULT_CONTROLLERS.to_vec()
    } else {
        args.controller.clone()
    };
    let policy = match checkpoint {
        Some((policy, _)) => Some((policy, "ppo".to_string())),
        None if args.controller.is_empty() => Some(shipped_policy(preset)?),
        None => None,
    };
    println!("preset: {preset}");
    let mut cases: Vec<MismatchCase> = Vec::new();
    for case in args.mismatch.concat() {
        if !cases.contains(&case) {
            cases.push(case);
        }
    }
    if cases.is_empty() {
        cases.push(MismatchCase::Nominal);
    }
    let mut summaries = Vec::new();
    let mut plotted = None;
    for case in cases {
        let flown = TrackerConfig {
            plant: case.mismatch(),
            ..cfg.clone()
        };
        // Every controller is built for the nominal vehicle: only the flown plant changes.
        let controllers = controllers(&flown, &kinds, policy.clone())?;
        let Comparison {
            summaries: mut these,
            traces,
        } = compare(&flown, &controllers, args.episodes, args.seed, record)?;
        if case != MismatchCase::Nominal {
            println!("plant: {case}");
            for s in &mut these {
                s.mismatch = Some(case.name());
            }
        }
        print!("{}", table(&these));
        plotted.get_or_insert(traces);
        summaries.extend(these);
    }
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
    if let (Some(path), Some(traces)) = (&args.plot, &plotted) {
        plot::plot_tracking(traces, path).map_err(|e| plot_error(path, e))?;
    }
    Ok(())
}
