//! The supervisor's live connection to a run: its ports, the service processes and the
//! status it publishes; what it receives, and what it signals.

use super::faults::{seen_signal, take_note, take_scheduled, Injection, Scheduled};
use super::services::{Failure, Services};
use super::status::{RunStatus, STATUS_INTERVAL};
use super::transport::RunTransport;
use anyhow::{anyhow, Result};
use it2track_services::config::supervision::{FaultAction, ProcessFault};
use it2track_types::graph::{participants, Sample, Topic};
use it2track_types::messages::{EpisodeResultMsg, TickDone};
use nix::sys::signal::Signal;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Why an episode attempt stopped early.
pub enum Interruption {
    /// A service failed (at the tick given): the supervisor takes over.
    Failure(Failure, u64),
    Error(anyhow::Error),
}

impl Interruption {
    /// The interruption as an error, where no failure can be handled.
    pub fn into_error(self) -> anyhow::Error {
        match self {
            Interruption::Error(e) => e,
            Interruption::Failure(f, tick) => anyhow::anyhow!("{} at tick {tick}", f.cause),
        }
    }
}

impl<E: Into<anyhow::Error>> From<E> for Interruption {
    fn from(e: E) -> Self {
        Interruption::Error(e.into())
    }
}

/// The supervisor's connection to a running pipeline: its ports, the service processes and
/// the status it publishes for `ps`.
pub struct Supervisor {
    pub ports: Box<dyn RunTransport>,
    pub services: Services,
    pub status: RunStatus,
    pub status_file: PathBuf,
    /// Where `it2track fault` leaves its notes.
    pub root: PathBuf,
    pub status_written: Instant,
    /// When the services were last checked.
    pub supervised: Instant,
    /// Episode results received and not yet claimed.
    pub results: Vec<EpisodeResultMsg>,
    /// Samples received by the last [`Supervisor::receive`], kept to reuse the allocation.
    pub received: Vec<Sample>,
}

impl Supervisor {
    /// Waits until every topic has all its subscribers; `external` names the services
    /// someone else starts, for the messages. A service that fails meanwhile is an error
    /// naming it.
    pub fn wait_for_subscribers(&mut self, timeout: Duration, external: &[&str]) -> Result<()> {
        self.await_subscribers(timeout, external)
            .map_err(|i| match i {
                Interruption::Failure(f, _) => {
                    anyhow!("service {} {}", self.services.slots[f.slot].name, f.cause)
                }
                Interruption::Error(e) => e,
            })
    }

    /// [`Supervisor::wait_for_subscribers`], handing a service's failure back; the status is
    /// kept current meanwhile.
    pub fn await_subscribers(
        &mut self,
        timeout: Duration,
        external: &[&str],
    ) -> Result<(), Interruption> {
        let deadline = Instant::now() + timeout;
        let waiting = if external.is_empty() {
            String::new()
        } else {
            format!(
                " while waiting for external service(s) {}",
                external.join(", ")
            )
        };
        while let Some((topic, have, need)) =
            self.ports.missing_subscribers(&self.services.running())?
        {
            if self.ports.should_stop() {
                return Err(anyhow!("interrupted during start-up{waiting}").into());
            }
            // Heartbeats of the services already up keep them from looking hung meanwhile;
            // acknowledgements of an interrupted episode are stale.
            self.receive()?;
            if let Some(f) = self.services.failure(&*self.ports, None)? {
                return Err(Interruption::Failure(f, 0));
            }
            if self.status_written.elapsed() >= STATUS_INTERVAL {
                self.write_status()?;
            }
            if Instant::now() > deadline {
                let absent: Vec<&str> = participants()
                    .filter(|w| w.input(topic).is_some())
                    .map(|w| w.name)
                    .filter(|n| external.contains(n))
                    .collect();
                return Err(anyhow!(
                    "{}: only {have} of {need} subscribers connected within {:.0} s{}",
                    topic.name(),
                    timeout.as_secs_f64(),
                    if absent.is_empty() {
                        String::new()
                    } else {
                        format!(" (not connected: {})", absent.join(", "))
                    }
                )
                .into());
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Ok(())
    }

    pub fn write_status(&mut self) -> Result<()> {
        self.status.services = self.services.statuses();
        self.status.write(&self.status_file)?;
        self.status_written = Instant::now();
        Ok(())
    }

    /// Takes in what came: acknowledgements are returned, results kept, heartbeats noted.
    pub fn receive(&mut self) -> Result<Vec<TickDone>, Interruption> {
        let mut received = std::mem::take(&mut self.received);
        self.ports.receive(&mut received)?;
        let mut done = Vec::new();
        let mut beats = Vec::new();
        for sample in received.drain(..) {
            match sample {
                Sample::TickDone(d) => done.push(d),
                Sample::EpisodeResult(r) => self.results.push(*r),
                Sample::Heartbeat(b) => beats.push(b),
                other => {
                    return Err(anyhow!(
                        "the orchestrator received a sample on {}",
                        other.topic().name()
                    )
                    .into())
                }
            }
        }
        self.received = received;
        self.services.note_heartbeats(&beats);
        Ok(done)
    }

    /// Takes in the acknowledgements alone; heartbeats and results wait for [`Supervisor::receive`].
    pub fn receive_done(&mut self) -> Result<Vec<TickDone>, Interruption> {
        let mut received = std::mem::take(&mut self.received);
        self.ports.receive_from(Topic::TickDone, &mut received)?;
        let done = received
            .drain(..)
            .filter_map(|s| match s {
                Sample::TickDone(d) => Some(d),
                _ => None,
            })
            .collect();
        self.received = received;
        Ok(done)
    }

    pub fn inject(&mut self, fault: &ProcessFault) -> anyhow::Result<()> {
        let i = self
            .services
            .index(&fault.service)
            .ok_or_else(|| anyhow!("no service {}", fault.service))?;
        let signal = match fault.action {
            FaultAction::Kill => Signal::SIGKILL,
            FaultAction::Stop => Signal::SIGSTOP,
        };
        self.services.signal(i, signal)
    }

    /// The fault behind `failure`, if it was one: scheduled, sent by `it2track fault`, or a
    /// signal from outside seen in the exit status or the process state.
    pub fn injection_of(
        &mut self,
        failure: &Failure,
        scheduled: &mut [Scheduled],
    ) -> Option<Injection> {
        let name = self.services.slots[failure.slot].name;
        take_scheduled(scheduled, name)
            .or_else(|| failure.pid.and_then(|pid| take_note(&self.root, name, pid)))
            .or_else(|| failure.pid.and_then(|pid| seen_signal(failure.status, pid)))
    }
}
