//! `train`: train a PPO agent on a knotfly task (docs/cli.md). Bad input exits with code 2.

use knotfly_training::cli::train_main;
use knotfly_training::registry::Registry;
use std::process::ExitCode;

fn main() -> ExitCode {
    train_main(&Registry::builtin())
}

/// mimalloc instead of the system allocator: Burn's eager CPU backend allocates a fresh buffer
/// for nearly every tensor operation, and glibc's malloc returned those pages to the kernel and
/// faulted them back in (about 600,000 page faults in a 9-second Pendulum run). The same
/// arithmetic, so the same weights; the update about a quarter faster (docs/performance.md).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;
