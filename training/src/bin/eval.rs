//! `eval`: evaluate knotfly policies and baselines (docs/cli.md). Bad input exits with code 2,
//! a failure during a simulation with 1.

use clap::Parser;
use knotfly_training::cli::{EvalCli, EvalTask};
use knotfly_training::sanity::{self, SanityTask};
use knotfly_training::{act, replanner, results, tracker};
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = EvalCli::parse();
    let result = match cli.task {
        EvalTask::Replanner(args) => {
            replanner::run(args).map_err(|e| (e.exit_code(), e.to_string()))
        }
        EvalTask::Tracker(args) => tracker::run(args).map_err(|e| (e.exit_code(), e.to_string())),
        EvalTask::TrackerFloor(args) => {
            tracker::floor::run(args).map_err(|e| (e.exit_code(), e.to_string()))
        }
        EvalTask::Pendulum(args) => {
            sanity::run(SanityTask::Pendulum, args).map_err(|e| (e.exit_code(), e.to_string()))
        }
        EvalTask::Cartpole(args) => {
            sanity::run(SanityTask::CartPole, args).map_err(|e| (e.exit_code(), e.to_string()))
        }
        EvalTask::Act(args) => act::run(args).map_err(|e| (2, e.to_string())),
        EvalTask::Report(args) => results::run(args).map_err(|e| (e.exit_code(), e.to_string())),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err((code, message)) => {
            eprintln!("eval: error: {message}");
            ExitCode::from(code)
        }
    }
}
