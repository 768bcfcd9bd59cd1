//! The physical robot a dynamic plant and a physics-engine driver simulate: its
//! `[plant.mujoco]` parameters and its fixed shape.

use serde::{Deserialize, Serialize};

/// A differential-drive robot for a physics engine: a box chassis on two driven wheels
/// (velocity servos with a torque limit) and a passive caster, on a flat floor. The wheels sit
/// `half_wheelbase` from the centre.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MujocoRobot {
    /// Physics step (s); each 0.1 s command is applied for `period / timestep` steps.
    pub timestep: f64,
    pub wheel_radius: f64,
    /// Chassis mass (kg), and extra mass it carries.
    pub chassis_mass: f64,
    pub payload_mass: f64,
    pub wheel_mass: f64,
    /// Sliding friction coefficient of the wheels on the floor.
    pub friction: f64,
    /// Velocity servo gain of each wheel (N m s / rad).
    pub actuator_gain: f64,
    /// Largest torque each wheel's motor gives (N m).
    pub force_limit: f64,
    /// Each wheel's motor rotor inertia, reflected to the wheel (kg m^2).
    pub armature: f64,
}

/// The robot's shape, which `[plant.mujoco]` does not set: fixed proportions of the half
/// wheelbase L and the wheel radius r, for the MuJoCo model (its driver reads them from the
/// resolved scenario) and the dynamic plant alike. Lengths in m; x along the heading from
/// the axle midpoint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RobotShape {
    /// Each wheel's width: 0.2 L.
    pub wheel_width: f64,
    /// The chassis box's centre: 0.5 L behind the axle, at axle height.
    pub chassis_centre: f64,
    /// The chassis box, length, width and height: 5 L x 1.6 L x 0.8 r.
    pub chassis_size: [f64; 3],
    /// The frictionless caster sphere on the floor, 2.8 L behind the axle, radius 0.4 r.
    pub caster: f64,
    pub caster_radius: f64,
    /// The frictionless anti-tip skid 1.8 L ahead, 3 mm clear of the floor.
    pub skid: f64,
    pub skid_clearance: f64,
}

impl RobotShape {
    pub fn of(robot: &MujocoRobot, half_wheelbase: f64) -> RobotShape {
        let (l, r) = (half_wheelbase, robot.wheel_radius);
        RobotShape {
            wheel_width: 0.2 * l,
            chassis_centre: -0.5 * l,
            chassis_size: [5.0 * l, 1.6 * l, 0.8 * r],
            caster: -2.8 * l,
            caster_radius: 0.4 * r,
            skid: 1.8 * l,
            skid_clearance: 0.003,
        }
    }
}

impl Default for MujocoRobot {
    fn default() -> Self {
        MujocoRobot {
            timestep: 0.002,
            wheel_radius: 0.05,
            chassis_mass: 2.0,
            payload_mass: 0.0,
            wheel_mass: 0.2,
            friction: 1.0,
            actuator_gain: 5.0,
            force_limit: 2.0,
            armature: 0.005,
        }
    }
}

impl MujocoRobot {
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let positive = [
            ("mujoco.timestep", self.timestep),
            ("mujoco.wheel_radius", self.wheel_radius),
            ("mujoco.chassis_mass", self.chassis_mass),
            ("mujoco.wheel_mass", self.wheel_mass),
            ("mujoco.friction", self.friction),
            ("mujoco.actuator_gain", self.actuator_gain),
            ("mujoco.force_limit", self.force_limit),
        ];
        for (key, v) in positive {
            if !(v > 0.0 && v.is_finite()) {
                return Err((key, format!("must be positive and finite (got {v})")));
            }
        }
        for (key, v) in [
            ("mujoco.payload_mass", self.payload_mass),
            ("mujoco.armature", self.armature),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err((key, format!("must be 0 or more (got {v})")));
            }
        }
        Ok(())
    }
}
