//! The recorded table of policy-guided search (docs/replanner.md, "Policy-guided search"):
//! `eval report --rerun replanner-candidates` flies the shipped `default` policy with K = 1 … 32
//! candidates per replan, each ranking and spread, and both oracles, on the four `default`
//! worlds, in a one-thread pool so that each replan's latency is one core's, and writes the
//! success, the failures and the latencies (docs/recorded/replanner-candidates.md) with the plot
//! of success against latency (docs/img/replanner-candidates.svg).

use super::shared::{image_beside, on_one_thread};
use super::tables::markdown;
use super::{Provenance, ResultsError};
use crate::output::write_file;
use crate::replanner::args::ReplannerPolicy;
use crate::replanner::report::{Latency, ReplannerSummary};
use crate::replanner::{Relocation, fly_forests, world};
use knotfly_envs::replanner::{Objective, ReplannerPreset};
use knotfly_policies::SearchSettings;
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::Path;

/// The K swept.
pub const CANDIDATE_COUNTS: [usize; 6] = [1, 2, 4, 8, 16, 32];
/// The spreads swept (in units of the policy's σ).
const SPREADS: [f32; 2] = [1.0, 4.0];
/// How a replan picks among the candidates: the best by reward, the best by margin, or the
/// first that passes (a stop margin of 0, which every passing candidate reaches).
const CHOICES: [(Objective, Option<f64>); 3] = [
    (Objective::Reward, None),
    (Objective::Margin, None),
    (Objective::Reward, Some(0.0)),
];
/// Searches with Newton steps where no candidate passes, each the first passing of
/// (K, spread, Newton steps).
const NEWTON_SEARCHES: [(usize, f32, usize); 6] = [
    (1, 1.0, 1),
    (1, 1.0, 2),
    (1, 1.0, 4),
    (4, 1.0, 2),
    (4, 4.0, 2),
    (8, 4.0, 2),
];
/// The latency rule a default must meet on every world, microseconds: the p50 over the replans
/// that ask the policy, and the p99 over all replans.
const RULE_ASKED_P50_US: f64 = 100.0;
const RULE_P99_US: f64 = 100.0;
/// The four worlds, (ρ, seed).
const WORLDS: [(f64, u64); 4] = [(0.1, 1), (0.1, 2000), (0.05, 1), (0.05, 2000)];

/// One evaluation of the sweep.
struct Point {
    density: f64,
    seed: u64,
    /// `K = 8, reward, spread 1`, or the oracle's name.
    who: String,
    /// The search's settings; `None` for an oracle.
    settings: Option<SearchSettings>,
    summary: ReplannerSummary,
}

/// Runs the sweep and writes the table to `recorded` and the plot to `recorded/../img`.
pub fn record(provenance: &Provenance, recorded: &Path, episodes: u64) -> Result<(), ResultsError> {
    let error = |message: String| ResultsError::Rerun {
        table: "replanner-candidates",
        message,
    };
    let points = on_one_thread("replanner-candidates", || sweep(episodes))?;
    let image = image_beside(recorded, "replanner-candidates.svg")?;
    plot(&points, &image).map_err(|e| error(format!("{}: {e}", image.display())))?;
    let text = document(provenance, episodes, &points);
    write_file(&recorded.join("replanner-candidates.md"), &text)?;
    Ok(())
}

fn sweep(episodes: u64) -> Result<Vec<Point>, ResultsError> {
    let mut points = Vec::new();
    for (density, seed) in WORLDS {
        let cfg = world(ReplannerPreset::Default, Some(density))
            .map_err(crate::replanner::ReplannerEvalError::from)?;
        let mut fly = |who: String,
                       relocation: Relocation,
                       settings: Option<SearchSettings>|
         -> Result<(), ResultsError> {
            let mut summary = fly_forests(&cfg, &relocation, episodes, seed)?.1;
            // A policy's latencies are the fastest of LATENCY_RUNS runs, each figure on its
            // own (the machine moves between fast and slow phases); the flights themselves
            // are the same in every run. An oracle's milliseconds are measured once.
            let runs = if settings.is_some() { LATENCY_RUNS } else { 1 };
            for _ in 1..runs {
                let again = fly_forests(&cfg, &relocation, episodes, seed)?.1;
                if (again.success_rate, &again.failures)
                    != (summary.success_rate, &summary.failures)
                {
                    return Err(ResultsError::Rerun {
                        table: "replanner-candidates",
                        message: format!("{who}: two runs of the same flights differ"),
                    });
                }
                summary.latency_us = fastest(&summary.latency_us, &again.latency_us);
                summary.latency_relocator_us =
                    fastest(&summary.latency_relocator_us, &again.latency_relocator_us);
            }
            println!(
                "  candidates ρ {density:<4} seed {seed:<4} {who:<28} {:.1} %  asked p50 {:.0} µs",
                100.0 * summary.success_rate,
                summary.latency_relocator_us.p50
            );
            points.push(Point {
                density,
                seed,
                who,
                settings,
                summary,
            });
            Ok(())
        };
        for spread in SPREADS {
            // The rankings at the policy's own spread; the wider spread with the first that
            // passes, which measured best at every spread.
            let choices = if spread == 1.0 {
                &CHOICES[..]
            } else {
                &CHOICES[2..]
            };
            for &(ranking, stop_margin) in choices {
                for k in CANDIDATE_COUNTS {
                    // K = 1 is the policy alone whatever the choice and spread: once.
                    if k == 1 && (spread != 1.0 || (ranking, stop_margin) != CHOICES[0]) {
                        continue;
                    }
                    let settings = SearchSettings {
                        candidates: k,
                        ranking,
                        spread,
                        stop_margin,
                        newton_steps: 0,
                        seed: 0,
                    };
                    let relocation = Relocation::shipped(ReplannerPreset::Default, settings)?;
                    fly(label(&settings), relocation, Some(settings))?;
                }
            }
        }
        for (k, spread, newton_steps) in NEWTON_SEARCHES {
            let settings = SearchSettings {
                candidates: k,
                spread,
                ranking: Objective::Reward,
                stop_margin: Some(0.0),
                newton_steps,
                seed: 0,
            };
            let relocation = Relocation::shipped(ReplannerPreset::Default, settings)?;
            fly(label(&settings), relocation, Some(settings))?;
        }
        for oracle in [ReplannerPolicy::Oracle, ReplannerPolicy::MarginOracle] {
            fly(
                oracle.name().to_string(),
                Relocation::Baseline(oracle),
                None,
            )?;
        }
    }
    Ok(points)
}

/// Runs of each policy evaluation whose fastest latencies the table gives.
const LATENCY_RUNS: usize = 3;

/// Each percentile's smaller value.
fn fastest(a: &Latency, b: &Latency) -> Latency {
    Latency {
        p50: a.p50.min(b.p50),
        p99: a.p99.min(b.p99),
        max: a.max.min(b.max),
    }
}

fn label(s: &SearchSettings) -> String {
    if s.candidates == 1 && s.newton_steps == 0 {
        return "K = 1 (the policy alone)".to_string();
    }
    let choice = match s.stop_margin {
        Some(m) if m <= 0.0 => "first passing".to_string(),
        Some(m) => format!("{}, stop at margin {m}", s.ranking.name()),
        None => s.ranking.name().to_string(),
    };
    let newton = match s.newton_steps {
        0 => String::new(),
        1 => ", 1 Newton step".to_string(),
        n => format!(", {n} Newton steps"),
    };
    format!(
        "K = {}, {choice}, spread {}{newton}",
        s.candidates, s.spread
    )
}

fn document(provenance: &Provenance, episodes: u64, points: &[Point]) -> String {
    let headers = [
        "ρ",
        "seed",
        "candidates",
        "success",
        "forest m per failure",
        "collision / constraint violation",
        "p50 / p99 [µs]",
        "asking the policy: p50 / p99 [µs]",
    ];
    let rows: Vec<Vec<String>> = points
        .iter()
        .map(|p| {
            let s = &p.summary;
            vec![
                p.density.to_string(),
                p.seed.to_string(),
                p.who.clone(),
                format!("{:.1} %", 100.0 * s.success_rate),
                s.forest_m_per_failure
                    .map_or("no failure".into(), |m| format!("{m:.0}")),
                format!(
                    "{} / {}",
                    s.failures.collision, s.failures.constraint_violation
                ),
                format!("{:.1} / {:.1}", s.latency_us.p50, s.latency_us.p99),
                format!(
                    "{:.1} / {:.1}",
                    s.latency_relocator_us.p50, s.latency_relocator_us.p99
                ),
            ]
        })
        .collect();
    let mut out = format!(
        "## Replanner: policy-guided search, success against latency\n\n\
         Recorded at commit `{}` ({}), {}-core machine, in a one-thread pool: `cargo run --release \
         --bin eval -- report --rerun replanner-candidates` (each row is `eval replanner --preset \
         default --density <ρ> --seed <seed> --episodes {episodes} --candidates K \
         --candidate-ranking R --candidate-spread S` under `RAYON_NUM_THREADS=1`, \"first passing\" \
         adding `--candidate-stop-margin 0`; the oracles' rows \
         `--policy oracle`, `--policy margin-oracle`); a policy's latencies are the fastest of \
         {LATENCY_RUNS} runs, each figure on its own, since the machine moves between fast and slow \
         phases. The shipped policy proposes its mean and \
         K − 1 samples of its Gaussian (σ times the spread); the replan flies the best that \
         passes the exact check (\"first passing\": the first that passes; \"Newton steps\": where \
         none passes, that many Newton steps from the mean, checked as one more). A latency is one replan's, detection to checked plan; \"asking \
         the policy\" counts the replans where the smooth push failed its check (an oracle is \
         asked on every replan). docs/replanner.md, \"Policy-guided search\", says which \
         setting is the default and why. Plot: docs/img/replanner-candidates.svg.\n\n",
        provenance.commit, provenance.date, provenance.cores
    );
    out.push_str(&markdown(&headers, &rows));
    let _ = write!(out, "\n{}", gap_closed(points));
    let _ = write!(out, "\n{}", rule(points));
    out
}

/// The setting with the highest success summed over the worlds among those whose p50 over the
/// replans that ask the policy and whose p99 over all replans are within the rule on every
/// world.
fn rule(points: &[Point]) -> String {
    let mut best: Option<(&str, f64)> = None;
    let mut within = Vec::new();
    for p in points.iter().filter(|p| p.settings.is_some()) {
        if within.contains(&p.who.as_str()) {
            continue;
        }
        let rows: Vec<&Point> = points.iter().filter(|q| q.who == p.who).collect();
        let meets = rows.iter().all(|q| {
            q.summary.latency_relocator_us.p50 <= RULE_ASKED_P50_US
                && q.summary.latency_us.p99 <= RULE_P99_US
        });
        if !meets {
            continue;
        }
        within.push(p.who.as_str());
        let total: f64 = rows.iter().map(|q| q.summary.success_rate).sum();
        if best.is_none_or(|(_, b)| total > b) {
            best = Some((p.who.as_str(), total));
        }
    }
    format!(
        "The latency rule (on every world, p50 over the replans that ask the policy ≤ \
         {RULE_ASKED_P50_US} µs and p99 over all replans ≤ {RULE_P99_US} µs) holds for: {}. \
         Among them the highest success summed over the worlds: **{}**.\n",
        if within.is_empty() {
            "none".to_string()
        } else {
            within.join("; ")
        },
        best.map_or("none", |(who, _)| who)
    )
}

/// For each search setting, Σ(setting − K = 1) / Σ(reward oracle − K = 1) over the worlds.
fn gap_closed(points: &[Point]) -> String {
    let success = |density: f64, seed: u64, who: &str| {
        points
            .iter()
            .find(|p| p.density == density && p.seed == seed && p.who == who)
            .map(|p| p.summary.success_rate)
    };
    let mut lines = Vec::new();
    for p in points.iter().filter(|p| {
        p.settings
            .is_some_and(|s| s.candidates > 1 || s.newton_steps > 0)
    }) {
        if lines
            .iter()
            .any(|(who, _): &(String, String)| *who == p.who)
        {
            continue;
        }
        let (mut gained, mut gap) = (0.0, 0.0);
        for (density, seed) in WORLDS {
            let base = success(density, seed, "K = 1 (the policy alone)");
            let (Some(base), Some(s), Some(oracle)) = (
                base,
                success(density, seed, &p.who),
                success(density, seed, "oracle"),
            ) else {
                continue;
            };
            gained += s - base;
            gap += oracle - base;
        }
        if gap > 0.0 {
            lines.push((p.who.clone(), format!("{:.0} %", 100.0 * gained / gap)));
        }
    }
    let rows: Vec<Vec<String>> = lines.into_iter().map(|(a, b)| vec![a, b]).collect();
    format!(
        "Share of the reward oracle's gap over the policy alone that each search closes, summed \
         over the four worlds, Σ(search − K = 1) / Σ(oracle − K = 1):\n\n{}",
        markdown(&["candidates", "gap closed"], &rows)
    )
}

/// Success against the p50 latency of the replans that ask the relocator, per world two lines
/// (the best by reward at spread 1, the first passing at spread 4), the oracles as triangles.
fn plot(points: &[Point], path: &Path) -> Result<(), Box<dyn std::error::Error>> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let root = SVGBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let xs: Vec<f64> = points
        .iter()
        .map(|p| p.summary.latency_relocator_us.p50.max(1.0))
        .collect();
    let ys: Vec<f64> = points
        .iter()
        .map(|p| 100.0 * p.summary.success_rate)
        .collect();
    let (x_lo, x_hi) = (
        xs.iter().copied().fold(f64::INFINITY, f64::min) * 0.8,
        xs.iter().copied().fold(0.0, f64::max) * 1.25,
    );
    let (y_lo, y_hi) = (
        ys.iter().copied().fold(f64::INFINITY, f64::min) - 2.0,
        ys.iter().copied().fold(0.0, f64::max).min(99.0) + 1.0,
    );
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "policy-guided search: success against latency (default preset, 500 crossings)",
            ("sans-serif", 18),
        )
        .margin(16)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d((x_lo..x_hi).log_scale(), y_lo..y_hi)?;
    chart
        .configure_mesh()
        .x_desc("p50 latency of the replans that ask the relocator [µs], one thread")
        .y_desc("success [%]")
        .draw()?;
    let colours = [
        RGBColor(0, 90, 180),
        RGBColor(200, 80, 0),
        RGBColor(0, 140, 60),
        RGBColor(150, 0, 150),
    ];
    for ((density, seed), colour) in WORLDS.iter().zip(colours) {
        for (spread, choice) in [(1.0, CHOICES[0]), (4.0, CHOICES[2])] {
            let line: Vec<(f64, f64)> = points
                .iter()
                .filter(|p| p.density == *density && p.seed == *seed)
                .filter(|p| {
                    p.settings.is_some_and(|s| {
                        s.candidates == 1
                            || (s.spread == spread && (s.ranking, s.stop_margin) == choice)
                    })
                })
                .map(|p| {
                    (
                        p.summary.latency_relocator_us.p50.max(1.0),
                        100.0 * p.summary.success_rate,
                    )
                })
                .collect();
            let (style, name) = match choice.1 {
                None => (colour.mix(0.5).stroke_width(1), "best by reward, spread 1"),
                Some(_) => (colour.stroke_width(2), "first passing, spread 4"),
            };
            chart
                .draw_series(LineSeries::new(line.clone(), style))?
                .label(format!("ρ {density}, seed {seed}: {name}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], style));
            chart.draw_series(line.iter().map(|&xy| Circle::new(xy, 3, colour.filled())))?;
        }
        let oracles = points
            .iter()
            .filter(|p| p.density == *density && p.seed == *seed && p.settings.is_none());
        chart.draw_series(oracles.map(|p| {
            let xy = (
                p.summary.latency_relocator_us.p50.max(1.0),
                100.0 * p.summary.success_rate,
            );
            let marker = if p.who == "oracle" { 7 } else { 5 };
            TriangleMarker::new(xy, marker, colour.filled())
        }))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()?;
    root.present()?;
    Ok(())
}
