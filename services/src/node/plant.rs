//! The plant: it applies the command of tick k-1 when tick k comes (holding the last good one
//! for `plant.watchdog_ticks` periods when none came, then stopping), and publishes its pose.
//! What the command drives is its [`Body`]: the kinematic model, or a robot's driver.

use super::inbox::{EpisodeInput, Inbox};
use super::plan::Plan;
use super::{unexpected, Counts, Io, Node, NodeError, Outbox, Wake};
use crate::config::scenario::Scenario;
use crate::model::plant::{PlantState, Watchdog};
use it2track_types::graph::{Sample, Service, Topic};
use it2track_types::messages::{EpisodeReset, PoseMsg, Tick, TickKind, WheelMsg};
use it2track_types::{Pose, WheelCommand};
use std::sync::Arc;

/// What the plant's commands move, and where its pose comes from.
pub trait Body {
    /// Starts an episode of `scenario`.
    fn reset(&mut self, scenario: &Scenario) -> Result<(), NodeError>;

    /// The pose at this tick, once `command` (the watchdog's pick for the period that ends
    /// now; none at tick 0) has been applied. `last` is the episode's final tick, after which
    /// nothing commands the body.
    fn advance(
        &mut self,
        scenario: &Scenario,
        command: Option<WheelCommand>,
        last: bool,
    ) -> Result<Pose, NodeError>;
}

/// The scenario's plant model ([`crate::model::plant`], kinematic or dynamic), from its
/// initial pose.
#[derive(Debug, Clone, Copy, Default)]
pub struct Simulated {
    plant: Option<PlantState>,
}

impl Body for Simulated {
    fn reset(&mut self, scenario: &Scenario) -> Result<(), NodeError> {
        let plant = scenario
            .plant
            .start(scenario.initial_pose, scenario.period)
            .map_err(NodeError::Plan)?;
        self.plant = Some(plant);
        Ok(())
    }

    #[inline(always)]
    fn advance(
        &mut self,
        scenario: &Scenario,
        command: Option<WheelCommand>,
        _last: bool,
    ) -> Result<Pose, NodeError> {
        let plant = self
            .plant
            .as_mut()
            .ok_or_else(|| NodeError::Protocol("plant: tick before reset".into()))?;
        if let Some(command) = command {
            plant.step(&scenario.plant, command, scenario.period);
        }
        Ok(plant.pose())
    }
}

/// The plant's state within one episode.
struct PlantEpisode {
    scenario: Scenario,
    watchdog: Watchdog,
}

pub struct PlantNode<B: Body = Simulated> {
    plan: Arc<Plan>,
    state: Option<PlantEpisode>,
    wheels: Inbox<WheelMsg>,
    body: B,
}

impl PlantNode {
    /// The simulated plant.
    pub fn new(plan: Arc<Plan>) -> Self {
        PlantNode::with_body(plan, Simulated::default())
    }
}

impl<B: Body> PlantNode<B> {
    pub fn with_body(plan: Arc<Plan>, body: B) -> Self {
        PlantNode {
            plan,
            state: None,
            wheels: Inbox::new(Service::Plant, Topic::Wheels),
            body,
        }
    }
}

impl<B: Body> Node for PlantNode<B> {
    const SERVICE: Service = Service::Plant;

    fn reset(&mut self, reset: &EpisodeReset) -> Result<(), NodeError> {
        let scenario = self.plan.scenario(reset)?;
        self.body.reset(&scenario)?;
        self.state = Some(PlantEpisode {
            scenario,
            watchdog: Watchdog::default(),
        });
        Ok(())
    }

    fn inboxes(&mut self) -> Vec<&mut dyn EpisodeInput> {
        vec![&mut self.wheels]
    }

    fn tick<O: Outbox>(&mut self, tick: &Tick, io: &mut Io<O>) -> Result<(), NodeError> {
        let PlantEpisode { scenario, watchdog } = self
            .state
            .as_mut()
            .ok_or_else(|| NodeError::Protocol("plant: tick before reset".into()))?;
        // The command of tick k arrives before tick k+1: apply it first.
        let mut command = None;
        if tick.tick > 0 {
            let mut fresh = None;
            for &w in self.wheels.take() {
                if w.tick + 1 == tick.tick && scenario.limits.wheels_ok(&w.command) {
                    fresh = Some(w.command);
                } else {
                    io.counts.rejected += 1;
                }
            }
            command = Some(watchdog.command(fresh, scenario.plant.watchdog_ticks));
        }
        let last = tick.kind == TickKind::Final as u32;
        let pose = self.body.advance(scenario, command, last)?;
        io.out.send(Sample::Pose(PoseMsg {
            episode: tick.episode,
            tick: tick.tick,
            pose,
        }))
    }

    #[inline(always)]
    fn receive(&mut self, sample: &Sample, counts: &mut Counts) -> Result<(), NodeError> {
        match sample {
            Sample::Wheels(w) => self.wheels.push(*w, counts),
            other => Err(unexpected(Self::SERVICE, other)),
        }
    }

    fn wake<O: Outbox>(&mut self, _io: &mut Io<O>) -> Result<Wake, NodeError> {
        Ok(Wake::Done)
    }
}
