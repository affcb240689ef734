//! Plots of `incise stress`: per-stage time per interaction loop (cut mode), and time
//! per step against mesh size (scaling mode). Each falls back to a plot without text on
//! a machine without fonts.

use std::path::Path;

use incise_measure::stress::{CutRunReport, LoopSample, ScalingReport, ScalingRow};
use plotters::prelude::*;

const W: u32 = 1100;
const H: u32 = 700;

const COLORS: [RGBColor; 6] = [
    RGBColor(60, 60, 60),
    RGBColor(228, 26, 28),
    RGBColor(55, 126, 184),
    RGBColor(77, 175, 74),
    RGBColor(152, 78, 163),
    RGBColor(255, 127, 0),
];

/// A named series of (x, y) points.
type Series = (String, Vec<(f64, f64)>);

fn write_rgb(path: &Path, buffer: &[u8]) -> anyhow::Result<()> {
    incise_tools::render::write_rgb_png(path, W, H, buffer)
}

/// Per-stage time of every interaction loop against the loop index (log y).
pub fn draw_loops(path: &Path, r: &CutRunReport) -> anyhow::Result<()> {
    let pick = |f: fn(&LoopSample) -> f64| -> Vec<(f64, f64)> {
        r.per_loop
            .iter()
            .enumerate()
            .map(|(i, l)| (i as f64, f(l).max(1e-4)))
            .collect()
    };
    let series: Vec<Series> = vec![
        ("interaction loop".into(), pick(|l| l.loop_ms)),
        ("object update (dynamics)".into(), pick(|l| l.dynamics_ms)),
        ("collision detection".into(), pick(|l| l.collision_ms)),
        ("time to cut".into(), pick(|l| l.cut_ms)),
    ];
    let title = format!(
        "incise stress: {} ({}, {}, {} thread(s)), {} primitives cut",
        r.mesh, r.kind, r.integrator, r.threads, r.primitives_cut
    );
    let x1 = r.per_loop.len().max(2) as f64;
    draw(
        path,
        &Plot {
            title: &title,
            xdesc: "interaction loop",
            ydesc: "ms",
            xr: (0.0, x1),
            logx: false,
            series: &series,
        },
    )
}

/// Time per step of each stage against tets (log-log), one series per stage and thread count.
pub fn draw_scaling(path: &Path, r: &ScalingReport) -> anyhow::Result<()> {
    let mut series: Vec<Series> = Vec::new();
    for &t in &r.thread_counts {
        let rows: Vec<_> = r.rows.iter().filter(|x| x.threads == t).collect();
        let s = |f: fn(&ScalingRow) -> f64| -> Vec<(f64, f64)> {
            rows.iter().map(|x| (x.tets as f64, f(x).max(1e-4))).collect()
        };
        series.push((format!("dynamics step, {t} thread(s)"), s(|x| x.dynamics_ms)));
        series.push((format!("BVH refit, {t} thread(s)"), s(|x| x.refit_ms)));
        series.push((format!("swept query, {t} thread(s)"), s(|x| x.query_ms)));
    }
    let x0 = r.rows.iter().map(|x| x.tets as f64).fold(f64::MAX, f64::min);
    let x1 = r.rows.iter().map(|x| x.tets as f64).fold(1.0, f64::max);
    draw(
        path,
        &Plot {
            title: "incise stress --scaling: time per step against mesh size",
            xdesc: "tets",
            ydesc: "ms per step",
            xr: (x0.min(x1) / 1.3, x1 * 1.3),
            logx: true,
            series: &series,
        },
    )
}

/// What one plot shows: its title, axis labels, x range and scale (y is always log),
/// and its series.
struct Plot<'a> {
    title: &'a str,
    xdesc: &'a str,
    ydesc: &'a str,
    /// The x range.
    xr: (f64, f64),
    /// Whether x is on a log scale.
    logx: bool,
    series: &'a [Series],
}

/// Draws `plot` to the PNG `path` (without text when no font is found).
fn draw(path: &Path, plot: &Plot<'_>) -> anyhow::Result<()> {
    let mut buffer = vec![255u8; (W * H * 3) as usize];
    if draw_into(&mut buffer, plot, true).is_err() {
        buffer.fill(255);
        draw_into(&mut buffer, plot, false)?;
    }
    write_rgb(path, &buffer)
}

/// Draws `plot` into the RGB `buffer`, with its text when `text`.
fn draw_into(buffer: &mut [u8], plot: &Plot<'_>, text: bool) -> anyhow::Result<()> {
    let Plot {
        title,
        xdesc,
        ydesc,
        xr: (x0, x1),
        logx,
        series,
    } = *plot;
    let ys = series.iter().flat_map(|s| s.1.iter().map(|p| p.1));
    let (y0, y1) = ys.fold((f64::MAX, f64::MIN), |(a, b), y| (a.min(y), b.max(y)));
    let (y0, y1) = if y0 <= y1 {
        (y0 / 2.0, y1 * 2.0)
    } else {
        (1e-3, 1.0)
    };
    let root = BitMapBackend::with_buffer(buffer, (W, H)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut builder = ChartBuilder::on(&root);
    builder.margin(20);
    if text {
        builder
            .caption(title, ("sans-serif", 22))
            .x_label_area_size(50)
            .y_label_area_size(70);
    }
    let mut chart = if logx {
        let mut c = builder.build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())?;
        plot_series(&mut c, xdesc, ydesc, series, text)?;
        return finish(root);
    } else {
        builder.build_cartesian_2d(x0..x1, (y0..y1).log_scale())?
    };
    plot_series(&mut chart, xdesc, ydesc, series, text)?;
    finish(root)
}

fn finish(root: DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>) -> anyhow::Result<()> {
    root.present()?;
    Ok(())
}

fn plot_series<'a, X, Y>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>,
    xdesc: &str,
    ydesc: &str,
    series: &[Series],
    text: bool,
) -> anyhow::Result<()>
where
    X: Ranged<ValueType = f64> + plotters::coord::ranged1d::ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + plotters::coord::ranged1d::ValueFormatter<f64>,
{
    let mut mesh = chart.configure_mesh();
    if text {
        mesh.x_desc(xdesc).y_desc(ydesc);
    } else {
        mesh.disable_x_mesh().disable_y_mesh().x_labels(0).y_labels(0);
    }
    mesh.draw()?;
    for (i, (name, pts)) in series.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let dashed = i >= COLORS.len();
        let s = chart.draw_series(LineSeries::new(
            pts.clone(),
            color.stroke_width(if dashed { 1 } else { 2 }),
        ))?;
        if text {
            s.label(name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        }
        if pts.len() <= 16 {
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))?;
        }
    }
    if text {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperLeft)
            .draw()?;
    }
    Ok(())
}
