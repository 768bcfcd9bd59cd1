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
    #[serde(with = "crate::config::arrays")]
    pub value: [f64; N],
}

/// Which output of the injector a data fault acts on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultSignal {
    /// The wheel command the plant applies.
    Wheels,
    /// The pose the controller measures.
    Pose,
}

/// What a data fault does to the samples of its ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DataFaultKind {
    /// Not sent.
    Drop,
    /// Sent `delay_ticks` later, with its own tick: too late to use.
    Delay,
    /// The previous sample sent again unchanged (a stuck sender).
    Stuck,
    /// Every value NaN.
    Nan,
    /// Every value +infinity.
    Infinite,
    /// Every value 1e6, beyond any limit.
    OutOfRange,
}

/// A data fault over ticks `from_tick .. from_tick + ticks` (`[[disturbance.data_faults]]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataFault {
    pub signal: FaultSignal,
    pub kind: DataFaultKind,
    pub from_tick: u64,
    #[serde(default = "one_tick")]
    pub ticks: u64,
    /// For `delay` only: how many ticks late ([`DEFAULT_DELAY_TICKS`] if not given).
    pub delay_ticks: Option<u64>,
}

fn one_tick() -> u64 {
    1
}

/// Ticks a data fault may last.
pub const DATA_FAULT_TICKS: std::ops::RangeInclusive<u64> = 1..=1_000_000;
/// Ticks a delayed sample may be late.
pub const DELAY_TICKS: std::ops::RangeInclusive<u64> = 1..=1000;
pub const DEFAULT_DELAY_TICKS: u64 = 2;

impl FaultSignal {
    pub fn name(self) -> &'static str {
        match self {
            FaultSignal::Wheels => "wheels",
            FaultSignal::Pose => "pose",
        }
    }
}

impl DataFaultKind {
    pub fn name(self) -> &'static str {
        match self {
            DataFaultKind::Drop => "drop",
            DataFaultKind::Delay => "delay",
            DataFaultKind::Stuck => "stuck",
            DataFaultKind::Nan => "nan",
            DataFaultKind::Infinite => "infinite",
            DataFaultKind::OutOfRange => "out-of-range",
        }
    }
}

impl DataFault {
    /// How many ticks late a delayed sample is sent.
    pub fn delay(&self) -> u64 {
        self.delay_ticks.unwrap_or(DEFAULT_DELAY_TICKS)
    }

    fn covers(&self, signal: FaultSignal, tick: u64) -> bool {
        self.signal == signal && (self.from_tick..self.from_tick + self.ticks).contains(&tick)
    }
}

/// What the disturbance injector adds. Wheel terms act on `[right, left]` after the
/// mixing; pose terms act on the pose the controller measures, `[x, y, theta]`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DisturbanceConfig {
    pub seed: u64,
    /// Added to both wheels; the paper's robustness runs use 0.1 sin(2t).
    pub wheel_sine: Option<Sine>,
    pub wheel_noise_std: f64,
    #[serde(with = "crate::config::arrays")]
    pub wheel_bias: [f64; 2],
    pub wheel_step: Option<Step<2>>,
    #[serde(with = "crate::config::arrays")]
    pub pose_noise_std: [f64; 3],
    #[serde(with = "crate::config::arrays")]
    pub pose_bias: [f64; 3],
    pub pose_step: Option<Step<3>>,
    pub data_faults: Vec<DataFault>,
}

impl DisturbanceConfig {
    /// Checks the values (the key and the problem); data faults must start within the
    /// episode's `steps`.
    pub fn validate(&self, steps: u64) -> Result<(), (String, String)> {
        let fail = |key: &str, problem: String| Err((key.to_string(), problem));
        let all_finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if let Some(s) = &self.wheel_sine {
            if !all_finite(&[s.amplitude, s.angular_frequency, s.phase]) {
                return fail("wheel_sine", format!("values must be finite (got {s:?})"));
            }
        }
        if !(self.wheel_noise_std >= 0.0 && self.wheel_noise_std.is_finite()) {
            return fail(
                "wheel_noise_std",
                format!("must be non-negative (got {})", self.wheel_noise_std),
            );
        }
        if !self
            .pose_noise_std
            .iter()
            .all(|s| *s >= 0.0 && s.is_finite())
        {
            return fail(
                "pose_noise_std",
                format!(
                    "entries must be non-negative (got {:?})",
                    self.pose_noise_std
                ),
            );
        }
        if !all_finite(&self.wheel_bias) {
            return fail("wheel_bias", "entries must be finite".into());
        }
        if !all_finite(&self.pose_bias) {
            return fail("pose_bias", "entries must be finite".into());
        }
        if self.wheel_step.is_some_and(|s| !all_finite(&s.value)) {
            return fail("wheel_step", "values must be finite".into());
        }
        if self.pose_step.is_some_and(|s| !all_finite(&s.value)) {
            return fail("pose_step", "values must be finite".into());
        }
        self.validate_data_faults(steps)
    }

    /// Each data fault within the episode and its limits, and no two overlapping on a signal.
    fn validate_data_faults(&self, steps: u64) -> Result<(), (String, String)> {
        let fail = |key: &str, problem: String| Err((key.to_string(), problem));
        for (i, f) in self.data_faults.iter().enumerate() {
            let key = |field: &str| format!("data_faults[{i}].{field}");
            if f.from_tick >= steps {
                return fail(
                    &key("from_tick"),
                    format!(
                        "must be a tick of the episode, 0 to {} (got {})",
                        steps - 1,
                        f.from_tick
                    ),
                );
            }
            if !DATA_FAULT_TICKS.contains(&f.ticks) {
                return fail(
                    &key("ticks"),
                    format!(
                        "must be a whole number from 1 to {} (got {})",
                        DATA_FAULT_TICKS.end(),
                        f.ticks
                    ),
                );
            }
            match (f.kind, f.delay_ticks) {
                (DataFaultKind::Delay, Some(d)) if !DELAY_TICKS.contains(&d) => {
                    return fail(
                        &key("delay_ticks"),
                        format!(
                            "must be a whole number from 1 to {} (got {d})",
                            DELAY_TICKS.end()
                        ),
                    )
                }
                (DataFaultKind::Delay, _) | (_, None) => {}
                (kind, Some(_)) => {
                    return fail(
                        &key("delay_ticks"),
                        format!("only a delay fault takes it, not a {} fault", kind.name()),
                    )
                }
            }
        }
        // A fault's span: its ticks, and for a delay the ticks until the last sample is out.
        let span = |f: &DataFault| {
            let extra = if f.kind == DataFaultKind::Delay {
                f.delay()
            } else {
                0
            };
            f.from_tick..f.from_tick + f.ticks + extra
        };
        for (i, a) in self.data_faults.iter().enumerate() {
            for (j, b) in self.data_faults.iter().enumerate().skip(i + 1) {
                let (x, y) = (span(a), span(b));
                if a.signal == b.signal && x.start < y.end && y.start < x.end {
                    return fail(
                        &format!("data_faults[{j}]"),
                        format!(
                            "overlaps data_faults[{i}] on {}: ticks {x:?} and {y:?} (a delay spans until its samples are out)",
                            a.signal.name()
                        ),
                    );
                }
            }
        }
        Ok(())
    }
}

/// The injector's state: one random stream for the wheels and one for the pose, so the
/// draws do not depend on how the two paths interleave; and what the data faults hold back.
#[derive(Debug, Clone)]
pub struct Disturbance {
    config: DisturbanceConfig,
    period: f64,
    wheel_rng: ChaCha8Rng,
    pose_rng: ChaCha8Rng,
    wheels: FaultState<WheelCommand>,
    poses: FaultState<Pose>,
}

/// One output's data-fault state: the last sample sent, the delayed ones, and the samples
/// to send at the current tick.
#[derive(Debug, Clone, Default)]
struct FaultState<T> {
    last: Option<(u64, T)>,
    delayed: Vec<(u64, u64, T)>,
    out: Vec<(u64, T)>,
}

/// A sample's values all set to one number.
trait Fill: Copy {
    fn filled(v: f64) -> Self;
}

impl Fill for WheelCommand {
    fn filled(v: f64) -> Self {
        WheelCommand { right: v, left: v }
    }
}

impl Fill for Pose {
    fn filled(v: f64) -> Self {
        Pose {
            x: v,
            y: v,
            theta: v,
        }
    }
}

impl<T: Fill> FaultState<T> {
    /// The samples to send at `tick` for `value` under `fault`: this tick's, if any, then
    /// delayed ones now due (so they always arrive after a later tick's).
    fn emit(&mut self, tick: u64, value: T, fault: Option<&DataFault>) -> &[(u64, T)] {
        let now = match fault.map(|f| f.kind) {
            None => Some((tick, value)),
            Some(DataFaultKind::Drop) => None,
            Some(DataFaultKind::Delay) => {
                let delay = fault.map_or(0, DataFault::delay);
                self.delayed.push((tick + delay, tick, value));
                None
            }
            Some(DataFaultKind::Stuck) => self.last,
            Some(DataFaultKind::Nan) => Some((tick, T::filled(f64::NAN))),
            Some(DataFaultKind::Infinite) => Some((tick, T::filled(f64::INFINITY))),
            Some(DataFaultKind::OutOfRange) => Some((tick, T::filled(1e6))),
        };
        self.out.clear();
        if let Some(sample) = now {
            self.last = Some(sample);
            self.out.push(sample);
        }
        let due = self.delayed.iter().filter(|(at, _, _)| *at <= tick);
        self.out.extend(due.map(|&(_, k, v)| (k, v)));
        self.delayed.retain(|(at, _, _)| *at > tick);
        &self.out
    }
}

fn stream(seed: u64, id: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(id);
    rng
}

impl Disturbance {
    pub fn new(config: DisturbanceConfig, period: f64) -> Self {
        Disturbance {
            wheel_rng: stream(config.seed, 1),
            pose_rng: stream(config.seed, 2),
            config,
            period,
            wheels: FaultState::default(),
            poses: FaultState::default(),
        }
    }

    fn fault(&self, signal: FaultSignal, tick: u64) -> Option<DataFault> {
        self.config
            .data_faults
            .iter()
            .find(|f| f.covers(signal, tick))
            .copied()
    }

    /// The wheel samples, `(tick, command)`, to send for the controller's command of `tick`.
    pub fn command_samples(&mut self, tick: u64, command: WheelCommand) -> &[(u64, WheelCommand)] {
        let disturbed = self.disturb_command(tick, command);
        let fault = self.fault(FaultSignal::Wheels, tick);
        self.wheels.emit(tick, disturbed, fault.as_ref())
    }

    /// The measured-pose samples, `(tick, pose)`, to send for the true pose of `tick`.
    pub fn pose_samples(&mut self, tick: u64, pose: Pose) -> &[(u64, Pose)] {
        let measured = self.measure(tick, pose);
        let fault = self.fault(FaultSignal::Pose, tick);
        self.poses.emit(tick, measured, fault.as_ref())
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
        let mut d = Disturbance::new(config.clone(), 0.1);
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
        let mut a = Disturbance::new(config.clone(), 0.1);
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

    #[test]
    fn data_faults_drop_delay_repeat_and_corrupt_their_ticks() {
        let fault = |kind| DisturbanceConfig {
            data_faults: vec![DataFault {
                signal: FaultSignal::Wheels,
                kind,
                from_tick: 2,
                ticks: 1,
                delay_ticks: None,
            }],
            ..Default::default()
        };
        let run = |kind| {
            let mut d = Disturbance::new(fault(kind), 0.1);
            (0..5)
                .map(|k| {
                    let c = WheelCommand {
                        right: k as f64,
                        left: 0.0,
                    };
                    let out: Vec<(u64, f64)> = d
                        .command_samples(k, c)
                        .iter()
                        .map(|&(t, w)| (t, w.right))
                        .collect();
                    out
                })
                .collect::<Vec<_>>()
        };
        let plain = |k: u64| vec![(k, k as f64)];
        let drop = run(DataFaultKind::Drop);
        assert_eq!(drop, vec![plain(0), plain(1), vec![], plain(3), plain(4)]);
        let delay = run(DataFaultKind::Delay);
        assert_eq!(delay[2], vec![]);
        assert_eq!(delay[4], vec![(4, 4.0), (2, 2.0)]);
        let stuck = run(DataFaultKind::Stuck);
        assert_eq!(stuck[2], vec![(1, 1.0)]);
        assert!(run(DataFaultKind::Nan)[2][0].1.is_nan());
        assert_eq!(run(DataFaultKind::Infinite)[2], vec![(2, f64::INFINITY)]);
        assert_eq!(run(DataFaultKind::OutOfRange)[2], vec![(2, 1e6)]);
        assert_eq!(run(DataFaultKind::Nan)[3], plain(3));
    }
}
