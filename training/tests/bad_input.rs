//! The binary rows of the "Bad input" table of docs/cli.md: every bad value or file gets exit code 2
//! and a message naming the value, field or file. (Unknown task/preset, `--steps 0`,
//! `--envs 0`, missing and malformed `--config` files: `train_cli.rs`; `eval` flags: `cli.rs`.)

use std::path::{Path, PathBuf};
use std::process::Command;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("knotfly-bad-input-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs a binary; asserts exit code 2 and that stderr contains every `needle`.
fn refused(bin: &str, args: &[&str], needles: &[&str]) {
    let out = Command::new(bin).args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
    for needle in needles {
        assert!(
            stderr.contains(needle),
            "{args:?}: `{needle}` not in: {stderr}"
        );
    }
}

const TRAIN: &str = env!("CARGO_BIN_EXE_train");
const EVAL: &str = env!("CARGO_BIN_EXE_eval");

#[test]
fn negative_counts_name_the_value() {
    // Used to be clap's "unexpected argument '-5' found" with a tip that did not help.
    refused(
        TRAIN,
        &["pendulum", "--steps", "-5"],
        &["invalid value '-5' for '--steps"],
    );
    refused(
        TRAIN,
        &["pendulum", "--envs", "-2"],
        &["invalid value '-2' for '--envs"],
    );
    refused(
        TRAIN,
        &["pendulum", "--seed", "-1"],
        &["invalid value '-1' for '--seed"],
    );
    refused(
        EVAL,
        &["replanner", "--episodes", "-3"],
        &["invalid value '-3' for '--episodes"],
    );
    refused(
        EVAL,
        &["tracker", "--episodes", "-3"],
        &["invalid value '-3' for '--episodes"],
    );
    refused(
        EVAL,
        &["replanner", "--density", "-1"],
        &["density -1 must be in [0, 2]"],
    );
    refused(
        EVAL,
        &["tracker", "--preset", "thesis", "--controller", "direct"],
        &["the `thesis` preset has no shipped direct tracker"],
    );
}

#[test]
fn stack_references_on_the_thesis_vehicle_are_refused() {
    let out = scratch("stack-thesis").join("run");
    refused(
        TRAIN,
        &[
            "tracker",
            "--preset",
            "thesis",
            "--references",
            "stack",
            "--steps",
            "64",
            "--out",
            out.to_str().unwrap(),
        ],
        &[
            "env.tracker_references",
            "`stack` flies the `default` preset's vehicle; this run is on `thesis`",
        ],
    );
    assert!(
        !out.join("checkpoints").exists(),
        "a refused run writes no checkpoint"
    );
}

#[test]
fn cl_rrt_sample_budgets_outside_their_range_are_refused() {
    for (flag, field) in [
        ("--plan-samples", "samples"),
        ("--rewire-samples", "rewire_samples"),
    ] {
        let cl_rrt = ["replanner", "--episodes", "1", "--policy", "cl-rrt", flag];
        refused(
            EVAL,
            &[&cl_rrt[..], &["0"]].concat(),
            &[&format!(
                "cl-rrt settings: {field} = 0: must be in 1..=100000"
            )],
        );
        refused(
            EVAL,
            &[&cl_rrt[..], &["-5"]].concat(),
            &[&format!("invalid value '-5' for '{flag}")],
        );
        // Another planner has no sample budget to give.
        refused(
            EVAL,
            &[
                "replanner",
                "--episodes",
                "1",
                "--policy",
                "horizon",
                flag,
                "10",
            ],
            &["--plan-samples and --rewire-samples to --policy cl-rrt"],
        );
    }
}

#[test]
fn candidate_counts_outside_the_search_are_refused() {
    for k in ["0", "65"] {
        refused(
            EVAL,
            &["replanner", "--episodes", "1", "--candidates", k],
            &[&format!(
                "candidates = {k}: a replan checks 1..=64 candidates"
            )],
        );
    }
    refused(
        EVAL,
        &["replanner", "--episodes", "1", "--candidate-spread", "0"],
        &["spread = 0: it must be finite and positive"],
    );
    refused(
        EVAL,
        &[
            "replanner",
            "--episodes",
            "1",
            "--candidate-stop-margin",
            "nan",
        ],
        &["stop margin = NaN: it must be finite"],
    );
    refused(
        EVAL,
        &[
            "replanner",
            "--episodes",
            "1",
            "--candidate-newton-steps",
            "33",
        ],
        &["newton steps = 33: a replan takes 0..=32"],
    );
    // A baseline proposes one relocation: asking it for candidates is a mistake, not a no-op.
    refused(
        EVAL,
        &[
            "replanner",
            "--episodes",
            "1",
            "--policy",
            "heuristic",
            "--candidates",
            "4",
        ],
        &["the --candidate… options apply to a trained policy, not to --policy heuristic"],
    );
}

#[test]
fn config_values_train_cannot_use() {
    let dir = scratch("config");
    for (toml, needles) in [
        (
            "[evaluation]\nepisodes = 0\n",
            &["config field `evaluation.episodes`: must be at least 1"][..],
        ),
        (
            "[evaluation]\nevery_steps = 0\n",
            &["config field `evaluation.every_steps`: must be at least 1"],
        ),
        (
            "[env]\nreplanner_episodes = \"flight\"\n",
            &["unknown variant `flight`"],
        ),
        (
            "tracker:[env]\ntracker_residual_bound = -0.1\n",
            &["`env.tracker_residual_bound`: -0.1 must be in [0, 1] radians"],
        ),
        (
            "tracker:[env]\ntracker_residual_base = \"pid\"\n",
            &[
                "`env.tracker_residual_base`: `pid`: expected one of [\"lqr\", \"lqr-attitude\", \"mpc\"]",
            ],
        ),
        (
            "[env.replanner_forest]\nrun_up = -1\n",
            &[
                "replanner config field `forest.run_up` has an invalid value -1: must be finite and non-negative",
            ],
        ),
        (
            "[env.replanner_forest]\nmin_chord = 30\n",
            &[
                "`forest.min_chord` has an invalid value 30: must be positive and shorter than the square's diagonal",
            ],
        ),
        (
            "[env.replanner_forest]\nrun_up = 5\n",
            &[
                "`forest.run_up` has an invalid value 5: must be at least the sensor range plus the largest obstacle radius",
            ],
        ),
        (
            "[env.replanner_forest]\nrun_out = 2\n",
            &[
                "`forest.run_out` has an invalid value 2: must be at least (degree + 1) / control_points_per_metre",
            ],
        ),
        (
            "[env.replanner_forest]\nrunup = 12\n",
            &["line 2, column 1", "unknown field `runup`"],
        ),
        (
            "[ppo]\nnum_minibatches = 0\n",
            &["PPO config field `num_minibatches`: must be at least 1"],
        ),
        (
            "[ppo]\nnum_envs = -1\n",
            &[
                "line 2, column 12",
                "invalid value: integer `-1`, expected usize",
            ],
        ),
        (
            "[ppo\nnum_envs = 4\n",
            &["line 1, column 5", "unclosed table"],
        ),
        // Each task reads its own `[env]` table: the tracker's keys are no replanner option.
        (
            "[env]\ntracker_residual_bound = 0.1\n",
            &["line 2, column 1", "unknown field `tracker_residual_bound`"],
        ),
        (
            "pendulum:[env]\nreplanner_episodes = \"repair\"\n",
            &["unknown field `replanner_episodes`"],
        ),
        // gSDE: a resampling interval of 0, and gSDE on discrete actions.
        (
            "pendulum:[ppo]\nsde_sample_freq = 0\n",
            &["PPO config field `sde_sample_freq`: 0"],
        ),
        (
            "cartpole:[ppo]\nuse_sde = true\n",
            &["PPO config field `use_sde`: gSDE needs a box action space"],
        ),
    ] {
        // "task:text" trains that task; a bare text trains the replanner.
        let (task, toml) = ["tracker", "pendulum", "cartpole"]
            .into_iter()
            .find_map(|task| Some((task, toml.strip_prefix(task)?.strip_prefix(':')?)))
            .unwrap_or(("replanner", toml));
        let file = dir.join("c.toml");
        std::fs::write(&file, toml).unwrap();
        let file = file.to_str().unwrap();
        let out = dir.join("run");
        let out = out.to_str().unwrap();
        refused(TRAIN, &[task, "--config", file, "--out", out], needles);
        assert!(
            !Path::new(out).join("checkpoints").exists(),
            "{toml}: trained anyway"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The `crazyflie` preset's world is checked like any other: a run-up shorter than its 2 m
/// sensor range plus the largest pipe, a run-out shorter than its (p + 1)/k, a square below the
/// shortest chord, and a density no forest can have are each refused with the field's name and
/// exit 2, before anything is trained or flown.
#[test]
fn crazyflie_config_values_are_refused() {
    let dir = scratch("crazyflie");
    for (toml, needles) in [
        (
            "[env.replanner_forest]\nrun_up = 1\n",
            &[
                "`forest.run_up` has an invalid value 1: must be at least the sensor range plus the largest obstacle radius",
            ][..],
        ),
        (
            "[env.replanner_forest]\nrun_out = 1\n",
            &[
                "`forest.run_out` has an invalid value 1: must be at least (degree + 1) / control_points_per_metre",
            ],
        ),
        (
            "[env.replanner_forest]\nside = 2\n",
            &[
                "`forest.min_chord` has an invalid value 3.2: must be positive and shorter than the square's diagonal",
            ],
        ),
    ] {
        let file = dir.join("c.toml");
        std::fs::write(&file, toml).unwrap();
        let out = dir.join("run");
        refused(
            TRAIN,
            &[
                "replanner",
                "--preset",
                "crazyflie",
                "--config",
                file.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            needles,
        );
        assert!(!out.join("checkpoints").exists(), "{toml}: trained anyway");
    }
    refused(
        EVAL,
        &[
            "replanner",
            "--preset",
            "crazyflie",
            "--density",
            "-0.5",
            "--episodes",
            "1",
        ],
        &["density"],
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A small trained pendulum checkpoint.
fn trained(dir: &Path) -> PathBuf {
    let config = dir.join("tiny.toml");
    std::fs::write(
        &config,
        "[ppo]\nnum_envs = 2\nnum_steps = 32\nnum_minibatches = 2\n[evaluation]\nepisodes = 1\n",
    )
    .unwrap();
    let out = dir.join("run");
    let status = Command::new(TRAIN)
        .args(["pendulum", "--steps", "64", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(status.status.success());
    out.join("checkpoints/last")
}

fn edit_json(dir: &Path, edit: impl FnOnce(&mut serde_json::Map<String, serde_json::Value>)) {
    let path = dir.join("policy.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    edit(v.as_object_mut().unwrap());
    std::fs::write(&path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

/// Rewrites the safetensors file with `edit(header, data)` applied.
fn edit_weights(dir: &Path, edit: impl FnOnce(&mut serde_json::Value, &mut Vec<u8>)) {
    let path = dir.join("policy.safetensors");
    let bytes = std::fs::read(&path).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let mut data = bytes[8 + n..].to_vec();
    edit(&mut header, &mut data);
    let text = serde_json::to_vec(&header).unwrap();
    let mut out = (text.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(&text);
    out.extend_from_slice(&data);
    std::fs::write(&path, out).unwrap();
}

#[test]
fn damaged_checkpoints_exit_2_naming_the_file() {
    let dir = scratch("checkpoints");
    let good = trained(&dir);
    let copy = |name: &str| {
        let to = dir.join(name);
        std::fs::create_dir_all(&to).unwrap();
        for f in [
            "policy.json",
            "policy.safetensors",
            "trainer.json",
            "optimizer.bpk",
        ] {
            std::fs::copy(good.join(f), to.join(f)).unwrap();
        }
        to
    };
    type Damage = Box<dyn Fn(&Path)>;
    let cases: Vec<(&str, Damage, &str)> = vec![
        (
            "no-json",
            Box::new(|d| std::fs::remove_file(d.join("policy.json")).unwrap()),
            "policy.json: No such file or directory",
        ),
        (
            "no-weights",
            Box::new(|d| std::fs::remove_file(d.join("policy.safetensors")).unwrap()),
            "policy.safetensors: No such file or directory",
        ),
        (
            "truncated",
            Box::new(|d| {
                let p = d.join("policy.safetensors");
                let b = std::fs::read(&p).unwrap();
                std::fs::write(&p, &b[..b.len() / 2]).unwrap();
            }),
            "policy.safetensors: not a valid safetensors file: incomplete metadata, file not fully covered",
        ),
        (
            "shape",
            Box::new(|d| {
                edit_weights(d, |h, _| {
                    let shape = h["actor.0.weight"]["shape"].as_array_mut().unwrap();
                    shape.reverse();
                })
            }),
            "policy.safetensors: tensor `actor.0.weight` has shape [64, 3], expected [3, 64]",
        ),
        (
            "nan",
            Box::new(|d| {
                edit_weights(d, |h, data| {
                    let at = h["critic.1.weight"]["data_offsets"][0].as_u64().unwrap() as usize;
                    data[at + 20..at + 24].copy_from_slice(&f32::NAN.to_le_bytes());
                })
            }),
            "policy.safetensors: tensor `critic.1.weight` element 5 is not finite",
        ),
        (
            "version",
            Box::new(|d| edit_json(d, |m| drop(m.insert("format_version".into(), 2.into())))),
            "policy.json: format_version 2 is not supported (this build reads 1)",
        ),
        (
            "missing-field",
            Box::new(|d| edit_json(d, |m| drop(m.remove("seed")))),
            "policy.json: invalid JSON: missing field `seed`",
        ),
        (
            "extra-field",
            Box::new(|d| edit_json(d, |m| drop(m.insert("colour".into(), "red".into())))),
            "policy.json: invalid JSON: unknown field `colour`",
        ),
        (
            // The lowest byte of the last weight: still a finite number, only the checksum sees it.
            "flipped-weight",
            Box::new(|d| {
                let p = d.join("policy.safetensors");
                let mut b = std::fs::read(&p).unwrap();
                let at = b.len() - 4;
                b[at] ^= 0x01;
                std::fs::write(&p, b).unwrap();
            }),
            "policy.safetensors: damaged: its checksum is",
        ),
        (
            // Another valid seed: only the checksum sees it.
            "edited-json",
            Box::new(|d| {
                let p = d.join("policy.json");
                let text = std::fs::read_to_string(&p).unwrap();
                std::fs::write(&p, text.replacen("\"seed\": ", "\"seed\": 1", 1)).unwrap();
            }),
            "policy.json: damaged: its checksum is",
        ),
    ];
    for (name, damage, needle) in &cases {
        let d = copy(name);
        damage(&d);
        let d = d.to_str().unwrap();
        refused(
            EVAL,
            &["pendulum", "--episodes", "1", "--checkpoint", d],
            &[needle, d],
        );
        refused(
            EVAL,
            &["act", "--checkpoint", d, "--obs", "1,2,3"],
            &[needle],
        );
        refused(
            TRAIN,
            &["pendulum", "--resume", d, "--steps", "128"],
            &[needle],
        );
    }
    let g = good.to_str().unwrap();
    let wrong_task = "policy.json: checkpoint is for task `pendulum`, expected `replanner`";
    refused(
        EVAL,
        &["replanner", "--episodes", "1", "--checkpoint", g],
        &[wrong_task],
    );
    refused(TRAIN, &["replanner", "--resume", g], &[wrong_task]);
    let d = copy("no-trainer");
    std::fs::remove_file(d.join("trainer.json")).unwrap();
    let d = d.to_str().unwrap();
    refused(
        TRAIN,
        &["pendulum", "--resume", d],
        &["trainer.json: No such file or directory"],
    );
    // The resume files check themselves: a flipped byte of the optimizer state, an edited
    // counter of the trainer state.
    let d = copy("flipped-optimizer");
    let p = d.join("optimizer.bpk");
    let mut b = std::fs::read(&p).unwrap();
    let at = b.len() - 4;
    b[at] ^= 0x01;
    std::fs::write(&p, b).unwrap();
    let d = d.to_str().unwrap();
    refused(
        TRAIN,
        &["pendulum", "--resume", d, "--steps", "1000000"],
        &["optimizer.bpk: checksum", "the file was changed or damaged"],
    );
    let d = copy("edited-trainer");
    let p = d.join("trainer.json");
    let text = std::fs::read_to_string(&p).unwrap();
    std::fs::write(&p, text.replacen("\"updates\": ", "\"updates\": 1", 1)).unwrap();
    let d = d.to_str().unwrap();
    refused(
        TRAIN,
        &["pendulum", "--resume", d, "--steps", "1000000"],
        &["trainer.json: checksum", "the file was changed or damaged"],
    );
    // Bad observations for `eval act`; negative numbers are observations, not flags.
    refused(
        EVAL,
        &["act", "--checkpoint", g, "--obs", "1,2"],
        &["--obs has 2 numbers, the checkpoint's task `pendulum` observes 3"],
    );
    refused(
        EVAL,
        &["act", "--checkpoint", g, "--obs", "1,nan,3"],
        &["observation element 1 is not finite"],
    );
    refused(
        EVAL,
        &["act", "--checkpoint", g, "--obs", "1,x,3"],
        &["invalid value 'x' for '--obs <OBS>': invalid float literal"],
    );
    refused(
        EVAL,
        &["pendulum", "--checkpoint", "/nonexistent/x"],
        &["checkpoint: /nonexistent/x/policy.json: No such file or directory"],
    );
    let out = Command::new(EVAL)
        .args(["act", "--checkpoint", g, "--obs", "-1,-2,-3"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
