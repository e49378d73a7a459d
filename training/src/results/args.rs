//! `eval report`'s arguments (docs/cli.md).

use std::path::PathBuf;

/// `eval report` options.
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// A few episodes per evaluation (proves the command works; the numbers mean little).
    #[arg(long)]
    pub quick: bool,
    /// Episodes per evaluation (default: 500, or 4 with --quick).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=crate::values::MAX_EPISODES))]
    pub episodes: Option<u64>,
    /// Where the results document goes (default: docs/results.md, or
    /// target/results-quick/results.md with --quick).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The README whose results block (between `<!-- results:begin -->` and
    /// `<!-- results:end -->`) is regenerated; not touched with --quick unless given.
    #[arg(long)]
    pub readme: Option<PathBuf>,
    /// The folder of recorded tables (one Markdown file each) included as they are.
    #[arg(long, default_value = "docs/recorded")]
    pub recorded: PathBuf,
    /// Also write every evaluation's JSON summary (as `eval --json` writes it) into this folder.
    #[arg(long)]
    pub json_dir: Option<PathBuf>,
    /// Re-run recorded tables that need training, and rewrite their files: a comma list of
    /// `pendulum-training` and `cartpole-training` (about 20 s each on 2 cores).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub rerun: Vec<crate::results::Rerun>,
}
