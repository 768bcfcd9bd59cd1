//! The supervisor: it isolates a run in its own iceoryx2 namespace, starts the five service
//! processes, drives the clock (lockstep or paced), injects faults, and restarts or awaits a
//! failed service under its policy. By concern: [`isolation`], [`services`] (processes and
//! restart policy), `clock` (an episode attempt), `rejoin` (a paced episode going on without
//! a service), [`faults`] and [`status`].

pub mod child_run;
mod clock;
pub mod faults;
pub mod isolation;
mod link;
mod rejoin;
pub mod services;
pub mod status;
mod transport;

use anyhow::{anyhow, bail, Context, Result};
use faults::{FaultRecord, Scheduled};
use isolation::Isolation;
use it2track_iceoryx2::{Ports, Runtime};
use it2track_services::config::supervision::ProcessFault;
use it2track_services::record::{EpisodeResult, BINARY_FILE, CSV_FILE};
use it2track_types::graph::{Sample, ORCHESTRATOR};
use it2track_types::messages::{EpisodeReset, Tick};
use link::{Interruption, Supervisor};
use services::{Failure, Launch, Services};
use status::{RunStatus, ServiceStatus};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The resolved scenario a driver needs (`IT2TRACK_SCENARIO_JSON`), in the run directory for
/// external drivers.
pub const SCENARIO_FILE: &str = "scenario.json";
/// How long a started service may take to connect.
pub const START_TIMEOUT: Duration = Duration::from_secs(20);
/// How long the orchestrator waits for a tick to complete before it takes the tick as lost
/// (a sample was dropped or refused) and sends the next, unless the scenario says otherwise.
pub const TICK_DEADLINE: Duration =
    Duration::from_millis(it2track_services::config::scenario::DEFAULT_TICK_DEADLINE_MS);

/// A live pipeline: the five services in their own iceoryx2 resources, ready for episodes.
pub struct Pipeline {
    supervisor: Option<Supervisor>,
    isolation: Isolation,
    pub run_dir: PathBuf,
    /// The id the next episode attempt gets; episodes are numbered by the pipeline.
    next_episode: u64,
    /// Every fault the supervisor handled, in order.
    pub faults: Vec<FaultRecord>,
    /// How long a tick may take before it is lost.
    pub tick_deadline: Duration,
    /// The run's id, random: every episode reset carries it, and so do the keys of its remote
    /// services.
    run_id: u64,
    /// How long an external or remote service may take to appear.
    awaited_timeout: Duration,
}

impl Pipeline {
    /// Starts the services and waits until every topic has all its subscribers; external
    /// services are waited for up to `external_timeout`.
    pub fn start(launch: &Launch, run_dir: &Path, external_timeout: Duration) -> Result<Pipeline> {
        for (name, spec) in &launch.services {
            let what = match (spec.remote, spec.ros2.is_some()) {
                (true, _) => "remote, a service on another host,",
                (_, true) => "ros2, a ROS 2 robot as the plant,",
                _ => continue,
            };
            crate::remote::require(&format!("{}: services.{name}.{what}", launch.source))?;
        }
        isolation::clean_dead_runs();
        std::fs::create_dir_all(run_dir)
            .with_context(|| format!("cannot create {}", run_dir.display()))?;
        let run_dir = run_dir.canonicalize()?;
        if let Some(json) = &launch.scenario_json {
            // Before the iceoryx2 config, which an external driver waits for.
            let path = run_dir.join(SCENARIO_FILE);
            std::fs::write(&path, json)
                .with_context(|| format!("cannot write {}", path.display()))?;
        }
        let isolation = Isolation::create(&run_dir)?;
        let run_id = rand::random::<u64>();
        let mut pipeline = Pipeline {
            supervisor: None,
            isolation,
            run_dir,
            next_episode: 0,
            faults: Vec::new(),
            tick_deadline: TICK_DEADLINE,
            run_id,
            awaited_timeout: external_timeout,
        };
        let iox = pipeline.isolation.config_file.clone();
        let rt = Runtime::start(&iox, ORCHESTRATOR.name)?;
        pipeline.isolation.restrict()?;
        let ports = Ports::open(rt, &ORCHESTRATOR)?;
        let services = Services::spawn(launch, &pipeline.run_dir, &iox, run_id)?;
        let external = launch.external();
        if !external.is_empty() {
            eprintln!(
                "waiting for external service(s) {}: load the iceoryx2 config {}",
                external.join(", "),
                iox.display()
            );
        }
        let awaited = launch.awaited();
        let status = RunStatus {
            orchestrator_pid: std::process::id(),
            run_id: pipeline.run_id(),
            run_dir: pipeline.run_dir.clone(),
            iox_config: iox,
            episode: 0,
            tick: None,
            clock_tick: None,
            tick_time_s: 0.0,
            services: services.statuses(),
        };
        let supervisor = pipeline.supervisor.insert(Supervisor {
            ports: Box::new(ports),
            services,
            status,
            status_file: pipeline.isolation.status_file(),
            root: pipeline.isolation.root().to_path_buf(),
            status_written: Instant::now(),
            supervised: Instant::now(),
            results: Vec::new(),
            received: Vec::new(),
        });
        let timeout = if awaited.is_empty() {
            START_TIMEOUT
        } else {
            external_timeout
        };
        supervisor.wait_for_subscribers(timeout, &awaited)?;
        supervisor.write_status()?;
        Ok(pipeline)
    }

    /// The run's iceoryx2 config: other processes load it to join the run's namespace.
    pub fn iox_config(&self) -> &Path {
        &self.isolation.config_file
    }

    /// The run's id as its keys and its status show it: 16 hex digits.
    pub fn run_id(&self) -> String {
        format!("{:016x}", self.run_id)
    }

    /// Every service's pid, restarts and counts.
    pub fn services(&self) -> Vec<ServiceStatus> {
        self.supervisor
            .as_ref()
            .map_or(Vec::new(), |s| s.services.statuses())
    }

    /// Runs one episode: the reset, `steps` step ticks and the final tick, in lockstep or
    /// paced at `pacing` seconds, injecting `faults`. A service that fails is restarted under
    /// its policy and the episode runs again from its start, the interrupted attempt's log
    /// kept beside. Returns the logger's result and the clock's timing, or `None` when a
    /// service that is not required failed for good.
    pub fn episode(
        &mut self,
        reset: EpisodeReset,
        steps: u64,
        pacing: Option<f64>,
        faults: &[ProcessFault],
    ) -> Result<Option<(EpisodeResult, serde_json::Value)>> {
        let mut scheduled = Scheduled::all(faults);
        loop {
            let episode = self.next_episode;
            self.next_episode += 1;
            let attempt = EpisodeReset {
                episode,
                run: self.run_id,
                ..reset
            };
            let tick_deadline = self.tick_deadline;
            let supervisor = self.supervisor.as_mut().expect("a started pipeline");
            match supervisor.attempt(
                attempt,
                steps,
                pacing,
                tick_deadline,
                &mut scheduled,
                &mut self.faults,
            ) {
                Ok(done) => return Ok(Some(done)),
                Err(Interruption::Error(e)) => return Err(e),
                Err(Interruption::Failure(failure, tick)) => {
                    let injection = supervisor.injection_of(&failure, &mut scheduled);
                    if !self.recover(failure, tick, episode, injection)? {
                        return Ok(None);
                    }
                }
            }
        }
    }

    /// [`Pipeline::episode`] without faults, for callers that need the result: an episode
    /// that ended early is an error.
    pub fn complete_episode(
        &mut self,
        reset: EpisodeReset,
        steps: u64,
        pacing: Option<f64>,
    ) -> Result<(EpisodeResult, serde_json::Value)> {
        self.episode(reset, steps, pacing, &[])?.ok_or_else(|| {
            let reason = self.faults.last().map_or(String::new(), |f| {
                format!(": {} {}, {}", f.service, f.cause, f.action)
            });
            anyhow!("the episode ended early{reason}")
        })
    }

    /// Handles `failure` found at `tick` of episode attempt `episode`: keeps the attempt's
    /// log, restarts the service after its delay, or gives up. A restarted service that fails
    /// again before it is back (a remote one that does not join in time) is handled so in
    /// turn, against the same restart budget. False when a service that is not required
    /// failed for good.
    fn recover(
        &mut self,
        mut failure: Failure,
        tick: u64,
        episode: u64,
        injection: Option<faults::Injection>,
    ) -> Result<bool> {
        let attempt_log = self.keep_attempt_log(episode)?;
        let s = self.supervisor.as_mut().expect("a started pipeline");
        let i = failure.slot;
        let name = s.services.slots[i].name;
        let since = |f: &Failure| f.remote_since_s;
        let mut record = FaultRecord {
            ticks_lost: tick,
            attempt_log,
            ..FaultRecord::new(
                name,
                &failure.cause,
                tick,
                injection,
                status::epoch_s(),
                since(&failure),
            )
        };
        // A remote or external service may take as long to be back as it took to appear.
        let timeout = match s.services.slots[i].spec.remote {
            true => self.awaited_timeout.max(START_TIMEOUT),
            false => START_TIMEOUT,
        };
        loop {
            let detected = Instant::now();
            s.services.slots[i].fault = Some(failure.cause.clone());
            s.write_status()?;
            // A hung process is killed; an exited one is reaped.
            s.services.stop_for_good(i);
            if let Err(reason) = s.services.may_restart(&failure) {
                record.action = format!("failed for good: {reason}");
                let required = s.services.slots[i].spec.required;
                self.faults.push(record);
                if required {
                    bail!(
                        "service {name} {} at tick {tick}, and {reason}",
                        failure.cause
                    );
                }
                return Ok(false);
            }
            let delay = s.services.restart_delay(i);
            s.ports.clean_up_dead();
            std::thread::sleep(delay);
            s.services.start(i)?;
            s.services.count_restart(i);
            s.write_status()?;
            match s.await_subscribers(timeout, &[]) {
                Ok(()) => {
                    record.recover_s = Some(detected.elapsed().as_secs_f64());
                    record.action = format!(
                        "restarted after {} ms; the episode runs again from tick 0",
                        delay.as_millis()
                    );
                    self.faults.push(record);
                    s.services.slots[i].fault = None;
                    s.write_status()?;
                    return Ok(true);
                }
                Err(Interruption::Failure(again, _)) if again.slot == i => {
                    record.action = format!(
                        "restarted after {} ms; it failed again before it was back",
                        delay.as_millis()
                    );
                    self.faults.push(record);
                    record = FaultRecord::new(
                        name,
                        &again.cause,
                        tick,
                        None,
                        status::epoch_s(),
                        since(&again),
                    );
                    failure = again;
                }
                Err(Interruption::Failure(other, _)) => bail!(
                    "service {} {}",
                    s.services.slots[other.slot].name,
                    other.cause
                ),
                Err(Interruption::Error(e)) => return Err(e),
            }
        }
    }

    /// Renames the interrupted attempt's tick logs to `ticks.attempt-<episode>.*`; returns
    /// the CSV's new name.
    fn keep_attempt_log(&self, episode: u64) -> Result<Option<String>> {
        let mut kept = None;
        for file in [CSV_FILE, BINARY_FILE] {
            let from = self.run_dir.join(file);
            if !from.exists() {
                continue;
            }
            let to =
                self.run_dir
                    .join(file.replacen("ticks.", &format!("ticks.attempt-{episode}."), 1));
            std::fs::rename(&from, &to)
                .with_context(|| format!("cannot keep {}", from.display()))?;
            if file == CSV_FILE {
                kept = Some(to.display().to_string());
            }
        }
        Ok(kept)
    }
}

impl Pipeline {
    /// Asks every service to leave and returns each one's pid, restarts and final counts: from
    /// its last heartbeat, sent once everything that came before the shutdown is counted.
    pub fn finish(mut self) -> Result<Vec<ServiceStatus>> {
        let Some(mut s) = self.supervisor.take() else {
            return Ok(Vec::new());
        };
        s.ports.send(&Sample::Tick(Tick::SHUTDOWN))?;
        let started = Instant::now();
        while !s.services.all_left() && started.elapsed() < LEAVE_TIMEOUT {
            s.receive().map_err(Interruption::into_error)?;
            std::thread::sleep(Duration::from_millis(5));
        }
        s.receive().map_err(Interruption::into_error)?;
        s.services.reap(LEAVE_TIMEOUT);
        Ok(s.services.statuses())
    }
}

/// How long services may take to leave after the shutdown tick.
const LEAVE_TIMEOUT: Duration = Duration::from_secs(3);

impl Drop for Pipeline {
    /// Asks every service to leave, makes sure they did, and removes the run's resources.
    fn drop(&mut self) {
        if let Some(mut s) = self.supervisor.take() {
            let _ = s.ports.send(&Sample::Tick(Tick::SHUTDOWN));
            s.services.reap(LEAVE_TIMEOUT);
        }
        self.isolation.remove();
    }
}
