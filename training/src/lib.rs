//! # knotfly-training — the binaries and their reports
//!
//! `train` and `eval` (docs/cli.md), built from a registry of tasks ([`registry`]; the command
//! lines in [`cli`], how `train <task>` runs any task in [`train_flow`]). A task ([`task::Task`])
//! is one module: the sanity tasks Pendulum and CartPole ([`sanity`]), the [`replanner`] and
//! the [`tracker`], each with its defaults, its `[env]` table, its training and its `eval`
//! (Monte-Carlo runs, report, plot). Underneath, for any task: the configuration ([`config`]),
//! the generic training loop for any environment ([`trainer`]: PPO on the user's own `Env`, with
//! checkpoints, resume, callbacks), TensorBoard logging and progress ([`logging`]). [`act`]
//! prints one action of a checkpoint, and [`results`] regenerates docs/results.md.

pub mod act;
pub mod checks;
pub mod cli;
pub mod config;
pub mod logging;
pub mod output;
pub mod registry;
pub mod replanner;
pub mod results;
pub mod run_dir;
pub mod sanity;
pub mod stack;
pub mod task;
pub mod tracker;
pub mod train_flow;
pub mod trainer;
pub mod values;
