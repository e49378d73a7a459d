//! `eval report`'s stack section (docs/stack.md): every controller flying the shipped
//! `crazyflie` replanner with and without the error budget on both seeds, what the budget buys
//! from 0 to twice its default, and one flight's picture.

use super::ResultsError;
use super::tables::markdown;
use crate::replanner::eval::episode_forest;
use crate::stack::args::StackController;
use crate::stack::report::StackSummary;
use crate::stack::{DEFAULT_ERROR_BUDGET_M, StackEvalError, controller, fly_and_summarise, world};
use std::fmt::Write as _;
use std::path::Path;

const CONTROLLERS: [StackController; 6] = [
    StackController::Ppo,
    StackController::Direct,
    StackController::Mpc,
    StackController::CascadePva,
    StackController::CascadePv,
    StackController::LqrAttitude,
];
const SEEDS: [u64; 2] = [1, 2000];
/// The budget sweep's seed, and its budgets as multiples of the default.
const SWEEP_SEED: u64 = 2000;
const SWEEP: [f64; 5] = [0.0, 0.5, 1.0, 1.5, 2.0];

/// The flight the section pictures: seed 2000's first success with at least two replans.
const PICTURED_SEED: u64 = 2000;

fn error(e: StackEvalError) -> ResultsError {
    ResultsError::Rerun {
        table: "stack",
        message: e.to_string(),
    }
}

/// One evaluation: (summary, the picture's flight when `picture` asks for one).
fn evaluate(
    controller_kind: StackController,
    budget: f64,
    episodes: u64,
    seed: u64,
) -> Result<(StackSummary, Vec<crate::stack::flight::StackFlight>), StackEvalError> {
    let world = world(None, budget)?;
    let relocation = crate::stack::relocation(None, None)?;
    let controller = controller(&world.tracker, controller_kind, None)?;
    let (flights, summary, _) =
        fly_and_summarise(&world, &relocation, &controller, episodes, seed)?;
    println!(
        "  stack {:<12} budget {budget:.4} m seed {seed:<4} flown {:.1} %, planned {:.1} %",
        controller_kind.name(),
        100.0 * summary.success_rate,
        100.0 * summary.planned_success_rate
    );
    Ok((summary, flights))
}

fn cm(m: f64) -> String {
    format!("{:.1}", 100.0 * m)
}

fn percent(rate: f64) -> String {
    format!("{:.1} %", 100.0 * rate)
}

/// The section, its picture written to `image` (linked as `link`).
pub fn section(episodes: u64, image: &Path, link: &str) -> Result<String, ResultsError> {
    let mut doc = format!(
        "## Stack: the replanner and the tracker fly together\n\n\
         The shipped `crazyflie` replanner and a tracking controller fly the simulated Crazyflie \
         through {episodes} crossings of the `crazyflie` room per row (ρ = 1.2), the sensor on \
         the flown vehicle, collisions judged on the flown path (docs/stack.md). A row is \
         `cargo run --release --bin eval -- stack --controller <controller> --error-budget <M> \
         --seed <seed> --episodes {episodes}`; the default budget, {:.2} cm, is the shipped tracker \
         policy's largest position error on 100 calibration crossings of seed 1. \
         \"Planned-only\" flies the same forests as `eval replanner` does, with the same d_safe; \
         at budget 0 it is the `crazyflie` policy's own success. Command latencies are in \
         `eval stack`'s own report (they move with the machine's load).\n\n",
        100.0 * DEFAULT_ERROR_BUDGET_M
    );
    let headers = [
        "controller",
        "error budget [cm]",
        "flown success",
        "planned-only",
        "flown collisions",
        "left arena",
        "flown min clearance p1 / p50 [cm]",
        "tracking RMS x / y [cm]",
        "largest position error [cm]",
    ];
    let mut pictured = None;
    // The sweep's rows already flown by the tables above.
    let mut swept: Vec<(f64, StackSummary)> = Vec::new();
    for seed in SEEDS {
        let mut rows = Vec::new();
        for kind in CONTROLLERS {
            for budget in [0.0, DEFAULT_ERROR_BUDGET_M] {
                let (s, flights) = evaluate(kind, budget, episodes, seed).map_err(error)?;
                if seed == SWEEP_SEED && kind == StackController::Ppo {
                    swept.push((budget, s.clone()));
                }
                if pictured.is_none()
                    && seed == PICTURED_SEED
                    && kind == StackController::Ppo
                    && budget > 0.0
                {
                    pictured = flights
                        .iter()
                        .zip(0u64..)
                        .find(|(f, _)| f.success() && f.replans.len() >= 2)
                        .map(|(f, episode)| (f.clone(), episode));
                }
                rows.push(vec![
                    s.controller.clone(),
                    format!("{:.2}", 100.0 * budget),
                    percent(s.success_rate),
                    percent(s.planned_success_rate),
                    s.failures["flown_collision"].to_string(),
                    s.failures["left_arena"].to_string(),
                    format!(
                        "{} / {}",
                        cm(s.min_clearance_m.p1),
                        cm(s.min_clearance_m.p50)
                    ),
                    format!(
                        "{:.2} / {:.2}",
                        100.0 * s.tracking_rms_m[0],
                        100.0 * s.tracking_rms_m[1]
                    ),
                    format!("{:.2}", 100.0 * s.max_position_error_m),
                ]);
            }
        }
        let _ = write!(doc, "### Seed {seed}\n\n{}\n", markdown(&headers, &rows));
    }
    let mut rows = Vec::new();
    for multiple in SWEEP {
        let budget = multiple * DEFAULT_ERROR_BUDGET_M;
        let s = match swept.iter().find(|(b, _)| *b == budget) {
            Some((_, s)) => s.clone(),
            None => {
                evaluate(StackController::Ppo, budget, episodes, SWEEP_SEED)
                    .map_err(error)?
                    .0
            }
        };
        rows.push(vec![
            format!("{:.2} ({multiple} ×)", 100.0 * budget),
            percent(s.success_rate),
            percent(s.planned_success_rate),
            s.failures["flown_collision"].to_string(),
            format!(
                "{} / {}",
                cm(s.min_clearance_m.min),
                cm(s.min_clearance_m.p1)
            ),
        ]);
    }
    let _ = write!(
        doc,
        "### What the error budget buys (`ppo`, seed {SWEEP_SEED})\n\n{}\n",
        markdown(
            &[
                "error budget [cm]",
                "flown success",
                "planned-only",
                "flown collisions",
                "flown min clearance min / p1 [cm]",
            ],
            &rows
        )
    );
    if let Some((flight, episode)) = pictured {
        let world = world(None, DEFAULT_ERROR_BUDGET_M).map_err(error)?;
        let forest = episode_forest(&world.replanner, PICTURED_SEED, episode);
        crate::stack::plot::plot_stack_flight(&world, &forest, &flight, image).map_err(|e| {
            ResultsError::Rerun {
                table: "stack",
                message: format!("{}: {e}", image.display()),
            }
        })?;
        let _ = write!(
            doc,
            "One flight (`ppo`, seed {PICTURED_SEED}, episode {episode}, the default budget; \
             `cargo run --release --bin eval -- stack --seed {PICTURED_SEED} --episodes {} \
             --plot stack.svg --plot-episode {episode}`):\n\n![a stack flight]({link})\n\n",
            episode + 1
        );
    }
    Ok(doc)
}
