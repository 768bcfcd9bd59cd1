//! An episode's result, as the logger reports it and as `EpisodeResultMsg` carries it.

use crate::model::metrics::EpisodeMetrics;
use it2track_types::messages::EpisodeResultMsg;
use it2track_types::Pose;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    pub metrics: EpisodeMetrics,
    /// The episode stopped because, at the start of a tick, the robot was beyond the
    /// divergence limit or its state was not finite.
    pub diverged: bool,
    pub final_pose: Pose,
    /// Ticks not recorded because a sample was missing or refused.
    #[serde(default)]
    pub lost_ticks: u64,
}

impl From<&EpisodeResultMsg> for EpisodeResult {
    fn from(m: &EpisodeResultMsg) -> Self {
        use crate::model::metrics::{EpisodeMetrics, MaxError, Mse};
        let mse = |v: [f64; 4]| Mse {
            x: v[0],
            y: v[1],
            theta: v[2],
            path: v[3],
        };
        EpisodeResult {
            metrics: EpisodeMetrics {
                mse: mse(m.mse),
                mse_global: mse(m.mse_global),
                max_error: MaxError {
                    x: m.max_error[0],
                    y: m.max_error[1],
                    theta: m.max_error[2],
                    position: m.max_error[3],
                },
                max_wheel_speed: m.max_wheel_speed,
                steps: m.steps,
            },
            diverged: m.diverged != 0,
            final_pose: m.final_pose,
            lost_ticks: u64::from(m.lost_ticks),
        }
    }
}

impl EpisodeResult {
    pub fn message(&self, episode: u64) -> EpisodeResultMsg {
        let m = &self.metrics;
        let mse = |v: &crate::model::metrics::Mse| [v.x, v.y, v.theta, v.path];
        EpisodeResultMsg {
            episode,
            steps: m.steps,
            diverged: self.diverged as u32,
            lost_ticks: self.lost_ticks.min(u64::from(u32::MAX)) as u32,
            mse: mse(&m.mse),
            mse_global: mse(&m.mse_global),
            max_error: [
                m.max_error.x,
                m.max_error.y,
                m.max_error.theta,
                m.max_error.position,
            ],
            max_wheel_speed: m.max_wheel_speed,
            final_pose: self.final_pose,
        }
    }
}
