//! `it2track service NAME`: one service's node in a process of its own, on the run's shared
//! memory (the orchestrator starts these).

use anyhow::{anyhow, Result};
use it2track_iceoryx2::{host, Runtime};
use it2track_services::node::controller::ControllerNode;
use it2track_services::node::disturbance::DisturbanceNode;
use it2track_services::node::logger::LoggerNode;
use it2track_services::node::plant::PlantNode;
use it2track_services::node::reference::ReferenceNode;
use it2track_services::record::{EpisodeSource, RunDirectory};
use it2track_types::graph::Service;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(clap::Args)]
pub struct ServiceArgs {
    pub name: String,
    /// The scenario of a single run.
    #[arg(long, required_unless_present = "tuning", conflicts_with = "tuning")]
    pub config: Option<String>,
    #[arg(long)]
    pub gains: Option<PathBuf>,
    /// The tuner config whose scenarios the episodes draw from.
    #[arg(long)]
    pub tuning: Option<String>,
    #[arg(long)]
    pub run_dir: PathBuf,
    #[arg(long)]
    pub iox_config: PathBuf,
}

pub fn run(args: ServiceArgs) -> Result<()> {
    let service = Service::from_name(&args.name).ok_or_else(|| {
        anyhow!(
            "unknown service {:?} (services: {})",
            args.name,
            Service::names().join(", ")
        )
    })?;
    let source = EpisodeSource {
        config: args.config,
        gains: args.gains.map(|g| g.display().to_string()),
        tuning: args.tuning,
        ..EpisodeSource::default()
    };
    let plan = Arc::new(super::plan_of(&source)?);
    let rt = Runtime::start(&args.iox_config, service.name())?;
    match service {
        Service::Reference => host(rt, ReferenceNode::new(plan)),
        Service::Plant => host(rt, PlantNode::new(plan)),
        Service::Disturbance => host(rt, DisturbanceNode::new(plan)),
        Service::Controller => host(rt, ControllerNode::new(plan)),
        Service::Logger => host(
            rt,
            LoggerNode::new(plan, RunDirectory::new(&args.run_dir), source),
        ),
    }
    .map_err(|e| anyhow!("service {}: {e}", service.name()))
}
