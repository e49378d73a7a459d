//! The embedding examples (`examples/embed.rs`, `examples/autopilot.rs`) run: `cargo test`
//! builds the examples, and these tests run the built binaries and check what they printed.

use std::path::PathBuf;
use std::process::Command;

/// `target/<profile>/examples/<name>`, beside this test's `target/<profile>/deps/` binary.
fn example_binary(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test binary's path");
    let profile_dir = exe
        .parent()
        .and_then(|deps| deps.parent())
        .expect("the test binary lives in target/<profile>/deps");
    profile_dir
        .join("examples")
        .join(format!("{name}{}", std::env::consts::EXE_SUFFIX))
}

#[test]
fn the_embedding_example_runs() {
    let stdout = run_example("embed", &[]);
    assert!(
        stdout.contains("replanner (default (replanner-default))"),
        "{stdout}"
    );
    assert!(stdout.contains("knot inserted at u ="), "{stdout}");
    assert_eq!(stdout.matches("tracker (ppo)").count(), 3, "{stdout}");
}

/// Runs example `name` with `args`; asserts that it succeeded, and returns what it printed.
fn run_example(name: &str, args: &[&str]) -> String {
    let binary = example_binary(name);
    assert!(
        binary.is_file(),
        "{} is missing: run through `cargo test`, which builds the examples",
        binary.display()
    );
    let out = Command::new(&binary)
        .args(args)
        .output()
        .expect("run the example");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

#[test]
fn the_autopilot_example_crosses_a_room() {
    let stdout = run_example("autopilot", &[]);
    assert!(
        stdout.contains("crossed the room: 7 pipes sensed, 3 replans"),
        "{stdout}"
    );
    // A room it cannot cross ends with the replanner's reason and a failure exit.
    let binary = example_binary("autopilot");
    let out = Command::new(&binary)
        .arg("7")
        .output()
        .expect("run the example");
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("NoFeasibleRelocation"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
