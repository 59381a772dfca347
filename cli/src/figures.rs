//! SVG charts (plotters' SVG backend: text is written as SVG `<text>`, so no system fonts are
//! needed to draw or to view them).

use std::path::Path;

use anyhow::{Result, anyhow};
use plotters::prelude::*;

/// One series of a chart: points `(x, y, error bar half-width)`.
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64, f64)>,
    /// Filled markers joined by a line (computed) or hollow markers with a dashed look
    /// (reference values).
    pub filled: bool,
    /// Index into the palette, so that the same gamma has the same colour in both styles.
    pub colour: usize,
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// Axis scaling of a chart.
#[derive(Clone, Copy)]
pub enum Axes {
    Linear,
    LogLog,
}

/// Where the legend goes: the corner the chart's points leave empty.
#[derive(Clone, Copy, Debug)]
pub enum Legend {
    UpperRight,
    UpperLeft,
}

fn range(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite() && (!log || *v > 0.0)) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (if log { 1e-3 } else { 0.0 }, 1.0);
    }
    if log {
        (lo / 1.5, hi * 1.5)
    } else {
        let pad = ((hi - lo) * 0.08).max(1e-3 * hi.abs().max(1e-12));
        (lo - pad, hi + pad)
    }
}

/// An axis label: plain decimals from 0.001 to 10^4 (at most four significant digits, no
/// trailing zeros), `1e-5` style beyond, so that a log axis over many decades stays readable.
fn tick(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        "0".into()
    } else if (1e-3..1e4).contains(&a) {
        let digits = (3 - a.log10().floor() as i32).clamp(0, 6) as usize;
        let s = format!("{v:.digits$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        format!("{v:.0e}")
    }
}

/// Draws `series` into an SVG file.
pub fn chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    (axes, legend): (Axes, Legend),
    series: &[Series],
) -> Result<()> {
    let err = |e: &dyn std::fmt::Display| anyhow!("drawing {}: {e}", path.display());
    let log = matches!(axes, Axes::LogLog);
    let legend_at = match legend {
        Legend::UpperRight => SeriesLabelPosition::UpperRight,
        Legend::UpperLeft => SeriesLabelPosition::UpperLeft,
    };
    let xs = range(
        series.iter().flat_map(|s| s.points.iter().map(|p| p.0)),
        log,
    );
    let ys = range(
        series
            .iter()
            .flat_map(|s| s.points.iter().flat_map(|p| [p.1 - p.2, p.1 + p.2])),
        log,
    );
    let root = SVGBackend::new(path, (760, 540)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut builder = ChartBuilder::on(&root);
    builder
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(64);
    macro_rules! draw {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc(x_label)
                .y_desc(y_label)
                .x_label_formatter(&|v| tick(*v))
                .y_label_formatter(&|v| tick(*v))
                .draw()
                .map_err(|e| err(&e))?;
            for s in series {
                let colour = PALETTE[s.colour % PALETTE.len()];
                let pts: Vec<(f64, f64)> = s.points.iter().map(|p| (p.0, p.1)).collect();
                if s.filled {
                    chart
                        .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)))
                        .map_err(|e| err(&e))?
                        .label(s.name.clone())
                        .legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                        });
                    chart
                        .draw_series(
                            pts.iter()
                                .map(|&(x, y)| Circle::new((x, y), 4, colour.filled())),
                        )
                        .map_err(|e| err(&e))?;
                    chart
                        .draw_series(s.points.iter().filter(|p| p.2 > 0.0).map(|&(x, y, e)| {
                            PathElement::new(vec![(x, y - e), (x, y + e)], colour.stroke_width(1))
                        }))
                        .map_err(|e| err(&e))?;
                } else {
                    chart
                        .draw_series(
                            pts.iter()
                                .map(|&(x, y)| Cross::new((x, y), 5, colour.stroke_width(1))),
                        )
                        .map_err(|e| err(&e))?
                        .label(s.name.clone())
                        .legend(move |(x, y)| Cross::new((x + 9, y), 5, colour.stroke_width(1)));
                }
            }
            chart
                .configure_series_labels()
                .position(legend_at)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(|e| err(&e))?;
        }};
    }
    if log {
        draw!(
            builder
                .build_cartesian_2d((xs.0..xs.1).log_scale(), (ys.0..ys.1).log_scale())
                .map_err(|e| err(&e))?
        );
    } else {
        draw!(
            builder
                .build_cartesian_2d(xs.0..xs.1, ys.0..ys.1)
                .map_err(|e| err(&e))?
        );
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::tick;

    #[test]
    fn ticks_read_as_numbers_over_many_decades() {
        let cases = [
            (1e-6, "1e-6"),
            (9.999999999999999e-6, "1e-5"),
            (0.001, "0.001"),
            (0.09999999999999999, "0.1"),
            (0.05, "0.05"),
            (1.0, "1"),
            (2.5, "2.5"),
            (100.0, "100"),
            (0.0, "0"),
            (-0.02, "-0.02"),
            (2e4, "2e4"),
        ];
        for (v, text) in cases {
            assert_eq!(tick(v), text, "{v}");
        }
    }
}
