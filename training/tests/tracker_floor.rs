//! `eval tracker-floor` (docs/cli.md; docs/tracker.md, "What limits tracking"): the simulator
//! floor starts from the attitude-model LQR's flight and only keeps what flies better, its
//! commands stay within the bound, the report does not depend on the thread count, and bad
//! input exits with 2. Short trajectories (two random control points) keep it cheap.

use knotfly_envs::tracker::{TrackerConfig, TrackerPreset};
use knotfly_training::tracker::floor::simulator::{SimulatorSettings, simulator_floor};
use knotfly_training::tracker::floor::{FloorError, floor_report, summaries};
use std::process::Command;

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
    // The model's bound is below what its own QP reaches.
    let b = &r.attitude_bound;
    assert!(b.x_cm <= b.reached_x_cm + 1e-9 && b.y_cm <= b.reached_y_cm + 1e-9);
    assert!(b.x_cm > 0.0 && b.y_cm > 0.0);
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

fn eval(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_eval"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn bad_arguments_exit_with_2() {
    for (bad, needle) in [
        (vec!["--episodes", "0"], "--episodes"),
        (vec!["--rounds", "0"], "--rounds"),
        (vec!["--rounds", "-1"], "--rounds"),
        (vec!["--preset", "moon"], "moon"),
        (vec!["--frobnicate"], "--frobnicate"),
        (vec!["--limit-fraction", "1.5"], "limit_fraction"),
        (
            vec!["--json", "/nonexistent-dir/floor.json"],
            "/nonexistent-dir",
        ),
    ] {
        let args: Vec<&str> = ["tracker-floor", "--episodes", "1"]
            .into_iter()
            .chain(bad.iter().copied())
            .collect();
        let out = eval(&args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{bad:?}: {stderr}");
        assert!(
            stderr.contains(needle),
            "{bad:?}: `{needle}` not in {stderr}"
        );
    }
}

#[test]
fn one_trajectory_gives_the_table_and_the_json() {
    let dir = std::env::temp_dir().join(format!("knotfly-tracker-floor-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let json = dir.join("floor.json");
    let out = eval(&[
        "tracker-floor",
        "--episodes",
        "1",
        "--rounds",
        "1",
        "--seed",
        "5",
        "--json",
        json.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for needle in [
        "|Px - x| [cm]",
        "lqr-attitude",
        "floor",
        "model bound",
        "not a bound on the simulator",
    ] {
        assert!(stdout.contains(needle), "`{needle}` not in {stdout}");
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["task"], "tracker-floor");
    assert_eq!(v["preset"], "default");
    assert_eq!(
        (
            v["seed"].as_u64(),
            v["episodes"].as_u64(),
            v["rounds"].as_u64()
        ),
        (Some(5), Some(1), Some(1))
    );
    for row in ["lqr_attitude", "simulator_floor"] {
        for k in ["x_cm", "y_cm", "vx_mps", "vy_mps"] {
            assert!(
                v[row]["rms"][k].as_f64().is_some_and(|x| x > 0.0),
                "{row}.{k}"
            );
        }
        assert!(v[row]["terminated"].as_u64().is_some());
    }
    for k in ["x_cm", "y_cm", "reached_x_cm", "reached_y_cm", "binding"] {
        assert!(v["attitude_bound"][k].is_number(), "attitude_bound.{k}");
    }
}
