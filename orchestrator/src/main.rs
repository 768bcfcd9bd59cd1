//! `it2track`: simulate, inspect and benchmark the IT2 fuzzy-PID tracking loop.

mod bench;
mod fault;
mod isolation;
mod mcap_log;
mod pipeline;
mod plot;
mod ps;
mod replay;
mod report;
mod report_page;
mod study;
mod tune;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use it2track_services::config::scenario::Scenario;
use it2track_services::config::source::DEFAULT_SCENARIO;
use it2track_services::config::tuner::Tuning;
use it2track_services::fuzzy::FisConfig;
use it2track_services::processes::Plan;
use it2track_services::record::{EpisodeSource, LogEnd, LogHeader};
use it2track_services::sim::simulate;
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "it2track",
    version,
    about = "Interval type-2 fuzzy PID trajectory tracking for a differential-drive robot"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run one scenario in-process and print its MSEs beside the paper's.
    Sim(EpisodeArgs),
    /// Evaluate one IT2 block of the default controller at (E, DE), or dump its surface.
    Fis {
        /// The inputs, as E,DE (each clamped to [-1, 1]).
        #[arg(long, value_parser = parse_pair, allow_hyphen_values = true, required_unless_present = "surface")]
        input: Option<(f64, f64)>,
        /// Print the control surface on an N x N grid as CSV (e, de, crisp, c_l, c_r).
        #[arg(long, conflicts_with = "input")]
        surface: Option<usize>,
        /// Block options from this scenario's controller instead of the defaults.
        #[arg(long)]
        config: Option<String>,
        #[arg(long)]
        json: bool,
    },
    /// Run one scenario through the multi-process pipeline (five services on iceoryx2).
    Run {
        #[command(flatten)]
        episode: EpisodeArgs,
        /// Pace ticks at the scenario period instead of lockstep.
        #[arg(long)]
        realtime: bool,
        /// Tick period in milliseconds for a paced run (implies --realtime).
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..=10_000))]
        tick_ms: Option<u64>,
    },
    /// Run one service process (started by `run`; not for direct use).
    #[command(hide = true)]
    Service {
        name: String,
        /// The scenario of a single run.
        #[arg(long, required_unless_present = "tuning", conflicts_with = "tuning")]
        config: Option<String>,
        #[arg(long)]
        gains: Option<PathBuf>,
        /// The tuner config whose scenarios the episodes draw from.
        #[arg(long)]
        tuning: Option<String>,
        #[arg(long)]
        run_dir: PathBuf,
        #[arg(long)]
        iox_config: PathBuf,
    },
    /// Write figures (SVG and PNG) for a run or tuner directory, or for one IT2 block.
    Plot {
        /// A directory from sim, run (ticks.csv) or tune (history.csv); figures go to DIR/plots.
        #[arg(required_unless_present = "fis")]
        dir: Option<PathBuf>,
        /// Plot one IT2 block (footprint of uncertainty and control surface) into --out.
        #[arg(long, conflicts_with = "dir")]
        fis: bool,
        /// Block options from this scenario's controller instead of the defaults (with --fis).
        #[arg(long, requires = "fis")]
        config: Option<String>,
        /// Output directory for --fis.
        #[arg(long, default_value = "runs/fis/plots")]
        out: PathBuf,
    },
    /// List the services of every running pipeline: pid, state, tick, restarts, last tick.
    Ps {
        #[arg(long)]
        json: bool,
    },
    /// Remove the shared memory and run directories that runs whose orchestrator died left
    /// behind (`ps` lists them).
    Clean {
        #[arg(long)]
        json: bool,
    },
    /// Re-run a recorded episode (RUN_DIR/ticks.bin) through every service's step function
    /// and check that the log comes out bit for bit.
    Replay {
        dir: PathBuf,
        #[arg(long)]
        json: bool,
        /// Check the ticks of an incomplete log (one without its end entry) instead of
        /// refusing it.
        #[arg(long)]
        prefix: bool,
    },
    /// One self-contained HTML page: the paper's experiments run now beside its tables, the
    /// baselines, every figure, the studies, and the configs, machine and version.
    Report(report_page::ReportArgs),
    /// Kill, stop or resume one service of a running pipeline (fault injection).
    Fault(fault::FaultArgs),
    /// Studies beyond the paper's single runs.
    #[command(subcommand)]
    Study(StudyCommand),
    /// Tune the controller's gains with the firefly algorithm (or DE, or random search).
    Tune(tune::TuneArgs),
    /// One process of the bench's raw iceoryx2 ring (started by `bench`; not for direct use).
    #[command(hide = true)]
    BenchHop {
        index: usize,
        #[arg(long)]
        iox_config: PathBuf,
    },
    /// Measure the speed of the maths and of the pipeline beside a raw iceoryx2 ring; print JSON.
    Bench(bench::BenchArgs),
}

#[derive(Subcommand)]
enum StudyCommand {
    /// MSE distribution over many random start poses and disturbance phases.
    MonteCarlo(study::monte_carlo::MonteCarloArgs),
    /// IT2 against type-1 (zero footprint) on equal tuning budgets, under sensor noise,
    /// wheel-radius and wheelbase mismatch and the paper's disturbance.
    #[command(name = "it2-vs-type1")]
    It2VsType1(study::type1::Type1Args),
    /// The type reducers compared on accuracy, speed and closed-loop MSE.
    Reducers(study::reducers::ReducersArgs),
}

/// What `sim` and `run` take alike.
#[derive(clap::Args)]
struct EpisodeArgs {
    /// Scenario file, or the name of an embedded one (paper/star, paper/infinity,
    /// paper/infinity-aligned, paper/star-robust, paper/infinity-robust).
    #[arg(long, default_value = DEFAULT_SCENARIO)]
    config: String,
    /// Gain-set file replacing the scenario's gains, or the name of an embedded set
    /// (table2, tuned-star, tuned-star-robust, tuned-infinity, kanayama-star, ...).
    #[arg(long)]
    gains: Option<PathBuf>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
    /// Output directory (default runs/sim-<scenario> for sim, runs/<scenario>-<pid> for run).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Skip writing the figures.
    #[arg(long)]
    no_plots: bool,
}

fn parse_pair(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("expected E,DE (two numbers separated by a comma), got {s:?}"))?;
    let parse = |v: &str| {
        v.trim()
            .parse::<f64>()
            .map_err(|_| format!("{v:?} is not a number"))
            .and_then(|x| {
                if x.is_finite() {
                    Ok(x)
                } else {
                    Err(format!("{v:?} is not finite"))
                }
            })
    };
    Ok((parse(a)?, parse(b)?))
}

/// Loads a scenario and applies a `--gains` override.
pub fn load_scenario(config: &str, gains: Option<&PathBuf>) -> Result<Scenario> {
    let scenario = Scenario::load(config)?;
    let scenario = match gains {
        Some(path) => scenario.with_gains_arg(&path.display().to_string())?,
        None => scenario,
    };
    if let Some(warning) = scenario.reducer_warning() {
        eprintln!("{warning}");
    }
    Ok(scenario)
}

fn service_plan(
    config: Option<String>,
    gains: Option<PathBuf>,
    tuning: Option<String>,
) -> Result<Plan> {
    Ok(match (config, tuning) {
        (Some(config), _) => Plan::Scenario(Box::new(load_scenario(&config, gains.as_ref())?)),
        (None, Some(tuning)) => Plan::Objective(Box::new(Tuning::load(&tuning)?.objective)),
        (None, None) => bail!("a service needs --config or --tuning"),
    })
}

/// Writes a run directory's figures; the note says where they went.
pub fn plot_note(dir: &std::path::Path, title: &str, skip: bool) -> Result<String> {
    if skip {
        return Ok(String::new());
    }
    let paths = plot::plot_dir(dir, Some(title))?;
    Ok(format!(
        "figures: {} ({} files)\n",
        dir.join("plots").display(),
        paths.len()
    ))
}

/// Runs `scenario` in-process and writes its tick log (CSV, binary, MCAP) to `dir`.
pub fn sim_to_dir(
    scenario: &Scenario,
    source: EpisodeSource,
    dir: &std::path::Path,
) -> Result<it2track_services::sim::EpisodeResult> {
    let mut records = Vec::with_capacity(scenario.steps as usize);
    let result = simulate(scenario, |r| records.push(*r)).map_err(anyhow::Error::msg)?;
    let header = LogHeader::new(0, &scenario.name, scenario.period, source);
    let end = LogEnd {
        ticks: result.metrics.steps,
        lost_ticks: result.lost_ticks,
        diverged: result.diverged,
    };
    it2track_services::record::write_log(dir, &header, &records, end)?;
    mcap_log::write(dir)?;
    Ok(result)
}

fn run_sim(a: EpisodeArgs) -> Result<()> {
    let EpisodeArgs {
        config,
        gains,
        json,
        out,
        no_plots,
    } = a;
    let scenario = load_scenario(&config, gains.as_ref())?;
    if let Some(warning) = scenario.pipeline_only_warning() {
        eprintln!("{warning}");
    }
    let dir = out.unwrap_or_else(|| PathBuf::from("runs").join(format!("sim-{}", scenario.name)));
    let source = EpisodeSource {
        config: Some(pipeline::absolute_arg(&config)),
        gains: gains.map(|g| pipeline::absolute_arg(&g.display().to_string())),
        ..EpisodeSource::default()
    };
    let result = sim_to_dir(&scenario, source, &dir)?;
    let note = plot_note(&dir, &scenario.name, no_plots)?;
    if json {
        println!("{}", report::json(&scenario, &result));
    } else {
        print!("{}", report::table(&scenario, &result));
        println!("per-tick log: {}", dir.join("ticks.csv").display());
        print!("{note}");
    }
    Ok(())
}

fn run_plot(
    dir: Option<PathBuf>,
    fis: bool,
    config: Option<&str>,
    out: &std::path::Path,
) -> Result<()> {
    let paths = match (dir, fis) {
        (_, true) => plot::save_all(&plot::fis_figures(&fis_config(config)?)?, out)?,
        (Some(dir), false) => plot::plot_dir(&dir, None)?,
        (None, false) => bail!("give a run directory, or --fis"),
    };
    for p in paths {
        println!("{}", p.display());
    }
    Ok(())
}

fn fis_config(config: Option<&str>) -> Result<FisConfig> {
    let Some(config) = config else {
        return Ok(FisConfig::default());
    };
    match Scenario::load(config)?.controller {
        it2track_services::config::scenario::ControllerSpec::It2Pid { fis, .. } => Ok(fis),
        _ => bail!("{config}: controller: not an it2-pid controller, it has no fuzzy blocks"),
    }
}

fn run_fis(
    input: Option<(f64, f64)>,
    surface: Option<usize>,
    config: Option<&str>,
    json: bool,
) -> Result<()> {
    let mut fis = fis_config(config)?.build().map_err(anyhow::Error::msg)?;
    if let Some(n) = surface {
        if !(2..=1001).contains(&n) {
            bail!("--surface: N must be between 2 and 1001 (got {n})");
        }
        println!("e,de,crisp,c_l,c_r");
        for i in 0..n {
            for j in 0..n {
                let e = -1.0 + 2.0 * i as f64 / (n - 1) as f64;
                let de = -1.0 + 2.0 * j as f64 / (n - 1) as f64;
                let out = fis.evaluate(e, de);
                println!("{e},{de},{},{},{}", out.crisp, out.c_l, out.c_r);
            }
        }
        return Ok(());
    }
    let (e, de) = input.context("--input E,DE is required")?;
    let out = fis.evaluate(e, de);
    if json {
        println!(
            "{}",
            serde_json::json!({"e": e, "de": de, "crisp": out.crisp, "c_l": out.c_l, "c_r": out.c_r})
        );
    } else {
        println!(
            "E = {e}, DE = {de}: crisp {:.12}, [c_l, c_r] = [{:.12}, {:.12}]",
            out.crisp, out.c_l, out.c_r
        );
    }
    Ok(())
}

fn main() {
    let cli = Cli::parse();
    let outcome = match cli.command {
        Command::Sim(a) => run_sim(a),
        Command::Plot {
            dir,
            fis,
            config,
            out,
        } => run_plot(dir, fis, config.as_deref(), &out),
        Command::Fis {
            input,
            surface,
            config,
            json,
        } => run_fis(input, surface, config.as_deref(), json),
        Command::Run {
            episode,
            realtime,
            tick_ms,
        } => pipeline::run(pipeline::RunOptions {
            config: episode.config,
            gains: episode.gains,
            json: episode.json,
            out: episode.out,
            no_plots: episode.no_plots,
            realtime,
            tick_ms,
        }),
        Command::Service {
            name,
            config,
            gains,
            tuning,
            run_dir,
            iox_config,
        } => service_plan(config.clone(), gains.clone(), tuning.clone()).and_then(|plan| {
            let args = it2track_services::processes::ServiceArgs {
                plan,
                source: EpisodeSource {
                    config,
                    gains: gains.map(|g| g.display().to_string()),
                    tuning,
                    ..EpisodeSource::default()
                },
                run_dir,
                iox_config,
            };
            it2track_services::processes::run_service(&name, args)
                .map_err(|e| anyhow::anyhow!("service {name}: {e}"))
        }),
        Command::Tune(args) => tune::run(args),
        Command::Replay { dir, json, prefix } => replay::run(&dir, json, prefix),
        Command::Ps { json } => ps::run(json),
        Command::Clean { json } => ps::clean(json),
        Command::Study(StudyCommand::MonteCarlo(args)) => {
            study::monte_carlo::run(&args).map(|o| o.print(args.output.json))
        }
        Command::Study(StudyCommand::It2VsType1(args)) => {
            study::type1::run(&args).map(|o| o.print(args.output.json))
        }
        Command::Study(StudyCommand::Reducers(args)) => {
            study::reducers::run(&args).map(|o| o.print(args.output.json))
        }
        Command::Report(args) => report_page::run(&args),
        Command::Fault(args) => fault::run(&args),
        Command::Bench(args) => bench::run(args),
        Command::BenchHop { index, iox_config } => bench::ring_hop(index, &iox_config),
    };
    if let Err(e) = outcome {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
