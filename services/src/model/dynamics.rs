//! The robot of `[plant.mujoco]` as rigid-body dynamics in the plane: the chassis (with its
//! payload) and two wheels, each a velocity servo with a torque limit, on tyres whose grip is
//! friction times normal load; the wheel slips past it. The same body, shape and servo as the
//! MuJoCo model of examples/mujoco, integrated in that model's steps, so that a controller
//! can be tuned and checked against a robot with mass without a physics engine.
//!
//! Each step solves for the tyre forces that keep both wheels rolling without slip at its
//! end (servo damping and contacts implicit, so the stiff wheel servo is stable at the
//! physics engine's step), then limits each wheel's force to its friction circle. The normal
//! loads follow the pitch and roll balance of the previous step's forces: accelerating, the
//! motors' reaction lifts the wheels towards the caster and their grip falls.

use super::robot::{MujocoRobot, RobotShape};
use it2track_types::{Pose, WheelCommand};
use nalgebra::{Matrix6, Vector6};

const GRAVITY: f64 = 9.81;
/// MuJoCo's default contact softness (solref time constant, s, and solimp's impedance).
const SOFT_CONTACT_TIME: f64 = 0.02;
const SOFT_CONTACT_IMPEDANCE: f64 = 0.9;

/// The robot's constants, derived once from `[plant.mujoco]` and the half wheelbase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dynamics {
    /// Step (s) and steps per period.
    step: f64,
    steps: u32,
    radius: f64,
    half_wheelbase: f64,
    /// Whole robot's mass (kg), yaw inertia about its centre of mass (kg m^2), and how far
    /// the axle is ahead of the centre of mass (m).
    mass: f64,
    yaw_inertia: f64,
    axle_ahead: f64,
    /// Each wheel's spin inertia, its motor's rotor included (kg m^2), and the wheel's own:
    /// as in the MuJoCo model, the rotor's reflected inertia (armature) resists the wheel's
    /// spin but its reaction does not pitch or roll the chassis.
    wheel_inertia: f64,
    wheel_body_inertia: f64,
    servo_gain: f64,
    torque_limit: f64,
    friction: f64,
    /// The caster's and the skid's distance behind and ahead of the axle (m).
    caster_behind: f64,
    skid_ahead: f64,
    /// The tread's rim contacts across the heading from the axle midpoint (m): the right
    /// wheel's inner and outer, the left's.
    contact_offsets: [f64; 4],
    /// How stiffly a contact resists slip along and across its wheel (N per m/s): MuJoCo's
    /// default soft contact, 2 / (time constant x (1 - impedance)) times the contact's
    /// apparent mass.
    contact_give: [f64; 2],
}

/// The robot's motion within an episode.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Motion {
    /// The centre of mass in the world, and the heading (unwrapped).
    x: f64,
    y: f64,
    theta: f64,
    /// The centre of mass's velocity along and across the heading (m/s), and the yaw rate.
    forward: f64,
    sideways: f64,
    yaw_rate: f64,
    /// Wheel speeds (rad/s), right and left.
    spin: [f64; 2],
    /// The last step's tyre forces along (right, left) and across the heading (N), and the
    /// wheels' summed angular acceleration (rad/s^2): the normal loads follow from them.
    traction: [f64; 2],
    lateral: f64,
    spin_up: f64,
}

/// One wheel's servo over a step, linear in its tyre force F: the wheel speed at the step's
/// end is `free - per_newton * F`.
#[derive(Debug, Clone, Copy)]
struct Wheel {
    free: f64,
    per_newton: f64,
    /// The servo's torque limit reached, with this torque.
    saturated: Option<f64>,
}

impl Dynamics {
    /// The robot of `robot` with its wheels `half_wheelbase` from the centre, for a sampling
    /// period `period`; `None` when the period is not a whole number of physics steps.
    pub fn new(robot: &MujocoRobot, half_wheelbase: f64, period: f64) -> Option<Dynamics> {
        let steps = (period / robot.timestep).round();
        if !(steps >= 1.0 && (steps * robot.timestep - period).abs() <= 1e-9 * period) {
            return None;
        }
        let shape = RobotShape::of(robot, half_wheelbase);
        let chassis = robot.chassis_mass + robot.payload_mass;
        let mass = chassis + 2.0 * robot.wheel_mass;
        let com = chassis * shape.chassis_centre / mass;
        let [length, width, _] = shape.chassis_size;
        let r = robot.wheel_radius;
        let wheel_yaw = robot.wheel_mass * (3.0 * r * r + shape.wheel_width.powi(2)) / 12.0;
        let yaw_inertia = chassis * (length * length + width * width) / 12.0
            + chassis * (shape.chassis_centre - com).powi(2)
            + 2.0 * (wheel_yaw + robot.wheel_mass * (half_wheelbase.powi(2) + com * com));
        let wheel_inertia = 0.5 * robot.wheel_mass * r * r + robot.armature;
        let (l, rim) = (half_wheelbase, 0.5 * shape.wheel_width);
        let contact_offsets = [l - rim, l + rim, -(l - rim), -(l + rim)];
        // Each contact's apparent inverse mass along its wheel and across it.
        let along = r * r / wheel_inertia + 1.0 / mass + l * l / yaw_inertia;
        let across = 1.0 / mass + com * com / yaw_inertia;
        let stiffness = 2.0 / (SOFT_CONTACT_TIME * (1.0 - SOFT_CONTACT_IMPEDANCE));
        Some(Dynamics {
            step: robot.timestep,
            steps: steps as u32,
            radius: r,
            half_wheelbase,
            mass,
            yaw_inertia,
            axle_ahead: -com,
            wheel_inertia,
            wheel_body_inertia: 0.5 * robot.wheel_mass * r * r,
            servo_gain: robot.actuator_gain,
            torque_limit: robot.force_limit,
            friction: robot.friction,
            caster_behind: -shape.caster,
            skid_ahead: shape.skid,
            contact_offsets,
            contact_give: [stiffness / along, 2.0 * stiffness / across],
        })
    }

    /// At rest with its axle midpoint at `pose`.
    pub fn at_rest(&self, pose: Pose) -> Motion {
        let (s, c) = pose.theta.sin_cos();
        Motion {
            x: pose.x - self.axle_ahead * c,
            y: pose.y - self.axle_ahead * s,
            theta: pose.theta,
            ..Motion::default()
        }
    }

    /// The axle midpoint's pose: the point the kinematic model's pose is.
    pub fn pose(&self, m: &Motion) -> Pose {
        let (s, c) = m.theta.sin_cos();
        Pose {
            x: m.x + self.axle_ahead * c,
            y: m.y + self.axle_ahead * s,
            theta: m.theta,
        }
    }

    /// Drives the wheels at `wheels` (m/s at the rim) for one period.
    pub fn drive(&self, m: &mut Motion, wheels: WheelCommand) -> Pose {
        let target = [wheels.right / self.radius, wheels.left / self.radius];
        for _ in 0..self.steps {
            self.advance(m, target);
        }
        self.pose(m)
    }

    /// The normal load on each wheel (N), right and left, from the pitch balance about the
    /// axle (caster behind, skid ahead once the caster lifts) and the roll balance.
    fn loads(&self, m: &Motion) -> [f64; 2] {
        let weight = self.mass * GRAVITY;
        let (traction, spin_up) = (m.traction[0] + m.traction[1], m.spin_up);
        // The moment about the axle that the supports ahead and behind must take.
        let pitch =
            self.radius * traction + self.wheel_body_inertia * spin_up + self.axle_ahead * weight;
        let (caster, skid) = if pitch >= 0.0 {
            (pitch / self.caster_behind, 0.0)
        } else {
            (0.0, -pitch / self.skid_ahead)
        };
        let on_wheels = (weight - caster - skid).max(0.0);
        // Roll: the tyres' side force acts at the ground, the spinning wheels' momentum turns.
        let spin = self.wheel_body_inertia * (m.spin[0] + m.spin[1]);
        let shift = -(self.radius * m.lateral + m.yaw_rate * spin) / self.half_wheelbase / 2.0;
        let right = (0.5 * on_wheels + shift).clamp(0.0, on_wheels);
        [right, on_wheels - right]
    }

    /// One wheel's servo over a step toward `target`, unsaturated or at `saturated` torque.
    fn wheel(&self, spin: f64, target: f64, saturated: Option<f64>) -> Wheel {
        let (h, j, r) = (self.step, self.wheel_inertia, self.radius);
        match saturated {
            None => {
                let k = h * self.servo_gain;
                Wheel {
                    free: (j * spin + k * target) / (j + k),
                    per_newton: h * r / (j + k),
                    saturated,
                }
            }
            Some(torque) => Wheel {
                free: spin + h * torque / j,
                per_newton: h * r / j,
                saturated,
            },
        }
    }

    /// One physics step.
    fn advance(&self, m: &mut Motion, target: [f64; 2]) {
        let h = self.step;
        let loads = self.loads(m);
        // The rigid body's velocities once the centripetal terms are applied.
        let forward = m.forward + h * m.yaw_rate * m.sideways;
        let sideways = m.sideways - h * m.yaw_rate * m.forward;
        let start = Start {
            forward,
            sideways,
            yaw_rate: m.yaw_rate,
        };
        let mut wheels = [0, 1].map(|i| self.wheel(m.spin[i], target[i], None));
        let mut f = self.tyre_forces(&start, &wheels, loads);
        // A servo found past its torque limit is solved again at the limit.
        for _ in 0..2 {
            let mut changed = false;
            for i in 0..2 {
                let spin = wheels[i].free - wheels[i].per_newton * f.traction(i);
                let torque = self.servo_gain * (target[i] - spin);
                if wheels[i].saturated.is_none() && torque.abs() > self.torque_limit {
                    let limit = self.torque_limit.copysign(torque);
                    wheels[i] = self.wheel(m.spin[i], target[i], Some(limit));
                    changed = true;
                }
            }
            if !changed {
                break;
            }
            f = self.tyre_forces(&start, &wheels, loads);
        }
        let d = self.axle_ahead;
        let (traction, lateral) = ([f.traction(0), f.traction(1)], f.lateral());
        m.forward = forward + h * (traction[0] + traction[1]) / self.mass;
        m.sideways = sideways + h * lateral / self.mass;
        m.yaw_rate += h * (f.yaw_moment(&self.contact_offsets) + d * lateral) / self.yaw_inertia;
        let spin = [0, 1].map(|i| wheels[i].free - wheels[i].per_newton * traction[i]);
        m.spin_up = (spin[0] - m.spin[0] + spin[1] - m.spin[1]) / h;
        m.spin = spin;
        m.traction = traction;
        m.lateral = lateral;
        m.theta += h * m.yaw_rate;
        let (s, c) = m.theta.sin_cos();
        m.x += h * (m.forward * c - m.sideways * s);
        m.y += h * (m.forward * s + m.sideways * c);
    }

    /// The tyre forces over a step: each wheel touches the floor at the two rims of its
    /// tread, and each contact gives way like MuJoCo's soft contacts (a force in proportion
    /// to its slip at the step's end), so that a turning wheel scrubs; each wheel's force is
    /// limited to its friction circle (friction x its normal load in `loads`), a wheel past it
    /// sliding while the other may still roll.
    fn tyre_forces(&self, start: &Start, wheels: &[Wheel; 2], loads: [f64; 2]) -> Forces {
        let grip = loads.map(|n| self.friction * n);
        let mut fixed: [Option<[f64; 3]>; 2] = [None, None];
        let mut x = self.solve_contacts(start, wheels, &fixed);
        for _ in 0..2 {
            let over = [0, 1].map(|j| {
                let (along, across) = (x[2 * j] + x[2 * j + 1], x[4 + j]);
                along.hypot(across) / grip[j].max(f64::MIN_POSITIVE)
            });
            // The wheel furthest past its grip slides: its forces scaled onto the circle.
            let Some(j) = (0..2)
                .filter(|&j| fixed[j].is_none() && over[j] > 1.0)
                .max_by(|&a, &b| over[a].total_cmp(&over[b]))
            else {
                break;
            };
            let scale = 1.0 / over[j];
            fixed[j] = Some([x[2 * j] * scale, x[2 * j + 1] * scale, x[4 + j] * scale]);
            x = self.solve_contacts(start, wheels, &fixed);
        }
        Forces(x)
    }

    /// The contact forces (the right wheel's two rims, the left's, then each wheel's side
    /// force) that meet every contact's soft rolling condition, those of `fixed` wheels given.
    fn solve_contacts(
        &self,
        start: &Start,
        wheels: &[Wheel; 2],
        fixed: &[Option<[f64; 3]>; 2],
    ) -> Vector6<f64> {
        let (h, r, d) = (self.step, self.radius, self.axle_ahead);
        let (hm, hi) = (h / self.mass, h / self.yaw_inertia);
        let y = self.contact_offsets;
        // How the step's end velocities depend on the forces.
        let forward = Vector6::new(hm, hm, hm, hm, 0.0, 0.0);
        let sideways = Vector6::new(0.0, 0.0, 0.0, 0.0, hm, hm);
        let yaw = Vector6::new(-y[0], -y[1], -y[2], -y[3], d, d) * hi;
        let spin = [
            Vector6::new(1.0, 1.0, 0.0, 0.0, 0.0, 0.0) * -wheels[0].per_newton,
            Vector6::new(0.0, 0.0, 1.0, 1.0, 0.0, 0.0) * -wheels[1].per_newton,
        ];
        let mut a = Matrix6::zeros();
        let mut b = Vector6::zeros();
        for c in 0..4 {
            let j = c / 2;
            let row =
                spin[j] * r - forward + yaw * y[c] - Vector6::ith(c, 1.0) / self.contact_give[0];
            a.set_row(c, &row.transpose());
            b[c] = -(r * wheels[j].free - start.forward + y[c] * start.yaw_rate);
        }
        for j in 0..2 {
            let row = sideways + yaw * d + Vector6::ith(4 + j, 1.0) / self.contact_give[1];
            a.set_row(4 + j, &row.transpose());
            b[4 + j] = -(start.sideways + d * start.yaw_rate);
        }
        for (j, known) in fixed.iter().enumerate() {
            if let Some(values) = known {
                for (k, &i) in [2 * j, 2 * j + 1, 4 + j].iter().enumerate() {
                    a.set_row(i, &Vector6::ith(i, 1.0).transpose());
                    b[i] = values[k];
                }
            }
        }
        a.lu().solve(&b).unwrap_or_else(Vector6::zeros)
    }
}

/// The body's velocities at a step's start (centripetal terms applied).
struct Start {
    forward: f64,
    sideways: f64,
    yaw_rate: f64,
}

/// The contact forces of a step: along the tread at the right wheel's two rims and the
/// left's, then each wheel's side force (N).
struct Forces(Vector6<f64>);

impl Forces {
    fn traction(&self, wheel: usize) -> f64 {
        self.0[2 * wheel] + self.0[2 * wheel + 1]
    }

    fn lateral(&self) -> f64 {
        self.0[4] + self.0[5]
    }

    /// The yaw moment of the forces along the treads, about the centre of mass.
    fn yaw_moment(&self, offsets: &[f64; 4]) -> f64 {
        -(0..4).map(|c| offsets[c] * self.0[c]).sum::<f64>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot(friction: f64, force_limit: f64) -> Dynamics {
        let robot = MujocoRobot {
            friction,
            force_limit,
            ..MujocoRobot::default()
        };
        Dynamics::new(&robot, 0.1, 0.1).unwrap()
    }

    fn drive(d: &Dynamics, right: f64, left: f64, periods: usize) -> (Pose, Motion) {
        let mut m = d.at_rest(Pose::default());
        let mut pose = Pose::default();
        for _ in 0..periods {
            pose = d.drive(&mut m, WheelCommand { right, left });
        }
        (pose, m)
    }

    #[test]
    fn at_rest_it_stays_at_its_pose() {
        let d = robot(1.0, 2.0);
        let start = Pose {
            x: 1.0,
            y: -2.0,
            theta: 0.7,
        };
        let mut m = d.at_rest(start);
        let pose = d.drive(&mut m, WheelCommand::STOP);
        assert!((pose.x - start.x).abs() < 1e-12 && (pose.y - start.y).abs() < 1e-12);
        assert_eq!(pose.theta, start.theta);
    }

    #[test]
    fn steady_commands_give_the_kinematic_speeds() {
        let d = robot(1.0, 2.0);
        let (_, m) = drive(&d, 0.2, 0.2, 20);
        assert!((m.forward - 0.2).abs() < 1e-6, "{m:?}");
        assert!(m.yaw_rate.abs() < 1e-9);
        // The paper's convention: a faster left wheel turns positive, (v_L - v_R) / 2L; the
        // tread's two rims scrub, so a little slower (the MuJoCo model: 2.8% in this turn).
        let (_, m) = drive(&d, 0.1, 0.2, 40);
        assert!((0.97 * 0.5..0.5).contains(&m.yaw_rate), "{m:?}");
        assert!((m.forward - 0.15).abs() < 1e-3, "{m:?}");
    }

    #[test]
    fn acceleration_is_limited_by_grip_and_by_the_motors() {
        // A 2 m/s step: the motors (2 N m at 5 cm, 80 N) could push the wheels and rotors
        // there within the period; the tyres give at most friction x load.
        let step = |friction, torque| drive(&robot(friction, torque), 2.0, 2.0, 1).1.forward;
        let (slippery, grippy) = (step(0.3, 2.0), step(2.0, 2.0));
        assert!(slippery < 0.3 * GRAVITY * 0.1 + 1e-9, "{slippery}");
        assert!(slippery < grippy, "{slippery} vs {grippy}");
        // With weak motors the grip is not reached.
        let weak = step(2.0, 0.05);
        assert!(weak < grippy, "{weak} vs {grippy}");
    }
}
