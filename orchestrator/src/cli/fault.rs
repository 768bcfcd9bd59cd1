//! `it2track fault`: process faults against a running pipeline, by service name.

use super::ps;
use crate::supervisor::faults::write_note;
use crate::supervisor::isolation::runs_root;
use anyhow::{anyhow, bail, Context, Result};
use clap::ValueEnum;
use it2track_services::config::supervision::FaultAction;
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;

#[derive(Clone, Copy, ValueEnum)]
pub enum FaultCommand {
    /// SIGKILL: a crash.
    Kill,
    /// SIGSTOP: a hang, which the orchestrator finds by its heartbeat deadline.
    Stop,
    /// SIGCONT: resume a stopped process.
    Cont,
}

#[derive(clap::Args)]
pub struct FaultArgs {
    pub action: FaultCommand,
    /// reference, plant, disturbance, controller or logger.
    pub service: String,
    /// The run's orchestrator pid (see `it2track ps`); needed when several runs are live.
    #[arg(long)]
    pub run: Option<u32>,
}

pub fn run(args: &FaultArgs) -> Result<()> {
    let runs = ps::runs();
    let run = match (args.run, runs.as_slice()) {
        (Some(pid), _) => runs
            .iter()
            .find(|r| r.orchestrator_pid == pid)
            .ok_or_else(|| anyhow!("no running pipeline with orchestrator pid {pid}"))?,
        (None, [only]) => only,
        (None, []) => bail!("no running it2track pipeline"),
        (None, many) => bail!(
            "{} pipelines are running (orchestrator pids {}): choose one with --run",
            many.len(),
            many.iter()
                .map(|r| r.orchestrator_pid.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let service = run
        .services
        .iter()
        .find(|s| s.name == args.service)
        .ok_or_else(|| {
            anyhow!(
                "run {} has no service {:?} (services: {})",
                run.orchestrator_pid,
                args.service,
                run.services
                    .iter()
                    .map(|s| s.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })?;
    if service.pid == 0 {
        bail!(
            "service {} of run {} has no known process (an external service that has sent no heartbeat)",
            service.name,
            run.orchestrator_pid
        );
    }
    let (signal, action) = match args.action {
        FaultCommand::Kill => (Signal::SIGKILL, Some(FaultAction::Kill)),
        FaultCommand::Stop => (Signal::SIGSTOP, Some(FaultAction::Stop)),
        FaultCommand::Cont => (Signal::SIGCONT, None),
    };
    // The note tells the orchestrator what it is about to find, and since when.
    if let Some(action) = action {
        let root = runs_root().join(run.orchestrator_pid.to_string());
        write_note(&root, &service.name, service.pid, action)?;
    }
    kill(Pid::from_raw(service.pid as i32), signal)
        .with_context(|| format!("cannot signal {} (pid {})", service.name, service.pid))?;
    println!(
        "sent {signal} to {} (pid {}) of run {}",
        service.name, service.pid, run.orchestrator_pid
    );
    Ok(())
}
