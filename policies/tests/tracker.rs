//! The tracker baselines in closed loop with the environment (docs/tracker.md): they track gentle
//! trajectories closely, the tuned ones beat the thesis's Bryson's-rule ones, and they plug in
//! behind the `TrackerController` interface.

use knotfly_envs::bspline::{BSpline, Point, Trajectory};
use knotfly_envs::env::Env;
use knotfly_envs::seeding::derive;
use knotfly_envs::tracker::{
    OBSERVATION_DIM, RigidBodyState, TrackerConfig, TrackerEnv, TrackerPreset, TrackerTrajectory,
};
use knotfly_policies::tracker::{
    AttitudeLqr, AttitudeLqrConfig, Cascade, CascadeConfig, ControllerError, ControllerInput,
    FlatnessConfig, FlatnessController, Mpc, MpcConfig, TrackerController,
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

/// A small deterministic generator of uniform numbers in [−1, 1) (xorshift64*).
struct Uniform(u64);

impl Uniform {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let bits = self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11;
        bits as f64 / (1u64 << 52) as f64 - 1.0
    }
}

#[test]
fn mpc_commands_stay_in_the_box_on_random_states_and_references() {
    // Far-off states, tilts and references at random times, for the thesis's ±30° and a
    // tighter ±10° bound where nearly every command binds.
    for bound_deg in [30.0f64, 10.0] {
        let mut cfg = TrackerConfig::thesis();
        cfg.action_limit = bound_deg.to_radians();
        let mut mpc = Mpc::tuned(&cfg).unwrap();
        let mut rng = Uniform(0x9e37_79b9_7f4a_7c15);
        for episode in 0..5 {
            let mut env = TrackerEnv::new(cfg.clone(), 0).unwrap();
            let mut obs = [0f32; OBSERVATION_DIM];
            env.reset(Some(derive(17, episode)), &mut obs).unwrap();
            let trajectory = env.trajectory().unwrap().clone();
            let mut state = env.snapshot().unwrap();
            mpc.reset();
            for _ in 0..40 {
                state.time = 0.5 * (rng.next() + 1.0) * trajectory.duration();
                state.reference = trajectory.reference(state.time).unwrap();
                for axis in 0..2 {
                    state.body.position[axis] = state.reference.position[axis] + rng.next();
                    state.velocity[axis] = 4.0 * rng.next();
                    state.body.euler[axis] = 0.7 * rng.next();
                }
                let input = ControllerInput {
                    observation: &obs,
                    state: &state,
                    trajectory: &trajectory,
                };
                let [roll, pitch] = mpc.command(&input).unwrap();
                for c in [roll, pitch] {
                    assert!(
                        c.is_finite() && c.abs() <= cfg.action_limit,
                        "{bound_deg}°: {c}"
                    );
                }
            }
        }
    }
}

#[test]
fn mpc_flies_the_thesis_trajectories_in_the_box() {
    // `fly` checks every command against the ±30° bound.
    let cfg = TrackerConfig::thesis();
    let mut mpc = Mpc::tuned(&cfg).unwrap();
    let mut lqr = AttitudeLqr::tuned(&cfg).unwrap();
    let (mut mpc_sum, mut lqr_sum) = (0.0, 0.0);
    for episode in 0..6 {
        let seed = derive(12, episode);
        let (rms, terminated) = fly(&cfg, &mut mpc, seed);
        assert!(!terminated, "episode {episode}");
        mpc_sum += rms;
        lqr_sum += fly(&cfg, &mut lqr, seed).0;
    }
    // On 500 trajectories the MPC's RMS is about 10 % below the attitude-model LQR's
    // (docs/tracker.md); on these six, the sum.
    assert!(
        mpc_sum < lqr_sum,
        "mpc {mpc_sum} vs lqr-attitude {lqr_sum} m"
    );
    assert_eq!(fly(&cfg, &mut mpc, 5), fly(&cfg, &mut mpc, 5));
}

#[test]
fn mpc_is_the_attitude_lqr_where_the_bound_never_binds() {
    // Unconstrained, with the DARE's P at the end of the horizon, the MPC's first move is the
    // LQR's: on gentle trajectories the two fly alike.
    let mut cfg = TrackerConfig::thesis();
    cfg.trajectory.limit_fraction = 0.3;
    let same_weights = MpcConfig {
        weights: AttitudeLqrConfig::tuned(),
        ..MpcConfig::tuned()
    };
    let mut mpc = Mpc::new(same_weights, &cfg).unwrap();
    let mut lqr = AttitudeLqr::tuned(&cfg).unwrap();
    for episode in 0..3 {
        let seed = derive(13, episode);
        let (m, _) = fly(&cfg, &mut mpc, seed);
        let (l, _) = fly(&cfg, &mut lqr, seed);
        assert!((m - l).abs() < 0.05 * l, "episode {episode}: {m} vs {l} m");
    }
}

/// Flies `points` (a degree-5 spline over `duration` s at 1 m) with `c` on `default`'s world,
/// starting on the reference at its velocity; the largest horizontal position error, m, and
/// the largest command, rad.
fn fly_spline(c: &mut dyn TrackerController, points: Vec<Point>, duration: f64) -> (f64, f64) {
    let cfg = TrackerPreset::Default.config();
    let spline = BSpline::clamped_uniform(5, points).unwrap();
    let reference = TrackerTrajectory {
        path: Trajectory::new(spline, duration).unwrap(),
        altitude: 1.0,
    };
    let start = reference.reference(0.0).unwrap();
    let mut body = RigidBodyState::at_rest(start.position);
    body.body_velocity = start.velocity;
    let mut env = TrackerEnv::new(cfg.clone(), 0).unwrap();
    let mut obs = vec![0f32; cfg.observation_dim()];
    env.reset_with(reference.clone(), body, &mut obs).unwrap();
    c.reset();
    let (mut error, mut command) = (0.0f64, 0.0f64);
    loop {
        let state = env.snapshot().unwrap();
        let e = state.errors();
        error = error.max(e[0].hypot(e[1]));
        let [roll, pitch] = c
            .command(&ControllerInput {
                observation: &obs,
                state: &state,
                trajectory: &reference,
            })
            .unwrap();
        command = command.max(roll.abs()).max(pitch.abs());
        let step = env.step(&[roll as f32, pitch as f32], &mut obs).unwrap();
        assert!(!step.terminated, "{} left the box", c.name());
        if step.truncated {
            return (error, command);
        }
    }
}

#[test]
fn the_cascades_hover_in_place_without_a_reference_change() {
    let cfg = TrackerPreset::Default.config();
    for mut c in [Cascade::pv(&cfg).unwrap(), Cascade::pva(&cfg).unwrap()] {
        let (error, command) = fly_spline(&mut c, vec![Point::new(1.5, 1.5); 6], 3.0);
        assert!(error < 1e-6, "{}: drifted {error} m", c.name());
        assert!(command < 1e-6, "{}: commanded {command} rad", c.name());
    }
}

#[test]
fn the_cascades_follow_a_straight_line_at_constant_speed() {
    let cfg = TrackerPreset::Default.config();
    let line = BSpline::straight_line(5, 8, Point::new(0.5, 0.5), Point::new(3.0, 2.5)).unwrap();
    for mut c in [Cascade::pv(&cfg).unwrap(), Cascade::pva(&cfg).unwrap()] {
        // 3.2 m in 2.5 s: 1.28 m/s, the stack's speeds.
        let (error, _) = fly_spline(&mut c, line.control_points().to_vec(), 2.5);
        assert!(error < 0.01, "{}: {error} m off the line", c.name());
    }
}

#[test]
fn bad_cascade_gains_are_typed_errors() {
    let cfg = TrackerPreset::Default.config();
    for (field, gains) in [
        (
            "velocity_p",
            CascadeConfig {
                velocity_p: -1.0,
                ..CascadeConfig::pv_tuned()
            },
        ),
        (
            "velocity_d",
            CascadeConfig {
                velocity_d: f64::NAN,
                ..CascadeConfig::pva_tuned()
            },
        ),
    ] {
        let error = Cascade::new("bad", gains, &cfg).unwrap_err();
        assert!(
            matches!(error, ControllerError::Config { field: f, .. } if f == field),
            "{error}"
        );
    }
}
