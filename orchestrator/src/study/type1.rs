//! `it2track study it2-vs-type1`: the paper's central claim, that the footprint of
//! uncertainty buys robustness, measured on gain sets tuned with equal budgets, under sensor
//! noise, wheel-radius and wheelbase mismatch and the paper's disturbance.

use super::StudyOutput;
use crate::output::plot::{self, Panel};
use crate::output::report::{StudyOutcome, Table};
use anyhow::{bail, Result};
use it2track_services::config::scenario::Scenario;
use it2track_services::model::estimator::EstimatorConfig;
use it2track_services::sim::simulate;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde_json::json;
use std::fmt::Write as _;
use std::path::Path;

#[derive(clap::Args, Clone)]
pub struct Type1Args {
    /// Random draws (noise seed and sine phase) per condition; every controller sees the same.
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub runs: u64,
    #[command(flatten)]
    pub output: StudyOutput,
}

/// A controller in the comparison: a scenario (which fixes the footprint) and a gain set.
struct Contender {
    label: &'static str,
    config: &'static str,
    gains: &'static str,
}

const CONTENDERS: [Contender; 4] = [
    Contender {
        label: "IT2, tuned",
        config: "paper/star-robust",
        gains: "tuned-star-monte-carlo",
    },
    Contender {
        label: "type-1, tuned",
        config: "type1/star-robust",
        gains: "type1-star-monte-carlo",
    },
    Contender {
        label: "IT2, Table II",
        config: "paper/star-robust",
        gains: "table2",
    },
    Contender {
        label: "type-1, Table II",
        config: "type1/star-robust",
        gains: "table2",
    },
];

/// What is changed on top of each contender's scenario (the paper's perturbed start and
/// 0.1 sin(2t) on both wheels).
#[derive(Clone, Copy, PartialEq)]
enum Condition {
    Paper,
    /// Gaussian noise of this standard deviation on the measured x, y (m) and theta (rad).
    SensorNoise(f64),
    /// The same noise, with the estimator between the measurement and the controller: its
    /// measurement noise the same, its process noise 5 mm and 5 mrad per period.
    FilteredNoise(f64),
    /// The right wheel's radius is `1 + d` times the model's, the left one's `1 - d`.
    WheelRadius(f64),
    /// The robot's half wheelbase is `1 + d` times the controller's model.
    Wheelbase(f64),
}

const CONDITIONS: [Condition; 13] = [
    Condition::Paper,
    Condition::SensorNoise(0.002),
    Condition::SensorNoise(0.005),
    Condition::SensorNoise(0.01),
    Condition::WheelRadius(0.02),
    Condition::WheelRadius(0.05),
    Condition::WheelRadius(0.1),
    Condition::Wheelbase(-0.2),
    Condition::Wheelbase(0.2),
    Condition::Wheelbase(0.5),
    Condition::FilteredNoise(0.002),
    Condition::FilteredNoise(0.005),
    Condition::FilteredNoise(0.01),
];

impl Condition {
    /// The row whose draws (noise seeds, phases) this condition's are: with the estimator, the
    /// same noise without it, so that the two rows compare the same draws.
    fn draws(self) -> usize {
        let unfiltered = match self {
            Condition::FilteredNoise(std) => Condition::SensorNoise(std),
            other => other,
        };
        CONDITIONS
            .iter()
            .position(|&c| c == unfiltered)
            .expect("every filtered noise level has its unfiltered row")
    }

    fn label(self) -> String {
        match self {
            Condition::Paper => "paper disturbance only".into(),
            Condition::SensorNoise(s) => format!("pose noise std {s}"),
            Condition::FilteredNoise(s) => format!("pose noise std {s}, estimator"),
            Condition::WheelRadius(d) => format!("wheel radii x(1{:+}, 1{:+})", d, -d),
            Condition::Wheelbase(d) => format!("wheelbase x(1{d:+})"),
        }
    }

    fn apply(self, s: &mut Scenario) {
        match self {
            Condition::Paper => {}
            Condition::SensorNoise(std) => s.disturbance.pose_noise_std = [std; 3],
            Condition::FilteredNoise(std) => {
                s.disturbance.pose_noise_std = [std; 3];
                s.estimator = Some(EstimatorConfig {
                    process_noise_std: [0.005; 3],
                    measurement_noise_std: [std; 3],
                });
            }
            Condition::WheelRadius(d) => s.plant.wheel_scale = [1.0 + d, 1.0 - d],
            Condition::Wheelbase(d) => s.plant.half_wheelbase *= 1.0 + d,
        }
    }
}

/// Draw `i` of condition `c`: its own noise seed and sine phase.
fn draw(base: &Scenario, condition: Condition, seed: u64, c: usize, i: u64) -> Scenario {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..16].copy_from_slice(&(c as u64).to_le_bytes());
    key[16..24].copy_from_slice(&i.to_le_bytes());
    let mut rng = ChaCha8Rng::from_seed(key);
    let mut s = base.clone();
    s.disturbance.seed = rng.random();
    let phase = rng.random_range(0.0..std::f64::consts::TAU);
    if let Some(sine) = &mut s.disturbance.wheel_sine {
        sine.phase = phase;
    }
    condition.apply(&mut s);
    s
}

fn median(values: &[(f64, bool)]) -> f64 {
    let mut v: Vec<f64> = values.iter().map(|v| v.0).collect();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

pub fn run(args: &Type1Args) -> Result<StudyOutcome> {
    let mut bases = Vec::new();
    for c in &CONTENDERS {
        let scenario = Scenario::load(c.config)?.with_gains_arg(c.gains)?;
        bases.push(scenario);
    }
    let dir = args.output.dir("study-it2-vs-type1")?;
    // mse[condition][contender][draw]
    let mut mse = Vec::new();
    for &condition in &CONDITIONS {
        let per_contender = bases
            .iter()
            .map(|base| {
                (0..args.runs)
                    .into_par_iter()
                    .map(|i| {
                        simulate(&draw(
                            base,
                            condition,
                            args.output.seed,
                            condition.draws(),
                            i,
                        ))
                    })
                    .map(|r| r.map(|r| (r.metrics.mse.path, r.diverged)))
                    .collect::<Result<Vec<(f64, bool)>, _>>()
            })
            .collect::<Result<Vec<_>, _>>()?;
        mse.push(per_contender);
    }
    write_csv(&dir, &mse)?;

    let mut header = vec!["condition"];
    header.extend(CONTENDERS.iter().map(|c| c.label));
    header.push("IT2 tuned better");
    let mut table = Table::new(&header);
    let mut rows = Vec::new();
    // medians[condition][contender]
    let medians: Vec<Vec<f64>> = mse
        .iter()
        .map(|per| per.iter().map(|v| median(v)).collect())
        .collect();
    for ((condition, per_contender), medians) in CONDITIONS.iter().zip(&mse).zip(&medians) {
        let diverged: Vec<usize> = per_contender
            .iter()
            .map(|v| v.iter().filter(|r| r.1).count())
            .collect();
        let (it2, type1) = (&per_contender[0], &per_contender[1]);
        let wins = it2.iter().zip(type1).filter(|(a, b)| a.0 < b.0).count();
        let mut row = vec![condition.label()];
        row.extend(medians.iter().zip(&diverged).map(|(m, &d)| match d {
            0 => format!("{m:.3e}"),
            d => format!("{m:.3e} ({d} div.)"),
        }));
        row.push(format!("{wins}/{}", it2.len()));
        table.push(row);
        rows.push(
            json!({"condition": condition.label(), "median_mse_path": medians,
                         "diverged": diverged, "it2_tuned_better": wins, "draws": it2.len()}),
        );
    }
    if mse.iter().flatten().flatten().any(|v| v.0.is_nan()) {
        bail!("a run produced a NaN MSE");
    }

    let figure = figure(args.runs, &medians);
    let [_, png] = plot::save(&figure, &dir.join("plots"))?;
    let contenders: Vec<_> = CONTENDERS
        .iter()
        .map(|c| json!({"label": c.label, "config": c.config, "gains": c.gains}))
        .collect();
    Ok(StudyOutcome {
        title: "IT2 against type-1".into(),
        setup: format!(
            "Star path from the paper's perturbed start with 0.1 sin(2t) on both wheels (random \
             phase), plus one condition per row (with the estimator: a Kalman filter between \
             the measurement and the controller, configs/estimator); {} draws per condition, the same for every \
             controller. Type-1 is the IT2 controller with zero footprint (type1/star-robust). \
             The tuned sets come from tune/star-monte-carlo and tune/type1-star-monte-carlo: \
             the same objective (with 32 random starts), algorithm, seed and budget \
             (20 x 150). Median MSE_path, with the number of diverged draws; the last column \
             counts the draws where tuned IT2 beats tuned type-1.",
            args.runs
        ),
        table,
        summary: None,
        json: json!({"study": "it2-vs-type1", "seed": args.output.seed, "runs": args.runs,
                     "controllers": contenders, "conditions": rows,
                     "out": dir.display().to_string()}),
        dir,
        figures: vec![png],
    })
}

/// Every draw's MSE_path, by condition and contender.
type Draws = Vec<Vec<Vec<(f64, bool)>>>;

/// The study's draws, one row each.
fn write_csv(dir: &Path, mse: &Draws) -> Result<()> {
    let mut csv = String::from("condition,controller,draw,mse_path,diverged\n");
    for (condition, per_contender) in CONDITIONS.iter().zip(mse) {
        for (contender, values) in CONTENDERS.iter().zip(per_contender) {
            for (i, (v, diverged)) in values.iter().enumerate() {
                writeln!(
                    csv,
                    "{},{},{i},{v:e},{diverged}",
                    condition.label(),
                    contender.label
                )?;
            }
        }
    }
    std::fs::write(dir.join("it2-vs-type1.csv"), csv)?;
    Ok(())
}

/// The median MSE_path against each condition's level, one panel per kind of condition.
fn figure(runs: u64, medians: &[Vec<f64>]) -> plot::Figure {
    let sweep = |x_label: &str, pick: &dyn Fn(Condition) -> Option<f64>| {
        let series = CONTENDERS
            .iter()
            .enumerate()
            .zip(plot::PALETTE)
            .map(|((k, contender), color)| {
                let mut points: Vec<(f64, f64)> = CONDITIONS
                    .iter()
                    .zip(medians)
                    .filter_map(|(&c, m)| {
                        let level = match c {
                            Condition::Paper => Some(0.0),
                            other => pick(other),
                        }?;
                        Some((level, m[k]))
                    })
                    .collect();
                points.sort_by(|a, b| a.0.total_cmp(&b.0));
                plot::line(contender.label, color, points)
            })
            .collect();
        Panel {
            log_y: true,
            ..plot::panel(x_label, "median MSE_path", series)
        }
    };
    plot::Figure {
        name: "it2-vs-type1",
        title: format!(
            "IT2 against type-1 on star-robust, median over {} draws",
            runs
        ),
        panels: vec![
            sweep("pose noise std (m, m, rad)", &|c| match c {
                Condition::SensorNoise(s) => Some(s),
                _ => None,
            }),
            sweep("pose noise std, estimator on", &|c| match c {
                Condition::FilteredNoise(s) => Some(s),
                _ => None,
            }),
            sweep(
                "wheel radius mismatch d (right 1+d, left 1-d)",
                &|c| match c {
                    Condition::WheelRadius(d) => Some(d),
                    _ => None,
                },
            ),
            sweep("wheelbase mismatch (robot / model - 1)", &|c| match c {
                Condition::Wheelbase(d) => Some(d),
                _ => None,
            }),
        ],
    }
}
