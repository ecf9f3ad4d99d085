//! Synthetic traverses with known truth, for tests and the example log: a
//! vehicle driving straight up a plane of known pitch and cross-slope roll,
//! with known wheel and actual speeds, motor V*I and point noise.

use nalgebra::{UnitQuaternion, Vector3};

use super::records::Record;
use super::vehicle::VehicleProfile;
use travd_engine::base::rng::SeededRng;

/// What to simulate.
#[derive(Debug, Clone)]
pub struct Traverse {
    /// Terrain slope along the heading (degrees, uphill positive).
    pub pitch_deg: f64,
    /// Terrain cross-slope (degrees, rising to the vehicle's left).
    pub roll_deg: f64,
    /// Heading in the world (degrees from +x).
    pub yaw_deg: f64,
    /// Wheel rim speed (m/s): what the encoders see.
    pub wheel_speed: f64,
    /// Actual speed along the surface (m/s): what the poses see.
    pub actual_speed: f64,
    /// Duration (s).
    pub duration_s: f64,
    /// Vertical noise of the cloud points (m).
    pub point_noise_m: f64,
    /// Points per cloud.
    pub points_per_cloud: usize,
    /// (voltage, current) of each logged motor, in the profile's order.
    pub motors: Vec<(f64, f64)>,
    /// Seed of the point noise.
    pub seed: u64,
    /// World position of the start (m); the plane passes through it.
    pub origin: [f64; 3],
}

impl Traverse {
    /// The slip ratio eq. 18 gives for these speeds.
    pub fn true_slip(&self) -> f64 {
        if self.actual_speed <= self.wheel_speed {
            1.0 - self.actual_speed / self.wheel_speed
        } else {
            self.wheel_speed / self.actual_speed - 1.0
        }
    }

    /// The power the profile's mirroring makes of the motors.
    pub fn true_power(&self, profile: &VehicleProfile) -> f64 {
        profile
            .logged_motors
            .iter()
            .zip(&self.motors)
            .map(|(name, (v, i))| v * i * profile.motor_multiplicity(name))
            .sum()
    }

    /// The records: encoders and motors at 10 Hz, poses at 30 Hz, clouds at
    /// 1 Hz, starting at time `t0`.
    pub fn records(&self, profile: &VehicleProfile, t0: f64) -> Vec<Record> {
        let (p, r, yaw) = (
            self.pitch_deg.to_radians(),
            self.roll_deg.to_radians(),
            self.yaw_deg.to_radians(),
        );
        let x_h = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
        let y_h = Vector3::new(-yaw.sin(), yaw.cos(), 0.0);
        let origin = Vector3::from(self.origin);
        let ground = |u: f64, v: f64| {
            origin + u * x_h + v * y_h + Vector3::z() * (u * p.tan() + v * r.tan())
        };
        let travelled = |t: f64| self.actual_speed * t * p.cos();
        let orientation = UnitQuaternion::from_euler_angles(0.0, -p, yaw);
        let q = orientation.quaternion();
        let mut out = Vec::new();
        let per_count =
            2.0 * std::f64::consts::PI * profile.wheel_radius_m / profile.counts_per_revolution;
        let steps = |hz: f64| (self.duration_s * hz).round() as usize;
        for k in 0..=steps(10.0) {
            let t = k as f64 / 10.0;
            for w in &profile.wheels {
                out.push(Record::Encoder {
                    t: t0 + t,
                    wheel: w.name.clone(),
                    counts: (self.wheel_speed * t / per_count).round() as i64,
                });
            }
            for (name, (v, i)) in profile.logged_motors.iter().zip(&self.motors) {
                out.push(Record::Motor {
                    t: t0 + t,
                    motor: name.clone(),
                    voltage: *v,
                    current: *i,
                });
            }
        }
        for k in 0..=steps(30.0) {
            let t = k as f64 / 30.0;
            let position = ground(travelled(t), 0.0);
            out.push(Record::Pose {
                t: t0 + t,
                position: [position.x, position.y, position.z],
                orientation: [q.w, q.i, q.j, q.k],
            });
        }
        let mut rng = SeededRng::new(self.seed);
        for k in 0..=steps(1.0) {
            let t = k as f64;
            let u0 = travelled(t);
            let points = (0..self.points_per_cloud)
                .map(|_| {
                    let (u, v) = (
                        rng.uniform_in(u0 - 1.0, u0 + 3.0),
                        rng.uniform_in(-1.0, 1.0),
                    );
                    let g = ground(u, v) + Vector3::z() * self.point_noise_m * rng.normal();
                    [g.x, g.y, g.z]
                })
                .collect();
            out.push(Record::Cloud { t: t0 + t, points });
        }
        out.sort_by(|a, b| a.time().total_cmp(&b.time()));
        out
    }
}
