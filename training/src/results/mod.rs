//! `eval report`: re-evaluates the shipped policies and every baseline, and writes
//! docs/results.md (and the README's results block) from what comes out, with the commit, the
//! date, the machine and each table's command. A number there changes by re-running this
//! command, never by editing a table.
//!
//! Tables that need training, long searches or timing runs are not re-run by default: they are
//! the Markdown files of docs/recorded/ (each with its commit and command), included as they
//! are. `--rerun` re-runs those this command can produce itself and rewrites their files.

pub mod args;
mod candidates;
mod cl_rrt;
mod mismatch;
mod planners;
mod provenance;
mod rerun;
mod shared;
mod stack;
pub mod tables;

pub use provenance::{Provenance, civil_date};
pub use rerun::Rerun;

use crate::output::{OutputError, write_file, write_json};
use crate::registry::Registry;
use crate::replanner::args::ReplannerPolicy;
use crate::replanner::eval::ReplannerAgent;
use crate::replanner::{Relocation, ReplannerEvalError, fly_forests};
use crate::tracker::eval::{TrackerControllerKind, TrackerEvalError};
use crate::tracker::{compare, controllers, shipped_policy};
use args::ReportArgs;
use knotfly_envs::replanner::Outcome;
use knotfly_envs::replanner::ReplannerPreset;
use knotfly_envs::tracker::TrackerPreset;
use knotfly_policies::SearchSettings;
use knotfly_policies::replanner::{Ceiling, ceiling};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use tables::{ReplannerRow, TrackerRows};

/// The README's results block lies between these lines.
pub const README_BEGIN: &str = "<!-- results:begin -->";
pub const README_END: &str = "<!-- results:end -->";

/// The replanner presets every report evaluates, each at its densities ([`densities`]).
const PRESETS: [ReplannerPreset; 3] = [
    ReplannerPreset::Default,
    ReplannerPreset::Thesis,
    ReplannerPreset::Crazyflie,
];

/// The densities a preset is evaluated at: 0.1 and 0.05 in the 20 m forest, the calibrated 1.2
/// in `crazyflie`'s room.
fn densities(preset: ReplannerPreset) -> Vec<f64> {
    match preset {
        ReplannerPreset::Default | ReplannerPreset::Thesis => vec![0.1, 0.05],
        ReplannerPreset::Crazyflie => vec![preset.config().forest.density],
    }
}
const SEEDS: [u64; 2] = [1, 2000];

/// Who relocates in a report row.
#[derive(Debug, Clone, Copy)]
enum Who {
    /// The shipped policy of the preset, searching K candidates per replan (`None`: the
    /// default K).
    Shipped(Option<usize>),
    Baseline(ReplannerPolicy),
    /// The whole-forest ceiling with twice its budget (iterations and solves).
    DoubledCeiling,
    /// The shipped horizon-decision policy (`default` only), alone.
    HorizonDecision,
}

/// The whole-forest ceiling's settings with twice its budget.
fn doubled_ceiling() -> knotfly_policies::HorizonSettings {
    let mut settings = ceiling::default_settings();
    settings.iterations *= 2;
    settings.solves *= 2;
    settings
}

impl Who {
    /// What `eval replanner` is given to fly it.
    fn option(self) -> String {
        match self {
            Who::Shipped(None) => "`--decision knot`".to_string(),
            Who::Shipped(Some(k)) => format!("`--decision knot --candidates {k}`"),
            Who::Baseline(b) => format!("`--policy {}`", b.name()),
            // `default`'s own decision, which `eval replanner` flies with no option.
            Who::HorizonDecision => "(none)".to_string(),
            Who::DoubledCeiling => {
                let s = doubled_ceiling();
                format!(
                    "`--policy ceiling --plan-iterations {} --plan-solves {}`",
                    s.iterations, s.solves
                )
            }
        }
    }

    fn relocation(self, preset: ReplannerPreset) -> Result<Relocation, ResultsError> {
        Ok(match self {
            Who::Shipped(k) => {
                let defaults = SearchSettings::default();
                let settings = defaults.with_candidates(k.unwrap_or(defaults.candidates));
                Relocation::shipped(preset, settings)?
            }
            Who::Baseline(b) => Relocation::Baseline(b),
            Who::HorizonDecision => Relocation::shipped_horizon(preset)?,
            Who::DoubledCeiling => Relocation::Plans(ReplannerAgent::Ceiling(
                Ceiling::new(doubled_ceiling()).map_err(ReplannerEvalError::from)?,
            )),
        })
    }

    /// The JSON file's name part.
    fn file_name(self) -> String {
        match self {
            Who::Shipped(None) => "shipped".to_string(),
            Who::Shipped(Some(k)) => format!("shipped-k{k}"),
            Who::Baseline(b) => b.name().to_string(),
            Who::DoubledCeiling => "ceiling-x2".to_string(),
            Who::HorizonDecision => "horizon-decision".to_string(),
        }
    }
}

/// Who relocates, by table name.
const RELOCATORS: [(&str, Who); 8] = [
    ("knot policy", Who::Shipped(None)),
    ("knot policy alone", Who::Shipped(Some(1))),
    (
        "smooth push",
        Who::Baseline(ReplannerPolicy::SmoothHeuristic),
    ),
    ("push-away", Who::Baseline(ReplannerPolicy::Heuristic)),
    ("oracle", Who::Baseline(ReplannerPolicy::Oracle)),
    (
        "margin oracle",
        Who::Baseline(ReplannerPolicy::MarginOracle),
    ),
    ("horizon", Who::Baseline(ReplannerPolicy::Horizon)),
    ("ceiling", Who::Baseline(ReplannerPolicy::Ceiling)),
];

/// The shipped horizon-decision policy, evaluated on the `default` preset's worlds.
const HORIZON_DECISION: (&str, Who) = ("horizon decision", Who::HorizonDecision);

/// Evaluated on every world beside [`RELOCATORS`], for the ceiling's completeness.
const CEILING_DOUBLED: (&str, Who) = ("ceiling, budget × 2", Who::DoubledCeiling);

/// The `default` preset's policy-guided search table: the shipped policy with K candidates.
const CANDIDATE_ROWS: [(&str, usize); 6] = [
    ("K = 1", 1),
    ("K = 2", 2),
    ("K = 4", 4),
    ("K = 8", 8),
    ("K = 16", 16),
    ("K = 32", 32),
];

/// The tracker controllers every report evaluates on both presets, in table order.
const TRACKER_BASELINES: [TrackerControllerKind; 10] = [
    TrackerControllerKind::LqrThesis,
    TrackerControllerKind::LqiThesis,
    TrackerControllerKind::LqrBryson,
    TrackerControllerKind::LqiBryson,
    TrackerControllerKind::Lqr,
    TrackerControllerKind::Lqi,
    TrackerControllerKind::LqrAttitude,
    TrackerControllerKind::Mpc,
    TrackerControllerKind::CascadePv,
    TrackerControllerKind::CascadePva,
];

/// The tracker presets, each flown by its shipped policy beside the classical controllers.
const TRACKER_PRESETS: [TrackerPreset; 2] = [TrackerPreset::Thesis, TrackerPreset::Default];

/// What can go wrong in `eval report`.
#[derive(Debug, thiserror::Error)]
pub enum ResultsError {
    #[error("replanner: {0}")]
    Replanner(#[from] ReplannerEvalError),
    #[error("tracker: {0}")]
    Tracker(#[from] TrackerEvalError),
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error("cannot read {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Readme { path: String, message: String },
    #[error("re-running {table}: {message}")]
    Rerun {
        table: &'static str,
        message: String,
    },
}

impl ResultsError {
    /// 1 for a failure during a simulation or a training run, 2 for bad input.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Replanner(e) => e.exit_code(),
            Self::Tracker(e) => e.exit_code(),
            Self::Rerun { .. } => 1,
            _ => 2,
        }
    }
}

fn read(path: &Path) -> Result<String, ResultsError> {
    std::fs::read_to_string(path).map_err(|source| ResultsError::Read {
        path: path.display().to_string(),
        source,
    })
}

/// `eval report`; `--rerun` trains through `registry`'s tasks.
pub fn run(args: ReportArgs, registry: &Registry) -> Result<(), ResultsError> {
    let episodes = args.episodes.unwrap_or(if args.quick { 4 } else { 500 });
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from(if args.quick {
            "target/results-quick/results.md"
        } else {
            "docs/results.md"
        })
    });
    let readme = match (&args.readme, args.quick) {
        (Some(path), _) => Some(path.clone()),
        (None, false) => Some(PathBuf::from("README.md")),
        (None, true) => None,
    };
    // Read what is only included before spending minutes on evaluations.
    let readme_text = readme.as_deref().map(read).transpose()?;
    if let (Some(path), Some(text)) = (&readme, &readme_text) {
        replace_block(text, "").map_err(|message| ResultsError::Readme {
            path: path.display().to_string(),
            message,
        })?;
    }
    let provenance = Provenance::here();
    for table in &args.rerun {
        table.run(
            registry,
            &provenance,
            &args.recorded,
            args.episodes.unwrap_or(500),
        )?;
    }
    let recorded = recorded_tables(&args.recorded)?;
    if let Some(dir) = &args.json_dir {
        std::fs::create_dir_all(dir).map_err(|source| OutputError::Write {
            path: dir.display().to_string(),
            source,
        })?;
    }
    let replanner = evaluate_replanner(episodes, args.json_dir.as_deref())?;
    let tracker = evaluate_tracker(episodes, args.json_dir.as_deref())?;
    let images = out.parent().unwrap_or(Path::new("")).join("img");
    std::fs::create_dir_all(&images).map_err(|source| OutputError::Write {
        path: images.display().to_string(),
        source,
    })?;
    let stack = stack::section(
        episodes,
        &images.join("stack-flight.svg"),
        "img/stack-flight.svg",
    )?;

    let document = results_document(
        &provenance,
        episodes,
        &replanner,
        &tracker,
        &stack,
        &recorded,
    );
    write_file(&out, &document)?;
    println!("eval report: wrote {}", out.display());
    if let (Some(path), Some(text)) = (&readme, &readme_text) {
        let policies: Vec<(&str, String)> = std::iter::once(&HORIZON_DECISION)
            .chain(&RELOCATORS)
            .map(|(name, who)| (*name, who.option()))
            .collect();
        let block = format!(
            "{}\nGenerated at commit `{}` ({}) by `cargo run --release --bin eval -- report`. Both presets, both densities, seed 2000 and every baseline: [docs/results.md](docs/results.md).\n",
            tables::headline(&replanner, &policies, &tracker, episodes),
            provenance.commit,
            provenance.date
        );
        let new = replace_block(text, &block).map_err(|message| ResultsError::Readme {
            path: path.display().to_string(),
            message,
        })?;
        write_file(path, &new)?;
        println!(
            "eval report: rewrote the results block of {}",
            path.display()
        );
    }
    Ok(())
}

/// `text` with the lines between [`README_BEGIN`] and [`README_END`] replaced by `block`.
pub fn replace_block(text: &str, block: &str) -> Result<String, String> {
    let begin = text
        .find(README_BEGIN)
        .ok_or(format!("no `{README_BEGIN}` line"))?;
    let end = text
        .find(README_END)
        .ok_or(format!("no `{README_END}` line"))?;
    if end < begin {
        return Err(format!("`{README_END}` comes before `{README_BEGIN}`"));
    }
    let head = &text[..begin + README_BEGIN.len()];
    Ok(format!("{head}\n{block}{}", &text[end..]))
}

/// The recorded tables' files, sorted by name, with their text.
fn recorded_tables(dir: &Path) -> Result<Vec<(String, String)>, ResultsError> {
    let entries = std::fs::read_dir(dir).map_err(|source| ResultsError::Read {
        path: dir.display().to_string(),
        source,
    })?;
    let mut paths: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    paths.sort();
    paths
        .into_iter()
        .map(|p| {
            let name = p.file_name().map(|n| n.to_string_lossy().into_owned());
            Ok((name.unwrap_or_default(), read(&p)?))
        })
        .collect()
}

/// Every replanner evaluation: every preset at its densities, both seeds, every relocator.
fn evaluate_replanner(
    episodes: u64,
    json_dir: Option<&Path>,
) -> Result<Vec<ReplannerRow>, ResultsError> {
    let worlds = PRESETS
        .into_iter()
        .flat_map(|preset| densities(preset).into_iter().map(move |d| (preset, d)));
    let mut rows = Vec::new();
    for (preset, density) in worlds {
        let cfg =
            crate::replanner::world(preset, Some(density)).map_err(ReplannerEvalError::from)?;
        for seed in SEEDS {
            let searches = CANDIDATE_ROWS
                .iter()
                .filter(|_| preset == ReplannerPreset::Default)
                .map(|&(name, k)| (name, Who::Shipped(Some(k))));
            let learned =
                std::iter::once(HORIZON_DECISION).filter(|_| preset == ReplannerPreset::Default);
            let everyone = RELOCATORS
                .into_iter()
                .chain(searches)
                .chain(learned)
                .chain(std::iter::once(CEILING_DOUBLED));
            for (relocator, who) in everyone {
                let relocation = who.relocation(preset)?;
                let (flights, summary) = fly_forests(&cfg, &relocation, episodes, seed)?;
                let flown = flights
                    .iter()
                    .map(|f| f.report.outcome == Outcome::Success)
                    .collect();
                if let Some(dir) = json_dir {
                    let name = who.file_name();
                    let file = format!("replanner-{}-{density}-s{seed}-{name}.json", preset.name());
                    write_json(&dir.join(file), &summary)?;
                }
                println!(
                    "  replanner {:<9} ρ {density:<4} seed {seed:<4} {relocator:<14} {:.1} %",
                    preset.name(),
                    100.0 * summary.success_rate
                );
                rows.push(ReplannerRow {
                    preset: preset.name(),
                    density,
                    seed,
                    relocator,
                    summary,
                    flown,
                });
            }
        }
    }
    Ok(rows)
}

/// Every tracker controller on both presets and both seeds, the shipped policy where one flies
/// the preset, and the shipped direct tracker where the preset has one.
fn evaluate_tracker(
    episodes: u64,
    json_dir: Option<&Path>,
) -> Result<Vec<TrackerRows>, ResultsError> {
    let mut rows = Vec::new();
    for preset in TRACKER_PRESETS {
        let cfg = crate::tracker::world(preset, None, None)?;
        for seed in SEEDS {
            // As `eval tracker --preset P --controller …` runs them.
            let baselines = controllers(&cfg, &TRACKER_BASELINES, None)?;
            let mut summaries = compare(&cfg, &baselines, episodes, seed, None)?.summaries;
            let name = preset.name();
            if let Some(dir) = json_dir {
                let file = format!("tracker-{name}-baselines-s{seed}.json");
                write_json(&dir.join(file), &summaries)?;
            }
            let policy = controllers(&cfg, &[], Some(shipped_policy(preset)?))?;
            let flown = compare(&cfg, &policy, episodes, seed, None)?.summaries;
            if let Some(dir) = json_dir {
                let file = format!("tracker-{name}-shipped-s{seed}.json");
                write_json(&dir.join(file), &flown)?;
            }
            summaries.extend(flown);
            if knotfly_policies::pretrained::tracker_direct(preset).is_some() {
                let direct = controllers(&cfg, &[TrackerControllerKind::Direct], None)?;
                let flown = compare(&cfg, &direct, episodes, seed, None)?.summaries;
                if let Some(dir) = json_dir {
                    let file = format!("tracker-{name}-direct-s{seed}.json");
                    write_json(&dir.join(file), &flown)?;
                }
                summaries.extend(flown);
            }
            println!(
                "  tracker {name:<7} seed {seed:<4} {} controllers",
                summaries.len()
            );
            rows.push(TrackerRows {
                preset: name,
                seed,
                summaries,
            });
        }
    }
    Ok(rows)
}

/// docs/results.md.
fn results_document(
    provenance: &Provenance,
    episodes: u64,
    replanner: &[ReplannerRow],
    tracker: &[TrackerRows],
    stack: &str,
    recorded: &[(String, String)],
) -> String {
    let mut doc = String::new();
    let _ = write!(
        doc,
        "# Results\n\n\
         Generated by `cargo run --release --bin eval -- report` at commit `{}` on {}, on a machine \
         with {} CPU cores. Do not edit this file: re-run the command. Latencies and wall times are \
         left out of the generated tables (they move with the machine's load); the recorded \
         tables at the end hold the timed, trained and searched results, each with its own \
         commit and command.\n\n",
        provenance.commit, provenance.date, provenance.cores
    );
    let names: Vec<&str> = RELOCATORS.iter().map(|(name, _)| *name).collect();
    let searches: Vec<&str> = CANDIDATE_ROWS.iter().map(|(name, _)| *name).collect();
    let _ = write!(
        doc,
        "## Replanner: the shipped policies and every baseline\n\n\
         {episodes} forest crossings per cell (docs/replanner.md describes the world: `default` \
         and `thesis` fly the 20 m forest at ρ = 0.1 and 0.05, `crazyflie` the 4 m room at its \
         calibrated ρ = {}); success is \
         the share of flights that reach the goal with no collision and no accepted constraint \
         violation. A cell is `cargo run --release --bin eval -- replanner --preset <preset> \
         --density <ρ> --seed <seed> --episodes {episodes}`, with `--policy smooth-heuristic`, \
         `heuristic` (the push-away), `oracle` or `margin-oracle` for the baselines and \
         `--decision knot` for the knot decision's shipped policy (`knot policy`), which searches \
         {} candidates per replan (docs/replanner.md, \"Policy-guided search\"); `--decision knot \
         --candidates 1` flies it alone. `default` flies the horizon decision with no option \
         (its table is \"The learned horizon decision\" below); `thesis` and `crazyflie` keep \
         the knot decision.\n\n",
        ReplannerPreset::Crazyflie.config().forest.density,
        SearchSettings::default().candidates
    );
    for preset in PRESETS {
        let _ = write!(
            doc,
            "### `{}` preset\n\n{}\n",
            preset.name(),
            tables::replanner_success(replanner, preset.name(), &names)
        );
    }
    let others: Vec<&str> = names.iter().copied().filter(|n| *n != "ceiling").collect();
    let _ = write!(
        doc,
        "## Replanner: past the knot decision's cap\n\n\
         The thesis's decision inserts one knot and moves a few adjacent control points; `horizon` \
         optimises every control point of the sensed horizon, and `ceiling` plans the whole crossing \
         knowing every obstacle from the start, with no sensor (docs/replanner.md, \"Horizon \
         optimizer\" and \"Whole-forest ceiling\"): `cargo run --release --bin eval -- replanner \
         --preset <preset> --density <ρ> --seed <seed> --episodes {episodes} --policy horizon` (or \
         `ceiling`, or `ceiling` with {}). The ceiling's completeness counts the forests that any \
         other relocator of the table above flies ({}) and how many of them the ceiling flies too. \
         Latencies, with one thread, are the recorded table \"Replanner: the planners side by \
         side\" below.\n\n",
        Who::DoubledCeiling.option(),
        others.join(", ")
    );
    for preset in PRESETS {
        let _ = write!(
            doc,
            "### `{}` preset\n\n{}\n",
            preset.name(),
            tables::beyond_the_cap(
                replanner,
                preset.name(),
                ["margin oracle", "horizon", "ceiling", CEILING_DOUBLED.0],
                &others
            )
        );
    }
    let _ = write!(
        doc,
        "### The learned horizon decision (`default` preset)\n\n\
         `default`'s shipped policy, the horizon decision's (`policies/pretrained/replanner-horizon`, \
         alone: `cargo run --release --bin eval -- replanner --density <ρ> --seed <seed> --episodes \
         {episodes}`, the same as with `--decision horizon --candidates 1`; docs/replanner.md, \"The \
         horizon decision\") in place of `horizon`.\n\n{}\n",
        tables::beyond_the_cap(
            replanner,
            ReplannerPreset::Default.name(),
            [
                "margin oracle",
                HORIZON_DECISION.0,
                "ceiling",
                CEILING_DOUBLED.0
            ],
            &others
        )
    );
    let defaults = SearchSettings::default();
    let _ = write!(
        doc,
        "## Replanner: policy-guided search\n\n\
         The shipped `default` policy proposing its mean action and K − 1 samples of its \
         Gaussian (σ × {}), the first that passes the exact check flown{} (docs/replanner.md, \
         \"Policy-guided search\"): `cargo run --release --bin eval -- replanner --density <ρ> \
         --seed <seed> --episodes {episodes} --candidates K`. The latencies of each K, with one \
         thread, and the other rankings are the recorded table \"Replanner: policy-guided \
         search, success against latency\" below.\n\n{}\n",
        defaults.spread,
        match defaults.stop_margin {
            Some(m) if m <= 0.0 => String::new(),
            Some(m) => format!(
                " (or the best by {} after the first with margin {m})",
                defaults.ranking.name()
            ),
            None => format!(" (the best by {})", defaults.ranking.name()),
        },
        tables::candidate_success(replanner, "default", &searches)
    );
    let _ = write!(
        doc,
        "### Every replanner evaluation\n\n{}\n",
        tables::replanner_details(replanner)
    );
    let _ = write!(
        doc,
        "## Tracker: the shipped policy and the classical controllers\n\n\
         Thesis Table 4.3's RMS errors on {episodes} random feasible trajectories per table, on \
         both presets (docs/tracker.md, \"Presets\"). A table's controllers: `cargo run \
         --release --bin eval -- tracker --preset <preset> --controller lqr-thesis,lqi-thesis,lqr-bryson,lqi-bryson,lqr,lqi,lqr-attitude,mpc,cascade-pv,cascade-pva \
         --episodes {episodes} --seed <seed>`; the preset's shipped policy (`ppo (tracker-<preset>)`): \
         `cargo run --release --bin eval -- tracker --preset <preset> --episodes {episodes} \
         --seed <seed>`. The whole-future floor of each preset is in the recorded table \
         \"Tracker: the whole-future floor\" below. The RMS is over the steps flown, so a \
         controller that loses flights is flattered.\n\n"
    );
    for rows in tracker {
        let _ = write!(
            doc,
            "### `{}` preset, seed {}\n\n{}\n",
            rows.preset,
            rows.seed,
            tables::tracker_table(rows)
        );
    }
    doc.push_str(stack);
    let _ = writeln!(
        doc,
        "## Recorded tables\n\n\
         Not re-run by this command: each needs training, a long search or a quiet machine for \
         timing. Each gives the commit and the command that produced it; `--rerun` re-runs those \
         that this command can produce itself.\n"
    );
    for (name, text) in recorded {
        // One heading level down: the recorded files are sections of their own.
        let shifted: Vec<String> = text
            .trim_end()
            .lines()
            .map(|line| match line.starts_with('#') {
                true => format!("#{line}"),
                false => line.to_string(),
            })
            .collect();
        let _ = write!(
            doc,
            "<!-- docs/recorded/{name} -->\n\n{}\n\n",
            shifted.join("\n")
        );
    }
    doc
}
