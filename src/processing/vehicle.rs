//! The vehicle profile: geometry, encoders, and which motors are logged.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::ProcessingError;

/// A wheel's place in the vehicle frame (x forward, y left), metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Wheel {
    /// Name used by the encoder records.
    pub name: String,
    /// Forward offset from the vehicle origin.
    pub x: f64,
    /// Leftward offset.
    pub y: f64,
}

/// A vehicle, as a TOML file.
///
/// ```toml
/// name = "rover-7"
/// wheel_radius_m = 0.09
/// counts_per_revolution = 4096
/// wheelbase_m = 0.5
/// track_width_m = 0.45
/// wheel_width_m = 0.08
/// logged_motors = ["front_right", "rear_right"]
/// [mirror]              # unlogged motor = the logged one it copies
/// front_left = "front_right"
/// rear_left = "rear_right"
/// [[wheels]]
/// name = "front_left"
/// x = 0.25
/// y = 0.225
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleProfile {
    /// Rover name written into the samples.
    pub name: String,
    /// Wheel radius (m).
    pub wheel_radius_m: f64,
    /// Encoder counts per wheel revolution.
    pub counts_per_revolution: f64,
    /// Distance between front and rear axles (m).
    pub wheelbase_m: f64,
    /// Distance between left and right wheel centres (m).
    pub track_width_m: f64,
    /// Wheel width (m): the swept strip's width.
    pub wheel_width_m: f64,
    /// Wheels with encoders. Default: four wheels at (+-wheelbase/2,
    /// +-track/2) named front_left, front_right, rear_left, rear_right.
    #[serde(default)]
    pub wheels: Vec<Wheel>,
    /// Motors whose voltage and current are logged.
    pub logged_motors: Vec<String>,
    /// Unlogged motors estimated as a copy of a logged one (the paper
    /// mirrors the right wheels to the left).
    #[serde(default)]
    pub mirror: BTreeMap<String, String>,
    /// Below this wheel-odometry distance (m) a window is "stationary".
    #[serde(default = "default_min_distance")]
    pub min_distance_m: f64,
    /// Fewest swept-volume points for a plane.
    #[serde(default = "default_min_points")]
    pub min_points: usize,
    /// Largest gap between two messages of a channel inside a window (s).
    #[serde(default = "default_max_gap")]
    pub max_gap_s: f64,
    /// Points farther than this above or below the vehicle origin are not
    /// terrain (m).
    #[serde(default = "default_max_height")]
    pub max_height_m: f64,
}

fn default_min_distance() -> f64 {
    0.02
}
fn default_min_points() -> usize {
    30
}
fn default_max_gap() -> f64 {
    0.5
}
fn default_max_height() -> f64 {
    1.0
}

impl VehicleProfile {
    /// Reads and checks a TOML profile.
    pub fn from_toml(text: &str) -> Result<Self, ProcessingError> {
        let mut p: Self =
            toml::from_str(text).map_err(|e| ProcessingError::Profile(e.to_string()))?;
        if p.wheels.is_empty() {
            let (hx, hy) = (p.wheelbase_m / 2.0, p.track_width_m / 2.0);
            p.wheels = [
                ("front_left", hx, hy),
                ("front_right", hx, -hy),
                ("rear_left", -hx, hy),
                ("rear_right", -hx, -hy),
            ]
            .into_iter()
            .map(|(name, x, y)| Wheel {
                name: name.into(),
                x,
                y,
            })
            .collect();
        }
        p.validate()?;
        Ok(p)
    }

    fn validate(&self) -> Result<(), ProcessingError> {
        let positive = [
            ("wheel_radius_m", self.wheel_radius_m),
            ("counts_per_revolution", self.counts_per_revolution),
            ("wheel_width_m", self.wheel_width_m),
            ("max_gap_s", self.max_gap_s),
            ("max_height_m", self.max_height_m),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(ProcessingError::Profile(format!(
                    "{name} must be positive, got {v}"
                )));
            }
        }
        if self.logged_motors.is_empty() {
            return Err(ProcessingError::Profile(
                "logged_motors is empty: power needs at least one".into(),
            ));
        }
        for (unlogged, source) in &self.mirror {
            if !self.logged_motors.contains(source) {
                return Err(ProcessingError::Profile(format!(
                    "mirror {unlogged} = {source:?}, which is not a logged motor"
                )));
            }
        }
        if self.min_points < 3 {
            return Err(ProcessingError::Profile(
                "min_points must be at least 3 for a plane".into(),
            ));
        }
        Ok(())
    }

    /// How many motors each logged motor stands for (itself plus mirrors).
    pub fn motor_multiplicity(&self, logged: &str) -> f64 {
        1.0 + self.mirror.values().filter(|m| *m == logged).count() as f64
    }
}
