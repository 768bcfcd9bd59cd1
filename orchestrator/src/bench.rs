//! `it2track bench`: timings of the maths and of the pipeline beside a raw iceoryx2 ring,
//! printed as JSON.

use crate::supervisor::faults::FaultRecord;
use crate::supervisor::isolation;
use crate::supervisor::services::Launch;
use crate::supervisor::{Pipeline, START_TIMEOUT};
use anyhow::{anyhow, bail, Context, Result};
use clap::Args;
use iceoryx2::prelude::*;
use it2track_iceoryx2::{open_topic, wait_loop, Input, Output, Runtime};
use it2track_services::config::scenario::{ControllerSpec, Scenario};
use it2track_services::config::supervision::{FaultAction, ProcessFault, ServiceSpec};
use it2track_services::model::fuzzy::{FisConfig, TypeReducer};
use it2track_services::node::host::POLL;
use it2track_services::sim::simulate;
use it2track_types::graph::Service;
use it2track_types::messages::{EpisodeReset, Tick, TickKind};
use serde_json::{json, Value};
use std::hint::black_box;
use std::path::Path;
use std::process::Command;
use std::time::Duration;
use std::time::Instant;

#[derive(Args)]
pub struct BenchArgs {
    /// Repetitions of each measurement; the median is reported.
    #[arg(long, default_value_t = 31)]
    repeats: usize,
    /// Print JSON (the only format; accepted for symmetry with other commands).
    #[arg(long)]
    json: bool,
    /// Run only the soak benchmark: this many kill-and-recover cycles in one run.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    soak: Option<u64>,
    /// Run only the Zenoh benchmarks: tuning workers and a remote plant on loopback.
    #[arg(long, conflicts_with = "soak")]
    zenoh: bool,
}

/// How long each workload runs before it is timed, so that the caches hold its data and its
/// first timing is not the process's first work (straight after start-up a 20 ms measurement
/// once ran 1.4 times slower; slow phases of the host can last longer, which the round-robin
/// order spreads over all workloads).
const WARM_UP: Duration = Duration::from_millis(100);

/// Something to time: one call of `run` makes one timing, reported divided by `per`.
pub(crate) struct Workload {
    per: f64,
    run: Box<dyn FnMut()>,
}

/// Median and spread of `repeats` timings of each workload. The timings are taken round-robin,
/// one of each workload in turn, so that a burst of load from the host (they last up to about a
/// second here) falls on every workload alike instead of on whichever ran then.
pub(crate) fn time_round_robin(repeats: usize, workloads: &mut [Workload]) -> Vec<Value> {
    for workload in workloads.iter_mut() {
        let warm_up = Instant::now();
        while warm_up.elapsed() < WARM_UP {
            (workload.run)();
        }
    }
    let mut timings = vec![Vec::with_capacity(repeats); workloads.len()];
    for _ in 0..repeats {
        for (workload, timings) in workloads.iter_mut().zip(&mut timings) {
            let start = Instant::now();
            (workload.run)();
            timings.push(start.elapsed().as_secs_f64() / workload.per);
        }
    }
    timings.into_iter().map(summary).collect()
}

/// Where the block inputs of a benchmark come from.
#[derive(Clone, Copy)]
pub(crate) enum BlockInputs {
    /// Scattered over the universe: each call far from the last, in a cell of the input plane
    /// visited before (the 2000 inputs repeat).
    Scattered,
    /// Scattered, each call the first in its cell: the switch-point memory is cleared before
    /// every call.
    FirstVisit,
    /// Along a smooth path, as a control loop feeds a block: each call near the last.
    Path,
}

/// 2000 evaluations of the default block with `reducer`.
pub(crate) fn block_evaluation(reducer: TypeReducer, inputs: BlockInputs) -> Workload {
    let mut fis = FisConfig {
        reducer,
        ..FisConfig::default()
    }
    .build()
    .expect("default block builds");
    const CALLS: usize = 2000;
    let step = match inputs {
        BlockInputs::Scattered | BlockInputs::FirstVisit => 0.618_033_988_7,
        BlockInputs::Path => 0.005,
    };
    let points: Vec<(f64, f64)> = (0..CALLS)
        .map(|i| {
            let t = i as f64 * step;
            ((t.sin()), (1.7 * t).cos())
        })
        .collect();
    let first_visit = matches!(inputs, BlockInputs::FirstVisit);
    Workload {
        per: CALLS as f64,
        run: Box::new(move || {
            for &(e, de) in &points {
                if first_visit {
                    fis.forget_switches();
                }
                black_box(fis.evaluate(black_box(e), black_box(de)));
            }
        }),
    }
}

/// One 1000-step infinity episode in process with `reducer`.
pub(crate) fn episode(reducer: TypeReducer) -> Result<Workload> {
    let mut scenario = Scenario::load("paper/infinity-aligned")?;
    if let ControllerSpec::It2Pid { fis, .. } = &mut scenario.controller {
        fis.reducer = reducer;
    }
    // The same episode runs every time: once it succeeds, it always does.
    simulate(&scenario)?;
    Ok(Workload {
        per: 1.0,
        run: Box::new(move || {
            black_box(simulate(&scenario).is_ok());
        }),
    })
}

/// Topic of hop `i` of the raw ring.
fn ring_topic(i: usize) -> String {
    format!("bench/ring/{i}")
}

/// Processes of the raw ring besides the bench itself; with the bench, six processes and six
/// hops per cycle, as on the pipeline's critical path (orchestrator, plant, disturbance,
/// controller, disturbance, logger, orchestrator).
const RING_PROCESSES: usize = 5;

/// One process of the raw ring: forwards every sample of hop `index - 1` to hop `index`.
pub fn ring_hop(index: usize, iox_config: &Path) -> Result<()> {
    let rt = Runtime::start(iox_config, &format!("ring{index}"))?;
    let input = Input::<Tick>::open(&rt, &ring_topic(index - 1))?;
    let output = Output::<Tick>::open(&rt, &ring_topic(index))?;
    wait_loop(&rt, &[&input], POLL, || {
        let mut more = true;
        for t in input.drain()? {
            output.send(t)?;
            more &= t.kind != TickKind::Shutdown as u32;
        }
        Ok(more)
    })?;
    Ok(())
}

/// A ring of plain iceoryx2 publish-subscribe + event hops, built from the same ports and
/// waits as the services: the bench sends a sample into hop 0 and waits for it at the end.
/// It lives in a pipeline's iceoryx2 namespace, on topics of its own.
struct RawRing {
    first: Output<Tick>,
    last: Input<Tick>,
    children: Vec<std::process::Child>,
    sent: u64,
    _rt: Runtime,
}

impl RawRing {
    fn start(iox_config: &Path) -> Result<RawRing> {
        let rt = Runtime::start(iox_config, "bench")?;
        let first = Output::<Tick>::open(&rt, &ring_topic(0))?;
        let last = Input::<Tick>::open(&rt, &ring_topic(RING_PROCESSES))?;
        let mut children = Vec::new();
        let connected = (|| -> Result<()> {
            let exe = std::env::current_exe()?;
            for i in 1..=RING_PROCESSES {
                let child = Command::new(&exe)
                    .args(["bench-hop", &i.to_string(), "--iox-config"])
                    .arg(iox_config)
                    .spawn()
                    .context("cannot start a ring process")?;
                children.push(child);
            }
            let topic = |i| open_topic::<Tick>(&rt.node, &ring_topic(i));
            let topics = (0..RING_PROCESSES)
                .map(topic)
                .collect::<Result<Vec<_>, _>>()?;
            let start = Instant::now();
            while topics
                .iter()
                .any(|p| p.data.dynamic_config().number_of_subscribers() < 1)
            {
                if start.elapsed() > Duration::from_secs(20) {
                    bail!("the ring processes did not connect within 20 s");
                }
                std::thread::sleep(Duration::from_millis(2));
            }
            Ok(())
        })();
        if let Err(e) = connected {
            // A hop that never connected would miss the shutdown sample.
            for child in &mut children {
                let _ = child.kill();
                let _ = child.wait();
            }
            return Err(e);
        }
        Ok(RawRing {
            first,
            last,
            children,
            sent: 0,
            _rt: rt,
        })
    }

    /// Sends `cycles` samples round the ring, one after the other.
    fn cycles(&mut self, cycles: u64) -> Result<()> {
        for _ in 0..cycles {
            let tick = self.sent;
            self.first.send(Tick {
                tick,
                ..Tick::default()
            })?;
            while !self.last.drain()?.iter().any(|t| t.tick == tick) {
                self.last.wait(Duration::from_secs(1))?;
            }
            self.sent += 1;
        }
        Ok(())
    }
}

impl Drop for RawRing {
    fn drop(&mut self) {
        let _ = self.first.send(Tick::SHUTDOWN);
        for child in &mut self.children {
            let _ = child.wait();
        }
    }
}

/// Cycles per raw-ring measurement.
const RING_CYCLES: u64 = 1000;

/// Lockstep ticks through the five services (repeated 1000-step infinity episodes on one
/// live pipeline), measured in turn with 1000 cycles of the raw ring, so both see the same
/// machine load.
fn pipeline_beside_ring(repeats: usize) -> Result<Value> {
    let dir = std::env::temp_dir().join(format!("it2track-bench-run-{}", std::process::id()));
    let scenario = Scenario::load("paper/infinity-aligned")?;
    let mut pipeline = Pipeline::start(
        &Launch::plan(vec!["--config".into(), "paper/infinity-aligned".into()]),
        &dir,
        START_TIMEOUT,
    )?;
    let mut ring = RawRing::start(pipeline.iox_config())?;
    let (mut ring_s, mut pipeline_s, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    let outcome = (0..repeats).try_for_each(|episode| -> Result<()> {
        let start = Instant::now();
        ring.cycles(RING_CYCLES)?;
        let cycle = start.elapsed().as_secs_f64() / RING_CYCLES as f64;
        let reset = EpisodeReset {
            episode: episode as u64,
            ..EpisodeReset::default()
        };
        let start = Instant::now();
        pipeline.complete_episode(reset, scenario.steps, None)?;
        let tick = start.elapsed().as_secs_f64() / (scenario.steps + 1) as f64;
        ring_s.push(cycle);
        pipeline_s.push(tick);
        ratios.push(tick / cycle);
        Ok(())
    });
    drop(ring);
    drop(pipeline);
    let _ = std::fs::remove_dir_all(&dir);
    outcome?;
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (tick, cycle) = (median(pipeline_s.clone()), median(ring_s.clone()));
    Ok(json!({
        "tick": summary(pipeline_s),
        "lockstep_ticks_per_s": 1.0 / tick,
        "raw_ring_6_hops": {"cycle": summary(ring_s), "cycles_per_s": 1.0 / cycle},
        "pipeline_vs_raw_ring": median(ratios),
        "episode_infinity_1000_steps_median_s": tick * (scenario.steps + 1) as f64,
    }))
}

/// Median, minimum and 90th percentile of `samples`.
fn summary(mut samples: Vec<f64>) -> Value {
    samples.sort_by(f64::total_cmp);
    json!({
        "median_s": samples[samples.len() / 2],
        "min_s": samples[0],
        "p90_s": samples[(samples.len() * 9) / 10],
    })
}

/// The peer library on the same block (also the test suite's cross-check), with a timing mode.
const PYIT2FLS_SCRIPT: &str = include_str!("../assets/pyit2fls_block.py");

/// The Python that runs peer scripts: `IT2TRACK_PYTHON`, else the project's `.venv` in the
/// working directory, else `python3` on `PATH`.
pub fn python() -> std::path::PathBuf {
    if let Some(p) = std::env::var_os("IT2TRACK_PYTHON") {
        return p.into();
    }
    let venv = Path::new(".venv/bin/python3");
    if venv.is_file() {
        return venv.to_path_buf();
    }
    "python3".into()
}

/// PyIT2FLS's KM on the same block, in seconds per evaluation (the peer library); an
/// explanation instead where Python or pyit2fls is missing.
fn pyit2fls_block(repeats: usize) -> Value {
    let run = || -> Result<f64> {
        let python = python();
        let mut child = Command::new(&python)
            .args(["-", "--seed", "1", "--count", "45", "--time"])
            .arg(repeats.to_string())
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .with_context(|| format!("cannot start {}", python.display()))?;
        std::io::Write::write_all(
            child.stdin.as_mut().context("the Python process's stdin")?,
            PYIT2FLS_SCRIPT.as_bytes(),
        )?;
        drop(child.stdin.take());
        let out = child.wait_with_output()?;
        if !out.status.success() {
            bail!("{}", String::from_utf8_lossy(&out.stderr).trim());
        }
        let v: Value = serde_json::from_slice(&out.stdout)?;
        v["km_seconds_per_block"]
            .as_f64()
            .ok_or_else(|| anyhow!("no timing in {v}"))
    };
    match run() {
        Ok(s) => json!({"median_s": s}),
        Err(e) => json!({"unavailable": format!("{e:#}")}),
    }
}

/// Processes started by this orchestrator that still run, and this process's shared-memory
/// files.
fn leftovers() -> (usize, usize) {
    let pid = std::process::id();
    let processes = isolation::service_processes()
        .into_iter()
        .filter(|(_, orchestrator)| *orchestrator == pid)
        .count();
    (processes, isolation::shared_memory_of(pid).len())
}

fn spread(mut values: Vec<f64>) -> Value {
    values.sort_by(f64::total_cmp);
    let pick = |q: f64| values[((values.len() - 1) as f64 * q).round() as usize];
    json!({"p50": pick(0.5), "p99": pick(0.99), "max": pick(1.0)})
}

/// `cycles` kill-and-recover cycles in one live pipeline: each a 60-step star episode in
/// which the next service in turn is killed at tick 30.
fn soak(cycles: u64) -> Result<Value> {
    const STEPS: u64 = 60;
    let dir = std::env::temp_dir().join(format!("it2track-bench-soak-{}", std::process::id()));
    let spec = ServiceSpec {
        max_restarts: 1000,
        restart_delay_ms: 0,
        ..ServiceSpec::default()
    };
    let launch = Launch {
        services: Service::names()
            .iter()
            .map(|s| (s.to_string(), spec.clone()))
            .collect(),
        ..Launch::plan(vec!["--config".into(), "paper/star".into()])
    };
    let start = Instant::now();
    let mut pipeline = Pipeline::start(&launch, &dir, START_TIMEOUT)?;
    for i in 0..cycles {
        let fault = ProcessFault {
            service: launch.running[i as usize % launch.running.len()]
                .name()
                .to_string(),
            action: FaultAction::Kill,
            tick: STEPS / 2,
        };
        pipeline
            .episode(EpisodeReset::default(), STEPS, None, &[fault])?
            .ok_or_else(|| anyhow!("cycle {i}: the episode ended early"))?;
    }
    let faults = std::mem::take(&mut pipeline.faults);
    let restarts: Vec<Value> = pipeline
        .services()
        .iter()
        .map(|s| json!({"name": s.name, "restarts": s.restarts}))
        .collect();
    drop(pipeline);
    let elapsed = start.elapsed().as_secs_f64();
    // Every interrupted attempt's log must hold each tick it completed.
    let rows = |path: &str| {
        std::fs::read_to_string(path).map_or(0, |t| t.lines().count().saturating_sub(1) as u64)
    };
    let missing: u64 = faults
        .iter()
        .map(|f| f.ticks_lost - f.attempt_log.as_deref().map_or(0, rows).min(f.ticks_lost))
        .sum();
    let _ = std::fs::remove_dir_all(&dir);
    let (processes, files) = leftovers();
    let ms = |f: &dyn Fn(&FaultRecord) -> Option<f64>| {
        spread(faults.iter().filter_map(f).map(|s| s * 1e3).collect())
    };
    Ok(json!({
        "cycles": cycles,
        "recovered": faults.iter().filter(|f| f.recover_s.is_some()).count(),
        "detect_ms": ms(&|f| f.detect_s),
        "recover_ms": ms(&|f| f.recover_s),
        "ticks_rerun": faults.iter().map(|f| f.ticks_lost).sum::<u64>(),
        "ticks_missing_from_logs": missing,
        "restarts": restarts,
        "elapsed_s": elapsed,
        "leftover_processes": processes,
        "leftover_shm_files": files,
    }))
}

pub fn run(args: BenchArgs) -> Result<()> {
    if let Some(cycles) = args.soak {
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({"soak": soak(cycles)?}))?
        );
        return Ok(());
    }
    let repeats = args.repeats.max(3);
    if args.zenoh {
        let report = json!({"zenoh": crate::remote::bench(repeats)});
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    let mut workloads = Vec::new();
    for reducer in TypeReducer::ALL {
        workloads.push(block_evaluation(reducer, BlockInputs::Scattered));
        workloads.push(block_evaluation(reducer, BlockInputs::FirstVisit));
        workloads.push(block_evaluation(reducer, BlockInputs::Path));
        workloads.push(episode(reducer)?);
    }
    let timings = time_round_robin(repeats, &mut workloads);
    let (mut blocks, mut first_visits, mut blocks_on_path, mut episodes) = Default::default();
    for (reducer, timing) in TypeReducer::ALL.iter().zip(timings.chunks(4)) {
        let name = reducer.name().to_string();
        let insert = |map: &mut serde_json::Map<String, Value>, value: &Value| {
            map.insert(name.clone(), value.clone());
        };
        insert(&mut blocks, &timing[0]);
        insert(&mut first_visits, &timing[1]);
        insert(&mut blocks_on_path, &timing[2]);
        insert(&mut episodes, &timing[3]);
    }
    // The peer has no memory of earlier calls: it is compared with a first visit.
    let peer = pyit2fls_block(repeats.min(11));
    let ours = first_visits["centroid-km"]["median_s"]
        .as_f64()
        .unwrap_or(f64::NAN);
    let peer_ratio = peer["median_s"].as_f64().map(|s| s / ours);
    let mut pipeline = pipeline_beside_ring(repeats)?;
    pipeline["pipeline_vs_inproc_episode"] = json!(
        pipeline["episode_infinity_1000_steps_median_s"]
            .as_f64()
            .unwrap_or(f64::NAN)
            / episodes["centroid-km"]["median_s"]
                .as_f64()
                .unwrap_or(f64::NAN)
    );
    let report = json!({
        "block_evaluation_101_points": blocks,
        "block_evaluation_101_points_first_visit": first_visits,
        "block_evaluation_101_points_along_a_path": blocks_on_path,
        "episode_infinity_1000_steps": episodes,
        "pyit2fls_0_9_block_km": {"timing": peer, "times_centroid_km": peer_ratio},
        "pipeline": pipeline,
        "zenoh": crate::remote::bench(repeats),
    });
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(())
}
