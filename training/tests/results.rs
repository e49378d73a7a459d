//! `eval report`: the results document and the README block come from the evaluations it runs,
//! the recorded tables are included as they are, and bad input is refused before any work.

use knotfly_training::results::{README_BEGIN, README_END, replace_block};
use std::path::PathBuf;
use std::process::Command;

const EVAL: &str = env!("CARGO_BIN_EXE_eval");

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("knotfly-results-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("recorded")).unwrap();
    dir
}

#[test]
fn the_block_between_the_markers_is_replaced_and_nothing_else() {
    let text = format!("intro\n{README_BEGIN}\nold table\n{README_END}\nrest\n");
    let new = replace_block(&text, "new table\n").unwrap();
    assert_eq!(
        new,
        format!("intro\n{README_BEGIN}\nnew table\n{README_END}\nrest\n")
    );
    assert!(replace_block("no markers\n", "x").is_err());
    let reversed = format!("{README_END}\n{README_BEGIN}\n");
    assert!(replace_block(&reversed, "x").is_err());
}

#[test]
fn a_quick_report_writes_its_tables_the_recorded_ones_and_the_readme_block() {
    let dir = scratch("quick");
    let recorded = "## A recorded table\n\nRecorded at commit `abc1234` (2026-01-01): `cmd`\n\n| a |\n|---|\n| 42 |\n";
    std::fs::write(dir.join("recorded/a-table.md"), recorded).unwrap();
    let readme = dir.join("README.md");
    std::fs::write(
        &readme,
        format!("top\n{README_BEGIN}\nstale\n{README_END}\nbottom\n"),
    )
    .unwrap();
    let out = dir.join("results.md");
    let json = dir.join("json");
    let run = Command::new(EVAL)
        .args(["report", "--quick", "--episodes", "2"])
        .arg("--out")
        .arg(&out)
        .arg("--readme")
        .arg(&readme)
        .arg("--recorded")
        .arg(dir.join("recorded"))
        .arg("--json-dir")
        .arg(&json)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let doc = std::fs::read_to_string(&out).unwrap();
    for needle in [
        "# Results",
        "### `default` preset",
        "### `thesis` preset",
        "| 0.05 | 2000 |",
        "## Tracker",
        "| lqr-attitude |",
        "| mpc |",
        "| lqr-thesis |",
        "### `thesis` preset, seed 1",
        "### `default` preset, seed 2000",
        "| ppo (tracker-thesis) |",
        "| ppo (tracker-default) |",
        "### A recorded table",
        "| 42 |",
    ] {
        assert!(doc.contains(needle), "`{needle}` not in:\n{doc}");
    }
    // Each cell of the document is the JSON summary `eval replanner --json` writes.
    let shipped: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(json.join("replanner-default-0.1-s1-shipped.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(shipped["episodes"], 2);
    let rate = shipped["success_rate"].as_f64().unwrap();
    assert!(doc.contains(&format!(
        "| default | 0.1 | 1 | knot policy | {:.1} % |",
        100.0 * rate
    )));
    let new_readme = std::fs::read_to_string(&readme).unwrap();
    assert!(new_readme.starts_with(&format!("top\n{README_BEGIN}\n")));
    assert!(new_readme.ends_with(&format!("{README_END}\nbottom\n")));
    assert!(!new_readme.contains("stale"));
    assert!(new_readme.contains("| horizon decision | (none) |"));
    assert!(new_readme.contains("| knot policy | `--decision knot` |"));
    assert!(new_readme.contains("| `lqr-attitude` |"));
    // Each tracker preset's headline, with its shipped policy.
    assert!(new_readme.contains("Tracker, `default` preset"));
    assert!(new_readme.contains("| `ppo (tracker-default)` |"));
    assert!(new_readme.contains("| `ppo (tracker-thesis)` |"));
}

#[test]
fn bad_input_is_refused_with_exit_2_naming_the_file() {
    let dir = scratch("bad");
    let no_markers = dir.join("README.md");
    std::fs::write(&no_markers, "no block here\n").unwrap();
    let cases: [(Vec<String>, &str); 2] = [
        (
            vec![
                "--recorded".into(),
                dir.join("missing").display().to_string(),
            ],
            "missing",
        ),
        (
            vec!["--readme".into(), no_markers.display().to_string()],
            "results:begin",
        ),
    ];
    for (args, needle) in cases {
        let run = Command::new(EVAL)
            .args(["report", "--quick", "--out"])
            .arg(dir.join("results.md"))
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
        assert!(
            !dir.join("results.md").exists(),
            "nothing is written on bad input"
        );
    }
}
