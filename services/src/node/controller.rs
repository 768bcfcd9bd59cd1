//! The controller: the IT2 PID (or Kanayama's) on each tick's reference and measured pose, or
//! the estimator's pose when the scenario has an `[estimator]`.

use super::inbox::{EpisodeInput, Inbox};
use super::plan::Plan;
use super::{unexpected, Counts, Io, Node, NodeError, Outbox, Wake};
use crate::model::controller::Controller;
use crate::model::limits::Limits;
use it2track_types::graph::{Sample, Service, Topic};
use it2track_types::messages::{ControlMsg, EpisodeReset, PoseMsg, ReferenceMsg};
use std::collections::VecDeque;
use std::sync::Arc;

/// The controller's inputs of one episode: references and valid poses (measured or estimated),
/// each in the order of their ticks (their inboxes admit them so).
#[derive(Default)]
struct ControllerInputs {
    references: VecDeque<ReferenceMsg>,
    poses: VecDeque<PoseMsg>,
    /// The latest tick of any pose admitted, valid or not.
    poses_through: Option<u64>,
    /// The latest tick of any reference admitted.
    references_through: Option<u64>,
}

impl ControllerInputs {
    /// Whether the latest measured pose's reference is due but not here: the previous tick's
    /// came (or none has yet). A reference stream that stopped earlier is not waited for.
    fn reference_is_late(&self) -> bool {
        match (self.poses_through, self.references_through) {
            (Some(pose), Some(reference)) => pose == reference + 1,
            (Some(_), None) => true,
            (None, _) => false,
        }
    }

    /// The next tick with both inputs, in order; a reference whose measured pose was
    /// skipped or refused is dropped (that tick is lost), and so is a pose whose reference
    /// was (a later reference came first).
    fn next(&mut self) -> Option<(ReferenceMsg, PoseMsg)> {
        while let Some(tick) = self.references.front().map(|r| r.tick) {
            while self.poses.front().is_some_and(|p| p.tick < tick) {
                self.poses.pop_front();
            }
            if self.poses.front().is_some_and(|p| p.tick == tick) {
                return self.references.pop_front().zip(self.poses.pop_front());
            }
            if self.poses_through.is_some_and(|t| t >= tick) {
                self.references.pop_front();
                continue;
            }
            break;
        }
        None
    }
}

/// The controller's state within one episode.
struct ControllerEpisode {
    controller: Controller,
    limits: Limits,
    /// Whether it steps on the estimator's pose rather than the measured one.
    estimated: bool,
}

/// The measured pose wakes the controller: the reference of the same tick went out at the
/// tick itself, so it is normally here already; if not, the controller asks to be woken by
/// it too. With an estimator, its pose of the tick wakes the controller as well.
pub struct ControllerNode {
    plan: Arc<Plan>,
    state: Option<ControllerEpisode>,
    references: Inbox<ReferenceMsg>,
    poses: Inbox<PoseMsg>,
    estimates: Inbox<PoseMsg>,
    inputs: ControllerInputs,
}

impl ControllerNode {
    pub fn new(plan: Arc<Plan>) -> Self {
        ControllerNode {
            plan,
            state: None,
            references: Inbox::new(Self::SERVICE, Topic::Reference),
            poses: Inbox::new(Self::SERVICE, Topic::MeasuredPose),
            estimates: Inbox::new(Self::SERVICE, Topic::PoseEstimate),
            inputs: ControllerInputs::default(),
        }
    }
}

impl Node for ControllerNode {
    const SERVICE: Service = Service::Controller;

    fn reset(&mut self, reset: &EpisodeReset) -> Result<(), NodeError> {
        let scenario = self.plan.scenario(reset)?;
        self.state = Some(ControllerEpisode {
            controller: scenario.controller().map_err(|e| NodeError::Plan(e.0))?,
            limits: scenario.limits,
            estimated: scenario.estimator.is_some(),
        });
        self.inputs = ControllerInputs::default();
        Ok(())
    }

    fn inboxes(&mut self) -> Vec<&mut dyn EpisodeInput> {
        vec![&mut self.references, &mut self.poses, &mut self.estimates]
    }

    #[inline(always)]
    fn receive(&mut self, sample: &Sample, counts: &mut Counts) -> Result<(), NodeError> {
        let inputs = &mut self.inputs;
        match *sample {
            Sample::Reference(r) => {
                if let Some(r) = self.references.admit(r, counts)? {
                    inputs.references_through = Some(r.tick);
                    inputs.references.push_back(r);
                }
            }
            Sample::MeasuredPose(p) | Sample::PoseEstimate(p) => {
                let estimate = matches!(sample, Sample::PoseEstimate(_));
                let inbox = if estimate {
                    &mut self.estimates
                } else {
                    &mut self.poses
                };
                // The stream the episode does not step on is kept in order, uncounted.
                let used = self.state.as_ref().is_none_or(|e| e.estimated == estimate);
                let mut unused = Counts::default();
                let admitted = inbox.admit(p, if used { counts } else { &mut unused })?;
                let Some(p) = admitted.filter(|_| used) else {
                    return Ok(());
                };
                inputs.poses_through = Some(p.tick);
                match &self.state {
                    Some(e) if e.limits.pose_ok(&p.pose) => inputs.poses.push_back(p),
                    _ => counts.rejected += 1,
                }
            }
            ref other => return Err(unexpected(Self::SERVICE, other)),
        }
        Ok(())
    }

    fn wake<O: Outbox>(&mut self, io: &mut Io<O>) -> Result<Wake, NodeError> {
        let Some(ControllerEpisode { controller, .. }) = self.state.as_mut() else {
            return Ok(Wake::Done);
        };
        let inputs = &mut self.inputs;
        // Step every tick for which both inputs are here, in order.
        while let Some((reference, pose)) = inputs.next() {
            let o = controller.step(&reference.reference, &pose.pose);
            io.out.send(Sample::Control(ControlMsg {
                episode: reference.episode,
                tick: reference.tick,
                command: o.command,
                error: o.error,
                signals: o.signals,
            }))?;
        }
        Ok(if inputs.reference_is_late() {
            Wake::WaitFor(Topic::Reference)
        } else {
            Wake::Done
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reference(tick: u64) -> ReferenceMsg {
        ReferenceMsg {
            tick,
            ..ReferenceMsg::default()
        }
    }

    fn pose(tick: u64) -> PoseMsg {
        PoseMsg {
            tick,
            ..PoseMsg::default()
        }
    }

    #[test]
    fn a_measured_pose_waits_for_its_reference_and_then_pairs_with_it() {
        let mut inputs = ControllerInputs::default();
        assert!(!inputs.reference_is_late());
        inputs.poses_through = Some(0);
        inputs.poses.push_back(pose(0));
        assert!(inputs.reference_is_late());
        assert!(inputs.next().is_none());
        inputs.references_through = Some(0);
        inputs.references.push_back(reference(0));
        assert!(!inputs.reference_is_late());
        let (r, p) = inputs.next().unwrap();
        assert_eq!((r.tick, p.tick), (0, 0));
        // A reference whose measured pose was skipped is dropped once a later pose is in.
        inputs.references.push_back(reference(1));
        inputs.references.push_back(reference(2));
        inputs.references_through = Some(2);
        inputs.poses_through = Some(2);
        inputs.poses.push_back(pose(2));
        let (r, _) = inputs.next().unwrap();
        assert_eq!(r.tick, 2);
        assert!(inputs.references.is_empty());
        // The reference of tick 3 is due; once tick 4's pose is in without it, the reference
        // stream has stopped (its service is restarting) and is not waited for.
        inputs.poses_through = Some(3);
        assert!(inputs.reference_is_late());
        inputs.poses_through = Some(4);
        assert!(!inputs.reference_is_late());
        // A pose whose reference was lost is dropped once a later reference is in.
        inputs.poses.extend([pose(5), pose(6)]);
        inputs.poses_through = Some(6);
        inputs.references.push_back(reference(6));
        inputs.references_through = Some(6);
        let (r, p) = inputs.next().unwrap();
        assert_eq!((r.tick, p.tick), (6, 6));
        assert!(inputs.poses.is_empty() && inputs.references.is_empty());
    }
}
