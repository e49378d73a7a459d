//! An SVG picture of one tracked trajectory (thesis Fig. 4.5 style): the reference and each
//! controller's flown path in the plane, and each controller's position error over time.

use super::eval::EpisodeResult;
use plotters::prelude::*;
use std::path::Path;

const COLORS: [RGBColor; 6] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// Draws the recorded episodes `runs` (controller name, result with a trace; all on the same
/// trajectory) to `path`.
pub fn plot_tracking(
    runs: &[(String, EpisodeResult)],
    path: &Path,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = SVGBackend::new(path, (1400, 680)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(680);
    let episode = runs.first().map(|(_, r)| r.episode).unwrap_or(0);

    let mut path_chart = ChartBuilder::on(&left)
        .caption(
            format!("episode {episode}: reference and flown paths"),
            ("sans-serif", 20),
        )
        .margin(16)
        .x_label_area_size(36)
        .y_label_area_size(44)
        .build_cartesian_2d(-0.25..4.25, -0.25..4.25)?;
    path_chart
        .configure_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .draw()?;
    if let Some(trace) = runs.first().and_then(|(_, r)| r.trace.as_ref()) {
        path_chart
            .draw_series(LineSeries::new(
                trace.iter().map(|p| (p.reference[0], p.reference[1])),
                BLACK.stroke_width(2),
            ))?
            .label("reference")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK.stroke_width(2)));
    }
    for (k, (name, r)) in runs.iter().enumerate() {
        let color = COLORS[k % COLORS.len()];
        if let Some(trace) = &r.trace {
            path_chart
                .draw_series(LineSeries::new(
                    trace.iter().map(|p| (p.position[0], p.position[1])),
                    color.stroke_width(1),
                ))?
                .label(name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
        }
    }
    path_chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;

    let t_end = runs
        .iter()
        .filter_map(|(_, r)| r.trace.as_ref()?.last().map(|p| p.time))
        .fold(0.1, f64::max);
    let e_max = runs
        .iter()
        .filter_map(|(_, r)| r.trace.as_ref())
        .flatten()
        .map(|p| p.errors[0].hypot(p.errors[1]) * 100.0)
        .fold(1.0, f64::max);
    let mut err_chart = ChartBuilder::on(&right)
        .caption("position error ‖(Pₓ−x, P_y−y)‖", ("sans-serif", 20))
        .margin(16)
        .x_label_area_size(36)
        .y_label_area_size(52)
        .build_cartesian_2d(0.0..t_end, 0.0..e_max * 1.05)?;
    err_chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("error [cm]")
        .draw()?;
    for (k, (name, r)) in runs.iter().enumerate() {
        let color = COLORS[k % COLORS.len()];
        if let Some(trace) = &r.trace {
            err_chart
                .draw_series(LineSeries::new(
                    trace
                        .iter()
                        .map(|p| (p.time, p.errors[0].hypot(p.errors[1]) * 100.0)),
                    color.stroke_width(1),
                ))?
                .label(name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
        }
    }
    err_chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    root.present()?;
    Ok(())
}
