//! `it2track run`: the orchestrator. It isolates the run in its own iceoryx2 prefix,
//! starts the five service processes, drives the clock and collects the result.

use crate::isolation::Isolation;
use anyhow::{anyhow, bail, Context, Result};
use iceoryx2::prelude::*;
use it2track_services::config::supervision::{
    FaultAction, ProcessFault, RestartPolicy, ServiceSpec,
};
use it2track_services::ipc::{Input, Output, Payload, Runtime, ORCHESTRATOR_PID_VAR};
use it2track_services::processes::SERVICES;
use it2track_services::sim::EpisodeResult;
use it2track_types::messages::{
    open_topic, tick_kind, topics, ControlMsg, EpisodeReset, EpisodeResultMsg, Heartbeat, PoseMsg,
    ReferenceMsg, Tick, TickDone, WheelMsg,
};
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use serde_json::json;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// How long a service may take to connect, and a tick to complete.
const START_TIMEOUT: Duration = Duration::from_secs(20);
/// How long the orchestrator waits for external (hardware) services to connect.
const EXTERNAL_START_TIMEOUT: Duration = Duration::from_secs(300);
const TICK_TIMEOUT: Duration = Duration::from_secs(10);
/// How long the orchestrator waits for a tick to complete before it takes the tick as lost
/// (a sample was dropped or refused) and sends the next, in either clock mode, unless the
/// scenario says otherwise. Paced mode counts the wait as an overrun.
pub const TICK_DEADLINE: Duration = Duration::from_secs(1);
/// Consecutive lost ticks after which the run stops: nothing gets through.
const MAX_CONSECUTIVE_LOST: u64 = 100;
/// How often the services are checked while ticks run, and the longest wait for a tick's
/// completion before they are: the delay until a crash is seen.
const SUPERVISION_SLICE: Duration = Duration::from_millis(5);

/// How often a running pipeline rewrites its status.
const STATUS_INTERVAL: Duration = Duration::from_millis(200);

/// What `it2track ps` reads.
#[derive(serde::Serialize, serde::Deserialize)]
pub struct RunStatus {
    pub orchestrator_pid: u32,
    pub run_dir: PathBuf,
    pub iox_config: PathBuf,
    pub episode: u64,
    /// The last tick the logger completed, if any.
    pub tick: Option<u64>,
    /// Seconds since the Unix epoch when `tick` completed.
    pub tick_time_s: f64,
    pub services: Vec<ServiceStatus>,
}

#[derive(serde::Serialize, serde::Deserialize, Clone)]
pub struct ServiceStatus {
    pub name: String,
    pub pid: u32,
    pub restarts: u32,
    /// Seconds since the Unix epoch of the last heartbeat seen, if any.
    pub heartbeat_time_s: Option<f64>,
    /// Samples the service refused in its latest episode (from its heartbeats).
    #[serde(default)]
    pub rejected: u64,
    /// Ticks of its latest episode for which a sample never reached it.
    #[serde(default)]
    pub missing: u64,
}

/// What went wrong with a service and what the orchestrator did about it.
#[derive(serde::Serialize, Clone, Debug)]
pub struct FaultRecord {
    pub service: String,
    /// `exited (...)`, or `hung (no heartbeat for ... ms)`.
    pub cause: String,
    /// The fault the orchestrator injected, if it was one.
    pub injected: Option<FaultAction>,
    /// The tick in flight when the failure was found.
    pub tick: u64,
    /// Seconds from the injection to the detection (injected faults only).
    pub detect_s: Option<f64>,
    /// Seconds from the detection until the replacement was connected.
    pub recover_s: Option<f64>,
    /// Ticks of the interrupted attempt that are run again.
    pub ticks_lost: u64,
    /// Where the interrupted attempt's ticks were kept.
    pub attempt_log: Option<String>,
    /// `restarted`, or `failed for good` with the reason.
    pub action: String,
}

impl FaultRecord {
    /// The record of `cause` in `service`, found at `detected` while `tick` was in flight;
    /// the outcome fields are filled in as the supervisor acts.
    fn new(
        service: &str,
        cause: &str,
        tick: u64,
        injected: Option<(FaultAction, Instant)>,
        detected: Instant,
    ) -> Self {
        FaultRecord {
            service: service.to_string(),
            cause: cause.to_string(),
            injected: injected.map(|(a, _)| a),
            tick,
            detect_s: injected.map(|(_, t)| detected.duration_since(t).as_secs_f64()),
            recover_s: None,
            ticks_lost: 0,
            attempt_log: None,
            action: String::new(),
        }
    }
}

/// Seconds since the Unix epoch.
fn epoch_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

pub struct RunOptions {
    pub config: String,
    pub gains: Option<PathBuf>,
    pub json: bool,
    pub out: Option<PathBuf>,
    pub no_plots: bool,
    pub realtime: bool,
    pub tick_ms: Option<u64>,
}

/// What the services run, and how each is provided.
pub struct Launch {
    /// The plan every `it2track service` gets: `--config F [--gains G]` or `--tuning T`.
    pub plan_args: Vec<String>,
    /// The scenario, for `IT2TRACK_CONFIG`.
    pub config: Option<String>,
    /// Services started from another command, or external.
    pub services: BTreeMap<String, ServiceSpec>,
    /// The config the services come from, for errors.
    pub source: String,
}

impl Launch {
    pub fn plan(plan_args: Vec<String>) -> Launch {
        Launch {
            plan_args,
            config: None,
            services: BTreeMap::new(),
            source: String::new(),
        }
    }

    pub fn external(&self) -> Vec<&str> {
        SERVICES
            .into_iter()
            .filter(|n| self.services.get(*n).is_some_and(|s| s.external))
            .collect()
    }
}

/// One supervised service: its process and its history.
struct Slot {
    name: &'static str,
    spec: ServiceSpec,
    child: Option<Child>,
    restarts: u32,
    /// When each restart within the window happened.
    recent_restarts: Vec<Instant>,
    /// The last heartbeat of the current process, when it came.
    heartbeat: Option<(Instant, f64)>,
    /// The counts of the latest heartbeat: episode, rejected, missing.
    counts: (u64, u64, u64),
    /// For an external service: whether its node has been seen alive.
    seen_alive: bool,
}

/// Why a service needs the supervisor.
struct Failure {
    slot: usize,
    cause: String,
    clean_exit: bool,
}

/// The service processes of a run, and how to start each again.
struct Services {
    slots: Vec<Slot>,
    launch_args: LaunchArgs,
    /// When the external services' nodes were last looked up.
    externals_checked: Option<Instant>,
}

/// How often the liveness of external services' nodes is looked up.
const EXTERNAL_CHECK_INTERVAL: Duration = Duration::from_millis(100);

/// What every spawn of a service needs.
struct LaunchArgs {
    exe: PathBuf,
    plan_args: Vec<String>,
    config: Option<String>,
    run_dir: PathBuf,
    iox: PathBuf,
}

/// The file `program` names: a path, or a name looked up on `PATH`.
fn find_program(program: &str) -> Option<PathBuf> {
    if program.contains('/') {
        return Some(PathBuf::from(program)).filter(|p| p.is_file());
    }
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|dir| dir.join(program))
            .find(|p| p.is_file())
    })
}

impl Services {
    /// Starts every service that is not external; checks every program first, so that a
    /// missing one fails before anything starts.
    fn spawn(launch: &Launch, run_dir: &Path, iox: &Path) -> Result<Services> {
        let exe = std::env::current_exe().context("cannot find the it2track executable")?;
        for (name, spec) in &launch.services {
            if let Some(program) = spec.command.as_ref().map(|c| &c[0]) {
                if find_program(program).is_none() {
                    bail!(
                        "{}: services.{name}.command: cannot start {program:?}: no such program (not a file, and not on PATH)",
                        launch.source
                    );
                }
            }
        }
        let mut services = Services {
            slots: SERVICES
                .into_iter()
                .map(|name| Slot {
                    name,
                    spec: launch.services.get(name).cloned().unwrap_or_default(),
                    child: None,
                    restarts: 0,
                    recent_restarts: Vec::new(),
                    heartbeat: None,
                    counts: (0, 0, 0),
                    seen_alive: false,
                })
                .collect(),
            externals_checked: None,
            launch_args: LaunchArgs {
                exe,
                plan_args: launch.plan_args.clone(),
                config: launch.config.clone(),
                run_dir: run_dir.to_path_buf(),
                iox: iox.to_path_buf(),
            },
        };
        for i in 0..services.slots.len() {
            if services.slots[i].spec.external {
                continue;
            }
            if let Err(e) = services.start(i) {
                services.reap(Duration::ZERO);
                return Err(e);
            }
        }
        Ok(services)
    }

    /// Starts slot `i`'s process.
    fn start(&mut self, i: usize) -> Result<()> {
        let a = &self.launch_args;
        let slot = &mut self.slots[i];
        let (name, spec) = (slot.name, &slot.spec);
        let mut command = match &spec.command {
            Some(program) => {
                let mut c = Command::new(&program[0]);
                c.args(&program[1..]);
                c
            }
            None => {
                let mut c = Command::new(&a.exe);
                c.args(["service", name]).args(&a.plan_args);
                c.arg("--run-dir")
                    .arg(&a.run_dir)
                    .arg("--iox-config")
                    .arg(&a.iox);
                c
            }
        };
        command
            .args(&spec.args)
            .envs(&spec.env)
            .env("IT2TRACK_SERVICE", name)
            .env(ORCHESTRATOR_PID_VAR, std::process::id().to_string())
            .env("IT2TRACK_IOX_CONFIG", &a.iox)
            .env("IT2TRACK_RUN_DIR", &a.run_dir)
            .env("IT2TRACK_CONFIG", a.config.clone().unwrap_or_default())
            .stdin(Stdio::null());
        let child = command.spawn().with_context(|| {
            format!(
                "cannot start service {name} ({})",
                spec.command.as_ref().map_or("it2track service", |c| &c[0])
            )
        })?;
        slot.child = Some(child);
        slot.heartbeat = None;
        Ok(())
    }

    fn pid(&self, i: usize) -> Option<u32> {
        self.slots[i].child.as_ref().map(Child::id)
    }

    fn index(&self, name: &str) -> Option<usize> {
        self.slots.iter().position(|s| s.name == name)
    }

    /// Notes the heartbeats of the current processes.
    fn note_heartbeats(&mut self, beats: &[Heartbeat]) {
        for b in beats {
            let current = self.pid(b.service as usize);
            if let (Some(slot), Some(pid)) = (self.slots.get_mut(b.service as usize), current) {
                if pid == b.pid {
                    slot.heartbeat = Some((Instant::now(), epoch_s()));
                    if b.episode != u64::MAX {
                        slot.counts = (b.episode, b.rejected, b.missing);
                    }
                }
            }
        }
    }

    /// An external service whose node, once seen alive, is dead or gone.
    fn lost_external(&mut self, config: &Config) -> Option<Failure> {
        if !self.slots.iter().any(|s| s.spec.external)
            || self
                .externals_checked
                .is_some_and(|t| t.elapsed() < EXTERNAL_CHECK_INTERVAL)
        {
            return None;
        }
        self.externals_checked = Some(Instant::now());
        let nodes = crate::ps::nodes_of(config);
        for (i, slot) in self.slots.iter_mut().enumerate() {
            if !slot.spec.external {
                continue;
            }
            match nodes.get(slot.name).copied() {
                Some("alive") => slot.seen_alive = true,
                state if slot.seen_alive => {
                    return Some(Failure {
                        slot: i,
                        cause: format!("(external) left: its node is {}", state.unwrap_or("gone")),
                        clean_exit: false,
                    })
                }
                _ => {}
            }
        }
        None
    }

    /// The first service that has exited, or whose heartbeats stopped for its deadline, or
    /// an external one whose node is gone.
    fn failure(&mut self, config: &Config) -> Result<Option<Failure>> {
        if let Some(f) = self.lost_external(config) {
            return Ok(Some(f));
        }
        for (i, slot) in self.slots.iter_mut().enumerate() {
            let Some(child) = slot.child.as_mut() else {
                continue;
            };
            if let Some(status) = child.try_wait()? {
                return Ok(Some(Failure {
                    slot: i,
                    cause: format!("exited ({status})"),
                    clean_exit: status.success(),
                }));
            }
            let deadline = Duration::from_millis(slot.spec.deadline_ms);
            if let Some((at, _)) = slot.heartbeat.filter(|_| !deadline.is_zero()) {
                if at.elapsed() > deadline {
                    return Ok(Some(Failure {
                        slot: i,
                        cause: format!("hung (no heartbeat for {} ms)", at.elapsed().as_millis()),
                        clean_exit: false,
                    }));
                }
            }
        }
        Ok(None)
    }

    /// An error naming the first service that has exited or hung (during start-up).
    fn check_alive(&mut self, config: &Config) -> Result<()> {
        match self.failure(config)? {
            Some(f) => bail!("service {} {}", self.slots[f.slot].name, f.cause),
            None => Ok(()),
        }
    }

    /// Sends `signal` to slot `i`'s process.
    fn signal(&self, i: usize, signal: Signal) -> Result<()> {
        let pid = self
            .pid(i)
            .ok_or_else(|| anyhow!("service {} has no process", self.slots[i].name))?;
        kill(Pid::from_raw(pid as i32), signal)
            .with_context(|| format!("cannot signal service {} (pid {pid})", self.slots[i].name))
    }

    /// Kills and reaps slot `i`'s process, if it still runs.
    fn stop_for_good(&mut self, i: usize) {
        if let Some(mut child) = self.slots[i].child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }

    /// Whether slot `i` may restart after `failure` under its policy and restart budget.
    fn may_restart(&mut self, failure: &Failure) -> Result<(), String> {
        let slot = &mut self.slots[failure.slot];
        let window = Duration::from_secs_f64(slot.spec.restart_window_s);
        slot.recent_restarts.retain(|t| t.elapsed() < window);
        match slot.spec.restart_policy() {
            _ if slot.spec.external => {
                Err("it is external, so the orchestrator cannot restart it".into())
            }
            RestartPolicy::Never => Err("its restart policy is never".into()),
            RestartPolicy::OnFailure if failure.clean_exit => {
                Err("it exited cleanly and its restart policy is on-failure".into())
            }
            _ if slot.recent_restarts.len() as u32 >= slot.spec.max_restarts => Err(format!(
                "it used its {} restarts within {} s",
                slot.spec.max_restarts, slot.spec.restart_window_s
            )),
            _ => Ok(()),
        }
    }

    fn statuses(&self) -> Vec<ServiceStatus> {
        self.slots
            .iter()
            .enumerate()
            .filter(|(_, s)| !s.spec.external)
            .map(|(i, s)| ServiceStatus {
                name: s.name.to_string(),
                pid: self.pid(i).unwrap_or(0),
                restarts: s.restarts,
                heartbeat_time_s: s.heartbeat.map(|h| h.1),
                rejected: s.counts.1,
                missing: s.counts.2,
            })
            .collect()
    }

    /// Waits for every service to exit, killing those still running after `grace`.
    fn reap(&mut self, grace: Duration) {
        let deadline = Instant::now() + grace;
        for child in self.slots.iter_mut().filter_map(|s| s.child.as_mut()) {
            while child.try_wait().ok().flatten().is_none() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(5));
            }
            if child.try_wait().ok().flatten().is_none() {
                let _ = child.kill();
                let _ = child.wait();
            }
        }
    }
}

/// Per-tick timing of a real-time run.
fn jitter_summary(lateness: &mut [f64], overruns: u64, period: f64) -> serde_json::Value {
    lateness.sort_by(f64::total_cmp);
    let pick = |q: f64| {
        lateness
            .get(((lateness.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(0.0)
    };
    json!({"period_s": period, "overruns": overruns, "lateness_s": {"p50": pick(0.5), "p99": pick(0.99), "max": pick(1.0)}})
}

/// A path argument made absolute for the children, or an embedded name as it is.
pub fn absolute_arg(path_or_name: &str) -> String {
    match Path::new(path_or_name).canonicalize() {
        Ok(p) => p.display().to_string(),
        Err(_) => path_or_name.to_string(),
    }
}

pub fn run(options: RunOptions) -> Result<()> {
    let scenario = crate::load_scenario(&options.config, options.gains.as_ref())?;
    let run_id = format!("{}-{}", scenario.name, std::process::id());
    let run_dir = options
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&run_id));
    let config = absolute_arg(&options.config);
    let mut plan_args = vec!["--config".to_string(), config.clone()];
    if let Some(g) = &options.gains {
        plan_args.extend([
            "--gains".to_string(),
            absolute_arg(&g.display().to_string()),
        ]);
    }
    let launch = Launch {
        plan_args,
        config: Some(config),
        services: scenario.services.clone(),
        source: scenario.source.clone(),
    };
    let mut pipeline = Pipeline::start(&launch, &run_dir)?;
    pipeline.tick_deadline = Duration::from_millis(scenario.tick_deadline_ms);
    let period = options
        .tick_ms
        .map(|ms| ms as f64 / 1000.0)
        .unwrap_or(scenario.period);
    // Hardware keeps its own time: with an external service the clock is always paced.
    let paced = options.realtime || options.tick_ms.is_some() || !launch.external().is_empty();
    let pacing = paced.then_some(period);
    let outcome = pipeline.episode(
        EpisodeReset::default(),
        scenario.steps,
        pacing,
        &scenario.faults,
    )?;
    let run_dir = pipeline.run_dir.clone();
    let services = pipeline.services();
    let faults = pipeline.faults.clone();
    drop(pipeline);
    let supervision = json!({"services": services, "faults": faults});
    let Some((result, timing)) = outcome else {
        let failed = faults.last().map_or("a service", |f| f.service.as_str());
        if options.json {
            println!(
                "{}",
                json!({"scenario": scenario.name, "completed": false,
                                  "run_dir": run_dir.display().to_string(),
                                  "supervision": supervision})
            );
        } else {
            println!(
                "scenario {}: incomplete, {failed} failed for good and is not required",
                scenario.name
            );
            print!("{}", fault_lines(&faults));
        }
        return Ok(());
    };
    crate::mcap_log::write(&run_dir)?;
    let note = crate::plot_note(&run_dir, &scenario.name, options.no_plots)?;
    if options.json {
        let mut value = crate::report::json(&scenario, &result);
        value["completed"] = json!(true);
        value["run_dir"] = json!(run_dir.display().to_string());
        value["clock"] = timing;
        value["supervision"] = supervision;
        println!("{value}");
    } else {
        print!("{}", crate::report::table(&scenario, &result));
        print!("{}", fault_lines(&faults));
        println!(
            "run directory: {} (ticks.csv, ticks.bin, ticks.mcap, result.json)",
            run_dir.display()
        );
        print!("{note}");
    }
    Ok(())
}

/// One line per fault the supervisor handled.
fn fault_lines(faults: &[FaultRecord]) -> String {
    faults
        .iter()
        .map(|f| {
            format!(
                "fault: {} {} at tick {}: {}{}\n",
                f.service,
                f.cause,
                f.tick,
                f.action,
                f.attempt_log.as_ref().map_or(String::new(), |l| format!(
                    " (interrupted attempt kept in {l})"
                ))
            )
        })
        .collect()
}

/// The ports the orchestrator drives the services with.
struct Clock {
    status: RunStatus,
    status_file: PathBuf,
    status_written: Instant,
    /// When the services were last checked.
    supervised: Instant,
    rt: Runtime,
    ticks: Output<Tick>,
    resets: Output<EpisodeReset>,
    done: Input<TickDone>,
    results: Input<EpisodeResultMsg>,
    heartbeats: Input<Heartbeat>,
    services: Services,
}

/// A live pipeline: the five services in their own iceoryx2 resources, ready for episodes.
pub struct Pipeline {
    clock: Option<Clock>,
    isolation: Isolation,
    pub run_dir: PathBuf,
    /// The id the next episode attempt gets; episodes are numbered by the pipeline.
    next_episode: u64,
    /// Every fault the supervisor handled, in order.
    pub faults: Vec<FaultRecord>,
    /// How long a tick may take before it is lost.
    pub tick_deadline: Duration,
}

/// Why an episode attempt stopped early.
enum Interruption {
    /// A service failed: the supervisor takes over.
    Failure(Failure, u64),
    Error(anyhow::Error),
}

impl From<anyhow::Error> for Interruption {
    fn from(e: anyhow::Error) -> Self {
        Interruption::Error(e)
    }
}

/// Services that can join a running episode after a restart: they keep no state that the
/// episode cannot do without (the plant's pose and the logger's record they do).
const REJOINABLE: [&str; 3] = ["reference", "disturbance", "controller"];

/// A service restarting while a paced episode goes on; its ticks are lost meanwhile.
struct Rejoin {
    slot: usize,
    record: FaultRecord,
    detected: Instant,
    start_at: Instant,
    delay: Duration,
    started: bool,
}

/// The injected fault behind a failure of `service`, if one fired and is not yet accounted
/// for: its action and when it fired.
fn take_injected(scheduled: &mut [Scheduled], service: &str) -> Option<(FaultAction, Instant)> {
    let s = scheduled.iter_mut().find(|s| s.fault.service == service)?;
    s.injected.take().map(|t| (s.fault.action, t))
}

/// A fault scheduled for the current episode: it fires once, in whichever attempt reaches
/// its tick first.
struct Scheduled<'a> {
    fault: &'a ProcessFault,
    fired: bool,
    /// When it fired, until the failure it caused is handled.
    injected: Option<Instant>,
}

impl Pipeline {
    pub fn start(launch: &Launch, run_dir: &Path) -> Result<Pipeline> {
        crate::isolation::clean_dead_runs();
        std::fs::create_dir_all(run_dir)
            .with_context(|| format!("cannot create {}", run_dir.display()))?;
        let run_dir = run_dir.canonicalize()?;
        let isolation = Isolation::create(&run_dir)?;
        let mut pipeline = Pipeline {
            clock: None,
            isolation,
            run_dir,
            next_episode: 0,
            faults: Vec::new(),
            tick_deadline: TICK_DEADLINE,
        };
        let iox = &pipeline.isolation.config_file;
        let rt = Runtime::start(iox, "orchestrator").map_err(|e| anyhow!(e))?;
        pipeline.isolation.restrict()?;
        let open = || -> Result<_> {
            Ok((
                Output::<Tick>::open(&rt, topics::TICK).map_err(|e| anyhow!(e))?,
                Output::<EpisodeReset>::open(&rt, topics::EPISODE).map_err(|e| anyhow!(e))?,
                Input::<TickDone>::open(&rt, topics::TICK_DONE).map_err(|e| anyhow!(e))?,
                Input::<EpisodeResultMsg>::open_passive(&rt, topics::EPISODE_RESULT)
                    .map_err(|e| anyhow!(e))?,
                Input::<Heartbeat>::open_passive(&rt, topics::HEARTBEAT).map_err(|e| anyhow!(e))?,
            ))
        };
        let (ticks, resets, done, results, heartbeats) = open()?;
        let services = Services::spawn(launch, &pipeline.run_dir, iox)?;
        let external = launch.external();
        if !external.is_empty() {
            eprintln!(
                "waiting for external service(s) {}: load the iceoryx2 config {}",
                external.join(", "),
                iox.display()
            );
        }
        let status = RunStatus {
            orchestrator_pid: std::process::id(),
            run_dir: pipeline.run_dir.clone(),
            iox_config: iox.clone(),
            episode: 0,
            tick: None,
            tick_time_s: 0.0,
            services: services.statuses(),
        };
        let clock = pipeline.clock.insert(Clock {
            status,
            status_file: pipeline.isolation.status_file(),
            status_written: Instant::now(),
            supervised: Instant::now(),
            rt,
            ticks,
            resets,
            done,
            results,
            heartbeats,
            services,
        });
        let timeout = if external.is_empty() {
            START_TIMEOUT
        } else {
            EXTERNAL_START_TIMEOUT
        };
        wait_for_subscribers(&clock.rt, &mut clock.services, timeout)?;
        clock.write_status()?;
        Ok(pipeline)
    }

    /// Every service's pid and restart count.
    /// The run's iceoryx2 config: other processes load it to join the run's namespace.
    pub fn iox_config(&self) -> &Path {
        &self.isolation.config_file
    }

    pub fn services(&self) -> Vec<ServiceStatus> {
        self.clock
            .as_ref()
            .map_or(Vec::new(), |c| c.services.statuses())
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
        let mut scheduled: Vec<Scheduled> = faults
            .iter()
            .map(|fault| Scheduled {
                fault,
                fired: false,
                injected: None,
            })
            .collect();
        loop {
            let episode = self.next_episode;
            self.next_episode += 1;
            let attempt = EpisodeReset { episode, ..reset };
            match self.attempt(attempt, steps, pacing, &mut scheduled) {
                Ok(done) => return Ok(Some(done)),
                Err(Interruption::Error(e)) => return Err(e),
                Err(Interruption::Failure(failure, tick)) => {
                    let name = self
                        .clock
                        .as_ref()
                        .map_or("", |c| c.services.slots[failure.slot].name);
                    let injected = take_injected(&mut scheduled, name);
                    if !self.recover(failure, tick, episode, injected)? {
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

    /// One attempt at an episode.
    fn attempt(
        &mut self,
        reset: EpisodeReset,
        steps: u64,
        pacing: Option<f64>,
        scheduled: &mut [Scheduled],
    ) -> Result<(EpisodeResult, serde_json::Value), Interruption> {
        let tick_deadline = self.tick_deadline;
        let Pipeline { clock, faults, .. } = self;
        let c = clock.as_mut().expect("a started pipeline");
        let episode = reset.episode;
        c.resets.send(reset).map_err(|e| anyhow!(e))?;
        let mut rejoin: Option<Rejoin> = None;
        let tick = |tick, kind| Tick {
            episode,
            tick,
            kind,
            reserved: 0,
        };
        c.ticks
            .send(tick(0, tick_kind::RESET))
            .map_err(|e| anyhow!(e))?;
        let start = Instant::now();
        let (mut lateness, mut overruns) = (Vec::new(), 0u64);
        let (mut over, mut late_ticks) = (false, 0u64);
        for k in 0..=steps {
            if let Some(period) = pacing {
                let due = start + Duration::from_secs_f64(period * k as f64);
                let now = Instant::now();
                if now < due {
                    std::thread::sleep(due - now);
                } else if k > 0 {
                    overruns += 1;
                }
                lateness.push(Instant::now().saturating_duration_since(due).as_secs_f64());
            }
            if let Some(r) = rejoin.take() {
                rejoin = c.advance_rejoin(r, reset, k, faults)?;
            }
            for s in scheduled.iter_mut() {
                if s.fault.tick == k && !s.fired {
                    c.inject(s.fault)?;
                    s.fired = true;
                    s.injected = Some(Instant::now());
                }
            }
            let kind = if k == steps {
                tick_kind::FINAL
            } else {
                tick_kind::STEP
            };
            c.ticks.send(tick(k, kind)).map_err(|e| anyhow!(e))?;
            // While a service rejoins, the clock keeps its schedule and those ticks are lost;
            // a clock already behind it still gives each tick one period, so an overloaded
            // machine does not run out the episode before the replacement is up.
            let deadline = match (pacing, &rejoin) {
                (Some(period), Some(_)) => {
                    let due = start + Duration::from_secs_f64(period * (k + 1) as f64);
                    due.max(Instant::now() + Duration::from_secs_f64(period))
                }
                _ => Instant::now() + tick_deadline,
            };
            let done = match c.wait_done(episode, k, deadline) {
                Err(Interruption::Failure(f, at))
                    if pacing.is_some() && rejoin.is_none() && c.can_rejoin(&f) =>
                {
                    let injected = take_injected(scheduled, c.services.slots[f.slot].name);
                    rejoin = Some(c.begin_rejoin(f, at, injected));
                    continue;
                }
                other => other?,
            };
            c.status.episode = episode;
            c.status.tick = Some(k);
            if c.status_written.elapsed() >= STATUS_INTERVAL {
                c.write_status()?;
            }
            match done {
                Some(d) if d.episode_over == 1 => {
                    over = true;
                    break;
                }
                Some(_) => late_ticks = 0,
                None if rejoin.is_some() => {}
                None => {
                    late_ticks += 1;
                    if late_ticks >= MAX_CONSECUTIVE_LOST {
                        return Err(anyhow!(
                            "no tick completed from tick {} to {k}: every sample is being lost",
                            k + 1 - late_ticks
                        )
                        .into());
                    }
                }
            }
        }
        // A service that has not rejoined by the end: the episode runs again.
        if let Some(r) = rejoin {
            let failure = Failure {
                slot: r.slot,
                cause: format!(
                    "{}, and had not rejoined by the episode's end",
                    r.record.cause
                ),
                clean_exit: false,
            };
            return Err(Interruption::Failure(failure, steps));
        }
        // The final tick may complete after its deadline: wait for the end of the episode.
        if !over
            && c.wait_done(episode, steps, Instant::now() + TICK_TIMEOUT)?
                .is_none()
        {
            return Err(anyhow!("episode {episode} did not end within {TICK_TIMEOUT:?}").into());
        }
        let beats = c.heartbeats.drain().map_err(|e| anyhow!(e))?;
        c.services.note_heartbeats(&beats);
        let result = c
            .results
            .drain()
            .map_err(|e| anyhow!(e))?
            .into_iter()
            .find(|r| r.episode == episode)
            .ok_or_else(|| anyhow!("episode {episode} ended without the logger's result"))?;
        let timing = match pacing {
            Some(period) => {
                json!({"mode": "realtime", "timing": jitter_summary(&mut lateness, overruns, period)})
            }
            None => json!({"mode": "lockstep", "elapsed_s": start.elapsed().as_secs_f64()}),
        };
        Ok((EpisodeResult::from(&result), timing))
    }

    /// Handles `failure` found at `tick` of episode attempt `episode`: keeps the attempt's
    /// log, restarts the service after its delay, or gives up. False when a service that is
    /// not required failed for good.
    fn recover(
        &mut self,
        failure: Failure,
        tick: u64,
        episode: u64,
        injected: Option<(FaultAction, Instant)>,
    ) -> Result<bool> {
        let detected = Instant::now();
        let attempt_log = self.keep_attempt_log(episode)?;
        let c = self.clock.as_mut().expect("a started pipeline");
        let i = failure.slot;
        let name = c.services.slots[i].name;
        // A hung process is killed; an exited one is reaped.
        c.services.stop_for_good(i);
        let mut record = FaultRecord {
            ticks_lost: tick,
            attempt_log,
            ..FaultRecord::new(name, &failure.cause, tick, injected, detected)
        };
        if let Err(reason) = c.services.may_restart(&failure) {
            record.action = format!("failed for good: {reason}");
            let required = c.services.slots[i].spec.required;
            self.faults.push(record);
            if required {
                bail!(
                    "service {name} {} at tick {tick}, and {reason}",
                    failure.cause
                );
            }
            return Ok(false);
        }
        let slot = &c.services.slots[i];
        let delay = slot.spec.restart_delay(slot.recent_restarts.len() as u32);
        c.rt.node
            .blocking_cleanup_dead_nodes(Duration::from_millis(100));
        std::thread::sleep(delay);
        c.services.start(i)?;
        let slot = &mut c.services.slots[i];
        slot.restarts += 1;
        slot.recent_restarts.push(Instant::now());
        wait_for_subscribers(&c.rt, &mut c.services, START_TIMEOUT)?;
        record.recover_s = Some(detected.elapsed().as_secs_f64());
        record.action = format!(
            "restarted after {} ms; the episode runs again from tick 0",
            delay.as_millis()
        );
        self.faults.push(record);
        c.status.services = c.services.statuses();
        c.write_status()?;
        Ok(true)
    }

    /// Renames the interrupted attempt's tick logs to `ticks.attempt-<episode>.*`; returns
    /// the CSV's new name.
    fn keep_attempt_log(&self, episode: u64) -> Result<Option<String>> {
        let mut kept = None;
        for file in [
            it2track_services::record::CSV_FILE,
            it2track_services::record::BINARY_FILE,
        ] {
            let from = self.run_dir.join(file);
            if !from.exists() {
                continue;
            }
            let to =
                self.run_dir
                    .join(file.replacen("ticks.", &format!("ticks.attempt-{episode}."), 1));
            std::fs::rename(&from, &to)
                .with_context(|| format!("cannot keep {}", from.display()))?;
            if file == it2track_services::record::CSV_FILE {
                kept = Some(to.display().to_string());
            }
        }
        Ok(kept)
    }
}

impl Clock {
    /// Whether a failed service can rejoin the running episode rather than restart it.
    fn can_rejoin(&mut self, failure: &Failure) -> bool {
        REJOINABLE.contains(&self.services.slots[failure.slot].name)
            && self.services.may_restart(failure).is_ok()
    }

    /// Starts the rejoin of a failed service in a paced episode (see [`Clock::can_rejoin`]).
    fn begin_rejoin(
        &mut self,
        failure: Failure,
        tick: u64,
        injected: Option<(FaultAction, Instant)>,
    ) -> Rejoin {
        let detected = Instant::now();
        let i = failure.slot;
        let name = self.services.slots[i].name;
        self.services.stop_for_good(i);
        self.rt
            .node
            .blocking_cleanup_dead_nodes(Duration::from_millis(100));
        let slot = &self.services.slots[i];
        let delay = slot.spec.restart_delay(slot.recent_restarts.len() as u32);
        Rejoin {
            slot: i,
            record: FaultRecord::new(name, &failure.cause, tick, injected, detected),
            detected,
            start_at: detected + delay,
            delay,
            started: false,
        }
    }

    /// Moves a rejoin on before tick `k` is sent: starts the replacement once its delay is
    /// over, and once it is connected sends it the episode's reset and a join tick. Returns
    /// the rejoin if it is still under way.
    fn advance_rejoin(
        &mut self,
        mut r: Rejoin,
        reset: EpisodeReset,
        k: u64,
        faults: &mut Vec<FaultRecord>,
    ) -> Result<Option<Rejoin>, Interruption> {
        if !r.started && Instant::now() >= r.start_at {
            self.services.start(r.slot)?;
            let slot = &mut self.services.slots[r.slot];
            slot.restarts += 1;
            slot.recent_restarts.push(Instant::now());
            r.started = true;
        }
        if !r.started || missing_subscribers(&self.rt)?.is_some() {
            return Ok(Some(r));
        }
        self.resets.send(reset).map_err(|e| anyhow!(e))?;
        self.ticks
            .send(Tick {
                episode: reset.episode,
                tick: k,
                kind: tick_kind::JOIN,
                reserved: 0,
            })
            .map_err(|e| anyhow!(e))?;
        r.record.recover_s = Some(r.detected.elapsed().as_secs_f64());
        r.record.ticks_lost = k - r.record.tick;
        r.record.action = format!(
            "restarted after {} ms; rejoined the episode at tick {k}",
            r.delay.as_millis()
        );
        faults.push(r.record);
        self.status.services = self.services.statuses();
        self.write_status()?;
        Ok(None)
    }

    fn write_status(&mut self) -> Result<()> {
        self.status.tick_time_s = epoch_s();
        self.status.services = self.services.statuses();
        let tmp = self.status_file.with_extension("tmp");
        std::fs::write(&tmp, serde_json::to_string(&self.status)?)?;
        std::fs::rename(&tmp, &self.status_file)?;
        self.status_written = Instant::now();
        Ok(())
    }

    fn inject(&mut self, fault: &ProcessFault) -> Result<()> {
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

    /// Waits until the logger completes `tick` (or ends the episode), watching the services
    /// meanwhile; `None` if `deadline` passes first.
    fn wait_done(
        &mut self,
        episode: u64,
        tick: u64,
        deadline: Instant,
    ) -> Result<Option<TickDone>, Interruption> {
        let start = Instant::now();
        loop {
            for d in self.done.drain().map_err(|e| anyhow!(e))? {
                if d.episode == episode && (d.tick == tick || d.episode_over == 1) {
                    return Ok(Some(d));
                }
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
            if self.supervised.elapsed() >= SUPERVISION_SLICE {
                self.supervised = Instant::now();
                let beats = self.heartbeats.drain().map_err(|e| anyhow!(e))?;
                self.services.note_heartbeats(&beats);
                if let Some(f) = self.services.failure(&self.rt.config)? {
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
            let waited = self.done.wait(SUPERVISION_SLICE);
            if self.rt.should_stop() {
                return Err(anyhow!("interrupted at tick {tick}").into());
            }
            waited.map_err(|e| anyhow!(e))?;
        }
    }
}

impl Drop for Pipeline {
    /// Asks every service to leave, makes sure they did, and removes the run's resources.
    fn drop(&mut self) {
        if let Some(mut c) = self.clock.take() {
            let _ = c.ticks.send(Tick {
                episode: u64::MAX,
                tick: u64::MAX,
                kind: tick_kind::SHUTDOWN,
                reserved: 0,
            });
            c.services.reap(Duration::from_secs(3));
        }
        self.isolation.remove();
    }
}

/// The first topic still short of its subscribers: (topic, have, need); `None` once every
/// topic has all of them, after which no sample is lost.
fn missing_subscribers(rt: &Runtime) -> Result<Option<(&'static str, usize, usize)>> {
    fn check<T: Payload>(
        rt: &Runtime,
        name: &'static str,
        need: usize,
    ) -> Result<Option<(&'static str, usize, usize)>> {
        let topic = open_topic::<T>(&rt.node, name).map_err(|e| anyhow!(e))?;
        let have = topic.data.dynamic_config().number_of_subscribers();
        Ok((have < need).then_some((name, have, need)))
    }
    let checks = [
        check::<Tick>(rt, topics::TICK, 5)?,
        check::<EpisodeReset>(rt, topics::EPISODE, 5)?,
        check::<ReferenceMsg>(rt, topics::REFERENCE, 2)?,
        check::<PoseMsg>(rt, topics::POSE, 2)?,
        check::<PoseMsg>(rt, topics::MEASURED_POSE, 2)?,
        check::<ControlMsg>(rt, topics::CONTROL, 2)?,
        check::<WheelMsg>(rt, topics::WHEELS, 2)?,
        check::<TickDone>(rt, topics::TICK_DONE, 1)?,
    ];
    Ok(checks.into_iter().flatten().next())
}

/// Waits until every topic has all its subscribers.
fn wait_for_subscribers(rt: &Runtime, services: &mut Services, timeout: Duration) -> Result<()> {
    let deadline = Instant::now() + timeout;
    while let Some((name, have, need)) = missing_subscribers(rt)? {
        services.check_alive(&rt.config)?;
        if rt.should_stop() {
            bail!("interrupted during start-up");
        }
        if Instant::now() > deadline {
            bail!("{name}: only {have} of {need} subscribers connected in time");
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(())
}
