//! it2track beyond one host, on Zenoh: sessions opened from a `[zenoh]` section, tuning
//! workers and the pool that farms batches out to them, and the bridge that carries a run's
//! topics to a service on another host, after a handshake that admits one remote running
//! the run's scenario.

pub mod handshake;
pub mod remote;
pub mod session;
pub mod workers;

pub use session::{open, ZenohError};
