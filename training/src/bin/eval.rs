//! `eval`: evaluate knotfly policies and baselines (docs/cli.md). Bad input exits with code 2,
//! a failure during a simulation with 1.

use knotfly_training::cli::eval_main;
use knotfly_training::registry::Registry;
use std::process::ExitCode;

fn main() -> ExitCode {
    eval_main(&Registry::builtin())
}
