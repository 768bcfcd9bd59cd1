//! `it2track study monte-carlo`: the MSE distribution of gain sets over many random start
//! poses and disturbance phases, instead of the paper's one perturbed start.

use super::StudyOutput;
use crate::output::plot::{self, Panel};
use crate::output::report::{StudyOutcome, Table};
use anyhow::{bail, Result};
use it2track_services::config::scenario::Scenario;
use it2track_services::sim::simulate;
use it2track_services::tune::monte_carlo::{self, quantile, Spread};
use rayon::prelude::*;
use serde_json::json;
use std::fmt::Write as _;

#[derive(clap::Args, Clone)]
pub struct MonteCarloArgs {
    /// Scenario file or embedded name; its start pose is the centre of the random starts.
    #[arg(long, default_value = "paper/star-robust")]
    pub config: String,
    /// Gain sets to compare on the same random draws (files or embedded names); default:
    /// the scenario's own.
    #[arg(long)]
    pub gains: Vec<String>,
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub runs: u64,
    /// Start positions lie uniformly in a disc of this radius around the scenario's (m).
    #[arg(long, default_value_t = 0.2)]
    pub position_spread: f64,
    /// Start headings lie uniformly within +- this of the scenario's (rad).
    #[arg(long, default_value_t = 0.3)]
    pub heading_spread: f64,
    #[command(flatten)]
    pub output: StudyOutput,
}

/// Run `i`'s scenario: a random start in the disc and heading band, and a random phase of
/// the wheel sine disturbance, if there is one.
fn draw(base: &Scenario, args: &MonteCarloArgs, i: u64) -> Scenario {
    let spread = Spread::starts(args.position_spread, args.heading_spread);
    monte_carlo::draw(base, &spread, args.output.seed, i)
}

pub fn run(args: &MonteCarloArgs) -> Result<StudyOutcome> {
    if !(args.position_spread >= 0.0 && args.heading_spread >= 0.0) {
        bail!("--position-spread and --heading-spread must be non-negative");
    }
    let base = Scenario::load(&args.config)?;
    let mut sets = Vec::new();
    for name in &args.gains {
        let scenario = base.clone().with_gains_arg(name)?;
        sets.push((name.clone(), scenario));
    }
    if sets.is_empty() {
        sets.push(("scenario gains".to_string(), base.clone()));
    }
    let dir = args.output.dir(&format!("monte-carlo-{}", base.name))?;
    let mut csv = String::from("gains,run,x0,y0,theta0,mse_path,diverged\n");
    let mut summaries = Vec::new();
    let mut curves = Vec::new();
    let mut table = Table::new(&["gains", "p5", "median", "p95", "max", "diverged"]);
    for ((label, scenario), color) in sets.iter().zip(plot::PALETTE.iter().cycle()) {
        let results = (0..args.runs)
            .into_par_iter()
            .map(|i| {
                let s = draw(scenario, args, i);
                simulate(&s).map(|r| (s.initial_pose, r))
            })
            .collect::<Result<Vec<_>, _>>()?;
        for (i, (p, r)) in results.iter().enumerate() {
            writeln!(
                csv,
                "{label},{i},{},{},{},{:e},{}",
                p.x, p.y, p.theta, r.metrics.mse.path, r.diverged
            )?;
        }
        let mut mse: Vec<f64> = results.iter().map(|(_, r)| r.metrics.mse.path).collect();
        mse.sort_by(f64::total_cmp);
        let n = mse.len() as f64;
        curves.push(plot::line(
            label,
            *color,
            mse.iter()
                .enumerate()
                .map(|(k, m)| (*m, (k + 1) as f64 / n))
                .collect(),
        ));
        let diverged = results.iter().filter(|(_, r)| r.diverged).count();
        let q = |p| quantile(&mse, p);
        table.push(vec![
            label.clone(),
            format!("{:.3e}", q(0.05)),
            format!("{:.3e}", q(0.5)),
            format!("{:.3e}", q(0.95)),
            format!("{:.3e}", q(1.0)),
            diverged.to_string(),
        ]);
        summaries.push(json!({
            "gains": label,
            "runs": args.runs,
            "diverged": diverged,
            "mse_path": {
                "p5": q(0.05), "p25": q(0.25), "p50": q(0.5),
                "p75": q(0.75), "p95": q(0.95), "max": q(1.0),
                "mean": mse.iter().sum::<f64>() / n,
            },
        }));
    }
    std::fs::write(dir.join("monte-carlo.csv"), csv)?;
    let figure = plot::Figure {
        name: "monte-carlo",
        title: format!(
            "{}: MSE_path over {} random starts (+-{} m, +-{} rad) and sine phases",
            base.name, args.runs, args.position_spread, args.heading_spread
        ),
        panels: vec![Panel {
            log_x: true,
            ..plot::panel("MSE_path", "fraction of runs <= MSE_path", curves)
        }],
    };
    let [_, png] = plot::save(&figure, &dir.join("plots"))?;
    let p = base.initial_pose;
    Ok(StudyOutcome {
        title: "Monte Carlo robustness".into(),
        setup: format!(
            "{}: {} random starts within {} m and {} rad of [{}, {}, {}], random sine phase; \
             the same draws for every gain set. MSE_path quantiles.",
            base.name, args.runs, args.position_spread, args.heading_spread, p.x, p.y, p.theta
        ),
        table,
        summary: None,
        json: json!({"study": "monte-carlo", "scenario": base.name, "seed": args.output.seed,
                     "sets": summaries, "out": dir.display().to_string()}),
        dir,
        figures: vec![png],
    })
}
