//! `train`: train a PPO agent on a knotfly task (docs/cli.md). Bad input exits with code 2.

use knotfly_training::cli::train_main;
use knotfly_training::registry::Registry;
use std::process::ExitCode;

fn main() -> ExitCode {
    train_main(&Registry::builtin())
}
