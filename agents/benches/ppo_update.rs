//! The PPO update phase alone: `cargo bench -p knotfly-agents --bench ppo_update`.
//!
//! One [`Ppo::update`] is a rollout and then `update_epochs` passes of minibatch steps (forward
//! and backward through actor and critic, the global gradient clip, Adam). Criterion is given
//! only the update phase's own seconds ([`UpdateReport::update_seconds`]), so the environment
//! and the rollout's policy calls are not counted. The environment is a stand-in of the
//! task's observation and action sizes whose step costs nothing, so the same batch shapes as
//! training go through the network:
//!
//! * `pendulum`: 3 → 64 → 64 → 1 actor and 3 → 64 → 64 → 1 critic, 8 × 256 = 2,048 samples,
//!   8 minibatches of 256, 10 epochs (80 minibatch steps), the `train pendulum` defaults;
//! * `replanner`: 101 → 64 → 64 → 16 actor, 32 × 64 = 2,048 samples, 4 minibatches of 512, 10
//!   epochs (40 minibatch steps), the `train replanner` defaults;
//! * `tracker`: 25 → 64 → 64 → 2 actor, 16 × 256 = 4,096 samples, 8 minibatches of 512, 10 epochs
//!   (80 minibatch steps), the `train tracker` defaults on `default`.
//!
//! Everything runs inside one rayon pool's `install`, as `train` runs it.

use criterion::{Criterion, criterion_group};
use knotfly_agents::{Ppo, PpoConfig};
use knotfly_envs::env::{Env, EnvError, EnvSpec, Step, check_len};
use std::time::Duration;

/// A stand-in environment of a task's sizes: the observation is a smooth function of the step
/// and the action, the reward a bounded one, and episodes are cut after 200 steps.
struct SizedEnv {
    observation_dim: usize,
    action_dim: usize,
    step: usize,
    phase: f32,
}

impl SizedEnv {
    fn new(observation_dim: usize, action_dim: usize) -> Self {
        Self {
            observation_dim,
            action_dim,
            step: 0,
            phase: 0.0,
        }
    }

    fn observe(&self, observation: &mut [f32]) {
        for (i, o) in observation.iter_mut().enumerate() {
            *o = (self.phase + 0.37 * i as f32).sin();
        }
    }
}

impl Env for SizedEnv {
    fn spec(&self) -> EnvSpec {
        EnvSpec::continuous(
            self.observation_dim,
            vec![-1.0; self.action_dim],
            vec![1.0; self.action_dim],
        )
    }

    fn reset(&mut self, seed: Option<u64>, observation: &mut [f32]) -> Result<(), EnvError> {
        check_len("observation", self.observation_dim, observation.len())?;
        self.step = 0;
        self.phase = seed.unwrap_or(0) as f32 * 0.1;
        self.observe(observation);
        Ok(())
    }

    fn step(&mut self, action: &[f32], observation: &mut [f32]) -> Result<Step, EnvError> {
        check_len("action", self.action_dim, action.len())?;
        check_len("observation", self.observation_dim, observation.len())?;
        let push: f32 = action.iter().map(|a| a.clamp(-1.0, 1.0)).sum();
        self.phase += 0.05 + 0.01 * push;
        self.step += 1;
        self.observe(observation);
        Ok(Step {
            reward: -f64::from(push * push),
            terminated: false,
            truncated: self.step >= 200,
        })
    }
}

/// The update shapes of the built-in tasks' defaults: name, observation and action sizes, and
/// the PPO configuration.
fn shapes() -> Vec<(&'static str, usize, usize, PpoConfig)> {
    let base = PpoConfig {
        total_steps: u64::MAX / 2,
        ..PpoConfig::default()
    };
    vec![
        (
            "pendulum",
            3,
            1,
            PpoConfig {
                num_envs: 8,
                num_steps: 256,
                num_minibatches: 8,
                ..base.clone()
            },
        ),
        (
            "replanner",
            101,
            16,
            PpoConfig {
                num_envs: 32,
                num_steps: 64,
                num_minibatches: 4,
                ..base.clone()
            },
        ),
        (
            "tracker",
            25,
            2,
            PpoConfig {
                num_envs: 16,
                num_steps: 256,
                num_minibatches: 8,
                ..base
            },
        ),
    ]
}

fn update(c: &mut Criterion) {
    let pool = rayon::ThreadPoolBuilder::new()
        .build()
        .expect("a rayon pool for the benchmark");
    let mut group = c.benchmark_group("ppo-update");
    group.sample_size(10);
    for (name, observation_dim, action_dim, config) in shapes() {
        let envs = (0..config.num_envs)
            .map(|_| SizedEnv::new(observation_dim, action_dim))
            .collect();
        let mut ppo = Ppo::new(config, envs).expect("a valid benchmark configuration");
        group.bench_function(name, |b| {
            b.iter_custom(|iterations| {
                pool.install(|| {
                    (0..iterations)
                        .map(|_| {
                            let report = ppo.update().expect("a PPO update");
                            Duration::from_secs_f64(report.update_seconds)
                        })
                        .sum()
                })
            })
        });
    }
    group.finish();
}

criterion_group!(benches, update);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
