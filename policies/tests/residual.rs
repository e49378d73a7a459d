//! The residual tracker (`knotfly_policies::tracker::residual`): a policy with zero output flies
//! exactly its base controller, for every base (the commands rounded to f32, as the environment
//! receives every action); the embedding API commands exactly what the training environment
//! applies, and a base hears the command after the ±30° clip; a residual checkpoint round-trips
//! and a bad `residual` field is a typed error naming it.

mod common;

use knotfly_envs::env::Env;
use knotfly_envs::tracker::{TrackerConfig, TrackerEnv, applied_action};
use knotfly_policies::checkpoint::RESIDUAL_BASES;
use knotfly_policies::tracker::residual::{
    self, RESIDUAL_OBSERVATION_DIM, ResidualTrackerEnv, base_controller, observation,
    residual_observation_dim,
};
use knotfly_policies::tracker::{ControllerInput, TrackerController};
use knotfly_policies::{Checkpoint, CheckpointError, FastPolicy, ResidualBase, Tracker};

/// A residual tracker policy on base controller `base` whose actor has weights ±`w` and output
/// weights ±`out` (0 makes the action exactly 0).
fn residual_checkpoint(w: f32, out: f32, bound: f64, base: &str) -> Checkpoint {
    let mut checkpoint =
        common::patterned_checkpoint("tracker", RESIDUAL_OBSERVATION_DIM, 2, w, out);
    checkpoint.meta.residual = Some(ResidualBase {
        controller: base.into(),
        bound,
    });
    checkpoint
}

fn save(checkpoint: &Checkpoint, name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("knotfly-residual-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    checkpoint.save(&dir).unwrap();
    dir
}

#[test]
fn a_zero_residual_flies_exactly_its_base() {
    let cfg = TrackerConfig::thesis();
    for base in RESIDUAL_BASES {
        let checkpoint = residual_checkpoint(0.3, 0.0, 0.1, base);
        let dir = save(&checkpoint, &format!("zero-{base}"));
        let mut tracker = Tracker::load(&dir).unwrap();
        let mut reference =
            base_controller(checkpoint.meta.residual.as_ref().unwrap(), &cfg).unwrap();
        let mut env = TrackerEnv::new(cfg.clone(), 0).unwrap();
        let mut obs = vec![0.0f32; 9];
        env.reset(Some(5), &mut obs).unwrap();
        let trajectory = env.trajectory().unwrap().clone();
        for _ in 0..200 {
            let s = env.snapshot().unwrap();
            let command = tracker.command(&s.body, &trajectory, s.time).unwrap();
            let input = ControllerInput {
                observation: &obs,
                state: &s,
                trajectory: &trajectory,
            };
            let [roll, pitch] = reference.command(&input).unwrap();
            // The residual command travels as f32, like every action the environment receives.
            let as_sent = [roll, pitch].map(|x| f64::from(x as f32));
            let expected = applied_action(as_sent, cfg.action_limit);
            // A base with memory of the command sent (the MPC's integral estimate) hears what
            // the vehicle receives, after the clip.
            reference.sent(expected);
            assert_eq!(command, expected, "{base}");
            let step = env.step(&[roll as f32, pitch as f32], &mut obs).unwrap();
            if step.terminated || step.truncated {
                break;
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn the_api_commands_what_the_training_environment_applies() {
    the_api_flies_as_trained(TrackerConfig::thesis(), None);
}

/// On the `default` preset (a checkpoint that says so) too: `Tracker::load` takes the preset
/// from `policy.json`, builds its 25-number residual observation (21 + 4) as the environment does.
#[test]
fn the_api_flies_a_default_checkpoint_on_its_preset() {
    the_api_flies_as_trained(TrackerConfig::default_preset(), Some("default"));
}

fn the_api_flies_as_trained(cfg: TrackerConfig, preset: Option<&str>) {
    let dim = residual_observation_dim(&cfg);
    assert_eq!(dim, cfg.observation_dim() + 4);
    for base in RESIDUAL_BASES {
        let mut checkpoint = common::patterned_checkpoint("tracker", dim, 2, 0.3, 0.4);
        checkpoint.meta.residual = Some(ResidualBase {
            controller: base.into(),
            bound: 0.1,
        });
        checkpoint.meta.preset = preset.map(String::from);
        let dir = save(&checkpoint, &format!("api-{base}-{}", cfg.preset));
        let mut tracker = Tracker::load(&dir).unwrap();
        assert_eq!(tracker.config(), &cfg);
        let mut fast = FastPolicy::new(&checkpoint);
        let controller = base_controller(checkpoint.meta.residual.as_ref().unwrap(), &cfg).unwrap();
        let inner = TrackerEnv::new(cfg.clone(), 0).unwrap();
        let mut env = ResidualTrackerEnv::new(inner, controller, 0.1);
        assert_eq!(env.spec().observation_dim, dim);
        let mut obs = vec![0.0f32; dim];
        let mut differs_from_base = false;
        for seed in [1, 2] {
            env.reset(Some(seed), &mut obs).unwrap();
            let trajectory = env.inner().trajectory().unwrap().clone();
            tracker.reset();
            for _ in 0..200 {
                let s = env.inner().snapshot().unwrap();
                let command = tracker.command(&s.body, &trajectory, s.time).unwrap();
                let action = fast.act(&obs).unwrap();
                differs_from_base |= action.iter().any(|a| a.abs() > 1e-3);
                let step = env.step(&action, &mut obs).unwrap();
                // What the vehicle received, clipped by the environment.
                let applied = env.inner().snapshot().unwrap().last_action;
                assert_eq!(command, applied, "{base}");
                if step.terminated || step.truncated {
                    break;
                }
            }
        }
        assert!(differs_from_base, "the test policy never corrected {base}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn a_residual_checkpoint_round_trips_and_bad_fields_are_named() {
    let checkpoint = residual_checkpoint(0.3, 0.4, 0.1, "lqr");
    let dir = save(&checkpoint, "fields");
    let loaded = Checkpoint::load(&dir).unwrap();
    assert_eq!(loaded.meta, checkpoint.meta);
    let json = dir.join("policy.json");
    let text = std::fs::read_to_string(&json).unwrap();
    for (from, to, field) in [
        ("\"lqr\"", "\"pid\"", "residual.controller"),
        ("\"bound\": 0.1", "\"bound\": -0.1", "residual.bound"),
    ] {
        assert!(text.contains(from), "{from} not in {text}");
        std::fs::write(&json, text.replace(from, to)).unwrap();
        match Checkpoint::load(&dir) {
            Err(CheckpointError::Invalid { field: f, .. }) => assert_eq!(f, field),
            other => panic!("expected an invalid `{field}`, got {other:?}"),
        }
    }
    // A direct (non-residual) tracker of the residual's observation size is refused.
    std::fs::write(&json, text.replace("\"residual\"", "\"unknown_field\"")).unwrap();
    assert!(Checkpoint::load(&dir).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_direct_tracker_with_the_residual_observation_is_refused() {
    let mut checkpoint = residual_checkpoint(0.3, 0.4, 0.1, "lqr");
    checkpoint.meta.residual = None;
    let dir = save(&checkpoint, "direct");
    let err = Tracker::load(&dir).unwrap_err();
    assert!(err.to_string().contains("policy.json"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Where base + bound × action leaves the ±30° box, the vehicle receives the clipped command, and
/// a base with memory (the MPC's estimate of the firmware's attitude integral) must hear that one,
/// not the unclipped sum. The reference below is the residual loop written out by hand.
#[test]
fn a_base_hears_the_clipped_command() {
    let cfg = TrackerConfig::default_preset();
    let dim = residual_observation_dim(&cfg);
    // A large residual bound and output weights: the command often leaves the box.
    let bound = 0.6;
    let mut checkpoint = common::patterned_checkpoint("tracker", dim, 2, 0.3, 3.0);
    checkpoint.meta.residual = Some(ResidualBase {
        controller: "mpc".into(),
        bound,
    });
    checkpoint.meta.preset = Some("default".into());
    let dir = save(&checkpoint, "clipped");
    let mut tracker = Tracker::load(&dir).unwrap();
    let mut fast = FastPolicy::new(&checkpoint);
    let mut reference = base_controller(checkpoint.meta.residual.as_ref().unwrap(), &cfg).unwrap();
    let mut env = TrackerEnv::new(cfg.clone(), 0).unwrap();
    let mut obs = vec![0.0f32; cfg.observation_dim()];
    env.reset(Some(3), &mut obs).unwrap();
    let trajectory = env.trajectory().unwrap().clone();
    let mut clipped_steps = 0;
    for _ in 0..300 {
        let s = env.snapshot().unwrap();
        let command = tracker.command(&s.body, &trajectory, s.time).unwrap();
        let input = ControllerInput {
            observation: &obs,
            state: &s,
            trajectory: &trajectory,
        };
        let base_command = reference.command(&input).unwrap();
        let action = fast.act(&observation(&obs, base_command, &s)).unwrap();
        let sent = residual::command(base_command, &action, bound);
        let applied = applied_action(sent, cfg.action_limit);
        reference.sent(applied);
        if sent != applied {
            clipped_steps += 1;
        }
        assert_eq!(command, applied);
        let step = env.step(&applied.map(|x| x as f32), &mut obs).unwrap();
        if step.terminated || step.truncated {
            break;
        }
    }
    assert!(
        clipped_steps > 10,
        "the clip was active {clipped_steps} times"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
