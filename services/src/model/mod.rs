//! The maths, pure: fuzzy systems, controllers and their gains, the plant, reference
//! trajectories, disturbances, receivers' limits and metrics. No transport, no files.

pub mod actuator;
pub mod controller;
pub mod disturbance;
pub mod dynamics;
pub mod estimator;
pub mod fuzzy;
pub mod gains;
pub mod limits;
pub mod metrics;
pub mod odometry;
pub mod plant;
pub mod robot;
pub mod trajectory;

/// A value out of its domain; the message names it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct Invalid(pub String);

impl From<String> for Invalid {
    fn from(problem: String) -> Self {
        Invalid(problem)
    }
}

impl From<&str> for Invalid {
    fn from(problem: &str) -> Self {
        Invalid(problem.to_string())
    }
}

impl From<Invalid> for String {
    fn from(e: Invalid) -> Self {
        e.0
    }
}
