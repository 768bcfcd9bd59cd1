//! The service processes of a run: starting them, watching their exit and heartbeats (and the
//! iceoryx2 nodes of external ones), signalling them, and the restart policy.

use super::status::{epoch_s, ServiceStatus};
use super::transport::RunTransport;
use anyhow::{anyhow, bail, Context, Result};
use it2track_iceoryx2::{ORCHESTRATOR_PID_VAR, RUN_ID_VAR};
use it2track_services::config::supervision::{RestartPolicy, ServiceSpec};
use it2track_types::graph::Service;
use it2track_types::messages::Heartbeat;
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// How often the liveness of external services' nodes is looked up.
const EXTERNAL_CHECK_INTERVAL: Duration = Duration::from_millis(100);

/// What the services run, and how each is provided.
pub struct Launch {
    /// The plan every `it2track service` gets: `--config F [--gains G]` or `--tuning T`.
    pub plan_args: Vec<String>,
    /// The scenario, for `IT2TRACK_CONFIG`.
    pub config: Option<String>,
    /// The resolved scenario as a driver needs it, for `IT2TRACK_SCENARIO_JSON`.
    pub scenario_json: Option<String>,
    /// Services started from another command, or external.
    pub services: BTreeMap<String, ServiceSpec>,
    /// The services the run's episodes need (`Plan::services`).
    pub running: Vec<Service>,
    /// The config the services come from, for errors.
    pub source: String,
}

impl Launch {
    pub fn plan(plan_args: Vec<String>) -> Launch {
        Launch {
            plan_args,
            config: None,
            scenario_json: None,
            services: BTreeMap::new(),
            running: Service::ALL
                .into_iter()
                .filter(|s| !s.wiring().optional)
                .collect(),
            source: String::new(),
        }
    }

    /// The same, running `services`.
    pub fn running(self, services: Vec<Service>) -> Launch {
        Launch {
            running: services,
            ..self
        }
    }

    /// The services someone else starts.
    pub fn external(&self) -> Vec<&'static str> {
        Service::names()
            .into_iter()
            .filter(|n| self.services.get(*n).is_some_and(|s| s.external))
            .collect()
    }

    /// The services that keep their own time and may take long to appear: external and
    /// remote ones, and a ROS 2 robot's plant.
    pub fn awaited(&self) -> Vec<&'static str> {
        Service::names()
            .into_iter()
            .filter(|n| {
                self.services
                    .get(*n)
                    .is_some_and(|s| s.external || s.remote || s.ros2.is_some())
            })
            .collect()
    }
}

/// The counts of a service's latest heartbeat.
#[derive(Debug, Clone, Copy, Default)]
struct Counts {
    rejected: u64,
    missing: u64,
}

/// One supervised service: its process and its history.
pub struct Slot {
    pub name: &'static str,
    pub spec: ServiceSpec,
    child: Option<Child>,
    /// An external service's pid, from its heartbeats.
    external_pid: Option<u32>,
    pub restarts: u32,
    /// When each restart within the window happened.
    pub recent_restarts: Vec<Instant>,
    /// The last heartbeat of the current process, when it came (monotonic and epoch).
    heartbeat: Option<(Instant, f64)>,
    counts: Counts,
    /// For an external service: whether its node has been seen alive.
    seen_alive: bool,
    /// The fault the supervisor is handling, until the service is back.
    pub fault: Option<String>,
    /// Its current process sent its last heartbeat: it is leaving on the shutdown tick.
    left: bool,
}

impl Slot {
    /// When the current process last sent a heartbeat.
    pub fn last_heartbeat(&self) -> Option<Instant> {
        self.heartbeat.map(|h| h.0)
    }
}

/// Why a service needs the supervisor.
pub struct Failure {
    pub slot: usize,
    pub cause: String,
    pub clean_exit: bool,
    /// The exit status, for a process that exited.
    pub status: Option<ExitStatus>,
    /// The failed process, if known.
    pub pid: Option<u32>,
    /// An external service that stopped sending heartbeats: it may come back.
    pub external_hang: bool,
    /// For a remote service, whose faults the orchestrator cannot time: when its last
    /// heartbeat came (epoch seconds), the latest the fault can have begun.
    pub remote_since_s: Option<f64>,
}

/// What every spawn of a service needs.
struct LaunchArgs {
    exe: PathBuf,
    plan_args: Vec<String>,
    config: Option<String>,
    scenario_json: Option<String>,
    run_dir: PathBuf,
    iox: PathBuf,
    run_id: u64,
}

/// The service processes of a run, and how to start each again.
pub struct Services {
    pub slots: Vec<Slot>,
    launch_args: LaunchArgs,
    /// When the external services' nodes were last looked up.
    externals_checked: Option<Instant>,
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
    pub fn spawn(launch: &Launch, run_dir: &Path, iox: &Path, run_id: u64) -> Result<Services> {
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
            slots: launch
                .running
                .iter()
                .map(|service| service.name())
                .map(|name| Slot {
                    name,
                    spec: launch.services.get(name).cloned().unwrap_or_default(),
                    child: None,
                    external_pid: None,
                    restarts: 0,
                    recent_restarts: Vec::new(),
                    heartbeat: None,
                    counts: Counts::default(),
                    seen_alive: false,
                    fault: None,
                    left: false,
                })
                .collect(),
            externals_checked: None,
            launch_args: LaunchArgs {
                exe,
                plan_args: launch.plan_args.clone(),
                config: launch.config.clone(),
                scenario_json: launch.scenario_json.clone(),
                run_dir: run_dir.to_path_buf(),
                iox: iox.to_path_buf(),
                run_id,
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
    pub fn start(&mut self, i: usize) -> Result<()> {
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
                let command = if spec.remote { "bridge" } else { "service" };
                c.args([command, name]).args(&a.plan_args);
                c.arg("--run-dir")
                    .arg(&a.run_dir)
                    .arg("--iox-config")
                    .arg(&a.iox);
                if spec.ros2.is_some() {
                    c.arg("--ros2");
                }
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
            .env(RUN_ID_VAR, format!("{:016x}", a.run_id))
            .env("IT2TRACK_CONFIG", a.config.clone().unwrap_or_default())
            .env(
                "IT2TRACK_SCENARIO_JSON",
                a.scenario_json.clone().unwrap_or_default(),
            )
            .stdin(Stdio::null());
        let child = command.spawn().with_context(|| {
            format!(
                "cannot start service {name} ({})",
                spec.command.as_ref().map_or("it2track service", |c| &c[0])
            )
        })?;
        slot.child = Some(child);
        slot.heartbeat = None;
        slot.left = false;
        Ok(())
    }

    /// Slot `i`'s current process: the child, or an external service's from its heartbeats.
    pub fn pid(&self, i: usize) -> Option<u32> {
        let slot = &self.slots[i];
        slot.child.as_ref().map(Child::id).or(slot.external_pid)
    }

    /// The services of the run, in graph order.
    pub fn running(&self) -> Vec<Service> {
        self.slots
            .iter()
            .filter_map(|s| Service::from_name(s.name))
            .collect()
    }

    pub fn index(&self, name: &str) -> Option<usize> {
        self.slots.iter().position(|s| s.name == name)
    }

    /// Notes the heartbeats of the current processes (an external service's, whatever its pid).
    pub fn note_heartbeats(&mut self, beats: &[Heartbeat]) {
        for b in beats {
            let Some(i) = Service::from_wire_number(b.service).and_then(|s| self.index(s.name()))
            else {
                continue;
            };
            let slot = &mut self.slots[i];
            let current = match (&slot.child, slot.spec.external) {
                (Some(child), _) => child.id() == b.pid,
                (None, true) => {
                    slot.external_pid = Some(b.pid);
                    true
                }
                (None, false) => false,
            };
            if current {
                slot.heartbeat = Some((Instant::now(), epoch_s()));
                slot.left |= b.leaving == 1;
                if b.episode != u64::MAX {
                    slot.counts = Counts {
                        rejected: b.rejected,
                        missing: b.missing,
                    };
                }
            }
        }
    }

    /// An external service whose node, once seen alive, is dead or gone.
    fn lost_external(&mut self, transport: &dyn RunTransport) -> Option<Failure> {
        if !self.slots.iter().any(|s| s.spec.external)
            || self
                .externals_checked
                .is_some_and(|t| t.elapsed() < EXTERNAL_CHECK_INTERVAL)
        {
            return None;
        }
        self.externals_checked = Some(Instant::now());
        let nodes = transport.participants();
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
                        status: None,
                        pid: slot.external_pid,
                        external_hang: false,
                        remote_since_s: None,
                    })
                }
                _ => {}
            }
        }
        None
    }

    /// The first service that has exited, or whose heartbeats stopped for its deadline, or
    /// an external one whose node is gone. `skip` is a slot already being handled.
    pub fn failure(
        &mut self,
        transport: &dyn RunTransport,
        skip: Option<usize>,
    ) -> Result<Option<Failure>> {
        if let Some(f) = self
            .lost_external(transport)
            .filter(|f| Some(f.slot) != skip)
        {
            return Ok(Some(f));
        }
        for (i, slot) in self.slots.iter_mut().enumerate() {
            if Some(i) == skip {
                continue;
            }
            let pid = slot.child.as_ref().map(Child::id).or(slot.external_pid);
            let remote_since_s = slot.heartbeat.filter(|_| slot.spec.remote).map(|h| h.1);
            if let Some(child) = slot.child.as_mut() {
                if let Some(status) = child.try_wait()? {
                    let left = Service::from_name(slot.name)
                        .filter(|_| slot.spec.remote)
                        .and_then(|s| crate::remote::left_cause(s, status.code()));
                    let cause = left.unwrap_or_else(|| format!("exited ({status})"));
                    return Ok(Some(Failure {
                        slot: i,
                        cause,
                        clean_exit: status.success(),
                        status: Some(status),
                        pid,
                        external_hang: false,
                        remote_since_s,
                    }));
                }
            }
            let deadline = Duration::from_millis(slot.spec.deadline_ms);
            if let Some((at, _)) = slot.heartbeat.filter(|_| !deadline.is_zero()) {
                if at.elapsed() > deadline {
                    let external = slot.spec.external;
                    return Ok(Some(Failure {
                        slot: i,
                        cause: format!(
                            "{}hung (no heartbeat for {} ms)",
                            if external { "(external) " } else { "" },
                            at.elapsed().as_millis()
                        ),
                        clean_exit: false,
                        status: None,
                        pid,
                        external_hang: external,
                        remote_since_s,
                    }));
                }
            }
        }
        Ok(None)
    }

    /// Sends `signal` to slot `i`'s process.
    pub fn signal(&self, i: usize, signal: Signal) -> Result<()> {
        let pid = self
            .pid(i)
            .ok_or_else(|| anyhow!("service {} has no process", self.slots[i].name))?;
        kill(Pid::from_raw(pid as i32), signal)
            .with_context(|| format!("cannot signal service {} (pid {pid})", self.slots[i].name))
    }

    /// Kills and reaps slot `i`'s process, if it still runs.
    pub fn stop_for_good(&mut self, i: usize) {
        if let Some(mut child) = self.slots[i].child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }

    /// Whether slot `i` may restart after `failure` under its policy and restart budget.
    pub fn may_restart(&mut self, failure: &Failure) -> Result<(), String> {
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

    /// Notes a restart of slot `i`, now.
    pub fn count_restart(&mut self, i: usize) {
        let slot = &mut self.slots[i];
        slot.restarts += 1;
        slot.recent_restarts.push(Instant::now());
    }

    /// The delay before slot `i`'s next restart.
    pub fn restart_delay(&self, i: usize) -> Duration {
        let slot = &self.slots[i];
        slot.spec.restart_delay(slot.recent_restarts.len() as u32)
    }

    pub fn statuses(&self) -> Vec<ServiceStatus> {
        self.slots
            .iter()
            .enumerate()
            .map(|(i, s)| ServiceStatus {
                name: s.name.to_string(),
                pid: self.pid(i).unwrap_or(0),
                external: s.spec.external,
                remote: s.spec.remote,
                restarts: s.restarts,
                heartbeat_time_s: s.heartbeat.map(|h| h.1),
                rejected: s.counts.rejected,
                missing: s.counts.missing,
                fault: s.fault.clone(),
            })
            .collect()
    }

    /// Whether every service's process has sent its last heartbeat or exited.
    pub fn all_left(&mut self) -> bool {
        self.slots.iter_mut().all(|s| {
            s.left
                || s.child
                    .as_mut()
                    .is_some_and(|c| c.try_wait().ok().flatten().is_some())
        })
    }

    /// Waits for every service to exit, killing those still running after `grace`.
    pub fn reap(&mut self, grace: Duration) {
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
