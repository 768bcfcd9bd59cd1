//! `it2track bench`: timings of the maths and of the pipeline beside a raw iceoryx2 ring,
//! printed as JSON.

use crate::pipeline::{Isolation, Launch, Pipeline};
use anyhow::{anyhow, bail, Context, Result};
use clap::Args;
use iceoryx2::prelude::*;
use it2track_services::fuzzy::{FisConfig, TypeReducer};
use it2track_services::ipc::{wait_loop, Input, Output, Runtime};
use it2track_services::scenario::{ControllerSpec, Scenario};
use it2track_services::sim::simulate;
use it2track_types::messages::{open_topic, tick_kind, EpisodeReset, Tick};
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
}

/// Median and spread of `repeats` timings of `f`, in seconds per call of `f` divided by `per`.
fn time(repeats: usize, per: f64, mut f: impl FnMut()) -> Value {
    let mut samples: Vec<f64> = (0..repeats)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64() / per
        })
        .collect();
    samples.sort_by(f64::total_cmp);
    json!({
        "median_s": samples[samples.len() / 2],
        "min_s": samples[0],
        "p90_s": samples[(samples.len() * 9) / 10],
    })
}

pub(crate) fn block_evaluation(reducer: TypeReducer, repeats: usize) -> Value {
    let mut fis = FisConfig {
        reducer,
        ..FisConfig::default()
    }
    .build()
    .expect("default block builds");
    const CALLS: usize = 2000;
    let inputs: Vec<(f64, f64)> = (0..CALLS)
        .map(|i| {
            let t = i as f64 * 0.618_033_988_7;
            ((t.sin()), (1.7 * t).cos())
        })
        .collect();
    time(repeats, CALLS as f64, || {
        for &(e, de) in &inputs {
            black_box(fis.evaluate(black_box(e), black_box(de)));
        }
    })
}

pub(crate) fn episode(reducer: TypeReducer, repeats: usize) -> Result<Value> {
    let mut scenario = Scenario::load("paper/infinity-aligned")?;
    if let ControllerSpec::It2Pid { fis, .. } = &mut scenario.controller {
        fis.reducer = reducer;
    }
    let mut outcome = Ok(());
    let timing = time(repeats, 1.0, || {
        if let Err(e) = simulate(&scenario, |_| {}) {
            outcome = Err(e);
        }
    });
    outcome.map_err(anyhow::Error::msg)?;
    Ok(timing)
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
    let rt = Runtime::start(iox_config, &format!("ring{index}")).map_err(|e| anyhow!(e))?;
    let input = Input::<Tick>::open(&rt, &ring_topic(index - 1)).map_err(|e| anyhow!(e))?;
    let output = Output::<Tick>::open(&rt, &ring_topic(index)).map_err(|e| anyhow!(e))?;
    wait_loop(&rt, &[&input], || {
        let mut more = true;
        for t in input.drain()? {
            output.send(t)?;
            more &= t.kind != tick_kind::SHUTDOWN;
        }
        Ok(more)
    })
    .map_err(|e| anyhow!(e))
}

/// Cycles per second of a ring of plain iceoryx2 publish-subscribe + event hops, built
/// from the same ports and waits as the services.
fn raw_ring(cycles: u64, repeats: usize) -> Result<Value> {
    let dir = std::env::temp_dir().join(format!("it2track-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let isolation = Isolation::create(&dir)?;
    let outcome = (|| -> Result<Value> {
        let rt = Runtime::start(&isolation.config_file, "bench").map_err(|e| anyhow!(e))?;
        let first = Output::<Tick>::open(&rt, &ring_topic(0)).map_err(|e| anyhow!(e))?;
        let last = Input::<Tick>::open(&rt, &ring_topic(RING_PROCESSES)).map_err(|e| anyhow!(e))?;
        let exe = std::env::current_exe()?;
        let mut children = (1..=RING_PROCESSES)
            .map(|i| {
                Command::new(&exe)
                    .args(["bench-hop", &i.to_string(), "--iox-config"])
                    .arg(&isolation.config_file)
                    .spawn()
                    .context("cannot start a ring process")
            })
            .collect::<Result<Vec<_>>>()?;
        let topic = |i| open_topic::<Tick>(&rt.node, &ring_topic(i)).map_err(|e| anyhow!(e));
        let ports = (0..RING_PROCESSES).map(topic).collect::<Result<Vec<_>>>()?;
        let start = Instant::now();
        while ports
            .iter()
            .any(|p| p.data.dynamic_config().number_of_subscribers() < 1)
        {
            if start.elapsed() > Duration::from_secs(20) {
                bail!("the ring processes did not connect within 20 s");
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        let mut sent = 0u64;
        let mut cycle = || -> Result<()> {
            first
                .send(Tick {
                    tick: sent,
                    ..Tick::default()
                })
                .map_err(|e| anyhow!(e))?;
            loop {
                if last
                    .drain()
                    .map_err(|e| anyhow!(e))?
                    .iter()
                    .any(|t| t.tick == sent)
                {
                    sent += 1;
                    return Ok(());
                }
                last.wait(Duration::from_secs(1)).map_err(|e| anyhow!(e))?;
            }
        };
        let mut failure = Ok(());
        let timing = time(repeats, cycles as f64, || {
            for _ in 0..cycles {
                if let Err(e) = cycle() {
                    failure = Err(e);
                    return;
                }
            }
        });
        let _ = first.send(Tick {
            kind: tick_kind::SHUTDOWN,
            ..Tick::default()
        });
        for child in &mut children {
            let _ = child.wait();
        }
        failure?;
        Ok(timing)
    })();
    isolation.remove();
    let _ = std::fs::remove_dir_all(&dir);
    outcome
}

/// Lockstep ticks through the five services: repeated 1000-step infinity episodes on one
/// live pipeline.
fn pipeline_episodes(repeats: usize) -> Result<Value> {
    let dir = std::env::temp_dir().join(format!("it2track-bench-run-{}", std::process::id()));
    let scenario = Scenario::load("paper/infinity-aligned")?;
    let mut pipeline = Pipeline::start(
        &Launch::plan(vec!["--config".into(), "paper/infinity-aligned".into()]),
        &dir,
    )?;
    let mut episode = 0;
    let mut failure = Ok(());
    let timing = time(repeats, 1.0, || {
        let reset = EpisodeReset {
            episode,
            ..EpisodeReset::default()
        };
        episode += 1;
        if let Err(e) = pipeline.episode(reset, scenario.steps, None) {
            failure = Err(e);
        }
    });
    drop(pipeline);
    let _ = std::fs::remove_dir_all(&dir);
    failure?;
    Ok(timing)
}

pub fn run(args: BenchArgs) -> Result<()> {
    let repeats = args.repeats.max(3);
    let mut blocks = serde_json::Map::new();
    let mut episodes = serde_json::Map::new();
    for reducer in TypeReducer::ALL {
        blocks.insert(reducer.name().into(), block_evaluation(reducer, repeats));
        episodes.insert(reducer.name().into(), episode(reducer, repeats)?);
    }
    let ring = raw_ring(1000, repeats)?;
    let pipeline = pipeline_episodes(repeats)?;
    let rate = |v: &Value, ticks: f64| ticks / v["median_s"].as_f64().unwrap_or(f64::NAN);
    let pipeline_rate = rate(&pipeline, 1001.0);
    let ring_rate = rate(&ring, 1.0);
    let report = json!({
        "block_evaluation_101_points": blocks,
        "episode_infinity_1000_steps": episodes,
        "pipeline": {
            "episode_infinity_1000_steps": pipeline,
            "lockstep_ticks_per_s": pipeline_rate,
            "raw_ring_6_hops": {"cycle": ring, "cycles_per_s": ring_rate},
            "pipeline_vs_raw_ring": ring_rate / pipeline_rate,
            "pipeline_vs_inproc_episode": pipeline["median_s"].as_f64().unwrap_or(f64::NAN)
                / episodes["centroid-km"]["median_s"].as_f64().unwrap_or(f64::NAN),
        },
    });
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(())
}
