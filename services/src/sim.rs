//! The in-process simulator: the same step functions the service processes run,
//! composed in one loop.

use crate::controller::{tracking_error, Controller, ControllerOutput};
use crate::disturbance::Disturbance;
use crate::metrics::{EpisodeMetrics, MetricsAccumulator};
use crate::scenario::Scenario;
use crate::trajectory::Reference;
use it2track_types::{Pose, ReferenceSample, TrackingError, WheelCommand};
use serde::{Deserialize, Serialize};

/// Everything that happened at one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TickRecord {
    pub tick: u64,
    pub reference: ReferenceSample,
    /// True pose at the tick.
    pub pose: Pose,
    /// Pose the controller saw.
    pub measured: Pose,
    /// Tracking error of the true pose, robot frame.
    pub error: TrackingError,
    /// What the controller computed from the measured pose.
    pub controller: ControllerOutput,
    /// Command after the disturbance, as the plant received it.
    pub applied: WheelCommand,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    pub metrics: EpisodeMetrics,
    /// The episode stopped because, at the start of a tick, the robot was beyond the
    /// divergence limit or its state was not finite.
    pub diverged: bool,
    pub final_pose: Pose,
}

/// The loop's per-tick state machine, shared by the simulator and the replay check.
pub struct Episode {
    reference: Reference,
    controller: Controller,
    disturbance: Disturbance,
    metrics: MetricsAccumulator,
    pose: Pose,
    tick: u64,
    diverged: bool,
    scenario: Scenario,
}

impl Episode {
    pub fn new(scenario: &Scenario) -> Result<Self, String> {
        Ok(Episode {
            reference: scenario.reference(),
            controller: scenario.controller()?,
            disturbance: Disturbance::new(scenario.disturbance, scenario.period),
            metrics: MetricsAccumulator::default(),
            pose: scenario.initial_pose,
            tick: 0,
            diverged: false,
            scenario: scenario.clone(),
        })
    }

    /// Runs one tick; `None` once the episode is over.
    pub fn step(&mut self) -> Option<TickRecord> {
        if self.diverged || self.tick >= self.scenario.steps {
            return None;
        }
        let tick = self.tick;
        let reference = self.reference.sample(tick as usize);
        if self.scenario.is_divergent(&reference.pose, &self.pose) {
            self.diverged = true;
            return None;
        }
        let measured = self.disturbance.measure(tick, self.pose);
        let controller = self.controller.step(&reference, &measured);
        let applied = self.disturbance.disturb_command(tick, controller.command);
        let pose = self.pose;
        let error = tracking_error(&reference.pose, &pose);
        self.metrics
            .record(&error, &reference.pose, &pose, &controller.command);
        self.pose = self
            .scenario
            .plant
            .step(pose, applied, self.scenario.period);
        self.tick += 1;
        Some(TickRecord {
            tick,
            reference,
            pose,
            measured,
            error,
            controller,
            applied,
        })
    }

    pub fn result(&self) -> EpisodeResult {
        EpisodeResult {
            metrics: self.metrics.finish(),
            diverged: self.diverged,
            final_pose: self.pose,
        }
    }
}

/// Runs a whole episode, handing each tick to `on_tick`.
pub fn simulate(
    scenario: &Scenario,
    mut on_tick: impl FnMut(&TickRecord),
) -> Result<EpisodeResult, String> {
    let mut episode = Episode::new(scenario)?;
    while let Some(record) = episode.step() {
        on_tick(&record);
    }
    Ok(episode.result())
}
