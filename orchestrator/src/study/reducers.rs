//! `it2track study reducers`: the type reducers compared on accuracy against the exact
//! centroid, on speed, and on the closed loop.

use super::StudyOutput;
use crate::bench;
use crate::output::report::{StudyOutcome, Table};
use anyhow::Result;
use it2track_services::config::scenario::{ControllerSpec, Scenario};
use it2track_services::model::fuzzy::{reduce, FisConfig, Reduced, TypeReducer};
use it2track_services::sim::simulate;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;

#[derive(clap::Args, Clone)]
pub struct ReducersArgs {
    /// Seeded random block inputs (E, DE) for the accuracy columns.
    #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub inputs: u64,
    /// Repetitions of each timing; the median is reported.
    #[arg(long, default_value_t = 11, value_parser = clap::value_parser!(u64).range(3..=1000))]
    pub repeats: u64,
    #[command(flatten)]
    pub output: StudyOutput,
}

/// Distances of `reducer`'s outputs from the exact centroid's over `inputs`: the mean and
/// largest for the crisp output, the largest for `c_l` and `c_r`.
fn accuracy(reducer: TypeReducer, inputs: &[(f64, f64)]) -> Result<[f64; 4]> {
    let config = FisConfig {
        reducer,
        ..FisConfig::default()
    };
    let mut fis = config.build()?;
    let mut exact_fis = config.build()?;
    let mut worst = [0.0f64; 3];
    let mut crisp_sum = 0.0;
    for &(e, de) in inputs {
        let out = fis.evaluate(e, de);
        let (lower, upper) = exact_fis.footprint(e, de);
        let exact: Reduced = reduce::exhaustive(exact_fis.grid(), &lower, &upper);
        for (w, (a, b)) in worst.iter_mut().zip([
            (out.crisp, exact.crisp),
            (out.c_l, exact.c_l),
            (out.c_r, exact.c_r),
        ]) {
            *w = w.max((a - b).abs());
        }
        crisp_sum += (out.crisp - exact.crisp).abs();
    }
    let [crisp, c_l, c_r] = worst;
    Ok([crisp_sum / inputs.len() as f64, crisp, c_l, c_r])
}

fn closed_loop(config: &str, reducer: TypeReducer) -> Result<f64> {
    let mut scenario = Scenario::load(config)?;
    if let ControllerSpec::It2Pid { fis, .. } = &mut scenario.controller {
        fis.reducer = reducer;
    }
    let result = simulate(&scenario)?;
    Ok(result.metrics.mse.path)
}

pub fn run(args: &ReducersArgs) -> Result<StudyOutcome> {
    let mut rng = ChaCha8Rng::seed_from_u64(args.output.seed);
    let inputs: Vec<(f64, f64)> = (0..args.inputs)
        .map(|_| (rng.random_range(-1.0..=1.0), rng.random_range(-1.0..=1.0)))
        .collect();
    let dir = args.output.dir("study-reducers")?;
    let mut table = Table::new(&[
        "reducer",
        "block (us)",
        "episode (ms)",
        "mean |crisp - exact|",
        "max |crisp - exact|",
        "max |c_l - exact|",
        "max |c_r - exact|",
        "MSE_path star",
        "MSE_path infinity-aligned",
    ]);
    let mut rows = Vec::new();
    let repeats = args.repeats as usize;
    let mut workloads = Vec::new();
    for reducer in TypeReducer::ALL {
        workloads.push(bench::block_evaluation(
            reducer,
            bench::BlockInputs::Scattered,
        ));
        workloads.push(bench::episode(reducer)?);
    }
    let timings = bench::time_round_robin(repeats, &mut workloads);
    let median = |timing: &serde_json::Value| timing["median_s"].as_f64().unwrap_or(f64::NAN);
    for (reducer, timing) in TypeReducer::ALL.into_iter().zip(timings.chunks(2)) {
        let (block, episode) = (median(&timing[0]), median(&timing[1]));
        let [mean_crisp, crisp, c_l, c_r] = accuracy(reducer, &inputs)?;
        // Nie-Tan gives a point, not an interval.
        let interval = |v: f64| match reducer {
            TypeReducer::CentroidNieTan => "point".to_string(),
            _ => format!("{v:.1e}"),
        };
        let star = closed_loop("paper/star", reducer)?;
        let infinity = closed_loop("paper/infinity-aligned", reducer)?;
        table.push(vec![
            reducer.name().to_string(),
            format!("{:.3}", block * 1e6),
            format!("{:.2}", episode * 1e3),
            format!("{mean_crisp:.1e}"),
            format!("{crisp:.1e}"),
            interval(c_l),
            interval(c_r),
            format!("{star:.4e}"),
            format!("{infinity:.4e}"),
        ]);
        rows.push(json!({
            "reducer": reducer.name(), "block_s": block, "episode_s": episode,
            "mean_error": {"crisp": mean_crisp},
            "max_error": {"crisp": crisp, "c_l": c_l, "c_r": c_r},
            "mse_path": {"paper/star": star, "paper/infinity-aligned": infinity},
        }));
    }
    let json = json!({"study": "reducers", "seed": args.output.seed, "inputs": args.inputs,
                      "reducers": rows, "out": dir.display().to_string()});
    std::fs::write(
        dir.join("reducers.json"),
        serde_json::to_string_pretty(&json)?,
    )?;
    Ok(StudyOutcome {
        title: "Type reducers".into(),
        setup: format!(
            "The default block (7 diagonal rules, uncertain-centre Gaussians, 101-point grid). \
             Accuracy: largest distance from the exact centroid (every switch point tried) over \
             {} seeded random inputs in [-1, 1]^2; centre-of-sets reduces a different set, so its \
             column measures how far that choice moves the output. Speed: median of {} timings \
             of 2000 block evaluations and of one 1000-step infinity episode, in process, taken \
             round-robin over the reducers. Closed \
             loop: MSE_path with the Table II gains (tuned for centroid KM), no retuning.",
            args.inputs, args.repeats
        ),
        table,
        summary: None,
        json,
        dir,
        figures: Vec::new(),
    })
}
