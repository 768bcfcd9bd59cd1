//! A Zenoh session configured explicitly: peer mode, multicast scouting off, the section's
//! endpoints, namespace and lease, nothing left to the library's network defaults.

use it2track_services::config::zenoh::ZenohSection;
use serde_json::{json, Value};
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

/// A configuration of the library's defaults with `settings` (key, JSON value) set.
pub(crate) fn configured<const N: usize>(
    settings: [(&'static str, Value); N],
) -> Result<zenoh::Config, ZenohError> {
    let mut config = zenoh::Config::default();
    for (key, value) in settings {
        config
            .insert_json5(key, &value.to_string())
            .map_err(|e| ZenohError::Config {
                key,
                value: value.to_string(),
                problem: e.to_string(),
            })?;
    }
    Ok(config)
}

/// Opens a session as `section` says.
pub fn open(section: &ZenohSection) -> Result<Session, ZenohError> {
    let config = configured([
        ("mode", json!("peer")),
        ("scouting/multicast/enabled", json!(false)),
        ("listen/endpoints", json!(section.listen)),
        ("connect/endpoints", json!(section.connect)),
        ("namespace", json!(section.namespace)),
        ("transport/link/tx/lease", json!(section.lease_ms)),
    ])?;
    zenoh::open(config).wait().map_err(|e| ZenohError::Open {
        listen: section.listen.clone(),
        connect: section.connect.clone(),
        problem: e.to_string(),
    })
}
