//! Disturbances on the wheel commands and on the measured pose, all seeded.

use it2track_types::{Pose, WheelCommand};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// `amplitude * sin(angular_frequency * t + phase)`, t in seconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sine {
    pub amplitude: f64,
    pub angular_frequency: f64,
    #[serde(default)]
    pub phase: f64,
}

impl Sine {
    fn at(&self, t: f64) -> f64 {
        self.amplitude * (self.angular_frequency * t + self.phase).sin()
    }
}

/// A constant offset added from `tick` on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Step<const N: usize> {
    pub tick: u64,
    #[serde(with = "serde_arrays")]
    pub value: [f64; N],
}

mod serde_arrays {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer, const N: usize>(v: &[f64; N], s: S) -> Result<S::Ok, S::Error> {
        v.as_slice().serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
        d: D,
    ) -> Result<[f64; N], D::Error> {
        let v = Vec::<f64>::deserialize(d)?;
        let len = v.len();
        v.try_into()
            .map_err(|_| serde::de::Error::custom(format!("expected {N} values, got {len}")))
    }
}

/// What the disturbance injector adds. Wheel terms act on `[right, left]` after the
/// mixing; pose terms act on the pose the controller measures, `[x, y, theta]`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DisturbanceConfig {
    pub seed: u64,
    /// Added to both wheels; the paper's robustness runs use 0.1 sin(2t).
    pub wheel_sine: Option<Sine>,
    pub wheel_noise_std: f64,
    pub wheel_bias: [f64; 2],
    pub wheel_step: Option<Step<2>>,
    pub pose_noise_std: [f64; 3],
    pub pose_bias: [f64; 3],
    pub pose_step: Option<Step<3>>,
}

impl DisturbanceConfig {
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let all_finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if let Some(s) = &self.wheel_sine {
            if !all_finite(&[s.amplitude, s.angular_frequency, s.phase]) {
                return Err(("wheel_sine", format!("values must be finite (got {s:?})")));
            }
        }
        if !(self.wheel_noise_std >= 0.0 && self.wheel_noise_std.is_finite()) {
            return Err((
                "wheel_noise_std",
                format!("must be non-negative (got {})", self.wheel_noise_std),
            ));
        }
        if !self
            .pose_noise_std
            .iter()
            .all(|s| *s >= 0.0 && s.is_finite())
        {
            return Err((
                "pose_noise_std",
                format!(
                    "entries must be non-negative (got {:?})",
                    self.pose_noise_std
                ),
            ));
        }
        if !all_finite(&self.wheel_bias) {
            return Err(("wheel_bias", "entries must be finite".into()));
        }
        if !all_finite(&self.pose_bias) {
            return Err(("pose_bias", "entries must be finite".into()));
        }
        if self.wheel_step.is_some_and(|s| !all_finite(&s.value)) {
            return Err(("wheel_step", "values must be finite".into()));
        }
        if self.pose_step.is_some_and(|s| !all_finite(&s.value)) {
            return Err(("pose_step", "values must be finite".into()));
        }
        Ok(())
    }
}

/// The injector's state: one random stream for the wheels and one for the pose, so the
/// draws do not depend on how the two paths interleave.
#[derive(Debug, Clone)]
pub struct Disturbance {
    config: DisturbanceConfig,
    period: f64,
    wheel_rng: ChaCha8Rng,
    pose_rng: ChaCha8Rng,
}

fn stream(seed: u64, id: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(id);
    rng
}

impl Disturbance {
    pub fn new(config: DisturbanceConfig, period: f64) -> Self {
        Disturbance {
            config,
            period,
            wheel_rng: stream(config.seed, 1),
            pose_rng: stream(config.seed, 2),
        }
    }

    fn noise(rng: &mut ChaCha8Rng, std: f64) -> f64 {
        if std > 0.0 {
            std * <StandardNormal as Distribution<f64>>::sample(&StandardNormal, rng)
        } else {
            0.0
        }
    }

    /// The command the plant receives at `tick`.
    pub fn disturb_command(&mut self, tick: u64, command: WheelCommand) -> WheelCommand {
        let c = &self.config;
        let sine = c
            .wheel_sine
            .map_or(0.0, |s| s.at(tick as f64 * self.period));
        let step = c
            .wheel_step
            .filter(|s| tick >= s.tick)
            .map_or([0.0; 2], |s| s.value);
        let right_noise = Self::noise(&mut self.wheel_rng, c.wheel_noise_std);
        let left_noise = Self::noise(&mut self.wheel_rng, c.wheel_noise_std);
        WheelCommand {
            right: command.right + sine + c.wheel_bias[0] + step[0] + right_noise,
            left: command.left + sine + c.wheel_bias[1] + step[1] + left_noise,
        }
    }

    /// The pose the controller measures at `tick`.
    pub fn measure(&mut self, tick: u64, pose: Pose) -> Pose {
        let c = &self.config;
        let step = c
            .pose_step
            .filter(|s| tick >= s.tick)
            .map_or([0.0; 3], |s| s.value);
        let mut out = [pose.x, pose.y, pose.theta];
        for (i, v) in out.iter_mut().enumerate() {
            *v += c.pose_bias[i] + step[i] + Self::noise(&mut self.pose_rng, c.pose_noise_std[i]);
        }
        Pose {
            x: out[0],
            y: out[1],
            theta: out[2],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_sine_is_added_to_both_wheels() {
        let config = DisturbanceConfig {
            wheel_sine: Some(Sine {
                amplitude: 0.1,
                angular_frequency: 2.0,
                phase: 0.0,
            }),
            ..Default::default()
        };
        let mut d = Disturbance::new(config, 0.1);
        let out = d.disturb_command(
            7,
            WheelCommand {
                right: 1.0,
                left: 2.0,
            },
        );
        let s = 0.1 * (2.0 * (7.0 * 0.1f64)).sin();
        assert_eq!(
            out,
            WheelCommand {
                right: 1.0 + s,
                left: 2.0 + s
            }
        );
    }

    #[test]
    fn noise_is_seeded_and_streams_are_independent() {
        let config = DisturbanceConfig {
            seed: 42,
            wheel_noise_std: 0.1,
            pose_noise_std: [0.01; 3],
            ..Default::default()
        };
        let mut a = Disturbance::new(config, 0.1);
        let mut b = Disturbance::new(config, 0.1);
        let pose = Pose::default();
        // Different interleaving of the two paths, same draws.
        let a1 = a.disturb_command(0, WheelCommand::STOP);
        let a2 = a.measure(0, pose);
        let b2 = b.measure(0, pose);
        let b1 = b.disturb_command(0, WheelCommand::STOP);
        assert_eq!((a1, a2), (b1, b2));
        assert_ne!(a1.right, a1.left);
    }

    #[test]
    fn steps_start_at_their_tick() {
        let config = DisturbanceConfig {
            pose_step: Some(Step {
                tick: 5,
                value: [0.0, 0.5, 0.0],
            }),
            ..Default::default()
        };
        let mut d = Disturbance::new(config, 0.1);
        assert_eq!(d.measure(4, Pose::default()).y, 0.0);
        assert_eq!(d.measure(5, Pose::default()).y, 0.5);
    }
}
