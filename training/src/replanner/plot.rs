//! An SVG picture of one replanner flight: the forest's square and its obstacles (sensed ones
//! darker), the run-up and the run-out, the initial and the flown trajectory, at each replan the
//! vehicle's position, its sensor's sector and the inserted knot, and where a failed flight
//! stopped and why.

use super::eval::EvaluatedFlight;
use knotfly_envs::bspline::Trajectory;
use knotfly_envs::replanner::{FlightReport, Outcome, ReplannerConfig};
use plotters::prelude::*;
use std::path::Path;

/// Draws `flight` to `path` (SVG).
pub fn plot_flight(
    cfg: &ReplannerConfig,
    flight: &EvaluatedFlight,
    path: &Path,
) -> Result<(), Box<dyn std::error::Error>> {
    plot_flights(cfg, flight, "flown", None, &[], None, path)
}

/// Where and why a flight stopped, when the caller judges it (the stack judges the flown path,
/// not the plan): drawn in place of the plan's own outcome.
#[derive(Debug, Clone)]
pub struct Stop {
    /// Forest frame, metres.
    pub at: (f64, f64),
    /// "success", or the failure reason.
    pub outcome: String,
}

/// Polylines drawn over a flight's picture (a planner's tree, a trajectory it found), under one
/// legend entry.
#[derive(Debug, Clone)]
pub struct Overlay {
    pub label: String,
    pub color: RGBColor,
    pub width: u32,
    pub lines: Vec<Vec<(f64, f64)>>,
}

/// Draws `flight` to `path` (SVG), its flown plan labelled `label`, beside it the flown plan of
/// `other` (a label and another flight of the same forest), where it stopped marked (at `stop`
/// when the caller judges it), and the `overlays` under the flown plan.
pub fn plot_flights(
    cfg: &ReplannerConfig,
    flight: &EvaluatedFlight,
    label: &str,
    other: Option<(&str, &FlightReport)>,
    overlays: &[Overlay],
    stop: Option<Stop>,
    path: &Path,
) -> Result<(), Box<dyn std::error::Error>> {
    let forest = &flight.forest;
    let side = forest.side;
    let root = SVGBackend::new(path, (840, 840)).into_drawing_area();
    root.fill(&WHITE)?;
    let stop = stop.or_else(|| match flight.report.outcome {
        Outcome::Success => None,
        Outcome::Failure(reason) => {
            let p = flight.report.flown.spline.point(flight.report.u_end).ok()?;
            Some(Stop {
                at: (p.x, p.y),
                outcome: reason.name().to_string(),
            })
        }
    });
    let outcome = match &stop {
        None => "success".to_string(),
        Some(s) if s.outcome == "success" => "success".to_string(),
        Some(s) => format!("failure: {}", s.outcome),
    };
    // A square view holding the square, the start and the goal.
    let xs = [0.0, side, forest.start.x, forest.goal.x];
    let ys = [0.0, side, forest.start.y, forest.goal.y];
    let (lo_x, hi_x) = (fold(&xs, f64::min), fold(&xs, f64::max));
    let (lo_y, hi_y) = (fold(&ys, f64::min), fold(&ys, f64::max));
    let half = 0.5 * (hi_x - lo_x).max(hi_y - lo_y) + 1.0;
    let (mid_x, mid_y) = (0.5 * (lo_x + hi_x), 0.5 * (lo_y + hi_y));
    let title = format!(
        "episode {} · {} replans · {}",
        flight.episode,
        flight.report.replans.len(),
        outcome
    );
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(16)
        .x_label_area_size(36)
        .y_label_area_size(44)
        .build_cartesian_2d(mid_x - half..mid_x + half, mid_y - half..mid_y + half)?;
    chart
        .configure_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .draw()?;
    let square = vec![
        (0.0, 0.0),
        (side, 0.0),
        (side, side),
        (0.0, side),
        (0.0, 0.0),
    ];
    chart
        .draw_series(std::iter::once(PathElement::new(square, BLACK)))?
        .label("forest square")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK));
    let ends = [(forest.start, forest.entry), (forest.exit, forest.goal)];
    let run = RGBColor(230, 150, 0).stroke_width(4);
    chart
        .draw_series(
            ends.iter()
                .map(|(a, b)| PathElement::new(vec![(a.x, a.y), (b.x, b.y)], run)),
        )?
        .label("run-up and run-out")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], run));
    let sector = RGBColor(0, 150, 200);
    chart
        .draw_series(flight.report.replans.iter().filter_map(|r| {
            let wedge = sensor_sector(cfg, &r.before, r.u0)?;
            Some(Polygon::new(wedge, sector.mix(0.15).filled()))
        }))?
        .label("sensor sector at each replan")
        .legend(move |(x, y)| {
            Rectangle::new([(x, y - 5), (x + 16, y + 5)], sector.mix(0.3).filled())
        });
    let sensed: Vec<_> = flight
        .report
        .replans
        .iter()
        .flat_map(|r| r.sensed.iter().map(|o| (o.center.x, o.center.y)))
        .collect();
    // Obstacles: a polygon per disc so the radius is to scale.
    for o in &flight.forest.obstacles {
        let seen = sensed
            .iter()
            .any(|&(x, y)| (x - o.center.x).abs() < 1e-12 && (y - o.center.y).abs() < 1e-12);
        let color = if seen {
            RGBColor(90, 90, 90)
        } else {
            RGBColor(190, 190, 190)
        };
        let disc: Vec<(f64, f64)> = (0..32)
            .map(|k| {
                let a = k as f64 / 32.0 * std::f64::consts::TAU;
                (
                    o.center.x + o.radius * a.cos(),
                    o.center.y + o.radius * a.sin(),
                )
            })
            .collect();
        chart.draw_series(std::iter::once(Polygon::new(disc, color.filled())))?;
    }
    chart
        .draw_series(LineSeries::new(
            curve(&flight.report.initial, 0.0, 1.0),
            BLUE.mix(0.5),
        ))?
        .label("initial plan")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLUE.mix(0.5)));
    for overlay in overlays {
        let style = overlay.color.stroke_width(overlay.width);
        chart
            .draw_series(
                overlay
                    .lines
                    .iter()
                    .map(|line| PathElement::new(line.clone(), style)),
            )?
            .label(overlay.label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], style));
    }
    chart
        .draw_series(LineSeries::new(
            curve(&flight.report.flown, 0.0, flight.report.u_end.max(1e-9)),
            RED.stroke_width(2),
        ))?
        .label(label)
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], RED.stroke_width(2)));
    if let Some((name, report)) = other {
        let purple = RGBColor(130, 40, 170);
        chart
            .draw_series(LineSeries::new(
                curve(&report.flown, 0.0, report.u_end.max(1e-9)),
                purple.stroke_width(2),
            ))?
            .label(name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 16, y)], purple.stroke_width(2))
            });
        if let Outcome::Failure(reason) = report.outcome
            && let Ok(p) = report.flown.spline.point(report.u_end)
        {
            chart.draw_series([
                Cross::new((p.x, p.y), 9, purple.stroke_width(3)).into_dyn(),
                Text::new(
                    format!("{name} stopped: {}", reason.name()),
                    (p.x, p.y),
                    ("sans-serif", 16).into_font().color(&purple),
                )
                .into_dyn(),
            ])?;
        }
    }
    let marks: Vec<(f64, f64)> = flight
        .report
        .replans
        .iter()
        .filter_map(|r| r.before.spline.point(r.u0).ok().map(|p| (p.x, p.y)))
        .collect();
    chart
        .draw_series(
            marks
                .iter()
                .map(|&p| TriangleMarker::new(p, 7, BLACK.filled())),
        )?
        .label("replan (vehicle position)")
        .legend(|(x, y)| TriangleMarker::new((x + 8, y), 5, BLACK.filled()));
    let knots: Vec<(f64, f64)> = flight
        .report
        .replans
        .iter()
        .filter_map(|r| Some((r.after.as_ref()?, r)))
        .flat_map(|(t, r)| {
            // A plan-level replan may insert several knots, a knot decision inserts ū.
            let inserted = r.plan_level_knots.clone().unwrap_or_else(|| vec![r.u_bar]);
            inserted
                .into_iter()
                .filter_map(|u| t.spline.point(u).ok().map(|p| (p.x, p.y)))
        })
        .collect();
    chart
        .draw_series(knots.iter().map(|&p| Circle::new(p, 4, GREEN.filled())))?
        .label("inserted knots")
        .legend(|(x, y)| Circle::new((x + 8, y), 4, GREEN.filled()));
    if let Some(Stop { at, outcome }) = stop.filter(|s| s.outcome != "success") {
        chart.draw_series([
            Cross::new(at, 9, RED.stroke_width(3)).into_dyn(),
            Text::new(
                format!("stopped: {outcome}"),
                at,
                ("sans-serif", 16).into_font().color(&RED),
            )
            .into_dyn(),
        ])?;
    }
    for (p, label) in [(flight.forest.start, "start"), (flight.forest.goal, "goal")] {
        chart.draw_series(std::iter::once(Text::new(
            label,
            (p.x, p.y),
            ("sans-serif", 16).into_font(),
        )))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;
    root.present()?;
    Ok(())
}

fn curve(t: &Trajectory, from: f64, to: f64) -> Vec<(f64, f64)> {
    (0..=400)
        .filter_map(|k| {
            let u = from + (to - from) * k as f64 / 400.0;
            t.spline.point(u.clamp(0.0, 1.0)).ok().map(|p| (p.x, p.y))
        })
        .collect()
}

fn fold(values: &[f64], pick: fn(f64, f64) -> f64) -> f64 {
    values.iter().copied().reduce(pick).unwrap_or(0.0)
}

/// The sensor's sector (docs/replanner.md, "World") from the vehicle's position on `plan` at
/// `u`, looking along its velocity, as a polygon.
fn sensor_sector(cfg: &ReplannerConfig, plan: &Trajectory, u: f64) -> Option<Vec<(f64, f64)>> {
    let mut state = [knotfly_envs::bspline::Point::zeros(); 2];
    plan.state_at(u, &mut state).ok()?;
    let [p, v] = state;
    let heading = v.y.atan2(v.x);
    let half = 0.5 * cfg.sensor.fov_deg.to_radians();
    let range = cfg.sensor.range;
    let arc = (0..=16).map(|k| {
        let a = heading - half + 2.0 * half * k as f64 / 16.0;
        (p.x + range * a.cos(), p.y + range * a.sin())
    });
    Some(std::iter::once((p.x, p.y)).chain(arc).collect())
}
