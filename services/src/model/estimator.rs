//! The pose estimator: an extended Kalman filter on the differential-drive model. Each period
//! it predicts the pose from the wheel speeds the controller commanded (the plant's nominal
//! geometry: no mismatch, no disturbance) and corrects the prediction with the measured pose.

use crate::model::plant::PlantConfig;
use it2track_types::{Pose, WheelCommand};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// `[estimator]`: the filter's noise model. Standard deviations of x, y (m) and theta (rad).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// How far the robot may stray from the commanded motion in one period: unmodelled
    /// wheel disturbance, slip and mismatch.
    #[serde(with = "crate::config::arrays")]
    pub process_noise_std: [f64; 3],
    /// How noisy the measured pose is.
    #[serde(with = "crate::config::arrays")]
    pub measurement_noise_std: [f64; 3],
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        EstimatorConfig {
            process_noise_std: [0.01; 3],
            measurement_noise_std: [0.01; 3],
        }
    }
}

impl EstimatorConfig {
    /// The key and the problem of a value out of its domain.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        for (key, std) in [
            ("process_noise_std", self.process_noise_std),
            ("measurement_noise_std", self.measurement_noise_std),
        ] {
            if !std.iter().all(|x| x.is_finite() && *x > 0.0) {
                return Err((
                    key,
                    format!("entries must be positive and finite (got {std:?})"),
                ));
            }
        }
        Ok(())
    }
}

fn covariance(std: [f64; 3]) -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::from(std.map(|s| s * s)))
}

fn vector(pose: Pose) -> Vector3<f64> {
    Vector3::new(pose.x, pose.y, pose.theta)
}

/// The filter within one episode.
#[derive(Debug, Clone)]
pub struct PoseFilter {
    model: PlantConfig,
    period: f64,
    process: Matrix3<f64>,
    measurement: Matrix3<f64>,
    /// The estimate and its covariance, once a measurement came.
    state: Option<(Vector3<f64>, Matrix3<f64>)>,
}

impl PoseFilter {
    /// A filter on `plant`'s nominal geometry (its wheel-scale mismatch unknown to it), stepped
    /// every `period`.
    pub fn new(config: &EstimatorConfig, plant: &PlantConfig, period: f64) -> PoseFilter {
        PoseFilter {
            model: PlantConfig {
                wheel_scale: [1.0, 1.0],
                ..*plant
            },
            period,
            process: covariance(config.process_noise_std),
            measurement: covariance(config.measurement_noise_std),
            state: None,
        }
    }

    /// The estimate after a period under `command` (none: the robot stood) and `measured`
    /// (none: refused, the prediction stands). `None` until a first measurement came.
    pub fn step(&mut self, command: Option<WheelCommand>, measured: Option<Pose>) -> Option<Pose> {
        let state = match (self.state, measured) {
            (None, None) => return None,
            (None, Some(z)) => (vector(z), self.measurement),
            (Some((x, p)), z) => {
                let (x, p) = self.predict(x, p, command.unwrap_or_default());
                match z {
                    Some(z) => self.correct(x, p, vector(z)),
                    None => (x, p),
                }
            }
        };
        self.state = Some(state);
        Some(Pose {
            x: state.0[0],
            y: state.0[1],
            theta: state.0[2],
        })
    }

    fn predict(
        &self,
        x: Vector3<f64>,
        p: Matrix3<f64>,
        command: WheelCommand,
    ) -> (Vector3<f64>, Matrix3<f64>) {
        let from = Pose {
            x: x[0],
            y: x[1],
            theta: x[2],
        };
        let to = self.model.step(from, command, self.period);
        // The motion's Jacobian: the displacement turns with the start heading, so its
        // derivative by the heading is the displacement turned a quarter turn.
        let (dx, dy) = (to.x - from.x, to.y - from.y);
        let f = Matrix3::new(1.0, 0.0, -dy, 0.0, 1.0, dx, 0.0, 0.0, 1.0);
        (vector(to), f * p * f.transpose() + self.process)
    }

    fn correct(
        &self,
        x: Vector3<f64>,
        p: Matrix3<f64>,
        z: Vector3<f64>,
    ) -> (Vector3<f64>, Matrix3<f64>) {
        let s = p + self.measurement;
        // S is symmetric positive definite (P and R are); its inverse exists.
        let gain = p * s.try_inverse().unwrap_or_else(Matrix3::zeros);
        let x = x + gain * (z - x);
        let p = (Matrix3::identity() - gain) * p;
        (x, 0.5 * (p + p.transpose()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    fn plant() -> PlantConfig {
        PlantConfig::default()
    }

    #[test]
    fn the_first_measurement_is_the_estimate_and_nothing_comes_before_it() {
        let mut filter = PoseFilter::new(&EstimatorConfig::default(), &plant(), 0.1);
        assert_eq!(filter.step(None, None), None);
        let z = Pose {
            x: 1.0,
            y: 2.0,
            theta: 0.5,
        };
        assert_eq!(filter.step(None, Some(z)), Some(z));
    }

    #[test]
    fn a_refused_measurement_leaves_the_prediction() {
        let mut filter = PoseFilter::new(&EstimatorConfig::default(), &plant(), 0.1);
        let start = Pose::default();
        filter.step(None, Some(start));
        let command = WheelCommand {
            right: 0.3,
            left: 0.2,
        };
        let predicted = plant().step(start, command, 0.1);
        assert_eq!(filter.step(Some(command), None), Some(predicted));
    }

    /// On a curve driven exactly as commanded, measured with noise of the configured size, the
    /// estimate's error is well below the measurement's.
    #[test]
    fn the_estimate_is_closer_to_the_true_pose_than_the_measurement() {
        let config = EstimatorConfig {
            process_noise_std: [0.001; 3],
            measurement_noise_std: [0.01; 3],
        };
        let mut filter = PoseFilter::new(&config, &plant(), 0.1);
        let noise = Normal::new(0.0, 0.01).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let command = WheelCommand {
            right: 0.25,
            left: 0.3,
        };
        let mut truth = Pose::default();
        let (mut measured_error, mut estimate_error) = (0.0, 0.0);
        for k in 0..600 {
            if k > 0 {
                truth = plant().step(truth, command, 0.1);
            }
            let z = Pose {
                x: truth.x + noise.sample(&mut rng),
                y: truth.y + noise.sample(&mut rng),
                theta: truth.theta + noise.sample(&mut rng),
            };
            let estimate = filter.step((k > 0).then_some(command), Some(z)).unwrap();
            if k >= 100 {
                let squared = |p: Pose| (p.x - truth.x).powi(2) + (p.y - truth.y).powi(2);
                measured_error += squared(z);
                estimate_error += squared(estimate);
            }
        }
        assert!(
            estimate_error < 0.25 * measured_error,
            "estimate {estimate_error:.3e} against measured {measured_error:.3e}"
        );
    }

    #[test]
    fn noise_must_be_positive() {
        let mut config = EstimatorConfig::default();
        assert!(config.validate().is_ok());
        config.measurement_noise_std[2] = 0.0;
        assert_eq!(config.validate().unwrap_err().0, "measurement_noise_std");
        config.measurement_noise_std[2] = 0.01;
        config.process_noise_std[0] = f64::NAN;
        assert_eq!(config.validate().unwrap_err().0, "process_noise_std");
    }
}
