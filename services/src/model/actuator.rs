//! What a controller knows of the robot's actuators (`[controller] actuator`): its wheel
//! commands limited to what the wheels can reach, in speed and in acceleration, and what the
//! PI integrators do while a command is limited. Absent, commands pass unchanged (the paper).

use it2track_types::WheelCommand;
use serde::{Deserialize, Serialize};

/// What the PI integrators do while a wheel command is limited.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AntiWindup {
    /// They integrate on (the paper).
    #[default]
    None,
    /// Conditional integration: they hold while the last command was limited.
    Conditional,
}

/// The limits, as a scenario sets them.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActuatorConfig {
    /// Each wheel command clipped to +-this (m/s).
    pub max_wheel_speed: Option<f64>,
    /// Each wheel command changes by at most this per second (m/s^2), from rest at the
    /// episode's start.
    pub max_wheel_acceleration: Option<f64>,
    pub anti_windup: AntiWindup,
}

impl ActuatorConfig {
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        for (key, v) in [
            ("max_wheel_speed", self.max_wheel_speed),
            ("max_wheel_acceleration", self.max_wheel_acceleration),
        ] {
            if let Some(v) = v {
                if !(v > 0.0 && v.is_finite()) {
                    return Err((key, format!("must be positive and finite (got {v})")));
                }
            }
        }
        let limits = self.max_wheel_speed.is_some() || self.max_wheel_acceleration.is_some();
        if self.anti_windup != AntiWindup::None && !limits {
            return Err((
                "anti_windup",
                "needs a limit to act on: max_wheel_speed or max_wheel_acceleration".into(),
            ));
        }
        Ok(())
    }
}

/// The limits within an episode: the last command sent, and whether it was limited.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Actuator {
    config: ActuatorConfig,
    last: WheelCommand,
    limited: bool,
}

impl Actuator {
    pub fn new(config: ActuatorConfig) -> Self {
        Actuator {
            config,
            ..Actuator::default()
        }
    }

    /// Back at rest, at an episode's start.
    pub fn reset(&mut self) {
        *self = Actuator::new(self.config);
    }

    /// Whether the integrators may integrate this tick.
    pub fn integrate(&self) -> bool {
        !(self.limited && self.config.anti_windup == AntiWindup::Conditional)
    }

    /// The command the wheels get for `wanted`, one `period` after the last.
    pub fn limit(&mut self, wanted: WheelCommand, period: f64) -> WheelCommand {
        let wheel = |wanted: f64, last: f64| {
            let mut v = wanted;
            if let Some(a) = self.config.max_wheel_acceleration {
                let step = a * period;
                v = v.clamp(last - step, last + step);
            }
            if let Some(s) = self.config.max_wheel_speed {
                v = v.clamp(-s, s);
            }
            v
        };
        let sent = WheelCommand {
            right: wheel(wanted.right, self.last.right),
            left: wheel(wanted.left, self.last.left),
        };
        self.limited = sent != wanted;
        self.last = sent;
        sent
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn command(right: f64, left: f64) -> WheelCommand {
        WheelCommand { right, left }
    }

    #[test]
    fn without_limits_commands_pass_unchanged() {
        let mut a = Actuator::new(ActuatorConfig::default());
        let wanted = command(7.5, -3.25);
        assert_eq!(a.limit(wanted, 0.1), wanted);
        assert!(a.integrate());
    }

    #[test]
    fn speed_is_clipped_and_acceleration_ramps_from_rest() {
        let mut a = Actuator::new(ActuatorConfig {
            max_wheel_speed: Some(1.0),
            max_wheel_acceleration: Some(5.0),
            anti_windup: AntiWindup::Conditional,
        });
        // 0.5 m/s per 0.1 s period.
        assert_eq!(a.limit(command(3.0, -0.2), 0.1), command(0.5, -0.2));
        assert!(!a.integrate());
        assert_eq!(a.limit(command(3.0, -0.2), 0.1), command(1.0, -0.2));
        assert_eq!(a.limit(command(0.9, 0.1), 0.1), command(0.9, 0.1));
        assert!(a.integrate());
        a.reset();
        assert_eq!(a.limit(command(-3.0, 0.0), 0.1), command(-0.5, 0.0));
    }

    #[test]
    fn without_anti_windup_the_integrators_run_on() {
        let mut a = Actuator::new(ActuatorConfig {
            max_wheel_speed: Some(1.0),
            ..ActuatorConfig::default()
        });
        assert_eq!(a.limit(command(2.0, 0.0), 0.1), command(1.0, 0.0));
        assert!(a.integrate());
    }

    #[test]
    fn anti_windup_without_a_limit_is_refused() {
        let c = ActuatorConfig {
            anti_windup: AntiWindup::Conditional,
            ..ActuatorConfig::default()
        };
        assert_eq!(c.validate().unwrap_err().0, "anti_windup");
    }
}
