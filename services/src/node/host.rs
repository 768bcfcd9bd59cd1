//! A node in a process of its own, on any transport: the service loop, written once. It
//! sleeps until an input that wakes the node (or one the node awaits) has samples, or
//! [`POLL`] passes, hands every received sample to the node, lets it act, and sends
//! heartbeats, until a shutdown tick, a signal, or the loss of its parent.

use super::runner::NodeRunner;
use super::{Counts, Node, NodeError, Outbox, Wake};
use it2track_types::graph::{Sample, Topic};
use it2track_types::messages::{Heartbeat, HEARTBEAT_INTERVAL_MS};
use std::time::{Duration, Instant};

/// How often a waiting service wakes anyway: it checks its stop flag and its parent, and
/// reads its passive inputs.
pub const POLL: Duration = Duration::from_millis(50);

/// What a node's process needs of a transport: the node's ports, opened by the transport
/// from the node's row in the service graph.
pub trait Transport: Outbox {
    /// Appends every sample received since the last call, input by input in the order of
    /// the node's subscriptions, each input's samples oldest first.
    fn receive(&mut self, into: &mut Vec<Sample>) -> Result<(), NodeError>;

    /// Sleeps until an input that wakes the node (or `awaited`, if given) has samples,
    /// `timeout` passes, or the process should stop.
    fn wait(&mut self, awaited: Option<Topic>, timeout: Duration) -> Result<(), NodeError>;

    /// True once the process should leave: SIGINT or SIGTERM came, or its parent is gone.
    fn should_stop(&self) -> bool;
}

/// A service's heartbeats: one at least every [`HEARTBEAT_INTERVAL_MS`] / 2 of activity, one
/// whenever its counts change, and the last one when it leaves.
struct HeartbeatSender {
    beat: Heartbeat,
    sent: Option<Instant>,
}

impl HeartbeatSender {
    fn beat<T: Transport>(
        &mut self,
        transport: &mut T,
        episode: Option<u64>,
        counts: Counts,
        leaving: bool,
    ) -> Result<(), NodeError> {
        let due = Duration::from_millis(HEARTBEAT_INTERVAL_MS / 2);
        let episode = episode.unwrap_or(u64::MAX);
        let changed = (self.beat.episode, self.beat.rejected, self.beat.missing)
            != (episode, counts.rejected, counts.missing);
        if !changed && !leaving && self.sent.is_some_and(|t| t.elapsed() < due) {
            return Ok(());
        }
        self.beat.episode = episode;
        self.beat.rejected = counts.rejected;
        self.beat.missing = counts.missing;
        self.beat.leaving = leaving.into();
        self.beat.count += 1;
        self.sent = Some(Instant::now());
        transport.send(Sample::Heartbeat(self.beat))
    }
}

/// Runs `node` on `transport` until a shutdown tick, a signal or the loss of its parent.
pub fn serve<N: Node, T: Transport>(transport: &mut T, node: N) -> Result<(), NodeError> {
    let mut runner = NodeRunner::new(node);
    let mut heartbeat = HeartbeatSender {
        beat: Heartbeat {
            service: N::SERVICE.wire_number(),
            pid: std::process::id(),
            episode: u64::MAX,
            ..Heartbeat::default()
        },
        sent: None,
    };
    let mut received = Vec::new();
    heartbeat.beat(transport, None, Counts::default(), false)?;
    let mut awaited = None;
    loop {
        transport.wait(awaited, POLL)?;
        if transport.should_stop() {
            return Ok(());
        }
        transport.receive(&mut received)?;
        for sample in received.drain(..) {
            runner.deliver(&sample)?;
        }
        awaited = match runner.wake(transport)? {
            Wake::WaitFor(topic) => Some(topic),
            Wake::Done => None,
        };
        let leaving = runner.shut_down();
        heartbeat.beat(transport, runner.episode(), runner.counts(), leaving)?;
        if leaving {
            return Ok(());
        }
    }
}
