//! `it2track worker`: serves a tuner config's evaluations to tuners on other hosts.

use super::evaluators;
use super::Backend;
use anyhow::{bail, Result};
use it2track_services::tune::config::Tuning;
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
    let mut evaluator = evaluators::local(
        args.backend,
        &tuning.objective,
        tuning.source.trim_start_matches("embedded:"),
        &out.join("pipeline"),
        threads,
    )?;
    crate::remote::serve_worker(&section, &tuning, evaluator.as_mut())
}
