//! The tracker's whole-future floor (docs/tracker.md, "What limits tracking"): the simulator
//! floor starts from the attitude-model LQR's flight and only keeps what flies better, its
//! commands stay within the bound, and the report does not depend on the thread count. Short
//! trajectories (two random control points) keep it cheap. The command line of `eval
//! tracker-floor` is tested in `tracker_cli.rs`.

use knotfly_envs::tracker::{TrackerConfig, TrackerPreset};
use knotfly_training::tracker::floor::simulator::{SimulatorSettings, simulator_floor};
use knotfly_training::tracker::floor::{FloorError, floor_report, summaries};

/// The `default` world with short trajectories.
fn short_world() -> TrackerConfig {
    let mut cfg = TrackerPreset::Default.config();
    cfg.trajectory.random_points = 2;
    cfg
}

#[test]
fn the_floor_flies_no_worse_than_its_start_within_the_bound() {
    let cfg = short_world();
    let settings = SimulatorSettings {
        rounds: 2,
        iterations: 300,
    };
    let limit = cfg.action_limit as f32;
    let flights: Vec<_> = (0..2)
        .map(|episode| simulator_floor(&cfg, 7, episode, &settings).unwrap())
        .collect();
    for f in &flights {
        assert!(!f.lqr.terminated && !f.floor.terminated);
        assert_eq!(f.floor.steps, f.lqr.steps);
        assert_eq!(f.commands.len() as u64, f.floor.steps);
        let squares = |r: &knotfly_training::tracker::eval::EpisodeResult| {
            r.sum_squares[0] + r.sum_squares[1]
        };
        assert!(
            squares(&f.floor) <= squares(&f.lqr),
            "episode {}",
            f.lqr.episode
        );
        assert!(
            f.commands.iter().flatten().all(|c| c.abs() <= limit),
            "a command outside ±{limit}"
        );
    }
    // The search improves on these trajectories, and the RMS is eval tracker's.
    assert!(flights.iter().any(|f| f.rounds_improved > 0));
    let [lqr, floor] = summaries(cfg.preset, 7, &flights);
    assert!(floor.position_cm() < lqr.position_cm(), "{floor:?} {lqr:?}");
}

#[test]
fn the_report_ignores_the_thread_count() {
    let cfg = short_world();
    let reports: Vec<_> = [1, 2]
        .map(|threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| floor_report(&cfg, 3, 2, 1).unwrap())
        })
        .into();
    assert_eq!(reports[0], reports[1]);
    let r = &reports[0];
    assert_eq!((r.episodes, r.rounds, r.seed), (2, 1, 3));
    assert_eq!(r.lqr_attitude.controller, "lqr-attitude");
    assert!(r.simulator_floor.position_cm() <= r.lqr_attitude.position_cm());
    // The model's bound is below what its own QP reaches (both near 0 on these gentle
    // trajectories, which the model can nearly follow).
    let b = &r.attitude_bound;
    assert!(b.x_cm >= 0.0 && b.y_cm >= 0.0);
    assert!(b.x_cm <= b.reached_x_cm + 1e-9 && b.y_cm <= b.reached_y_cm + 1e-9);
}

#[test]
fn no_episodes_or_rounds_are_bad_input() {
    let cfg = short_world();
    for (episodes, rounds) in [(0, 1), (1, 0)] {
        let e = floor_report(&cfg, 1, episodes, rounds).unwrap_err();
        assert!(
            matches!(e, FloorError::NoEpisodes | FloorError::NoRounds),
            "{e}"
        );
        assert_eq!(e.exit_code(), 2);
    }
}
