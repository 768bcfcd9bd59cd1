//! A service on another host: its node's ports on Zenoh keys, and the bridge on the run's
//! host that carries the same samples between those keys and the run's iceoryx2 topics.
//!
//! Every key of a run lies under `it2track/run/<run>/<service>/` (and the session's
//! namespace), `<run>` the run's id in 16 hex digits:
//! - `bridge`: the bridge's liveliness token, held while the run's side waits or carries;
//! - `scenario`: the bridge's queryable, answering with the run's [`Offer`];
//! - `join`: the bridge's queryable, answering a [`JoinRequest`] with a [`JoinReply`]: it
//!   admits one remote, whose resolved scenario is the run's;
//! - `in/<topic without it2track/>` (`in/tick`): each input, written by the bridge alone;
//! - `out/<remote>/<topic without it2track/>` (`out/<remote>/plant/pose`): each output of
//!   the admitted remote, the only one the bridge reads;
//! - `remote/<remote>`: the admitted remote's liveliness token.
//!
//! A payload is the topic's bytes, exactly as on iceoryx2.

use crate::handshake::{JoinReply, JoinRequest, Offer};
use crate::session::ZenohError;
use it2track_services::config::resolved::differences;
use it2track_services::config::zenoh::is_key_chunk;
use it2track_services::node::host::Transport;
use it2track_services::node::{NodeError, Outbox};
use it2track_types::graph::{Sample, Service, Topic, Wakes, Wiring};
use it2track_types::messages::TickKind;
use serde_json::Value;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::query::Queryable;
use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

/// How a bridge exits when its remote service left, so the orchestrator can say so.
pub const LEFT_EXIT_CODE: i32 = 3;
/// How a bridge exits when no remote service joined within `zenoh.wait_s`.
pub const ABSENT_EXIT_CODE: i32 = 4;

/// A run's id as its keys carry it.
pub fn run_chunk(run: u64) -> String {
    format!("{run:016x}")
}

/// The run's id in `chunk`.
pub fn parse_run(chunk: &str) -> Option<u64> {
    (chunk.len() == 16)
        .then(|| u64::from_str_radix(chunk, 16).ok())
        .flatten()
}

fn prefix(run: u64, service: Service) -> String {
    format!("it2track/run/{}/{}", run_chunk(run), service.name())
}

fn topic_chunk(topic: Topic) -> &'static str {
    let name = topic.name();
    name.strip_prefix("it2track/").unwrap_or(name)
}

/// The bridge's token: the run's side of `service`, alive.
pub fn bridge_key(run: u64, service: Service) -> String {
    format!("{}/bridge", prefix(run, service))
}

/// Every run's bridge token for `service`: how a remote finds the runs that wait for it.
pub fn runs_key(service: Service) -> String {
    format!("it2track/run/*/{}/bridge", service.name())
}

pub fn scenario_key(run: u64, service: Service) -> String {
    format!("{}/scenario", prefix(run, service))
}

pub fn join_key(run: u64, service: Service) -> String {
    format!("{}/join", prefix(run, service))
}

/// Where `service` reads `topic` in `run`.
pub fn input_key(run: u64, service: Service, topic: Topic) -> String {
    format!("{}/in/{}", prefix(run, service), topic_chunk(topic))
}

/// Where the admitted `remote` writes `topic`.
pub fn output_key(run: u64, service: Service, remote: &str, topic: Topic) -> String {
    format!(
        "{}/out/{remote}/{}",
        prefix(run, service),
        topic_chunk(topic)
    )
}

/// The liveliness token of the admitted `remote`.
pub fn remote_key(run: u64, service: Service, remote: &str) -> String {
    format!("{}/remote/{remote}", prefix(run, service))
}

fn declare(what: String) -> impl FnOnce(zenoh::Error) -> ZenohError {
    move |e| ZenohError::Declare {
        what,
        problem: e.to_string(),
    }
}

type Arrival = Result<Sample, String>;

/// How often a bridge looks for samples from the remote side while the run's side is quiet,
/// and how often a waiting side looks again.
const POLL: Duration = Duration::from_millis(1);
const WAIT_POLL: Duration = Duration::from_millis(5);

/// How long a bridge waits for the answer to a sample that wakes the remote service, before
/// it looks at the run's side again.
const REPLY_WAIT: Duration = Duration::from_millis(5);

/// How long a query of the handshake may take.
const QUERY_TIMEOUT: Duration = Duration::from_secs(5);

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

fn token(session: &Session, key: String) -> Result<LivelinessToken, ZenohError> {
    let what = format!("the liveliness token {key}");
    session
        .liveliness()
        .declare_token(key)
        .wait()
        .map_err(declare(what))
}

/// A liveliness token watched from the other side: not yet seen, alive, or gone. Gone is
/// for good: a token declared again under the same key is another process's, to be met anew.
struct Presence {
    state: Arc<AtomicU8>,
    key: String,
    _subscriber: Subscriber<()>,
}

const UNSEEN: u8 = 0;
const ALIVE: u8 = 1;
const GONE: u8 = 2;

impl Presence {
    fn watch(session: &Session, key: String) -> Result<Presence, ZenohError> {
        let state = Arc::new(AtomicU8::new(UNSEEN));
        let seen = state.clone();
        let subscriber = session
            .liveliness()
            .declare_subscriber(key.clone())
            .history(true)
            .callback(move |s| {
                let next = match s.kind() {
                    SampleKind::Put => ALIVE,
                    SampleKind::Delete => GONE,
                };
                let _ = seen.fetch_update(Ordering::SeqCst, Ordering::SeqCst, |now| {
                    (now != GONE).then_some(next)
                });
            })
            .wait()
            .map_err(declare(format!("a liveliness subscriber on {key}")))?;
        Ok(Presence {
            state,
            key,
            _subscriber: subscriber,
        })
    }

    fn alive(&self) -> bool {
        self.state.load(Ordering::SeqCst) == ALIVE
    }

    fn gone(&self) -> bool {
        self.state.load(Ordering::SeqCst) == GONE
    }
}

/// How a remote's time in a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// The run's shutdown tick came: the run is over.
    Finished,
    /// The run's side went away without a shutdown tick (the run was killed, its bridge
    /// restarted, or the network lost): another run, or this one again, may come.
    RunGone,
    /// SIGINT or SIGTERM.
    Stopped,
}

#[derive(Debug, thiserror::Error)]
pub enum JoinError {
    #[error(transparent)]
    Zenoh(#[from] ZenohError),
    /// The run refused this remote: another serves it, or its scenario is not the run's.
    #[error("{0}")]
    Refused(String),
    /// The run's side did not answer (it went away meanwhile).
    #[error("run {0} did not answer its join request")]
    NoAnswer(String),
}

/// The first reply to a query of `key` with `payload`, as JSON; `None` without one.
fn ask<T: serde::de::DeserializeOwned>(
    session: &Session,
    key: &str,
    payload: Option<Vec<u8>>,
) -> Result<Option<T>, ZenohError> {
    let query = session.get(key).timeout(QUERY_TIMEOUT);
    let replies = match payload {
        Some(p) => query.payload(p).wait(),
        None => query.wait(),
    }
    .map_err(declare(format!("a query of {key}")))?;
    while let Ok(reply) = replies.recv() {
        if let Ok(sample) = reply.result() {
            let answer = serde_json::from_slice(&sample.payload().to_bytes()).map_err(|e| {
                ZenohError::Declare {
                    what: format!("the answer to {key}"),
                    problem: format!("not the JSON it2track answers with: {e}"),
                }
            })?;
            return Ok(Some(answer));
        }
    }
    Ok(None)
}

/// Waits until a run waits for `service`, and returns its offer; `None` once `stop` is set.
pub fn await_run(
    session: &Session,
    service: Service,
    stop: &AtomicBool,
) -> Result<Option<Offer>, ZenohError> {
    let key = runs_key(service);
    let (sender, changes) = mpsc::channel();
    let _subscriber = session
        .liveliness()
        .declare_subscriber(key.clone())
        .history(true)
        .callback(move |s| {
            let run = s.key_expr().as_str().split('/').nth(2).and_then(parse_run);
            if let Some(run) = run {
                let _ = sender.send((run, s.kind() == SampleKind::Put));
            }
        })
        .wait()
        .map_err(declare(format!("a liveliness subscriber on {key}")))?;
    let mut waiting: Vec<u64> = Vec::new();
    while !stop.load(Ordering::SeqCst) {
        match changes.recv_timeout(WAIT_POLL * 20) {
            Ok((run, true)) => waiting.push(run),
            Ok((run, false)) => waiting.retain(|r| *r != run),
            Err(_) => {}
        }
        while let Ok((run, alive)) = changes.try_recv() {
            waiting.retain(|r| *r != run);
            if alive {
                waiting.push(run);
            }
        }
        if let Some(&run) = waiting.first() {
            match ask::<Offer>(session, &scenario_key(run, service), None)? {
                Some(offer) => return Ok(Some(offer)),
                // Gone meanwhile.
                None => waiting.retain(|r| *r != run),
            }
        }
    }
    Ok(None)
}

/// A node's ports on Zenoh: the service's side on the remote host, in one run.
pub struct RemotePorts {
    wiring: &'static Wiring,
    publishers: Vec<(Topic, Publisher<'static>)>,
    arrivals: mpsc::Receiver<Arrival>,
    /// Received, not yet handed to the node.
    held: Vec<Sample>,
    stop: Arc<AtomicBool>,
    run: u64,
    bridge: Presence,
    finished: bool,
    _subscribers: Vec<Subscriber<()>>,
    _token: LivelinessToken,
}

impl RemotePorts {
    /// Asks the run of `offer` to admit this process as its `service`, running `scenario`
    /// (resolved); once admitted, subscribes to the service's inputs, declares its outputs,
    /// then its token: once the bridge sees the token, nothing it sends is lost.
    pub fn join(
        session: &Session,
        service: Service,
        offer: &Offer,
        scenario: Value,
        stop: Arc<AtomicBool>,
    ) -> Result<RemotePorts, JoinError> {
        let run = parse_run(&offer.run).ok_or_else(|| {
            JoinError::Refused(format!("the offer names no run id: {:?}", offer.run))
        })?;
        let remote = session.zid().to_string();
        let bridge = Presence::watch(session, bridge_key(run, service))?;
        let request = JoinRequest {
            remote: remote.clone(),
            pid: std::process::id(),
            scenario,
        };
        let payload = serde_json::to_vec(&request).expect("a request serializes");
        let reply: JoinReply = ask(session, &join_key(run, service), Some(payload))?
            .ok_or_else(|| JoinError::NoAnswer(offer.run.clone()))?;
        if !reply.admitted {
            return Err(JoinError::Refused(
                reply.reason.unwrap_or_else(|| "no reason given".into()),
            ));
        }
        let wiring = service.wiring();
        let (sender, arrivals) = mpsc::channel();
        let subscribers = wiring
            .subscribes
            .iter()
            .map(|i| subscribe(session, input_key(run, service, i.topic), i.topic, &sender))
            .collect::<Result<Vec<_>, _>>()?;
        let publishers = wiring
            .publishes
            .iter()
            .map(|&t| Ok((t, publisher(session, output_key(run, service, &remote, t))?)))
            .collect::<Result<Vec<_>, ZenohError>>()?;
        let token = token(session, remote_key(run, service, &remote))?;
        Ok(RemotePorts {
            wiring,
            publishers,
            arrivals,
            held: Vec::new(),
            stop,
            run,
            bridge,
            finished: false,
            _subscribers: subscribers,
            _token: token,
        })
    }

    /// How the run ended for this remote, once [`Transport::should_stop`] said so.
    pub fn outcome(&self) -> Outcome {
        if self.finished {
            Outcome::Finished
        } else if self.stop.load(Ordering::SeqCst) {
            Outcome::Stopped
        } else {
            Outcome::RunGone
        }
    }

    fn subscription(&self, topic: Topic) -> Option<usize> {
        self.wiring.subscribes.iter().position(|i| i.topic == topic)
    }

    fn take(&mut self, arrival: Arrival) -> Result<(), NodeError> {
        let sample = arrival.map_err(NodeError::Transport)?;
        match &sample {
            Sample::Episode(reset) if reset.run != self.run => {
                return Err(NodeError::Protocol(format!(
                    "{}: an episode reset of run {} on the keys of run {}",
                    self.wiring.name,
                    run_chunk(reset.run),
                    run_chunk(self.run)
                )))
            }
            Sample::Tick(t) if t.kind == TickKind::Shutdown as u32 => self.finished = true,
            _ => {}
        }
        self.held.push(sample);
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
            match self.arrivals.recv_timeout(left.min(WAIT_POLL * 10)) {
                Ok(arrival) => self.take(arrival)?,
                Err(_) if left.is_zero() => break,
                Err(_) => {}
            }
        }
        Ok(())
    }

    /// Also once the run's side is gone (unless its shutdown tick came first: then the
    /// node leaves as usual).
    fn should_stop(&self) -> bool {
        self.stop.load(Ordering::SeqCst) || (self.bridge.gone() && !self.finished)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error(transparent)]
    Zenoh(#[from] ZenohError),
    #[error("no remote {service} joined within {waited_s:.1} s (run {run} waits on {key} in namespace {namespace}){refused}")]
    NeverCame {
        service: &'static str,
        run: String,
        key: String,
        namespace: String,
        waited_s: f64,
        /// The remotes refused meanwhile, and why.
        refused: String,
    },
    #[error("the remote {service} {remote} left: its liveliness token {token} is gone")]
    Left {
        service: &'static str,
        remote: String,
        token: String,
    },
    /// The run's side stopped (a signal, or the orchestrator is gone) while it waited.
    #[error("stopped while waiting for the remote {0}")]
    Stopped(&'static str),
    #[error(transparent)]
    Node(#[from] NodeError),
    /// The run's side failed.
    #[error("{0}")]
    Local(String),
}

/// What a bridge does on the run's transport.
pub type Carry<'a> = dyn FnMut(&mut dyn Transport) -> Result<(), BridgeError> + 'a;

/// The run a bridge stands in for.
pub struct BridgeRun<'a> {
    pub run: u64,
    pub service: Service,
    pub offer: &'a Offer,
    pub namespace: &'a str,
    /// How long to wait for a remote to join.
    pub wait: Duration,
    /// True while the run's side goes on (no signal came, its orchestrator lives).
    pub going: &'a dyn Fn() -> bool,
    /// Says what the bridge refused or noticed (the run's log).
    pub report: &'a dyn Fn(&str),
}

/// The run's join queryable: admits the first remote whose scenario is the run's, and
/// refuses every other, reporting each refusal on `refusals`.
fn admission(
    session: &Session,
    r: &BridgeRun<'_>,
    admitted: Arc<Mutex<Option<String>>>,
    refusals: mpsc::Sender<String>,
) -> Result<Queryable<()>, ZenohError> {
    let key = join_key(r.run, r.service);
    let ours = r.offer.scenario.clone();
    let service = r.service.name();
    session
        .declare_queryable(key.clone())
        .callback(move |query| {
            let request = query.payload().map(|p| p.to_bytes());
            let decision = match request
                .as_deref()
                .map(serde_json::from_slice::<JoinRequest>)
            {
                None => Err((
                    "(unknown)".to_string(),
                    "the request has no payload".to_string(),
                )),
                Some(Err(e)) => Err(("(unknown)".into(), format!("not a join request: {e}"))),
                Some(Ok(request)) => decide(&request, &ours, service, &admitted)
                    .map_err(|why| (format!("{} (pid {})", request.remote, request.pid), why)),
            };
            let reply = match decision {
                Ok(()) => JoinReply {
                    admitted: true,
                    reason: None,
                },
                Err((who, why)) => {
                    let _ = refusals.send(format!("refused remote {service} {who}: {why}"));
                    JoinReply {
                        admitted: false,
                        reason: Some(why),
                    }
                }
            };
            let payload = serde_json::to_vec(&reply).expect("a reply serializes");
            let _ = query.reply(query.key_expr().clone(), payload).wait();
        })
        .wait()
        .map_err(declare(format!("a queryable on {key}")))
}

fn decide(
    request: &JoinRequest,
    ours: &Value,
    service: &str,
    admitted: &Mutex<Option<String>>,
) -> Result<(), String> {
    if !is_key_chunk(&request.remote) {
        return Err(format!(
            "its id {:?} is not a key chunk (1 to 64 letters, digits, - and _)",
            request.remote
        ));
    }
    let differ = differences(ours, &request.scenario);
    if !differ.is_empty() {
        return Err(format!(
            "its resolved scenario is not the run's: {}",
            differ.join("; ")
        ));
    }
    let mut admitted = admitted.lock().expect("not poisoned");
    match admitted.as_deref() {
        Some(other) if other != request.remote => Err(format!(
            "the run's {service} is already served by remote {other}"
        )),
        _ => {
            *admitted = Some(request.remote.clone());
            Ok(())
        }
    }
}

/// The run's side of a remote service: declares the run's token and serves its offer and its
/// admission; waits up to `wait` for a remote to join and hold its token, then calls
/// `attach` for the service's ports on the run's transport and carries samples both ways
/// until the run's side stops, or until the remote's token goes. Heartbeats are passed on
/// with this process's pid, the process the orchestrator supervises.
pub fn bridge(
    session: &Session,
    r: &BridgeRun<'_>,
    attach: impl FnOnce(&mut Carry<'_>) -> Result<(), BridgeError>,
) -> Result<(), BridgeError> {
    let (run, service) = (r.run, r.service);
    let wiring = service.wiring();
    let _scenario = offer_queryable(session, r)?;
    let admitted = Arc::new(Mutex::new(None));
    let (refusals, refused) = mpsc::channel();
    let _admission = admission(session, r, admitted.clone(), refusals)?;
    let publishers = input_publishers(session, run, service)?;
    let _token = token(session, bridge_key(run, service))?;
    let started = Instant::now();
    let mut refused_meanwhile = Vec::new();
    let mut waiting = Waiting {
        r,
        started,
        refused: &refused,
        refused_meanwhile: &mut refused_meanwhile,
    };
    let remote = waiting.until(|| Ok(admitted.lock().expect("not poisoned").clone()))?;
    let (sender, arrivals) = mpsc::channel();
    let _subscribers = wiring
        .publishes
        .iter()
        .map(|&t| subscribe(session, output_key(run, service, &remote, t), t, &sender))
        .collect::<Result<Vec<_>, _>>()?;
    let presence = Presence::watch(session, remote_key(run, service, &remote))?;
    let left = || BridgeError::Left {
        service: service.name(),
        remote: remote.clone(),
        token: presence.key.clone(),
    };
    waiting.until(|| match presence.gone() {
        true => Err(left()),
        false => Ok(presence.alive().then_some(())),
    })?;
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
                Sample::Heartbeat(beat) if beat.service != service.wire_number() => {}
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
            if local.should_stop() {
                return Ok(());
            }
            pass_refusals(&refused, r.report, &mut refused_meanwhile);
            if !presence.alive() {
                return if shut_down { Ok(()) } else { Err(left()) };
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

/// A publisher per input of `service`, on the keys its remote subscribes to.
fn input_publishers(
    session: &Session,
    run: u64,
    service: Service,
) -> Result<Vec<(Topic, Publisher<'static>)>, ZenohError> {
    service
        .wiring()
        .subscribes
        .iter()
        .map(|i| {
            Ok((
                i.topic,
                publisher(session, input_key(run, service, i.topic))?,
            ))
        })
        .collect()
}

/// Answers the remote's queries for the run's offer (its scenario and gains).
fn offer_queryable(session: &Session, r: &BridgeRun<'_>) -> Result<Queryable<()>, ZenohError> {
    let offer = serde_json::to_vec(r.offer).expect("an offer serializes");
    let key = scenario_key(r.run, r.service);
    session
        .declare_queryable(key.clone())
        .callback(move |query| {
            let _ = query.reply(query.key_expr().clone(), offer.clone()).wait();
        })
        .wait()
        .map_err(declare(format!("a queryable on {key}")))
}

/// A bridge waiting for its remote, reporting refusals meanwhile, until the run stops or its
/// wait runs out.
struct Waiting<'a, 'r> {
    r: &'a BridgeRun<'r>,
    started: Instant,
    refused: &'a mpsc::Receiver<String>,
    refused_meanwhile: &'a mut Vec<String>,
}

impl Waiting<'_, '_> {
    /// Polls `ready` until it gives a value.
    fn until<T>(
        &mut self,
        mut ready: impl FnMut() -> Result<Option<T>, BridgeError>,
    ) -> Result<T, BridgeError> {
        loop {
            pass_refusals(self.refused, self.r.report, self.refused_meanwhile);
            if let Some(value) = ready()? {
                return Ok(value);
            }
            if !(self.r.going)() {
                return Err(BridgeError::Stopped(self.r.service.name()));
            }
            if self.started.elapsed() >= self.r.wait {
                return Err(never_came(self.r, self.started, self.refused_meanwhile));
            }
            std::thread::sleep(WAIT_POLL);
        }
    }
}

/// Reports each refusal made since the last call, and keeps it.
fn pass_refusals(refused: &mpsc::Receiver<String>, report: &dyn Fn(&str), kept: &mut Vec<String>) {
    while let Ok(why) = refused.try_recv() {
        report(&why);
        kept.push(why);
    }
}

fn never_came(r: &BridgeRun<'_>, started: Instant, refused: &[String]) -> BridgeError {
    BridgeError::NeverCame {
        service: r.service.name(),
        run: run_chunk(r.run),
        key: bridge_key(r.run, r.service),
        namespace: r.namespace.to_string(),
        waited_s: started.elapsed().as_secs_f64(),
        refused: if refused.is_empty() {
            String::new()
        } else {
            format!("; meanwhile {}", refused.join("; "))
        },
    }
}
