//! The replanner's repair policy (`CheckpointMeta::repair`): it is asked only where the check
//! rejects the action origin (elsewhere the flight flies the origin, the smooth push), it sees
//! the repair block after the observation, and a repair policy whose output is zero flies
//! exactly the smooth-push heuristic. Its checkpoint round-trips; the flag on another task, or
//! on a policy without the repair block, is a typed error.

mod common;

use knotfly_envs::replanner::{
    DecisionKind, ReplanOutcome, ReplannerConfig, ReplannerPreset, fly, observation, replan,
};
use knotfly_policies::replanner::ReplannerError;
use knotfly_policies::{Checkpoint, CheckpointError, FastPolicy, Replanner, SmoothHeuristic};
use rand::SeedableRng;
use rand::rngs::StdRng;

/// A `default`-preset replanner policy observing `observation_dim` numbers whose actor has
/// weights ±0.3 and output weights ±`out` (0 makes the action exactly 0), marked `repair`.
fn policy_checkpoint(observation_dim: usize, out: f32, repair: bool) -> Checkpoint {
    let action_dim = knot_default().action_dim();
    let mut checkpoint =
        common::patterned_checkpoint("replanner", observation_dim, action_dim, 0.3, out);
    checkpoint.meta.preset = Some("default".into());
    checkpoint.meta.repair = repair;
    checkpoint
}

/// The `default` preset in the knot decision, which these policies act in.
fn knot_default() -> ReplannerConfig {
    ReplannerPreset::Default
        .config()
        .with_decision(DecisionKind::Knot)
}

/// The observation length of a repair policy on the `default` preset.
fn repair_dim(cfg: &ReplannerConfig) -> usize {
    cfg.observation_dim() + observation::repair_dimension(cfg.action_dim())
}

fn forests(cfg: &ReplannerConfig, n: u64) -> Vec<knotfly_envs::forest::Forest> {
    let mut rng = StdRng::seed_from_u64(11);
    (0..n).map(|_| cfg.sample_forest(&mut rng)).collect()
}

#[test]
fn a_repair_policy_acts_only_where_the_smooth_push_is_rejected() {
    let cfg = knot_default();
    let policy = FastPolicy::new(&policy_checkpoint(repair_dim(&cfg), 0.4, true));
    let (mut asked, mut flown) = (0, 0);
    for forest in forests(&cfg, 30) {
        let report = fly(&cfg, &forest, &mut policy.clone()).unwrap();
        for r in &report.replans {
            // The same replan with the smooth push: the policy acts exactly where it fails.
            let mut obs = Vec::new();
            let smooth = replan(
                &cfg,
                &r.before,
                r.u0,
                &r.sensed,
                &mut SmoothHeuristic,
                &mut obs,
            )
            .unwrap();
            let smooth_accepted = matches!(smooth, ReplanOutcome::Replanned { .. });
            let origin = r.action.iter().all(|&a| a == 0.0);
            assert_eq!(origin, smooth_accepted, "{r:?}");
            asked += usize::from(!origin);
            flown += usize::from(origin);
        }
    }
    assert!(
        asked >= 5 && flown >= 5,
        "asked {asked}, origin flown {flown}"
    );
}

#[test]
fn a_repair_policy_with_zero_output_flies_the_smooth_push() {
    let cfg = knot_default();
    let policy = FastPolicy::new(&policy_checkpoint(repair_dim(&cfg), 0.0, true));
    for forest in forests(&cfg, 30) {
        let trained = fly(&cfg, &forest, &mut policy.clone()).unwrap();
        let smooth = fly(&cfg, &forest, &mut SmoothHeuristic).unwrap();
        assert_eq!(trained.outcome, smooth.outcome);
        assert_eq!(trained.flown, smooth.flown);
        assert_eq!(trained.replans.len(), smooth.replans.len());
    }
}

#[test]
fn the_repair_flag_round_trips_and_is_checked() {
    let cfg = knot_default();
    let dir = std::env::temp_dir().join(format!("knotfly-repair-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let checkpoint = policy_checkpoint(repair_dim(&cfg), 0.4, true);
    checkpoint.save(&dir).unwrap();
    let loaded = Checkpoint::load(&dir).unwrap();
    assert_eq!(loaded.meta, checkpoint.meta);
    assert!(Replanner::load(&dir).is_ok());

    // The flag on a policy without the repair block: its dimensions are refused.
    let plain = policy_checkpoint(cfg.observation_dim(), 0.4, true);
    plain.save(&dir).unwrap();
    match Replanner::load(&dir) {
        Err(ReplannerError::Dimensions {
            found, expected, ..
        }) => {
            assert_eq!(found.0, cfg.observation_dim());
            assert_eq!(expected.0, repair_dim(&cfg));
        }
        other => panic!("expected a dimensions error, got {other:?}"),
    }
    // A plain policy loads with the plain observation.
    policy_checkpoint(cfg.observation_dim(), 0.4, false)
        .save(&dir)
        .unwrap();
    assert!(Replanner::load(&dir).is_ok());

    // Only a replanner can be a repair policy.
    let json = dir.join("policy.json");
    let text = std::fs::read_to_string(&json).unwrap();
    let repaired = text.replace(
        "\"task\": \"replanner\"",
        "\"task\": \"tracker\", \"repair\": true",
    );
    assert_ne!(repaired, text);
    std::fs::write(&json, repaired).unwrap();
    match Checkpoint::load(&dir) {
        Err(CheckpointError::Invalid { field, .. }) => assert_eq!(field, "repair"),
        other => panic!("expected an invalid `repair`, got {other:?}"),
    }
    let _ = std::fs::remove_dir_all(&dir);
}
