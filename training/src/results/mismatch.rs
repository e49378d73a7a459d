//! The recorded table of the tracker under plant mismatch (docs/tracker.md, "Plant mismatch"):
//! `eval report --rerun tracker-mismatch` flies the MPC alone, the shipped direct tracker and
//! the shipped `default` tracker (the residual policy on the MPC) on the first trajectories of seed 1 under every
//! [`MismatchCase`], and writes their RMS errors and lost trajectories
//! (docs/recorded/tracker-mismatch.md).

use super::tables::markdown;
use super::{Provenance, ResultsError};
use crate::output::write_file;
use crate::tracker::eval::TrackerControllerKind;
use crate::tracker::report::TrackerSummary;
use crate::tracker::{compare, controllers, shipped_policy, world};
use knotfly_envs::tracker::{MismatchCase, TrackerConfig, TrackerPreset};
use std::fmt::Write as _;
use std::path::Path;

/// The run seed of every evaluation.
const SEED: u64 = 1;

/// Flies every case and writes the table to `recorded`.
pub fn record(provenance: &Provenance, recorded: &Path, episodes: u64) -> Result<(), ResultsError> {
    let preset = TrackerPreset::Default;
    let nominal = world(preset, None, None)?;
    let mut rows = Vec::new();
    for case in MismatchCase::ALL {
        let flown = TrackerConfig {
            plant: case.mismatch(),
            ..nominal.clone()
        };
        let started = std::time::Instant::now();
        let shipped = shipped_policy(preset)?;
        let kinds = [TrackerControllerKind::Mpc, TrackerControllerKind::Direct];
        let controllers = controllers(&flown, &kinds, Some(shipped))?;
        let comparison = compare(&flown, &controllers, episodes, SEED, None)?;
        println!(
            "  tracker mismatch {case:<16} {:.0} s",
            started.elapsed().as_secs_f64()
        );
        rows.push((case, comparison.summaries));
    }
    write_file(
        &recorded.join("tracker-mismatch.md"),
        &document(provenance, episodes, &rows),
    )?;
    Ok(())
}

/// RMS x / y in cm, RMS vx / vy in m/s, and the trajectories lost.
fn cells(s: &TrackerSummary) -> [String; 3] {
    [
        format!("{:.2} / {:.2}", s.rms.x_cm, s.rms.y_cm),
        format!("{:.3} / {:.3}", s.rms.vx_mps, s.rms.vy_mps),
        s.terminated.to_string(),
    ]
}

fn document(
    provenance: &Provenance,
    episodes: u64,
    rows: &[(MismatchCase, Vec<TrackerSummary>)],
) -> String {
    let names: Vec<String> = rows
        .first()
        .map(|(_, s)| s.iter().map(|s| s.controller.clone()).collect())
        .unwrap_or_default();
    let mut headers = vec!["plant".to_string()];
    for name in &names {
        headers.extend([
            format!("{name}: RMS x / y [cm]"),
            format!("{name}: RMS vx / vy [m/s]"),
            format!("{name}: lost"),
        ]);
    }
    let headers: Vec<&str> = headers.iter().map(String::as_str).collect();
    let table_rows: Vec<Vec<String>> = rows
        .iter()
        .map(|(case, summaries)| {
            let mut row = vec![case.name().to_string()];
            for s in summaries {
                row.extend(cells(s));
            }
            row
        })
        .collect();
    let mut doc = String::new();
    let _ = write!(
        doc,
        "## Tracker: plant mismatch\n\n\
         Recorded at commit `{}` ({}), {}-core machine: `cargo run --release --bin eval -- report --rerun tracker-mismatch` \
         (each row as `cargo run --release --bin eval -- tracker --controller mpc,direct --episodes {episodes} --seed {SEED} --mismatch <plant>`, \
         and the same without `--controller` for the shipped tracker).\n\n\
         The `default` preset's first {episodes} trajectories of seed {SEED}, flown by the MPC alone, by the shipped direct tracker \
         (`direct`: the network alone, no MPC in flight) and by the shipped tracker (a residual policy on the MPC), on a vehicle that differs from the nominal one every controller and the firmware assume: \
         mass ×0.85 / ×1.15, drag ×0.5 / ×2, maximum thrust ×0.9 / ×1.1, a command latency of 1 / 2 agent steps (10 ms each), a \
         first-order motor lag of 20 / 50 ms, and observation noise of 5 mm and 2 cm/s per axis (docs/tracker.md, \"Plant \
         mismatch\"). \"lost\" counts the trajectories that left the box or lost attitude.\n\n{}",
        provenance.commit,
        provenance.date,
        provenance.cores,
        markdown(&headers, &table_rows)
    );
    doc
}
