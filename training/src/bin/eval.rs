//! `eval`: evaluate knotfly policies and baselines (SPEC §10). Bad input exits with code 2.

use clap::Parser;
use knotfly_envs::Env;
use knotfly_envs::pendulum::{MAX_EPISODE_STEPS, Pendulum};
use knotfly_envs::replanner::{EpisodeKind, Preset, ReplannerEnv};
use knotfly_policies::{CheckpointError, FastPolicy, Policy, pretrained};
use knotfly_training::cli::{
    ActArgs, EvalCli, EvalTask, PendulumArgs, ReplannerArgs, ReplannerPolicy,
};
use knotfly_training::evaluate::{ReplannerAgent, evaluate_episodes, evaluate_replanner};
use knotfly_training::plot::plot_flight;
use knotfly_training::report::{PendulumSummary, plot_error, write_file};
use knotfly_training::report::{ReplannerSummary, trace_lines};
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = EvalCli::parse();
    let result = match cli.task {
        EvalTask::Replanner(args) => eval_replanner(args),
        EvalTask::Tracker(args) => {
            knotfly_training::tracker_eval::run(args).map_err(EvalError::from)
        }
        EvalTask::Pendulum(args) => eval_pendulum(args),
        EvalTask::Act(args) => eval_act(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("eval: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

/// What can go wrong, with the exit code it maps to.
#[derive(Debug, thiserror::Error)]
enum EvalError {
    #[error("invalid configuration: {0}")]
    Config(#[from] knotfly_envs::replanner::ConfigError),
    #[error(transparent)]
    Output(#[from] knotfly_training::report::OutputError),
    #[error("simulation failed: {0}")]
    Simulation(#[from] knotfly_envs::SplineError),
    #[error("{0}")]
    Tracker(#[from] knotfly_training::tracker_eval::TrackerEvalError),
    #[error("checkpoint: {0}")]
    Checkpoint(#[from] CheckpointError),
    #[error("{0}")]
    Mismatch(String),
    #[error("episode failed: {0}")]
    Env(#[from] knotfly_envs::EnvError),
    #[error("observation: {0}")]
    Observation(#[from] knotfly_policies::PolicyError),
}

impl EvalError {
    fn exit_code(&self) -> u8 {
        match self {
            EvalError::Simulation(_) | EvalError::Env(_) => 1,
            EvalError::Tracker(e) => e.exit_code(),
            _ => 2,
        }
    }
}

/// Checks that `policy` acts in an environment with `env`'s observation and action sizes.
fn check_dims(policy: &Policy, env: &impl Env) -> Result<(), EvalError> {
    let (spec, meta) = (env.spec(), &policy.meta.env);
    if spec.observation_dim != meta.observation_dim || spec.action_dim != meta.action_dim {
        return Err(EvalError::Mismatch(format!(
            "the checkpoint observes {} and acts in {} dimensions, this world has {} and {}",
            meta.observation_dim, meta.action_dim, spec.observation_dim, spec.action_dim
        )));
    }
    Ok(())
}

/// Prints the table and the wall time, and writes the summary object to `json` if asked.
fn report(
    table: &str,
    started: std::time::Instant,
    json: Option<&std::path::Path>,
    summary: &impl serde::Serialize,
) -> Result<(), EvalError> {
    print!("{table}");
    let seconds = started.elapsed().as_secs_f64();
    println!("  {:<32} {seconds:.1} s", "wall time");
    if let Some(path) = json {
        let text = serde_json::to_string_pretty(summary).unwrap_or_default();
        write_file(path, &(text + "\n"))?;
    }
    Ok(())
}

/// What flies the replanner evaluation.
enum Choice {
    Baseline(ReplannerPolicy),
    /// A trained policy and the name reports give it.
    Trained(Box<Policy>, String),
}

fn eval_replanner(args: ReplannerArgs) -> Result<(), EvalError> {
    let checkpoint = match &args.checkpoint {
        Some(dir) => Some((Policy::load(dir, "replanner")?, "checkpoint".to_string())),
        None => None,
    };
    let trained_preset = checkpoint
        .as_ref()
        .and_then(|(p, _)| p.meta.preset.as_deref());
    let trained_preset: Option<Preset> = trained_preset.and_then(|name| name.parse().ok());
    let preset = match (args.preset, trained_preset) {
        (Some(asked), Some(trained)) if asked != trained => {
            return Err(EvalError::Mismatch(format!(
                "the checkpoint was trained on preset `{}`, not `{}`",
                trained.name(),
                asked.name()
            )));
        }
        (Some(asked), _) => asked,
        (None, Some(trained)) => trained,
        (None, None) => Preset::Default,
    };
    let mut cfg = preset.config();
    if let Some(rho) = args.density {
        cfg.forest.density = rho;
    }
    cfg.validate()?;
    let choice = match (checkpoint, args.policy) {
        (Some((policy, name)), _) => Choice::Trained(Box::new(policy), name),
        (None, Some(baseline)) => Choice::Baseline(baseline),
        // Neither --checkpoint nor --policy: the shipped default policy of the preset.
        (None, None) => {
            let shipped = pretrained::replanner(preset);
            let name = format!("default ({})", shipped.name);
            Choice::Trained(Box::new(Policy::new(shipped.checkpoint()?)), name)
        }
    };
    let fast;
    let (agent, name) = match &choice {
        Choice::Baseline(baseline) => (baseline.agent(), baseline.name().to_string()),
        Choice::Trained(policy, name) => {
            let episodes = if policy.meta.repair {
                EpisodeKind::Repair
            } else {
                EpisodeKind::OneDecision
            };
            check_dims(
                policy,
                &ReplannerEnv::with_episodes(cfg.clone(), episodes, 0),
            )?;
            fast = FastPolicy::from(policy.as_ref());
            (ReplannerAgent::Trained(&fast), name.clone())
        }
    };
    let started = std::time::Instant::now();
    let flights = evaluate_replanner(&cfg, agent, args.episodes, args.seed)?;
    let summary = ReplannerSummary::new(&cfg, &name, args.seed, &flights);
    report(&summary.table(), started, args.json.as_deref(), &summary)?;
    if let Some(path) = &args.trace {
        let mut text = trace_lines(&cfg, &flights).join("\n");
        text.push('\n');
        write_file(path, &text)?;
    }
    if let Some(path) = &args.plot {
        let flight = flights
            .iter()
            .find(|f| f.episode == args.plot_episode)
            .or(flights.first());
        if let Some(flight) = flight {
            plot_flight(&cfg, flight, path).map_err(|e| plot_error(path, e))?;
        }
    }
    Ok(())
}

fn eval_pendulum(args: PendulumArgs) -> Result<(), EvalError> {
    let policy = Policy::load(&args.checkpoint, "pendulum")?;
    check_dims(&policy, &Pendulum::new(0))?;
    let started = std::time::Instant::now();
    let returns = evaluate_episodes(
        || Pendulum::new(0),
        &policy,
        args.episodes,
        args.seed,
        u64::from(MAX_EPISODE_STEPS),
    )?;
    let summary = PendulumSummary::new("checkpoint", args.seed, &returns);
    report(&summary.table(), started, args.json.as_deref(), &summary)?;
    Ok(())
}

fn eval_act(args: ActArgs) -> Result<(), EvalError> {
    let policy = knotfly_policies::Checkpoint::load(
        &args.checkpoint,
        &knotfly_policies::policy::inference_device(),
    )
    .map(Policy::new)?;
    let d = policy.meta.env.observation_dim;
    if args.obs.len() != d {
        return Err(EvalError::Mismatch(format!(
            "--obs has {} numbers, the checkpoint's task `{}` observes {d}",
            args.obs.len(),
            policy.meta.task
        )));
    }
    let action = policy.act(&args.obs)?;
    let text: Vec<String> = action.iter().map(|a| a.to_string()).collect();
    println!("{}", text.join(","));
    if policy.meta.repair {
        eprintln!(
            "eval: a repair policy: a replan flies the action origin where the check accepts it, and asks the policy (observation + repair block) only where it does not"
        );
    }
    if let Some(base) = &policy.meta.residual {
        eprintln!(
            "eval: a residual policy: the command is the {} command + {} × this action",
            base.controller, base.bound
        );
    }
    Ok(())
}
