//! A robot's own odometry seen in the scenario's frame: the heading from its orientation
//! quaternion, unwrapped, and the rigid transform that puts the robot's pose at an episode's
//! reset onto the scenario's start.

use it2track_types::Pose;
use std::f64::consts::{PI, TAU};

/// The heading (yaw about z, counter-clockwise positive) of the unit quaternion
/// `(x, y, z, w)`, in [-pi, pi].
pub fn yaw(x: f64, y: f64, z: f64, w: f64) -> f64 {
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// Headings in [-pi, pi] made continuous: each is moved by whole turns to within half a turn
/// of the one before.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Unwrap {
    last: Option<f64>,
}

impl Unwrap {
    pub fn next(&mut self, heading: f64) -> f64 {
        let unwrapped = match self.last {
            None => heading,
            Some(last) => last + ((heading - last + PI).rem_euclid(TAU) - PI),
        };
        self.last = Some(unwrapped);
        unwrapped
    }
}

/// The rigid motion (a rotation and a translation) that moves the pose `from` onto `to`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    from: Pose,
    to: Pose,
    cos: f64,
    sin: f64,
}

impl Placement {
    pub fn new(from: Pose, to: Pose) -> Placement {
        let turn = to.theta - from.theta;
        Placement {
            from,
            to,
            cos: turn.cos(),
            sin: turn.sin(),
        }
    }

    /// `pose` moved as `from` is moved onto `to`.
    pub fn apply(&self, pose: Pose) -> Pose {
        let (dx, dy) = (pose.x - self.from.x, pose.y - self.from.y);
        Pose {
            x: self.to.x + self.cos * dx - self.sin * dy,
            y: self.to.y + self.sin * dx + self.cos * dy,
            theta: self.to.theta + (pose.theta - self.from.theta),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_yaw_of_a_turn_about_z() {
        for angle in [-3.0, -1.0, 0.0, 0.5, 2.9] {
            let (z, w) = ((angle / 2.0f64).sin(), (angle / 2.0f64).cos());
            assert!((yaw(0.0, 0.0, z, w) - angle).abs() < 1e-15, "{angle}");
        }
    }

    #[test]
    fn unwrapping_follows_the_turns() {
        let mut unwrap = Unwrap::default();
        let turning: Vec<f64> = (0..200).map(|i| 0.1 * i as f64).collect();
        for &heading in &turning {
            let wrapped = (heading + PI).rem_euclid(TAU) - PI;
            assert!((unwrap.next(wrapped) - heading).abs() < 1e-12, "{heading}");
        }
    }

    #[test]
    fn the_placement_puts_the_reset_pose_on_the_start_and_keeps_distances() {
        let from = Pose {
            x: 3.0,
            y: -1.0,
            theta: 2.5,
        };
        let to = Pose {
            x: 0.2,
            y: 0.1,
            theta: -4.1243,
        };
        let placement = Placement::new(from, to);
        assert_eq!(placement.apply(from), to);
        // One metre ahead of the robot at reset is one metre ahead of the start.
        let ahead = placement.apply(Pose {
            x: from.x + from.theta.cos(),
            y: from.y + from.theta.sin(),
            theta: from.theta + 0.3,
        });
        assert!((ahead.x - (to.x + to.theta.cos())).abs() < 1e-12);
        assert!((ahead.y - (to.y + to.theta.sin())).abs() < 1e-12);
        assert!((ahead.theta - (to.theta + 0.3)).abs() < 1e-12);
    }
}
