//! The recorded table of the planners side by side (docs/replanner.md, "Horizon optimizer" and
//! "Whole-forest ceiling"): `eval report --rerun replanner-planners` flies the push-away, the
//! smooth push, the shipped policy, both oracles, `horizon` and `ceiling` on the four `default`
//! worlds and the `thesis` preset at ρ 0.1, in a one-thread pool so that each replan's latency
//! is one core's, and writes success, failures, forest metres per failure and the replan
//! latencies (docs/recorded/replanner-planners.md), with the picture of one crossing the margin
//! oracle fails and `horizon` flies (docs/img/replanner-horizon-vs-margin-oracle.svg).

use super::shared::{image_beside, on_one_thread};
use super::tables::{OUTCOME_HEADERS, markdown, outcome_cells};
use super::{Provenance, ResultsError};
use crate::output::write_file;
use crate::replanner::args::ReplannerPolicy;
use crate::replanner::eval::EvaluatedFlight;
use crate::replanner::plot::plot_flights;
use crate::replanner::report::ReplannerSummary;
use crate::replanner::{Relocation, ReplannerEvalError, fly_forests, world};
use knotfly_envs::replanner::{Outcome, ReplannerPreset};
use knotfly_policies::SearchSettings;
use std::fmt::Write as _;
use std::path::Path;

/// The worlds: (preset, ρ, seed).
const WORLDS: [(ReplannerPreset, f64, u64); 5] = [
    (ReplannerPreset::Default, 0.1, 1),
    (ReplannerPreset::Default, 0.1, 2000),
    (ReplannerPreset::Default, 0.05, 1),
    (ReplannerPreset::Default, 0.05, 2000),
    (ReplannerPreset::Thesis, 0.1, 1),
];

/// The relocators, by table name; `None`: the shipped policy with its default search.
const RELOCATORS: [(&str, Option<ReplannerPolicy>); 7] = [
    ("push-away", Some(ReplannerPolicy::Heuristic)),
    ("smooth push", Some(ReplannerPolicy::SmoothHeuristic)),
    ("shipped policy", None),
    ("oracle", Some(ReplannerPolicy::Oracle)),
    ("margin oracle", Some(ReplannerPolicy::MarginOracle)),
    ("horizon", Some(ReplannerPolicy::Horizon)),
    ("ceiling", Some(ReplannerPolicy::Ceiling)),
];

/// One evaluation, and the wall time it took.
struct Cell {
    preset: ReplannerPreset,
    density: f64,
    seed: u64,
    who: &'static str,
    summary: ReplannerSummary,
    seconds: f64,
    /// The longest a crossing spent replanning (the sum of its replans' latencies), seconds.
    longest_crossing_s: f64,
}

/// Runs every evaluation and writes the table to `recorded` and the picture to `recorded/../img`.
pub fn record(provenance: &Provenance, recorded: &Path, episodes: u64) -> Result<(), ResultsError> {
    let error = |message: String| ResultsError::Rerun {
        table: "replanner-planners",
        message,
    };
    let (cells, pair) = on_one_thread("replanner-planners", || evaluate(episodes))?;
    let image = image_beside(recorded, "replanner-horizon-vs-margin-oracle.svg")?;
    let pictured = match &pair {
        Some((horizon, margin)) => {
            let cfg =
                world(ReplannerPreset::Default, Some(0.1)).map_err(ReplannerEvalError::from)?;
            plot_flights(
                &cfg,
                horizon,
                "horizon",
                Some(("margin oracle", &margin.report)),
                &[],
                None,
                &image,
            )
            .map_err(|e| error(format!("{}: {e}", image.display())))?;
            Some(horizon.episode)
        }
        None => None,
    };
    let text = document(provenance, episodes, &cells, pictured);
    write_file(&recorded.join("replanner-planners.md"), &text)?;
    Ok(())
}

/// Every cell, and the first crossing of `default` at ρ 0.1, seed 1 that the margin oracle fails
/// and `horizon` flies (horizon's flight, the margin oracle's).
#[allow(clippy::type_complexity)]
fn evaluate(
    episodes: u64,
) -> Result<(Vec<Cell>, Option<(EvaluatedFlight, EvaluatedFlight)>), ResultsError> {
    let mut cells = Vec::new();
    let mut flights_of = Vec::new();
    for (preset, density, seed) in WORLDS {
        let cfg = world(preset, Some(density)).map_err(ReplannerEvalError::from)?;
        for (who, policy) in RELOCATORS {
            let relocation = match policy {
                Some(p) => Relocation::Baseline(p),
                None => Relocation::shipped(preset, SearchSettings::default())?,
            };
            let started = std::time::Instant::now();
            let (flights, summary) = fly_forests(&cfg, &relocation, episodes, seed)?;
            let seconds = started.elapsed().as_secs_f64();
            let longest_crossing_s = flights
                .iter()
                .map(|f| f.report.replans.iter().map(|r| r.latency_us).sum::<f64>() * 1e-6)
                .fold(0.0, f64::max);
            println!(
                "  planners {:<7} ρ {density:<4} seed {seed:<4} {who:<14} {:.1} % in {seconds:.0} s",
                preset.name(),
                100.0 * summary.success_rate
            );
            if (preset, density, seed) == WORLDS[0] && matches!(who, "horizon" | "margin oracle") {
                flights_of.push(flights);
            }
            cells.push(Cell {
                preset,
                density,
                seed,
                who,
                summary,
                seconds,
                longest_crossing_s,
            });
        }
    }
    let pair = match flights_of.as_slice() {
        [margin, horizon] => margin
            .iter()
            .zip(horizon)
            .find(|(m, h)| {
                m.report.outcome != Outcome::Success && h.report.outcome == Outcome::Success
            })
            .map(|(m, h)| (h.clone(), m.clone())),
        _ => None,
    };
    Ok((cells, pair))
}

fn document(
    provenance: &Provenance,
    episodes: u64,
    cells: &[Cell],
    pictured: Option<u64>,
) -> String {
    let headers = [
        &["preset", "ρ", "seed", "relocator"][..],
        &OUTCOME_HEADERS,
        &[
            "replan latency p50 / p99 [µs]",
            "evaluation wall time [s]",
            "longest crossing's replanning [s]",
        ],
    ]
    .concat();
    let rows: Vec<Vec<String>> = cells
        .iter()
        .map(|c| {
            let s = &c.summary;
            let mut row = vec![
                c.preset.name().to_string(),
                c.density.to_string(),
                c.seed.to_string(),
                c.who.to_string(),
            ];
            row.extend(outcome_cells(s));
            row.extend([
                format!("{:.0} / {:.0}", s.latency_us.p50, s.latency_us.p99),
                format!("{:.1}", c.seconds),
                format!("{:.3}", c.longest_crossing_s),
            ]);
            row
        })
        .collect();
    let mut doc = String::new();
    let _ = write!(
        doc,
        "## Replanner: the planners side by side\n\n\
         Recorded at commit `{}` ({}), {}-core machine, one thread: `cargo run --release --bin eval -- report --rerun replanner-planners` \
         (each cell as `cargo run --release --bin eval -- replanner --preset <preset> --density <ρ> --seed <seed> --episodes {episodes} --policy <relocator>` \
         with `RAYON_NUM_THREADS=1`; no `--policy` for the shipped policy).\n\n\
         The knot decision's relocators (push-away, smooth push, the shipped policy with its default search, the reward and margin oracles) \
         beside the plan-level planners: `horizon` optimises every control point of the sensed horizon, `ceiling` plans the whole \
         crossing knowing every obstacle from the start (docs/replanner.md). A replan's latency runs from the conflict's detection to the \
         checked new plan; the ceiling plans once per crossing, so its latency is its planning time per crossing. Latencies move with the \
         machine's load: compare them within this table.\n\n{}",
        provenance.commit,
        provenance.date,
        provenance.cores,
        markdown(&headers, &rows)
    );
    if let Some(episode) = pictured {
        let _ = write!(
            doc,
            "\n![Crossing {episode} of `default`, ρ 0.1, seed 1: the margin oracle stops, `horizon` flies](../img/replanner-horizon-vs-margin-oracle.svg)\n\n\
             Crossing {episode} of `default` at ρ 0.1, seed 1, the first that the margin oracle fails and `horizon` flies: both flown plans \
             (`eval replanner --policy horizon --episodes {} --plot FILE --plot-episode {episode}` draws horizon's alone).\n",
            episode + 1
        );
    }
    doc
}
