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
        }
    }

    /// One number to minimise when tuning: the RMS position error √(x² + y²) in cm.
    pub fn position_cm(&self) -> f64 {
        self.rms.x_cm.hypot(self.rms.y_cm)
    }
}

/// Formats one cell of the table.
type Cell = fn(&TrackerSummary) -> String;

/// Thesis Table 4.3's layout: one row per error, one column per controller.
pub fn table(summaries: &[TrackerSummary]) -> String {
    let mut out = String::new();
    if let Some(first) = summaries.first() {
        let _ = writeln!(
            out,
            "tracker: RMS errors over {} random trajectories (seed {})",
            first.episodes, first.seed
        );
    }
    let _ = write!(out, "  {:<18}", "RMS value");
    for s in summaries {
        let _ = write!(out, " {:>12}", s.controller);
    }
    out.push('\n');
    let rows: [(&str, Cell); 5] = [
        ("|Px - x| [cm]", |s| format!("{:.2}", s.rms.x_cm)),
        ("|Py - y| [cm]", |s| format!("{:.2}", s.rms.y_cm)),
        ("|dPx - vx| [m/s]", |s| format!("{:.3}", s.rms.vx_mps)),
        ("|dPy - vy| [m/s]", |s| format!("{:.3}", s.rms.vy_mps)),
        ("terminated", |s| s.terminated.to_string()),
    ];
    for (label, cell) in rows {
        let _ = write!(out, "  {label:<18}");
        for s in summaries {
            let _ = write!(out, " {:>12}", cell(s));
        }
        out.push('\n');
    }
    out
}
