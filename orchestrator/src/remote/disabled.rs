//! A build without Zenoh: what needs it is refused, naming the feature.

use crate::cli::service::ServiceArgs;
use crate::tune::evaluators::Evaluator;
use anyhow::{anyhow, Result};
use it2track_services::config::zenoh::ZenohSection;
use it2track_services::node::plan::Plan;
use it2track_services::record::EpisodeSource;
use it2track_services::tune::config::Tuning;
use it2track_types::graph::Service;
use std::path::Path;
use std::sync::Arc;

/// The error for `what` in this build.
fn without_zenoh(what: &str) -> anyhow::Error {
    anyhow!(
        "{what} goes over Zenoh, which this it2track was built without: build it with \
         `cargo build --release --features zenoh` (or `cargo run --release --features zenoh -- ...`)"
    )
}

/// Fails for `what`: this build cannot reach another host.
pub fn require(what: &str) -> Result<()> {
    Err(without_zenoh(what))
}

pub fn serve_service(
    _service: Service,
    _plan: Option<Arc<Plan>>,
    _source: EpisodeSource,
    _run_dir: &Path,
    _section: &ZenohSection,
) -> Result<()> {
    require("a service on another host (service --zenoh)")
}

pub fn serve_ros2_plant(_plan: Arc<Plan>, _iox_config: &Path) -> Result<()> {
    require("a ROS 2 robot as the plant (services.plant.ros2)")
}

pub fn bridge(_args: ServiceArgs) -> Result<()> {
    require("a remote service's bridge")
}

pub fn workers(_section: &ZenohSection, _tuning: &Tuning) -> Result<Box<dyn Evaluator>> {
    Err(without_zenoh(
        "tuning on workers (--workers-at, or [zenoh] connect)",
    ))
}

pub fn serve_worker(
    _section: &ZenohSection,
    _tuning: &Tuning,
    _evaluator: &mut dyn Evaluator,
) -> Result<()> {
    require("it2track worker")
}

/// A bridge's exit never says a remote service left: there are no remote services.
pub fn left_cause(_service: Service, _code: Option<i32>) -> Option<String> {
    None
}

pub fn bench(_repeats: usize) -> serde_json::Value {
    serde_json::json!({"unavailable": without_zenoh("bench --zenoh").to_string()})
}
