//! The planning evaluation (method.md §13.6): travd's budgeted plans and
//! Endo et al.'s on generated maps, each plan's joint P(unsafe) judged
//! again by the route evaluator at many more draws and another seed (its
//! "true" risk under the mission's model), and travd's plan at the risk
//! Endo's path truly takes against Endo's time.
//!
//! Unlike the other evaluations it drives the service itself, as the
//! server plans: a mission on the library's sources, trained on gentle
//! samples of the target surface, and the maps stored beside it.

use serde::Serialize;

use crate::domain::MapName;
use crate::domain::MissionId;
use crate::domain::map_layer::LayerKind;
use crate::domain::plan::{PlanDraft, PlanQuery};
use crate::domain::route::{MAX_ROUTE_SAMPLES, MAX_ROUTE_WORK, SettingsDraft};
use crate::domain::terrain_map::{MapDraft, TerrainLayerDraft};
use crate::service::{Service, ServiceError};
use travd_engine::base::rng::SeededRng;

/// How the evaluation is laid out.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlanningDesign {
    /// Maps generated.
    pub maps: usize,
    /// Cells along each side.
    pub side: usize,
    /// Cell side (m).
    pub cell_m: f64,
    /// travd's risk budget.
    pub budget: f64,
    /// The slip no climb may reach.
    pub y_threshold: f64,
    /// Commanded speed (m/s).
    pub speed_m_s: f64,
    /// Draws of the judgement again (at most; fewer on routes of many legs,
    /// within the route work limit).
    pub truth_samples: usize,
}

impl PlanningDesign {
    /// 50 maps of 64 x 64 cells of 2 m, a budget of 0.05 at a slip
    /// threshold of 0.3, judged again at 200,000 draws.
    pub fn standard() -> Self {
        Self {
            maps: 50,
            side: 64,
            cell_m: 2.0,
            budget: 0.05,
            y_threshold: 0.3,
            speed_m_s: 0.05,
            truth_samples: MAX_ROUTE_SAMPLES,
        }
    }
}

/// One plan and its judgement again.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct JudgedPlan {
    /// Whether the planner said its route meets its budget.
    pub claimed_within_budget: bool,
    /// The planner's own joint P(unsafe) of its route.
    pub p_unsafe: f64,
    /// The joint P(unsafe) at many more draws and another seed.
    pub true_p_unsafe: f64,
    /// Its standard error.
    pub true_standard_error: f64,
    /// The route's median time (s), from the judgement again; `None`:
    /// infinite.
    pub median_time_s: Option<f64>,
    /// Legs.
    pub legs: usize,
}

/// One map's plans.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapOutcome {
    /// The map's seed.
    pub seed: u64,
    /// The steepest climb on it (degrees).
    pub steepest_deg: f64,
    /// travd at the design's budget.
    pub travd: JudgedPlan,
    /// Endo et al.'s plan.
    pub endo: JudgedPlan,
    /// travd with Endo's path's true risk as its budget.
    pub travd_at_endo_risk: JudgedPlan,
}

/// The evaluation's summary.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlanningSummary {
    /// Maps where travd's plan claimed to meet the budget.
    pub claimed: usize,
    /// Of those, the share whose true risk meets it.
    pub share_truly_within: f64,
    /// The share of Endo's paths whose true risk meets travd's budget.
    pub endo_share_within: f64,
    /// The median of travd's time over Endo's, travd planned at the risk
    /// Endo's path truly takes.
    pub median_time_ratio_at_endo_risk: f64,
    /// The share of maps where that plan's true risk is at most Endo's
    /// (within two standard errors).
    pub share_at_most_endo_risk: f64,
}

/// The evaluation's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanningReport {
    /// Its layout.
    pub design: PlanningDesign,
    /// Per map.
    pub maps: Vec<MapOutcome>,
    /// Over the maps.
    pub summary: PlanningSummary,
}

/// Domains of the library the generated maps put patches of, when the
/// library has them.
const PATCH_DOMAINS: [&str; 2] = ["gravel", "compacted_sand"];

/// Map `seed`: the mission's surface with two to four round hills of 3 to
/// 8 m between start (west) and goal (east), and soft patches of the
/// library's gravel and compacted sand.
fn generated_map(design: &PlanningDesign, seed: u64, patch_domains: &[&str]) -> MapDraft {
    let mut rng = SeededRng::fork(seed, 0x6d61_7073);
    let n = design.side as f64;
    let hills: Vec<(f64, f64, f64, f64)> = (0..2 + (rng.next_u64() % 3) as usize)
        .map(|_| {
            (
                rng.uniform_in(0.3 * n, 0.7 * n),
                rng.uniform_in(0.1 * n, 0.9 * n),
                rng.uniform_in(3.0, 8.0),
                rng.uniform_in(0.08 * n, 0.2 * n),
            )
        })
        .collect();
    let patches: Vec<(f64, f64, f64)> = patch_domains
        .iter()
        .map(|_| {
            (
                rng.uniform_in(0.2 * n, 0.8 * n),
                rng.uniform_in(0.2 * n, 0.8 * n),
                rng.uniform_in(0.08 * n, 0.2 * n),
            )
        })
        .collect();
    let side = design.side;
    let elevation = (0..side)
        .map(|r| {
            (0..side)
                .map(|c| {
                    hills.iter().fold(0.0, |z, &(hc, hr, h, w)| {
                        let d2 = (c as f64 - hc).powi(2) + (r as f64 - hr).powi(2);
                        z + h * (-0.5 * d2 / (w * w)).exp()
                    })
                })
                .collect()
        })
        .collect();
    // Each patch's share falls off smoothly from its centre; the mission's
    // surface takes the rest.
    let shares: Vec<Vec<Vec<f64>>> = patches
        .iter()
        .map(|&(pc, pr, w)| {
            (0..side)
                .map(|r| {
                    (0..side)
                        .map(|c| {
                            let d2 = (c as f64 - pc).powi(2) + (r as f64 - pr).powi(2);
                            (0.5 * (-0.5 * d2 / (w * w)).exp() * 1000.0).round() / 1000.0
                        })
                        .collect()
                })
                .collect()
        })
        .collect();
    let own: Vec<Vec<f64>> = (0..side)
        .map(|r| {
            (0..side)
                .map(|c| 1.0 - shares.iter().map(|s| s[r][c]).sum::<f64>())
                .collect()
        })
        .collect();
    let mut terrain: Vec<TerrainLayerDraft> = patch_domains
        .iter()
        .zip(shares)
        .map(|(d, probability)| TerrainLayerDraft {
            domain: Some((*d).to_string()),
            probability,
        })
        .collect();
    if !terrain.is_empty() {
        terrain.push(TerrainLayerDraft {
            domain: None,
            probability: own,
        });
    }
    MapDraft {
        description: Some(format!("planning evaluation map {seed}")),
        origin_x: 0.0,
        origin_y: n * design.cell_m,
        cell_size_m: design.cell_m,
        elevation_m: elevation,
        terrain,
    }
}

fn query(
    design: &PlanningDesign,
    map: &MapName,
    budget: f64,
    baseline: Option<&str>,
) -> Result<PlanQuery, ServiceError> {
    let n = design.side as f64 * design.cell_m;
    let mid = 0.5 * n + 0.5 * design.cell_m;
    Ok(PlanDraft {
        map: map.to_string(),
        start: (1.5 * design.cell_m, mid),
        goal: (n - 1.5 * design.cell_m, mid),
        max_p_unsafe: Some(budget),
        objective: None,
        baseline: baseline.map(str::to_string),
        settings: SettingsDraft {
            speed_m_s: design.speed_m_s,
            y_threshold: Some(design.y_threshold),
            ..SettingsDraft::default()
        },
    }
    .parse()?)
}

/// Plans and judges the plan again at the design's draws and another seed.
fn judged(
    service: &Service,
    mission: &MissionId,
    design: &PlanningDesign,
    q: &PlanQuery,
    seed: u64,
) -> Result<JudgedPlan, ServiceError> {
    let (answer, route) = service.plan_with_route(mission, q)?;
    let legs = route.segments.len();
    let samples = design
        .truth_samples
        .min((MAX_ROUTE_WORK / legs.max(1) as u64) as usize);
    let mut again = route;
    again.settings.samples = samples;
    again.settings.seed = seed;
    let truth = service.evaluate_route(mission, &again)?;
    Ok(JudgedPlan {
        claimed_within_budget: answer.within_budget,
        p_unsafe: answer.evaluation.p_risk,
        true_p_unsafe: truth.p_risk,
        true_standard_error: truth.p_safe.standard_error,
        median_time_s: truth.time_s.median,
        legs,
    })
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

/// Runs the evaluation for `mission` (trained, pitch alone) on maps
/// stored in `service` as `planning-eval-<seed>`, reporting each map to
/// `progress`.
pub fn run(
    service: &Service,
    mission: &MissionId,
    design: &PlanningDesign,
    progress: &dyn Fn(&str),
) -> Result<PlanningReport, ServiceError> {
    let library = service.domains()?;
    let patch_domains: Vec<&str> = PATCH_DOMAINS
        .into_iter()
        .filter(|d| library.iter().any(|l| l.name.as_str() == *d))
        .collect();
    let mut maps = Vec::new();
    for seed in 0..design.maps as u64 {
        progress(&format!("planning: map {} of {}", seed + 1, design.maps));
        let name = MapName::parse("map", &format!("planning-eval-{seed}"))?;
        let map = generated_map(design, seed, &patch_domains).parse(name.clone())?;
        service.put_map(map)?;
        let steepest = service.map_layer(
            mission,
            &crate::domain::map_layer::LayerDraft {
                map: name.to_string(),
                layer: LayerKind::Pitch.name().into(),
                ..Default::default()
            }
            .parse()?,
        )?;
        let truth_seed = 1_000_003 + seed;
        let travd = judged(
            service,
            mission,
            design,
            &query(design, &name, design.budget, None)?,
            truth_seed,
        )?;
        let endo = judged(
            service,
            mission,
            design,
            &query(design, &name, 1.0, Some("endo2023"))?,
            truth_seed,
        )?;
        // A budget of Endo's true risk (at least the draws' resolution).
        let at = endo.true_p_unsafe.clamp(1e-4, 1.0);
        let travd_at_endo_risk = judged(
            service,
            mission,
            design,
            &query(design, &name, at, None)?,
            truth_seed,
        )?;
        maps.push(MapOutcome {
            seed,
            steepest_deg: f64::from(steepest.range().map_or(0.0, |r| r.1)),
            travd,
            endo,
            travd_at_endo_risk,
        });
    }
    Ok(PlanningReport {
        design: *design,
        summary: summarise(design, &maps),
        maps,
    })
}

/// The summary over the maps.
fn summarise(design: &PlanningDesign, maps: &[MapOutcome]) -> PlanningSummary {
    let claimed: Vec<&MapOutcome> = maps
        .iter()
        .filter(|m| m.travd.claimed_within_budget)
        .collect();
    let share = |hits: usize, of: usize| {
        if of == 0 {
            f64::NAN
        } else {
            hits as f64 / of as f64
        }
    };
    PlanningSummary {
        claimed: claimed.len(),
        share_truly_within: share(
            claimed
                .iter()
                .filter(|m| m.travd.true_p_unsafe <= design.budget)
                .count(),
            claimed.len(),
        ),
        endo_share_within: share(
            maps.iter()
                .filter(|m| m.endo.true_p_unsafe <= design.budget)
                .count(),
            maps.len(),
        ),
        median_time_ratio_at_endo_risk: median(
            maps.iter()
                .filter_map(|m| Some(m.travd_at_endo_risk.median_time_s? / m.endo.median_time_s?))
                .collect(),
        ),
        share_at_most_endo_risk: share(
            maps.iter()
                .filter(|m| {
                    let (t, e) = (&m.travd_at_endo_risk, &m.endo);
                    t.true_p_unsafe
                        <= e.true_p_unsafe
                            + 2.0 * t.true_standard_error.hypot(e.true_standard_error)
                })
                .count(),
            maps.len(),
        ),
    }
}

fn time(t: Option<f64>) -> String {
    t.map_or("inf".into(), |t| format!("{t:.0}"))
}

/// The report as Markdown: the summary, then one row per map.
pub fn markdown(r: &PlanningReport) -> String {
    let d = &r.design;
    let s = &r.summary;
    let mut md = format!(
        "# Planning: travd's budgeted plans and Endo et al.'s\n\n\
         {} generated maps of {} x {} cells of {} m, budget {} at a slip threshold of {}, \
         {} m/s; each plan judged again by `route` at up to {} draws with another seed.\n\n\
         | measure | value |\n|---|---|\n\
         | maps where travd's plan claims the budget | {} of {} |\n\
         | of those, true joint P(unsafe) within the budget | {:.1}% |\n\
         | Endo et al.'s paths within travd's budget | {:.1}% |\n\
         | median time, travd at Endo's true risk / Endo's | {:.3} |\n\
         | travd at Endo's risk no riskier than Endo (2 s.e.) | {:.1}% |\n\n",
        d.maps,
        d.side,
        d.side,
        d.cell_m,
        d.budget,
        d.y_threshold,
        d.speed_m_s,
        d.truth_samples,
        s.claimed,
        r.maps.len(),
        100.0 * s.share_truly_within,
        100.0 * s.endo_share_within,
        s.median_time_ratio_at_endo_risk,
        100.0 * s.share_at_most_endo_risk,
    );
    md.push_str(
        "| map | steepest (deg) | travd P(unsafe) | true | time (s) | Endo true P(unsafe) | time (s) | travd at Endo's risk: true | time (s) |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    for m in &r.maps {
        md.push_str(&format!(
            "| {} | {:.1} | {:.4}{} | {:.4} | {} | {:.4} | {} | {:.4} | {} |\n",
            m.seed,
            m.steepest_deg,
            m.travd.p_unsafe,
            if m.travd.claimed_within_budget {
                ""
            } else {
                " (unmet)"
            },
            m.travd.true_p_unsafe,
            time(m.travd.median_time_s),
            m.endo.true_p_unsafe,
            time(m.endo.median_time_s),
            m.travd_at_endo_risk.true_p_unsafe,
            time(m.travd_at_endo_risk.median_time_s),
        ));
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_generated_map_is_a_valid_map_whose_terrains_sum_to_one() {
        let design = PlanningDesign {
            side: 24,
            ..PlanningDesign::standard()
        };
        for seed in 0..5 {
            let draft = generated_map(&design, seed, &PATCH_DOMAINS);
            assert_eq!(draft.elevation_m.len(), 24);
            let top = draft
                .elevation_m
                .iter()
                .flatten()
                .fold(0.0f64, |a, &z| a.max(z));
            assert!((3.0..=32.0).contains(&top), "hills of 3 to 8 m: {top}");
            let map = draft
                .parse(MapName::parse("m", "m").unwrap())
                .expect("the service takes it");
            assert_eq!(map.terrain.len(), 3);
        }
        // The same seed gives the same map.
        assert_eq!(
            generated_map(&design, 7, &PATCH_DOMAINS),
            generated_map(&design, 7, &PATCH_DOMAINS)
        );
    }

    #[test]
    fn the_median_of_an_even_count_is_the_middle_pair_s_mean() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(Vec::new()).is_nan());
    }
}
