//! The direct tracker (docs/tracker.md, "The direct tracker"): `train tracker-direct`
//! distils the shipped residual tracker by DAgger into a policy that serves on the Burn-free fast
//! path with no MPC, on its last observations stacked; the distillation is bit-identical with 1 and 2 threads; a residual
//! checkpoint where a direct one is required, or a direct one as the teacher, exits with 2.

use knotfly_envs::env::Env;
use knotfly_envs::tracker::{TrackerEnv, TrackerPreset};
use knotfly_policies::tracker::{ControllerInput, TrainedTracker};
use knotfly_policies::{FastPolicy, TrackerController};
use knotfly_training::tracker::direct::DirectOptions;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Two rounds of three trajectories, two passes each, judged on two trajectories.
const TINY: &str = "[evaluation]\nepisodes = 2\n[env]\ndagger_rounds = 2\ndagger_episodes = 3\nimitation_epochs = 2\nimitation_minibatch = 256\n";

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("knotfly-direct-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `train tracker-direct` with `config` and `threads` rayon threads into `root/<name>`.
fn distil(
    root: &Path,
    name: &str,
    config: &str,
    threads: usize,
) -> (PathBuf, std::process::Output) {
    let file = root.join(format!("{name}.toml"));
    std::fs::write(&file, config).unwrap();
    let out = root.join(name);
    let output = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["tracker-direct", "--config"])
        .arg(&file)
        .arg("--out")
        .arg(&out)
        .env("RAYON_NUM_THREADS", threads.to_string())
        .env("MATMUL_NUM_THREADS", threads.to_string())
        .output()
        .unwrap();
    (out, output)
}

#[test]
fn the_distilled_tracker_is_direct_deterministic_and_serves_without_an_mpc() {
    let root = scratch("distil");
    let (one, output) = distil(&root, "one", TINY, 1);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let (two, output) = distil(&root, "two", TINY, 2);
    assert!(output.status.success());
    for dir in ["checkpoints/best", "checkpoints/last"] {
        for file in ["policy.safetensors", "policy.json"] {
            let read = |run: &Path| std::fs::read(run.join(dir).join(file)).unwrap();
            assert!(
                read(&one) == read(&two),
                "{dir}/{file} differs with 1 and 2 threads"
            );
        }
    }
    let curve = std::fs::read_to_string(one.join("evaluations.csv")).unwrap();
    assert_eq!(
        curve.lines().count(),
        3,
        "a header and one row per round: {curve}"
    );

    // Served on the fast path: no base controller, the command is the network's action on the
    // last `observation_history` observations, newest first (the first repeated at the start).
    let mut policy = FastPolicy::load(&one.join("checkpoints/best"), "tracker").unwrap();
    let frames = policy.meta().observation_history;
    assert_eq!(frames, DirectOptions::default().observation_history);
    let world = TrackerPreset::Default.config();
    assert_eq!(policy.observation_dim(), frames * world.observation_dim());
    let mut tracker = TrainedTracker::new(policy.clone(), &world).unwrap();
    assert_eq!(tracker.base(), None);
    let mut env = TrackerEnv::new(world.clone(), 0).unwrap();
    let mut obs = vec![0.0; world.observation_dim()];
    env.reset(Some(4), &mut obs).unwrap();
    let trajectory = env.trajectory().cloned().unwrap();
    let mut seen: Vec<Vec<f32>> = vec![obs.clone(); frames];
    for _ in 0..20 {
        let state = env.snapshot().unwrap();
        let input = ControllerInput {
            observation: &obs,
            state: &state,
            trajectory: &trajectory,
        };
        let command = tracker.command(&input).unwrap();
        let stacked: Vec<f32> = seen.iter().flatten().copied().collect();
        let action = policy.act(&stacked).unwrap();
        assert_eq!(command, [f64::from(action[0]), f64::from(action[1])]);
        env.step(&action, &mut obs).unwrap();
        seen.pop();
        seen.insert(0, obs.clone());
    }
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_residual_checkpoint_where_a_direct_one_is_required_exits_2_and_the_reverse() {
    let shipped = knotfly_policies::pretrained::tracker(TrackerPreset::Default).dir();
    let out = Command::new(env!("CARGO_BIN_EXE_eval"))
        .args(["tracker-direct", "--episodes", "1", "--checkpoint"])
        .arg(&shipped)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("a direct tracker checkpoint is required") && stderr.contains("mpc"),
        "{stderr}"
    );
    // A direct checkpoint is no teacher.
    let root = scratch("reverse");
    let (direct, output) = distil(&root, "direct", TINY, 2);
    assert!(output.status.success());
    let teacher = direct.join("checkpoints/best");
    let config = format!("{TINY}teacher = \"{}\"\n", teacher.display());
    let (_, output) = distil(&root, "taught-by-a-student", &config, 2);
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("the teacher must be a residual tracker"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&root);
}
