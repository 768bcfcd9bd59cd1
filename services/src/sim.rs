//! The in-process simulator: the same step functions the service processes run,
//! composed in one loop.

use crate::config::scenario::Scenario;
use crate::controller::{tracking_error, Controller};
use crate::disturbance::Disturbance;
use crate::ipc::{Admit, Sequence};
use crate::metrics::{EpisodeMetrics, MetricsAccumulator};
use crate::plant::Watchdog;
use crate::record::TickRecord;
use crate::trajectory::Reference;
use it2track_types::Pose;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    pub metrics: EpisodeMetrics,
    /// The episode stopped because, at the start of a tick, the robot was beyond the
    /// divergence limit or its state was not finite.
    pub diverged: bool,
    pub final_pose: Pose,
    /// Ticks not recorded because a sample was missing or refused.
    #[serde(default)]
    pub lost_ticks: u64,
}

/// One tick of an episode: recorded, or lost to a missing or refused sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TickOutcome {
    Recorded(TickRecord),
    Lost(u64),
}

/// A receiver's view of a stream, as in the service processes: the sample of the current
/// tick, if it arrived in order and within the limits.
struct Receiver {
    sequence: Sequence,
}

impl Receiver {
    fn new() -> Self {
        let mut sequence = Sequence::default();
        sequence
            .reset("sim", 0)
            .expect("a fresh sequence takes any episode");
        Receiver { sequence }
    }

    fn take<T: Copy>(
        &mut self,
        tick: u64,
        samples: &[(u64, T)],
        ok: impl Fn(&T) -> bool,
    ) -> Option<T> {
        let mut fresh = None;
        for &(stamp, value) in samples {
            let admit = self.sequence.admit("sim", "", 0, stamp);
            if matches!(admit, Ok(Admit::Current { .. })) && stamp == tick && ok(&value) {
                fresh = Some(value);
            }
        }
        fresh
    }
}

/// The loop's per-tick state machine.
pub struct Episode {
    reference: Reference,
    controller: Controller,
    disturbance: Disturbance,
    metrics: MetricsAccumulator,
    pose: Pose,
    tick: u64,
    diverged: bool,
    lost_ticks: u64,
    measured_in: Receiver,
    wheels_in: Receiver,
    watchdog: Watchdog,
    scenario: Scenario,
}

impl Episode {
    pub fn new(scenario: &Scenario) -> Result<Self, String> {
        Ok(Episode {
            reference: scenario.reference(),
            controller: scenario.controller()?,
            disturbance: Disturbance::new(scenario.disturbance.clone(), scenario.period),
            metrics: MetricsAccumulator::default(),
            pose: scenario.initial_pose,
            tick: 0,
            diverged: false,
            lost_ticks: 0,
            measured_in: Receiver::new(),
            wheels_in: Receiver::new(),
            watchdog: Watchdog::default(),
            scenario: scenario.clone(),
        })
    }

    /// Runs one tick; `None` once the episode is over.
    pub fn step(&mut self) -> Option<TickOutcome> {
        if self.diverged || self.tick >= self.scenario.steps {
            return None;
        }
        let tick = self.tick;
        let reference = self.reference.sample(tick as usize);
        if self.scenario.is_divergent(&reference.pose, &self.pose) {
            self.diverged = true;
            return None;
        }
        let limits = self.scenario.limits;
        let samples = self.disturbance.pose_samples(tick, self.pose);
        let measured = self.measured_in.take(tick, samples, |p| limits.pose_ok(p));
        let mut controller = None;
        let mut applied = None;
        if let Some(m) = measured {
            let out = self.controller.step(&reference, &m);
            // The injector refuses a command beyond the limits, as the plant would.
            if limits.wheels_ok(&out.command) {
                let samples = self.disturbance.command_samples(tick, out.command);
                applied = self.wheels_in.take(tick, samples, |w| limits.wheels_ok(w));
                controller = Some(out);
            }
        }
        let pose = self.pose;
        let command = self
            .watchdog
            .command(applied, self.scenario.plant.watchdog_ticks);
        self.pose = self
            .scenario
            .plant
            .step(pose, command, self.scenario.period);
        self.tick += 1;
        let (Some(measured), Some(controller), Some(applied)) = (measured, controller, applied)
        else {
            self.lost_ticks += 1;
            return Some(TickOutcome::Lost(tick));
        };
        let error = tracking_error(&reference.pose, &pose);
        self.metrics
            .record(&error, &reference.pose, &pose, &controller.command);
        Some(TickOutcome::Recorded(TickRecord {
            tick,
            reference,
            pose,
            measured,
            error,
            controller,
            applied,
        }))
    }

    pub fn result(&self) -> EpisodeResult {
        EpisodeResult {
            metrics: self.metrics.finish(),
            diverged: self.diverged,
            final_pose: self.pose,
            lost_ticks: self.lost_ticks,
        }
    }
}

/// Runs a whole episode, handing each tick to `on_tick`.
pub fn simulate(
    scenario: &Scenario,
    mut on_tick: impl FnMut(&TickRecord),
) -> Result<EpisodeResult, String> {
    let mut episode = Episode::new(scenario)?;
    while let Some(outcome) = episode.step() {
        if let TickOutcome::Recorded(record) = outcome {
            on_tick(&record);
        }
    }
    Ok(episode.result())
}
