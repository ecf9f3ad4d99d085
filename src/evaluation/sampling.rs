//! Does the advisor save samples? Leave one surface out (method.md §14.5):
//! each surface in turn the target, the others its sources; the mission
//! starts from 5 of the surface's samples at 0-2 degrees and adds one at a
//! time from its samples in the safe band (up to 12 degrees), chosen by
//! the advisor, by a uniform sweep of the band, or at random; after each
//! addition the model is learned again and scored (LOGLIK and 95%
//! coverage) on the surface's steep samples (15-30 degrees).

use serde::{Deserialize, Serialize};

use crate::samples::Index;
use crate::samples::selection::domains;
use travd_engine::advice::suggest::advise;
use travd_engine::base::data::Dataset;
use travd_engine::base::rng::SeededRng;
use travd_engine::learning::search::{LearningOptions, learn};

use super::EvaluationError;
use super::context::EvaluationContext;
use super::protocol::slope_split_on;
use super::scoring::mixtures_of;

/// The samples a mission starts from lie at or below this slope.
pub const START_DEG: f64 = 2.0;
/// Samples the mission starts from.
pub const START_SAMPLES: usize = 5;
/// Samples are added from the band up to this slope.
pub const SAFE_BAND_DEG: f64 = 12.0;
/// The steep test points: this slope and above (to 30 degrees).
pub const TEST_FROM_DEG: f64 = 15.0;
/// The last steep test slope.
pub const TEST_TO_DEG: f64 = 30.0;
/// Samples a mission grows to.
pub const LAST_SAMPLES: usize = 40;
/// Random orders whose mean and spread are reported.
pub const RANDOM_RUNS: u64 = 10;
/// The advisor's safety bound at slip 0.6.
pub const MAX_P_UNSAFE: f64 = 0.05;

/// How the next sample is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Strategy {
    /// The advisor's top suggestion among the band's samples not yet used.
    Advisor,
    /// Up the band and back in halves: the van der Corput order of the
    /// band's slopes, the nearest unused sample to each.
    Uniform,
    /// A seeded random order.
    Random,
}

/// One strategy's scores after each addition.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Run {
    /// Strategy.
    pub strategy: Strategy,
    /// Seed of a random order.
    pub seed: u64,
    /// Samples the model was learned on, per step.
    pub samples: Vec<usize>,
    /// LOGLIK of the steep test points, per step.
    pub loglik: Vec<f64>,
    /// Steep test points inside the 95% interval, per step.
    pub covered: Vec<usize>,
    /// The slope of each added sample.
    pub added_deg: Vec<f64>,
}

/// One held-out surface.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SurfaceRuns {
    /// Target surface.
    pub target: String,
    /// Steep test points.
    pub n_test: usize,
    /// Every run on it.
    pub runs: Vec<Run>,
}

/// The evaluation.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SamplingReport {
    /// Seed.
    pub seed: u64,
    /// Per surface.
    pub surfaces: Vec<SurfaceRuns>,
}

/// A surface's samples: where a mission starts, what it may add, and the
/// steep test points.
struct Pools {
    start: Vec<usize>,
    band: Dataset,
    test: Dataset,
}

fn pools(ctx: &EvaluationContext<'_>, target: &str) -> Result<Pools, EvaluationError> {
    let split = slope_split_on(
        ctx.samples(),
        target,
        Index::Slip,
        SAFE_BAND_DEG,
        ctx.features(),
    )?;
    let band = split.train;
    let steep: Vec<usize> = (0..split.test.len())
        .filter(|&i| {
            let p = split.test.row(i)[0];
            (TEST_FROM_DEG..=TEST_TO_DEG).contains(&p)
        })
        .collect();
    let test = split.test.subset(&steep)?;
    let mut gentle: Vec<usize> = (0..band.len())
        .filter(|&i| band.row(i)[0] <= START_DEG)
        .collect();
    let mut rng = SeededRng::new(ctx.seed());
    shuffle(&mut gentle, &mut rng);
    gentle.truncate(START_SAMPLES);
    if gentle.len() < START_SAMPLES || test.is_empty() {
        return Err(EvaluationError::Invalid(format!(
            "{target} needs {START_SAMPLES} samples at or below {START_DEG} degrees and some between {TEST_FROM_DEG} and {TEST_TO_DEG}"
        )));
    }
    Ok(Pools {
        start: gentle,
        band,
        test,
    })
}

fn shuffle(items: &mut [usize], rng: &mut SeededRng) {
    for i in (1..items.len()).rev() {
        let j = ((rng.uniform() * (i + 1) as f64) as usize).min(i);
        items.swap(i, j);
    }
}

/// The k-th point of the van der Corput sequence in base 2, in [0, 1).
fn van_der_corput(mut k: usize) -> f64 {
    let (mut value, mut scale) = (0.0, 0.5);
    while k > 0 {
        if k & 1 == 1 {
            value += scale;
        }
        k >>= 1;
        scale *= 0.5;
    }
    value
}

/// Runs the evaluation on every surface of the context's library.
pub fn run(ctx: &EvaluationContext<'_>) -> Result<SamplingReport, EvaluationError> {
    let all = domains(ctx.samples());
    let mut surfaces = Vec::new();
    for target in &all {
        let names: Vec<&String> = all.iter().filter(|d| *d != target).collect();
        let sources = ctx.sources(&names, Index::Slip)?;
        let pools = pools(ctx, target)?;
        let mut runs = Vec::new();
        let plan: Vec<(Strategy, u64)> = [(Strategy::Advisor, 0), (Strategy::Uniform, 0)]
            .into_iter()
            .chain((0..RANDOM_RUNS).map(|s| (Strategy::Random, ctx.seed() + s)))
            .collect();
        for (strategy, seed) in plan {
            ctx.progress(&format!("sampling: {target}, {strategy:?} {seed}"));
            runs.push(grow(ctx, &sources, &pools, strategy, seed)?);
        }
        surfaces.push(SurfaceRuns {
            target: target.clone(),
            n_test: pools.test.len(),
            runs,
        });
    }
    Ok(SamplingReport {
        seed: ctx.seed(),
        surfaces,
    })
}

/// One strategy grown from the start to [`LAST_SAMPLES`].
fn grow(
    ctx: &EvaluationContext<'_>,
    sources: &[travd_engine::learning::search::SourceModel],
    pools: &Pools,
    strategy: Strategy,
    seed: u64,
) -> Result<Run, EvaluationError> {
    let options = LearningOptions {
        seed: ctx.seed(),
        method: ctx.learning(),
        ..LearningOptions::default()
    };
    let mut used = pools.start.clone();
    let mut rng = SeededRng::new(seed);
    let mut order: Vec<usize> = (0..pools.band.len()).collect();
    shuffle(&mut order, &mut rng);
    let mut run = Run {
        strategy,
        seed,
        samples: Vec::new(),
        loglik: Vec::new(),
        covered: Vec::new(),
        added_deg: Vec::new(),
    };
    loop {
        let train = pools.band.subset(&used)?;
        let learned = learn(sources, &train, &options)?;
        let model = learned.model;
        let at_test = mixtures_of(&model.predict(pools.test.x())?);
        run.samples.push(used.len());
        run.loglik
            .push(travd_engine::metrics::loglik(&at_test, pools.test.y())?);
        run.covered.push(
            at_test
                .iter()
                .zip(pools.test.y())
                .filter(|(m, y)| {
                    let (lo, hi) = m.central_interval(0.95);
                    lo <= **y && **y <= hi
                })
                .count(),
        );
        let open: Vec<usize> = (0..pools.band.len())
            .filter(|i| !used.contains(i))
            .collect();
        if used.len() >= LAST_SAMPLES || open.is_empty() {
            return Ok(run);
        }
        let next = match strategy {
            Strategy::Random => order.iter().copied().find(|i| !used.contains(i)),
            Strategy::Uniform => {
                let k = used.len() - pools.start.len();
                let target = SAFE_BAND_DEG * van_der_corput(k + 1);
                open.iter().copied().min_by(|&a, &b| {
                    let d = |i: usize| (pools.band.row(i)[0] - target).abs();
                    d(a).total_cmp(&d(b))
                })
            }
            Strategy::Advisor => advised(&model, pools, &open)?,
        };
        let Some(next) = next else {
            return Ok(run);
        };
        run.added_deg.push(pools.band.row(next)[0]);
        used.push(next);
    }
}

/// The advisor's pick among the open band samples, with the default
/// inputs of interest (10 to 30 degrees every degree).
fn advised(
    model: &travd_engine::mixture::mstgpr::MsTgpr,
    pools: &Pools,
    open: &[usize],
) -> Result<Option<usize>, EvaluationError> {
    let interest = crate::domain::sampling::DEFAULT_INTEREST.pitches();
    let width = pools.band.dim();
    let mut rows: Vec<Vec<f64>> = open.iter().map(|&i| pools.band.row(i)).collect();
    rows.extend(interest.iter().map(|&p| {
        let mut row = vec![0.0; width];
        row[0] = p;
        row
    }));
    let x = travd_engine::base::data::points(&rows)?;
    let picks = advise(model, x.as_ref(), open.len(), 0.6, MAX_P_UNSAFE, 1)?.picks;
    Ok(picks.first().map(|p| open[p.candidate]))
}

/// The total over `surfaces` of one strategy's LOGLIK after each number
/// of samples (runs of a random strategy averaged), with the spread
/// (standard deviation) of the runs' totals.
pub fn totals(surfaces: &[SurfaceRuns], strategy: Strategy) -> (Vec<f64>, Vec<f64>) {
    let steps = LAST_SAMPLES - START_SAMPLES + 1;
    let seeds: Vec<u64> = surfaces
        .first()
        .map(|s| {
            s.runs
                .iter()
                .filter(|r| r.strategy == strategy)
                .map(|r| r.seed)
                .collect()
        })
        .unwrap_or_default();
    let per_seed: Vec<Vec<f64>> = seeds
        .iter()
        .map(|&seed| {
            (0..steps)
                .map(|k| {
                    surfaces
                        .iter()
                        .filter_map(|s| {
                            s.runs
                                .iter()
                                .find(|r| r.strategy == strategy && r.seed == seed)
                                .and_then(|r| r.loglik.get(k))
                        })
                        .sum()
                })
                .collect()
        })
        .collect();
    let n = per_seed.len().max(1) as f64;
    let mean: Vec<f64> = (0..steps)
        .map(|k| per_seed.iter().map(|s| s[k]).sum::<f64>() / n)
        .collect();
    let spread = (0..steps)
        .map(|k| {
            let m = mean[k];
            (per_seed.iter().map(|s| (s[k] - m).powi(2)).sum::<f64>() / n).sqrt()
        })
        .collect();
    (mean, spread)
}

/// Samples the advisor needs, in total over the surfaces, to reach the
/// uniform sweep's LOGLIK at [`LAST_SAMPLES`]; `None` if it never does.
pub fn advisor_samples_to_match_uniform(report: &SamplingReport) -> Option<usize> {
    let (advisor, _) = totals(&report.surfaces, Strategy::Advisor);
    let (uniform, _) = totals(&report.surfaces, Strategy::Uniform);
    let goal = *uniform.last()?;
    advisor
        .iter()
        .position(|&l| l >= goal)
        .map(|k| k + START_SAMPLES)
}

/// The most the advisor's total LOGLIK falls below the random strategy's
/// mean less its spread, over the steps (0 when it never does), and where.
pub fn advisor_shortfall(report: &SamplingReport) -> (f64, usize) {
    let (advisor, _) = totals(&report.surfaces, Strategy::Advisor);
    let (random, spread) = totals(&report.surfaces, Strategy::Random);
    advisor
        .iter()
        .zip(random.iter().zip(&spread))
        .enumerate()
        .map(|(k, (a, (r, s)))| ((r - s - a).max(0.0), k + START_SAMPLES))
        .fold(
            (0.0, START_SAMPLES),
            |best, x| if x.0 > best.0 { x } else { best },
        )
}

/// The report as Markdown: per surface and in total, LOGLIK and 95%
/// coverage of the steep points at 5, 10, 20, 30 and 40 samples.
pub fn markdown(report: &SamplingReport) -> String {
    const AT: [usize; 5] = [5, 10, 20, 30, 40];
    let mut md = String::from(
        "# Sampling advice: leave one surface out\n\n\
         Steep points 15-30 degrees; samples added from 0-12 degrees. LOGLIK (95% coverage) after n samples; random: the mean of its runs.\n\n",
    );
    md.push_str("| surface | strategy | ");
    md.push_str(&AT.map(|n| format!("n = {n}")).join(" | "));
    md.push_str(" |\n|---|---|");
    md.push_str(&"---|".repeat(AT.len()));
    md.push('\n');
    for s in &report.surfaces {
        for strategy in [Strategy::Advisor, Strategy::Uniform, Strategy::Random] {
            let runs: Vec<&Run> = s.runs.iter().filter(|r| r.strategy == strategy).collect();
            let cells: Vec<String> = AT
                .iter()
                .map(|&n| {
                    let k = n - START_SAMPLES;
                    let count = runs.len().max(1) as f64;
                    let l: f64 = runs.iter().filter_map(|r| r.loglik.get(k)).sum::<f64>() / count;
                    let c: f64 = runs.iter().filter_map(|r| r.covered.get(k)).sum::<usize>() as f64
                        / count
                        / s.n_test.max(1) as f64;
                    format!("{l:.1} ({:.0}%)", 100.0 * c)
                })
                .collect();
            md.push_str(&format!(
                "| {} | {strategy:?} | {} |\n",
                s.target,
                cells.join(" | ")
            ));
        }
    }
    md.push_str("\nIn total over the surfaces (random: mean +/- spread of its runs):\n\n");
    md.push_str("| strategy | ");
    md.push_str(&AT.map(|n| format!("n = {n}")).join(" | "));
    md.push_str(" |\n|---|");
    md.push_str(&"---|".repeat(AT.len()));
    md.push('\n');
    for strategy in [Strategy::Advisor, Strategy::Uniform, Strategy::Random] {
        let (mean, spread) = totals(&report.surfaces, strategy);
        let cells: Vec<String> = AT
            .iter()
            .map(|&n| {
                let k = n - START_SAMPLES;
                if strategy == Strategy::Random {
                    format!("{:.1} +/- {:.1}", mean[k], spread[k])
                } else {
                    format!("{:.1}", mean[k])
                }
            })
            .collect();
        md.push_str(&format!("| {strategy:?} | {} |\n", cells.join(" | ")));
    }
    let matched = advisor_samples_to_match_uniform(report);
    let (shortfall, at) = advisor_shortfall(report);
    md.push_str(&format!(
        "\nThe advisor reaches the uniform sweep's total LOGLIK at {LAST_SAMPLES} samples {}; \
         its total falls below the random runs' mean less their spread by at most {shortfall:.1} (at n = {at}).\n",
        match matched {
            Some(n) => format!("with {n} samples"),
            None => format!("with no number of samples up to {LAST_SAMPLES}"),
        }
    ));
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sweep_halves_the_band_again_and_again() {
        let first: Vec<f64> = (1..8).map(van_der_corput).collect();
        assert_eq!(first, [0.5, 0.25, 0.75, 0.125, 0.625, 0.375, 0.875]);
    }

    fn runs(strategy: Strategy, seed: u64, loglik: impl Fn(usize) -> f64) -> Run {
        let steps = LAST_SAMPLES - START_SAMPLES + 1;
        Run {
            strategy,
            seed,
            samples: (START_SAMPLES..=LAST_SAMPLES).collect(),
            loglik: (0..steps).map(loglik).collect(),
            covered: vec![0; steps],
            added_deg: vec![],
        }
    }

    #[test]
    fn totals_match_and_shortfall_read_the_curves() {
        // Advisor: -100 + 10 k; uniform: -100 + 2 k (reaches -30 at k =
        // 35, n = 40); random runs -100 + 4k +/- 10.
        let surface = SurfaceRuns {
            target: "a".into(),
            n_test: 10,
            runs: vec![
                runs(Strategy::Advisor, 0, |k| -100.0 + 10.0 * k as f64),
                runs(Strategy::Uniform, 0, |k| -100.0 + 2.0 * k as f64),
                runs(Strategy::Random, 1, |k| -110.0 + 4.0 * k as f64),
                runs(Strategy::Random, 2, |k| -90.0 + 4.0 * k as f64),
            ],
        };
        let report = SamplingReport {
            seed: 0,
            surfaces: vec![surface.clone(), surface],
        };
        let (random, spread) = totals(&report.surfaces, Strategy::Random);
        assert_eq!((random[0], spread[0]), (-200.0, 20.0));
        // Twice -30 at n = 40; the advisor's -200 + 20 k reaches -60 at k = 7.
        assert_eq!(
            advisor_samples_to_match_uniform(&report),
            Some(7 + START_SAMPLES)
        );
        assert_eq!(advisor_shortfall(&report).0, 0.0);
    }
}
