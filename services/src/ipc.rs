//! The iceoryx2 plumbing every service shares: start-up with the run's config, typed
//! inputs and outputs, and the wait loop. Written once; the services supply step logic.

use iceoryx2::port::{
    listener::Listener, notifier::Notifier, publisher::Publisher, subscriber::Subscriber,
};
use iceoryx2::prelude::*;
use it2track_types::messages::{open_topic, tick_kind, topics, Tick};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// How often a waiting service checks its stop flag and its parent.
const POLL: Duration = Duration::from_millis(50);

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

impl Runtime {
    /// Loads the run config, installs the SIGINT/SIGTERM flag and creates the node.
    pub fn start(iox_config: &Path, name: &str) -> Result<Runtime, String> {
        set_log_level(LogLevel::Warn);
        let config = load_run_config(iox_config)?;
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
            .map_err(|e| format!("cannot install the signal handler: {e}"))?;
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
            parent: std::os::unix::process::parent_id(),
        })
    }

    /// True once SIGINT/SIGTERM arrived or the parent (the orchestrator) is gone.
    pub fn should_stop(&self) -> bool {
        self.stop.load(Ordering::SeqCst) || std::os::unix::process::parent_id() != self.parent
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

/// A topic this process subscribes to.
pub struct Input<T: Payload> {
    subscriber: Subscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
}

impl<T: Payload> Input<T> {
    pub fn open(rt: &Runtime, name: &str) -> Result<Self, String> {
        let topic = open_topic::<T>(&rt.node, name)?;
        Ok(Input {
            subscriber: topic
                .data
                .subscriber_builder()
                .buffer_size(it2track_types::messages::SUBSCRIBER_BUFFER)
                .create()
                .map_err(|e| format!("{name}: cannot create subscriber: {e:?}"))?,
            listener: topic
                .event
                .listener_builder()
                .create()
                .map_err(|e| format!("{name}: cannot create listener: {e:?}"))?,
        })
    }

    /// Everything received since the last call, oldest first.
    pub fn drain(&self) -> Result<Vec<T>, String> {
        self.listener
            .try_wait(|_| {})
            .map_err(|e| format!("listener failed: {e:?}"))?;
        let mut out = Vec::new();
        while let Some(sample) = self
            .subscriber
            .receive()
            .map_err(|e| format!("receive failed: {e:?}"))?
        {
            out.push(*sample.payload());
        }
        Ok(out)
    }

    /// Waits up to `timeout` for a wake-up on this input alone.
    pub fn wait(&self, timeout: Duration) -> Result<(), String> {
        self.listener
            .timed_wait(|_| {}, timeout)
            .map(|_| ())
            .map_err(|e| format!("wait failed: {e:?}"))
    }

    pub fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }
}

/// Rejects a sample from another episode or out of order, naming it.
pub fn check_order(
    service: &str,
    topic: &str,
    expected: &mut u64,
    episode: u64,
    tick: u64,
) -> Result<(), String> {
    if episode != 0 || tick != *expected {
        return Err(format!(
            "{service}: {topic}: expected episode 0 tick {expected}, got episode {episode} tick {tick}"
        ));
    }
    *expected += 1;
    Ok(())
}

/// The service loop. It sleeps until the clock or another input wakes the process (or
/// `POLL` passes), checks the clock's ticks for order, and hands the step and final
/// ticks to `on_wake`, which drains its other inputs and acts. It ends on a shutdown
/// tick, a signal, or a lost parent.
pub fn serve(
    rt: &Runtime,
    service: &str,
    ticks: &Input<Tick>,
    inputs: &[&Listener<ipc::Service>],
    mut on_wake: impl FnMut(&[Tick]) -> Result<(), String>,
) -> Result<(), String> {
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| format!("cannot create waitset: {e:?}"))?;
    let _guards = std::iter::once(ticks.listener())
        .chain(inputs.iter().copied())
        .map(|l| waitset.attach_notification(l))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| format!("cannot attach listener: {e:?}"))?;
    let mut expected = 0;
    loop {
        waitset
            .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, POLL)
            .map_err(|e| format!("wait failed: {e:?}"))?;
        if rt.should_stop() {
            return Ok(());
        }
        let received = ticks.drain()?;
        let shutdown = received.iter().position(|t| t.kind == tick_kind::SHUTDOWN);
        let steps = &received[..shutdown.unwrap_or(received.len())];
        for t in steps {
            check_order(service, topics::TICK, &mut expected, t.episode, t.tick)?;
        }
        on_wake(steps)?;
        if shutdown.is_some() {
            return Ok(());
        }
    }
}
