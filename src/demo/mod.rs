//! The bundled demo library: a seeded, synthetic nine-surface data set
//! shaped on the paper's description of its slip-slope and power-slope data
//! ("Slip-slope and power-slope dataset" and method.md §1). It is synthetic:
//! it lets the service and the evaluations run out of the box; it is not the
//! paper's measurements.

pub mod map;

use serde::{Deserialize, Serialize};

use crate::samples::Sample;
use travd_engine::base::rng::SeededRng;

/// How one surface's traverses are generated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurfaceProfile {
    /// Domain label.
    pub name: String,
    /// Slip at low slopes (the logistic's floor).
    pub slip_floor: f64,
    /// Slip the logistic rises to.
    pub slip_top: f64,
    /// Slope (degrees) where slip is half-way up.
    pub slip_mid_deg: f64,
    /// Width (degrees) of the rise: small is sudden.
    pub slip_width_deg: f64,
    /// Window-to-window slip noise sd at 0 degrees.
    pub slip_noise: f64,
    /// Extra slip noise sd per degree of slope.
    pub slip_noise_per_deg: f64,
    /// Bed tilts driven (degrees).
    pub tilts_deg: Vec<f64>,
    /// Traverses per tilt.
    pub traverses_per_tilt: usize,
    /// Power at 0 degrees (W).
    pub power_intercept_w: f64,
    /// Power increase per degree (W/deg).
    pub power_slope_w_per_deg: f64,
    /// Power noise sd (W).
    pub power_noise_w: f64,
    /// Slip anchors (pitch, slip) per method.md §1.
    pub anchors: Vec<(f64, f64)>,
}

/// All generating parameters of the demo library.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemoParameters {
    /// Seed of every draw.
    pub seed: u64,
    /// One-second windows per traverse.
    pub windows_per_traverse: usize,
    /// Pitch estimation noise sd per window (degrees; the paper's ~1 deg).
    pub pitch_noise_deg: f64,
    /// Surfaces.
    pub surfaces: Vec<SurfaceProfile>,
    /// Roll and roughness effects; none in the bundled library, whose
    /// traverses are straight up the tilted bed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub terrain: Option<TerrainEffects>,
}

/// How roll and roughness change slip and power, for a library whose
/// traverses cross the slope and rough patches: each traverse has its own
/// roll (uniform in `+-roll_range_deg`, plus the windows' 0.8 deg noise)
/// and roughness (uniform in `[0, roughness_max_m]`). Both act on slip as
/// extra slope, `pitch + roll_equivalent |roll| + roughness_equivalent
/// roughness` in the logistic: a sidehill and a rough bed make the wheels
/// sink and slip as a steeper climb does. Power rises by
/// `power_per_roll_w |roll| + power_per_roughness_w roughness`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TerrainEffects {
    /// Largest traverse roll (degrees).
    pub roll_range_deg: f64,
    /// Degrees of extra slope per degree of roll.
    pub roll_equivalent: f64,
    /// Largest traverse roughness (m, rms height).
    pub roughness_max_m: f64,
    /// Degrees of extra slope per metre of roughness.
    pub roughness_equivalent_deg_per_m: f64,
    /// Watts per degree of roll.
    pub power_per_roll_w: f64,
    /// Watts per metre of roughness.
    pub power_per_roughness_w: f64,
}

impl TerrainEffects {
    /// The effects of `travd demo-data --terrain-effects`.
    pub fn demo() -> Self {
        Self {
            roll_range_deg: 12.0,
            roll_equivalent: 0.5,
            roughness_max_m: 0.06,
            roughness_equivalent_deg_per_m: 80.0,
            power_per_roll_w: 0.3,
            power_per_roughness_w: 60.0,
        }
    }

    /// The slope slip responds to, and the power added.
    fn apply(&self, pitch: f64, roll: f64, roughness: f64) -> (f64, f64) {
        (
            pitch
                + self.roll_equivalent * roll.abs()
                + self.roughness_equivalent_deg_per_m * roughness,
            self.power_per_roll_w * roll.abs() + self.power_per_roughness_w * roughness,
        )
    }
}

#[allow(clippy::too_many_arguments)]
fn surface(
    name: &str,
    (floor, top, mid, width): (f64, f64, f64, f64),
    (noise, noise_per_deg): (f64, f64),
    tilts: &[f64],
    traverses: usize,
    (p0, p1, pn): (f64, f64, f64),
    stuck_deg: f64,
) -> SurfaceProfile {
    SurfaceProfile {
        name: name.into(),
        slip_floor: floor,
        slip_top: top,
        slip_mid_deg: mid,
        slip_width_deg: width,
        slip_noise: noise,
        slip_noise_per_deg: noise_per_deg,
        tilts_deg: tilts.to_vec(),
        traverses_per_tilt: traverses,
        power_intercept_w: p0,
        power_slope_w_per_deg: p1,
        power_noise_w: pn,
        anchors: vec![(0.0, 0.0), (stuck_deg, 1.0)],
    }
}

impl DemoParameters {
    /// The shipped library's parameters. The shapes follow the paper's text:
    /// sands rise fast (rough sand noisiest and highest), small rocks most
    /// variable with a gradual rise to ~1 near 20 deg, gravel moderate and
    /// gravel with sand a little lower, bedrock ~0 to 25 deg, sand-covered
    /// bedrock ~0 then a sudden rise above 15 deg (stuck by 25), sand over
    /// bedrock like sand-covered bedrock. Power is linear in slope, steeper
    /// where slip is high.
    pub fn paper_like(seed: u64) -> Self {
        let t5 = [0.0, 5.0, 10.0, 15.0, 20.0];
        let t6 = [0.0, 5.0, 10.0, 15.0, 20.0, 25.0];
        let t7 = [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0];
        Self {
            seed,
            windows_per_traverse: 15,
            pitch_noise_deg: 1.0,
            surfaces: [sand_surfaces(&t5, &t6), rock_surfaces(&t5, &t6, &t7)].concat(),
            terrain: None,
        }
    }
}

/// The sands: fast-rising slip, rough sand noisiest and highest.
fn sand_surfaces(t5: &[f64], t6: &[f64]) -> Vec<SurfaceProfile> {
    vec![
        surface(
            "rough_sand",
            (0.02, 1.0, 11.5, 3.2),
            (0.05, 0.004),
            t5,
            2,
            (24.0, 1.55, 2.5),
            24.0,
        ),
        surface(
            "loose_sand",
            (0.0, 0.95, 13.0, 3.0),
            (0.035, 0.001),
            t5,
            2,
            (23.0, 1.40, 1.7),
            26.0,
        ),
        surface(
            "compacted_sand",
            (0.0, 0.9, 15.0, 3.0),
            (0.035, 0.001),
            t6,
            2,
            (22.0, 1.30, 1.4),
            28.0,
        ),
    ]
}

/// Rocks, gravels and bedrock: slower rises, bedrock ~0 to 25 deg.
fn rock_surfaces(t5: &[f64], t6: &[f64], t7: &[f64]) -> Vec<SurfaceProfile> {
    vec![
        surface(
            "small_rocks",
            (0.05, 1.05, 13.5, 4.5),
            (0.12, 0.009),
            t5,
            2,
            (26.0, 1.50, 3.0),
            24.0,
        ),
        surface(
            "gravel",
            (0.03, 0.95, 18.0, 4.5),
            (0.06, 0.004),
            t6,
            2,
            (23.0, 1.20, 2.0),
            32.0,
        ),
        surface(
            "gravel_with_sand",
            (0.02, 0.9, 19.5, 4.5),
            (0.05, 0.002),
            t6,
            2,
            (22.5, 1.15, 1.7),
            34.0,
        ),
        surface(
            "sand_over_bedrock",
            (0.02, 1.0, 18.5, 1.8),
            (0.05, 0.006),
            t6,
            2,
            (21.0, 1.20, 2.0),
            27.0,
        ),
        surface(
            "sand_covered_bedrock",
            (0.01, 1.0, 19.0, 1.5),
            (0.03, 0.003),
            t6,
            2,
            (20.5, 1.15, 1.6),
            27.0,
        ),
        surface(
            "bedrock",
            (0.0, 0.9, 34.0, 3.0),
            (0.02, 0.0),
            t7,
            2,
            (20.0, 0.95, 1.3),
            42.0,
        ),
    ]
}

/// Mean slip of a surface at `pitch`: a logistic rise from floor to top.
pub fn mean_slip(s: &SurfaceProfile, pitch: f64) -> f64 {
    s.slip_floor
        + (s.slip_top - s.slip_floor) / (1.0 + (-(pitch - s.slip_mid_deg) / s.slip_width_deg).exp())
}

/// Generates the library: per surface, traverses at each tilt, one sample
/// per one-second window, then the surface's anchors (marked).
pub fn generate(params: &DemoParameters) -> Vec<Sample> {
    let mut rng = SeededRng::new(params.seed);
    let mut out = Vec::new();
    for (surface, s) in params.surfaces.iter().enumerate() {
        for (tilt_at, &tilt) in s.tilts_deg.iter().enumerate() {
            for traverse in 0..s.traverses_per_tilt {
                // Drawn only with effects, so the bundled library's draws
                // (and bytes) stay what they were.
                let (traverse_roll, roughness) = match &params.terrain {
                    Some(t) => (
                        rng.uniform_in(-t.roll_range_deg, t.roll_range_deg),
                        Some(round(rng.uniform_in(0.0, t.roughness_max_m), 4)),
                    ),
                    None => (0.0, None),
                };
                for w in 0..params.windows_per_traverse {
                    let pitch = tilt + params.pitch_noise_deg * rng.normal();
                    let sd = s.slip_noise + s.slip_noise_per_deg * pitch.max(0.0);
                    // The roll is drawn here, as the bundled library always
                    // drew it, and used below.
                    let z_slip = rng.normal();
                    let z_power = rng.normal();
                    let roll = round(traverse_roll + 0.8 * rng.normal(), 3);
                    let (effective, extra_power) = match &params.terrain {
                        Some(t) => t.apply(pitch, roll, roughness.unwrap_or(0.0)),
                        None => (pitch, 0.0),
                    };
                    // Slip above 1 is downhill skid; below about -0.2 is not
                    // physical for a driven wheel on a climb.
                    let severity = mean_slip(s, effective);
                    let slip = (severity + sd * z_slip).clamp(-0.2, 1.3);
                    let power = s.power_intercept_w
                        + s.power_slope_w_per_deg * pitch
                        + 4.0 * severity
                        + extra_power
                        + s.power_noise_w * z_power;
                    out.push(Sample {
                        domain: s.name.clone(),
                        pitch_deg: round(pitch, 3),
                        roll_deg: Some(roll),
                        roughness_m: roughness,
                        slip: Some(round(slip, 4)),
                        power_w: Some(round(power, 2)),
                        anchor: false,
                        rover: Some("demo-rover".into()),
                        time: Some(demo_time(
                            surface,
                            tilt_at * s.traverses_per_tilt + traverse,
                            w,
                        )),
                    });
                }
            }
        }
        for &(pitch, slip) in &s.anchors {
            out.push(Sample {
                domain: s.name.clone(),
                pitch_deg: pitch,
                roll_deg: Some(0.0),
                // Anchors are of a straight climb on a smooth bed.
                roughness_m: params.terrain.as_ref().map(|_| 0.0),
                slip: Some(slip),
                power_w: None,
                anchor: true,
                rover: None,
                time: None,
            });
        }
    }
    out
}

fn round(v: f64, digits: i32) -> f64 {
    let f = 10f64.powi(digits);
    (v * f).round() / f
}

/// A demo window's time stamp: surface `surface` driven on day `surface`
/// of 2026, traverse `traverse` starting every 10 minutes, windows of 1 s.
fn demo_time(surface: usize, traverse: usize, window: usize) -> String {
    // 2026-01-01T00:00:00Z in Unix seconds.
    const START: u64 = 1_767_225_600;
    let t = START + surface as u64 * 86_400 + traverse as u64 * 600 + window as u64;
    crate::domain::SampleTime::parse("time", &t.to_string())
        .map(|t| t.as_str().to_string())
        .unwrap_or_else(|_| t.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn library_has_nine_surfaces_of_plausible_size_and_shape() {
        let params = DemoParameters::paper_like(2026);
        let samples = generate(&params);
        assert_eq!(samples, generate(&params), "seeded");
        for s in &params.surfaces {
            let measured: Vec<&Sample> = samples
                .iter()
                .filter(|x| x.domain == s.name && !x.anchor)
                .collect();
            assert!(
                (100..=250).contains(&measured.len()),
                "{} has {}",
                s.name,
                measured.len()
            );
            assert_eq!(
                samples
                    .iter()
                    .filter(|x| x.domain == s.name && x.anchor)
                    .count(),
                2
            );
        }
        // Paper's shapes: bedrock ~0 at 25 deg; sand-covered bedrock flat then stuck.
        let p = &params.surfaces;
        let by = |n: &str| p.iter().find(|s| s.name == n).unwrap();
        assert!(mean_slip(by("bedrock"), 25.0) < 0.05);
        assert!(mean_slip(by("sand_covered_bedrock"), 12.0) < 0.05);
        assert!(mean_slip(by("sand_covered_bedrock"), 25.0) > 0.95);
        assert!(mean_slip(by("rough_sand"), 15.0) > mean_slip(by("loose_sand"), 15.0));
        assert!(mean_slip(by("gravel"), 20.0) > mean_slip(by("gravel_with_sand"), 20.0));
        assert!((0.8..1.05).contains(&mean_slip(by("small_rocks"), 20.0)));
    }

    /// With terrain effects, roll and roughness vary by traverse and add
    /// slip as extra slope: over the whole library, windows with |roll|
    /// above 6 degrees slip more above their surface's pitch-only curve
    /// than windows with |roll| below 3.
    #[test]
    fn terrain_effects_add_roll_and_roughness_that_matter() {
        let mut params = DemoParameters::paper_like(2026);
        params.terrain = Some(TerrainEffects::demo());
        let samples = generate(&params);
        let measured: Vec<&Sample> = samples.iter().filter(|x| !x.anchor).collect();
        assert!(
            measured
                .iter()
                .all(|x| x.roughness_m.is_some_and(|h| (0.0..=0.06).contains(&h)))
        );
        let excess = |keep: &dyn Fn(f64) -> bool| {
            let v: Vec<f64> = measured
                .iter()
                .filter(|x| keep(x.roll_deg.unwrap_or(0.0).abs()))
                .map(|x| {
                    let s = params
                        .surfaces
                        .iter()
                        .find(|s| s.name == x.domain)
                        .expect("surface");
                    x.slip.unwrap_or(0.0) - mean_slip(s, x.pitch_deg)
                })
                .collect();
            assert!(v.len() > 100, "{} windows", v.len());
            v.iter().sum::<f64>() / v.len() as f64
        };
        let (sidehill, straight) = (excess(&|r| r > 6.0), excess(&|r| r < 3.0));
        assert!(sidehill > straight + 0.03, "{sidehill} vs {straight}");
        // The bundled library has neither: its rolls are the windows' noise.
        let bundled = generate(&DemoParameters::paper_like(2026));
        assert!(bundled.iter().all(|x| x.roughness_m.is_none()));
    }
}
