//! The tracker baselines in closed loop with the environment (docs/tracker.md): they track gentle
//! trajectories closely, the tuned ones beat the thesis's Bryson's-rule ones, and they plug in
//! behind the `TrackerController` interface.

use knotfly_envs::env::Env;
use knotfly_envs::seeding::derive;
use knotfly_envs::tracker::{OBSERVATION_DIM, TrackerConfig, TrackerEnv};
use knotfly_policies::tracker::{
    AttitudeLqr, AttitudeLqrConfig, ControllerInput, FlatnessConfig, FlatnessController,
    TrackerController,
};

/// (RMS position error in m, terminated) of one episode.
fn fly(cfg: &TrackerConfig, c: &mut dyn TrackerController, seed: u64) -> (f64, bool) {
    let mut env = TrackerEnv::new(cfg.clone(), 0).unwrap();
    let mut obs = [0f32; OBSERVATION_DIM];
    env.reset(Some(seed), &mut obs).unwrap();
    c.reset();
    let trajectory = env.trajectory().unwrap().clone();
    let (mut sum, mut n) = (0.0, 0u64);
    loop {
        let state = env.snapshot().unwrap();
        let input = ControllerInput {
            observation: &obs,
            state: &state,
            trajectory: &trajectory,
        };
        let [roll, pitch] = c.command(&input).unwrap();
        assert!(roll.abs() <= cfg.action_limit && pitch.abs() <= cfg.action_limit);
        let step = env.step(&[roll as f32, pitch as f32], &mut obs).unwrap();
        let e = env.snapshot().unwrap().errors();
        sum += e[0] * e[0] + e[1] * e[1];
        n += 1;
        if step.terminated || step.truncated {
            return ((sum / n as f64).sqrt(), step.terminated);
        }
    }
}

fn controllers(cfg: &TrackerConfig) -> Vec<Box<dyn TrackerController>> {
    vec![
        Box::new(FlatnessController::lqr(cfg).unwrap()),
        Box::new(FlatnessController::lqi(cfg).unwrap()),
    ]
}

#[test]
fn tuned_baselines_track_gentle_trajectories_to_a_few_centimetres() {
    // A third of the thesis's acceleration limit: within the ±30° action bound with margin.
    let mut cfg = TrackerConfig::thesis();
    cfg.trajectory.limit_fraction = 0.3;
    for mut c in controllers(&cfg) {
        for episode in 0..10 {
            let (rms, terminated) = fly(&cfg, c.as_mut(), derive(11, episode));
            assert!(!terminated, "{} episode {episode}", c.name());
            // Measured 3.5–5.4 cm RMS with the shipped gains.
            assert!(rms < 0.08, "{} episode {episode}: {rms} m", c.name());
        }
    }
}

#[test]
fn the_attitude_model_lqr_inverts_the_attitude_loop() {
    // Where the ±30° bound never binds, the model-inverting feed-forward leaves little for the
    // feedback: with the drag fed forward too, millimetres; the shipped weights (no drag
    // feed-forward) about a centimetre, where the flatness LQR, which only leads the loop by a
    // fixed preview, is off by several.
    let mut cfg = TrackerConfig::thesis();
    cfg.trajectory.limit_fraction = 0.3;
    let mut shipped = AttitudeLqr::tuned(&cfg).unwrap();
    let with_drag = AttitudeLqrConfig {
        drag_feedforward: true,
        ..AttitudeLqrConfig::tuned()
    };
    let mut with_drag = AttitudeLqr::new(with_drag, &cfg).unwrap();
    let mut lqr = FlatnessController::lqr(&cfg).unwrap();
    for episode in 0..10 {
        let seed = derive(13, episode);
        let (rms, terminated) = fly(&cfg, &mut shipped, seed);
        let (drag_rms, _) = fly(&cfg, &mut with_drag, seed);
        let (lqr_rms, _) = fly(&cfg, &mut lqr, seed);
        assert!(!terminated, "episode {episode}");
        // Measured on 100 such trajectories: 0.17 cm with the drag, 1.2 cm without, LQR 3.4 cm.
        assert!(drag_rms < 0.004, "episode {episode}: {drag_rms} m");
        assert!(rms < 0.025, "episode {episode}: {rms} m");
        assert!(
            rms < 0.6 * lqr_rms,
            "episode {episode}: {rms} vs {lqr_rms} m"
        );
    }
}

#[test]
fn tuned_beats_brysons_rule_on_the_thesis_trajectories() {
    let cfg = TrackerConfig::thesis();
    for (tuned, bryson) in [
        (FlatnessConfig::lqr_tuned(), FlatnessConfig::lqr_bryson()),
        (FlatnessConfig::lqi_tuned(), FlatnessConfig::lqi_bryson()),
    ] {
        let mut t = FlatnessController::new("tuned", tuned, &cfg).unwrap();
        let mut b = FlatnessController::new("bryson", bryson, &cfg).unwrap();
        let (mut t_term, mut b_term) = (0, 0);
        for episode in 0..10 {
            let seed = derive(12, episode);
            t_term += fly(&cfg, &mut t, seed).1 as u32;
            b_term += fly(&cfg, &mut b, seed).1 as u32;
        }
        assert!(
            t_term <= 1 && b_term >= 8,
            "tuned {t_term}, bryson {b_term}"
        );
    }
}

#[test]
fn controllers_are_deterministic_after_reset() {
    let cfg = TrackerConfig::thesis();
    for mut c in controllers(&cfg) {
        let a = fly(&cfg, c.as_mut(), 5);
        let b = fly(&cfg, c.as_mut(), 5);
        assert_eq!(a, b, "{}", c.name());
    }
}
