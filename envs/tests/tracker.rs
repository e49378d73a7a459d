//! The tracker environment's contract (docs/tracker.md): feasible trajectories, the reward (4.22)'s
//! thresholds, termination at the box, truncation at the trajectory's end, determinism.

use knotfly_envs::bspline::{BSpline, Point, Trajectory};
use knotfly_envs::env::{Env, EnvError};
use knotfly_envs::tracker::env::reward_term;
use knotfly_envs::tracker::trajectories::random_trajectory;
use knotfly_envs::tracker::{
    FlightEnvelope, OBSERVATION_DIM, RigidBodyState, TrackerConfig, TrackerEnv, TrackerTrajectory,
    VehicleParams,
};
use nalgebra::Vector3;
use proptest::prelude::*;
use rand::SeedableRng;
use rand::rngs::StdRng;

fn env() -> TrackerEnv {
    TrackerEnv::new(TrackerConfig::thesis(), 0).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Speed ≤ v_forward,max (4.17) and ‖a‖ ≤ a_max(‖v‖) (4.15) everywhere (checked at 3000
    /// random times, not the generator's own grid), and the curve stays in [0, 3.5]².
    #[test]
    fn generator_never_exceeds_its_limits(seed in any::<u64>(), fraction in 0.3f64..=1.0) {
        let envelope = FlightEnvelope::of(&VehicleParams::crazyflie());
        let mut cfg = TrackerConfig::thesis().trajectory;
        cfg.limit_fraction = fraction;
        let mut rng = StdRng::seed_from_u64(seed);
        let t = random_trajectory(&cfg, &envelope, &mut rng).unwrap();
        prop_assert_eq!(t.path.spline.degree(), 5);
        let mut probe = StdRng::seed_from_u64(seed ^ 0xABCD);
        for k in 0..3000 {
            let time = if k == 0 { 0.0 } else { rand::Rng::random_range(&mut probe, 0.0..=t.duration()) };
            let r = t.reference(time).unwrap();
            let v = r.velocity.norm();
            let a = r.acceleration.norm();
            prop_assert!(v <= envelope.max_forward_speed(), "v {v} at {time}");
            prop_assert!(a <= fraction * envelope.max_acceleration(v) + 1e-9,
                "a {a} > {} at v {v}, t {time}", fraction * envelope.max_acceleration(v));
            prop_assert!((0.0..=3.5).contains(&r.position.x) && (0.0..=3.5).contains(&r.position.y));
            prop_assert!((r.position.z - 1.0).abs() < 1e-15);
        }
        // Starts and ends at rest.
        prop_assert!(t.reference(0.0).unwrap().velocity.norm() < 1e-12);
        prop_assert!(t.reference(t.duration()).unwrap().velocity.norm() < 1e-12);
    }
}

#[test]
fn time_scaling_is_tight() {
    // The binding constraint is reached (within the 0.1 % margin and the sampling), so the
    // trajectories really are as aggressive as the vehicle allows.
    let envelope = FlightEnvelope::of(&VehicleParams::crazyflie());
    let cfg = TrackerConfig::thesis().trajectory;
    let mut rng = StdRng::seed_from_u64(7);
    for _ in 0..10 {
        let t = random_trajectory(&cfg, &envelope, &mut rng).unwrap();
        let worst = (0..=20_000)
            .map(|k| {
                let r = t.reference(t.duration() * k as f64 / 20_000.0).unwrap();
                r.acceleration.norm() / envelope.max_acceleration(r.velocity.norm())
            })
            .fold(0.0, f64::max);
        assert!(worst > 0.99 && worst <= 1.0, "{worst}");
    }
}

#[test]
fn reward_terms_are_positive_exactly_below_their_thresholds() {
    for th in [0.04, 0.5, 600.0] {
        assert!((reward_term(0.0, th) - 1.0).abs() < 1e-15);
        assert!(reward_term(th, th).abs() < 1e-15);
        for f in [0.0, 0.5, 0.99, 0.999_999] {
            assert!(reward_term(f * th, th) > 0.0, "{f} of {th}");
            assert!(reward_term(-f * th, th) > 0.0, "-{f} of {th}");
        }
        for f in [1.000_001, 1.5, 10.0] {
            assert!(reward_term(f * th, th) < 0.0, "{f} of {th}");
            assert!(reward_term(f * th, th) > -1.0);
        }
    }
    // The environment's reward sums the five terms with Table 4.2's thresholds.
    let e = env();
    assert!(e.reward(&[0.0399, -0.0399, 0.499, -0.499], 599.0) > 0.0);
    assert!(e.reward(&[0.0401, -0.0401, 0.501, -0.501], 601.0) < 0.0);
    // One term just over its threshold: the other four give at most 4.
    assert!(e.reward(&[0.0401, 0.0, 0.0, 0.0], 0.0) < 4.0);
    assert!((e.reward(&[0.0; 4], 0.0) - 5.0).abs() < 1e-12);
}

/// A straight 1 m/s line along +x from `start`.
fn line(start: Point, duration: f64) -> TrackerTrajectory {
    let spline = BSpline::straight_line(5, 6, start, start + Point::new(duration, 0.0)).unwrap();
    TrackerTrajectory {
        path: Trajectory::new(spline, duration).unwrap(),
        altitude: 1.0,
    }
}

#[test]
fn leaving_the_box_terminates_with_minus_100() {
    let mut e = env();
    let mut obs = [0f32; OBSERVATION_DIM];
    assert!(!e.in_arena(&Vector3::new(0.0, 2.0, 1.0)));
    assert!(!e.in_arena(&Vector3::new(4.0, 2.0, 1.0)));
    assert!(!e.in_arena(&Vector3::new(2.0, 2.0, 2.0)));
    assert!(e.in_arena(&Vector3::new(1e-9, 3.999_999, 1.999_999)));
    // Start 1 mm inside x = 0 flying out at 1 m/s: the first step crosses the boundary.
    for (pos, vel) in [
        (Vector3::new(0.001, 2.0, 1.0), Vector3::new(-1.0, 0.0, 0.0)),
        (Vector3::new(2.0, 3.999, 1.0), Vector3::new(0.0, 1.0, 0.0)),
        (Vector3::new(2.0, 2.0, 1.999), Vector3::new(0.0, 0.0, 1.0)),
        (Vector3::new(2.0, 2.0, 0.001), Vector3::new(0.0, 0.0, -1.0)),
    ] {
        let mut body = RigidBodyState::at_rest(pos);
        body.body_velocity = vel;
        e.reset_with(line(Point::new(1.0, 2.0), 2.0), body, &mut obs)
            .unwrap();
        let step = e.step(&[0.0, 0.0], &mut obs).unwrap();
        assert!(step.terminated && !step.truncated, "{pos:?}");
        assert_eq!(step.reward, -100.0);
        assert!(obs.iter().all(|o| o.is_finite()));
        // The episode is over.
        assert_eq!(e.step(&[0.0, 0.0], &mut obs), Err(EnvError::NotReset));
    }
    // Inside the box, the same start moving inwards does not terminate.
    let mut body = RigidBodyState::at_rest(Vector3::new(0.001, 2.0, 1.0));
    body.body_velocity = Vector3::new(1.0, 0.0, 0.0);
    e.reset_with(line(Point::new(0.001, 2.0), 2.0), body, &mut obs)
        .unwrap();
    let step = e.step(&[0.0, 0.0], &mut obs).unwrap();
    assert!(!step.terminated && step.reward > -100.0);
}

#[test]
fn the_trajectory_end_truncates() {
    let mut e = env();
    let mut obs = [0f32; OBSERVATION_DIM];
    // 1.234 s → 124 agent steps of 10 ms; hover near the line so nothing terminates.
    e.reset_with(
        line(Point::new(1.0, 2.0), 1.234),
        RigidBodyState::at_rest(Vector3::new(1.0, 2.0, 1.0)),
        &mut obs,
    )
    .unwrap();
    assert_eq!(e.episode_steps(), Some(124));
    for k in 1..=124 {
        let s = e.step(&[0.0, 0.0], &mut obs).unwrap();
        assert!(!s.terminated, "step {k}");
        assert_eq!(s.truncated, k == 124, "step {k}");
    }
    assert_eq!(e.step(&[0.0, 0.0], &mut obs), Err(EnvError::NotReset));
}

fn episode(env: &mut TrackerEnv, seed: u64) -> (Vec<f32>, Vec<f64>) {
    let mut obs = [0f32; OBSERVATION_DIM];
    env.reset(Some(seed), &mut obs).unwrap();
    let mut all = obs.to_vec();
    let mut rewards = Vec::new();
    for k in 0..3000 {
        // A fixed, bounded action sequence exercising the loops.
        let a = [
            0.1 * (k as f32 * 0.05).sin(),
            0.1 * (k as f32 * 0.031).cos(),
        ];
        let s = env.step(&a, &mut obs).unwrap();
        all.extend_from_slice(&obs);
        rewards.push(s.reward);
        if s.terminated || s.truncated {
            break;
        }
    }
    (all, rewards)
}

#[test]
fn same_seed_same_episode() {
    let mut a = env();
    let mut b = TrackerEnv::new(TrackerConfig::thesis(), 99).unwrap();
    let ea = episode(&mut a, 42);
    // b ran another episode first: reset(Some(seed)) alone decides.
    episode(&mut b, 7);
    let eb = episode(&mut b, 42);
    assert_eq!(ea, eb);
    assert_ne!(episode(&mut a, 43).0, ea.0);
}

/// A clone taken mid-episode continues it exactly as the original does (what
/// `tracker_bound`'s finite differences rely on).
#[test]
fn a_clone_continues_the_episode() {
    let mut original = env();
    let mut obs = [0f32; OBSERVATION_DIM];
    original.reset(Some(5), &mut obs).unwrap();
    let action = |k: usize| [0.03 * (k as f32 * 0.07).sin(), -0.02];
    for k in 0..50 {
        original.step(&action(k), &mut obs).unwrap();
    }
    let mut clone = original.clone();
    let mut clone_obs = [0f32; OBSERVATION_DIM];
    for k in 50..100 {
        let a = original.step(&action(k), &mut obs).unwrap();
        let b = clone.step(&action(k), &mut clone_obs).unwrap();
        assert_eq!((a, obs), (b, clone_obs), "step {k}");
        if a.terminated || a.truncated {
            break;
        }
    }
    assert_eq!(original.snapshot(), clone.snapshot());
}

#[test]
fn observation_layout_and_bad_input() {
    let mut e = env();
    let spec = e.spec();
    assert_eq!(spec.observation_dim, 9);
    assert_eq!(spec.action_dim(), 2);
    let knotfly_envs::ActionSpace::Box { high, .. } = &spec.action_space else {
        panic!("the tracker acts in a box");
    };
    assert!((high[0] - 30f32.to_radians()).abs() < 1e-7);
    let mut obs = [0f32; OBSERVATION_DIM];
    assert_eq!(e.step(&[0.0, 0.0], &mut obs), Err(EnvError::NotReset));
    assert!(e.reset(Some(1), &mut [0f32; 3]).is_err());
    e.reset(Some(1), &mut obs).unwrap();
    // Starts on the trajectory at rest: zero errors, zero action difference, z = 1 m.
    assert!(obs[..6].iter().all(|&o| o.abs() < 1e-6), "{obs:?}");
    assert!((obs[8] - 1.0).abs() < 1e-6);
    assert!(e.step(&[0.0], &mut obs).is_err());
    // Out-of-range and non-finite actions are clipped / zeroed, never a panic.
    let s = e.step(&[10.0, f32::NAN], &mut obs).unwrap();
    assert!((obs[4] - 30f32.to_radians()).abs() < 1e-6 && obs[5] == 0.0);
    assert!(s.reward.is_finite());
    // The action-rate term: 30° in 10 ms is 3000 °/s, far above 600 °/s.
    assert!(!s.terminated);
}

/// A source that starts every episode on a line along x and, at 0.5 s, replans to a line 0.3 m
/// to the side, in a box 5 × 4 m.
struct Sidestep;

impl knotfly_envs::tracker::ReferenceSource for Sidestep {
    fn draw(&self, _seed: u64) -> Option<knotfly_envs::tracker::Schedule> {
        let start = Point::new(1.3, 2.0);
        Some(knotfly_envs::tracker::Schedule {
            first: line(start, 2.0),
            start: RigidBodyState::at_rest(Vector3::new(start.x, start.y, 1.0)),
            arena: [5.0, 4.0],
            replans: vec![(0.5, line(start + Point::new(0.0, 0.3), 2.0))],
        })
    }
}

#[test]
fn a_reference_source_gives_the_start_the_box_and_the_replans() {
    let mut e = env().with_references(std::sync::Arc::new(Sidestep));
    let mut obs = [0f32; OBSERVATION_DIM];
    e.reset(Some(3), &mut obs).unwrap();
    let y = |e: &TrackerEnv| e.snapshot().unwrap().reference.position.y;
    assert_eq!(e.snapshot().unwrap().body.position.x, 1.3);
    // The schedule's box replaces the configuration's 4 × 4 m.
    assert!(e.in_arena(&Vector3::new(4.5, 2.0, 1.0)));
    assert!(!e.in_arena(&Vector3::new(5.0, 2.0, 1.0)));
    for k in 1..=60 {
        e.step(&[0.0, 0.0], &mut obs).unwrap();
        // 10 ms steps: from the 50th on, the replanned line is followed, on the same clock.
        let expected = if k >= 50 { 2.3 } else { 2.0 };
        assert!((y(&e) - expected).abs() < 1e-12, "step {k}: y {}", y(&e));
    }
    assert!((e.snapshot().unwrap().reference.position.x - 1.9).abs() < 1e-9);
    // The observation is written against the replanned reference: y error −0.3 m (thesis
    // observation: P_y − y first-order, the vehicle still near y = 2).
    assert!((obs[1] - 0.3).abs() < 0.01, "P_y − y = {}", obs[1]);
    // A new episode starts on the schedule's first reference again.
    e.reset(Some(3), &mut obs).unwrap();
    assert_eq!(y(&e), 2.0);
}
