//! # knotfly-training — the binaries and their reports
//!
//! `train` and `eval` (docs/cli.md): every argument ([`cli`]), the tasks and their tuned
//! defaults ([`tasks`]), the generic training loop for any environment ([`trainer`]: PPO on the
//! user's own `Env`, with checkpoints, resume, callbacks), the built-in tasks registered with it
//! ([`train`]), TensorBoard logging and progress ([`logging`]). Evaluation is by task, each with its Monte-Carlo runs, report and plot:
//! [`replanner`], [`tracker`] and the sanity tasks Pendulum and CartPole ([`sanity`]); [`act`]
//! prints one action of a checkpoint, and
//! [`results`] regenerates docs/results.md from all of them.

pub mod act;
pub mod checks;
pub mod cli;
pub mod logging;
pub mod output;
pub mod replanner;
pub mod results;
pub mod run_dir;
pub mod sanity;
pub mod tasks;
pub mod tracker;
pub mod train;
pub mod trainer;
pub mod values;
