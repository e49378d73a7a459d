//! The replanner's training episodes do not change for a seed: the first two decisions that
//! `reset` draws for each of 20 seeds, on both presets and both episode kinds, with the reward of
//! the action origin, are compared bit for bit with a fixture written before any change to the
//! rollout's speed (`fixtures/replanner_episodes.json`). A change that draws other episodes must
//! re-write the fixture (`KNOTFLY_WRITE_FIXTURES=1 cargo test --release --test
//! replanner_episodes`), say why, and re-train the shipped policies.

use knotfly_envs::env::Env;
use knotfly_envs::replanner::{DecisionKind, EpisodeKind, ReplannerEnv, ReplannerPreset};
use serde_json::{Value, json};

const FIXTURE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/fixtures/replanner_episodes.json"
);

/// Every case's first two episodes: the observation, the decision's u0 and ū, and the reward of
/// the zero action (the action origin).
fn episodes() -> Value {
    let mut cases = Vec::new();
    for preset in [ReplannerPreset::Default, ReplannerPreset::Thesis] {
        for kind in [EpisodeKind::Repair, EpisodeKind::OneDecision] {
            for seed in 0..20u64 {
                // The knot decision's environment, on either preset.
                let cfg = preset.config().with_decision(DecisionKind::Knot);
                let mut env = ReplannerEnv::with_episodes(cfg.clone(), kind, 0);
                let mut obs = vec![0.0; kind.observation_dim(&cfg)];
                let mut drawn = Vec::new();
                for episode in 0..2 {
                    let reseed = (episode == 0).then_some(seed);
                    env.reset(reseed, &mut obs).unwrap();
                    let (u0, u_bar) = {
                        let d = env.decision().unwrap();
                        (d.u0, d.u_bar)
                    };
                    let first = obs.clone();
                    let step = env.step(&vec![0.0; cfg.action_dim()], &mut obs).unwrap();
                    drawn.push(json!({
                        "observation": first.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                        "u0": u0.to_bits(),
                        "u_bar": u_bar.to_bits(),
                        "reward": step.reward.to_bits(),
                    }));
                }
                cases.push(json!({
                    "preset": preset.name(),
                    "kind": format!("{kind:?}"),
                    "seed": seed,
                    "episodes": drawn,
                }));
            }
        }
    }
    Value::Array(cases)
}

#[test]
fn the_first_decisions_of_20_seeds_are_those_of_the_fixture() {
    let now = episodes();
    if std::env::var_os("KNOTFLY_WRITE_FIXTURES").is_some() {
        std::fs::write(FIXTURE, serde_json::to_string(&now).unwrap()).unwrap();
        return;
    }
    let text = std::fs::read_to_string(FIXTURE).unwrap();
    let fixture: Value = serde_json::from_str(&text).unwrap();
    let (now, fixture) = (now.as_array().unwrap(), fixture.as_array().unwrap());
    assert_eq!(now.len(), fixture.len());
    for (a, b) in now.iter().zip(fixture) {
        assert_eq!(
            a, b,
            "{} {} seed {}: the episode changed",
            b["preset"], b["kind"], b["seed"]
        );
    }
}
