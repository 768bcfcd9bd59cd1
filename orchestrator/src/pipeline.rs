//! `it2track run`: the orchestrator. It isolates the run in its own iceoryx2 prefix,
//! starts the five service processes, drives the clock and collects the result.

use anyhow::{anyhow, bail, Context, Result};
use iceoryx2::prelude::*;
use it2track_services::ipc::{Input, Output, Payload, Runtime, ORCHESTRATOR_PID_VAR};
use it2track_services::processes::SERVICES;
use it2track_services::scenario::ServiceSpec;
use it2track_services::sim::EpisodeResult;
use it2track_types::messages::{
    open_topic, tick_kind, topics, ControlMsg, EpisodeReset, EpisodeResultMsg, PoseMsg,
    ReferenceMsg, Tick, TickDone, WheelMsg,
};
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

/// The run's status for `it2track ps`, beside its iceoryx2 resources.
pub const STATUS_FILE: &str = "status.json";
/// How often a running pipeline rewrites its status.
const STATUS_INTERVAL: Duration = Duration::from_millis(200);

/// The root under which every run keeps its iceoryx2 resources, one directory per orchestrator pid.
pub fn runs_root() -> PathBuf {
    std::env::temp_dir().join("it2track-iox")
}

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

#[derive(serde::Serialize, serde::Deserialize)]
pub struct ServiceStatus {
    pub name: String,
    pub pid: u32,
    pub restarts: u32,
}

/// Prefix of every iceoryx2 resource of a run of this orchestrator process.
fn prefix_for(pid: u32) -> String {
    format!("it2t{pid}_")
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

/// Removes the leftovers of runs whose orchestrator no longer exists.
fn clean_stale_runs() {
    let Ok(entries) = std::fs::read_dir("/dev/shm") else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().to_string();
        let Some(pid) = name
            .strip_prefix("it2t")
            .and_then(|rest| rest.split('_').next())
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        if !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_file(entry.path());
        }
    }
    if let Ok(roots) = std::fs::read_dir(runs_root()) {
        for root in roots.flatten() {
            let pid = root.file_name().to_string_lossy().parse::<u32>().ok();
            if pid.is_some_and(|p| !Path::new(&format!("/proc/{p}")).exists()) {
                let _ = std::fs::remove_dir_all(root.path());
            }
        }
    }
}

/// The run's iceoryx2 resources: a prefix and a root path nobody else uses.
pub struct Isolation {
    prefix: String,
    root: PathBuf,
    pub config_file: PathBuf,
}

impl Isolation {
    pub fn create(run_dir: &Path) -> Result<Isolation> {
        let pid = std::process::id();
        let prefix = prefix_for(pid);
        let root = runs_root().join(pid.to_string());
        std::fs::create_dir_all(&root)?;
        let config_file = run_dir.join("iceoryx2.toml");
        std::fs::write(
            &config_file,
            format!(
                "[global]\nprefix = \"{prefix}\"\nroot-path = \"{}/\"\n",
                root.display()
            ),
        )?;
        Ok(Isolation {
            prefix,
            root,
            config_file,
        })
    }

    /// Where `it2track ps` finds the run's status.
    pub fn status_file(&self) -> PathBuf {
        self.root.join(STATUS_FILE)
    }

    /// Deletes every shared-memory file and the root directory of the run.
    pub fn remove(&self) {
        if let Ok(entries) = std::fs::read_dir("/dev/shm") {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().starts_with(&self.prefix) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
        let _ = std::fs::remove_dir_all(&self.root);
    }
}

/// What the services run, and how each is provided.
pub struct Launch {
    /// The plan every `it2track service` gets: `--config F [--gains G]` or `--tuning T`.
    pub plan_args: Vec<String>,
    /// The scenario, for `IT2TRACK_CONFIG`.
    pub config: Option<String>,
    /// Services started from another command, or external.
    pub services: BTreeMap<String, ServiceSpec>,
}

impl Launch {
    pub fn plan(plan_args: Vec<String>) -> Launch {
        Launch {
            plan_args,
            config: None,
            services: BTreeMap::new(),
        }
    }

    pub fn external(&self) -> Vec<&str> {
        SERVICES
            .into_iter()
            .filter(|n| self.services.get(*n).is_some_and(|s| s.external))
            .collect()
    }
}

struct Services {
    children: Vec<(&'static str, Child)>,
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
                    bail!("cannot start service {name} ({program}): no such program");
                }
            }
        }
        let mut services = Services {
            children: Vec::new(),
        };
        for name in SERVICES {
            let spec = launch.services.get(name).cloned().unwrap_or_default();
            if spec.external {
                continue;
            }
            let mut command = match &spec.command {
                Some(program) => {
                    let mut c = Command::new(&program[0]);
                    c.args(&program[1..]);
                    c
                }
                None => {
                    let mut c = Command::new(&exe);
                    c.args(["service", name]).args(&launch.plan_args);
                    c.arg("--run-dir").arg(run_dir).arg("--iox-config").arg(iox);
                    c
                }
            };
            command
                .args(&spec.args)
                .envs(&spec.env)
                .env("IT2TRACK_SERVICE", name)
                .env(ORCHESTRATOR_PID_VAR, std::process::id().to_string())
                .env("IT2TRACK_IOX_CONFIG", iox)
                .env("IT2TRACK_RUN_DIR", run_dir)
                .env("IT2TRACK_CONFIG", launch.config.clone().unwrap_or_default())
                .stdin(Stdio::null());
            let child = command.spawn().with_context(|| {
                format!(
                    "cannot start service {name} ({})",
                    spec.command.as_ref().map_or("it2track service", |c| &c[0])
                )
            });
            match child {
                Ok(child) => services.children.push((name, child)),
                Err(e) => {
                    services.reap(Duration::ZERO);
                    return Err(e);
                }
            }
        }
        Ok(services)
    }

    /// An error naming the first service that has exited.
    fn check_alive(&mut self) -> Result<()> {
        for (name, child) in &mut self.children {
            if let Some(status) = child.try_wait()? {
                bail!("service {name} exited unexpectedly ({status})");
            }
        }
        Ok(())
    }

    /// Waits for every service to exit, killing those still running after `grace`.
    fn reap(&mut self, grace: Duration) {
        let deadline = Instant::now() + grace;
        for (_, child) in &mut self.children {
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
    };
    let mut pipeline = Pipeline::start(&launch, &run_dir)?;
    let period = options
        .tick_ms
        .map(|ms| ms as f64 / 1000.0)
        .unwrap_or(scenario.period);
    // Hardware keeps its own time: with an external service the clock is always paced.
    let paced = options.realtime || options.tick_ms.is_some() || !launch.external().is_empty();
    let pacing = paced.then_some(period);
    let reset = EpisodeReset {
        episode: 0,
        ..EpisodeReset::default()
    };
    let (result, timing) = pipeline.episode(reset, scenario.steps, pacing)?;
    let run_dir = pipeline.run_dir.clone();
    drop(pipeline);
    crate::mcap_log::write(&run_dir)?;
    let note = crate::plot_note(&run_dir, &scenario.name, options.no_plots)?;
    if options.json {
        let mut value = crate::report::json(&scenario, &result);
        value["run_dir"] = json!(run_dir.display().to_string());
        value["clock"] = timing;
        println!("{value}");
    } else {
        print!("{}", crate::report::table(&scenario, &result));
        println!(
            "run directory: {} (ticks.csv, ticks.bin, ticks.mcap, result.json)",
            run_dir.display()
        );
        print!("{note}");
    }
    Ok(())
}

/// The ports the orchestrator drives the services with.
struct Clock {
    status: RunStatus,
    status_file: PathBuf,
    status_written: Instant,
    rt: Runtime,
    ticks: Output<Tick>,
    resets: Output<EpisodeReset>,
    done: Input<TickDone>,
    results: Input<EpisodeResultMsg>,
    services: Services,
}

/// A live pipeline: the five services in their own iceoryx2 resources, ready for episodes.
pub struct Pipeline {
    clock: Option<Clock>,
    isolation: Isolation,
    pub run_dir: PathBuf,
}

impl Pipeline {
    pub fn start(launch: &Launch, run_dir: &Path) -> Result<Pipeline> {
        clean_stale_runs();
        std::fs::create_dir_all(run_dir)
            .with_context(|| format!("cannot create {}", run_dir.display()))?;
        let run_dir = run_dir.canonicalize()?;
        let isolation = Isolation::create(&run_dir)?;
        let mut pipeline = Pipeline {
            clock: None,
            isolation,
            run_dir,
        };
        let iox = &pipeline.isolation.config_file;
        let rt = Runtime::start(iox, "orchestrator").map_err(|e| anyhow!(e))?;
        let open = || -> Result<_> {
            Ok((
                Output::<Tick>::open(&rt, topics::TICK).map_err(|e| anyhow!(e))?,
                Output::<EpisodeReset>::open(&rt, topics::EPISODE).map_err(|e| anyhow!(e))?,
                Input::<TickDone>::open(&rt, topics::TICK_DONE).map_err(|e| anyhow!(e))?,
                Input::<EpisodeResultMsg>::open(&rt, topics::EPISODE_RESULT)
                    .map_err(|e| anyhow!(e))?,
            ))
        };
        let (ticks, resets, done, results) = open()?;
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
            services: services
                .children
                .iter()
                .map(|(name, child)| ServiceStatus {
                    name: name.to_string(),
                    pid: child.id(),
                    restarts: 0,
                })
                .collect(),
        };
        let clock = pipeline.clock.insert(Clock {
            status,
            status_file: pipeline.isolation.status_file(),
            status_written: Instant::now(),
            rt,
            ticks,
            resets,
            done,
            results,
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

    /// Runs one episode: the reset, `steps` step ticks and the final tick, in lockstep or
    /// paced at `pacing` seconds. Returns the logger's result and the clock's timing.
    pub fn episode(
        &mut self,
        reset: EpisodeReset,
        steps: u64,
        pacing: Option<f64>,
    ) -> Result<(EpisodeResult, serde_json::Value)> {
        let c = self.clock.as_mut().expect("a started pipeline");
        let episode = reset.episode;
        c.resets.send(reset).map_err(|e| anyhow!(e))?;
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
            let kind = if k == steps {
                tick_kind::FINAL
            } else {
                tick_kind::STEP
            };
            c.ticks.send(tick(k, kind)).map_err(|e| anyhow!(e))?;
            let done = wait_done(&c.rt, &c.done, &mut c.services, episode, k)?;
            c.status.episode = episode;
            c.status.tick = Some(k);
            if c.status_written.elapsed() >= STATUS_INTERVAL {
                c.write_status()?;
            }
            if done.episode_over == 1 {
                break;
            }
        }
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
}

impl Clock {
    fn write_status(&mut self) -> Result<()> {
        self.status.tick_time_s = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64());
        let tmp = self.status_file.with_extension("tmp");
        std::fs::write(&tmp, serde_json::to_string(&self.status)?)?;
        std::fs::rename(&tmp, &self.status_file)?;
        self.status_written = Instant::now();
        Ok(())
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

/// Waits until every topic has all its subscribers: after that no sample is lost.
fn wait_for_subscribers(rt: &Runtime, services: &mut Services, timeout: Duration) -> Result<()> {
    let deadline = Instant::now() + timeout;
    wait_for::<Tick>(rt, services, deadline, topics::TICK, 5)?;
    wait_for::<EpisodeReset>(rt, services, deadline, topics::EPISODE, 5)?;
    wait_for::<ReferenceMsg>(rt, services, deadline, topics::REFERENCE, 2)?;
    wait_for::<PoseMsg>(rt, services, deadline, topics::POSE, 2)?;
    wait_for::<PoseMsg>(rt, services, deadline, topics::MEASURED_POSE, 2)?;
    wait_for::<ControlMsg>(rt, services, deadline, topics::CONTROL, 2)?;
    wait_for::<WheelMsg>(rt, services, deadline, topics::WHEELS, 2)?;
    wait_for::<TickDone>(rt, services, deadline, topics::TICK_DONE, 1)
}

fn wait_for<T: Payload>(
    rt: &Runtime,
    services: &mut Services,
    deadline: Instant,
    name: &str,
    count: usize,
) -> Result<()> {
    let topic = open_topic::<T>(&rt.node, name).map_err(|e| anyhow!(e))?;
    loop {
        let have = topic.data.dynamic_config().number_of_subscribers();
        if have >= count {
            return Ok(());
        }
        services.check_alive()?;
        if rt.should_stop() {
            bail!("interrupted during start-up");
        }
        if Instant::now() > deadline {
            bail!("{name}: only {have} of {count} subscribers connected in time");
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn wait_done(
    rt: &Runtime,
    done: &Input<TickDone>,
    services: &mut Services,
    episode: u64,
    tick: u64,
) -> Result<TickDone> {
    let start = Instant::now();
    loop {
        for d in done.drain().map_err(|e| anyhow!(e))? {
            if d.episode == episode && d.tick == tick {
                return Ok(d);
            }
        }
        services.check_alive()?;
        if start.elapsed() > TICK_TIMEOUT {
            bail!("tick {tick} was not completed within {TICK_TIMEOUT:?}");
        }
        // A signal interrupts the wait itself; the stop flag tells it apart from a failure.
        let waited = done.wait(Duration::from_millis(20));
        if rt.should_stop() {
            bail!("interrupted at tick {tick}");
        }
        waited.map_err(|e| anyhow!(e))?;
    }
}
