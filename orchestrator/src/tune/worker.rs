//! `it2track worker`: serves a tuner config's evaluations to tuners on other hosts.

use super::evaluators::{self, short};
use super::Backend;
use anyhow::{bail, Result};
use it2track_iceoryx2::stop_flag;
use it2track_services::tune::config::Tuning;
use it2track_zenoh::workers::{fingerprint, serve};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct WorkerArgs {
    /// The tuner config this worker evaluates (file or tune/NAME); a request built from
    /// another config or another it2track version is refused.
    #[arg(long, default_value = "tune/star")]
    config: String,
    /// Zenoh endpoints to listen on, e.g. tcp/127.0.0.1:7501 (tuners connect here).
    #[arg(long, value_delimiter = ',', value_name = "ENDPOINT[,ENDPOINT...]")]
    listen: Vec<String>,
    /// Zenoh endpoints to connect to: a tuner that listens, or a router.
    #[arg(long, value_delimiter = ',', value_name = "ENDPOINT[,ENDPOINT...]")]
    connect: Vec<String>,
    /// Zenoh namespace (default: the config's [zenoh] namespace).
    #[arg(long)]
    namespace: Option<String>,
    /// How this worker runs its candidates: the simulator, or its own live pipeline.
    #[arg(long, value_enum, default_value = "inproc")]
    backend: Backend,
    /// Parallel evaluations for the inproc backend (default: one per core).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=256))]
    threads: Option<u64>,
    /// Where the pipeline backend keeps its run (default runs/worker-<pid>).
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(args: WorkerArgs) -> Result<()> {
    let tuning = Tuning::load(&args.config)?;
    let mut section = tuning.file.zenoh.clone();
    if !args.listen.is_empty() || !args.connect.is_empty() {
        section.listen = args.listen.clone();
        section.connect = args.connect.clone();
    }
    if let Some(namespace) = &args.namespace {
        section.namespace = namespace.clone();
    }
    if section.listen.is_empty() && section.connect.is_empty() {
        bail!(
            "a worker needs --listen or --connect (or endpoints in the config's [zenoh] section)"
        );
    }
    section
        .validate()
        .map_err(|(key, problem)| anyhow::anyhow!("worker: {key}: {problem}"))?;
    let threads = args.threads.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        |t| t as usize,
    );
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("worker-{}", std::process::id())));
    let stop = stop_flag()?;
    let mut evaluator = evaluators::local(
        args.backend,
        &tuning.objective,
        tuning.source.trim_start_matches("embedded:"),
        &out.join("pipeline"),
        threads,
    )?;
    let session = it2track_zenoh::open(&section)?;
    let objective = fingerprint(&tuning.objective);
    eprintln!(
        "worker {} serving {} (objective {}) on the {} backend, namespace {}, listen {:?}, connect {:?}; Ctrl-C stops it",
        short(&session.zid().to_string()),
        tuning.source,
        short(&objective),
        evaluator.name(),
        section.namespace,
        section.listen,
        section.connect
    );
    let mut evaluated = 0u64;
    serve(
        &session,
        &objective,
        &stop,
        |batch| evaluator.evaluate(batch).map_err(|e| format!("{e:#}")),
        |served| match served {
            Ok(n) => evaluated += n as u64,
            Err(why) => eprintln!("worker: refused or failed a request: {why}"),
        },
    )?;
    eprintln!("worker stopped after {evaluated} evaluations");
    Ok(())
}
