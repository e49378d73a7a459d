//! What `eval tracker` reports: thesis Table 4.3's RMS errors, as a table and as the JSON
//! summary object. RMS values are over all agent steps (after each step) of all episodes,
//! terminated ones included up to their last step.

use super::eval::EpisodeResult;
use knotfly_envs::tracker::TrackerPreset;
use serde::Serialize;
use std::fmt::Write as _;

/// RMS errors of Table 4.3.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Rms {
    pub x_cm: f64,
    pub y_cm: f64,
    pub vx_mps: f64,
    pub vy_mps: f64,
}

/// The tracker summary object (docs/cli.md, "JSON summaries").
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrackerSummary {
    pub task: &'static str,
    pub controller: String,
    /// The tracker preset flown (`thesis`, `default`).
    pub preset: &'static str,
    pub episodes: u64,
    pub seed: u64,
    pub rms: Rms,
    /// Episodes that left the box (or lost attitude).
    pub terminated: u64,
    /// The plant mismatch flown (docs/tracker.md, "Plant mismatch"); absent for the nominal
    /// plant.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mismatch: Option<&'static str>,
}

impl TrackerSummary {
    pub fn new(
        controller: &str,
        preset: TrackerPreset,
        seed: u64,
        results: &[EpisodeResult],
    ) -> Self {
        let mut sums = [0.0; 4];
        let mut steps = 0u64;
        for r in results {
            for (s, v) in sums.iter_mut().zip(r.sum_squares) {
                *s += v;
            }
            steps += r.steps;
        }
        let rms = sums.map(|s| (s / steps.max(1) as f64).sqrt());
        Self {
            task: "tracker",
            controller: controller.to_string(),
            preset: preset.name(),
            episodes: results.len() as u64,
            seed,
            rms: Rms {
                x_cm: rms[0] * 100.0,
                y_cm: rms[1] * 100.0,
                vx_mps: rms[2],
                vy_mps: rms[3],
            },
            terminated: results.iter().filter(|r| r.terminated).count() as u64,
            mismatch: None,
        }
    }

    /// One number to minimise when tuning: the RMS position error √(x² + y²) in cm.
    pub fn position_cm(&self) -> f64 {
        self.rms.x_cm.hypot(self.rms.y_cm)
    }
}

/// The row labels of thesis Table 4.3's layout, in order.
pub const ROWS: [&str; 5] = [
    "|Px - x| [cm]",
    "|Py - y| [cm]",
    "|dPx - vx| [m/s]",
    "|dPy - vy| [m/s]",
    "terminated",
];

/// One column of the table: its name and its cells, one per row of [`ROWS`].
pub type Column = (String, [String; 5]);

/// A summary's cells, one per row of [`ROWS`].
pub fn cells(s: &TrackerSummary) -> [String; 5] {
    [
        format!("{:.2}", s.rms.x_cm),
        format!("{:.2}", s.rms.y_cm),
        format!("{:.3}", s.rms.vx_mps),
        format!("{:.3}", s.rms.vy_mps),
        s.terminated.to_string(),
    ]
}

/// Thesis Table 4.3's layout: one row per error, one column per controller.
pub fn table(summaries: &[TrackerSummary]) -> String {
    let title = summaries.first().map(|first| {
        format!(
            "tracker: RMS errors over {} random trajectories (seed {})",
            first.episodes, first.seed
        )
    });
    let columns: Vec<Column> = summaries
        .iter()
        .map(|s| (s.controller.clone(), cells(s)))
        .collect();
    layout(title.as_deref(), &columns)
}

/// The table of `columns` under `title` (none when absent), in Table 4.3's layout.
pub fn layout(title: Option<&str>, columns: &[Column]) -> String {
    let mut out = String::new();
    if let Some(title) = title {
        let _ = writeln!(out, "{title}");
    }
    let _ = write!(out, "  {:<18}", "RMS value");
    for (name, _) in columns {
        let _ = write!(out, " {name:>12}");
    }
    out.push('\n');
    for (row, label) in ROWS.iter().enumerate() {
        let _ = write!(out, "  {label:<18}");
        for (_, cells) in columns {
            let _ = write!(out, " {:>12}", cells[row]);
        }
        out.push('\n');
    }
    out
}
