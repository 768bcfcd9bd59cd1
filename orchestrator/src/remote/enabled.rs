//! A build with Zenoh: services on other hosts, their bridges, and tuning workers.

use crate::cli::service::{zenoh_section, ServiceArgs};
use crate::tune::evaluators::Evaluator;
use anyhow::{anyhow, bail, Context, Result};
use it2track_iceoryx2::{attach, host, orchestrator_gone, stop_flag, Runtime, RUN_ID_VAR};
use it2track_services::config::gain_file::GainFile;
use it2track_services::config::resolved::resolved_json;
use it2track_services::config::scenario::Scenario;
use it2track_services::config::source::{Catalogue, GAINS, SCENARIOS};
use it2track_services::config::zenoh::ZenohSection;
use it2track_services::node::host::serve;
use it2track_services::node::plan::Plan;
use it2track_services::node::plant::PlantNode;
use it2track_services::node::{with_node, Node, NodeError, NodeVisitor, Records};
use it2track_services::record::{EpisodeSource, RunDirectory};
use it2track_services::tune::config::Tuning;
use it2track_services::tune::objective::{Evaluation, Trial};
use it2track_types::graph::Service;
use it2track_zenoh::handshake::Offer;
use it2track_zenoh::remote::{
    await_run, bridge_key, parse_run, run_chunk, BridgeError, BridgeRun, JoinError, Outcome,
    RemotePorts, ABSENT_EXIT_CODE, LEFT_EXIT_CODE,
};
use it2track_zenoh::ros2::robot::Robot;
use it2track_zenoh::workers::{fingerprint, WorkerPool};
use std::path::Path;
use std::sync::atomic::Ordering;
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

/// Runs `service`'s node on this host for the runs that wait for it, reaching their bridges
/// through `section`: `plan` is this host's scenario (the run refuses this process unless its
/// own is the same), or none (the run's is taken). A run that goes away without its shutdown
/// tick (killed, or its bridge restarted) is left, and the next one awaited; the run's
/// shutdown tick ends this process.
pub fn serve_service(
    service: Service,
    plan: Option<Arc<Plan>>,
    source: EpisodeSource,
    run_dir: &Path,
    section: &ZenohSection,
) -> Result<()> {
    let session = it2track_zenoh::open(section)?;
    let stop = stop_flag()?;
    let name = service.name();
    eprintln!(
        "{name} waiting for a run through Zenoh (namespace {}, listen {:?}, connect {:?})",
        section.namespace, section.listen, section.connect
    );
    loop {
        let Some(offer) = await_run(&session, service, &stop)? else {
            return Ok(());
        };
        let plan = match &plan {
            Some(plan) => plan.clone(),
            None => Arc::new(plan_of_offer(&offer).with_context(|| {
                format!("{name}: cannot take the scenario of run {}", offer.run)
            })?),
        };
        let [scenario] = plan.scenarios.as_slice() else {
            bail!("{name}: a remote service serves a run of one scenario (give --config)");
        };
        let mut ports = match RemotePorts::join(
            &session,
            service,
            &offer,
            resolved_json(scenario),
            stop.clone(),
        ) {
            Ok(ports) => ports,
            Err(JoinError::Refused(why)) => {
                bail!("{name}: run {} refused this process: {why}", offer.run)
            }
            Err(JoinError::NoAnswer(_)) => continue,
            Err(JoinError::Zenoh(e)) => return Err(e.into()),
        };
        eprintln!(
            "{name} serving run {} (scenario {}, fingerprint {})",
            offer.run,
            scenario.name,
            short(&offer.fingerprint)
        );
        let records = Records {
            sink: RunDirectory::new(run_dir),
            source: source.clone(),
        };
        with_node(service, plan.clone(), records, OnZenoh(&mut ports))
            .and_then(|served| served)
            .map_err(|e| anyhow!("service {name}: {e}"))?;
        match ports.outcome() {
            Outcome::Finished | Outcome::Stopped => return Ok(()),
            Outcome::RunGone => eprintln!(
                "{name}: run {} is gone (its bridge's token {} went); waiting for the next run",
                offer.run,
                bridge_key(parse_run(&offer.run).unwrap_or_default(), service)
            ),
        }
    }
}

/// Serves a node on a run's Zenoh bridge.
struct OnZenoh<'a>(&'a mut RemotePorts);

impl NodeVisitor for OnZenoh<'_> {
    type Output = Result<(), NodeError>;
    fn visit<N: Node>(self, node: N) -> Self::Output {
        serve(self.0, node)
    }
}

/// The plan a run offers: its scenario's and gain set's texts, as the run's host read them.
#[derive(serde::Serialize, serde::Deserialize)]
struct OfferedPlan {
    config: OfferedText,
    gains: Option<OfferedText>,
}

#[derive(serde::Serialize, serde::Deserialize)]
struct OfferedText {
    label: String,
    text: String,
}

/// What this run offers of its plan: the texts of its `--config` and `--gains`.
fn offered_plan(source: &EpisodeSource) -> Result<serde_json::Value> {
    let Some(config) = &source.config else {
        bail!("a remote service serves a run of one scenario (--config), not a tuner's");
    };
    let text = |catalogue: &Catalogue, name: &str, flag: &str| -> Result<OfferedText> {
        Ok(OfferedText {
            label: name.to_string(),
            text: catalogue.locate_arg(name, flag)?.text,
        })
    };
    let plan = OfferedPlan {
        config: text(&SCENARIOS, config, "--config")?,
        gains: match &source.gains {
            Some(gains) => Some(text(&GAINS, gains, "--gains")?),
            None => None,
        },
    };
    Ok(serde_json::to_value(plan)?)
}

/// The plan of a run's offer, rebuilt on this host.
fn plan_of_offer(offer: &Offer) -> Result<Plan> {
    let plan: OfferedPlan = serde_json::from_value(offer.plan.clone())
        .map_err(|e| anyhow!("its offer carries no plan it2track can use ({e})"))?;
    let mut scenario = Scenario::from_toml(&plan.config.text, &plan.config.label)?;
    if let Some(gains) = plan.gains {
        let file = GainFile::from_toml(&gains.text, &gains.label)?;
        scenario = scenario
            .with_gain_file(&file)
            .map_err(|p| p.in_file(&gains.label))?;
    }
    Ok(Plan::single(scenario))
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
/// in the service's place, with the service's arguments). It says why it ends, but does not
/// call it an error: the orchestrator handles the remote's absence under the restart policy.
pub fn bridge(args: ServiceArgs) -> Result<()> {
    let (service, source) = crate::cli::service::resolve(&args)?;
    let plan = crate::cli::plan_of(&source)?;
    let name = service.name();
    let [scenario] = plan.scenarios.as_slice() else {
        bail!("bridge {name}: a remote service serves a run of one scenario");
    };
    let section = zenoh_section(Some(&plan), &args)?;
    let Some(iox_config) = args.iox_config.clone() else {
        bail!("bridge {name}: needs the run's --iox-config");
    };
    let run = std::env::var(RUN_ID_VAR)
        .ok()
        .and_then(|id| parse_run(&id))
        .ok_or_else(|| {
            anyhow!("bridge {name}: needs the run's id (16 hex digits) in {RUN_ID_VAR}")
        })?;
    let resolved = resolved_json(scenario);
    let offer = Offer {
        run: run_chunk(run),
        service: name.to_string(),
        fingerprint: it2track_services::config::resolved::fingerprint(&resolved),
        scenario: resolved,
        plan: offered_plan(&source)?,
    };
    let session = it2track_zenoh::open(&section)?;
    let stop = stop_flag()?;
    let going = || !stop.load(Ordering::SeqCst) && !orchestrator_gone();
    let report = |what: &str| eprintln!("bridge {name}: {what}");
    let setup = BridgeRun {
        run,
        service,
        offer: &offer,
        namespace: &section.namespace,
        wait: Duration::from_secs_f64(section.wait_s),
        going: &going,
        report: &report,
    };
    let outcome = it2track_zenoh::remote::bridge(&session, &setup, |carry| {
        let rt =
            Runtime::start(&iox_config, name).map_err(|e| BridgeError::Local(e.to_string()))?;
        attach(rt, service.wiring(), |transport| carry(transport))
            .map_err(|e| BridgeError::Local(e.to_string()))?
    });
    let code = match &outcome {
        Err(BridgeError::Left { .. }) => LEFT_EXIT_CODE,
        Err(BridgeError::NeverCame { .. }) => ABSENT_EXIT_CODE,
        Err(BridgeError::Stopped(_)) => return Ok(()),
        _ => return outcome.map_err(|e| anyhow!("bridge {name}: {e}")),
    };
    if let Err(e) = outcome {
        report(&e.to_string());
    }
    std::process::exit(code);
}

/// Why a remote service's bridge exited with `code`, if it says the remote left or never
/// joined.
pub fn left_cause(service: Service, code: Option<i32>) -> Option<String> {
    let name = service.name();
    match code {
        Some(LEFT_EXIT_CODE) => Some(format!(
            "(remote) left: its liveliness token is gone (the remote {name} died, hung past the Zenoh lease, or lost the network)"
        )),
        Some(ABSENT_EXIT_CODE) => Some(format!(
            "(remote) absent: no remote {name} joined within the bridge's zenoh.wait_s"
        )),
        _ => None,
    }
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
