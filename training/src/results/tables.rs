//! The Markdown tables of docs/results.md and of the README's results block, built from the
//! evaluations' summary objects (never typed by hand).

use crate::replanner::report::ReplannerSummary;
use crate::tracker::report::TrackerSummary;
use std::fmt::Write as _;

/// One replanner evaluation: which world, who flew, and what came out.
#[derive(Debug, Clone)]
pub struct ReplannerRow {
    pub preset: &'static str,
    pub density: f64,
    pub seed: u64,
    /// The relocator's name in the tables (`knot policy`, `smooth push`, ...).
    pub relocator: &'static str,
    pub summary: ReplannerSummary,
    /// Per flight, in episode order: whether it succeeded.
    pub flown: Vec<bool>,
}

/// One tracker evaluation: a preset, a seed and each controller's summary on its trajectories.
#[derive(Debug, Clone)]
pub struct TrackerRows {
    pub preset: &'static str,
    pub seed: u64,
    pub summaries: Vec<TrackerSummary>,
}

/// A Markdown table with `headers` and `rows`.
pub fn markdown(headers: &[&str], rows: &[Vec<String>]) -> String {
    let mut out = format!("| {} |\n|", headers.join(" | "));
    out.push_str(&"---|".repeat(headers.len()));
    out.push('\n');
    for row in rows {
        let _ = writeln!(out, "| {} |", row.join(" | "));
    }
    out
}

fn percent(rate: f64) -> String {
    format!("{:.1} %", 100.0 * rate)
}

/// The failure columns' headers, in [`failure_cells`]' order.
pub const FAILURE_HEADERS: [&str; 4] = [
    "collision",
    "no feasible action",
    "constraint violation",
    "timeout",
];

/// A summary's failure counts by reason, in [`FAILURE_HEADERS`]' order.
pub fn failure_cells(summary: &ReplannerSummary) -> [String; 4] {
    let f = &summary.failures;
    [
        f.collision,
        f.no_feasible_action,
        f.constraint_violation,
        f.timeout,
    ]
    .map(|n| n.to_string())
}

/// The outcome columns' headers of a recorded replanner table, in [`outcome_cells`]' order.
pub const OUTCOME_HEADERS: [&str; 6] = [
    "success",
    "forest m per failure",
    FAILURE_HEADERS[0],
    FAILURE_HEADERS[1],
    FAILURE_HEADERS[2],
    FAILURE_HEADERS[3],
];

/// A summary's success rate, forest metres per failure and failure counts by reason.
pub fn outcome_cells(summary: &ReplannerSummary) -> Vec<String> {
    let mut cells = vec![percent(summary.success_rate), metres_per_failure(summary)];
    cells.extend(failure_cells(summary));
    cells
}

pub fn metres_per_failure(summary: &ReplannerSummary) -> String {
    match summary.forest_m_per_failure {
        Some(m) => format!("{m:.0}"),
        None => "no failure".to_string(),
    }
}

/// The success rate of `relocator` in `rows` at (preset, density, seed), if evaluated.
fn success(
    rows: &[ReplannerRow],
    preset: &str,
    density: f64,
    seed: u64,
    relocator: &str,
) -> Option<f64> {
    rows.iter()
        .find(|r| {
            r.preset == preset && r.density == density && r.seed == seed && r.relocator == relocator
        })
        .map(|r| r.summary.success_rate)
}

/// The worlds (density, seed) evaluated for `preset`, in order of first appearance.
fn worlds(rows: &[ReplannerRow], preset: &str) -> Vec<(f64, u64)> {
    let mut worlds: Vec<(f64, u64)> = Vec::new();
    for r in rows.iter().filter(|r| r.preset == preset) {
        if !worlds.contains(&(r.density, r.seed)) {
            worlds.push((r.density, r.seed));
        }
    }
    worlds
}

/// Success per world for one preset, one column per relocator, and the share of the gap
/// between the smooth push and the oracle that the knot decision's shipped policy closes.
pub fn replanner_success(rows: &[ReplannerRow], preset: &str, relocators: &[&str]) -> String {
    let mut headers = vec!["ρ", "seed"];
    headers.extend_from_slice(relocators);
    headers.push("gap closed (knot policy − smooth push) / (oracle − smooth push)");
    let mut table = Vec::new();
    let (mut closed, mut gap) = (0.0, 0.0);
    for (density, seed) in worlds(rows, preset) {
        let mut row = vec![density.to_string(), seed.to_string()];
        for relocator in relocators {
            row.push(success(rows, preset, density, seed, relocator).map_or("–".into(), percent));
        }
        let get = |name| success(rows, preset, density, seed, name);
        let share = match (get("knot policy"), get("smooth push"), get("oracle")) {
            (Some(shipped), Some(smooth), Some(oracle)) if oracle > smooth => {
                closed += shipped - smooth;
                gap += oracle - smooth;
                format!("{:.0} %", 100.0 * (shipped - smooth) / (oracle - smooth))
            }
            _ => "no gap".to_string(),
        };
        row.push(share);
        table.push(row);
    }
    let mut out = markdown(&headers, &table);
    if gap > 0.0 {
        let _ = writeln!(
            out,
            "\nSummed over these worlds, the knot policy closes {:.0} % of the gap between the smooth push and the oracle.",
            100.0 * closed / gap
        );
    }
    out
}

/// Success per world for one preset with each K of the policy-guided search (`searches`, K = 1
/// first) and the oracles, and the share of the reward oracle's gap over K = 1 that each K
/// closes, summed over the worlds.
pub fn candidate_success(rows: &[ReplannerRow], preset: &str, searches: &[&str]) -> String {
    let mut columns = searches.to_vec();
    columns.extend(["oracle", "margin oracle"]);
    let mut headers = vec!["ρ", "seed"];
    headers.extend_from_slice(&columns);
    let worlds = worlds(rows, preset);
    let get = |(density, seed): (f64, u64), name: &str| success(rows, preset, density, seed, name);
    let mut table: Vec<Vec<String>> = worlds
        .iter()
        .map(|&world| {
            let mut row = vec![world.0.to_string(), world.1.to_string()];
            row.extend(
                columns
                    .iter()
                    .map(|name| get(world, name).map_or("–".into(), percent)),
            );
            row
        })
        .collect();
    let mut closed = vec!["gap closed".to_string(), String::new()];
    for name in &columns {
        let (mut gained, mut gap) = (0.0, 0.0);
        for &world in &worlds {
            if let (Some(s), Some(base), Some(oracle)) = (
                get(world, name),
                get(world, searches[0]),
                get(world, "oracle"),
            ) {
                gained += s - base;
                gap += oracle - base;
            }
        }
        closed.push(if gap > 0.0 {
            format!("{:.0} %", 100.0 * gained / gap)
        } else {
            "–".to_string()
        });
    }
    table.push(closed);
    let mut out = markdown(&headers, &table);
    let _ = writeln!(
        out,
        "\n\"gap closed\": Σ(column − {}) / Σ(oracle − {}) over the worlds.",
        searches[0], searches[0]
    );
    out
}

/// The row of `relocator` at (preset, density, seed), if evaluated.
fn row<'a>(
    rows: &'a [ReplannerRow],
    preset: &str,
    (density, seed): (f64, u64),
    relocator: &str,
) -> Option<&'a ReplannerRow> {
    rows.iter().find(|r| {
        r.preset == preset && r.density == density && r.seed == seed && r.relocator == relocator
    })
}

/// Past the knot decision's cap, per world of `preset`: the margin oracle, a horizon planner
/// (`horizon` or the horizon decision's policy) and `ceiling` (named by `margin`, `horizon`,
/// `ceiling`), the share of the margin oracle's gap to the ceiling that the planner closes, the ceiling's completeness (the forests flown by any of
/// `others` that it flies too, and how many verdicts `doubled`, the ceiling with twice the
/// budget, changes), and the collisions and constraint violations of both planners.
pub fn beyond_the_cap(
    rows: &[ReplannerRow],
    preset: &str,
    [margin, horizon, ceiling, doubled]: [&str; 4],
    others: &[&str],
) -> String {
    let gap_header = format!("gap closed ({horizon} − {margin}) / ({ceiling} − {margin})");
    let broken_header = format!("collisions + constraint violations ({horizon}, {ceiling})");
    let headers = [
        "ρ",
        "seed",
        margin,
        horizon,
        ceiling,
        &gap_header,
        "forests flown by another relocator that the ceiling flies",
        "verdicts changed by twice the ceiling's budget",
        &broken_header,
    ];
    let mut table = Vec::new();
    for world in worlds(rows, preset) {
        let get = |name| row(rows, preset, world, name);
        let (Some(m), Some(h), Some(c)) = (get(margin), get(horizon), get(ceiling)) else {
            continue;
        };
        let (ms, hs, cs) = (
            m.summary.success_rate,
            h.summary.success_rate,
            c.summary.success_rate,
        );
        let gap = if cs > ms {
            format!("{:.0} %", 100.0 * (hs - ms) / (cs - ms))
        } else {
            "no gap".to_string()
        };
        let flown_by_others: Vec<usize> = (0..c.flown.len())
            .filter(|&i| {
                others
                    .iter()
                    .filter_map(|name| get(name))
                    .any(|r| r.flown.get(i) == Some(&true))
            })
            .collect();
        let also = flown_by_others.iter().filter(|&&i| c.flown[i]).count();
        let completeness = match flown_by_others.len() {
            0 => "none flown".to_string(),
            n => format!("{also} of {n} ({:.1} %)", 100.0 * also as f64 / n as f64),
        };
        let changed = match get(doubled) {
            Some(d) => {
                let n = d.flown.iter().zip(&c.flown).filter(|(a, b)| a != b).count();
                format!("{n} of {}", c.flown.len())
            }
            None => "–".to_string(),
        };
        let broken = |r: &ReplannerRow| {
            r.summary.failures.collision + r.summary.failures.constraint_violation
        };
        table.push(vec![
            world.0.to_string(),
            world.1.to_string(),
            percent(ms),
            percent(hs),
            percent(cs),
            gap,
            completeness,
            changed,
            format!("{}, {}", broken(h), broken(c)),
        ]);
    }
    markdown(&headers, &table)
}

/// Every replanner evaluation with its failure reasons, forest metres per failure and agility.
pub fn replanner_details(rows: &[ReplannerRow]) -> String {
    let headers = [
        "preset",
        "ρ",
        "seed",
        "relocator",
        "success",
        FAILURE_HEADERS[0],
        FAILURE_HEADERS[1],
        FAILURE_HEADERS[2],
        FAILURE_HEADERS[3],
        "forest m flown",
        "forest m per failure",
        "mean agility cost",
    ];
    let table: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            let s = &r.summary;
            let mut row = vec![
                r.preset.to_string(),
                r.density.to_string(),
                r.seed.to_string(),
                r.relocator.to_string(),
                percent(s.success_rate),
            ];
            row.extend(failure_cells(s));
            row.extend([
                format!("{:.0}", s.forest_m),
                metres_per_failure(s),
                format!("{:.4}", s.mean_agility_cost),
            ]);
            row
        })
        .collect();
    markdown(&headers, &table)
}

/// Thesis Table 4.3 for one seed: one row per controller.
pub fn tracker_table(rows: &TrackerRows) -> String {
    let headers = [
        "controller",
        "RMS x [cm]",
        "RMS y [cm]",
        "RMS vx [m/s]",
        "RMS vy [m/s]",
        "terminated",
    ];
    let table: Vec<Vec<String>> = rows
        .summaries
        .iter()
        .map(|s| {
            vec![
                s.controller.clone(),
                format!("{:.2}", s.rms.x_cm),
                format!("{:.2}", s.rms.y_cm),
                format!("{:.3}", s.rms.vx_mps),
                format!("{:.3}", s.rms.vy_mps),
                format!("{} of {}", s.terminated, s.episodes),
            ]
        })
        .collect();
    markdown(&headers, &table)
}

/// The thesis's PPO tracker (Table 4.3), the reference row of the tracker headline.
const THESIS_TRACKER: [&str; 4] = [
    "the thesis's PPO (Table 4.3)",
    "2.5 / 5.8",
    "0.25 / 0.16",
    "",
];

/// The README's headline: the `default` replanner's first world (ρ, seed) with every relocator
/// (table name, `--policy`), and each tracker preset's first seed with its shipped policy and
/// baselines.
pub fn headline(
    replanner: &[ReplannerRow],
    relocators: &[(&str, String)],
    tracker: &[TrackerRows],
    episodes: u64,
) -> String {
    let mut out = String::new();
    if let Some((density, seed)) = worlds(replanner, "default").first().copied() {
        let _ = write!(
            out,
            "Replanner, `default` preset, {density} obstacles/m², {episodes} forest crossings, seed {seed}. \
             Command: `cargo run --release --bin eval -- replanner --episodes {episodes} --seed {seed} [option]`.\n\n"
        );
        let rows: Vec<Vec<String>> = relocators
            .iter()
            .filter_map(|(name, policy)| {
                let row = replanner.iter().find(|r| {
                    r.preset == "default"
                        && r.density == density
                        && r.seed == seed
                        && r.relocator == *name
                })?;
                Some(vec![
                    name.to_string(),
                    policy.clone(),
                    percent(row.summary.success_rate),
                    metres_per_failure(&row.summary),
                ])
            })
            .collect();
        out.push_str(&markdown(
            &["relocator", "option", "success", "forest m per failure"],
            &rows,
        ));
    }
    for preset in ["default", "thesis"] {
        if let Some(seed_rows) = tracker.iter().find(|rows| rows.preset == preset) {
            tracker_headline(&mut out, seed_rows, episodes);
        }
    }
    out
}

/// One tracker preset's headline table: the shipped policy, the shipped direct tracker (where the
/// preset has one), the MPC, the attitude-model LQR, the flatness LQR and LQI (and on `thesis`
/// the thesis's own row).
fn tracker_headline(out: &mut String, seed_rows: &TrackerRows, episodes: u64) {
    let (preset, seed) = (seed_rows.preset, seed_rows.seed);
    let has_direct = seed_rows.summaries.iter().any(|s| s.controller == "direct");
    let direct = match has_direct {
        true => ", and `direct`, the shipped direct tracker, as `--controller direct` flies it",
        false => "",
    };
    let _ = write!(
        out,
        "\nTracker, `{preset}` preset, {episodes} random trajectories, seed {seed}. Command: `cargo run --release --bin eval -- tracker --preset {preset} --episodes {episodes} --seed {seed}` (the shipped policy beside `lqr`, `lqi`, `lqr-attitude`, `mpc`, the thesis's cascaded loops `cascade-pv` and `cascade-pva`{direct}).\n\n",
    );
    let mut rows: Vec<Vec<String>> = [
        "ppo",
        "direct",
        "mpc",
        "cascade-pva",
        "cascade-pv",
        "lqr-attitude",
        "lqr",
        "lqi",
    ]
    .iter()
    .filter_map(|name| {
        let s = seed_rows.summaries.iter().find(|s| {
            s.controller == *name || (*name == "ppo" && s.controller.starts_with("ppo"))
        })?;
        Some(vec![
            format!("`{}`", s.controller),
            format!("{:.2} / {:.2}", s.rms.x_cm, s.rms.y_cm),
            format!("{:.3} / {:.3}", s.rms.vx_mps, s.rms.vy_mps),
            s.terminated.to_string(),
        ])
    })
    .collect();
    if preset == "thesis" {
        rows.push(THESIS_TRACKER.iter().map(|c| c.to_string()).collect());
    }
    out.push_str(&markdown(
        &[
            "controller",
            "RMS x / y [cm]",
            "RMS vx / vy [m/s]",
            "left the box",
        ],
        &rows,
    ));
}
