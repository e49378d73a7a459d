//! `eval`: evaluate knotfly policies and baselines (SPEC §10). Bad input exits with code 2.

use clap::Parser;
use knotfly_training::cli::{EvalCli, EvalTask, ReplannerArgs};
use knotfly_training::evaluate::evaluate_replanner;
use knotfly_training::plot::plot_flight;
use knotfly_training::report::{ReplannerSummary, trace_lines};
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = EvalCli::parse();
    let result = match cli.task {
        EvalTask::Replanner(args) => eval_replanner(args),
        EvalTask::Tracker(args) => {
            knotfly_training::tracker_eval::run(args).map_err(EvalError::from)
        }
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
    #[error("cannot write {path}: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
    #[error("cannot draw {path}: {message}")]
    Plot { path: String, message: String },
    #[error("simulation failed: {0}")]
    Simulation(#[from] knotfly_envs::SplineError),
    #[error("{0}")]
    Tracker(#[from] knotfly_training::tracker_eval::TrackerEvalError),
}

impl EvalError {
    fn exit_code(&self) -> u8 {
        match self {
            EvalError::Simulation(_) => 1,
            EvalError::Tracker(e) => e.exit_code(),
            _ => 2,
        }
    }
}

fn write_file(path: &std::path::Path, contents: &str) -> Result<(), EvalError> {
    std::fs::write(path, contents).map_err(|source| EvalError::Write {
        path: path.display().to_string(),
        source,
    })
}

fn eval_replanner(args: ReplannerArgs) -> Result<(), EvalError> {
    let mut cfg = args.preset.config();
    if let Some(rho) = args.density {
        cfg.forest.density = rho;
    }
    cfg.validate()?;
    let started = std::time::Instant::now();
    let flights = evaluate_replanner(&cfg, args.policy.agent(), args.episodes, args.seed)?;
    let summary = ReplannerSummary::new(&cfg, args.policy.name(), args.seed, &flights);
    print!("{}", summary.table());
    println!(
        "  {:<32} {:.1} s",
        "wall time",
        started.elapsed().as_secs_f64()
    );
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&summary).unwrap_or_default();
        write_file(path, &(text + "\n"))?;
    }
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
            plot_flight(&cfg, flight, path).map_err(|e| EvalError::Plot {
                path: path.display().to_string(),
                message: e.to_string(),
            })?;
        }
    }
    Ok(())
}
