//! The bench beyond one host, on loopback Zenoh: evaluations per second on 1, 2 and 4 tuning
//! workers beside the in-process simulator, and a tick through a remote plant, and through the
//! plant of an emulated ROS 2 robot, beside a tick through the local one.

use crate::supervisor::services::Launch;
use crate::supervisor::{Pipeline, START_TIMEOUT};
use anyhow::{Context, Result};
use it2track_services::config::scenario::Scenario;
use it2track_services::config::supervision::ServiceSpec;
use it2track_services::config::zenoh::ZenohSection;
use it2track_services::tune::config::Tuning;
use it2track_services::tune::objective::Trial;
use it2track_types::messages::EpisodeReset;
use it2track_zenoh::workers::{fingerprint, WorkerPool};
use serde_json::{json, Value};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const TUNER: &str = "tune/star";
const SCENARIO: &str = "paper/infinity-aligned";

/// A child process, killed when dropped.
struct Spawned(Child);

impl Drop for Spawned {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_port() -> Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

fn it2track(args: &[&str]) -> Result<Spawned> {
    let exe = std::env::current_exe().context("cannot find the it2track executable")?;
    Ok(Spawned(
        Command::new(exe)
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .context("cannot start an it2track process")?,
    ))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Each tick's time in `repeats` lockstep episodes of `steps` steps through a pipeline of
/// `launch` in `dir`. One pipeline at a time: a process holds one run's iceoryx2 config.
fn tick_times(launch: &Launch, dir: &Path, steps: u64, repeats: usize) -> Result<Vec<f64>> {
    let mut pipeline = Pipeline::start(launch, dir, START_TIMEOUT)?;
    let mut times = Vec::new();
    for episode in 0..repeats {
        let reset = EpisodeReset {
            episode: episode as u64,
            ..EpisodeReset::default()
        };
        let start = Instant::now();
        pipeline.complete_episode(reset, steps, None)?;
        times.push(start.elapsed().as_secs_f64() / (steps + 1) as f64);
    }
    Ok(times)
}

fn section(namespace: &str, connect: Vec<String>) -> ZenohSection {
    ZenohSection {
        namespace: namespace.to_string(),
        connect,
        ..ZenohSection::default()
    }
}

/// Evaluations per second of one tune/star batch: in process on one thread and on every
/// core, and on 1, 2 and 4 workers of one thread each.
fn workers(repeats: usize) -> Result<Value> {
    let tuning = Tuning::load(TUNER)?;
    let batch = tuning
        .optimizer(tuning.file.tuner.seed)?
        .ask()
        .context("the tuner has a first batch")?;
    // The first batch is the whole population: every episode of every candidate runs.
    let trials = Trial::batch(batch.clone(), &vec![f64::INFINITY; batch.len()]);
    let namespace = format!("bench-{}", std::process::id());
    let endpoints = (0..4)
        .map(|_| Ok(format!("tcp/127.0.0.1:{}", free_port()?)))
        .collect::<Result<Vec<_>>>()?;
    let _workers = endpoints
        .iter()
        .map(|e| {
            it2track(&[
                "worker",
                "--config",
                TUNER,
                "--threads",
                "1",
                "--listen",
                e,
                "--namespace",
                &namespace,
            ])
        })
        .collect::<Result<Vec<_>>>()?;
    let objective = &tuning.objective;
    let rate = |evaluate: &mut dyn FnMut() -> Result<()>| -> Result<f64> {
        evaluate()?;
        let mut times = Vec::new();
        for _ in 0..repeats {
            let start = Instant::now();
            evaluate()?;
            times.push(start.elapsed().as_secs_f64());
        }
        Ok(batch.len() as f64 / median(times))
    };
    let one_thread = rate(&mut || {
        for x in &batch {
            objective.evaluate(x)?;
        }
        Ok(())
    })?;
    let every_core = rate(&mut || {
        use rayon::prelude::*;
        batch
            .par_iter()
            .map(|x| objective.evaluate(x))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(())
    })?;
    let mut on_workers = serde_json::Map::new();
    for n in [1, 2, 4] {
        let session = it2track_zenoh::open(&section(&namespace, endpoints[..n].to_vec()))?;
        let mut pool = WorkerPool::new(
            session,
            fingerprint(objective),
            Duration::from_secs(60),
            Duration::from_secs(20),
        )?;
        let per_s = rate(&mut || {
            pool.evaluate(&trials)?;
            Ok(())
        })?;
        on_workers.insert(n.to_string(), json!(per_s));
    }
    Ok(json!({
        "batch": batch.len(),
        "tuner": TUNER,
        "inproc_one_thread_per_s": one_thread,
        "inproc_every_core_per_s": every_core,
        "loopback_workers_one_thread_each_per_s": on_workers,
    }))
}

/// Lockstep ticks of 1000-step infinity episodes through a pipeline whose plant is remote
/// (its bridge and `service plant --zenoh`), after as many through a pipeline whose plant
/// is local.
fn remote_plant(repeats: usize) -> Result<Value> {
    let scenario = Scenario::load(SCENARIO)?;
    let namespace = format!("bench-plant-{}", std::process::id());
    let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
    let _plant = it2track(&[
        "service",
        "plant",
        "--config",
        SCENARIO,
        "--zenoh",
        &endpoint,
        "--namespace",
        &namespace,
    ])?;
    let plan = vec!["--config".to_string(), SCENARIO.to_string()];
    let mut launch = Launch::plan(plan.clone());
    launch.services.insert(
        "plant".into(),
        ServiceSpec {
            remote: true,
            args: vec![
                "--zenoh-listen".into(),
                endpoint.clone(),
                "--namespace".into(),
                namespace.clone(),
            ],
            ..ServiceSpec::default()
        },
    );
    let base = std::env::temp_dir().join(format!("it2track-bench-zenoh-{}", std::process::id()));
    let ticks =
        |launch: &Launch, dir: &str| tick_times(launch, &base.join(dir), scenario.steps, repeats);
    let local_s = ticks(&Launch::plan(plan), "local");
    let remote_s = ticks(&launch, "remote");
    let _ = std::fs::remove_dir_all(&base);
    let (local_s, remote_s) = (local_s?, remote_s?);
    let (remote, local) = (median(remote_s), median(local_s));
    Ok(json!({
        "scenario": SCENARIO,
        "local_plant_tick_median_s": local,
        "remote_plant_tick_median_s": remote,
        "remote_vs_local": remote / local,
    }))
}

/// The emulated ROS 2 robot (also the test suite's), run by the project's Python.
const ROBOT_SCRIPT: &str = include_str!("../assets/ros2_robot.py");

/// Lockstep ticks of 1000-step infinity episodes through a pipeline whose plant drives an
/// emulated ROS 2 robot on loopback (its router and node in one Python process on
/// eclipse-zenoh), after as many through a pipeline whose plant is local.
fn ros2_plant(repeats: usize) -> Result<Value> {
    let base = std::env::temp_dir().join(format!("it2track-bench-ros2-{}", std::process::id()));
    std::fs::create_dir_all(&base)?;
    let router = format!("tcp/127.0.0.1:{}", free_port()?);
    let python = crate::bench::python();
    let mut robot = Command::new(&python)
        .args(["-", "--router", &router])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("cannot start {}", python.display()))?;
    std::io::Write::write_all(
        robot.stdin.as_mut().context("the robot's stdin")?,
        ROBOT_SCRIPT.as_bytes(),
    )?;
    drop(robot.stdin.take());
    let mut robot = Spawned(robot);
    let mut ready = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(robot.0.stdout.take().context("the robot's stdout")?),
        &mut ready,
    )?;
    if ready.trim() != "ready" {
        let mut why = String::new();
        if let Some(mut e) = robot.0.stderr.take() {
            std::io::Read::read_to_string(&mut e, &mut why)?;
        }
        anyhow::bail!(
            "the emulated robot did not start ({}; it needs eclipse-zenoh and rosbags): {}",
            python.display(),
            why.trim()
        );
    }
    let (_, text) = it2track_services::config::source::SCENARIOS
        .embedded(SCENARIO)
        .context("the bench's scenario is embedded")?;
    let config = base.join("infinity-ros2.toml");
    let robot_table = format!("[services.plant]\nros2 = {{ router = \"{router}\" }}\n");
    std::fs::write(&config, format!("{text}\n{robot_table}"))?;
    let scenario = Scenario::load(&config.display().to_string())?;
    let plan = |config: &str| vec!["--config".to_string(), config.to_string()];
    let mut launch = Launch::plan(plan(&config.display().to_string()));
    launch.services = scenario.services.clone();
    let ticks =
        |launch: &Launch, dir: &str| tick_times(launch, &base.join(dir), scenario.steps, repeats);
    let local_s = ticks(&Launch::plan(plan(SCENARIO)), "local");
    let ros2_s = ticks(&launch, "ros2");
    drop(robot);
    let _ = std::fs::remove_dir_all(&base);
    let (local_s, ros2_s) = (local_s?, ros2_s?);
    let (ros2, local) = (median(ros2_s), median(local_s));
    Ok(json!({
        "scenario": SCENARIO,
        "robot": "orchestrator/assets/ros2_robot.py on the project's Python (tests/requirements.txt: eclipse-zenoh 1.10.2)",
        "local_plant_tick_median_s": local,
        "ros2_plant_tick_median_s": ros2,
        "ros2_vs_local": ros2 / local,
    }))
}

/// The three measurements; each reports its own failure instead of failing the bench.
pub fn measure(repeats: usize) -> Value {
    let report = |r: Result<Value>| r.unwrap_or_else(|e| json!({"unavailable": format!("{e:#}")}));
    json!({
        "tuning_workers": report(workers(repeats.min(7))),
        "remote_plant": report(remote_plant(repeats.min(11))),
        "ros2_plant": report(ros2_plant(repeats.min(11))),
    })
}
