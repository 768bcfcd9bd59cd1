//! How a process waits for its inputs: it polls them for up to [`SPIN`], yielding the CPU,
//! then sleeps on their events; a process that finds the CPU contended sleeps at once.

use crate::{Runtime, TransportError};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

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
pub(crate) fn spin_until(ready: impl Fn() -> bool) -> bool {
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

/// An input a process can poll and sleep on.
pub trait Waitable {
    /// The listener to sleep on, or an error for a passive input.
    fn waking_listener(&self) -> Result<&Listener<ipc::Service>, TransportError>;
    /// True when a sample is waiting (or the check itself failed: the drain will say why).
    fn has_samples(&self) -> bool;
}

/// Clears the inputs' pending notifications before the process sleeps, then checks again:
/// a sample that came meanwhile is seen now, and every later one notifies afresh. False
/// when samples are waiting (do not sleep).
pub(crate) fn sleep_is_safe(inputs: &[&dyn Waitable]) -> Result<bool, TransportError> {
    for input in inputs {
        input
            .waking_listener()?
            .try_wait(|_| {})
            .map_err(|e| TransportError(format!("listener failed: {e:?}")))?;
    }
    Ok(!inputs.iter().any(|i| i.has_samples()))
}

/// Polls `inputs`, then sleeps on `waitset` (to which their listeners are attached) up to
/// `timeout`; true when it slept. A signal interrupts the sleep itself; the caller's stop
/// flag tells it apart from a failure.
pub(crate) fn wait_on(
    waitset: &WaitSet<ipc::Service>,
    inputs: &[&dyn Waitable],
    timeout: Duration,
) -> Result<bool, TransportError> {
    let ready = || inputs.iter().any(|i| i.has_samples());
    if spin_until(ready) || !sleep_is_safe(inputs)? {
        return Ok(false);
    }
    waitset
        .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, timeout)
        .map(|_| true)
        .map_err(|e| TransportError(format!("wait failed: {e:?}")))
}

/// A wait set that sleeps without iceoryx2's signal handling.
pub(crate) fn waitset() -> Result<WaitSet<ipc::Service>, TransportError> {
    WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| TransportError(format!("cannot create waitset: {e:?}")))
}

/// Calls `on_wake` whenever an input has samples, and at least every `poll`, until it
/// returns `false`, a signal arrives or the parent is gone.
pub fn wait_loop(
    rt: &Runtime,
    inputs: &[&dyn Waitable],
    poll: Duration,
    mut on_wake: impl FnMut() -> Result<bool, TransportError>,
) -> Result<(), TransportError> {
    let waitset = waitset()?;
    let listeners = inputs
        .iter()
        .map(|i| i.waking_listener())
        .collect::<Result<Vec<_>, _>>()?;
    let _guards = listeners
        .iter()
        .map(|l| waitset.attach_notification(*l))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| TransportError(format!("cannot attach listener: {e:?}")))?;
    loop {
        let waited = wait_on(&waitset, inputs, poll);
        if !matches!(waited, Ok(false)) && rt.should_stop() {
            return Ok(());
        }
        waited?;
        // The parent is checked when the process sleeps; a busy process checks the flag alone.
        if rt.stop_requested() || !on_wake()? {
            return Ok(());
        }
    }
}
