//! What every `eval` writes besides its table: report files (JSON summaries, traces) and the
//! errors of writing or drawing them, each naming the file.

use serde::Serialize;
use std::path::Path;

/// A report file that could not be written or drawn.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("cannot write {path}: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
    #[error("cannot draw {path}: {message}")]
    Plot { path: String, message: String },
}

/// Writes `contents` to `path`.
pub fn write_file(path: &Path, contents: &str) -> Result<(), OutputError> {
    std::fs::write(path, contents).map_err(|source| OutputError::Write {
        path: path.display().to_string(),
        source,
    })
}

/// The error of a failed plot of `path`.
pub fn plot_error(path: &Path, error: impl std::fmt::Display) -> OutputError {
    OutputError::Plot {
        path: path.display().to_string(),
        message: error.to_string(),
    }
}

/// Writes `summary` to `path` as pretty JSON, with a final newline.
pub fn write_json(path: &Path, summary: &impl Serialize) -> Result<(), OutputError> {
    let text = serde_json::to_string_pretty(summary).unwrap_or_default();
    write_file(path, &(text + "\n"))
}

/// Prints `table` and the wall time since `started`, and writes `summary` to `json` if asked.
pub fn print_report(
    table: &str,
    started: std::time::Instant,
    json: Option<&Path>,
    summary: &impl Serialize,
) -> Result<(), OutputError> {
    print!("{table}");
    let seconds = started.elapsed().as_secs_f64();
    println!("  {:<32} {seconds:.1} s", "wall time");
    match json {
        Some(path) => write_json(path, summary),
        None => Ok(()),
    }
}
