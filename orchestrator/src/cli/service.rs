//! `it2track service NAME`: one service's node in a process of its own, on the run's shared
//! memory (the orchestrator starts these), or on another host through Zenoh (`--zenoh`,
//! [`crate::remote`]).

use anyhow::{anyhow, bail, Result};
use it2track_iceoryx2::{host, Runtime};
use it2track_services::config::zenoh::ZenohSection;
use it2track_services::node::plan::Plan;
use it2track_services::node::{with_node, Node, NodeError, NodeVisitor, Records};
use it2track_services::record::{EpisodeSource, RunDirectory};
use it2track_types::graph::Service;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(clap::Args)]
pub struct ServiceArgs {
    pub name: String,
    /// The scenario of a single run. On another host (`--zenoh`), the run refuses this
    /// process unless its resolved scenario is the run's; without it, the run's is taken.
    #[arg(long, required_unless_present_any = ["tuning", "zenoh", "zenoh_listen"], conflicts_with = "tuning")]
    pub config: Option<String>,
    #[arg(long)]
    pub gains: Option<PathBuf>,
    /// The tuner config whose scenarios the episodes draw from.
    #[arg(long)]
    pub tuning: Option<String>,
    /// The run's directory (a remote logger writes its files here).
    #[arg(long, required_unless_present_any = ["zenoh", "zenoh_listen"])]
    pub run_dir: Option<PathBuf>,
    /// The run's iceoryx2 config.
    #[arg(long, required_unless_present_any = ["zenoh", "zenoh_listen"])]
    pub iox_config: Option<PathBuf>,
    /// Run on another host: reach the run's bridge at these Zenoh endpoints instead of
    /// the run's shared memory.
    #[arg(long, value_delimiter = ',', value_name = "ENDPOINT[,ENDPOINT...]")]
    pub zenoh: Vec<String>,
    /// Run on another host, listening on these Zenoh endpoints for the run's bridge.
    #[arg(long, value_delimiter = ',', value_name = "ENDPOINT[,ENDPOINT...]")]
    pub zenoh_listen: Vec<String>,
    /// Zenoh namespace (default: the scenario's [zenoh] namespace).
    #[arg(long)]
    pub namespace: Option<String>,
    /// The plant only: drive the ROS 2 robot of the scenario's `[services.plant] ros2`
    /// through its Zenoh router, on the run's shared memory (the orchestrator starts this).
    #[arg(long, conflicts_with_all = ["zenoh", "zenoh_listen"])]
    pub ros2: bool,
}

/// The scenario's `[zenoh]` section (the defaults without a scenario), with the endpoints and
/// namespace given on the command line.
pub fn zenoh_section(plan: Option<&Plan>, args: &ServiceArgs) -> Result<ZenohSection> {
    let mut section = plan
        .and_then(|p| p.scenarios.first())
        .map(|s| s.zenoh.clone())
        .unwrap_or_default();
    if !args.zenoh.is_empty() || !args.zenoh_listen.is_empty() {
        section.connect = args.zenoh.clone();
        section.listen = args.zenoh_listen.clone();
    }
    if let Some(namespace) = &args.namespace {
        section.namespace = namespace.clone();
    }
    section
        .validate()
        .map_err(|(key, problem)| anyhow!("zenoh.{key}: {problem}"))?;
    if section.connect.is_empty() && section.listen.is_empty() {
        bail!("no Zenoh endpoint: give --zenoh or --zenoh-listen, or the scenario's [zenoh] connect or listen");
    }
    Ok(section)
}

/// The service named and where its episodes come from.
pub fn resolve(args: &ServiceArgs) -> Result<(Service, EpisodeSource)> {
    let service = Service::from_name(&args.name).ok_or_else(|| {
        anyhow!(
            "unknown service {:?} (services: {})",
            args.name,
            Service::names().join(", ")
        )
    })?;
    let source = EpisodeSource {
        config: args.config.clone(),
        gains: args.gains.as_ref().map(|g| g.display().to_string()),
        tuning: args.tuning.clone(),
        ..EpisodeSource::default()
    };
    Ok((service, source))
}

pub fn run(args: ServiceArgs) -> Result<()> {
    let (service, source) = resolve(&args)?;
    let remote = !args.zenoh.is_empty() || !args.zenoh_listen.is_empty();
    let run_dir = args
        .run_dir
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs/remote"));
    if remote {
        let plan = match (&source.config, &source.tuning) {
            (None, None) => None,
            _ => Some(Arc::new(super::plan_of(&source)?)),
        };
        let section = zenoh_section(plan.as_deref(), &args)?;
        return crate::remote::serve_service(service, plan, source, &run_dir, &section);
    }
    let plan = Arc::new(super::plan_of(&source)?);
    let iox_config = args.iox_config.clone().expect("required without --zenoh");
    if args.ros2 {
        if service != Service::Plant {
            bail!("--ros2: only the plant can be a ROS 2 robot");
        }
        return crate::remote::serve_ros2_plant(plan, &iox_config);
    }
    let rt = Runtime::start(&iox_config, service.name())?;
    let records = Records {
        sink: RunDirectory::new(&run_dir),
        source,
    };
    with_node(service, plan, records, OnSharedMemory(rt))
        .and_then(|hosted| hosted)
        .map_err(|e| anyhow!("service {}: {e}", service.name()))
}

/// Hosts a node on the run's shared memory.
struct OnSharedMemory(Runtime);

impl NodeVisitor for OnSharedMemory {
    type Output = Result<(), NodeError>;
    fn visit<N: Node>(self, node: N) -> Self::Output {
        host(self.0, node)
    }
}
