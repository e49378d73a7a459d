//! What the recorded replanner tables share: the one-thread pool they fly in and where their
//! pictures go.

use super::ResultsError;
use std::path::{Path, PathBuf};

/// Runs `work` in a one-thread pool, so that each replan's latency a recorded table gives is one
/// core's; a pool that cannot be built is the table's error.
pub(super) fn on_one_thread<T: Send>(
    table: &'static str,
    work: impl FnOnce() -> Result<T, ResultsError> + Send,
) -> Result<T, ResultsError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .map_err(|e| ResultsError::Rerun {
            table,
            message: e.to_string(),
        })?;
    pool.install(work)
}

/// Where a recorded table's picture `name` goes: the folder `img` beside the recorded folder
/// (docs/img/), made if missing.
pub(super) fn image_beside(recorded: &Path, name: &str) -> Result<PathBuf, ResultsError> {
    let folder = recorded.parent().unwrap_or(Path::new(".")).join("img");
    std::fs::create_dir_all(&folder).map_err(|source| crate::output::OutputError::Write {
        path: folder.display().to_string(),
        source,
    })?;
    Ok(folder.join(name))
}
