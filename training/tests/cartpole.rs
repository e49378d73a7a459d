//! `train cartpole` end to end, as a user runs it: a short run writes a categorical checkpoint
//! that `eval cartpole` (the `eval pendulum` JSON schema), `eval act` (the action's index), the
//! fast path and the Burn path all serve alike; bad checkpoints exit with code 2 and name the
//! field or task.

use knotfly_agents::Policy;
use knotfly_policies::FastPolicy;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const TRAIN: &str = env!("CARGO_BIN_EXE_train");
const EVAL: &str = env!("CARGO_BIN_EXE_eval");

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("knotfly-cartpole-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run(bin: &str, args: &[&str]) -> Output {
    Command::new(bin).args(args).output().unwrap()
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// Four updates of the shipped defaults (1,024 steps, about a second).
fn trained(root: &Path) -> PathBuf {
    let out = root.join("run");
    let args = [
        "cartpole",
        "--steps",
        "1024",
        "--out",
        out.to_str().unwrap(),
    ];
    let done = run(TRAIN, &args);
    assert!(done.status.success(), "{}", text(&done));
    out.join("checkpoints/best")
}

#[test]
fn a_short_run_trains_and_its_checkpoint_serves() {
    let root = scratch("serve");
    let best = trained(&root);
    let best_str = best.to_str().unwrap();
    let json = root.join("eval.json");
    let args = [
        "cartpole",
        "--checkpoint",
        best_str,
        "--episodes",
        "5",
        "--json",
        json.to_str().unwrap(),
    ];
    let out = run(EVAL, &args);
    assert!(out.status.success(), "{}", text(&out));
    assert!(text(&out).contains("cartpole, policy checkpoint, 5 episodes"));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let keys: Vec<&str> = summary
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    let mut want = vec![
        "task",
        "policy",
        "episodes",
        "seed",
        "mean_return",
        "std_return",
    ];
    want.sort_unstable();
    let mut got = keys.clone();
    got.sort_unstable();
    assert_eq!(got, want);
    assert_eq!(summary["task"], "cartpole");
    let mean = summary["mean_return"].as_f64().unwrap();
    assert!((1.0..=500.0).contains(&mean), "{mean}");

    // `eval act` prints the index; the fast path and the Burn path choose it too.
    let policy = Policy::load(&best, "cartpole").unwrap();
    let mut fast = FastPolicy::load(&best, "cartpole").unwrap();
    for obs in [
        [0.0f32, 0.0, 0.0, 0.0],
        [0.1, -0.5, 0.05, 0.8],
        [-1.0, 0.3, -0.1, -1.2],
    ] {
        let list: Vec<String> = obs.iter().map(|x| x.to_string()).collect();
        let out = run(
            EVAL,
            &["act", "--checkpoint", best_str, "--obs", &list.join(",")],
        );
        assert!(out.status.success(), "{}", text(&out));
        let printed = String::from_utf8_lossy(&out.stdout).trim().to_string();
        assert!(printed == "0" || printed == "1", "{printed}");
        let burn = policy.act(&obs).unwrap();
        assert_eq!(fast.act(&obs).unwrap(), burn);
        assert_eq!(printed, burn[0].to_string());
        assert!(String::from_utf8_lossy(&out.stderr).contains("index of one of 2 choices"));
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// Exit code 2 and a message naming what is wrong.
fn refused(args: &[&str], needles: &[&str]) {
    let out = run(EVAL, args);
    let message = text(&out);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {message}");
    for needle in needles {
        assert!(
            message.contains(needle),
            "{args:?}: `{needle}` not in {message}"
        );
    }
}

#[test]
fn bad_checkpoints_exit_with_2() {
    let root = scratch("bad");
    let best = trained(&root);
    let meta = std::fs::read_to_string(best.join("policy.json")).unwrap();
    let damaged = |name: &str, from: &str, to: &str| -> String {
        assert!(meta.contains(from), "{from}");
        let dir = root.join(name);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::copy(
            best.join("policy.safetensors"),
            dir.join("policy.safetensors"),
        )
        .unwrap();
        // Without its checksums, as a checkpoint written before they were: the checks of what
        // the edit broke are reached (with them, the edit is refused as damage).
        let mut edited: serde_json::Value = serde_json::from_str(&meta.replace(from, to)).unwrap();
        edited.as_object_mut().unwrap().remove("checksums");
        let edited = serde_json::to_string_pretty(&edited).unwrap();
        std::fs::write(dir.join("policy.json"), edited).unwrap();
        dir.to_str().unwrap().to_string()
    };
    let zero = damaged("zero-choices", "\"n\": 2", "\"n\": 0");
    refused(
        &["cartpole", "--checkpoint", &zero],
        &["env.action_space.n"],
    );
    refused(
        &["act", "--checkpoint", &zero, "--obs", "0,0,0,0"],
        &["env.action_space.n"],
    );
    let three = damaged("three-choices", "\"n\": 2", "\"n\": 3");
    refused(
        &["cartpole", "--checkpoint", &three],
        &["network.action_dim"],
    );
    let kind = damaged("box-kind", "\"type\": \"discrete\"", "\"type\": \"box\"");
    refused(
        &["cartpole", "--checkpoint", &kind],
        &["unknown variant `box`"],
    );
    // A cartpole policy is no pendulum policy, whatever its metadata claims.
    let renamed = damaged(
        "as-pendulum",
        "\"task\": \"cartpole\"",
        "\"task\": \"pendulum\"",
    );
    refused(
        &["pendulum", "--checkpoint", &renamed],
        &[
            "acts in a discrete space of 2 choices",
            "acts in a 1-dimensional box",
        ],
    );
    let best_str = best.to_str().unwrap();
    refused(
        &["pendulum", "--checkpoint", best_str],
        &["task `cartpole`"],
    );
    refused(
        &["act", "--checkpoint", best_str, "--obs", "1,2"],
        &["--obs has 2 numbers", "observes 4"],
    );
    let _ = std::fs::remove_dir_all(&root);
}
