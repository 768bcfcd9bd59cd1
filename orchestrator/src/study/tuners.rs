//! `it2track study tuners`: the tuner's algorithms on one config's objective, search box and
//! start, each on the same evaluation budget and the same seeds: best cost against
//! evaluations, the median and the spread over the seeds.

use super::StudyOutput;
use crate::output::plot::{self, Panel};
use crate::output::report::{StudyOutcome, Table};
use crate::tune::evaluators::{self, Evaluator};
use crate::tune::Backend;
use anyhow::{Context, Result};
use it2track_services::config::scenario::Scenario;
use it2track_services::tune::config::{Tuning, GENERATIONS};
use it2track_services::tune::monte_carlo::{draw, Spread};
use it2track_services::tune::objective::{Objective, Trial, Validation};
use it2track_services::tune::optimize::{Algorithm, Optimizer, Schedule, Settings};
use plotters::style::RGBColor;
use serde_json::{json, Value};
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
    pub held_out: HeldOutArgs,
    #[command(flatten)]
    pub output: StudyOutput,
}

/// The held-out draws every run's best set is measured on.
#[derive(clap::Args, Clone)]
pub struct HeldOutArgs {
    /// Held-out Monte Carlo draws each run's best set is measured on: the objective's Monte
    /// Carlo term's kind, or random starts around its last scenario.
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub held_out_runs: u64,
    /// Seed of the held-out draws; pick one the config's draws and validation do not use.
    #[arg(long, default_value_t = 3)]
    pub held_out_seed: u64,
}

impl HeldOutArgs {
    pub(super) fn json(&self) -> serde_json::Value {
        json!({"runs": self.held_out_runs, "seed": self.held_out_seed})
    }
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

/// The draws each run's best set is held out on: more of the Monte Carlo term's, or random
/// starts (as `study monte-carlo`'s) around the objective's last scenario, the robust start
/// in every paper config.
pub(super) fn held_out_draws(objective: &Objective, args: &HeldOutArgs) -> Vec<Scenario> {
    let (seed, runs) = (args.held_out_seed, args.held_out_runs);
    match &objective.monte_carlo {
        Some(m) => m.more_draws(seed, runs),
        None => {
            let centre = &objective.terms.last().expect("an objective term").0;
            let spread = Spread::starts(0.2, 0.3);
            (0..runs).map(|i| draw(centre, &spread, seed, i)).collect()
        }
    }
}

/// One run: its best cost so far after each batch, counting only the first `budget`
/// evaluations, as (evaluations, best), and the best candidate.
fn best_so_far(
    tuning: &Tuning,
    algorithm: Algorithm,
    seed: u64,
    budget: u64,
    evaluator: &mut dyn Evaluator,
) -> Result<(Curve, Option<Vec<f64>>)> {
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
    let mut best_candidate = None;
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
        for (trial, &c) in batch.iter().zip(&costs).take(within as usize) {
            if c < best {
                best = c;
                best_candidate = Some(trial.candidate.clone());
            }
        }
        counted += within;
        curve.push((counted, best));
        optimizer.tell(&costs)?;
    }
    Ok((curve, best_candidate))
}

/// Best cost so far against evaluations.
type Curve = Vec<(u64, f64)>;

/// One tuning run of the study: its best-so-far curve, and its best set on the held-out draws.
pub(super) struct Run {
    pub seed: u64,
    pub curve: Curve,
    pub candidate: Option<Vec<f64>>,
    pub held_out: Option<Validation>,
    pub wall_s: f64,
}

impl Run {
    pub(super) fn new(
        tuning: &Tuning,
        algorithm: Algorithm,
        seed: u64,
        budget: u64,
        evaluator: &mut dyn Evaluator,
        held_out: &[Scenario],
    ) -> Result<Run> {
        let started = Instant::now();
        let (curve, candidate) = best_so_far(tuning, algorithm, seed, budget, evaluator)?;
        let wall_s = started.elapsed().as_secs_f64();
        let held_out = candidate
            .as_ref()
            .map(|c| tuning.objective.held_out(held_out, c))
            .transpose()?;
        Ok(Run {
            seed,
            curve,
            candidate,
            held_out,
            wall_s,
        })
    }

    pub(super) fn best_cost(&self, budget: u64) -> f64 {
        best_at(&self.curve, budget)
    }

    pub(super) fn json(&self, budget: u64) -> serde_json::Value {
        json!({"seed": self.seed, "best_cost": self.best_cost(budget), "best": self.candidate,
               "held_out": self.held_out, "wall_s": self.wall_s})
    }
}

/// The held-out median, p95 and max of the runs' best sets (each the median over the runs),
/// and how many of their draws diverged; dashes for a run that found no finite cost.
pub(super) fn held_out_cells(runs: &[Run]) -> Vec<String> {
    let validations: Vec<&Validation> = runs.iter().filter_map(|r| r.held_out.as_ref()).collect();
    if validations.len() < runs.len() {
        return vec!["-".into(); 4];
    }
    let median = |f: fn(&&Validation) -> f64| {
        let values: Vec<f64> = validations.iter().map(f).collect();
        format!("{:.3e}", spread(&values)[0])
    };
    let diverged: usize = validations.iter().map(|v| v.diverged).sum();
    vec![
        median(|v| v.median_mse_path),
        median(|v| v.p95_mse_path),
        median(|v| v.max_mse_path),
        diverged.to_string(),
    ]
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
pub(super) fn spread(values: &[f64]) -> [f64; 3] {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    let median = (sorted[(n - 1) / 2] + sorted[n / 2]) / 2.0;
    [median, sorted[0], sorted[n - 1]]
}

/// The study's table: one row per algorithm.
const COLUMNS: [&str; 11] = [
    "algorithm",
    "best at 10% (median)",
    "best at 50% (median)",
    "best (median)",
    "best (min)",
    "best (max)",
    "held-out median",
    "held-out p95",
    "held-out max",
    "held-out diverged",
    "wall s per run",
];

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
    let mut table = Table::new(&COLUMNS);
    let held_out = held_out_draws(&tuning.objective, &args.held_out);
    let mut rows = Vec::new();
    let mut series = Vec::new();
    for (algorithm, color) in algorithms().into_iter().zip(plot::PALETTE) {
        let name = algorithm.name();
        let runs = seeds
            .iter()
            .map(|&seed| {
                Run::new(
                    &tuning,
                    algorithm,
                    seed,
                    budget,
                    evaluator.as_mut(),
                    &held_out,
                )
            })
            .collect::<Result<Vec<_>>>()?;
        let (row, json, [band, median]) = summary(&name, &runs, &grid, budget, color);
        table.push(row);
        rows.push(json);
        series.extend([band, median]);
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
        "held_out": args.held_out.json(),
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
             at the end. Each run's best set on {} held-out draws of seed {}: MSE_path \
             median, p95 and max, each the median over the seeds, and the draws diverged \
             over all seeds.",
            tuning.source,
            budget,
            tuning.file.tuner.population,
            seeds,
            args.held_out.held_out_runs,
            args.held_out.held_out_seed
        ),
        table,
        summary: None,
        json,
        dir,
        figures: vec![png],
    })
}

/// One algorithm's row, its JSON (runs and curve) and its band and median line, from its runs
/// on every seed.
fn summary(
    name: &str,
    runs: &[Run],
    grid: &[u64],
    budget: u64,
    color: RGBColor,
) -> (Vec<String>, Value, [plot::Series; 2]) {
    let wall_per_run = runs.iter().map(|r| r.wall_s).sum::<f64>() / runs.len() as f64;
    let at = |evaluations: u64| {
        let bests: Vec<f64> = runs
            .iter()
            .map(|r| best_at(&r.curve, evaluations))
            .collect();
        spread(&bests)
    };
    let points: Vec<(u64, [f64; 3])> = grid.iter().map(|&e| (e, at(e))).collect();
    let [median, min, max] = at(budget);
    let mut row = vec![
        name.to_string(),
        format!("{:.4e}", at(budget / 10)[0]),
        format!("{:.4e}", at(budget / 2)[0]),
        format!("{median:.4e}"),
        format!("{min:.4e}"),
        format!("{max:.4e}"),
    ];
    row.extend(held_out_cells(runs));
    row.push(format!("{wall_per_run:.1}"));
    let json = json!({
        "algorithm": name, "runs": runs.iter().map(|r| r.json(budget)).collect::<Vec<_>>(),
        "curve": points.iter().map(|(e, [median, min, max])| json!({
            "evaluations": e, "median": median, "min": min, "max": max,
        })).collect::<Vec<_>>(),
    });
    let finite: Vec<(f64, [f64; 3])> = points
        .iter()
        .filter(|(_, s)| s.iter().all(|v| v.is_finite()))
        .map(|&(e, s)| (e as f64, s))
        .collect();
    let edge = |i: usize| finite.iter().map(|(e, s)| (*e, s[i])).collect();
    let band = plot::band(&format!("{name}, min-max"), color, edge(1), edge(2));
    let median_line = plot::line(&format!("{name}, median"), color, edge(0));
    (row, json, [band, median_line])
}
