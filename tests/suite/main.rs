//! The it2track test suite: the maths against fixtures and an independent library,
//! properties, bad input, and the command line end to end.

mod campaign;
mod cli;
mod config_errors;
mod data_faults;
mod docs;
mod driver;
mod faults;
mod fixtures;
mod graph;
mod mcap_log;
mod metric;
#[cfg(feature = "zenoh")]
mod netns;
mod physics;
mod pipeline;
mod plots;
mod properties;
mod pyit2fls;
#[cfg(feature = "zenoh")]
mod remote;
mod replay;
mod report;
#[cfg(feature = "zenoh")]
mod ros2;
mod security;
mod tuner;
mod wait;
// Built with the zenoh feature, as tests/run does.
#[cfg(feature = "zenoh")]
mod zenoh;
