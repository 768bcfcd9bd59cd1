//! The services as transport-free nodes. A node owns its state, its inputs' acceptance
//! rules (order, staleness, limits, counting) and its outputs; it never sees a transport. The
//! simulator drives every node through an in-memory bus ([`crate::sim`]), and every
//! transport drives one node per process through [`host::serve`].

pub mod controller;
pub mod disturbance;
pub mod estimator;
pub mod host;
pub mod inbox;
pub mod logger;
pub mod plan;
pub mod plant;
pub mod reference;
pub mod runner;

use crate::record::{EpisodeSource, LogError, RecordSink};
use controller::ControllerNode;
use disturbance::DisturbanceNode;
use estimator::EstimatorNode;
use inbox::EpisodeInput;
use it2track_types::graph::{Sample, Service, Topic};
use it2track_types::messages::{EpisodeReset, Tick};
use logger::LoggerNode;
use plan::Plan;
use plant::PlantNode;
use reference::ReferenceNode;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// A receiver's counts within one episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Counts {
    /// Samples refused: not finite, out of range, stale (an earlier episode's), repeated or
    /// out of order. A refused sample is not also counted missing.
    pub rejected: u64,
    /// Ticks skipped in a stream: an expected sample that never arrived.
    pub missing: u64,
}

/// Why a node cannot go on.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// A sample or tick that breaks the protocol of `docs/interfaces.md`.
    #[error("{0}")]
    Protocol(String),
    /// The episode's scenario cannot be built.
    #[error("{0}")]
    Plan(String),
    #[error(transparent)]
    Log(#[from] LogError),
    /// The transport failed.
    #[error("{0}")]
    Transport(String),
    /// No tick completed for `MAX_CONSECUTIVE_LOST` ticks in a row, from tick `from`: every
    /// sample of a stream is being refused or lost.
    #[error("no tick completed from tick {from} to {to}: every sample is being lost")]
    NothingGetsThrough { from: u64, to: u64 },
}

/// Where a node's outputs go.
pub trait Outbox {
    fn send(&mut self, sample: Sample) -> Result<(), NodeError>;
}

/// What a node's step sees besides its inputs: its outputs and its counts.
pub struct Io<'a, O: Outbox> {
    pub out: &'a mut O,
    pub counts: &'a mut Counts,
}

/// What a node wants once it has acted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    Done,
    /// One of its inputs is due: wake the node when it comes, as well as on its waking inputs.
    WaitFor(Topic),
}

/// One service's logic.
pub trait Node {
    /// Its row in the service graph.
    const SERVICE: Service;

    /// Starts episode `reset.episode`: its own state. Its inboxes are the runner's to reset.
    fn reset(&mut self, reset: &EpisodeReset) -> Result<(), NodeError>;

    /// Its input streams: one per data input of its row in the service graph.
    fn inboxes(&mut self) -> Vec<&mut dyn EpisodeInput> {
        Vec::new()
    }

    /// A step or final tick of the current episode.
    fn tick<O: Outbox>(&mut self, _tick: &Tick, _io: &mut Io<O>) -> Result<(), NodeError> {
        Ok(())
    }

    /// Takes in a sample of one of its data inputs (not the clock's), counting what it
    /// refuses or finds skipped in `counts`; it is acted on at the next [`Node::wake`].
    fn receive(&mut self, sample: &Sample, counts: &mut Counts) -> Result<(), NodeError>;

    /// Acts on what has come.
    fn wake<O: Outbox>(&mut self, io: &mut Io<O>) -> Result<Wake, NodeError>;
}

/// Where the logger's records go, and what they say they come from.
pub struct Records<S: RecordSink> {
    pub sink: S,
    pub source: EpisodeSource,
}

/// How a service's node is made: from the run's plan, and the logger from the records, which
/// it takes.
pub trait Build<S: RecordSink>: Node + Sized {
    fn build(plan: Arc<Plan>, records: &mut Option<Records<S>>) -> Result<Self, NodeError>;
}

/// The nodes made from the plan alone.
macro_rules! built_from_the_plan {
    ($($node:ty),*) => {$(
        impl<S: RecordSink> Build<S> for $node {
            fn build(plan: Arc<Plan>, _: &mut Option<Records<S>>) -> Result<Self, NodeError> {
                Ok(<$node>::new(plan))
            }
        }
    )*};
}

built_from_the_plan!(
    ReferenceNode,
    PlantNode,
    DisturbanceNode,
    EstimatorNode,
    ControllerNode
);

/// Code that runs one service's node: [`with_node`] calls it with that node.
pub trait NodeVisitor {
    type Output;
    fn visit<N: Node>(self, node: N) -> Self::Output;
}

macro_rules! dispatch {
    ($($(#[$doc:meta])* $variant:ident = $wire:literal, $field:ident: $node:ty { $($wiring:tt)* })*) => {
        /// Builds `service`'s node and hands it to `visitor`.
        pub fn with_node<S: RecordSink, V: NodeVisitor>(
            service: Service,
            plan: Arc<Plan>,
            records: Records<S>,
            visitor: V,
        ) -> Result<V::Output, NodeError> {
            let mut records = Some(records);
            Ok(match service {
                $(Service::$variant => visitor.visit(<$node as Build<S>>::build(plan, &mut records)?),)*
            })
        }
    };
}

it2track_types::service_table!(dispatch);

/// The error for a sample on a topic the node does not subscribe to.
pub(crate) fn unexpected(service: Service, sample: &Sample) -> NodeError {
    NodeError::Protocol(format!(
        "{}: a sample on {}, which it does not subscribe to",
        service.name(),
        sample.topic().name()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::scenario::Scenario;
    use crate::record::Discard;

    /// Each node's inputs, as its inboxes declare them.
    struct Inboxes;

    impl NodeVisitor for Inboxes {
        type Output = Vec<Topic>;
        fn visit<N: Node>(self, mut node: N) -> Vec<Topic> {
            node.inboxes().iter().map(|i| i.topic()).collect()
        }
    }

    #[test]
    fn every_nodes_inboxes_are_its_wirings_data_inputs_in_order() {
        let plan = Arc::new(Plan::single(Scenario::load("paper/star").unwrap()));
        for service in Service::ALL {
            let records = Records {
                sink: Discard,
                source: EpisodeSource::default(),
            };
            let inboxes = with_node(service, plan.clone(), records, Inboxes).unwrap();
            let data_inputs: Vec<Topic> = service
                .wiring()
                .subscribes
                .iter()
                .map(|input| input.topic)
                .filter(|t| !matches!(t, Topic::Tick | Topic::Episode))
                .collect();
            assert_eq!(inboxes, data_inputs, "{}", service.name());
        }
    }
}
