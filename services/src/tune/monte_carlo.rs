//! Random starts, disturbance phases and model mismatch around a scenario: the draws of the
//! Monte Carlo study and of a Monte Carlo objective (`[objective.monte_carlo]`). A draw is a
//! function of the seed and its index alone, so every candidate sees the same draws.

use crate::config::scenario::Scenario;
use crate::model::robot::MujocoRobot;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// How far the draws stray from the scenario.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    /// Start positions lie uniformly in a disc of this radius around the scenario's (m).
    pub position: f64,
    /// Start headings lie uniformly within +- this of the scenario's (rad).
    pub heading: f64,
    /// A random phase of the wheel sine disturbance.
    pub random_phase: bool,
    /// Each wheel's actual/nominal speed uniformly within 1 +- this.
    pub wheel_scale: f64,
    /// The plant's half wheelbase uniformly within (1 +- this) times the scenario's.
    pub wheelbase: f64,
    /// Added to the measured pose's noise standard deviation on every axis (m, m, rad).
    pub pose_noise_std: f64,
    /// The robot's physics, for a dynamic plant.
    pub physics: PhysicsSpread,
}

impl Spread {
    /// Random starts within `position` m and `heading` rad, and a random sine phase; no
    /// mismatch, noise or physics.
    pub fn starts(position: f64, heading: f64) -> Spread {
        Spread {
            position,
            heading,
            random_phase: true,
            wheel_scale: 0.0,
            wheelbase: 0.0,
            pose_noise_std: 0.0,
            physics: PhysicsSpread::default(),
        }
    }
}

/// Ranges `[low, high]` the robot's `[plant.mujoco]` values are drawn from, uniformly; a
/// missing range keeps the scenario's value.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhysicsSpread {
    pub friction: Option<[f64; 2]>,
    pub force_limit: Option<[f64; 2]>,
    pub payload_mass: Option<[f64; 2]>,
    pub actuator_gain: Option<[f64; 2]>,
}

impl PhysicsSpread {
    pub fn is_empty(&self) -> bool {
        self.ranges().iter().all(|(_, range)| range.is_none())
    }

    /// Each range by its key.
    pub fn ranges(&self) -> [(&'static str, Option<[f64; 2]>); 4] {
        [
            ("friction", self.friction),
            ("force_limit", self.force_limit),
            ("payload_mass", self.payload_mass),
            ("actuator_gain", self.actuator_gain),
        ]
    }

    /// Checks each range: finite, ordered, and inside what a robot may have.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        for (key, range) in self.ranges() {
            let Some([low, high]) = range else { continue };
            let least_ok = if key == "payload_mass" {
                low >= 0.0
            } else {
                low > 0.0
            };
            if !(least_ok && low <= high && high.is_finite()) {
                return Err((
                    key,
                    format!(
                        "must be [low, high] with 0 {} low <= high, finite (got [{low}, {high}])",
                        if key == "payload_mass" { "<=" } else { "<" }
                    ),
                ));
            }
        }
        Ok(())
    }

    /// `robot` with each ranged value at its fraction `u` (in [0, 1)) of the range.
    fn apply(&self, robot: &mut MujocoRobot, u: [f64; 4]) {
        let values = [
            &mut robot.friction,
            &mut robot.force_limit,
            &mut robot.payload_mass,
            &mut robot.actuator_gain,
        ];
        for ((value, (_, range)), u) in values.into_iter().zip(self.ranges()).zip(u) {
            if let Some([low, high]) = range {
                *value = low + u * (high - low);
            }
        }
    }
}

/// Draw `i` of `seed` around `base`.
pub fn draw(base: &Scenario, spread: &Spread, seed: u64, i: u64) -> Scenario {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..16].copy_from_slice(&i.to_le_bytes());
    let mut rng = ChaCha8Rng::from_seed(key);
    let radius = spread.position * rng.random::<f64>().sqrt();
    let angle = rng.random_range(0.0..TAU);
    let mut s = base.clone();
    s.initial_pose.x += radius * angle.cos();
    s.initial_pose.y += radius * angle.sin();
    s.initial_pose.theta += spread.heading * rng.random_range(-1.0..=1.0);
    let phase = rng.random_range(0.0..TAU);
    if let Some(sine) = s
        .disturbance
        .wheel_sine
        .as_mut()
        .filter(|_| spread.random_phase)
    {
        sine.phase = phase;
    }
    let mut within = |width: f64| 1.0 + width * rng.random_range(-1.0..=1.0);
    let scale = [within(spread.wheel_scale), within(spread.wheel_scale)];
    let wheelbase = within(spread.wheelbase);
    let noise_seed = rng.random::<u64>();
    if spread.wheel_scale > 0.0 {
        s.plant.wheel_scale = [
            s.plant.wheel_scale[0] * scale[0],
            s.plant.wheel_scale[1] * scale[1],
        ];
    }
    if spread.wheelbase > 0.0 {
        s.plant.half_wheelbase *= wheelbase;
    }
    if spread.pose_noise_std > 0.0 {
        for std in &mut s.disturbance.pose_noise_std {
            *std += spread.pose_noise_std;
        }
        s.disturbance.seed = noise_seed;
    }
    let physics: [f64; 4] = rng.random();
    if !spread.physics.is_empty() {
        let mut robot = s.plant.robot();
        spread.physics.apply(&mut robot, physics);
        s.plant.mujoco = Some(robot);
    }
    s
}

/// How the draws' costs are summed up into one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Aggregate {
    #[default]
    Mean,
    /// The `level` quantile.
    Quantile,
    /// The mean of the worst `1 - level` fraction (conditional value at risk).
    Cvar,
    Max,
}

/// The value at quantile `q` of sorted values (nearest rank).
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

impl Aggregate {
    /// The aggregate of `values` (any order; NaN counts as infinite).
    pub fn of(self, values: &[f64], level: f64) -> f64 {
        let mut sorted: Vec<f64> = values
            .iter()
            .map(|v| if v.is_nan() { f64::INFINITY } else { *v })
            .collect();
        sorted.sort_by(f64::total_cmp);
        match self {
            Aggregate::Mean => sorted.iter().sum::<f64>() / sorted.len() as f64,
            Aggregate::Quantile => quantile(&sorted, level),
            Aggregate::Cvar => {
                let from = ((sorted.len() as f64) * level).floor() as usize;
                let tail = &sorted[from.min(sorted.len() - 1)..];
                tail.iter().sum::<f64>() / tail.len() as f64
            }
            Aggregate::Max => sorted[sorted.len() - 1],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aggregates_of_known_values() {
        let v = [4.0, 1.0, 3.0, 2.0, 10.0];
        assert_eq!(Aggregate::Mean.of(&v, 0.9), 4.0);
        assert_eq!(Aggregate::Max.of(&v, 0.9), 10.0);
        assert_eq!(Aggregate::Quantile.of(&v, 0.5), 3.0);
        assert_eq!(Aggregate::Cvar.of(&v, 0.6), 7.0, "the worst 40%: 4 and 10");
        assert_eq!(Aggregate::Max.of(&[1.0, f64::NAN], 0.9), f64::INFINITY);
    }

    #[test]
    fn draws_depend_on_seed_and_index_alone() {
        let base = Scenario::load("paper/star-robust").unwrap();
        let spread = Spread {
            position: 0.2,
            heading: 0.3,
            random_phase: true,
            wheel_scale: 0.05,
            wheelbase: 0.1,
            pose_noise_std: 0.001,
            physics: PhysicsSpread::default(),
        };
        let a = draw(&base, &spread, 7, 3);
        assert_eq!(a, draw(&base, &spread, 7, 3));
        assert_ne!(a, draw(&base, &spread, 7, 4));
        assert_ne!(a, draw(&base, &spread, 8, 3));
        let d = a.initial_pose;
        let b = base.initial_pose;
        assert!((d.x - b.x).hypot(d.y - b.y) <= 0.2);
        assert!((d.theta - b.theta).abs() <= 0.3);
        assert!(a
            .plant
            .wheel_scale
            .iter()
            .all(|s| (0.95..=1.05).contains(s)));
        assert!((a.plant.half_wheelbase / base.plant.half_wheelbase - 1.0).abs() <= 0.1);
        assert!(a.disturbance.pose_noise_std.iter().all(|s| *s >= 0.001));
    }

    #[test]
    fn physics_draws_lie_in_their_ranges_and_change_nothing_else() {
        let base = Scenario::load("paper/star-robust").unwrap();
        let plain = Spread {
            position: 0.2,
            heading: 0.3,
            random_phase: true,
            wheel_scale: 0.0,
            wheelbase: 0.0,
            pose_noise_std: 0.0,
            physics: PhysicsSpread::default(),
        };
        let ranged = Spread {
            physics: PhysicsSpread {
                friction: Some([0.8, 2.0]),
                payload_mass: Some([0.0, 1.5]),
                ..PhysicsSpread::default()
            },
            ..plain
        };
        let mut frictions = Vec::new();
        for i in 0..20 {
            let (a, mut b) = (draw(&base, &plain, 5, i), draw(&base, &ranged, 5, i));
            assert_eq!(a.plant.mujoco, None);
            let robot = b.plant.robot();
            assert!((0.8..=2.0).contains(&robot.friction));
            assert!((0.0..=1.5).contains(&robot.payload_mass));
            let nominal = MujocoRobot::default();
            assert_eq!(robot.force_limit, nominal.force_limit);
            assert_eq!(robot.actuator_gain, nominal.actuator_gain);
            frictions.push(robot.friction);
            b.plant.mujoco = None;
            assert_eq!(a, b, "draw {i}: only the robot differs");
        }
        frictions.sort_by(f64::total_cmp);
        assert!(
            frictions[19] - frictions[0] > 0.6,
            "spread over the range: {frictions:?}"
        );
    }
}
