//! What runs produce for people and tools: figures, the MSE table and JSON, and the MCAP
//! log.

pub mod mcap_log;
pub mod plot;
pub mod report;
