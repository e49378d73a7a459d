//! `eval tracker` and `eval tracker-floor` (docs/cli.md): the JSON objects, the tables, bad
//! input, and results that do not depend on the thread count.

use std::process::Command;

fn eval(args: &[&str], threads: &str) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_eval"))
        .args(args)
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap()
}

fn tmp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("knotfly-tracker-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn json_has_the_spec_fields_and_ignores_thread_count() {
    let mut texts = Vec::new();
    for threads in ["1", "2"] {
        let path = tmp(&format!("lqi-{threads}.json"));
        let out = eval(
            &[
                "tracker",
                "--controller",
                "lqi",
                "--episodes",
                "6",
                "--seed",
                "3",
                "--json",
                path.to_str().unwrap(),
            ],
            threads,
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let table = String::from_utf8_lossy(&out.stdout);
        assert!(
            table.contains("|Px - x| [cm]") && table.contains("lqi"),
            "{table}"
        );
        texts.push(std::fs::read_to_string(&path).unwrap());
    }
    assert_eq!(texts[0], texts[1]);
    let v: serde_json::Value = serde_json::from_str(&texts[0]).unwrap();
    assert_eq!(v["task"], "tracker");
    assert_eq!(v["controller"], "lqi");
    assert_eq!(v["episodes"], 6);
    assert_eq!(v["seed"], 3);
    for k in ["x_cm", "y_cm", "vx_mps", "vy_mps"] {
        let x = v["rms"][k].as_f64().unwrap();
        assert!(x.is_finite() && x > 0.0, "{k} = {x}");
    }
    assert!(v["terminated"].as_u64().unwrap() <= 6);
}

#[test]
fn several_controllers_give_an_array_and_a_plot() {
    let json = tmp("both.json");
    let svg = tmp("both.svg");
    let out = eval(
        &[
            "tracker",
            "--controller",
            "lqr,lqi",
            "--policy",
            "lqr-bryson",
            "--episodes",
            "3",
            "--json",
            json.to_str().unwrap(),
            "--plot",
            svg.to_str().unwrap(),
            "--plot-episode",
            "1",
        ],
        "2",
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let names: Vec<&str> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["controller"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["lqr", "lqi", "lqr-bryson"]);
    let svg = std::fs::read_to_string(&svg).unwrap();
    assert!(svg.contains("<svg") && svg.contains("episode 1"));
}

#[test]
fn bad_input_exits_with_2() {
    for bad in [
        vec!["tracker", "--controller", "psychic"],
        vec!["tracker", "--episodes", "0"],
        vec!["tracker", "--seed", "-1"],
        vec!["tracker", "--episodes", "1", "--limit-fraction", "0"],
        vec!["tracker", "--episodes", "1", "--limit-fraction", "1.5"],
        vec!["tracker", "--episodes", "1", "--limit-fraction", "nan"],
        vec!["tracker", "--episodes", "1", "--action-limit-deg", "0"],
        vec!["tracker", "--episodes", "1", "--action-limit-deg", "85"],
        vec![
            "tracker",
            "--episodes",
            "2",
            "--controller",
            "lqr",
            "--plot",
            "/tmp/knotfly-never-written.svg",
            "--plot-episode",
            "5",
        ],
        vec![
            "tracker",
            "--episodes",
            "1",
            "--json",
            "/nonexistent-dir/out.json",
        ],
    ] {
        let out = eval(&bad, "1");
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
fn floor_bad_arguments_exit_with_2() {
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
        let out = eval(&args, "1");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{bad:?}: {stderr}");
        assert!(
            stderr.contains(needle),
            "{bad:?}: `{needle}` not in {stderr}"
        );
    }
}

#[test]
fn floor_of_one_trajectory_gives_the_table_and_the_json() {
    let json = tmp("floor.json");
    let out = eval(
        &[
            "tracker-floor",
            "--episodes",
            "1",
            "--rounds",
            "1",
            "--seed",
            "5",
            "--json",
            json.to_str().unwrap(),
        ],
        "2",
    );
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
