//! The clock protocol every node follows, written once: ticks are checked for order, each
//! reset or join tick is paired with its episode reset (the node's inboxes enter the episode
//! and hand back what came early), a restarted node ignores the running episode's ticks until
//! it is let in, and a shutdown tick ends it.

use super::inbox::{Admit, Sequence};
use super::{unexpected, Counts, Io, Node, NodeError, Outbox, Wake};
use it2track_types::graph::{Sample, Topic};
use it2track_types::messages::{EpisodeReset, Tick, TickKind};

/// A node with its clock.
pub struct NodeRunner<N: Node> {
    node: N,
    clock: Sequence,
    /// Episode resets received and not yet used.
    announced: Vec<EpisodeReset>,
    /// Ticks received since the last wake.
    ticks: Vec<Tick>,
    counts: Counts,
    shut_down: bool,
}

impl<N: Node> NodeRunner<N> {
    pub fn new(node: N) -> Self {
        NodeRunner {
            node,
            clock: Sequence::default(),
            announced: Vec::new(),
            ticks: Vec::new(),
            counts: Counts::default(),
            shut_down: false,
        }
    }

    /// Takes in one received sample; it is acted on at the next [`NodeRunner::wake`].
    #[inline(always)]
    pub fn deliver(&mut self, sample: &Sample) -> Result<(), NodeError> {
        match sample {
            Sample::Tick(t) => self.ticks.push(*t),
            Sample::Episode(r) => self.announced.push(**r),
            Sample::Heartbeat(_) | Sample::TickDone(_) | Sample::EpisodeResult(_) => {
                return Err(unexpected(N::SERVICE, sample))
            }
            data => self.node.receive(data, &mut self.counts)?,
        }
        Ok(())
    }

    /// Acts on the ticks and samples that came since the last wake.
    pub fn wake<O: Outbox>(&mut self, out: &mut O) -> Result<Wake, NodeError> {
        let mut io = Io {
            out,
            counts: &mut self.counts,
        };
        for i in 0..self.ticks.len() {
            let t = self.ticks[i];
            let kind = TickKind::try_from(t.kind).map_err(|k| {
                NodeError::Protocol(format!(
                    "{}: {}: unknown tick kind {k}",
                    N::SERVICE.name(),
                    Topic::Tick.name()
                ))
            })?;
            match kind {
                TickKind::Shutdown => {
                    self.shut_down = true;
                    break;
                }
                // Already in the episode: drop the reset sent again for the joiner.
                TickKind::Join if self.clock.episode().is_some_and(|e| e >= t.episode) => {
                    self.announced.retain(|r| r.episode > t.episode);
                }
                TickKind::Reset | TickKind::Join => {
                    let position = self
                        .announced
                        .iter()
                        .position(|r| r.episode == t.episode)
                        .ok_or_else(|| {
                            NodeError::Protocol(format!(
                                "{}: reset tick for episode {} without its episode reset sample",
                                N::SERVICE.name(),
                                t.episode
                            ))
                        })?;
                    let reset = self.announced.swap_remove(position);
                    self.announced.retain(|r| r.episode > t.episode);
                    let from = if kind == TickKind::Join { t.tick } else { 0 };
                    self.clock.reset_from(N::SERVICE, t.episode, from)?;
                    *io.counts = Counts::default();
                    self.node.reset(&reset)?;
                    let mut early = Vec::new();
                    for inbox in self.node.inboxes() {
                        inbox.reset(t.episode, from, &mut early)?;
                    }
                    for sample in &early {
                        self.node.receive(sample, io.counts)?;
                    }
                }
                // A restarted process sees the running episode's ticks before its join tick.
                TickKind::Step | TickKind::Final if self.clock.episode().is_none() => {}
                TickKind::Step | TickKind::Final => {
                    let admit = self
                        .clock
                        .admit(N::SERVICE, Topic::Tick, t.episode, t.tick)?;
                    if matches!(admit, Admit::Current { .. }) {
                        self.node.tick(&t, &mut io)?;
                    }
                }
            }
        }
        self.ticks.clear();
        if self.shut_down {
            return Ok(Wake::Done);
        }
        self.node.wake(&mut io)
    }

    /// The episode the node is in, if any.
    pub fn episode(&self) -> Option<u64> {
        self.clock.episode()
    }

    pub fn counts(&self) -> Counts {
        self.counts
    }

    /// True once a shutdown tick came.
    pub fn shut_down(&self) -> bool {
        self.shut_down
    }

    pub fn node(&self) -> &N {
        &self.node
    }
}
