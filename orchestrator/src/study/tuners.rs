//! `it2track study tuners`: the tuner's algorithms on one config's objective, search box and
//! start, each on the same evaluation budget and the same seeds: best cost against
//! evaluations, the median and the spread over the seeds.

use super::StudyOutput;
use crate::output::plot::{self, Panel};
use crate::output::report::{StudyOutcome, Table};
use crate::tune::evaluators::{self, Evaluator};
use crate::tune::Backend;
use anyhow::{Context, Result};
use it2track_services::tune::config::{Tuning, GENERATIONS};
use it2track_services::tune::objective::Trial;
use it2track_services::tune::optimize::{Algorithm, Optimizer, Schedule, Settings};
use serde_json::json;
use std::time::Instant;

#[derive(clap::Args, Clone)]
pub struct TunersArgs {
    /// Tuner config (file or tune/NAME) whose objective, search box, start and population
    /// every run gets.
    #[arg(long, default_value = "tune/paper-star")]
    pub config: String,
    /// Evaluations per run (default: the config's population x generations).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000_000))]
    pub evaluations: Option<u64>,
    /// Runs per algorithm, with the seeds --seed, --seed + 1, ...
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..=1000))]
    pub seeds: u64,
    /// Parallel evaluations (default: one per core). Results do not depend on it.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=256))]
    pub workers: Option<u64>,
    #[command(flatten)]
    pub output: StudyOutput,
}

/// Points of the best-against-evaluations curves, evenly spaced over the budget.
const CURVE_POINTS: u64 = 50;

/// The algorithms compared, each with its defaults.
fn algorithms() -> Vec<Algorithm> {
    let Algorithm::Firefly {
        gamma,
        alpha,
        beta0,
        beta_min,
        alpha_decay,
        ..
    } = Algorithm::default()
    else {
        unreachable!("the default algorithm is the firefly")
    };
    let firefly = |schedule| Algorithm::Firefly {
        schedule,
        gamma,
        alpha,
        beta0,
        beta_min,
        alpha_decay,
    };
    vec![
        firefly(Schedule::Yang),
        firefly(Schedule::Paper),
        Algorithm::DE_DEFAULT,
        Algorithm::Random,
        Algorithm::CMA_ES_DEFAULT,
    ]
}

/// One run's best cost so far after each batch, counting only the first `budget`
/// evaluations, as (evaluations, best).
fn best_so_far(
    tuning: &Tuning,
    algorithm: Algorithm,
    seed: u64,
    budget: u64,
    evaluator: &mut dyn Evaluator,
) -> Result<Vec<(u64, f64)>> {
    let population = tuning.file.tuner.population;
    // The paper schedule's generations vary in size: it runs until the budget is spent.
    let generations = match algorithm {
        Algorithm::Firefly {
            schedule: Schedule::Paper,
            ..
        } => GENERATIONS.max as usize,
        _ => budget.div_ceil(population as u64) as usize,
    };
    let settings = Settings {
        algorithm,
        space: tuning.search_box(),
        dimension: tuning.objective.dimension(),
        population_size: population,
        generations,
        seed,
    };
    let mut optimizer = Optimizer::new(settings, tuning.start.clone())
        .with_context(|| format!("{}: {}", tuning.source, algorithm.name()))?;
    let mut counted = 0;
    let mut best = f64::INFINITY;
    let mut curve = Vec::new();
    while counted < budget {
        let Some(candidates) = optimizer.ask() else {
            break;
        };
        // A trial past its bound costs more than the member it challenges, which costs no
        // less than the best so far: bounded trials leave the curve as it is.
        let batch = Trial::batch(candidates, &optimizer.bounds());
        let costs: Vec<f64> = evaluator.evaluate(&batch)?.iter().map(|e| e.cost).collect();
        let within = (budget - counted).min(costs.len() as u64);
        for &c in &costs[..within as usize] {
            if c < best {
                best = c;
            }
        }
        counted += within;
        curve.push((counted, best));
        optimizer.tell(&costs)?;
    }
    Ok(curve)
}

/// The best of `curve` within `evaluations` (infinite before its first batch ends).
fn best_at(curve: &[(u64, f64)], evaluations: u64) -> f64 {
    curve
        .iter()
        .take_while(|(e, _)| *e <= evaluations)
        .last()
        .map_or(f64::INFINITY, |p| p.1)
}

/// Median, smallest and largest.
fn spread(values: &[f64]) -> [f64; 3] {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    let median = (sorted[(n - 1) / 2] + sorted[n / 2]) / 2.0;
    [median, sorted[0], sorted[n - 1]]
}

pub fn run(args: &TunersArgs) -> Result<StudyOutcome> {
    let tuning = Tuning::load(&args.config)?;
    let budget = args
        .evaluations
        .unwrap_or(tuning.file.tuner.population as u64 * tuning.file.tuner.generations as u64);
    let dir = args.output.dir("study-tuners")?;
    let workers = args.workers.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        |w| w as usize,
    );
    let mut evaluator = evaluators::local(
        Backend::Inproc,
        &tuning.objective,
        &tuning.source,
        &dir,
        workers,
    )?;
    let seeds: Vec<u64> = (0..args.seeds).map(|k| args.output.seed + k).collect();
    let grid: Vec<u64> = (1..=CURVE_POINTS)
        .map(|k| (budget * k).div_ceil(CURVE_POINTS))
        .collect();
    let mut table = Table::new(&[
        "algorithm",
        "best at 10% (median)",
        "best at 50% (median)",
        "best (median)",
        "best (min)",
        "best (max)",
        "wall s per run",
    ]);
    let mut rows = Vec::new();
    let mut series = Vec::new();
    for (algorithm, color) in algorithms().into_iter().zip(plot::PALETTE) {
        let name = algorithm.name();
        let mut curves = Vec::new();
        let mut runs = Vec::new();
        let started = Instant::now();
        for &seed in &seeds {
            let run_started = Instant::now();
            let curve = best_so_far(&tuning, algorithm, seed, budget, evaluator.as_mut())?;
            let best = best_at(&curve, budget);
            runs.push(json!({"seed": seed, "best_cost": best,
                             "wall_s": run_started.elapsed().as_secs_f64()}));
            curves.push(curve);
        }
        let wall_per_run = started.elapsed().as_secs_f64() / seeds.len() as f64;
        let at = |evaluations: u64| {
            let bests: Vec<f64> = curves.iter().map(|c| best_at(c, evaluations)).collect();
            spread(&bests)
        };
        let points: Vec<(u64, [f64; 3])> = grid.iter().map(|&e| (e, at(e))).collect();
        let [median, min, max] = at(budget);
        table.push(vec![
            name.clone(),
            format!("{:.4e}", at(budget / 10)[0]),
            format!("{:.4e}", at(budget / 2)[0]),
            format!("{median:.4e}"),
            format!("{min:.4e}"),
            format!("{max:.4e}"),
            format!("{wall_per_run:.1}"),
        ]);
        rows.push(json!({
            "algorithm": name, "runs": runs,
            "curve": points.iter().map(|(e, [median, min, max])| json!({
                "evaluations": e, "median": median, "min": min, "max": max,
            })).collect::<Vec<_>>(),
        }));
        let finite: Vec<(f64, [f64; 3])> = points
            .iter()
            .filter(|(_, s)| s.iter().all(|v| v.is_finite()))
            .map(|&(e, s)| (e as f64, s))
            .collect();
        let edge = |i: usize| finite.iter().map(|(e, s)| (*e, s[i])).collect();
        series.push(plot::band(
            &format!("{name}, min-max"),
            color,
            edge(1),
            edge(2),
        ));
        series.push(plot::line(&format!("{name}, median"), color, edge(0)));
    }
    let figure = plot::Figure {
        name: "study-tuners",
        title: format!(
            "Best cost against evaluations on {}, {} seeds",
            tuning.source,
            seeds.len()
        ),
        panels: vec![Panel {
            log_y: true,
            ..plot::panel("evaluations", "best cost so far", series)
        }],
    };
    let [_, png] = plot::save(&figure, &dir.join("plots"))?;
    let json = json!({
        "study": "tuners", "config": tuning.source, "evaluations": budget,
        "population": tuning.file.tuner.population, "seeds": seeds,
        "algorithms": rows, "out": dir.display().to_string(),
    });
    std::fs::write(
        dir.join("tuners.json"),
        serde_json::to_string_pretty(&json)?,
    )?;
    Ok(StudyOutcome {
        title: "Tuners on one budget".into(),
        setup: format!(
            "Each algorithm with its defaults on the objective, search box and start of {}: \
             {} evaluations per run (population {}; CMA-ES: Hansen's lambda, restarts \
             doubling it), seeds {:?}. Best cost within the first N evaluations: the median \
             over the seeds at 10%, 50% and all of the budget, and the smallest and largest \
             at the end.",
            tuning.source, budget, tuning.file.tuner.population, seeds
        ),
        table,
        summary: None,
        json,
        dir,
        figures: vec![png],
    })
}
