//! A build with Zenoh: services on other hosts, their bridges, and tuning workers.

use crate::cli::service::{zenoh_section, ServiceArgs};
use crate::tune::evaluators::Evaluator;
use anyhow::{anyhow, bail, Result};
use it2track_iceoryx2::{attach, host, stop_flag, Runtime};
use it2track_services::config::zenoh::ZenohSection;
use it2track_services::node::controller::ControllerNode;
use it2track_services::node::disturbance::DisturbanceNode;
use it2track_services::node::host::serve;
use it2track_services::node::logger::LoggerNode;
use it2track_services::node::plan::Plan;
use it2track_services::node::plant::PlantNode;
use it2track_services::node::reference::ReferenceNode;
use it2track_services::record::{EpisodeSource, RunDirectory};
use it2track_services::tune::config::Tuning;
use it2track_services::tune::objective::{Evaluation, Trial};
use it2track_types::graph::Service;
use it2track_zenoh::remote::{token_key, BridgeError, RemotePorts, LEFT_EXIT_CODE};
use it2track_zenoh::ros2::robot::Robot;
use it2track_zenoh::workers::{fingerprint, WorkerPool};
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

/// A worker's id as the progress bar shows it.
fn short(id: &str) -> &str {
    &id[..id.len().min(8)]
}

/// This build reaches other hosts.
pub fn require(_what: &str) -> Result<()> {
    Ok(())
}

/// Runs `service`'s node on this host, reaching the run's bridge through `section`.
pub fn serve_service(
    service: Service,
    plan: Arc<Plan>,
    source: EpisodeSource,
    run_dir: &Path,
    section: &ZenohSection,
) -> Result<()> {
    let session = it2track_zenoh::open(section)?;
    let mut ports = RemotePorts::open(&session, service, stop_flag()?)?;
    eprintln!(
        "{} serving the run through Zenoh (namespace {}, listen {:?}, connect {:?})",
        service.name(),
        section.namespace,
        section.listen,
        section.connect
    );
    match service {
        Service::Reference => serve(&mut ports, ReferenceNode::new(plan)),
        Service::Plant => serve(&mut ports, PlantNode::new(plan)),
        Service::Disturbance => serve(&mut ports, DisturbanceNode::new(plan)),
        Service::Controller => serve(&mut ports, ControllerNode::new(plan)),
        Service::Logger => serve(
            &mut ports,
            LoggerNode::new(plan, RunDirectory::new(run_dir), source),
        ),
    }
    .map_err(|e| anyhow!("service {}: {e}", service.name()))
}

/// The plant of the scenario's ROS 2 robot (`[services.plant] ros2`), on the run's shared
/// memory: the robot is found first, then the plant's ports are opened.
pub fn serve_ros2_plant(plan: Arc<Plan>, iox_config: &Path) -> Result<()> {
    let settings = plan
        .scenarios
        .first()
        .and_then(|s| s.services.get(Service::Plant.name()))
        .and_then(|s| s.ros2.clone())
        .ok_or_else(|| {
            anyhow!("service plant --ros2: the scenario has no [services.plant] ros2")
        })?;
    let robot = Robot::connect(&settings).map_err(|e| anyhow!("plant (ROS 2): {e}"))?;
    eprintln!("plant driving {}", robot.describe());
    let rt = Runtime::start(iox_config, Service::Plant.name())?;
    host(rt, PlantNode::with_body(plan, robot)).map_err(|e| anyhow!("plant (ROS 2): {e}"))
}

/// `it2track bridge NAME`: the run's side of a remote service (the orchestrator starts it
/// in the service's place, with the service's arguments).
pub fn bridge(args: ServiceArgs) -> Result<()> {
    let (service, source) = crate::cli::service::resolve(&args)?;
    let plan = crate::cli::plan_of(&source)?;
    let section = zenoh_section(&plan, &args)?;
    let Some(iox_config) = args.iox_config.clone() else {
        bail!("bridge {}: needs the run's --iox-config", service.name());
    };
    let session = it2track_zenoh::open(&section)?;
    let stop = stop_flag()?;
    let outcome = it2track_zenoh::remote::bridge(
        &session,
        &section.namespace,
        service,
        Duration::from_secs_f64(section.wait_s),
        &stop,
        |carry| {
            let rt = Runtime::start(&iox_config, service.name())
                .map_err(|e| BridgeError::Local(e.to_string()))?;
            attach(rt, service.wiring(), |transport| carry(transport))
                .map_err(|e| BridgeError::Local(e.to_string()))?
        },
    );
    if let Err(left @ BridgeError::Left { .. }) = &outcome {
        eprintln!("error: bridge {}: {left}", service.name());
        std::process::exit(LEFT_EXIT_CODE);
    }
    outcome.map_err(|e| anyhow!("bridge {}: {e}", service.name()))
}

/// Why a remote service's bridge exited with `code`, if it says the remote service left.
pub fn left_cause(service: Service, code: Option<i32>) -> Option<String> {
    (code == Some(LEFT_EXIT_CODE)).then(|| {
        format!(
            "(remote) left: its liveliness token {} is gone",
            token_key(service)
        )
    })
}

/// The tuning workers that `section`'s session reaches.
pub fn workers(section: &ZenohSection, tuning: &Tuning) -> Result<Box<dyn Evaluator>> {
    let session = it2track_zenoh::open(section)?;
    Ok(Box::new(Workers(WorkerPool::new(
        session,
        fingerprint(&tuning.objective),
        Duration::from_secs_f64(section.request_timeout_s),
        Duration::from_secs_f64(section.wait_s),
    )?)))
}

struct Workers(WorkerPool);

impl Evaluator for Workers {
    fn evaluate(&mut self, batch: &[Trial]) -> Result<Vec<Evaluation>> {
        Ok(self.0.evaluate(batch)?)
    }

    fn status(&self) -> Option<String> {
        let workers = self.0.status();
        let alive = workers.iter().filter(|w| w.alive).count();
        let rates: Vec<String> = workers
            .iter()
            .filter(|w| w.alive)
            .map(|w| format!("{}: {:.0}/s", short(&w.id), w.per_s))
            .collect();
        Some(format!(
            "{alive} worker(s) alive [{}], {} re-sent",
            rates.join(", "),
            self.0.resent()
        ))
    }

    fn name(&self) -> &'static str {
        "zenoh-workers"
    }

    fn hosts(&self) -> serde_json::Value {
        let workers: Vec<serde_json::Value> = self
            .0
            .status()
            .iter()
            .map(
                |w| serde_json::json!({"id": w.id, "alive": w.alive, "evaluations": w.evaluations}),
            )
            .collect();
        serde_json::json!({"workers": workers, "requests_resent": self.0.resent()})
    }
}

/// Serves `tuning`'s evaluations through `evaluator` to tuners on `section`, until Ctrl-C.
pub fn serve_worker(
    section: &ZenohSection,
    tuning: &Tuning,
    evaluator: &mut dyn Evaluator,
) -> Result<()> {
    let stop = stop_flag()?;
    let session = it2track_zenoh::open(section)?;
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
    it2track_zenoh::workers::serve(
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

/// `bench --zenoh`: the workers and the remote plant on loopback.
pub fn bench(repeats: usize) -> serde_json::Value {
    crate::bench_zenoh::measure(repeats)
}
