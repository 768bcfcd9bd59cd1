//! it2track beyond one host, on Zenoh: sessions opened from a `[zenoh]` section, tuning
//! workers and the pool that farms batches out to them, and the bridge that carries a run's
//! topics to a service on another host, after a handshake that admits one remote running
//! the run's scenario; and a ROS 2 robot on rmw_zenoh as the plant.

pub mod handshake;
pub mod remote;
pub mod ros2;
pub mod session;
pub mod workers;

pub use session::{open, ZenohError};
