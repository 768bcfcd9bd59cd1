//! The simulated plant: it applies the command of tick k-1 when tick k comes (holding the last
//! good one for `plant.watchdog_ticks` periods when none came, then stopping), and publishes its
//! pose.

use super::inbox::Inbox;
use super::plan::Plan;
use super::{unexpected, Counts, Io, Node, NodeError, Outbox, Wake};
use crate::config::scenario::Scenario;
use crate::model::plant::{PlantState, Watchdog};
use it2track_types::graph::{Sample, Service, Topic};
use it2track_types::messages::{EpisodeReset, PoseMsg, Tick, WheelMsg};
use std::sync::Arc;

pub struct PlantNode {
    plan: Arc<Plan>,
    state: Option<(Scenario, PlantState, Watchdog)>,
    wheels: Inbox<WheelMsg>,
}

impl PlantNode {
    pub fn new(plan: Arc<Plan>) -> Self {
        PlantNode {
            plan,
            state: None,
            wheels: Inbox::new(Self::SERVICE, Topic::Wheels),
        }
    }
}

impl Node for PlantNode {
    const SERVICE: Service = Service::Plant;

    fn reset(
        &mut self,
        reset: &EpisodeReset,
        from: u64,
        early: &mut Vec<Sample>,
    ) -> Result<(), NodeError> {
        let scenario = self.plan.scenario(reset)?;
        let plant = scenario
            .plant
            .start(scenario.initial_pose, scenario.period)
            .map_err(NodeError::Plan)?;
        self.state = Some((scenario, plant, Watchdog::default()));
        self.wheels
            .reset(reset.episode, from, Sample::Wheels, early)
    }

    fn tick<O: Outbox>(&mut self, tick: &Tick, io: &mut Io<O>) -> Result<(), NodeError> {
        let (scenario, plant, watchdog) = self
            .state
            .as_mut()
            .ok_or_else(|| NodeError::Protocol("plant: tick before reset".into()))?;
        // The command of tick k arrives before tick k+1: integrate it first.
        if tick.tick > 0 {
            let mut fresh = None;
            for &w in self.wheels.take() {
                if w.tick + 1 == tick.tick && scenario.limits.wheels_ok(&w.command) {
                    fresh = Some(w.command);
                } else {
                    io.counts.rejected += 1;
                }
            }
            let command = watchdog.command(fresh, scenario.plant.watchdog_ticks);
            plant.step(&scenario.plant, command, scenario.period);
        }
        io.out.send(Sample::Pose(PoseMsg {
            episode: tick.episode,
            tick: tick.tick,
            pose: plant.pose(),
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
