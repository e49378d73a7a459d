//! The replanner task (thesis ch. 3): `train replanner` ([`ReplannerTask`]: its defaults, its
//! `[env]` table, one training per decision) and `eval replanner` (docs/cli.md, thesis §3.5):
//! closed-loop forest crossings flown by a trained policy or a baseline ([`eval`]), the summary
//! and the per-replan trace ([`report`]), and the picture of one flight ([`plot`]).

pub mod args;
pub mod eval;
pub mod plot;
pub mod report;
mod task;

pub use task::{ForestOverrides, ReplannerEnvOptions, ReplannerFlags, ReplannerTask};

use crate::checks::{DimensionMismatch, check_dims};
use crate::output::{OutputError, plot_error, print_report, write_file};
use args::{ReplannerArgs, ReplannerPolicy};
use eval::{EvaluatedFlight, ReplannerAgent, evaluate_replanner};
use knotfly_envs::SplineError;
use knotfly_envs::replanner::{
    ConfigError, DecisionKind, EpisodeKind, ReplannerConfig, ReplannerEnv, ReplannerPreset,
};
use knotfly_policies::replanner::{
    Ceiling, ClRrt, ClRrtError, ClRrtSettings, Horizon, HorizonError, HorizonPolicy,
    HorizonPolicyError, HorizonSettings, PolicySearch, SearchError, SearchSettings, ceiling,
    checkpoint_decision,
};
use knotfly_policies::{CheckpointError, FastPolicy, pretrained};
use report::{ReplannerSummary, trace_lines};

/// What can go wrong in `eval replanner`.
#[derive(Debug, thiserror::Error)]
pub enum ReplannerEvalError {
    #[error("invalid configuration: {0}")]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error("simulation failed: {0}")]
    Simulation(#[from] SplineError),
    #[error("checkpoint: {0}")]
    Checkpoint(#[from] CheckpointError),
    #[error("{0}")]
    Dimensions(#[from] DimensionMismatch),
    #[error("{0}")]
    Search(#[from] SearchError),
    #[error("the --candidate… options apply to a trained policy, not to --policy {0}")]
    SearchNeedsPolicy(&'static str),
    #[error("--plot-episode {episode} is not among the {episodes} episodes flown (0..{episodes})")]
    PlotEpisode { episode: u64, episodes: u64 },
    #[error(
        "--plan-iterations and --plan-solves apply to --policy horizon or ceiling, --plan-samples and --rewire-samples to --policy cl-rrt"
    )]
    PlanOptionsNeedPlanner,
    #[error("planner settings: {0}")]
    Planner(#[from] HorizonError),
    #[error("cl-rrt settings: {0}")]
    ClRrt(#[from] ClRrtError),
    #[error(
        "the checkpoint acts in the {trained} decision, not the {asked} decision asked by --decision"
    )]
    DecisionMismatch {
        trained: &'static str,
        asked: &'static str,
    },
    #[error("the checkpoint names an unknown decision `{0}` (policy.json, field `decision`)")]
    UnknownDecision(String),
    #[error("{0}")]
    HorizonPolicy(#[from] HorizonPolicyError),
    #[error("no horizon-decision policy is shipped for preset `{0}` (it keeps the knot decision)")]
    NoShippedHorizon(&'static str),
    #[error("--decision applies to trained policies, not to --policy {0}")]
    DecisionNeedsPolicy(&'static str),
    #[error(
        "the horizon decision's policy flies alone: --candidate… options (other than --candidates 1) apply to the knot decision"
    )]
    SearchNeedsKnotDecision,
    #[error("the checkpoint was trained on preset `{trained}`, not `{asked}`")]
    PresetMismatch {
        trained: &'static str,
        asked: &'static str,
    },
}

impl ReplannerEvalError {
    /// 2 for bad input (docs/cli.md), 1 for a failure during the simulation.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Simulation(_) => 1,
            _ => 2,
        }
    }
}

/// What flies the forests.
pub enum Relocation {
    Baseline(ReplannerPolicy),
    /// A plan-level planner (`horizon`, `ceiling`) with its settings.
    Plans(ReplannerAgent<'static>),
    /// A trained policy with its candidate search, and the name reports give it.
    Trained(Box<PolicySearch>, String),
    /// A trained horizon-decision policy, and the name reports give it.
    Learned(Box<HorizonPolicy>, String),
    /// CL-RRT* with its settings.
    ClRrt(Box<ClRrt>),
}

impl Relocation {
    /// A trained policy searching as `settings` say.
    pub fn trained(
        policy: FastPolicy,
        settings: SearchSettings,
        name: &str,
    ) -> Result<Self, ReplannerEvalError> {
        let search = PolicySearch::new(policy, settings)?;
        Ok(Self::Trained(Box::new(search), name.to_string()))
    }

    /// The shipped default policy of `preset` (policies/pretrained/), searching as `settings`
    /// say.
    pub fn shipped(
        preset: ReplannerPreset,
        settings: SearchSettings,
    ) -> Result<Self, ReplannerEvalError> {
        let shipped = pretrained::replanner(preset);
        let name = format!("default ({})", shipped.name);
        Self::trained(FastPolicy::new(&shipped.checkpoint()?), settings, &name)
    }

    /// Who flies `cfg`'s forests for this relocation, and the name summaries give it; a trained
    /// policy whose dimensions do not fit `cfg` is refused.
    pub fn agent(
        &self,
        cfg: &ReplannerConfig,
    ) -> Result<(ReplannerAgent<'_>, String), ReplannerEvalError> {
        Ok(match self {
            Relocation::Baseline(baseline) => (baseline.agent(), baseline.name().to_string()),
            Relocation::Plans(agent) => (*agent, agent.name().to_string()),
            Relocation::Learned(planner, name) => (ReplannerAgent::Learned(planner), name.clone()),
            Relocation::ClRrt(planner) => (ReplannerAgent::ClRrt(planner), "cl-rrt".to_string()),
            Relocation::Trained(search, name) => {
                let policy = search.policy();
                let episodes = if policy.meta().repair {
                    EpisodeKind::Repair
                } else {
                    EpisodeKind::OneDecision
                };
                check_dims(
                    policy.meta(),
                    &ReplannerEnv::with_episodes(cfg.clone(), episodes, 0),
                )?;
                (ReplannerAgent::Trained(search), name.clone())
            }
        })
    }

    /// The shipped horizon-decision policy of `preset` (policies/pretrained/).
    pub fn shipped_horizon(preset: ReplannerPreset) -> Result<Self, ReplannerEvalError> {
        let shipped = pretrained::replanner_horizon(preset)
            .ok_or(ReplannerEvalError::NoShippedHorizon(preset.name()))?;
        let name = format!("horizon decision ({})", shipped.name);
        let planner = HorizonPolicy::new(FastPolicy::new(&shipped.checkpoint()?))?;
        Ok(Self::Learned(Box::new(planner), name))
    }
}

/// The preset's world at density `density` (the preset's when `None`), validated.
pub fn world(
    preset: ReplannerPreset,
    density: Option<f64>,
) -> Result<ReplannerConfig, ConfigError> {
    let mut cfg = preset.config();
    if let Some(rho) = density {
        cfg.forest.density = rho;
    }
    cfg.validate()?;
    Ok(cfg)
}

/// Flies `episodes` forests of run `seed` in world `cfg` with `relocation`.
pub fn fly_forests(
    cfg: &ReplannerConfig,
    relocation: &Relocation,
    episodes: u64,
    seed: u64,
) -> Result<(Vec<EvaluatedFlight>, ReplannerSummary), ReplannerEvalError> {
    let (agent, name) = relocation.agent(cfg)?;
    let flights = evaluate_replanner(cfg, agent, episodes, seed)?;
    let mut summary = ReplannerSummary::new(cfg, &name, seed, &flights);
    if let Relocation::Trained(search, _) = relocation {
        summary.candidates = Some(search.settings().candidates);
        let s = search.settings();
        summary.candidate_ranking = Some(match s.stop_margin {
            Some(m) if m <= 0.0 => "first",
            _ => s.ranking.name(),
        });
    }
    Ok((flights, summary))
}

/// `--policy horizon` or `ceiling` with the `--plan-…` options applied, validated.
fn planner(
    policy: ReplannerPolicy,
    args: &ReplannerArgs,
) -> Result<ReplannerAgent<'static>, ReplannerEvalError> {
    let mut settings = match policy {
        ReplannerPolicy::Ceiling => ceiling::default_settings(),
        _ => HorizonSettings::default(),
    };
    settings.iterations = args.plan_iterations.unwrap_or(settings.iterations);
    settings.solves = args.plan_solves.unwrap_or(settings.solves);
    Ok(match policy {
        ReplannerPolicy::Ceiling => ReplannerAgent::Ceiling(Ceiling::new(settings)?),
        _ => ReplannerAgent::Horizon(Horizon::new(settings)?),
    })
}

/// `--policy cl-rrt` with `--plan-samples` and `--rewire-samples` applied, validated.
fn cl_rrt(args: &ReplannerArgs) -> Result<ClRrt, ReplannerEvalError> {
    let defaults = ClRrtSettings::default();
    Ok(ClRrt::new(ClRrtSettings {
        samples: args.plan_samples.unwrap_or(defaults.samples),
        rewire_samples: args.rewire_samples,
        ..defaults
    })?)
}

/// `eval replanner`: flies the forests, prints the summary, writes `--json`, `--trace` and
/// `--plot`.
pub fn run(args: ReplannerArgs) -> Result<(), ReplannerEvalError> {
    let checkpoint = match &args.checkpoint {
        Some(dir) => Some(FastPolicy::load(dir, "replanner")?),
        None => None,
    };
    let trained_preset: Option<ReplannerPreset> = checkpoint
        .as_ref()
        .and_then(|p| p.meta().preset.as_deref())
        .and_then(|name| name.parse().ok());
    let preset = match (args.preset, trained_preset) {
        (Some(asked), Some(trained)) if asked != trained => {
            return Err(ReplannerEvalError::PresetMismatch {
                trained: trained.name(),
                asked: asked.name(),
            });
        }
        (Some(asked), _) => asked,
        (None, Some(trained)) => trained,
        (None, None) => ReplannerPreset::Default,
    };
    let mut cfg = world(preset, args.density)?;
    let trained_decision = match &checkpoint {
        Some(p) => {
            Some(checkpoint_decision(p.meta()).map_err(ReplannerEvalError::UnknownDecision)?)
        }
        None => None,
    };
    if let (Some(asked), Some(trained)) = (args.decision, trained_decision)
        && asked != trained
    {
        return Err(ReplannerEvalError::DecisionMismatch {
            trained: trained.name(),
            asked: asked.name(),
        });
    }
    if let (Some(_), Some(baseline)) = (args.decision, args.policy) {
        return Err(ReplannerEvalError::DecisionNeedsPolicy(baseline.name()));
    }
    let asked_search = args.candidates.is_some()
        || args.candidate_ranking.is_some()
        || args.candidate_spread.is_some()
        || args.candidate_stop_margin.is_some()
        || args.candidate_newton_steps.is_some();
    // Policy-guided search and the knot decision's baselines act in the knot decision, whatever
    // the preset's (`default`'s is the horizon decision); `--candidates 1` alone asks for no
    // search and keeps the preset's.
    let knot_relocator = matches!(args.policy, Some(b) if !b.plans_whole_horizon());
    let search_only = asked_search && args.candidates != Some(1);
    let unasked = match knot_relocator || search_only {
        true => DecisionKind::Knot,
        false => cfg.decision,
    };
    cfg.decision = trained_decision.or(args.decision).unwrap_or(unasked);
    let defaults = SearchSettings::default();
    let settings = SearchSettings {
        candidates: args.candidates.unwrap_or(defaults.candidates),
        ranking: args.candidate_ranking.map_or(defaults.ranking, Into::into),
        spread: args.candidate_spread.unwrap_or(defaults.spread),
        // A ranking asked for ranks all K, unless a stop margin is given too.
        stop_margin: match (args.candidate_stop_margin, args.candidate_ranking) {
            (Some(m), _) => Some(m),
            (None, Some(_)) => None,
            (None, None) => defaults.stop_margin,
        },
        newton_steps: args.candidate_newton_steps.unwrap_or(defaults.newton_steps),
        ..defaults
    };
    if args.plot.is_some() && args.plot_episode >= args.episodes {
        return Err(ReplannerEvalError::PlotEpisode {
            episode: args.plot_episode,
            episodes: args.episodes,
        });
    }
    let planner_asked = matches!(
        args.policy,
        Some(ReplannerPolicy::Horizon | ReplannerPolicy::Ceiling)
    );
    let sampler_asked = args.policy == Some(ReplannerPolicy::ClRrt);
    if ((args.plan_iterations.is_some() || args.plan_solves.is_some()) && !planner_asked)
        || ((args.plan_samples.is_some() || args.rewire_samples.is_some()) && !sampler_asked)
    {
        return Err(ReplannerEvalError::PlanOptionsNeedPlanner);
    }
    let horizon = cfg.decision == DecisionKind::Horizon;
    if horizon && asked_search && (settings.candidates != 1 || args.candidates.is_none()) {
        return Err(ReplannerEvalError::SearchNeedsKnotDecision);
    }
    let relocation = match (checkpoint, args.policy) {
        (Some(policy), _) if horizon => {
            Relocation::Learned(Box::new(HorizonPolicy::new(policy)?), "checkpoint".into())
        }
        (Some(policy), _) => Relocation::trained(policy, settings, "checkpoint")?,
        (None, Some(baseline)) if asked_search => {
            return Err(ReplannerEvalError::SearchNeedsPolicy(baseline.name()));
        }
        (None, Some(baseline @ (ReplannerPolicy::Horizon | ReplannerPolicy::Ceiling))) => {
            Relocation::Plans(planner(baseline, &args)?)
        }
        (None, Some(ReplannerPolicy::ClRrt)) => Relocation::ClRrt(Box::new(cl_rrt(&args)?)),
        (None, Some(baseline)) => Relocation::Baseline(baseline),
        // Neither --checkpoint nor --policy: the shipped default policy of the preset.
        (None, None) if horizon => Relocation::shipped_horizon(preset)?,
        (None, None) => Relocation::shipped(preset, settings)?,
    };
    let started = std::time::Instant::now();
    let (flights, summary) = fly_forests(&cfg, &relocation, args.episodes, args.seed)?;
    print_report(&summary.table(), started, args.json.as_deref(), &summary)?;
    if let Some(path) = &args.trace {
        let mut text = trace_lines(&cfg, &flights).join("\n");
        text.push('\n');
        write_file(path, &text)?;
    }
    if let Some(path) = &args.plot
        && let Some(flight) = flights.iter().find(|f| f.episode == args.plot_episode)
    {
        plot::plot_flight(&cfg, flight, path).map_err(|e| plot_error(path, e))?;
    }
    Ok(())
}
