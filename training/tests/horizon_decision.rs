//! The horizon decision from the command line (docs/replanner.md, "The horizon decision"): a
//! checkpoint trained for one decision is refused by the other with exit 2, and the shipped
//! horizon policy's evaluation does not depend on the thread count.

use std::process::Command;

const EVAL: &str = env!("CARGO_BIN_EXE_eval");

fn shipped(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../policies/pretrained")
        .join(name)
}

fn eval(args: &[&str], threads: usize) -> std::process::Output {
    Command::new(EVAL)
        .arg("replanner")
        .args(args)
        .env("RAYON_NUM_THREADS", threads.to_string())
        .output()
        .unwrap()
}

#[test]
fn a_checkpoint_of_one_decision_is_refused_by_the_other() {
    let knot = shipped("replanner-default");
    let horizon = shipped("replanner-horizon");
    for (dir, asked, trained) in [(&knot, "horizon", "knot"), (&horizon, "knot", "horizon")] {
        let out = eval(
            &[
                "--checkpoint",
                dir.to_str().unwrap(),
                "--decision",
                asked,
                "--episodes",
                "2",
            ],
            1,
        );
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        assert!(
            stderr.contains(&format!("acts in the {trained} decision, not the {asked}")),
            "{stderr}"
        );
    }
    // Each checkpoint flies in its own decision, asked or not.
    for (dir, decision) in [(&knot, "knot"), (&horizon, "horizon")] {
        let out = eval(
            &[
                "--checkpoint",
                dir.to_str().unwrap(),
                "--decision",
                decision,
                "--episodes",
                "2",
            ],
            1,
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn the_horizon_policy_flies_the_same_with_1_and_2_threads() {
    let dir = std::env::temp_dir().join(format!("knotfly-horizon-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut flown = Vec::new();
    for threads in [1, 2] {
        let json = dir.join(format!("summary-{threads}.json"));
        let trace = dir.join(format!("trace-{threads}.jsonl"));
        let out = eval(
            &[
                "--decision",
                "horizon",
                "--episodes",
                "24",
                "--json",
                json.to_str().unwrap(),
                "--trace",
                trace.to_str().unwrap(),
            ],
            threads,
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let mut summary: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
        // Wall-clock fields differ by nature.
        let fields = summary.as_object_mut().unwrap();
        fields
            .retain(|k, _| !k.contains("latency") && !k.contains("seconds") && !k.contains("wall"));
        let trace: Vec<serde_json::Value> = std::fs::read_to_string(&trace)
            .unwrap()
            .lines()
            .map(|l| {
                let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                if let Some(o) = v.as_object_mut() {
                    o.retain(|k, _| !k.contains("latency"));
                }
                v
            })
            .collect();
        assert!(!trace.is_empty());
        flown.push((summary, trace));
    }
    assert_eq!(flown[0], flown[1]);
    let _ = std::fs::remove_dir_all(&dir);
}
