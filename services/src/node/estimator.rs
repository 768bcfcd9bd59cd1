//! The estimator: each measured pose, filtered with the commanded wheels, becomes the pose the
//! controller uses. In an episode whose scenario has no `[estimator]` it publishes nothing.

use super::inbox::{EpisodeInput, Inbox};
use super::plan::Plan;
use super::{unexpected, Counts, Io, Node, NodeError, Outbox, Wake};
use crate::model::estimator::PoseFilter;
use crate::model::limits::Limits;
use it2track_types::graph::{Sample, Service, Topic};
use it2track_types::messages::{ControlMsg, EpisodeReset, PoseMsg};
use it2track_types::WheelCommand;
use std::sync::Arc;

/// The estimator's state within one episode.
struct EstimatorEpisode {
    filter: PoseFilter,
    limits: Limits,
    /// The latest valid command: what the robot has been driving since.
    command: Option<WheelCommand>,
    /// The tick of the latest estimate.
    estimated_through: Option<u64>,
}

pub struct EstimatorNode {
    plan: Arc<Plan>,
    state: Option<EstimatorEpisode>,
    commands: Inbox<ControlMsg>,
    poses: Inbox<PoseMsg>,
}

impl EstimatorNode {
    pub fn new(plan: Arc<Plan>) -> Self {
        EstimatorNode {
            plan,
            state: None,
            commands: Inbox::new(Self::SERVICE, Topic::Control),
            poses: Inbox::new(Self::SERVICE, Topic::MeasuredPose),
        }
    }
}

impl Node for EstimatorNode {
    const SERVICE: Service = Service::Estimator;

    fn reset(&mut self, reset: &EpisodeReset) -> Result<(), NodeError> {
        let scenario = self.plan.scenario(reset)?;
        self.state = scenario.estimator.map(|config| EstimatorEpisode {
            filter: PoseFilter::new(&config, &scenario.plant, scenario.period),
            limits: scenario.limits,
            command: None,
            estimated_through: None,
        });
        Ok(())
    }

    fn inboxes(&mut self) -> Vec<&mut dyn EpisodeInput> {
        vec![&mut self.commands, &mut self.poses]
    }

    #[inline(always)]
    fn receive(&mut self, sample: &Sample, counts: &mut Counts) -> Result<(), NodeError> {
        match sample {
            Sample::Control(c) => self.commands.push(*c, counts),
            Sample::MeasuredPose(p) => self.poses.push(*p, counts),
            other => Err(unexpected(Self::SERVICE, other)),
        }
    }

    fn wake<O: Outbox>(&mut self, io: &mut Io<O>) -> Result<Wake, NodeError> {
        let commands = self.commands.take();
        let poses = self.poses.take();
        let Some(episode) = self.state.as_mut() else {
            return Ok(Wake::Done);
        };
        for c in commands {
            if episode.limits.wheels_ok(&c.command) {
                episode.command = Some(c.command);
            } else {
                io.counts.rejected += 1;
            }
        }
        for p in poses {
            // Ticks without a measurement are predicted through.
            if let Some(last) = episode.estimated_through {
                for _ in last + 1..p.tick {
                    episode.filter.step(episode.command, None);
                }
            }
            let measured = episode.limits.pose_ok(&p.pose).then_some(p.pose);
            if measured.is_none() {
                io.counts.rejected += 1;
            }
            if let Some(pose) = episode.filter.step(episode.command, measured) {
                episode.estimated_through = Some(p.tick);
                io.out.send(Sample::PoseEstimate(PoseMsg { pose, ..*p }))?;
            }
        }
        Ok(Wake::Done)
    }
}
