//! A node's input streams: samples kept until their episode starts, then admitted in order,
//! with stale, repeated and late samples refused and skipped ticks counted.

use super::{Counts, NodeError};
use it2track_types::graph::{Payload, Sample, Service, Topic};
use it2track_types::messages::{ControlMsg, PoseMsg, ReferenceMsg, WheelMsg};

/// Where a stream of samples stands: the current episode and the tick expected next.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sequence {
    episode: Option<u64>,
    next: u64,
}

/// What to do with a sample, by its episode and tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Admit {
    /// A sample of the current episode, later than the last one; `missing` ticks were skipped.
    Current { missing: u64 },
    /// From an earlier episode: drop it.
    Stale,
    /// A repeat, or older than one already taken: refuse it.
    OutOfOrder,
}

impl Sequence {
    /// Enters `episode` at tick `next` (0, or later for a service joining a running episode);
    /// it must be later than the current one.
    pub fn reset_from(
        &mut self,
        service: Service,
        episode: u64,
        next: u64,
    ) -> Result<(), NodeError> {
        if let Some(current) = self.episode.filter(|e| episode <= *e) {
            return Err(NodeError::Protocol(format!(
                "{}: reset to episode {episode}, which is not after episode {current}",
                service.name()
            )));
        }
        *self = Sequence {
            episode: Some(episode),
            next,
        };
        Ok(())
    }

    pub fn episode(&self) -> Option<u64> {
        self.episode
    }

    /// Places a sample of `episode` and `tick` in the stream. A sample of a later episode
    /// than the current one is an error naming it: its reset has not come.
    #[inline]
    pub fn admit(
        &mut self,
        service: Service,
        topic: Topic,
        episode: u64,
        tick: u64,
    ) -> Result<Admit, NodeError> {
        match self.episode {
            Some(current) if episode < current => Ok(Admit::Stale),
            Some(current) if episode == current && tick >= self.next => {
                let missing = tick - self.next;
                self.next = tick + 1;
                Ok(Admit::Current { missing })
            }
            Some(current) if episode == current => Ok(Admit::OutOfOrder),
            _ => Err(self.unexpected(service, topic, episode, tick)),
        }
    }

    #[cold]
    fn unexpected(&self, service: Service, topic: Topic, episode: u64, tick: u64) -> NodeError {
        NodeError::Protocol(format!(
            "{}: {}: expected episode {} tick {}, got episode {episode} tick {tick}",
            service.name(),
            topic.name(),
            self.episode
                .map_or("(none yet: no reset)".to_string(), |e| e.to_string()),
            self.next
        ))
    }
}

/// A sample of an input stream, with its episode and tick.
pub trait Stamped: Payload + Copy {
    fn stamp(&self) -> (u64, u64);
}

macro_rules! stamped {
    ($($t:ty),*) => {$(impl Stamped for $t {
        fn stamp(&self) -> (u64, u64) {
            (self.episode, self.tick)
        }
    })*};
}
stamped!(ReferenceMsg, PoseMsg, ControlMsg, WheelMsg);

/// One input's stream: samples of the current episode are admitted in order as they come
/// (stale, repeated and late ones refused and counted, skipped ticks counted), later
/// episodes' kept until their reset. A node acts on each sample as it is admitted
/// ([`Inbox::admit`]), or keeps it for its next step ([`Inbox::push`], [`Inbox::take`]).
#[derive(Debug, Clone)]
pub struct Inbox<T> {
    service: Service,
    topic: Topic,
    /// Samples of an episode that has not started here yet.
    later: Vec<T>,
    /// Samples pushed and admitted, not yet taken.
    ready: Vec<T>,
    /// What the last [`Inbox::take`] handed out, kept to reuse its allocation.
    taken: Vec<T>,
    sequence: Sequence,
}

impl<T: Stamped> Inbox<T> {
    pub fn new(service: Service, topic: Topic) -> Self {
        Inbox {
            service,
            topic,
            later: Vec::new(),
            ready: Vec::new(),
            taken: Vec::new(),
            sequence: Sequence::default(),
        }
    }

    /// The sample, if it is the current episode's next; `None` if it is refused (and
    /// counted in `counts`) or kept for a later episode. Skipped ticks are counted missing.
    #[inline]
    pub fn admit(&mut self, sample: T, counts: &mut Counts) -> Result<Option<T>, NodeError> {
        let (episode, tick) = sample.stamp();
        match self.sequence.episode() {
            Some(current) if episode <= current => {}
            _ => {
                self.later.push(sample);
                return Ok(None);
            }
        }
        match self
            .sequence
            .admit(self.service, self.topic, episode, tick)?
        {
            Admit::Current { missing } => {
                counts.missing += missing;
                Ok(Some(sample))
            }
            Admit::Stale | Admit::OutOfOrder => {
                counts.rejected += 1;
                Ok(None)
            }
        }
    }

    /// Admits one sample and keeps it for the next [`Inbox::take`].
    #[inline]
    pub fn push(&mut self, sample: T, counts: &mut Counts) -> Result<(), NodeError> {
        if let Some(sample) = self.admit(sample, counts)? {
            self.ready.push(sample);
        }
        Ok(())
    }

    /// The samples pushed and admitted since the last take, in order.
    #[inline]
    pub fn take(&mut self) -> &[T] {
        std::mem::swap(&mut self.ready, &mut self.taken);
        self.ready.clear();
        &self.taken
    }
}

/// An input stream as its node's runner sees it at an episode's start.
pub trait EpisodeInput {
    fn topic(&self) -> Topic;

    /// Enters `episode` at tick `from`: samples of earlier episodes and ticks are dropped,
    /// and those of this episode that came early are appended to `early`, in order, for the
    /// node to take in again.
    fn reset(&mut self, episode: u64, from: u64, early: &mut Vec<Sample>) -> Result<(), NodeError>;
}

impl<T: Stamped> EpisodeInput for Inbox<T> {
    fn topic(&self) -> Topic {
        self.topic
    }

    fn reset(&mut self, episode: u64, from: u64, early: &mut Vec<Sample>) -> Result<(), NodeError> {
        self.sequence.reset_from(self.service, episode, from)?;
        self.ready.clear();
        for sample in std::mem::take(&mut self.later) {
            if sample.stamp() >= (episode, from) {
                early.push(Sample::of(self.topic, &sample).ok_or_else(|| {
                    NodeError::Protocol(format!(
                        "{}: {} does not carry {}",
                        self.service.name(),
                        self.topic.name(),
                        std::any::type_name::<T>()
                    ))
                })?);
            }
        }
        Ok(())
    }
}
