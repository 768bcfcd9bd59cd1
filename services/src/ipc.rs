//! The iceoryx2 plumbing every service shares: start-up with the run's config, typed
//! inputs and outputs, and the wait loop. Written once; the services supply step logic.

use crate::validate::Rejections;
use iceoryx2::port::{
    listener::{Listener, ListenerWaitError},
    notifier::Notifier,
    publisher::Publisher,
    subscriber::Subscriber,
};
use iceoryx2::prelude::*;
use it2track_types::messages::{
    open_topic, tick_kind, topics, EpisodeReset, Heartbeat, Tick, HEARTBEAT_INTERVAL_MS,
    SERVICE_NAMES,
};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

/// Set once SIGINT or SIGTERM arrives; the handler is installed on first use.
pub fn stop_flag() -> Result<Arc<AtomicBool>, String> {
    static FLAG: OnceLock<Result<Arc<AtomicBool>, String>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
            .map_err(|e| format!("cannot install the signal handler: {e}"))?;
        Ok(stop)
    })
    .clone()
}

/// How often a waiting service checks its stop flag and its parent.
const POLL: Duration = Duration::from_millis(50);

/// How long a waiting process polls its inputs, yielding the CPU, before it blocks: a
/// blocking wake-up costs 8-14 us per hop, a poll about 1 us.
const SPIN: Duration = Duration::from_micros(100);

/// A yield that keeps the process off the CPU this long means other work holds it: polling
/// then costs a time slice per wake-up, so the process stops polling for [`CONTENDED_FOR`].
const CONTENDED_YIELD: Duration = Duration::from_micros(300);
/// How long a process sleeps at once, without polling, after it found the CPU contended.
const CONTENDED_FOR: Duration = Duration::from_millis(20);

thread_local! {
    /// Until when this thread sleeps at once instead of polling.
    static CONTENDED_UNTIL: std::cell::Cell<Option<Instant>> = const { std::cell::Cell::new(None) };
}

/// Polls `ready`, yielding between polls, for at most [`SPIN`]; does not poll while the CPU
/// is contended.
fn spin_until(ready: impl Fn() -> bool) -> bool {
    let start = Instant::now();
    if CONTENDED_UNTIL.get().is_some_and(|until| start < until) {
        return ready();
    }
    let end = start + SPIN;
    loop {
        if ready() {
            return true;
        }
        let before = Instant::now();
        if before >= end {
            return false;
        }
        std::thread::yield_now();
        if before.elapsed() > CONTENDED_YIELD {
            CONTENDED_UNTIL.set(Some(Instant::now() + CONTENDED_FOR));
            return ready();
        }
    }
}

/// One process's connection to the run.
pub struct Runtime {
    pub node: Node<ipc::Service>,
    pub config: Config,
    stop: Arc<AtomicBool>,
    parent: u32,
}

/// Loads the run's iceoryx2 config as the global one, before anything else touches it.
pub fn load_run_config(path: &Path) -> Result<Config, String> {
    let text = path
        .to_str()
        .ok_or_else(|| format!("{}: not a UTF-8 path", path.display()))?;
    let file = FilePath::new(text.as_bytes()).map_err(|e| format!("{text}: {e:?}"))?;
    Config::setup_global_config_from_file(&file)
        .cloned()
        .map_err(|e| format!("{text}: cannot load the iceoryx2 config: {e:?}"))
}

/// Environment variable with the pid of the orchestrator that started this process.
pub const ORCHESTRATOR_PID_VAR: &str = "IT2TRACK_ORCHESTRATOR_PID";

/// The process whose exit ends this one: the orchestrator named in the environment (so a
/// child that starts after its orchestrator died notices), else the parent at start.
fn orchestrator_pid() -> u32 {
    std::env::var(ORCHESTRATOR_PID_VAR)
        .ok()
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(std::os::unix::process::parent_id)
}

impl Runtime {
    /// Loads the run config, installs the SIGINT/SIGTERM flag and creates the node.
    pub fn start(iox_config: &Path, name: &str) -> Result<Runtime, String> {
        set_log_level(LogLevel::Warn);
        let config = load_run_config(iox_config)?;
        let stop = stop_flag()?;
        let node = NodeBuilder::new()
            .name(&NodeName::new(name).map_err(|e| format!("node name {name}: {e:?}"))?)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| format!("cannot create node {name}: {e:?}"))?;
        Ok(Runtime {
            node,
            config,
            stop,
            parent: orchestrator_pid(),
        })
    }

    /// True once SIGINT/SIGTERM arrived or the parent (the orchestrator) is gone.
    pub fn should_stop(&self) -> bool {
        self.stop_requested() || std::os::unix::process::parent_id() != self.parent
    }

    /// True once SIGINT/SIGTERM arrived.
    pub fn stop_requested(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }
}

/// What a topic may carry.
pub trait Payload: std::fmt::Debug + ZeroCopySend + Copy + 'static {}
impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> Payload for T {}

/// A topic this process publishes: samples go out, then the subscribers are woken.
pub struct Output<T: Payload> {
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
}

impl<T: Payload> Output<T> {
    pub fn open(rt: &Runtime, name: &str) -> Result<Self, String> {
        let topic = open_topic::<T>(&rt.node, name)?;
        Ok(Output {
            publisher: topic
                .data
                .publisher_builder()
                .create()
                .map_err(|e| format!("{name}: cannot create publisher: {e:?}"))?,
            notifier: topic
                .event
                .notifier_builder()
                .create()
                .map_err(|e| format!("{name}: cannot create notifier: {e:?}"))?,
        })
    }

    pub fn send(&self, value: T) -> Result<(), String> {
        self.publisher
            .send_copy(value)
            .map_err(|e| format!("send failed: {e:?}"))?;
        self.notifier
            .notify()
            .map_err(|e| format!("notify failed: {e:?}"))?;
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
    pub fn open(rt: &Runtime, name: &str) -> Result<Self, String> {
        Self::create(rt, name, true)
    }

    /// An input read only when something else wakes the process.
    pub fn open_passive(rt: &Runtime, name: &str) -> Result<Self, String> {
        Self::create(rt, name, false)
    }

    fn create(rt: &Runtime, name: &str, waking: bool) -> Result<Self, String> {
        let topic = open_topic::<T>(&rt.node, name)?;
        let listener = waking
            .then(|| topic.event.listener_builder().create())
            .transpose()
            .map_err(|e| format!("{name}: cannot create listener: {e:?}"))?;
        Ok(Input {
            subscriber: topic
                .data
                .subscriber_builder()
                .buffer_size(it2track_types::messages::SUBSCRIBER_BUFFER)
                .create()
                .map_err(|e| format!("{name}: cannot create subscriber: {e:?}"))?,
            listener,
        })
    }

    /// Everything received since the last call, oldest first. Pending notifications stay:
    /// while one is pending, further notifies cost the publisher no system call.
    pub fn drain(&self) -> Result<Vec<T>, String> {
        let mut out = Vec::new();
        self.drain_into(&mut out)?;
        Ok(out)
    }

    /// Appends everything received since the last call to `out`, oldest first.
    pub fn drain_into(&self, out: &mut Vec<T>) -> Result<(), String> {
        while let Some(sample) = self
            .subscriber
            .receive()
            .map_err(|e| format!("receive failed: {e:?}"))?
        {
            out.push(*sample.payload());
        }
        Ok(())
    }

    /// Waits up to `timeout` for samples on this input alone: polls briefly, then blocks.
    pub fn wait(&self, timeout: Duration) -> Result<(), String> {
        let listener = self.waking_listener()?;
        if spin_until(|| self.has_samples()) || !sleep_is_safe(&[self])? {
            return Ok(());
        }
        match listener.timed_wait(|_| {}, timeout) {
            // A signal cut the wait short; the caller's loop checks its stop flag, which the
            // signal-handling thread may set a moment later.
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
            Err(e) => Err(format!("wait failed: {e:?}")),
        }
    }
}

/// An input a process can poll and sleep on.
pub trait Waitable {
    /// The listener to sleep on, or an error for a passive input.
    fn waking_listener(&self) -> Result<&Listener<ipc::Service>, String>;
    /// True when a sample is waiting (or the check itself failed: the drain will say why).
    fn has_samples(&self) -> bool;
}

impl<T: Payload> Waitable for Input<T> {
    fn waking_listener(&self) -> Result<&Listener<ipc::Service>, String> {
        self.listener
            .as_ref()
            .ok_or_else(|| "a passive input cannot wake the process".to_string())
    }

    fn has_samples(&self) -> bool {
        self.subscriber.has_samples().unwrap_or(true)
    }
}

/// Clears the inputs' pending notifications before the process sleeps, then checks again:
/// a sample that came meanwhile is seen now, and every later one notifies afresh. False
/// when samples are waiting (do not sleep).
fn sleep_is_safe(inputs: &[&dyn Waitable]) -> Result<bool, String> {
    for input in inputs {
        input
            .waking_listener()?
            .try_wait(|_| {})
            .map_err(|e| format!("listener failed: {e:?}"))?;
    }
    Ok(!inputs.iter().any(|i| i.has_samples()))
}

/// Calls `on_wake` whenever an input has samples, and at least every `POLL`, until it
/// returns `false`, a signal arrives or the parent is gone. Between wake-ups it polls the
/// inputs for [`SPIN`], then sleeps on their events.
pub fn wait_loop(
    rt: &Runtime,
    inputs: &[&dyn Waitable],
    mut on_wake: impl FnMut() -> Result<bool, String>,
) -> Result<(), String> {
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| format!("cannot create waitset: {e:?}"))?;
    let listeners = inputs
        .iter()
        .map(|i| i.waking_listener())
        .collect::<Result<Vec<_>, _>>()?;
    let _guards = listeners
        .iter()
        .map(|l| waitset.attach_notification(*l))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| format!("cannot attach listener: {e:?}"))?;
    loop {
        let ready = || inputs.iter().any(|i| i.has_samples());
        if !spin_until(ready) && sleep_is_safe(inputs)? {
            // A signal interrupts the wait itself; the stop flag tells it apart from a failure.
            let waited =
                waitset.wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, POLL);
            if rt.should_stop() {
                return Ok(());
            }
            waited.map_err(|e| format!("wait failed: {e:?}"))?;
        }
        // The parent is checked when the process sleeps; a busy process checks the flag alone.
        if rt.stop_requested() || !on_wake()? {
            return Ok(());
        }
    }
}

/// Sends this service's heartbeats: one at least every [`HEARTBEAT_INTERVAL_MS`] / 2 of
/// activity, and one whenever its counts change.
struct HeartbeatSender {
    output: Output<Heartbeat>,
    beat: Heartbeat,
    sent: Option<Instant>,
}

impl HeartbeatSender {
    fn open(rt: &Runtime, service: &str) -> Result<Self, String> {
        let index = SERVICE_NAMES
            .iter()
            .position(|n| *n == service)
            .ok_or_else(|| format!("unknown service {service:?}"))?;
        Ok(HeartbeatSender {
            output: Output::open(rt, topics::HEARTBEAT)?,
            beat: Heartbeat {
                service: index as u32,
                pid: std::process::id(),
                episode: u64::MAX,
                count: 0,
                rejected: 0,
                missing: 0,
            },
            sent: None,
        })
    }

    /// Sends a heartbeat when one is due or the counts changed.
    fn beat(&mut self, episode: Option<u64>, counts: Rejections) -> Result<(), String> {
        let due = Duration::from_millis(HEARTBEAT_INTERVAL_MS / 2);
        let episode = episode.unwrap_or(u64::MAX);
        let changed = (self.beat.episode, self.beat.rejected, self.beat.missing)
            != (episode, counts.rejected, counts.missing);
        if !changed && self.sent.is_some_and(|t| t.elapsed() < due) {
            return Ok(());
        }
        self.beat.episode = episode;
        self.beat.rejected = counts.rejected;
        self.beat.missing = counts.missing;
        self.beat.count += 1;
        self.sent = Some(Instant::now());
        self.output.send(self.beat)
    }
}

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
    /// A new episode starts; it must be later than the current one.
    pub fn reset(&mut self, service: &str, episode: u64) -> Result<(), String> {
        self.reset_from(service, episode, 0)
    }

    /// Enters `episode` at tick `next` (a service joining a running episode).
    pub fn reset_from(&mut self, service: &str, episode: u64, next: u64) -> Result<(), String> {
        if self.episode.is_some_and(|e| episode <= e) {
            return Err(format!(
                "{service}: reset to episode {episode}, which is not after episode {}",
                self.episode.unwrap_or_default()
            ));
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
    pub fn admit(
        &mut self,
        service: &str,
        topic: &str,
        episode: u64,
        tick: u64,
    ) -> Result<Admit, String> {
        match self.episode {
            Some(current) if episode < current => Ok(Admit::Stale),
            Some(current) if episode == current && tick >= self.next => {
                let missing = tick - self.next;
                self.next = tick + 1;
                Ok(Admit::Current { missing })
            }
            Some(current) if episode == current => Ok(Admit::OutOfOrder),
            current => Err(format!(
                "{service}: {topic}: expected episode {} tick {}, got episode {episode} tick {tick}",
                current.map_or("(none yet: no reset)".to_string(), |e| e.to_string()),
                self.next
            )),
        }
    }
}

/// What the clock asks of a service, in order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ClockEvent {
    /// An episode begins for this service with these settings, at the given tick (0, or
    /// later for a service joining a running episode).
    Reset(EpisodeReset, u64),
    /// A step or final tick of the current episode.
    Tick(Tick),
}

/// The service loop. It sleeps until its inputs (the clock, for a service without other
/// inputs) wake the process or `POLL` passes, checks the clock's ticks for order, pairs each reset tick with its
/// [`EpisodeReset`], and hands the events to `on_wake`, which drains its other inputs and
/// acts. It ends on a shutdown tick, a signal, or a lost parent.
pub fn serve(
    rt: &Runtime,
    service: &str,
    inputs: &[&dyn Waitable],
    mut on_wake: impl FnMut(&[ClockEvent], &mut Rejections) -> Result<(), String>,
) -> Result<(), String> {
    let resets = Input::<EpisodeReset>::open_passive(rt, topics::EPISODE)?;
    // `inputs` are what wake the service; with none, the clock does. A data-driven service
    // reads the clock when its data wakes it (a tick precedes the data it causes).
    let clock_wakes = inputs.is_empty();
    let ticks = if clock_wakes {
        Input::<Tick>::open(rt, topics::TICK)?
    } else {
        Input::<Tick>::open_passive(rt, topics::TICK)?
    };
    let clock_only: [&dyn Waitable; 1] = [&ticks];
    let all = if clock_wakes { &clock_only[..] } else { inputs };
    let mut clock = Sequence::default();
    let mut announced: Vec<EpisodeReset> = Vec::new();
    let (mut received, mut events) = (Vec::new(), Vec::new());
    let mut heartbeat = HeartbeatSender::open(rt, service)?;
    let mut counts = Rejections::default();
    heartbeat.beat(None, counts)?;
    wait_loop(rt, all, || {
        received.clear();
        events.clear();
        ticks.drain_into(&mut received)?;
        let mut shutdown = false;
        for &t in &received {
            match t.kind {
                tick_kind::SHUTDOWN => {
                    shutdown = true;
                    break;
                }
                tick_kind::JOIN if clock.episode().is_some_and(|e| e >= t.episode) => {
                    // Already in the episode: drop the reset sent again for the joiner.
                    announced.extend(resets.drain()?);
                    announced.retain(|r| r.episode > t.episode);
                }
                tick_kind::RESET | tick_kind::JOIN => {
                    announced.extend(resets.drain()?);
                    let position = announced
                        .iter()
                        .position(|r| r.episode == t.episode)
                        .ok_or_else(|| {
                            format!("{service}: reset tick for episode {} without its episode reset sample", t.episode)
                        })?;
                    let reset = announced.swap_remove(position);
                    announced.retain(|r| r.episode > t.episode);
                    let from = if t.kind == tick_kind::JOIN { t.tick } else { 0 };
                    clock.reset_from(service, t.episode, from)?;
                    counts = Rejections::default();
                    events.push(ClockEvent::Reset(reset, from));
                }
                // A restarted process sees the running episode's ticks before its join tick.
                tick_kind::STEP | tick_kind::FINAL if clock.episode().is_none() => {}
                tick_kind::STEP | tick_kind::FINAL => {
                    let admit = clock.admit(service, topics::TICK, t.episode, t.tick)?;
                    if matches!(admit, Admit::Current { .. }) {
                        events.push(ClockEvent::Tick(t));
                    }
                }
                other => {
                    return Err(format!(
                        "{service}: {}: unknown tick kind {other}",
                        topics::TICK
                    ))
                }
            }
        }
        on_wake(&events, &mut counts)?;
        heartbeat.beat(clock.episode(), counts)?;
        Ok(!shutdown)
    })
}
