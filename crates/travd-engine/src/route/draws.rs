//! The Monte Carlo half of a route's evaluation (method.md §11.3): draws
//! of the whole route from the joint predictives, draws of one segment
//! from its terrains' marginals, and the statistics of sorted draws.

use super::{INTERVAL_LEVEL, RouteSettings, STUCK_SLIP, Segment, Spread, Terrain, segment_time};
use crate::base::rng::SeededRng;
use crate::mixture::gaussian_mixture::Mixture;
use crate::mixture::joint_mixture::MixtureSampler;

/// Energy = power x time over draws of the segment alone (method.md
/// §11.3): per draw one terrain from the segment's probabilities, then
/// that terrain's slip and power, so that their coupling through the
/// terrain (sand: high slip and high power) is kept as in the route's
/// totals; given the terrain the two indices' models are independent
/// (§11.2). `None` when a terrain has no power model.
pub(crate) fn segment_energy(
    j: usize,
    s: &Segment,
    terrains: &[Terrain],
    settings: &RouteSettings,
) -> Option<Spread> {
    let observed = settings.noise.observed();
    let on_terrain: Vec<(Mixture, Mixture)> = s
        .terrain
        .iter()
        .map(|&(t, _)| {
            let power = terrains[t].power.as_ref()?.marginal(j, observed);
            Some((terrains[t].slip.marginal(j, observed), power))
        })
        .collect::<Option<_>>()?;
    let mut rng = SeededRng::fork(settings.seed, 1 + j as u64);
    let mut energy: Vec<f64> = (0..settings.samples)
        .map(|_| {
            let (slip, power) = &on_terrain[pick_position(&s.terrain, &mut rng)];
            let slip = draw(slip, &mut rng);
            if !s.descent && slip >= STUCK_SLIP {
                return f64::INFINITY;
            }
            let t = segment_time(s.length_m, settings.speed_m_s, s.descent, slip);
            draw(power, &mut rng) * t
        })
        .collect();
    energy.sort_by(f64::total_cmp);
    Some(spread(&energy))
}

fn draw(m: &Mixture, rng: &mut SeededRng) -> f64 {
    let mut u = rng.uniform();
    let last = m.weights.len() - 1;
    let c = m
        .weights
        .iter()
        .position(|&w| {
            u -= w;
            u < 0.0
        })
        .unwrap_or(last);
    m.means[c] + m.variances[c].max(0.0).sqrt() * rng.ziggurat_normal()
}

/// What the route's draws give.
pub(crate) struct RouteDraws {
    /// Draws where no climb reached the threshold.
    pub(crate) safe: usize,
    /// Draws where some climb was stuck.
    pub(crate) stuck: usize,
    /// Total time per draw.
    pub(crate) time: Vec<f64>,
    /// Total energy per draw.
    pub(crate) energy: Option<Vec<f64>>,
}

/// The route's joint Monte Carlo: per draw, every terrain's slip and power
/// functions over all segments at once (one component each), then each
/// segment's terrain from its probabilities.
pub(crate) fn draw_route(
    segments: &[Segment],
    terrains: &[Terrain],
    settings: &RouteSettings,
    with_energy: bool,
) -> RouteDraws {
    let observed = settings.noise.observed();
    let n = segments.len();
    let slip: Vec<MixtureSampler> = terrains
        .iter()
        .map(|t| MixtureSampler::new(&t.slip))
        .collect();
    let power: Vec<Option<MixtureSampler>> = terrains
        .iter()
        .map(|t| {
            t.power
                .as_ref()
                .filter(|_| with_energy)
                .map(MixtureSampler::new)
        })
        .collect();
    let mut slip_at = vec![vec![0.0; n]; terrains.len()];
    let mut power_at = vec![vec![0.0; n]; terrains.len()];
    let mut z = Vec::new();
    let mut rng = SeededRng::new(settings.seed);
    let mut out = RouteDraws {
        safe: 0,
        stuck: 0,
        time: Vec::with_capacity(settings.samples),
        energy: with_energy.then(|| Vec::with_capacity(settings.samples)),
    };
    for _ in 0..settings.samples {
        for (t, sampler) in slip.iter().enumerate() {
            sampler.draw(&mut rng, observed, &mut z, &mut slip_at[t]);
        }
        for (t, sampler) in power.iter().enumerate() {
            if let Some(sampler) = sampler {
                sampler.draw(&mut rng, observed, &mut z, &mut power_at[t]);
            }
        }
        let (mut exceeded, mut stuck, mut time, mut energy) = (false, false, 0.0, 0.0);
        for (j, s) in segments.iter().enumerate() {
            let t = pick_terrain(&s.terrain, &mut rng);
            let slip = slip_at[t][j];
            if !s.descent {
                exceeded |= slip >= settings.y_threshold;
                stuck |= slip >= STUCK_SLIP;
            }
            let dt = segment_time(s.length_m, settings.speed_m_s, s.descent, slip);
            time += dt;
            energy += power_at[t][j] * dt;
        }
        out.safe += usize::from(!exceeded);
        out.stuck += usize::from(stuck);
        out.time.push(time);
        if let Some(e) = out.energy.as_mut() {
            e.push(if stuck { f64::INFINITY } else { energy });
        }
    }
    out
}

fn pick_terrain(terrain: &[(usize, f64)], rng: &mut SeededRng) -> usize {
    terrain[pick_position(terrain, rng)].0
}

/// Where in `terrain` a draw from its probabilities lands (no draw for a
/// single terrain).
fn pick_position(terrain: &[(usize, f64)], rng: &mut SeededRng) -> usize {
    if terrain.len() == 1 {
        return 0;
    }
    let mut u = rng.uniform();
    for (i, &(_, p)) in terrain.iter().enumerate() {
        u -= p;
        if u < 0.0 {
            return i;
        }
    }
    terrain.len() - 1
}

/// The q-quantile of sorted draws, linearly interpolated (infinite when
/// either neighbour is).
fn sample_quantile(sorted: &[f64], q: f64) -> f64 {
    let at = q * (sorted.len() - 1) as f64;
    let (i, frac) = (at.floor() as usize, at.fract());
    let j = (i + 1).min(sorted.len() - 1);
    if frac == 0.0 || sorted[i] == sorted[j] {
        sorted[i]
    } else {
        sorted[i] + frac * (sorted[j] - sorted[i])
    }
}

pub(crate) fn spread(sorted: &[f64]) -> Spread {
    let tail = (1.0 - INTERVAL_LEVEL) / 2.0;
    Spread {
        median: sample_quantile(sorted, 0.5),
        lower: sample_quantile(sorted, tail),
        upper: sample_quantile(sorted, 1.0 - tail),
    }
}

/// The mean of the worst `ceil((1 - alpha) N)` sorted draws.
pub(crate) fn upper_cvar(sorted: &[f64], alpha: f64) -> f64 {
    let k = (((1.0 - alpha) * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    let tail = &sorted[sorted.len() - k..];
    tail.iter().sum::<f64>() / k as f64
}
