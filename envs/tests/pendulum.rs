//! `Pendulum` against Gymnasium's `Pendulum-v1`, step by step.
//!
//! The reference trajectories are in `fixtures/pendulum_gymnasium.json`, written by
//! `fixtures/pendulum_gymnasium.py` (the gymnasium version is recorded in the file); Python is not
//! needed to run this test. Every episode starts from a fixed state and applies a fixed action
//! sequence, with out-of-range torques (clipped to ±2) and spins that reach the ±8 rad/s clip,
//! until the 200-step time limit truncates it.
//!
//! Tolerance: ~1e-6. Gymnasium mixes float32 and float64 — the action is a float32 array, so with
//! NumPy ≥ 2 (NEP 50 promotion: Python float × float32 → float32) `3/(m l²)·u` and `0.001·u²`
//! are float32 while θ, θ̇ and sin θ are float64 — and we compute everything in f64, so one step
//! differs by up to ~1.2e-8 in θ̇ when 3·u is not exact in float32; the observations are float32
//! in both (one ulp is 9.5e-7 at |θ̇| = 8). Each test states its bound and why.

mod common;

use common::floats;
use knotfly_envs::pendulum::{MAX_EPISODE_STEPS, Pendulum, angle_normalize};
use knotfly_envs::{Env, EnvError, VecEnv};
use serde_json::Value;

const TOLERANCE: f64 = 1e-6;

fn fixture() -> Value {
    common::gymnasium_fixture("pendulum_gymnasium.json")
}

fn bools(v: &Value) -> Vec<bool> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_bool().expect("bool"))
        .collect()
}

#[test]
fn fixture_records_its_gymnasium_version() {
    let f = fixture();
    assert_eq!(f["env_id"], "Pendulum-v1");
    let version = f["gymnasium_version"].as_str().expect("gymnasium_version");
    assert!(!version.is_empty());
    assert!(f["episodes"].as_array().expect("episodes").len() >= 5);
}

/// One fixture episode.
struct Episode {
    name: String,
    initial: (f64, f64),
    actions: Vec<f64>,
    observations: Vec<Vec<f64>>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    /// (θ, θ̇) after each step.
    states: Vec<(f64, f64)>,
}

fn episodes() -> Vec<Episode> {
    let f = fixture();
    f["episodes"]
        .as_array()
        .expect("episodes")
        .iter()
        .map(|e| {
            let initial = floats(&e["initial_state"]);
            let rows = |key: &str| -> Vec<Vec<f64>> {
                e[key].as_array().expect(key).iter().map(floats).collect()
            };
            Episode {
                name: e["name"].as_str().expect("name").to_string(),
                initial: (initial[0], initial[1]),
                actions: floats(&e["actions"]),
                observations: rows("observations"),
                rewards: floats(&e["rewards"]),
                terminated: bools(&e["terminated"]),
                truncated: bools(&e["truncated"]),
                states: rows("states").iter().map(|s| (s[0], s[1])).collect(),
            }
        })
        .collect()
}

/// Largest absolute differences seen: (observation, state, reward).
#[derive(Default, Debug)]
struct MaxError {
    observation: f64,
    state: f64,
    reward: f64,
}

impl MaxError {
    fn record(&mut self, obs: &[f32; 3], state: (f64, f64), reward: f64, e: &Episode, t: usize) {
        for (j, &o) in obs.iter().enumerate() {
            self.observation = self
                .observation
                .max((f64::from(o) - e.observations[t][j]).abs());
        }
        self.state = self
            .state
            .max((state.0 - e.states[t].0).abs())
            .max((state.1 - e.states[t].1).abs());
        self.reward = self.reward.max((reward - e.rewards[t]).abs());
    }
}

/// Every transition, started from Gymnasium's own state before it: the dynamics, the clips and
/// the reward agree to rounding (the only difference is Gymnasium's float32 `3·u`, ≤ 1.2e-8 in
/// θ̇, plus one float32 ulp in the observation: ≤ 9.5e-7 at |θ̇| = 8).
#[test]
fn every_transition_matches_gymnasium_from_its_state() {
    let mut worst = MaxError::default();
    let (mut torque_clipped, mut speed_clipped) = (false, false);
    for e in episodes() {
        for t in 0..e.actions.len() {
            let before = if t == 0 { e.initial } else { e.states[t - 1] };
            let mut env = Pendulum::new(0);
            env.set_state(before.0, before.1);
            let mut obs = [0.0f32; 3];
            let step = env.step(&[e.actions[t] as f32], &mut obs).unwrap();
            worst.record(&obs, env.state(), step.reward, &e, t);
            torque_clipped |= e.actions[t].abs() > 2.0;
            speed_clipped |= env.state().1.abs() == 8.0;
        }
    }
    eprintln!("one-step max errors: {worst:?}");
    assert!(worst.observation < TOLERANCE, "{worst:?}");
    assert!(worst.state < 1e-7, "{worst:?}");
    assert!(worst.reward < 1e-7, "{worst:?}");
    assert!(torque_clipped, "the fixture must exercise the torque clip");
    assert!(speed_clipped, "the fixture must exercise the speed clip");
}

/// Whole episodes, from the initial state to the time limit, with the truncation flag. Episodes
/// whose torques are exact in float32 after ×3 (constants, ±2, ±10, 1.75) match Gymnasium
/// bit-for-bit in θ, θ̇; the sine-torque episodes accumulate the float32 rounding of `3·u`
/// (≈1e-8 per step), which the dynamics amplify to a few 1e-7 over 200 steps — and the reward
/// (θ² with |θ| ≤ π, 0.1·θ̇² with |θ̇| ≤ 8) magnifies that by up to ~6×; hence 1e-5 there.
#[test]
fn episodes_match_gymnasium_up_to_the_time_limit() {
    let mut worst = MaxError::default();
    let mut exact_episodes = 0;
    for e in episodes() {
        let name = &e.name;
        // Gymnasium's float32 3·u equals our f64 one for every torque of this episode?
        let exact = e.actions.iter().all(|&a| {
            let u = (a as f32).clamp(-2.0, 2.0);
            f64::from(3.0f32 * u) == 3.0 * f64::from(u)
        });
        let mut episode_worst = MaxError::default();
        assert_eq!(
            e.actions.len(),
            MAX_EPISODE_STEPS as usize,
            "{name}: fixture episode must run into the time limit"
        );
        let mut env = Pendulum::new(0);
        let mut obs = [0.0f32; 3];
        env.reset(Some(0), &mut obs).unwrap();
        env.set_state(e.initial.0, e.initial.1);
        for (t, &a) in e.actions.iter().enumerate() {
            let step = env.step(&[a as f32], &mut obs).unwrap();
            worst.record(&obs, env.state(), step.reward, &e, t);
            episode_worst.record(&obs, env.state(), step.reward, &e, t);
            let ctx = format!("{name}, step {}", t + 1);
            assert_eq!(step.terminated, e.terminated[t], "{ctx}: terminated");
            assert_eq!(step.truncated, e.truncated[t], "{ctx}: truncated");
            assert!(
                (step.reward - e.rewards[t]).abs() < 1e-5,
                "{ctx}: reward {} vs gymnasium {}",
                step.reward,
                e.rewards[t]
            );
        }
        assert!(e.truncated[e.actions.len() - 1]);
        assert!(!e.truncated[..e.actions.len() - 1].contains(&true));
        if exact {
            // Same arithmetic on both sides: only sin/cos may differ, by an ulp.
            exact_episodes += 1;
            assert!(episode_worst.state < 1e-12, "{name}: {episode_worst:?}");
            assert!(episode_worst.reward < 1e-9, "{name}: {episode_worst:?}");
        }
    }
    eprintln!("whole-episode max errors: {worst:?}");
    assert!(
        exact_episodes >= 4,
        "{exact_episodes} float32-exact episodes"
    );
    // One float32 ulp of θ̇ near 8 is 9.5e-7: allow two.
    assert!(worst.observation < 2.0 * TOLERANCE, "{worst:?}");
    assert!(worst.state < TOLERANCE, "{worst:?}");
}

#[test]
fn angle_normalize_is_a_floored_modulo_into_minus_pi_pi() {
    use std::f64::consts::PI;
    for (x, expected) in [
        (0.0, 0.0),
        (1.0, 1.0),
        (PI, -PI),
        (-PI, -PI),
        (3.0 * PI / 2.0, -PI / 2.0),
        (-3.0 * PI / 2.0, PI / 2.0),
        (7.5, 7.5 - 2.0 * PI),
        (-7.5, -7.5 + 2.0 * PI),
    ] {
        let got = angle_normalize(x);
        assert!(
            (got - expected).abs() < 1e-12,
            "angle_normalize({x}) = {got}"
        );
        assert!((-PI..PI).contains(&got));
    }
}

#[test]
fn reset_draws_gymnasium_ranges_and_is_a_function_of_the_seed() {
    let mut env = Pendulum::new(0);
    let mut obs = [0.0f32; 3];
    let mut seen_negative = false;
    for seed in 0..500 {
        env.reset(Some(seed), &mut obs).unwrap();
        let (th, thdot) = env.state();
        assert!((-std::f64::consts::PI..std::f64::consts::PI).contains(&th));
        assert!((-1.0..1.0).contains(&thdot));
        seen_negative |= th < 0.0;
        assert_eq!(obs, [th.cos() as f32, th.sin() as f32, thdot as f32]);
        let mut again = Pendulum::new(99);
        let mut obs2 = [0.0f32; 3];
        again.reset(Some(seed), &mut obs2).unwrap();
        assert_eq!(obs, obs2, "seed {seed}");
    }
    assert!(seen_negative);
}

#[test]
fn step_before_reset_and_wrong_sizes_are_errors() {
    let mut env = Pendulum::new(0);
    let mut obs = [0.0f32; 3];
    assert_eq!(env.step(&[0.0], &mut obs), Err(EnvError::NotReset));
    env.reset(None, &mut obs).unwrap();
    assert!(matches!(
        env.step(&[0.0, 1.0], &mut obs),
        Err(EnvError::Dimension { what: "action", .. })
    ));
    assert!(matches!(
        env.reset(None, &mut [0.0f32; 2]),
        Err(EnvError::Dimension {
            what: "observation",
            ..
        })
    ));
}

#[test]
fn time_limit_is_200_steps_in_a_vector_env() {
    let mut envs = VecEnv::new(vec![Pendulum::new(0)], 3).unwrap();
    for t in 1..=MAX_EPISODE_STEPS {
        envs.step(&[0.5]).unwrap();
        assert_eq!(envs.truncated()[0], t == MAX_EPISODE_STEPS, "step {t}");
        assert!(!envs.terminated()[0]);
    }
}
