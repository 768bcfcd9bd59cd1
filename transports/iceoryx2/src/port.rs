//! Typed ports: a topic is a publish-subscribe service and an event service of the same
//! name, opened by every process with the same QoS.

use crate::wait::{sleep_is_safe, spin_until, Waitable};
use crate::Runtime;
use crate::TransportError;
use iceoryx2::port::{
    listener::{Listener, ListenerWaitError},
    notifier::Notifier,
    publisher::Publisher,
    subscriber::Subscriber,
};
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use std::time::Duration;

/// What a topic may carry.
pub trait Payload: std::fmt::Debug + ZeroCopySend + Copy + 'static {}
impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> Payload for T {}

/// Samples a subscriber can hold before the oldest is overwritten; lockstep needs one
/// per tick, the slack absorbs real-time jitter.
pub const SUBSCRIBER_BUFFER: usize = 16;

/// Publishers a topic admits: one per topic, plus room for a restarted process before its
/// dead predecessor is cleaned; every service publishes heartbeats.
fn max_publishers(name: &str) -> usize {
    if name == it2track_types::graph::Topic::Heartbeat.name() {
        16
    } else {
        4
    }
}

/// A topic's two halves.
pub struct TopicService<T: Payload> {
    pub data: publish_subscribe::PortFactory<ipc::Service, T, ()>,
    pub event: event::PortFactory<ipc::Service>,
}

/// Opens (or creates) a topic with the QoS every process uses (`docs/interfaces.md`).
pub fn open_topic<T: Payload>(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<TopicService<T>, TransportError> {
    let fail =
        |what: &str, e: &dyn std::fmt::Debug| TransportError(format!("{name}: {what}: {e:?}"));
    let service_name = ServiceName::new(name).map_err(|e| fail("bad name", &e))?;
    let data = node
        .service_builder(&service_name)
        .publish_subscribe::<T>()
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
        .history_size(0)
        .max_publishers(max_publishers(name))
        .max_subscribers(8)
        .max_nodes(16)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| fail("cannot open publish-subscribe service", &e))?;
    let event = node
        .service_builder(&service_name)
        .event()
        .max_notifiers(8)
        .max_listeners(8)
        .max_nodes(16)
        .open_or_create()
        .map_err(|e| fail("cannot open event service", &e))?;
    Ok(TopicService { data, event })
}

/// A topic this process publishes: samples go out, then the subscribers are woken.
pub struct Output<T: Payload> {
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
}

impl<T: Payload> Output<T> {
    pub fn open(rt: &Runtime, name: &str) -> Result<Self, TransportError> {
        let topic = open_topic::<T>(&rt.node, name)?;
        let fail =
            |what: &str, e: &dyn std::fmt::Debug| TransportError(format!("{name}: {what}: {e:?}"));
        Ok(Output {
            publisher: topic
                .data
                .publisher_builder()
                .create()
                .map_err(|e| fail("cannot create publisher", &e))?,
            notifier: topic
                .event
                .notifier_builder()
                .create()
                .map_err(|e| fail("cannot create notifier", &e))?,
        })
    }

    pub fn send(&self, value: T) -> Result<(), TransportError> {
        self.publisher
            .send_copy(value)
            .map_err(|e| TransportError(format!("send failed: {e:?}")))?;
        self.notifier
            .notify()
            .map_err(|e| TransportError(format!("notify failed: {e:?}")))?;
        Ok(())
    }
}

/// A topic this process subscribes to. A waking input also listens to the topic's events,
/// so the process can sleep on it; a passive one is read when another input wakes the
/// process, and its publisher's notifications never reach this process.
pub struct Input<T: Payload> {
    subscriber: Subscriber<ipc::Service, T, ()>,
    listener: Option<Listener<ipc::Service>>,
}

impl<T: Payload> Input<T> {
    /// An input whose samples wake the process.
    pub fn open(rt: &Runtime, name: &str) -> Result<Self, TransportError> {
        Self::create(rt, name, true)
    }

    /// An input read only when something else wakes the process.
    pub fn open_passive(rt: &Runtime, name: &str) -> Result<Self, TransportError> {
        Self::create(rt, name, false)
    }

    pub(crate) fn create(rt: &Runtime, name: &str, waking: bool) -> Result<Self, TransportError> {
        let topic = open_topic::<T>(&rt.node, name)?;
        let fail =
            |what: &str, e: &dyn std::fmt::Debug| TransportError(format!("{name}: {what}: {e:?}"));
        let listener = waking
            .then(|| topic.event.listener_builder().create())
            .transpose()
            .map_err(|e| fail("cannot create listener", &e))?;
        Ok(Input {
            subscriber: topic
                .data
                .subscriber_builder()
                .buffer_size(SUBSCRIBER_BUFFER)
                .create()
                .map_err(|e| fail("cannot create subscriber", &e))?,
            listener,
        })
    }

    /// Everything received since the last call, oldest first. Pending notifications stay:
    /// while one is pending, further notifies cost the publisher no system call.
    pub fn drain(&self) -> Result<Vec<T>, TransportError> {
        let mut out = Vec::new();
        self.drain_with(|v| out.push(v))?;
        Ok(out)
    }

    /// Hands everything received since the last call to `take`, oldest first.
    pub fn drain_with(&self, mut take: impl FnMut(T)) -> Result<(), TransportError> {
        while let Some(sample) = self
            .subscriber
            .receive()
            .map_err(|e| TransportError(format!("receive failed: {e:?}")))?
        {
            take(*sample.payload());
        }
        Ok(())
    }

    /// Waits up to `timeout` for samples on this input alone: polls briefly, then blocks.
    pub fn wait(&self, timeout: Duration) -> Result<(), TransportError> {
        let listener = self.waking_listener()?;
        if spin_until(|| self.has_samples()) || !sleep_is_safe(&[self])? {
            return Ok(());
        }
        match listener.timed_wait(|_| {}, timeout) {
            // A signal cut the wait short; the caller's loop checks its stop flag, which the
            // signal-handling thread may set a moment later.
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
            Err(e) => Err(TransportError(format!("wait failed: {e:?}"))),
        }
    }
}

impl<T: Payload> Waitable for Input<T> {
    fn waking_listener(&self) -> Result<&Listener<ipc::Service>, TransportError> {
        self.listener
            .as_ref()
            .ok_or_else(|| TransportError("a passive input cannot wake the process".into()))
    }

    fn has_samples(&self) -> bool {
        self.subscriber.has_samples().unwrap_or(true)
    }
}
