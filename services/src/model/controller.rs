//! Tracking controllers: the paper's IT2 fuzzy "like PID" and Kanayama's (1990) baseline.

use crate::model::fuzzy::{FisConfig, It2Fis, WarmStart};
use crate::model::gains::{Gains, KanayamaGains};
use crate::model::Invalid;
use it2track_types::{Pose, ReferenceSample, TrackingError, WheelCommand};
use nalgebra::{Rotation2, Vector2};
use serde::{Deserialize, Serialize};

/// `reference - actual` in the robot frame of `pose`.
pub fn tracking_error(reference: &Pose, pose: &Pose) -> TrackingError {
    let offset = Vector2::new(reference.x - pose.x, reference.y - pose.y);
    let local = Rotation2::new(pose.theta).inverse() * offset;
    TrackingError {
        x: local.x,
        y: local.y,
        theta: reference.theta - pose.theta,
    }
}

/// The error change fed to the blocks at the first tick, when there is no previous error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DerivativeStart {
    Zero,
    Error,
}

/// What a controller reports beside its command.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControllerOutput {
    pub command: WheelCommand,
    pub error: TrackingError,
    /// The per-axis control signals u_x, u_y, u_theta (IT2 PID), or v and omega (Kanayama).
    pub signals: [f64; 3],
}

/// A controller ready to step.
#[derive(Debug, Clone)]
pub enum Controller {
    It2Pid(Box<It2Pid>),
    Kanayama(KanayamaGains),
}

impl Controller {
    pub fn step(&mut self, reference: &ReferenceSample, measured: &Pose) -> ControllerOutput {
        match self {
            Controller::It2Pid(c) => c.step(reference, measured),
            Controller::Kanayama(g) => kanayama(g, reference, measured),
        }
    }

    pub fn reset(&mut self) {
        if let Controller::It2Pid(c) = self {
            c.reset();
        }
    }
}

/// Six IT2 blocks: per axis a PI block (integrated) and a PD block, then the 3-to-2 mixing.
#[derive(Debug, Clone)]
pub struct It2Pid {
    gains: Gains,
    fis: It2Fis,
    period: f64,
    derivative_start: DerivativeStart,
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
        feed_forward: Option<f64>,
    ) -> Result<Self, Invalid> {
        Ok(It2Pid {
            gains,
            fis: fis.build()?,
            period,
            derivative_start,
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

    pub fn step(&mut self, reference: &ReferenceSample, measured: &Pose) -> ControllerOutput {
        let error = tracking_error(&reference.pose, measured);
        let e = error.as_array();
        let de = match (self.previous_error, self.derivative_start) {
            (Some(p), _) => [e[0] - p[0], e[1] - p[1], e[2] - p[2]],
            (None, DerivativeStart::Zero) => [0.0; 3],
            (None, DerivativeStart::Error) => e,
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
            self.integrators[axis] += g.integral * self.period * pi.crisp;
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
fn kanayama(g: &KanayamaGains, reference: &ReferenceSample, measured: &Pose) -> ControllerOutput {
    let error = tracking_error(&reference.pose, measured);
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
        let e = tracking_error(&reference, &pose);
        assert!((e.x - 1.0).abs() < 1e-15 && e.y.abs() < 1e-15);
        assert_eq!(e.theta, 2.0 - std::f64::consts::FRAC_PI_2);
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
        let out = kanayama(&KanayamaGains::default(), &reference, &reference.pose);
        assert!((out.command.right - (0.3 - 0.05)).abs() < 1e-15);
        assert!((out.command.left - (0.3 + 0.05)).abs() < 1e-15);
    }

    #[test]
    fn zero_error_holds_the_integrators() {
        let mut c = It2Pid::new(
            Gains::TABLE_II,
            &FisConfig::default(),
            0.1,
            DerivativeStart::Zero,
            None,
        )
        .unwrap();
        let reference = ReferenceSample::default();
        for _ in 0..3 {
            let out = c.step(&reference, &reference.pose);
            assert!(
                out.signals.iter().all(|u| u.abs() < 1e-12),
                "{:?}",
                out.signals
            );
        }
    }
}
