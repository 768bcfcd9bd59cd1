//! What a run and a remote service say to each other before any sample flows, as JSON: the
//! run's offer (its id, its resolved scenario and that scenario's fingerprint), a remote's
//! request to join (who it is and the scenario it runs), and the run's answer.

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// What the run serves on its scenario key.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Offer {
    /// The run's id, as its keys carry it.
    pub run: String,
    /// The service the run waits for.
    pub service: String,
    /// The resolved scenario (`IT2TRACK_SCENARIO_JSON`).
    pub scenario: Value,
    /// Its fingerprint ([`it2track_services::config::resolved::fingerprint`]).
    pub fingerprint: String,
    /// What an `it2track service` needs to rebuild the run's plan (opaque to drivers).
    #[serde(default)]
    pub plan: Value,
}

/// A remote service's request to join a run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct JoinRequest {
    /// The remote's id, unique to its process (its Zenoh session id): its output keys and
    /// its liveliness token carry it.
    pub remote: String,
    /// Its process id on its own host, for messages.
    #[serde(default)]
    pub pid: u32,
    /// The resolved scenario it runs.
    pub scenario: Value,
}

/// The run's answer.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct JoinReply {
    pub admitted: bool,
    /// Why not, when refused.
    #[serde(default)]
    pub reason: Option<String>,
}
