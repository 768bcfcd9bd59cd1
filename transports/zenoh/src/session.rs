//! A Zenoh session configured explicitly: peer mode, multicast scouting off, the section's
//! endpoints, namespace and lease, nothing left to the library's network defaults.

use it2track_services::config::zenoh::ZenohSection;
use serde_json::json;
use zenoh::{Session, Wait};

#[derive(Debug, thiserror::Error)]
pub enum ZenohError {
    #[error("zenoh: cannot set {key} to {value}: {problem}")]
    Config {
        key: &'static str,
        value: String,
        problem: String,
    },
    #[error("zenoh: cannot open a session (listen {listen:?}, connect {connect:?}): {problem}")]
    Open {
        listen: Vec<String>,
        connect: Vec<String>,
        problem: String,
    },
    #[error("zenoh: {what}: {problem}")]
    Declare { what: String, problem: String },
}

/// Opens a session as `section` says.
pub fn open(section: &ZenohSection) -> Result<Session, ZenohError> {
    let mut config = zenoh::Config::default();
    let settings = [
        ("mode", json!("peer")),
        ("scouting/multicast/enabled", json!(false)),
        ("listen/endpoints", json!(section.listen)),
        ("connect/endpoints", json!(section.connect)),
        ("namespace", json!(section.namespace)),
        ("transport/link/tx/lease", json!(section.lease_ms)),
    ];
    for (key, value) in settings {
        config
            .insert_json5(key, &value.to_string())
            .map_err(|e| ZenohError::Config {
                key,
                value: value.to_string(),
                problem: e.to_string(),
            })?;
    }
    zenoh::open(config).wait().map_err(|e| ZenohError::Open {
        listen: section.listen.clone(),
        connect: section.connect.clone(),
        problem: e.to_string(),
    })
}
