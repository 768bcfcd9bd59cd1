//! What a receiver accepts: finite values within the run's limits. Everything else is
//! refused and counted, so that no step function ever acts on garbage.

use it2track_types::{Pose, WheelCommand};
use serde::{Deserialize, Serialize};

/// The largest values a receiver accepts (`[limits]` in a scenario).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Limits {
    /// |x| and |y| of a pose (m).
    pub max_position: f64,
    /// |theta| of a pose (rad; theta is unwrapped).
    pub max_heading: f64,
    /// |v_R| and |v_L| of a wheel command (m/s).
    pub max_wheel_speed: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_position: 1000.0,
            max_heading: 1.0e4,
            max_wheel_speed: 100.0,
        }
    }
}

impl Limits {
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        for (name, v) in [
            ("max_position", self.max_position),
            ("max_heading", self.max_heading),
            ("max_wheel_speed", self.max_wheel_speed),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err((name, format!("must be positive and finite (got {v})")));
            }
        }
        Ok(())
    }

    pub fn pose_ok(&self, p: &Pose) -> bool {
        p.is_finite()
            && p.x.abs() <= self.max_position
            && p.y.abs() <= self.max_position
            && p.theta.abs() <= self.max_heading
    }

    pub fn wheels_ok(&self, w: &WheelCommand) -> bool {
        w.right.is_finite()
            && w.left.is_finite()
            && w.right.abs() <= self.max_wheel_speed
            && w.left.abs() <= self.max_wheel_speed
    }
}
