//! An SVG picture of one replanner flight: the obstacles (sensed ones darker), the initial and
//! the flown trajectory, and a mark at each replan's position and each inserted knot.

use crate::evaluate::EvaluatedFlight;
use knotfly_envs::bspline::Trajectory;
use knotfly_envs::replanner::{Outcome, ReplannerConfig};
use plotters::prelude::*;
use std::path::Path;

/// Draws `flight` to `path` (SVG).
pub fn plot_flight(
    cfg: &ReplannerConfig,
    flight: &EvaluatedFlight,
    path: &Path,
) -> Result<(), Box<dyn std::error::Error>> {
    let side = cfg.forest.arena_side;
    let root = SVGBackend::new(path, (800, 840)).into_drawing_area();
    root.fill(&WHITE)?;
    let outcome = match flight.report.outcome {
        Outcome::Success => "success".to_string(),
        Outcome::Failure(r) => format!("failure: {}", r.name()),
    };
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
        .build_cartesian_2d(-1.0..side + 1.0, -1.0..side + 1.0)?;
    chart
        .configure_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .draw()?;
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
    chart
        .draw_series(LineSeries::new(
            curve(&flight.report.flown, 0.0, flight.report.u_end.max(1e-9)),
            RED.stroke_width(2),
        ))?
        .label("flown")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], RED.stroke_width(2)));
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
        .filter_map(|r| {
            let t = r.after.as_ref()?;
            t.spline.point(r.u_bar).ok().map(|p| (p.x, p.y))
        })
        .collect();
    chart
        .draw_series(knots.iter().map(|&p| Circle::new(p, 4, GREEN.filled())))?
        .label("inserted knot p(ū)")
        .legend(|(x, y)| Circle::new((x + 8, y), 4, GREEN.filled()));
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
