//! The non-finite guard: a NaN from an environment stops training with an error that says where,
//! before any parameter is updated with it.

use knotfly_agents::{Ppo, PpoConfig, PpoError};
use knotfly_envs::{Env, EnvError, EnvSpec, Step};

/// Observes a counter, rewards 1, and from `bad_after` steps on returns `bad` as the reward (or
/// the observation).
struct Faulty {
    t: u64,
    bad_after: u64,
    in_observation: bool,
}

impl Env for Faulty {
    fn spec(&self) -> EnvSpec {
        EnvSpec::continuous(1, vec![-1.0], vec![1.0])
    }
    fn reset(&mut self, _seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        obs[0] = 0.0;
        Ok(())
    }
    fn step(&mut self, _action: &[f32], obs: &mut [f32]) -> Result<Step, EnvError> {
        self.t += 1;
        let broken = self.t > self.bad_after;
        obs[0] = if broken && self.in_observation {
            f32::NAN
        } else {
            (self.t % 10) as f32
        };
        let reward = if broken && !self.in_observation {
            f64::NAN
        } else {
            1.0
        };
        Ok(Step {
            reward,
            terminated: false,
            truncated: self.t.is_multiple_of(10),
        })
    }
}

fn run(in_observation: bool) -> (Result<(), PpoError>, u64) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    pool.install(|| {
        let cfg = PpoConfig {
            num_envs: 2,
            num_steps: 16,
            num_minibatches: 2,
            update_epochs: 1,
            total_steps: 320,
            ..PpoConfig::default()
        };
        let envs = (0..2)
            .map(|_| Faulty {
                t: 0,
                bad_after: 40,
                in_observation,
            })
            .collect();
        let mut ppo = Ppo::new(cfg, envs).unwrap();
        let mut result = Ok(());
        while !ppo.finished() {
            if let Err(e) = ppo.update() {
                result = Err(e);
                break;
            }
        }
        (result, ppo.updates_done())
    })
}

#[test]
fn a_nan_reward_stops_training_and_says_where() {
    let (result, updates) = run(false);
    let err = result.unwrap_err();
    assert!(matches!(err, PpoError::NonFinite(_)), "{err}");
    assert!(err.to_string().contains("reward"), "{err}");
    // Each env steps 16 times per update: its 41st step, the first NaN, falls in update 3.
    assert_eq!(updates, 2);
}

#[test]
fn a_nan_observation_stops_training_and_says_where() {
    let (result, updates) = run(true);
    let err = result.unwrap_err();
    assert!(err.to_string().contains("observation"), "{err}");
    assert_eq!(updates, 2);
}
