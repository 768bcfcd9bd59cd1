//! `it2track study monte-carlo`: the MSE distribution of gain sets over many random start
//! poses and disturbance phases, instead of the paper's one perturbed start.

use crate::plot::{self, Panel};
use anyhow::{bail, Context, Result};
use it2track_services::scenario::{gain_file, Scenario};
use it2track_services::sim::simulate;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde_json::json;
use std::fmt::Write as _;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct MonteCarloArgs {
    /// Scenario file or embedded name; its start pose is the centre of the random starts.
    #[arg(long, default_value = "paper/star-robust")]
    config: String,
    /// Gain sets to compare on the same random draws (files or embedded names); default:
    /// the scenario's own.
    #[arg(long)]
    gains: Vec<String>,
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    runs: u64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Start positions lie uniformly in a disc of this radius around the scenario's (m).
    #[arg(long, default_value_t = 0.2)]
    position_spread: f64,
    /// Start headings lie uniformly within +- this of the scenario's (rad).
    #[arg(long, default_value_t = 0.3)]
    heading_spread: f64,
    /// Output directory (default runs/monte-carlo-<scenario>).
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

/// Run `i`'s scenario: a random start in the disc and heading band, and a random phase of
/// the wheel sine disturbance, if there is one.
fn draw(base: &Scenario, args: &MonteCarloArgs, i: u64) -> Scenario {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&args.seed.to_le_bytes());
    key[8..16].copy_from_slice(&i.to_le_bytes());
    let mut rng = ChaCha8Rng::from_seed(key);
    let radius = args.position_spread * rng.random::<f64>().sqrt();
    let angle = rng.random_range(0.0..std::f64::consts::TAU);
    let mut s = base.clone();
    s.initial_pose.x += radius * angle.cos();
    s.initial_pose.y += radius * angle.sin();
    s.initial_pose.theta += args.heading_spread * rng.random_range(-1.0..=1.0);
    let phase = rng.random_range(0.0..std::f64::consts::TAU);
    if let Some(sine) = &mut s.disturbance.wheel_sine {
        sine.phase = phase;
    }
    s
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

pub fn monte_carlo(args: MonteCarloArgs) -> Result<()> {
    if !(args.position_spread >= 0.0 && args.heading_spread >= 0.0) {
        bail!("--position-spread and --heading-spread must be non-negative");
    }
    let base = Scenario::load(&args.config)?;
    let mut sets = Vec::new();
    for name in &args.gains {
        let file = gain_file(name)?;
        let scenario = base
            .clone()
            .with_gain_file(&file)
            .map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
        sets.push((name.clone(), scenario));
    }
    if sets.is_empty() {
        sets.push(("scenario gains".to_string(), base.clone()));
    }
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("monte-carlo-{}", base.name)));
    std::fs::create_dir_all(&dir).with_context(|| format!("{}", dir.display()))?;
    let mut csv = String::from("gains,run,x0,y0,theta0,mse_path,diverged\n");
    let mut summaries = Vec::new();
    let mut curves = Vec::new();
    for ((label, scenario), color) in sets.iter().zip(plot::PALETTE.iter().cycle()) {
        let results = (0..args.runs)
            .into_par_iter()
            .map(|i| {
                let s = draw(scenario, &args, i);
                simulate(&s, |_| {}).map(|r| (s.initial_pose, r))
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(anyhow::Error::msg)?;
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
        summaries.push(json!({
            "gains": label,
            "runs": args.runs,
            "diverged": results.iter().filter(|(_, r)| r.diverged).count(),
            "mse_path": {
                "p5": quantile(&mse, 0.05), "p25": quantile(&mse, 0.25), "p50": quantile(&mse, 0.5),
                "p75": quantile(&mse, 0.75), "p95": quantile(&mse, 0.95), "max": quantile(&mse, 1.0),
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
    plot::save(&figure, &dir.join("plots"))?;
    let report = json!({"scenario": base.name, "seed": args.seed, "sets": summaries,
                        "out": dir.display().to_string()});
    if args.json {
        println!("{report}");
        return Ok(());
    }
    println!(
        "{}: {} random starts within {} m and {} rad of {:?}, random sine phase",
        base.name,
        args.runs,
        args.position_spread,
        args.heading_spread,
        [
            base.initial_pose.x,
            base.initial_pose.y,
            base.initial_pose.theta
        ]
    );
    println!(
        "{:<40} {:>10} {:>10} {:>10} {:>10} {:>9}",
        "gains", "p5", "median", "p95", "max", "diverged"
    );
    for s in &summaries {
        let m = &s["mse_path"];
        let f = |k: &str| format!("{:.3e}", m[k].as_f64().unwrap_or(f64::NAN));
        println!(
            "{:<40} {:>10} {:>10} {:>10} {:>10} {:>9}",
            s["gains"].as_str().unwrap_or(""),
            f("p5"),
            f("p50"),
            f("p95"),
            f("max"),
            s["diverged"]
        );
    }
    println!(
        "runs: {}, figure: {}",
        dir.join("monte-carlo.csv").display(),
        dir.join("plots/monte-carlo.svg").display()
    );
    Ok(())
}
