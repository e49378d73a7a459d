//! Starting PPO from another policy (`Ppo::warm_start`, `PpoConfig::value_warmup_updates`):
//! the actor and the observation statistics are the given policy's, the critic and log σ the
//! learner's own; the statistics stay frozen; the value warm-up leaves the actor untouched and
//! PPO moves it after; a policy of another shape, or a learner that has updated, is refused.

use knotfly_agents::{Ppo, PpoConfig};
use knotfly_envs::pendulum::Pendulum;
use knotfly_policies::Checkpoint;

fn pendulums(n: usize) -> Vec<Pendulum> {
    (0..n).map(|_| Pendulum::new(0)).collect()
}

/// 2 envs × 64 steps, 4 minibatches, 2 epochs, for `updates` updates.
fn config(seed: u64, updates: u64) -> PpoConfig {
    PpoConfig {
        num_envs: 2,
        num_steps: 64,
        num_minibatches: 4,
        update_epochs: 2,
        total_steps: 128 * updates,
        seed,
        ..PpoConfig::default()
    }
}

/// The tensors of `checkpoint` whose names start with `part`.
fn part(checkpoint: &Checkpoint, part: &str) -> Vec<Vec<f32>> {
    checkpoint
        .tensors
        .iter()
        .filter(|t| t.name.starts_with(part))
        .map(|t| t.values.clone())
        .collect()
}

fn in_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
        .install(f)
}

#[test]
fn a_warm_started_learner_takes_the_actor_and_statistics_and_keeps_its_critic() {
    in_pool(|| {
        let mut source = Ppo::new(config(1, 2), pendulums(2)).unwrap();
        while !source.finished() {
            source.update().unwrap();
        }
        let given = source.checkpoint("pendulum", None);

        let fresh = Ppo::new(config(9, 3), pendulums(2)).unwrap();
        let own = fresh.checkpoint("pendulum", None);
        let mut learner = Ppo::new(
            PpoConfig {
                value_warmup_updates: 2,
                log_std_init: -2.0,
                ..config(9, 3)
            },
            pendulums(2),
        )
        .unwrap();
        learner.warm_start(&given).unwrap();
        let started = learner.checkpoint("pendulum", None);
        assert_eq!(part(&started, "actor."), part(&given, "actor."));
        assert_eq!(part(&started, "critic."), part(&own, "critic."));
        assert_ne!(part(&started, "critic."), part(&given, "critic."));
        assert_eq!(part(&started, "log_std"), vec![vec![-2.0]]);
        let statistics = &given.meta.observation_normalization;
        assert_eq!(&started.meta.observation_normalization, statistics);

        // Two updates of the value warm-up: the critic learns, the actor and σ do not, and the
        // statistics stay the given policy's.
        learner.update().unwrap();
        learner.update().unwrap();
        let warmed = learner.checkpoint("pendulum", None);
        assert_eq!(part(&warmed, "actor."), part(&given, "actor."));
        assert_eq!(part(&warmed, "log_std"), vec![vec![-2.0]]);
        assert_ne!(part(&warmed, "critic."), part(&started, "critic."));
        assert_eq!(&warmed.meta.observation_normalization, statistics);

        // Then PPO moves the actor.
        learner.update().unwrap();
        let tuned = learner.checkpoint("pendulum", None);
        assert_ne!(part(&tuned, "actor."), part(&given, "actor."));
        assert_eq!(&tuned.meta.observation_normalization, statistics);
    });
}

#[test]
fn a_policy_of_another_shape_or_a_learner_that_has_updated_is_refused() {
    in_pool(|| {
        let wide = Ppo::new(
            PpoConfig {
                hidden: vec![32],
                ..config(1, 1)
            },
            pendulums(2),
        )
        .unwrap();
        let given = wide.checkpoint("pendulum", None);
        let mut learner = Ppo::new(config(2, 2), pendulums(2)).unwrap();
        let error = learner.warm_start(&given).unwrap_err().to_string();
        assert!(
            error.contains("[32]") && error.contains("[64, 64]"),
            "{error}"
        );

        let same = Ppo::new(config(3, 1), pendulums(2)).unwrap();
        learner.update().unwrap();
        let error = learner
            .warm_start(&same.checkpoint("pendulum", None))
            .unwrap_err()
            .to_string();
        assert!(error.contains("1 updates already"), "{error}");
    });
}

#[test]
fn a_value_warmup_longer_than_the_run_is_refused_by_name() {
    let bad = PpoConfig {
        value_warmup_updates: 3,
        ..config(1, 2)
    };
    let error = bad.validate().unwrap_err();
    assert_eq!(error.field, "value_warmup_updates");
}
