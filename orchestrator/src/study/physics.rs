//! `it2track study physics`: the controllers on the MuJoCo plant (examples/mujoco) instead of
//! the kinematic model they were designed and tuned on: nominal and robust star and infinity,
//! a robot that grips, the default robot, lower friction and a heavier payload. Each run is a
//! real lockstep `it2track run` with the physics-engine driver as its plant, beside the same
//! run on the Rust dynamic plant (`[plant] model = "dynamic"`), its prediction.

use super::StudyOutput;
use crate::output::plot::{self, Panel, PALETTE};
use crate::output::report::{StudyOutcome, Table};
use crate::supervisor::child_run::{run_scenario, Outcome};
use anyhow::{bail, Context, Result};
use rayon::prelude::*;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::time::Duration;

#[derive(clap::Args, Clone)]
pub struct PhysicsArgs {
    /// The MuJoCo scenarios (configs/physics of the repository; their driver command is
    /// relative to the repository root, the working directory).
    #[arg(long, default_value = "configs/physics")]
    pub configs: PathBuf,
    /// Runs at once (each is a pipeline of six processes).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u16).range(1..=16))]
    pub jobs: u16,
    #[command(flatten)]
    pub output: StudyOutput,
}

/// A controller: a gain set (`{path}` stands for the scenario's path, star or infinity),
/// with or without [`ACTUATOR_AWARE`] limits and reference feed-forward.
struct Contender {
    label: &'static str,
    gains: &'static str,
    actuator_aware: bool,
    /// Every block's footprint set to zero: the type-1 controller.
    type1: bool,
    /// `[controller] feed_forward = true`.
    feed_forward: bool,
}

impl Contender {
    /// The gain set on `scenario` (named after its path).
    fn gains_on(&self, scenario: &str) -> String {
        let path = scenario.split('-').next().unwrap_or(scenario);
        self.gains.replace("{path}", path)
    }
}

/// `[controller] actuator` of the actuator-aware contenders (configs/dynamic): wheel commands
/// ramped at 5 m/s^2, about half what friction 1 gives, with conditional integration.
const ACTUATOR_AWARE: (f64, &str) = (5.0, "conditional");

/// A contender without actuator limits, footprint or feed-forward changed.
const PLAIN: Contender = Contender {
    label: "",
    gains: "",
    actuator_aware: false,
    type1: false,
    feed_forward: false,
};

const CONTENDERS: [Contender; 9] = [
    Contender {
        label: "IT2, Table II",
        gains: "table2",
        ..PLAIN
    },
    Contender {
        label: "IT2, Table II, actuator-aware",
        gains: "table2",
        actuator_aware: true,
        ..PLAIN
    },
    Contender {
        label: "IT2, tuned-*-monte-carlo",
        gains: "tuned-{path}-monte-carlo",
        ..PLAIN
    },
    Contender {
        label: "IT2, tuned-*-physics, actuator-aware",
        gains: "tuned-{path}-physics",
        actuator_aware: true,
        ..PLAIN
    },
    Contender {
        label: "IT2 + feed-forward, tuned-*-physics-ff, actuator-aware",
        gains: "tuned-{path}-physics-ff",
        actuator_aware: true,
        feed_forward: true,
        ..PLAIN
    },
    Contender {
        label: "type-1, type1-*-physics, actuator-aware",
        gains: "type1-{path}-physics",
        actuator_aware: true,
        type1: true,
        ..PLAIN
    },
    Contender {
        label: "type-1 + feed-forward, type1-*-physics-ff, actuator-aware",
        gains: "type1-{path}-physics-ff",
        actuator_aware: true,
        type1: true,
        feed_forward: true,
    },
    Contender {
        label: "Kanayama, kanayama-*-monte-carlo",
        gains: "kanayama-{path}-monte-carlo",
        ..PLAIN
    },
    Contender {
        label: "Kanayama, kanayama-*-physics, actuator-aware",
        gains: "kanayama-{path}-physics",
        actuator_aware: true,
        ..PLAIN
    },
];

/// Where a run's robot is simulated.
#[derive(Clone, Copy, PartialEq)]
enum Engine {
    Mujoco,
    /// The Rust dynamic plant, with the same robot.
    Dynamic,
}

/// The dynamic plant's MSE_path within this fraction of MuJoCo's counts as agreeing.
const AGREEMENT: f64 = 0.25;

/// A robot: the `[plant.mujoco]` keys it changes. The physics tuners (configs/tune/*-physics)
/// draw friction from 0.8 and payloads up to 1.5 kg: the robots named "held out" lie outside.
struct Robot {
    label: &'static str,
    keys: &'static [(&'static str, f64)],
}

const GRIPPY: &[(&str, f64)] = &[("friction", 2.0), ("force_limit", 3.0)];

const ROBOTS: [Robot; 4] = [
    Robot {
        label: "grips: friction 2, force limit 3 N m",
        keys: GRIPPY,
    },
    Robot {
        label: "default: friction 1, force limit 2 N m",
        keys: &[],
    },
    Robot {
        label: "held out: grips, friction lowered to 0.6",
        keys: &[("friction", 0.6), ("force_limit", 3.0)],
    },
    Robot {
        label: "held out: grips, 2 kg payload",
        keys: &[
            ("friction", 2.0),
            ("force_limit", 3.0),
            ("payload_mass", 2.0),
        ],
    },
];

const SCENARIOS: [&str; 4] = [
    "star-mujoco",
    "star-robust-mujoco",
    "infinity-mujoco",
    "infinity-robust-mujoco",
];

/// Each scenario's figure of paths.
const FIGURES: [&str; 4] = [
    "physics-star",
    "physics-star-robust",
    "physics-infinity",
    "physics-infinity-robust",
];

/// The scenario text on `engine` with the robot's keys and the contender's actuator limits.
fn variant(text: &str, robot: &Robot, contender: &Contender, engine: Engine) -> Result<String> {
    let mut table: toml::Table = toml::from_str(text)?;
    if engine == Engine::Dynamic {
        table
            .get_mut("services")
            .and_then(|s| s.as_table_mut())
            .and_then(|s| s.remove("plant"))
            .context("the scenario has no [services.plant] table")?;
    }
    let plant = table
        .get_mut("plant")
        .and_then(|p| p.get_mut("mujoco"))
        .and_then(|m| m.as_table_mut())
        .context("the scenario has no [plant.mujoco] table")?;
    for (key, value) in robot.keys {
        plant.insert(key.to_string(), (*value).into());
    }
    if engine == Engine::Dynamic {
        if let Some(plant) = table.get_mut("plant").and_then(|p| p.as_table_mut()) {
            plant.insert("model".into(), "dynamic".into());
        }
    }
    let controller = table
        .get_mut("controller")
        .and_then(|c| c.as_table_mut())
        .context("the scenario has no [controller] table")?;
    if contender.actuator_aware {
        let (acceleration, anti_windup) = ACTUATOR_AWARE;
        let mut actuator = toml::Table::new();
        actuator.insert("max_wheel_acceleration".into(), acceleration.into());
        actuator.insert("anti_windup".into(), anti_windup.into());
        controller.insert("actuator".into(), actuator.into());
    }
    if contender.feed_forward {
        controller.insert("feed_forward".into(), true.into());
    }
    if contender.type1 {
        let fis = controller
            .entry("fis")
            .or_insert_with(|| toml::Table::new().into());
        fis.as_table_mut()
            .context("the scenario's controller.fis is not a table")?
            .insert("centre_spread".into(), 0.0.into());
    }
    Ok(toml::to_string(&table)?)
}

/// The actuator figures the driver wrote for the run's last episode.
fn actuators(run_dir: &Path) -> Option<serde_json::Value> {
    let text = std::fs::read_to_string(run_dir.join("mujoco.json")).ok()?;
    let stats: serde_json::Value = serde_json::from_str(&text).ok()?;
    stats["episodes"].as_array()?.last().cloned()
}

type Path2 = Vec<(f64, f64)>;

/// (reference, path) of a run, from its ticks.csv.
fn paths(run_dir: &Path) -> Option<(Path2, Path2)> {
    let mut reader = csv::Reader::from_path(run_dir.join("ticks.csv")).ok()?;
    let header = reader.headers().ok()?.clone();
    let at = |name: &str| header.iter().position(|h| h == name);
    let (rx, ry, x, y) = (at("ref_x")?, at("ref_y")?, at("x")?, at("y")?);
    let (mut reference, mut path) = (Vec::new(), Vec::new());
    for row in reader.records().flatten() {
        let v = |i: usize| row.get(i).and_then(|s| s.parse::<f64>().ok());
        reference.push((v(rx)?, v(ry)?));
        path.push((v(x)?, v(y)?));
    }
    Some((reference, path))
}

/// One run's outcome on both engines: MSE_path where it tracked.
struct Row {
    scenario: &'static str,
    robot: usize,
    contender: usize,
    mse: Option<f64>,
    dynamic_mse: Option<f64>,
    agrees: bool,
}

/// Per contender: rows tracked on MuJoCo (all, and on the held-out robots), on the dynamic
/// plant, rows where the two agree, and rows within 2x of the best Kanayama set where one tracks.
fn summary(results: &[Row]) -> Table {
    let kanayama = |c: usize| CONTENDERS[c].label.starts_with("Kanayama");
    let best_kanayama = |row: &Row| {
        results
            .iter()
            .filter(|k| k.scenario == row.scenario && k.robot == row.robot && kanayama(k.contender))
            .filter_map(|k| k.mse)
            .min_by(f64::total_cmp)
    };
    let mut table = Table::new(&[
        "controller",
        "MuJoCo: tracked",
        "held-out robots: tracked",
        "dynamic plant: tracked",
        "agrees",
        "within 2x of the best Kanayama",
    ]);
    for (c, contender) in CONTENDERS.iter().enumerate() {
        let own: Vec<&Row> = results.iter().filter(|r| r.contender == c).collect();
        let count = |keep: &dyn Fn(&Row) -> bool| {
            let n = own.iter().filter(|r| keep(r)).count();
            format!("{n} of {}", own.len())
        };
        let held_out: Vec<&&Row> = own
            .iter()
            .filter(|r| ROBOTS[r.robot].label.starts_with("held out"))
            .collect();
        let held_tracked = held_out.iter().filter(|r| r.mse.is_some()).count();
        let against: Vec<(Option<f64>, f64)> = own
            .iter()
            .filter_map(|r| best_kanayama(r).map(|k| (r.mse, k)))
            .collect();
        let within = against
            .iter()
            .filter(|(m, k)| m.is_some_and(|m| m <= 2.0 * k))
            .count();
        table.rows.push(vec![
            contender.label.to_string(),
            count(&|r| r.mse.is_some()),
            format!("{held_tracked} of {}", held_out.len()),
            count(&|r| r.dynamic_mse.is_some()),
            count(&|r| r.agrees),
            format!("{within} of {}", against.len()),
        ]);
    }
    table
}

/// One case of the study: a scenario, a robot and a contender, as a MuJoCo and a dynamic-plant
/// scenario text.
type Case = (&'static str, usize, usize, [String; 2]);

/// Every case, from the scenarios in `configs`.
fn cases(configs: &Path) -> Result<Vec<Case>> {
    let mut cases = Vec::new();
    for scenario in SCENARIOS {
        let path = configs.join(format!("{scenario}.toml"));
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        for (r, robot) in ROBOTS.iter().enumerate() {
            for (c, contender) in CONTENDERS.iter().enumerate() {
                let texts = [Engine::Mujoco, Engine::Dynamic]
                    .map(|engine| variant(&text, robot, contender, engine));
                let [mujoco, dynamic] = texts;
                cases.push((scenario, r, c, [mujoco?, dynamic?]));
            }
        }
    }
    Ok(cases)
}

/// Runs every case on both engines, `jobs` at a time.
fn run_cases(cases: &[Case], dir: &Path, jobs: usize) -> Result<Vec<Result<[Outcome; 2]>>> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs).build()?;
    Ok(pool.install(|| {
        cases
            .par_iter()
            .map(|(scenario, r, c, [mujoco, dynamic])| {
                let gains = CONTENDERS[*c].gains_on(scenario);
                let case = format!("{scenario}-robot{r}-{c}-{gains}");
                let options = ["--gains".to_string(), gains];
                let limit = Duration::from_secs(600);
                let dynamic_dir = dir.join(format!("{case}-dynamic"));
                Ok([
                    run_scenario(mujoco, &dir.join(&case), &options, limit)?,
                    run_scenario(dynamic, &dynamic_dir, &options, limit)?,
                ])
            })
            .collect()
    }))
}

/// A run's MSE_path and whether it diverged; an error naming the case if it gave no result.
fn result_of(outcome: &Outcome, scenario: &str, c: usize) -> Result<(Option<f64>, bool)> {
    match &outcome.json {
        Some(result) => Ok((
            result["mse"]["path"].as_f64(),
            result["diverged"].as_bool().unwrap_or(true),
        )),
        None => bail!(
            "{scenario} with {} failed: {}",
            CONTENDERS[c].gains_on(scenario),
            outcome.error.as_deref().unwrap_or("no result")
        ),
    }
}

/// One case's row of the table, its JSON, and its outcome for the summary.
fn case_row(case: &Case, [outcome, dynamic]: &[Outcome; 2]) -> Result<(Vec<String>, Value, Row)> {
    let (scenario, r, c, _) = *case;
    let (mse, diverged) = result_of(outcome, scenario, c)?;
    let (dynamic_mse, dynamic_diverged) = result_of(dynamic, scenario, c)?;
    let agrees = diverged == dynamic_diverged
        && (diverged
            || matches!((mse, dynamic_mse),
                        (Some(m), Some(d)) if (d - m).abs() <= AGREEMENT * m));
    let stats = actuators(&outcome.run_dir).unwrap_or_default();
    let peak = stats["peak_command_wheel_speed"].as_f64();
    let saturated = stats["saturated_ticks"].as_u64();
    let show = |v: Option<f64>, f: &dyn Fn(f64) -> String| v.map_or("-".into(), f);
    let yes_no = |b: bool| if b { "yes" } else { "no" }.to_string();
    let dynamic_text = show(dynamic_mse, &|v| format!("{v:.3e}"));
    let text = vec![
        scenario.to_string(),
        ROBOTS[r].label.to_string(),
        CONTENDERS[c].label.to_string(),
        show(mse, &|v| format!("{v:.3e}")),
        show(peak, &|v| format!("{v:.2}")),
        saturated.map_or("-".into(), |s| s.to_string()),
        yes_no(diverged),
        if dynamic_diverged {
            format!("{dynamic_text} (diverged)")
        } else {
            dynamic_text
        },
        yes_no(agrees),
    ];
    let json = json!({"scenario": scenario, "robot": ROBOTS[r].label,
                      "controller": CONTENDERS[c].label,
                      "gains": CONTENDERS[c].gains_on(scenario),
                      "actuator_aware": CONTENDERS[c].actuator_aware,
                      "mse_path": mse, "diverged": diverged, "actuators": stats,
                      "dynamic": {"mse_path": dynamic_mse, "diverged": dynamic_diverged,
                                  "agrees": agrees,
                                  "run_dir": dynamic.run_dir.display().to_string()},
                      "run_dir": outcome.run_dir.display().to_string()});
    let row = Row {
        scenario,
        robot: r,
        contender: c,
        mse: mse.filter(|_| !diverged),
        dynamic_mse: dynamic_mse.filter(|_| !dynamic_diverged),
        agrees,
    };
    Ok((text, json, row))
}

/// Per scenario, the paths on the first robot: the reference and each contender's.
fn path_figures(cases: &[Case], outcomes: &[[Outcome; 2]], dir: &Path) -> Result<Vec<PathBuf>> {
    let mut curves: Vec<Vec<plot::Series>> = SCENARIOS.iter().map(|_| Vec::new()).collect();
    for ((scenario, r, c, _), [outcome, _]) in cases.iter().zip(outcomes) {
        let Some((reference, path)) = paths(&outcome.run_dir).filter(|_| *r == 0) else {
            continue;
        };
        let s = SCENARIOS.iter().position(|n| n == scenario).unwrap_or(0);
        if curves[s].is_empty() {
            curves[s].push(plot::line("reference", PALETTE[0], reference));
        }
        curves[s].push(plot::line(CONTENDERS[*c].label, PALETTE[c + 1], path));
    }
    let mut figures = Vec::new();
    for ((scenario, series), name) in SCENARIOS.iter().zip(curves).zip(FIGURES) {
        let figure = plot::Figure {
            name,
            title: format!("{scenario}: paths on the MuJoCo robot that grips"),
            panels: vec![Panel {
                ..plot::panel("x (m)", "y (m)", series)
            }],
        };
        let [_, png] = plot::save(&figure, &dir.join("plots"))?;
        figures.push(png);
    }
    Ok(figures)
}

pub fn run(args: &PhysicsArgs) -> Result<StudyOutcome> {
    let driver = Path::new("examples/mujoco/plant_driver.py");
    if !driver.is_file() || !args.configs.is_dir() {
        bail!(
            "{} and {} are not here: run the physics study from the repository root",
            driver.display(),
            args.configs.display()
        );
    }
    let dir = args.output.dir("study-physics")?;
    let cases = cases(&args.configs)?;
    let outcomes = run_cases(&cases, &dir, args.jobs as usize)?
        .into_iter()
        .collect::<Result<Vec<_>>>()?;
    let mut table = Table::new(&[
        "scenario",
        "robot",
        "controller",
        "MSE_path",
        "peak command (m/s)",
        "saturated ticks",
        "diverged",
        "dynamic plant: MSE_path",
        "agrees",
    ]);
    let (mut rows, mut results) = (Vec::new(), Vec::new());
    for (case, outcome) in cases.iter().zip(&outcomes) {
        let (text, json, row) = case_row(case, outcome)?;
        table.rows.push(text);
        rows.push(json);
        results.push(row);
    }
    let figures = path_figures(&cases, &outcomes, &dir)?;
    let summary = summary(&results);
    Ok(StudyOutcome {
        title: "Physics-engine plant".into(),
        setup: "Lockstep runs with the MuJoCo plant driver (examples/mujoco) in place of the \
                kinematic plant: 50 physics steps per 0.1 s tick; each controller on four \
                robots, two of them outside the ranges the physics tuners drew (held out); \
                `*` in a gain set's name is the scenario's path; peak command and torque-saturated ticks from the driver's mujoco.json; \
                beside each, the same run on the Rust dynamic plant, which agrees when both \
                diverge or both track within 25%. The summary counts rows per controller."
            .into(),
        table,
        json: json!({"study": "physics", "runs": rows, "summary": summary.rows,
                     "out": dir.display().to_string()}),
        summary: Some(summary),
        dir,
        figures,
    })
}
