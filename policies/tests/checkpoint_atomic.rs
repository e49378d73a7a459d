//! Crash safety of [`write_dir_atomically`] (docs/checkpoint-format.md, "Writing and loading"): while a checkpoint
//! directory is being replaced, it exists and holds both files at every instant (a process
//! killed at any moment leaves a loadable checkpoint), and temporaries a killed writer left
//! behind neither break the next save nor survive it. The SIGKILL test of the `train` binary is
//! `training/tests/crash_safety.rs`.

mod common;

use knotfly_policies::Checkpoint;
use knotfly_policies::checkpoint::{META_FILE, WEIGHTS_FILE, write_dir_atomically};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "knotfly-checkpoint-atomic-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn checkpoint(seed: u64) -> Checkpoint {
    let mut checkpoint = common::patterned_checkpoint("pendulum", 3, 1, 0.5, 0.1 * seed as f32);
    (checkpoint.meta.steps, checkpoint.meta.seed) = (seed, seed);
    checkpoint
}

fn entries(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn the_directory_is_never_missing_while_it_is_replaced() {
    let root = scratch("never-missing");
    let dir = root.join("last");
    checkpoint(0).save(&dir).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let (looks, misses) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
    let reader = {
        let (dir, stop) = (dir.clone(), stop.clone());
        let (looks, misses) = (looks.clone(), misses.clone());
        std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                let complete = dir.join(META_FILE).is_file() && dir.join(WEIGHTS_FILE).is_file();
                looks.fetch_add(1, Ordering::Relaxed);
                if !complete {
                    misses.fetch_add(1, Ordering::Relaxed);
                }
            }
        })
    };
    let saves = 300;
    for k in 1..=saves {
        checkpoint(k % 3).save(&dir).unwrap();
    }
    stop.store(true, Ordering::Relaxed);
    reader.join().unwrap();
    assert!(
        looks.load(Ordering::Relaxed) > saves,
        "the reader barely ran"
    );
    assert_eq!(
        misses.load(Ordering::Relaxed),
        0,
        "{} of {} looks found the checkpoint incomplete or missing",
        misses.load(Ordering::Relaxed),
        looks.load(Ordering::Relaxed)
    );
    let loaded = Checkpoint::load(&dir).unwrap();
    assert_eq!(loaded.meta.steps, saves % 3);
    assert_eq!(entries(&root), vec!["last".to_string()]);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn leftovers_of_a_killed_writer_do_not_break_the_next_save() {
    let root = scratch("leftovers");
    let dir = root.join("last");
    checkpoint(1).save(&dir).unwrap();
    // What a writer killed mid-save leaves: a half-written temporary (truncated weights, no
    // JSON), an old copy moved aside, and a temporary holding a complete older checkpoint.
    let half = root.join(".last.tmp-4242-1");
    std::fs::create_dir(&half).unwrap();
    std::fs::write(half.join(WEIGHTS_FILE), b"\x08\0\0\0").unwrap();
    let aside = root.join(".last.old-4242-2");
    checkpoint(2).save(&aside).unwrap();
    let older = root.join(".last.tmp-4243-3");
    checkpoint(3).save(&older).unwrap();
    // Same-named files of other checkpoints are not touched.
    let best = root.join("best");
    checkpoint(4).save(&best).unwrap();
    write_dir_atomically(&root.join("unrelated"), &[("x", b"1")]).unwrap();

    checkpoint(5).save(&dir).unwrap();
    assert_eq!(Checkpoint::load(&dir).unwrap().meta.steps, 5);
    assert_eq!(Checkpoint::load(&best).unwrap().meta.steps, 4);
    assert_eq!(entries(&root), ["best", "last", "unrelated"]);
    let _ = std::fs::remove_dir_all(&root);
}
