//! The rayon vector environment: auto-reset with the final observation kept, episode statistics,
//! terminated vs truncated, action clipping, non-finite actions, thread-count independence and
//! per-episode seeding (docs/training.md, "Environments", `vec_env.rs` module docs).

use knotfly_envs::pendulum::{MAX_EPISODE_STEPS, Pendulum};
use knotfly_envs::seeding::derive;
use knotfly_envs::{Env, EnvError, EnvSpec, EpisodeStats, Step, VecEnv};

/// A tiny test environment: it terminates at step `terminate_at` and is truncated at step
/// `truncate_at` (whichever comes first; both on the same step is possible). Its observation is
/// (episode seed mod 1000, steps taken, last action component 0 *as received*, last action
/// component 1 as received), its reward at step t is t (1-based), so a return is t(t+1)/2.
struct Counter {
    terminate_at: u32,
    truncate_at: u32,
    seed: u64,
    steps: u32,
    last_action: [f32; 2],
    /// Every action this environment received, in order.
    received: Vec<[f32; 2]>,
}

impl Counter {
    fn new(terminate_at: u32, truncate_at: u32) -> Self {
        Self {
            terminate_at,
            truncate_at,
            seed: 0,
            steps: 0,
            last_action: [0.0; 2],
            received: Vec::new(),
        }
    }

    fn write(&self, observation: &mut [f32]) {
        observation[0] = (self.seed % 1000) as f32;
        observation[1] = self.steps as f32;
        observation[2] = self.last_action[0];
        observation[3] = self.last_action[1];
    }
}

impl Env for Counter {
    fn spec(&self) -> EnvSpec {
        EnvSpec::continuous(4, vec![-1.0, 0.0], vec![1.0, 0.5])
    }

    fn reset(&mut self, seed: Option<u64>, observation: &mut [f32]) -> Result<(), EnvError> {
        self.seed = seed.expect("the vector env always seeds its resets");
        self.steps = 0;
        self.last_action = [0.0; 2];
        self.write(observation);
        Ok(())
    }

    fn step(&mut self, action: &[f32], observation: &mut [f32]) -> Result<Step, EnvError> {
        self.steps += 1;
        self.last_action = [action[0], action[1]];
        self.received.push(self.last_action);
        self.write(observation);
        Ok(Step {
            reward: f64::from(self.steps),
            terminated: self.steps == self.terminate_at,
            truncated: self.steps == self.truncate_at,
        })
    }
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("rayon pool")
}

#[test]
fn terminated_and_truncated_are_kept_apart() {
    // env 0 terminates at step 3, env 1 is truncated at step 4, env 2 does both at step 5
    // (termination wins: no bootstrap), env 3 never ends within the test.
    let envs = vec![
        Counter::new(3, 100),
        Counter::new(100, 4),
        Counter::new(5, 5),
        Counter::new(100, 100),
    ];
    let mut v = VecEnv::new(envs, 11).unwrap();
    let mut flags = Vec::new();
    let mut all_stats = Vec::new();
    for _ in 0..5 {
        v.step(&[0.0; 8]).unwrap();
        flags.push((v.terminated().to_vec(), v.truncated().to_vec()));
        all_stats.extend(v.drain_finished());
    }
    let (f, t) = (false, true);
    assert_eq!(flags[0], (vec![f, f, f, f], vec![f, f, f, f]));
    assert_eq!(flags[2], (vec![t, f, f, f], vec![f, f, f, f]));
    assert_eq!(flags[3], (vec![f, f, f, f], vec![f, t, f, f]));
    assert_eq!(flags[4], (vec![f, f, t, f], vec![f, f, f, f]));
    assert_eq!(
        all_stats,
        vec![
            EpisodeStats {
                env: 0,
                episode_return: 6.0,
                length: 3,
                terminated: true
            },
            EpisodeStats {
                env: 1,
                episode_return: 10.0,
                length: 4,
                terminated: false
            },
            EpisodeStats {
                env: 2,
                episode_return: 15.0,
                length: 5,
                terminated: true
            },
        ]
    );
    // After its step-5 end, env 2's final observation is its last one (5 steps taken) while
    // its current observation is the next episode's first (0 steps); env 3 has none.
    assert_eq!(v.final_observation(2).unwrap()[1], 5.0);
    assert_eq!(v.observations()[2 * 4 + 1], 0.0);
    assert!(v.final_observation(3).is_none());
    assert!(
        v.final_observation(0).is_none(),
        "env 0 ended two steps ago"
    );
    // Counters: env 0 started its second episode at step 3 and has taken 2 steps since.
    assert_eq!(v.counters()[0].episodes, 2);
    assert_eq!(v.counters()[0].episode_length, 2);
    assert_eq!(v.counters()[0].episode_return, 3.0);
}

#[test]
fn actions_are_clipped_to_the_bounds_before_reaching_the_env() {
    let mut v = VecEnv::new(vec![Counter::new(100, 100), Counter::new(100, 100)], 0).unwrap();
    let actions = [5.0, -3.0, -0.25, 0.75, -7.0, 0.2, 0.999, 0.0];
    v.step(&actions[..4]).unwrap();
    v.step(&actions[4..]).unwrap();
    assert_eq!(v.envs()[0].received, vec![[1.0, 0.0], [-1.0, 0.2]]);
    assert_eq!(v.envs()[1].received, vec![[-0.25, 0.5], [0.999, 0.0]]);
    // The observation shows what the env received, not what the caller passed.
    assert_eq!(&v.observations()[2..4], &[-1.0, 0.2]);
}

#[test]
fn non_finite_actions_are_rejected_before_any_env_steps() {
    let mut v = VecEnv::new(vec![Counter::new(100, 100), Counter::new(100, 100)], 0).unwrap();
    let before = v.observations().to_vec();
    for (bad, index) in [(f32::NAN, 3), (f32::INFINITY, 0), (f32::NEG_INFINITY, 2)] {
        let mut actions = [0.1f32; 4];
        actions[index] = bad;
        assert_eq!(
            v.step(&actions),
            Err(EnvError::NonFinite {
                what: "action",
                index
            })
        );
    }
    assert!(v.envs().iter().all(|e| e.received.is_empty()));
    assert_eq!(v.observations(), before.as_slice());
    assert!(matches!(
        v.step(&[0.0; 3]),
        Err(EnvError::Dimension {
            what: "actions",
            expected: 4,
            got: 3
        })
    ));
}

#[test]
fn episode_k_of_env_i_is_seeded_by_derive_derive_seed_i_k() {
    let seed = 1234;
    let mut v = VecEnv::new(
        vec![
            Counter::new(2, 100),
            Counter::new(3, 100),
            Counter::new(100, 100),
        ],
        seed,
    )
    .unwrap();
    let expect = |i: u64, k: u64| (derive(derive(seed, i), k) % 1000) as f32;
    assert_eq!(v.observations()[0], expect(0, 0));
    assert_eq!(v.observations()[4], expect(1, 0));
    assert_eq!(v.observations()[8], expect(2, 0));
    let mut seen: Vec<Vec<f32>> = vec![Vec::new(); 3];
    for _ in 0..6 {
        v.step(&[0.0; 6]).unwrap();
        for (i, s) in seen.iter_mut().enumerate() {
            let first = v.observations()[i * 4];
            if s.last() != Some(&first) {
                s.push(first);
            }
        }
    }
    // env 0 ends every 2 steps: episodes 0–3 seen in 6 steps; env 1 every 3: episodes 0–2.
    assert_eq!(
        seen[0],
        vec![expect(0, 0), expect(0, 1), expect(0, 2), expect(0, 3)]
    );
    assert_eq!(seen[1], vec![expect(1, 0), expect(1, 1), expect(1, 2)]);
    assert_eq!(seen[2], vec![expect(2, 0)]);
}

/// A fixed, varied action sequence for `n` Pendulums: torques in [−3, 3] (some beyond the bounds).
fn pendulum_actions(step: usize, n: usize) -> Vec<f32> {
    (0..n)
        .map(|i| (((step * 31 + i * 17) % 61) as f32 / 10.0) - 3.0)
        .collect()
}

#[test]
fn pendulum_auto_reset_final_observation_and_episode_statistics() {
    let (n, seed) = (3, 42);
    let mut v = VecEnv::new((0..n).map(|_| Pendulum::new(0)).collect(), seed).unwrap();
    // Reference: the same episodes played by hand on single Pendulums.
    let mut refs: Vec<Pendulum> = (0..n).map(|_| Pendulum::new(7)).collect();
    let mut ref_obs = vec![[0.0f32; 3]; n];
    for (i, (env, obs)) in refs.iter_mut().zip(&mut ref_obs).enumerate() {
        env.reset(Some(derive(derive(seed, i as u64), 0)), obs)
            .unwrap();
    }
    assert_eq!(v.observations(), ref_obs.concat().as_slice());
    let mut returns = vec![0.0f64; n];
    for step in 0..MAX_EPISODE_STEPS as usize {
        let actions = pendulum_actions(step, n);
        v.step(&actions).unwrap();
        let last = step + 1 == MAX_EPISODE_STEPS as usize;
        for i in 0..n {
            let r = refs[i]
                .step(&[actions[i].clamp(-2.0, 2.0)], &mut ref_obs[i])
                .unwrap();
            assert_eq!(v.rewards()[i], r.reward);
            returns[i] += v.rewards()[i];
            assert_eq!(v.truncated()[i], last, "step {}", step + 1);
            assert!(!v.terminated()[i]);
            if !last {
                assert_eq!(&v.observations()[i * 3..(i + 1) * 3], &ref_obs[i]);
                assert!(v.final_observation(i).is_none());
            }
        }
    }
    let stats = v.drain_finished();
    assert_eq!(stats.len(), n);
    for (i, s) in stats.iter().enumerate() {
        // The final observation is the old episode's last one ...
        assert_eq!(v.final_observation(i).unwrap(), &ref_obs[i]);
        // ... and the current one the new episode's first, seeded derive(derive(seed, i), 1).
        let mut fresh = [0.0f32; 3];
        Pendulum::new(0)
            .reset(Some(derive(derive(seed, i as u64), 1)), &mut fresh)
            .unwrap();
        assert_eq!(&v.observations()[i * 3..(i + 1) * 3], &fresh);
        assert_ne!(fresh, ref_obs[i]);
        assert_eq!(s.env, i);
        assert_eq!(s.length, 200);
        assert!(!s.terminated);
        assert_eq!(s.episode_return, returns[i], "return = sum of rewards");
        assert!(s.episode_return < 0.0);
    }
    assert!(v.drain_finished().is_empty());
    assert_eq!(v.counters()[0].episodes, 2);
    assert_eq!(v.counters()[0].episode_length, 0);
}

/// Everything observable after `steps` steps of `n` Pendulums: observations, rewards, flags,
/// final observations and finished episodes, as bits.
fn pendulum_trace(n: usize, steps: usize, seed: u64) -> Vec<u64> {
    let mut v = VecEnv::new((0..n).map(|_| Pendulum::new(0)).collect(), seed).unwrap();
    let mut trace = Vec::new();
    for step in 0..steps {
        v.step(&pendulum_actions(step, n)).unwrap();
        trace.extend(v.observations().iter().map(|x| u64::from(x.to_bits())));
        trace.extend(v.rewards().iter().map(|x| x.to_bits()));
        for i in 0..n {
            trace.push(u64::from(v.terminated()[i]) | u64::from(v.truncated()[i]) << 1);
            if let Some(f) = v.final_observation(i) {
                trace.extend(f.iter().map(|x| u64::from(x.to_bits())));
            }
        }
        for s in v.drain_finished() {
            trace.extend([s.env as u64, s.episode_return.to_bits(), s.length]);
        }
    }
    trace
}

#[test]
fn results_are_identical_with_one_and_two_threads() {
    let (n, steps, seed) = (7, 450, 5);
    let one = pool(1).install(|| pendulum_trace(n, steps, seed));
    let two = pool(2).install(|| pendulum_trace(n, steps, seed));
    assert_eq!(one.len(), two.len());
    assert!(one == two, "1-thread and 2-thread runs differ");
    // ... and the trace does depend on the seed (the comparison is not vacuous).
    let other = pool(2).install(|| pendulum_trace(n, steps, seed + 1));
    assert_ne!(one, other);
}

#[test]
fn construction_checks_the_environments() {
    assert!(matches!(
        VecEnv::<Pendulum>::new(Vec::new(), 0),
        Err(EnvError::Dimension { .. })
    ));
}
