//! What the supervisor needs of the transport a run's services share: its own ports (send,
//! receive, wait), whether every subscription is connected, the transport's view of each
//! participant, and its clean-up of dead ones. iceoryx2's ports are its implementation.

use anyhow::Result;
use it2track_iceoryx2::{missing_subscribers, node_states, Ports};
use it2track_types::graph::{Sample, Service, Topic};
use std::collections::BTreeMap;
use std::time::Duration;

pub trait RunTransport {
    fn send(&self, sample: &Sample) -> Result<()>;
    /// Every sample waiting on the orchestrator's inputs, appended to `into`.
    fn receive(&self, into: &mut Vec<Sample>) -> Result<()>;
    /// The samples waiting on one input.
    fn receive_from(&self, topic: Topic, into: &mut Vec<Sample>) -> Result<()>;
    /// Sleeps until `topic` signals or `timeout` passes (or a signal comes).
    fn wait_for(&self, topic: Topic, timeout: Duration) -> Result<()>;
    /// True once a signal asked the run to stop.
    fn should_stop(&self) -> bool;
    /// The first topic still short of its subscribers: (topic, have, need).
    fn missing_subscribers(&self, services: &[Service]) -> Result<Option<(Topic, usize, usize)>>;
    /// Each participant's state as the transport sees it, by name: alive, dead or
    /// inaccessible.
    fn participants(&self) -> BTreeMap<String, &'static str>;
    /// Releases what dead participants left, before a replacement starts.
    fn clean_up_dead(&self);
}

impl RunTransport for Ports {
    fn send(&self, sample: &Sample) -> Result<()> {
        Ok(Ports::send(self, sample)?)
    }

    fn receive(&self, into: &mut Vec<Sample>) -> Result<()> {
        Ok(Ports::receive(self, into)?)
    }

    fn receive_from(&self, topic: Topic, into: &mut Vec<Sample>) -> Result<()> {
        Ok(Ports::receive_from(self, topic, into)?)
    }

    fn wait_for(&self, topic: Topic, timeout: Duration) -> Result<()> {
        Ok(Ports::wait_for(self, topic, timeout)?)
    }

    fn should_stop(&self) -> bool {
        self.runtime().should_stop()
    }

    fn missing_subscribers(&self, services: &[Service]) -> Result<Option<(Topic, usize, usize)>> {
        Ok(missing_subscribers(self.runtime(), services)?)
    }

    fn participants(&self) -> BTreeMap<String, &'static str> {
        node_states(&self.runtime().config)
    }

    fn clean_up_dead(&self) {
        self.runtime()
            .node
            .blocking_cleanup_dead_nodes(Duration::from_millis(100));
    }
}
