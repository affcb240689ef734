//! The log-log plot of error against cost.

use std::path::Path;

use incise_measure::tradeoff::RunReport;
use plotters::coord::combinators::LogCoord;
use plotters::prelude::*;

const COLORS: [RGBColor; 8] = [
    RGBColor(228, 26, 28),
    RGBColor(55, 126, 184),
    RGBColor(77, 175, 74),
    RGBColor(152, 78, 163),
    RGBColor(255, 127, 0),
    RGBColor(166, 86, 40),
    RGBColor(247, 129, 191),
    RGBColor(60, 60, 60),
];

/// Draws every non-diverged run (error against cost, log-log), one colour per
/// integrator and one marker per problem; with `text` false no text is drawn (for
/// machines without fonts).
pub fn draw(
    path: &Path,
    runs: &[(usize, &RunReport)],
    integrators: &[&str],
    problems: &[&str],
    text: bool,
) -> anyhow::Result<()> {
    let pts: Vec<Point> = runs
        .iter()
        .filter(|(_, r)| !r.diverged && r.max_error > 0.0 && r.cost_ns_per_node_step > 0.0)
        .map(|(p, r)| {
            let i = integrators.iter().position(|n| *n == r.integrator).unwrap_or(0);
            (*p, i, r.cost_ns_per_node_step, r.max_error)
        })
        .collect();
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(_, _, c, e) in &pts {
        x0 = x0.min(c);
        x1 = x1.max(c);
        y0 = y0.min(e);
        y1 = y1.max(e);
    }
    if pts.is_empty() {
        (x0, x1, y0, y1) = (1.0, 10.0, 1e-6, 1.0);
    }
    let mut buffer = vec![255u8; (W * H * 3) as usize];
    draw_into(&mut buffer, &pts, (x0, x1, y0, y1), integrators, problems, text)?;
    incise_tools::render::write_rgb_png(path, W, H, &buffer)
}

const W: u32 = 1100;
const H: u32 = 750;

/// A run's point: problem index, integrator index, cost, error.
type Point = (usize, usize, f64, f64);

/// The log-log chart the runs are drawn on.
type Chart<'a> = ChartContext<'a, BitMapBackend<'a>, Cartesian2d<LogCoord<f64>, LogCoord<f64>>>;

/// Draws the points into the RGB `buffer` over the box `(x0, x1, y0, y1)` (padded), with
/// the text when `text`.
fn draw_into(
    buffer: &mut [u8],
    pts: &[Point],
    (x0, x1, y0, y1): (f64, f64, f64, f64),
    integrators: &[&str],
    problems: &[&str],
    text: bool,
) -> anyhow::Result<()> {
    let root = BitMapBackend::with_buffer(buffer, (W, H)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut builder = ChartBuilder::on(&root);
    builder.margin(20);
    if text {
        builder
            .caption("incise tradeoff: max position error vs cost", ("sans-serif", 24))
            .x_label_area_size(50)
            .y_label_area_size(80);
    }
    let mut chart =
        builder.build_cartesian_2d((x0 / 1.5..x1 * 1.5).log_scale(), (y0 / 3.0..y1 * 3.0).log_scale())?;
    draw_mesh(&mut chart, text)?;
    for (ii, name) in integrators.iter().enumerate() {
        for (pi, _) in problems.iter().enumerate() {
            draw_line(&mut chart, pts, (ii, name), pi, text)?;
        }
    }
    if text {
        draw_legends(&mut chart, &root, problems)?;
    }
    root.present()?;
    Ok(())
}

/// The integrators' legend (upper right) and the problems' markers (below the chart).
fn draw_legends(
    chart: &mut Chart<'_>,
    root: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    problems: &[&str],
) -> anyhow::Result<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    let names = problems
        .iter()
        .zip(["circle", "triangle", "cross"])
        .map(|(p, m)| format!("{m}: {p}"))
        .collect::<Vec<_>>()
        .join("   ");
    root.draw(&Text::new(names, (100, 725), ("sans-serif", 16)))?;
    Ok(())
}

/// The grid and axis labels (neither without `text`).
fn draw_mesh(chart: &mut Chart<'_>, text: bool) -> anyhow::Result<()> {
    let mut mesh = chart.configure_mesh();
    if text {
        mesh.x_desc("cost (ns per node per step)")
            .y_desc("max node position error")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.0e}"));
    } else {
        mesh.disable_x_mesh().disable_y_mesh().x_labels(0).y_labels(0);
    }
    mesh.draw()?;
    Ok(())
}

/// The line and markers of integrator `ii` (named `name`) on problem `pi`, by cost; the
/// first problem's markers label the integrator in the legend.
fn draw_line(
    chart: &mut Chart<'_>,
    pts: &[Point],
    (ii, name): (usize, &str),
    pi: usize,
    text: bool,
) -> anyhow::Result<()> {
    let color = COLORS[ii % COLORS.len()];
    let mut line: Vec<(f64, f64)> = pts
        .iter()
        .filter(|p| p.0 == pi && p.1 == ii)
        .map(|p| (p.2, p.3))
        .collect();
    line.sort_by(|a, b| a.0.total_cmp(&b.0));
    chart.draw_series(LineSeries::new(line.clone(), color.stroke_width(1)))?;
    let series = chart.draw_series(line.iter().map(
        |&(x, y)| -> DynElement<'static, BitMapBackend<'_>, (f64, f64)> {
            match pi {
                0 => Circle::new((x, y), 5, color.filled()).into_dyn(),
                1 => TriangleMarker::new((x, y), 6, color.filled()).into_dyn(),
                _ => Cross::new((x, y), 5, color.stroke_width(2)).into_dyn(),
            }
        },
    ))?;
    if text && pi == 0 {
        series
            .label(name)
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, color.filled()));
    }
    Ok(())
}
