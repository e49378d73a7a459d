//! `rollout::gae` against a hand-computed example, and `explained_variance`.
//!
//! Conventions (`rollout.rs`, `ppo.rs`, docs/training.md, "PPO"): samples are time-major, sample (t, i) at index
//! `t·num_envs + i`; `episode_ended[k]` is true for a terminated *and* for a truncated step (after
//! the auto-reset, V(s_{t+1}) would belong to the next episode, so GAE never bootstraps across
//! it); and a truncated step's reward already includes γ·V(final observation) — PPO adds it when
//! it collects the rollout — so GAE treats both kinds of end alike, and the truncated episode is
//! still bootstrapped, through its reward.
//!
//! γ = 0.5 and λ = 0.75 (γλ = 0.375) with rewards and values that are multiples of 1/4 keep every
//! number below exact in binary; the comparisons allow 1e-6 only for safety.

use knotfly_agents::rollout::{explained_variance, gae};

const GAMMA: f64 = 0.5;
const LAMBDA: f64 = 0.75;

fn close(got: &[f32], want: &[f64]) {
    assert_eq!(got.len(), want.len());
    for (k, (&g, &w)) in got.iter().zip(want).enumerate() {
        assert!(
            (f64::from(g) - w).abs() < 1e-6,
            "index {k}: got {g}, expected {w}\n got {got:?}\nwant {want:?}"
        );
    }
}

/// 2 environments × 4 steps. Environment 0 terminates at t = 1 (its episode 0 is t = 0, 1; a new
/// episode starts at t = 2). Environment 1 is truncated at t = 2 with V(final observation) = 4.
#[test]
fn two_envs_four_steps_with_a_termination_and_a_truncation() {
    // Per environment, by time step.
    let r0 = [1.0, 2.0, 3.0, 4.0];
    let v0 = [0.5, 1.0, 1.5, 2.0];
    let next0 = 3.0; // V(s_4) for env 0
    let r1_raw = [-1.0, 0.5, 2.0, 1.0];
    let v1 = [0.25, -0.5, 0.75, 1.25];
    let next1 = -1.0; // V(s_4) for env 1
    let v_final1 = 4.0; // V(final observation of env 1's truncated episode)
    // The truncated step's reward as PPO stores it: r + γ·V(final obs) = 2 + 0.5·4 = 4.
    let r1 = [
        r1_raw[0],
        r1_raw[1],
        r1_raw[2] + GAMMA * v_final1,
        r1_raw[3],
    ];
    assert_eq!(r1[2], 4.0);

    // Interleave time-major: index t·2 + i.
    let interleave = |a: [f64; 4], b: [f64; 4]| -> Vec<f32> {
        (0..4).flat_map(|t| [a[t] as f32, b[t] as f32]).collect()
    };
    let rewards = interleave(r0, r1);
    let values = interleave(v0, v1);
    #[rustfmt::skip]
    let ended = [
        false, false, // t = 0
        true,  false, // t = 1: env 0 terminated
        false, true,  // t = 2: env 1 truncated
        false, false, // t = 3
    ];
    let next = [next0 as f32, next1 as f32];
    let (adv, ret) = gae(&rewards, &values, &ended, &next, GAMMA, LAMBDA);

    // Environment 0, backwards: δ_t = r_t + γ·V_{t+1}·(1 − end_t) − V_t and
    // A_t = δ_t + γλ·(1 − end_t)·A_{t+1}.
    // t = 3: δ = 4 + 0.5·3 − 2 = 3.5;                 A = 3.5
    // t = 2: δ = 3 + 0.5·2 − 1.5 = 2.5;               A = 2.5 + 0.375·3.5 = 3.8125
    // t = 1 (terminated): δ = 2 − 1 = 1;              A = 1 (nothing carried over)
    // t = 0: δ = 1 + 0.5·1 − 0.5 = 1;                 A = 1 + 0.375·1 = 1.375
    let a0 = [
        1.0 + 0.5 * 1.0 - 0.5 + 0.375 * 1.0,
        2.0 - 1.0,
        3.0 + 0.5 * 2.0 - 1.5 + 0.375 * 3.5,
        4.0 + 0.5 * 3.0 - 2.0,
    ];
    assert_eq!(a0, [1.375, 1.0, 3.8125, 3.5]);
    // Environment 1:
    // t = 3: δ = 1 + 0.5·(−1) − 1.25 = −0.75;         A = −0.75
    // t = 2 (truncated, reward 2 + 0.5·4 = 4): δ = 4 − 0.75 = 3.25;    A = 3.25
    // t = 1: δ = 0.5 + 0.5·0.75 − (−0.5) = 1.375;    A = 1.375 + 0.375·3.25 = 2.59375
    // t = 0: δ = −1 + 0.5·(−0.5) − 0.25 = −1.5;      A = −1.5 + 0.375·2.59375 = −0.52734375
    let a1 = [
        -1.0 + 0.5 * -0.5 - 0.25 + 0.375 * 2.593_75,
        0.5 + 0.5 * 0.75 + 0.5 + 0.375 * 3.25,
        (2.0 + 0.5 * 4.0) - 0.75,
        1.0 - 0.5 * 1.0 - 1.25, // γ·V(s_4) = 0.5·(−1)
    ];
    assert_eq!(a1, [-0.527_343_75, 2.593_75, 3.25, -0.75]);

    let expected_adv: Vec<f64> = (0..4).flat_map(|t| [a0[t], a1[t]]).collect();
    close(&adv, &expected_adv);
    // Returns = advantages + values.
    let expected_ret: Vec<f64> = (0..4)
        .flat_map(|t| [a0[t] + v0[t], a1[t] + v1[t]])
        .collect();
    close(&ret, &expected_ret);
    // Spelled out for env 0 at t = 2 (first step of its new episode): 3.8125 + 1.5.
    assert_eq!(expected_ret[4], 5.3125);

    // Had PPO *not* added γ·V(final obs) to the truncated reward, env 1's t = 2 advantage would
    // be 2 − 0.75 = 1.25: the truncation is bootstrapped only through the reward.
    let mut no_bootstrap = rewards.clone();
    no_bootstrap[2 * 2 + 1] = r1_raw[2] as f32;
    let (adv_nb, _) = gae(&no_bootstrap, &values, &ended, &next, GAMMA, LAMBDA);
    assert!((f64::from(adv_nb[5]) - 1.25).abs() < 1e-6);
    // ... and the end flag keeps V(s_3) = 1.25, the next episode's value, out of the truncated
    // step: without it δ = 4 + 0.5·1.25 − 0.75 = 3.875 and A = 3.875 + 0.375·(−0.75) = 3.59375.
    let mut not_ended = ended;
    not_ended[5] = false;
    let (adv_ne, _) = gae(&rewards, &values, &not_ended, &next, GAMMA, LAMBDA);
    assert!((f64::from(adv_ne[5]) - 3.593_75).abs() < 1e-6);
}

/// With λ = 1 and no ends, GAE's returns are the discounted returns bootstrapped with V(s_T):
/// G_t = r_t + γ r_{t+1} + … + γ^{T−t} V(s_T); with λ = 0 the advantage is the one-step TD error.
#[test]
fn lambda_one_gives_monte_carlo_returns_and_lambda_zero_td_errors() {
    let rewards = [1.0f32, -2.0, 0.5];
    let values = [0.25f32, 0.5, -1.0];
    let next = [2.0f32];
    let ended = [false; 3];
    let (_, ret) = gae(&rewards, &values, &ended, &next, 0.5, 1.0);
    // G_2 = 0.5 + 0.5·2 = 1.5; G_1 = −2 + 0.5·1.5 = −1.25; G_0 = 1 + 0.5·(−1.25) = 0.375.
    close(&ret, &[0.375, -1.25, 1.5]);
    let (adv, _) = gae(&rewards, &values, &ended, &next, 0.5, 0.0);
    // δ_0 = 1 + 0.5·0.5 − 0.25 = 1; δ_1 = −2 + 0.5·(−1) − 0.5 = −3; δ_2 = 0.5 + 0.5·2 + 1 = 2.5.
    close(&adv, &[1.0, -3.0, 2.5]);
}

#[test]
fn explained_variance_simple_cases() {
    let y = [1.0f32, 2.0, 3.0, 4.0];
    // Perfect prediction explains everything.
    assert_eq!(explained_variance(&y, &y), 1.0);
    // Predicting the mean explains nothing.
    assert!(explained_variance(&[2.5; 4], &y).abs() < 1e-12);
    // One error of 1: residuals (0, 0, 0, −1) have variance 3/16 = 0.1875; Var(y) = 1.25;
    // EV = 1 − 0.1875/1.25 = 0.85.
    assert!((explained_variance(&[1.0, 2.0, 3.0, 5.0], &y) - 0.85).abs() < 1e-12);
    // A constant offset is not penalised (a variance, not a mean squared error).
    assert!((explained_variance(&[11.0, 12.0, 13.0, 14.0], &y) - 1.0).abs() < 1e-12);
    // Reversed: residuals 2·(y − mean), variance 4·Var(y), so EV = 1 − 4 = −3.
    assert!((explained_variance(&[4.0, 3.0, 2.0, 1.0], &y) + 3.0).abs() < 1e-12);
    // Constant returns: undefined, NaN as in CleanRL.
    assert!(explained_variance(&[1.0, 2.0], &[3.0, 3.0]).is_nan());
}
