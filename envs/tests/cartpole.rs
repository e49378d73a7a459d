//! `CartPole` against Gymnasium's `CartPole-v1`, step by step.
//!
//! The reference trajectories are in `fixtures/cartpole_gymnasium.json`, written by
//! `fixtures/cartpole_gymnasium.py` (the gymnasium version is recorded in the file); Python is not
//! needed to run this test. Every episode starts from a fixed state and replays the actions a
//! fixed rule took in Gymnasium, until the episode terminates (by the angle or by the cart's
//! position) or the 500-step time limit truncates it.
//!
//! Tolerance: Gymnasium 1.x computes CartPole in float64 (the state is a float64 array, the
//! action an integer) and rounds the observation to float32, which is what `CartPole` does, so
//! the arithmetic is the same operation for operation; only `sin`/`cos` come from different
//! libraries (NumPy's and Rust's libm), which may differ by an ulp. One step agrees to 1e-15
//! relative (measured 4.3e-16); whole episodes replayed open loop agree in every reward and flag,
//! and in the state to a few ulps while the pole falls, but the upright pole's instability grows
//! an ulp to ≈ 1.5e-5 over 400–500 balanced steps. Each test states its bound.

mod common;

use common::floats;
use knotfly_envs::cartpole::{
    ACTIONS, CartPole, MAX_EPISODE_STEPS, RESET_BOUND, THETA_THRESHOLD, X_THRESHOLD,
};
use knotfly_envs::{ActionSpace, Env, EnvError, VecEnv};
use serde_json::Value;

fn fixture() -> Value {
    common::gymnasium_fixture("cartpole_gymnasium.json")
}

fn state(v: &Value) -> [f64; 4] {
    let s = floats(v);
    [s[0], s[1], s[2], s[3]]
}

/// One fixture episode.
struct Episode {
    name: String,
    initial: [f64; 4],
    actions: Vec<f32>,
    observations: Vec<Vec<f64>>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    /// (x, ẋ, θ, θ̇) after each step.
    states: Vec<[f64; 4]>,
}

fn episodes() -> Vec<Episode> {
    let f = fixture();
    let bools = |v: &Value| -> Vec<bool> {
        v.as_array()
            .expect("array")
            .iter()
            .map(|x| x.as_bool().expect("bool"))
            .collect()
    };
    f["episodes"]
        .as_array()
        .expect("episodes")
        .iter()
        .map(|e| Episode {
            name: e["name"].as_str().expect("name").to_string(),
            initial: state(&e["initial_state"]),
            actions: floats(&e["actions"]).iter().map(|&a| a as f32).collect(),
            observations: e["observations"]
                .as_array()
                .expect("observations")
                .iter()
                .map(floats)
                .collect(),
            rewards: floats(&e["rewards"]),
            terminated: bools(&e["terminated"]),
            truncated: bools(&e["truncated"]),
            states: e["states"]
                .as_array()
                .expect("states")
                .iter()
                .map(state)
                .collect(),
        })
        .collect()
}

/// max |a − b| / max(1, |b|) over the components.
fn relative(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / y.abs().max(1.0))
        .fold(0.0, f64::max)
}

fn widen(obs: &[f32; 4]) -> [f64; 4] {
    obs.map(f64::from)
}

#[test]
fn fixture_covers_every_way_an_episode_ends() {
    let f = fixture();
    assert_eq!(f["env_id"], "CartPole-v1");
    assert!(!f["gymnasium_version"].as_str().expect("version").is_empty());
    let all = episodes();
    let last = |e: &Episode| *e.states.last().expect("a step");
    assert!(all.iter().any(|e| e.truncated.last() == Some(&true)));
    assert!(all.iter().any(|e| last(e)[0].abs() > X_THRESHOLD));
    assert!(all.iter().any(|e| last(e)[2].abs() > THETA_THRESHOLD));
    assert!(all.iter().any(|e| e.actions.len() == 1));
}

/// Every transition, started from Gymnasium's own state before it: the dynamics and the Euler
/// step agree to 1e-15 relative (an ulp of sin/cos), the termination flag and the reward exactly.
#[test]
fn every_transition_matches_gymnasium_from_its_state() {
    let mut worst = 0.0f64;
    let mut steps = 0;
    for e in episodes() {
        for t in 0..e.actions.len() {
            let before = if t == 0 { e.initial } else { e.states[t - 1] };
            let mut env = CartPole::new(0);
            env.set_state(before);
            let mut obs = [0.0f32; 4];
            let step = env.step(&[e.actions[t]], &mut obs).unwrap();
            worst = worst.max(relative(&env.state(), &e.states[t]));
            let ctx = format!("{}, step {}", e.name, t + 1);
            assert_eq!(step.reward, e.rewards[t], "{ctx}");
            assert_eq!(step.terminated, e.terminated[t], "{ctx}: terminated");
            // The time limit counts from `set_state`; only the first step is comparable here.
            if t == 0 {
                assert_eq!(step.truncated, e.truncated[t], "{ctx}: truncated");
            }
            steps += 1;
        }
    }
    eprintln!("one-step max relative state error over {steps} steps: {worst:e}");
    assert!(worst <= 1e-15, "{worst:e}");
}

/// Whole episodes from the initial state, replaying Gymnasium's actions open loop: every
/// reward, flag and the step the episode ends at are equal. The states agree to a few ulps for
/// as long as the pole falls (the short episodes, ≤ 50 steps: 1e-14 relative), but an ulp of
/// sin/cos grows with the upright pole's instability (e^{t·√(g/l)}) when actions are replayed
/// without feedback, to ≈ 1.5e-5 over the 400–500 steps of the balanced episodes; 1e-4 there.
#[test]
fn episodes_match_gymnasium_to_the_end() {
    let (mut worst_short, mut worst_long) = (0.0f64, 0.0f64);
    for e in episodes() {
        let mut env = CartPole::new(0);
        let mut obs = [0.0f32; 4];
        env.reset(Some(0), &mut obs).unwrap();
        env.set_state(e.initial);
        let mut worst = 0.0f64;
        for (t, &a) in e.actions.iter().enumerate() {
            let step = env.step(&[a], &mut obs).unwrap();
            let ctx = format!("{}, step {}", e.name, t + 1);
            worst = worst
                .max(relative(&env.state(), &e.states[t]))
                .max(relative(&widen(&obs), &e.observations[t]));
            assert_eq!(step.reward, e.rewards[t], "{ctx}: reward");
            assert_eq!(step.terminated, e.terminated[t], "{ctx}: terminated");
            assert_eq!(step.truncated, e.truncated[t], "{ctx}: truncated");
        }
        let ended = *e.terminated.last().unwrap() || *e.truncated.last().unwrap();
        assert!(ended, "{}: the fixture episode must end", e.name);
        assert!(e.actions.len() <= MAX_EPISODE_STEPS as usize);
        eprintln!(
            "{} ({} steps): max relative error {worst:e}",
            e.name,
            e.actions.len()
        );
        if e.actions.len() <= 50 {
            // Equal states to the ulp round to equal f32 observations.
            worst_short = worst_short.max(worst);
        } else {
            worst_long = worst_long.max(worst);
        }
    }
    assert!(worst_short <= 1e-14, "{worst_short:e}");
    assert!(worst_long <= 1e-4, "{worst_long:e}");
}

#[test]
fn reset_draws_gymnasium_ranges_and_is_a_function_of_the_seed() {
    let mut env = CartPole::new(0);
    let mut obs = [0.0f32; 4];
    let (mut low, mut high) = ([f64::MAX; 4], [f64::MIN; 4]);
    for seed in 0..500 {
        env.reset(Some(seed), &mut obs).unwrap();
        let s = env.state();
        for j in 0..4 {
            assert!((-RESET_BOUND..RESET_BOUND).contains(&s[j]));
            low[j] = low[j].min(s[j]);
            high[j] = high[j].max(s[j]);
        }
        assert_eq!(obs, s.map(|x| x as f32));
        let mut again = CartPole::new(99);
        let mut obs2 = [0.0f32; 4];
        again.reset(Some(seed), &mut obs2).unwrap();
        assert_eq!(obs, obs2, "seed {seed}");
    }
    // 500 uniform draws cover the interval: each end within 2 % of its width.
    for j in 0..4 {
        assert!(low[j] < -0.98 * RESET_BOUND && high[j] > 0.98 * RESET_BOUND);
    }
}

#[test]
fn spec_is_discrete_two() {
    let spec = CartPole::new(0).spec();
    assert_eq!(spec.observation_dim, 4);
    assert_eq!(spec.action_dim(), 1);
    assert_eq!(spec.action_space, ActionSpace::Discrete { n: ACTIONS });
    assert_eq!(ACTIONS, 2);
}

/// An index out of range, a non-integer, a non-finite number or a wrong-length slice is a typed
/// error, before and after a reset; stepping a terminated episode needs a reset.
#[test]
fn bad_actions_and_steps_out_of_turn_are_errors() {
    let mut env = CartPole::new(0);
    let mut obs = [0.0f32; 4];
    assert_eq!(env.step(&[0.0], &mut obs), Err(EnvError::NotReset));
    env.reset(Some(3), &mut obs).unwrap();
    for bad in [
        2.0f32,
        -1.0,
        0.5,
        1.0001,
        f32::NAN,
        f32::INFINITY,
        -0.0 - 1e-30,
    ] {
        let got = env.step(&[bad], &mut obs);
        assert!(
            matches!(got, Err(EnvError::DiscreteAction { n: 2, .. })),
            "{bad}: {got:?}"
        );
    }
    let err = env.step(&[2.0], &mut obs).unwrap_err().to_string();
    assert!(err.contains("action 2") && err.contains("0..2"), "{err}");
    assert!(matches!(
        env.step(&[0.0, 1.0], &mut obs),
        Err(EnvError::Dimension { what: "action", .. })
    ));
    assert!(matches!(
        env.reset(None, &mut [0.0f32; 3]),
        Err(EnvError::Dimension {
            what: "observation",
            ..
        })
    ));
    // −0.0 is the index 0.
    assert!(env.step(&[-0.0], &mut obs).is_ok());
    // Always pushing right topples the pole; the next step needs a reset.
    let mut terminated = false;
    for _ in 0..100 {
        if env.step(&[1.0], &mut obs).unwrap().terminated {
            terminated = true;
            break;
        }
    }
    assert!(terminated);
    assert_eq!(env.step(&[1.0], &mut obs), Err(EnvError::NotReset));
    env.reset(None, &mut obs).unwrap();
    assert!(env.step(&[1.0], &mut obs).is_ok());
}

/// In a vector env: bad indices are refused before any environment moves, and an episode that
/// terminates is reset at once with its final observation kept.
#[test]
fn vector_env_checks_indices_and_auto_resets() {
    let mut envs = VecEnv::new(vec![CartPole::new(0), CartPole::new(0)], 5).unwrap();
    let before = envs.observations().to_vec();
    for bad in [[0.0, 3.0], [1.0, 0.5], [f32::NAN, 0.0]] {
        assert!(envs.step(&bad).is_err(), "{bad:?}");
    }
    assert!(matches!(
        envs.step(&[0.0, 3.0]),
        Err(EnvError::DiscreteAction { n: 2, .. })
    ));
    assert!(matches!(
        envs.step(&[0.0]),
        Err(EnvError::Dimension {
            what: "actions",
            ..
        })
    ));
    assert_eq!(envs.observations(), &before[..], "no environment moved");
    assert!(envs.counters().iter().all(|c| c.episode_length == 0));
    let mut steps = 0;
    loop {
        envs.step(&[1.0, 0.0]).unwrap();
        steps += 1;
        if envs.terminated()[0] {
            break;
        }
        assert!(steps < 100, "pushing right must topple the pole");
    }
    let final_obs = envs.final_observation(0).unwrap();
    assert!(f64::from(final_obs[2]).abs() > THETA_THRESHOLD);
    assert!(f64::from(envs.observations()[2]).abs() <= RESET_BOUND);
    let finished = envs.drain_finished();
    assert_eq!(finished[0].length, steps);
    assert_eq!(finished[0].episode_return, steps as f64);
    assert!(finished[0].terminated);
}
