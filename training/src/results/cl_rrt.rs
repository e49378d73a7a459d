//! The recorded table of CL-RRT*, the thesis's comparison (docs/replanner.md, "CL-RRT*"):
//! `eval report --rerun replanner-cl-rrt` flies `--policy cl-rrt` with its first feasible
//! trajectory on the four `default` worlds and the `thesis` preset at ρ 0.1, and with rewiring to
//! 1,000 samples, in a one-thread pool so that each replan's latency is one
//! core's; it writes success, failures, latencies and the samples and time to the first feasible
//! trajectory beside the thesis's (docs/recorded/replanner-cl-rrt.md), with the picture of one
//! crossing: the trees, the first feasible trajectories and the flown plan
//! (docs/img/replanner-cl-rrt.svg).

use super::shared::{image_beside, on_one_thread};
use super::tables::{OUTCOME_HEADERS, markdown, outcome_cells};
use super::{Provenance, ResultsError};
use crate::output::write_file;
use crate::replanner::eval::{EvaluatedFlight, cl_rrt_seed, episode_forest};
use crate::replanner::plot::{Overlay, plot_flights};
use crate::replanner::report::ReplannerSummary;
use crate::replanner::{Relocation, ReplannerEvalError, fly_forests, world};
use knotfly_envs::replanner::{Knowledge, ReplannerPreset, fly_planner};
use knotfly_policies::replanner::cl_rrt::closed_loop::State;
use knotfly_policies::replanner::{ClRrt, ClRrtSettings};
use plotters::style::RGBColor;
use std::fmt::Write as _;
use std::path::Path;

/// The rewiring budget of the table's second mode, samples.
pub const REWIRE_SAMPLES: usize = 1000;

/// The worlds: (preset, ρ, seed).
const WORLDS: [(ReplannerPreset, f64, u64); 5] = [
    (ReplannerPreset::Default, 0.1, 1),
    (ReplannerPreset::Default, 0.1, 2000),
    (ReplannerPreset::Default, 0.05, 1),
    (ReplannerPreset::Default, 0.05, 2000),
    (ReplannerPreset::Thesis, 0.1, 1),
];

/// One evaluation.
struct Cell {
    preset: ReplannerPreset,
    density: f64,
    seed: u64,
    mode: &'static str,
    summary: ReplannerSummary,
    seconds: f64,
}

/// Runs every evaluation (`episodes` crossings each) and writes the table and the picture.
pub fn record(provenance: &Provenance, recorded: &Path, episodes: u64) -> Result<(), ResultsError> {
    let error = |message: String| ResultsError::Rerun {
        table: "replanner-cl-rrt",
        message,
    };
    let cells = on_one_thread("replanner-cl-rrt", || evaluate(episodes))?;
    let image = image_beside(recorded, "replanner-cl-rrt.svg")?;
    let pictured = picture(&image).map_err(|e| error(format!("{}: {e}", image.display())))?;
    let text = document(provenance, episodes, &cells, pictured);
    write_file(&recorded.join("replanner-cl-rrt.md"), &text)?;
    Ok(())
}

fn evaluate(episodes: u64) -> Result<Vec<Cell>, ResultsError> {
    let mut cells = Vec::new();
    for (preset, density, seed) in WORLDS {
        let cfg = world(preset, Some(density)).map_err(ReplannerEvalError::from)?;
        let modes = [
            ("first feasible", None),
            ("rewired to 1,000 samples", Some(REWIRE_SAMPLES)),
        ];
        for (mode, rewire_samples) in modes {
            let planner = ClRrt::new(ClRrtSettings {
                rewire_samples,
                ..ClRrtSettings::default()
            })
            .map_err(ReplannerEvalError::from)?;
            let relocation = Relocation::ClRrt(Box::new(planner));
            let started = std::time::Instant::now();
            let (_, summary) = fly_forests(&cfg, &relocation, episodes, seed)?;
            let seconds = started.elapsed().as_secs_f64();
            println!(
                "  cl-rrt {:<7} ρ {density:<4} seed {seed:<4} {mode:<24} {:.1} % in {seconds:.0} s",
                preset.name(),
                100.0 * summary.success_rate
            );
            cells.push(Cell {
                preset,
                density,
                seed,
                mode,
                summary,
                seconds,
            });
        }
    }
    Ok(cells)
}

/// Crossing 0 of `default` at ρ 0.1, seed 1, flown as the table flies it with every search's tree
/// kept, drawn to `image`; returns the episode.
fn picture(image: &Path) -> Result<u64, Box<dyn std::error::Error>> {
    let (seed, episode) = (1, 0);
    let cfg = world(ReplannerPreset::Default, Some(0.1))?;
    let forest = episode_forest(&cfg, seed, episode);
    let mut planner = ClRrt::default().keeping_trees();
    planner.reseed(cl_rrt_seed(seed, episode));
    let report = fly_planner(&cfg, &forest, &mut planner, Knowledge::Sensed)?;
    let line = |states: &[State]| states.iter().map(|s| (s.p.x, s.p.y)).collect::<Vec<_>>();
    let mut tree = Vec::new();
    let mut first = Vec::new();
    for grown in planner.grown() {
        tree.extend(grown.tree.nodes.iter().map(|n| line(&n.edge.states)));
        first.extend(grown.first_feasible.as_ref().map(|(_, t)| line(t)));
    }
    let overlays = [
        Overlay {
            label: "CL-RRT* trees (closed-loop edges)".into(),
            color: RGBColor(160, 160, 160),
            width: 1,
            lines: tree,
        },
        Overlay {
            label: "first feasible trajectories".into(),
            color: RGBColor(230, 120, 0),
            width: 2,
            lines: first,
        },
    ];
    let flight = EvaluatedFlight {
        episode,
        forest,
        report,
    };
    plot_flights(&cfg, &flight, "flown plan", None, &overlays, None, image)?;
    Ok(episode)
}

fn document(provenance: &Provenance, episodes: u64, cells: &[Cell], pictured: u64) -> String {
    let headers = [
        &["preset", "ρ", "seed", "mode", "crossings"][..],
        &OUTCOME_HEADERS,
        &[
            "replan latency p50 / p99 [ms]",
            "searches (feasible)",
            "samples to first feasible, mean / p50 / p99",
            "time to first feasible, mean / p50 / p99 [ms]",
            "evaluation wall time [s]",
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
                c.mode.to_string(),
                s.episodes.to_string(),
            ];
            row.extend(outcome_cells(s));
            row.push(format!(
                "{:.1} / {:.1}",
                s.latency_us.p50 * 1e-3,
                s.latency_us.p99 * 1e-3
            ));
            match &s.sampling {
                Some(g) if g.feasible > 0 => {
                    let (n, t) = (&g.first_feasible_samples, &g.first_feasible_ms);
                    row.extend([
                        format!("{} ({})", g.searches, g.feasible),
                        format!("{:.0} / {:.0} / {:.0}", n.mean, n.p50, n.p99),
                        format!("{:.1} / {:.1} / {:.1}", t.mean, t.p50, t.p99),
                    ]);
                }
                Some(g) => row.extend([format!("{} (0)", g.searches), "–".into(), "–".into()]),
                None => row.extend(["0 (0)".to_string(), "–".into(), "–".into()]),
            }
            row.push(format!("{:.0}", c.seconds));
            row
        })
        .collect();
    let mut doc = String::new();
    let _ = write!(
        doc,
        "## Replanner: CL-RRT*, the thesis's comparison\n\n\
         Recorded at commit `{}` ({}), {}-core machine, one thread: `cargo run --release --bin eval -- report --rerun replanner-cl-rrt` \
         (each cell as `cargo run --release --bin eval -- replanner --preset <preset> --density <ρ> --seed <seed> --episodes {episodes} --policy cl-rrt`, \
         with `--rewire-samples {REWIRE_SAMPLES}` for the rewired rows, and `RAYON_NUM_THREADS=1`).\n\n\
         Closed-loop RRT* over the sensed obstacles (docs/replanner.md, \"CL-RRT*\"): the first feasible trajectory flies, as in the thesis, \
         or the tree grows and rewires to {REWIRE_SAMPLES} samples and the cheapest flies, {episodes} crossings each. A search is feasible when a branch's fitted plan passed the \
         plan-level check; the samples and the time to the first feasible trajectory are over those searches. The thesis reports 50–75 \
         samples and at least 650 ms to CL-RRT*'s first feasible trajectory on a 2.4 GHz Xeon (Table 3.1, §3.5.2), against 1.2 ms for its \
         own replan. Latencies move with the machine's load: compare them within this table.\n\n{}",
        provenance.commit,
        provenance.date,
        provenance.cores,
        markdown(&headers, &rows)
    );
    let _ = write!(
        doc,
        "\n![Crossing {pictured} of `default`, ρ 0.1, seed 1: CL-RRT*'s trees, its first feasible trajectories and the flown plan](../img/replanner-cl-rrt.svg)\n\n\
         Crossing {pictured} of `default` at ρ 0.1, seed 1, with the first feasible trajectory: every replan's tree (each edge the vehicle's \
         closed-loop path), the first feasible trajectory it found, and the plan flown, the B-spline fitted to it.\n"
    );
    doc
}
