//! The embedding example (`examples/embed.rs`) runs: `cargo test` builds the examples, and this
//! test runs the built binary and checks what it printed.

use std::path::PathBuf;
use std::process::Command;

/// `target/<profile>/examples/embed`, beside this test's `target/<profile>/deps/` binary.
fn example_binary() -> PathBuf {
    let exe = std::env::current_exe().expect("the test binary's path");
    let profile_dir = exe
        .parent()
        .and_then(|deps| deps.parent())
        .expect("the test binary lives in target/<profile>/deps");
    profile_dir
        .join("examples")
        .join(format!("embed{}", std::env::consts::EXE_SUFFIX))
}

#[test]
fn the_embedding_example_runs() {
    let binary = example_binary();
    assert!(
        binary.is_file(),
        "{} is missing: run through `cargo test`, which builds the examples",
        binary.display()
    );
    let out = Command::new(&binary).output().expect("run the example");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("replanner (default (replanner-default))"),
        "{stdout}"
    );
    assert!(stdout.contains("knot inserted at u ="), "{stdout}");
    assert_eq!(stdout.matches("tracker (ppo)").count(), 3, "{stdout}");
}
