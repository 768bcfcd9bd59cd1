//! Tracking metrics: the paper's robot-frame MSEs and more.

use it2track_types::{Pose, TrackingError, WheelCommand};
use serde::{Deserialize, Serialize};

/// Mean squared errors per axis and their sum (Table III's "MSE of path").
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Mse {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub path: f64,
}

/// Largest absolute errors over the episode; `position` is the Euclidean distance.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MaxError {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub position: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct EpisodeMetrics {
    /// Robot-frame MSEs (the paper's).
    pub mse: Mse,
    /// Global-frame MSEs of `reference - actual`.
    pub mse_global: Mse,
    /// Robot-frame maxima.
    pub max_error: MaxError,
    /// Largest commanded wheel speed, right or left, before any disturbance (m/s).
    pub max_wheel_speed: f64,
    pub steps: u64,
}

/// Which ticks' errors the MSEs average over an episode of N steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MetricWindow {
    /// k = 1..N: the poses after control, the final one included, the start excluded.
    #[default]
    AfterControl,
    /// k = 0..N-1: from the untouched start pose, the final pose left out.
    FromStart,
}

impl MetricWindow {
    /// Whether tick `k`'s error counts (`last`: the final tick, k = N).
    pub fn counts(self, k: u64, last: bool) -> bool {
        match self {
            MetricWindow::AfterControl => k > 0,
            MetricWindow::FromStart => !last,
        }
    }
}

/// Running sums of one episode.
#[derive(Debug, Clone, Default)]
pub struct MetricsAccumulator {
    robot: [f64; 3],
    global: [f64; 3],
    max: MaxError,
    max_wheel_speed: f64,
    steps: u64,
}

fn mse(sums: &[f64; 3], steps: u64) -> Mse {
    let n = steps.max(1) as f64;
    let [x, y, theta] = sums.map(|s| s / n);
    Mse {
        x,
        y,
        theta,
        path: x + y + theta,
    }
}

impl MetricsAccumulator {
    pub fn record(
        &mut self,
        error: &TrackingError,
        reference: &Pose,
        actual: &Pose,
        command: Option<&WheelCommand>,
    ) {
        let robot = error.as_array();
        let global = [
            reference.x - actual.x,
            reference.y - actual.y,
            reference.theta - actual.theta,
        ];
        for i in 0..3 {
            self.robot[i] += robot[i] * robot[i];
            self.global[i] += global[i] * global[i];
        }
        self.max.x = self.max.x.max(error.x.abs());
        self.max.y = self.max.y.max(error.y.abs());
        self.max.theta = self.max.theta.max(error.theta.abs());
        self.max.position = self.max.position.max(global[0].hypot(global[1]));
        if let Some(command) = command {
            self.max_wheel_speed = self
                .max_wheel_speed
                .max(command.right.abs())
                .max(command.left.abs());
        }
        self.steps += 1;
    }

    pub fn finish(&self) -> EpisodeMetrics {
        EpisodeMetrics {
            mse: mse(&self.robot, self.steps),
            mse_global: mse(&self.global, self.steps),
            max_error: self.max,
            max_wheel_speed: self.max_wheel_speed,
            steps: self.steps,
        }
    }
}
