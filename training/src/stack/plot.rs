//! An SVG picture of one stack flight: the replanner's picture of the forest, the plans and
//! each replan (`replanner::plot`), with the path the vehicle flew over it and where the flight
//! stopped and why.

use super::flight::{StackFlight, StackWorld};
use crate::replanner::eval::EvaluatedFlight;
use crate::replanner::plot::{Overlay, Stop, plot_flights};
use knotfly_envs::forest::Forest;
use knotfly_envs::replanner::{FlightReport, Outcome};
use plotters::style::RGBColor;
use std::path::Path;

/// Draws `flight`, flown in `forest`, to `path` (SVG).
pub fn plot_stack_flight(
    world: &StackWorld,
    forest: &Forest,
    flight: &StackFlight,
    path: &Path,
) -> Result<(), Box<dyn std::error::Error>> {
    let end = flight.path.last().map_or(0.0, |s| s.time_s);
    let drawn = EvaluatedFlight {
        episode: 0,
        forest: forest.clone(),
        report: FlightReport {
            initial: flight.initial.clone(),
            flown: flight.plan.clone(),
            // The stack judges the flown path; the plan is drawn up to where the flight ended.
            outcome: Outcome::Success,
            replans: flight.replans.clone(),
            u_end: (end / flight.plan.duration()).clamp(0.0, 1.0),
            forest_length_m: flight.forest_length_m,
        },
    };
    let flown = Overlay {
        label: "flown (the vehicle)".to_string(),
        color: RGBColor(20, 20, 20),
        width: 1,
        lines: vec![
            flight
                .path
                .iter()
                .map(|s| (s.flown[0], s.flown[1]))
                .collect(),
        ],
    };
    let at = flight
        .path
        .last()
        .map_or((forest.start.x, forest.start.y), |s| {
            (s.flown[0], s.flown[1])
        });
    let stop = Stop {
        at,
        outcome: flight
            .failure
            .map_or("success".to_string(), |f| f.name().to_string()),
    };
    plot_flights(
        &world.planning(),
        &drawn,
        "planned (the last plan)",
        None,
        &[flown],
        Some(stop),
        path,
    )
}
