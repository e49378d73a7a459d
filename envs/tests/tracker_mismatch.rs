//! Plant mismatch (docs/tracker.md, "Plant mismatch"): each case changes what it names and
//! nothing else. A latency of k steps flies exactly the nominal response to the commands delayed
//! by k; noise changes what the controllers see, never the vehicle; lagging motors answer later;
//! a heavier vehicle on the nominal firmware sinks; a plant that cannot lift itself is refused.

use knotfly_envs::env::Env;
use knotfly_envs::tracker::{
    MismatchCase, PlantMismatch, TrackerConfig, TrackerEnv, TrackerPreset,
};

/// The environment of `case` on the `default` preset, reset to episode `seed`.
fn reset(case: MismatchCase, seed: u64) -> (TrackerEnv, Vec<f32>) {
    let cfg = TrackerConfig {
        plant: case.mismatch(),
        ..TrackerPreset::Default.config()
    };
    let mut obs = vec![0.0; cfg.observation_dim()];
    let mut env = TrackerEnv::new(cfg, 0).unwrap();
    env.reset(Some(seed), &mut obs).unwrap();
    (env, obs)
}

/// A command sequence that rolls and pitches back and forth.
fn command(k: usize) -> [f32; 2] {
    let t = k as f32 * 0.01;
    [0.2 * (3.0 * t).sin(), 0.15 * (2.0 * t).cos()]
}

/// The true positions after each of `steps` commands (`delay` steps of level first).
fn flown(case: MismatchCase, delay: usize, steps: usize) -> Vec<[f64; 3]> {
    let (mut env, mut obs) = reset(case, 11);
    (0..steps)
        .map(|k| {
            let action = if k < delay {
                [0.0; 2]
            } else {
                command(k - delay)
            };
            env.step(&action, &mut obs).unwrap();
            let p = env.snapshot().unwrap().body.position;
            [p.x, p.y, p.z]
        })
        .collect()
}

#[test]
fn a_latency_flies_the_nominal_response_to_delayed_commands() {
    let late = flown(MismatchCase::Latency2, 0, 80);
    let delayed = flown(MismatchCase::Nominal, 2, 80);
    assert_eq!(late, delayed);
    assert_ne!(late, flown(MismatchCase::Nominal, 0, 80));
}

#[test]
fn noise_changes_what_is_seen_never_the_vehicle() {
    assert_eq!(
        flown(MismatchCase::Noise, 0, 60),
        flown(MismatchCase::Nominal, 0, 60)
    );
    let (mut env, mut obs) = reset(MismatchCase::Noise, 3);
    let sigma = MismatchCase::Noise.mismatch().position_noise_m;
    let mut squares = 0.0;
    let n = 300;
    for k in 0..n {
        let (seen, truth) = (env.measured_snapshot().unwrap(), env.snapshot().unwrap());
        squares += (seen.body.position - truth.body.position).norm_squared() / 3.0;
        assert_eq!(seen.body.euler, truth.body.euler);
        env.step(&command(k), &mut obs).unwrap();
    }
    let rms = (squares / n as f64).sqrt();
    assert!((rms / sigma - 1.0).abs() < 0.15, "rms {rms} for σ {sigma}");
    // The nominal plant is seen exactly.
    let (env, _) = reset(MismatchCase::Nominal, 3);
    assert_eq!(env.measured_snapshot(), env.snapshot());
}

#[test]
fn lagging_motors_answer_later_and_a_heavier_vehicle_sinks() {
    let roll_after = |case: MismatchCase, steps: usize| {
        let (mut env, mut obs) = reset(case, 5);
        for _ in 0..steps {
            env.step(&[0.3, 0.0], &mut obs).unwrap();
        }
        env.snapshot().unwrap().body.euler.x.abs()
    };
    let (nominal, lagged) = (
        roll_after(MismatchCase::Nominal, 3),
        roll_after(MismatchCase::MotorLag50, 3),
    );
    assert!(lagged < 0.8 * nominal, "{lagged} against {nominal}");
    let height = |case: MismatchCase| {
        let (mut env, mut obs) = reset(case, 5);
        let start = env.snapshot().unwrap().body.position.z;
        for _ in 0..20 {
            env.step(&[0.0, 0.0], &mut obs).unwrap();
        }
        env.snapshot().unwrap().body.position.z - start
    };
    assert!(height(MismatchCase::MassHigh) < height(MismatchCase::Nominal) - 1e-3);
    assert!(height(MismatchCase::MassLow) > height(MismatchCase::Nominal) + 1e-3);
}

#[test]
fn a_plant_that_cannot_lift_itself_is_refused_by_name() {
    let cfg = TrackerConfig {
        plant: PlantMismatch {
            thrust_scale: 0.2,
            ..PlantMismatch::default()
        },
        ..TrackerPreset::Default.config()
    };
    let err = TrackerEnv::new(cfg, 0).err().unwrap();
    assert_eq!(err.field, "plant.thrust_scale");
}
