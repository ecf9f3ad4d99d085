//! A route as mission control sends it: the wire's loose segments parsed
//! into values that cannot be out of range, with every default and limit
//! of a route query declared here once (method.md §11).

use serde::Serialize;

use crate::samples::PITCH_RANGE;
use travd_engine::route::{DEFAULT_SAMPLES, Noise, RouteSettings};

use super::field::FieldError;
use super::mission::MAX_SEED;
use super::names::{DomainName, MissionId};
use super::query::{DEFAULT_SLIP_THRESHOLD, OnExtrapolation};

/// Most segments one route may have.
pub const MAX_ROUTE_SEGMENTS: usize = 500;
/// Most terrains one segment may be split over.
pub const MAX_TERRAIN_CHOICES: usize = 8;
/// Most Monte Carlo draws a request may ask for.
pub const MAX_ROUTE_SAMPLES: usize = 200_000;
/// Most segment draws (segments x samples) one route may cost: the
/// default 20,000 draws of a 500-segment route, about a second of one core.
pub const MAX_ROUTE_WORK: u64 = 10_000_000;
/// Most routes one comparison may rank.
pub const MAX_COMPARED_ROUTES: usize = 16;
/// CVaR level of the route's time when none is asked for: the mean of the
/// worst 10% of outcomes.
pub const DEFAULT_ROUTE_CVAR_ALPHA: f64 = 0.9;
/// The longest segment (m): longer legs are split by the planner, whose
/// slopes change over such distances anyway.
pub const MAX_SEGMENT_LENGTH_M: f64 = 100_000.0;
/// Fastest commanded speed (m/s); planetary rovers drive at centimetres per
/// second, construction machines at a few metres.
pub const MAX_SPEED_M_S: f64 = 50.0;
/// How far a segment's terrain probabilities may sum away from 1.
pub const PROBABILITY_SUM_TOLERANCE: f64 = 1e-6;

/// Where a segment's prediction comes from.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TerrainRef {
    /// A mission's model (the asking mission's by default).
    Mission(MissionId),
    /// A library domain's reference GPR.
    Domain(DomainName),
}

/// One terrain a segment may be on, with its probability.
#[derive(Debug, Clone, PartialEq)]
pub struct TerrainShare {
    /// The terrain.
    pub terrain: TerrainRef,
    /// Its probability.
    pub probability: f64,
}

/// One leg of a route.
#[derive(Debug, Clone, PartialEq)]
pub struct RouteSegment {
    /// Length (m), positive.
    pub length_m: f64,
    /// Pitch (degrees): negative is a descent.
    pub pitch_deg: f64,
    /// Roll (degrees), if the planner gave it.
    pub roll_deg: Option<f64>,
    /// Roughness (m), if the planner gave it.
    pub roughness_m: Option<f64>,
    /// The terrains it may be on; empty: the asking mission's surface.
    pub terrain: Vec<TerrainShare>,
}

impl RouteSegment {
    /// Whether the segment goes downhill (method.md §11.2).
    pub fn descent(&self) -> bool {
        self.pitch_deg < 0.0
    }
}

/// A parsed route query: the legs and what the engine is asked.
#[derive(Debug, Clone, PartialEq)]
pub struct RouteQuery {
    /// The legs, in driving order.
    pub segments: Vec<RouteSegment>,
    /// Speed, threshold, budget, CVaR level, draws, seed and noise.
    pub settings: RouteSettings,
    /// Whether an extrapolated segment is answered or refuses the route.
    pub on_extrapolation: OnExtrapolation,
}

/// One terrain entry as a transport received it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TerrainDraft {
    /// A library domain's name.
    pub domain: Option<String>,
    /// A mission's id.
    pub mission: Option<String>,
    /// Its probability (may be left out when it is the only one).
    pub probability: Option<f64>,
}

/// One segment as a transport received it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SegmentDraft {
    /// Length (m).
    pub length_m: f64,
    /// Pitch (degrees).
    pub pitch_deg: f64,
    /// Roll (degrees), if the planner has it.
    pub roll_deg: Option<f64>,
    /// Roughness (m), if the planner has it.
    pub roughness_m: Option<f64>,
    /// Terrains; empty: the asking mission's.
    pub terrain: Vec<TerrainDraft>,
}

/// A route query as a transport received it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RouteDraft {
    /// Segments.
    pub segments: Vec<SegmentDraft>,
    /// Speed, threshold, budget, CVaR level, draws, seed, noise and
    /// extrapolation.
    pub settings: SettingsDraft,
}

impl RouteDraft {
    /// Parses the draft; the first bad field is named.
    pub fn parse(self) -> Result<RouteQuery, FieldError> {
        if self.segments.is_empty() || self.segments.len() > MAX_ROUTE_SEGMENTS {
            return Err(FieldError::new(
                "segments",
                format!(
                    "a route has 1 to {MAX_ROUTE_SEGMENTS} segments, got {}",
                    self.segments.len()
                ),
            ));
        }
        let segments: Vec<RouteSegment> = self
            .segments
            .into_iter()
            .enumerate()
            .map(|(i, s)| s.parse().map_err(|e| e.within(&format!("segments[{i}]"))))
            .collect::<Result<_, _>>()?;
        let (settings, on_extrapolation) = self.settings.parse(segments.len() as u64)?;
        Ok(RouteQuery {
            on_extrapolation,
            segments,
            settings,
        })
    }
}

/// What a route query asks besides its segments, as a transport received
/// it: shared by route evaluation and planning.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SettingsDraft {
    /// Commanded speed (m/s).
    pub speed_m_s: f64,
    /// Slip threshold (default 0.6).
    pub y_threshold: Option<f64>,
    /// Energy budget (J).
    pub energy_budget_j: Option<f64>,
    /// CVaR level (default 0.9).
    pub cvar_alpha: Option<f64>,
    /// Draws (default 20,000).
    pub samples: Option<u64>,
    /// Seed (default 0).
    pub seed: Option<u64>,
    /// `observed` (default) or `latent`.
    pub noise: Option<String>,
    /// `answer` (default) or `refuse`.
    pub on_extrapolation: Option<String>,
}

impl SettingsDraft {
    /// Parses the settings of a route of `segment_count` segments (0 when
    /// not yet known: the work limit is then checked per route later).
    pub fn parse(self, segment_count: u64) -> Result<(RouteSettings, OnExtrapolation), FieldError> {
        let speed_m_s = self.speed_m_s;
        if !(speed_m_s.is_finite() && speed_m_s > 0.0 && speed_m_s <= MAX_SPEED_M_S) {
            return Err(FieldError::new(
                "speed_m_s",
                format!("must be in (0, {MAX_SPEED_M_S}] m/s, got {speed_m_s}"),
            ));
        }
        let y_threshold = self.y_threshold.unwrap_or(DEFAULT_SLIP_THRESHOLD);
        if !y_threshold.is_finite() {
            return Err(FieldError::new("y_threshold", "must be a finite slip"));
        }
        if let Some(b) = self
            .energy_budget_j
            .filter(|b| !(b.is_finite() && *b > 0.0))
        {
            return Err(FieldError::new(
                "energy_budget_j",
                format!("must be positive, got {b}"),
            ));
        }
        let cvar_alpha = self.cvar_alpha.unwrap_or(DEFAULT_ROUTE_CVAR_ALPHA);
        if !(cvar_alpha > 0.0 && cvar_alpha < 1.0) {
            return Err(FieldError::new(
                "cvar_alpha",
                format!("must be in (0, 1), got {cvar_alpha}"),
            ));
        }
        let samples = self.samples.unwrap_or(DEFAULT_SAMPLES as u64);
        if samples == 0 || samples > MAX_ROUTE_SAMPLES as u64 {
            return Err(FieldError::new(
                "samples",
                format!("must be 1 to {MAX_ROUTE_SAMPLES}, got {samples}"),
            ));
        }
        if samples.saturating_mul(segment_count) > MAX_ROUTE_WORK {
            return Err(FieldError::new(
                "samples",
                format!(
                    "{samples} draws of {segment_count} segments is over {MAX_ROUTE_WORK} segment draws: ask for fewer or split the route"
                ),
            ));
        }
        let noise = parse_noise(self.noise.as_deref())?;
        let seed = parse_seed(self.seed)?;
        let on_extrapolation = OnExtrapolation::parse(
            "on_extrapolation",
            self.on_extrapolation.as_deref().unwrap_or(""),
        )?;
        Ok((
            RouteSettings {
                speed_m_s,
                y_threshold,
                energy_budget_j: self.energy_budget_j,
                cvar_alpha,
                samples: samples as usize,
                seed,
                noise,
            },
            on_extrapolation,
        ))
    }
}

fn parse_noise(noise: Option<&str>) -> Result<Noise, FieldError> {
    match noise {
        None | Some("observed") => Ok(Noise::Observed),
        Some("latent") => Ok(Noise::Latent),
        Some(other) => Err(FieldError::new(
            "noise",
            format!("{other:?} is neither \"observed\" nor \"latent\""),
        )),
    }
}

fn parse_seed(seed: Option<u64>) -> Result<u64, FieldError> {
    let seed = seed.unwrap_or(0);
    if seed > MAX_SEED {
        return Err(FieldError::new(
            "seed",
            format!("must be at most {MAX_SEED} (2^53 - 1), got {seed}"),
        ));
    }
    Ok(seed)
}

/// A route to compare, with the name the planner knows it by.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedRoute {
    /// The planner's name (default: "route <i>").
    pub name: String,
    /// The route.
    pub query: RouteQuery,
}

/// Longest route name, in characters.
pub const MAX_ROUTE_NAME_CHARS: usize = 200;

/// Parses routes to compare: 1 to [`MAX_COMPARED_ROUTES`], their segment
/// draws together within [`MAX_ROUTE_WORK`].
pub fn parse_comparison(
    routes: Vec<(Option<String>, RouteDraft)>,
) -> Result<Vec<NamedRoute>, FieldError> {
    if routes.is_empty() || routes.len() > MAX_COMPARED_ROUTES {
        return Err(FieldError::new(
            "routes",
            format!(
                "compare 1 to {MAX_COMPARED_ROUTES} routes, got {}",
                routes.len()
            ),
        ));
    }
    let mut work = 0u64;
    let mut out = Vec::with_capacity(routes.len());
    for (i, (name, draft)) in routes.into_iter().enumerate() {
        let at = format!("routes[{i}]");
        let name = match name {
            Some(n)
                if n.trim().is_empty()
                    || n.chars().count() > MAX_ROUTE_NAME_CHARS
                    || n.chars().any(char::is_control) =>
            {
                return Err(FieldError::new(
                    format!("{at}.name"),
                    format!(
                        "1 to {MAX_ROUTE_NAME_CHARS} characters, not blank, no control characters"
                    ),
                ));
            }
            Some(n) => n,
            None => format!("route {i}"),
        };
        let query = draft.parse().map_err(|e| e.within(&at))?;
        work += query.settings.samples as u64 * query.segments.len() as u64;
        if work > MAX_ROUTE_WORK {
            return Err(FieldError::new(
                "routes",
                format!(
                    "the routes' segment draws add up to over {MAX_ROUTE_WORK}: ask for fewer samples or compare fewer routes"
                ),
            ));
        }
        out.push(NamedRoute { name, query });
    }
    Ok(out)
}

impl SegmentDraft {
    fn parse(self) -> Result<RouteSegment, FieldError> {
        let length_m = self.length_m;
        if !(length_m.is_finite() && length_m > 0.0 && length_m <= MAX_SEGMENT_LENGTH_M) {
            return Err(FieldError::new(
                "length_m",
                format!("must be in (0, {MAX_SEGMENT_LENGTH_M}] m, got {length_m}"),
            ));
        }
        if !PITCH_RANGE.contains(&self.pitch_deg) {
            return Err(FieldError::new(
                "pitch_deg",
                format!("must be in [-90, 90] degrees, got {}", self.pitch_deg),
            ));
        }
        // Whether the mission models them is the service's to check.
        for (field, v) in [
            ("roll_deg", self.roll_deg),
            ("roughness_m", self.roughness_m),
        ] {
            if let Some(v) = v.filter(|v| !v.is_finite()) {
                return Err(FieldError::new(field, format!("must be finite, got {v}")));
            }
        }
        if self.terrain.len() > MAX_TERRAIN_CHOICES {
            return Err(FieldError::new(
                "terrain",
                format!(
                    "at most {MAX_TERRAIN_CHOICES} terrains per segment, got {}",
                    self.terrain.len()
                ),
            ));
        }
        let single = self.terrain.len() == 1;
        let terrain: Vec<TerrainShare> = self
            .terrain
            .into_iter()
            .enumerate()
            .map(|(i, t)| {
                t.parse(single)
                    .map_err(|e| e.within(&format!("terrain[{i}]")))
            })
            .collect::<Result<_, _>>()?;
        let total: f64 = terrain.iter().map(|t| t.probability).sum();
        if !terrain.is_empty() && (total - 1.0).abs() > PROBABILITY_SUM_TOLERANCE {
            return Err(FieldError::new(
                "terrain",
                format!("probabilities must sum to 1, got {total}"),
            ));
        }
        for (i, t) in terrain.iter().enumerate() {
            if terrain[..i].iter().any(|u| u.terrain == t.terrain) {
                return Err(FieldError::new(
                    format!("terrain[{i}]"),
                    "names a terrain an earlier entry names",
                ));
            }
        }
        Ok(RouteSegment {
            length_m,
            pitch_deg: self.pitch_deg,
            roll_deg: self.roll_deg,
            roughness_m: self.roughness_m,
            terrain,
        })
    }
}

impl TerrainDraft {
    fn parse(self, single: bool) -> Result<TerrainShare, FieldError> {
        let terrain = match (self.domain, self.mission) {
            (Some(d), None) => TerrainRef::Domain(DomainName::parse("domain", &d)?),
            (None, Some(m)) => TerrainRef::Mission(MissionId::parse("mission", &m)?),
            _ => {
                return Err(FieldError::new("", "name exactly one of domain or mission"));
            }
        };
        let probability = match self.probability {
            Some(p) if p.is_finite() && (0.0..=1.0).contains(&p) => p,
            Some(p) => {
                return Err(FieldError::new(
                    "probability",
                    format!("must be in [0, 1], got {p}"),
                ));
            }
            None if single => 1.0,
            None => {
                return Err(FieldError::new(
                    "probability",
                    "needed when a segment has several terrains",
                ));
            }
        };
        Ok(TerrainShare {
            terrain,
            probability,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn draft() -> RouteDraft {
        RouteDraft {
            segments: vec![SegmentDraft {
                length_m: 10.0,
                pitch_deg: 12.0,
                ..Default::default()
            }],
            settings: SettingsDraft {
                speed_m_s: 0.05,
                ..Default::default()
            },
        }
    }

    #[test]
    fn defaults_fill_what_is_left_out() {
        let q = draft().parse().expect("parses");
        let s = q.settings;
        assert_eq!(s.y_threshold, DEFAULT_SLIP_THRESHOLD);
        assert_eq!(s.cvar_alpha, DEFAULT_ROUTE_CVAR_ALPHA);
        assert_eq!(s.samples, DEFAULT_SAMPLES);
        assert_eq!((s.seed, s.noise), (0, Noise::Observed));
        assert_eq!(q.on_extrapolation, OnExtrapolation::Answer);
        assert!(q.segments[0].terrain.is_empty() && !q.segments[0].descent());
    }

    #[test]
    fn each_bad_field_is_named() {
        let with = |f: &dyn Fn(&mut RouteDraft)| {
            let mut d = draft();
            f(&mut d);
            d.parse().expect_err("refused").field
        };
        assert_eq!(with(&|d| d.segments.clear()), "segments");
        assert_eq!(with(&|d| d.settings.speed_m_s = 0.0), "speed_m_s");
        assert_eq!(
            with(&|d| d.segments[0].length_m = -1.0),
            "segments[0].length_m"
        );
        assert_eq!(
            with(&|d| d.segments[0].pitch_deg = 91.0),
            "segments[0].pitch_deg"
        );
        assert_eq!(
            with(&|d| d.segments[0].roll_deg = Some(f64::NAN)),
            "segments[0].roll_deg"
        );
        assert_eq!(with(&|d| d.settings.cvar_alpha = Some(1.0)), "cvar_alpha");
        assert_eq!(with(&|d| d.settings.samples = Some(0)), "samples");
        assert_eq!(with(&|d| d.settings.noise = Some("loud".into())), "noise");
        assert_eq!(
            with(&|d| d.settings.on_extrapolation = Some("ignore".into())),
            "on_extrapolation"
        );
        assert_eq!(with(&|d| d.settings.seed = Some(1 << 53)), "seed");
        assert_eq!(
            with(&|d| d.settings.energy_budget_j = Some(f64::NAN)),
            "energy_budget_j"
        );
    }

    #[test]
    fn terrains_and_comparisons_are_checked() {
        let with = |f: &dyn Fn(&mut RouteDraft)| {
            let mut d = draft();
            f(&mut d);
            d.parse().expect_err("refused").field
        };
        let two = |p: Option<f64>| {
            vec![
                TerrainDraft {
                    domain: Some("gravel".into()),
                    probability: Some(0.5),
                    ..Default::default()
                },
                TerrainDraft {
                    domain: Some("bedrock".into()),
                    probability: p,
                    ..Default::default()
                },
            ]
        };
        assert_eq!(
            with(&|d| d.segments[0].terrain = two(None)),
            "segments[0].terrain[1].probability"
        );
        assert_eq!(
            with(&|d| d.segments[0].terrain = two(Some(0.4))),
            "segments[0].terrain"
        );
        let mut d = draft();
        d.segments[0].terrain = two(Some(0.5));
        assert_eq!(d.parse().expect("parses").segments[0].terrain.len(), 2);
        let many = vec![(None, draft()); MAX_COMPARED_ROUTES + 1];
        assert_eq!(
            parse_comparison(many).expect_err("too many").field,
            "routes"
        );
        let mut heavy = draft();
        heavy.settings.samples = Some(MAX_ROUTE_SAMPLES as u64);
        heavy.segments = vec![heavy.segments[0].clone(); 40];
        let pair = vec![(None, heavy.clone()), (Some("b".into()), heavy)];
        assert_eq!(
            parse_comparison(pair).expect_err("too heavy").field,
            "routes"
        );
        let named = parse_comparison(vec![(None, draft()), (Some("ridge".into()), draft())])
            .expect("parses");
        assert_eq!(
            (named[0].name.as_str(), named[1].name.as_str()),
            ("route 0", "ridge")
        );
        let blank = vec![(Some(" ".into()), draft())];
        assert_eq!(
            parse_comparison(blank).expect_err("blank").field,
            "routes[0].name"
        );
        let neither = vec![TerrainDraft::default()];
        assert_eq!(
            with(&|d| d.segments[0].terrain = neither.clone()),
            "segments[0].terrain[0]"
        );
    }
}
