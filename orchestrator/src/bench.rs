//! `it2track bench`: timings of the maths, printed as JSON.

use anyhow::Result;
use clap::Args;
use it2track_services::fuzzy::{FisConfig, TypeReducer};
use it2track_services::scenario::{ControllerSpec, Scenario};
use it2track_services::sim::simulate;
use serde_json::{json, Value};
use std::hint::black_box;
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

fn block_evaluation(reducer: TypeReducer, repeats: usize) -> Value {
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

fn episode(reducer: TypeReducer, repeats: usize) -> Result<Value> {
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

pub fn run(args: BenchArgs) -> Result<()> {
    let repeats = args.repeats.max(3);
    let mut blocks = serde_json::Map::new();
    let mut episodes = serde_json::Map::new();
    for reducer in TypeReducer::ALL {
        blocks.insert(reducer.name().into(), block_evaluation(reducer, repeats));
        episodes.insert(reducer.name().into(), episode(reducer, repeats)?);
    }
    let report = json!({
        "block_evaluation_101_points": blocks,
        "episode_infinity_1000_steps": episodes,
    });
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(())
}
