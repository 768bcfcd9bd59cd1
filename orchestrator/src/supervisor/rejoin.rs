//! A paced episode that goes on while a service is away: a restarted reference, disturbance
//! injector or controller joins it again at a later tick, and an external service that hung
//! is awaited until its heartbeats come back. The ticks meanwhile are lost.

use super::faults::{FaultRecord, Injection};
use super::link::{Interruption, Supervisor};
use super::services::Failure;
use super::status::epoch_s;
use it2track_types::graph::{Sample, Service};
use it2track_types::messages::{EpisodeReset, Tick, TickKind};
use std::time::{Duration, Instant};

/// How the service comes back.
enum Return {
    /// A replacement starts after `delay` and joins.
    Restart {
        start_at: Instant,
        delay: Duration,
        started: bool,
    },
    /// An external service: it is back when it sends heartbeats again, unless it stays away
    /// past `give_up_at`.
    External { give_up_at: Instant },
}

/// A service away while a paced episode goes on.
pub struct Rejoin {
    pub slot: usize,
    record: FaultRecord,
    detected: Instant,
    way: Return,
}

impl Rejoin {
    /// Whether it waits for an external service to come back by itself.
    pub fn awaits_external(&self) -> bool {
        matches!(self.way, Return::External { .. })
    }

    /// The failure to hand on when the episode ends before the service is back.
    pub fn unfinished(self) -> Failure {
        Failure {
            slot: self.slot,
            cause: format!(
                "{}, and was not back by the episode's end",
                self.record.cause
            ),
            clean_exit: false,
            status: None,
            pid: None,
            external_hang: false,
            remote_since_s: None,
        }
    }
}

impl Supervisor {
    /// Whether a failed service can rejoin the running episode rather than restart it.
    pub fn can_rejoin(&mut self, failure: &Failure) -> bool {
        Service::from_name(self.services.slots[failure.slot].name)
            .is_some_and(|s| s.wiring().rejoinable)
            && self.services.may_restart(failure).is_ok()
    }

    /// Starts the rejoin of a failed service, or the wait for a hung external one.
    pub fn begin_rejoin(
        &mut self,
        failure: Failure,
        tick: u64,
        injection: Option<Injection>,
    ) -> Rejoin {
        let detected = Instant::now();
        let i = failure.slot;
        self.services.slots[i].fault = Some(failure.cause.clone());
        let record = FaultRecord::new(
            self.services.slots[i].name,
            &failure.cause,
            tick,
            injection,
            epoch_s(),
            failure.remote_since_s,
        );
        let way = if failure.external_hang {
            let window = Duration::from_secs_f64(self.services.slots[i].spec.restart_window_s);
            Return::External {
                give_up_at: detected + window,
            }
        } else {
            self.services.stop_for_good(i);
            self.ports.clean_up_dead();
            let delay = self.services.restart_delay(i);
            Return::Restart {
                start_at: detected + delay,
                delay,
                started: false,
            }
        };
        Rejoin {
            slot: i,
            record,
            detected,
            way,
        }
    }

    /// Moves a rejoin on before tick `k` is sent: starts the replacement once its delay is
    /// over, and once it is connected sends it the episode's reset and a join tick; or sees an
    /// external service back. Returns the rejoin if it is still under way.
    pub fn advance_rejoin(
        &mut self,
        mut r: Rejoin,
        reset: EpisodeReset,
        k: u64,
        faults: &mut Vec<FaultRecord>,
    ) -> Result<Option<Rejoin>, Interruption> {
        let action = match &mut r.way {
            Return::Restart {
                start_at,
                delay,
                started,
            } => {
                if !*started && Instant::now() >= *start_at {
                    self.services.start(r.slot)?;
                    self.services.count_restart(r.slot);
                    *started = true;
                }
                if !*started
                    || self
                        .ports
                        .missing_subscribers(&self.services.running())?
                        .is_some()
                {
                    return Ok(Some(r));
                }
                self.ports.send(&Sample::Episode(Box::new(reset)))?;
                self.ports
                    .send(&Sample::Tick(Tick::new(reset.episode, k, TickKind::Join)))?;
                format!(
                    "restarted after {} ms; rejoined the episode at tick {k}",
                    delay.as_millis()
                )
            }
            Return::External { give_up_at } => {
                let back = self.services.slots[r.slot]
                    .last_heartbeat()
                    .is_some_and(|at| at > r.detected);
                if !back {
                    if Instant::now() < *give_up_at {
                        return Ok(Some(r));
                    }
                    let slot = &self.services.slots[r.slot];
                    let failure = Failure {
                        slot: r.slot,
                        cause: format!(
                            "{}, and did not come back within {} s (restart_window_s)",
                            r.record.cause, slot.spec.restart_window_s
                        ),
                        clean_exit: false,
                        status: None,
                        pid: None,
                        external_hang: false,
                        remote_since_s: None,
                    };
                    return Err(Interruption::Failure(failure, k));
                }
                format!(
                    "came back at tick {k} (an external service is not restarted; it went on with the episode)"
                )
            }
        };
        r.record.recover_s = Some(r.detected.elapsed().as_secs_f64());
        r.record.ticks_lost = k - r.record.tick;
        r.record.action = action;
        faults.push(r.record);
        self.services.slots[r.slot].fault = None;
        self.write_status()?;
        Ok(None)
    }
}
