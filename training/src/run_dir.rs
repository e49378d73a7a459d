//! One run owns its directory (docs/cli.md, `train`): a run holds an exclusive lock on
//! `<out>/run.lock` (the operating system's file lock, which ends with the process, so a lock
//! left by a process that is gone is free), with its process id written in for the message a
//! second run gets. A directory that already holds a run is refused unless the run resumes it
//! or asks to overwrite it; overwriting moves the old run aside, never deletes it.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// The lock file in a run directory.
pub const LOCK_FILE: &str = "run.lock";

/// What a new run does with a directory that already holds one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Existing {
    /// Refuse it.
    Refuse,
    /// Continue it (`--resume`).
    Resume,
    /// Move it aside to `<out>.previous-<n>` and start afresh (`--overwrite`).
    MoveAside,
}

/// Why a run may not use a directory.
#[derive(Debug, thiserror::Error)]
pub enum RunDirError {
    #[error("--out {}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("--out {}: it exists and is not a directory", path.display())]
    NotADirectory { path: PathBuf },
    #[error("--out {}: in use by another run (process {owner}); wait for it, or choose another --out", path.display())]
    InUse { path: PathBuf, owner: String },
    #[error(
        "--out {}: it already holds a run ({found}); --resume DIR/checkpoints/last continues it, --overwrite moves it aside",
        path.display()
    )]
    HoldsARun { path: PathBuf, found: &'static str },
}

/// A run directory, locked for as long as this value lives.
#[derive(Debug)]
pub struct RunDirectory {
    path: PathBuf,
    _lock: File,
    /// Where an overwritten run was moved.
    pub moved_aside: Option<PathBuf>,
    /// The process id left in the lock file by a run that died without ending (its lock ended
    /// with it), when this claim took the lock over.
    pub stale_owner: Option<String>,
}

impl RunDirectory {
    /// Creates `path` if needed, takes its lock, and applies `existing` to a run found in it.
    pub fn claim(path: &Path, existing: Existing) -> Result<Self, RunDirError> {
        let io = |source| RunDirError::Io {
            path: path.to_path_buf(),
            source,
        };
        if path.exists() && !path.is_dir() {
            return Err(RunDirError::NotADirectory {
                path: path.to_path_buf(),
            });
        }
        let found = previous_run(path);
        let moved_aside = match (found, existing) {
            (Some(found), Existing::Refuse) => {
                // Refused before anything is touched; a run in progress says so instead.
                if let Some(owner) = lock_owner_if_held(path) {
                    return Err(RunDirError::InUse {
                        path: path.to_path_buf(),
                        owner,
                    });
                }
                return Err(RunDirError::HoldsARun {
                    path: path.to_path_buf(),
                    found,
                });
            }
            (Some(_), Existing::MoveAside) => {
                if let Some(owner) = lock_owner_if_held(path) {
                    return Err(RunDirError::InUse {
                        path: path.to_path_buf(),
                        owner,
                    });
                }
                let aside = aside_name(path);
                std::fs::rename(path, &aside).map_err(io)?;
                Some(aside)
            }
            _ => None,
        };
        std::fs::create_dir_all(path).map_err(io)?;
        let mut lock = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path.join(LOCK_FILE))
            .map_err(io)?;
        let mut previous = String::new();
        let _ = lock.read_to_string(&mut previous);
        match lock.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(RunDirError::InUse {
                    path: path.to_path_buf(),
                    owner: previous.trim().to_string(),
                });
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io(e)),
        }
        let stale_owner = Some(previous.trim().to_string()).filter(|p| !p.is_empty());
        lock.set_len(0).map_err(io)?;
        lock.rewind().map_err(io)?;
        write!(lock, "{}", std::process::id()).map_err(io)?;
        lock.flush().map_err(io)?;
        Ok(Self {
            path: path.to_path_buf(),
            _lock: lock,
            moved_aside,
            stale_owner,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for RunDirectory {
    /// A run that ends leaves an empty lock file: a process id found in one at the next claim
    /// is that of a run that died ([`RunDirectory::stale_owner`]).
    fn drop(&mut self) {
        let _ = self._lock.set_len(0);
    }
}

/// What shows that `path` holds a run: its checkpoints or its evaluation log.
fn previous_run(path: &Path) -> Option<&'static str> {
    [
        ("checkpoints", "checkpoints/"),
        ("evaluations.csv", "evaluations.csv"),
    ]
    .into_iter()
    .find(|(name, _)| path.join(name).exists())
    .map(|(_, found)| found)
}

/// The process id in `path`'s lock file when another process holds the lock.
fn lock_owner_if_held(path: &Path) -> Option<String> {
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .open(path.join(LOCK_FILE))
        .ok()?;
    match file.try_lock() {
        Ok(()) => None,
        Err(_) => {
            let mut owner = String::new();
            let _ = file.read_to_string(&mut owner);
            Some(owner.trim().to_string())
        }
    }
}

/// `<path>.previous-<n>` for the first n not taken.
fn aside_name(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "run".to_string());
    (1..)
        .map(|n| path.with_file_name(format!("{name}.previous-{n}")))
        .find(|p| !p.exists())
        .unwrap_or_else(|| path.with_file_name(format!("{name}.previous")))
}
