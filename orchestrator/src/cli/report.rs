//! `it2track report`: one self-contained HTML page with the paper's experiments run now,
//! their tables beside Tables III and IV, the baselines, the figures, the studies, and the
//! configs, gains, machine and version behind them.

use crate::output::plot;
use crate::output::report::{self, StudyOutcome, Table};
use crate::study::{monte_carlo, reducers, type1, StudyOutput};
use anyhow::{Context, Result};
use base64::Engine as _;
use it2track_services::config::scenario::Scenario;
use it2track_services::config::source::{Catalogue, GAINS, SCENARIOS};
use it2track_services::model::fuzzy::FisConfig;
use it2track_services::model::metrics::Mse;
use it2track_services::record::EpisodeResult;
use it2track_services::record::EpisodeSource;
use maud::{html, Markup, PreEscaped, DOCTYPE};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct ReportArgs {
    /// Output directory: report.html, report.json and every run and study behind them.
    #[arg(long, default_value = "runs/report")]
    pub out: PathBuf,
    /// Random draws of the Monte Carlo study (per gain set) and of the IT2 against type-1
    /// study (per condition).
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub study_runs: u64,
    /// Print the report's data as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The paper's five experiments, each with the tuned sets compared on it.
const EXPERIMENTS: [(&str, &[&str]); 5] = [
    (
        "paper/star",
        &["tuned-star", "tuned-star-robust", "kanayama-star"],
    ),
    (
        "paper/star-robust",
        &["tuned-star", "tuned-star-robust", "kanayama-star"],
    ),
    ("paper/infinity", &["tuned-infinity", "kanayama-infinity"]),
    (
        "paper/infinity-aligned",
        &["tuned-infinity", "kanayama-infinity"],
    ),
    (
        "paper/infinity-robust",
        &["tuned-infinity", "kanayama-infinity"],
    ),
];

/// Table IV's other column: the nonlinear PID neural controller with PSO of the paper's [3]
/// on the star robustness test (no path value is printed).
const TABLE_IV_NEURAL_PID: [f64; 3] = [0.0013, 0.0038, 1.18];

const STYLE: &str = "
body { font-family: sans-serif; max-width: 1100px; margin: 2em auto; color: #222; line-height: 1.4; }
table { border-collapse: collapse; margin: 0.8em 0; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
th { background: #eee; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.4em 0; }
pre { background: #f6f6f6; padding: 0.6em; overflow-x: auto; font-size: 0.85em; }
.note { color: #555; }
";

/// Marks the page once every figure has decoded, for the headless-browser check.
const FIGURE_CHECK: &str = "
window.addEventListener('load', () => {
  const images = Array.from(document.images);
  const rendered = images.filter(i => i.complete && i.naturalWidth > 0).length;
  document.body.setAttribute('data-figures-rendered', rendered + '/' + images.length);
});
";

/// One experiment: the Table II run with its figures, and the tuned sets on the same scenario.
struct Experiment {
    scenario: Scenario,
    result: EpisodeResult,
    run: Value,
    figures: Vec<PathBuf>,
    /// (gain set, run JSON).
    tuned: Vec<(String, Value)>,
}

fn run_experiment(config: &str, tuned: &[&str], out: &Path) -> Result<Experiment> {
    let scenario = Scenario::load(config)?;
    let dir = out.join("runs").join(config.replace('/', "-"));
    let source = EpisodeSource {
        config: Some(config.to_string()),
        ..EpisodeSource::default()
    };
    let (result, _) = super::sim::sim_to_dir(&scenario, source, &dir)?;
    let figures = plot::plot_dir(&dir, Some(&scenario.name))?
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    let mut runs = Vec::new();
    for name in tuned {
        let s = scenario.clone().with_gains_arg(name)?;
        let r = it2track_services::sim::simulate(&s)?;
        runs.push((name.to_string(), report::json(&s, &r)));
    }
    Ok(Experiment {
        run: report::json(&scenario, &result),
        result,
        scenario,
        figures,
        tuned: runs,
    })
}

fn data_uri(png: &Path) -> Result<String> {
    let bytes = std::fs::read(png).with_context(|| format!("{}", png.display()))?;
    Ok(format!(
        "data:image/png;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(bytes)
    ))
}

fn figures(paths: &[PathBuf]) -> Result<Markup> {
    let uris = paths
        .iter()
        .map(|p| data_uri(p))
        .collect::<Result<Vec<_>>>()?;
    Ok(html! {
        @for (path, uri) in paths.iter().zip(&uris) {
            img src=(uri) alt=(path.file_stem().map_or(String::new(), |s| s.to_string_lossy().to_string()));
        }
    })
}

fn table_markup(table: &Table) -> Markup {
    html! {
        table {
            tr { @for h in &table.header { th { (h) } } }
            @for row in &table.rows { tr { @for cell in row { td { (cell) } } } }
        }
    }
}

/// A number cell: four significant digits shown, the exact value in `data-value` under
/// `data-key`, so a test can compare the page with the run's JSON.
fn number(key: &str, value: f64) -> Markup {
    html! { td data-key=(key) data-value=(format!("{value:e}")) { (format!("{value:.4e}")) } }
}

fn mse_of(run: &Value) -> Mse {
    serde_json::from_value(run["mse"].clone()).unwrap_or(Mse {
        x: f64::NAN,
        y: f64::NAN,
        theta: f64::NAN,
        path: f64::NAN,
    })
}

fn experiment_markup(e: &Experiment) -> Result<Markup> {
    let name = &e.scenario.name;
    let mse = mse_of(&e.run);
    let paper = e.scenario.paper.as_ref();
    let axes = [
        ("x", mse.x, paper.map(|p| p.mse.x)),
        ("y", mse.y, paper.map(|p| p.mse.y)),
        ("theta", mse.theta, paper.map(|p| p.mse.theta)),
        ("path", mse.path, paper.map(|p| p.mse.path)),
    ];
    let neural_pid = e.scenario.name == "star-robust";
    Ok(html! {
        h3 { (name) }
        p.note {
            (e.scenario.steps) " steps of " (e.scenario.period) " s, start "
            (format!("[{}, {}, {}]", e.scenario.initial_pose.x, e.scenario.initial_pose.y,
                     e.scenario.initial_pose.theta))
            ", " (report::controller_label(&e.scenario)) ", Table II gains"
            @if e.run["diverged"] == true { ", DIVERGED" }
            @if let Some(p) = paper { "; paper: " (p.source) }
        }
        table {
            tr {
                th { "robot-frame MSE" } th { "this run" } th { "paper" } th { "ratio" }
                @if neural_pid { th { "[3] PSO neural PID (Table IV)" } }
            }
            @for (i, (axis, value, reported)) in axes.iter().enumerate() {
                tr {
                    td { (axis) }
                    (number(&format!("{name}:mse.{axis}"), *value))
                    @match reported {
                        Some(r) => { td { (format!("{r:.4e}")) } td { (format!("{:.2}", value / r)) } }
                        None => { td { "-" } td { "-" } }
                    }
                    @if neural_pid {
                        td { (TABLE_IV_NEURAL_PID.get(i).map_or("-".to_string(), |v| format!("{v}"))) }
                    }
                }
            }
        }
        table {
            tr { th { "gains on " (name) } th { "MSE x" } th { "MSE y" } th { "MSE theta" } th { "MSE path" } th { "diverged" } }
            @for (set, run) in std::iter::once(("table2", &e.run)).chain(e.tuned.iter().map(|(s, r)| (s.as_str(), r))) {
                @let m = mse_of(run);
                tr {
                    td { (set) " (" (run["controller"].as_str().unwrap_or("")) ")" }
                    @for (axis, v) in [("x", m.x), ("y", m.y), ("theta", m.theta), ("path", m.path)] {
                        (number(&format!("{name}/{set}:mse.{axis}"), v))
                    }
                    td { (run["diverged"]) }
                }
            }
        }
        (figures(&e.figures)?)
    })
}

fn study_markup(study: &StudyOutcome, command: &str) -> Result<Markup> {
    Ok(html! {
        h2 { (study.title) }
        p { (study.setup) }
        p.note { "Command: " code { (command) } }
        (table_markup(&study.table))
        @if let Some(summary) = &study.summary {
            (table_markup(summary))
        }
        (figures(&study.figures)?)
    })
}

fn read_first(path: &str, prefix: &str) -> Option<String> {
    let text = std::fs::read_to_string(path).ok()?;
    text.lines()
        .find(|l| l.starts_with(prefix))
        .and_then(|l| l.split(':').nth(1))
        .map(|v| v.trim().to_string())
}

/// Where the numbers came from: version and machine.
fn machine() -> Value {
    let text = |path: &str| {
        std::fs::read_to_string(path).map_or("unknown".to_string(), |s| s.trim().to_string())
    };
    json!({
        "it2track": env!("CARGO_PKG_VERSION"),
        "interface_version": it2track_types::messages::INTERFACE_VERSION,
        "host": text("/proc/sys/kernel/hostname"),
        "cpu": read_first("/proc/cpuinfo", "model name").unwrap_or_else(|| "unknown".into()),
        "logical_cores": std::thread::available_parallelism().map_or(0, |n| n.get()),
        "memory": read_first("/proc/meminfo", "MemTotal").unwrap_or_else(|| "unknown".into()),
        "os": format!("{} {} ({})", std::env::consts::OS, text("/proc/sys/kernel/osrelease"),
                      std::env::consts::ARCH),
    })
}

fn embedded_text(catalogue: &Catalogue, name: &str) -> &'static str {
    catalogue.embedded(name).map_or("", |(_, t)| t)
}

/// The report's studies on `runs` draws each, with the command that runs each alone.
fn run_studies(runs: u64, studies_dir: &Path) -> Result<[(StudyOutcome, String); 3]> {
    let monte_carlo_args = monte_carlo::MonteCarloArgs {
        config: "paper/star-robust".into(),
        gains: ["table2", "tuned-star", "tuned-star-robust", "kanayama-star"]
            .map(String::from)
            .to_vec(),
        runs,
        position_spread: 0.2,
        heading_spread: 0.3,
        output: StudyOutput::at(studies_dir.join("monte-carlo")),
    };
    let type1_args = type1::Type1Args {
        runs,
        output: StudyOutput::at(studies_dir.join("it2-vs-type1")),
    };
    let reducers_args = reducers::ReducersArgs {
        inputs: 2000,
        repeats: 11,
        output: StudyOutput::at(studies_dir.join("reducers")),
    };
    Ok([
        (
            type1::run(&type1_args)?,
            format!("it2track study it2-vs-type1 --runs {runs}"),
        ),
        (
            monte_carlo::run(&monte_carlo_args)?,
            format!(
                "it2track study monte-carlo --config paper/star-robust --runs {runs} \
                 --gains table2 --gains tuned-star --gains tuned-star-robust --gains kanayama-star"
            ),
        ),
        (
            reducers::run(&reducers_args)?,
            "it2track study reducers".to_string(),
        ),
    ])
}

pub fn run(args: &ReportArgs) -> Result<()> {
    let out = &args.out;
    std::fs::create_dir_all(out).with_context(|| format!("{}", out.display()))?;
    let experiments = EXPERIMENTS
        .iter()
        .map(|(config, tuned)| run_experiment(config, tuned, out))
        .collect::<Result<Vec<_>>>()?;
    let fis_figures: Vec<PathBuf> =
        plot::save_all(&plot::fis_figures(&FisConfig::default())?, &out.join("fis"))?
            .into_iter()
            .filter(|p| p.extension().is_some_and(|e| e == "png"))
            .collect();
    let runs = args.study_runs;
    let studies = run_studies(runs, &out.join("studies"))?;
    let machine = machine();
    let data = json!({
        "machine": machine,
        "experiments": experiments.iter().map(|e| json!({
            "config": e.scenario.source, "run": e.run,
            "tuned": e.tuned.iter().map(|(s, r)| json!({"gains": s, "run": r})).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
        "studies": studies.iter().map(|(s, _)| s.json.clone()).collect::<Vec<_>>(),
    });
    let sections = experiments
        .iter()
        .map(experiment_markup)
        .collect::<Result<Vec<_>>>()?;
    let study_sections = studies
        .iter()
        .map(|(s, command)| study_markup(s, command))
        .collect::<Result<Vec<_>>>()?;
    let configs: Vec<&str> = EXPERIMENTS.iter().map(|(c, _)| *c).collect();
    let page = html! {
        (DOCTYPE)
        html lang="en" {
            head {
                meta charset="utf-8";
                title { "it2track report" }
                style { (PreEscaped(STYLE)) }
                script { (PreEscaped(FIGURE_CHECK)) }
            }
            body {
                h1 { "it2track report: the IT2 fuzzy-PID tracking loop" }
                p {
                    "The paper's five experiments run now, in process (bit-identical to the \
                     multi-process pipeline), with the Table II gains and the reconstruction's \
                     default options; beside them the gain sets tuned by " code { "it2track tune" }
                    " and the Kanayama (1990) baseline tuned on the same objective. Ratios are \
                     this run over the paper's value."
                }
                table {
                    @for (key, value) in machine.as_object().into_iter().flatten() {
                        tr { th { (key) } td { (value.as_str().map_or(value.to_string(), str::to_string)) } }
                    }
                }
                h2 { "The paper's experiments (Tables III and IV)" }
                @for s in &sections { (s) }
                h2 { "One IT2 block" }
                p { "The default block: seven Gaussian sets with uncertain centre, the 7 diagonal \
                     rules, min t-norm, centroid type reduction by Karnik-Mendel on 101 points." }
                (figures(&fis_figures)?)
                @for s in &study_sections { (s) }
                h2 { "Configs and gains" }
                @for config in &configs {
                    h3 { (config) }
                    pre { (embedded_text(&SCENARIOS, config)) }
                }
                @for name in GAINS.names() {
                    details {
                        summary { "gains/" (name) }
                        pre { (embedded_text(&GAINS, name)) }
                    }
                }
                p.note { "Generated by " code { "it2track report --out " (out.display()) " --study-runs " (runs) } "." }
            }
        }
    };
    let html_path = out.join("report.html");
    std::fs::write(&html_path, page.into_string())
        .with_context(|| format!("{}", html_path.display()))?;
    std::fs::write(
        out.join("report.json"),
        serde_json::to_string_pretty(&data)?,
    )?;
    if args.json {
        println!("{data}");
    } else {
        for e in &experiments {
            print!("{}", report::table(&e.scenario, &e.result));
        }
        println!("report: {}", html_path.display());
    }
    Ok(())
}
