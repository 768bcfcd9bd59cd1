//! `it2track study objectives`: one tuner config's Monte Carlo term summed up by the mean, CVaR
//! and a quantile, and over fewer and more draws, each tuned with the config's algorithm and
//! budget, and each best set measured on the same held-out draws.

use super::tuners::{held_out_cells, held_out_draws, spread, HeldOutArgs, Run};
use super::StudyOutput;
use crate::output::report::{StudyOutcome, Table};
use crate::tune::evaluators;
use crate::tune::Backend;
use anyhow::{bail, Context, Result};
use it2track_services::config::source::TUNERS;
use it2track_services::tune::config::Tuning;
use it2track_services::tune::monte_carlo::Aggregate;
use serde_json::json;

#[derive(clap::Args, Clone)]
pub struct ObjectivesArgs {
    /// Tuner config (file or tune/NAME) with an `[objective.monte_carlo]` term.
    #[arg(long, default_value = "tune/star-monte-carlo")]
    pub config: String,
    /// Evaluations per run (default: the config's population x generations).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000_000))]
    pub evaluations: Option<u64>,
    /// The aggregates compared, at the config's number of draws.
    #[arg(long, value_delimiter = ',', default_value = "mean,cvar,quantile",
          value_parser = aggregate)]
    pub aggregates: Vec<Aggregate>,
    /// Where CVaR's tail starts and the quantile taken (the config's aggregate keeps its own).
    #[arg(long, default_value_t = 0.8)]
    pub level: f64,
    /// The numbers of draws compared, with the config's aggregate.
    #[arg(long, value_delimiter = ',', default_value = "16,32,64")]
    pub draws: Vec<u64>,
    /// Runs per objective, with the seeds --seed, --seed + 1, ...
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u64).range(1..=1000))]
    pub seeds: u64,
    #[command(flatten)]
    pub held_out: HeldOutArgs,
    /// Parallel evaluations (default: one per core). Results do not depend on it.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=256))]
    pub workers: Option<u64>,
    #[command(flatten)]
    pub output: StudyOutput,
}

/// An aggregate by its name in a tuner config.
fn aggregate(name: &str) -> Result<Aggregate, String> {
    use serde::de::value::{Error, StrDeserializer};
    serde::Deserialize::deserialize(StrDeserializer::<Error>::new(name)).map_err(|e| e.to_string())
}

/// One objective of the study: an aggregate and a number of draws.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Variant {
    aggregate: Aggregate,
    draws: u64,
}

impl Variant {
    fn label(&self, level: f64) -> String {
        match self.aggregate {
            Aggregate::Mean => "mean".into(),
            Aggregate::Max => "max".into(),
            Aggregate::Cvar => format!("CVaR {level}"),
            Aggregate::Quantile => format!("quantile {level}"),
        }
    }
}

/// The config's own aggregate and draws, and every other asked for: aggregates at its draws,
/// draws with its aggregate.
fn variants(own: Variant, args: &ObjectivesArgs) -> Vec<Variant> {
    let mut all = vec![own];
    let aggregates = args.aggregates.iter().map(|&aggregate| Variant {
        aggregate,
        draws: own.draws,
    });
    let draws = args.draws.iter().map(|&draws| Variant {
        aggregate: own.aggregate,
        draws,
    });
    for v in aggregates.chain(draws) {
        if !all.contains(&v) {
            all.push(v);
        }
    }
    all
}

/// The config's text with the Monte Carlo term summed up as `variant`.
fn variant_text(text: &str, variant: Variant, level: f64) -> Result<String> {
    let mut table: toml::Table = toml::from_str(text)?;
    let term = table
        .get_mut("objective")
        .and_then(|o| o.get_mut("monte_carlo"))
        .and_then(|m| m.as_table_mut())
        .context("the config has no [objective.monte_carlo] term to vary")?;
    let aggregate = toml::Value::try_from(variant.aggregate)?;
    term.insert("aggregate".into(), aggregate);
    term.insert("draws".into(), toml::Value::Integer(variant.draws as i64));
    if matches!(variant.aggregate, Aggregate::Cvar | Aggregate::Quantile) {
        term.insert("level".into(), toml::Value::Float(level));
    }
    Ok(toml::to_string(&table)?)
}

/// The study's table: one row per objective.
const COLUMNS: [&str; 7] = [
    "objective",
    "draws",
    "held-out median",
    "held-out p95",
    "held-out max",
    "held-out diverged",
    "wall s per run",
];

pub fn run(args: &ObjectivesArgs) -> Result<StudyOutcome> {
    if !(args.level > 0.0 && args.level < 1.0) {
        bail!("--level must lie in (0, 1) (got {})", args.level);
    }
    let located = TUNERS.locate_arg(&args.config, "--config")?;
    let tuning = Tuning::parse(&located.text, &located.origin)?;
    let Some(section) = &tuning.file.objective.monte_carlo else {
        bail!(
            "{}: the objectives study varies [objective.monte_carlo], and the config has none",
            tuning.source
        );
    };
    let own = Variant {
        aggregate: section.aggregate,
        draws: section.draws,
    };
    let own_level = section.level;
    let budget = args
        .evaluations
        .unwrap_or(tuning.file.tuner.population as u64 * tuning.file.tuner.generations as u64);
    let dir = args.output.dir("study-objectives")?;
    let workers = args.workers.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        |w| w as usize,
    );
    let held_out = held_out_draws(&tuning.objective, &args.held_out);
    let seeds: Vec<u64> = (0..args.seeds).map(|k| args.output.seed + k).collect();
    let mut table = Table::new(&COLUMNS);
    let mut rows = Vec::new();
    for variant in variants(own, args) {
        let level = if variant.aggregate == own.aggregate {
            own_level
        } else {
            args.level
        };
        let text = variant_text(&located.text, variant, level)?;
        let varied = Tuning::parse(&text, &located.origin)?;
        let mut evaluator = evaluators::local(
            Backend::Inproc,
            &varied.objective,
            &varied.source,
            &dir,
            workers,
        )?;
        let runs = seeds
            .iter()
            .map(|&seed| {
                Run::new(
                    &varied,
                    varied.algorithm,
                    seed,
                    budget,
                    evaluator.as_mut(),
                    &held_out,
                )
            })
            .collect::<Result<Vec<_>>>()?;
        let label = variant.label(level);
        let mut row = vec![label.clone(), variant.draws.to_string()];
        row.extend(held_out_cells(&runs));
        let walls: Vec<f64> = runs.iter().map(|r| r.wall_s).collect();
        row.push(format!("{:.1}", spread(&walls)[0]));
        table.push(row);
        rows.push(json!({
            "objective": label, "aggregate": variant.aggregate, "level": level,
            "draws": variant.draws, "config's own": variant == own,
            "runs": runs.iter().map(|r| r.json(budget)).collect::<Vec<_>>(),
        }));
    }
    let json = json!({
        "study": "objectives", "config": tuning.source, "evaluations": budget,
        "seeds": seeds, "held_out": args.held_out.json(),
        "objectives": rows, "out": dir.display().to_string(),
    });
    std::fs::write(
        dir.join("objectives.json"),
        serde_json::to_string_pretty(&json)?,
    )?;
    Ok(StudyOutcome {
        title: "Monte Carlo objectives".into(),
        setup: format!(
            "{}'s algorithm, search and budget ({} evaluations per run, seeds {:?}) on its \
             objective with the Monte Carlo term summed up each way; every best set on the same \
             {} held-out draws of seed {}: MSE_path median, p95 and max, each the median over \
             the seeds, and the draws diverged over all seeds. The first row is the config's own.",
            tuning.source, budget, seeds, args.held_out.held_out_runs, args.held_out.held_out_seed
        ),
        table,
        summary: None,
        json,
        dir,
        figures: Vec::new(),
    })
}
