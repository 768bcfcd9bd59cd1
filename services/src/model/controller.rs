//! Tracking controllers: the paper's IT2 fuzzy "like PID" and Kanayama's (1990) baseline.

use crate::model::actuator::{Actuator, ActuatorConfig};
use crate::model::fuzzy::{FisConfig, It2Fis, WarmStart};
use crate::model::gains::{Gains, KanayamaGains};
use crate::model::Invalid;
use it2track_types::{Pose, ReferenceSample, TrackingError, WheelCommand};
use nalgebra::{Rotation2, Vector2};
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};

/// How the heading error `theta_r - theta` is formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HeadingError {
    /// Wrapped into [-pi, pi): the robot turns the short way.
    #[default]
    Wrapped,
    /// The plain difference of the unwrapped headings.
    Unwrapped,
}

impl HeadingError {
    pub fn of(self, reference: f64, actual: f64) -> f64 {
        let d = reference - actual;
        match self {
            // Inside the range the difference is kept bit for bit.
            HeadingError::Wrapped if !(-PI..PI).contains(&d) => (d + PI).rem_euclid(TAU) - PI,
            _ => d,
        }
    }
}

/// `reference - actual` in the robot frame of `pose`.
pub fn tracking_error(reference: &Pose, pose: &Pose, heading: HeadingError) -> TrackingError {
    let offset = Vector2::new(reference.x - pose.x, reference.y - pose.y);
    let local = Rotation2::new(pose.theta).inverse() * offset;
    TrackingError {
        x: local.x,
        y: local.y,
        theta: heading.of(reference.theta, pose.theta),
    }
}

/// The error change fed to the blocks at the first tick, when there is no previous error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DerivativeStart {
    /// de = 0 at the first tick.
    FirstDeZero,
    /// de = e at the first tick (as if the previous error were 0).
    FirstDeError,
}

/// What a controller reports beside its command.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControllerOutput {
    pub command: WheelCommand,
    pub error: TrackingError,
    /// The per-axis control signals u_x, u_y, u_theta (IT2 PID), or v and omega (Kanayama).
    pub signals: [f64; 3],
}

/// A control law.
#[derive(Debug, Clone)]
pub enum Law {
    It2Pid(Box<It2Pid>),
    Kanayama(KanayamaGains, HeadingError),
}

/// A controller ready to step: its law, and what it knows of the actuators.
#[derive(Debug, Clone)]
pub struct Controller {
    law: Law,
    actuator: Actuator,
    period: f64,
}

impl Controller {
    pub fn new(law: Law, actuator: ActuatorConfig, period: f64) -> Self {
        Controller {
            law,
            actuator: Actuator::new(actuator),
            period,
        }
    }

    pub fn step(&mut self, reference: &ReferenceSample, measured: &Pose) -> ControllerOutput {
        let integrate = self.actuator.integrate();
        let mut out = match &mut self.law {
            Law::It2Pid(c) => c.step(reference, measured, integrate),
            Law::Kanayama(g, heading) => kanayama(g, *heading, reference, measured),
        };
        out.command = self.actuator.limit(out.command, self.period);
        out
    }

    pub fn reset(&mut self) {
        if let Law::It2Pid(c) = &mut self.law {
            c.reset();
        }
        self.actuator.reset();
    }
}

/// Six IT2 blocks: per axis a PI block (integrated) and a PD block, then the 3-to-2 mixing.
#[derive(Debug, Clone)]
pub struct It2Pid {
    gains: Gains,
    fis: It2Fis,
    period: f64,
    derivative_start: DerivativeStart,
    heading: HeadingError,
    /// With feed-forward: the half wheelbase the reference speeds are mixed with.
    feed_forward: Option<f64>,
    integrators: [f64; 3],
    previous_error: Option<[f64; 3]>,
    /// Per axis, where the PI and PD blocks' centroid-KM searches start next.
    switches: [[WarmStart; 2]; 3],
}

fn saturate(v: f64) -> f64 {
    v.clamp(-1.0, 1.0)
}

impl It2Pid {
    pub fn new(
        gains: Gains,
        fis: &FisConfig,
        period: f64,
        derivative_start: DerivativeStart,
        heading: HeadingError,
        feed_forward: Option<f64>,
    ) -> Result<Self, Invalid> {
        Ok(It2Pid {
            gains,
            fis: fis.build()?,
            period,
            derivative_start,
            heading,
            feed_forward,
            integrators: [0.0; 3],
            previous_error: None,
            switches: [[WarmStart::default(); 2]; 3],
        })
    }

    pub fn reset(&mut self) {
        self.integrators = [0.0; 3];
        self.previous_error = None;
        self.switches = [[WarmStart::default(); 2]; 3];
        self.fis.forget_switches();
    }

    /// One tick; the PI blocks' integrators hold unless `integrate`.
    pub fn step(
        &mut self,
        reference: &ReferenceSample,
        measured: &Pose,
        integrate: bool,
    ) -> ControllerOutput {
        let error = tracking_error(&reference.pose, measured, self.heading);
        let e = error.as_array();
        let de = match (self.previous_error, self.derivative_start) {
            (Some(p), _) => [e[0] - p[0], e[1] - p[1], e[2] - p[2]],
            (None, DerivativeStart::FirstDeZero) => [0.0; 3],
            (None, DerivativeStart::FirstDeError) => e,
        };
        self.previous_error = Some(e);
        let mut u = [0.0; 3];
        for axis in 0..3 {
            let g = self.gains.axis(axis);
            let [pi_switch, pd_switch] = &mut self.switches[axis];
            let pi = self.fis.evaluate_from(
                saturate(g.pi_error * e[axis]),
                saturate(g.pi_derivative * de[axis]),
                pi_switch,
            );
            if integrate {
                self.integrators[axis] += g.integral * self.period * pi.crisp;
            }
            let pd = self.fis.evaluate_from(
                saturate(g.pd_error * e[axis]),
                saturate(g.pd_derivative * de[axis]),
                pd_switch,
            );
            u[axis] = self.integrators[axis] + g.pd_output * pd.crisp;
        }
        let [mut right, mut left] = self
            .gains
            .mixing()
            .map(|w| w[0] * u[0] + w[1] * u[1] + w[2] * u[2]);
        if let Some(half_wheelbase) = self.feed_forward {
            right += reference.v - reference.omega * half_wheelbase;
            left += reference.v + reference.omega * half_wheelbase;
        }
        ControllerOutput {
            command: WheelCommand { right, left },
            error,
            signals: u,
        }
    }
}

/// Kanayama et al. (1990): `v = v_r cos e_th + k_x e_x`,
/// `omega = omega_r + v_r (k_y e_y + k_th sin e_th)`, mixed with the paper's sign convention.
fn kanayama(
    g: &KanayamaGains,
    heading: HeadingError,
    reference: &ReferenceSample,
    measured: &Pose,
) -> ControllerOutput {
    let error = tracking_error(&reference.pose, measured, heading);
    let v = reference.v * error.theta.cos() + g.k_x * error.x;
    let omega = reference.omega + reference.v * (g.k_y * error.y + g.k_theta * error.theta.sin());
    ControllerOutput {
        command: WheelCommand {
            right: v - omega * g.half_wheelbase,
            left: v + omega * g.half_wheelbase,
        },
        error,
        signals: [v, omega, 0.0],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_is_expressed_in_the_robot_frame() {
        let pose = Pose {
            x: 1.0,
            y: 1.0,
            theta: std::f64::consts::FRAC_PI_2,
        };
        let reference = Pose {
            x: 1.0,
            y: 2.0,
            theta: 2.0,
        };
        let e = tracking_error(&reference, &pose, HeadingError::Wrapped);
        assert!((e.x - 1.0).abs() < 1e-15 && e.y.abs() < 1e-15);
        assert_eq!(e.theta, 2.0 - std::f64::consts::FRAC_PI_2);
    }

    #[test]
    fn the_wrapped_heading_error_turns_the_short_way() {
        let wrapped = |r: f64, a: f64| HeadingError::Wrapped.of(r, a);
        assert_eq!(
            wrapped(0.3, 0.1),
            0.3 - 0.1,
            "inside the range, bit for bit"
        );
        assert!((wrapped(0.0, 3.5) - (TAU - 3.5)).abs() < 1e-12);
        assert!((wrapped(0.0, -3.5) - (3.5 - TAU)).abs() < 1e-12);
        assert!((wrapped(100.0, 0.0) - (100.0 - 16.0 * TAU)).abs() < 1e-9);
        assert_eq!(wrapped(PI, 0.0), -PI, "[-pi, pi)");
        assert_eq!(HeadingError::Unwrapped.of(0.0, 3.5), -3.5);
    }

    #[test]
    fn a_robot_3_5_rad_off_turns_the_short_way() {
        let reference = ReferenceSample::default();
        let measured = Pose {
            theta: 3.5,
            ..reference.pose
        };
        // Heading rate: (left - right) / 2L; the short way from 3.5 to 0 is up, to 2 pi.
        let turn = |heading| {
            let mut c = It2Pid::new(
                Gains::TABLE_II,
                &FisConfig::default(),
                0.1,
                DerivativeStart::FirstDeZero,
                heading,
                None,
            )
            .unwrap();
            let out = c.step(&reference, &measured, true);
            out.command.left - out.command.right
        };
        assert!(turn(HeadingError::Wrapped) > 0.0);
        assert!(turn(HeadingError::Unwrapped) < 0.0);
    }

    #[test]
    fn a_saturated_command_holds_the_integrators_only_with_anti_windup() {
        use crate::model::actuator::AntiWindup;
        // 0.5 m behind the reference, commands clipped at 0.05 m/s: saturated at once.
        let reference = ReferenceSample {
            pose: Pose {
                x: 0.5,
                ..Pose::default()
            },
            ..ReferenceSample::default()
        };
        let u_x_after = |anti_windup| {
            let law = Law::It2Pid(Box::new(
                It2Pid::new(
                    Gains::TABLE_II,
                    &FisConfig::default(),
                    0.1,
                    DerivativeStart::FirstDeZero,
                    HeadingError::Wrapped,
                    None,
                )
                .unwrap(),
            ));
            let actuator = ActuatorConfig {
                max_wheel_speed: Some(0.05),
                anti_windup,
                ..ActuatorConfig::default()
            };
            let mut c = Controller::new(law, actuator, 0.1);
            let u: Vec<f64> = (0..10)
                .map(|_| {
                    let out = c.step(&reference, &Pose::default());
                    let w = out.command;
                    assert_eq!(w.right.abs().max(w.left.abs()), 0.05, "saturated");
                    out.signals[0]
                })
                .collect();
            (u[1], u[9])
        };
        let (early, late) = u_x_after(AntiWindup::None);
        assert!(late > early + 1e-3, "winds up: {early} -> {late}");
        let (early, late) = u_x_after(AntiWindup::Conditional);
        assert_eq!(early, late, "held from the first limited command");
    }

    #[test]
    fn kanayama_on_track_is_pure_feed_forward() {
        let reference = ReferenceSample {
            pose: Pose {
                x: 0.0,
                y: 0.0,
                theta: 0.4,
            },
            v: 0.3,
            omega: 0.5,
        };
        let out = kanayama(
            &KanayamaGains::default(),
            HeadingError::Wrapped,
            &reference,
            &reference.pose,
        );
        assert!((out.command.right - (0.3 - 0.05)).abs() < 1e-15);
        assert!((out.command.left - (0.3 + 0.05)).abs() < 1e-15);
    }

    #[test]
    fn zero_error_holds_the_integrators() {
        let mut c = It2Pid::new(
            Gains::TABLE_II,
            &FisConfig::default(),
            0.1,
            DerivativeStart::FirstDeZero,
            HeadingError::Wrapped,
            None,
        )
        .unwrap();
        let reference = ReferenceSample::default();
        for _ in 0..3 {
            let out = c.step(&reference, &reference.pose, true);
            assert!(
                out.signals.iter().all(|u| u.abs() < 1e-12),
                "{:?}",
                out.signals
            );
        }
    }
}
