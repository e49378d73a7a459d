//! The tracker's presets (docs/tracker.md, "Presets"): the `default` generator stays within
//! κ · min(a_max(v), g·tan(bound) − c₂v²) and the tilt bound; the `default` observation's preview
//! is the reference sampled ahead minus the state now; the `thesis` preset is untouched.

use knotfly_envs::bspline::{BSpline, Point, Trajectory};
use knotfly_envs::env::Env;
use knotfly_envs::flatness::GRAVITY;
use knotfly_envs::tracker::observation::scale;
use knotfly_envs::tracker::trajectories::random_trajectory;
use knotfly_envs::tracker::{
    DEFAULT_MARGIN, DEFAULT_OBSERVATION_DIM, DEFAULT_WALL_CLEARANCE, FlightEnvelope,
    OBSERVATION_DIM, PREVIEW_HORIZONS, RigidBodyState, TrackerConfig, TrackerEnv, TrackerPreset,
    TrackerTrajectory,
};
use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// ‖a‖ ≤ κ · min(a_max(v), g·tan(bound) − c₂v²) and atan(‖a + c₂‖v‖v‖/g) ≤ bound at 4000 times
/// per trajectory (a uniform grid and random times), over 200 seeds.
#[test]
fn the_default_generator_respects_the_tilt_capped_envelope() {
    let cfg = TrackerConfig::default_preset();
    let bound = cfg.action_limit;
    assert_eq!(cfg.trajectory.tilt_limit, Some(bound));
    assert_eq!(cfg.trajectory.limit_fraction, DEFAULT_MARGIN);
    let envelope = FlightEnvelope::of(&cfg.vehicle);
    // Table 4.1: the tilt cap binds (c₁ ≈ 7.1 > g·tan 30° ≈ 5.66 m/s²).
    assert!(envelope.c1 > GRAVITY * bound.tan());
    let mut worst_use: f64 = 0.0;
    let mut worst_tilt: f64 = 0.0;
    for seed in 0..200u64 {
        let mut rng = StdRng::seed_from_u64(seed);
        let t = random_trajectory(&cfg.trajectory, &envelope, &mut rng).unwrap();
        let mut probe = StdRng::seed_from_u64(seed ^ 0x5EED);
        for k in 0..4000 {
            let time = if k % 2 == 0 {
                t.duration() * k as f64 / 3998.0
            } else {
                probe.random_range(0.0..=t.duration())
            };
            let r = t.reference(time).unwrap();
            let v = r.velocity.norm();
            let a = r.acceleration.norm();
            let drag = envelope.c2 * v * v;
            let limit = DEFAULT_MARGIN
                * envelope
                    .max_acceleration(v)
                    .min(GRAVITY * bound.tan() - drag);
            assert!(a <= limit + 1e-9, "seed {seed}, t {time}: a {a} > {limit}");
            worst_use = worst_use.max(a / limit.max(1e-12));
            let horizontal = r.acceleration + r.velocity * (envelope.c2 * v);
            let tilt = (horizontal.norm() / GRAVITY).atan();
            assert!(tilt <= bound, "seed {seed}, t {time}: tilt {tilt}");
            worst_tilt = worst_tilt.max(tilt);
        }
    }
    // The time scaling is tight: the limit is reached, not merely respected.
    assert!(worst_use > 0.99, "{worst_use}");
    assert!(
        worst_tilt.to_degrees() > 25.0,
        "{}",
        worst_tilt.to_degrees()
    );
}

/// Same control points (same seed) moved by the wall clearance, longer durations: the cap only
/// slows the thesis's curves, and the centring only moves them away from the walls.
#[test]
fn default_trajectories_are_the_thesis_curves_moved_and_slowed_down() {
    let thesis = TrackerConfig::thesis();
    let default = TrackerConfig::default_preset();
    let envelope = FlightEnvelope::of(&thesis.vehicle);
    let shift = Point::new(DEFAULT_WALL_CLEARANCE, DEFAULT_WALL_CLEARANCE);
    let mut total = [0.0; 2];
    for seed in 0..100u64 {
        let a = random_trajectory(
            &thesis.trajectory,
            &envelope,
            &mut StdRng::seed_from_u64(seed),
        )
        .unwrap();
        let b = random_trajectory(
            &default.trajectory,
            &envelope,
            &mut StdRng::seed_from_u64(seed),
        )
        .unwrap();
        let (pa, pb) = (
            a.path.spline.control_points(),
            b.path.spline.control_points(),
        );
        assert_eq!(pa.len(), pb.len());
        for (p, q) in pa.iter().zip(pb) {
            assert!(
                (*p + shift - *q).norm() < 1e-12,
                "seed {seed}: {p:?} → {q:?}"
            );
        }
        assert!(b.duration() > a.duration(), "seed {seed}");
        total[0] += a.duration();
        total[1] += b.duration();
    }
    println!(
        "mean duration over 100 seeds: thesis {:.3} s, default {:.3} s (× {:.3})",
        total[0] / 100.0,
        total[1] / 100.0,
        total[1] / total[0]
    );
}

/// Every `default` reference keeps the clearance from all four walls (sampled densely over 500
/// seeds); the thesis's, drawn in the box's corner, come closer than a centimetre to a wall.
#[test]
fn default_references_keep_clear_of_the_walls() {
    let closest_approach = |cfg: &TrackerConfig| {
        let envelope = FlightEnvelope::of(&cfg.vehicle);
        let mut closest = f64::INFINITY;
        for seed in 0..500u64 {
            let mut rng = StdRng::seed_from_u64(seed);
            let t = random_trajectory(&cfg.trajectory, &envelope, &mut rng).unwrap();
            for k in 0..=2000 {
                let r = t.reference(t.duration() * k as f64 / 2000.0).unwrap();
                for i in 0..2 {
                    let p = r.position[i];
                    closest = closest.min(p).min(cfg.arena[i] - p);
                }
            }
        }
        closest
    };
    let default = closest_approach(&TrackerConfig::default_preset());
    assert!(default >= DEFAULT_WALL_CLEARANCE - 1e-9, "{default}");
    let thesis = closest_approach(&TrackerConfig::thesis());
    assert!(thesis < 0.01, "{thesis}");
}

/// The preview (indices 9..21) is the reference at t + 0.1, 0.2, 0.3 s (held at its final point
/// past the end) minus the vehicle's position and velocity now, scaled; the rest of the layout
/// is the current errors, action change, z and reference acceleration. Checked at every step of
/// whole episodes, the last steps (preview past the end) included.
#[test]
fn the_default_preview_is_the_reference_ahead_minus_the_state() {
    let cfg = TrackerConfig::default_preset();
    let mut env = TrackerEnv::new(cfg, 3).unwrap();
    assert_eq!(env.spec().observation_dim, DEFAULT_OBSERVATION_DIM);
    assert_eq!(DEFAULT_OBSERVATION_DIM, 21);
    let mut obs = vec![0f32; DEFAULT_OBSERVATION_DIM];
    assert!(env.reset(Some(1), &mut [0f32; OBSERVATION_DIM]).is_err());
    let close = |got: f32, want: f64, what: &str| {
        assert!(
            (f64::from(got) - want).abs() <= 1e-5 * want.abs().max(1.0),
            "{what}: {got} vs {want}"
        );
    };
    // A random trajectory, and a short line hovered to its end (so the preview runs past it).
    for seed in [1u64, 2] {
        if seed == 1 {
            env.reset(Some(seed), &mut obs).unwrap();
        } else {
            let start = Point::new(1.0, 2.0);
            let spline = BSpline::straight_line(5, 6, start, start + Point::new(0.5, 0.3)).unwrap();
            let line = TrackerTrajectory {
                path: Trajectory::new(spline, 1.234).unwrap(),
                altitude: 1.0,
            };
            let body = RigidBodyState::at_rest(Vector3::new(1.0, 2.0, 1.0));
            env.reset_with(line, body, &mut obs).unwrap();
        }
        let amplitude = if seed == 1 { 0.05 } else { 0.0 };
        let trajectory = env.trajectory().unwrap().clone();
        let mut before_last = [0.0; 2];
        let mut past_the_end = 0;
        for k in 0..5000 {
            let s = env.snapshot().unwrap();
            let p = s.body.position;
            let v = s.velocity;
            let [ex, ey, evx, evy] = s.errors();
            close(obs[0], ex / scale::POSITION, "ex");
            close(obs[1], ey / scale::POSITION, "ey");
            close(obs[2], evx / scale::VELOCITY, "evx");
            close(obs[3], evy / scale::VELOCITY, "evy");
            for i in 0..2 {
                let change = (s.last_action[i] - before_last[i]) / scale::ACTION_CHANGE;
                close(obs[4 + i], change, "action change");
            }
            close(obs[6], p.z / scale::ALTITUDE, "z");
            let now = trajectory.reference(s.time).unwrap();
            close(obs[7], now.acceleration.x / scale::ACCELERATION, "ax");
            close(obs[8], now.acceleration.y / scale::ACCELERATION, "ay");
            for (j, h) in PREVIEW_HORIZONS.iter().enumerate() {
                let ahead = s.time + h;
                if ahead > trajectory.duration() {
                    past_the_end += 1;
                }
                // Past the end: the final point, at rest.
                let r = trajectory
                    .reference(ahead.min(trajectory.duration()))
                    .unwrap();
                let o = &obs[9 + 4 * j..13 + 4 * j];
                close(o[0], (r.position.x - p.x) / scale::PREVIEW_POSITION, "px");
                close(o[1], (r.position.y - p.y) / scale::PREVIEW_POSITION, "py");
                close(o[2], (r.velocity.x - v.x) / scale::PREVIEW_VELOCITY, "vx");
                close(o[3], (r.velocity.y - v.y) / scale::PREVIEW_VELOCITY, "vy");
            }
            let action = [
                amplitude * (k as f32 * 0.05).sin(),
                amplitude * (k as f32 * 0.03).cos(),
            ];
            before_last = s.last_action;
            let step = env.step(&action, &mut obs).unwrap();
            if step.terminated || step.truncated {
                break;
            }
        }
        if seed == 2 {
            assert!(past_the_end > 0, "the end was never previewed");
        }
    }
}

/// The thesis preset is the task as first built: 9 numbers, the unscaled (4.21), no tilt cap.
#[test]
fn the_thesis_preset_keeps_its_task() {
    let thesis = TrackerPreset::Thesis.config();
    assert_eq!(thesis, TrackerConfig::thesis());
    assert_eq!(thesis.trajectory.tilt_limit, None);
    assert_eq!(thesis.trajectory.limit_fraction, 1.0);
    assert_eq!(thesis.observation_dim(), OBSERVATION_DIM);
    let envelope = FlightEnvelope::of(&thesis.vehicle);
    assert_eq!(envelope.with_tilt_limit(None), envelope);
    let mut env = TrackerEnv::new(thesis, 0).unwrap();
    let mut obs = [0f32; OBSERVATION_DIM];
    env.reset(Some(1), &mut obs).unwrap();
    let s = env.snapshot().unwrap();
    assert_eq!(
        obs,
        knotfly_envs::tracker::observation(&s, [0.0; 2]),
        "reset observation"
    );
}
