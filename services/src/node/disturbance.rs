//! The disturbance injector: it turns the true pose into the measured one and the controller's
//! command into the applied one, with noise, biases, steps and data faults.

use super::inbox::{EpisodeInput, Inbox};
use super::plan::Plan;
use super::{unexpected, Counts, Io, Node, NodeError, Outbox, Wake};
use crate::model::disturbance::Disturbance;
use crate::model::limits::Limits;
use it2track_types::graph::{Sample, Service, Topic};
use it2track_types::messages::{ControlMsg, EpisodeReset, PoseMsg, WheelMsg};
use std::sync::Arc;

/// The injector's state within one episode.
struct DisturbanceEpisode {
    injector: Disturbance,
    limits: Limits,
}

pub struct DisturbanceNode {
    plan: Arc<Plan>,
    state: Option<DisturbanceEpisode>,
    poses: Inbox<PoseMsg>,
    commands: Inbox<ControlMsg>,
}

impl DisturbanceNode {
    pub fn new(plan: Arc<Plan>) -> Self {
        DisturbanceNode {
            plan,
            state: None,
            poses: Inbox::new(Self::SERVICE, Topic::Pose),
            commands: Inbox::new(Self::SERVICE, Topic::Control),
        }
    }
}

impl Node for DisturbanceNode {
    const SERVICE: Service = Service::Disturbance;

    fn reset(&mut self, reset: &EpisodeReset) -> Result<(), NodeError> {
        let scenario = self.plan.scenario(reset)?;
        self.state = Some(DisturbanceEpisode {
            injector: Disturbance::new(scenario.disturbance, scenario.period),
            limits: scenario.limits,
        });
        Ok(())
    }

    fn inboxes(&mut self) -> Vec<&mut dyn EpisodeInput> {
        vec![&mut self.poses, &mut self.commands]
    }

    #[inline(always)]
    fn receive(&mut self, sample: &Sample, counts: &mut Counts) -> Result<(), NodeError> {
        match sample {
            Sample::Pose(p) => self.poses.push(*p, counts),
            Sample::Control(c) => self.commands.push(*c, counts),
            other => Err(unexpected(Self::SERVICE, other)),
        }
    }

    fn wake<O: Outbox>(&mut self, io: &mut Io<O>) -> Result<Wake, NodeError> {
        let Some(DisturbanceEpisode { injector, limits }) = self.state.as_mut() else {
            return Ok(Wake::Done);
        };
        for &p in self.poses.take() {
            if !limits.pose_ok(&p.pose) {
                io.counts.rejected += 1;
                continue;
            }
            for &(tick, pose) in injector.pose_samples(p.tick, p.pose) {
                io.out
                    .send(Sample::MeasuredPose(PoseMsg { tick, pose, ..p }))?;
            }
        }
        for &c in self.commands.take() {
            if !limits.wheels_ok(&c.command) {
                io.counts.rejected += 1;
                continue;
            }
            for &(tick, command) in injector.command_samples(c.tick, c.command) {
                io.out.send(Sample::Wheels(WheelMsg {
                    episode: c.episode,
                    tick,
                    command,
                }))?;
            }
        }
        Ok(Wake::Done)
    }
}
