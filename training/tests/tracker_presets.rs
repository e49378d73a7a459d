//! `train tracker` and `eval tracker` on the tracker's presets (docs/cli.md): `default` unless
//! told otherwise, the checkpoint's preset recorded and flown, a checkpoint of another preset
//! refused with exit code 2, the shipped (thesis) tracker still flown on `--preset thesis`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "knotfly-tracker-presets-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn eval(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_eval"))
        .args(args)
        .output()
        .unwrap()
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn shipped() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../policies/pretrained/tracker-thesis")
        .display()
        .to_string()
}

/// A refusal: exit code 2 and a message naming both presets.
fn assert_refused(out: &Output, trained: &str, asked: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains(&format!("`{trained}`")) && stderr.contains(&format!("`{asked}`")),
        "{stderr}"
    );
}

#[test]
fn plain_eval_flies_each_presets_shipped_tracker() {
    let dir = scratch("plain");
    for (preset, shipped) in [("default", "tracker-default"), ("thesis", "tracker-thesis")] {
        let path = dir.join(format!("{preset}.json"));
        let mut args = vec![
            "tracker",
            "--episodes",
            "2",
            "--json",
            path.to_str().unwrap(),
        ];
        if preset == "thesis" {
            args.extend(["--preset", "thesis"]);
        }
        ok(&eval(&args));
        let v = json(&path);
        let rows = v.as_array().unwrap();
        let names: Vec<_> = rows.iter().map(|r| r["controller"].clone()).collect();
        let policy = format!("ppo ({shipped})");
        assert_eq!(
            names,
            [
                "lqr",
                "lqi",
                "lqr-attitude",
                "mpc",
                "cascade-pv",
                "cascade-pva",
                policy.as_str()
            ]
        );
        assert!(rows.iter().all(|r| r["preset"] == preset), "{preset}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_checkpoint_of_another_preset_is_refused() {
    // The shipped checkpoint says `"preset": null`: a thesis policy.
    let out = eval(&[
        "tracker",
        "--checkpoint",
        &shipped(),
        "--preset",
        "default",
        "--episodes",
        "1",
    ]);
    assert_refused(&out, "thesis", "default");
    let dir = scratch("null");
    let path = dir.join("shipped.json");
    ok(&eval(&[
        "tracker",
        "--checkpoint",
        &shipped(),
        "--controller",
        "lqr",
        "--episodes",
        "1",
        "--json",
        path.to_str().unwrap(),
    ]));
    assert!(json(&path).as_array().unwrap()[1]["preset"] == "thesis");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn train_tracker_on_default_records_and_flies_its_preset() {
    let root = scratch("train");
    let config = root.join("tracker.toml");
    std::fs::write(
        &config,
        "[ppo]\nnum_envs = 8\nnum_steps = 64\nnum_minibatches = 4\nupdate_epochs = 2\n\
         [evaluation]\nevery_steps = 4096\nepisodes = 2\n",
    )
    .unwrap();
    let out = root.join("run");
    let trained = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["tracker", "--steps", "4096", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    ok(&trained);
    let last = out.join("checkpoints/last");
    let meta = json(&last.join("policy.json"));
    assert_eq!(meta["preset"], "default");
    // The residual policy's observation: the default preset's 21 numbers and 4 more.
    assert_eq!(meta["env"]["observation_dim"], 25);
    let last = last.to_str().unwrap();
    let path = root.join("default.json");
    ok(&eval(&[
        "tracker",
        "--checkpoint",
        last,
        "--controller",
        "lqr",
        "--episodes",
        "1",
        "--json",
        path.to_str().unwrap(),
    ]));
    let rows = json(&path);
    assert_eq!(rows[1]["controller"], "ppo");
    assert_eq!(rows[1]["preset"], "default");
    let out = eval(&[
        "tracker",
        "--checkpoint",
        last,
        "--preset",
        "thesis",
        "--episodes",
        "1",
    ]);
    assert_refused(&out, "default", "thesis");
    let _ = std::fs::remove_dir_all(&root);
}
