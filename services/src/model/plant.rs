//! The plant: differential-drive kinematics (paper eqs. 23-25) and its step function, or the
//! robot with mass, tyres and motor limits of [`super::dynamics`].

use super::dynamics::{Dynamics, Motion};
use super::robot::MujocoRobot;
use it2track_types::{Pose, WheelCommand};
use serde::{Deserialize, Serialize};

/// What the plant is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlantModel {
    /// The paper's kinematics: any commanded wheel speed at once.
    #[default]
    Kinematic,
    /// The robot of `[plant.mujoco]` with mass, tyres and torque-limited wheel servos.
    Dynamic,
}

/// How one sampling period is integrated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Integration {
    /// Eqs. 23-25 in the order that reproduces Table III: heading first, then the
    /// position along the new heading.
    EulerNewHeading,
    /// Position along the old heading, then the heading (the textbook forward Euler).
    EulerOldHeading,
    /// Exact integration of a constant-velocity arc over the period.
    ExactArc,
}

/// The robot's physical model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantConfig {
    pub model: PlantModel,
    /// Half the distance between the wheels, L (m); the paper's 2L is 0.2 m.
    pub half_wheelbase: f64,
    /// How the kinematic model integrates a period (the dynamic one takes physics steps).
    pub integration: Integration,
    /// Wheel speeds are clipped to +-this (m/s); absent means unlimited.
    pub max_wheel_speed: Option<f64>,
    /// Actual/nominal scale of each wheel's speed (wheel-radius mismatch), right and left.
    #[serde(with = "crate::config::arrays")]
    pub wheel_scale: [f64; 2],
    /// Periods the plant keeps driving the last command when no fresh one arrives; then it
    /// stops the wheels until one does.
    pub watchdog_ticks: u32,
    /// The physical robot the dynamic plant and a MuJoCo plant driver (`examples/mujoco`)
    /// simulate (the defaults when absent); the kinematic plant ignores it.
    pub mujoco: Option<MujocoRobot>,
}

impl Default for PlantConfig {
    fn default() -> Self {
        PlantConfig {
            model: PlantModel::Kinematic,
            half_wheelbase: 0.1,
            integration: Integration::EulerNewHeading,
            max_wheel_speed: None,
            wheel_scale: [1.0, 1.0],
            watchdog_ticks: 3,
            mujoco: None,
        }
    }
}

/// The command the plant drives with, when commands go missing: the last fresh one for up
/// to `watchdog_ticks` periods, then none (wheels stopped).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Watchdog {
    last: WheelCommand,
    missed: u32,
}

impl Watchdog {
    /// The command for the coming period, given the fresh one, if it arrived.
    pub fn command(&mut self, fresh: Option<WheelCommand>, watchdog_ticks: u32) -> WheelCommand {
        match fresh {
            Some(c) => {
                self.last = c;
                self.missed = 0;
                c
            }
            None => {
                self.missed = self.missed.saturating_add(1);
                if self.missed <= watchdog_ticks {
                    self.last
                } else {
                    WheelCommand::STOP
                }
            }
        }
    }
}

impl PlantConfig {
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if !(self.half_wheelbase > 0.0 && self.half_wheelbase.is_finite()) {
            return Err((
                "half_wheelbase",
                format!("must be positive (got {})", self.half_wheelbase),
            ));
        }
        if let Some(limit) = self.max_wheel_speed {
            if !(limit > 0.0) {
                return Err(("max_wheel_speed", format!("must be positive (got {limit})")));
            }
        }
        if let Some(robot) = &self.mujoco {
            robot.validate()?;
        }
        if self.model == PlantModel::Dynamic && self.integration != Integration::EulerNewHeading {
            return Err((
                "integration",
                "applies to the kinematic model only; the dynamic plant takes the physics \
                 steps of [plant.mujoco] timestep"
                    .into(),
            ));
        }
        if !self.wheel_scale.iter().all(|s| *s > 0.0 && s.is_finite()) {
            return Err((
                "wheel_scale",
                format!("entries must be positive (got {:?})", self.wheel_scale),
            ));
        }
        Ok(())
    }

    /// The wheel speeds the plant actually applies: limited, then scaled.
    pub fn applied(&self, command: WheelCommand) -> WheelCommand {
        let limit = self.max_wheel_speed.unwrap_or(f64::INFINITY);
        WheelCommand {
            right: command.right.clamp(-limit, limit) * self.wheel_scale[0],
            left: command.left.clamp(-limit, limit) * self.wheel_scale[1],
        }
    }

    /// The robot `[plant.mujoco]` describes, or the default one.
    pub fn robot(&self) -> MujocoRobot {
        self.mujoco.unwrap_or_default()
    }

    /// The plant at `pose` at the start of an episode sampled every `period`; an error when
    /// the dynamic robot's physics step does not divide the period.
    pub fn start(&self, pose: Pose, period: f64) -> Result<PlantState, String> {
        let motion = match self.model {
            PlantModel::Kinematic => None,
            PlantModel::Dynamic => {
                let robot = self.robot();
                let dynamics =
                    Dynamics::new(&robot, self.half_wheelbase, period).ok_or_else(|| {
                        format!(
                            "the period {period} s is not a whole number of physics steps of \
                             {} s (plant.mujoco.timestep)",
                            robot.timestep
                        )
                    })?;
                Some((dynamics, dynamics.at_rest(pose)))
            }
        };
        Ok(PlantState { pose, motion })
    }

    /// The body's velocities under `command`, as applied: `(v, omega)`, with `omega` the
    /// heading's rate `dtheta/dt` (counter-clockwise positive, as REP 103's `angular.z`).
    /// Note the paper's sign convention: `omega = (v_L - v_R) / 2L`.
    pub fn velocities(&self, command: WheelCommand) -> (f64, f64) {
        let wheels = self.applied(command);
        let v = 0.5 * (wheels.left + wheels.right);
        let omega = (wheels.left - wheels.right) / (2.0 * self.half_wheelbase);
        (v, omega)
    }

    /// Advances `pose` by one period `dt` under `command` on the kinematic model.
    pub fn step(&self, pose: Pose, command: WheelCommand, dt: f64) -> Pose {
        let (v, omega) = self.velocities(command);
        let theta = pose.theta + omega * dt;
        match self.integration {
            Integration::EulerNewHeading => Pose {
                x: pose.x + v * theta.cos() * dt,
                y: pose.y + v * theta.sin() * dt,
                theta,
            },
            Integration::EulerOldHeading => Pose {
                x: pose.x + v * pose.theta.cos() * dt,
                y: pose.y + v * pose.theta.sin() * dt,
                theta,
            },
            Integration::ExactArc => {
                let turn = omega * dt;
                if turn.abs() < 1e-9 {
                    let mid = pose.theta + 0.5 * turn;
                    Pose {
                        x: pose.x + v * mid.cos() * dt,
                        y: pose.y + v * mid.sin() * dt,
                        theta,
                    }
                } else {
                    let radius = v / omega;
                    Pose {
                        x: pose.x + radius * (theta.sin() - pose.theta.sin()),
                        y: pose.y - radius * (theta.cos() - pose.theta.cos()),
                        theta,
                    }
                }
            }
        }
    }
}

/// The plant within an episode: its pose, and for the dynamic model its motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantState {
    pose: Pose,
    motion: Option<(Dynamics, Motion)>,
}

impl PlantState {
    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// One period `dt` under `command` (limited and scaled as [`PlantConfig::applied`] says).
    pub fn step(&mut self, config: &PlantConfig, command: WheelCommand, dt: f64) -> Pose {
        self.pose = match &mut self.motion {
            None => config.step(self.pose, command, dt),
            Some((dynamics, motion)) => dynamics.drive(motion, config.applied(command)),
        };
        self.pose
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const START: Pose = Pose {
        x: 1.0,
        y: 2.0,
        theta: 0.3,
    };

    #[test]
    fn equal_wheels_drive_straight() {
        let plant = PlantConfig::default();
        let next = plant.step(
            START,
            WheelCommand {
                right: 0.5,
                left: 0.5,
            },
            0.1,
        );
        assert_eq!(next.theta, 0.3);
        assert!((next.x - (1.0 + 0.05 * 0.3f64.cos())).abs() < 1e-15);
    }

    #[test]
    fn faster_left_wheel_turns_positive_in_the_paper_convention() {
        let plant = PlantConfig::default();
        let next = plant.step(
            START,
            WheelCommand {
                right: 0.0,
                left: 0.2,
            },
            0.1,
        );
        assert!((next.theta - (0.3 + 0.2 / 0.2 * 0.1)).abs() < 1e-15);
    }

    #[test]
    fn exact_arc_stays_on_the_circle() {
        let plant = PlantConfig {
            integration: Integration::ExactArc,
            ..PlantConfig::default()
        };
        // v = 0.15, omega = 0.5 rad/s: radius 0.3 about the centre left of the robot.
        let mut pose = Pose {
            x: 0.0,
            y: 0.0,
            theta: 0.0,
        };
        let command = WheelCommand {
            right: 0.1,
            left: 0.2,
        };
        for _ in 0..37 {
            pose = plant.step(pose, command, 0.1);
        }
        let r = (pose.x.powi(2) + (pose.y - 0.3).powi(2)).sqrt();
        assert!((r - 0.3).abs() < 1e-12, "{r}");
    }

    #[test]
    fn wheel_limit_and_scale_apply() {
        let plant = PlantConfig {
            max_wheel_speed: Some(1.0),
            wheel_scale: [0.5, 1.0],
            ..PlantConfig::default()
        };
        let applied = plant.applied(WheelCommand {
            right: 3.0,
            left: -4.0,
        });
        assert_eq!(
            applied,
            WheelCommand {
                right: 0.5,
                left: -1.0
            }
        );
    }

    #[test]
    fn the_watchdog_holds_then_stops() {
        let mut w = Watchdog::default();
        let go = WheelCommand {
            right: 1.0,
            left: 1.0,
        };
        assert_eq!(w.command(Some(go), 2), go);
        assert_eq!(w.command(None, 2), go);
        assert_eq!(w.command(None, 2), go);
        assert_eq!(w.command(None, 2), WheelCommand::STOP);
        assert_eq!(w.command(Some(go), 2), go);
    }
}
