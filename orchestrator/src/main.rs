//! `it2track`: simulate, run, tune, inspect and benchmark the IT2 fuzzy-PID tracking loop.

mod bench;
#[cfg(feature = "zenoh")]
mod bench_zenoh;
mod cli;
mod output;
mod remote;
mod study;
mod supervisor;
mod tune;

use clap::{Parser, Subcommand};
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
    Sim(cli::EpisodeArgs),
    /// Evaluate one IT2 block of the default controller at (E, DE), or dump its surface.
    Fis {
        /// The inputs, as E,DE (each clamped to [-1, 1]).
        #[arg(long, value_parser = cli::fis::parse_pair, allow_hyphen_values = true, required_unless_present = "surface")]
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
        episode: cli::EpisodeArgs,
        /// Pace ticks at the scenario period instead of lockstep.
        #[arg(long)]
        realtime: bool,
        /// Tick period in milliseconds for a paced run (implies --realtime).
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..=10_000))]
        tick_ms: Option<u64>,
    },
    /// Run one service process: `run` starts these; on another host, `--zenoh` reaches
    /// the run's bridge.
    Service(cli::service::ServiceArgs),
    /// Stand in for a remote service on the run's host (started by `run` for a service
    /// with `remote = true`; not for direct use).
    #[command(hide = true)]
    Bridge(cli::service::ServiceArgs),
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
    /// Drive a scenario's plant open loop with a sequence of wheel commands from its initial
    /// pose (the Rust side of examples/mujoco/replay.py), and compare the poses with others.
    OpenLoop(cli::open_loop::OpenLoopArgs),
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
    Report(cli::report::ReportArgs),
    /// Kill, stop or resume one service of a running pipeline (fault injection).
    Fault(cli::fault::FaultArgs),
    /// Run a fault-injection campaign: a baseline and cases with expectations, reported as
    /// a table, JSON and JUnit XML; exits non-zero unless every case passes.
    Campaign(cli::campaign::CampaignArgs),
    /// The configs compiled into the binary: list them, or print one's TOML.
    #[command(subcommand)]
    Config(cli::config::ConfigCommand),
    /// Studies beyond the paper's single runs.
    #[command(subcommand)]
    Study(StudyCommand),
    /// Tune the controller's gains with the firefly algorithm (or DE, or random search).
    Tune(tune::TuneArgs),
    /// Serve a tuner config's evaluations over Zenoh to `tune --workers-at` on other hosts.
    Worker(tune::worker::WorkerArgs),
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
    /// The controllers on the MuJoCo physics-engine plant (examples/mujoco), on four robots.
    Physics(study::physics::PhysicsArgs),
    /// The tuner's algorithms on one objective and evaluation budget, over several seeds:
    /// best cost against evaluations.
    Tuners(study::tuners::TunersArgs),
    /// One tuner config's Monte Carlo term summed up by the mean, CVaR and a quantile, and
    /// over fewer and more draws: the held-out statistics each objective gives.
    Objectives(study::objectives::ObjectivesArgs),
}

fn main() {
    let cli = Cli::parse();
    let outcome = match cli.command {
        Command::Sim(a) => cli::sim::run(a),
        Command::Plot {
            dir,
            fis,
            config,
            out,
        } => cli::plot::run(dir, fis, config.as_deref(), &out),
        Command::Fis {
            input,
            surface,
            config,
            json,
        } => cli::fis::run(input, surface, config.as_deref(), json),
        Command::Run {
            episode,
            realtime,
            tick_ms,
        } => cli::run::run(cli::run::RunOptions {
            config: episode.config,
            gains: episode.gains,
            json: episode.json,
            out: episode.out,
            no_plots: episode.no_plots,
            realtime,
            tick_ms,
        }),
        Command::Service(args) => cli::service::run(args),
        Command::Bridge(args) => remote::bridge(args),
        Command::Tune(args) => tune::run(args),
        Command::Worker(args) => tune::worker::run(args),
        Command::OpenLoop(args) => cli::open_loop::run(&args),
        Command::Replay { dir, json, prefix } => cli::replay::run(&dir, json, prefix),
        Command::Ps { json } => cli::ps::run(json),
        Command::Clean { json } => cli::ps::clean(json),
        Command::Config(command) => cli::config::run(&command),
        Command::Study(StudyCommand::MonteCarlo(args)) => {
            study::monte_carlo::run(&args).map(|o| o.print(args.output.json))
        }
        Command::Study(StudyCommand::It2VsType1(args)) => {
            study::type1::run(&args).map(|o| o.print(args.output.json))
        }
        Command::Study(StudyCommand::Reducers(args)) => {
            study::reducers::run(&args).map(|o| o.print(args.output.json))
        }
        Command::Study(StudyCommand::Physics(args)) => {
            study::physics::run(&args).map(|o| o.print(args.output.json))
        }
        Command::Study(StudyCommand::Tuners(args)) => {
            study::tuners::run(&args).map(|o| o.print(args.output.json))
        }
        Command::Study(StudyCommand::Objectives(args)) => {
            study::objectives::run(&args).map(|o| o.print(args.output.json))
        }
        Command::Report(args) => cli::report::run(&args),
        Command::Fault(args) => cli::fault::run(&args),
        Command::Campaign(args) => cli::campaign::run(&args),
        Command::Bench(args) => bench::run(args),
        Command::BenchHop { index, iox_config } => bench::ring_hop(index, &iox_config),
    };
    if let Err(e) = outcome {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
