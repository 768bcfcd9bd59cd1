//! Values exchanged between the it2track services.
//!
//! Units: metres, radians, seconds, metres per second. Frames: `x`, `y`, `theta` are in the
//! global (inertial) frame; `theta` is unwrapped (continuous, not folded into (-pi, pi]).

pub mod graph;
pub mod messages;

use bytemuck::{Pod, Zeroable};
#[cfg(feature = "iceoryx2")]
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Robot pose in the global frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("it2track::Pose")
)]
#[repr(C)]
pub struct Pose {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

impl Pose {
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.theta.is_finite()
    }
}

/// One sample of the reference trajectory with the feed-forward velocities that carry
/// the reference from this tick to the next.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("it2track::ReferenceSample")
)]
#[repr(C)]
pub struct ReferenceSample {
    pub pose: Pose,
    /// Linear velocity, m/s.
    pub v: f64,
    /// Angular velocity, rad/s.
    pub omega: f64,
}

/// Linear wheel velocities, m/s.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("it2track::WheelCommand")
)]
#[repr(C)]
pub struct WheelCommand {
    pub right: f64,
    pub left: f64,
}

impl WheelCommand {
    pub const STOP: WheelCommand = WheelCommand {
        right: 0.0,
        left: 0.0,
    };

    pub fn is_finite(&self) -> bool {
        self.right.is_finite() && self.left.is_finite()
    }
}

/// Tracking error in the robot (Kanayama) frame: along-track, cross-track, heading.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("it2track::TrackingError")
)]
#[repr(C)]
pub struct TrackingError {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

impl TrackingError {
    pub fn as_array(&self) -> [f64; 3] {
        [self.x, self.y, self.theta]
    }
}
