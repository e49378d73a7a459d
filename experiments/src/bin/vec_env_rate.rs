//! Steps per second of the rayon vector env on a task's training environment, with uniformly
//! random actions from a seeded stream: the Rust side of the Python package's throughput table
//! (python/README.md).
//!
//!     RAYON_NUM_THREADS=2 cargo run --release -p knotfly-experiments --bin vec_env_rate -- TASK [envs] [steps] [seed]
//!
//! (defaults 32 environments, 20,000 vector steps, seed 1; the `default` presets).

use knotfly_envs::env::ActionSpace;
use knotfly_envs::vec_env::VecEnv;
use knotfly_policies::task_envs::training_env;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let task = args.get(1).map_or("tracker", String::as_str);
    let number =
        |i: usize, default: u64| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(default);
    let (n, steps, seed) = (number(2, 32) as usize, number(3, 20_000), number(4, 1));
    let envs = (0..n)
        .map(|_| training_env(task, None, None, 0))
        .collect::<Result<Vec<_>, _>>()?;
    let mut envs = VecEnv::new(envs, seed)?;
    let mut rng = StdRng::seed_from_u64(seed);
    let space = envs.spec().action_space.clone();
    let mut actions = vec![0f32; n * envs.spec().action_dim()];
    let started = Instant::now();
    for _ in 0..steps {
        for (i, a) in actions.iter_mut().enumerate() {
            *a = match &space {
                ActionSpace::Discrete { n } => rng.random_range(0..*n) as f32,
                ActionSpace::Box { low, high } => {
                    let k = i % low.len();
                    rng.random_range(low[k]..=high[k])
                }
            };
        }
        envs.step(&actions)?;
    }
    let seconds = started.elapsed().as_secs_f64();
    let rate = (steps as f64 * n as f64) / seconds;
    println!("{task}: {n} envs × {steps} steps in {seconds:.2} s: {rate:.0} env steps/s");
    Ok(())
}
