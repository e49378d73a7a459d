//! The `eval` command-line contract (docs/cli.md): help, exit code 2 on bad input, and the files
//! `--json`, `--trace` and `--plot` write.

use std::process::Command;

fn eval(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_eval"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn help_and_bad_input() {
    let out = eval(&["--help"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("replanner"));
    for bad in [
        vec!["replanner", "--preset", "fast"],
        vec!["replanner", "--episodes", "0"],
        vec!["replanner", "--density", "-1"],
        vec!["replanner", "--density", "nan"],
        vec!["replanner", "--policy", "psychic"],
        vec!["flyer"],
        vec!["replanner", "--policy", "horizon", "--plan-iterations", "0"],
        vec!["replanner", "--policy", "ceiling", "--plan-solves", "0"],
        vec![
            "replanner",
            "--policy",
            "horizon",
            "--plan-iterations",
            "10001",
        ],
        vec!["replanner", "--policy", "oracle", "--plan-iterations", "5"],
        vec!["replanner", "--plan-solves", "5"],
        vec![
            "replanner",
            "--episodes",
            "2",
            "--plot",
            "/tmp/knotfly-never-written.svg",
            "--plot-episode",
            "99",
        ],
        vec![
            "replanner",
            "--episodes",
            "1",
            "--json",
            "/nonexistent-dir/out.json",
        ],
    ] {
        let out = eval(&bad);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{bad:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(!out.stderr.is_empty());
    }
}

#[test]
fn a_zero_iteration_budget_is_refused_by_name() {
    let out = eval(&["replanner", "--policy", "horizon", "--plan-iterations", "0"]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("iterations = 0: must be in 1..=10000"),
        "{stderr}"
    );
}

#[test]
fn writes_json_trace_and_plot() {
    let dir = std::env::temp_dir().join(format!("knotfly-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (json, trace, plot) = (
        dir.join("out.json"),
        dir.join("trace.jsonl"),
        dir.join("flight.svg"),
    );
    let out = eval(&[
        "replanner",
        "--policy",
        "heuristic",
        "--preset",
        "default",
        "--episodes",
        "10",
        "--seed",
        "2",
        "--json",
        json.to_str().unwrap(),
        "--trace",
        trace.to_str().unwrap(),
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("success rate"));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["task"], "replanner");
    assert_eq!(v["policy"], "heuristic");
    assert_eq!(v["preset"], "default");
    assert_eq!(v["episodes"], 10);
    let lines = std::fs::read_to_string(&trace).unwrap();
    for line in lines.lines() {
        let r: serde_json::Value = serde_json::from_str(line).unwrap();
        assert!(r["verdict"].is_string() && r["knots_before"].is_array());
    }
    assert_eq!(lines.lines().count() as u64, v["replans"].as_u64().unwrap());
    let svg = std::fs::read_to_string(&plot).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("polygon"));
    std::fs::remove_dir_all(&dir).ok();
}
