//! One attempt at an episode: the reset, the ticks in lockstep or on an absolute schedule,
//! the scheduled faults, and the watch over the services while each tick runs.

use super::faults::{FaultRecord, Scheduled};
use super::link::{Interruption, Supervisor};
use super::rejoin::Rejoin;
use super::status::STATUS_INTERVAL;
use anyhow::anyhow;
use it2track_services::episode_clock::{EpisodeClock, Progress};
use it2track_services::record::EpisodeResult;
use it2track_types::graph::{Sample, Topic};
use it2track_types::messages::{EpisodeReset, TickDone};
use serde_json::json;
use std::time::{Duration, Instant};

/// The longest a tick (and the final tick) may take in all, whatever happens meanwhile.
const TICK_TIMEOUT: Duration = Duration::from_secs(10);
/// How often the services are checked while ticks run, and the longest wait for a tick's
/// completion before they are: the delay until a crash is seen.
const SUPERVISION_SLICE: Duration = Duration::from_millis(5);

/// An episode's time: its ticks on an absolute schedule (paced) or as fast as they complete
/// (lockstep), and the timing it reports.
struct EpisodeTime {
    start: Instant,
    pacing: Option<f64>,
    lateness: Vec<f64>,
    overruns: u64,
    /// The longest a completed tick took, from its tick to its acknowledgement.
    slowest_tick: Duration,
}

impl EpisodeTime {
    fn new(pacing: Option<f64>) -> Self {
        EpisodeTime {
            start: Instant::now(),
            pacing,
            lateness: Vec::new(),
            overruns: 0,
            slowest_tick: Duration::ZERO,
        }
    }

    /// When paced, sleeps until tick `k` is due, noting how late it goes out.
    fn await_tick(&mut self, k: u64) {
        let Some(period) = self.pacing else {
            return;
        };
        let due = self.start + Duration::from_secs_f64(period * k as f64);
        let now = Instant::now();
        if now < due {
            std::thread::sleep(due - now);
        } else if k > 0 {
            self.overruns += 1;
        }
        let late = Instant::now().saturating_duration_since(due);
        self.lateness.push(late.as_secs_f64());
    }

    /// How long tick `k` may take: its deadline, or while a service is away (paced), the
    /// schedule's next tick; a clock already behind it still gives each tick one period, so an
    /// overloaded machine does not run out the episode before the service is back.
    fn deadline(&self, k: u64, tick_deadline: Duration, away: bool) -> Instant {
        match self.pacing {
            Some(period) if away => {
                let due = self.start + Duration::from_secs_f64(period * (k + 1) as f64);
                due.max(Instant::now() + Duration::from_secs_f64(period))
            }
            _ => Instant::now() + tick_deadline,
        }
    }

    fn summary(mut self) -> serde_json::Value {
        let Some(period) = self.pacing else {
            return json!({
                "mode": "lockstep",
                "elapsed_s": self.start.elapsed().as_secs_f64(),
                "slowest_tick_s": self.slowest_tick.as_secs_f64(),
            });
        };
        let lateness = &mut self.lateness;
        lateness.sort_by(f64::total_cmp);
        let pick = |q: f64| {
            lateness
                .get(((lateness.len() as f64 - 1.0) * q).round() as usize)
                .copied()
                .unwrap_or(0.0)
        };
        let timing = json!({"period_s": period, "overruns": self.overruns, "lateness_s": {"p50": pick(0.5), "p99": pick(0.99), "max": pick(1.0)}});
        json!({"mode": "realtime", "timing": timing})
    }
}

impl Supervisor {
    /// One attempt at an episode. A failure of a service that can rejoin (paced only), or of
    /// an external one that may come back, lets the episode go on without it meanwhile.
    pub fn attempt(
        &mut self,
        reset: EpisodeReset,
        steps: u64,
        pacing: Option<f64>,
        tick_deadline: Duration,
        scheduled: &mut [Scheduled],
        faults: &mut Vec<FaultRecord>,
    ) -> Result<(EpisodeResult, serde_json::Value), Interruption> {
        let episode = reset.episode;
        let mut clock = EpisodeClock::new(&reset, steps);
        for sample in clock.opening(reset) {
            self.ports.send(&sample)?;
        }
        let mut rejoin: Option<Rejoin> = None;
        let mut time = EpisodeTime::new(pacing);
        let mut over = false;
        let mut last_sent = 0;
        for k in clock.ticks() {
            time.await_tick(k);
            if let Some(r) = rejoin.take() {
                rejoin = self.advance_rejoin(r, reset, k, faults)?;
            }
            self.fire_scheduled(scheduled, k)?;
            self.ports.send(&Sample::Tick(clock.tick(k)))?;
            self.status.clock_tick = Some(k);
            last_sent = k;
            // While a service is away, the clock keeps its schedule and those ticks are lost.
            let deadline = time.deadline(k, tick_deadline, rejoin.is_some());
            let away = rejoin.as_ref().map(|r| r.slot);
            let sent = Instant::now();
            let done = match self.wait_done(&clock, k, deadline, away) {
                Err(Interruption::Failure(f, at))
                    if pacing.is_some()
                        && rejoin.is_none()
                        && (f.external_hang || self.can_rejoin(&f)) =>
                {
                    let injection = self.injection_of(&f, scheduled);
                    rejoin = Some(self.begin_rejoin(f, at, injection));
                    continue;
                }
                other => other?,
            };
            self.status.episode = episode;
            if done.is_some() {
                time.slowest_tick = time.slowest_tick.max(sent.elapsed());
                self.status.tick = Some(k);
            }
            if self.status_written.elapsed() >= STATUS_INTERVAL {
                self.write_status()?;
            }
            if clock.settle(k, done.as_ref(), rejoin.is_some())? == Progress::Over {
                over = true;
                break;
            }
        }
        // A service that is not back by the end: the episode runs again. An external one may
        // have come back in the last ticks (its data ended the episode early).
        if let Some(r) = rejoin {
            let r = match (r.awaits_external(), over) {
                (true, true) => self.await_external(r, reset, last_sent, faults)?,
                (true, false) => self.advance_rejoin(r, reset, last_sent, faults)?,
                (false, _) => Some(r),
            };
            if let Some(r) = r {
                return Err(Interruption::Failure(r.unfinished(), steps));
            }
        }
        // The final tick may complete after its deadline: wait for the end of the episode.
        if !over
            && self
                .wait_done(&clock, steps, Instant::now() + TICK_TIMEOUT, None)?
                .is_none()
        {
            return Err(anyhow!("episode {episode} did not end within {TICK_TIMEOUT:?}").into());
        }
        let result = self.take_result(episode)?;
        Ok((result, time.summary()))
    }

    /// Injects the scheduled faults due at tick `k`.
    fn fire_scheduled(&mut self, scheduled: &mut [Scheduled], k: u64) -> anyhow::Result<()> {
        for s in scheduled.iter_mut() {
            if s.fault.tick == k && !s.fired {
                self.inject(s.fault)?;
                s.fired = true;
                s.injected_s = Some(super::status::epoch_s());
            }
        }
        Ok(())
    }

    /// The logger's result of `episode`, once received; earlier episodes' are dropped.
    fn take_result(&mut self, episode: u64) -> Result<EpisodeResult, Interruption> {
        self.receive()?;
        let position = self
            .results
            .iter()
            .position(|r| r.episode == episode)
            .ok_or_else(|| anyhow!("episode {episode} ended without the logger's result"))?;
        let result = self.results.swap_remove(position);
        self.results.retain(|r| r.episode > episode);
        Ok(EpisodeResult::from(&result))
    }

    /// An external service whose data ended the episode while it was away: back once its
    /// heartbeat is, which may take up to its heartbeat deadline; `Some` if it is not. The
    /// episode is over: the acknowledgements read meanwhile are not needed.
    fn await_external(
        &mut self,
        mut r: Rejoin,
        reset: EpisodeReset,
        k: u64,
        faults: &mut Vec<FaultRecord>,
    ) -> Result<Option<Rejoin>, Interruption> {
        let patience = Duration::from_millis(self.services.slots[r.slot].spec.deadline_ms);
        let until = Instant::now() + patience;
        loop {
            self.receive()?;
            r = match self.advance_rejoin(r, reset, k, faults)? {
                None => return Ok(None),
                Some(r) if Instant::now() >= until => return Ok(Some(r)),
                Some(r) => r,
            };
            let waited = self.ports.wait_for(Topic::TickDone, SUPERVISION_SLICE);
            if self.ports.should_stop() {
                return Err(anyhow!("interrupted at tick {k}").into());
            }
            waited?;
        }
    }

    /// Waits until the logger completes `tick` of `clock`'s episode, watching the services
    /// (but `away`, which is being handled) meanwhile; `None` if `deadline` passes first.
    fn wait_done(
        &mut self,
        clock: &EpisodeClock,
        tick: u64,
        deadline: Instant,
        away: Option<usize>,
    ) -> Result<Option<TickDone>, Interruption> {
        let start = Instant::now();
        loop {
            // Heartbeats and results are read once per supervision slice.
            let done = if self.supervised.elapsed() >= SUPERVISION_SLICE {
                self.receive()?
            } else {
                self.receive_done()?
            };
            for d in done {
                if clock.completes(&d, tick) {
                    return Ok(Some(d));
                }
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
            if self.supervised.elapsed() >= SUPERVISION_SLICE {
                self.supervised = Instant::now();
                if let Some(f) = self.services.failure(&*self.ports, away)? {
                    return Err(Interruption::Failure(f, tick));
                }
            }
            if start.elapsed() > TICK_TIMEOUT {
                return Err(
                    anyhow!("tick {tick} was not completed within {TICK_TIMEOUT:?}").into(),
                );
            }
            if self.status_written.elapsed() >= STATUS_INTERVAL {
                self.write_status()?;
            }
            // A signal interrupts the wait itself; the stop flag tells it apart from a failure.
            let waited = self.ports.wait_for(Topic::TickDone, SUPERVISION_SLICE);
            if self.ports.should_stop() {
                return Err(anyhow!("interrupted at tick {tick}").into());
            }
            waited?;
        }
    }
}
