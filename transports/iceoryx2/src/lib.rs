//! The iceoryx2 transport. A run lives in its own iceoryx2 namespace (a config file the
//! orchestrator writes); every process loads it first ([`Runtime`]). Topics are opened
//! with one QoS ([`open_topic`]); [`Ports`] opens a participant's inputs and outputs from
//! its row in the service graph and is the [`Transport`](it2track_services::node::host::Transport)
//! a node's process runs on.

mod port;
mod ports;
mod runtime;
mod wait;

pub use port::{open_topic, Input, Output, Payload, TopicService, SUBSCRIBER_BUFFER};
pub use ports::{attach, host, missing_subscribers, node_states, Ports};
pub use runtime::{
    load_run_config, orchestrator_gone, stop_flag, Runtime, ORCHESTRATOR_PID_VAR, RUN_ID_VAR,
};
pub use wait::wait_loop;

/// A failure of iceoryx2 or of the run's config.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct TransportError(pub String);

impl From<TransportError> for it2track_services::node::NodeError {
    fn from(e: TransportError) -> Self {
        it2track_services::node::NodeError::Transport(e.0)
    }
}
