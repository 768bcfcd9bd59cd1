//! A service on another host: its node's ports on Zenoh keys, and the bridge on the run's
//! host that carries the same samples between those keys and the run's iceoryx2 topics.
//!
//! Keys, under the session's namespace: a service publishes each output under its topic's
//! name (`it2track/plant/pose`, `it2track/heartbeat`); it reads each input from
//! `it2track/for/<service>/<topic name without it2track/>` (`it2track/for/plant/tick`),
//! which only its bridge writes; it holds the liveliness token `it2track/service/<service>`
//! while it runs. A payload is the topic's bytes, exactly as on iceoryx2.

use crate::session::ZenohError;
use it2track_services::node::host::Transport;
use it2track_services::node::{NodeError, Outbox};
use it2track_types::graph::{Sample, Service, Topic, Wakes, Wiring};
use it2track_types::messages::TickKind;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

/// Where `service` reads `topic`.
pub fn input_key(service: Service, topic: Topic) -> String {
    let name = topic.name();
    format!(
        "it2track/for/{}/{}",
        service.name(),
        name.strip_prefix("it2track/").unwrap_or(name)
    )
}

/// How a bridge exits when its remote service left, so the orchestrator can say so.
pub const LEFT_EXIT_CODE: i32 = 3;

/// The liveliness token `service` holds while it runs.
pub fn token_key(service: Service) -> String {
    format!("it2track/service/{}", service.name())
}

fn declare(what: String) -> impl FnOnce(zenoh::Error) -> ZenohError {
    move |e| ZenohError::Declare {
        what,
        problem: e.to_string(),
    }
}

type Arrival = Result<Sample, String>;

/// How often a bridge looks for samples from the remote side while the run's side is quiet.
const POLL: Duration = Duration::from_millis(1);

/// How long a bridge waits for the answer to a sample that wakes the remote service, before
/// it looks at the run's side again.
const REPLY_WAIT: Duration = Duration::from_millis(5);

/// Subscribes to `key`; every sample goes to `arrivals` as a sample of `topic`.
fn subscribe(
    session: &Session,
    key: String,
    topic: Topic,
    arrivals: &mpsc::Sender<Arrival>,
) -> Result<Subscriber<()>, ZenohError> {
    let arrivals = arrivals.clone();
    let what = format!("a subscriber on {key}");
    session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            let bytes = sample.payload().to_bytes();
            let _ = arrivals.send(Sample::from_bytes(topic, &bytes).ok_or_else(|| {
                format!(
                    "{key}: a payload of {} bytes, not {}",
                    bytes.len(),
                    topic.payload_size()
                )
            }));
        })
        .wait()
        .map_err(declare(what))
}

fn publisher(session: &Session, key: String) -> Result<Publisher<'static>, ZenohError> {
    let what = format!("a publisher on {key}");
    session.declare_publisher(key).wait().map_err(declare(what))
}

fn put(publisher: &Publisher<'_>, sample: &Sample) -> Result<(), NodeError> {
    publisher.put(sample.bytes().to_vec()).wait().map_err(|e| {
        NodeError::Transport(format!(
            "zenoh: cannot put on {}: {e}",
            publisher.key_expr()
        ))
    })
}

/// A node's ports on Zenoh: the service's side on the remote host.
pub struct RemotePorts {
    wiring: &'static Wiring,
    publishers: Vec<(Topic, Publisher<'static>)>,
    arrivals: mpsc::Receiver<Arrival>,
    /// Received, not yet handed to the node.
    held: Vec<Sample>,
    stop: Arc<AtomicBool>,
    _subscribers: Vec<Subscriber<()>>,
    _token: LivelinessToken,
}

impl RemotePorts {
    /// Subscribes to the service's inputs, declares its outputs, then its token: once the
    /// bridge sees the token, nothing it sends is lost.
    pub fn open(
        session: &Session,
        service: Service,
        stop: Arc<AtomicBool>,
    ) -> Result<RemotePorts, ZenohError> {
        let wiring = service.wiring();
        let (sender, arrivals) = mpsc::channel();
        let subscribers = wiring
            .subscribes
            .iter()
            .map(|i| subscribe(session, input_key(service, i.topic), i.topic, &sender))
            .collect::<Result<Vec<_>, _>>()?;
        let publishers = wiring
            .publishes
            .iter()
            .map(|&t| Ok((t, publisher(session, t.name().to_string())?)))
            .collect::<Result<Vec<_>, ZenohError>>()?;
        let token = session
            .liveliness()
            .declare_token(token_key(service))
            .wait()
            .map_err(declare(format!("the token {}", token_key(service))))?;
        Ok(RemotePorts {
            wiring,
            publishers,
            arrivals,
            held: Vec::new(),
            stop,
            _subscribers: subscribers,
            _token: token,
        })
    }

    fn subscription(&self, topic: Topic) -> Option<usize> {
        self.wiring.subscribes.iter().position(|i| i.topic == topic)
    }

    fn take(&mut self, arrival: Arrival) -> Result<(), NodeError> {
        self.held.push(arrival.map_err(NodeError::Transport)?);
        Ok(())
    }

    /// Whether a sample is held that wakes the node, or one of `awaited`.
    fn ready(&self, awaited: Option<Topic>) -> bool {
        self.held.iter().any(|s| {
            Some(s.topic()) == awaited
                || self
                    .subscription(s.topic())
                    .is_some_and(|i| self.wiring.subscribes[i].wakes == Wakes::Always)
        })
    }
}

impl Outbox for RemotePorts {
    fn send(&mut self, sample: Sample) -> Result<(), NodeError> {
        let topic = sample.topic();
        match self.publishers.iter().find(|(t, _)| *t == topic) {
            Some((_, publisher)) => put(publisher, &sample),
            None => Err(NodeError::Transport(format!(
                "{} does not publish {}",
                self.wiring.name,
                topic.name()
            ))),
        }
    }
}

impl Transport for RemotePorts {
    fn receive(&mut self, into: &mut Vec<Sample>) -> Result<(), NodeError> {
        while let Ok(arrival) = self.arrivals.try_recv() {
            self.take(arrival)?;
        }
        let mut held = std::mem::take(&mut self.held);
        held.sort_by_key(|s| self.subscription(s.topic()));
        into.append(&mut held);
        Ok(())
    }

    fn wait(&mut self, awaited: Option<Topic>, timeout: Duration) -> Result<(), NodeError> {
        let until = Instant::now() + timeout;
        while !self.ready(awaited) && !self.should_stop() {
            let left = until.saturating_duration_since(Instant::now());
            match self.arrivals.recv_timeout(left) {
                Ok(arrival) => self.take(arrival)?,
                Err(_) => break,
            }
        }
        Ok(())
    }

    fn should_stop(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error(transparent)]
    Zenoh(#[from] ZenohError),
    #[error("no remote {service} appeared within {waited_s:.1} s (no liveliness token {token} in namespace {namespace})")]
    NeverCame {
        service: &'static str,
        token: String,
        namespace: String,
        waited_s: f64,
    },
    #[error("the remote {service} left: its liveliness token {token} is gone")]
    Left {
        service: &'static str,
        token: String,
    },
    #[error(transparent)]
    Node(#[from] NodeError),
    /// The run's side failed.
    #[error("{0}")]
    Local(String),
}

/// What a bridge does on the run's transport.
pub type Carry<'a> = dyn FnMut(&mut dyn Transport) -> Result<(), BridgeError> + 'a;

/// Watches `service`'s token: true while it is held.
struct Presence {
    changes: mpsc::Receiver<bool>,
    alive: bool,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl Presence {
    fn watch(session: &Session, service: Service) -> Result<Presence, ZenohError> {
        let (sender, changes) = mpsc::channel();
        let subscriber = session
            .liveliness()
            .declare_subscriber(token_key(service))
            .history(true)
            .callback(move |s| {
                let _ = sender.send(s.kind() == SampleKind::Put);
            })
            .wait()
            .map_err(declare(format!(
                "a liveliness subscriber on {}",
                token_key(service)
            )))?;
        Ok(Presence {
            changes,
            alive: false,
            _subscriber: subscriber,
        })
    }

    fn update(&mut self) {
        while let Ok(alive) = self.changes.try_recv() {
            self.alive = alive;
        }
    }

    fn wait_for(&mut self, timeout: Duration) -> bool {
        let until = Instant::now() + timeout;
        while !self.alive {
            let left = until.saturating_duration_since(Instant::now());
            match self.changes.recv_timeout(left) {
                Ok(alive) => self.alive = alive,
                Err(_) => return false,
            }
        }
        true
    }
}

/// The run's side of a remote service: waits up to `wait` for its token, then calls
/// `attach` for the service's ports on the run's transport and carries samples both ways
/// until `stop`, or until the token goes. Heartbeats are passed on with this process's
/// pid, the process the orchestrator supervises.
pub fn bridge(
    session: &Session,
    namespace: &str,
    service: Service,
    wait: Duration,
    stop: &AtomicBool,
    attach: impl FnOnce(&mut Carry<'_>) -> Result<(), BridgeError>,
) -> Result<(), BridgeError> {
    let wiring = service.wiring();
    let mut presence = Presence::watch(session, service)?;
    let (sender, arrivals) = mpsc::channel();
    let _subscribers = wiring
        .publishes
        .iter()
        .map(|&t| subscribe(session, t.name().to_string(), t, &sender))
        .collect::<Result<Vec<_>, _>>()?;
    let publishers = wiring
        .subscribes
        .iter()
        .map(|i| Ok((i.topic, publisher(session, input_key(service, i.topic))?)))
        .collect::<Result<Vec<_>, ZenohError>>()?;
    let started = Instant::now();
    if !presence.wait_for(wait) {
        return Err(BridgeError::NeverCame {
            service: service.name(),
            token: token_key(service),
            namespace: namespace.to_string(),
            waited_s: started.elapsed().as_secs_f64(),
        });
    }
    let pid = std::process::id();
    let wakes_it = |topic: Topic| {
        wiring
            .subscribes
            .iter()
            .any(|i| i.topic == topic && i.wakes == Wakes::Always)
    };
    let mut carry = |local: &mut dyn Transport| -> Result<(), BridgeError> {
        let mut received = Vec::new();
        let pass_on = |local: &mut dyn Transport, arrival: Arrival| -> Result<(), BridgeError> {
            match arrival.map_err(NodeError::Transport)? {
                Sample::Heartbeat(beat) if beat.service != service.index() => {}
                Sample::Heartbeat(mut beat) => {
                    beat.pid = pid;
                    local.send(Sample::Heartbeat(beat))?;
                }
                sample => local.send(sample)?,
            }
            Ok(())
        };
        // Once the shutdown tick went over, the service's departure is its normal end.
        let mut shut_down = false;
        loop {
            local.wait(None, POLL)?;
            if stop.load(Ordering::SeqCst) || local.should_stop() {
                return Ok(());
            }
            presence.update();
            if !presence.alive && shut_down {
                return Ok(());
            }
            if !presence.alive {
                return Err(BridgeError::Left {
                    service: service.name(),
                    token: token_key(service),
                });
            }
            local.receive(&mut received)?;
            // The tick last: what it announces has arrived when it does.
            received.sort_by_key(|s| s.topic() == Topic::Tick);
            let mut woke_it = false;
            for sample in received.drain(..) {
                if let Some((_, p)) = publishers.iter().find(|(t, _)| *t == sample.topic()) {
                    shut_down |=
                        matches!(&sample, Sample::Tick(t) if t.kind == TickKind::Shutdown as u32);
                    put(p, &sample)?;
                    woke_it |= wakes_it(sample.topic());
                }
            }
            // A sample that wakes the service is usually answered at once: wait for that.
            if woke_it {
                if let Ok(arrival) = arrivals.recv_timeout(REPLY_WAIT) {
                    pass_on(local, arrival)?;
                }
            }
            while let Ok(arrival) = arrivals.try_recv() {
                pass_on(local, arrival)?;
            }
        }
    };
    attach(&mut carry)
}
