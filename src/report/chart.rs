//! One small chart vocabulary shared by every figure: a panel with bands,
//! lines and points, drawn into a plotters drawing area.

use plotters::coord::Shift;
use plotters::prelude::*;

/// Something drawn in a panel.
pub enum Series<'a> {
    /// A filled band between two curves.
    Band {
        /// x values.
        x: &'a [f64],
        /// Lower edge.
        lower: &'a [f64],
        /// Upper edge.
        upper: &'a [f64],
        /// Colour.
        color: RGBColor,
    },
    /// A polyline.
    Line {
        /// x values.
        x: &'a [f64],
        /// y values.
        y: &'a [f64],
        /// Colour.
        color: RGBColor,
        /// Legend label (empty: none).
        label: String,
    },
    /// Dots.
    Points {
        /// (x, y) pairs.
        points: &'a [[f64; 2]],
        /// Colour.
        color: RGBColor,
        /// Legend label (empty: none).
        label: String,
    },
    /// A horizontal reference line.
    Level {
        /// y value.
        y: f64,
        /// Colour.
        color: RGBColor,
        /// Legend label.
        label: String,
    },
}

/// The palette: colour-blind safe (Okabe-Ito).
pub const PALETTE: [RGBColor; 7] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(120, 120, 120),
];

/// Axis extent of every value the series draw, padded by 5%.
fn extent<'a>(series: &[Series<'a>], y: bool) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    let mut take = |v: f64| {
        if v.is_finite() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    };
    for s in series {
        match s {
            Series::Band {
                x, lower, upper, ..
            } => {
                if y {
                    lower.iter().chain(upper.iter()).for_each(|&v| take(v));
                } else {
                    x.iter().for_each(|&v| take(v));
                }
            }
            Series::Line { x, y: ys, .. } => {
                (if y { *ys } else { *x }).iter().for_each(|&v| take(v))
            }
            Series::Points { points, .. } => points
                .iter()
                .for_each(|p| take(if y { p[1] } else { p[0] })),
            Series::Level { y: level, .. } => {
                if y {
                    take(*level)
                }
            }
        }
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad, hi + pad)
}

/// Draws one panel. `y_range` clips the y axis (None: fit the data).
pub fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    x_label: &str,
    y_label: &str,
    y_range: Option<(f64, f64)>,
    series: &[Series<'_>],
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let (x0, x1) = extent(series, false);
    let (y0, y1) = y_range.unwrap_or_else(|| extent(series, true));
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 15))
        .margin(6)
        .x_label_area_size(32)
        .y_label_area_size(46)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style(("sans-serif", 11))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    let mut legend = false;
    for s in series {
        legend |= draw(&mut chart, s, (x0, x1), (y0, y1))?;
    }
    if legend {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(200, 200, 200))
            .label_font(("sans-serif", 10))
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

/// Draws one series; true when it added a legend entry.
fn draw<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    s: &Series<'_>,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> Result<bool, String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let clip = |v: f64| v.clamp(y0, y1);
    let mut labelled = false;
    match s {
        Series::Band {
            x,
            lower,
            upper,
            color,
        } => {
            let mut outline: Vec<(f64, f64)> = x
                .iter()
                .zip(upper.iter())
                .map(|(&a, &b)| (a, clip(b)))
                .collect();
            outline.extend(
                x.iter()
                    .zip(lower.iter())
                    .rev()
                    .map(|(&a, &b)| (a, clip(b))),
            );
            chart
                .draw_series(std::iter::once(Polygon::new(
                    outline,
                    color.mix(0.18).filled(),
                )))
                .map_err(err)?;
        }
        Series::Line { x, y, color, label } => {
            let drawn = chart
                .draw_series(LineSeries::new(
                    // Undefined values (a precision with nothing predicted High) are gaps.
                    x.iter()
                        .zip(y.iter())
                        .filter(|(_, b)| b.is_finite())
                        .map(|(&a, &b)| (a, clip(b))),
                    color.stroke_width(2),
                ))
                .map_err(err)?;
            if !label.is_empty() {
                let c = *color;
                drawn.label(label.as_str()).legend(move |(lx, ly)| {
                    PathElement::new(vec![(lx, ly), (lx + 16, ly)], c.stroke_width(2))
                });
                labelled = true;
            }
        }
        Series::Points {
            points,
            color,
            label,
        } => {
            let c = *color;
            let drawn = chart
                .draw_series(
                    points
                        .iter()
                        .filter(|p| p[1] >= y0 && p[1] <= y1)
                        .map(move |p| Circle::new((p[0], p[1]), 2, c.mix(0.7).filled())),
                )
                .map_err(err)?;
            if !label.is_empty() {
                drawn
                    .label(label.as_str())
                    .legend(move |(lx, ly)| Circle::new((lx + 8, ly), 3, c.filled()));
                labelled = true;
            }
        }
        Series::Level { y, color, label } => {
            let c = *color;
            let drawn = chart
                .draw_series(LineSeries::new(vec![(x0, *y), (x1, *y)], c.stroke_width(1)))
                .map_err(err)?;
            drawn
                .label(label.as_str())
                .legend(move |(lx, ly)| PathElement::new(vec![(lx, ly), (lx + 16, ly)], c));
            labelled = true;
        }
    }
    Ok(labelled)
}
