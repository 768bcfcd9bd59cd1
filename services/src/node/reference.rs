//! The reference generator: the reference sample of each tick.

use super::plan::Plan;
use super::{unexpected, Counts, Io, Node, NodeError, Outbox, Wake};
use crate::model::trajectory::Reference;
use it2track_types::graph::{Sample, Service};
use it2track_types::messages::{EpisodeReset, ReferenceMsg, Tick};
use std::sync::Arc;

pub struct ReferenceNode {
    plan: Arc<Plan>,
    reference: Option<Reference>,
}

impl ReferenceNode {
    pub fn new(plan: Arc<Plan>) -> Self {
        ReferenceNode {
            plan,
            reference: None,
        }
    }
}

impl Node for ReferenceNode {
    const SERVICE: Service = Service::Reference;

    fn reset(&mut self, reset: &EpisodeReset) -> Result<(), NodeError> {
        self.reference = Some(self.plan.scenario(reset)?.reference());
        Ok(())
    }

    fn tick<O: Outbox>(&mut self, tick: &Tick, io: &mut Io<O>) -> Result<(), NodeError> {
        let reference = self
            .reference
            .as_ref()
            .ok_or_else(|| NodeError::Protocol("reference: tick before reset".into()))?;
        io.out.send(Sample::Reference(ReferenceMsg {
            episode: tick.episode,
            tick: tick.tick,
            reference: reference.sample(tick.tick as usize),
        }))
    }

    fn receive(&mut self, sample: &Sample, _: &mut Counts) -> Result<(), NodeError> {
        Err(unexpected(Self::SERVICE, sample))
    }

    fn wake<O: Outbox>(&mut self, _io: &mut Io<O>) -> Result<Wake, NodeError> {
        Ok(Wake::Done)
    }
}
