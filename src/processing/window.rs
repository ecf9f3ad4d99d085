//! Windowing a traverse into samples (method.md §1): per window of `dt`
//! seconds, wheel-odometry distance d_w, visual-inertial distance d_vi along
//! the heading, slip by eq. 18, power as the sum of V*I with the profile's
//! mirroring, and pitch, roll and roughness of a plane fitted to the points
//! in the volume the wheels swept. Records stream in; a window is emitted
//! once every channel can have reported past its end.

use std::collections::BTreeMap;

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use super::ProcessingError;
use super::records::Record;
use super::vehicle::VehicleProfile;
use crate::domain::SampleTime;
use crate::samples::Sample;

/// Clouds older than this before a window still count for its terrain
/// (the ground under the wheels was seen before they reached it).
const CLOUD_HORIZON_S: f64 = 30.0;

/// Shortest window: far above the f64 spacing of any accepted record time
/// (see [`super::records::MAX_TIME_S`]), so a window always ends after it
/// starts.
pub const MIN_WINDOW_S: f64 = 1e-3;

/// Why a window gave no sample.
#[derive(Debug, Clone, PartialEq)]
pub enum SkipReason {
    /// The wheels barely turned: slip is undefined.
    Stationary {
        /// Wheel-odometry distance (m).
        distance_m: f64,
    },
    /// A channel has no data across the window, or a gap longer than the
    /// profile's `max_gap_s`.
    Gap {
        /// The channel, e.g. `encoder front_left`.
        channel: String,
    },
    /// Too few points in the swept volume for a plane.
    TooFewPoints {
        /// Points found.
        found: usize,
    },
    /// The points do not determine a plane (all on one line).
    DegeneratePoints,
    /// A computed value is not finite.
    NonFinite {
        /// Which value.
        what: &'static str,
    },
}

impl SkipReason {
    /// A stable name for counting.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Stationary { .. } => "stationary",
            Self::Gap { .. } => "gap",
            Self::TooFewPoints { .. } => "too_few_points",
            Self::DegeneratePoints => "degenerate_points",
            Self::NonFinite { .. } => "non_finite",
        }
    }
}

impl std::fmt::Display for SkipReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Stationary { distance_m } => {
                write!(f, "stationary (wheels travelled {distance_m:.4} m)")
            }
            Self::Gap { channel } => write!(f, "gap in {channel}"),
            Self::TooFewPoints { found } => write!(f, "{found} points in the swept volume"),
            Self::DegeneratePoints => write!(f, "swept-volume points do not span a plane"),
            Self::NonFinite { what } => write!(f, "{what} is not finite"),
        }
    }
}

/// One window's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowOutcome {
    /// Window start (s).
    pub start: f64,
    /// The sample, or why there is none.
    pub result: Result<Sample, SkipReason>,
}

/// Windows seen, samples made and skips by reason.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ProcessingReport {
    /// Windows closed.
    pub windows: usize,
    /// Samples made.
    pub samples: usize,
    /// Skipped windows by reason kind.
    pub skipped: BTreeMap<String, usize>,
}

impl ProcessingReport {
    /// Counts an outcome (and logs a skip with its reason).
    pub fn count(&mut self, outcome: &WindowOutcome) {
        self.windows += 1;
        match &outcome.result {
            Ok(_) => self.samples += 1,
            Err(reason) => {
                tracing::debug!(start = outcome.start, %reason, "window skipped");
                *self.skipped.entry(reason.kind().to_string()).or_insert(0) += 1;
            }
        }
    }
}

/// A time series kept in time order.
#[derive(Debug, Clone)]
struct Series<T> {
    points: Vec<(f64, T)>,
}

impl<T> Default for Series<T> {
    fn default() -> Self {
        Self { points: Vec::new() }
    }
}

impl<T> Series<T> {
    fn insert(&mut self, t: f64, v: T) {
        let at = self.points.partition_point(|(s, _)| *s <= t);
        self.points.insert(at, (t, v));
    }

    /// Drops points before `t`, keeping the last one before it (for
    /// interpolation at `t`).
    fn prune_before(&mut self, t: f64) {
        let keep_from = self
            .points
            .partition_point(|(s, _)| *s < t)
            .saturating_sub(1);
        self.points.drain(..keep_from);
    }

    /// Times of the last point at or before `t` and the first after it.
    fn around(&self, t: f64) -> (Option<f64>, Option<f64>) {
        let i = self.points.partition_point(|(s, _)| *s <= t);
        (
            i.checked_sub(1).map(|j| self.points[j].0),
            self.points.get(i).map(|p| p.0),
        )
    }

    /// The points bracketing [start, end]: the last at or before start to
    /// the first at or after end, if the series covers the window with no
    /// gap over `max_gap`.
    fn covering(&self, start: f64, end: f64, max_gap: f64) -> Option<&[(f64, T)]> {
        let first = self
            .points
            .partition_point(|(s, _)| *s <= start)
            .checked_sub(1)?;
        let last = self.points.partition_point(|(s, _)| *s < end);
        if last >= self.points.len() {
            return None;
        }
        let span = &self.points[first..=last];
        span.windows(2)
            .all(|w| w[1].0 - w[0].0 <= max_gap)
            .then_some(span)
    }
}

fn lerp(a: f64, b: f64, t0: f64, t1: f64, t: f64) -> f64 {
    if t1 <= t0 {
        return b;
    }
    a + (b - a) * (t - t0) / (t1 - t0)
}

/// Pose as the processor keeps it.
#[derive(Debug, Clone)]
struct Pose {
    position: Vector3<f64>,
    orientation: UnitQuaternion<f64>,
}

impl Pose {
    fn forward(&self) -> Vector3<f64> {
        self.orientation * Vector3::x()
    }
}

/// Turns a stream of records into windows.
pub struct Processor {
    profile: VehicleProfile,
    domain: String,
    dt: f64,
    encoders: BTreeMap<String, Series<f64>>,
    motors: BTreeMap<String, Series<f64>>,
    poses: Series<Pose>,
    clouds: Series<Vec<Vector3<f64>>>,
    next_start: Option<f64>,
    latest: f64,
    report: ProcessingReport,
}

impl Processor {
    /// A processor for one traverse of `profile` on `domain`, windows of
    /// `dt` seconds.
    pub fn new(profile: VehicleProfile, domain: &str, dt: f64) -> Result<Self, ProcessingError> {
        if !(dt.is_finite() && dt >= MIN_WINDOW_S) {
            return Err(ProcessingError::Profile(format!(
                "the window must be at least {MIN_WINDOW_S} s, got {dt} s"
            )));
        }
        Ok(Self {
            profile,
            domain: domain.to_string(),
            dt,
            encoders: BTreeMap::new(),
            motors: BTreeMap::new(),
            poses: Series::default(),
            clouds: Series::default(),
            next_start: None,
            latest: f64::NEG_INFINITY,
            report: ProcessingReport::default(),
        })
    }

    /// What has been closed so far.
    pub fn report(&self) -> &ProcessingReport {
        &self.report
    }

    /// Takes one record; returns the windows it closed.
    pub fn push(&mut self, record: Record) -> Result<Vec<WindowOutcome>, ProcessingError> {
        record.validate().map_err(ProcessingError::Record)?;
        let t = record.time();
        match record {
            Record::Encoder { wheel, counts, .. } => self
                .encoders
                .entry(wheel)
                .or_default()
                .insert(t, counts as f64),
            Record::Motor {
                motor,
                voltage,
                current,
                ..
            } => self
                .motors
                .entry(motor)
                .or_default()
                .insert(t, voltage * current),
            Record::Pose {
                position,
                orientation,
                ..
            } => {
                let [w, x, y, z] = orientation;
                self.poses.insert(
                    t,
                    Pose {
                        position: Vector3::from(position),
                        orientation: UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                            w, x, y, z,
                        )),
                    },
                );
            }
            Record::Cloud { points, .. } => self
                .clouds
                .insert(t, points.into_iter().map(Vector3::from).collect()),
        }
        if self.next_start.is_none_or(|s| t < s) && self.report.windows == 0 {
            self.next_start = Some(t);
        }
        self.latest = self.latest.max(t);
        Ok(self.close_windows(self.profile.max_gap_s))
    }

    /// Closes every window that ended by the last record.
    pub fn finish(&mut self) -> Vec<WindowOutcome> {
        self.close_windows(0.0)
    }

    fn close_windows(&mut self, margin: f64) -> Vec<WindowOutcome> {
        let mut out = Vec::new();
        while let Some(start) = self.next_start {
            let end = start + self.dt;
            if end + margin > self.latest {
                break;
            }
            let skipped = self.data_free_windows(start, margin);
            if skipped >= 1.0 {
                // Counted, not built: a clock jump of years must not make a
                // window per second (the fuzzer found one eating gigabytes).
                tracing::debug!(start, windows = skipped, "windows with no record skipped");
                // At most 1e11 s / 1e-3 s windows: exact in f64 and usize.
                let count = skipped as usize;
                self.report.windows = self.report.windows.saturating_add(count);
                let gaps = self.report.skipped.entry("gap".into()).or_insert(0);
                *gaps = gaps.saturating_add(count);
                let next = start + self.dt * skipped;
                self.next_start = Some(next);
                self.prune(next);
                continue;
            }
            let outcome = WindowOutcome {
                start,
                result: self.window(start, end),
            };
            self.report.count(&outcome);
            out.push(outcome);
            self.next_start = Some(end);
            self.prune(end);
        }
        out
    }

    /// How many windows from `start` lie wholly inside a stretch longer
    /// than `max_gap_s` with no record of any channel, and may close now.
    /// Each is a gap whatever else it would be checked for: every channel's
    /// points straddling it are further apart than `max_gap_s`.
    fn data_free_windows(&self, start: f64, margin: f64) -> f64 {
        let (mut before, mut after) = (f64::NEG_INFINITY, f64::INFINITY);
        let mut note = |(b, a): (Option<f64>, Option<f64>)| {
            before = before.max(b.unwrap_or(f64::NEG_INFINITY));
            after = after.min(a.unwrap_or(f64::INFINITY));
        };
        for s in self.encoders.values().chain(self.motors.values()) {
            note(s.around(start));
        }
        note(self.poses.around(start));
        note(self.clouds.around(start));
        if !after.is_finite() || after - before <= self.profile.max_gap_s {
            return 0.0;
        }
        let inside = ((after - start) / self.dt).floor();
        let closable = ((self.latest - margin - start) / self.dt).floor();
        inside.min(closable).max(0.0)
    }

    fn prune(&mut self, next_start: f64) {
        let keep = next_start - self.profile.max_gap_s;
        for s in self.encoders.values_mut().chain(self.motors.values_mut()) {
            s.prune_before(keep);
        }
        self.poses.prune_before(keep);
        self.clouds.prune_before(next_start - CLOUD_HORIZON_S);
    }

    fn window(&self, start: f64, end: f64) -> Result<Sample, SkipReason> {
        let d_w = self.wheel_travel(start, end)?;
        let d_vi = self.visual_travel(start, end)?;
        // Reversing: both distances change sign; eq. 18 is for forward travel.
        let (d_w, d_vi) = if d_w < 0.0 {
            (-d_w, -d_vi)
        } else {
            (d_w, d_vi)
        };
        // eq. 18
        let slip = if d_vi <= d_w {
            1.0 - d_vi / d_w
        } else {
            d_w / d_vi - 1.0
        };

        let power = self.power(start, end)?;
        let (pitch, roll, roughness) = self.terrain(start, end)?;
        for (what, v) in [
            ("slip", slip),
            ("power", power),
            ("pitch", pitch),
            ("roll", roll),
            ("roughness", roughness),
        ] {
            if !v.is_finite() {
                return Err(SkipReason::NonFinite { what });
            }
        }
        Ok(Sample {
            slip: Some(slip),
            power_w: Some(power),
            roll_deg: Some(roll),
            roughness_m: Some(roughness),
            rover: Some(self.profile.name.clone()),
            // The window's start read as Unix seconds: a log on its own
            // clock (seconds from its start) is shifted first (`travd
            // process --start-time`).
            time: Some(SampleTime::from_unix(start).as_str().to_string()),
            ..Sample::at(&self.domain, pitch)
        })
    }

    /// d_w: mean wheel travel from interpolated cumulative counts.
    fn wheel_travel(&self, start: f64, end: f64) -> Result<f64, SkipReason> {
        let gap = |channel: String| SkipReason::Gap { channel };
        let max_gap = self.profile.max_gap_s;
        let per_count = 2.0 * std::f64::consts::PI * self.profile.wheel_radius_m
            / self.profile.counts_per_revolution;
        let mut wheel_travel = Vec::new();
        for wheel in &self.profile.wheels {
            let span = self
                .encoders
                .get(&wheel.name)
                .and_then(|s| s.covering(start, end, max_gap))
                .ok_or_else(|| gap(format!("encoder {}", wheel.name)))?;
            let at = |t: f64| {
                let i = span
                    .partition_point(|(s, _)| *s <= t)
                    .clamp(1, span.len() - 1);
                let ((t0, c0), (t1, c1)) = (span[i - 1], span[i]);
                lerp(c0, c1, t0, t1, t)
            };
            wheel_travel.push((at(end) - at(start)) * per_count);
        }
        let d_w = wheel_travel.iter().sum::<f64>() / wheel_travel.len().max(1) as f64;
        if d_w.abs() < self.profile.min_distance_m {
            return Err(SkipReason::Stationary { distance_m: d_w });
        }
        Ok(d_w)
    }

    /// d_vi: the pose track's travel along the vehicle's forward axis.
    fn visual_travel(&self, start: f64, end: f64) -> Result<f64, SkipReason> {
        let max_gap = self.profile.max_gap_s;
        let poses = self
            .poses
            .covering(start, end, max_gap)
            .ok_or_else(|| SkipReason::Gap {
                channel: "pose".into(),
            })?;
        let mut track: Vec<Pose> = vec![pose_at(poses, start)];
        track.extend(
            poses
                .iter()
                .filter(|(t, _)| *t > start && *t < end)
                .map(|(_, p)| p.clone()),
        );
        track.push(pose_at(poses, end));
        let d_vi: f64 = track
            .windows(2)
            .map(|w| (w[1].position - w[0].position).dot(&w[0].forward()))
            .sum();
        Ok(d_vi)
    }

    /// Power: the mean V*I of each logged motor over the window, times the
    /// motors it stands for.
    fn power(&self, start: f64, end: f64) -> Result<f64, SkipReason> {
        let gap = |channel: String| SkipReason::Gap { channel };
        let max_gap = self.profile.max_gap_s;
        let mut power = 0.0;
        for motor in &self.profile.logged_motors {
            let span = self
                .motors
                .get(motor)
                .and_then(|s| s.covering(start, end, max_gap))
                .ok_or_else(|| gap(format!("motor {motor}")))?;
            let inside: Vec<f64> = span
                .iter()
                .filter(|(t, _)| *t >= start && *t < end)
                .map(|(_, p)| *p)
                .collect();
            if inside.is_empty() {
                return Err(gap(format!("motor {motor}")));
            }
            power += inside.iter().sum::<f64>() / inside.len() as f64
                * self.profile.motor_multiplicity(motor);
        }
        Ok(power)
    }

    /// Terrain pitch, roll and roughness: the heading frame at mid-window
    /// (x along the heading, horizontal; z up), the wheels' strips swept
    /// over the window, a plane fitted through their points.
    fn terrain(&self, start: f64, end: f64) -> Result<(f64, f64, f64), SkipReason> {
        let poses = self
            .poses
            .covering(start, end, self.profile.max_gap_s)
            .ok_or_else(|| SkipReason::Gap {
                channel: "pose".into(),
            })?;
        let mid = pose_at(poses, 0.5 * (start + end));
        let f = mid.forward();
        let heading = Vector3::new(f.x, f.y, 0.0);
        if heading.norm() < 1e-9 {
            return Err(SkipReason::NonFinite { what: "heading" });
        }
        let x_h = heading.normalize();
        let y_h = Vector3::new(-x_h.y, x_h.x, 0.0);
        let travel = (pose_at(poses, end).position - pose_at(poses, start).position)
            .dot(&x_h)
            .abs();
        let half_width = 0.5 * self.profile.wheel_width_m;
        let local: Vec<Vector3<f64>> = self
            .clouds
            .points
            .iter()
            // Pruning keeps one older cloud for interpolation; the horizon
            // keeps it (possibly from another traverse) off this terrain.
            .filter(|(t, _)| (start - CLOUD_HORIZON_S..=end).contains(t))
            .flat_map(|(_, pts)| pts.iter())
            .map(|p| {
                let d = p - mid.position;
                Vector3::new(d.dot(&x_h), d.dot(&y_h), d.z)
            })
            .filter(|q| {
                q.z.abs() <= self.profile.max_height_m
                    && self.profile.wheels.iter().any(|w| {
                        (q.x - w.x).abs() <= 0.5 * travel + half_width
                            && (q.y - w.y).abs() <= half_width
                    })
            })
            .collect();
        if local.len() < self.profile.min_points {
            return Err(SkipReason::TooFewPoints { found: local.len() });
        }
        let (a, b, c) = fit_plane(&local).ok_or(SkipReason::DegeneratePoints)?;
        let scale = (1.0 + a * a + b * b).sqrt();
        let roughness = (local
            .iter()
            .map(|q| ((q.z - a * q.x - b * q.y - c) / scale).powi(2))
            .sum::<f64>()
            / local.len() as f64)
            .sqrt();
        let pitch = a.atan().to_degrees();
        let roll = b.atan().to_degrees();
        Ok((pitch, roll, roughness))
    }
}

/// The pose at `t`, interpolated (slerp for the orientation) within the
/// covering `poses`.
fn pose_at(poses: &[(f64, Pose)], t: f64) -> Pose {
    let i = poses
        .partition_point(|(s, _)| *s <= t)
        .clamp(1, poses.len() - 1);
    let ((t0, a), (t1, b)) = (&poses[i - 1], &poses[i]);
    let f = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
    Pose {
        position: a.position + (b.position - a.position) * f,
        orientation: a.orientation.slerp(&b.orientation, f),
    }
}

/// Least squares `z = a x + b y + c` through the normal equations, solved
/// by Cholesky; `None` if they are singular.
fn fit_plane(points: &[Vector3<f64>]) -> Option<(f64, f64, f64)> {
    // Centred, so the normal matrix is well conditioned far from the origin.
    let n = points.len() as f64;
    let centre = points.iter().sum::<Vector3<f64>>() / n;
    let mut m = Matrix3::zeros();
    let mut rhs = Vector3::zeros();
    for p in points {
        let d = p - centre;
        let row = Vector3::new(d.x, d.y, 1.0);
        m += row * row.transpose();
        rhs += row * d.z;
    }
    let solution = m.cholesky()?.solve(&rhs);
    let (a, b) = (solution.x, solution.y);
    Some((a, b, centre.z - a * centre.x - b * centre.y + solution.z))
}

/// Processes a whole log: every window, in time order.
pub fn process(
    records: Vec<Record>,
    profile: &VehicleProfile,
    domain: &str,
    dt: f64,
) -> Result<(Vec<Sample>, ProcessingReport), ProcessingError> {
    let mut processor = Processor::new(profile.clone(), domain, dt)?;
    let mut records = records;
    records.sort_by(|a, b| a.time().total_cmp(&b.time()));
    let mut samples = Vec::new();
    for r in records {
        samples.extend(processor.push(r)?.into_iter().filter_map(|o| o.result.ok()));
    }
    samples.extend(processor.finish().into_iter().filter_map(|o| o.result.ok()));
    Ok((samples, processor.report().clone()))
}
