//! The evaluations' figures (the paper's Figs. 6-8, 9, 11/12, 13-15, 16).

use plotters::prelude::*;

use super::chart::{PALETTE, Series, panel};
use crate::evaluation::curves::Curve;
use crate::evaluation::leave_one_out::LooReport;
use crate::evaluation::reference_models::ReferenceReport;
use crate::evaluation::risk_classification::RiskReport;
use crate::evaluation::sampling::{
    LAST_SAMPLES, START_SAMPLES, SamplingReport, Strategy, SurfaceRuns, totals,
};
use crate::evaluation::source_count::SourceCountReport;
use crate::evaluation::target_comparison::TargetComparisonReport;
use crate::evaluation::training_range::{THRESHOLDS, TrainingRangeReport};
use crate::samples::Index;

type Drawn = Result<String, String>;

/// Two quantities of one target against a shared x (RMSE and KLD against N;
/// recall and precision against p_th).
struct TargetLines {
    name: String,
    x: Vec<f64>,
    first: Vec<f64>,
    second: Vec<f64>,
}

/// Draws `lines`' first quantity in `areas[0]` and the second in
/// `areas[1]`, one line per target.
fn draw_pair<DB: DrawingBackend>(
    areas: &[DrawingArea<DB, plotters::coord::Shift>],
    lines: &[TargetLines],
    titles: [(&str, &str); 2],
    x_label: &str,
    y_range: Option<(f64, f64)>,
) -> Result<(), String> {
    for (k, (title, y_label)) in titles.iter().enumerate() {
        let series: Vec<Series<'_>> = lines
            .iter()
            .enumerate()
            .map(|(i, t)| Series::Line {
                x: &t.x,
                y: if k == 0 { &t.first } else { &t.second },
                color: PALETTE[i % 7],
                label: t.name.clone(),
            })
            .collect();
        panel(&areas[k], title, x_label, y_label, y_range, &series)?;
    }
    Ok(())
}

fn svg(
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<SVGBackend<'_>, plotters::coord::Shift>) -> Result<(), String>,
) -> Drawn {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        draw(&root)?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(out)
}

fn y_name(index: Index) -> &'static str {
    match index {
        Index::Slip => "slip ratio",
        Index::Power => "power (W)",
    }
}

fn curve_series<'a>(c: &'a Curve, color: RGBColor, label: &str) -> [Series<'a>; 2] {
    [
        Series::Band {
            x: &c.x,
            lower: &c.lower,
            upper: &c.upper,
            color,
        },
        Series::Line {
            x: &c.x,
            y: &c.mean,
            color,
            label: label.to_string(),
        },
    ]
}

/// Reference curves of every surface with their 2-sd bands (Figs. 6/7).
pub fn reference(report: &ReferenceReport, index: Index) -> Drawn {
    let results: Vec<_> = report.results.iter().filter(|r| r.index == index).collect();
    let cols = 3;
    let rows = results.len().div_ceil(cols).max(1);
    svg((1050, 300 * rows as u32), |root| {
        let y_range = (index == Index::Slip).then_some((-0.3, 1.4));
        for (area, r) in root.split_evenly((rows, cols)).iter().zip(&results) {
            let mut series: Vec<Series<'_>> =
                curve_series(&r.curve, PALETTE[0], "mean +/- 2 sd").into();
            series.push(Series::Points {
                points: &r.train,
                color: PALETTE[6],
                label: "train".into(),
            });
            series.push(Series::Points {
                points: &r.test,
                color: PALETTE[1],
                label: "test".into(),
            });
            panel(
                area,
                &r.domain,
                "pitch (deg)",
                y_name(index),
                y_range,
                &series,
            )?;
        }
        Ok(())
    })
}

/// GPR-naive, GPR-conventional and MS-TGPR on each target (Fig. 8; Fig. 16
/// for power). Bands are the central 95% interval from the quantiles.
pub fn target_comparison(report: &TargetComparisonReport) -> Drawn {
    let rows = report.targets.len().max(1);
    svg((1050, 280 * rows as u32), |root| {
        let y_range = (report.index == Index::Slip).then_some((-0.4, 1.5));
        let areas = root.split_evenly((rows, 3));
        for (r, t) in report.targets.iter().enumerate() {
            for (c, curve) in t.curves.iter().enumerate() {
                let mut series: Vec<Series<'_>> =
                    curve_series(curve, PALETTE[c], "mean, 95% interval").into();
                series.push(Series::Points {
                    points: &t.train,
                    color: PALETTE[6],
                    label: "train".into(),
                });
                series.push(Series::Points {
                    points: &t.test,
                    color: PALETTE[1],
                    label: "test".into(),
                });
                let title = format!("{}: {}", t.target, curve.label);
                panel(
                    &areas[r * 3 + c],
                    &title,
                    "pitch (deg)",
                    y_name(report.index),
                    y_range,
                    &series,
                )?;
            }
        }
        Ok(())
    })
}

/// RMSE and KLD against the number of sources (Fig. 9).
pub fn source_count(report: &SourceCountReport) -> Drawn {
    let per_target: Vec<TargetLines> = report
        .targets
        .iter()
        .map(|t| TargetLines {
            name: t.target.clone(),
            x: t.counts.iter().map(|c| c.n_sources as f64).collect(),
            first: t.counts.iter().map(|c| c.rmse_mean).collect(),
            second: t
                .counts
                .iter()
                .map(|c| c.kld_mean.max(1e-3).log10())
                .collect(),
        })
        .collect();
    svg((1000, 380), |root| {
        let areas = root.split_evenly((1, 2));
        draw_pair(
            &areas,
            &per_target,
            [
                ("mean RMSE over source sets", "RMSE"),
                ("mean KLD over source sets", "log10 KLD"),
            ],
            "number of source domains",
            None,
        )?;
        Ok(())
    })
}

/// RMSE and KLD against the maximum training slope, per lam_th (Figs. 11/12).
pub fn training_range(report: &TrainingRangeReport) -> Drawn {
    let cols = report.targets.len().max(1);
    svg((300 * cols as u32, 620), |root| {
        let areas = root.split_evenly((2, cols));
        for (c, t) in report.targets.iter().enumerate() {
            for row in 0..2 {
                let lines: Vec<(String, Vec<f64>, Vec<f64>)> = THRESHOLDS
                    .iter()
                    .map(|&th| {
                        let cells: Vec<_> = t
                            .cells
                            .iter()
                            .filter(|c| c.lambda_threshold == th && c.scores.is_some())
                            .collect();
                        let x = cells.iter().map(|c| c.max_train_deg).collect();
                        let y = cells
                            .iter()
                            .filter_map(|c| {
                                c.scores.map(|s| {
                                    if row == 0 {
                                        s.rmse
                                    } else {
                                        s.kld.max(1e-3).log10()
                                    }
                                })
                            })
                            .collect();
                        let label = if th <= -1.0 {
                            "lam_th -inf".to_string()
                        } else {
                            format!("lam_th {th}")
                        };
                        (label, x, y)
                    })
                    .collect();
                let series: Vec<Series<'_>> = lines
                    .iter()
                    .enumerate()
                    .map(|(i, (label, x, y))| Series::Line {
                        x,
                        y,
                        color: PALETTE[i % 7],
                        label: if c == 0 { label.clone() } else { String::new() },
                    })
                    .collect();
                let y_label = if row == 0 { "RMSE" } else { "log10 KLD" };
                panel(
                    &areas[row * cols + c],
                    &t.target,
                    "max training slope (deg)",
                    y_label,
                    None,
                    &series,
                )?;
            }
        }
        Ok(())
    })
}

/// Test points drawn at 1 (truly High: slip at or above `y_threshold`) and
/// at 0 (truly Low).
fn truth_marks(test: &[[f64; 2]], y_threshold: f64) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
    let (high, low): (Vec<&[f64; 2]>, Vec<&[f64; 2]>) =
        test.iter().partition(|p| p[1] >= y_threshold);
    (
        high.into_iter().map(|p| [p[0], 1.0]).collect(),
        low.into_iter().map(|p| [p[0], 0.0]).collect(),
    )
}

/// Risk probability along the slope with the test points (Fig. 13), and
/// recall and precision against p_th (Fig. 15).
pub fn risk(report: &RiskReport) -> Drawn {
    let cols = report.targets.len().max(1);
    let rates: Vec<TargetLines> = report
        .targets
        .iter()
        .map(|t| TargetLines {
            name: t.target.clone(),
            x: t.thresholds.iter().map(|r| r.p_threshold).collect(),
            first: t
                .thresholds
                .iter()
                .map(|r| r.recall.unwrap_or(f64::NAN))
                .collect(),
            second: t
                .thresholds
                .iter()
                .map(|r| r.precision.unwrap_or(f64::NAN))
                .collect(),
        })
        .collect();
    svg((300 * cols as u32, 640), |root| {
        let (top, bottom) = root.split_vertically(320);
        let top_areas = top.split_evenly((1, cols));
        for (c, t) in report.targets.iter().enumerate() {
            let (high, low) = truth_marks(&t.test, report.y_threshold);
            let series = [
                Series::Line {
                    x: &t.slope,
                    y: &t.p_risk_along_slope,
                    color: PALETTE[0],
                    label: "p_risk".into(),
                },
                Series::Level {
                    y: 0.1,
                    color: PALETTE[1],
                    label: "p_th 0.1".into(),
                },
                Series::Points {
                    points: &high,
                    color: PALETTE[1],
                    label: "test: truly High".into(),
                },
                Series::Points {
                    points: &low,
                    color: PALETTE[2],
                    label: "test: truly Low".into(),
                },
            ];
            let title = format!("{}: P(slip >= {})", t.target, report.y_threshold);
            panel(
                &top_areas[c],
                &title,
                "pitch (deg)",
                "probability",
                Some((-0.05, 1.05)),
                &series,
            )?;
        }
        let bottom_areas = bottom.split_evenly((1, 2));
        draw_pair(
            &bottom_areas,
            &rates,
            [
                ("recall of High against p_th", "recall"),
                ("precision of High against p_th", "precision"),
            ],
            "p_th",
            Some((-0.05, 1.05)),
        )?;
        Ok(())
    })
}

/// Bins of the PIT histograms.
const PIT_BINS: usize = 10;

/// The PIT histogram of one method over every target's test points, as a
/// density (1 everywhere when calibrated), drawn as steps.
fn pit_steps(report: &LooReport, method: usize) -> (Vec<f64>, Vec<f64>) {
    let mut counts = [0usize; PIT_BINS];
    for t in &report.targets {
        for &u in &t.methods[method].pit {
            counts[((u * PIT_BINS as f64) as usize).min(PIT_BINS - 1)] += 1;
        }
    }
    let total = counts.iter().sum::<usize>().max(1) as f64;
    let mut x = Vec::with_capacity(2 * PIT_BINS);
    let mut y = Vec::with_capacity(2 * PIT_BINS);
    for (b, &c) in counts.iter().enumerate() {
        let density = c as f64 * PIT_BINS as f64 / total;
        x.extend([b as f64 / PIT_BINS as f64, (b + 1) as f64 / PIT_BINS as f64]);
        y.extend([density, density]);
    }
    (x, y)
}

/// Leave one surface out: each method's PIT histogram over all test
/// points. Too many values near 0 and 1 (a U) is an overconfident method,
/// a hump in the middle an underconfident one.
pub fn pit_histograms(report: &LooReport) -> Drawn {
    let methods: Vec<&str> = report
        .targets
        .first()
        .map(|t| t.methods.iter().map(|m| m.method.name()).collect())
        .unwrap_or_default();
    let steps: Vec<(Vec<f64>, Vec<f64>)> =
        (0..methods.len()).map(|m| pit_steps(report, m)).collect();
    let cols = 3;
    let rows = methods.len().div_ceil(cols).max(1);
    let y_max = steps
        .iter()
        .flat_map(|(_, y)| y.iter().copied())
        .fold(2.0, f64::max);
    svg((1050, 280 * rows as u32), |root| {
        for ((area, name), (x, y)) in root
            .split_evenly((rows, cols))
            .iter()
            .zip(&methods)
            .zip(&steps)
        {
            let series = [
                Series::Line {
                    x,
                    y,
                    color: PALETTE[0],
                    label: String::new(),
                },
                Series::Level {
                    y: 1.0,
                    color: PALETTE[6],
                    label: "calibrated".into(),
                },
            ];
            panel(
                area,
                &format!("{name}: {} PIT", y_name(report.index)),
                "F(y) at the test point",
                "density",
                Some((0.0, y_max * 1.05)),
                &series,
            )?;
        }
        Ok(())
    })
}

/// Steep-slope LOGLIK against the samples a mission has, per strategy of
/// choosing them: in total over the held-out surfaces, then per surface;
/// the random strategy's mean with a band of +/- its spread.
pub fn sampling(report: &SamplingReport) -> Drawn {
    let n: Vec<f64> = (START_SAMPLES..=LAST_SAMPLES).map(|n| n as f64).collect();
    let mut panels: Vec<(String, &[SurfaceRuns])> =
        vec![("all surfaces".into(), &report.surfaces[..])];
    panels.extend(
        report
            .surfaces
            .iter()
            .enumerate()
            .map(|(i, s)| (s.target.clone(), std::slice::from_ref(&report.surfaces[i]))),
    );
    let cols = 5;
    let rows = panels.len().div_ceil(cols).max(1);
    svg((260 * cols as u32, 240 * rows as u32), |root| {
        let areas = root.split_evenly((rows, cols));
        for ((title, surfaces), area) in panels.iter().zip(&areas) {
            let (advisor, _) = totals(surfaces, Strategy::Advisor);
            let (uniform, _) = totals(surfaces, Strategy::Uniform);
            let (random, spread) = totals(surfaces, Strategy::Random);
            let lower: Vec<f64> = random.iter().zip(&spread).map(|(m, s)| m - s).collect();
            let upper: Vec<f64> = random.iter().zip(&spread).map(|(m, s)| m + s).collect();
            let series = [
                Series::Band {
                    x: &n,
                    lower: &lower,
                    upper: &upper,
                    color: RGBColor(220, 220, 220),
                },
                Series::Line {
                    x: &n,
                    y: &random,
                    color: PALETTE[2],
                    label: "random".into(),
                },
                Series::Line {
                    x: &n,
                    y: &uniform,
                    color: PALETTE[1],
                    label: "uniform".into(),
                },
                Series::Line {
                    x: &n,
                    y: &advisor,
                    color: PALETTE[0],
                    label: "advisor".into(),
                },
            ];
            panel(area, title, "samples", "steep LOGLIK", None, &series)?;
        }
        Ok(())
    })
}
